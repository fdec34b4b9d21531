"""Smoke tests of the benchmarks at tiny sizes: they run, write strict JSON with the promised keys,
and their bookkeeping holds (same cases for every controller, serial == processes == Dask,
peers agree on the solution). No timing is asserted."""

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

from benchmarks import landing, solve_time  # noqa: E402
from benchmarks.common import SCHEMA_VERSION  # noqa: E402
from controller.config import LandingParams  # noqa: E402

_HAS_DASK = importlib.util.find_spec("distributed") is not None


def _strict_json(path: Path) -> dict:
    """Parse JSON refusing NaN/Infinity (which json.dumps would write by default)."""

    def bad(const: str) -> float:
        raise ValueError(f"{path.name}: non-standard JSON constant {const}")

    return json.loads(path.read_text(), parse_constant=bad)


# ---------------------------------------------------------------------------- solve_time
@pytest.fixture(scope="module")
def solve_time_payload(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("st") / "solve_time.json"
    rc = solve_time.main(
        [
            "--scenarios", "paper", "--horizons", "10", "--backends",
            "active_set,osqp,daqp,daqp_blocked,active_set_blocked",
            "--move-blocks", "4",
            "--duration-s", "4", "--warmup-s", "0.5", "--qp-horizons", "10",
            "--slow-peer-horizons", "10", "--peer-steps", "3", "--out", str(out),
        ]
    )  # fmt: skip
    assert rc == 0
    assert out.with_suffix(".md").is_file()
    return _strict_json(out)


def test_solve_time_json_has_the_expected_keys(solve_time_payload: dict) -> None:
    d = solve_time_payload
    assert d["benchmark"] == "solve_time"
    meta = d["metadata"]
    assert meta["schema_version"] == SCHEMA_VERSION
    for key in ("git_commit", "packages", "cpu", "blas", "thread_env", "affinity"):
        assert key in meta
    assert meta["thread_env"]["OMP_NUM_THREADS"] == "2"
    assert len(meta["affinity"]) <= 2
    assert d["config"]["controller_config"]["weights"]["terminal_cost"] in ("dare", "stage", "none")
    runs = d["closed_loop"]["runs"]
    assert {(r["backend"], r["horizon_steps"]) for r in runs} == {
        ("active_set", 10),
        ("osqp", 10),
        ("daqp", 10),
        ("daqp_blocked", 10),
        ("active_set_blocked", 10),
    }
    blocks = {r["backend"]: r["daqp_move_blocks"] for r in runs}
    assert blocks == {
        "active_set": 0,
        "osqp": 0,
        "daqp": 0,
        "daqp_blocked": 4,
        "active_set_blocked": 4,
    }
    for r in runs:
        for key in (
            "step_us",
            "step_cpu_us",
            "controller_step_us",
            "solve_us",
            "iterations",
            "status_counts",
        ):
            assert key in r
        # the thread CPU time of a step is at most its wall time (plus the clocks' resolution)
        assert r["step_cpu_us"]["n"] == r["step_us"]["n"]
        assert r["step_cpu_us"]["median_us"] <= r["step_us"]["median_us"] + 1.0
        # 4 s at the 0.05 s control period, the first step left out of the statistics
        assert r["ticks"] == 80
        assert r["qp_steps"] == r["step_us"]["n"] == r["solve_us"]["n"] <= 79
        assert sum(r["status_counts"].values()) == r["ticks"]
        s = r["step_us"]
        assert s["median_us"] <= s["p99_us"] <= s["max_us"]
    assert len(d["closed_loop"]["pooled"]) == 5
    for p in d["closed_loop"]["pooled"]:
        # one scenario: one construction and the first step after it, both measured
        assert len(p["build_ms"]) == len(p["first_step_after_build_us"]) == 1
        assert p["build_ms"][0] > 0.0 and p["first_step_after_build_us"][0] > 0.0
    assert any(t["target"].startswith("smallest N") for t in d["targets"])
    # the floor at the runs' horizon and sample time, and each run's step as a ratio to it
    (floor,) = d["closed_loop"]["floor"]
    assert floor["horizon_steps"] == 10 and floor["dt_s"] == 0.05 and floor["landed"]
    for p in d["closed_loop"]["pooled"]:
        f = floor["step_time"]
        assert p["floor_step_us"] == {"median_us": f["median_us"], "p99_us": f["p99_us"]}
        assert p["step_median_over_floor"] == p["step_us"]["median_us"] / f["median_us"]
        assert p["step_p99_over_floor"] == p["step_us"]["p99_us"] / f["p99_us"]


def test_solve_time_peers_solve_the_same_qp(solve_time_payload: dict) -> None:
    (cmp,) = solve_time_payload["same_qp"]
    assert cmp["horizon_steps"] == 10 and cmp["states"] > 0
    sv = cmp["solvers"]
    assert set(sv) == set(solve_time.PEERS)
    assert sv["ours_daqp"]["du0_abs_diff_vs_daqp_m_s"]["max"] == 0.0
    assert sv["ours_daqp"]["ratio_median_vs_ours_daqp"] == pytest.approx(1.0)
    # every available peer solves the same QP: the first input agrees with DAQP's (m/s)
    # (OSQP runs at eps 1e-4 without polishing: its first input is that accurate, not exact)
    tol = {"osqp_default": 2e-2, "ours_osqp": 5e-3}
    for name, e in sv.items():
        if not e["available"]:
            assert "error" in e  # an unavailable peer says why
            continue
        assert e["failures"] == 0, name
        assert e["du0_abs_diff_vs_daqp_m_s"]["max"] <= tol.get(name, 1e-4), name
        assert e["states"] == (3 if name in solve_time.SLOW_PEERS else cmp["states"])


@pytest.mark.parametrize(("freeze", "disable"), [(True, False), (False, True)])
def test_the_gc_and_prime_options_reach_the_timed_run(monkeypatch, freeze, disable) -> None:
    """``freeze_gc`` freezes the heap and ``disable_gc`` turns the collector off for the timed
    run only; the ``controller`` keys reach the controller built."""
    import gc

    from sim.scenario import load_scenario

    seen: list[tuple[int, bool]] = []
    real_run = solve_time.run

    def run(*args, **kwargs):
        seen.append((gc.get_freeze_count(), gc.isenabled()))
        return real_run(*args, **kwargs)

    monkeypatch.setattr(solve_time, "run", run)
    was_enabled = gc.isenabled()
    summary, _ = solve_time.closed_loop_timing(
        load_scenario("paper"),
        "active_set",
        10,
        duration_s=2.0,
        warmup_s=0.5,
        controller={"solver": {"prime_on_reset": False}},
        freeze_gc=freeze,
        disable_gc=disable,
    )
    (warm_frozen, warm_enabled), (timed_frozen, timed_enabled) = seen
    assert warm_frozen == 0 and warm_enabled == was_enabled
    assert (timed_frozen > 0) is freeze and timed_enabled is (was_enabled and not disable)
    assert gc.get_freeze_count() == 0 and gc.isenabled() == was_enabled
    assert (summary["gc_frozen"], summary["gc_disabled"]) == (freeze, disable)
    assert summary["prime_on_reset"] is False


def test_recorded_x0_reproduce_the_controller_plan() -> None:
    """The recorded x0 and the controller's own QP give back the plan it applied."""
    from sim.scenario import load_scenario

    sc = load_scenario("paper")
    qp, cfg, x0s = solve_time.record_qp_sequence(sc, "daqp", 10, duration_s=1.0)
    assert qp.N == 10 and cfg.horizon_steps == 10
    assert len(x0s) == 20  # one QP per control period of the approach
    assert all(x.shape == (7,) and np.all(np.isfinite(x)) for x in x0s)
    # the hoist speed state x0[5] is the previous reference: it changes by the planned du
    from controller import DAQPBackend

    be = DAQPBackend(qp, cfg)
    for x_now, x_next in zip(x0s[:-1], x0s[1:], strict=True):
        du = be.solve(x_now).du_m_s[0]
        assert x_next[5] == pytest.approx(x_now[5] + du, abs=1e-6)


# ---------------------------------------------------------------------------- landing
def test_sampled_cases_are_seeded_prefix_stable_and_in_range() -> None:
    a = landing.sample_cases(5, seed=3, case_set="b354")
    b = landing.sample_cases(2, seed=3, case_set="b354")
    assert a[:2] == b
    assert landing.sample_cases(2, seed=4, case_set="b354")[0] != a[0]
    for c in a:
        assert 0.8 <= c["gm_factor"] <= 1.2
        assert 0.85 <= c["inertia_factor"] <= 1.15
        assert 0.5 <= c["damping_factor"] <= 1.5
        assert abs(c["container_y_m"]) <= 8.8
        sc = landing.build_case_scenario(c)
        assert sc.plant.gm_factor == c["gm_factor"]
        assert sc.ship.gm_m == pytest.approx(c["gm_m"], abs=1e-9)
        assert sc.container.mass_kg == pytest.approx(1000.0 * c["container_mass_t"])
        assert sc.sim.seed == c["seed"]
        # the initial roll: amplitude about the static heel as sampled
        amp = math.radians(c["initial_roll_amplitude_deg"])
        heel0 = sc.ship.static_heel_rad(0.0)
        assert abs(sc.roll.initial_heel_rad - heel0) <= amp + 1e-12


def test_the_wide_case_set_draws_the_ship_family_with_its_ranges() -> None:
    from ship_model import load_ship

    wide = landing.sample_cases(200, seed=0)
    assert wide == landing.sample_cases(200, seed=0, case_set="wide")  # the default
    assert wide[:3] == landing.sample_cases(3, seed=0)  # prefix-stable
    counts = {name: sum(c["ship"] == name for c in wide) for name in landing.SHIP_FAMILY}
    for name, share in landing.SHIP_FAMILY.items():  # binomial, 4 sigma
        sigma = math.sqrt(200 * share * (1 - share))
        assert abs(counts[name] - 200 * share) <= 4 * sigma, (name, counts)
    b354 = landing.sample_cases(200, seed=0, case_set="b354")
    for w, b in zip(wide, b354, strict=True):  # the shared draws are those of the B-354 set
        assert w["container_mass_t"] == b["container_mass_t"]
        assert w["swell_peak_period_s"] == b["swell_peak_period_s"]
        assert 0.7 <= w["gm_factor"] <= 1.3
        assert 0.02 <= w["gap_latency_s"] <= 0.06
    for name in landing.SHIP_FAMILY:
        c = next(c for c in wide if c["ship"] == name)
        booked = load_ship(name)
        sc = landing.build_case_scenario(c, deck_scanner=True)
        assert sc.ship.breadth_m == booked.breadth_m
        assert sc.ship.gm_m == pytest.approx(booked.gm_m * c["gm_scale"], abs=1e-9)
        assert sc.container.y_m == pytest.approx(c["container_y_fraction"] * booked.breadth_m)
        assert abs(sc.container.y_m) <= 0.4 * booked.breadth_m
        assert sc.deck_scanner.enabled
        assert sc.deck_scanner.range_noise_std_m == c["scan_noise_std_m"]
        assert not landing.build_case_scenario(c).deck_scanner.enabled
        if name != "b354":
            assert sc.container.x_m == 0.5 * booked.length_m
            assert sc.container.surface_height_m == booked.depth_m + 1.0


def test_the_hold_run_watches_the_ship_before_the_descent() -> None:
    case = landing.sample_cases(1)[0]
    assert "mpc_hold" in landing.CONTROLLER_RUNS and "mpc_hold" not in landing.DEFAULT_RUNS
    sc = landing.build_case_scenario(
        case, duration_s=100.0, observe_before_descent_s=landing.HOLD_RUNS["mpc_hold"]
    )
    assert sc.sim.observe_before_descent_s == 45.0
    assert landing.build_case_scenario(case).sim.observe_before_descent_s == 0.0


def test_the_summary_groups_cases_by_ship_and_family() -> None:
    cases = landing.sample_cases(3, seed=0)
    results = [
        {"case": c, "runs": {"mpc": {"landed": True, "early_contact": i == 0,
                                     "touchdown_rel_velocity_m_s": -0.01 * (i + 1),
                                     "cycle_time_s": 20.0 + i}}}
        for i, c in enumerate(cases)
    ]  # fmt: skip
    groups = landing.summarize_by_group(results)
    for c in cases:
        row = groups[f"ship {c['ship']}"]["mpc"]
        fam = groups[f"family {landing.case_family(c)}"]["mpc"]
        assert row["landed"] >= 1 and fam["landed"] >= 1
    assert sum(g["mpc"]["runs"] for k, g in groups.items() if k.startswith("ship")) == 3
    assert sum(g["mpc"]["early_contacts"] for k, g in groups.items() if k.startswith("family")) == 1


def test_the_caused_roll_ratio_above_the_floor_leaves_out_the_small_heel_changes() -> None:
    # three cases: heel changes 0.05 deg (at or below the default 0.1 deg floor: "auto"
    # transfers at once) and 0.3, 0.6 deg; the instant release causes 0.2 deg on each
    floor_deg = math.degrees(LandingParams().caused_roll_floor_rad)
    changes, caused = [0.5 * floor_deg, 3.0 * floor_deg, 6.0 * floor_deg], [0.2, 0.05, 0.1]
    results = [
        {"case": {}, "runs": {"mpc": {"caused_roll_deg": a},
                              "mpc_instant_release": {"caused_roll_deg": 0.2,
                                                      "heel_change_deg": d}}}
        for a, d in zip(caused, changes, strict=True)
    ]  # fmt: skip
    comp = landing._caused_roll_comparisons(results, {"mpc": {}, "mpc_instant_release": {}})
    assert comp["caused_roll_over_instant_release[mpc]"]["n"] == 3
    above = comp["caused_roll_over_instant_release_above_floor[mpc]"]
    assert above["n"] == 2
    assert above["max"] == pytest.approx(0.5)  # 0.1 / 0.2; the 1.0 below the floor is left out


def test_the_wave_run_tells_the_mpc_the_swell_period_only_in_swell() -> None:
    cases = landing.sample_cases(8, seed=0)
    swell = next(c for c in cases if c["swell_enabled"])
    calm = next(c for c in cases if not c["swell_enabled"])
    cfg = landing.run_controller_config(swell, "mpc_wave", "daqp")
    assert cfg["estimator"]["wave_period_s"] == swell["swell_peak_period_s"]
    assert "estimator" not in landing.run_controller_config(calm, "mpc_wave", "daqp")
    assert "estimator" not in landing.run_controller_config(swell, "mpc", "daqp")
    assert "mpc_wave" not in landing.DEFAULT_RUNS
    sc = landing.build_case_scenario(swell, controller=cfg)
    from controller.estimator import WaveKalmanFilter
    from sim.closed_loop import make_controller

    assert isinstance(make_controller("mpc", sc).observer.filter, WaveKalmanFilter)


@pytest.fixture(scope="module")
def landing_processes(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("la") / "landing.json"
    rc = landing.main(
        ["--n", "2", "--workers", "2", "--runs", "mpc,static", "--duration-s", "10",
         "--quiet", "--out", str(out)]
    )  # fmt: skip
    assert rc == 0
    return _strict_json(out), out


def test_landing_json_has_the_expected_keys(landing_processes: tuple[dict, Path]) -> None:
    d, out = landing_processes
    assert d["benchmark"] == "landing"
    assert d["metadata"]["schema_version"] == SCHEMA_VERSION
    assert d["executor"] == {"executor": "processes", "workers": 2, "start_method": "spawn"}
    assert len(d["cases"]) == 2
    for i, res in enumerate(d["cases"]):
        assert res["case"] == landing.sample_cases(2)[i]  # the same cases for every run
        assert set(res["runs"]) == {"mpc", "static"}
        for r in res["runs"].values():
            assert "error" not in r, r.get("traceback")
            for key in (
                "landed",
                "touchdown_rel_velocity_m_s",
                "landing_time_ratio",
                "early_contact",
                "dropped_load",
                "residual_roll_deg",
                "duration_s",
            ):
                assert key in r  # fmt: skip
            assert r["duration_s"] == 10.0
    per = d["summary"]["per_run"]
    for name in ("mpc", "static"):
        p = per[name]
        assert p["runs"] == 2
        for key in ("abs_touchdown_rel_velocity_m_s", "landing_time_ratio", "residual_roll_deg"):
            assert set(p[key]) == {"n", "p50", "p95", "max"}
    assert {t["target"] for t in d["targets"]} >= {"early contacts", "dropped loads"}
    md = out.with_suffix(".md").read_text()
    assert "| mpc |" in md and "| static |" in md
    assert out.with_name("landing_cdf.png").stat().st_size > 0
    assert out.with_name("landing_hist.png").stat().st_size > 0


def test_landing_processes_equal_in_process(landing_processes: tuple[dict, Path]) -> None:
    d, _ = landing_processes
    case = d["cases"][1]["case"]
    here = landing.run_case(case, ("static",), duration_s=10.0)["runs"]["static"]
    there = d["cases"][1]["runs"]["static"]
    for key in ("touchdown_rel_velocity_m_s", "landing_time_s", "min_gap_m", "landed"):
        assert here[key] == there[key]


@pytest.mark.skipif(not _HAS_DASK, reason="dask.distributed is not installed (extra 'dask')")
def test_landing_on_a_local_dask_cluster(
    tmp_path: Path, landing_processes: tuple[dict, Path]
) -> None:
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
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        rc = landing.main(
            ["--n", "2", "--scheduler", address, "--runs", "mpc,static", "--duration-s", "10",
             "--quiet", "--no-plots", "--out", str(out)]
        )  # fmt: skip
    assert rc == 0
    d = _strict_json(out)
    assert d["executor"]["executor"] == "dask" and d["executor"]["workers"] == 1
    # the cluster computes exactly what the local processes computed
    local, _ = landing_processes
    for a, b in zip(d["cases"], local["cases"], strict=True):
        assert a["case"] == b["case"]
        for run in ("mpc", "static"):
            for key in ("touchdown_rel_velocity_m_s", "landing_time_s", "residual_roll_deg"):
                assert a["runs"][run][key] == b["runs"][run][key]


def test_the_oracle_runs_tell_the_mpc_the_latency_the_period_and_the_plant() -> None:
    cases = landing.sample_cases(8, seed=0)
    swell = next(c for c in cases if c["swell_enabled"])
    calm = next(c for c in cases if not c["swell_enabled"])
    for run in ("mpc_oracle", "mpc_scan_oracle"):
        est = landing.run_controller_config(swell, run, "daqp")["estimator"]
        assert est == {
            "wave_period_s": swell["swell_peak_period_s"],
            "gap_latency_s": swell["gap_latency_s"],
        }
        est = landing.run_controller_config(calm, run, "daqp")["estimator"]
        assert est == {"gap_latency_s": calm["gap_latency_s"]}
        seen = landing.run_case_draws(swell, run)
        assert (seen["gm_factor"], seen["inertia_factor"], seen["damping_factor"]) == (1, 1, 1)
        assert {k: v for k, v in seen.items() if not k.endswith("_factor")} == {
            k: v for k, v in swell.items() if not k.endswith("_factor")
        }
        plant = landing.build_case_scenario(seen).plant
        assert (plant.gm_factor, plant.inertia_factor, plant.damping_factor) == (1, 1, 1)
    assert swell["gm_factor"] != 1.0  # the case itself keeps its mismatch
    assert landing.run_case_draws(swell, "mpc") is swell
    assert "mpc_scan_oracle" in landing.SCANNER_RUNS
    assert "mpc_oracle" not in landing.SCANNER_RUNS
