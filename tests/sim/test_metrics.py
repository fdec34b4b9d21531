"""Metrics: the time-optimal closed form against brute force; metric definitions on known series."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.interface import Phase, Status
from ship_model.constants import G_M_S2
from sim.metrics import (
    TimeStats,
    compute_metrics,
    free_heel_rad,
    split_residual_roll,
    time_optimal_descent_s,
    transfer_caused_roll,
)


def _brute_force_descent_s(h: float, v: float, a: float, dt: float) -> float:
    """Discrete-time time-optimal descent: accelerate while the remaining height allows a stop."""
    x, s, t = 0.0, 0.0, 0.0
    while x < h:
        # largest speed from which we can still stop within the remaining height
        s_next = min(s + a * dt, v, math.sqrt(max(2.0 * a * (h - x), 0.0)))
        if s_next <= 0.0:
            s_next = min(a * dt, h - x) if h - x > 1e-12 else 0.0
            if s_next == 0.0:
                break
        x += 0.5 * (s + s_next) * dt
        s, t = s_next, t + dt
    return t


@pytest.mark.parametrize(
    ("h", "v", "a"), [(15.0, 1.5, 0.6), (2.0, 1.5, 0.6), (3.75, 1.5, 0.6), (0.3, 0.5, 2.0)]
)
def test_time_optimal_closed_form_matches_brute_force(h, v, a):
    exact = time_optimal_descent_s(h, v, a)
    brute = _brute_force_descent_s(h, v, a, 1e-4)
    assert brute == pytest.approx(exact, rel=2e-3)


def test_time_optimal_regimes_join_continuously():
    v, a = 1.5, 0.6
    h = v * v / a
    assert time_optimal_descent_s(h * (1 + 1e-12), v, a) == pytest.approx(
        time_optimal_descent_s(h * (1 - 1e-12), v, a), rel=1e-9
    )
    assert time_optimal_descent_s(15.0, 1.5, 0.6) == pytest.approx(12.5)  # 15/1.5 + 1.5/0.6
    assert time_optimal_descent_s(1.0, 10.0, 1.0) == pytest.approx(2.0)  # 2*sqrt(1/1)


def _series(n=2001, dt=0.01):
    t = np.arange(n) * dt
    return t


def _base_kwargs(t, gap, rope, heel, phases_at, mass=1000.0):
    ticks = np.arange(0, t.size, 5)
    return dict(
        t_s=t,
        gap_m=gap,
        rel_velocity_m_s=np.where(gap > 0, -0.1, 0.0),
        rope_force_n=rope,
        contact_force_n=np.where(gap < 0, -gap * 1e6, 0.0),
        heel_rad=heel,
        tick_step=ticks,
        tick_phase=np.array([phases_at(k) for k in ticks]),
        tick_status=np.full(ticks.size, int(Status.OK)),
        tick_fallback=np.zeros(ticks.size, dtype=bool),
        step_time_s=np.linspace(1e-6, 100e-6, ticks.size),
        solve_time_s=np.zeros(ticks.size),
        container_mass_kg=mass,
        start_height_m=1.0,
        max_speed_m_s=1.0,
        max_accel_m_s2=1.0,
        static_heel_final_rad=0.01,
        roll_period_s=5.0,
    )


def test_metrics_on_a_synthetic_landing():
    t = _series()
    w = 1000.0 * G_M_S2
    # gap falls linearly at 0.1 m/s to touch at t = 10 s, then stays 1 mm compressed
    gap = np.where(t < 10.0, 0.1 * (10.0 - t), -0.001)
    rope = np.where(t < 10.0, w, np.where(t < 11.0, w * (11.0 - t), 0.0))
    heel = np.where(t < 10.5, 0.0, 0.01 + 0.002 * np.sin(2 * np.pi * (t - 11.0) / 5.0))
    kw = _base_kwargs(t, gap, rope, heel, lambda k: Phase.APPROACH if k < 500 else Phase.TOUCHDOWN)
    m = compute_metrics(**kw)
    assert m.landed and not m.early_contact and not m.dropped_load
    assert m.landing_time_s == pytest.approx(10.0, abs=0.011)
    # interpolated within the contact step between -0.1 (gap 0.001) and 0 (gap -0.001)
    assert m.touchdown_rel_velocity_m_s == pytest.approx(-0.05, rel=0.01)
    assert m.time_optimal_s == pytest.approx(2.0)
    assert m.landing_time_ratio == pytest.approx(5.0, rel=0.01)
    # the approach ends with the tick at step 500 (t = 5 s): last approach step 499
    assert m.min_gap_m == pytest.approx(0.1 * (10.0 - 4.99), abs=1e-9)
    assert m.transferred and m.transfer_time_s == pytest.approx(10.98, abs=0.03)
    assert m.rope_force_after_transfer_max_n <= 0.02 * w + 1e-9
    assert m.transfer_before_contact_s == 0.0
    assert m.residual_roll_deg == pytest.approx(math.degrees(0.002), rel=0.01)
    assert m.peak_contact_force_n == pytest.approx(1000.0)
    assert m.step_time_all_us.max == pytest.approx(100.0)
    assert m.step_time_us.n == 0 and m.solve_time_us.n == 0  # no step solved a QP


def test_step_and_solve_times_are_over_the_steps_that_solved():
    """A step without a solve is not a 0 in the solve-time statistics (nor in the step time)."""
    t = _series()
    gap = np.where(t < 10.0, 0.1 * (10.0 - t), -0.001)
    w = 1000.0 * G_M_S2
    rope = np.where(t < 10.0, w, 0.0)
    kw = _base_kwargs(t, gap, rope, np.zeros_like(t), lambda k: Phase.APPROACH)
    m_ticks = kw["step_time_s"].size
    solve = np.zeros(m_ticks)
    solve[1::4] = 40e-6  # a quarter of the steps solved, in 40 us
    step = np.where(solve > 0, 90e-6, 5e-6)
    m = compute_metrics(**{**kw, "step_time_s": step, "solve_time_s": solve})
    n = int(np.count_nonzero(solve))
    assert m.solve_time_us.n == n and m.solve_time_us.median == pytest.approx(40.0)
    assert m.step_time_us.n == n and m.step_time_us.median == pytest.approx(90.0)
    assert m.step_time_all_us.n == m_ticks and m.step_time_all_us.median == pytest.approx(5.0)


def test_early_contact_and_dropped_load_are_detected():
    t = _series()
    w = 1000.0 * G_M_S2
    gap = np.where(t < 10.0, 0.1 * (10.0 - t), -0.001)
    # slack rope at t in [5, 6) while the container is 0.4..0.5 m up: a dropped load
    rope = np.where((t >= 5.0) & (t < 6.0), 0.0, np.where(t < 10.0, w, 0.0))
    heel = np.zeros_like(t)
    kw = _base_kwargs(t, gap, rope, heel, lambda k: Phase.APPROACH)
    m = compute_metrics(**kw)
    assert m.early_contact and m.dropped_load
    assert m.min_gap_m <= 0.0


def test_transfer_declared_before_contact_is_measured():
    t = _series()
    gap = np.where(t < 10.0, 0.1 * (10.0 - t), -0.001)
    phase = lambda k: Phase.APPROACH if k < 700 else Phase.LOAD_TRANSFER  # noqa: E731
    kw = _base_kwargs(t, gap, np.full(t.size, 9810.0), np.zeros(t.size), phase)
    m = compute_metrics(**kw)
    assert m.transfer_before_contact_s == pytest.approx(10.0 - 7.0, abs=0.011)


def test_no_contact_gives_nan_times_and_no_transfer():
    t = _series()
    gap = np.full(t.size, 2.0)
    kw = _base_kwargs(t, gap, np.full(t.size, 9810.0), np.zeros(t.size), lambda k: Phase.APPROACH)
    m = compute_metrics(**kw)
    assert not m.landed and math.isnan(m.landing_time_s) and not m.transferred
    assert m.to_dict()["landing_time_s"] is None


def test_time_stats():
    s = TimeStats.from_seconds(np.arange(1, 101) * 1e-6)
    assert s.median == pytest.approx(50.5) and s.max == pytest.approx(100.0) and s.n == 100
    assert 99.0 <= s.p99 <= 100.0
    assert math.isnan(TimeStats.from_seconds([]).median)


def _released_landing(release_step: int, relift_n: float = 0.0):
    """Touchdown at 10 s, the rope unloading linearly to 0 at 11 s, a re-tension pulse of
    ``relift_n`` at 15-15.5 s; RELEASED commanded from ``release_step`` on."""
    t = _series()
    w = 1000.0 * G_M_S2
    gap = np.where(t < 10.0, 0.1 * (10.0 - t), -0.001)
    rope = np.where(t < 10.0, w, np.where(t < 11.0, w * (11.0 - t), 0.0))
    rope = np.where((t >= 15.0) & (t < 15.5), relift_n, rope)

    def phase(k):
        if k >= release_step:
            return Phase.RELEASED
        return Phase.APPROACH if k < 900 else Phase.LOAD_TRANSFER

    kw = _base_kwargs(t, gap, rope, np.zeros_like(t), phase)
    return compute_metrics(**kw), w


def test_cycle_time_and_transfer_duration_on_a_synthetic_landing():
    m, w = _released_landing(release_step=1200)  # RELEASED at 12 s, the rope slack since 10.98 s
    assert m.released and m.release_time_s == pytest.approx(12.0)
    # the descent starts with the run (t = 0): the cycle time is the release's time
    assert m.cycle_time_s == pytest.approx(12.0)
    # touchdown at 10.0 s (interpolated first contact), rope <= 2 % of the weight at 10.98 s
    assert m.transfer_duration_s == pytest.approx(0.98, abs=0.011)
    assert m.transfer_duration_s == pytest.approx(m.transfer_time_s - m.landing_time_s)


def test_a_rope_that_takes_the_weight_back_before_release_transfers_after_it():
    # a bang-bang transfer: slack from 10.5 s, the weight back on the rope (90 %) over
    # 12-14 s, slack again from 14.5 s (linear 14-14.5 s), released at 16 s; transferred when
    # the rope reaches 2 % of the weight after the dip: 14 + 0.5 * (1 - 0.02/0.9) = 14.489 s
    t = _series()
    w = 1000.0 * G_M_S2
    gap = np.where(t < 10.0, 0.1 * (10.0 - t), -0.001)
    rope = np.where(t < 10.0, w, np.where(t < 10.5, w * (10.5 - t) / 0.5, 0.0))
    rope = np.where((t >= 12.0) & (t < 14.0), 0.9 * w, rope)
    rope = np.where((t >= 14.0) & (t < 14.5), 0.9 * w * (14.5 - t) / 0.5, rope)

    def phase(k):
        if k >= 1600:
            return Phase.RELEASED
        return Phase.APPROACH if k < 900 else Phase.LOAD_TRANSFER

    m = compute_metrics(**_base_kwargs(t, gap, rope, np.zeros_like(t), phase))
    assert m.transferred and m.transfer_time_s == pytest.approx(14.489, abs=0.011)
    assert m.transfer_duration_s == pytest.approx(4.489, abs=0.015)
    assert m.rope_force_after_transfer_max_n <= 0.02 * w
    # a re-tension by the deck below half the weight before the release does not move it
    rope_small = np.where((t >= 12.0) & (t < 14.0), 0.3 * w, rope)
    rope_small = np.where((t >= 14.0) & (t < 14.5), 0.0, rope_small)
    m = compute_metrics(**_base_kwargs(t, gap, rope_small, np.zeros_like(t), phase))
    assert m.transfer_time_s == pytest.approx(10.49, abs=0.011)


def test_release_waits_for_a_slack_rope():
    # RELEASED commanded at 10.5 s with half the weight still on the rope: the release (twistlocks
    # open, rope slack) is when the rope reaches the transfer threshold, 2 % of the weight
    m, w = _released_landing(release_step=1050)
    assert m.released
    assert m.release_time_s == pytest.approx(10.98, abs=0.011)
    assert m.release_time_s == pytest.approx(m.transfer_time_s)
    assert m.cycle_time_s == pytest.approx(m.release_time_s)


def test_a_release_on_a_rope_that_never_goes_slack_is_none():
    t = _series()
    w = 1000.0 * G_M_S2
    gap = np.where(t < 10.0, 0.1 * (10.0 - t), -0.001)
    rope = np.where(t < 10.0, w, 0.5 * w)  # half the weight stays on the rope
    phase = lambda k: Phase.APPROACH if k < 900 else Phase.RELEASED  # noqa: E731
    m = compute_metrics(**_base_kwargs(t, gap, rope, np.zeros_like(t), phase))
    assert not m.transferred and not m.released
    assert math.isnan(m.release_time_s) and math.isnan(m.cycle_time_s)
    assert math.isnan(m.transfer_duration_s)


def test_rope_force_after_transfer_and_after_release_are_kept_apart():
    # a re-tension pulse of 30 % of the weight for 0.5 s after the release
    m, w = _released_landing(release_step=1200, relift_n=0.3 * 1000.0 * G_M_S2)
    assert m.rope_force_after_transfer_max_n == pytest.approx(0.3 * w)
    assert m.rope_force_after_release_max_n == pytest.approx(0.3 * w)
    assert m.rope_retension_s == pytest.approx(0.5, abs=0.011)


def test_split_residual_roll_separates_superposed_rolls():
    # the run: a free roll B about the hanging heel's equilibrium, plus a roll A the transfer
    # caused (another phase), about the loaded static heel; the twin: the free roll alone
    t = np.arange(0.0, 40.0, 0.01)
    w = 2.0 * np.pi / 8.0
    a, b, phi_l, phi_h = 0.004, 0.007, -0.02, 0.001
    free = phi_h + b * np.cos(w * t + 0.3)
    heel = phi_l + a * np.cos(w * t - 1.1) + (free - phi_h)
    s = split_residual_roll(
        t_s=t,
        heel_rad=heel,
        free_heel_rad=np.concatenate([free, free[:50]]),  # a longer twin is cut to the run
        transfer_time_s=10.0,
        window_s=8.0,
        static_heel_rad=phi_l,
        free_static_heel_rad=phi_h,
    )
    assert s.caused_roll_deg == pytest.approx(math.degrees(a), rel=1e-4)
    assert s.free_roll_deg == pytest.approx(math.degrees(b), rel=1e-4)
    # the two phasors add: |A e^{-1.1i} + B e^{0.3i}|
    both = abs(a * np.exp(-1.1j) + b * np.exp(0.3j))
    assert s.residual_roll_deg == pytest.approx(math.degrees(both), rel=1e-4)
    assert s.window_s == pytest.approx(8.0)
    with pytest.raises(ValueError, match="free_heel_rad"):
        split_residual_roll(
            t_s=t,
            heel_rad=heel,
            free_heel_rad=free[:-1],
            transfer_time_s=10.0,
            window_s=8.0,
            static_heel_rad=phi_l,
            free_static_heel_rad=phi_h,
        )


def test_a_quick_transfer_causes_the_whole_heel_change(paper):
    # the static method's transfer takes half a second of a 16.7 s roll period: in the linear
    # roll it starts a free roll of |D| sin(x)/x, x = w*tau/2 (|D| the static heel change),
    # over whatever roll the ship already had (the paper's initial roll)
    from sim.closed_loop import make_controller, run

    res = run(paper, make_controller("static", paper), stop_after_contact_s=20.0)
    m = res.metrics
    s = transfer_caused_roll(res, paper)
    assert m.caused_roll_deg == s.caused_roll_deg and m.free_roll_deg == s.free_roll_deg
    d = abs(m.static_heel_final_deg - res.info["hanging_static_heel_final_deg"])
    assert m.heel_change_deg == pytest.approx(d, rel=1e-12)
    assert m.caused_roll_fraction == pytest.approx(s.caused_roll_deg / d, rel=1e-12)
    x = math.pi / res.info["roll_period_s"] * m.transfer_duration_s
    assert s.caused_roll_deg == pytest.approx(d * math.sin(x) / x, rel=0.02)
    assert s.residual_roll_deg == pytest.approx(m.residual_roll_deg)
    # the free roll is the paper's initial roll (1.5 deg from upright), damped: nonzero, below
    # its start amplitude about the hanging heel
    start_deg = abs(math.degrees(paper.roll.initial_heel_rad) - res.info["initial_static_heel_deg"])
    assert 0.1 < s.free_roll_deg < start_deg


class _HoldHoist:
    """The hoist held (speed 0): the container never lands, the ship rolls freely."""

    def reset(self) -> None:
        return None

    def step(self, measurement):
        from controller.interface import Command

        return Command(hoist_speed_ref_m_s=0.0, phase=Phase.APPROACH, status=Status.OK)


@pytest.mark.parametrize("name", ["paper", "swell", "busy_ship"])
def test_the_free_twin_is_the_plant_with_the_hoist_held(name):
    # the oracle: the full closed loop (1 ms plant, rope and container integrated) with the
    # hoist held; the twin integrates the ship alone at 20 ms. "No transfer causes no roll":
    # the split of the held run against the twin gives a caused roll of zero, up to the
    # twin's integration and interpolation error (measured 1.1e-5 deg), while the free roll
    # (the paper's initial roll, the swell, the other gantries' loads) is 0.2-1.5 deg
    import dataclasses

    from sim.closed_loop import run
    from sim.faults import FaultConfig
    from sim.plant import build_plant
    from sim.scenario import load_scenario

    sc = load_scenario(name)
    sc = sc.replace(sim=dataclasses.replace(sc.sim, duration_s=30.0))
    held = run(sc, _HoldHoist(), faults=FaultConfig())
    assert not held.metrics.landed
    P = build_plant(sc)
    t = held.series["t_s"]
    twin = free_heel_rad(P, sc, t)
    assert float(np.max(np.abs(twin - held.series["heel_rad"]))) < math.radians(5e-5)
    static = P.static_heel_rad(0.0, condition=-1)
    s = split_residual_roll(
        t_s=t,
        heel_rad=held.series["heel_rad"],
        free_heel_rad=twin,
        transfer_time_s=5.0,
        window_s=20.0,
        static_heel_rad=static,
        free_static_heel_rad=static,
    )
    assert s.caused_roll_deg < 5e-5
    assert s.free_roll_deg > 0.05


def test_a_run_without_a_transfer_has_no_caused_roll(paper):
    import dataclasses

    from sim.closed_loop import run

    sc = paper.replace(sim=dataclasses.replace(paper.sim, duration_s=5.0))
    m = run(sc, _HoldHoist()).metrics
    assert not m.transferred
    assert math.isnan(m.caused_roll_deg) and math.isnan(m.free_roll_deg)
    assert m.heel_change_deg > 0.5  # the box the ship would take: known, not caused
