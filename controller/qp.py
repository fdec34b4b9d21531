"""The landing QP: built once in sparse form, condensed for dense solvers, two backends.

Problem (horizon ``N``, model of `controller.prediction`, inputs ``u_k`` = change of the speed
reference)::

    min  sum_{k=0}^{N-1} l(x_k, u_k) + V_f(x_N) + sum_{k=1}^{N} rho1*(sg_k + se_k)
                                                           + rho2*(sg_k^2 + se_k^2)
    s.t. x_{k+1} = A x_k + B u_k                       k = 0..N-1   (x_0 given)
         v_lo <= r_prev(x_{k+1}) <= v_hi               speed reference (hard)
         |u_k| <= a_max*dt  (k >= 1: times plan_du_fraction) acceleration (hard)
         |u_k - u_{k-1}| <= j_max*dt^2                  jerk (hard; u_{-1} = du_prev(x_0))
         g(x_k) + sg_k >= g_min                         gap (soft)        k = 1..N
         -v_rel(x_k) - kappa*g(x_k) - se_k <= v_touch   approach envelope (soft)
         sg_k, se_k >= 0

with ``l`` and ``V_f`` quadratic in the deviation coordinates ``xi`` of the prediction model
(see `stage_cost`, `terminal_cost`).

`LandingQP` holds the data of both forms:

* sparse (variables ``z = [x_1..x_N, u_0..u_{N-1}, sg_1..sg_N, se_1..se_N]``): ``P``
  (upper triangle) and ``A`` in CSC with a pattern fixed by the model's *structure*
  (`prediction.A_MASK` ...), so `LandingQP.set_model` changes values only;
* condensed (variables ``w = [u, sg, se]``, the states eliminated): ``H``, ``f = F x0 + f0``,
  simple bounds on ``w`` and general rows ``lo(x0) <= A_c w <= hi(x0)``.

Per step only ``q, l, u`` (sparse) or ``f`` and the bounds (condensed) change, as affine
functions of ``x0``. `OSQPBackend` solves the sparse form (warm-started with the previous
solution shifted by one step), `DAQPBackend` the condensed form (hot-started from the
workspace's previous working set). Both return a `QPResult`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from numpy.typing import NDArray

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
from ship_model.errors import ConfigError, SolverError

__all__ = [
    "INF",
    "DAQPBackend",
    "LandingQP",
    "OSQPBackend",
    "QPBackend",
    "QPCost",
    "QPLimits",
    "QPResult",
    "QPStatus",
    "make_backend",
    "stage_cost",
    "terminal_cost",
]

logger = logging.getLogger(__name__)

#: Stand-in for an infinite bound (OSQP's and DAQP's own infinity).
INF: float = 1.0e30


class QPStatus(IntEnum):
    """Outcome of one QP solve."""

    SOLVED = 0
    #: A solution was returned but flagged inaccurate / the iteration limit was hit.
    INACCURATE = 1
    #: No usable solution.
    FAILED = 2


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
    """

    speed_min_m_s: float
    speed_max_m_s: float
    du_max_m_s: float
    ddu_max_m_s: float
    gap_min_m: float = 0.0
    envelope_speed_m_s: float = 0.02
    envelope_gain_1_s: float = 0.5
    plan_du_fraction: float = 1.0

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
        )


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
        P = scipy.linalg.solve_discrete_are(model.A_dev, model.B_dev, Q, Rm, s=S)
    except (np.linalg.LinAlgError, ValueError) as exc:
        logger.warning("full DARE terminal cost unavailable (%s); using the hoist-block DARE", exc)
        P = Q.copy()
        h = slice(0, 4)
        P[h, h] = scipy.linalg.solve_discrete_are(
            model.A_dev[h, h], model.B_dev[h], Q[h, h], Rm, s=S[h]
        )
    return 0.5 * (P + P.T)


class _Pattern:
    """A fixed sparse pattern: entry list ``(rows, cols)`` and its CSC permutation."""

    def __init__(self, rows: NDArray[np.int64], cols: NDArray[np.int64], shape: tuple[int, int]):
        self.shape = shape
        order = np.lexsort((rows, cols))
        r, c = rows[order], cols[order]
        dup = (np.diff(r) == 0) & (np.diff(c) == 0)
        if np.any(dup):  # pragma: no cover - construction error
            raise SolverError("internal: duplicate entries in a QP matrix pattern")
        self.order = order
        self.indices = r.astype(np.int32)
        self.indptr = np.zeros(shape[1] + 1, dtype=np.int32)
        np.cumsum(np.bincount(c, minlength=shape[1]), out=self.indptr[1:])

    def csc(self, vals: NDArray[np.float64]) -> sp.csc_matrix:
        """CSC matrix with the values ``vals`` (entry-list order); explicit zeros are kept."""
        m = sp.csc_matrix(
            (vals[self.order], self.indices.copy(), self.indptr.copy()), shape=self.shape
        )
        m.has_sorted_indices = True
        return m

    def data(self, vals: NDArray[np.float64]) -> NDArray[np.float64]:
        """The CSC data array for the values ``vals`` (entry-list order)."""
        return np.ascontiguousarray(vals[self.order])


class _Entries:
    """Accumulates ``(row, col, value)`` triplets."""

    def __init__(self) -> None:
        self.rows: list[int] = []
        self.cols: list[int] = []
        self.vals: list[float] = []

    def add(self, r: int, c: int, v: float) -> None:
        self.rows.append(r)
        self.cols.append(c)
        self.vals.append(float(v))

    def arrays(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        return (
            np.asarray(self.rows, dtype=np.int64),
            np.asarray(self.cols, dtype=np.int64),
            np.asarray(self.vals, dtype=float),
        )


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
    n, m : int
        Sparse variables and constraint rows.
    P, A : scipy.sparse.csc_matrix
        Sparse cost (upper triangle) and constraints; their patterns never change.
    nc : int
        Condensed variables ``3N``.
    H : ndarray, shape (nc, nc)
        Condensed Hessian.
    Ag : ndarray, shape (4N - 1, nc)
        Condensed general rows (speed, jerk for k >= 1, gap, envelope).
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
        nx = NX
        self.nx = nx
        # variable layout
        self.ix0 = 0
        self.iu0 = N * nx
        self.isg0 = self.iu0 + N
        self.ise0 = self.isg0 + N
        self.n = self.ise0 + N
        # row layout
        self.r_dyn = 0
        self.r_speed = N * nx
        self.r_acc = self.r_speed + N
        self.r_jerk = self.r_acc + N
        self.r_gap = self.r_jerk + N
        self.r_env = self.r_gap + N
        self.r_slack = self.r_env + N
        self.m = self.r_slack + 2 * N
        self.nc = 3 * N
        self._build(model)

    # ------------------------------------------------------------------ index helpers
    def ix(self, k: int, i: int) -> int:
        """Sparse index of state ``i`` of ``x_k`` (``k`` = 1..N)."""
        return (k - 1) * self.nx + i

    def iu(self, k: int) -> int:
        """Sparse index of ``u_k`` (``k`` = 0..N-1)."""
        return self.iu0 + k

    # ------------------------------------------------------------------ construction
    def _p_entries(self, model: PredictionModel) -> _Entries:
        N, nx = self.N, self.nx
        Qd, Sd, R = stage_cost(model, self.cost)
        Pd = terminal_cost(model, self.cost)
        T = model.T_dev
        Qx = T.T @ Qd @ T
        Sx = (T.T @ Sd)[:, 0]
        Px = T.T @ Pd @ T
        self._Qx, self._Sx, self._R, self._Px = Qx, Sx, R, Px
        self._Qd, self._Sd, self._Pd = Qd, Sd, Pd
        e = _Entries()
        for k in range(1, N + 1):
            W = Qx if k < N else Px
            for i in range(nx):
                for j in range(i, nx):
                    e.add(self.ix(k, i), self.ix(k, j), 2.0 * W[i, j])
        for k in range(N):
            if k >= 1:
                for i in range(nx):
                    e.add(self.ix(k, i), self.iu(k), 2.0 * Sx[i])
            e.add(self.iu(k), self.iu(k), 2.0 * R)
        rho2 = self.cost.slack_quadratic_weight
        for k in range(N):
            e.add(self.isg0 + k, self.isg0 + k, 2.0 * rho2)
        for k in range(N):
            e.add(self.ise0 + k, self.ise0 + k, 2.0 * rho2)
        return e

    def _a_entries(self, model: PredictionModel) -> _Entries:
        N, nx = self.N, self.nx
        A, B = model.A, model.B[:, 0]
        kap = self.limits.envelope_gain_1_s
        c_gap = model.C_gap
        c_env = -model.C_vrel - kap * model.C_gap
        e = _Entries()
        for k in range(N):  # x_{k+1} - A x_k - B u_k = (A x0 if k == 0)
            row = self.r_dyn + k * nx
            for i in range(nx):
                e.add(row + i, self.ix(k + 1, i), 1.0)
                if k >= 1:
                    for j in range(nx):
                        if A_MASK[i, j]:
                            e.add(row + i, self.ix(k, j), -A[i, j])
                if B_MASK[i, 0]:
                    e.add(row + i, self.iu(k), -B[i])
        for k in range(N):
            e.add(self.r_speed + k, self.ix(k + 1, REF), 1.0)
        for k in range(N):
            e.add(self.r_acc + k, self.iu(k), 1.0)
        for k in range(N):
            e.add(self.r_jerk + k, self.iu(k), 1.0)
            if k >= 1:
                e.add(self.r_jerk + k, self.iu(k - 1), -1.0)
        for k in range(N):
            for i in (HEEL, HEIGHT):
                e.add(self.r_gap + k, self.ix(k + 1, i), c_gap[i])
            e.add(self.r_gap + k, self.isg0 + k, 1.0)
        for k in range(N):
            for i in (HEEL, RATE, HEIGHT, SPEED):
                e.add(self.r_env + k, self.ix(k + 1, i), c_env[i])
            e.add(self.r_env + k, self.ise0 + k, -1.0)
        for k in range(N):
            e.add(self.r_slack + k, self.isg0 + k, 1.0)
        for k in range(N):
            e.add(self.r_slack + N + k, self.ise0 + k, 1.0)
        return e

    def _vectors(self, model: PredictionModel) -> None:
        """Static parts and ``x0``-gains of ``q, l, u``: ``q = q0 + Qlin x0`` and so on."""
        N, nx, lim = self.N, self.nx, self.limits
        g_ref = self.cost.gap_target_m
        t = np.zeros(6)
        t[0] = g_ref
        T = model.T_dev
        q0 = np.zeros(self.n)
        lin_stage = -2.0 * (T.T @ (self._Qd @ t))
        lin_term = -2.0 * (T.T @ (self._Pd @ t))
        for k in range(1, N + 1):
            q0[self.ix(k, 0) : self.ix(k, 0) + nx] = lin_stage if k < N else lin_term
        q0[self.iu0 : self.iu0 + N] = -2.0 * float(t @ self._Sd[:, 0])
        q0[self.isg0 :] = self.cost.slack_linear_weight
        Qlin = np.zeros((self.n, nx))
        Qlin[self.iu(0), :] = 2.0 * self._Sx
        l0 = np.zeros(self.m)
        u0 = np.zeros(self.m)
        Lx = np.zeros((self.m, nx))
        Lx[self.r_dyn : self.r_dyn + nx, :] = model.A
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
        sl = slice(self.r_env, self.r_env + N)
        l0[sl], u0[sl] = -INF, _inf(lim.envelope_speed_m_s)
        sl = slice(self.r_slack, self.m)
        l0[sl], u0[sl] = 0.0, INF
        self.q0, self.Qlin, self.l0, self.u0, self.Lx = q0, Qlin, l0, u0, Lx

    def _condense(self, model: PredictionModel) -> None:
        N, nx, n, nc = self.N, self.nx, self.n, self.nc
        A, B = model.A, model.B
        Phi = np.zeros((N * nx, nx))
        Gam = np.zeros((N * nx, N))
        Ak = np.eye(nx)
        for k in range(N):  # rows of x_{k+1}
            Ak = A @ Ak
            Phi[k * nx : (k + 1) * nx] = Ak
            if k == 0:
                Gam[0:nx, 0] = B[:, 0]
            else:
                Gam[k * nx : (k + 1) * nx, :k] = A @ Gam[(k - 1) * nx : k * nx, :k]
                Gam[k * nx : (k + 1) * nx, k] = B[:, 0]
        E = np.zeros((n, nc))
        E[: N * nx, :N] = Gam
        E[N * nx :, :] = np.eye(nc)
        M0 = np.zeros((n, nx))
        M0[: N * nx] = Phi
        Pfull = (self.P + sp.triu(self.P, 1).T).tocsc()
        PE = Pfull @ E
        H = E.T @ PE
        self.H = 0.5 * (H + H.T)
        self.F = E.T @ (Pfull @ M0 + self.Qlin)
        self.f0 = E.T @ self.q0
        self._E, self._M0, self._Phi, self._Gam = E, M0, Phi, Gam
        # general rows: speed, jerk k >= 1, gap, envelope (the unit rows become simple bounds)
        rows = np.concatenate(
            [
                np.arange(self.r_speed, self.r_speed + N),
                np.arange(self.r_jerk + 1, self.r_jerk + N),
                np.arange(self.r_gap, self.r_gap + N),
                np.arange(self.r_env, self.r_env + N),
            ]
        )
        AI = self.A[rows, :]
        self.Ag = np.asarray(AI @ E)
        self.Gg = self.Lx[rows] - np.asarray(AI @ M0)
        self.lg0 = self.l0[rows].copy()
        self.ug0 = self.u0[rows].copy()
        # simple bounds on w = [u, sg, se]
        acc = slice(self.r_acc, self.r_acc + N)
        self.lb0 = np.concatenate([self.l0[acc], np.zeros(2 * N)])
        self.ub0 = np.concatenate([self.u0[acc], np.full(2 * N, INF)])
        self.condensed_rows = rows

    def _build(self, model: PredictionModel) -> None:
        self.model = model
        pe = self._p_entries(model)
        ae = self._a_entries(model)
        pr, pc, pv = pe.arrays()
        ar, ac, av = ae.arrays()
        self._p_pattern = _Pattern(pr, pc, (self.n, self.n))
        self._a_pattern = _Pattern(ar, ac, (self.m, self.n))
        self._p_rows, self._p_cols = pr, pc
        self._a_rows, self._a_cols = ar, ac
        self.P = self._p_pattern.csc(pv)
        self.A = self._a_pattern.csc(av)
        self._vectors(model)
        self._condense(model)

    def set_model(self, model: PredictionModel) -> None:
        """Re-linearisation: new matrix *values*, the same sparsity pattern.

        Raises
        ------
        SolverError
            If the new model would change the pattern (it cannot, by construction; checked).
        """
        pe = self._p_entries(model)
        ae = self._a_entries(model)
        pr, pc, pv = pe.arrays()
        ar, ac, av = ae.arrays()
        if not (
            np.array_equal(pr, self._p_rows)
            and np.array_equal(pc, self._p_cols)
            and np.array_equal(ar, self._a_rows)
            and np.array_equal(ac, self._a_cols)
        ):  # pragma: no cover - guarded by construction
            raise SolverError("internal: re-linearisation changed the QP's sparsity pattern")
        self.model = model
        self.P = self._p_pattern.csc(pv)
        self.A = self._a_pattern.csc(av)
        self._vectors(model)
        self._condense(model)

    @property
    def Px(self) -> NDArray[np.float64]:  # noqa: N802 - OSQP's name
        """CSC data of ``P`` (for ``OSQP.update(Px=...)``)."""
        return np.ascontiguousarray(self.P.data)

    @property
    def Ax(self) -> NDArray[np.float64]:  # noqa: N802 - OSQP's name
        """CSC data of ``A`` (for ``OSQP.update(Ax=...)``)."""
        return np.ascontiguousarray(self.A.data)

    # ------------------------------------------------------------------ per step
    def sparse_vectors(
        self,
        x0: NDArray[np.float64],
        q: NDArray[np.float64],
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
    ) -> None:
        """Fill ``q, l, u`` (preallocated, shapes (n,), (m,), (m,)) for the initial state ``x0``."""
        np.matmul(self.Qlin, x0, out=q)
        q += self.q0
        np.matmul(self.Lx, x0, out=lo)
        np.add(self.u0, lo, out=hi)
        lo += self.l0
        np.clip(lo, -INF, INF, out=lo)
        np.clip(hi, -INF, INF, out=hi)

    def condensed_vectors(
        self,
        x0: NDArray[np.float64],
        f: NDArray[np.float64],
        lb: NDArray[np.float64],
        ub: NDArray[np.float64],
        lg: NDArray[np.float64],
        ug: NDArray[np.float64],
    ) -> None:
        """Fill the condensed linear term and bounds for ``x0`` (all preallocated)."""
        np.matmul(self.F, x0, out=f)
        f += self.f0
        np.copyto(lb, self.lb0)
        np.copyto(ub, self.ub0)
        ddu = _inf(self.limits.ddu_max_m_s)
        lb[0] = max(lb[0], x0[DREF] - ddu)
        ub[0] = min(ub[0], x0[DREF] + ddu)
        np.matmul(self.Gg, x0, out=lg)
        np.add(self.ug0, lg, out=ug)
        lg += self.lg0
        np.clip(lg, -INF, INF, out=lg)
        np.clip(ug, -INF, INF, out=ug)

    def states_from_inputs(self, x0: NDArray[np.float64], du: NDArray[np.float64]) -> NDArray:
        """Predicted states ``x_1..x_N`` (shape (N, 7)) for the inputs ``du`` (not hot path)."""
        return (self._Phi @ x0 + self._Gam @ du).reshape(self.N, self.nx)

    def sparse_point(self, x0: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray:
        """The sparse variable vector ``z`` for condensed variables ``w`` (not hot path)."""
        return self._E @ w + self._M0 @ x0

    def objective(self, x0: NDArray[np.float64], z: NDArray[np.float64]) -> float:
        """``0.5 z'Pz + q'z`` of the sparse problem at ``x0`` (constant terms excluded)."""
        q = self.q0 + self.Qlin @ x0
        Pfull = self.P + sp.triu(self.P, 1).T
        return float(0.5 * z @ (Pfull @ z) + q @ z)


def _inf(v: float) -> float:
    """Map +-inf (and values beyond) to +-`INF`."""
    return max(-INF, min(INF, float(v)))


@dataclass(frozen=True)
class QPResult:
    """One solve of the landing QP.

    Attributes
    ----------
    status : QPStatus
    du_m_s : ndarray, shape (N,)
        The planned changes of the speed reference (a copy).
    gap_slack_m, envelope_slack_m_s : float
        Largest slack used on the gap and on the envelope over the horizon.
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


class QPBackend(Protocol):
    """What `LandingMPC` needs from a QP backend."""

    qp: LandingQP

    def solve(self, x0: NDArray[np.float64]) -> QPResult: ...

    def update_matrices(self) -> None: ...

    def reset(self) -> None: ...


class OSQPBackend:
    """OSQP on the sparse form: set up once; per step ``update(q, l, u)`` and a shifted warm start.

    Parameters
    ----------
    qp : LandingQP
    cfg : MPCConfig
        Its ``solver`` section is used.
    """

    def __init__(self, qp: LandingQP, cfg: MPCConfig) -> None:
        import osqp  # local: keeps the import cost out of modules that do not use it

        self._osqp = osqp
        self.qp = qp
        s = cfg.solver
        self._settings = dict(
            verbose=False,
            eps_abs=s.osqp_eps_abs,
            eps_rel=s.osqp_eps_rel,
            max_iter=s.osqp_max_iter,
            polishing=s.osqp_polishing,
            rho=s.osqp_rho,
            adaptive_rho_interval=s.osqp_adaptive_rho_interval,
            warm_starting=True,
            check_termination=5,
            polish_refine_iter=3,
        )
        self._solved = osqp.SolverStatus.OSQP_SOLVED
        self._inaccurate = {
            osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
            osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
            osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED,
        }
        n, m, N, nx = qp.n, qp.m, qp.N, qp.nx
        self._q = np.zeros(n)
        self._l = np.zeros(m)
        self._u = np.zeros(m)
        self._z = np.zeros(n)
        self._y = np.zeros(m)
        self._zs = np.zeros(n)
        self._ys = np.zeros(m)
        # shift maps: z_k <- z_{k+1} within each block, the last one repeated
        zs = np.arange(n)
        for blk0, width in ((0, nx), (qp.iu0, 1), (qp.isg0, 1), (qp.ise0, 1)):
            for k in range(N - 1):
                zs[blk0 + k * width : blk0 + (k + 1) * width] = np.arange(
                    blk0 + (k + 1) * width, blk0 + (k + 2) * width
                )
        zs[qp.iu0 + N - 1] = -1  # last input: zero
        self._zshift = zs
        ys = np.arange(m)
        for blk0, width in (
            (qp.r_dyn, nx),
            (qp.r_speed, 1),
            (qp.r_acc, 1),
            (qp.r_jerk, 1),
            (qp.r_gap, 1),
            (qp.r_env, 1),
            (qp.r_slack, 1),
            (qp.r_slack + N, 1),
        ):
            for k in range(N - 1):
                ys[blk0 + k * width : blk0 + (k + 1) * width] = np.arange(
                    blk0 + (k + 1) * width, blk0 + (k + 2) * width
                )
        self._yshift = ys
        self._has_solution = False
        self._setup()

    def _setup(self) -> None:
        qp = self.qp
        self._solver = self._osqp.OSQP()
        self._solver.setup(
            P=qp.P.copy(),
            q=qp.q0.copy(),
            A=qp.A.copy(),
            l=qp.l0.copy(),
            u=qp.u0.copy(),
            **self._settings,
        )
        self._has_solution = False

    def reset(self) -> None:
        """Forget the warm start and rho adaptation (a fresh setup; not for the hot path)."""
        self._setup()

    def update_matrices(self) -> None:
        """Push new matrix values (same pattern) after `LandingQP.set_model`."""
        self._solver.update(Px=self.qp.Px, Ax=self.qp.Ax)

    def _shift(self) -> None:
        qp = self.qp
        np.take(self._z, np.maximum(self._zshift, 0), out=self._zs)
        self._zs[qp.iu0 + qp.N - 1] = 0.0
        xN = self._z[qp.ix(qp.N, 0) : qp.ix(qp.N, 0) + qp.nx]
        self._zs[qp.ix(qp.N, 0) : qp.ix(qp.N, 0) + qp.nx] = qp.model.A @ xN
        np.take(self._y, self._yshift, out=self._ys)

    def solve(self, x0: NDArray[np.float64]) -> QPResult:
        """Solve for the initial state ``x0`` (shape (7,))."""
        qp = self.qp
        qp.sparse_vectors(x0, self._q, self._l, self._u)
        self._solver.update(q=self._q, l=self._l, u=self._u)
        if self._has_solution:
            self._shift()
            self._solver.warm_start(x=self._zs, y=self._ys)
        t0 = time.perf_counter()
        res = self._solver.solve(raise_error=False)
        t1 = time.perf_counter()
        st = res.info.status_val
        if st == self._solved:
            status = QPStatus.SOLVED
        elif st in self._inaccurate:
            status = QPStatus.INACCURATE
        else:
            status = QPStatus.FAILED
        x = res.x
        if status is QPStatus.FAILED or x is None or not np.all(np.isfinite(x)):
            self._has_solution = False
            return QPResult(
                QPStatus.FAILED, np.zeros(qp.N), 0.0, 0.0, int(res.info.iter), t1 - t0, int(st)
            )
        np.copyto(self._z, x)
        np.copyto(self._y, res.y)
        self._has_solution = True
        z = self._z
        return QPResult(
            status,
            z[qp.iu0 : qp.iu0 + qp.N].copy(),
            float(max(0.0, z[qp.isg0 : qp.isg0 + qp.N].max())),
            float(max(0.0, z[qp.ise0 : qp.ise0 + qp.N].max())),
            int(res.info.iter),
            t1 - t0,
            int(st),
        )

    @property
    def solution(self) -> NDArray[np.float64]:
        """The last sparse solution ``z`` (a view; valid after a successful `solve`)."""
        return self._z


class DAQPBackend:
    """DAQP on the condensed form, hot-started from its workspace.

    The condensed ``H`` and constraint rows are formed at (re)linearisation; a step forms only
    ``f`` and the bounds (matrix-vector products with ``x0``). DAQP's Python ``Model`` keeps its
    workspace between solves: after ``update(f=, bupper=, blower=)`` the next ``solve`` starts
    from the previous solve's working set (the active constraints), which is the hot start.
    The working set cannot be shifted by one step through the Python API without passing
    ``sense`` flags, which would restart the factorisation; the unshifted set is used.

    Parameters
    ----------
    qp : LandingQP
    cfg : MPCConfig
    """

    def __init__(self, qp: LandingQP, cfg: MPCConfig) -> None:
        import daqp

        self._daqp = daqp
        self.qp = qp
        self._settings = {
            "iter_limit": cfg.solver.daqp_iter_limit,
            "primal_tol": cfg.solver.daqp_primal_tol,
        }
        nc, ng = qp.nc, qp.Ag.shape[0]
        self._f = np.zeros(nc)
        self._lb = np.zeros(nc)
        self._ub = np.zeros(nc)
        self._lg = np.zeros(ng)
        self._ug = np.zeros(ng)
        self._bl = np.zeros(nc + ng)
        self._bu = np.zeros(nc + ng)
        self._w = np.zeros(nc)
        self._setup()

    def _setup(self) -> None:
        qp = self.qp
        self._model = self._daqp.Model()
        self._H = np.ascontiguousarray(qp.H)
        self._A = np.ascontiguousarray(qp.Ag)
        x0 = np.zeros(NX)
        self._fill(x0)
        sense = np.zeros(self._bu.shape[0], dtype=np.int32)
        flag, _ = self._model.setup(self._H, self._f, self._A, self._bu, self._bl, sense)
        if flag < 0:
            raise SolverError(f"DAQP setup failed with exit flag {flag}")
        self._model.settings = self._settings

    def _fill(self, x0: NDArray[np.float64]) -> None:
        qp, nc = self.qp, self.qp.nc
        qp.condensed_vectors(x0, self._f, self._lb, self._ub, self._lg, self._ug)
        self._bl[:nc] = self._lb
        self._bl[nc:] = self._lg
        self._bu[:nc] = self._ub
        self._bu[nc:] = self._ug

    def reset(self) -> None:
        """A fresh workspace (no hot start; not for the hot path)."""
        self._setup()

    def update_matrices(self) -> None:
        """Push the new condensed ``H`` and rows after `LandingQP.set_model` (same shapes)."""
        self._H = np.ascontiguousarray(self.qp.H)
        self._A = np.ascontiguousarray(self.qp.Ag)
        self._model.update(H=self._H, A=self._A)

    def solve(self, x0: NDArray[np.float64]) -> QPResult:
        """Solve for the initial state ``x0`` (shape (7,))."""
        qp = self.qp
        N = qp.N
        self._fill(x0)
        self._model.update(f=self._f, bupper=self._bu, blower=self._bl)
        t0 = time.perf_counter()
        w, _fval, flag, info = self._model.solve()
        t1 = time.perf_counter()
        it = int(info.get("iterations", 0)) if isinstance(info, dict) else 0
        if flag == 1 or flag == 2:
            status = QPStatus.SOLVED
        elif flag == -4:
            status = QPStatus.INACCURATE
        else:
            status = QPStatus.FAILED
        if status is QPStatus.FAILED or w is None or not np.all(np.isfinite(w)):
            return QPResult(QPStatus.FAILED, np.zeros(N), 0.0, 0.0, it, t1 - t0, int(flag))
        np.copyto(self._w, w)
        return QPResult(
            status,
            self._w[:N].copy(),
            float(max(0.0, self._w[N : 2 * N].max())),
            float(max(0.0, self._w[2 * N :].max())),
            it,
            t1 - t0,
            int(flag),
        )

    @property
    def solution(self) -> NDArray[np.float64]:
        """The last condensed solution ``w = [u, sg, se]`` (a view)."""
        return self._w


def make_backend(qp: LandingQP, cfg: MPCConfig) -> OSQPBackend | DAQPBackend:
    """The backend named by ``cfg.backend``."""
    if cfg.backend == "osqp":
        return OSQPBackend(qp, cfg)
    if cfg.backend == "daqp":
        return DAQPBackend(qp, cfg)
    raise ConfigError(f"backend: {cfg.backend!r} is not one of ['osqp', 'daqp']")
