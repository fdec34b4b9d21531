"""The wave filter (``estimator.wave_period_s``): an independent Kalman filter on the same
augmented model, the deck speed under swell against the filter without the wave, a free roll,
configuration, and a closed-loop landing in the simulator's swell."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from controller.config import ConfigError, EstimatorParams, MPCConfig
from controller.estimator import KalmanFilter, Sensor, WaveKalmanFilter, make_filter
from controller.prediction import build_prediction_model
from sim.swell import make_swell_components

DT, TAU = 0.1, 0.15


def _model(lin):
    return build_prediction_model(lin.model().before, DT, TAU)


def _reference_matrices(model, p: EstimatorParams):
    """The augmented model written out from the roll's A, B (not from the estimator's code)."""
    A = np.asarray(model.op.roll.A, dtype=float)
    b2 = float(np.asarray(model.op.roll.B, dtype=float)[1, 0])
    wn = 2 * math.pi / p.wave_period_s
    z = p.wave_damping_ratio
    # x = [dphi, p, d, z, v, w, w']
    Ac = np.array(
        [
            [0, 1, 0, 0, 0, 0, 0],
            [A[1, 0], A[1, 1], -A[1, 0], 0, 0, -A[1, 0], 0],
            [0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 1, 0, 0],
            [0, 0, 0, 0, -1 / TAU, 0, 0],
            [0, 0, 0, 0, 0, 0, 1],
            [0, 0, 0, 0, 0, -(wn**2), -2 * z * wn],
        ],
        dtype=float,
    )
    Bc = np.zeros((7, 2))
    Bc[4, 0], Bc[1, 1] = 1 / TAU, b2
    noise = np.zeros(7)
    noise[1] = p.roll_acceleration_noise_rad_s2**2
    noise[2] = p.disturbance_walk_rad**2
    noise[4] = p.hoist_acceleration_noise_m_s2**2
    noise[6] = 4 * z * wn**3 * p.wave_moment_std_rad**2
    W = np.diag(noise)
    F = scipy.linalg.expm(Ac * DT)
    Gam, _ = scipy.integrate.quad_vec(lambda s: scipy.linalg.expm(Ac * s) @ Bc, 0.0, DT)
    Q, _ = scipy.integrate.quad_vec(
        lambda s: scipy.linalg.expm(Ac * s) @ W @ scipy.linalg.expm(Ac.T * s), 0.0, DT, epsabs=1e-16
    )
    return F, Gam, 0.5 * (Q + Q.T)


def test_wave_filter_equals_an_independent_kalman_filter(lin) -> None:
    """Same measurements, same estimate and covariance as a textbook filter on the model."""
    p = EstimatorParams(
        wave_period_s=9.0,
        gap_latency_s=0.0,
        heel_latency_s=0.0,
        steady_state_tolerance=0.0,
        innovation_gate_sigma=1000.0,
    )
    model = _model(lin)
    kf = WaveKalmanFilter(model, p)
    F, Gam, Q = _reference_matrices(model, p)
    op = model.op
    c = op.deck_slope_m_rad
    H = {
        Sensor.POSITION: np.eye(7)[3],
        Sensor.SPEED: np.eye(7)[4],
        Sensor.GAP: np.array([-c, 0, 0, 1, 0, 0, 0.0]),
        Sensor.HEEL: np.eye(7)[0],
    }
    R = {
        Sensor.POSITION: p.hoist_position_noise_m**2,
        Sensor.SPEED: p.hoist_speed_noise_m_s**2,
        Sensor.GAP: p.gap_noise_m**2,
        Sensor.HEEL: p.heel_noise_rad**2,
    }
    offset = {Sensor.GAP: -op.deck_height_m, Sensor.HEEL: op.heel_rad}
    kf.initialize(20.0, -0.5)
    x = np.array([0, 0, 0, 20.0, -0.5, 0, 0])
    wn = 2 * math.pi / p.wave_period_s
    P = np.diag(
        [
            p.initial_heel_std_rad**2,
            p.initial_roll_rate_std_rad_s**2,
            p.initial_disturbance_std_rad**2,
            p.hoist_position_noise_m**2,
            p.hoist_speed_noise_m_s**2,
            p.wave_moment_std_rad**2,
            (wn * p.wave_moment_std_rad) ** 2,
        ]
    )
    rng = np.random.default_rng(3)
    for k in range(150):
        r, m = -0.5 + 0.3 * math.sin(0.2 * k), 1e5 * rng.normal()
        x = F @ x + Gam @ np.array([r, m])
        P = F @ P @ F.T + Q
        meas = {
            Sensor.POSITION: 20.0 - 0.05 * k + 0.002 * rng.normal(),
            Sensor.SPEED: -0.5 + 0.01 * rng.normal(),
            Sensor.GAP: None
            if k % 7 == 3
            else 20.0 - 0.05 * k - op.deck_height_m + 0.1 * math.sin(0.6 * k),
            Sensor.HEEL: op.heel_rad + 0.01 * math.sin(0.5 * k) if k % 2 == 0 else None,
        }
        for s in (Sensor.POSITION, Sensor.SPEED, Sensor.GAP, Sensor.HEEL):
            if meas[s] is None:
                continue
            h = H[s]
            nu = meas[s] - (h @ x + offset.get(s, 0.0))
            S = h @ P @ h + R[s]
            K = P @ h / S
            x = x + K * nu
            P = P - np.outer(K, h @ P)
        nan = math.nan
        out = kf.filter_step(
            r,
            m,
            1,
            nan if meas[Sensor.GAP] is None else meas[Sensor.GAP],
            meas[Sensor.POSITION],
            meas[Sensor.SPEED],
            nan if meas[Sensor.HEEL] is None else meas[Sensor.HEEL],
        )
        assert out == 0
    np.testing.assert_allclose(kf.x, x, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(kf.P, P, rtol=1e-6, atol=1e-15)


def _roll_run(lin, kf: KalmanFilter, seed: int, swell_deg: float, roll0_deg: float):
    """The model's own linear roll driven by a JONSWAP moment; gap and encoder measured.

    Returns the times and the deck-speed error of the estimate, ``c (p_hat - p)``.
    """
    model = kf.model
    op = model.op
    A = np.asarray(op.roll.A, dtype=float)
    b2 = float(np.asarray(op.roll.B, dtype=float)[1, 0])
    K = -A[1, 0] / b2
    rng = np.random.default_rng(seed)
    comps = make_swell_components(
        peak_period_s=10.0,
        gamma=3.3,
        n_components=128,
        min_frequency_factor=0.5,
        max_frequency_factor=3.0,
        inertia_kg_m2=1.0 / b2,
        stiffness_n_m_rad=K,
        damping_n_m_s=-A[1, 1] / b2,
        rng=rng,
        significant_roll_rad=math.radians(max(swell_deg, 1e-6)),
    )
    n = int(20.0 / DT)
    t = np.arange(n + 1) * DT
    moment = comps.moment_n_m(t + 0.5 * DT) * (1.0 if swell_deg > 0 else 0.0)
    M = np.zeros((3, 3))
    M[:2, :2] = A[:2, :2]
    M[1, 2] = b2
    E = scipy.linalg.expm(M * DT)
    ph = rng.uniform(0, 2 * math.pi)
    wr = math.sqrt(-A[1, 0])
    a0 = math.radians(roll0_deg)
    xr = np.array([a0 * math.cos(ph), -a0 * wr * math.sin(ph)])
    c = op.deck_slope_m_rad
    p = kf.params
    kf.initialize(20.0, 0.0)
    err = []
    for k in range(n + 1):
        if k > 0:
            xr = E[:2, :2] @ xr + E[:2, 2] * moment[k - 1]
        gap = 20.0 - op.deck_height_m - c * xr[0] + p.gap_noise_m * rng.normal()
        z = 20.0 + p.hoist_position_noise_m * rng.normal()
        v = p.hoist_speed_noise_m_s * rng.normal()
        kf.filter_step(0.0, 0.0, 1 if k > 0 else 0, gap, z, v)
        err.append(c * (kf.x[1] - xr[1]))
    return t, np.array(err)


def test_the_wave_states_cut_the_deck_speed_error_in_swell(lin) -> None:
    """A 1 deg (significant) swell of 10 s peak period: the deck-speed estimate of the filter
    with the wave moment is far closer to the truth than the filter without it."""
    base_p = EstimatorParams(gap_latency_s=0.0)
    wave_p = dataclasses.replace(base_p, wave_period_s=10.0)
    e_base, e_wave = [], []
    for seed in range(4):
        t, e = _roll_run(lin, KalmanFilter(_model(lin), base_p), seed, 1.0, 0.0)
        t, ew = _roll_run(lin, WaveKalmanFilter(_model(lin), wave_p), seed, 1.0, 0.0)
        win = (t >= 8.0) & (t <= 15.0)
        e_base.append(e[win])
        e_wave.append(ew[win])
    rms_base = float(np.sqrt(np.mean(np.concatenate(e_base) ** 2)))
    rms_wave = float(np.sqrt(np.mean(np.concatenate(e_wave) ** 2)))
    # measured: 0.0090 against 0.0225 m/s rms. (The moment itself is identified only loosely
    # in 15 s, its correlation with the truth 0.05-0.9 over these seeds; what the landing
    # needs is the deck's speed.)
    assert rms_wave < 0.6 * rms_base, (rms_wave, rms_base)


def test_the_wave_states_cost_little_on_a_free_roll(lin) -> None:
    """No swell, a 1.5 deg free roll: the deck-speed error stays at millimetres per second."""
    wave_p = EstimatorParams(gap_latency_s=0.0, wave_period_s=10.0)
    errs = []
    for seed in range(3):
        t, e = _roll_run(lin, WaveKalmanFilter(_model(lin), wave_p), seed, 0.0, 1.5)
        errs.append(e[(t >= 8.0) & (t <= 15.0)])
    assert float(np.sqrt(np.mean(np.concatenate(errs) ** 2))) < 0.005  # measured 0.0033


def test_make_filter_picks_the_wave_filter_only_with_a_period(lin) -> None:
    model = _model(lin)
    assert type(make_filter(model, EstimatorParams())) is KalmanFilter
    kf = make_filter(model, EstimatorParams(wave_period_s=12.0))
    assert isinstance(kf, WaveKalmanFilter)
    kf.initialize(10.0, 0.0)
    assert kf.x.shape == (7,) and kf.P.shape == (7, 7) and kf.std().shape == (7,)
    kf.reset()
    assert not kf.initialized


@pytest.mark.parametrize("value", [0.5, 1.999, 60.5, -1.0])
def test_wave_period_out_of_range_names_the_key(value: float) -> None:
    with pytest.raises(ConfigError, match=r"estimator\.wave_period_s.*60"):
        MPCConfig.from_dict({"estimator": {"wave_period_s": value}})


@pytest.mark.parametrize(
    ("key", "value"), [("wave_damping_ratio", 0.0), ("wave_moment_std_rad", 0.2)]
)
def test_wave_parameters_out_of_range_name_the_key(key: str, value: float) -> None:
    with pytest.raises(ConfigError, match=rf"estimator\.{key}"):
        MPCConfig.from_dict({"estimator": {key: value}})


def test_a_swell_landing_with_the_wave_filter() -> None:
    """The simulator's swell scenario (nonlinear roll, laser latency, dropouts) with the wave
    filter at the swell's peak period: a soft landing, the load transferred, every command
    within the hoist's limits, and the same commands after `reset`."""
    from sim.closed_loop import make_controller, run
    from sim.scenario import load_scenario

    sc = load_scenario("swell")
    ctrl = dict(sc.controller)
    ctrl["estimator"] = {**dict(ctrl.get("estimator", {})), "wave_period_s": sc.swell.peak_period_s}
    sc = sc.replace(controller=ctrl, sim=dataclasses.replace(sc.sim, duration_s=45.0))
    mpc = make_controller("mpc", sc)
    assert isinstance(mpc.observer.filter, WaveKalmanFilter)
    res = run(sc, mpc, controller_name="mpc")
    m = res.metrics
    assert m.landed and not m.early_contact and not m.dropped_load
    assert abs(m.touchdown_rel_velocity_m_s) <= 0.03
    assert m.command_violations == 0
    again = run(sc, mpc, controller_name="mpc")
    assert again.metrics.touchdown_rel_velocity_m_s == m.touchdown_rel_velocity_m_s
