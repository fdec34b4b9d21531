"""Tests of the ship file format (ship_model.shipfile and load_ship): one test per kind of
error, each asserting the offending key is named; the unit conversions t -> kg, t*m -> kg*m,
deg -> rad and tpc_t_cm -> waterplane area against hand numbers."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ship_model as sm
from ship_model import ConfigError, LoadingCondition, Ship, ship_from_dict
from ship_model.shipfile import parse_ship_dict

Doc = dict[str, Any]


def _set(table: str, key: str, value: Any) -> Callable[[Doc], None]:
    def f(doc: Doc) -> None:
        doc[table][key] = value

    return f


def _del(table: str, key: str | None = None) -> Callable[[Doc], None]:
    def f(doc: Doc) -> None:
        if key is None:
            del doc[table]
        else:
            del doc[table][key]

    return f


def _edit(table: str, key: str, i: int, value: Any) -> Callable[[Doc], None]:
    def f(doc: Doc) -> None:
        doc[table][key][i] = value

    return f


def _kn_drop_column(doc: Doc) -> None:
    doc["cross_curves"]["kn_m"] = [row[:-1] for row in doc["cross_curves"]["kn_m"]]


def _kn_ragged(doc: Doc) -> None:
    doc["cross_curves"]["kn_m"][2] = doc["cross_curves"]["kn_m"][2][:-1]


def _short_heel(doc: Doc) -> None:
    cc = doc["cross_curves"]
    keep = [i for i, h in enumerate(cc["heel_deg"]) if h <= 45.0]
    cc["heel_deg"] = [cc["heel_deg"][i] for i in keep]
    cc["kn_m"] = [[row[i] for i in keep] for row in cc["kn_m"]]


def _heel_not_from_zero(doc: Doc) -> None:
    doc["cross_curves"]["heel_deg"][0] = 1.0


def _decreasing_draft(doc: Doc) -> None:
    d = doc["hydrostatics"]["draft_m"]
    d[3], d[2] = d[2], d[3]


def _both_awp_and_tpc(doc: Doc) -> None:
    n = len(doc["hydrostatics"]["draft_m"])
    doc["hydrostatics"]["tpc_t_cm"] = [10.25] * n


BAD_DOCS: list[tuple[str, Callable[[Doc], None], str]] = [
    ("missing table", _del("cross_curves"), r"\[cross_curves\]: missing table"),
    ("missing key", _del("condition", "kg_m"), r"condition\.kg_m: missing required key"),
    ("missing hydro key", _del("hydrostatics", "km_m"), r"hydrostatics\.km_m: missing"),
    ("unknown key", _set("ship", "lenght_m", 100.0), r"ship\.lenght_m: unknown key"),
    ("unknown key cond", _set("condition", "vcg_m", 5.0), r"condition\.vcg_m: unknown key"),
    ("unknown table", lambda d: d.update(tanks={}), r"\[tanks\]: unknown table"),
    ("different lengths", _edit("hydrostatics", "kb_m", slice(0, 2), []), r"hydrostatics\.kb_m"),
    ("decreasing draft", _decreasing_draft, r"hydrostatics\.draft_m: must be strictly increasing"),
    (
        "decreasing cross displacement",
        _edit("cross_curves", "displacement_t", 4, 1.0),
        r"cross_curves\.displacement_t: must be strictly increasing \(index 4",
    ),
    ("nan value", _edit("hydrostatics", "km_m", 4, math.nan), r"hydrostatics\.km_m\[4\]: .*finite"),
    ("inf value", _set("condition", "kg_m", math.inf), r"condition\.kg_m: must be finite"),
    (
        "short heel grid",
        _short_heel,
        r"cross_curves\.heel_deg: must reach at least 60 deg, ends at 45",
    ),
    ("heel not from 0", _heel_not_from_zero, r"cross_curves\.heel_deg: must start at 0"),
    ("kn shape", _kn_drop_column, r"cross_curves\.kn_m: shape 13x12 does not match"),
    ("kn ragged", _kn_ragged, r"cross_curves\.kn_m: row 2 has 12 values"),
    (
        "kn at 0",
        _edit("cross_curves", "kn_m", 0, [0.5] + [1.0] * 12),
        r"cross_curves\.kn_m: KN at heel 0",
    ),
    (
        "condition outside tables",
        _set("condition", "displacement_t", 12000.0),
        r"condition\.displacement_t: 12000 t is outside",
    ),
    (
        "string for number",
        _set("condition", "displacement_t", "9225 t"),
        r"condition\.displacement_t: expected a number",
    ),
    ("bool for number", _set("ship", "breadth_m", True), r"ship\.breadth_m: expected a number"),
    ("negative length", _set("ship", "length_m", -100.0), r"ship\.length_m: must be > 0"),
    (
        "density in t/m3",
        _set("ship", "water_density_kg_m3", 1.025),
        r"ship\.water_density_kg_m3: 1\.025",
    ),
    (
        "negative fsm",
        _set("condition", "free_surface_moment_t_m", -5.0),
        r"condition\.free_surface_moment_t_m",
    ),
    ("bad choice", _set("ship", "kn_trim", "fixed"), r"ship\.kn_trim: 'fixed' is not one of"),
    ("name not str", _set("ship", "name", 354), r"ship\.name: expected a string"),
    ("both awp and tpc", _both_awp_and_tpc, r"hydrostatics\.waterplane_area_m2: .*both given"),
    (
        "neither awp nor tpc",
        _del("hydrostatics", "waterplane_area_m2"),
        r"waterplane_area_m2.*neither",
    ),
    (
        "negative awp",
        _edit("hydrostatics", "waterplane_area_m2", 0, -1.0),
        r"hydrostatics\.waterplane_area_m2: must be > 0",
    ),
    (
        "heel beyond 90",
        _edit("cross_curves", "heel_deg", 12, 95.0),
        r"cross_curves\.heel_deg: must not go beyond 90",
    ),
    ("array not list", _set("hydrostatics", "kb_m", 4.5), r"hydrostatics\.kb_m: expected an array"),
    ("negative kg", _set("condition", "kg_m", -1.0), r"condition\.kg_m: must be > 0"),
]


@pytest.mark.parametrize(("what", "mutate", "pattern"), BAD_DOCS, ids=[b[0] for b in BAD_DOCS])
def test_bad_document_names_the_key(box_doc: Doc, what: str, mutate, pattern: str) -> None:
    mutate(box_doc)
    with pytest.raises(ConfigError, match=pattern):
        ship_from_dict(box_doc)


def test_decreasing_draft_message_gives_index_and_values(box_doc: Doc) -> None:
    _decreasing_draft(box_doc)
    d = box_doc["hydrostatics"]["draft_m"]
    with pytest.raises(ConfigError) as err:
        ship_from_dict(box_doc)
    assert str(err.value) == (
        f"hydrostatics.draft_m: must be strictly increasing (index 3: {d[3]:g} m after {d[2]:g} m)"
    )


def test_negative_gm_gives_the_loll_message(box_cls) -> None:
    box = box_cls(kg_m=5.546)  # KM = 5.4259 -> GM = -0.12 m
    with pytest.raises(ConfigError) as err:
        ship_from_dict(box.doc())
    msg = str(err.value)
    assert msg.startswith(
        "condition.kg_m: fluid GM is -0.12 m <= 0: the ship is unstable upright and would lie "
        "at an angle of loll;"
    )


def test_free_surface_can_make_gm_negative(box_cls) -> None:
    box = box_cls(kg_m=5.0, fsm_t_m=6000.0)  # 0.65 m of free-surface correction
    with pytest.raises(ConfigError, match="condition.kg_m: fluid GM.*loll.*free-surface"):
        ship_from_dict(box.doc())


def test_unit_conversions(box, box_doc: Doc) -> None:
    box_doc["condition"]["free_surface_moment_t_m"] = 922.5
    kw = parse_ship_dict(box_doc)
    assert kw["condition"]["displacement_kg"] == pytest.approx(9225.0e3)
    assert kw["condition"]["free_surface_moment_kg_m"] == pytest.approx(922.5e3)
    assert kw["cross_heel_rad"][12] == pytest.approx(math.pi / 3)
    assert kw["hydro_displacement_kg"][0] == pytest.approx(1025.0 * 1000.0 * 1.0)
    ship = ship_from_dict(box_doc)
    assert ship.condition.kg_fluid_m == pytest.approx(box.kg_m + 0.1)


def test_tpc_gives_waterplane_area(box_doc: Doc, box_ship: Ship) -> None:
    """TPC = rho*Awp/1e5 t/cm: 1025 kg/m^3 * 1000 m^2 -> 10.25 t/cm."""
    n = len(box_doc["hydrostatics"]["draft_m"])
    del box_doc["hydrostatics"]["waterplane_area_m2"]
    box_doc["hydrostatics"]["tpc_t_cm"] = [10.25] * n
    ship = ship_from_dict(box_doc)
    assert ship.waterplane_area_m2 == pytest.approx(1000.0, rel=1e-12)
    assert ship.sinkage_m(10.25e3) == pytest.approx(0.01, rel=1e-12)  # 10.25 t sinks 1 cm


def test_optional_keys_default(box_doc: Doc) -> None:
    for key in ("free_surface_moment_t_m", "tcg_m", "lcg_m"):
        del box_doc["condition"][key]
    for key in ("lcb_m", "lcf_m"):
        del box_doc["hydrostatics"][key]
    for key in ("water_density_kg_m3", "synthetic", "description"):
        del box_doc["ship"][key]
    ship = ship_from_dict(box_doc)
    assert ship.water_density_kg_m3 == 1025.0
    assert ship.synthetic is False
    assert ship.condition.free_surface_moment_kg_m == 0.0
    assert ship.condition.tcg_m == 0.0
    assert ship.condition.lcg_m is None  # no LCB column to default to
    assert ship.lcb_m is None
    assert ship.lcf_m == pytest.approx(50.0)  # length/2


def test_direct_construction_runs_the_same_checks(box_ship: Ship) -> None:
    kw = {f.name: getattr(box_ship, f.name) for f in dataclasses.fields(box_ship) if f.init}
    bad = np.array(box_ship.hydro_draft_m)
    bad[5] = bad[4]
    with pytest.raises(ConfigError, match=r"hydro_draft_m: must be strictly increasing \(index 5"):
        Ship(**{**kw, "hydro_draft_m": bad})
    with pytest.raises(ConfigError, match=r"cross_kn_m: shape"):
        Ship(**{**kw, "cross_kn_m": box_ship.cross_kn_m[:, :-1]})
    with pytest.raises(ConfigError, match=r"cross_heel_rad: must reach at least 60"):
        Ship(**{**kw, "cross_heel_rad": box_ship.cross_heel_rad * 0.5})
    with pytest.raises(ConfigError, match=r"condition.displacement_kg: .* outside"):
        Ship(**{**kw, "condition": LoadingCondition(displacement_kg=1e6, kg_m=4.0)})
    with pytest.raises(ConfigError, match=r"hydro_km_m: must be finite"):
        Ship(**{**kw, "hydro_km_m": np.full_like(box_ship.hydro_km_m, np.nan)})
    assert Ship(**kw).gm_m == box_ship.gm_m


def test_file_error_names_file_and_key(tmp_path: Path, box_doc: Doc) -> None:
    tomli_w = pytest.importorskip("tomli_w")
    box_doc["hydrostatics"]["km"] = box_doc["hydrostatics"].pop("km_m")
    path = tmp_path / "typo.toml"
    path.write_bytes(tomli_w.dumps(box_doc).encode())
    with pytest.raises(ConfigError, match=r"typo\.toml: hydrostatics\.km: unknown key"):
        sm.load_ship(path)
