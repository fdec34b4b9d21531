"""Smoke tests of the operation Monte-Carlo (`benchmarks.operation`) at a tiny size: seeded
variants applied as drawn, the summary against numpy on the pooled moves, strict JSON, and
serial == Dask. No timing is asserted."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if importlib.util.find_spec("benchmarks") is None:  # benchmarks/ is a folder, not installed
    sys.path.insert(0, str(ROOT))

from benchmarks import operation  # noqa: E402
from benchmarks.common import map_tasks  # noqa: E402
from ship_model.errors import ConfigError  # noqa: E402
from sim.bayplan import load_plan  # noqa: E402

_HAS_DASK = importlib.util.find_spec("distributed") is not None


def _strict_json(path: Path) -> dict:
    def bad(const: str) -> float:
        raise ValueError(f"{path.name}: non-standard JSON constant {const}")

    return json.loads(path.read_text(), parse_constant=bad)


def test_variants_are_seeded_prefix_stable_and_in_range() -> None:
    a = operation.sample_variants(6, seed=3, n_moves=5)
    assert operation.sample_variants(2, seed=3, n_moves=5) == a[:2]
    assert operation.sample_variants(1, seed=4, n_moves=5)[0] != a[0]
    for v in a:
        assert len(v["mass_factors"]) == 5
        assert all(0.85 <= f <= 1.15 for f in v["mass_factors"])
        assert 0.85 <= v["plant_gm_factor"] <= 1.15
        assert 0.002 <= v["gap_noise_std_m"] <= 0.010
    assert len({v["seed"] for v in a}) == len(a)


def test_a_variant_changes_the_masses_plant_swell_and_sensors_as_drawn() -> None:
    plan = load_plan("b354_40m_2c")
    v = operation.sample_variants(1, seed=0, n_moves=len(plan.moves))[0]
    v = {**v, "swell_enabled": True}
    got = operation.apply_variant(plan, v)
    for m0, m1, f in zip(plan.moves, got.moves, v["mass_factors"], strict=True):
        assert m1.mass_kg == min(m0.mass_kg * f, 80e3)
        assert (m1.x_m, m1.y_m, m1.tier, m1.kind) == (m0.x_m, m0.y_m, m0.tier, m0.kind)
    sc = got.scenario
    assert sc.plant.gm_factor == v["plant_gm_factor"]
    assert sc.plant.damping_factor == v["plant_damping_factor"]
    assert sc.swell.enabled and sc.swell.peak_period_s == v["swell_peak_period_s"]
    assert math.isclose(math.degrees(sc.swell.roll_amplitude_rad), v["swell_roll_amplitude_deg"])
    assert sc.sensors.gap_latency_s == v["gap_latency_s"]
    assert sc.ship == plan.scenario.ship  # the booked ship is the plan's
    calm = operation.apply_variant(plan, {**v, "swell_enabled": False})
    assert not calm.scenario.swell.enabled
    with pytest.raises(ConfigError, match="mass_factors"):
        operation.apply_variant(plan, {**v, "mass_factors": [1.0]})


def _fake(
    variant: int,
    mode: str,
    cycles: list[float],
    vtd: list[float],
    heel: float,
    *,
    gm_max: float = 0.01,
    mph: float | None = None,
) -> dict:
    p95 = float(np.percentile(vtd, 95))
    return {
        "variant": variant,
        "mode": mode,
        "wall_time_s": 1.0,
        "cycle_times_s": cycles,
        "touchdown_abs_m_s": vtd,
        "plant_gm_factor": 0.9 + 0.1 * variant,
        "swell": None,
        "summary": {
            "gm_error": {"n": 3, "p50": gm_max / 4, "p95": gm_max / 2, "max": gm_max},
            "moves_per_hour": 50.0 + variant if mph is None else mph,
            "per_crane": {"QC1": {"moves_per_hour": 30.0 + variant}},
            "max_abs_heel_deg": heel,
            "max_abs_trim_deg": 0.1,
            "early_contacts": 0,
            "touchdown_abs_m_s": {"p95": p95},
            "alarms": ["move[3] (QC1): 12 fallback steps", "move[4] (QC1): early contact"],
        },
    }


def test_the_summary_pools_every_move_of_every_variant() -> None:
    rs = [
        _fake(0, "uncoordinated", [90.0, 100.0], [0.02, 0.04, 0.08], 0.3),
        _fake(0, "coordinated", [91.0, 99.0], [0.01, 0.02, 0.02], 0.2),
        _fake(1, "uncoordinated", [120.0], [0.05], 0.5),
        _fake(1, "coordinated", [118.0], [0.06], 0.4),
    ]
    s = operation.summarize_runs(rs)
    u = s["uncoordinated"]
    assert u["cycle_time_s"]["p95"] == float(np.percentile([90.0, 100.0, 120.0], 95))
    assert u["touchdown_abs_m_s"]["max"] == 0.08
    assert u["touchdown_abs_m_s"]["p50"] == float(np.median([0.02, 0.04, 0.08, 0.05]))
    assert u["max_abs_heel_deg"]["max"] == 0.5
    assert u["moves_per_hour_per_crane"]["QC1"]["p50"] == 30.5
    assert u["alarms_by_kind"] == {"fallback steps": 2, "early contact": 2}
    ratios = [np.percentile([0.01, 0.02, 0.02], 95) / np.percentile([0.02, 0.04, 0.08], 95),
              0.06 / 0.05]  # fmt: skip
    paired = s["paired"]
    assert math.isclose(
        paired["touchdown_p95_ratio_coordinated_to_uncoordinated"]["p50"], float(np.median(ratios))
    )
    assert paired["variants_where_coordinated_p95_is_lower"] == 1
    text = operation.format_report(
        {"config": {"plan": "p", "moves": 3, "controller": "mpc", "n": 2, "seed": 0},
         "summary": s, "executor": {"executor": "serial", "workers": 1}, "wall_time_s": 1.0}
    )  # fmt: skip
    assert "| cycle time p50 / p95, s |" in text and "lower in 1 of 2 variants" in text


def test_the_per_variant_rows_pair_the_modes_and_the_static_cranes() -> None:
    rs = [
        _fake(0, "uncoordinated", [90.0], [0.02, 0.04], 0.3, gm_max=0.03, mph=60.0),
        _fake(0, "coordinated", [91.0], [0.01, 0.02], 0.2, gm_max=0.02, mph=66.0),
        _fake(0, "static", [130.0], [0.2, 0.3], 0.2, gm_max=float("nan"), mph=40.0),
        _fake(1, "uncoordinated", [120.0], [0.05], 0.5, gm_max=0.07, mph=50.0),
        _fake(1, "coordinated", [118.0], [0.06], 0.4, gm_max=0.01, mph=55.0),
    ]
    s = operation.summarize_runs(rs)
    v0, v1 = s["per_variant"]
    assert v0["touchdown_p95_ratio"] == pytest.approx(
        np.percentile([0.01, 0.02], 95) / np.percentile([0.02, 0.04], 95)
    )
    assert v0["moves_per_hour_ratio_coordinated_to_static"] == 66.0 / 40.0
    assert v0["moves_per_hour_ratio_uncoordinated_to_static"] == 60.0 / 40.0
    assert v1["moves_per_hour_ratio_coordinated_to_static"] is None  # no static run
    assert (v0["gm_error_max_uncoordinated"], v1["gm_error_max_coordinated"]) == (0.03, 0.01)
    assert s["uncoordinated"]["gm_error"]["max"] == 0.07
    assert s["static"]["gm_error"]["max"] is None  # nothing identified
    assert s["paired"]["moves_per_hour_ratio_coordinated_to_static"]["p50"] == 66.0 / 40.0
    text = operation.format_report(
        {"config": {"plan": "p", "moves": 3, "controller": "mpc", "n": 2, "seed": 0},
         "summary": s, "executor": {"executor": "serial", "workers": 1}, "wall_time_s": 1.0}
    )  # fmt: skip
    assert "| | uncoordinated | coordinated | static |" in text
    # p95 of (0.02, 0.04) and of (0.01, 0.02), their ratio, the GM errors in %, 60/40 and 66/40
    assert "| 0 | 0.900 | - | 0.039 / 0.019 / - | 0.50 | 0 / 0 | 3.0 / 2.0 | 1.50 / 1.65 |" in text


def test_the_leg_bound_and_the_isolated_mode() -> None:
    """Summed legs over the runs: the static landing legs S = 30 + 20 s of 400 + 300 s, the rest
    L = 650 s: instant landings give at most 700/650; the MPC's summed cycle 680 s gives
    700/680."""

    def legs(run: dict, cycle: float, landing: float) -> dict:
        run["summary"]["cycle_sum_s"] = cycle
        run["summary"]["legs_s"] = {"landing": landing, "hoist": cycle - landing}
        return run

    rs = [
        legs(_fake(0, "uncoordinated", [90.0], [0.02, 0.04], 0.3), 400.0, 25.0),
        legs(_fake(0, "coordinated", [90.0], [0.02, 0.03], 0.3), 400.0, 25.0),
        legs(_fake(0, "isolated", [90.0], [0.01, 0.02], 0.3), 390.0, 15.0),
        legs(_fake(0, "static", [90.0], [0.2, 0.3], 0.3, gm_max=float("nan")), 400.0, 30.0),
        legs(_fake(1, "uncoordinated", [90.0], [0.05], 0.3), 280.0, 15.0),
        legs(_fake(1, "coordinated", [90.0], [0.05], 0.3), 280.0, 15.0),
        legs(_fake(1, "isolated", [90.0], [0.03], 0.3), 280.0, 15.0),
        legs(_fake(1, "static", [90.0], [0.2], 0.3, gm_max=float("nan")), 300.0, 20.0),
    ]
    s = operation.summarize_runs(rs)
    assert s["static"]["legs"]["landing_share"] == pytest.approx(50.0 / 700.0)
    b = s["leg_bound"]
    assert b["instant_landing_bound"] == pytest.approx(700.0 / 650.0)
    assert b["cycle_ratio_to_static"]["uncoordinated"] == pytest.approx(700.0 / 680.0)
    assert s["isolated"]["touchdown_abs_m_s"]["max"] == 0.03
    v0 = s["per_variant"][0]
    assert v0["touchdown_p95_isolated"] == pytest.approx(np.percentile([0.01, 0.02], 95))
    text = operation.format_report(
        {"config": {"plan": "p", "moves": 3, "controller": "mpc", "n": 2, "seed": 0},
         "summary": s, "executor": {"executor": "serial", "workers": 1}, "wall_time_s": 1.0}
    )  # fmt: skip
    assert "| | uncoordinated | coordinated | isolated | static |" in text
    assert "with instant landings at most 1.077x" in text


def test_map_tasks_gives_the_same_results_serially_and_on_processes() -> None:
    tasks = [4.0, 9.0, 2.0]
    serial: list[float] = []
    procs: list[float] = []
    assert map_tasks(math.sqrt, tasks, done=serial.append, workers=1)["executor"] == "serial"
    info = map_tasks(math.sqrt, tasks, done=procs.append, workers=2)
    assert info["executor"] == "processes" and sorted(procs) == sorted(serial)
    assert serial == [2.0, 3.0, math.sqrt(2.0)]


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("op") / "operation.json"
    rc = operation.main(
        ["--n", "1", "--moves", "2", "--workers", "1", "--controller", "static", "--quiet",
         "--out", str(out)]
    )  # fmt: skip
    assert rc == 0
    assert "| touchdown" in out.with_suffix(".md").read_text()
    return _strict_json(out)


def test_the_json_has_both_modes_of_every_variant(serial_run: dict) -> None:
    d = serial_run
    assert d["benchmark"] == "operation" and d["config"]["moves"] == 2
    assert [(r["variant"], r["mode"]) for r in d["runs"]] == [
        (0, "uncoordinated"),
        (0, "coordinated"),
    ]
    for r in d["runs"]:
        assert "error" not in r, r.get("traceback")
        assert r["summary"]["landings"] == len(r["touchdown_abs_m_s"]) == 2
    # the static method is told nothing by the ship state: both modes land alike
    a, b = (r["touchdown_abs_m_s"] for r in d["runs"])
    assert a == b
    assert d["summary"]["paired"]["touchdown_p95_ratio_coordinated_to_uncoordinated"]["p50"] == 1.0


@pytest.mark.skipif(not _HAS_DASK, reason="dask.distributed is not installed (extra 'dask')")
def test_the_operation_on_a_local_dask_cluster(tmp_path: Path, serial_run: dict) -> None:
    from distributed import LocalCluster

    out = tmp_path / "dask.json"
    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        rc = operation.main(
            ["--n", "1", "--moves", "2", "--scheduler", cluster.scheduler_address,
             "--controller", "static", "--quiet", "--out", str(out)]
        )  # fmt: skip
    assert rc == 0
    d = _strict_json(out)
    assert d["executor"]["executor"] == "dask"
    for a, b in zip(d["runs"], serial_run["runs"], strict=True):
        assert a["touchdown_abs_m_s"] == b["touchdown_abs_m_s"]
        assert a["cycle_times_s"] == b["cycle_times_s"]
