"""The ship TOML file format: its tables and keys, their parsing and validation.

The file holds the ship's particulars, one loading condition, the hydrostatic table (against
draft) and the KN cross curves (against displacement and heel); the bundled example is
``ship_model/data/b354.toml``, and `ship_model.Hull.to_ship_toml` writes one from a hull mesh.
Four tables, all required; a key marked (opt) may be left out:

``[ship]``
    ``name`` (str); ``length_m`` (between perpendiculars), ``breadth_m``, ``depth_m`` (moulded),
    all > 0; ``water_density_kg_m3`` (opt, default 1025, in [990, 1050]); ``synthetic`` (opt,
    bool: the tables are computed, not from a stability booklet); ``description``,
    ``generated_by`` (opt, free text); ``kn_trim`` (opt, ``"held"`` (default) or ``"free"``:
    how the KN cross curves were computed).
``[condition]``
    ``displacement_t`` (inside both tables' displacement ranges); ``kg_m`` (solid VCG above the
    keel, > 0); ``free_surface_moment_t_m`` (opt, >= 0, default 0); ``tcg_m`` (opt, + to port,
    default 0); ``lcg_m`` (opt, from the AP; default the LCB at the displacement, when the
    hydrostatics have ``lcb_m``).
``[hydrostatics]``
    Arrays of one length n >= 2, one row per draft: ``draft_m`` and ``displacement_t`` (both
    strictly increasing, > 0), ``kb_m``, ``km_m`` (> 0), and exactly one of
    ``waterplane_area_m2`` and ``tpc_t_cm``; ``lcb_m``, ``lcf_m`` (from the AP), ``kml_m`` (opt).
``[cross_curves]``
    ``heel_deg`` (at least 4 angles, from 0, strictly increasing, reaching 60 and at most 90),
    ``displacement_t`` (at least 2, strictly increasing, > 0) and ``kn_m``, one row of KN (m)
    per displacement, one column per heel; KN at heel 0 must be 0 (within 1 mm).

Units are SI except under keys that say otherwise (``displacement_t``,
``free_surface_moment_t_m``, ``heel_deg``, ``tpc_t_cm``); they are converted here, once:

* t -> kg (x 1000), t*m -> kg*m (x 1000), deg -> rad,
* ``tpc_t_cm`` (tonnes per cm immersion) -> waterplane area ``Awp = TPC * 1e5 / rho`` (m^2).

Every problem raises `ConfigError` naming the key (``table.key``) and what is wrong: a missing
table or key, an unknown key (typo protection), a wrong type, a non-finite value, arrays of
different lengths, tables not strictly increasing, a heel grid not starting at 0 or not reaching
60 deg, a KN matrix of the wrong shape, a condition outside the tables. Physical checks that need
the interpolated tables (the fluid GM, the lcg default) are made by `ship_model.ship.Ship`.

`parse_ship_dict` returns the keyword arguments of `ship_model.ship.Ship` (SI arrays, a
`ship_model.ship.LoadingCondition` is built by the caller from ``condition``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ship_model.constants import RHO_SEAWATER_KG_M3
from ship_model.errors import ConfigError
from ship_model.ranges import Interval, interval

__all__ = [
    "MIN_HEEL_RANGE_DEG",
    "WATER_DENSITY_RANGE",
    "check_increasing",
    "parse_ship_dict",
]

logger = logging.getLogger(__name__)

#: The cross curves must reach at least this heel (deg) so the GZ curve covers the range that
#: matters for static and dynamic heel (the IMO criteria use 0..40 deg and the area to 40 deg).
MIN_HEEL_RANGE_DEG: float = 60.0

#: Largest heel a cross-curve table may hold (deg); the heeling lever M*cos(phi) needs phi < 90.
MAX_HEEL_RANGE_DEG: float = 90.0

#: |KN| at heel 0 above this (m) is an error in the table (KN(0) is 0 by definition).
KN_ZERO_TOL_M: float = 1e-3

T_TO_KG: float = 1000.0

#: Densities of the water a ship may float in (kg/m^3): fresh to salt water.
WATER_DENSITY_RANGE: Interval = interval("[990, 1050]", "kg/m^3")

# key -> (kind, required); kinds: "str", "bool", "float", "array", "matrix", "choice:a|b"
_SCHEMA: dict[str, dict[str, tuple[str, bool]]] = {
    "ship": {
        "name": ("str", True),
        "synthetic": ("bool", False),
        "description": ("str", False),
        "generated_by": ("str", False),
        "length_m": ("float", True),
        "breadth_m": ("float", True),
        "depth_m": ("float", True),
        "water_density_kg_m3": ("float", False),
        "kn_trim": ("choice:held|free", False),
    },
    "condition": {
        "displacement_t": ("float", True),
        "kg_m": ("float", True),
        "free_surface_moment_t_m": ("float", False),
        "tcg_m": ("float", False),
        "lcg_m": ("float", False),
    },
    "hydrostatics": {
        "draft_m": ("array", True),
        "displacement_t": ("array", True),
        "kb_m": ("array", True),
        "km_m": ("array", True),
        "waterplane_area_m2": ("array", False),
        "tpc_t_cm": ("array", False),
        "lcb_m": ("array", False),
        "lcf_m": ("array", False),
        "kml_m": ("array", False),
    },
    "cross_curves": {
        "heel_deg": ("array", True),
        "displacement_t": ("array", True),
        "kn_m": ("matrix", True),
    },
}


def _real(key: str, value: Any) -> float:
    """A finite real number (bool is rejected although Python treats it as an int)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key}: expected a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{key}: must be finite, got {value!r}")
    return v


def _array(key: str, value: Any) -> np.ndarray:
    """A 1-D array of finite reals."""
    if not isinstance(value, list | tuple | np.ndarray):
        raise ConfigError(f"{key}: expected an array of numbers, got {type(value).__name__}")
    out = np.empty(len(value))
    for i, item in enumerate(value):
        out[i] = _real(f"{key}[{i}]", item)
    return out


def _matrix(key: str, value: Any) -> np.ndarray:
    """A 2-D array of finite reals (a list of equally long rows)."""
    if not isinstance(value, list | tuple | np.ndarray) or len(value) == 0:
        raise ConfigError(f"{key}: expected an array of rows (arrays of numbers)")
    rows = [_array(f"{key}[{i}]", row) for i, row in enumerate(value)]
    n = len(rows[0])
    for i, row in enumerate(rows):
        if len(row) != n:
            raise ConfigError(f"{key}: row {i} has {len(row)} values, row 0 has {n}")
    return np.vstack(rows)


def check_increasing(key: str, values: np.ndarray, *, unit: str = "") -> None:
    """Raise `ConfigError` naming ``key`` unless ``values`` is strictly increasing.

    The message gives the first offending index and the two values, e.g.
    ``hydrostatics.draft_m: must be strictly increasing (index 3: 5.0 after 5.5)``.
    """
    d = np.diff(values)
    bad = np.flatnonzero(~(d > 0.0))
    if bad.size:
        i = int(bad[0]) + 1
        u = f" {unit}" if unit else ""
        raise ConfigError(
            f"{key}: must be strictly increasing "
            f"(index {i}: {values[i]:g}{u} after {values[i - 1]:g}{u})"
        )


def _check_positive(key: str, values: np.ndarray, *, unit: str = "") -> None:
    bad = np.flatnonzero(~(values > 0.0))
    if bad.size:
        i = int(bad[0])
        u = f" {unit}" if unit else ""
        raise ConfigError(f"{key}: must be > 0 (index {i}: {values[i]:g}{u})")


def _read_table(doc: Mapping[str, Any], table: str) -> dict[str, Any]:
    """Check the table's keys and types; return {key: converted value} (file units)."""
    if table not in doc:
        raise ConfigError(f"[{table}]: missing table (required tables: {', '.join(_SCHEMA)})")
    raw = doc[table]
    if not isinstance(raw, Mapping):
        raise ConfigError(f"[{table}]: expected a table, got {type(raw).__name__}")
    schema = _SCHEMA[table]
    unknown = sorted(set(raw) - set(schema))
    if unknown:
        raise ConfigError(
            f"{table}.{unknown[0]}: unknown key (allowed in [{table}]: {', '.join(schema)})"
        )
    out: dict[str, Any] = {}
    for key, (kind, required) in schema.items():
        name = f"{table}.{key}"
        if key not in raw:
            if required:
                raise ConfigError(f"{name}: missing required key")
            continue
        value = raw[key]
        if kind == "str":
            if not isinstance(value, str):
                raise ConfigError(f"{name}: expected a string, got {type(value).__name__}")
            out[key] = value
        elif kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{name}: expected true or false, got {value!r}")
            out[key] = value
        elif kind.startswith("choice:"):
            choices = kind.split(":", 1)[1].split("|")
            if value not in choices:
                raise ConfigError(f"{name}: {value!r} is not one of {choices}")
            out[key] = value
        elif kind == "float":
            out[key] = _real(name, value)
        elif kind == "array":
            out[key] = _array(name, value)
        else:
            out[key] = _matrix(name, value)
    return out


def parse_ship_dict(doc: Mapping[str, Any]) -> dict[str, Any]:
    """Validate a ship document (the parsed TOML) and convert it to SI.

    Parameters
    ----------
    doc : Mapping
        The TOML document as a dict: tables ``ship``, ``condition``, ``hydrostatics``,
        ``cross_curves`` in the file's units.

    Returns
    -------
    dict
        Keyword arguments for `ship_model.ship.Ship`, except that ``condition`` is a dict
        with the `ship_model.ship.LoadingCondition` fields (SI). Arrays are float64.

    Raises
    ------
    ConfigError
        Naming the table or key and the problem.
    """
    if not isinstance(doc, Mapping):
        raise ConfigError(f"ship document: expected a table (dict), got {type(doc).__name__}")
    unknown = sorted(set(doc) - set(_SCHEMA))
    if unknown:
        raise ConfigError(f"[{unknown[0]}]: unknown table (allowed tables: {', '.join(_SCHEMA)})")
    for table in _SCHEMA:
        if table not in doc:
            raise ConfigError(f"[{table}]: missing table (required tables: {', '.join(_SCHEMA)})")
    ship = _read_table(doc, "ship")
    cond = _read_table(doc, "condition")
    hyd = _read_table(doc, "hydrostatics")
    cc = _read_table(doc, "cross_curves")

    # [ship]
    for key in ("length_m", "breadth_m", "depth_m"):
        if not ship[key] > 0.0:
            raise ConfigError(f"ship.{key}: must be > 0 m, got {ship[key]:g}")
    rho = ship.get("water_density_kg_m3", RHO_SEAWATER_KG_M3)
    WATER_DENSITY_RANGE.check("ship.water_density_kg_m3", rho)

    # [hydrostatics]
    n = len(hyd["draft_m"])
    if n < 2:
        raise ConfigError(f"hydrostatics.draft_m: needs at least 2 rows, got {n}")
    if ("waterplane_area_m2" in hyd) == ("tpc_t_cm" in hyd):
        raise ConfigError(
            "hydrostatics.waterplane_area_m2: give exactly one of waterplane_area_m2 "
            "and tpc_t_cm" + (" (both given)" if "tpc_t_cm" in hyd else " (neither given)")
        )
    for key, arr in hyd.items():
        if len(arr) != n:
            raise ConfigError(
                f"hydrostatics.{key}: has {len(arr)} values, hydrostatics.draft_m has {n}"
            )
    check_increasing("hydrostatics.draft_m", hyd["draft_m"], unit="m")
    _check_positive("hydrostatics.draft_m", hyd["draft_m"], unit="m")
    check_increasing("hydrostatics.displacement_t", hyd["displacement_t"], unit="t")
    _check_positive("hydrostatics.displacement_t", hyd["displacement_t"], unit="t")
    for key in ("kb_m", "km_m", "waterplane_area_m2", "tpc_t_cm", "kml_m"):
        if key in hyd:
            _check_positive(f"hydrostatics.{key}", hyd[key])
    if "waterplane_area_m2" in hyd:
        awp = hyd["waterplane_area_m2"]
    else:
        awp = hyd["tpc_t_cm"] * 1.0e5 / rho  # t/cm -> kg/m = TPC*1e5 = rho*Awp

    # [cross_curves]
    heel_deg = cc["heel_deg"]
    cdisp_t = cc["displacement_t"]
    kn = cc["kn_m"]
    if len(heel_deg) < 4:
        raise ConfigError(f"cross_curves.heel_deg: needs at least 4 angles, got {len(heel_deg)}")
    if heel_deg[0] != 0.0:
        raise ConfigError(f"cross_curves.heel_deg: must start at 0 deg, starts at {heel_deg[0]:g}")
    check_increasing("cross_curves.heel_deg", heel_deg, unit="deg")
    if heel_deg[-1] < MIN_HEEL_RANGE_DEG:
        raise ConfigError(
            f"cross_curves.heel_deg: must reach at least {MIN_HEEL_RANGE_DEG:g} deg, "
            f"ends at {heel_deg[-1]:g}"
        )
    if heel_deg[-1] > MAX_HEEL_RANGE_DEG:
        raise ConfigError(
            f"cross_curves.heel_deg: must not go beyond {MAX_HEEL_RANGE_DEG:g} deg, "
            f"ends at {heel_deg[-1]:g}"
        )
    if len(cdisp_t) < 2:
        raise ConfigError(f"cross_curves.displacement_t: needs at least 2 rows, got {len(cdisp_t)}")
    check_increasing("cross_curves.displacement_t", cdisp_t, unit="t")
    _check_positive("cross_curves.displacement_t", cdisp_t, unit="t")
    if kn.shape != (len(cdisp_t), len(heel_deg)):
        raise ConfigError(
            f"cross_curves.kn_m: shape {kn.shape[0]}x{kn.shape[1]} does not match "
            f"len(cross_curves.displacement_t) x len(cross_curves.heel_deg) = "
            f"{len(cdisp_t)}x{len(heel_deg)}"
        )
    kn0 = np.abs(kn[:, 0])
    if np.any(kn0 > KN_ZERO_TOL_M):
        i = int(np.argmax(kn0))
        raise ConfigError(f"cross_curves.kn_m: KN at heel 0 must be 0, row {i} has {kn[i, 0]:g} m")
    kn = kn.copy()
    kn[:, 0] = 0.0

    # [condition]
    disp_t = cond["displacement_t"]
    lo = max(hyd["displacement_t"][0], cdisp_t[0])
    hi = min(hyd["displacement_t"][-1], cdisp_t[-1])
    if not lo <= disp_t <= hi:
        raise ConfigError(
            f"condition.displacement_t: {disp_t:g} t is outside the range covered by "
            f"hydrostatics.displacement_t and cross_curves.displacement_t [{lo:g}, {hi:g}] t"
        )
    if not cond["kg_m"] > 0.0:
        raise ConfigError(f"condition.kg_m: must be > 0 m, got {cond['kg_m']:g}")
    fsm = cond.get("free_surface_moment_t_m", 0.0)
    if fsm < 0.0:
        raise ConfigError(f"condition.free_surface_moment_t_m: must be >= 0, got {fsm:g} t*m")

    return {
        "name": ship["name"],
        "length_m": ship["length_m"],
        "breadth_m": ship["breadth_m"],
        "depth_m": ship["depth_m"],
        "water_density_kg_m3": rho,
        "synthetic": ship.get("synthetic", False),
        "description": ship.get("description", ""),
        "generated_by": ship.get("generated_by", ""),
        "kn_trim": ship.get("kn_trim", "held"),
        "condition": {
            "displacement_kg": disp_t * T_TO_KG,
            "kg_m": cond["kg_m"],
            "free_surface_moment_kg_m": fsm * T_TO_KG,
            "tcg_m": cond.get("tcg_m", 0.0),
            "lcg_m": cond.get("lcg_m"),
        },
        "hydro_draft_m": hyd["draft_m"],
        "hydro_displacement_kg": hyd["displacement_t"] * T_TO_KG,
        "hydro_kb_m": hyd["kb_m"],
        "hydro_km_m": hyd["km_m"],
        "hydro_waterplane_area_m2": awp,
        "hydro_lcb_m": hyd.get("lcb_m"),
        "hydro_lcf_m": hyd.get("lcf_m"),
        "hydro_kml_m": hyd.get("kml_m"),
        "cross_heel_rad": np.deg2rad(heel_deg),
        "cross_displacement_kg": cdisp_t * T_TO_KG,
        "cross_kn_m": kn,
    }
