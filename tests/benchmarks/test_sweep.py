"""benchmarks.sweep: grid parsing and its errors, the cartesian product, the same cases at every
point, the Pareto front against a brute-force oracle, the controller configuration of
benchmarks.landing, and a tiny end-to-end sweep that writes its table and plot. No timing is
asserted."""

from __future__ import annotations

import csv
import importlib.util
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from benchmarks import landing, sweep
from controller import MPCConfig
from ship_model.errors import ConfigError

_HAS_DASK = importlib.util.find_spec("distributed") is not None


# ---------------------------------------------------------------------------- grid parsing
def test_grid_values_are_read_as_toml_and_keep_their_order() -> None:
    axes = sweep.parse_grid(
        ["horizon_steps=50,100", "weights.gap_weight_1_m2=3, 10.5", "backend=osqp,daqp"]
    )
    assert axes == [
        ("horizon_steps", [50, 100]),
        ("weights.gap_weight_1_m2", [3, 10.5]),
        ("backend", ["osqp", "daqp"]),
    ]
    assert isinstance(axes[0][1][0], int) and isinstance(axes[1][1][1], float)
    assert sweep.parse_grid(["landing.transfer_timing=true,false"])[0][1] == [True, False]


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("weights.gap_weight=3", "allowed keys: ['gap_weight_1_m2'"),
        ("horizon=50", "unknown controller key; allowed keys: ['dt_s', 'horizon_steps'"),
        ("weights=3", "is a table; give one of its keys (weights.KEY)"),
        ("nosuch.key=3", "unknown controller key"),
        ("weights.gap_weight_1_m2.x=3", "unknown controller key"),
        ("horizon_steps", "expected KEY=V1,V2,..."),
        ("=50", "expected KEY=V1,V2,..."),
        ("horizon_steps=", "empty value"),
        ("horizon_steps=50,,100", "empty value"),
    ],
)
def test_a_bad_grid_axis_is_refused_naming_the_key(spec: str, needle: str) -> None:
    with pytest.raises(ConfigError) as err:
        sweep.parse_grid([spec])
    assert needle in str(err.value)


def test_a_key_given_twice_is_refused() -> None:
    with pytest.raises(ConfigError, match="horizon_steps: given twice"):
        sweep.parse_grid(["horizon_steps=50", "horizon_steps=100"])


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("horizon_steps=50,5", "horizon_steps=5: horizon_steps: 5 steps is outside the allowed"
         " range [10, 400]"),
        ("weights.gap_weight_1_m2=-1", "weights.gap_weight_1_m2: -1"),
        ("backend=daqp,cplex", "'cplex' is not one of the allowed values ['osqp', 'daqp',"
         " 'active_set']"),
        ("horizon_steps=fifty", "horizon_steps: expected an integer, got 'fifty'"),
    ],
)  # fmt: skip
def test_a_bad_grid_value_is_refused_naming_the_point_and_the_range(spec: str, needle: str) -> None:
    points = sweep.grid_points(sweep.parse_grid([spec]))
    with pytest.raises(ConfigError) as err:
        sweep.point_tables({}, points)
    assert "grid point" in str(err.value) and needle in str(err.value)


def test_a_bad_grid_exits_2_before_running(capsys: pytest.CaptureFixture[str], tmp_path: Path):
    from gantry_mpc_cli import main as cli_main

    out = tmp_path / "never"
    for main, argv in (
        (sweep.main, ["--grid", "weights.gap_weight_1_m2=3,1e9", "--out", str(out)]),
        (cli_main, ["sweep", "--grid", "horizon_steps=50", "--set", "solver.x=1"]),
    ):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "weights.gap_weight_1_m2: 1e+09 1/m^2 is outside the allowed range [0, 1e+06]" in err
    assert "gantry-mpc sweep: error: solver.x: unknown key 'x' in [solver]" in err
    assert "Traceback" not in err and not out.exists()


# ---------------------------------------------------------------------------- product
def test_the_points_are_the_cartesian_product_first_axis_slowest() -> None:
    axes = [
        ("horizon_steps", [50, 100]),
        ("weights.gap_weight_1_m2", [3, 10, 30]),
        ("dt_s", [0.05]),
    ]
    points = sweep.grid_points(axes)
    expected = [
        {"horizon_steps": n, "weights.gap_weight_1_m2": w, "dt_s": 0.05}
        for n in (50, 100)
        for w in (3, 10, 30)
    ]
    assert points == expected
    assert sweep.grid_points([]) == [{}]


def test_point_tables_merge_dotted_keys_into_the_base_table() -> None:
    base = {"weights": {"jerk_weight_s6_m2": 0.1}, "backend": "daqp"}
    tables = sweep.point_tables(base, [{"weights.gap_weight_1_m2": 3, "horizon_steps": 80}])
    assert tables == [
        {
            "weights": {"jerk_weight_s6_m2": 0.1, "gap_weight_1_m2": 3},
            "backend": "daqp",
            "horizon_steps": 80,
        }
    ]
    assert base == {"weights": {"jerk_weight_s6_m2": 0.1}, "backend": "daqp"}  # not modified


# ---------------------------------------------------------------------------- landing config
def test_controller_table_from_a_config_object_a_file_and_overrides(tmp_path: Path) -> None:
    assert landing.controller_table() == {}
    cfg = MPCConfig(horizon_steps=80)
    assert landing.controller_table(cfg) == {"horizon_steps": 80}
    scen = tmp_path / "scen.toml"
    scen.write_text(
        '[scenario]\nname = "x"\n[controller]\nhorizon_steps = 60\n'
        "[controller.weights]\ngap_weight_1_m2 = 3.0\n"
    )
    assert landing.controller_table(scen, ["weights.jerk_weight_s6_m2=0.5", "backend=osqp"]) == {
        "horizon_steps": 60,
        "weights": {"gap_weight_1_m2": 3.0, "jerk_weight_s6_m2": 0.5},
        "backend": "osqp",
    }
    flat = tmp_path / "mpc.toml"
    flat.write_text("horizon_steps = 70\n")
    assert landing.controller_table(flat) == {"horizon_steps": 70}
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nhorizon_steps = 4\n")
    with pytest.raises(ConfigError) as err:
        landing.controller_table(bad)
    assert "bad.toml" in str(err.value) and "[controller]" in str(err.value)
    assert "[10, 400]" in str(err.value)


def test_the_mpc_config_reaches_the_mpc_runs_only() -> None:
    case = landing.sample_cases(1)[0]
    table = {"weights": {"gap_weight_1_m2": 3.0}, "dt_s": 0.1}
    mpc = landing.run_controller_config(case, "mpc", "daqp", table)
    assert mpc == {"weights": {"gap_weight_1_m2": 3.0}, "dt_s": 0.1, "backend": "daqp"}
    ref = landing.run_controller_config(case, "mpc_instant_release", "daqp", table)
    assert ref["weights"] == {"gap_weight_1_m2": 3.0}
    assert ref["landing"]["transfer_period_factor"] == 0.0  # the run's own override on top
    assert landing.run_controller_config(case, "static", "daqp", table) == {}
    sc = landing.build_case_scenario(case, controller=mpc)
    assert sc.sim.control_period_s == 0.1
    resolved = landing.resolve_mpc_config(table, case=case)
    assert resolved["dt_s"] == 0.1 and resolved["weights"]["gap_weight_1_m2"] == 3.0
    assert resolved["hoist"]["max_lowering_speed_m_s"] == sc.hoist.max_speed_m_s  # the task's


# ---------------------------------------------------------------------------- same cases
def _fake_run_case(calls: list[tuple[dict[str, Any], dict[str, Any]]]) -> Any:
    """A `landing.run_case` stand-in that records what it was given (no simulation)."""

    def fake(case: dict[str, Any], runs: Any, backend: Any, base: str = "paper",
             duration_s: Any = None, controller: Any = None) -> dict[str, Any]:  # fmt: skip
        calls.append((case, controller))
        v = 0.01 + 0.001 * case["index"] + 0.0001 * controller.get("horizon_steps", 0)
        run = {
            "landed": True, "touchdown_rel_velocity_m_s": -v, "landing_time_s": 10.0 + v,
            "landing_time_ratio": 1.1, "cycle_time_s": 30.0 + v, "released": True,
            "early_contact": False, "dropped_load": False,
            "qp_step_time_us": {"n": 10, "median_us": 100.0, "p99_us": 200.0},
            "mpc_config": {"horizon_steps": controller.get("horizon_steps")},
        }  # fmt: skip
        return {"case": case, "runs": {"mpc": run}}

    return fake


def test_every_point_runs_the_same_cases(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[dict[str, Any], dict[str, Any]]] = []
    monkeypatch.setattr(landing, "run_case", _fake_run_case(calls))
    points = sweep.grid_points([("horizon_steps", [20, 40, 60])])
    payload = sweep.run_sweep(points, n=5, seed=7, workers=1)
    assert len(calls) == 15
    by_point: dict[int, list[str]] = {}
    for case, table in calls:
        by_point.setdefault(table["horizon_steps"], []).append(json.dumps(case, sort_keys=True))
    assert set(by_point) == {20, 40, 60}
    expected = [json.dumps(c, sort_keys=True) for c in landing.sample_cases(5, 7)]
    for cases in by_point.values():
        assert sorted(cases) == sorted(expected)
    for row in payload["points"]:
        assert [c["index"] for c in row["cases"]] == list(range(5))
        assert [c["seed"] for c in row["cases"]] == [c["seed"] for c in landing.sample_cases(5, 7)]
        assert row["mpc_config"] == {"horizon_steps": row["overrides"]["horizon_steps"]}
    # the scenario of a case is the same at every point but for the controller
    case = landing.sample_cases(1, 7)[0]
    a = landing.build_case_scenario(case, controller={"horizon_steps": 20})
    b = landing.build_case_scenario(case, controller={"weights": {"gap_weight_1_m2": 3.0}})
    assert a.ship.gm_m == b.ship.gm_m and a.ship.condition.kg_m == b.ship.condition.kg_m
    for part in ("roll", "swell", "container", "plant", "sensors", "sim"):
        assert getattr(a, part) == getattr(b, part), part
    assert a.controller != b.controller


@pytest.mark.skipif(not _HAS_DASK, reason="dask.distributed is not installed (extra 'dask')")
def test_the_dask_path_gives_what_the_serial_one_gives(monkeypatch: pytest.MonkeyPatch) -> None:
    from distributed import LocalCluster

    calls: list[tuple[dict[str, Any], dict[str, Any]]] = []
    monkeypatch.setattr(landing, "run_case", _fake_run_case(calls))
    points = sweep.grid_points([("horizon_steps", [20, 40])])
    serial = sweep.run_sweep(points, n=3, workers=1)
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        dask = sweep.run_sweep(points, n=3, scheduler=cluster.scheduler_address)
    assert dask["executor"]["executor"] == "dask"
    assert [r["summary"] for r in dask["points"]] == [r["summary"] for r in serial["points"]]


# ---------------------------------------------------------------------------- Pareto
def _front_oracle(a: np.ndarray) -> np.ndarray:
    """By the definition: a finite row no other finite row is <= in all and < in one."""
    n = a.shape[0]
    ok = np.all(np.isfinite(a), axis=1)
    out = np.zeros(n, dtype=bool)
    for i in range(n):
        if not ok[i]:
            continue
        out[i] = not any(
            ok[j] and np.all(a[j] <= a[i]) and np.any(a[j] < a[i]) for j in range(n) if j != i
        )
    return out


def test_the_pareto_front_matches_the_brute_force_oracle() -> None:
    rng = np.random.default_rng(20)
    for trial in range(300):
        n, k = int(rng.integers(1, 25)), int(rng.integers(1, 4))
        a = rng.integers(0, 6, size=(n, k)).astype(float)  # small integers: many ties
        if trial % 3 == 0:
            a[rng.random((n, k)) < 0.1] = math.nan
        np.testing.assert_array_equal(sweep.pareto_front(a), _front_oracle(a), err_msg=str(a))


def test_the_pareto_front_by_hand() -> None:
    a = [[1.0, 5.0], [2.0, 2.0], [3.0, 3.0], [5.0, 1.0], [2.0, 2.0], [math.nan, 0.0]]
    assert sweep.pareto_front(a).tolist() == [True, True, False, True, True, False]
    with pytest.raises(ValueError, match="shape"):
        sweep.pareto_front([1.0, 2.0])


def test_a_point_with_a_failed_case_is_not_on_a_front() -> None:
    def row(v: float, t: float, feasible: bool) -> dict[str, Any]:
        q = {"p50": t, "p95": v, "max": v}
        summary = {
            "feasible": feasible,
            "abs_touchdown_rel_velocity_m_s": q,
            "landing_time_s": q,
            "cycle_time_s": q,
        }
        return {"summary": summary}

    rows = [row(0.01, 10.0, False), row(0.02, 11.0, True), row(0.03, 12.0, True)]
    sweep._mark_fronts(rows)
    assert [r["pareto"]["landing_time"] for r in rows] == [False, True, False]


# ---------------------------------------------------------------------------- end to end
def test_a_tiny_sweep_writes_its_table_and_plot(tmp_path: Path) -> None:
    out = tmp_path / "sw"
    argv = ["--grid", "horizon_steps=20,40", "--set", "weights.jerk_weight_s6_m2=0.1",
            "--n", "2", "--duration-s", "30", "--workers", "2", "--seed", "3",
            "--out", str(out), "--quiet"]  # fmt: skip
    assert sweep.main(argv) == 0
    d = json.loads((out / "sweep.json").read_text(), parse_constant=float)
    meta = d["metadata"]
    assert meta["packages"]["gantry-mpc"] and "git_commit" in meta
    assert d["config"]["seed"] == 3 and d["config"]["n"] == 2
    assert d["config"]["grid"] == {"horizon_steps": [20, 40]}
    assert d["executor"]["executor"] == "processes" and d["executor"]["threads_per_worker"] == 1
    assert [p["overrides"] for p in d["points"]] == [{"horizon_steps": 20}, {"horizon_steps": 40}]
    for p in d["points"]:
        cfg = p["mpc_config"]  # the full resolved configuration, the same for both cases
        assert set(cfg) >= {"dt_s", "horizon_steps", "backend", "hoist", "weights", "solver"}
        assert cfg["horizon_steps"] == p["overrides"]["horizon_steps"]
        assert cfg["weights"]["jerk_weight_s6_m2"] == 0.1 and cfg["dt_s"] == 0.05
        assert p["summary"]["runs"] == 2 and p["summary"]["errors"] == 0
        assert [c["index"] for c in p["cases"]] == [0, 1]
        s = p["summary"]
        v = s["abs_touchdown_rel_velocity_m_s"]
        if v["n"]:
            assert v["p50"] <= v["p95"] <= v["max"]
    rows = list(csv.reader((out / "sweep.csv").open()))
    assert rows[0][:3] == ["index", "horizon_steps", "abs v_td p50 m/s"] and len(rows) == 3
    md = (out / "sweep.md").read_text()
    assert "| # | horizon_steps |" in md and "sweep_pareto.png" in md
    png = (out / "sweep_pareto.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    # the table is the one written from the JSON
    assert sweep.format_table(d) in md
    assert list(itertools.chain(*d["config"]["grid"].values())) == [20, 40]


def test_landing_refuses_a_bad_controller_override_before_running(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "landing.json"
    with pytest.raises(SystemExit) as exit_:
        landing.main(["--set", "landing.nope=1", "--n", "1", "--out", str(out)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "landing.nope: unknown key 'nope' in [landing]; allowed keys:" in err
    assert not out.exists()
