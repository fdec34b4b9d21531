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

from ship_model import G_M_S2, ConfigError, SolverError
from ship_model.roll import (
    LinearRollModel,
    RollModel,
    RollParams,
    discretize_zoh,
    roll_spectrum,
    spectral_peak_period_s,
)
from ship_model.ship import load_ship, ship_from_dict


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


# ---------------------------------------------------------------------------- RollModel (box barge)
# The box barge of conftest.py: wall-sided GZ = sin(phi)*(GM + BM/2*tan(phi)^2), exact to 60 deg.
# A 1-deg cross-curve grid keeps the Ship's GZ spline within ~1e-7 m of the closed form.
HEEL_DEG_FINE = np.arange(0.0, 61.0, 1.0)


def _wall_sided_slope(box, phi: float) -> float:
    """d/dphi of sin(phi)*(GM + BM/2*tan(phi)^2)."""
    bm = float(box.bm(box.draft_m))
    t = math.tan(phi)
    return (
        math.cos(phi) * (box.gm_m + 0.5 * bm * t * t) + math.sin(phi) * bm * t / math.cos(phi) ** 2
    )


@pytest.fixture(scope="module")
def fine_box(box_cls):
    return box_cls()


@pytest.fixture(scope="module")
def fine_ship(fine_box):
    return ship_from_dict(fine_box.doc(heel_deg=HEEL_DEG_FINE))


@pytest.fixture(scope="module")
def heeled_box(box_cls):
    # TCG 0.05 m to starboard: own moment +Delta*g*0.05, a positive static heel of ~3.5 deg
    return box_cls(tcg_m=-0.05)


@pytest.fixture(scope="module")
def heeled_ship(heeled_box):
    return ship_from_dict(heeled_box.doc(heel_deg=HEEL_DEG_FINE))


def _first_extreme(t: np.ndarray, heel: np.ndarray, rate: np.ndarray) -> float:
    """Heel at the first zero of the rate after the start (parabola through 3 samples)."""
    i = int(np.flatnonzero(np.sign(rate[1:]) != np.sign(rate[1]))[0]) + 1
    j = i if abs(rate[i]) < abs(rate[i - 1]) else i - 1
    y0, y1, y2 = heel[j - 1], heel[j], heel[j + 1]
    den = y0 - 2.0 * y1 + y2
    d = 0.5 * (y0 - y2) / den
    return float(y1 - 0.25 * (y0 - y2) * d)


@pytest.mark.parametrize("which", ["fine", "heeled", "coarse"])
def test_gz_interpolant_agrees_with_ship(which, fine_ship, heeled_ship, box_ship) -> None:
    ship = {"fine": fine_ship, "heeled": heeled_ship, "coarse": box_ship}[which]
    model = RollModel(ship)
    phi = np.linspace(-model.heel_limit_rad, model.heel_limit_rad, 4001) * (1 - 1e-12)
    phi = np.concatenate([phi, phi[:-1] + 0.37 * (phi[1] - phi[0])])  # off the sample grid too
    gz = np.array(model.gz(phi.reshape(1, -1))).ravel()
    assert np.max(np.abs(gz - ship.gz_m(phi))) < 1e-6
    # beyond the data: the same linear extension as Ship.gz_m (C1, no cliff)
    out = model.heel_limit_rad + np.radians([0.5, 3.0, 10.0])
    for sgn in (1.0, -1.0):
        got = np.array(model.gz((sgn * out).reshape(1, -1))).ravel()
        np.testing.assert_allclose(got, ship.gz_m(sgn * out), atol=1e-6)


def test_inertia_from_radius_added_inertia_and_period(fine_ship, fine_box) -> None:
    delta = fine_ship.displacement_kg
    m_imo = RollModel(fine_ship)
    assert m_imo.inertia_kg_m2 == pytest.approx(delta * fine_ship.imo_gyration_radius_m**2)
    m_k = RollModel(fine_ship, RollParams(gyration_radius_m=4.0, added_inertia_fraction=0.2))
    assert m_k.inertia_kg_m2 == pytest.approx(1.2 * delta * 16.0, rel=1e-14)
    # the period option: the linear upright period is that period (GM from KM vs dGZ/dphi(0)
    # of the KN spline differ by < 1e-5 relative)
    m_t = RollModel(fine_ship, RollParams(natural_period_s=9.5, linear_damping_ratio=0.1))
    assert m_t.natural_period_s(0.0) == pytest.approx(9.5, rel=1e-5)
    lin = m_t.linearize(0.0)
    assert lin.damping_ratio == pytest.approx(0.1, rel=1e-5)
    assert m_t.linear_damping_n_m_s == pytest.approx(
        2 * 0.1 * math.sqrt(m_t.inertia_kg_m2 * delta * G_M_S2 * fine_box.gm_m), rel=1e-9
    )


def test_linear_upright_period_equals_closed_form(fine_ship, fine_box) -> None:
    params = RollParams(gyration_radius_m=3.9, linear_damping_ratio=0.08)
    model = RollModel(fine_ship, params)
    lin = model.linearize()  # static heel of an upright box: 0
    assert lin.heel_rad == 0.0
    assert lin.moment_n_m == pytest.approx(0.0, abs=1e-6)
    inertia = fine_ship.displacement_kg * 3.9**2
    w_closed = math.sqrt(fine_ship.displacement_kg * G_M_S2 * fine_box.gm_m / inertia)
    assert math.sqrt(-lin.A[1, 0]) == pytest.approx(w_closed, rel=1e-6)
    lam = np.linalg.eigvals(lin.A)
    wd = float(np.max(np.abs(lam.imag)))
    zeta = -float(lam[0].real) / float(np.abs(lam[0]))
    assert zeta == pytest.approx(0.08, rel=1e-5)
    assert wd / math.sqrt(1.0 - zeta**2) == pytest.approx(w_closed, rel=1e-6)
    assert lin.natural_period_s == pytest.approx(2 * math.pi / w_closed, rel=1e-6)
    assert lin.natural_period_s == pytest.approx(fine_ship.roll_period_s(3.9), rel=1e-5)  # eq. 2
    np.testing.assert_allclose(lin.A[0], [0.0, 1.0], atol=0)
    np.testing.assert_allclose(lin.B[:, 0], [0.0, 1.0 / inertia], rtol=1e-14)


@pytest.mark.parametrize("forced_heel_deg", [None, 8.0, -20.0])
def test_linearisation_at_a_heel_matches_wall_sided_derivative(
    forced_heel_deg, heeled_ship, heeled_box
) -> None:
    model = RollModel(heeled_ship, RollParams(linear_damping_ratio=0.0))
    heel = None if forced_heel_deg is None else math.radians(forced_heel_deg)
    lin = model.linearize(heel)
    phi0 = lin.heel_rad
    wg = heeled_ship.displacement_kg * G_M_S2
    own = heeled_ship.heeling_moment_n_m
    assert own == pytest.approx(wg * 0.05)
    if heel is None:
        assert phi0 == heeled_ship.static_heel_rad(0.0)
        assert math.degrees(phi0) > 2.0
        assert lin.moment_n_m == pytest.approx(0.0, abs=1e-9 * wg)
    else:
        assert phi0 == heel
    # holding moment from the closed-form GZ
    u0 = wg * float(heeled_box.gz(phi0)) / math.cos(phi0) - own
    assert lin.moment_n_m == pytest.approx(u0, abs=1e-6 * wg)
    gm_eff = _wall_sided_slope(heeled_box, phi0) + (u0 + own) * math.sin(phi0) / wg
    inertia = model.inertia_kg_m2
    assert lin.A[1, 0] == pytest.approx(-wg * gm_eff / inertia, rel=1e-6)
    assert lin.natural_period_s == pytest.approx(
        2 * math.pi * math.sqrt(inertia / (wg * gm_eff)), rel=1e-6
    )
    assert lin.B[1, 0] == pytest.approx(math.cos(phi0) / inertia, rel=1e-14)


def test_static_heel_is_an_equilibrium_of_the_ode(heeled_ship) -> None:
    model = RollModel(heeled_ship, RollParams(quadratic_damping_n_m_s2=1e8))
    scale = heeled_ship.displacement_kg * G_M_S2 * heeled_ship.gm_m / model.inertia_kg_m2
    for moment in (0.0, 2.0e7, -5.0e7):
        phi_s = heeled_ship.static_heel_rad(moment)
        xdot = np.array(model.ode([phi_s, 0.0], moment)).ravel()
        assert xdot[0] == 0.0
        assert abs(xdot[1]) < 1e-9 * scale
        # and a nearby heel is not
        xdot_off = np.array(model.ode([phi_s + 1e-3, 0.0], moment)).ravel()
        assert abs(xdot_off[1]) > 1e-4 * scale


def test_ode_jacobian_matches_finite_differences_with_quadratic_damping(heeled_ship) -> None:
    model = RollModel(heeled_ship, RollParams(quadratic_damping_n_m_s2=3e9))
    x = np.array([0.21, -0.037])
    u = 1.5e7
    A, B = (np.array(m) for m in model.ode_jacobian(x, u))
    f = lambda xx, uu: np.array(model.ode(xx, uu)).ravel()  # noqa: E731
    h = 1e-6
    A_fd = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(2)])
    B_fd = (f(x, u + 1e3) - f(x, u - 1e3)) / 2e3
    np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(B[:, 0], B_fd, rtol=1e-6, atol=1e-16)
    # quadratic damping term: d/dp of b2*p*|p| = 2*b2*|p| (smoothing eps is negligible here)
    b1, b2, inertia = model.linear_damping_n_m_s, 3e9, model.inertia_kg_m2
    assert A[1, 1] == pytest.approx(-(b1 + 2 * b2 * abs(x[1])) / inertia, rel=1e-5)


def test_fft_peak_of_free_decay_matches_linear_period(fine_ship) -> None:
    model = RollModel(fine_ship, RollParams(linear_damping_ratio=0.02))
    lin = model.linearize()
    t = np.arange(0.0, 40.0 * lin.natural_period_s, 0.1)
    heel, _ = model.simulate([math.radians(0.5), 0.0], t)
    period_fft = spectral_peak_period_s(t, heel)
    assert period_fft == pytest.approx(lin.natural_period_s, rel=0.01)
    # and the decay rate is the damping ratio: log decrement over 10 periods
    env0 = np.max(np.abs(heel[: int(lin.natural_period_s / 0.1)]))
    i10 = int(10 * lin.natural_period_s / 0.1)
    env10 = np.max(np.abs(heel[i10 : i10 + int(lin.natural_period_s / 0.1)]))
    assert math.log(env0 / env10) / (2 * math.pi * 10) == pytest.approx(0.02, rel=0.05)


def _energy(model, ship, heel, rate):
    return 0.5 * model.inertia_kg_m2 * rate**2 + ship.displacement_kg * G_M_S2 * np.asarray(
        ship.dynamic_stability_m_rad(heel)
    )


def test_undamped_free_roll_conserves_energy(fine_ship, fine_box) -> None:
    model = RollModel(fine_ship, RollParams(linear_damping_ratio=0.0))
    t = np.linspace(0.0, 60.0, 1201)
    heel, rate = model.simulate([math.radians(35.0), 0.0], t)
    e = _energy(model, fine_ship, heel, rate)
    assert np.max(np.abs(e - e[0])) < 1e-8 * e[0]
    # the closed-form dynamic stability of the box (independent of the Ship's spline)
    e_cf = 0.5 * model.inertia_kg_m2 * rate**2 + fine_ship.displacement_kg * G_M_S2 * fine_box.ld(
        heel
    )
    assert np.max(np.abs(e_cf - e_cf[0])) < 1e-5 * e_cf[0]
    # it swings to -35 deg (symmetric GZ, no damping)
    assert _first_extreme(t, heel, rate) == pytest.approx(-math.radians(35.0), abs=1e-6)


def test_damped_roll_loses_energy_monotonically(fine_ship) -> None:
    model = RollModel(
        fine_ship, RollParams(linear_damping_ratio=0.05, quadratic_damping_n_m_s2=5e8)
    )
    t = np.linspace(0.0, 60.0, 1201)
    heel, rate = model.simulate([math.radians(30.0), 0.05], t)
    e = _energy(model, fine_ship, heel, rate)
    assert np.all(np.diff(e) <= 1e-9 * e[0])
    assert e[-1] < 0.1 * e[0]


@pytest.mark.parametrize(
    ("which", "static_heel_deg"), [("fine", 1.0), ("fine", 15.0), ("heeled", 12.0)]
)
def test_sudden_moment_first_extreme_is_the_dynamic_heel(
    which, static_heel_deg, fine_ship, heeled_ship
) -> None:
    ship = {"fine": fine_ship, "heeled": heeled_ship}[which]
    model = RollModel(ship, RollParams(linear_damping_ratio=0.0))
    phi0 = ship.static_heel_rad(0.0)
    # the moment that holds the ship statically at static_heel_deg (eq. 1 ~ eq. 6 at rest)
    phi_s = math.radians(static_heel_deg)
    moment = model.holding_moment_n_m(phi_s)
    assert ship.static_heel_rad(moment) == pytest.approx(phi_s, abs=1e-10)
    phi_d = ship.dynamic_heel_rad(moment)
    period = model.natural_period_s()
    t = np.arange(0.0, 0.8 * period, 2e-3)
    heel, rate = model.simulate([phi0, 0.0], t, moment)
    assert _first_extreme(t, heel, rate) == pytest.approx(phi_d, abs=1e-7)
    if static_heel_deg > 10.0:
        # the nonlinear GZ matters: the linear rule phi_d - phi0 = 2*(phi_s - phi0) is off
        assert abs((phi_d - phi0) - 2.0 * (phi_s - phi0)) > math.radians(0.2)


def test_simulate_moment_as_constant_samples_or_callable(heeled_ship) -> None:
    model = RollModel(heeled_ship)
    t = np.linspace(0.0, 20.0, 201)
    x0 = [heeled_ship.static_heel_rad(0.0), 0.0]
    m = 3.0e7
    h_c, r_c = model.simulate(x0, t, m)
    h_a, r_a = model.simulate(x0, t, np.full(t.shape, m))
    h_f, r_f = model.simulate(x0, t, lambda _t: m)
    np.testing.assert_allclose(h_a, h_c, atol=1e-10)
    np.testing.assert_allclose(h_f, h_c, atol=1e-10)
    np.testing.assert_allclose(r_f, r_c, atol=1e-10)
    # a ramp given as samples is linearly interpolated: same as the callable np.interp
    ramp = m * t / t[-1]
    h_r, _ = model.simulate(x0, t, ramp)
    h_rf, _ = model.simulate(x0, t, lambda s: float(np.interp(s, t, ramp)))
    np.testing.assert_allclose(h_r, h_rf, atol=1e-10)
    assert not np.allclose(h_r, h_c, atol=1e-4)


def test_simulate_matches_linear_model_for_small_motion(heeled_ship) -> None:
    model = RollModel(heeled_ship)
    lin = model.linearize()
    dt = 0.5
    Ad, Bd = lin.discretize(dt)
    t = np.arange(0.0, 30.0 + dt / 2, dt)
    du = 2.0e5  # tiny step moment
    dx0 = np.array([1e-4, 0.0])
    heel, rate = model.simulate([lin.heel_rad + dx0[0], dx0[1]], t, lin.moment_n_m + du)
    x = dx0.copy()
    dev = [x.copy()]
    for _ in t[1:]:
        x = Ad @ x + Bd[:, 0] * du
        dev.append(x.copy())
    dev = np.array(dev)
    amp = np.max(np.abs(dev[:, 0]))
    np.testing.assert_allclose(heel - lin.heel_rad, dev[:, 0], atol=0.01 * amp)


def test_simulate_raises_when_the_ship_capsizes(fine_ship) -> None:
    model = RollModel(fine_ship, RollParams(linear_damping_ratio=0.0))
    t = np.linspace(0.0, 30.0, 301)
    with pytest.raises(SolverError, match="GZ data"):
        model.simulate([math.radians(59.0), 0.5], t)


def test_simulate_reports_a_failing_moment_callable(fine_ship) -> None:
    model = RollModel(fine_ship)
    t = np.linspace(0.0, 10.0, 11)

    def bad(time_s: float) -> float:
        if time_s > 3.0:
            raise ZeroDivisionError("boom")
        return 1e6

    with pytest.raises(SolverError, match="boom"):
        model.simulate([0.0, 0.0], t, bad)
    with pytest.raises(SolverError, match="non-finite"):
        model.simulate([0.0, 0.0], t, lambda s: math.nan if s > 2.0 else 0.0)


def test_roll_model_rejects_bad_arguments(fine_ship) -> None:
    model = RollModel(fine_ship)
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(ConfigError, match="x0"):
        model.simulate([0.0, 0.0, 0.0], t)
    with pytest.raises(ConfigError, match="t_s"):
        model.simulate([0.0, 0.0], t[::-1])
    with pytest.raises(ConfigError, match="moment_n_m"):
        model.simulate([0.0, 0.0], t, np.zeros(5))
    with pytest.raises(ConfigError, match="heel_rad"):
        model.linearize(math.radians(75.0))
    with pytest.raises(ConfigError, match="params"):
        RollModel(fine_ship, {"linear_damping_ratio": 0.1})  # type: ignore[arg-type]


def test_b354_periods_agree_with_eq2_and_imo() -> None:
    ship = load_ship("b354")
    model = RollModel(ship)  # IMO radius c*B, 5 % damping
    t_eq2 = ship.roll_period_s(ship.imo_gyration_radius_m)
    assert model.natural_period_s() == pytest.approx(t_eq2, rel=1e-3)
    assert ship.roll_period_imo_s() == pytest.approx(
        t_eq2 * 2.0 / (2.0 * math.pi / math.sqrt(G_M_S2))
    )
    # Fig. 9: a 36 t container at 0.4 B applied suddenly; the spectral peak is the damped period
    moment = 36_000.0 * G_M_S2 * 0.4 * ship.breadth_m
    phi_s = ship.static_heel_rad(moment)
    lin = model.linearize(phi_s)
    t = np.arange(0.0, 300.0, 0.1)
    heel, _ = model.simulate([ship.static_heel_rad(0.0), 0.0], t, moment)
    damped = lin.natural_period_s / math.sqrt(1.0 - lin.damping_ratio**2)
    assert spectral_peak_period_s(t, heel) == pytest.approx(damped, rel=2e-3)
    assert heel[-1] == pytest.approx(phi_s, abs=1e-2 * phi_s)  # settles at the static heel
    assert np.max(heel) < ship.dynamic_heel_rad(moment)  # damping takes some of the overshoot
