"""The active-set backend: the condensed landing QP solved by `controller.active_set`.

The same problem as `controller.qp_daqp.DAQPBackend` (the condensed ``H``, rows and vectors
of `controller.qp_condensed.CondensedVectors`), solved by the compiled dual active-set
method of `controller.active_set`, in one workspace held for the whole landing.
"""

from __future__ import annotations

import math
import time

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
from controller.qp import LandingQP, QPResult, QPStatus, check_iteration_limit
from controller.qp_condensed import CondensedVectors
from ship_model.errors import require_range

__all__ = ["PRIMAL_TOL", "ActiveSetBackend"]

#: The solver's primal tolerance (a row's violation, divided by its length in the solver's
#: coordinates, that adds it). Measured on every QP of the four bundled closed loops at
#: N = 50 (DAQP driving, both solving each QP): at 1e-9 (and 1e-11) the plan is within
#: 2.1e-14 m/s of DAQP's at ``primal_tol`` 1e-12, the exact optimum; at DAQP's 1e-7
#: (``solver.daqp_primal_tol``) both stop, on some post-contact QPs, with a row violated
#: below the tolerance, DAQP up to 5.9e-7 m/s and this solver up to 1.3e-7 m/s from it.
PRIMAL_TOL = 1e-9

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
        it = sv.iterations
        if flag == EXIT_INFEASIBLE and 0 < it < self._limit:  # the hot start's fault? cold
            # (found by the iterations: crossed bounds are seen before any, whatever the start)
            sv.reset()
            sv.set_iteration_limit(self._limit - it)
            flag = sv.solve(self._f, self._bu, self._bl)
            sv.set_iteration_limit(self._limit)
            it += sv.iterations
        t1 = time.perf_counter()
        if flag == EXIT_OPTIMAL:
            status = QPStatus.SOLVED if t1 - t0 <= self._time_limit_s else QPStatus.TIMEOUT
        elif flag == EXIT_ITERLIMIT:
            status = QPStatus.TIMEOUT
        else:
            status = QPStatus.FAILED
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
