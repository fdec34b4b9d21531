"""Fault detectors: time-stamp-aware prediction, frozen laser, drive tracking, the backend hook.

Each detector is held against an independent expectation: a plain numpy Kalman filter
discretised (``expm``, Van Loan) at each true interval; a closed loop on the controller's own
linear plant (`conftest.LinearLandingPlant`) with the fault injected in the measurement or the
drive, checked on the plant's true contact and on the plans' own speed references.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from controller.config import EstimatorParams, MPCConfig
from controller.estimator import KalmanFilter, Sensor
from controller.interface import Measurement, Phase, Status, StepFlag
from controller.mpc import LandingController
from controller.prediction import build_prediction_model
from ship_model.errors import ConfigError
from sim.task import bound_by_iterations

DT, TAU = 0.1, 0.15


# ---------------------------------------------------------------------------- time stamps
def _continuous(lin, p: EstimatorParams):
    """The estimator's continuous model, written out independently of the filter."""
    op = lin.model().before
    A = np.asarray(op.roll.A, dtype=float)
    b2 = float(np.asarray(op.roll.B, dtype=float)[1, 0])
    Ac = np.zeros((5, 5))
    Ac[0, 1] = 1.0
    Ac[1, 0], Ac[1, 1], Ac[1, 2] = A[1, 0], A[1, 1], -A[1, 0]
    Ac[3, 4] = 1.0
    Ac[4, 4] = -1.0 / TAU
    Bc = np.zeros((5, 2))
    Bc[4, 0] = 1.0 / TAU
    Bc[1, 1] = b2
    G = np.zeros((5, 3))
    G[1, 0] = G[2, 1] = G[4, 2] = 1.0
    Qc = np.diag(
        [
            p.roll_acceleration_noise_rad_s2**2,
            p.disturbance_walk_rad**2,
            p.hoist_acceleration_noise_m_s2**2,
        ]
    )
    return op, Ac, Bc, G @ Qc @ G.T


def _discretise(Ac, Bc, W, tau_s):
    n, m = Ac.shape[0], Bc.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = Ac, Bc
    E = scipy.linalg.expm(M * tau_s)
    V = np.zeros((2 * n, 2 * n))
    V[:n, :n], V[:n, n:], V[n:, n:] = -Ac, W, Ac.T
    F = scipy.linalg.expm(V * tau_s)
    Ad = F[n:, n:].T
    return E[:n, :n], E[:n, n:], Ad @ F[:n, n:]


def test_split_interval_in_samples_and_substeps(lin) -> None:
    kf = KalmanFilter(build_prediction_model(lin.model().before, DT, TAU), EstimatorParams())
    assert kf.split_interval(DT) == (1, 0)
    assert kf.split_interval(0.137) == (1, 37)
    assert kf.split_interval(0.063) == (0, 63)
    assert kf.split_interval(0.25) == (2, 50)


def test_irregular_time_stamps_give_the_filter_run_on_the_true_intervals(lin) -> None:
    """Intervals of 60..140 ms (a 1 ms grid, as the simulator's latency jitter makes): the
    filter predicting in samples + sub-steps equals a Kalman filter discretised at each true
    interval by expm (and its covariance too)."""
    p = EstimatorParams(innovation_gate_sigma=1000.0)
    model = build_prediction_model(lin.model().before, DT, TAU)
    kf = KalmanFilter(model, p)
    op, Ac, Bc, W = _continuous(lin, p)
    H = np.zeros((3, 5))
    H[0, 3] = 1.0  # position
    H[1, 4] = 1.0  # speed
    H[2, 0], H[2, 3] = -op.deck_slope_m_rad, 1.0  # gap now
    # the laser reads the gap gap_latency_s ago: x(t - L) = Phi(L)^-1 (x(t) - Gamma(L) u)
    Phi_L, Gam_L, _ = _discretise(Ac, Bc, W, p.gap_latency_s)
    assert p.gap_latency_s > 0.0
    H[2] = H[2] @ np.linalg.inv(Phi_L)
    R = [p.hoist_position_noise_m**2, p.hoist_speed_noise_m_s**2, p.gap_noise_m**2]
    rng = np.random.default_rng(11)
    kf.initialize(20.0, -0.5)
    x = kf.x.copy()
    P = kf.P
    for _ in range(40):
        tau = int(rng.integers(60, 141)) * 1e-3
        r = float(rng.uniform(-1.0, 0.0))
        z, v = 20.0 + rng.normal() * 0.05, -0.5 + rng.normal() * 0.05
        gap = z - op.deck_height_m + rng.normal() * 0.02
        steps, sub = kf.split_interval(tau)
        kf.filter_step(r, 0.0, steps, gap, z, v, substeps=sub)
        Ad, Bd, Qd = _discretise(Ac, Bc, W, tau)
        x = Ad @ x + Bd @ np.array([r, 0.0])
        P = Ad @ P @ Ad.T + Qd
        off = [0.0, 0.0, -op.deck_height_m - H[2] @ Gam_L @ np.array([r, 0.0])]
        for h, rr, o, y in zip(H, R, off, (z, v, gap), strict=True):
            S = h @ P @ h + rr
            K = P @ h / S
            x = x + K * (y - (h @ x + o))
            P = P - np.outer(K, h @ P)
    np.testing.assert_allclose(kf.x, x, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(kf.P, P, rtol=1e-6, atol=1e-12)


def test_nominal_stamps_keep_the_steady_path(lin) -> None:
    """A regular stamp is one whole sample: the hot path is unchanged."""
    kf = KalmanFilter(build_prediction_model(lin.model().before, DT, TAU), EstimatorParams())
    assert kf.split_interval(0.1 + 1e-15) == (1, 0)
    assert kf.predicted_measurement(Sensor.POSITION) == 0.0


# ---------------------------------------------------------------------------- closed loops
def _land(ctl, plant, corrupt=None, drive=None, max_steps: int = 600):
    bound_by_iterations(ctl)  # (the landing must not depend on the machine's load)
    cmds = []
    for k in range(max_steps):
        m = plant.measure()
        if corrupt is not None:
            m = corrupt(k, m)
        cmd = ctl.step(m)
        cmds.append(cmd)
        if cmd.phase >= Phase.LOAD_TRANSFER:
            break
        plant.advance(cmd.hoist_speed_ref_m_s if drive is None else drive(cmd))
    return cmds


def test_a_frozen_laser_is_flagged_within_its_window_and_the_approach_ends_in_a_creep(
    lin,
) -> None:
    """The laser freezes 4 m above the deck and never recovers. Expected: GAP_FROZEN within
    ``frozen_gap_window_s`` (plus one tick) of the freeze, never before; the approach ends in
    the blind creep (TOUCHDOWN before the plant's first contact); the container meets the deck
    no faster than the envelope's touchdown speed plus the pessimistic margin allows."""
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=0.01, seed=4)
    frozen: dict[str, float] = {}

    def corrupt(k: int, m: Measurement) -> Measurement:
        if "t" not in frozen and m.gap_m is not None and m.gap_m < 4.0:
            frozen["t"], frozen["gap"] = m.time_s, m.gap_m
        if "t" in frozen and m.time_s > frozen["t"]:
            return Measurement(
                m.time_s, frozen["gap"], m.hoist_position_m, m.hoist_speed_m_s, m.rope_force_n
            )
        return m

    cmds = _land(ctl, plant, corrupt)
    t = np.array([k * DT for k in range(len(cmds))])
    fl = np.array([c.flags for c in cmds])
    is_frozen = (fl & StepFlag.GAP_FROZEN) != 0
    assert not is_frozen[t <= frozen["t"] + 1e-9].any()
    t_flag = t[np.argmax(is_frozen)]
    assert is_frozen.any() and t_flag <= frozen["t"] + cfg.measurement.frozen_gap_window_s + DT
    assert all(
        c.status == Status.BAD_MEASUREMENT for c, f in zip(cmds, is_frozen, strict=True) if f
    )
    # the creep: TOUCHDOWN (flagged blind) before the plant touched the deck
    assert math.isfinite(plant.contact_time_s)
    tick = int(plant.contact_time_s / DT)
    assert cmds[tick].phase == Phase.TOUCHDOWN and cmds[tick].flags & StepFlag.BLIND_TOUCHDOWN
    assert abs(plant.contact_vrel_m_s) <= cfg.landing.touchdown_speed_m_s + 0.03
    # the commanded closing speed near the deck is the creep's, not the approach's
    v_deck_max = lin.Y_M * 0.01 * 2 * math.pi / lin.PERIOD_S
    near = [c.hoist_speed_ref_m_s for c in cmds[tick - 3 : tick + 1]]
    assert min(near) >= -(cfg.landing.touchdown_speed_m_s + 0.05 + v_deck_max)


def test_a_fault_free_landing_raises_no_detector(lin) -> None:
    ctl = LandingController(MPCConfig(dt_s=0.1, horizon_steps=50), lin.model())
    plant = lin.Plant(heel0_rad=0.02, seed=3)
    cmds = _land(ctl, plant)
    bad = StepFlag.GAP_FROZEN | StepFlag.DRIVE_FAULT | StepFlag.BLIND_TOUCHDOWN
    assert not any(c.flags & bad for c in cmds)
    assert ctl.plan_acceleration_scale == 1.0 and not ctl.drive_fault


class _HalfAccelerationDrive:
    """The drive's acceleration limited to half the configured one (a rate limit on the
    reference it follows)."""

    def __init__(self, cfg: MPCConfig) -> None:
        self.step = 0.5 * cfg.hoist.max_acceleration_m_s2 * cfg.dt_s
        self.r = 0.0

    def __call__(self, cmd) -> float:
        e = cmd.hoist_speed_ref_m_s - self.r
        self.r += min(max(e, -self.step), self.step)
        return self.r


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_a_halved_acceleration_drive_is_flagged_and_the_plan_bound_falls(backend, lin) -> None:
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50, backend=backend)
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=0.01, seed=6)
    drive = _HalfAccelerationDrive(cfg)
    cmds = _land(ctl, plant, drive=drive)
    flagged = [i for i, c in enumerate(cmds) if c.flags & StepFlag.DRIVE_FAULT]
    assert flagged and flagged[0] < 40  # within the first 4 s of the descent
    assert cmds[flagged[0]].status == Status.DRIVE_FAULT
    frac = cfg.estimator.drive_fault_acceleration_fraction
    assert ctl.plan_acceleration_scale == frac
    # every later fresh plan's speed reference changes by at most the scaled bound per step
    du_max = cfg.hoist.max_acceleration_m_s2 * cfg.dt_s * frac
    for c in cmds[flagged[0] + 2 :]:
        if c.plan_speed_ref_m_s.size > 2 and not c.fallback:
            steps = np.diff(np.asarray(c.plan_speed_ref_m_s[:-1]))
            assert np.max(np.abs(steps[1:])) <= du_max * (1 + 1e-3) + 1e-6
    # no early contact: the plant's first contact is in TOUCHDOWN
    assert math.isfinite(plant.contact_time_s)
    assert cmds[int(plant.contact_time_s / DT)].phase == Phase.TOUCHDOWN
    # a reset forgets the fault
    ctl.reset()
    assert ctl.plan_acceleration_scale == 1.0 and not ctl.drive_fault


def test_a_stuck_drive_gets_a_stop_command_and_a_status(lin) -> None:
    """The drive ignores the reference (stands still) from 2 s to 4 s: the controller says
    DRIVE_FAULT and ramps its reference to the measured speed (~0), it does not keep
    demanding speed (no wind-up)."""
    cfg = MPCConfig(dt_s=0.1, horizon_steps=50)
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=0.0, seed=2)
    state = {"k": 0}

    def drive(cmd) -> float:
        state["k"] += 1
        return 0.0 if 20 <= state["k"] < 40 else cmd.hoist_speed_ref_m_s

    cmds = _land(ctl, plant, drive=drive, max_steps=45)
    during = cmds[20:41]
    assert any(c.status == Status.DRIVE_FAULT for c in during)
    hold = [i for i in range(20, 41) if cmds[i].flags & StepFlag.DECELERATING]
    assert hold, "no hold command while the drive stood still"
    refs = [cmds[i].hoist_speed_ref_m_s for i in range(hold[0], 41)]
    assert all(b >= a - 1e-12 for a, b in zip(refs, refs[1:], strict=False))  # ramps to a stop
    assert refs[-1] > -0.6


# ---------------------------------------------------------------------------- backend hook
def test_set_backend_installs_a_wrapper_and_checks_it(lin) -> None:
    ctl = LandingController(MPCConfig(dt_s=0.1, horizon_steps=50), lin.model())
    inner = ctl.backend
    calls = []

    class Counting:
        qp = ctl.qp

        def solve(self, x0, free_from=None):
            calls.append(1)
            return inner.solve(x0, free_from)

        def reset(self):
            inner.reset()

        def update_matrices(self):
            inner.update_matrices()

    assert ctl.set_backend(Counting()) is inner
    plant = lin.Plant(seed=1)
    for _ in range(5):
        cmd = ctl.step(plant.measure())
        plant.advance(cmd.hoist_speed_ref_m_s)
    assert len(calls) == 5
    with pytest.raises(ConfigError, match="backend"):
        ctl.set_backend(object())
    other = LandingController(MPCConfig(dt_s=0.1, horizon_steps=50), lin.model())
    with pytest.raises(ConfigError, match="LandingQP"):
        ctl.set_backend(other.backend)


@pytest.mark.parametrize("modelled", [True, False])
def test_laser_latency_is_compensated(lin, modelled: bool) -> None:
    """A descent at 1.5 m/s on a rolling ship, the laser 60 ms late (exact, noise-free readings
    of the gap 60 ms ago from a 1 ms simulation of the model): with the latency in the filter
    the gap estimate now is right to a millimetre; without, it is off by about v*L = 9 cm
    for a while (the heel states take it) -- the check can fail."""
    lat = 0.06
    p = EstimatorParams(gap_latency_s=lat if modelled else 0.0, innovation_gate_sigma=1000.0)
    op, Ac, Bc, W = _continuous(lin, p)
    kf = KalmanFilter(build_prediction_model(op, DT, TAU), p)
    fine = 1e-3
    Ad1, Bd1, _ = _discretise(Ac, Bc, W, fine)
    c = op.deck_slope_m_rad
    x = np.array([0.02, 0.0, 0.0, 25.0, 0.0])
    hist = []  # true gap at each ms
    n_lat = int(round(lat / fine))
    kf.initialize(25.0, 0.0)
    errors = []
    for k in range(120):  # 12 s
        r = -1.5 if k >= 5 else 0.0
        for _ in range(int(round(DT / fine))):
            hist.append(x[3] - op.deck_height_m - c * x[0])
            x = Ad1 @ x + Bd1 @ np.array([r, 0.0])
        gap_now = x[3] - op.deck_height_m - c * x[0]
        laser = hist[-n_lat]  # the gap L ago
        kf.filter_step(r, 0.0, 1, laser, x[3], x[4])
        if k >= 40:  # after the roll states have converged, while descending at 1.5 m/s
            errors.append(kf.gap_m() - gap_now)
    assert abs(x[4] + 1.5) < 1e-3
    worst = max(abs(e) for e in errors)
    if modelled:
        assert worst < 2e-3
    else:
        assert worst > 0.03


def test_a_slow_drive_is_identified_and_the_plan_allows_for_it(lin) -> None:
    """The drive's speed loop 3x slower than configured (0.45 s against 0.15 s): the lag is
    identified from the encoder to a few per cent, and starting the plan and the creep where
    the slower drive will take the container lands softer than ignoring it (measured on this
    plant, the QP rebuild off: -0.075 m/s against -0.137 m/s; the deck rises at ~4 cm/s at
    contact)."""
    out = {}
    for factor in (5.0, 1.0):  # identification on / off
        est = EstimatorParams(drive_lag_max_factor=factor, drive_lag_replan_factor=100.0)
        cfg = MPCConfig(dt_s=0.1, horizon_steps=50, estimator=est)
        ctl = LandingController(cfg, lin.model())
        plant = lin.Plant(heel0_rad=0.02, seed=3, drive_lag_s=0.45)
        cmds = _land(ctl, plant)
        assert ctl.drive_fault
        assert math.isfinite(plant.contact_time_s)
        assert cmds[int(plant.contact_time_s / DT)].phase == Phase.TOUCHDOWN  # not early
        out[factor] = (ctl.drive_lag_estimate_s, plant.contact_vrel_m_s)
    assert out[5.0][0] == pytest.approx(0.45, rel=0.05)
    assert (
        out[1.0][0] == MPCConfig(dt_s=0.1, horizon_steps=50).hoist.drive_lag_s
    )  # off: the configured lag
    assert abs(out[5.0][1]) < abs(out[1.0][1]) - 0.03


def test_the_plan_is_rebuilt_on_the_identified_lag_and_reset_restores_it(lin) -> None:
    """The same slow drive with the QP rebuilt on the identified lag (the default): the plan
    predicts the slow drive and lands softer than the height shift alone (the rebuild off);
    `reset` puts the configured lag back. Oracle: the landing with the true lag configured
    (measured: -0.050 m/s rebuilt, -0.075 shift only, -0.022 known; the rebuilt plan still
    brakes at the flagged drive's reduced acceleration and ends in the creep)."""
    tau0 = MPCConfig(dt_s=0.1, horizon_steps=50).hoist.drive_lag_s
    out = {}
    for label, est, hoist_lag in (
        ("rebuild", EstimatorParams(), tau0),
        ("shift only", EstimatorParams(drive_lag_replan_factor=100.0), tau0),
        ("known", EstimatorParams(), 0.45),
    ):
        cfg = MPCConfig(
            dt_s=0.1,
            horizon_steps=50,
            estimator=est,
            hoist=dataclasses.replace(MPCConfig().hoist, drive_lag_s=hoist_lag),
        )
        ctl = LandingController(cfg, lin.model())
        plant = lin.Plant(heel0_rad=0.02, seed=3, drive_lag_s=0.45)
        cmds = _land(ctl, plant)
        assert math.isfinite(plant.contact_time_s)
        assert cmds[int(plant.contact_time_s / DT)].phase == Phase.TOUCHDOWN  # not early
        out[label] = plant.contact_vrel_m_s
        if label == "rebuild":
            assert ctl.qp.model.drive_lag_s == pytest.approx(0.45, rel=0.1)
            # (rebuilt again only when the estimate moves by the replan factor, 1.25)
            assert 0.8 < ctl.qp.model.drive_lag_s / ctl.drive_lag_estimate_s < 1.25
            ctl.reset()
            assert ctl.qp.model.drive_lag_s == tau0
        if label == "shift only":
            assert ctl.qp.model.drive_lag_s == tau0
    assert abs(out["rebuild"]) < abs(out["shift only"]) - 0.01
    assert abs(out["rebuild"]) < abs(out["known"]) + 0.04


def _drifting_laser(plant, rate_m_s: float, start_s: float, inclinometer: bool, seed: int = 5):
    """The measurement with the laser reading ``rate_m_s`` per second long from ``start_s``,
    and the plant's heel from an inclinometer (5e-4 rad noise) when ``inclinometer``."""
    rng = np.random.default_rng(seed)

    def corrupt(k, m: Measurement) -> Measurement:
        gap = m.gap_m
        if gap is not None and m.time_s > start_s:
            gap += rate_m_s * (m.time_s - start_s)
        heel = float(plant.roll[0]) + 5e-4 * rng.normal() if inclinometer else math.nan
        return Measurement(
            m.time_s, gap, m.hoist_position_m, m.hoist_speed_m_s, m.rope_force_n, heel
        )

    return corrupt


@pytest.mark.parametrize(("rate_m_s", "inclinometer"), [(0.0, True), (0.01, True), (0.01, False)])
def test_a_drifting_laser_is_caught_by_the_inclinometer_and_not_without(
    lin, rate_m_s: float, inclinometer: bool
) -> None:
    """A laser drifting to read 1 cm/s long from 2 s. With an inclinometer the laser-free
    filter disagrees, GAP_DRIFT is flagged and the approach ends in the creep (contact in
    TOUCHDOWN, soft); without fault it is never flagged. Without the inclinometer nothing can
    tell the drift from the ship heeling away: the contact comes early (the limitation the
    design's sensors have, see controller/README.md)."""
    cfg = MPCConfig(
        dt_s=0.1, horizon_steps=50, estimator=EstimatorParams(heel_latency_s=0.0)
    )  # the heel read at once
    ctl = LandingController(cfg, lin.model())
    plant = lin.Plant(heel0_rad=0.02, seed=3)
    cmds = _land(ctl, plant, corrupt=_drifting_laser(plant, rate_m_s, 2.0, inclinometer))
    flagged = [c for c in cmds if c.flags & StepFlag.GAP_DRIFT]
    assert math.isfinite(plant.contact_time_s)
    phase_at_contact = cmds[int(plant.contact_time_s / DT)].phase
    if rate_m_s == 0.0:
        assert not flagged
        assert phase_at_contact == Phase.TOUCHDOWN
    elif inclinometer:
        assert flagged and flagged[0].status == Status.BAD_MEASUREMENT
        assert phase_at_contact == Phase.TOUCHDOWN
        assert abs(plant.contact_vrel_m_s) < 0.04
    else:
        assert not flagged
        assert phase_at_contact == Phase.APPROACH  # early: undetectable with laser + encoder
