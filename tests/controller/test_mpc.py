"""LandingController in the controller's own linear closed loop: landing, phases, load transfer."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import controller.mpc as mpc_module
from controller.config import MPCConfig
from controller.interface import Command, Measurement, Phase, Status, StepFlag
from controller.mpc import LandingController, max_viable_change
from controller.ship_state import MomentSchedule
from ship_model.constants import G_M_S2
from sim.task import bound_by_iterations


def _run(
    ctl: LandingController, plant, seconds_after_release: float = 20.0, corrupt=None
) -> tuple[list[Command], float]:
    bound_by_iterations(ctl)  # (the landing must not depend on the machine's load)
    cmds: list[Command] = []
    t_rel = math.nan
    for k in range(3000):
        m = plant.measure()
        if corrupt is not None:
            m = corrupt(k, m)
        cmd = ctl.step(m)
        cmds.append(cmd)
        if cmd.phase == Phase.RELEASED and math.isnan(t_rel):
            t_rel = plant.t_s
        if plant.t_s > t_rel + seconds_after_release:
            break
        plant.advance(cmd.hoist_speed_ref_m_s)
    return cmds, t_rel


def _time_optimal_descent_s(height_m: float, cfg: MPCConfig) -> float:
    v, a = cfg.hoist.max_lowering_speed_m_s, cfg.hoist.max_acceleration_m_s2
    return height_m / v + v / a if height_m > v * v / a else 2 * math.sqrt(height_m / a)


@pytest.mark.parametrize("backend", ["active_set", "daqp", "osqp"])
def test_lands_softly_without_early_contact_and_releases(backend: str, lin) -> None:
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend=backend)
    ctl = LandingController(cfg, lin.model())
    # rolling ship (deck +-0.18 m), an unknown steady moment, sensor noise
    k_roll = 1.04e9 * (2 * math.pi / lin.PERIOD_S) ** 2
    plant = lin.Plant(heel0_rad=0.02, steady_moment_n_m=0.003 * k_roll, seed=3)
    cmds, t_rel = _run(ctl, plant)
    assert math.isfinite(plant.contact_time_s)
    assert abs(plant.contact_vrel_m_s) <= 0.03
    # no early contact: the plant's first contact comes while the controller is landing
    # (approach or touchdown, never later), and touchdown is declared within a tick of it
    tick = int(plant.contact_time_s / cfg.dt_s)
    assert all(c.phase in (Phase.APPROACH, Phase.TOUCHDOWN) for c in cmds[: tick + 1])
    assert cmds[tick + 1].phase >= Phase.TOUCHDOWN
    assert not any(c.flags & StepFlag.LIFTOFF for c in cmds)
    assert math.isfinite(t_rel)
    # reasonably fast: within 1.6x the time-optimal descent of the same height
    assert plant.contact_time_s < 1.6 * _time_optimal_descent_s(plant.start_height_m, cfg)
    phases = [c.phase for c in cmds]
    assert phases == sorted(phases)  # APPROACH -> TOUCHDOWN -> LOAD_TRANSFER -> RELEASED
    statuses = {c.status for c in cmds}
    if backend != "osqp":
        # exact solves (the active-set solvers); with the gap weight 10 the plan rides the
        # envelope, and one tick in ~250 cannot meet it after a noisy estimate (measured: one
        # 0.9 mm/s slack, the same for slack weights 1e2..1e4, so a real infeasibility, not an
        # inexact penalty)
        slack = [c.slack_m for c in cmds if c.status == Status.CONSTRAINT_SLACK]
        assert statuses <= {Status.OK, Status.SOLVER_INACCURATE, Status.CONSTRAINT_SLACK}
        assert len(slack) <= 2 and max(slack, default=0.0) < 0.002
    else:
        # ADMM at its default 1e-4 tolerances lands a braking plan on the acceleration bound
        # and on the envelope only to about 1e-3: a tick or two in 500 flag that (measured:
        # one 1.1 mm/s slack, one clip), never more
        odd = [c for c in cmds if c.status not in (Status.OK, Status.SOLVER_INACCURATE)]
        assert len(odd) <= 3 and {c.status for c in odd} <= {
            Status.CONSTRAINT_SLACK,
            Status.COMMAND_LIMITED,
        }
        assert max(c.slack_m for c in cmds) < 0.005


@pytest.mark.parametrize("backend", ["active_set", "daqp", "osqp"])
def test_two_degrees_of_heel_ten_metres_up_lands_softly_and_never_early(backend, lin) -> None:
    """Closed loop on the linear model: from 2 deg initial heel (the deck at
    the landing point rolls +-0.31 m) and 10 m above the deck, touchdown |v_rel| < 0.02 m/s and
    the gap never below zero before touchdown; speed, acceleration and jerk limits hold."""
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend=backend)
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=math.radians(2.0), start_height_m=10.0, seed=7)
    cmds = []
    while len(cmds) < 400:
        cmd = ctl.step(plant.measure())
        cmds.append(cmd)
        plant.advance(cmd.hoist_speed_ref_m_s)
        if math.isfinite(plant.contact_time_s) and cmd.phase >= Phase.TOUCHDOWN:
            break
    assert math.isfinite(plant.contact_time_s)
    assert abs(plant.contact_vrel_m_s) < 0.02
    gaps = np.asarray(plant.gap_log)
    i_contact = int(round(plant.contact_time_s / (plant.dt_s / plant.substeps))) - 1
    assert gaps[:i_contact].min() > 0.0  # the first zero crossing is the contact
    tick = int(plant.contact_time_s / cfg.dt_s)
    # contact only while landing: in the approach or in touchdown (declared by the laser at
    # <= contact_gap_m, i.e. up to a centimetre before the contact itself)
    assert all(c.phase in (Phase.APPROACH, Phase.TOUCHDOWN) for c in cmds[: tick + 1])
    # after contact the rope end runs below the deck only by the relieved rope stretch until
    # the controller takes over (touchdown within a tick)
    assert gaps[i_contact:].min() > -lin.MASS_KG * G_M_S2 / plant.rope_stiffness_n_m - 1e-3
    r = np.array([c.hoist_speed_ref_m_s for c in cmds])
    du = np.diff(r)
    assert np.all(np.abs(r) <= cfg.hoist.max_lowering_speed_m_s)
    assert np.all(np.abs(du) <= cfg.hoist.max_acceleration_m_s2 * cfg.dt_s * (1 + 1e-12))
    assert np.all(np.abs(np.diff(du)) <= cfg.hoist.max_jerk_m_s3 * cfg.dt_s**2 * (1 + 1e-9))
    # the envelope is soft: with the gap weight 10 the plan rides it through the braking from
    # 1.5 m/s, and a few ticks cannot meet it exactly (measured: DAQP 3, OSQP 5, all 1-2.2 mm/s)
    slack = [c.slack_m for c in cmds if c.status == Status.CONSTRAINT_SLACK]
    assert len(slack) <= 6 and max(slack, default=0.0) < 0.004


def test_load_transfer_over_one_period_leaves_little_residual_roll(lin) -> None:
    """Calm ship: the only roll is what the landing causes. Ramp (1 period) vs sudden."""

    def residual(factor: float) -> tuple[float, float]:
        cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend="daqp")
        cfg = dataclasses.replace(
            cfg,
            landing=dataclasses.replace(
                cfg.landing, transfer_strategy="timed", transfer_period_factor=factor
            ),
        )
        ctl = LandingController(cfg, lin.model())
        plant = lin.Plant(heel0_rad=0.0, seed=5)
        cmds, t_rel = _run(ctl, plant, seconds_after_release=2 * lin.PERIOD_S)
        i_rel = int(round(t_rel / (plant.dt_s / plant.substeps)))
        heel_after = -lin.MASS_KG * G_M_S2 * lin.Y_M / plant.k_roll
        tail = np.asarray(plant.heel_log[i_rel:])
        # the weight ends on the deck and the rope never takes it back after release
        w = np.asarray(plant.weight_log[i_rel:])
        assert w.min() > 0.97 * lin.MASS_KG * G_M_S2
        return float(np.max(np.abs(tail - heel_after))), heel_after

    ramp, heel_after = residual(1.0)
    sudden, _ = residual(0.0)
    assert sudden > 0.5 * abs(heel_after)  # a sudden transfer rolls the ship by ~ the heel change
    assert ramp < 0.15 * sudden
    assert ramp < 0.002  # rad: under 2 cm of deck motion at the landing point


def test_gap_dropouts_and_outliers_are_survived(lin) -> None:
    rng = np.random.default_rng(11)

    def corrupt(k: int, m: Measurement) -> Measurement:
        u = rng.random()
        if u < 0.3:
            return dataclasses.replace(m, gap_m=math.nan)
        if u < 0.35 and m.gap_m > 0.5:
            return dataclasses.replace(m, gap_m=m.gap_m + rng.choice([-2.0, 3.0]))
        return m

    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend="daqp")
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=0.015, seed=8)
    cmds, t_rel = _run(ctl, plant, corrupt=corrupt)
    assert abs(plant.contact_vrel_m_s) <= 0.03 and math.isfinite(t_rel)
    tick = int(plant.contact_time_s / cfg.dt_s)
    assert all(c.phase in (Phase.APPROACH, Phase.TOUCHDOWN) for c in cmds[: tick + 1])
    seen = {c.status for c in cmds}
    assert Status.GAP_DROPOUT in seen and Status.OUTLIER_REJECTED in seen
    assert any(c.flags & StepFlag.GAP_OUTLIER for c in cmds)


def test_relinearisation_mid_approach_keeps_landing(lin) -> None:
    """Another gantry's load heels the ship mid-approach; the model is re-linearised."""
    lm = lin.model()
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend="osqp")
    ctl = LandingController(cfg, lm)
    plant = lin.Plant(heel0_rad=0.0, seed=2)
    pattern = (ctl.qp.A.indices.copy(), ctl.qp.A.indptr.copy(), ctl.qp.P.indices.copy())
    moment = -20000.0 * G_M_S2 * (-6.0)  # 20 t placed 6 m to starboard by another gantry
    heel_new = moment / plant.k_roll
    new_before = dataclasses.replace(
        lm.before,
        roll=dataclasses.replace(lm.before.roll, heel_rad=heel_new, moment_n_m=moment),
        deck_height_m=lm.before.deck_height_m + lin.Y_M * math.sin(heel_new),
        deck_slope_m_rad=lin.Y_M * math.cos(heel_new),
    )
    cmds = []
    for k in range(400):
        if k == 30:
            plant.steady_moment_n_m = moment
            ctl.set_operating_points(before=new_before)
        cmd = ctl.step(plant.measure())
        cmds.append(cmd)
        if math.isfinite(plant.contact_time_s):
            break
        plant.advance(cmd.hoist_speed_ref_m_s)
    assert np.array_equal(ctl.qp.A.indices, pattern[0])
    assert np.array_equal(ctl.qp.A.indptr, pattern[1])
    assert np.array_equal(ctl.qp.P.indices, pattern[2])
    assert ctl.observer.filter.model.op.heel_rad == pytest.approx(heel_new)
    assert abs(plant.contact_vrel_m_s) <= 0.03


def test_reset_makes_runs_repeat_exactly(lin) -> None:
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend="osqp")
    ctl = LandingController(cfg, lin.model())
    bound_by_iterations(ctl)  # (a wall-time deadline hit in one run only is not what is tested)
    plant = lin.Plant(seed=4)
    meas = []
    for _ in range(60):
        m = plant.measure()
        meas.append(m)
        plant.advance(ctl.step(m).hoist_speed_ref_m_s)
    ctl.reset()
    first = [ctl.step(m).hoist_speed_ref_m_s for m in meas]
    ctl.reset()
    second = [ctl.step(m).hoist_speed_ref_m_s for m in meas]
    assert first == second


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_the_construction_warm_up_leaves_no_trace(lin, backend, monkeypatch) -> None:
    """A controller built with the warm-up ticks (`controller.mpc.WARM_UP_TICKS`) and one built
    without, fed the same landing, give the same commands, field by field."""
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend=backend)
    warmed = LandingController(cfg, lin.model())
    monkeypatch.setattr(mpc_module, "WARM_UP_TICKS", 0)
    cold = LandingController(cfg, lin.model())
    for ctl in (warmed, cold):
        bound_by_iterations(ctl)
    _assert_same_landing(warmed, cold, lin.Plant(seed=4))


def _assert_same_landing(first, second, plant, ticks: int = 80) -> None:
    """``first`` and ``second`` fed the same measurements (``plant`` driven by ``first``'s
    commands) give the same commands, field by field."""
    for _ in range(ticks):
        m = plant.measure()
        a, b = first.step(m), second.step(m)
        assert (a.phase, a.status, a.flags, a.iterations, a.fallback) == (
            b.phase, b.status, b.flags, b.iterations, b.fallback,
        )  # fmt: skip
        assert a.hoist_speed_ref_m_s == b.hoist_speed_ref_m_s
        assert np.array_equal(a.plan_gap_m, b.plan_gap_m)
        plant.advance(a.hoist_speed_ref_m_s)


@pytest.mark.parametrize("backend", ["active_set", "daqp"])
def test_the_primer_leaves_no_trace(lin, backend) -> None:
    """``solver.prime_on_reset`` on and off, fed the same two landings with a `reset` between
    them, a carried swell and known moments, give the same commands, field by field, and the
    primer's stages are its own (`LandingController._prime`)."""
    ctls = []
    for prime in (True, False):
        cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend=backend)
        cfg = dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver, prime_on_reset=prime))
        ctl = LandingController(cfg, lin.model())
        bound_by_iterations(ctl)
        assert ctl.carry_swell(period_s=9.0, amplitude_rad=0.004, found_time_s=0.0)
        ctl.set_known_moments(
            MomentSchedule(
                time_s=np.array([0.0, 3.0, 6.0]), moment_n_m=np.array([0.0, 2.0e6, 2.0e6])
            )
        )
        ctls.append(ctl)
    primed, plain = ctls
    assert plain._primer is None and primed._primer is not None
    assert primed._primer._primer is None
    for name in ("planner", "observer", "supervisor", "guard", "clock", "swell"):
        assert getattr(primed._primer, name) is not getattr(primed, name)
    for landing in range(2):
        for ctl in ctls:
            ctl.reset()
        _assert_same_landing(primed, plain, lin.Plant(seed=5 + landing))
    assert primed.swell_period_s == plain.swell_period_s


def test_touchdown_returns_to_approach_on_liftoff(lin) -> None:
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend="daqp")
    ctl = LandingController(cfg, lin.model())
    w = lin.MASS_KG * G_M_S2
    t = 0.0
    v = -0.05
    for gap in np.linspace(0.3, 0.02, 30):
        # (the encoder speed follows the commands: a drive that does not would be flagged)
        v = ctl.step(Measurement(t, gap, 10.0 + gap, v, w)).hoist_speed_ref_m_s
        t += cfg.dt_s
    cmd = ctl.step(Measurement(t, 0.005, 10.005, -0.02, w))
    assert cmd.phase == Phase.TOUCHDOWN
    cmd = ctl.step(Measurement(t + 0.1, 0.2, 10.2, 0.0, w))  # the deck fell away
    assert cmd.phase == Phase.APPROACH and cmd.flags & StepFlag.LIFTOFF


def test_max_viable_change_closed_form() -> None:
    j = 0.02
    for margin in (0.0, 0.005, 0.02, 0.0199999, 0.05, 0.2, 1.0):
        u = max_viable_change(margin, j)
        added = u + sum(max(u - i * j, 0.0) for i in range(1, 200))
        assert added == pytest.approx(margin, abs=1e-12)
        u2 = u + 1e-6
        assert u2 + sum(max(u2 - i * j, 0.0) for i in range(1, 200)) > margin


def test_landing_mpc_from_the_b354_ship() -> None:
    from controller import Command, LandingMPC, LandingPoint, Measurement, MPCConfig
    from ship_model import RollModel, RollParams, load_ship

    ship = load_ship("b354")
    params = RollParams()
    point = LandingPoint(x_m=70.0, y_m=8.8, z_m=13.5, mass_kg=36000.0, water_level_m=-2.5)
    assert point.roll_params == params  # the default
    mpc = LandingMPC(ship, point, MPCConfig(dt_s=0.1, horizon_steps=50))
    assert mpc.config.backend == "active_set"  # the default
    lm = mpc.model
    loaded = ship.add_mass(36000.0, 70.0, 8.8, 13.5 + 0.5 * point.container_height_m)
    # the two operating points: the static heels before and after the weight is on the ship
    assert lm.before.heel_rad == pytest.approx(ship.static_heel_rad(0.0), abs=1e-12)
    assert lm.after.heel_rad == pytest.approx(loaded.static_heel_rad(0.0), rel=1e-9)
    assert lm.after.heel_rad < -0.01  # a 36 t weight to port heels her ~1.2 deg to port-down
    assert mpc.transfer_period_s == pytest.approx(RollModel(loaded, params).natural_period_s())
    # deck at the landing point: ship_model's deck elevation, and its heel slope
    deck = ship.deck_elevation_m(point.point_m, lm.before.heel_rad, water_level_m=-2.5)
    assert lm.before.deck_height_m == pytest.approx(float(deck))
    assert lm.before.deck_slope_m_rad == pytest.approx(8.8, rel=1e-6)  # upright: dz/dphi = y
    # another gantry puts 20 t at 6 m to starboard: re-linearised, same matrices
    P, A = mpc.qp.P.copy(), mpc.qp.A.copy()
    mpc.update_heeling_moment(-20000.0 * G_M_S2 * -6.0)
    assert mpc.model.before.heel_rad == pytest.approx(ship.static_heel_rad(20000.0 * G_M_S2 * 6.0))
    assert np.array_equal(mpc.qp.A.indices, A.indices)
    assert np.array_equal(mpc.qp.P.indices, P.indices)
    np.testing.assert_array_equal(mpc.qp.A.data, A.data)  # the roll is not a QP variable
    # and it steps (no CasADi in step; the command is sane)
    z0 = lm.before.deck_height_m + 12.0
    cmds = [mpc.step(Measurement(0.1 * k, 12.0 - 0.05 * k, z0 - 0.05 * k, -0.5)) for k in range(5)]
    assert all(isinstance(c, Command) for c in cmds)
    assert all(c.status == Status.OK and c.hoist_speed_ref_m_s < 0 for c in cmds)


def test_bad_landing_points_raise() -> None:
    from controller import ConfigError, LandingPoint

    with pytest.raises(ConfigError, match="landing_point.mass_kg"):
        LandingPoint(70.0, 8.8, 13.5, mass_kg=-1.0)
    with pytest.raises(ConfigError, match="landing_point.z_m"):
        LandingPoint(70.0, 8.8, 0.0, mass_kg=36000.0)
    with pytest.raises(ConfigError, match="landing_point.container_height_m"):
        LandingPoint(70.0, 8.8, 13.5, mass_kg=36000.0, container_height_m=20.0)


@pytest.mark.parametrize("heel0_deg", [-2.0, 2.0])
def test_after_release_the_hook_pays_out_the_deck_fall_and_holds(lin, heel0_deg) -> None:
    """A rolling deck at release: the hook is lowered by the deck's predicted fall plus a
    margin and held; the roll never tensions the rope again (the weight stays on the deck).
    A deck that falls away under the held hook takes the container with it and tensions the
    rope; one that rises slackens it."""
    # the instant transfer leaves the ship rolling by the heel change (~1.3 deg): the deck
    # falls by up to twice the deck slope times that after the release
    cfg = MPCConfig.from_dict(
        {"dt_s": 0.1, "horizon_steps": 50, "landing": {"transfer_strategy": "instant"}}
    )
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=math.radians(heel0_deg), seed=9)
    cmds, t_rel = _run(ctl, plant, seconds_after_release=2 * lin.PERIOD_S)
    assert math.isfinite(t_rel)
    sub = plant.dt_s / plant.substeps
    i_rel = int(round(t_rel / sub))
    slack = ctl.release_slack_m
    deck = _deck_m(plant, lin)
    fall = float(deck[i_rel] - np.min(deck[i_rel:]))
    assert fall > 0.1  # the deck does fall after release (a genuine test of the slack)
    assert slack >= fall  # the slack covers the deck's fall that followed
    w = np.asarray(plant.weight_log[i_rel:])
    assert w.min() > 0.99 * lin.MASS_KG * G_M_S2  # the rope never took load again
    released = [c for c in cmds if c.phase == Phase.RELEASED]
    assert all(c.hoist_speed_ref_m_s == 0.0 for c in released[-50:])  # it holds
    # the hook went down by the slack (the jerk-limited stop from the deck-following speed at
    # release adds a few centimetres)
    hook = np.asarray(plant.gap_log) + deck
    lowered = float(hook[i_rel] - hook[-1])
    assert slack <= lowered <= slack + 0.1
    assert all(not c.fallback and c.status == Status.OK for c in released)


def _deck_m(plant, lin) -> np.ndarray:
    """The deck height at the landing point per sub-step (the plant's own geometry)."""
    heel = np.asarray(plant.heel_log)
    w = np.asarray(plant.weight_log)
    return lin.DECK_M + lin.Y_M * heel - lin.SINKAGE_M_N * w


def test_a_transfer_timed_to_the_roll_cancels_the_roll_already_there(lin) -> None:
    """The ship still rolls at touchdown (1 deg initial heel): the ramp timed and sized against
    that roll leaves a fraction of what a ramp started at once leaves (linear model)."""

    def residual(timing: bool) -> tuple[float, tuple]:
        cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
        cfg = dataclasses.replace(
            cfg,
            landing=dataclasses.replace(
                cfg.landing, transfer_strategy="timed", transfer_timing=timing
            ),
        )
        ctl = LandingController(cfg, lin.model())
        plant = lin.Plant(heel0_rad=math.radians(1.0), seed=5)
        _cmds, t_rel = _run(ctl, plant, seconds_after_release=lin.PERIOD_S)
        i_rel = int(round(t_rel / (plant.dt_s / plant.substeps)))
        heel_after = -lin.MASS_KG * G_M_S2 * lin.Y_M / plant.k_roll
        tail = np.asarray(plant.heel_log[i_rel:])
        return float(np.max(np.abs(tail - heel_after))), ctl.transfer_plan

    untimed, plan0 = residual(False)
    timed, plan1 = residual(True)
    assert untimed > math.radians(0.3)  # the roll left over from the start is still there
    assert timed < 0.25 * untimed
    assert plan0[1] == pytest.approx(lin.PERIOD_S, rel=0.05)  # the one-period ramp
    assert plan1[1] < plan0[1] and plan1[2] > 0.0  # a shorter ramp, planned on the roll
