"""The ship's condition learnt from the landings: GM, roll period, inertia and damping.

Every landing is an inclining experiment and every roll a decay test. From a record of the heel
(the inclinometer's or the deck scanner's; sign convention of `ship_model`: positive heel lifts
port, a weight at ``+y`` heels the ship negatively) this module identifies:

* **the static heel** before and after the container's weight passes to the ship, with the roll
  oscillation removed by a least-squares fit of an offset plus a decaying oscillation
  (`fit_roll_decay`) and its standard deviation from the fit's covariance (the heel's noise
  over the averaging window);
* **GM by the inclining principle** (`identify_gm`) from that heel change;
* **the natural period and the damping** from the same decay: the linear damping ratio of the
  fit, and the standard roll-decay analysis (`decrement_analysis`: decrement per half cycle
  against amplitude, ``d = alpha*phi + beta*phi**2``) for the linear and quadratic parts and
  the equivalent linear damping at the amplitude seen;
* **the roll inertia** from the period and GM, ``I = Delta*g*GM*(T/(2*pi))**2``
  (`inertia_from_period`; displacement, GM and period of the same condition);
* **the consistency alarm** (`consistency_alarm`): a static heel, heel change or period that
  disagrees with the ship's data beyond the thresholds of `IdentificationParams`, the paper's
  "critical criteria of the computation correctness".

`identify_landing` composes them for one landing; its `IdentifiedShip` is what
`controller.LandingMPC` exposes after a landing (``mpc.identified``) and takes as the prior of
the next (``LandingMPC(..., prior=identified)``, through `apply_prior`).

GM by the inclining principle
-----------------------------
Adding the container (mass ``m`` at ``(y, z)``) is adding it on the centreline at height ``z``
(which changes KG, displacement and KM, but not the heel) and then shifting it by ``y``. The
shift gives the textbook inclining formula, to first order (linear righting lever
``GZ = GM*sin(phi)``, no initial list)::

    GM1 = -m*y / (Delta1*tan(dphi))                                   (`inclining_gm_m`)

with ``Delta1 = Delta + m`` and ``GM1`` the GM *after* the transfer (``dphi`` is negative for a
container to port: hence the minus). Its error is that of the linear lever: on a wall-sided
hull ``GZ = sin(phi)*(GM + BM/2*tan(phi)**2)``, a relative error of about
``BM*tan(phi)**2/(2*GM)`` (0.14 % for B-354, BM 6.45 m and GM 1.06 m, heeled 1.23 deg by the
paper's 36 t at 8.8 m; 12 % for a tender feeder, BM 6 m and GM 0.5 m, heeled 8 deg), plus,
with an initial list ``phi0``, a relative error of about
``(tan(phi0)/tan(dphi))*m*(z - T)/(Delta*GM)``.

`identify_gm` removes both. A wrong GM in a stability booklet is a wrong KG (the hull's cross
curves are hydrostatics, KN does not depend on the loading): the true lever is
``GZ_b(phi) - dKG*sin(phi)`` with ``GZ_b`` the booked one and ``dKG`` the error carried by the
ship's own mass (after the transfer ``Delta1*dKG1 = Delta*dKG``). The two equilibria
``Delta*g*GZ(phi0) = M0*cos(phi0)`` and ``Delta1*g*GZ1(phi1) = (M0 + dM)*cos(phi1)``, with
``dM = -m*g*y`` and the ship's own list moment ``M0`` unknown, are then linear in ``M0`` and
``dKG``; eliminating ``M0``::

    dKG = (Delta1*GZ1_b(phi1)/cos(phi1) - Delta*GZ_b(phi0)/cos(phi0) - dM/g)
          / (Delta*(tan(phi1) - tan(phi0)))

exact for any heel on the booked GZ curves (to the tables' accuracy), and ``GM = GM_b - dKG``.
Its standard deviation follows from those of the two heels (central differences). The
container's centre of gravity is taken at half its height above the landing surface, as in
`controller.landing_model`.

Roll period and damping
-----------------------
The decay fit is ``phi(t) = c + exp(-s*t)*(a*cos(w*t) + b*sin(w*t))``: natural frequency
``wn = sqrt(w**2 + s**2)``, linear ratio ``zeta = s/wn``. For the roll equation
``I*phi'' + b1*phi' + b2*phi'*|phi'| + C*phi = 0`` the energy lost over half a cycle of
amplitude ``phi_a`` gives the decrement ``d = pi*zeta*phi_a + (4*b2/(3*I))*phi_a**2``, so
``alpha = pi*zeta``, ``beta = 4*b2/(3*I)`` and the equivalent linear ratio at ``phi_a`` is
``(alpha + beta*phi_a)/pi``. The controller's model is linear in the roll rate: it takes the
equivalent linear ratio.

Standard deviations are from the least-squares covariances with the residuals' variance, so
they hold for white measurement noise. The static heels the GM comes from carry more: what
the record's model leaves out (`honest_offset_std_rad`: correlated residuals, a swell found;
`profile_offset_std_rad`: roll periods a short record cannot tell apart), an unannounced heel
step read past (`find_heel_step`), and a relative floor on the GM; a fit outside a plausible
range of the booked GM is rejected, and `merge_identified` gates each fit against the held
estimate (`GMRejection`).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from controller.config import IdentificationParams
from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError

__all__ = [
    "ConsistencyAlarm",
    "DecayFit",
    "DecrementFit",
    "GMEstimate",
    "GMRejection",
    "HeelStep",
    "IdentifiedShip",
    "apply_prior",
    "consistency_alarm",
    "decrement_analysis",
    "UnmodelledMotion",
    "find_heel_step",
    "find_unmodelled_sinusoid",
    "fit_roll_decay",
    "honest_offset_std_rad",
    "profile_offset_std_rad",
    "identify_gm",
    "identify_landing",
    "inclining_gm_m",
    "inertia_from_period",
    "kg_shift_from_heels_m",
    "known_moment_response_rad",
    "merge_identified",
]

_TWO_PI = 2.0 * math.pi

#: Fewest decrements (whole half cycles minus one) from which the quadratic part is fitted.
MIN_QUADRATIC_DECREMENTS = 5


class ConsistencyAlarm(enum.IntFlag):
    """What the measured roll says against the ship's data (`consistency_alarm`)."""

    NONE = 0
    #: The static heel before the landing differs from the booked one.
    STATIC_HEEL = 1
    #: The static heel change under the container's moment differs from the booked one.
    HEEL_CHANGE = 2
    #: The natural roll period differs from the booked one.
    PERIOD = 4


class GMRejection(enum.IntFlag):
    """Why a landing's GM fit is not in the held estimate (`IdentifiedShip.gm_rejection`)."""

    NONE = 0
    #: Not physical: GM <= 0 or outside the plausible range about the booked one
    #: (`IdentificationParams.gm_plausible_min_factor`, ``gm_plausible_max_factor``).
    IMPLAUSIBLE = 1
    #: It disagrees with the held estimate beyond the merge gate
    #: (`IdentificationParams.merge_gate_sigmas`); kept as the candidate of a change.
    DISAGREES = 2


# ---------------------------------------------------------------------------- input checks
def _series(t_s: ArrayLike, heel_rad: ArrayLike, min_samples: int = 8) -> tuple[NDArray, NDArray]:
    """Finite samples of a heel record, sorted by time (raises on too few)."""
    t = np.asarray(t_s, dtype=float).reshape(-1)
    y = np.asarray(heel_rad, dtype=float).reshape(-1)
    if t.shape != y.shape:
        raise ConfigError(f"t_s / heel_rad: shapes {t.shape} and {y.shape} differ")
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    if t.size < min_samples:
        raise ConfigError(f"heel_rad: {t.size} finite samples; at least {min_samples} are needed")
    order = np.argsort(t, kind="stable")
    return t[order], y[order]


def _positive(name: str, value: float, unit: str = "") -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{name}: {v!r} {unit} is not allowed; allowed (0, inf) {unit}".strip())
    return v


# ---------------------------------------------------------------------------- the decay fit
@dataclass(frozen=True)
class DecayFit:
    """Least-squares fit of ``c + exp(-s*t')*(a*cos(w*t') + b*sin(w*t'))``, ``t' = t - t0``.

    Attributes
    ----------
    offset_rad, offset_std_rad : float
        ``c``: the static heel about which the ship rolls (rad), and its standard deviation.
    natural_period_s, natural_period_std_s : float
        ``2*pi/wn`` (s), ``wn = sqrt(w**2 + s**2)``; ``nan`` std when held fixed.
    damping_ratio, damping_ratio_std : float
        ``zeta = s/wn``; ``nan`` std when held fixed.
    amplitude_rad : float
        Oscillation amplitude at ``t0`` (rad), ``hypot(a, b)``.
    t0_s, duration_s : float
        Start and length of the record (s).
    residual_std_rad : float
        Standard deviation of the residuals (rad): the heel's noise as the fit sees it.
    params : tuple of float
        ``(c, a, b, w, s)``.
    free_period : bool
        Whether the period was fitted (else held at the guess).
    residual_lag1_correlation : float
        Lag-1 autocorrelation of the residuals (about 0 for white noise; near 1 when the
        model leaves out a slow motion: a moment step, a swell), for `honest_offset_std_rad`.
    """

    offset_rad: float
    offset_std_rad: float
    natural_period_s: float
    natural_period_std_s: float
    damping_ratio: float
    damping_ratio_std: float
    amplitude_rad: float
    t0_s: float
    duration_s: float
    residual_std_rad: float
    params: tuple[float, float, float, float, float]
    free_period: bool
    residual_lag1_correlation: float = 0.0

    def model_rad(self, t_s: ArrayLike) -> NDArray:
        """The fitted heel (rad) at times ``t_s``."""
        c, a, b, w, s = self.params
        tt = np.asarray(t_s, dtype=float) - self.t0_s
        return c + np.exp(-s * tt) * (a * np.cos(w * tt) + b * np.sin(w * tt))


def _linear_fit(tt: NDArray, y: NDArray, w: float, s: float) -> tuple[NDArray, NDArray, float]:
    """(c, a, b), their covariance and the residuals' sum of squares at fixed ``w``, ``s``."""
    e = np.exp(-s * tt)
    X = np.column_stack([np.ones_like(tt), e * np.cos(w * tt), e * np.sin(w * tt)])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ coef
    sse = float(r @ r)
    dof = max(tt.size - 3, 1)
    cov = np.linalg.pinv(X.T @ X) * (sse / dof)
    return coef, cov, sse


def fit_roll_decay(
    t_s: ArrayLike,
    heel_rad: ArrayLike,
    *,
    period_guess_s: float,
    damping_guess: float = 0.05,
    free_period: bool = True,
    free_damping: bool = True,
) -> DecayFit:
    """Fit an offset plus a decaying oscillation to a heel record (the roll-decay fit).

    The model is ``c + exp(-zeta*wn*t')*(a*cos(w*t') + b*sin(w*t'))`` with
    ``w = wn*sqrt(1 - zeta**2)``; ``c, a, b`` enter linearly, ``wn`` and ``zeta`` are fitted
    (Levenberg-Marquardt, `scipy.optimize.least_squares`) from the best point of a grid over
    0.6-1.6 times the guessed period, or held at the guesses.

    Parameters
    ----------
    t_s, heel_rad : array_like, shape (n,)
        Times (s) and heel (rad); non-finite samples are dropped; n >= 8 finite.
    period_guess_s : float
        The booked natural period (s), > 0.
    damping_guess : float
        The booked linear damping ratio, in [0, 1).
    free_period : bool
        Fit the natural frequency (default); False holds it at the guess (a record shorter
        than a roll period).
    free_damping : bool
        Fit the damping ratio (default); False holds it at the guess.

    Returns
    -------
    DecayFit

    Raises
    ------
    ConfigError
        On too few samples or bad guesses.
    """
    t, y = _series(t_s, heel_rad)
    period = _positive("period_guess_s", period_guess_s, "s")
    zeta0 = float(damping_guess)
    if not 0.0 <= zeta0 < 1.0:
        raise ConfigError(f"damping_guess: {zeta0!r} is outside the allowed range [0, 1)")
    t0 = float(t[0])
    tt = t - t0
    wn0 = _TWO_PI / period

    def ws(wn: float, zeta: float) -> tuple[float, float]:
        z = min(max(zeta, -0.95), 0.95)
        return wn * math.sqrt(1.0 - z * z), z * wn

    # start: the best of a grid, each point with its linear part solved exactly
    factors = np.linspace(0.6, 1.6, 51) if free_period else np.array([1.0])
    zetas = (0.0, 0.5 * zeta0, zeta0, 2.0 * zeta0 + 0.02) if free_damping else (zeta0,)
    best: tuple[float, float, float, NDArray] = (math.inf, wn0, zeta0, np.zeros(3))
    for factor in factors:
        for zeta in zetas:
            coef, _, sse = _linear_fit(tt, y, *ws(wn0 / factor, zeta))
            if sse < best[0]:
                best = (sse, wn0 / factor, zeta, coef)
    _, wn_start, zeta_start, coef = best
    full = np.array([coef[0], coef[1], coef[2], wn_start, zeta_start])
    free = np.array([True, True, True, free_period, free_damping])
    scale_y = max(float(np.std(y)), 1e-9)

    def model(p: NDArray) -> NDArray:
        c, a, b, wn, zeta = p
        w, s = ws(wn, zeta)
        e = np.exp(-s * tt)
        return c + e * (a * np.cos(w * tt) + b * np.sin(w * tt))

    def residual(q: NDArray) -> NDArray:
        p = full.copy()
        p[free] = q
        return (model(p) - y) / scale_y

    x_scale = np.array([scale_y, scale_y, scale_y, wn_start, max(zeta_start, 0.02)])[free]
    sol = least_squares(residual, full[free], x_scale=x_scale, method="lm", xtol=1e-12, ftol=1e-12)
    p = full.copy()
    p[free] = sol.x
    r = sol.fun * scale_y
    n_free = int(np.count_nonzero(free))
    s2 = float(r @ r) / max(t.size - n_free, 1)
    J = sol.jac * scale_y
    cov_free = np.linalg.pinv(J.T @ J) * s2
    cov = np.zeros((5, 5))
    cov[np.ix_(free, free)] = cov_free
    c, a, b, wn, zeta = (float(v) for v in p)
    wn = abs(wn)
    w, s = ws(wn, zeta)
    wn_std = math.sqrt(max(cov[3, 3], 0.0)) if free_period else math.nan
    return DecayFit(
        offset_rad=c,
        offset_std_rad=math.sqrt(max(float(cov[0, 0]), 0.0)),
        natural_period_s=_TWO_PI / wn,
        natural_period_std_s=_TWO_PI * wn_std / wn**2,
        damping_ratio=zeta,
        damping_ratio_std=math.sqrt(max(cov[4, 4], 0.0)) if free_damping else math.nan,
        amplitude_rad=math.hypot(a, b),
        t0_s=t0,
        duration_s=float(tt[-1]),
        residual_std_rad=math.sqrt(s2),
        params=(c, a, b, w, s),
        free_period=free_period,
        residual_lag1_correlation=_lag1_correlation(r),
    )


def _lag1_correlation(r: NDArray) -> float:
    """Lag-1 autocorrelation of a residual series (0 for fewer than 3 samples or none)."""
    r = r - float(np.mean(r))
    den = float(r @ r)
    if r.size < 3 or den <= 0.0:
        return 0.0
    return float(r[1:] @ r[:-1]) / den


def honest_offset_std_rad(
    fit: DecayFit,
    *,
    n_samples: int,
    swell_amplitude_rad: float = math.nan,
    swell_period_s: float = math.nan,
) -> float:
    """The static heel's standard deviation with what the fit's model leaves out (rad).

    The least-squares std (`DecayFit.offset_std_rad`) holds for white residuals. A heel step
    the record's model does not know of (another crane's unannounced load) or a swell leave
    slow, correlated residuals: the std of a mean of an AR(1) series of lag-1 correlation
    ``rho`` is ``sqrt((1 + rho)/(1 - rho))`` times the white one (effective samples
    ``n*(1 - rho)/(1 + rho)``, at least 1). A ``rho`` within the white-noise scatter
    (``2/sqrt(n)``) is taken as 0, so a clean record's std is the fit's own.

    A swell (its roll amplitude ``A`` and period, `controller.swell`) that the offset may
    have absorbed adds ``A**2/(2*max(1, cycles))`` to the variance, ``cycles`` the swell
    periods in the record: a sinusoid's mean over a whole number of cycles is zero, over a
    window of a cycle or less it can be anywhere within its amplitude.
    """
    n = max(int(n_samples), 1)
    rho = fit.residual_lag1_correlation
    var = fit.offset_std_rad**2
    if math.isfinite(rho) and rho > 2.0 / math.sqrt(n):
        rho = min(rho, 1.0 - 1e-9)
        n_eff = max(n * (1.0 - rho) / (1.0 + rho), 1.0)
        # the residuals' own variance over the effective samples, at least the white figure
        var = max(var * n / n_eff, fit.residual_std_rad**2 / n_eff)
    var += _swell_variance(fit.duration_s, swell_amplitude_rad, swell_period_s)
    return math.sqrt(var)


#: Period factors (of the fit's period) of the offset's profile (`profile_offset_std_rad`).
PROFILE_PERIOD_FACTORS = np.linspace(0.5, 1.6, 23)
#: The profile's chi-square rise of a 3-sigma interval.
PROFILE_DELTA_CHI2 = 9.0


def profile_offset_std_rad(t_s: ArrayLike, heel_rad: ArrayLike, fit: DecayFit) -> float:
    """The static heel's std over the roll periods the record cannot tell apart (rad).

    A record shorter than a roll period or two cannot separate the offset from an
    oscillation of another period (a swell the detector has not found, the roll at a period
    off the booked one): the fit at the held period has small, white-looking residuals and a
    small std, and an offset off by up to the swell's amplitude. The profile refits the offset
    and an oscillation (the fit's damping) at periods `PROFILE_PERIOD_FACTORS` times the fit's,
    keeps those whose residual sum of squares is within `PROFILE_DELTA_CHI2` (a 3-sigma
    interval; the residuals' variance over the AR(1) effective samples, as in
    `honest_offset_std_rad`) of the best, and returns a third of the largest offset
    difference among them: 0 when the record pins the period (a clean record).
    """
    t, y = _series(t_s, heel_rad)
    tt = t - fit.t0_s
    c, a, b, w, s = fit.params
    wn = math.hypot(w, s)
    zeta = s / wn if wn > 0.0 else 0.0
    rows: list[tuple[float, float]] = []
    for factor in PROFILE_PERIOD_FACTORS:
        wf = wn / float(factor)
        coef, _, sse = _linear_fit(tt, y, wf * math.sqrt(max(1.0 - zeta * zeta, 0.0)), zeta * wf)
        rows.append((sse, float(coef[0])))
    r = y - fit.model_rad(t)
    sse0 = float(r @ r)
    rows.append((sse0, fit.offset_rad))
    best = min(sse for sse, _ in rows)
    if best <= 0.0:
        return 0.0
    n = t.size
    rho = _lag1_correlation(r)
    n_eff = float(n)
    if rho > 2.0 / math.sqrt(n):
        rho = min(rho, 1.0 - 1e-9)
        n_eff = max(n * (1.0 - rho) / (1.0 + rho), 1.0)
    var = best / n_eff
    offsets = [off for sse, off in rows if (sse - best) / var <= PROFILE_DELTA_CHI2]
    return (max(offsets) - min(offsets)) / 3.0 if offsets else 0.0


def _swell_variance(duration_s: float, amplitude_rad: float, period_s: float) -> float:
    """A swell's share in a static heel's variance over a record (`honest_offset_std_rad`)."""
    amp, period = float(amplitude_rad), float(period_s)
    if not (math.isfinite(amp) and amp > 0.0 and math.isfinite(period) and period > 0.0):
        return 0.0
    return amp**2 / (2.0 * max(1.0, float(duration_s) / period))


# ---------------------------------------------------------------------------- a heel step
#: The step scan (`find_heel_step`): its times every this many seconds, and none nearer the
#: record's ends than `STEP_SCAN_MARGIN_S` (a step there is the offset's, or a ramp's end).
STEP_SCAN_EVERY_S = 1.0
STEP_SCAN_MARGIN_S = 2.0
#: The F ratio ``(RSS0 - RSS1)/(RSS1/(n - 6))`` a step must exceed to be taken: about a
#: 5-sigma step. Scanning some 30 step times and 22 (period, damping) pairs, the largest
#: ratio over white noise alone stays near 15 (a chi-square(1) maximum over ~700 draws).
STEP_F_THRESHOLD = 25.0
#: Largest residual std of the step's model, in the record's noise std (first differences):
#: a step that leaves more (a swell, another motion it only partly fits) is not taken.
STEP_MAX_RESIDUAL_RATIO = 2.0


@dataclass(frozen=True)
class HeelStep:
    """A step in a heel record that its decay model does not know of (`find_heel_step`).

    Attributes
    ----------
    time_s, step_rad : float
        When (s) and how large (rad) the heel stepped.
    level_start_rad, level_start_std_rad : float
        The static heel before the step (the record's start side), rad, and its std.
    level_end_rad, level_end_std_rad : float
        The static heel after it (the end side), rad, and its std.
    f_ratio : float
        The step's F ratio against the same model without it.
    """

    time_s: float
    step_rad: float
    level_start_rad: float
    level_start_std_rad: float
    level_end_rad: float
    level_end_std_rad: float
    f_ratio: float


def find_heel_step(
    t_s: ArrayLike,
    heel_rad: ArrayLike,
    *,
    period_guess_s: float,
    damping_guess: float = 0.05,
    no_step_fit: DecayFit | None = None,
) -> HeelStep | None:
    """Scan a heel record for one step its model (offset plus decaying roll) leaves out.

    An unannounced moment (another crane's load) inside the record steps the static heel: a
    decay fit then takes an offset between the two levels, or bends its oscillation over the
    step, with a small residual and a small std. The scan fits ``c + b*H(t - tau) +
    exp(-s*t)*(a1*cos(w*t) + a2*sin(w*t))`` by linear least squares over step times
    ``tau`` every `STEP_SCAN_EVERY_S` and a grid of periods (0.6-1.6 times the guess) and two
    damping ratios, against the same grid without the step; the best step is taken when its
    F ratio exceeds `STEP_F_THRESHOLD` and its model leaves residuals within
    `STEP_MAX_RESIDUAL_RATIO` times the record's noise. With ``no_step_fit`` (the record's
    `fit_roll_decay`, its period and damping refined) the step must beat that fit too, so
    that a period between the grid's points is not mistaken for a step.

    Returns
    -------
    HeelStep or None
        None when no step stands out (or the record is too short to scan).
    """
    t, y = _series(t_s, heel_rad, min_samples=16)
    period = _positive("period_guess_s", period_guess_s, "s")
    tt = t - float(t[0])
    taus = np.arange(STEP_SCAN_MARGIN_S, float(tt[-1]) - STEP_SCAN_MARGIN_S, STEP_SCAN_EVERY_S)
    if taus.size == 0:
        return None
    zeta0 = min(max(float(damping_guess), 0.0), 0.9)
    best0 = math.inf
    best1: tuple[float, float, NDArray, NDArray] | None = None
    ones = np.ones_like(tt)
    for factor in np.linspace(0.6, 1.6, 11):
        wn = _TWO_PI / (period * factor)
        for zeta in (zeta0, 2.0 * zeta0 + 0.02):
            e = np.exp(-zeta * wn * tt)
            wd = wn * math.sqrt(1.0 - zeta * zeta)
            base = np.column_stack([ones, e * np.cos(wd * tt), e * np.sin(wd * tt)])
            coef, *_ = np.linalg.lstsq(base, y, rcond=None)
            r = y - base @ coef
            best0 = min(best0, float(r @ r))
            for tau in taus:
                X = np.column_stack([base, (tt >= tau).astype(float)])
                coef, *_ = np.linalg.lstsq(X, y, rcond=None)
                r = y - X @ coef
                sse = float(r @ r)
                if best1 is None or sse < best1[0]:
                    best1 = (sse, float(tau), X, coef)
    if best1 is None:
        return None
    if no_step_fit is not None:
        r = y - no_step_fit.model_rad(t)
        best0 = min(best0, float(r @ r))
    sse1, tau, X, coef = best1
    dof = max(tt.size - 6, 1)
    if sse1 <= 0.0:
        return None
    f_ratio = (best0 - sse1) / (sse1 / dof)
    if not f_ratio > STEP_F_THRESHOLD:
        return None
    # the step must explain the record down to its noise (from the first differences, which
    # a smooth roll hardly feeds at the sensors' rates): a swell or a second motion the step
    # only partly fits leaves residuals well above it, and the step is not taken
    noise_var = 0.5 * float(np.var(np.diff(y)))
    if sse1 / tt.size > STEP_MAX_RESIDUAL_RATIO**2 * noise_var:
        return None
    cov = np.linalg.pinv(X.T @ X) * (sse1 / dof)
    r = y - X @ coef
    # the levels' stds with the residuals' correlation (`honest_offset_std_rad`)
    n = tt.size
    rho = _lag1_correlation(r)
    scale = 1.0
    if rho > 2.0 / math.sqrt(n):
        rho = min(rho, 1.0 - 1e-9)
        scale = max((1.0 + rho) / (1.0 - rho), 1.0)
    start_var = float(cov[0, 0]) * scale
    end_var = float(cov[0, 0] + cov[3, 3] + 2.0 * cov[0, 3]) * scale
    return HeelStep(
        time_s=float(t[0]) + tau,
        step_rad=float(coef[3]),
        level_start_rad=float(coef[0]),
        level_start_std_rad=math.sqrt(max(start_var, 0.0)),
        level_end_rad=float(coef[0] + coef[3]),
        level_end_std_rad=math.sqrt(max(end_var, 0.0)),
        f_ratio=float(f_ratio),
    )


# ---------------------------------------------------------------------------- a slow motion
#: The F ratio a sinusoid common to a landing's two windows must exceed to be taken as a
#: motion their decay fits leave out (`find_unmodelled_sinusoid`). On B-354's 200-move plan
#: (120 landings a variant) the calm landings with no other crane's transfer in their window
#: stayed at or below 8; every landing in a 0.55 deg swell was above 130, and those with an
#: unannounced transfer went up to 4900.
UNMODELLED_F_THRESHOLD = 25.0
#: Candidate periods of that sinusoid, in the after window's roll period.
UNMODELLED_PERIOD_FACTORS = np.geomspace(0.4, 1.6, 25)


@dataclass(frozen=True)
class UnmodelledMotion:
    """A sinusoid common to a landing's two heel windows (`find_unmodelled_sinusoid`).

    Attributes
    ----------
    period_s, amplitude_rad : float
        Its period (s) and amplitude (rad).
    f_ratio : float
        Its F ratio against the two windows' decay models alone.
    """

    period_s: float
    amplitude_rad: float
    f_ratio: float


def _free_columns(tt: NDArray, fit: DecayFit) -> list[NDArray]:
    """A window's offset and free roll at its fit's frequency and decay (its decay model).

    Without the derivative columns of `controller.swell`'s free basis: over a window of a
    roll period or less those five columns fit nearly any smooth heel, a swell's included
    (on B-354's plan in a 0.55 deg swell the test then missed records whose fits were 6 %
    off with a 1 % std)."""
    _, _, _, w, s = fit.params
    e = np.exp(-s * tt)
    return [np.ones_like(tt), e * np.cos(w * tt), e * np.sin(w * tt)]


def find_unmodelled_sinusoid(
    t_before_s: ArrayLike,
    heel_before_rad: ArrayLike,
    fit_before: DecayFit,
    t_after_s: ArrayLike,
    heel_after_rad: ArrayLike,
    fit_after: DecayFit,
) -> UnmodelledMotion | None:
    """A slow motion through both windows of a landing that their decay fits leave out.

    A swell (or another crane's moment) runs through the hanging and the loaded records
    alike; over windows of a roll period or less each window's decay fit absorbs it into its
    offset, with white residuals and a small std. Fitted jointly, each window with its own
    offset and free roll at its fit's period and damping (`_free_columns`), plus one
    sinusoid common to both (on the record's one clock) of a period
    `UNMODELLED_PERIOD_FACTORS` times the after window's roll period, the motion stands
    out: its F ratio ``((RSS0 - RSS1)/2)/(RSS1/(n - 8))`` exceeds `UNMODELLED_F_THRESHOLD`.
    A candidate whose columns the free basis explains to more than
    ``1 - controller.swell.MIN_DISTINCT_FRACTION`` of their energy is not considered (the
    roll itself).

    Returns
    -------
    UnmodelledMotion or None
        The best candidate if it stands out, else None.
    """
    from controller.swell import MIN_DISTINCT_FRACTION

    t0, y0 = _series(t_before_s, heel_before_rad)
    t1, y1 = _series(t_after_s, heel_after_rad)
    t = np.concatenate([t0, t1])
    y = np.concatenate([y0, y1])
    n0, n = t0.size, t0.size + t1.size
    base = np.zeros((n, 6))
    base[:n0, :3] = np.column_stack(_free_columns(t0 - fit_before.t0_s, fit_before))
    base[n0:, 3:] = np.column_stack(_free_columns(t1 - fit_after.t0_s, fit_after))
    q, _ = np.linalg.qr(base)
    r0 = y - q @ (q.T @ y)
    rss0 = float(r0 @ r0)
    period = _TWO_PI / math.hypot(fit_after.params[3], fit_after.params[4])
    best: tuple[float, float, float] | None = None
    tc = t - float(t[0])
    for factor in UNMODELLED_PERIOD_FACTORS:
        w = _TWO_PI / (period * float(factor))
        cols = np.column_stack([np.cos(w * tc), np.sin(w * tc)])
        proj = cols - q @ (q.T @ cols)
        if float(np.sum(proj**2)) < MIN_DISTINCT_FRACTION * float(np.sum(cols**2)):
            continue
        coef, *_ = np.linalg.lstsq(proj, r0, rcond=None)
        r1 = r0 - proj @ coef
        rss1 = float(r1 @ r1)
        if best is None or rss1 < best[0]:
            full, *_ = np.linalg.lstsq(np.column_stack([base, cols]), y, rcond=None)
            best = (rss1, period * float(factor), math.hypot(full[6], full[7]))
    if best is None or best[0] <= 0.0:
        return None
    f_ratio = ((rss0 - best[0]) / 2.0) / (best[0] / max(n - 8, 1))
    if not f_ratio > UNMODELLED_F_THRESHOLD:
        return None
    return UnmodelledMotion(period_s=best[1], amplitude_rad=best[2], f_ratio=float(f_ratio))


# ---------------------------------------------------------------------------- decrements
@dataclass(frozen=True)
class DecrementFit:
    """The roll-decay analysis: decrement per half cycle ``d = alpha*phi + beta*phi**2``.

    Attributes
    ----------
    alpha, alpha_std : float
        Linear coefficient (``pi*zeta``) and its standard deviation.
    beta_1_rad, beta_std_1_rad : float
        Quadratic coefficient (1/rad; ``4*b2/(3*I)``) and its standard deviation; 0 and ``nan``
        for the linear fit alone (`decrement_analysis`).
    alpha_beta_cov_1_rad : float
        Covariance of ``alpha`` and ``beta`` (1/rad); 0 for the linear fit alone.
    amplitudes_rad : tuple of float
        The successive peak amplitudes about the offset (rad).
    mean_amplitude_rad : float
        Mean of the amplitudes the decrements were measured at (rad).
    """

    alpha: float
    alpha_std: float
    beta_1_rad: float
    beta_std_1_rad: float
    alpha_beta_cov_1_rad: float
    amplitudes_rad: tuple[float, ...]
    mean_amplitude_rad: float

    @property
    def linear_damping_ratio(self) -> float:
        """``zeta = alpha/pi``."""
        return self.alpha / math.pi

    @property
    def linear_damping_ratio_std(self) -> float:
        return self.alpha_std / math.pi

    def equivalent_damping_ratio(self, amplitude_rad: float | None = None) -> tuple[float, float]:
        """Equivalent linear ratio ``(alpha + beta*phi_a)/pi`` at an amplitude (rad; default
        the mean amplitude seen) and its standard deviation."""
        phi_a = self.mean_amplitude_rad if amplitude_rad is None else float(amplitude_rad)
        value = (self.alpha + self.beta_1_rad * phi_a) / math.pi
        var = self.alpha_std**2
        if math.isfinite(self.beta_std_1_rad):
            var += (self.beta_std_1_rad * phi_a) ** 2 + 2.0 * phi_a * self.alpha_beta_cov_1_rad
        return value, math.sqrt(max(var, 0.0)) / math.pi

    def quadratic_damping_n_m_s2(self, inertia_kg_m2: float) -> tuple[float, float]:
        """``b2 = 3*I*beta/4`` (N*m*s^2) and its standard deviation, for a roll inertia."""
        k = 0.75 * float(inertia_kg_m2)
        return k * self.beta_1_rad, k * self.beta_std_1_rad


def _peak(tt: NDArray, r: NDArray, lo: float, hi: float) -> float | None:
    """Largest |r| in [lo, hi) refined by a parabola through the samples near it."""
    m = (tt >= lo) & (tt < hi)
    if np.count_nonzero(m) < 5:
        return None
    idx = np.flatnonzero(m)
    k = idx[int(np.argmax(np.abs(r[idx])))]
    half = 0.12 * (hi - lo)
    near = (tt >= tt[k] - half) & (tt <= tt[k] + half)
    if np.count_nonzero(near) < 3:
        return float(abs(r[k]))
    x = tt[near] - tt[k]
    coeff = np.polyfit(x, r[near], 2)
    a2, a1, a0 = (float(v) for v in coeff)
    if a2 != 0.0:
        xv = -a1 / (2.0 * a2)
        if abs(xv) <= half:
            return abs(a0 - a1 * a1 / (4.0 * a2))
    return float(abs(r[k]))


def decrement_analysis(t_s: ArrayLike, heel_rad: ArrayLike, fit: DecayFit) -> DecrementFit:
    """Decrement per half cycle against amplitude, from the peaks of a decaying roll.

    The record is cut into half periods at the zero crossings of the fitted oscillation
    (`fit_roll_decay`, so noise does not make spurious crossings); in each, the peak about the
    fit's offset is refined by a parabola over the samples within 12 % of the half period. The
    decrements ``A_k - A_(k+1)`` against the mean amplitudes ``(A_k + A_(k+1))/2`` are fitted
    by least squares: ``alpha`` and ``beta`` with `MIN_QUADRATIC_DECREMENTS` or more
    decrements over amplitudes that span a factor of 2 or more, else ``alpha`` alone. Over a
    narrower span, or with fewer points, the two columns are nearly collinear and ``beta`` is
    noise whose standard deviation (from 1-2 degrees of freedom) understates it: on the
    simulator's landings (residual roll 0.04-0.4 deg, 4-5 half cycles) ``b2`` came out
    between -2e12 and 1e12 N*m*s^2 against a true 1e9, at "3 sigma" in some.

    Raises
    ------
    ConfigError
        If the fit's period is not free, or fewer than two peaks lie in the record.
    """
    if not fit.free_period:
        raise ConfigError("fit: the decay fit must have a free period (fit_roll_decay)")
    t, y = _series(t_s, heel_rad)
    c, a, b, w, s = fit.params
    tt = t - fit.t0_s
    r = y - c
    psi = math.atan2(b, a)  # a*cos(wt) + b*sin(wt) = R*cos(wt - psi): zero at wt = psi + pi/2
    k0 = math.floor((0.0 - psi - 0.5 * math.pi) / math.pi) + 1
    crossings = []
    k = k0
    while True:
        tc = (psi + 0.5 * math.pi + k * math.pi) / w
        if tc > tt[-1]:
            break
        crossings.append(tc)
        k += 1
    edges = [0.0, *[x for x in crossings if x > 0.0], float(tt[-1])]
    amps: list[float] = []
    half_period = math.pi / w
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if hi - lo < 0.9 * half_period:  # a partial half cycle at either end
            continue
        pk = _peak(tt, r, lo, hi)
        if pk is not None:
            amps.append(pk)
    if len(amps) < 2:
        raise ConfigError(
            f"heel_rad: {len(amps)} whole half cycle(s) in {fit.duration_s:.1f} s; the "
            "decrement analysis needs at least 2 peaks"
        )
    A = np.array(amps)
    d = A[:-1] - A[1:]
    m = 0.5 * (A[:-1] + A[1:])
    if d.size >= MIN_QUADRATIC_DECREMENTS and float(A.max()) >= 2.0 * float(A.min()):
        X = np.column_stack([m, m * m])
        coef, *_ = np.linalg.lstsq(X, d, rcond=None)
        res = d - X @ coef
        s2 = float(res @ res) / max(d.size - 2, 1)
        cov = np.linalg.pinv(X.T @ X) * s2
        alpha, beta = float(coef[0]), float(coef[1])
        alpha_std = math.sqrt(max(float(cov[0, 0]), 0.0))
        beta_std = math.sqrt(max(float(cov[1, 1]), 0.0))
        cov_ab = float(cov[0, 1])
    else:
        alpha = float((m @ d) / (m @ m))
        res = d - alpha * m
        s2 = float(res @ res) / max(d.size - 1, 1) if d.size > 1 else 0.0
        # one decrement: its error from the peaks' noise (the fit's residual at each peak)
        s2 = max(s2, 2.0 * fit.residual_std_rad**2 / 3.0)
        alpha_std = math.sqrt(s2 / float(m @ m))
        beta, beta_std, cov_ab = 0.0, math.nan, 0.0
    return DecrementFit(
        alpha=alpha,
        alpha_std=alpha_std,
        beta_1_rad=beta,
        beta_std_1_rad=beta_std,
        alpha_beta_cov_1_rad=cov_ab,
        amplitudes_rad=tuple(float(v) for v in A),
        mean_amplitude_rad=float(np.mean(m)),
    )


# ---------------------------------------------------------------------------- GM, inertia
def inclining_gm_m(
    *, mass_kg: float, lever_m: float, displacement_after_kg: float, heel_change_rad: float
) -> float:
    """The textbook inclining formula ``GM1 = -m*y/(Delta1*tan(dphi))`` (m).

    ``GM1`` is the GM after the mass is on board, ``Delta1`` the displacement then, ``y`` the
    mass's transverse position (+ to port) and ``dphi`` the heel change (negative for a mass to
    port). First order: see the module docstring for its error and `identify_gm` for the exact
    form.
    """
    dphi = float(heel_change_rad)
    if not (math.isfinite(dphi) and dphi != 0.0):
        raise ConfigError(f"heel_change_rad: {dphi!r} is not allowed; allowed: finite, nonzero")
    d1 = _positive("displacement_after_kg", displacement_after_kg, "kg")
    return -float(mass_kg) * float(lever_m) / (d1 * math.tan(dphi))


def kg_shift_from_heels_m(
    *,
    heel_before_rad: float,
    heel_after_rad: float,
    moment_change_n_m: float,
    displacement_before_kg: float,
    displacement_after_kg: float,
    gz_before_m: float,
    gz_after_m: float,
) -> float:
    """The ship's KG error ``dKG`` (m) from two static heels (module docstring, exact form).

    Parameters
    ----------
    heel_before_rad, heel_after_rad : float
        Measured static heels (rad) before and after the moment change.
    moment_change_n_m : float
        ``dM`` (N*m): ``-m*g*y`` for a mass ``m`` landed at ``y``.
    displacement_before_kg, displacement_after_kg : float
        ``Delta`` and ``Delta1`` (kg).
    gz_before_m, gz_after_m : float
        The booked righting levers (m) of the two conditions at the measured heels.
    """
    t0, t1 = math.tan(heel_before_rad), math.tan(heel_after_rad)
    if t1 == t0:
        raise ConfigError("heel_after_rad: equals heel_before_rad; no heel change to incline by")
    d0 = _positive("displacement_before_kg", displacement_before_kg, "kg")
    d1 = _positive("displacement_after_kg", displacement_after_kg, "kg")
    num = (
        d1 * gz_after_m / math.cos(heel_after_rad)
        - d0 * gz_before_m / math.cos(heel_before_rad)
        - moment_change_n_m / G_M_S2
    )
    return num / (d0 * (t1 - t0))


@dataclass(frozen=True)
class GMEstimate:
    """GM identified from a landing's heel change (`identify_gm`).

    Attributes
    ----------
    gm_m, gm_std_m : float
        Fluid GM of the ship before the landing (m) and its standard deviation.
    gm_after_m : float
        Fluid GM with the container on board (m).
    kg_shift_m : float
        ``dKG``: true minus booked KG of the ship before the landing (m).
    gm_first_order_m : float
        The textbook formula's GM after the transfer (`inclining_gm_m`), for comparison (m).
    heel_change_rad, booked_heel_change_rad : float
        Measured and booked static heel change (rad).
    """

    gm_m: float
    gm_std_m: float
    gm_after_m: float
    kg_shift_m: float
    gm_first_order_m: float
    heel_change_rad: float
    booked_heel_change_rad: float


def _loaded_ship(ship: Any, point: Any) -> Any:
    return ship.add_mass(
        point.mass_kg, point.x_m, point.y_m, point.z_m + 0.5 * point.container_height_m
    )


def identify_gm(
    ship: Any,
    point: Any,
    *,
    heel_before_rad: float,
    heel_after_rad: float,
    heel_before_std_rad: float = 0.0,
    heel_after_std_rad: float = 0.0,
) -> GMEstimate:
    """GM by the inclining principle from the static heels before and after a landing.

    Parameters
    ----------
    ship : ship_model.Ship
        The ship as booked, before the landing.
    point : LandingPoint
        The landing point, the container's mass and height (its centre of gravity at half its
        height above the landing surface).
    heel_before_rad, heel_after_rad : float
        Measured static heels (rad).
    heel_before_std_rad, heel_after_std_rad : float
        Their standard deviations (rad), >= 0.

    Returns
    -------
    GMEstimate
    """
    loaded = _loaded_ship(ship, point)
    d0, d1 = float(ship.displacement_kg), float(loaded.displacement_kg)
    dm = -float(point.mass_kg) * G_M_S2 * float(point.y_m)

    def shift(p0: float, p1: float) -> float:
        return kg_shift_from_heels_m(
            heel_before_rad=p0,
            heel_after_rad=p1,
            moment_change_n_m=dm,
            displacement_before_kg=d0,
            displacement_after_kg=d1,
            gz_before_m=float(ship.gz_m(p0)),
            gz_after_m=float(loaded.gz_m(p1)),
        )

    p0, p1 = float(heel_before_rad), float(heel_after_rad)
    dkg = shift(p0, p1)
    h = 1e-6
    g0 = (shift(p0 + h, p1) - shift(p0 - h, p1)) / (2 * h)
    g1 = (shift(p0, p1 + h) - shift(p0, p1 - h)) / (2 * h)
    std = math.hypot(g0 * float(heel_before_std_rad), g1 * float(heel_after_std_rad))
    booked_change = float(loaded.static_heel_rad(0.0)) - float(ship.static_heel_rad(0.0))
    return GMEstimate(
        gm_m=float(ship.gm_m) - dkg,
        gm_std_m=std,
        gm_after_m=float(loaded.gm_m) - dkg * d0 / d1,
        kg_shift_m=dkg,
        gm_first_order_m=inclining_gm_m(
            mass_kg=point.mass_kg,
            lever_m=point.y_m,
            displacement_after_kg=d1,
            heel_change_rad=p1 - p0,
        ),
        heel_change_rad=p1 - p0,
        booked_heel_change_rad=booked_change,
    )


def inertia_from_period(
    *,
    displacement_kg: float,
    gm_m: float,
    natural_period_s: float,
    gm_std_m: float = 0.0,
    natural_period_std_s: float = 0.0,
) -> tuple[float, float]:
    """Roll inertia ``I = Delta*g*GM*(T/(2*pi))**2`` (kg*m^2, with added inertia) and its
    standard deviation (``sqrt((sGM/GM)**2 + (2*sT/T)**2)`` relative)."""
    d = _positive("displacement_kg", displacement_kg, "kg")
    gm = _positive("gm_m", gm_m, "m")
    period = _positive("natural_period_s", natural_period_s, "s")
    inertia = d * G_M_S2 * gm * (period / _TWO_PI) ** 2
    rel = math.hypot(float(gm_std_m) / gm, 2.0 * float(natural_period_std_s) / period)
    return inertia, inertia * rel


# ---------------------------------------------------------------------------- the alarm
def consistency_alarm(
    *,
    params: IdentificationParams,
    heel_before_rad: float,
    booked_heel_before_rad: float,
    heel_change_rad: float = math.nan,
    booked_heel_change_rad: float = math.nan,
    natural_period_s: float = math.nan,
    booked_natural_period_s: float = math.nan,
) -> ConsistencyAlarm:
    """Flag measured static heel, heel change or period that disagree with the ship's data.

    A ``nan`` measurement is not judged. Thresholds: `IdentificationParams`.
    """
    alarm = ConsistencyAlarm.NONE
    if abs(heel_before_rad - booked_heel_before_rad) > params.heel_tolerance_rad:
        alarm |= ConsistencyAlarm.STATIC_HEEL
    if math.isfinite(heel_change_rad) and math.isfinite(booked_heel_change_rad):
        tol = params.heel_change_tolerance_fraction * abs(booked_heel_change_rad)
        if abs(heel_change_rad - booked_heel_change_rad) > tol:
            alarm |= ConsistencyAlarm.HEEL_CHANGE
    if math.isfinite(natural_period_s) and math.isfinite(booked_natural_period_s):
        tol = params.period_tolerance_fraction * booked_natural_period_s
        if abs(natural_period_s - booked_natural_period_s) > tol:
            alarm |= ConsistencyAlarm.PERIOD
    return alarm


# ---------------------------------------------------------------------------- known moments
def known_moment_response_rad(
    t_s: ArrayLike,
    moment_n_m: ArrayLike,
    *,
    A: ArrayLike,  # noqa: N803 - textbook name
    B: ArrayLike,  # noqa: N803 - textbook name
    switch_time_s: float = math.inf,
    A_after: ArrayLike | None = None,  # noqa: N803
    B_after: ArrayLike | None = None,  # noqa: N803
) -> NDArray:
    """The heel a known moment causes, from rest: what a heel record holds of the other
    cranes' announced transfers (`controller.ship_state`), to be subtracted before the fits.

    The linear roll ``[dphi, p]' = A [dphi, p] + B M(t)`` (``A`` 2x2, ``B`` 2x1, as
    `controller.prediction.RollLinearization`; from ``switch_time_s`` on ``A_after``,
    ``B_after``: the container's weight on the ship), started at rest at ``t_s[0]`` with the
    moment taken as the mean of its two ends over each interval, integrated exactly for that
    held value (the matrix exponential). A moment's step or ramp of a few seconds against a
    roll period above 10 s gives an error below 1 % of its static heel at 0.05 s samples
    (tested against a fine reference).

    Parameters
    ----------
    t_s, moment_n_m : array_like, shape (n,)
        Increasing sample times (s) and the known moment there (N*m, relative to the
        condition the record's booked heels are of).

    Returns
    -------
    ndarray, shape (n,)
        The heel deviation it causes, rad.
    """
    from scipy.linalg import expm

    t = np.asarray(t_s, dtype=float).reshape(-1)
    m = np.asarray(moment_n_m, dtype=float).reshape(-1)
    if t.shape != m.shape:
        raise ConfigError(f"t_s / moment_n_m: shapes {t.shape} and {m.shape} differ")
    out = np.zeros(t.size)
    if t.size < 2:
        return out
    if np.any(np.diff(t) < 0.0):
        raise ConfigError("t_s: sample times must not decrease")
    models = [(np.asarray(A, dtype=float), np.asarray(B, dtype=float).reshape(2, 1))]
    after = A_after is not None and B_after is not None
    if after:
        models.append(
            (np.asarray(A_after, dtype=float), np.asarray(B_after, dtype=float).reshape(2, 1))
        )
    cache: dict[tuple[int, float], tuple[NDArray, NDArray]] = {}
    x = np.zeros(2)
    for k in range(1, t.size):
        dt = float(t[k] - t[k - 1])
        which = 1 if after and t[k - 1] >= switch_time_s else 0
        key = (which, round(dt, 12))
        if key not in cache:
            a, b = models[which]
            aug = np.zeros((3, 3))
            aug[:2, :2], aug[:2, 2:] = a * dt, b * dt
            e = expm(aug)
            cache[key] = (e[:2, :2], e[:2, 2])
        ad, bd = cache[key]
        x = ad @ x + bd * (0.5 * (m[k - 1] + m[k]))
        out[k] = x[0]
    return out


# ---------------------------------------------------------------------------- one landing
@dataclass(frozen=True)
class IdentifiedShip:
    """What one landing taught about the ship (`identify_landing`); ``nan`` where not learnt.

    Attributes
    ----------
    gm_m, gm_std_m : float
        Fluid GM before the landing (m) and its standard deviation.
    kg_shift_m : float
        True minus booked KG (m).
    natural_period_s, natural_period_std_s : float
        Undamped natural roll period (s) with the container on board (the decay after the
        release), and its std.
    inertia_kg_m2, inertia_std_kg_m2 : float
        Roll inertia with added inertia (kg*m^2), ``Delta1*g*GM1*(T/(2*pi))**2`` from that
        period and the identified GM after the landing (the container's own roll inertia,
        about 0.4 % of B-354's, is in it).
    linear_damping_ratio, linear_damping_ratio_std : float
        Linear damping ratio of the decay fit (an equivalent linear ratio over the record).
    equivalent_damping_ratio, equivalent_damping_ratio_std : float
        The decrement analysis's equivalent linear ratio at ``roll_amplitude_rad``.
    quadratic_damping_n_m_s2, quadratic_damping_std_n_m_s2 : float
        ``b2`` from the decrement analysis (N*m*s^2).
    roll_amplitude_rad : float
        Mean roll amplitude of the decay record (rad).
    heel_before_rad, heel_before_std_rad, heel_after_rad, heel_after_std_rad : float
        The static heels the GM came from (rad).
    alarm : ConsistencyAlarm
        The consistency alarm against the booked data.
    booked_gm_m, booked_natural_period_s, booked_damping_ratio : float
        The booked values compared with.
    swell_period_s, swell_amplitude_rad, swell_time_s : float
        The swell found in the roll (`controller.swell`): its period (s), roll amplitude (rad)
        and when the detector last confirmed it (s, on the measurements' clock); what the next
        landing's wave filter starts on (`controller.LandingController.carry_swell`).
    gm_fit_m, gm_fit_std_m : float
        The latest landing's own GM fit (m) and its std, whether taken or not (``gm_m`` is
        the held estimate: this fit, or merged with the earlier ones, `merge_identified`).
    gm_rejection : GMRejection
        Why that fit is not in ``gm_m`` (``NONE``: it is).
    gm_candidate_m, gm_candidate_std_m : float
        The candidate of a genuine change (m): the inverse-variance mean of the fits the merge
        gate kept out that agree with each other (`merge_identified`); ``nan`` when none is
        pending.
    gm_candidate_fits : int
        How many fits are in that candidate; at `IdentificationParams.gm_change_fits` it
        replaces the held estimate.
    heel_step_f_ratio : float
        The F ratio of the unannounced heel step read in the landing's record
        (`find_heel_step`; the larger of the two windows'), 0 when none was found. Such a
        record's GM neither starts nor confirms a candidate of a change.
    unmodelled_f_ratio : float
        The F ratio of a sinusoid common to the two windows that their decay fits leave out
        (`find_unmodelled_sinusoid`: a swell, another crane's moment), 0 when none stands out.
        Its amplitude is in the static heels' stds; such a record's GM neither starts nor
        confirms a candidate of a change either.
    """

    gm_m: float = math.nan
    gm_std_m: float = math.nan
    kg_shift_m: float = math.nan
    natural_period_s: float = math.nan
    natural_period_std_s: float = math.nan
    inertia_kg_m2: float = math.nan
    inertia_std_kg_m2: float = math.nan
    linear_damping_ratio: float = math.nan
    linear_damping_ratio_std: float = math.nan
    equivalent_damping_ratio: float = math.nan
    equivalent_damping_ratio_std: float = math.nan
    quadratic_damping_n_m_s2: float = math.nan
    quadratic_damping_std_n_m_s2: float = math.nan
    roll_amplitude_rad: float = math.nan
    heel_before_rad: float = math.nan
    heel_before_std_rad: float = math.nan
    heel_after_rad: float = math.nan
    heel_after_std_rad: float = math.nan
    alarm: ConsistencyAlarm = ConsistencyAlarm.NONE
    booked_gm_m: float = math.nan
    booked_natural_period_s: float = math.nan
    booked_damping_ratio: float = math.nan
    swell_period_s: float = math.nan
    swell_amplitude_rad: float = math.nan
    swell_time_s: float = math.nan
    gm_fit_m: float = math.nan
    gm_fit_std_m: float = math.nan
    gm_rejection: GMRejection = GMRejection.NONE
    gm_candidate_m: float = math.nan
    gm_candidate_std_m: float = math.nan
    gm_candidate_fits: int = 0
    heel_step_f_ratio: float = 0.0
    unmodelled_f_ratio: float = 0.0

    def _use_equivalent(self) -> bool:
        eq_std, lin_std = self.equivalent_damping_ratio_std, self.linear_damping_ratio_std
        if not math.isfinite(self.equivalent_damping_ratio) or not math.isfinite(eq_std):
            return False
        return not (math.isfinite(lin_std) and lin_std <= eq_std)

    @property
    def damping_ratio(self) -> float:
        """The damping ratio the linear model takes: of the decrement's equivalent ratio and
        the decay fit's (both equivalent linear ratios over the record's amplitudes), the one
        with the smaller standard deviation."""
        if self._use_equivalent():
            return self.equivalent_damping_ratio
        return self.linear_damping_ratio

    @property
    def damping_ratio_std(self) -> float:
        """Standard deviation of `damping_ratio`."""
        if self._use_equivalent():
            return self.equivalent_damping_ratio_std
        return self.linear_damping_ratio_std

    def to_dict(self) -> dict[str, Any]:
        """Plain values (the alarm and the rejection as their ints), for JSON."""
        d = dataclasses.asdict(self)
        d["alarm"] = int(self.alarm)
        d["gm_rejection"] = int(self.gm_rejection)
        return d


def _booked_roll(ship: Any, roll_params: Any) -> tuple[float, float, float]:
    """(natural period s at the static heel, damping ratio, inertia kg*m^2) of a booked model."""
    from ship_model.roll import RollModel

    rm = RollModel(ship, roll_params)
    return (
        rm.linearize(None).natural_period_s,
        float(roll_params.linear_damping_ratio),
        (rm.inertia_kg_m2),
    )


def _decay_fit(
    t: NDArray, y: NDArray, *, period_s: float, zeta: float, free_period: bool
) -> DecayFit:
    return fit_roll_decay(
        t,
        y,
        period_guess_s=period_s,
        damping_guess=min(max(zeta, 0.0), 0.9),
        free_period=free_period,
    )


def identify_landing(
    *,
    ship: Any,
    point: Any,
    t_s: ArrayLike,
    heel_rad: ArrayLike,
    contact_time_s: float,
    settled_time_s: float,
    params: IdentificationParams | None = None,
    swell_amplitude_rad: float = math.nan,
    swell_period_s: float = math.nan,
) -> IdentifiedShip:
    """Identify GM, period, inertia and damping from one landing's heel record.

    The record after ``settled_time_s`` (the container's weight on the ship) is the decay test:
    its fit gives the static heel after the landing, the natural period and the damping (and
    the decrement analysis). The record before ``contact_time_s`` (the container hanging)
    gives the static heel before; when it is
    shorter than ``params.min_decay_cycles`` periods its fit holds the period at the one just
    identified, scaled to the hanging condition by the booked stiffness ratio
    ``sqrt(Delta1*GM1/(Delta*GM))`` (with the identified GM, in two passes).

    Parameters
    ----------
    ship : ship_model.Ship
        The ship as booked before the landing.
    point : LandingPoint
        The landing point, the container and the booked `RollParams` (``point.roll_params``).
    t_s, heel_rad : array_like, shape (n,)
        The heel record (s, rad).
    contact_time_s : float
        First contact (s).
    settled_time_s : float
        When the container's whole weight rests on the ship (s; the release).
    params : IdentificationParams, optional
        Thresholds (default ``IdentificationParams()``).
    swell_amplitude_rad, swell_period_s : float, optional
        A swell found in the roll (`controller.swell`; rad, s), whose part in each static
        heel is in its std (`honest_offset_std_rad`); ``nan`` (the default): none.

    Returns
    -------
    IdentifiedShip
        The period, inertia and damping are those with the container on board; ``nan`` where
        a window was too short (each needs 16 samples; the period and damping need
        ``params.min_decay_cycles`` booked periods after ``settled_time_s``).

    Notes
    -----
    The GM's std is what the heel record's model leaves out as well as its noise: each static
    heel's std is `honest_offset_std_rad` (correlated residuals: an unannounced moment step,
    a swell), and the GM's is at least ``params.gm_relative_std_floor`` of it (the linear
    heel record's model, the container's centre of gravity taken at half its height). A fit
    outside ``[gm_plausible_min_factor, gm_plausible_max_factor]`` times the booked GM (or
    <= 0) is rejected: ``gm_m``, its std, the KG shift and the inertia (which needs the GM)
    are ``nan``, the fit is in ``gm_fit_m`` and ``gm_rejection`` is ``IMPLAUSIBLE``.
    """
    p = IdentificationParams() if params is None else params
    t, y = _series(t_s, heel_rad)
    loaded = _loaded_ship(ship, point)
    period1_b, zeta_b, _ = _booked_roll(loaded, point.roll_params)
    period0_b = _booked_roll(ship, point.roll_params)[0]
    out: dict[str, Any] = {
        "booked_gm_m": float(ship.gm_m),
        "booked_natural_period_s": period1_b,
        "booked_damping_ratio": zeta_b,
    }
    before, after = t < contact_time_s, t >= settled_time_s
    if np.count_nonzero(before) < 16 or np.count_nonzero(after) < 16:
        return IdentifiedShip(**out)
    ta, ya = t[after], y[after]
    free1 = float(ta[-1] - ta[0]) >= p.min_decay_cycles * period1_b
    fit1 = _decay_fit(ta, ya, period_s=period1_b, zeta=zeta_b, free_period=free1)

    def heel_std(fit: DecayFit, tw: NDArray, yw: NDArray) -> float:
        honest = honest_offset_std_rad(
            fit,
            n_samples=tw.size,
            swell_amplitude_rad=swell_amplitude_rad,
            swell_period_s=swell_period_s,
        )
        return max(honest, profile_offset_std_rad(tw, yw, fit))

    step_f: list[float] = []

    def step_level(
        tw: NDArray, yw: NDArray, period_s: float, side: str, fit: DecayFit
    ) -> tuple[float, float]:
        """The heel on the transfer's side of an unannounced step in a window, or nan.

        Its std is at least half the difference from the no-step fit's offset: over a short
        record a step and a second oscillation (a swell with the roll) fit alike, to the
        noise, so the two readings bracket the heel. A step taken puts its F ratio in
        ``step_f``."""
        step = find_heel_step(
            tw, yw, period_guess_s=period_s, damping_guess=zeta_b, no_step_fit=fit
        )
        if step is None:
            return math.nan, math.nan
        step_f.append(step.f_ratio)
        lvl, sd = (
            (step.level_end_rad, step.level_end_std_rad)
            if side == "end"
            else (step.level_start_rad, step.level_start_std_rad)
        )
        dur = float(tw[-1] - tw[0])
        sd = max(sd, 0.5 * abs(lvl - fit.offset_rad))
        return lvl, math.sqrt(sd**2 + _swell_variance(dur, swell_amplitude_rad, swell_period_s))

    dec: DecrementFit | None = None
    period1 = period1_b
    if free1:
        period1 = fit1.natural_period_s
        out["natural_period_s"] = period1
        out["natural_period_std_s"] = fit1.natural_period_std_s
        out["linear_damping_ratio"] = fit1.damping_ratio
        out["linear_damping_ratio_std"] = fit1.damping_ratio_std
        out["roll_amplitude_rad"] = fit1.amplitude_rad
        try:
            dec = decrement_analysis(ta, ya, fit1)
        except ConfigError:
            dec = None
        if dec is not None:
            z, zs = dec.equivalent_damping_ratio()
            out["equivalent_damping_ratio"], out["equivalent_damping_ratio_std"] = z, zs
            out["roll_amplitude_rad"] = dec.mean_amplitude_rad
    tb, yb = t[before], y[before]
    free0 = float(tb[-1] - tb[0]) >= p.min_decay_cycles * period0_b
    d0, d1 = float(ship.displacement_kg), float(loaded.displacement_kg)
    stiffness_ratio = d1 * float(loaded.gm_m) / (d0 * float(ship.gm_m))
    zeta = out.get("linear_damping_ratio", zeta_b)

    fit_pre = _decay_fit(
        tb, yb, period_s=period1 * math.sqrt(stiffness_ratio), zeta=zeta, free_period=free0
    )
    motion = find_unmodelled_sinusoid(tb, yb, fit_pre, ta, ya, fit1)
    if motion is not None:
        # a motion through the record that the windows' fits absorb: its share in each static
        # heel goes into the heels' stds as a swell's would, at the larger of its amplitude
        # and the hanging window's roll (the ship hangs at rest unless something moves her)
        out["unmodelled_f_ratio"] = motion.f_ratio
        amp = max(motion.amplitude_rad, fit_pre.amplitude_rad)
        if not (math.isfinite(swell_amplitude_rad) and swell_amplitude_rad >= amp):
            swell_amplitude_rad, swell_period_s = amp, motion.period_s
    heel1, heel1_std = step_level(ta, ya, period1_b, "start", fit1)
    if not math.isfinite(heel1):
        heel1, heel1_std = fit1.offset_rad, heel_std(fit1, ta, ya)
    out["heel_after_rad"], out["heel_after_std_rad"] = heel1, heel1_std
    step0 = step_level(tb, yb, period0_b, "end", fit_pre)

    def heel_before(ratio: float) -> tuple[float, float, GMEstimate]:
        if math.isfinite(step0[0]):
            heel0, heel0_std = step0
        else:
            period0 = period1 * math.sqrt(max(ratio, 1e-6))
            fit = _decay_fit(tb, yb, period_s=period0, zeta=zeta, free_period=free0)
            heel0, heel0_std = fit.offset_rad, heel_std(fit, tb, yb)
        est = identify_gm(
            ship,
            point,
            heel_before_rad=heel0,
            heel_after_rad=heel1,
            heel_before_std_rad=heel0_std,
            heel_after_std_rad=heel1_std,
        )
        return heel0, heel0_std, est

    heel0, heel0_std, gm = heel_before(stiffness_ratio)
    if not free0 and gm.gm_m > 0.0:  # the period held: again with the identified stiffness
        heel0, heel0_std, gm = heel_before(d1 * gm.gm_after_m / (d0 * gm.gm_m))
    out["heel_before_rad"], out["heel_before_std_rad"] = heel0, heel0_std
    out["heel_step_f_ratio"] = max(step_f, default=0.0)
    gm_std = max(gm.gm_std_m, p.gm_relative_std_floor * abs(gm.gm_m))
    out["gm_fit_m"], out["gm_fit_std_m"] = gm.gm_m, gm_std
    lo, hi = (f * float(ship.gm_m) for f in (p.gm_plausible_min_factor, p.gm_plausible_max_factor))
    plausible = math.isfinite(gm.gm_m) and gm.gm_m > 0.0 and lo <= gm.gm_m <= hi
    if plausible:
        out["gm_m"], out["gm_std_m"], out["kg_shift_m"] = gm.gm_m, gm_std, gm.kg_shift_m
    else:
        out["gm_rejection"] = GMRejection.IMPLAUSIBLE
    if plausible and "natural_period_s" in out and gm.gm_after_m > 0.0:
        inertia, inertia_std = inertia_from_period(
            displacement_kg=d1,
            gm_m=gm.gm_after_m,
            natural_period_s=period1,
            gm_std_m=gm_std * d0 / d1,
            natural_period_std_s=out["natural_period_std_s"],
        )
        out["inertia_kg_m2"], out["inertia_std_kg_m2"] = inertia, inertia_std
        if dec is not None and math.isfinite(dec.beta_std_1_rad):
            b2, b2_std = dec.quadratic_damping_n_m_s2(inertia)
            out["quadratic_damping_n_m_s2"] = b2
            out["quadratic_damping_std_n_m_s2"] = b2_std
    out["alarm"] = consistency_alarm(
        params=p,
        heel_before_rad=heel0,
        booked_heel_before_rad=float(ship.static_heel_rad(0.0)),
        heel_change_rad=gm.heel_change_rad,
        booked_heel_change_rad=gm.booked_heel_change_rad,
        natural_period_s=out.get("natural_period_s", math.nan),
        booked_natural_period_s=period1_b,
    )
    return IdentifiedShip(**out)


#: The (value, std) pairs of `IdentifiedShip` that `merge_identified` weights.
_MERGED = (
    ("gm_m", "gm_std_m"),
    ("natural_period_s", "natural_period_std_s"),
    ("inertia_kg_m2", "inertia_std_kg_m2"),
    ("linear_damping_ratio", "linear_damping_ratio_std"),
    ("equivalent_damping_ratio", "equivalent_damping_ratio_std"),
    ("quadratic_damping_n_m_s2", "quadratic_damping_std_n_m_s2"),
)


def _weighted(pairs: list[tuple[float, float]]) -> tuple[float, float]:
    """Inverse-variance mean of (value, std) pairs and its std (independent errors)."""
    w = [1.0 / sd**2 for _, sd in pairs]
    return sum(wi * v for wi, (v, _) in zip(w, pairs, strict=True)) / sum(w), 1.0 / math.sqrt(
        sum(w)
    )


def _has(value: float, std: float) -> bool:
    return math.isfinite(value) and math.isfinite(std) and std > 0.0


def _agree(a: tuple[float, float], b: tuple[float, float], k_sigmas: float) -> bool:
    """Whether two (value, std) estimates agree within ``k_sigmas`` combined stds."""
    return abs(a[0] - b[0]) <= k_sigmas * math.hypot(a[1], b[1])


def _gated_gm(
    earlier: IdentifiedShip, latest: IdentifiedShip, params: IdentificationParams
) -> tuple[dict[str, Any], bool]:
    """The held GM after the latest fit (the merge gate, `merge_identified`): the fields to
    set, and whether the latest fit was kept out."""
    k = params.merge_gate_sigmas
    held = (earlier.gm_m, earlier.gm_std_m)
    fit = (latest.gm_m, latest.gm_std_m)
    pending = (earlier.gm_candidate_m, earlier.gm_candidate_std_m)
    n_pending = int(earlier.gm_candidate_fits) if _has(*pending) else 0
    same_candidate = {
        "gm_candidate_m": pending[0],
        "gm_candidate_std_m": pending[1],
        "gm_candidate_fits": n_pending,
    }
    no_candidate: dict[str, Any] = {
        "gm_candidate_m": math.nan,
        "gm_candidate_std_m": math.nan,
        "gm_candidate_fits": 0,
    }
    if not _has(*fit):
        keep = {"gm_m": held[0], "gm_std_m": held[1]} if _has(*held) else {}
        return {**keep, **same_candidate}, False
    if not _has(*held) or _agree(held, fit, k):
        gm, std = _weighted([p for p in (held, fit) if _has(*p)])
        return {"gm_m": gm, "gm_std_m": std, **no_candidate}, False
    kept_out = {
        "gm_m": held[0],
        "gm_std_m": held[1],
        "gm_rejection": latest.gm_rejection | GMRejection.DISAGREES,
    }
    if latest.heel_step_f_ratio > 0.0 or latest.unmodelled_f_ratio > 0.0:
        # an unexplained heel step or slow motion in the record: no evidence of a change
        return {**kept_out, **same_candidate}, True
    if n_pending and _agree(pending, fit, k):
        cand, cand_std = _weighted([pending, fit])
        if n_pending + 1 >= params.gm_change_fits:  # a change, confirmed
            return {"gm_m": cand, "gm_std_m": cand_std, **no_candidate}, False
        confirmed = {"gm_candidate_m": cand, "gm_candidate_std_m": cand_std}
        return {**kept_out, **confirmed, "gm_candidate_fits": n_pending + 1}, True
    fresh = {"gm_candidate_m": fit[0], "gm_candidate_std_m": fit[1], "gm_candidate_fits": 1}
    return {**kept_out, **fresh}, True


def merge_identified(
    earlier: IdentifiedShip | None,
    latest: IdentifiedShip,
    params: IdentificationParams | None = None,
) -> IdentifiedShip:
    """Combine what two landings of the same ship identified.

    Each (value, std) pair is the inverse-variance weighted mean of the finite ones, its std
    ``1/sqrt(sum(1/std**2))`` (independent errors); the heels, the amplitude, the alarm and
    the booked values are the latest landing's, and the KG shift follows the merged GM. The
    swell is the latest landing's, or the earlier one's (with its time found) if the latest
    has none.

    The GM is gated, so that bad fits (another crane's unannounced moment inside the
    landing's record, a swell) cannot take over the held estimate: a fit that differs from
    the held GM by more than ``params.merge_gate_sigmas`` combined standard deviations
    (``sqrt(std_held**2 + std_fit**2)``) is kept out (``gm_rejection`` gains ``DISAGREES``)
    and starts a candidate of a change (``gm_candidate_m``, ``gm_candidate_fits`` 1); each
    later kept-out fit that agrees with the candidate within the same gate joins it
    (inverse-variance mean), one that does not replaces it. When ``params.gm_change_fits``
    fits agree in the candidate, it is a genuine change: the held GM becomes the candidate,
    the older estimate dropped. A fit whose record had an unexplained heel step
    (``heel_step_f_ratio`` > 0, `find_heel_step`) is kept out but neither starts nor joins a
    candidate: two records biased alike by other cranes' moments agree with each other
    (on B-354's 200-move plan, two such fits 1.21 +- 0.11 m and 1.55 +- 0.11 m against
    0.66 m and 0.57 m true made a "change" when two fits sufficed). A fit that agrees with
    the held GM drops the candidate. The inertia (which the landing computed from its own
    GM) is not merged from a kept-out fit.

    Without an earlier landing (``earlier`` None) the held GM is the booked one
    (``latest.booked_gm_m``) with the std ``params.booked_gm_relative_std`` of it: the first
    fit is gated and weighted against the booklet like any other (a record in a swell gives
    a fit with a std of the order of the GM, which then hardly moves it); ``latest`` is
    returned as it is when it has no booked GM.
    """
    p = IdentificationParams() if params is None else params
    if earlier is None:
        booked = latest.booked_gm_m
        if not (math.isfinite(booked) and booked > 0.0):
            return latest
        earlier = IdentifiedShip(
            gm_m=booked,
            gm_std_m=p.booked_gm_relative_std * booked,
            kg_shift_m=0.0,
            booked_gm_m=booked,
        )
    out: dict[str, Any] = {}
    if math.isnan(latest.swell_period_s) and not math.isnan(earlier.swell_period_s):
        out.update(
            swell_period_s=earlier.swell_period_s,
            swell_amplitude_rad=earlier.swell_amplitude_rad,
            swell_time_s=earlier.swell_time_s,
        )
    gm_fields, kept_out = _gated_gm(earlier, latest, p)
    out.update(gm_fields)
    for value_key, std_key in _MERGED:
        if value_key == "gm_m" or (kept_out and value_key == "inertia_kg_m2"):
            continue
        pairs = [
            (getattr(x, value_key), getattr(x, std_key))
            for x in (earlier, latest)
            if math.isfinite(getattr(x, value_key)) and getattr(x, std_key) > 0.0
        ]
        if not pairs:
            continue
        out[value_key], out[std_key] = _weighted(pairs)
    if kept_out:
        out["inertia_kg_m2"] = earlier.inertia_kg_m2
        out["inertia_std_kg_m2"] = earlier.inertia_std_kg_m2
    if "gm_m" in out:
        if math.isfinite(latest.kg_shift_m):
            out["kg_shift_m"] = latest.kg_shift_m + (latest.gm_m - out["gm_m"])
        elif math.isfinite(latest.booked_gm_m):
            out["kg_shift_m"] = latest.booked_gm_m - out["gm_m"]
    return dataclasses.replace(latest, **out)


# ---------------------------------------------------------------------------- the prior
def _confident(value: float, std: float, booked: float, params: IdentificationParams) -> bool:
    """Whether an identified value replaces the booked one (finite, precise, different)."""
    if not (math.isfinite(value) and math.isfinite(std) and value > 0.0):
        return False
    if std > params.max_relative_std * abs(value):
        return False
    return abs(value - booked) > params.confidence_sigmas * std


def apply_prior(
    ship: Any,
    roll_params: Any,
    prior: IdentifiedShip,
    params: IdentificationParams | None = None,
) -> tuple[Any, Any]:
    """The ship and roll parameters for the next landing's model, given what was identified.

    Each identified value replaces the booked one only when it is confident and differs
    (`IdentificationParams.confidence_sigmas`, ``max_relative_std``): GM as a KG shift of the
    ship's condition; the roll inertia as a gyration radius ``sqrt(I/Delta)`` (no separate added
    inertia); the damping as the linear ratio the linear model takes
    (`IdentifiedShip.damping_ratio`), the quadratic coefficient kept as booked (the model is
    linearised about zero roll rate, where it has no effect).

    Parameters
    ----------
    ship : ship_model.Ship
        The ship as booked.
    roll_params : ship_model.RollParams
        The booked roll parameters.
    prior : IdentifiedShip
    params : IdentificationParams, optional

    Returns
    -------
    (ship, roll_params)
        Either may be the one given, unchanged.
    """
    if not isinstance(prior, IdentifiedShip):
        raise ConfigError(f"prior: expected an IdentifiedShip, got {type(prior).__name__}")
    p = IdentificationParams() if params is None else params
    new_ship = ship
    if _confident(prior.gm_m, prior.gm_std_m, float(ship.gm_m), p):
        cond = ship.condition
        new_ship = ship.with_condition(
            dataclasses.replace(cond, kg_m=cond.kg_m + (float(ship.gm_m) - prior.gm_m))
        )
    changes: dict[str, Any] = {}
    _, booked_zeta, booked_inertia = _booked_roll(new_ship, roll_params)
    if _confident(prior.inertia_kg_m2, prior.inertia_std_kg_m2, booked_inertia, p):
        changes.update(
            gyration_radius_m=math.sqrt(prior.inertia_kg_m2 / float(new_ship.displacement_kg)),
            natural_period_s=None,
            added_inertia_fraction=0.0,
        )
    zeta, zeta_std = prior.damping_ratio, prior.damping_ratio_std
    if _confident(zeta, zeta_std, booked_zeta, p) and zeta < 1.0:
        changes["linear_damping_ratio"] = zeta
    new_params = dataclasses.replace(roll_params, **changes) if changes else roll_params
    return new_ship, new_params
