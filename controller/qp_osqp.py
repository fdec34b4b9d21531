"""The OSQP backend: the sparse landing QP (`controller.qp`), set up once, warm-started."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controller.config import MPCConfig
from controller.prediction import HEIGHT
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

__all__ = ["OSQPBackend"]


class OSQPBackend:
    """OSQP on the sparse form: set up once; per step ``q, l, u`` and a shifted warm start.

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
        G, g0 = qp.sparse_gain()
        self._GT, self._g0 = np.ascontiguousarray(G.T), g0  # x0 @ G' is the faster gemv
        self._load_known_gain()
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
        self._AhT = np.ascontiguousarray(qp._Ah.T)
        self._sN = np.zeros(NS)
        self._has_solution = False
        self._setup()

    def _load_known_gain(self) -> None:
        """The known inputs' gain on its nonzero rows alone (`LandingQP.sparse_known_gain`)."""
        Gk = self.qp.sparse_known_gain()
        self._k_rows = np.flatnonzero(np.any(Gk != 0.0, axis=1))
        self._GkT = np.ascontiguousarray(Gk[self._k_rows].T)
        self._vk = np.zeros(self._k_rows.shape[0])

    def _setup(self) -> None:
        qp = self.qp
        self._solver = self._osqp.OSQP()
        self._solver.setup(
            P=qp.P.copy(),
            q=np.array(qp.q0),
            A=qp.A.copy(),
            l=np.array(qp.l0),
            u=np.array(qp.u0),
            **self._settings,
        )
        self._pushed = (self.qp.Px, self.qp.Ax)
        self._M0T = np.ascontiguousarray(self.qp._M0.T)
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
        G, self._g0 = qp.sparse_gain()
        self._GT = np.ascontiguousarray(G.T)
        self._load_known_gain()
        self._AhT = np.ascontiguousarray(qp._Ah.T)
        self._scale_acceleration()
        Px, Ax = qp.Px, qp.Ax
        if np.array_equal(Px, self._pushed[0]) and np.array_equal(Ax, self._pushed[1]):
            return  # a new operating point changes only the vector maps: no refactorisation
        self._solver.update(Px=Px, Ax=Ax)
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
                self._z = x  # a fresh array from the solver
                self._y = sol.y
                self._du = x[qp.iu0 : qp.iu0 + qp.N]
        if status is QPStatus.FAILED or status is QPStatus.TIMEOUT:
            self._has_solution = False
            # after a failure restart from zero; after a time or iteration limit continue from
            # OSQP's own iterate (the next QP is close: it converges over the next solves)
            self._cold = status is QPStatus.FAILED
            return QPResult(status, np.zeros(qp.N), 0.0, 0.0, it, t1 - t0, st)
        self._has_solution = True
        z = self._z
        sg = float(z[qp.isg])
        se = float(z[qp.ise])
        return QPResult(
            status,
            self._du,  # a view of the solver's fresh solution array: nobody else writes it
            sg if sg > 0.0 else 0.0,
            se if se > 0.0 else 0.0,
            it,
            t1 - t0,
            st,
        )

    @property
    def solution(self) -> NDArray[np.float64]:
        """The last sparse solution ``z`` (a view; valid after a successful `solve`)."""
        return self._z
