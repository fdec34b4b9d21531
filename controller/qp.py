"""The landing QP: built once in sparse form, condensed for dense solvers, two backends.

Problem (horizon ``N``, model of `controller.prediction`, inputs ``u_k`` = change of the speed
reference)::

    min  sum_{k=0}^{N-1} l(x_k, u_k) + V_f(x_N) + rho1*(sg + se) + rho2*(sg^2 + se^2)
    s.t. x_{k+1} = A x_k + B u_k                       k = 0..N-1   (x_0 given)
         v_lo <= r_prev(x_{k+1}) <= v_hi               speed reference (hard)
         |u_k| <= a_max*dt  (k >= 1: times plan_du_fraction) acceleration (hard)
         |u_k - u_{k-1}| <= j_max*dt^2                  jerk (hard; u_{-1} = du_prev(x_0))
         g(x_k) + sg >= g_min                           gap (soft)        k = 1..N
         -v_rel(x_k) - kappa_i*g(x_k) - se <= v_i       approach envelope (soft), i = 0..S
         -v_rel(x_k) - se <= v_touch                    contact cap (soft, after contact)
         sg, se >= 0

The envelope is concave and piecewise linear, ``closing <= min_i (v_i + kappa_i*g)``: the last
segment ``(v_0, kappa_0) = (v_touch, kappa)`` at the deck and ``S`` chords of a braking curve
above it (`envelope_pieces`). Rows of samples after the contact the previous plan predicted
(plus a window) are relaxed per step, vectors only (``free_from`` of the backends' ``solve``):
there the gap floor and the envelope give way to the contact cap, so that a plan need not
stop at the floor within the horizon.

with ``l`` and ``V_f`` quadratic in the deviation coordinates ``xi`` of the prediction model
(see `stage_cost`, `terminal_cost`). One slack per soft constraint family bounds its violation
over the whole horizon (an exact l-infinity penalty: with ``rho1`` above the sum of the family's
multipliers the slack is zero whenever the constraint can be met).

**The roll is eliminated.** The roll states ``[dphi, p, d]`` are not affected by the hoist:
their whole trajectory over the horizon is a linear function of ``x_0`` (``Ar^k``). So the QP's
variables are the hoist states ``s_k = [h, v, r_prev]`` (``k = 1..N``), the inputs and the two
slacks, and the deck's predicted motion enters only the *vectors*: the bounds of the gap and
envelope rows and the linear cost term (both affine in ``x_0``). The problem is the same as with
the roll states as variables (the same plan), smaller (4N + 2 variables, (9 + S)N + 2 rows),
and a new operating point (another gantry's load, the container's weight on the ship) changes
only the ``x_0``-gain matrices of those vectors; ``P`` and ``A`` depend on ``dt``, the drive lag
and the weights only.

`LandingQP` holds the data of both forms:

* sparse (variables ``z = [s_1..s_N, u_0..u_{N-1}, sg, se]``): ``P`` (upper triangle) and ``A``
  in CSC with a pattern fixed by the model's *structure* (`prediction.A_MASK` ...), never by
  values; ``q = q0 + Qlin x0``, ``l = l0 + Lx x0``, ``u = u0 + Lx x0``;
* condensed (variables ``w = [u, sg, se]``, the states eliminated): ``H``, ``f = F x0 + f0``,
  simple bounds on ``w`` and general rows ``lo(x0) <= Ag w <= hi(x0)``.

**Known inputs.** A known heeling moment over the horizon (``M_0..M_N``, other cranes'
announced transfers) and a known offset of the deck at the landing point (``z_0..z_N``, their
heave and trim) enter the same way: the roll's forced response and the deck's offset are
affine in them, so the vectors get one more gain matrix times ``kv = [M; z]``
(`LandingQP._known_terms`, the backends' ``solve(x0, free_from, known)``); ``P``, ``A`` and the
gains on ``x0`` are unchanged, and a solve without ``known`` is the one before, to the bit.

Per step only those vectors change, formed into a preallocated buffer whose slices the solver
reads. `controller.qp_osqp.OSQPBackend` solves the sparse form (its vectors one
matrix-vector product with `LandingQP.sparse_gain`; warm-started with the previous primal and
dual solution shifted by one step) and returns a `QPResult`. `controller.qp_daqp.DAQPBackend`
and `controller.qp_active_set.ActiveSetBackend` solve the condensed form (hot-started from the
workspace's previous working set), their vectors and the plan's outputs formed by compiled
kernels around the solve (`controller.qp_condensed.CondensedVectors`,
`controller.plan_kernels`); their ``solve_plan`` returns a `PlanSolve`, the `QPResult` with
the outputs.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from controller import linalg_cache
from controller.config import MPCConfig
from controller.prediction import (
    A_MASK,
    B_MASK,
    DREF,
    HEEL,
    HEIGHT,
    NX,
    RATE,
    REF,
    SPEED,
    PredictionModel,
)
from ship_model.errors import ConfigError, SolverError, require_range

__all__ = [
    "HOIST",
    "INF",
    "NS",
    "OUTPUTS_AT",
    "LandingQP",
    "PlanSolve",
    "QPBackend",
    "QPCost",
    "QPLimits",
    "QPResult",
    "QPStatus",
    "check_acceleration_scale",
    "check_iteration_limit",
    "envelope_pieces",
    "make_backend",
    "move_blocks",
    "stage_cost",
    "terminal_cost",
    "unsolved",
]

logger = logging.getLogger(__name__)

#: Stand-in for an infinite bound (OSQP's and DAQP's own infinity).
INF: float = 1.0e30
_NAN = math.nan

#: Indices (in the prediction model's state) of the hoist states kept as QP variables.
HOIST: tuple[int, int, int] = (HEIGHT, SPEED, REF)
#: Number of hoist states per stage in the sparse QP.
NS: int = 3
_ROLL = (0, 1, 2)  # dphi, p, d: autonomous, eliminated


class QPStatus(IntEnum):
    """Outcome of one QP solve."""

    SOLVED = 0
    #: A solution was returned but flagged inaccurate by the solver; it is usable.
    INACCURATE = 1
    #: No usable solution (infeasible, numerical failure, non-finite result).
    FAILED = 2
    #: The time or iteration limit was hit: no usable solution (an active-set iterate is not
    #: feasible, an ADMM iterate not accurate), treated as a failure by the controller.
    TIMEOUT = 3


@dataclass(frozen=True)
class QPLimits:
    """The QP's constraint data (``inf`` disables a bound).

    Parameters
    ----------
    speed_min_m_s, speed_max_m_s : float
        Speed-reference bounds (m/s, positive up; ``speed_min_m_s < 0 < speed_max_m_s``).
    du_max_m_s : float
        Largest change of the reference per step, ``a_max*dt`` (m/s).
    ddu_max_m_s : float
        Largest change of that change per step, ``j_max*dt^2`` (m/s).
    gap_min_m : float
        Lower bound of the soft gap constraint (m); ``-inf`` disables it.
    envelope_speed_m_s : float
        ``v_touch`` (m/s) of the soft envelope ``closing <= v_touch + kappa*gap``; ``inf``
        disables it.
    envelope_gain_1_s : float
        ``kappa`` (1/s).
    plan_du_fraction : float
        Beyond the first step the plan may use only this fraction of ``du_max_m_s``, in (0, 1]:
        a reserve of acceleration to absorb what the model did not predict, so that a plan
        braking at the limit along the envelope does not become infeasible at the next step.
    envelope_pieces : tuple of (float, float)
        The envelope's segments above the last one, ``(v_i m/s, kappa_i 1/s)`` each (see
        `envelope_pieces`); empty: the single segment ``v_touch + kappa*gap``.
    """

    speed_min_m_s: float
    speed_max_m_s: float
    du_max_m_s: float
    ddu_max_m_s: float
    gap_min_m: float = 0.0
    envelope_speed_m_s: float = 0.02
    envelope_gain_1_s: float = 0.5
    plan_du_fraction: float = 1.0
    envelope_pieces: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if not (self.speed_min_m_s <= 0.0 <= self.speed_max_m_s):
            raise ConfigError(
                f"speed_min_m_s/speed_max_m_s: {self.speed_min_m_s:g}/{self.speed_max_m_s:g} m/s;"
                " allowed speed_min_m_s <= 0 <= speed_max_m_s"
            )
        for name in ("du_max_m_s", "ddu_max_m_s"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"{name}: {getattr(self, name):g} m/s; allowed (0, inf]")
        if math.isnan(self.gap_min_m) or math.isnan(self.envelope_speed_m_s):
            raise ConfigError("gap_min_m/envelope_speed_m_s: must not be nan")
        if not (math.isfinite(self.envelope_gain_1_s) and self.envelope_gain_1_s >= 0.0):
            raise ConfigError(f"envelope_gain_1_s: {self.envelope_gain_1_s:g}; allowed [0, inf)")
        if not (0.0 < self.plan_du_fraction <= 1.0):
            raise ConfigError(f"plan_du_fraction: {self.plan_du_fraction:g}; allowed (0, 1]")
        for i, (v, k) in enumerate(self.envelope_pieces):
            if not (math.isfinite(v) and math.isfinite(k) and v >= 0.0 and k >= 0.0):
                raise ConfigError(
                    f"envelope_pieces[{i}]: ({v!r}, {k!r}); allowed finite speed >= 0 m/s and "
                    "gain >= 0 1/s"
                )

    @classmethod
    def from_config(cls, cfg: MPCConfig) -> QPLimits:
        """The limits of ``cfg``: hoist limits, the landing envelope and the gap floor.

        The hard limits are tightened by ``solver.constraint_margin_m_s`` (at most half of
        each), so that a solution accurate to the solver's tolerance meets the true limits.

        The soft gap bound is ``-v_touch/kappa``, the depth at which the envelope itself stops
        any further (virtual) closing, not 0: a literal ``gap >= 0`` on every predicted sample
        forces the plan to arrive with zero relative speed (it must then ride the deck without
        penetrating it), so the container creeps towards the deck and never lands in finite
        time. See controller/README.md, "How contact happens".
        """
        h, lp = cfg.hoist, cfg.landing
        margin = cfg.solver.constraint_margin_m_s
        du = h.max_acceleration_m_s2 * cfg.dt_s
        ddu = h.max_jerk_m_s3 * cfg.dt_s**2
        return cls(
            speed_min_m_s=-h.max_lowering_speed_m_s + margin,
            speed_max_m_s=h.max_hoisting_speed_m_s - margin,
            du_max_m_s=du - min(margin, 0.5 * du),
            ddu_max_m_s=ddu - min(margin, 0.5 * ddu),
            gap_min_m=-lp.touchdown_speed_m_s / lp.envelope_gain_1_s,
            envelope_speed_m_s=lp.touchdown_speed_m_s,
            envelope_gain_1_s=lp.envelope_gain_1_s,
            plan_du_fraction=lp.plan_acceleration_fraction,
            envelope_pieces=envelope_pieces(
                lp.touchdown_speed_m_s,
                lp.envelope_gain_1_s,
                lp.envelope_deceleration_fraction * h.max_acceleration_m_s2,
                h.max_lowering_speed_m_s,
                lp.envelope_segments,
            ),
        )


#: Smallest relative span ``1 - v_1/v_max`` that gets the envelope chords (1 %). Below it the
#: last segment stays alone: chords over less would be rows for nothing, computed from
#: differences of nearly equal numbers.
_CHORD_SPAN_MIN = 1e-2


def envelope_pieces(
    touchdown_speed_m_s: float,
    gain_1_s: float,
    deceleration_m_s2: float,
    max_speed_m_s: float,
    segments: int,
) -> tuple[tuple[float, float], ...]:
    """The approach envelope's chords above its last segment ``v_touch + kappa*gap``.

    A container riding the envelope decelerates at ``closing*kappa_i`` on segment ``i``. The
    last segment is kept up to the closing speed ``v_1 = a/kappa`` at which that reaches the
    deceleration ``a``; above it ``segments`` chords of the braking curve
    ``v^2 = v_1^2 + 2*a_c*(gap - g_1)`` join closing speeds in geometric progression
    ``v_1*r^j`` up to ``max_speed_m_s``. A chord from ``v_j`` to ``r*v_j`` asks for at most
    ``a_c*2r/(1 + r)`` at its top, so ``a_c = a*(1 + r)/(2r)`` keeps every segment within ``a``.
    The envelope ``min`` over the segments is concave (the chords of a concave curve, their
    slopes falling with the gap), so each segment is one linear row of the QP.

    Returns
    -------
    tuple of (float, float)
        ``(v_i, kappa_i)``, closing speed at zero gap (m/s) and gain (1/s) of each chord
        (``closing <= v_i + kappa_i*gap``), slopes decreasing; empty when ``segments`` is 0 or
        the last segment already reaches ``max_speed_m_s`` (or within 1 % of it) within the
        deceleration.
    """
    v_t, k0, a, v_max = (
        float(touchdown_speed_m_s),
        float(gain_1_s),
        float(deceleration_m_s2),
        float(max_speed_m_s),
    )
    if int(segments) < 1 or not (k0 > 0.0 and a > 0.0 and v_max > 0.0):
        return ()
    v1 = a / k0
    if v1 <= v_t or v1 >= v_max * (1.0 - _CHORD_SPAN_MIN):
        # the last segment already reaches the speed limit, or nearly (_CHORD_SPAN_MIN)
        return ()
    g1 = (v1 - v_t) / k0
    n = int(segments)
    r = (v_max / v1) ** (1.0 / n)
    a_c = a * (1.0 + r) / (2.0 * r)
    out = []
    v_lo, g_lo = v1, g1
    for j in range(1, n + 1):
        v_hi = v1 * r**j
        g_hi = g1 + (v_hi * v_hi - v1 * v1) / (2.0 * a_c)
        k = (v_hi - v_lo) / (g_hi - g_lo)
        out.append((v_lo - k * g_lo, k))
        v_lo, g_lo = v_hi, g_hi
    return tuple(out)


@dataclass(frozen=True)
class QPCost:
    """The QP's cost data (see `controller.config.CostWeights` for the meaning)."""

    gap_weight_1_m2: float
    relative_velocity_weight_s2_m2: float
    acceleration_weight_s4_m2: float
    jerk_weight_s6_m2: float
    slack_linear_weight: float
    slack_quadratic_weight: float
    gap_target_m: float
    terminal_cost: str = "dare"

    @classmethod
    def from_config(cls, cfg: MPCConfig) -> QPCost:
        """The cost of ``cfg``."""
        w = cfg.weights
        return cls(
            gap_weight_1_m2=w.gap_weight_1_m2,
            relative_velocity_weight_s2_m2=w.relative_velocity_weight_s2_m2,
            acceleration_weight_s4_m2=w.acceleration_weight_s4_m2,
            jerk_weight_s6_m2=w.jerk_weight_s6_m2,
            slack_linear_weight=w.slack_linear_weight,
            slack_quadratic_weight=w.slack_quadratic_weight,
            gap_target_m=cfg.landing.gap_target_m,
            terminal_cost=w.terminal_cost,
        )


def stage_cost(
    model: PredictionModel, cost: QPCost
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Stage cost ``l = xi' Q xi + 2 xi' S u + R u^2`` in the deviation coordinates.

    ``l = dt*(w_g*(g - g_ref)^2 + w_v*v_rel^2 + w_a*(u/dt)^2 + w_j*((u - du_prev)/dt^2)^2)``
    with ``g - g_ref = xi_0 - c*xi_4`` and ``v_rel = xi_1 - c*xi_5``.

    Returns
    -------
    Q : ndarray, shape (6, 6)
    S : ndarray, shape (6, 1)
    R : float
    """
    dt = model.dt_s
    c = model.deck_slope_m_rad
    cg = np.array([1.0, 0.0, 0.0, 0.0, -c, 0.0])
    cv = np.array([0.0, 1.0, 0.0, 0.0, 0.0, -c])
    wj = cost.jerk_weight_s6_m2 / dt**4
    Q = dt * (
        cost.gap_weight_1_m2 * np.outer(cg, cg)
        + cost.relative_velocity_weight_s2_m2 * np.outer(cv, cv)
    )
    Q[3, 3] += dt * wj
    S = np.zeros((6, 1))
    S[3, 0] = -dt * wj
    R = dt * (cost.acceleration_weight_s4_m2 / dt**2 + wj)
    return Q, S, float(R)


def terminal_cost(model: PredictionModel, cost: QPCost) -> NDArray[np.float64]:
    """Terminal weight ``P`` (6x6) in the deviation coordinates, ``V_f = xi' P xi``.

    ``"dare"``: the stabilising solution of the discrete algebraic Riccati equation of
    (``A_dev``, ``B_dev``, ``Q``, ``R``, ``S``), i.e. the exact infinite-horizon cost-to-go of the
    unconstrained problem. The roll pair ``(dphi - d, p)`` is uncontrollable by the hoist but
    stable when the roll is damped, so the DARE exists. With an undamped roll model it does
    not; then the hoist block is the DARE of the hoist subsystem and the rest the stage weight
    (logged). ``"stage"``: ``Q``. ``"none"``: zero.
    """
    Q, S, R = stage_cost(model, cost)
    if cost.terminal_cost == "none":
        return np.zeros((6, 6))
    if cost.terminal_cost == "stage":
        return Q.copy()
    Rm = np.array([[R]])
    try:
        if model.op.damping_ratio <= 0.0:
            raise np.linalg.LinAlgError("undamped roll: uncontrollable modes on the unit circle")
        P = linalg_cache.solve_discrete_are(model.A_dev, model.B_dev, Q, Rm, s=S)
    except (np.linalg.LinAlgError, ValueError) as exc:
        logger.warning("full DARE terminal cost unavailable (%s); using the hoist-block DARE", exc)
        P = Q.copy()
        h = slice(0, 4)
        P[h, h] = linalg_cache.solve_discrete_are(
            model.A_dev[h, h], model.B_dev[h], Q[h, h], Rm, s=S[h]
        )
    return 0.5 * (P + P.T)


def _combine(
    rows: list[int], cols: list[int], vals: list[float], shape: tuple[int, int]
) -> tuple[sp.csc_matrix, NDArray[np.int64], NDArray[np.int64]]:
    """CSC matrix from triplets, duplicates summed, explicit zeros kept (pattern = the triplets).

    Returns the matrix and the sorted unique ``(rows, cols)`` of its pattern, which depend on
    the triplets' positions only, never on their values.
    """
    r = np.asarray(rows, dtype=np.int64)
    c = np.asarray(cols, dtype=np.int64)
    v = np.asarray(vals, dtype=float)
    key = c * shape[0] + r  # column-major order = CSC order
    uniq, inv = np.unique(key, return_inverse=True)
    data = np.zeros(uniq.size)
    np.add.at(data, inv, v)
    ur = (uniq % shape[0]).astype(np.int32)
    uc = (uniq // shape[0]).astype(np.int64)
    indptr = np.zeros(shape[1] + 1, dtype=np.int32)
    np.cumsum(np.bincount(uc, minlength=shape[1]), out=indptr[1:])
    m = sp.csc_matrix((data, ur, indptr), shape=shape)
    m.has_sorted_indices = True
    return m, ur.astype(np.int64), uc


class LandingQP:
    """The landing QP data, sparse and condensed (see the module docstring).

    Parameters
    ----------
    model : PredictionModel
    cost : QPCost
    limits : QPLimits
    horizon_steps : int
        ``N`` >= 2.

    Attributes
    ----------
    N : int
        Horizon.
    nx : int
        Size of the initial state ``x0`` (7, the prediction model's state).
    ns : int
        Hoist states per stage among the sparse variables (3: ``h, v, r_prev``).
    n, m : int
        Sparse variables ``4N + 2`` and constraint rows ``(9 + S)N + 2`` (``S`` chords).
    envelope : tuple of (float, float)
        The envelope's segments ``(v_i, kappa_i)``, the last one (at the deck) first.
    P, A : scipy.sparse.csc_matrix
        Sparse cost (upper triangle) and constraints; their patterns never change.
    q0, Qlin, l0, u0, Lx : ndarray
        ``q = q0 + Qlin x0`` (n,), ``l = l0 + Lx x0``, ``u = u0 + Lx x0`` (m,).
    nc : int
        Condensed variables ``N + 2``.
    H : ndarray, shape (nc, nc)
        Condensed Hessian.
    F, f0 : ndarray
        ``f = F x0 + f0``.
    Ag : ndarray, shape ((5 + S)N - 1, nc)
        Condensed general rows (speed, jerk for k >= 1, gap, envelope segments, contact cap).
    Gg, lg0, ug0 : ndarray
        Their bounds ``lg0 + Gg x0 <= Ag w <= ug0 + Gg x0``.
    lb0, ub0 : ndarray, shape (nc,)
        Simple bounds on ``w`` (the first input's are further narrowed by the jerk window).
    """

    def __init__(
        self, model: PredictionModel, cost: QPCost, limits: QPLimits, horizon_steps: int
    ) -> None:
        N = int(horizon_steps)
        if N < 2:
            raise ConfigError(f"horizon_steps: {horizon_steps!r}; allowed [2, inf)")
        self.N = N
        self.cost = cost
        self.limits = limits
        self.nx = NX
        self.ns = NS
        # variable layout
        self.ix0 = 0
        self.iu0 = N * NS
        self.isg = self.iu0 + N
        self.ise = self.isg + 1
        self.n = self.ise + 1
        # row layout
        self.r_dyn = 0
        self.r_speed = N * NS
        self.r_acc = self.r_speed + N
        self.r_jerk = self.r_acc + N
        self.r_gap = self.r_jerk + N
        self.r_env = self.r_gap + N
        #: envelope segments (rows r_env + i*N + k), the last one (at the deck) first
        self.envelope = ((limits.envelope_speed_m_s, limits.envelope_gain_1_s),) + tuple(
            limits.envelope_pieces
        )
        self.n_env = len(self.envelope)
        self.r_cap = self.r_env + self.n_env * N
        self.r_slack = self.r_cap + N
        self.m = self.r_slack + 2
        self.nc = N + 2
        self._pattern: tuple[NDArray[np.int64], ...] | None = None
        self._build(model)

    # ------------------------------------------------------------------ index helpers
    def relaxed_rows(self, free_from: int) -> tuple[slice, list[slice], slice]:
        """Sparse row slices relaxed for the samples ``x_{k+1}``, ``k >= free_from``.

        Returns the gap-floor slice (lower bounds to ``-INF``), the envelope slices (upper
        bounds to ``INF``) and the contact-cap slice (upper bounds from ``INF`` to
        ``cap_speed_m_s + Lx x0``: the cap applies only past the contact), all of
        ``k >= free_from``. ``l0``, ``u0`` are the problem without any relaxation.
        """
        N = self.N
        j = max(0, min(N, int(free_from)))
        gap = slice(self.r_gap + j, self.r_gap + N)
        env = [slice(self.r_env + i * N + j, self.r_env + (i + 1) * N) for i in range(self.n_env)]
        return gap, env, slice(self.r_cap + j, self.r_cap + N)

    def ix(self, k: int, i: int) -> int:
        """Sparse index of hoist state ``i`` (``HEIGHT``, ``SPEED`` or ``REF``) of ``x_k``."""
        return (k - 1) * NS + HOIST.index(i)

    def iu(self, k: int) -> int:
        """Sparse index of ``u_k`` (``k`` = 0..N-1)."""
        return self.iu0 + k

    # ------------------------------------------------------------------ construction
    def _roll_powers(self, model: PredictionModel) -> NDArray[np.float64]:
        """``Ar^k`` for k = 0..N, shape (N + 1, 3, 3) (the autonomous roll block)."""
        Ar = np.asarray(model.A)[:3, :3]
        out = np.zeros((self.N + 1, 3, 3))
        out[0] = np.eye(3)
        for k in range(1, self.N + 1):
            out[k] = Ar @ out[k - 1]
        return out

    def _cost_terms(
        self, model: PredictionModel, Rk: NDArray[np.float64]
    ) -> tuple[list[int], list[int], list[float], NDArray, NDArray]:
        """P triplets (upper triangle), ``q0`` and ``Qlin`` from the stage and terminal costs.

        Each stage's cost is a quadratic form in ``y_k = [x_k; u_k]`` (8) with ``x_k`` made of
        known parts (the roll, linear in ``x0``) and variables. For the variable positions
        ``V`` and the known ones ``K`` (``y_K = L x0``)::

            P[var_V, var_V] += 2 W[V, V],  Qlin[var_V] += 2 W[V, K] L,  q0[var_V] += w[V]
        """
        N = self.N
        Qd, Sd, R = stage_cost(model, self.cost)
        Pd = terminal_cost(model, self.cost)
        T = model.T_dev
        t = np.zeros(6)
        t[0] = self.cost.gap_target_m
        # stage weights in y = [x (7); u]
        W = np.zeros((NX + 1, NX + 1))
        W[:NX, :NX] = T.T @ Qd @ T
        W[:NX, NX] = (T.T @ Sd)[:, 0]
        W[NX, :NX] = W[:NX, NX]
        W[NX, NX] = R
        w = np.zeros(NX + 1)
        w[:NX] = -2.0 * (T.T @ (Qd @ t))
        w[NX] = -2.0 * float(t @ Sd[:, 0])
        Wf = T.T @ Pd @ T
        wf = -2.0 * (T.T @ (Pd @ t))
        self._Qd, self._Sd, self._R, self._Pd = Qd, Sd, R, Pd
        self._W, self._Wf = W, Wf
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []
        q0 = np.zeros(self.n)
        Qlin = np.zeros((self.n, NX))
        for k in range(N + 1):
            terminal = k == N
            Wk, wk = (Wf, wf) if terminal else (W, w)
            if k == 0:
                var_pos = [NX]
                var_idx = [self.iu(0)]
                known_pos = list(range(NX))
                L = np.eye(NX)
            else:
                var_pos = [HEIGHT, SPEED, REF, DREF]
                var_idx = [self.ix(k, i) for i in HOIST] + [self.iu(k - 1)]
                if not terminal:
                    var_pos.append(NX)
                    var_idx.append(self.iu(k))
                known_pos = list(_ROLL)
                L = np.zeros((3, NX))
                L[:, 0:3] = Rk[k]
            Wvv = Wk[np.ix_(var_pos, var_pos)]
            Wvk = Wk[np.ix_(var_pos, known_pos)]
            for a, ia in enumerate(var_idx):
                for b, ib in enumerate(var_idx):
                    if ia <= ib:  # upper triangle of the Hessian 2*W (each pair once)
                        rows.append(ia)
                        cols.append(ib)
                        vals.append(2.0 * Wvv[a, b])
            Qlin[var_idx, :] += 2.0 * (Wvk @ L)
            q0[var_idx] += wk[var_pos]
        rho1 = self.cost.slack_linear_weight
        rho2 = self.cost.slack_quadratic_weight
        for i in (self.isg, self.ise):
            rows.append(i)
            cols.append(i)
            vals.append(2.0 * rho2)
            q0[i] = rho1
        return rows, cols, vals, q0, Qlin

    def _constraint_terms(
        self, model: PredictionModel, Rk: NDArray[np.float64]
    ) -> tuple[list[int], list[int], list[float], NDArray, NDArray, NDArray]:
        """A triplets and ``l0, u0, Lx`` (``l = l0 + Lx x0``, ``u = u0 + Lx x0``)."""
        N, lim = self.N, self.limits
        hoist = list(HOIST)
        Ah = np.asarray(model.A)[np.ix_(hoist, hoist)]
        Bh = np.asarray(model.B)[hoist, 0]
        Ah_mask = A_MASK[np.ix_(hoist, hoist)]
        Bh_mask = B_MASK[hoist, 0]
        c = model.deck_slope_m_rad
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []

        def add(r: int, col: int, v: float) -> None:
            rows.append(r)
            cols.append(col)
            vals.append(float(v))

        l0 = np.zeros(self.m)
        u0 = np.zeros(self.m)
        Lx = np.zeros((self.m, NX))
        for k in range(N):  # s_{k+1} - Ah s_k - Bh u_k = (Ah s_0 if k == 0)
            row = self.r_dyn + k * NS
            for a in range(NS):
                add(row + a, self.ix(k + 1, HOIST[a]), 1.0)
                if k >= 1:
                    for b in range(NS):
                        if Ah_mask[a, b]:
                            add(row + a, self.ix(k, HOIST[b]), -Ah[a, b])
                if Bh_mask[a]:
                    add(row + a, self.iu(k), -Bh[a])
            if k == 0:
                Lx[row : row + NS, hoist] = Ah
        for k in range(N):
            add(self.r_speed + k, self.ix(k + 1, REF), 1.0)
        for k in range(N):
            add(self.r_acc + k, self.iu(k), 1.0)
        for k in range(N):
            add(self.r_jerk + k, self.iu(k), 1.0)
            if k >= 1:
                add(self.r_jerk + k, self.iu(k - 1), -1.0)
        # deck at x_{k+1}: c*dphi_{k+1} = c*Rk[k+1][0] @ x0[0:3]; its speed c*Rk[k+1][1] @ ...
        for k in range(N):
            row = self.r_gap + k
            add(row, self.ix(k + 1, HEIGHT), 1.0)
            add(row, self.isg, 1.0)
            Lx[row, 0:3] = c * Rk[k + 1][0]
        for i, (_v_i, kap) in enumerate(self.envelope):
            for k in range(N):
                row = self.r_env + i * N + k
                add(row, self.ix(k + 1, HEIGHT), -kap)
                add(row, self.ix(k + 1, SPEED), -1.0)
                add(row, self.ise, -1.0)
                Lx[row, 0:3] = -c * Rk[k + 1][1] - kap * c * Rk[k + 1][0]
        for k in range(N):  # the contact cap: closing <= v_touch (relaxed unless past contact)
            row = self.r_cap + k
            add(row, self.ix(k + 1, SPEED), -1.0)
            add(row, self.ise, -1.0)
            Lx[row, 0:3] = -c * Rk[k + 1][1]
        add(self.r_slack, self.isg, 1.0)
        add(self.r_slack + 1, self.ise, 1.0)

        sl = slice(self.r_speed, self.r_speed + N)
        l0[sl], u0[sl] = _inf(lim.speed_min_m_s), _inf(lim.speed_max_m_s)
        sl = slice(self.r_acc, self.r_acc + N)
        l0[sl], u0[sl] = -_inf(lim.du_max_m_s), _inf(lim.du_max_m_s)
        sl = slice(self.r_acc + 1, self.r_acc + N)
        l0[sl] *= lim.plan_du_fraction
        u0[sl] *= lim.plan_du_fraction
        sl = slice(self.r_jerk, self.r_jerk + N)
        l0[sl], u0[sl] = -_inf(lim.ddu_max_m_s), _inf(lim.ddu_max_m_s)
        Lx[self.r_jerk, DREF] = 1.0
        sl = slice(self.r_gap, self.r_gap + N)
        l0[sl], u0[sl] = _inf(lim.gap_min_m), INF
        for i, (v_i, _kap) in enumerate(self.envelope):
            sl = slice(self.r_env + i * N, self.r_env + (i + 1) * N)
            l0[sl], u0[sl] = -INF, _inf(v_i)
        sl = slice(self.r_cap, self.r_cap + N)
        l0[sl], u0[sl] = -INF, INF  # inactive unless relaxed (`relaxed_rows`)
        self.cap_speed_m_s = _inf(lim.envelope_speed_m_s)
        sl = slice(self.r_slack, self.m)
        l0[sl], u0[sl] = 0.0, INF
        self._Ah, self._Bh = Ah, Bh
        return rows, cols, vals, l0, u0, Lx

    def _outputs(self, model: PredictionModel, Rk: NDArray[np.float64]) -> None:
        """The plan's outputs as ``Yx x0 + Yu du``, 3 blocks of N + 1 rows (k = 0..N): the gap,
        the relative velocity and the speed reference applied from sample k (the last block's
        k = N repeats N - 1: the reference is held)."""
        N = self.N
        c = model.deck_slope_m_rad
        n1 = N + 1
        Yx = np.zeros((3 * n1, NX))
        Yu = np.zeros((3 * n1, N))
        Phi, Gam = self._Phi_h, self._Gam_h  # hoist: (N, 3, 3) on s0, (N, 3, N) on u
        hoist = list(HOIST)
        for k in range(n1):
            g, v, r = k, n1 + k, 2 * n1 + k
            if k == 0:
                Yx[g, HEIGHT], Yx[g, HEEL] = 1.0, -c
                Yx[v, SPEED], Yx[v, RATE] = 1.0, -c
            else:
                Yx[g, hoist] = Phi[k - 1][0]
                Yx[g, 0:3] -= c * Rk[k][0]
                Yu[g] = Gam[k - 1][0]
                Yx[v, hoist] = Phi[k - 1][1]
                Yx[v, 0:3] -= c * Rk[k][1]
                Yu[v] = Gam[k - 1][1]
            Yx[r, REF] = 1.0
            Yu[r, : min(k, N - 1) + 1] = 1.0
        self.Yx, self.Yu = Yx, Yu

    def _build(self, model: PredictionModel) -> None:
        self.model = model
        Rk = self._roll_powers(model)
        pr, pc, pv, q0, Qlin = self._cost_terms(model, Rk)
        ar, ac, av, l0, u0, Lx = self._constraint_terms(model, Rk)
        P, p_r, p_c = _combine(pr, pc, pv, (self.n, self.n))
        A, a_r, a_c = _combine(ar, ac, av, (self.m, self.n))
        pattern = (p_r, p_c, a_r, a_c)
        if self._pattern is not None and not all(
            np.array_equal(x, y) for x, y in zip(pattern, self._pattern, strict=True)
        ):  # pragma: no cover - guarded by construction (masks, not values)
            raise SolverError("internal: re-linearisation changed the QP's sparsity pattern")
        self._pattern = pattern
        self.P, self.A = P, A
        self.q0, self.Qlin, self.l0, self.u0, self.Lx = q0, Qlin, l0, u0, Lx
        self._Rk = Rk
        self._condense(model)
        self._outputs(model, Rk)
        self._known_terms(model)
        for arr in (self.q0, self.Qlin, self.l0, self.u0, self.Lx, self.H, self.F, self.f0):
            arr.setflags(write=False)
        for arr in (self.Ag, self.Gg, self.lg0, self.ug0, self.lb0, self.ub0, self.Yx, self.Yu):
            arr.setflags(write=False)
        for arr in (self.Qk, self.Lk, self.Fk, self.Gk, self.Yk):
            arr.setflags(write=False)

    def known_roll_map(self, model: PredictionModel) -> NDArray[np.float64]:
        """The roll states' part due to the known moments, ``(N + 1, 3, N + 1)``.

        ``[dphi_k, p_k, d_k] = Ar^k x0[0:3] + Mr[k] @ M`` for the moments ``M_0..M_N`` (N*m,
        ``M_j`` held over ``[j, j+1)``): ``Mr[k][:, j] = Ar^(k-1-j) Br`` for ``j < k`` (the
        forced response; ``Br`` the model's known-moment column) and the static heel
        ``M_k/K`` of the moment at ``k`` in the disturbance entry (``K`` the roll stiffness),
        so that the deviation ``dphi - d`` the terminal cost weighs is taken about the
        equilibrium under the moment at ``k = N``. This is the model with its disturbance
        stepped by hand, ``d_k = d_0 + M_k/K``: ``Ae[0:2, DIST] = K*Be[0:2, 1]`` (exact ZOH).
        """
        N = self.N
        Ar = np.asarray(model.A)[:3, :3]
        br = np.zeros(3)
        br[0:2] = np.asarray(model.Be)[0:2, 1]
        inv_k = 1.0 / model.op.stiffness_n_m_rad
        out = np.zeros((N + 1, 3, N + 1))
        out[0, 2, 0] = inv_k
        for k in range(1, N + 1):
            out[k, :, : k - 1] = Ar @ out[k - 1, :, : k - 1]
            out[k, :, k - 1] = br
            out[k, 2, k] = inv_k
        return out

    def deck_rate_map(self) -> NDArray[np.float64]:
        """The deck offset's speed from its samples, ``zd = D z`` (shape (N + 1, N + 1), 1/s):
        central differences inside, one-sided at both ends."""
        N, dt = self.N, self.model.dt_s
        D = np.zeros((N + 1, N + 1))
        D[0, 0], D[0, 1] = -1.0 / dt, 1.0 / dt
        D[N, N - 1], D[N, N] = -1.0 / dt, 1.0 / dt
        for k in range(1, N):
            D[k, k - 1], D[k, k + 1] = -0.5 / dt, 0.5 / dt
        return D

    def _known_terms(self, model: PredictionModel) -> None:
        """The vectors' gains on the known inputs ``kv = [M_0..M_N, z_0..z_N]`` (`NK`).

        ``M_k`` (N*m): the known heeling moment over ``[k, k+1)`` (`known_roll_map`);
        ``z_k`` (m, positive up): the deck's known offset at the landing point at sample ``k``
        (heave and trim of announced transfers), its speed ``D z`` (`deck_rate_map`). The gap
        becomes ``h - c*dphi - z`` and the relative velocity ``v - c*p - zd``; in the terminal
        cost the deck is at ``z_N`` (static beyond the horizon). Like ``x0`` the known inputs
        enter the vectors only: ``q += Qk kv``, ``l, u += Lk kv``, ``f += Fk kv``, the general
        rows' bounds ``+= Gk kv`` and the outputs ``+= Yk kv``; no matrix changes.
        """
        N, n1 = self.N, self.N + 1
        nk = 2 * n1
        c = model.deck_slope_m_rad
        Mr = self.known_roll_map(model)
        D = self.deck_rate_map()
        W, Wf = self._W, self._Wf
        Qk = np.zeros((self.n, nk))
        for k in range(N + 1):
            terminal = k == N
            Wk = Wf if terminal else W
            # y_k + delta_k: the roll's known part, and h, v shifted by the deck (the cost
            # weighs the gap h - c*dphi - z and the relative velocity v - c*p - zd)
            delta = np.zeros((NX + 1, nk))
            delta[0:3, :n1] = Mr[k]
            delta[HEIGHT, n1 + k] = -1.0
            if not terminal:
                delta[SPEED, n1:] = -D[k]
            if k == 0:
                var_pos, var_idx = [NX], [self.iu(0)]
            else:
                var_pos = [HEIGHT, SPEED, REF, DREF]
                var_idx = [self.ix(k, i) for i in HOIST] + [self.iu(k - 1)]
                if not terminal:
                    var_pos.append(NX)
                    var_idx.append(self.iu(k))
            Qk[var_idx, :] += 2.0 * (Wk[var_pos, :] @ delta[: Wk.shape[1]])  # (Wf: no u)
        Lk = np.zeros((self.m, nk))
        Yk = np.zeros((3 * n1, nk))
        for k in range(N):
            j = k + 1
            ez = np.zeros(nk)
            ez[n1 + j] = 1.0
            ezd = np.zeros(nk)
            ezd[n1:] = D[j]
            height = np.zeros(nk)
            height[:n1] = c * Mr[j][0]
            height += ez  # the deck's rise at x_{k+1}
            speed = np.zeros(nk)
            speed[:n1] = c * Mr[j][1]
            speed += ezd
            Lk[self.r_gap + k] = height
            for i, (_v_i, kap) in enumerate(self.envelope):
                Lk[self.r_env + i * N + k] = -speed - kap * height
            Lk[self.r_cap + k] = -speed
        for k in range(n1):
            Yk[k, :n1] = -c * Mr[k][0]
            Yk[k, n1 + k] -= 1.0
            Yk[n1 + k, :n1] = -c * Mr[k][1]
            Yk[n1 + k, n1:] -= D[k]
        self.nk = nk
        self.Qk, self.Lk, self.Yk = Qk, Lk, Yk
        self.Fk = np.ascontiguousarray(self._E.T @ Qk)
        self.Gk = self.Lk[self.condensed_rows].copy()

    def sparse_known_gain(self) -> NDArray[np.float64]:
        """``Gk`` with ``[q; l; u] += Gk kv`` (shape (n + 2m, `nk`); see `_known_terms`)."""
        return np.ascontiguousarray(np.vstack([self.Qk, self.Lk, self.Lk]))

    def set_model(self, model: PredictionModel) -> None:
        """Re-linearisation: new values (vectors' gains; matrices only if dt/lag changed).

        Raises
        ------
        SolverError
            If the new model would change the pattern (it cannot, by construction; checked).
        """
        self._build(model)

    def _condense(self, model: PredictionModel) -> None:
        N, n, nc = self.N, self.n, self.nc
        Ah, Bh = self._Ah, self._Bh
        # hoist states s_{k+1} = Phi_k s0 + Gam_k u
        Phi_h = np.zeros((N, NS, NS))
        Gam_h = np.zeros((N, NS, N))
        Ak = np.eye(NS)
        for k in range(N):
            Ak = Ah @ Ak
            Phi_h[k] = Ak
            if k > 0:
                Gam_h[k, :, :k] = Ah @ Gam_h[k - 1, :, :k]
            Gam_h[k, :, k] = Bh
        self._Phi_h, self._Gam_h = Phi_h, Gam_h
        E = np.zeros((n, nc))
        M0 = np.zeros((n, NX))
        for k in range(N):
            E[k * NS : (k + 1) * NS, :N] = Gam_h[k]
            M0[k * NS : (k + 1) * NS, list(HOIST)] = Phi_h[k]
        E[self.iu0 :, :] = np.eye(nc)
        Pfull = (self.P + sp.triu(self.P, 1).T).tocsc()
        H = E.T @ (Pfull @ E)
        self.H = np.ascontiguousarray(0.5 * (H + H.T))
        self.F = np.ascontiguousarray(E.T @ (Pfull @ M0 + self.Qlin))
        self.f0 = E.T @ self.q0
        self._E, self._M0 = E, M0
        # general rows: speed, jerk k >= 1, gap, envelope segments, contact cap (the unit rows
        # become simple bounds)
        rows = np.concatenate(
            [
                np.arange(self.r_speed, self.r_speed + N),
                np.arange(self.r_jerk + 1, self.r_jerk + N),
                np.arange(self.r_gap, self.r_slack),
            ]
        )
        AI = self.A[rows, :]
        self.Ag = np.ascontiguousarray(AI @ E)
        self.Gg = self.Lx[rows] - np.asarray(AI @ M0)
        self.lg0 = self.l0[rows].copy()
        self.ug0 = self.u0[rows].copy()
        acc = slice(self.r_acc, self.r_acc + N)
        self.lb0 = np.concatenate([self.l0[acc], np.zeros(2)])
        self.ub0 = np.concatenate([self.u0[acc], np.full(2, INF)])
        self.condensed_rows = rows

    @property
    def Px(self) -> NDArray[np.float64]:  # noqa: N802 - OSQP's name
        """CSC data of ``P`` (for ``OSQP.update(Px=...)``)."""
        return np.ascontiguousarray(self.P.data)

    @property
    def Ax(self) -> NDArray[np.float64]:  # noqa: N802 - OSQP's name
        """CSC data of ``A`` (for ``OSQP.update(Ax=...)``)."""
        return np.ascontiguousarray(self.A.data)

    # ------------------------------------------------------------------ stacked per-step maps
    def sparse_gain(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(G, g0)`` with ``[q; l; u] = G x0 + g0`` (shapes (n + 2m, 7), (n + 2m,))."""
        G = np.vstack([self.Qlin, self.Lx, self.Lx])
        g0 = np.concatenate([self.q0, self.l0, self.u0])
        return np.ascontiguousarray(G), g0

    # ------------------------------------------------------------------ per step (reference)
    def sparse_vectors(
        self,
        x0: NDArray[np.float64],
        q: NDArray[np.float64],
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> None:
        """Fill ``q, l, u`` (preallocated, shapes (n,), (m,), (m,)) for the initial state ``x0``
        (``free_from``: the post-contact relaxation, `relaxed_rows`; None: none; ``known``:
        the known inputs, `_known_terms`; None: none)."""
        np.matmul(self.Qlin, x0, out=q)
        q += self.q0
        np.matmul(self.Lx, x0, out=lo)
        if known is not None:
            q += self.Qk @ known
            lo += self.Lk @ known
        np.add(self.u0, lo, out=hi)
        lo += self.l0
        if free_from is not None and free_from < self.N:
            gap, env, cap = self.relaxed_rows(free_from)
            lo[gap] = -INF
            for sl in env:
                hi[sl] = INF
            hi[cap] = self.cap_speed_m_s + self.Lx[cap] @ x0
            if known is not None:
                hi[cap] += self.Lk[cap] @ known

    def condensed_vectors(
        self,
        x0: NDArray[np.float64],
        f: NDArray[np.float64],
        lb: NDArray[np.float64],
        ub: NDArray[np.float64],
        lg: NDArray[np.float64],
        ug: NDArray[np.float64],
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> None:
        """Fill the condensed linear term and bounds for ``x0`` (all preallocated;
        ``free_from`` and ``known`` as for `sparse_vectors`)."""
        np.matmul(self.F, x0, out=f)
        f += self.f0
        if known is not None:
            f += self.Fk @ known
        np.copyto(lb, self.lb0)
        np.copyto(ub, self.ub0)
        ddu = _inf(self.limits.ddu_max_m_s)
        lb[0] = max(lb[0], x0[DREF] - ddu)
        ub[0] = min(ub[0], x0[DREF] + ddu)
        np.matmul(self.Gg, x0, out=lg)
        if known is not None:
            lg += self.Gk @ known
        np.add(self.ug0, lg, out=ug)
        lg += self.lg0
        if free_from is not None and free_from < self.N:
            gap, env, cap = self.relaxed_rows(free_from)
            o = 2 * self.N - 1 - self.r_gap  # sparse row r >= r_gap is general row r + o
            lg[gap.start + o : gap.stop + o] = -INF
            for sl in env:
                ug[sl.start + o : sl.stop + o] = INF
            cg = slice(cap.start + o, cap.stop + o)
            ug[cg] = self.cap_speed_m_s + self.Gg[cg] @ x0
            if known is not None:
                ug[cg] += self.Gk[cg] @ known

    def states_from_inputs(self, x0: NDArray[np.float64], du: NDArray[np.float64]) -> NDArray:
        """Predicted states ``x_1..x_N`` (shape (N, 7)) for the inputs ``du`` (not hot path)."""
        N = self.N
        X = np.zeros((N, NX))
        X[:, 0:3] = np.einsum("kij,j->ki", self._Rk[1:], x0[0:3])
        s = np.einsum("kij,j->ki", self._Phi_h, x0[list(HOIST)]) + np.einsum(
            "kij,j->ki", self._Gam_h, du
        )
        X[:, list(HOIST)] = s
        X[:, DREF] = du  # x_k's previous change is u_{k-1}
        return X

    def sparse_point(self, x0: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray:
        """The sparse variable vector ``z`` for condensed variables ``w`` (not hot path)."""
        return self._E @ w + self._M0 @ x0

    def objective(self, x0: NDArray[np.float64], z: NDArray[np.float64]) -> float:
        """``0.5 z'Pz + q'z`` of the sparse problem at ``x0`` (constant terms excluded)."""
        q = self.q0 + self.Qlin @ x0
        Pfull = self.P + sp.triu(self.P, 1).T
        return float(0.5 * z @ (Pfull @ z) + q @ z)


def move_blocks(horizon_steps: int, blocks: int) -> NDArray[np.int64]:
    """Block lengths for move blocking: ``blocks`` lengths summing to ``horizon_steps``.

    The first block is the first step alone; the boundaries of the others follow
    ``round(N (i / blocks)^2)`` (each block at least one step), so the blocks grow linearly
    along the horizon: fine where the plan is sent soon, coarse at its end.
    """
    N, nb = int(horizon_steps), int(blocks)
    if not 1 <= nb <= N:
        raise ConfigError(f"move blocks: {nb} is not in [1, {N}] (1 to the horizon's steps)")
    edges = [0, 1]
    for i in range(2, nb + 1):
        edge = round(N * (i / nb) ** 2)
        edges.append(min(max(edge, edges[-1] + 1), N - (nb - i)))
    edges[-1] = N
    return np.asarray(np.diff(edges), dtype=np.int64)


def _inf(v: float) -> float:
    """Map +-inf (and values beyond) to +-`INF`."""
    return max(-INF, min(INF, float(v)))


class QPResult(NamedTuple):
    """One solve of the landing QP (an immutable tuple: cheap to build on the hot path).

    Attributes
    ----------
    status : QPStatus
    du_m_s : ndarray, shape (N,)
        The planned changes of the speed reference (an array no solver writes again; zeros
        when not solved).
    gap_slack_m, envelope_slack_m_s : float
        Slack used on the gap and on the envelope (the largest violation over the horizon).
    iterations : int
    solve_time_s : float
        Wall time of the solver call alone.
    raw_status : int
        The solver's own status code.
    """

    status: QPStatus
    du_m_s: NDArray[np.float64]
    gap_slack_m: float
    envelope_slack_m_s: float
    iterations: int
    solve_time_s: float
    raw_status: int


class PlanSolve(NamedTuple):
    """One solve with the plan's outputs formed beside it (``solve_plan`` of the condensed
    backends, `controller.qp_condensed.CondensedVectors`).

    Attributes
    ----------
    result : QPResult
        The solve (its ``du_m_s`` a view of ``plan``).
    plan : ndarray, shape (N + 2 + 3 (N + 1),), or None
        Read-only, fresh: ``[du; sg; se; y]``, the plan's inputs (m/s), its two slacks as
        solved and, from `OUTPUTS_AT` + N on, its outputs ``y``: the gap (m), the relative
        velocity (m/s) and the speed reference (m/s) at k = 0..N (`LandingQP`'s output maps).
        None when not solved.
    k_contact : float
        Samples from k = 0 to the plan's first contact (nan: none).
    v_contact_m_s : float
        The relative velocity there (m/s; nan without a contact).
    """

    result: QPResult
    plan: NDArray[np.float64] | None
    k_contact: float
    v_contact_m_s: float


#: `PlanSolve.plan`'s outputs start at ``N + OUTPUTS_AT`` (after the inputs and the slacks).
OUTPUTS_AT = 2


def unsolved(
    status: QPStatus, horizon_steps: int, iterations: int, solve_time_s: float, raw_status: int
) -> PlanSolve:
    """The `PlanSolve` of a solve that gave no usable plan (zero inputs, no outputs)."""
    res = QPResult(status, np.zeros(horizon_steps), 0.0, 0.0, iterations, solve_time_s, raw_status)
    return PlanSolve(res, None, _NAN, _NAN)


class QPBackend(Protocol):
    """What `LandingMPC` needs from a QP backend. A backend whose class also defines
    ``solve_plan`` (the condensed ones, `controller.qp_condensed.CondensedVectors`) is solved
    through it, with the plan's outputs formed beside the solve (`PlanSolve`)."""

    qp: LandingQP

    def solve(
        self,
        x0: NDArray[np.float64],
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> QPResult: ...

    def update_matrices(self) -> None: ...

    def reset(self) -> None: ...


def check_acceleration_scale(scale: float) -> float:
    """A backend's acceleration scale, in (0, 1]."""
    return float(require_range("acceleration_scale", scale, 0.0, 1.0, low_inclusive=False))


#: Allowed values of `set_iteration_limit`'s argument (the solver settings' own upper bound).
ITERATIONS_RANGE = (1, 100000)


def check_iteration_limit(iterations: int) -> int:
    """A backend's iteration limit, an integer in `ITERATIONS_RANGE`."""
    lo, hi = ITERATIONS_RANGE
    if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer):
        raise ConfigError(f"iterations: expected an integer in [{lo}, {hi}], got {iterations!r}")
    return int(require_range("iterations", iterations, lo, hi))


def make_backend(qp: LandingQP, cfg: MPCConfig, time_limit_s: float | None = None) -> QPBackend:
    """The backend named by ``cfg.backend`` (`controller.qp_osqp.OSQPBackend`,
    `controller.qp_daqp.DAQPBackend` or `controller.qp_active_set.ActiveSetBackend`; each
    module imports its solver). ``time_limit_s``: the solver's wall-time limit instead of
    ``cfg.solve_deadline_s`` (s, > 0; the backends' argument of that name)."""
    if cfg.backend == "osqp":
        from controller.qp_osqp import OSQPBackend

        return OSQPBackend(qp, cfg, time_limit_s=time_limit_s)
    if cfg.backend == "daqp":
        from controller.qp_daqp import DAQPBackend

        return DAQPBackend(qp, cfg, time_limit_s=time_limit_s)
    if cfg.backend == "active_set":
        from controller.qp_active_set import ActiveSetBackend

        return ActiveSetBackend(qp, cfg, time_limit_s=time_limit_s)
    raise ConfigError(f"backend: {cfg.backend!r} is not one of ['osqp', 'daqp', 'active_set']")
