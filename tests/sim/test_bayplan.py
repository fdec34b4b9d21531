"""Bay plans (`sim.bayplan`): the file format, its validation and the bundled plans."""

from __future__ import annotations

import copy
import math
import re
import sys
import tomllib
from pathlib import Path

import pytest

from ship_model.errors import ConfigError
from sim.bayplan import BayPlan, Crane, list_plans, load_plan, plan_from_dict

ROOT = Path(__file__).resolve().parents[2]

DOC = {
    "plan": {"name": "two", "scenario": "paper", "hatch_cover_height_m": 13.5, "max_tiers": 4},
    "crane": [{"name": "A", "trolley_speed_m_s": 4.0}, {"name": "B", "outreach_m": 25.0}],
    "sequence": {
        "moves": [
            {"crane": "A", "x_m": 40.0, "y_m": 3.75, "tier": 1, "mass_t": 20.0},
            {
                "crane": "B",
                "x_m": 90.0,
                "y_m": -6.25,
                "tier": 2,
                "mass_t": 30.0,
                "kind": "discharge",
                "earliest_s": 12.0,
            },
        ]
    },
}


def _doc_with(path: tuple[str | int, ...], value: object) -> dict:
    doc = copy.deepcopy(DOC)
    node: object = doc
    for key in path[:-1]:
        node = node[key]  # type: ignore[index]
    node[path[-1]] = value  # type: ignore[index]
    return doc


def test_a_plan_reads_in_si():
    plan = plan_from_dict(DOC)
    assert [c.name for c in plan.cranes] == ["A", "B"]
    m0, m1 = plan.moves
    assert (m0.mass_kg, m0.kind, m0.earliest_s) == (20e3, "load", 0.0)
    assert (m1.mass_kg, m1.kind, m1.earliest_s, m1.signed_mass_kg) == (
        30e3,
        "discharge",
        12.0,
        -30e3,
    )
    h = plan.scenario.container.height_m
    assert plan.surface_height_m(2) == pytest.approx(13.5 + h)
    assert plan.cg_height_m(1) == pytest.approx(13.5 + 0.5 * h)
    assert plan.crane("B").outreach_m == 25.0
    # the landing's scenario: the container at its slot, the inclinometer fitted
    sc = plan.landing_scenario(m1)
    assert (sc.container.x_m, sc.container.y_m, sc.container.mass_kg) == (90.0, -6.25, 30e3)
    assert sc.container.surface_height_m == pytest.approx(13.5 + h)
    assert sc.sensors.inclinometer_enabled and sc.gantries == ()


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (
            ("sequence", "moves", 1, "y_m"),
            12.5,
            r"move\[1\]\.y_m: 12.5 m is outside the allowed range \[-11, 11\] m "
            r"\(the ship's breadth\)",
        ),
        (
            ("sequence", "moves", 0, "x_m"),
            150.0,
            r"move\[0\]\.x_m: 150 m is outside the allowed range \[0, 140\] m "
            r"\(the ship's length\)",
        ),
        (
            ("sequence", "moves", 1, "crane"),
            "C",
            r"move\[1\]\.crane: 'C' is not a crane of the plan",
        ),
        (
            ("sequence", "moves", 0, "mass_t"),
            -3.0,
            r"move\[0\]\.mass_t: -3 t is outside the allowed range \(0, 80\] t",
        ),
        (
            ("sequence", "moves", 0, "tier"),
            5,
            r"move\[0\]\.tier: 5 is outside the allowed range \[1, 4\]",
        ),
        (("sequence", "moves", 0, "tier"), 1.5, r"move\[0\]\.tier: expected an integer"),
        (("sequence", "moves", 1, "kind"), "lift", r"move\[1\]\.kind: 'lift' is not one of"),
        (
            ("sequence", "moves", 1, "earliest_s"),
            -1.0,
            r"move\[1\]\.earliest_s: -1 s is outside the allowed range \[0, inf\) s",
        ),
        (("sequence", "moves", 0, "bay"), 3, r"move\[0\]\.bay: unknown key"),
        (
            ("crane", 1, "trolley_speed_m_s"),
            0.0,
            r"crane\[1\]\.trolley_speed_m_s: 0 m/s is outside the allowed range \(0, 10\] m/s",
        ),
        (("crane", 1, "name"), "A", r"crane\[1\]\.name: 'A' is already the name"),
        (("plan", "max_tiers"), 0, r"plan\.max_tiers: 0 is outside the allowed range \[1, 20\]"),
        (("plan", "scenario"), "nowhere", r"plan\.scenario: "),
    ],
)
def test_bad_records_name_the_move_and_the_field(path, value, message):
    with pytest.raises(ConfigError, match=message):
        plan_from_dict(_doc_with(path, value))


def test_a_missing_move_key_is_named():
    doc = copy.deepcopy(DOC)
    del doc["sequence"]["moves"][1]["tier"]
    with pytest.raises(ConfigError, match=r"move\[1\]\.tier: required key missing"):
        plan_from_dict(doc)


def test_a_stack_above_the_trolley_is_refused():
    doc = _doc_with(("plan", "max_tiers"), 20)
    doc["sequence"]["moves"][0]["tier"] = 12  # 13.5 + 11*2.59 m: the box's top above 44 m
    with pytest.raises(ConfigError, match=r"move\[0\]\.tier: 12 does not fit: container"):
        plan_from_dict(doc)


def test_crane_legs():
    c = Crane(name="A", trolley_speed_m_s=4.0, outreach_m=30.0, gantry_speed_m_s=0.5)
    assert c.trolley_travel_s(8.0) == pytest.approx(38.0 / 4.0)
    assert c.trolley_travel_s(-6.0) == pytest.approx(24.0 / 4.0)
    assert c.gantry_travel_s(20.0, 33.0) == pytest.approx(26.0)


def test_inline_and_table_moves_are_the_same(tmp_path):
    text = (
        '[plan]\nscenario = "paper"\n[[crane]]\nname = "A"\n'
        '[[sequence.moves]]\ncrane = "A"\nx_m = 40.0\ny_m = 1.25\ntier = 1\nmass_t = 20.0\n'
    )
    inline = (
        '[plan]\nscenario = "paper"\n[[crane]]\nname = "A"\n[sequence]\n'
        'moves = [\n  { crane = "A", x_m = 40.0, y_m = 1.25, tier = 1, mass_t = 20.0 },\n]\n'
    )
    (tmp_path / "a.toml").write_text(text)
    (tmp_path / "b.toml").write_text(inline)
    a, b = load_plan(tmp_path / "a.toml"), load_plan(tmp_path / "b.toml")
    assert a.moves == b.moves and a.name == "a" and b.source == str(tmp_path / "b.toml")


def test_a_file_error_names_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(
        '[plan]\nscenario = "paper"\n[[crane]]\nname = "A"\n[sequence]\nmoves = [\n'
        '  { crane = "A", x_m = 40.0, y_m = 30.0, tier = 1, mass_t = 20.0 },\n]\n'
    )
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(p))}: move\[0\]\.y_m"):
        load_plan(p)


# ---------------------------------------------------------------------------- bundled
def test_the_bundled_plans_are_the_generators():
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import make_bay_plans as gen
    finally:
        sys.path.pop(0)
    for name, (n, c, seed) in gen.PLANS.items():
        text = (ROOT / "sim" / "plans" / f"{name}.toml").read_text()
        assert text == gen.plan_text(name, n, c, seed), name


@pytest.mark.parametrize("name", ["b354_40m_2c", "b354_200m_3c"])
def test_bundled_plans_keep_the_heel_plausible(name):
    assert name in list_plans()
    plan: BayPlan = load_plan(name)
    n_moves, n_cranes = (40, 2) if name.startswith("b354_40") else (200, 3)
    assert (len(plan.moves), len(plan.cranes)) == (n_moves, n_cranes)
    kinds = [m.kind for m in plan.moves]
    assert 0.25 < kinds.count("discharge") / n_moves < 0.5
    ship = plan.scenario.ship
    heels = []
    for m in plan.moves:
        ship = ship.add_mass(m.signed_mass_kg, m.x_m, m.y_m, plan.cg_height_m(m.tier))
        heels.append(abs(math.degrees(ship.static_heel_rad(0.0))))
    assert max(heels) < 2.0
    # each crane works its own bays, none shared
    bays = {c.name: {m.x_m for m in plan.moves if m.crane == c.name} for c in plan.cranes}
    names = list(bays)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not bays[a] & bays[b]


def test_plan_files_parse_as_plain_toml():
    for name in list_plans():
        doc = tomllib.loads((ROOT / "sim" / "plans" / f"{name}.toml").read_text())
        assert set(doc) == {"plan", "crane", "sequence"}
