"""The active-set backend: the condensed landing QP solved by `controller.active_set`.

The same problem as `controller.qp_daqp.DAQPBackend` (the condensed ``H``, rows and vectors
of `controller.qp_condensed.CondensedVectors`), solved by the compiled dual active-set
method of `controller.active_set`, in one workspace held for the whole landing.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controller.active_set import (
    EXIT_INFEASIBLE,
    EXIT_ITERLIMIT,
    EXIT_OPTIMAL,
    ActiveSetQP,
    Snapshot,
)
from controller.config import MPCConfig
from controller.plan_kernels import active_set_plan, plan_from_solution
from controller.qp import LandingQP, PlanSolve, QPResult, QPStatus, check_iteration_limit, unsolved
from controller.qp_condensed import NO_KNOWN, CondensedVectors
from ship_model.errors import require_range

__all__ = ["PRIMAL_TOL", "ActiveSetBackend"]

#: The solver's primal tolerance (a row's violation, divided by its length in the solver's
#: coordinates, that adds it). Measured on every QP of the four bundled closed loops at
#: N = 50 (DAQP driving, both solving each QP): at 1e-9 (and 1e-11) the plan is within
#: 2.1e-14 m/s of DAQP's at ``primal_tol`` 1e-12, the exact optimum; at DAQP's 1e-7
#: (``solver.daqp_primal_tol``) both stop, on some post-contact QPs, with a row violated
#: below the tolerance, DAQP up to 5.9e-7 m/s and this solver up to 1.3e-7 m/s from it.
PRIMAL_TOL = 1e-9

_perf_counter = time.perf_counter

#: The representative solve's iteration budget (no time limit: the start it leaves depends
#: on the QP alone).
_REPRESENTATIVE_ITERATIONS = 100_000


class ActiveSetBackend(CondensedVectors):
    """The condensed QP on the compiled dual active-set solver, hot-started.

    A step fills the vectors (one matrix-vector product, as for DAQP) and solves from the
    previous solve's working set, its factor and multipliers, which the workspace keeps:
    the rows and ``H`` do not change between steps, so neither does the factor. Each
    iteration looks for the most violated of all rows, computing only those that a bound
    on the distance to the last full evaluation cannot clear (`controller.active_set`,
    controller/README.md §2, "The active-set backend").

    The first solve after construction or `reset` starts from the working set, factor and
    reference values of a *representative* solve made once, cold, at construction: the
    container at rest twice the horizon's reach above the deck (`representative_state`),
    as for DAQP. A hot start whose iterations find the QP infeasible is retried cold in the
    same solve, with what is left of the iteration budget (crossed bounds are reported
    before any iteration, and the working set is kept for the next step).

    The budget is ``iteration_limit = max(10, min(solver.daqp_iter_limit, deadline_s /
    solver.daqp_iteration_time_s))`` iterations (DAQP's); reaching it gives
    `QPStatus.TIMEOUT`. The compiled loop reads no clock: a solve whose wall time exceeds
    ``time_limit_s`` is reported `QPStatus.TIMEOUT` after it returns (its result unused).

    Parameters
    ----------
    qp : LandingQP
    cfg : MPCConfig
        ``solver.daqp_move_blocks`` is the move blocking and ``solver.daqp_iter_limit``,
        ``daqp_iteration_time_s`` the iteration budget, as for DAQP; the primal tolerance is
        `PRIMAL_TOL`.
    time_limit_s : float, optional
        The wall-time limit instead of ``cfg.solve_deadline_s`` (s, > 0).
    """

    def __init__(self, qp: LandingQP, cfg: MPCConfig, time_limit_s: float | None = None) -> None:
        s = cfg.solver
        cap = int(cfg.solve_deadline_s / s.daqp_iteration_time_s)
        self.iteration_limit = max(10, min(s.daqp_iter_limit, cap))
        self._time_limit_s = (
            cfg.solve_deadline_s
            if time_limit_s is None
            else require_range("time_limit_s", time_limit_s, 0.0, None, low_inclusive=False)
        )
        super().__init__(qp, cfg)
        self._solver = ActiveSetQP(
            self._H,
            self._A,
            self._nc,
            primal_tol=PRIMAL_TOL,
            iteration_limit=self.iteration_limit,
        )
        self._limit = self.iteration_limit
        self._arrays = self._solver_arrays()
        self._start = self._representative_start()
        self.reset()

    @property
    def time_limit_s(self) -> float:
        """The wall-time limit per solve (s)."""
        return float(self._time_limit_s)

    @property
    def solver(self) -> ActiveSetQP:
        """The solver's workspace."""
        return self._solver

    def _solver_arrays(self) -> tuple[Any, ...]:
        """The solver's arrays as `active_set_plan` takes them (the same objects for the
        workspace's life, until `ActiveSetQP.set_matrices` forms new matrices)."""
        sv = self._solver
        return (sv._M, sv._R_inv, sv._L, sv._scale, sv._fw, sv._iw, sv._tol, sv.w)

    def _representative_start(self) -> Snapshot:
        """The workspace after the representative solve, cold (the empty one if it failed)."""
        sv = self._solver
        sv.reset()
        empty = sv.snapshot()
        self._fill(self.representative_state())
        sv.set_iteration_limit(_REPRESENTATIVE_ITERATIONS)
        flag = sv.solve(self._f, self._bu, self._bl)
        sv.set_iteration_limit(self._limit)
        return sv.snapshot() if flag == EXIT_OPTIMAL else empty

    def reset(self) -> None:
        """The next solve starts from the representative solve's working set (not for the
        hot path); the configured iteration limit is restored."""
        self.set_iteration_limit(None)
        self._solver.restore(self._start)

    def set_iteration_limit(self, iterations: int | None) -> None:
        """Cut the iteration limit to ``iterations`` (an integer in [1, 100000]) from the next
        solve on; None restores the configured `iteration_limit` (so does `reset`)."""
        limit = self.iteration_limit if iterations is None else check_iteration_limit(iterations)
        self._limit = limit
        self._solver.set_iteration_limit(limit)

    def update_matrices(self) -> None:
        """Push the new condensed ``H`` and rows after `LandingQP.set_model`: the working set
        and the representative start are kept, re-factorised (each row that no longer stays
        independent of those before it left out)."""
        H_old, A_old = self._H, self._A
        self._load()
        if np.array_equal(H_old, self._H) and np.array_equal(A_old, self._A):
            return  # only the vector maps changed (a new operating point)
        sv = self._solver
        sv.set_matrices(self._H, self._A)
        self._arrays = self._solver_arrays()
        now = sv.snapshot()
        sv.restore(self._start)  # (re-factorised on the new matrices)
        self._start = sv.snapshot()
        sv.restore(now)

    def solve(
        self,
        x0: NDArray[np.float64],
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> QPResult:
        """Solve for the initial state ``x0`` (shape (7,)); ``free_from`` and ``known`` as for
        DAQP."""
        sv = self._solver
        self._fill(x0, free_from, known)
        t0 = time.perf_counter()
        flag = sv.solve(self._f, self._bu, self._bl)
        flag, it = self._cold_retry(flag)
        t1 = time.perf_counter()
        status = self._status(flag, t1 - t0)
        N = self._nu
        w = sv.w
        if status is QPStatus.SOLVED and not math.isfinite(
            float(w[0]) + float(w[N]) + float(w[N + 1])
        ):
            status = QPStatus.FAILED
        if status is not QPStatus.SOLVED:
            return QPResult(status, np.zeros(self.qp.N), 0.0, 0.0, it, t1 - t0, int(flag))
        w = self._T @ w if self._blocked else w.copy()  # a fresh array
        self._w = w
        sg = float(w[-2])
        se = float(w[-1])
        return QPResult(
            status,
            w[: self.qp.N],
            sg if sg > 0.0 else 0.0,
            se if se > 0.0 else 0.0,
            it,
            t1 - t0,
            int(flag),
        )

    def solve_plan(
        self,
        x0: NDArray[np.float64],
        heel_rad: float,
        roll_rate_rad_s: float,
        disturbance_rad: float,
        height_m: float,
        speed_m_s: float,
        speed_ref_m_s: float,
        change_m_s: float,
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> PlanSolve:
        """`solve` for the initial state of these seven entries (written into ``x0``, shape
        (7,)), with the plan's outputs: the vectors, the solve and the outputs in one compiled
        call (`controller.plan_kernels.active_set_plan`).

        The solve time is that call's wall time: the solver's, and the vectors' and outputs'
        arithmetic around it (about 1.5 µs at N = 50; controller/README.md §5).
        """
        kn = NO_KNOWN if known is None else known
        out = np.empty(self._n_out)
        M, R_inv, L, scale, fw, iw, tol, w = self._arrays
        t0 = _perf_counter()
        flag, ok, sg, se, k, v = active_set_plan(
            heel_rad, roll_rate_rad_s, disturbance_rad, height_m, speed_m_s, speed_ref_m_s,
            change_m_s, self._n_steps if free_from is None else free_from, kn, x0, self._maps,
            self._lay, self._v, out, M, R_inv, L, scale, fw, iw, tol, w,
        )  # fmt: skip
        t1 = _perf_counter()
        if flag == EXIT_OPTIMAL:
            it = self._solver.iterations
        else:
            flag, it = self._cold_retry(flag)
            t1 = _perf_counter()
            if flag == EXIT_OPTIMAL:
                ok, sg, se, k, v = plan_from_solution(w, x0, kn, self._maps, self._lay, out)
        wall_s = t1 - t0
        if ok and wall_s <= self._time_limit_s:  # (ok: optimal, and a finite plan)
            return self._planned(out, sg, se, k, v, it, wall_s, flag)
        status = self._status(flag, wall_s)
        return unsolved(
            QPStatus.FAILED if status is QPStatus.SOLVED else status, self._n_steps, it,
            wall_s, int(flag),
        )  # fmt: skip

    def _cold_retry(self, flag: int) -> tuple[int, int]:
        """After a solve with exit ``flag``: the exit flag and the iterations, with a cold
        retry when the hot start's iterations found the QP infeasible (crossed bounds are seen
        before any iteration, whatever the start)."""
        sv = self._solver
        it = sv.iterations
        if flag == EXIT_INFEASIBLE and 0 < it < self._limit:  # the hot start's fault? cold
            sv.reset()
            sv.set_iteration_limit(self._limit - it)
            flag = sv.solve(self._f, self._bu, self._bl)
            sv.set_iteration_limit(self._limit)
            it += sv.iterations
        return flag, it

    def _status(self, flag: int, wall_s: float) -> QPStatus:
        """The status of a solve's exit flag and wall time."""
        if flag == EXIT_OPTIMAL:
            return QPStatus.SOLVED if wall_s <= self._time_limit_s else QPStatus.TIMEOUT
        if flag == EXIT_ITERLIMIT:
            return QPStatus.TIMEOUT
        return QPStatus.FAILED
