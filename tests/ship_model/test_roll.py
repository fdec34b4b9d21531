"""Tests of ship_model.roll: the roll equation (paper eq. 6), its linearisation and ZOH.

Oracles: closed forms (damped oscillator, wall-sided box-barge GZ), scipy.linalg.expm,
python-control's c2d, independent scipy solve_ivp integrations, energy balance and the
equal-areas dynamic heel of the Ship (paper eq. 1).
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from ship_model import ConfigError
from ship_model.roll import (
    LinearRollModel,
    RollParams,
    discretize_zoh,
    roll_spectrum,
    spectral_peak_period_s,
)


# ---------------------------------------------------------------------------- linear / ZOH
def _oscillator(w_rad_s: float, zeta: float, inertia: float) -> tuple[np.ndarray, np.ndarray]:
    A = np.array([[0.0, 1.0], [-(w_rad_s**2), -2.0 * zeta * w_rad_s]])
    B = np.array([[0.0], [1.0 / inertia]])
    return A, B


def _oscillator_zoh_closed_form(w: float, zeta: float, inertia: float, dt: float):
    """Ad, Bd of the underdamped oscillator from its analytic free and step responses."""
    wd = w * math.sqrt(1.0 - zeta**2)
    e = math.exp(-zeta * w * dt)
    c, s = math.cos(wd * dt), math.sin(wd * dt)
    Ad = np.array(
        [
            [e * (c + zeta * w / wd * s), e * s / wd],
            [-e * w**2 / wd * s, e * (c - zeta * w / wd * s)],
        ]
    )
    # step response to a unit moment: x1 = (1 - first column of Ad . [1, 0]) / (I w^2)
    Bd = np.array([[(1.0 - Ad[0, 0]) / (inertia * w**2)], [-Ad[1, 0] / (inertia * w**2)]])
    return Ad, Bd


@pytest.mark.parametrize("dt_s", [0.05, 0.2, 1.3])
def test_zoh_matches_expm_control_ivp_and_closed_form(dt_s: float) -> None:
    w, zeta, inertia = 0.55, 0.05, 2.3e9
    A, B = _oscillator(w, zeta, inertia)
    Ad, Bd = discretize_zoh(A, B, dt_s)

    aug = np.block([[A, B], [np.zeros((1, 3))]])
    E = scipy.linalg.expm(aug * dt_s)
    np.testing.assert_allclose(Ad, E[:2, :2], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(Bd, E[:2, 2:], rtol=1e-13, atol=1e-25)

    sysd = control.c2d(control.ss(A, B, np.eye(2), np.zeros((2, 1))), dt_s, "zoh")
    np.testing.assert_allclose(Ad, sysd.A, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(Bd, sysd.B, rtol=1e-10, atol=1e-22)

    Ad_cf, Bd_cf = _oscillator_zoh_closed_form(w, zeta, inertia, dt_s)
    np.testing.assert_allclose(Ad, Ad_cf, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd, Bd_cf, rtol=1e-10, atol=1e-22)

    rng = np.random.default_rng(354)
    for _ in range(3):
        x0 = rng.normal(size=2) * [0.02, 0.01]
        u = float(rng.normal()) * 5e6
        sol = scipy.integrate.solve_ivp(
            lambda _t, x, u=u: A @ x + B[:, 0] * u,
            (0.0, dt_s),
            x0,
            method="DOP853",
            rtol=1e-12,
            atol=1e-15,
        )
        np.testing.assert_allclose(Ad @ x0 + Bd[:, 0] * u, sol.y[:, -1], rtol=1e-9, atol=1e-13)


def test_zoh_of_an_integrator_chain_is_exact() -> None:
    # double integrator: Ad = [[1, dt], [0, 1]], Bd = [[dt^2/2], [dt]]
    Ad, Bd = discretize_zoh([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], 0.3)
    np.testing.assert_allclose(Ad, [[1.0, 0.3], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(Bd, [[0.045], [0.3]], atol=1e-15)


@pytest.mark.parametrize("dt_s", [0.0, -0.1, math.nan, math.inf])
def test_zoh_rejects_bad_dt(dt_s: float) -> None:
    A, B = _oscillator(0.5, 0.05, 1.0)
    with pytest.raises(ConfigError, match="dt_s"):
        discretize_zoh(A, B, dt_s)


@pytest.mark.parametrize(
    ("A", "B", "name"),
    [
        (np.eye(2), np.ones((3, 1)), "B"),
        (np.ones((2, 3)), np.ones((2, 1)), "A"),
        (np.ones(2), np.ones((2, 1)), "A"),
        ([[0.0, 1.0], [math.nan, 0.0]], np.ones((2, 1)), "A"),
    ],
)
def test_zoh_rejects_bad_shapes(A, B, name: str) -> None:
    with pytest.raises(ConfigError, match=f"^{name}:"):
        discretize_zoh(A, B, 0.1)


def test_linear_model_period_damping_and_discretize() -> None:
    w, zeta, inertia = 0.61, 0.07, 1.0e9
    A, B = _oscillator(w, zeta, inertia)
    lin = LinearRollModel(A=A, B=B, heel_rad=0.01, moment_n_m=2.0e5)
    assert lin.natural_period_s == pytest.approx(2.0 * math.pi / w, rel=1e-14)
    assert lin.damping_ratio == pytest.approx(zeta, rel=1e-13)
    # the damped period from the eigenvalues, corrected for damping, is the same w
    lam = np.linalg.eigvals(A)
    wd = abs(lam[0].imag)
    assert wd / math.sqrt(1.0 - zeta**2) == pytest.approx(w, rel=1e-12)
    Ad, Bd = lin.discretize(0.25)
    Ad2, Bd2 = discretize_zoh(A, B, 0.25)
    np.testing.assert_array_equal(Ad, Ad2)
    np.testing.assert_array_equal(Bd, Bd2)
    with pytest.raises(ValueError):
        lin.A[0, 0] = 1.0  # read-only


def test_linear_model_without_restoring_has_infinite_period() -> None:
    lin = LinearRollModel(A=[[0.0, 1.0], [0.2, -0.1]], B=[[0.0], [1.0]], heel_rad=0, moment_n_m=0)
    assert lin.natural_period_s == math.inf
    assert math.isnan(lin.damping_ratio)


def test_linear_model_rejects_bad_shapes() -> None:
    with pytest.raises(ConfigError, match="^B:"):
        LinearRollModel(A=np.eye(2), B=np.ones((1, 2)), heel_rad=0.0, moment_n_m=0.0)
    with pytest.raises(ConfigError, match="^heel_rad:"):
        LinearRollModel(A=np.eye(2), B=np.ones((2, 1)), heel_rad=math.nan, moment_n_m=0.0)


# ---------------------------------------------------------------------------- spectrum
def test_spectrum_of_a_sinusoid_reads_period_and_amplitude() -> None:
    period_s, amp_rad = 11.37, 0.021
    t = np.arange(0.0, 400.0, 0.1)
    heel = 0.05 + amp_rad * np.sin(2.0 * math.pi * t / period_s + 0.3)
    freq, amp = roll_spectrum(t, heel)
    assert freq[1] == pytest.approx(1.0 / (0.1 * 32768))
    k = int(np.argmax(amp))
    assert amp[k] == pytest.approx(amp_rad, rel=0.01)  # Hann scalloping < 1 % with 8x padding
    assert amp[0] < 0.01 * amp_rad  # the mean (0.05 rad) is removed
    assert spectral_peak_period_s(t, heel) == pytest.approx(period_s, rel=2e-4)


def test_spectral_peak_interpolation_beats_the_bin_spacing() -> None:
    # a short record: bins are 1/(0.5*1024*...) apart; the parabola must do better than a bin
    t = np.arange(0.0, 60.0, 0.5)
    period_s = 7.77
    heel = np.cos(2.0 * math.pi * t / period_s)
    freq, _ = roll_spectrum(t, heel)
    df = freq[1]
    assert abs(1.0 / spectral_peak_period_s(t, heel) - 1.0 / period_s) < 0.1 * df


def test_spectrum_rejects_bad_input() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.35, 0.4])
    with pytest.raises(ConfigError, match="t_s"):
        roll_spectrum(t, np.zeros(5))
    with pytest.raises(ConfigError, match="t_s / heel_rad"):
        roll_spectrum(np.arange(5.0), np.zeros(4))
    with pytest.raises(ConfigError, match="heel_rad"):
        spectral_peak_period_s(np.arange(10.0), np.full(10, 0.3))


# ---------------------------------------------------------------------------- RollParams
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"gyration_radius_m": 0.0}, "gyration_radius_m"),
        ({"gyration_radius_m": -3.0}, "gyration_radius_m"),
        ({"gyration_radius_m": math.nan}, "gyration_radius_m"),
        ({"natural_period_s": 0.0}, "natural_period_s"),
        ({"natural_period_s": math.inf}, "natural_period_s"),
        ({"gyration_radius_m": 8.0, "natural_period_s": 12.0}, "gyration_radius_m"),
        ({"added_inertia_fraction": -0.1}, "added_inertia_fraction"),
        ({"added_inertia_fraction": 0.2, "natural_period_s": 12.0}, "added_inertia_fraction"),
        ({"linear_damping_ratio": -0.01}, "linear_damping_ratio"),
        ({"linear_damping_ratio": 1.5}, "linear_damping_ratio"),
        ({"quadratic_damping_n_m_s2": -1.0}, "quadratic_damping_n_m_s2"),
        ({"quadratic_damping_n_m_s2": "big"}, "quadratic_damping_n_m_s2"),
    ],
)
def test_roll_params_reject_bad_values(kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        RollParams(**kwargs)


def test_roll_params_range_in_message() -> None:
    with pytest.raises(ConfigError, match=r"linear_damping_ratio: 1.5 is outside .*\[0, 1\]"):
        RollParams(linear_damping_ratio=1.5)
