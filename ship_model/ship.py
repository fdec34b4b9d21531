"""Ship data, loading conditions and transverse stability (GZ, static/dynamic heel, periods).

A `Ship` is the ship's tables (hydrostatics against draft, KN cross curves against displacement
and heel, SI) plus one `LoadingCondition`. Everything follows the sign convention of
`ship_model` (positive heel lifts port; a weight ``m*g`` at ``y`` gives the moment ``-m*g*y``;
static equilibrium ``Delta*g*GZ(phi) = M*cos(phi)``).

Interpolation
-------------
* Hydrostatics (draft, KB, KM, waterplane area, LCB, LCF, KML) are interpolated against
  displacement with PCHIP (monotone, no overshoot between table rows; C1).
* KN is interpolated in displacement at each tabulated heel with PCHIP, at the condition's
  displacement.
* GZ at the tabulated heels, ``GZ_i = KN_i - KG_fluid*sin(phi_i)``, is extended oddly to
  ``-phi_max..phi_max`` and interpolated with a not-a-knot cubic spline (C2). The spline of odd
  data is odd; it is evaluated as ``sign(phi)*S(|phi|)`` so oddness holds to the last bit.
  **Beyond the table's heel range** (``|phi| > phi_max``) GZ is extrapolated linearly with the
  spline's end slope (C1 at ``phi_max``). Static and dynamic heel are only searched inside the
  table's range; the extrapolation only keeps `Ship.gz_m` defined for simulations that overshoot.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import logging
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicSpline, PchipInterpolator, PPoly
from scipy.optimize import brentq

from ship_model.constants import G_M_S2, RHO_SEAWATER_KG_M3
from ship_model.deck import deck_elevation_m as _deck_elevation_m
from ship_model.errors import ConfigError, require_finite, require_range
from ship_model.ranges import RangeTable, check_fields, interval
from ship_model.shipfile import (
    MAX_HEEL_RANGE_DEG,
    MIN_HEEL_RANGE_DEG,
    WATER_DENSITY_RANGE,
    check_increasing,
    parse_ship_dict,
)

__all__ = ["LoadingCondition", "Ship", "load_ship", "ship_from_dict"]

logger = logging.getLogger(__name__)

#: Heel steps (rad) of the scan that brackets static and dynamic heel roots before `brentq`.
_SCAN_STEP_RAD: float = math.radians(0.05)

#: The static-heel search stops short of 90 deg, where the heeling lever M*cos(phi) vanishes.
_STATIC_HEEL_LIMIT_RAD: float = math.radians(89.9)


@dataclass(frozen=True)
class LoadingCondition:
    """One loading condition: the ship's mass and the position of its centre of gravity.

    Parameters
    ----------
    displacement_kg : float
        Displacement Delta (kg), > 0.
    kg_m : float
        Vertical centre of gravity above the keel, solid (m), > 0.
    free_surface_moment_kg_m : float
        Free-surface moment of the slack tanks, sum of rho_i*i_i (kg*m), >= 0. In a ship file it is
        ``free_surface_moment_t_m`` (t*m) times 1000.
    tcg_m : float
        Transverse centre of gravity (m), + to port.
    lcg_m : float or None
        Longitudinal centre of gravity from the AP (m); None if unknown (a `Ship` fills it with
        the LCB at the displacement when its tables have an LCB column).
    """

    displacement_kg: float
    kg_m: float
    free_surface_moment_kg_m: float = 0.0
    tcg_m: float = 0.0
    lcg_m: float | None = None

    _RANGES: ClassVar[RangeTable] = {
        "displacement_kg": interval("(0, inf)", "kg"),
        "kg_m": interval("(0, inf)", "m"),
        "free_surface_moment_kg_m": interval("[0, inf)"),
        "tcg_m": interval("(-inf, inf)"),
        "lcg_m": interval("(-inf, inf)"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "", self._RANGES)

    @property
    def kg_fluid_m(self) -> float:
        """KG corrected for free surface, ``KG + FSM/Delta`` (m)."""
        return self.kg_m + self.free_surface_moment_kg_m / self.displacement_kg

    def add_mass(self, mass_kg: float, x_m: float, y_m: float, z_m: float) -> LoadingCondition:
        """The condition after adding ``mass_kg`` at ``(x_m, y_m, z_m)`` (negative removes).

        Displacement, KG, TCG and LCG follow by moments; the free-surface moment is unchanged.
        An unknown LCG stays unknown.

        Parameters
        ----------
        mass_kg : float
            Added mass (kg); negative removes that mass from that position.
        x_m, y_m, z_m : float
            Position of the mass's centre of gravity: from the AP, + to port, above the keel (m).

        Raises
        ------
        ConfigError
            If the displacement would become <= 0, or the inputs are not finite.
        """
        m = require_finite("mass_kg", mass_kg)
        x = require_finite("x_m", x_m)
        y = require_finite("y_m", y_m)
        z = require_finite("z_m", z_m)
        d0 = self.displacement_kg
        d1 = d0 + m
        if not d1 > 0.0:
            raise ConfigError(
                f"mass_kg: removing {-m:g} kg from a displacement of {d0:g} kg leaves "
                f"{d1:g} kg <= 0"
            )
        lcg = None if self.lcg_m is None else (d0 * self.lcg_m + m * x) / d1
        return dataclasses.replace(
            self,
            displacement_kg=d1,
            kg_m=(d0 * self.kg_m + m * z) / d1,
            tcg_m=(d0 * self.tcg_m + m * y) / d1,
            lcg_m=lcg,
        )


def _readonly(name: str, value: ArrayLike, ndim: int = 1) -> np.ndarray:
    """A read-only float64 copy (shared, not copied, if it already is one, as after replace)."""
    if (
        isinstance(value, np.ndarray)
        and value.dtype == np.float64
        and not value.flags.writeable
        and value.ndim == ndim
        and np.all(np.isfinite(value))
    ):
        return value
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected an array of numbers: {exc}") from exc
    if a.ndim != ndim:
        raise ConfigError(f"{name}: expected a {ndim}-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name}: must be finite")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, kw_only=True, eq=False)
class Ship:
    """The ship's tables plus one loading condition, and the stability computed from them.

    Build it with `load_ship` (a TOML file or a bundled name) or `ship_from_dict` /
    `Ship.from_dict` (the same document as a dict). Direct construction takes SI arrays and
    runs the same checks (naming the field instead of the file key).

    Parameters
    ----------
    name : str
        Ship's name.
    length_m, breadth_m, depth_m : float
        Length between perpendiculars, moulded breadth, moulded depth (m), > 0.
    water_density_kg_m3 : float
        Density of the water the ship floats in (kg/m^3), in [990, 1050].
    condition : LoadingCondition
        The loading condition; its displacement must lie inside both tables.
    hydro_draft_m, hydro_displacement_kg, hydro_kb_m, hydro_km_m, hydro_waterplane_area_m2 :
        ndarray, shape (n,)
        Hydrostatic table rows (draft strictly increasing, displacement strictly increasing).
    hydro_lcb_m, hydro_lcf_m, hydro_kml_m : ndarray, shape (n,), or None
        Optional hydrostatic columns (LCB and LCF from the AP, longitudinal KM).
    cross_heel_rad : ndarray, shape (h,)
        Heels of the cross curves (rad), from 0, strictly increasing, reaching 60 deg.
    cross_displacement_kg : ndarray, shape (r,)
        Displacements of the cross-curve rows (kg), strictly increasing.
    cross_kn_m : ndarray, shape (r, h)
        KN (m); column 0 (heel 0) is 0.
    synthetic, description, generated_by, kn_trim :
        File metadata (tables computed rather than from a booklet; free text; the script that
        made the file; whether KN was computed with trim held or free).

    Raises
    ------
    ConfigError
        On any malformed table, a condition outside the tables, or a fluid GM <= 0.
    """

    name: str
    length_m: float
    breadth_m: float
    depth_m: float
    water_density_kg_m3: float = RHO_SEAWATER_KG_M3
    condition: LoadingCondition
    hydro_draft_m: np.ndarray
    hydro_displacement_kg: np.ndarray
    hydro_kb_m: np.ndarray
    hydro_km_m: np.ndarray
    hydro_waterplane_area_m2: np.ndarray
    cross_heel_rad: np.ndarray
    cross_displacement_kg: np.ndarray
    cross_kn_m: np.ndarray
    hydro_lcb_m: np.ndarray | None = None
    hydro_lcf_m: np.ndarray | None = None
    hydro_kml_m: np.ndarray | None = None
    synthetic: bool = False
    description: str = ""
    generated_by: str = ""
    kn_trim: str = "held"
    _hydro: dict[str, PchipInterpolator] = field(init=False, repr=False)
    _kn_interp: PchipInterpolator = field(init=False, repr=False)
    _kn_spline: CubicSpline = field(init=False, repr=False)
    _gz_spline: CubicSpline = field(init=False, repr=False)
    _ld_spline: PPoly = field(init=False, repr=False)

    _RANGES: ClassVar[RangeTable] = {
        "length_m": interval("(0, inf)", "m"),
        "breadth_m": interval("(0, inf)", "m"),
        "depth_m": interval("(0, inf)", "m"),
        "water_density_kg_m3": WATER_DENSITY_RANGE,
    }

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"name: expected a non-empty string, got {self.name!r}")
        check_fields(self, "", self._RANGES)
        if not isinstance(self.condition, LoadingCondition):
            raise ConfigError(
                f"condition: expected a LoadingCondition, got {type(self.condition).__name__}"
            )
        if self.kn_trim not in ("held", "free"):
            raise ConfigError(f"kn_trim: {self.kn_trim!r} is not one of ['held', 'free']")
        set_ = object.__setattr__

        # hydrostatics
        cols = ["hydro_draft_m", "hydro_displacement_kg", "hydro_kb_m", "hydro_km_m"]
        cols += ["hydro_waterplane_area_m2", "hydro_lcb_m", "hydro_lcf_m", "hydro_kml_m"]
        n = None
        for key in cols:
            v = getattr(self, key)
            if v is None and key in ("hydro_lcb_m", "hydro_lcf_m", "hydro_kml_m"):
                continue
            a = _readonly(key, v)
            set_(self, key, a)
            if n is None:
                n = a.shape[0]
                if n < 2:
                    raise ConfigError(f"{key}: needs at least 2 rows, got {n}")
            elif a.shape[0] != n:
                raise ConfigError(f"{key}: has {a.shape[0]} values, hydro_draft_m has {n}")
        check_increasing("hydro_draft_m", self.hydro_draft_m, unit="m")
        check_increasing("hydro_displacement_kg", self.hydro_displacement_kg, unit="kg")
        for key in ("hydro_draft_m", "hydro_displacement_kg", "hydro_km_m"):
            if not np.all(getattr(self, key) > 0.0):
                raise ConfigError(f"{key}: must be > 0")
        if not np.all(self.hydro_waterplane_area_m2 > 0.0):
            raise ConfigError("hydro_waterplane_area_m2: must be > 0")
        disp = self.hydro_displacement_kg
        hydro = {
            key.removeprefix("hydro_"): PchipInterpolator(disp, getattr(self, key))
            for key in cols[:1] + cols[2:]
            if getattr(self, key) is not None
        }
        set_(self, "_hydro", hydro)

        # cross curves
        heel = _readonly("cross_heel_rad", self.cross_heel_rad)
        cdisp = _readonly("cross_displacement_kg", self.cross_displacement_kg)
        kn = _readonly("cross_kn_m", self.cross_kn_m, ndim=2)
        set_(self, "cross_heel_rad", heel)
        set_(self, "cross_displacement_kg", cdisp)
        set_(self, "cross_kn_m", kn)
        if heel.shape[0] < 4:
            raise ConfigError(f"cross_heel_rad: needs at least 4 angles, got {heel.shape[0]}")
        if heel[0] != 0.0:
            raise ConfigError(f"cross_heel_rad: must start at 0, starts at {heel[0]:g} rad")
        check_increasing("cross_heel_rad", heel, unit="rad")
        if heel[-1] < math.radians(MIN_HEEL_RANGE_DEG) - 1e-12:
            raise ConfigError(
                f"cross_heel_rad: must reach at least {MIN_HEEL_RANGE_DEG:g} deg, "
                f"ends at {math.degrees(heel[-1]):g} deg"
            )
        if heel[-1] > math.radians(MAX_HEEL_RANGE_DEG) + 1e-12:
            raise ConfigError(
                f"cross_heel_rad: must not go beyond {MAX_HEEL_RANGE_DEG:g} deg, "
                f"ends at {math.degrees(heel[-1]):g} deg"
            )
        if cdisp.shape[0] < 2:
            raise ConfigError(f"cross_displacement_kg: needs at least 2 rows, got {cdisp.shape[0]}")
        check_increasing("cross_displacement_kg", cdisp, unit="kg")
        if kn.shape != (cdisp.shape[0], heel.shape[0]):
            raise ConfigError(
                f"cross_kn_m: shape {kn.shape} does not match "
                f"(len(cross_displacement_kg), len(cross_heel_rad)) = "
                f"({cdisp.shape[0]}, {heel.shape[0]})"
            )
        if np.any(kn[:, 0] != 0.0):
            raise ConfigError("cross_kn_m: KN at heel 0 (column 0) must be 0")
        set_(self, "_kn_interp", PchipInterpolator(cdisp, kn, axis=0))

        # condition inside the tables
        c = self.condition
        lo = max(disp[0], cdisp[0])
        hi = min(disp[-1], cdisp[-1])
        if not lo <= c.displacement_kg <= hi:
            raise ConfigError(
                f"condition.displacement_kg: {c.displacement_kg:g} kg is outside the range "
                f"covered by the hydrostatic and cross-curve tables [{lo:g}, {hi:g}] kg"
            )
        if c.lcg_m is None and "lcb_m" in hydro:
            c = dataclasses.replace(c, lcg_m=float(hydro["lcb_m"](c.displacement_kg)))
            set_(self, "condition", c)

        gm = self.km_m - c.kg_fluid_m
        if not gm > 0.0:
            raise ConfigError(
                f"condition.kg_m: fluid GM is {gm:.3g} m <= 0: the ship is unstable upright "
                "and would lie at an angle of loll; lower the centre of gravity or reduce the "
                f"free-surface moment (KG {c.kg_m:.3f} m + free-surface correction "
                f"{c.kg_fluid_m - c.kg_m:.3f} m = KG_fluid {c.kg_fluid_m:.3f} m, "
                f"KM {self.km_m:.3f} m at {c.displacement_kg:.6g} kg)"
            )

        kn_row = self._kn_interp(c.displacement_kg)
        kn_row[0] = 0.0
        set_(self, "_kn_spline", _odd_spline(heel, kn_row))
        gz_spline = _odd_spline(heel, kn_row - c.kg_fluid_m * np.sin(heel))
        set_(self, "_gz_spline", gz_spline)
        # antiderivative of the positive half from 0 (A(0) = 0 exactly: no cancellation at
        # small heels, where ld ~ GM*phi^2/2 is tiny)
        i0 = int(np.searchsorted(gz_spline.x, 0.0))
        half = PPoly(gz_spline.c[:, i0:], gz_spline.x[i0:], extrapolate=False)
        set_(self, "_ld_spline", half.antiderivative())

    def __repr__(self) -> str:  # the tables would drown the condition
        c = self.condition
        return (
            f"Ship(name={self.name!r}, displacement_kg={c.displacement_kg:.6g}, "
            f"draft_m={self.draft_m:.4f}, kg_m={c.kg_m:.4f}, kg_fluid_m={c.kg_fluid_m:.4f}, "
            f"tcg_m={c.tcg_m:.4g}, gm_m={self.gm_m:.4f}, "
            f"heel_limit_deg={math.degrees(self.heel_limit_rad):.3g})"
        )

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> Ship:
        """Build a ship from a ship document (the parsed TOML, file units); see `ship_from_dict`."""
        return ship_from_dict(doc)

    def with_condition(self, condition: LoadingCondition) -> Ship:
        """The same tables with another loading condition (all checks re-run)."""
        return dataclasses.replace(self, condition=condition)

    def add_mass(self, mass_kg: float, x_m: float, y_m: float, z_m: float) -> Ship:
        """The ship after adding ``mass_kg`` at ``(x_m, y_m, z_m)`` (`LoadingCondition.add_mass`).

        The new draft, KM, GZ follow from the tables at the new displacement.

        Raises
        ------
        ConfigError
            If the new displacement is <= 0 or outside the tables, or the new fluid GM <= 0.
        """
        return self.with_condition(self.condition.add_mass(mass_kg, x_m, y_m, z_m))

    # ------------------------------------------------------------------ hydrostatics
    def _h(self, key: str) -> float:
        return float(self._hydro[key](self.condition.displacement_kg))

    @property
    def displacement_kg(self) -> float:
        """Displacement Delta (kg) of the condition."""
        return self.condition.displacement_kg

    @property
    def draft_m(self) -> float:
        """Mean draft T (m) at the condition's displacement (from the hydrostatic table)."""
        return self._h("draft_m")

    @property
    def kb_m(self) -> float:
        """Centre of buoyancy above the keel, KB (m)."""
        return self._h("kb_m")

    @property
    def km_m(self) -> float:
        """Transverse metacentre above the keel, KM (m)."""
        return self._h("km_m")

    @property
    def waterplane_area_m2(self) -> float:
        """Waterplane area Awp (m^2)."""
        return self._h("waterplane_area_m2")

    @property
    def tpc_kg_m(self) -> float:
        """Mass per metre of parallel immersion, ``rho*Awp`` (kg/m)."""
        return self.water_density_kg_m3 * self.waterplane_area_m2

    @property
    def lcf_m(self) -> float:
        """Centre of flotation from the AP (m); ``length_m/2`` when the table has no LCF."""
        return self._h("lcf_m") if "lcf_m" in self._hydro else 0.5 * self.length_m

    @property
    def lcb_m(self) -> float | None:
        """Centre of buoyancy from the AP (m), or None when the table has no LCB."""
        return self._h("lcb_m") if "lcb_m" in self._hydro else None

    @property
    def kml_m(self) -> float | None:
        """Longitudinal metacentre above the keel (m), or None when the table has no KML."""
        return self._h("kml_m") if "kml_m" in self._hydro else None

    @property
    def bml_m(self) -> float | None:
        """Longitudinal metacentric radius ``BML = KML - KB`` (m), or None without KML."""
        kml = self.kml_m
        return None if kml is None else kml - self.kb_m

    @property
    def gml_m(self) -> float | None:
        """Longitudinal metacentric height ``GML = KML - KG`` (m), or None without KML.

        Solid KG: the condition's free-surface moment is the transverse one and its
        longitudinal counterpart is not in the ship data (on B-354 the transverse correction,
        0.17 m, is 0.07 % of GML = 240 m).
        """
        kml = self.kml_m
        return None if kml is None else kml - self.condition.kg_m

    def _require_gml(self, what: str) -> float:
        gml = self.gml_m
        if gml is None:
            raise ConfigError(
                f"hydrostatics.kml_m: {what} needs the longitudinal metacentre; the ship "
                f"{self.name!r} has no kml_m column"
            )
        return gml

    @property
    def mct_kg_m_per_cm(self) -> float:
        """Moment to change trim by 1 cm over the length, ``Delta*GML/(100*L)`` (kg*m/cm).

        A booklet's MCT in t*m/cm is this over 1000. A moment ``w*d`` (kg*m) trims the ship by
        ``w*d/MCT`` cm between the perpendiculars.

        Raises
        ------
        ConfigError
            If the ship has no KML column.
        """
        gml = self._require_gml("MCT")
        return self.displacement_kg * gml / (100.0 * self.length_m)

    @property
    def pitch_stiffness_n_m_rad(self) -> float:
        """Hydrostatic pitch stiffness about the LCF, ``Delta*g*GML`` (N*m/rad).

        Raises
        ------
        ConfigError
            If the ship has no KML column.
        """
        return self.displacement_kg * G_M_S2 * self._require_gml("the pitch stiffness")

    @property
    def heave_stiffness_n_m(self) -> float:
        """Hydrostatic heave stiffness ``rho*g*Awp`` (N/m)."""
        return self.tpc_kg_m * G_M_S2

    @property
    def static_trim_rad(self) -> float:
        """Static trim of the condition (rad, + bow down), ``atan((LCG - LCB)/GML)``.

        The ship trims about the LCF until the centre of buoyancy lies under G; with level-keel
        tables this is the first-order (small-trim) result, ``Delta*(LCG - LCB)/MCT`` cm over
        the length. Zero when the LCG is unknown or the tables have no LCB (nothing to trim
        against).

        Raises
        ------
        ConfigError
            If the ship has an LCB but no KML column.
        """
        lcg, lcb = self.condition.lcg_m, self.lcb_m
        if lcg is None or lcb is None:
            return 0.0
        return math.atan2(lcg - lcb, self._require_gml("the static trim"))

    def draft_at_m(self, x_m: ArrayLike) -> np.ndarray:
        """Draft (m) at ``x_m`` from the AP with the condition's static trim.

        ``T(x) = T_mean + (x - LCF)*tan(trim)``: the mean draft of the level-keel table is the
        draft at the LCF (trimming about the LCF keeps the displacement, to first order).
        """
        x = np.asarray(x_m, dtype=float)
        if not np.all(np.isfinite(x)):
            raise ConfigError("x_m: must be finite")
        return self.draft_m + (x - self.lcf_m) * math.tan(self.static_trim_rad)

    def sinkage_m(self, added_mass_kg: float) -> float:
        """Parallel sinkage (m) for a mass added (negative: removed): ``m/(rho*Awp)``.

        A first-order estimate with the waterplane area at the current draft.
        """
        return require_finite("added_mass_kg", added_mass_kg) / self.tpc_kg_m

    # ------------------------------------------------------------------ stability
    @property
    def gm_m(self) -> float:
        """Fluid metacentric height ``GM = KM(Delta) - KG_fluid`` (m), from the hydrostatic table.

        In theory ``GM = dGZ/dphi`` at 0; the slope of the spline through the cross curves
        (`gm_cross_curves_m`) agrees with it to within the tables' consistency and the spline's
        accuracy over the first heel step (second order in the step: GZ'''(0) is not zero).
        The hydrostatic value is the one a stability booklet states and is used for periods.
        """
        return self.km_m - self.condition.kg_fluid_m

    @property
    def gm_cross_curves_m(self) -> float:
        """``dGZ/dphi`` at 0 from the GZ spline through the cross curves (m/rad)."""
        return float(self._gz_spline(0.0, 1))

    @property
    def heeling_moment_n_m(self) -> float:
        """The condition's own heeling moment from its TCG, ``-Delta*g*tcg`` (N*m)."""
        return 0.0 - self.displacement_kg * G_M_S2 * self.condition.tcg_m  # no -0.0

    @property
    def heel_limit_rad(self) -> float:
        """Largest tabulated heel (rad); GZ is extrapolated linearly beyond it."""
        return float(self.cross_heel_rad[-1])

    @property
    def gz_spline(self) -> CubicSpline:
        """The C2 cubic spline of GZ (m) over the odd-extended heel grid ``-max..max`` (rad).

        Its breakpoints ``.x`` and coefficients ``.c`` are what a symbolic (CasADi) GZ should
        reproduce; beyond ``heel_limit_rad`` `gz_m` extrapolates linearly.
        """
        return self._gz_spline

    def kn_m(self, heel_rad: ArrayLike) -> np.ndarray:
        """KN (m) at the condition's displacement, odd in heel, vectorised.

        Cubic spline (C2) over the odd-extended heel grid; linear beyond the table's range.
        """
        return _odd_eval(self._kn_spline, self.heel_limit_rad, _heel_array(heel_rad))

    def gz_m(self, heel_rad: ArrayLike) -> np.ndarray:
        """Righting lever ``GZ = KN - KG_fluid*sin(phi)`` (m), smooth (C2), odd, vectorised.

        Parameters
        ----------
        heel_rad : float or array_like
            Heel (rad), any shape.

        Returns
        -------
        ndarray
            GZ (m), the shape of ``heel_rad``. Beyond the table's heel range: linear extension.
        """
        return _odd_eval(self._gz_spline, self.heel_limit_rad, _heel_array(heel_rad))

    def gz_slope_m_per_rad(self, heel_rad: ArrayLike) -> np.ndarray:
        """``dGZ/dphi`` (m/rad), even in heel, vectorised (linearised stiffness / (Delta*g))."""
        return _odd_eval(self._gz_spline, self.heel_limit_rad, _heel_array(heel_rad), nu=1)

    def righting_moment_n_m(self, heel_rad: ArrayLike) -> np.ndarray:
        """``Delta*g*GZ(phi)`` (N*m); the restoring moment on the ship is its negative."""
        return self.displacement_kg * G_M_S2 * self.gz_m(heel_rad)

    def dynamic_stability_m_rad(self, heel_rad: ArrayLike) -> np.ndarray:
        """Dynamical stability lever (paper eq. 1), ``integral_0^phi GZ dphi`` (m*rad).

        The exact integral of the GZ spline (and of its linear extension beyond the table's
        range); even in heel.
        """
        phi = _heel_array(heel_rad)
        a = np.abs(phi)
        hmax = self.heel_limit_rad
        sp, ld = self._gz_spline, self._ld_spline
        inside = ld(np.minimum(a, hmax))
        d = np.maximum(a - hmax, 0.0)
        g_end, s_end = float(sp(hmax)), float(sp(hmax, 1))
        return inside + g_end * d + 0.5 * s_end * d * d

    def _static_heel_total(self, total_moment_n_m: float) -> float:
        """Static heel for the total moment (own + external) on the stable branch."""
        mt = float(total_moment_n_m)
        if mt == 0.0:
            return 0.0
        sign = 1.0 if mt > 0.0 else -1.0
        m = abs(mt)
        wg = self.displacement_kg * G_M_S2
        lim = min(self.heel_limit_rad, _STATIC_HEEL_LIMIT_RAD)
        grid = np.linspace(0.0, lim, max(int(lim / _SCAN_STEP_RAD), 16) + 1)
        f = wg * self.gz_m(grid) - m * np.cos(grid)
        idx = np.flatnonzero(f >= 0.0)
        if idx.size == 0:
            ratio = wg * self.gz_m(grid) / np.cos(grid)
            i_gz = int(np.argmax(self.gz_m(grid)))
            raise ConfigError(
                f"moment_n_m: the total heeling moment {mt:.4g} N*m "
                f"(own {self.heeling_moment_n_m:.4g} N*m) exceeds the largest moment the ship "
                "holds statically within its GZ "
                f"curve (0..{math.degrees(lim):.3g} deg), {np.max(ratio):.4g} N*m (max of "
                f"Delta*g*GZ/cos(phi); maximum righting moment Delta*g*GZmax = "
                f"{wg * self.gz_m(grid[i_gz]):.4g} N*m at {math.degrees(grid[i_gz]):.3g} deg): "
                "the ship would capsize"
            )
        i = int(idx[0])

        def fun(p: float) -> float:
            return float(wg * self.gz_m(p) - m * math.cos(p))

        if f[i] == 0.0:
            return sign * float(grid[i])
        # absolute tolerance scaled by the small-angle estimate, so tiny moments keep their
        # relative precision and brentq converges in a few steps
        slope0 = max(float(self._gz_spline(0.0, 1)), 1e-6)
        xtol = max(1e-12 * m / (wg * slope0), 1e-300)
        root = brentq(fun, float(grid[i - 1]), float(grid[i]), xtol=xtol, rtol=1e-14, maxiter=200)
        return sign * float(root)

    def static_heel_rad(self, moment_n_m: float = 0.0) -> float:
        """Static heel (rad) under ``moment_n_m`` plus the condition's own moment.

        Solves ``Delta*g*GZ(phi) = (M + M_own)*cos(phi)`` on the stable branch: the first root
        from upright towards the sign of the total moment (bracketed on a 0.05 deg scan, then
        `scipy.optimize.brentq`).

        Parameters
        ----------
        moment_n_m : float
            External heeling moment (N*m), sign convention of `ship_model` (a weight at +y
            gives a negative moment).

        Raises
        ------
        ConfigError
            If the total moment exceeds what the GZ curve can hold within its range (the ship
            would capsize); the message names the moment and the maximum.
        """
        m = require_finite("moment_n_m", moment_n_m)
        return self._static_heel_total(m + self.heeling_moment_n_m)

    def dynamic_heel_rad(self, moment_n_m: float) -> float:
        """Dynamic heel (rad) under a moment applied suddenly (paper Fig. 5).

        The ship starts at rest at the static heel ``phi0`` under its own moment; the moment
        ``M`` is then applied suddenly and held. The heel ``phi_d`` is the first extreme of the
        motion without damping: the first angle beyond the new static heel, towards the sign of
        ``M``, where the work of the heeling moment equals the energy taken by the righting
        moment,

            (M + M_own)*(sin(phi_d) - sin(phi0)) = Delta*g*(l_d(phi_d) - l_d(phi0)),

        i.e. the areas of (heeling lever ``(M+M_own)*cos(phi)/(Delta*g)``) minus (GZ) vanish.
        For small moments on a linear GZ, ``phi_d - phi0 ~ 2*(phi_s - phi0)``.

        Raises
        ------
        ConfigError
            If the static heel does not exist, or the areas do not balance before the end of
            the GZ curve's range (the ship would capsize dynamically).
        """
        m = require_finite("moment_n_m", moment_n_m)
        own = self.heeling_moment_n_m
        phi0 = self._static_heel_total(own)
        if m == 0.0:
            return phi0
        mt = m + own
        phis = self._static_heel_total(mt)
        sign = 1.0 if m > 0.0 else -1.0
        end = sign * self.heel_limit_rad
        wg = self.displacement_kg * G_M_S2
        ld0 = float(self.dynamic_stability_m_rad(phi0))
        s0 = math.sin(phi0)

        def work(p: np.ndarray | float) -> np.ndarray:
            return mt * (np.sin(p) - s0) - wg * (self.dynamic_stability_m_rad(p) - ld0)

        npts = max(int(abs(end - phis) / _SCAN_STEP_RAD), 16) + 1
        grid = np.linspace(phis, end, npts)
        w = work(grid)
        if not w[0] > 0.0:
            # moments so small that the energy surplus at the static heel rounds to <= 0:
            # the linear-GZ limit is exact to the precision available
            logger.debug("dynamic_heel_rad: moment %g N*m below resolution; linear limit", m)
            return float(phi0 + 2.0 * (phis - phi0))
        idx = np.flatnonzero(w <= 0.0)
        if idx.size == 0:
            raise ConfigError(
                f"moment_n_m: a sudden heeling moment of {m:.4g} N*m (own {own:.4g} N*m) "
                "leaves the ship with a surplus of heeling energy "
                f"{float(w[-1]):.4g} J at the end of the GZ curve "
                f"({math.degrees(end):.3g} deg): no dynamic heel angle, the ship would capsize"
            )
        i = int(idx[0])
        if w[i] == 0.0:
            return float(grid[i])
        return float(
            brentq(
                lambda p: float(work(p)),
                float(grid[i - 1]),
                float(grid[i]),
                xtol=max(1e-12 * abs(phis - phi0), 1e-300),
                rtol=1e-14,
                maxiter=200,
            )
        )

    # ------------------------------------------------------------------ periods
    def roll_period_s(self, gyration_radius_m: float) -> float:
        """Natural roll period (s), paper eq. 2: ``2*pi*f/sqrt(g*GM)``.

        Parameters
        ----------
        gyration_radius_m : float
            Transverse gyration radius f (m), including added inertia, > 0.
        """
        f = require_range("gyration_radius_m", gyration_radius_m, 0.0, None, low_inclusive=False)
        return 2.0 * math.pi * f / math.sqrt(G_M_S2 * self.gm_m)

    @property
    def imo_gyration_coefficient(self) -> float:
        """IMO coefficient (eq. 4) ``c = 0.373 + 0.023*B/d - 0.043*L/100``, d the mean draft."""
        return 0.373 + 0.023 * self.breadth_m / self.draft_m - 0.043 * self.length_m / 100.0

    @property
    def imo_gyration_radius_m(self) -> float:
        """IMO roll gyration radius ``c*B`` (m) (eq. 4; includes added inertia)."""
        return self.imo_gyration_coefficient * self.breadth_m

    def roll_period_imo_s(self) -> float:
        """IMO roll period (s), paper eq. 3: ``2*c*B/sqrt(GM)``.

        Eq. 3 is eq. 2 with ``2*pi/sqrt(g) = 2.006`` rounded to 2, so it is 0.3 % shorter than
        ``roll_period_s(imo_gyration_radius_m)``.
        """
        return 2.0 * self.imo_gyration_radius_m / math.sqrt(self.gm_m)

    # ------------------------------------------------------------------ deck
    def deck_elevation_m(
        self,
        points_m: ArrayLike,
        heel_rad: ArrayLike,
        *,
        water_level_m: ArrayLike = 0.0,
        trim_rad: ArrayLike = 0.0,
        sinkage_m: ArrayLike = 0.0,
    ) -> np.ndarray:
        """Heights above the gantry base of ship-fixed points; see `ship_model.deck`.

        The ship rotates about its waterplane point ``(lcf_m, 0, draft_m)``:
        ``R = R_y(trim) @ R_x(heel)`` (heel first in ship axes, then trim), so

            z = water_level - sinkage - (x - lcf)*sin(trim)
                + cos(trim)*((z_p - T)*cos(heel) + y*sin(heel)).

        Parameters
        ----------
        points_m : array_like, shape (3,) or (n, 3)
            Ship-fixed ``(x, y, z)``: from the AP, + to port, above the keel (m).
        heel_rad : float or array_like, shape (t,)
            Heel (rad), positive lifts port.
        water_level_m : float or array_like, shape (t,)
            Water surface above the gantry base (m), usually negative.
        trim_rad : float or array_like, shape (t,)
            Trim about +y through the LCF (rad), positive bow down.
        sinkage_m : float or array_like, shape (t,)
            Parallel sinkage beyond the condition's draft (m), positive deeper.

        Returns
        -------
        ndarray
            Shape ``(t, n)``, squeezed: no ``t`` axis for scalar series, no ``n`` axis for a
            (3,) point.
        """
        return _deck_elevation_m(
            points_m,
            heel_rad,
            draft_m=self.draft_m,
            water_level_m=water_level_m,
            trim_rad=trim_rad,
            sinkage_m=sinkage_m,
            lcf_m=self.lcf_m,
        )


def _heel_array(heel_rad: ArrayLike) -> np.ndarray:
    try:
        phi = np.asarray(heel_rad, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"heel_rad: expected numbers: {exc}") from exc
    if not np.all(np.isfinite(phi)):
        raise ConfigError("heel_rad: must be finite")
    return phi


def _odd_spline(heel: np.ndarray, values: np.ndarray) -> CubicSpline:
    """Not-a-knot cubic spline of odd data over ``-heel[-1]..heel[-1]``."""
    x = np.concatenate([-heel[:0:-1], heel])
    y = np.concatenate([-values[:0:-1], values])
    return CubicSpline(x, y, bc_type="not-a-knot", extrapolate=False)


def _odd_eval(spline: CubicSpline, hmax: float, phi: np.ndarray, nu: int = 0) -> np.ndarray:
    """Evaluate an odd spline as ``sign*S(|phi|)`` with linear extension beyond ``hmax``.

    ``nu = 1`` gives the (even) derivative.
    """
    a = np.abs(phi)
    inside = spline(np.minimum(a, hmax), nu)
    if nu == 0:
        g_end, s_end = float(spline(hmax)), float(spline(hmax, 1))
        val = np.where(a > hmax, g_end + s_end * (a - hmax), inside)
        return np.sign(phi) * val
    if nu == 1:
        return np.where(a > hmax, float(spline(hmax, 1)), inside)
    raise ValueError(f"nu: only 0 or 1 are supported, got {nu}")


def ship_from_dict(doc: Mapping[str, Any]) -> Ship:
    """Build a `Ship` from a ship document (the parsed TOML as a dict, file units).

    The same checks as `load_ship` (see `ship_model.shipfile.parse_ship_dict`), then those of
    `Ship` (fluid GM > 0, lcg defaulting to the LCB).

    Raises
    ------
    ConfigError
        Naming the key and the problem.
    """
    kwargs = parse_ship_dict(doc)
    cond = kwargs.pop("condition")
    try:
        condition = LoadingCondition(**cond)
    except ConfigError as exc:  # name the file's table
        raise ConfigError(f"condition.{exc}") from exc
    return Ship(condition=condition, **kwargs)


def load_ship(name_or_path: str | os.PathLike[str]) -> Ship:
    """Load a ship file: a bundled name (``"b354"`` -> ``ship_model/data/b354.toml``) or a path.

    A string without a path separator and without the ``.toml`` suffix is looked up among the
    bundled ships first; anything else is a path.

    Raises
    ------
    ConfigError
        If no such bundled ship or file exists, the file is not valid TOML, or any check fails;
        the message starts with the file's name and names the key.
    """
    text: str
    source: str
    s = os.fspath(name_or_path)
    bundled = None
    if (
        isinstance(name_or_path, str)
        and os.sep not in s
        and "/" not in s
        and not s.endswith(".toml")
    ):
        res = importlib.resources.files("ship_model.data").joinpath(f"{s}.toml")
        if res.is_file():
            bundled = res
        elif not Path(s).is_file():
            names = sorted(
                p.name.removesuffix(".toml")
                for p in importlib.resources.files("ship_model.data").iterdir()
                if p.name.endswith(".toml")
            )
            raise ConfigError(
                f"name_or_path: {s!r} is neither a bundled ship ({', '.join(names) or 'none'}) "
                "nor a file"
            )
    if bundled is not None:
        text = bundled.read_text(encoding="utf-8")
        source = f"ship_model/data/{s}.toml"
    else:
        p = Path(s)
        if not p.is_file():
            raise ConfigError(f"name_or_path: no such ship file {s!r}")
        text = p.read_text(encoding="utf-8")
        source = str(p)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    try:
        ship = ship_from_dict(doc)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    logger.debug("loaded ship %r from %s", ship.name, source)
    return ship
