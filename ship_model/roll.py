"""Single-degree-of-freedom roll of a ship (paper eq. 6), its linearisation and discretisation.

The nonlinear roll equation, with the sign convention of `ship_model` (heel right-handed about +x,
the moment of a weight ``m*g`` at ``y`` is ``-m*g*y``), is

.. math::

    I \\ddot\\varphi + b_1 \\dot\\varphi + b_2 \\dot\\varphi|\\dot\\varphi|
        + \\Delta g \\, GZ(\\varphi) = (M_{own} + u) \\cos\\varphi

with ``I`` the roll inertia including added inertia, ``b1`` the linear and ``b2`` the quadratic
damping, ``GZ`` the full righting-lever curve of the ship, ``M_own`` the loading condition's own
heeling moment (from its transverse centre of gravity) and ``u`` any further heeling moment
(cargo being landed, other gantries, swell). The heeling moment acts on the upright lever, hence
the ``cos(phi)``; at rest this is the static equilibrium ``Delta*g*GZ(phi) = M*cos(phi)`` of
`ship_model.ship.Ship.static_heel_rad`.

`RollModel` builds the right-hand side once as a `casadi.Function`; `RollModel.linearize` gives
the continuous `LinearRollModel` about a heel (the static heel by default) and
`discretize_zoh` its zero-order-hold discretisation. `roll_spectrum` and
`spectral_peak_period_s` read the roll period off a time history (paper Fig. 9).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import casadi
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError, SolverError, require_finite, require_range
from ship_model.ranges import RangeTable, check_fields, interval

if TYPE_CHECKING:
    from ship_model.ship import Ship

__all__ = [
    "LinearRollModel",
    "RollModel",
    "RollParams",
    "discretize_zoh",
    "roll_spectrum",
    "spectral_peak_period_s",
]

logger = logging.getLogger(__name__)

#: Spacing of the heel grid on which the GZ curve is sampled for the CasADi interpolant, rad.
GZ_GRID_STEP_RAD: float = math.radians(0.25)

#: Smoothing rate of the quadratic damping, rad/s: ``p*|p|`` is replaced by
#: ``p*sqrt(p**2 + eps**2)``, which is differentiable everywhere (slope ``eps`` at ``p = 0``)
#: and differs from ``p*|p|`` by less than ``eps**2/2`` in moment per unit ``b2``.
QUADRATIC_DAMPING_SMOOTHING_RAD_S: float = 1.0e-4

#: Largest heel the model accepts as a linearisation point or integrates to, rad (just under 90 deg,
#: where the ``cos(phi)`` of the heeling lever vanishes).
_MAX_HEEL_RAD: float = math.radians(89.0)


@dataclass(frozen=True)
class RollParams:
    """Roll inertia and damping of a ship (frozen; validated on construction).

    Parameters
    ----------
    gyration_radius_m : float or None
        Total transverse gyration radius ``k`` (m), in (0, 200]. The roll inertia is
        ``I = (1 + added_inertia_fraction) * Delta * k**2``. ``None`` (and no
        ``natural_period_s``) takes the IMO radius ``c*B`` of the ship (paper eq. 4), which already
        includes the added inertia of the water.
    natural_period_s : float or None
        Alternative to the radius: the upright linear natural roll period (s), in (0, 200]; the
        inertia is then ``I = Delta*g*GM*(T/(2*pi))**2`` with ``GM`` the fluid metacentric height.
        At most one of ``gyration_radius_m`` and ``natural_period_s`` may be given, and with
        ``natural_period_s`` the ``added_inertia_fraction`` must be 0 (the period fixes the total).
    added_inertia_fraction : float
        Added (hydrodynamic) inertia as a fraction of the dry inertia ``Delta*k**2``, in [0, 5].
    linear_damping_ratio : float
        Linear damping as a fraction of critical, in [0, 1]: ``b1 = 2*zeta*sqrt(I*Delta*g*GM)``.
    quadratic_damping_n_m_s2 : float
        ``b2`` (N*m*s^2) of the quadratic damping moment ``b2*p*|p|``, in [0, inf).
    """

    gyration_radius_m: float | None = None
    natural_period_s: float | None = None
    added_inertia_fraction: float = 0.0
    linear_damping_ratio: float = 0.05
    quadratic_damping_n_m_s2: float = 0.0

    _RANGES: ClassVar[RangeTable] = {
        "gyration_radius_m": interval("(0, 200]", "m"),
        "natural_period_s": interval("(0, 200]", "s"),
        "added_inertia_fraction": interval("[0, 5]"),
        "linear_damping_ratio": interval("[0, 1]"),
        "quadratic_damping_n_m_s2": interval("[0, inf)", "N*m*s^2"),
    }

    def __post_init__(self) -> None:
        if self.gyration_radius_m is not None and self.natural_period_s is not None:
            raise ConfigError(
                "gyration_radius_m / natural_period_s: give at most one of them, got "
                f"gyration_radius_m={self.gyration_radius_m!r} and "
                f"natural_period_s={self.natural_period_s!r}"
            )
        check_fields(self, "", self._RANGES)
        a = self.added_inertia_fraction
        if self.natural_period_s is not None and a != 0.0:
            raise ConfigError(
                f"added_inertia_fraction: {a:g} is not allowed with natural_period_s (the period "
                "fixes the total inertia); allowed: 0"
            )


def _as_matrix(name: str, value: ArrayLike, shape: tuple[int | None, int | None]) -> NDArray:
    """Return a read-only float copy of ``value`` checked for finiteness and shape."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a real matrix, got {value!r}") from exc
    if arr.ndim != 2 or any(
        s is not None and s != n for s, n in zip(shape, arr.shape, strict=True)
    ):
        want = "x".join("n" if s is None else str(s) for s in shape)
        raise ConfigError(f"{name}: shape {arr.shape} is not the required {want}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: must be finite, got {arr!r}")
    arr.setflags(write=False)
    return arr


def discretize_zoh(A: ArrayLike, B: ArrayLike, dt_s: float) -> tuple[NDArray, NDArray]:
    """Zero-order-hold discretisation of ``x' = A x + B u``.

    The exact solution over one step with ``u`` held constant is ``x[k+1] = Ad x[k] + Bd u[k]``
    with ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] * dt_s)``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Continuous state matrix.
    B : array_like, shape (n, m)
        Continuous input matrix.
    dt_s : float
        Sample time (s), > 0.

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)

    Raises
    ------
    ConfigError
        If ``dt_s`` is not positive and finite, or the shapes do not agree.
    """
    A_ = _as_matrix("A", A, (None, None))
    n = A_.shape[0]
    if A_.shape[1] != n:
        raise ConfigError(f"A: shape {A_.shape} is not square")
    B_ = _as_matrix("B", B, (n, None))
    dt = require_range("dt_s", dt_s, 0.0, None, low_inclusive=False, unit="s")
    m = B_.shape[1]
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A_
    aug[:n, n:] = B_
    phi = scipy.linalg.expm(aug * dt)
    return phi[:n, :n].copy(), phi[:n, n:].copy()


@dataclass(frozen=True, eq=False)
class LinearRollModel:
    """Continuous linear roll model about a heel: ``dx' = A dx + B du``.

    Parameters
    ----------
    A : array_like, shape (2, 2)
        State matrix for the deviation ``dx = [heel_rad - heel_rad0, rate_rad_s]``.
    B : array_like, shape (2, 1)
        Input matrix for the deviation ``du`` (N*m) of the external heeling moment.
    heel_rad : float
        Linearisation heel ``phi0`` (rad).
    moment_n_m : float
        External moment ``u0`` (N*m, on top of the condition's own moment) that holds the ship at
        ``heel_rad``; zero at the static heel.
    """

    A: NDArray
    B: NDArray
    heel_rad: float
    moment_n_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "A", _as_matrix("A", self.A, (2, 2)))
        object.__setattr__(self, "B", _as_matrix("B", self.B, (2, 1)))
        object.__setattr__(self, "heel_rad", require_finite("heel_rad", self.heel_rad))
        object.__setattr__(self, "moment_n_m", require_finite("moment_n_m", self.moment_n_m))

    @property
    def natural_frequency_rad_s(self) -> float:
        """Undamped natural frequency ``sqrt(det A)`` (rad/s); 0 if the point is not stable.

        For ``A = [[0, 1], [-w**2, -2*zeta*w]]`` this is ``w``, the modulus of the eigenvalues.
        """
        det = float(np.linalg.det(self.A))
        return math.sqrt(det) if det > 0.0 else 0.0

    @property
    def natural_period_s(self) -> float:
        """Undamped natural roll period ``2*pi/w`` (s); ``inf`` if ``det A <= 0`` (no restoring)."""
        w = self.natural_frequency_rad_s
        return 2.0 * math.pi / w if w > 0.0 else math.inf

    @property
    def damping_ratio(self) -> float:
        """Linear damping ratio ``-trace(A)/(2*w)``; ``nan`` if there is no natural frequency."""
        w = self.natural_frequency_rad_s
        return -float(np.trace(self.A)) / (2.0 * w) if w > 0.0 else math.nan

    def discretize(self, dt_s: float) -> tuple[NDArray, NDArray]:
        """Zero-order-hold ``(Ad, Bd)`` for sample time ``dt_s`` (s); see `discretize_zoh`."""
        return discretize_zoh(self.A, self.B, dt_s)


MomentInput = float | ArrayLike | Callable[[float], float]


class RollModel:
    """Nonlinear roll of a ship (paper eq. 6) as CasADi functions built once.

    ``I*phi'' + b1*phi' + b2*phi'*sqrt(phi'**2 + eps**2) + Delta*g*GZ(phi) = (M_own + u)*cos(phi)``

    with ``eps`` = `QUADRATIC_DAMPING_SMOOTHING_RAD_S` (a differentiable ``phi'*|phi'|``).
    ``GZ`` is a cubic B-spline (``casadi.interpolant(..., 'bspline', ...)``) through
    ``ship.gz_m`` sampled every `GZ_GRID_STEP_RAD` over the ship's whole heel range (mirrored to
    negative heel, GZ being odd); it is differentiable, so the jacobian of the ODE exists.

    Parameters
    ----------
    ship : Ship
        The ship and its loading condition.
    params : RollParams
        Inertia and damping.

    Attributes
    ----------
    ship, params
        As given.
    inertia_kg_m2 : float
        Roll inertia ``I`` including added inertia (kg*m^2).
    linear_damping_n_m_s : float
        ``b1`` (N*m*s).
    quadratic_damping_n_m_s2 : float
        ``b2`` (N*m*s^2).
    heel_limit_rad : float
        The GZ data (and the B-spline) cover ``[-heel_limit_rad, heel_limit_rad]``: the ship's
        cross-curve range, at most 89 deg. Beyond it ``gz`` continues linearly with the end slope
        (as `Ship.gz_m` does); `simulate` refuses to go there.
    gz : casadi.Function
        ``"roll_gz"``: heel (rad) -> GZ (m), the interpolant (and its linear extension).
    ode : casadi.Function
        ``"roll_ode"``: ``(x[2] = [heel_rad, rate_rad_s], u[1] = moment_n_m) -> xdot[2]``.
    ode_jacobian : casadi.Function
        ``"roll_ode_jacobian"``: ``(x, u) -> (d xdot/dx [2x2], d xdot/du [2x1])``.

    Raises
    ------
    ConfigError
        If the ship's fluid GM is not positive (no upright natural period / critical damping).
    """

    def __init__(self, ship: Ship, params: RollParams | None = None) -> None:
        params = RollParams() if params is None else params
        if not isinstance(params, RollParams):
            raise ConfigError(f"params: expected a RollParams, got {type(params).__name__}")
        self.ship = ship
        self.params = params
        displacement_kg = float(ship.displacement_kg)
        gm_m = float(ship.gm_m)
        if not gm_m > 0.0:
            raise ConfigError(
                f"ship.gm_m: {gm_m:g} m; the roll model needs a positive fluid GM, allowed (0, inf)"
            )
        weight_n = displacement_kg * G_M_S2
        if params.natural_period_s is not None:
            inertia = weight_n * gm_m * (params.natural_period_s / (2.0 * math.pi)) ** 2
        else:
            k_m = (
                float(ship.imo_gyration_radius_m)
                if params.gyration_radius_m is None
                else params.gyration_radius_m
            )
            inertia = (1.0 + params.added_inertia_fraction) * displacement_kg * k_m**2
        self.inertia_kg_m2: float = inertia
        self.linear_damping_n_m_s: float = (
            2.0 * params.linear_damping_ratio * math.sqrt(inertia * weight_n * gm_m)
        )
        self.quadratic_damping_n_m_s2: float = params.quadratic_damping_n_m_s2
        self._weight_n = weight_n
        self._own_moment_n_m = float(ship.heeling_moment_n_m)

        self.heel_limit_rad: float = min(float(ship.heel_limit_rad), _MAX_HEEL_RAD)
        n_half = max(4, int(math.ceil(self.heel_limit_rad / GZ_GRID_STEP_RAD)))
        half = np.linspace(0.0, self.heel_limit_rad, n_half + 1)
        grid = np.concatenate([-half[:0:-1], half])
        gz_half = np.asarray(ship.gz_m(half), dtype=float).reshape(-1)
        gz_half[0] = 0.0
        gz_vals = np.concatenate([-gz_half[:0:-1], gz_half])
        if not np.all(np.isfinite(gz_vals)):
            raise ConfigError("ship.gz_m: returned non-finite values on the heel grid")
        interp = casadi.interpolant("roll_gz_bspline", "bspline", [grid], gz_vals)
        phi_mx = casadi.MX.sym("heel_rad")
        slope_end = float(
            casadi.Function("s", [phi_mx], [casadi.jacobian(interp(phi_mx), phi_mx)])(grid[-1])
        )
        lim, gz_end = float(grid[-1]), float(gz_vals[-1])
        # inside the data: the B-spline; beyond it: the linear extension with the end slope, as
        # Ship.gz_m does (C1), so that the ODE has no cliff where the interpolant's support ends
        gz_expr = casadi.if_else(
            phi_mx > lim,
            gz_end + slope_end * (phi_mx - lim),
            casadi.if_else(phi_mx < -lim, -gz_end + slope_end * (phi_mx + lim), interp(phi_mx)),
        )
        self.gz = casadi.Function("roll_gz", [phi_mx], [gz_expr], ["heel_rad"], ["gz_m"])
        x_mx = casadi.MX.sym("x", 2)
        u_mx = casadi.MX.sym("u", 1)
        phi_m, p_m = x_mx[0], x_mx[1]
        eps = QUADRATIC_DAMPING_SMOOTHING_RAD_S
        damping = (
            self.linear_damping_n_m_s * p_m
            + self.quadratic_damping_n_m_s2 * p_m * casadi.sqrt(p_m**2 + eps**2)
        )
        restoring = weight_n * self.gz(phi_m)
        excitation = (self._own_moment_n_m + u_mx) * casadi.cos(phi_m)
        xdot = casadi.vertcat(p_m, (excitation - damping - restoring) / inertia)
        self.ode = casadi.Function("roll_ode", [x_mx, u_mx], [xdot], ["x", "u"], ["xdot"])
        logger.debug(
            "RollModel(%s): I = %.4g kg*m^2, b1 = %.4g N*m*s, b2 = %.4g N*m*s^2, GZ on +-%.1f deg",
            getattr(ship, "name", "?"),
            inertia,
            self.linear_damping_n_m_s,
            self.quadratic_damping_n_m_s2,
            math.degrees(self.heel_limit_rad),
        )
        self.ode_jacobian = casadi.Function(
            "roll_ode_jacobian",
            [x_mx, u_mx],
            [casadi.jacobian(xdot, x_mx), casadi.jacobian(xdot, u_mx)],
            ["x", "u"],
            ["A", "B"],
        )

    # ------------------------------------------------------------------ linearisation
    def _check_heel(self, name: str, heel_rad: float) -> float:
        return require_range(name, heel_rad, -self.heel_limit_rad, self.heel_limit_rad, unit="rad")

    def holding_moment_n_m(self, heel_rad: float) -> float:
        """External moment ``u0`` (N*m) that holds the ship at rest at ``heel_rad``.

        ``u0 = Delta*g*GZ(phi0)/cos(phi0) - M_own`` (with the model's GZ interpolant).
        """
        phi0 = self._check_heel("heel_rad", heel_rad)
        gz0 = float(self.gz(phi0))
        return self._weight_n * gz0 / math.cos(phi0) - self._own_moment_n_m

    def linearize(self, heel_rad: float | None = None) -> LinearRollModel:
        """Continuous linear model about rest at ``heel_rad`` (rad).

        Parameters
        ----------
        heel_rad : float or None
            Linearisation heel; ``None`` takes the static heel ``ship.static_heel_rad(0.0)``.

        Returns
        -------
        LinearRollModel
            ``A = d xdot/dx`` and ``B = d xdot/du`` (CasADi jacobian) at ``(phi0, 0, u0)``, with
            ``u0`` the holding moment (`holding_moment_n_m`).
        """
        phi0 = (
            float(self.ship.static_heel_rad(0.0))
            if heel_rad is None
            else self._check_heel("heel_rad", heel_rad)
        )
        u0 = self.holding_moment_n_m(phi0)
        A, B = self.ode_jacobian([phi0, 0.0], u0)
        return LinearRollModel(
            A=np.array(A, dtype=float),
            B=np.array(B, dtype=float).reshape(2, 1),
            heel_rad=phi0,
            moment_n_m=u0,
        )

    def natural_period_s(self, heel_rad: float | None = None) -> float:
        """Undamped linear natural roll period (s) about ``heel_rad`` (``None``: static heel)."""
        return self.linearize(heel_rad).natural_period_s

    # ------------------------------------------------------------------ simulation
    def simulate(
        self,
        x0: ArrayLike,
        t_s: ArrayLike,
        moment_n_m: MomentInput = 0.0,
        *,
        rtol: float = 1e-12,
        atol: float = 1e-14,
    ) -> tuple[NDArray, NDArray]:
        """Integrate the nonlinear roll equation (CasADi's CVODES on `ode`).

        Parameters
        ----------
        x0 : array_like, shape (2,)
            ``[heel_rad, rate_rad_s]`` at ``t_s[0]``.
        t_s : array_like, shape (n,)
            Strictly increasing output times (s), n >= 2.
        moment_n_m : float, array_like of shape (n,), or callable
            External heeling moment ``u`` (N*m, on top of the condition's own moment): a constant,
            samples on ``t_s`` (linearly interpolated between them, a CasADi ``'linear'``
            interpolant of time) or a function of time (s) returning N*m (called back from the
            integrator).
        rtol, atol : float
            Relative and absolute tolerances of CVODES. The defaults keep the energy of an
            undamped roll constant to ~1e-10 relative.

        Returns
        -------
        heel_rad : ndarray, shape (n,)
        rate_rad_s : ndarray, shape (n,)

        Raises
        ------
        ConfigError
            On malformed arguments.
        SolverError
            If the heel leaves the GZ data range (``|heel| > heel_limit_rad``: the ship capsizes or
            the data end), the moment callable fails or returns a non-finite value, or the
            integrator fails.

        Notes
        -----
        The CasADi functions of the model are built once in ``__init__``; the integrator is made
        per call (its output grid is ``t_s``; a few milliseconds).
        """
        x0_ = np.array(x0, dtype=float).reshape(-1)
        if x0_.shape != (2,) or not np.all(np.isfinite(x0_)):
            raise ConfigError(f"x0: expected 2 finite values [heel_rad, rate_rad_s], got {x0!r}")
        self._check_heel("x0[0]", x0_[0])
        t = np.array(t_s, dtype=float).reshape(-1)
        if t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0.0):
            raise ConfigError("t_s: expected at least 2 finite, strictly increasing times")
        rt = require_range("rtol", rtol, 0.0, 1e-3, low_inclusive=False)
        at = require_range("atol", atol, 0.0, 1e-3, low_inclusive=False)

        x = casadi.MX.sym("x", 2)
        time_sym = casadi.MX.sym("t")
        dae: dict[str, casadi.MX] = {"t": time_sym, "x": x}
        callback: _MomentCallback | None = None
        if callable(moment_n_m):
            callback = _MomentCallback(moment_n_m)
            dae["ode"] = self.ode(x, callback(time_sym))
        else:
            arr = np.array(moment_n_m, dtype=float)
            if arr.ndim == 0:
                dae["ode"] = self.ode(x, require_finite("moment_n_m", float(arr)))
            else:
                arr = arr.reshape(-1)
                if arr.shape != t.shape or not np.all(np.isfinite(arr)):
                    raise ConfigError(
                        f"moment_n_m: samples must be finite and match t_s (shape {t.shape}), "
                        f"got shape {arr.shape}"
                    )
                u_of_t = casadi.interpolant("roll_moment", "linear", [t], arr)
                dae["ode"] = self.ode(x, u_of_t(time_sym))
        opts = {
            "reltol": rt,
            "abstol": at,
            "max_num_steps": 1_000_000,
            "disable_internal_warnings": True,
        }
        integrator = casadi.integrator("roll_sim", "cvodes", dae, float(t[0]), t[1:], opts)
        try:
            xf = np.array(integrator(x0=x0_)["xf"], dtype=float).reshape(2, -1)
        except RuntimeError as exc:
            cause = callback.error if callback is not None else None
            msg = f"simulate: {cause}" if cause is not None else f"simulate: CVODES failed: {exc}"
            raise SolverError(msg) from (cause or exc)
        heel = np.concatenate([[x0_[0]], xf[0]])
        rate = np.concatenate([[x0_[1]], xf[1]])
        if not (np.all(np.isfinite(heel)) and np.all(np.isfinite(rate))):
            raise SolverError("simulate: the integration returned non-finite values")
        out = np.flatnonzero(np.abs(heel) > self.heel_limit_rad)
        if out.size:
            i = int(out[0])
            raise SolverError(
                f"simulate: heel {math.degrees(heel[i]):.1f} deg at t = {t[i]:.3f} s is beyond the "
                f"GZ data (+-{math.degrees(self.heel_limit_rad):.1f} deg): the ship capsizes or "
                "the data end"
            )
        return heel, rate


class _MomentCallback(casadi.Callback):
    """A Python function of time (s) -> moment (N*m) as a CasADi function, for the integrator."""

    def __init__(self, fn: Callable[[float], float]) -> None:
        casadi.Callback.__init__(self)
        self._fn = fn
        self.error: Exception | None = None
        self.construct("roll_moment_callback", {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def eval(self, arg: Sequence[casadi.DM]) -> list[float]:
        time_s = float(arg[0])
        try:
            value = float(self._fn(time_s))
        except Exception as exc:
            self.error = SolverError(f"moment_n_m({time_s:g}) raised {exc!r}")
            raise
        if not math.isfinite(value):
            self.error = SolverError(f"moment_n_m: non-finite value {value!r} at t = {time_s:g} s")
            raise self.error
        return [value]


# ---------------------------------------------------------------------- spectrum
def roll_spectrum(
    t_s: ArrayLike, heel_rad: ArrayLike, *, zero_pad_factor: int = 8
) -> tuple[NDArray, NDArray]:
    """One-sided amplitude spectrum of a uniformly sampled roll history (paper Fig. 9, left).

    The mean is removed, a Hann window applied and the record zero-padded to the next power of two
    at or above ``zero_pad_factor`` times its length. Amplitudes are scaled by the window's sum so
    that a sinusoid ``a*sin(2*pi*f*t)`` at a bin frequency shows a peak of height ``a``.

    Parameters
    ----------
    t_s : array_like, shape (n,)
        Uniformly spaced times (s), n >= 4.
    heel_rad : array_like, shape (n,)
        Heel (rad) at those times.
    zero_pad_factor : int
        Zero padding, >= 1.

    Returns
    -------
    freq_hz : ndarray, shape (m,)
    amplitude : ndarray, shape (m,)
        In the unit of ``heel_rad``.
    """
    t = np.array(t_s, dtype=float).reshape(-1)
    y = np.array(heel_rad, dtype=float).reshape(-1)
    if t.size < 4 or y.shape != t.shape:
        raise ConfigError(
            f"t_s / heel_rad: need two arrays of equal length >= 4, got {t.shape} and {y.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ConfigError("t_s / heel_rad: must be finite")
    dt = np.diff(t)
    dt_mean = float(np.mean(dt))
    if not dt_mean > 0.0 or np.max(np.abs(dt - dt_mean)) > 1e-6 * dt_mean:
        raise ConfigError("t_s: must be uniformly spaced and increasing (relative spread <= 1e-6)")
    pad = int(require_range("zero_pad_factor", zero_pad_factor, 1, 1024))
    n = t.size
    nfft = 1 << int(math.ceil(math.log2(n * pad)))
    window = np.hanning(n)
    spec = np.fft.rfft((y - y.mean()) * window, n=nfft)
    amplitude = np.abs(spec) * (2.0 / window.sum())
    amplitude[0] *= 0.5
    if nfft % 2 == 0:
        amplitude[-1] *= 0.5
    freq = np.fft.rfftfreq(nfft, d=dt_mean)
    return freq, amplitude


def spectral_peak_period_s(t_s: ArrayLike, heel_rad: ArrayLike) -> float:
    """Period (s) of the highest peak of `roll_spectrum`, refined by parabolic interpolation.

    The peak bin and its two neighbours are fitted with a parabola whose vertex gives the
    frequency; the DC bin is ignored.

    Raises
    ------
    ConfigError
        If the history has no oscillation (flat spectrum).
    """
    freq, amp = roll_spectrum(t_s, heel_rad)
    k = 1 + int(np.argmax(amp[1:]))
    scale = float(np.max(np.abs(np.asarray(heel_rad, dtype=float))))
    if not amp[k] > 1e-12 * scale or scale == 0.0:
        raise ConfigError("heel_rad: the history has no oscillation (zero spectrum)")
    f_peak = float(freq[k])
    if 1 <= k - 1 and k + 1 < amp.size:
        a, b, c = amp[k - 1], amp[k], amp[k + 1]
        den = a - 2.0 * b + c
        if den < 0.0:
            f_peak += 0.5 * (a - c) / den * float(freq[1] - freq[0])
    return 1.0 / f_peak
