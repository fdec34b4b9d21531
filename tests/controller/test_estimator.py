"""Kalman filter: steady state vs the filter DARE, offset-free disturbance, dropouts, the gate."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from controller.config import EstimatorParams
from controller.estimator import KalmanFilter, Sensor, _discrete_process_noise
from controller.prediction import build_prediction_model

DT, TAU = 0.1, 0.15


def _filter(lin, params: EstimatorParams | None = None) -> KalmanFilter:
    model = build_prediction_model(lin.model().before, DT, TAU)
    return KalmanFilter(model, params or EstimatorParams())


def test_process_noise_matches_quadrature() -> None:
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 5)) * 0.3
    G = rng.normal(size=(5, 3))
    Qc = np.diag([0.5, 2.0, 0.1])
    Qd = _discrete_process_noise(A, G, Qc, 0.2)
    ref, _ = scipy.integrate.quad_vec(
        lambda s: scipy.linalg.expm(A * s) @ G @ Qc @ G.T @ scipy.linalg.expm(A.T * s),
        0.0,
        0.2,
        epsabs=1e-14,
    )
    np.testing.assert_allclose(Qd, ref, rtol=1e-9, atol=1e-14)


def test_converged_covariance_is_the_filter_dare(lin) -> None:
    """Sequential scalar updates with a fixed sensor set converge to the batch steady state."""
    kf = _filter(lin)
    kf.initialize(20.0, 0.0)
    sensors = [Sensor.POSITION, Sensor.SPEED, Sensor.GAP]
    for _ in range(6000):  # 600 s: many roll periods and disturbance time constants
        kf.predict(0.0)
        P_pred = kf.P.copy()
        for s in sensors:
            kf.update(s, kf.predicted_measurement(s))  # zero innovation: covariance only
    H = kf._h[sensors]
    R = np.diag(kf._r[sensors])
    P_dare = scipy.linalg.solve_discrete_are(kf.Ae.T, H.T, kf.Qd, R)
    np.testing.assert_allclose(P_pred, P_dare, rtol=2e-4, atol=1e-13)


def _simulate(lin, kf: KalmanFilter, d_true: float, steps: int, rng, dropout=lambda k: False):
    """The estimator's own model as the plant, with a steady disturbance d_true."""
    x = np.array([0.01, 0.0, d_true, 20.0, 0.0])
    p = kf.params
    for k in range(steps):
        x = kf.Ae @ x + kf.Be[:, 0] * 0.0
        kf.predict(0.0)
        kf.update(Sensor.POSITION, x[3] + p.hoist_position_noise_m * rng.normal())
        kf.update(Sensor.SPEED, x[4] + p.hoist_speed_noise_m_s * rng.normal())
        if not dropout(k):
            gap = x[3] - kf.model.op.deck_height_m - kf.model.op.deck_slope_m_rad * x[0]
            kf.update(Sensor.GAP, gap + p.gap_noise_m * rng.normal())
    return x


def test_steady_moment_is_estimated_offset_free(lin) -> None:
    kf = _filter(lin)
    kf.initialize(20.0, 0.0)
    rng = np.random.default_rng(1)
    d_true = 0.004  # rad of static heel: 3.5 cm of deck offset at the landing point
    x = _simulate(lin, kf, d_true, 1200, rng)
    assert kf.x[2] == pytest.approx(d_true, abs=6e-4)
    # the deck (what the controller needs) is right to the sensor noise
    c = kf.model.op.deck_slope_m_rad
    assert abs(c * (kf.x[0] - x[0])) < 0.005
    assert abs(c * (kf.x[1] - x[1])) < 0.005


def test_dropout_widens_then_recovers(lin) -> None:
    kf = _filter(lin)
    kf.initialize(20.0, 0.0)
    rng = np.random.default_rng(2)
    _simulate(lin, kf, 0.0, 600, rng)
    std0 = kf.std()[0]
    stds = []
    for _ in range(30):  # gap dropout: predict with the encoder only
        kf.predict(0.0)
        kf.update(Sensor.POSITION, kf.x[3])
        stds.append(kf.std()[0])
    assert all(b > a for a, b in zip(stds, stds[1:], strict=False)) and stds[-1] > 2 * std0
    _simulate(lin, kf, 0.0, 100, rng)
    assert kf.std()[0] < 1.5 * std0


def test_outliers_are_gated_and_a_persistent_change_is_accepted(lin) -> None:
    params = EstimatorParams(max_rejected_steps=5)
    kf = _filter(lin, params)
    kf.initialize(20.0, 0.0)
    rng = np.random.default_rng(3)
    _simulate(lin, kf, 0.0, 300, rng)
    before = kf.x.copy()
    kf.predict(0.0)
    predicted = kf.x.copy()
    assert kf.update(Sensor.GAP, kf.predicted_measurement(Sensor.GAP) + 1.0) == 1
    np.testing.assert_array_equal(kf.x, predicted)  # rejected: no correction at all
    assert not np.allclose(predicted, before)
    kf.predict(0.0)
    assert kf.update(Sensor.GAP, kf.predicted_measurement(Sensor.GAP)) == 0  # counter reset
    # the laser now sees a surface 0.5 m higher for good (e.g. a container stack)
    outcomes = []
    for _ in range(8):
        kf.predict(0.0)
        outcomes.append(kf.update(Sensor.GAP, kf.predicted_measurement(Sensor.GAP) - 0.5))
    assert outcomes[:4] == [1, 1, 1, 1] and outcomes[4] == 2 and set(outcomes[5:]) <= {0, 1}


def test_rebase_keeps_the_absolute_heel_and_the_moment(lin) -> None:
    lm = lin.model()
    kf = _filter(lin)
    kf.initialize(20.0, 0.0)
    kf.x[0], kf.x[2] = 0.004, 0.001
    after = build_prediction_model(lm.after, DT, TAU)
    kf.set_model(after, rebase=True)
    assert lm.before.heel_rad + 0.004 == pytest.approx(lm.after.heel_rad + kf.x[0])
    moment_before = 0.001 * lm.before.stiffness_n_m_rad
    assert kf.x[2] * lm.after.stiffness_n_m_rad == pytest.approx(moment_before)
    assert math.isfinite(kf.gap_m())


def test_steady_state_path_equals_the_time_varying_filter(lin) -> None:
    """At the steady state the precomputed gains give the time-varying filter's estimate."""
    import copy

    kf = _filter(lin)
    kf.initialize(20.0, 0.0)
    rng = np.random.default_rng(4)
    p = kf.params
    x = np.array([0.01, 0.0, 0.002, 20.0, 0.0])
    k = 0
    while not kf.steady:  # the covariance converges (minutes: the disturbance walk is slow)
        x = kf.Ae @ x
        gap = x[3] - kf.model.op.deck_height_m - kf.model.op.deck_slope_m_rad * x[0]
        kf.filter_step(0.0, 0.0, 1, gap, x[3], x[4])
        k += 1
        assert k < 20000
    P_steady = kf.P
    for _ in range(20):
        x = kf.Ae @ x
        gap = x[3] - kf.model.op.deck_height_m - kf.model.op.deck_slope_m_rad * x[0]
        meas = (
            gap + p.gap_noise_m * rng.normal(),
            x[3] + p.hoist_position_noise_m * rng.normal(),
            x[4] + p.hoist_speed_noise_m_s * rng.normal(),
        )
        tv = copy.deepcopy(kf)
        tv._steady = None  # the same state, forced onto the time-varying path
        tv.predict(0.0)
        order = (Sensor.POSITION, Sensor.SPEED, Sensor.GAP)
        for s, v in zip(order, meas[1:] + meas[:1], strict=True):
            assert tv.update(s, v) == 0
        assert kf.filter_step(0.0, 0.0, 1, *meas) == 0
        assert kf.steady
        np.testing.assert_allclose(kf.x, tv.x, rtol=1e-11, atol=1e-14)
        # and the time-varying covariance stays at the steady one
        np.testing.assert_allclose(tv.P, P_steady, rtol=1e-8, atol=1e-16)
    # a dropout leaves the steady path; the filter returns to it once converged again
    kf.filter_step(0.0, 0.0, 1, math.nan, x[3], x[4])
    assert not kf.steady
    assert kf.P[0, 0] > P_steady[0, 0]
    for _ in range(400):
        x = kf.Ae @ x
        gap = x[3] - kf.model.op.deck_height_m - kf.model.op.deck_slope_m_rad * x[0]
        kf.filter_step(0.0, 0.0, 1, gap, x[3], x[4])
    assert kf.steady
    np.testing.assert_allclose(kf.P, P_steady)
