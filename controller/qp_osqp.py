"""The OSQP backend: the sparse landing QP (`controller.qp`), set up once, warm-started."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controller.config import MPCConfig
from controller.prediction import HEIGHT, REF, SPEED
from controller.qp import (
    INF,
    NS,
    LandingQP,
    QPResult,
    QPStatus,
    check_acceleration_scale,
    check_iteration_limit,
)
from ship_model.errors import require_range

_NAN = math.nan

__all__ = ["OSQPBackend", "variable_scale"]

#: The heights' unit in OSQP's variables (m): the bundled scenarios start 10-15 m above the deck.
HEIGHT_SCALE_M = 10.0
#: The slacks' unit (m and m/s). Measured on the QPs of DAQP's closed loops of the four bundled
#: scenarios at N = 50 (~280 each, the post-contact ones included), warm-started in sequence:
#: a slack above the controller's 1e-3 flag where DAQP has none on 0-1 QPs (4-10 unscaled, up
#: to 64 in units of 0.1); iterations median 95-105 and p99 833-1119 (0.01: 115-120 and
#: 1282-1931; unscaled: 165-190 and 816-1287).
SLACK_SCALE = 0.05


def variable_scale(qp: LandingQP) -> NDArray[np.float64]:
    """OSQP's variable scaling ``D`` (shape (n,)): ``z = D z'`` puts every variable in units of
    its range, heights in `HEIGHT_SCALE_M`, speeds in the hoist's largest speed, the inputs in
    the largest change per step ``a_max*dt`` and the slacks in `SLACK_SCALE`.

    Without it the inputs (~0.03 m/s a step, cost weight ~1600) and the heights (~10 m, weight
    ~1) differ by four orders in their curvature, which OSQP's Ruiz equilibration of the
    matrices does not see (it scales by the matrices' norms, not by the solution's).
    """
    lim = qp.limits
    speed = _unit(max(abs(lim.speed_min_m_s), abs(lim.speed_max_m_s)))
    D = np.ones(qp.n)
    D[qp.ix(1, HEIGHT) : qp.iu0 : NS] = HEIGHT_SCALE_M
    D[qp.ix(1, SPEED) : qp.iu0 : NS] = speed
    D[qp.ix(1, REF) : qp.iu0 : NS] = speed
    D[qp.iu0 : qp.iu0 + qp.N] = _unit(lim.du_max_m_s)
    D[qp.isg] = D[qp.ise] = SLACK_SCALE
    return D


def _unit(limit: float) -> float:
    """A limit as a variable's unit: 1 where the limit is infinite (no range to scale to), and
    kept within [1e-3, 1e3]."""
    return min(max(float(limit), 1e-3), 1e3) if math.isfinite(limit) and limit < INF else 1.0


class OSQPBackend:
    """OSQP on the sparse form: set up once; per step ``q, l, u`` and a shifted warm start.

    OSQP solves the landing QP in scaled variables, ``z = D z'`` (`variable_scale`), with the
    cost times ``c = 1/rho1`` (``weights.slack_linear_weight``: the slacks' multipliers, and
    the costates, become O(1)): the same minimiser, in fewer ADMM iterations. The scaling is
    folded into the matrices at setup and into the per-step gain matrices, so a step does no
    more arithmetic than without it; the plan is unscaled on the way out.

    The hot path calls the OSQP extension object directly (``update_data_vec``, ``warm_start``,
    ``solve``): the Python wrapper's ``update`` allocates clipped copies and its ``solve``
    builds a namespace of every info field each call (~20 us together at N = 50). Both are
    used when the extension object is not reachable (another osqp version).

    Parameters
    ----------
    qp : LandingQP
    cfg : MPCConfig
        Its ``solver`` section and ``deadline_s`` (OSQP's ``time_limit``) are used.
    time_limit_s : float, optional
        OSQP's ``time_limit`` instead of ``cfg.solve_deadline_s`` (s, > 0): for reference
        solves at tight tolerances, whose result must not depend on the machine's load.
    """

    def __init__(self, qp: LandingQP, cfg: MPCConfig, time_limit_s: float | None = None) -> None:
        import osqp  # local: keeps the import cost out of modules that do not use it

        self._osqp = osqp
        self.qp = qp
        s = cfg.solver
        self._settings: dict[str, Any] = dict(
            verbose=False,
            eps_abs=s.osqp_eps_abs,
            eps_rel=s.osqp_eps_rel,
            max_iter=s.osqp_max_iter,
            polishing=s.osqp_polishing,
            rho=s.osqp_rho,
            adaptive_rho=True,
            adaptive_rho_interval=s.osqp_adaptive_rho_interval,
            check_termination=s.osqp_check_termination,
            check_dualgap=False,
            warm_starting=True,
            scaling=s.osqp_scaling_iterations,
            polish_refine_iter=3,
            time_limit=cfg.solve_deadline_s
            if time_limit_s is None
            else require_range("time_limit_s", time_limit_s, 0.0, None, low_inclusive=False),
        )
        self._shift_dual = s.osqp_shift_dual
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self._inaccurate = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        self._timeout = {
            int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED),
            int(osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED),
        }
        n, m, N = qp.n, qp.m, qp.N
        self._D = variable_scale(qp)
        self._cost_scale = 1.0 / qp.cost.slack_linear_weight
        # the q part of [q; l; u] in the scaled variables: q' = c*D*q
        self._vscale = np.concatenate([self._cost_scale * self._D, np.ones(2 * m)])
        self._u_scale = float(self._D[qp.iu0])
        self._load_gains()
        self.acceleration_scale = 1.0
        self._v = np.zeros(n + 2 * m)
        self._q = self._v[:n]
        self._l = self._v[n : n + m]
        self._u = self._v[n + m :]
        self._z = np.zeros(n)
        self._y = np.zeros(m)
        self._zs = np.zeros(n)
        self._ys = np.zeros(m)
        self._du = self._z[qp.iu0 : qp.iu0 + N]
        # shift maps: each block's stage k <- k+1, the last one repeated (states: propagated)
        zs = np.arange(n)
        for blk0, width in ((0, NS), (qp.iu0, 1)):
            for k in range(N - 1):
                zs[blk0 + k * width : blk0 + (k + 1) * width] = np.arange(
                    blk0 + (k + 1) * width, blk0 + (k + 2) * width
                )
        self._zshift = zs
        ys = np.arange(m)
        for blk0, width in (
            (qp.r_dyn, NS),
            (qp.r_speed, 1),
            (qp.r_acc, 1),
            (qp.r_jerk, 1),
            (qp.r_gap, 1),
            *((qp.r_env + i * N, 1) for i in range(qp.n_env)),
            (qp.r_cap, 1),
        ):
            for k in range(N - 1):
                ys[blk0 + k * width : blk0 + (k + 1) * width] = np.arange(
                    blk0 + (k + 1) * width, blk0 + (k + 2) * width
                )
        self._yshift = ys
        self._last = slice(qp.ix(N, HEIGHT), qp.ix(N, HEIGHT) + NS)
        self._prev_last = slice(qp.ix(N - 1, HEIGHT), qp.ix(N - 1, HEIGHT) + NS)
        self._sN = np.zeros(NS)
        self._has_solution = False
        self._setup()

    def _load_gains(self) -> None:
        """The vectors' gains in the scaled variables: ``[q'; l; u] = G x0 + g0`` (the q rows
        times ``c*D``), the known inputs' gain on its nonzero rows alone
        (`LandingQP.sparse_known_gain`), the last state's propagation and the free trajectory,
        both in scaled variables."""
        qp, sc = self.qp, self._vscale
        G, g0 = qp.sparse_gain()
        self._GT = np.ascontiguousarray((G * sc[:, None]).T)  # x0 @ G' is the faster gemv
        self._g0 = g0 * sc
        Gk = qp.sparse_known_gain() * sc[:, None]
        self._k_rows = np.flatnonzero(np.any(Gk != 0.0, axis=1))
        self._GkT = np.ascontiguousarray(Gk[self._k_rows].T)
        self._vk = np.zeros(self._k_rows.shape[0])
        Ds = self._D[:NS]  # one stage's hoist states (every stage has the same scale)
        self._AhT = np.ascontiguousarray((qp._Ah * Ds[None, :] / Ds[:, None]).T)
        self._M0T = np.ascontiguousarray((qp._M0 / self._D[:, None]).T)

    def _scaled_matrices(self) -> tuple[Any, Any]:
        """``c*D P D`` (upper triangle) and ``A D`` in CSC, the patterns of ``P`` and ``A``."""
        qp, D = self.qp, self._D
        P = qp.P.copy()
        P.data = self._cost_scale * P.data * D[P.indices] * np.repeat(D, np.diff(P.indptr))
        A = qp.A.copy()
        A.data = A.data * np.repeat(D, np.diff(A.indptr))
        return P, A

    def _setup(self) -> None:
        qp = self.qp
        P, A = self._scaled_matrices()
        self._solver = self._osqp.OSQP()
        self._solver.setup(
            P=P,
            q=self._g0[: qp.n].copy(),
            A=A,
            l=np.array(qp.l0),
            u=np.array(qp.u0),
            **self._settings,
        )
        self._pushed = (self.qp.Px, self.qp.Ax)
        self._cold = True
        self._ext = getattr(self._solver, "_solver", None)
        if self._ext is not None and not all(
            hasattr(self._ext, a) for a in ("update_data_vec", "warm_start", "solve", "info")
        ):  # pragma: no cover - another osqp version
            self._ext = None
        self._has_solution = False

    def reset(self) -> None:
        """Forget the warm start and rho adaptation (a fresh setup; not for the hot path)."""
        self._setup()

    def update_matrices(self) -> None:
        """Push the new vector maps (and matrix values, if changed) after `LandingQP.set_model`."""
        qp = self.qp
        self._load_gains()
        self._scale_acceleration()
        Px, Ax = qp.Px, qp.Ax
        if np.array_equal(Px, self._pushed[0]) and np.array_equal(Ax, self._pushed[1]):
            return  # a new operating point changes only the vector maps: no refactorisation
        P, A = self._scaled_matrices()
        self._solver.update(Px=np.ascontiguousarray(P.data), Ax=np.ascontiguousarray(A.data))
        self._pushed = (Px, Ax)

    @property
    def time_limit_s(self) -> float:
        """The solver's wall-time limit per solve (s)."""
        return float(self._settings["time_limit"])

    def set_acceleration_scale(self, scale: float) -> None:
        """Scale the plan's acceleration bounds by ``scale`` in (0, 1] (a drive that
        under-achieves its acceleration; vectors only, kept through `update_matrices`)."""
        self.acceleration_scale = check_acceleration_scale(scale)
        self._scale_acceleration()

    def set_iteration_limit(self, iterations: int | None) -> None:
        """Cut OSQP's ``max_iter`` to ``iterations`` (an integer in [1, 100000]) from the next
        solve on; None restores the configured ``solver.osqp_max_iter`` (so does `reset`).
        A solve that reaches the limit reports `QPStatus.TIMEOUT`. Not for the hot path."""
        limit = (
            self._settings["max_iter"] if iterations is None else check_iteration_limit(iterations)
        )
        self._solver.update_settings(max_iter=limit)

    def _scale_acceleration(self) -> None:
        qp, N = self.qp, self.qp.N
        n, m, r = qp.n, qp.m, qp.r_acc
        self._g0[n + r : n + r + N] = qp.l0[r : r + N] * self.acceleration_scale
        self._g0[n + m + r : n + m + r + N] = qp.u0[r : r + N] * self.acceleration_scale

    def _shift(self) -> None:
        """The warm start: the previous primal solution shifted by one step (the last state
        propagated with a zero last input) and the previous dual solution, shifted too when
        ``solver.osqp_shift_dual`` (measured on the paper scenario at N = 50: the unshifted
        dual with the shifted primal needs the fewest iterations, see controller/README.md)."""
        z, zs = self._z, self._zs
        np.take(z, self._zshift, out=zs)
        zs[self.qp.iu0 + self.qp.N - 1] = 0.0
        np.dot(z[self._last], self._AhT, out=self._sN)  # s_N propagated with u = 0
        zs[self._last] = self._sN
        if self._shift_dual:
            np.take(self._y, self._yshift, out=self._ys)
        else:
            np.copyto(self._ys, self._y)

    def solve(
        self,
        x0: NDArray[np.float64],
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> QPResult:
        """Solve for the initial state ``x0`` (shape (7,)).

        ``free_from``: relax the gap floor and the envelope of the samples ``x_{k+1}``,
        ``k >= free_from``, which get the contact cap instead (None: none relaxed).
        ``known``: the known inputs over the horizon (shape (`LandingQP.nk`,): the moments
        and the deck's offset, `LandingQP._known_terms`); None: none.
        """
        qp = self.qp
        np.dot(x0, self._GT, out=self._v)
        self._v += self._g0
        if known is not None:
            np.dot(known, self._GkT, out=self._vk)
            self._v[self._k_rows] += self._vk
        if free_from is not None and free_from < qp.N:
            gap, env, cap = qp.relaxed_rows(free_from)
            self._l[gap] = -INF
            u = self._u
            for sl in env:
                u[sl] = INF
            u[cap] = qp.cap_speed_m_s + qp.Lx[cap] @ x0
            if known is not None:
                u[cap] += qp.Lk[cap] @ known
        ext = self._ext
        t0 = time.perf_counter()
        if ext is not None:
            ext.update_data_vec(q=self._q, l=self._l, u=self._u)
            if self._has_solution:
                self._shift()
                ext.warm_start(self._zs, self._ys)
            elif self._cold:  # first solve, or after a failure: the free trajectory
                # (zero inputs, states propagated from x0: the dynamics rows hold exactly)
                np.dot(x0, self._M0T, out=self._zs)
                self._ys[:] = 0.0
                ext.warm_start(self._zs, self._ys)
                self._cold = False
            ext.solve()
            info = ext.info
            st = int(info.status_val)
            it = int(info.iter)
        else:  # pragma: no cover - another osqp version
            self._solver.update(q=self._q, l=self._l, u=self._u)
            if self._has_solution:
                self._shift()
                self._solver.warm_start(x=self._zs, y=self._ys)
            res = self._solver.solve(raise_error=False)
            st, it = int(res.info.status_val), int(res.info.iter)
        t1 = time.perf_counter()
        if st == self._solved:
            status = QPStatus.SOLVED
        elif st == self._inaccurate:
            status = QPStatus.INACCURATE
        elif st in self._timeout:
            status = QPStatus.TIMEOUT
        else:
            status = QPStatus.FAILED
        if status is QPStatus.SOLVED or status is QPStatus.INACCURATE:
            sol = ext.solution if ext is not None else res
            x = sol.x
            # the values used at once are checked here; every later use of the plan goes
            # through the controller's guard, which replaces a non-finite change
            chk = float(x[qp.iu0]) + float(x[qp.isg]) + float(x[qp.ise]) if x is not None else _NAN
            if not math.isfinite(chk):
                status = QPStatus.FAILED
            else:
                self._z = x  # a fresh array from the solver (scaled variables)
                self._y = sol.y
                self._du = x[qp.iu0 : qp.iu0 + qp.N] * self._u_scale
        if status is QPStatus.FAILED or status is QPStatus.TIMEOUT:
            self._has_solution = False
            # after a failure restart from zero; after a time or iteration limit continue from
            # OSQP's own iterate (the next QP is close: it converges over the next solves)
            self._cold = status is QPStatus.FAILED
            return QPResult(status, np.zeros(qp.N), 0.0, 0.0, it, t1 - t0, st)
        self._has_solution = True
        z = self._z
        sg = float(z[qp.isg]) * SLACK_SCALE
        se = float(z[qp.ise]) * SLACK_SCALE
        return QPResult(
            status,
            self._du,  # a fresh array: nobody else writes it
            sg if sg > 0.0 else 0.0,
            se if se > 0.0 else 0.0,
            it,
            t1 - t0,
            st,
        )

    @property
    def solution(self) -> NDArray[np.float64]:
        """The last sparse solution ``z`` (unscaled, a new array; valid after a successful
        `solve`)."""
        return self._z * self._D
