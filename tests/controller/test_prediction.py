"""Prediction model: ZOH against closed forms and quadrature, structure, deck slope."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from controller.prediction import (
    A_MASK,
    AE_MASK,
    B_MASK,
    BE_MASK,
    DIST,
    DREF,
    HEEL,
    HEIGHT,
    RATE,
    REF,
    SPEED,
    OperatingPoint,
    RollLinearization,
    build_prediction_model,
    deck_slope_m_rad,
    oscillator_roll_model,
    zoh,
)
from ship_model.errors import ConfigError

PERIOD_S, ZETA, INERTIA = 15.0, 0.05, 1.4e10
DT_S, TAU_S = 0.1, 0.15


def _op(slope: float = 8.8, zeta: float = ZETA) -> OperatingPoint:
    return OperatingPoint(oscillator_roll_model(PERIOD_S, zeta, INERTIA), 10.0, slope, 8.8)


def test_zoh_matches_expm_and_quadrature() -> None:
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 2))
    Ad, Bd = zoh(A, B, 0.3)
    np.testing.assert_allclose(Ad, scipy.linalg.expm(0.3 * A), rtol=1e-12, atol=1e-13)
    Bq, _ = scipy.integrate.quad_vec(lambda s: scipy.linalg.expm(s * A) @ B, 0.0, 0.3, epsabs=1e-14)
    np.testing.assert_allclose(Bd, Bq, rtol=1e-10, atol=1e-12)


def test_roll_block_is_the_damped_oscillator_closed_form() -> None:
    m = build_prediction_model(_op(), DT_S, TAU_S)
    wn = 2 * math.pi / PERIOD_S
    wd = wn * math.sqrt(1 - ZETA**2)
    e = math.exp(-ZETA * wn * DT_S)
    cs, sn = math.cos(wd * DT_S), math.sin(wd * DT_S)
    expected = e * np.array(
        [
            [cs + ZETA * wn / wd * sn, sn / wd],
            [-(wn**2) / wd * sn, cs - ZETA * wn / wd * sn],
        ]
    )
    np.testing.assert_allclose(m.A[:2, :2], expected, rtol=1e-12, atol=1e-15)
    # the disturbance d (rad of static heel) is a fixed point: x = [d, 0, d] stays put
    x = np.zeros(7)
    x[HEEL] = x[DIST] = 0.013
    np.testing.assert_allclose(m.A @ x, x, atol=1e-15)


def test_hoist_block_is_the_first_order_lag_closed_form() -> None:
    m = build_prediction_model(_op(), DT_S, TAU_S)
    e = math.exp(-DT_S / TAU_S)
    assert m.A[SPEED, SPEED] == pytest.approx(e, rel=1e-13)
    assert m.A[SPEED, REF] == pytest.approx(1 - e, rel=1e-13)
    assert m.A[HEIGHT, SPEED] == pytest.approx(TAU_S * (1 - e), rel=1e-12)
    assert m.A[HEIGHT, REF] == pytest.approx(DT_S - TAU_S * (1 - e), rel=1e-12)
    # r = r_prev + du holds over the step: B equals the REF column plus the bookkeeping rows
    np.testing.assert_allclose(m.B[:5, 0], m.A[:5, REF], rtol=1e-15)
    assert m.B[REF, 0] == 1.0 and m.B[DREF, 0] == 1.0 and m.A[DREF].sum() == 0.0


def test_patterns_cover_every_nonzero_and_outputs() -> None:
    for slope in (8.8, 0.0, -3.0):
        m = build_prediction_model(_op(slope), DT_S, TAU_S)
        assert not np.any(m.A[~A_MASK]) and not np.any(m.B[~B_MASK])
        assert not np.any(m.Ae[~AE_MASK]) and not np.any(m.Be[~BE_MASK])
        x = np.zeros(7)
        x[HEEL], x[RATE], x[HEIGHT], x[SPEED] = 0.01, 0.002, 3.0, -1.0
        assert m.C_gap @ x == pytest.approx(3.0 - slope * 0.01)
        assert m.C_vrel @ x == pytest.approx(-1.0 - slope * 0.002)


def test_deviation_coordinates_are_exact() -> None:
    m = build_prediction_model(_op(), DT_S, TAU_S)
    np.testing.assert_allclose(m.T_dev @ m.A, m.A_dev @ m.T_dev, atol=1e-14)
    np.testing.assert_allclose(m.T_dev @ m.B, m.B_dev, atol=1e-15)


def test_known_moment_heels_the_ship_to_the_static_heel() -> None:
    """A constant moment M drives the heel to M/K (K the stiffness) in the discrete model."""
    op = _op()
    m = build_prediction_model(op, DT_S, TAU_S)
    moment = 3.0e7
    x = np.zeros(5)
    for _ in range(20000):  # 2000 s, many damping time constants
        x = m.Ae @ x + m.Be[:, 1] * moment
    assert x[0] == pytest.approx(moment / op.stiffness_n_m_rad, rel=1e-9)
    assert op.natural_period_s == pytest.approx(PERIOD_S)


def test_deck_slope_is_the_derivative_of_ship_model_deck_elevation() -> None:
    from ship_model import deck_elevation_m

    y, z, draft, phi0 = 8.8, 14.0, 6.55, math.radians(1.7)
    h = 1e-6
    p = np.array([70.0, y, z])
    num = (
        deck_elevation_m(p, phi0 + h, draft_m=draft) - deck_elevation_m(p, phi0 - h, draft_m=draft)
    ) / (2 * h)
    assert deck_slope_m_rad(y, z, draft, phi0) == pytest.approx(float(num), rel=1e-7)


def test_unstable_or_malformed_operating_points_raise() -> None:
    bad = RollLinearization(A=[[0.0, 1.0], [0.1, -0.01]], B=[[0.0], [1e-10]])
    with pytest.raises(ConfigError, match=r"roll.A\[1, 0\]"):
        OperatingPoint(bad, 10.0, 8.8)
    odd = RollLinearization(A=[[0.0, 2.0], [-0.1, -0.01]], B=[[0.0], [1e-10]])
    with pytest.raises(ConfigError, match="roll.A/roll.B"):
        OperatingPoint(odd, 10.0, 8.8)
    with pytest.raises(ConfigError, match="deck_slope_m_rad"):
        OperatingPoint(oscillator_roll_model(15, 0.05, 1e10), 10.0, math.nan)
