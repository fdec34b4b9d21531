"""The controller's linear prediction model: roll at the landing point plus the hoist.

State (`NX` = 7, indices `HEEL` ... `DREF`), at sample ``k``::

    x = [dphi, p, d, h, v, r_prev, du_prev]

* ``dphi`` (rad), ``p`` (rad/s): heel deviation from the linearisation heel ``phi0`` and roll
  rate; the linearised roll ``[dphi, p]' = A_r [dphi, p] + B_r dM`` of `OperatingPoint.roll`.
* ``d`` (rad): an unknown steady heeling moment, expressed as the static heel it causes,
  ``d = dM_unknown / K`` with ``K = -A_r[1, 0]/B_r[1, 0]`` the roll stiffness (N*m/rad). It is a
  random walk in the estimator and constant over the horizon (offset-free prediction). In these
  units ``p' = A_r[1, 0]*(dphi - d) + A_r[1, 1]*p`` and the pair ``(dphi - d, p)`` is autonomous.
* ``h`` (m): container bottom above the deck's equilibrium height ``z_deck0`` at the landing
  point; ``v`` (m/s): actual hoist (container) speed, positive up.
* ``r_prev`` (m/s): the speed reference applied over the previous sample; ``du_prev`` (m/s):
  its change at the previous sample (for the jerk).

Input ``u = du`` (m/s): the change of the speed reference this sample; ``r = r_prev + du`` is held
over ``[k, k+1)`` (zero-order hold) and drives the first-order drive ``v' = (r - v)/tau``.

Outputs: the deck at the landing point, linearised in heel at ``phi0``,
``z_deck = z_deck0 + c*dphi`` with ``c = dz/dphi = -(z_p - T) sin(phi0) + y cos(phi0)``; the gap
``g = h - c*dphi``; the relative velocity ``v_rel = v - c*p`` (container minus deck).

The discretisation is exact for piecewise-constant inputs (ZOH, by the matrix exponential of
the augmented continuous system). `PredictionModel` also gives the estimator's model (the first
five states with inputs ``[r, dM_known]``) and the deviation coordinates used for the DARE
terminal cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controller import linalg_cache
from ship_model.errors import ConfigError, require_finite, require_range

__all__ = [
    "AE_MASK",
    "A_MASK",
    "BE_MASK",
    "B_MASK",
    "DIST",
    "DREF",
    "HEEL",
    "HEIGHT",
    "NE",
    "NX",
    "RATE",
    "REF",
    "SPEED",
    "OperatingPoint",
    "PredictionModel",
    "RollLinearization",
    "RollLinearizationLike",
    "build_prediction_model",
    "deck_slope_m_rad",
    "oscillator_roll_model",
    "zoh",
]

#: State indices of the augmented prediction model.
HEEL, RATE, DIST, HEIGHT, SPEED, REF, DREF = range(7)
#: Number of states of the augmented prediction model.
NX: int = 7
#: Number of states of the estimator model ``[dphi, p, d, z, v]``.
NE: int = 5


def _masks() -> tuple[NDArray[np.bool_], ...]:
    ae = np.zeros((NE, NE), dtype=bool)
    ae[0:2, 0:3] = True  # roll, driven by the disturbance
    ae[2, 2] = True
    ae[3:5, 3:5] = True  # hoist
    be = np.zeros((NE, 2), dtype=bool)
    be[3:5, 0] = True  # speed reference -> hoist
    be[0:2, 1] = True  # known moment -> roll
    a = np.zeros((NX, NX), dtype=bool)
    a[:NE, :NE] = ae
    a[:NE, REF] = be[:, 0]
    a[REF, REF] = True
    b = np.zeros((NX, 1), dtype=bool)
    b[:NE, 0] = be[:, 0]
    b[REF, 0] = b[DREF, 0] = True
    for m in (ae, be, a, b):
        m.setflags(write=False)
    return ae, be, a, b


#: Structural patterns (True where an entry may be nonzero for some operating point) of the
#: estimator matrices ``Ae`` (5x5), ``Be`` (5x2) and of the prediction ``A`` (7x7), ``B`` (7x1).
#: They depend on the model's structure only, never on values: the QP's sparsity is built from
#: them, so a re-linearisation changes values and never the pattern.
AE_MASK, BE_MASK, A_MASK, B_MASK = _masks()


class RollLinearizationLike(Protocol):
    """Anything with a continuous linear roll model (e.g. ``ship_model.LinearRollModel``)."""

    @property
    def A(self) -> Any: ...  # noqa: N802 - textbook name

    @property
    def B(self) -> Any: ...  # noqa: N802 - textbook name

    @property
    def heel_rad(self) -> float: ...

    @property
    def moment_n_m(self) -> float: ...


@dataclass(frozen=True, eq=False)
class RollLinearization:
    """A continuous linear roll model ``[dphi, p]' = A [dphi, p] + B dM`` about ``heel_rad``.

    Duck-compatible with ``ship_model.LinearRollModel`` (either may be passed where a roll
    model is expected).

    Parameters
    ----------
    A : array_like, shape (2, 2)
        ``[[0, 1], [a21, a22]]`` with ``a21 < 0`` (restoring) and ``a22 <= 0`` (damping).
    B : array_like, shape (2, 1)
        ``[[0], [b2]]``, ``b2 > 0`` (1/(kg*m^2), heeling moment in N*m).
    heel_rad : float
        Linearisation heel (rad).
    moment_n_m : float
        External moment (N*m) holding the ship at ``heel_rad``.
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    heel_rad: float = 0.0
    moment_n_m: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "A", _matrix("roll.A", self.A, (2, 2)))
        object.__setattr__(self, "B", _matrix("roll.B", self.B, (2, 1)))
        object.__setattr__(self, "heel_rad", require_finite("roll.heel_rad", self.heel_rad))
        object.__setattr__(self, "moment_n_m", require_finite("roll.moment_n_m", self.moment_n_m))


def oscillator_roll_model(
    natural_period_s: float,
    damping_ratio: float,
    inertia_kg_m2: float,
    heel_rad: float = 0.0,
) -> RollLinearization:
    """A hand-made linear roll oscillator ``A = [[0, 1], [-wn^2, -2*zeta*wn]], B = [[0], [1/I]]``.

    Parameters
    ----------
    natural_period_s : float
        Undamped natural period ``2*pi/wn`` (s), > 0.
    damping_ratio : float
        ``zeta``, in [0, 1].
    inertia_kg_m2 : float
        Roll inertia ``I`` including added inertia (kg*m^2), > 0.
    heel_rad : float
        The heel it is linearised about (rad).
    """
    period = require_range("natural_period_s", natural_period_s, 0.0, None, low_inclusive=False)
    zeta = require_range("damping_ratio", damping_ratio, 0.0, 1.0)
    inertia = require_range("inertia_kg_m2", inertia_kg_m2, 0.0, None, low_inclusive=False)
    wn = 2.0 * math.pi / period
    A = np.array([[0.0, 1.0], [-(wn**2), -2.0 * zeta * wn]])
    B = np.array([[0.0], [1.0 / inertia]])
    return RollLinearization(A=A, B=B, heel_rad=heel_rad, moment_n_m=0.0)


def deck_slope_m_rad(y_m: float, z_m: float, draft_m: float, heel_rad: float) -> float:
    """``dz/dphi`` of the deck point ``(y, z)`` at ``heel_rad``: ``-(z - T) sin(phi) + y cos(phi)``.

    The derivative of ``z_wl + (z - T) cos(phi) + y sin(phi)`` (the deck elevation of
    ``ship_model``; m per rad).
    """
    phi = float(heel_rad)
    return -(float(z_m) - float(draft_m)) * math.sin(phi) + float(y_m) * math.cos(phi)


def zoh(A: ArrayLike, B: ArrayLike, dt_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Zero-order-hold discretisation: ``Ad = e^(A dt)``, ``Bd = int_0^dt e^(A s) ds B``.

    Computed from the exponential of the block matrix ``[[A, B], [0, 0]] * dt`` (Van Loan).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    dt_s : float
        Sample time (s), > 0.
    """
    A_ = np.asarray(A, dtype=float)
    B_ = np.asarray(B, dtype=float)
    if B_.ndim == 1:
        B_ = B_[:, np.newaxis]
    n, m = A_.shape[0], B_.shape[1]
    dt = require_range("dt_s", dt_s, 0.0, None, low_inclusive=False, unit="s")
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A_
    block[:n, n:] = B_
    ex = linalg_cache.expm(block * dt)
    return ex[:n, :n].copy(), ex[:n, n:].copy()


def _matrix(name: str, value: Any, shape: tuple[int, int]) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a real matrix of shape {shape}") from exc
    if arr.shape != shape:
        raise ConfigError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class OperatingPoint:
    """Where the prediction model is linearised: the roll model and the deck at the landing point.

    Parameters
    ----------
    roll : RollLinearizationLike
        Continuous linear roll model about the static heel (``roll.heel_rad``).
    deck_height_m : float
        Deck (landing surface) height at the landing point above the gantry base at that heel (m).
    deck_slope_m_rad : float
        ``dz_deck/dphi`` at that heel (m/rad); see `deck_slope_m_rad`.
    moment_arm_m : float
        Transverse position ``y`` of the landing point (m); a weight ``W`` resting there adds
        the heeling moment ``-W*y`` (ship_model's sign convention).

    Raises
    ------
    ConfigError
        If the roll model has no restoring stiffness (``a21 >= 0``), negative damping, or no
        moment input (``b2 <= 0``).
    """

    roll: RollLinearizationLike
    deck_height_m: float
    deck_slope_m_rad: float
    moment_arm_m: float = 0.0

    def __post_init__(self) -> None:
        roll: Any = self.roll
        A = _matrix("roll.A", getattr(roll, "A", None), (2, 2))
        B = _matrix("roll.B", getattr(roll, "B", None), (2, 1))
        require_finite("roll.heel_rad", getattr(roll, "heel_rad", math.nan))
        require_finite("roll.moment_n_m", getattr(roll, "moment_n_m", math.nan))
        if abs(A[0, 0]) > 1e-12 or abs(A[0, 1] - 1.0) > 1e-12 or abs(B[0, 0]) > 1e-300:
            raise ConfigError(
                "roll.A/roll.B: expected the form A = [[0, 1], [a21, a22]], B = [[0], [b2]] "
                f"(state [heel, rate]), got A = {A.tolist()}, B = {B.tolist()}"
            )
        if not A[1, 0] < 0.0:
            raise ConfigError(
                f"roll.A[1, 0]: {A[1, 0]:g} 1/s^2; the ship must be stable at the operating "
                "point (restoring stiffness, a21 < 0); allowed (-inf, 0)"
            )
        if A[1, 1] > 0.0:
            raise ConfigError(f"roll.A[1, 1]: {A[1, 1]:g} 1/s is negative damping; allowed <= 0")
        if not B[1, 0] > 0.0:
            raise ConfigError(f"roll.B[1, 0]: {B[1, 0]:g}; allowed (0, inf)")
        object.__setattr__(
            self, "deck_height_m", require_finite("deck_height_m", self.deck_height_m)
        )
        object.__setattr__(
            self, "deck_slope_m_rad", require_finite("deck_slope_m_rad", self.deck_slope_m_rad)
        )
        object.__setattr__(self, "moment_arm_m", require_finite("moment_arm_m", self.moment_arm_m))

    @property
    def heel_rad(self) -> float:
        """The static heel the model is linearised about (rad)."""
        return float(self.roll.heel_rad)

    @property
    def stiffness_n_m_rad(self) -> float:
        """Roll stiffness ``K = -a21/b2`` (N*m/rad)."""
        A = np.asarray(self.roll.A, dtype=float)
        B = np.asarray(self.roll.B, dtype=float)
        return float(-A[1, 0] / B[1, 0])

    @property
    def natural_period_s(self) -> float:
        """Undamped natural period ``2*pi/sqrt(-a21)`` (s)."""
        return 2.0 * math.pi / math.sqrt(-float(np.asarray(self.roll.A)[1, 0]))

    @property
    def damping_ratio(self) -> float:
        """``-a22/(2*wn)``."""
        A = np.asarray(self.roll.A, dtype=float)
        return float(-A[1, 1] / (2.0 * math.sqrt(-A[1, 0])))


@dataclass(frozen=True, eq=False)
class PredictionModel:
    """Discrete augmented model ``x+ = A x + B u`` (see the module docstring for the states).

    Build it with `build_prediction_model`.

    Attributes
    ----------
    A : ndarray, shape (7, 7)
    B : ndarray, shape (7, 1)
    dt_s, drive_lag_s : float
    op : OperatingPoint
    C_gap, C_vrel : ndarray, shape (7,)
        Gap and relative-velocity rows (``g = C_gap @ x``, ``v_rel = C_vrel @ x``).
    Ae : ndarray, shape (5, 5)
        Estimator state matrix for ``[dphi, p, d, z, v]``.
    Be : ndarray, shape (5, 2)
        Estimator input matrix for ``[r, dM_known]`` (m/s, N*m).
    T_dev : ndarray, shape (6, 7)
        Map to the deviation coordinates ``xi = T_dev @ x - gap_target*e0``,
        ``xi = [h - c*d - g_ref, v, r_prev, du_prev, dphi - d, p]``.
    A_dev : ndarray, shape (6, 6)
    B_dev : ndarray, shape (6, 1)
        Dynamics in the deviation coordinates (exact: ``T_dev @ A = A_dev @ T_dev``).
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    dt_s: float
    drive_lag_s: float
    op: OperatingPoint
    C_gap: NDArray[np.float64]
    C_vrel: NDArray[np.float64]
    Ae: NDArray[np.float64]
    Be: NDArray[np.float64]
    T_dev: NDArray[np.float64]
    A_dev: NDArray[np.float64]
    B_dev: NDArray[np.float64]

    @property
    def deck_slope_m_rad(self) -> float:
        """``c``, the deck's height change per radian of heel at the landing point (m/rad)."""
        return self.op.deck_slope_m_rad

    @property
    def roll_input_per_n_m(self) -> NDArray[np.float64]:
        """Column of `Be` for the known heeling moment (N*m), shape (5,)."""
        return self.Be[:, 1]


def build_prediction_model(op: OperatingPoint, dt_s: float, drive_lag_s: float) -> PredictionModel:
    """Discretise the roll + disturbance + hoist model at ``dt_s`` (ZOH) about ``op``.

    Parameters
    ----------
    op : OperatingPoint
        The roll model and the deck at the landing point.
    dt_s : float
        Sample time (s), > 0.
    drive_lag_s : float
        Drive time constant ``tau`` (s), > 0.
    """
    if not isinstance(op, OperatingPoint):
        raise ConfigError(f"op: expected an OperatingPoint, got {type(op).__name__}")
    dt = require_range("dt_s", dt_s, 0.0, None, low_inclusive=False, unit="s")
    tau = require_range("drive_lag_s", drive_lag_s, 0.0, None, low_inclusive=False, unit="s")
    Ar = np.asarray(op.roll.A, dtype=float)
    Br = np.asarray(op.roll.B, dtype=float)
    a21, a22, b2 = Ar[1, 0], Ar[1, 1], Br[1, 0]
    c = op.deck_slope_m_rad

    # continuous estimator model: states [dphi, p, d, z, v], inputs [r, dM]
    Ac = np.zeros((NE, NE))
    Ac[0, 1] = 1.0
    Ac[1, 0] = a21
    Ac[1, 1] = a22
    Ac[1, 2] = -a21  # the disturbance d (rad of static heel) acts as the moment K*d
    Ac[3, 4] = 1.0
    Ac[4, 4] = -1.0 / tau
    Bc = np.zeros((NE, 2))
    Bc[4, 0] = 1.0 / tau
    Bc[1, 1] = b2
    Ae, Be = zoh(Ac, Bc, dt)
    # exact structural zeros (the exponential leaves round-off of 1e-17 in decoupled blocks)
    Ae[~AE_MASK] = 0.0
    Be[~BE_MASK] = 0.0

    A = np.zeros((NX, NX))
    B = np.zeros((NX, 1))
    A[:NE, :NE] = Ae
    A[:NE, REF] = Be[:, 0]
    A[REF, REF] = 1.0
    B[:NE, 0] = Be[:, 0]
    B[REF, 0] = 1.0
    B[DREF, 0] = 1.0

    C_gap = np.zeros(NX)
    C_gap[HEIGHT] = 1.0
    C_gap[HEEL] = -c
    C_vrel = np.zeros(NX)
    C_vrel[SPEED] = 1.0
    C_vrel[RATE] = -c

    # deviation coordinates xi = [h - c d - g_ref, v, r_prev, du_prev, dphi - d, p]
    T = np.zeros((6, NX))
    T[0, HEIGHT] = 1.0
    T[0, DIST] = -c
    T[1, SPEED] = 1.0
    T[2, REF] = 1.0
    T[3, DREF] = 1.0
    T[4, HEEL] = 1.0
    T[4, DIST] = -1.0
    T[5, RATE] = 1.0
    # exact, by construction: the hoist block is unchanged by the shift of h, and the roll
    # deviation (dphi - d, p) obeys the roll block with the disturbance removed
    hoist = [HEIGHT, SPEED, REF, DREF]
    A_dev = np.zeros((6, 6))
    A_dev[:4, :4] = A[np.ix_(hoist, hoist)]
    A_dev[4:, 4:] = A[:2, :2]
    B_dev = T @ B
    for arr in (A, B, C_gap, C_vrel, Ae, Be, T, A_dev, B_dev):
        arr.setflags(write=False)
    return PredictionModel(
        A=A,
        B=B,
        dt_s=dt,
        drive_lag_s=tau,
        op=op,
        C_gap=C_gap,
        C_vrel=C_vrel,
        Ae=Ae,
        Be=Be,
        T_dev=T,
        A_dev=A_dev,
        B_dev=B_dev,
    )
