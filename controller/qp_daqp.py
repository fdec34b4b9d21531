"""The DAQP backend: the condensed landing QP (`controller.qp`), hot-started in its workspace."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controller.config import MPCConfig
from controller.kernels import relaxation_holds
from controller.plan_kernels import plan_vectors
from controller.prediction import NX
from controller.qp import (
    LandingQP,
    PlanSolve,
    QPResult,
    QPStatus,
    check_iteration_limit,
)
from controller.qp_condensed import NO_KNOWN, CondensedVectors
from ship_model.errors import SolverError, require_range

__all__ = ["DAQPBackend"]

#: DAQP exit flags (daqp's constants.h).
_DAQP_OPTIMAL, _DAQP_SOFT_OPTIMAL = 1, 2
_DAQP_ITERLIMIT, _DAQP_TIMELIMIT = -4, -7
#: DAQP's constraint flags (constants.h): in the working set, at its lower bound.
_DAQP_ACTIVE, _DAQP_LOWER = 1, 2
#: A bound within this of the representative solution is in its working set (m/s, m).
_ACTIVE_TOL = 1e-9
#: The representative solve's budget: iterations only (no time limit, so the working set does
#: not depend on the machine's load; 1e6 s is never reached).
_REPRESENTATIVE_SETTINGS = {"iter_limit": 100_000, "time_limit": 1e6}


class DAQPBackend(CondensedVectors):
    """DAQP on the condensed form, hot-started from its workspace.

    The condensed ``H`` and constraint rows are formed at (re)linearisation; a step forms only
    ``f`` and the bounds (one matrix-vector product with ``x0`` into a buffer whose slices DAQP
    reads). DAQP's Python ``Model`` keeps its workspace between solves: after
    ``update(f=, bupper=, blower=)`` the next ``solve`` starts from the previous solve's working
    set (the active constraints), which is the hot start. The working set cannot be shifted
    by one step through the Python API without passing ``sense`` flags, which would restart
    the factorisation; the unshifted set is used.

    The first solve after construction or `reset` has no previous solve. It
    starts from the working set of a *representative* solve, made once at construction: the
    container at rest (roll, speeds and change 0) twice the horizon's reach at the speed limit
    above the deck (`representative_state`), solved cold. Far from the deck a plan is a
    jerk-limited ramp to the acceleration bound, a hold, a ramp to the speed bound, a hold and
    the terminal cost's tail; its active rows are those of any start far from the deck up to
    the ramps' lengths, so DAQP needs a few iterations instead of the cold start's hundreds
    (paper scenario, N = 100: 3 instead of 380). The representative solve depends only on the
    QP, so a fresh controller fed the same measurements plans the same. A working set DAQP
    rejects (an exit flag other than a timeout) is retried cold in the same solve.

    **Two workspaces: the far rows, then all rows.** Every solve's cost in DAQP grows with
    the general rows: each update forms their right-hand sides and each iteration their
    products with the iterate. Far from the deck only the speed and jerk rows (``2N - 1`` of
    the ``(5 + S)N - 1``; N = 50 with ``S + 1 = 7`` envelope segments: 99 of 549) can be
    active, so a second workspace holds those rows alone (they lead `LandingQP.Ag`: its
    bounds are leading slices of the same buffers, no copy). Each solve there is followed by
    the check of the rows it left out (gap floor, envelope, contact cap) at its solution
    (`controller.kernels.relaxation_holds`): if they hold, the solution is feasible for the
    full QP and optimal for a relaxation of it, so it is the full QP's optimum (unique: ``H``
    is positive definite). The first solve whose check fails, or with a relaxation
    (``free_from`` within the horizon), hands over to the full workspace for the rest of the
    landing (until `reset`), which starts from the far solve's working set. The plans are
    the full QP's to DAQP's accuracy, not bit for bit; the hand-over step reports the
    iterations of both solves, which share one budget (the full solve gets the iterations and
    the time the far one left) (controller/README.md §2, "Two workspaces").

    ``deadline_s`` is DAQP's ``time_limit`` and caps its iterations
    (``solver.daqp_iteration_time_s`` per iteration, a deterministic bound); hitting either
    gives `QPStatus.TIMEOUT` (a dual active-set iterate is not primal feasible: never used).

    Parameters
    ----------
    qp : LandingQP
    cfg : MPCConfig
    time_limit_s : float, optional
        DAQP's ``time_limit`` instead of ``cfg.solve_deadline_s`` (s, > 0); the iteration cap
        stays the deadline's. For runs whose result must not depend on the machine's load
        (recorded replays, reference solves): the iteration cap is then the only budget.
    """

    def __init__(self, qp: LandingQP, cfg: MPCConfig, time_limit_s: float | None = None) -> None:
        import daqp

        self._daqp = daqp
        s = cfg.solver
        cap = int(cfg.solve_deadline_s / s.daqp_iteration_time_s)
        self.iteration_limit = max(10, min(s.daqp_iter_limit, cap))
        self._settings = {
            "iter_limit": self.iteration_limit,
            "primal_tol": s.daqp_primal_tol,
            "time_limit": cfg.solve_deadline_s
            if time_limit_s is None
            else require_range("time_limit_s", time_limit_s, 0.0, None, low_inclusive=False),
        }
        super().__init__(qp, cfg)
        self._start_sense: NDArray[np.int32] | None = None
        self._far_start_sense: NDArray[np.int32] | None = None
        self._setup()
        self._start_sense = self._representative_sense(self._model, self._bu.shape[0])
        self._far_start_sense = self._representative_sense(self._far_model, self._m_far)
        self._setup()

    def _representative_sense(self, model: Any, m: int) -> NDArray[np.int32] | None:
        """DAQP's flags of the representative solution's active bounds in ``model`` (its
        first ``m`` bounds; None if it failed)."""
        x0 = self.representative_state()
        self._fill(x0)
        model.settings = {**self._settings, **_REPRESENTATIVE_SETTINGS}
        model.update(f=self._f, bupper=self._bu[:m], blower=self._bl[:m])
        w, _fval, flag, _info = model.solve()
        model.settings = self._settings
        if flag != _DAQP_OPTIMAL:
            return None
        values = np.concatenate([w, self._A[: m - self._nc] @ w])
        sense = np.zeros(m, dtype=np.int32)
        sense[np.abs(values - self._bu[:m]) <= _ACTIVE_TOL] = _DAQP_ACTIVE
        sense[np.abs(values - self._bl[:m]) <= _ACTIVE_TOL] = _DAQP_ACTIVE | _DAQP_LOWER
        return sense

    def _load(self) -> None:
        super()._load()
        qp, N, nc = self.qp, self.qp.N, self._nc
        # the far workspace's rows: the speed and jerk rows, first in `LandingQP.Ag` (the
        # blocked rows keep their order)
        n_far = 2 * N - 1
        self._m_far = nc + n_far
        self._A_far = self._A[:n_far]  # (a leading block of rows: contiguous)
        # the rows it leaves out, checked after its solve (`relaxation_holds`): the gap, the
        # envelope segment by segment and the contact cap, N rows each
        n_env = qp.n_env
        self._A_gap = self._A[n_far : n_far + N]
        self._A_cap = self._A[n_far + (1 + n_env) * N :]
        self._kappa = np.array([kap for _v, kap in qp.envelope])
        m0 = self._m_far  # (bound index of the first row left out)
        bu, bl = self._bu, self._bl
        self._bl_gap, self._bu_gap = bl[m0 : m0 + N], bu[m0 : m0 + N]
        self._bu_env = bu[m0 + N : m0 + (1 + n_env) * N]
        self._bl_cap, self._bu_cap = bl[m0 + (1 + n_env) * N :], bu[m0 + (1 + n_env) * N :]

    @property
    def time_limit_s(self) -> float:
        """The solver's wall-time limit per solve (s)."""
        return float(self._settings["time_limit"])

    def set_iteration_limit(self, iterations: int | None) -> None:
        """Cut DAQP's ``iter_limit`` to ``iterations`` (an integer in [1, 100000]) from the
        next solve on; None restores the configured `iteration_limit` (so does `reset`).
        A solve that reaches the limit reports `QPStatus.TIMEOUT`. Not for the hot path."""
        if iterations is None:
            limit = int(self._settings["iter_limit"])
        else:
            limit = check_iteration_limit(iterations)
        self._budget = {"iter_limit": limit, "time_limit": self._settings["time_limit"]}
        self._model.settings = self._budget
        self._far_model.settings = self._budget

    def _setup(self) -> None:
        self._fill(np.zeros(NX))
        #: a solve's budget: DAQP's iteration and time limits (`set_iteration_limit`)
        self._budget = {
            "iter_limit": int(self._settings["iter_limit"]),
            "time_limit": self._settings["time_limit"],
        }
        self._model = self._new_model(self._A, self._bu.shape[0])
        self._far_model = self._new_model(self._A_far, self._m_far)
        self._far = True  # solve in the far workspace (until a check fails or `reset`)
        self._far_cold = True  # its next solve starts from `_far_start_sense`
        #: the working set the full workspace's next solve starts from (None: hot)
        self._full_from = self._start_sense
        self._far_lam: NDArray[np.float64] | None = None  # the last far solve's multipliers

    def _new_model(self, A: NDArray[np.float64], m: int) -> Any:
        """A DAQP workspace on ``H``, the rows ``A`` and the first ``m`` bounds."""
        model = self._daqp.Model()
        sense = np.zeros(m, dtype=np.int32)
        flag, _ = model.setup(self._H, self._f, A, self._bu[:m], self._bl[:m], sense)
        if flag < 0:
            raise SolverError(f"DAQP setup failed with exit flag {flag}")
        model.settings = {**self._settings, **self._budget}
        return model

    def reset(self) -> None:
        """Fresh workspaces: the next solve starts in the far one from its representative
        working set, not from the previous solve's (not for the hot path)."""
        self._setup()

    def update_matrices(self) -> None:
        """Push the new condensed ``H``, rows and vector maps after `LandingQP.set_model`."""
        H_old, A_old = self._H, self._A
        self._load()
        if np.array_equal(H_old, self._H) and np.array_equal(A_old, self._A):
            return  # only the vector maps changed (a new operating point)
        self._model.update(H=self._H, A=self._A)
        self._far_model.update(H=self._H, A=self._A_far)

    def solve(
        self,
        x0: NDArray[np.float64],
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> QPResult:
        """Solve for the initial state ``x0`` (shape (7,)); ``free_from`` and ``known`` (the
        known inputs, shape (`LandingQP.nk`,)) as for OSQP."""
        N = self._nu
        self._fill(x0, free_from, known)
        w, flag, it, solve_s = self._solve_filled(free_from)
        status = self._status(flag)
        if status is QPStatus.SOLVED:
            # the values used at once (later uses of the plan pass the controller's guard)
            chk = float(w[0]) + float(w[N]) + float(w[N + 1])
            if not math.isfinite(chk):
                status = QPStatus.FAILED
        if status is not QPStatus.SOLVED:
            return QPResult(status, np.zeros(self.qp.N), 0.0, 0.0, it, solve_s, int(flag))
        if self._blocked:
            w = self._T @ w  # the plan's inputs, step by step
        self._w = w  # a fresh array
        sg = float(w[-2])
        se = float(w[-1])
        return QPResult(
            status,
            w[: self.qp.N],  # a view of that fresh array: nobody else writes it
            sg if sg > 0.0 else 0.0,
            se if se > 0.0 else 0.0,
            it,
            solve_s,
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
        (7,)), with the plan's outputs: the vectors in one compiled call
        (`controller.plan_kernels.plan_vectors`), DAQP's solve, the plan and its outputs in
        another (`plan_from_solution`)."""
        kn = NO_KNOWN if known is None else known
        plan_vectors(
            heel_rad, roll_rate_rad_s, disturbance_rad, height_m, speed_m_s, speed_ref_m_s,
            change_m_s, self.qp.N if free_from is None else free_from, kn, x0, self._maps,
            self._lay, self._v,
        )  # fmt: skip
        w, flag, it, solve_s = self._solve_filled(free_from)
        return self._plan(w, x0, kn, self._status(flag), it, solve_s, int(flag))

    @staticmethod
    def _status(flag: int) -> QPStatus:
        """The status of DAQP's exit flag."""
        if flag == _DAQP_OPTIMAL or flag == _DAQP_SOFT_OPTIMAL:
            return QPStatus.SOLVED
        if flag == _DAQP_ITERLIMIT or flag == _DAQP_TIMELIMIT:
            return QPStatus.TIMEOUT
        return QPStatus.FAILED

    def _solve_filled(self, free_from: int | None) -> tuple[NDArray[np.float64], int, int, float]:
        """Solve on the vectors formed: the solution, DAQP's exit flag, the iterations and the
        solve's wall time (s)."""
        t0 = time.perf_counter()
        w: NDArray[np.float64] = self._f  # (no solution unless a solve gives one)
        it, flag = 0, 0
        if self._far:
            if free_from is None or free_from >= self.qp.N:
                w, flag, it = self._solve_far()
            else:
                self._hand_over()
        # (a far solve out of budget is the step's result: the full one would not do better)
        if not self._far and flag != _DAQP_ITERLIMIT and flag != _DAQP_TIMELIMIT:
            if it == 0:
                w, flag, it_full = self._solve_full()
            else:  # the hand-over step: the full solve gets what the far one left of the budget
                budget = self._budget
                self._model.settings = {
                    "iter_limit": max(1, int(budget["iter_limit"]) - it),
                    "time_limit": max(1e-9, budget["time_limit"] - (time.perf_counter() - t0)),
                }
                try:
                    w, flag, it_full = self._solve_full()
                finally:
                    self._model.settings = budget
            it += it_full
        return w, flag, it, time.perf_counter() - t0

    def _solve_far(self) -> tuple[NDArray[np.float64], int, int]:
        """Solve in the far workspace and check the rows it leaves out. Returns the solution,
        DAQP's exit flag and the iterations; a failed solve or check hands over to the full
        workspace (`_hand_over`), which then solves the same step."""
        sense = self._far_start_sense if self._far_cold else None
        self._far_cold = False
        w, flag, it, lam = self._solve_in(far=True, sense=sense)
        if flag in (_DAQP_OPTIMAL, _DAQP_SOFT_OPTIMAL, _DAQP_ITERLIMIT, _DAQP_TIMELIMIT):
            self._far_lam = lam
        if (flag == _DAQP_OPTIMAL or flag == _DAQP_SOFT_OPTIMAL) and relaxation_holds(
            w, self._A_gap, self._A_cap, self._kappa, self._bl_gap, self._bu_gap, self._bu_env,
            self._bl_cap, self._bu_cap, self._nu,
        ):  # fmt: skip
            return w, flag, it
        self._hand_over()
        return w, flag, it

    def _hand_over(self) -> None:
        """Leave the far workspace: the full one's next solve starts from the last far
        solve's working set (its multipliers' signs: DAQP's upper and lower bounds), or
        from the representative one if there was none."""
        self._far = False
        lam = self._far_lam
        if lam is None:
            return  # (`_full_from` is still the representative working set)
        m = self._m_far
        sense = np.zeros(self._bu.shape[0], dtype=np.int32)
        sense[:m][lam > 0.0] = _DAQP_ACTIVE
        sense[:m][lam < 0.0] = _DAQP_ACTIVE | _DAQP_LOWER
        self._full_from = sense

    def _solve_full(self) -> tuple[NDArray[np.float64], int, int]:
        """Solve in the full workspace: from `_full_from` once after the hand-over (or after
        construction or `reset`), hot from its previous solve after that."""
        sense, self._full_from = self._full_from, None
        w, flag, it, _lam = self._solve_in(far=False, sense=sense)
        return w, flag, it

    def _solve_in(
        self, *, far: bool, sense: NDArray[np.int32] | None
    ) -> tuple[NDArray[np.float64], int, int, NDArray[np.float64]]:
        """Solve in the far or the full workspace, hot, or from the working set ``sense``;
        cold (a fresh workspace) if DAQP rejects that. Returns the solution, DAQP's exit
        flag, the iterations of both attempts and the multipliers."""
        m = self._m_far if far else self._bu.shape[0]
        model = self._far_model if far else self._model
        if sense is None:
            model.update(f=self._f, bupper=self._bu[:m], blower=self._bl[:m])
        else:
            model.update(f=self._f, bupper=self._bu[:m], blower=self._bl[:m], sense=sense.copy())
        w, _fval, flag, info = model.solve()
        it = int(info["iterations"])
        if sense is None or flag in (
            _DAQP_OPTIMAL, _DAQP_SOFT_OPTIMAL, _DAQP_ITERLIMIT, _DAQP_TIMELIMIT
        ):  # fmt: skip
            return w, int(flag), it, info["lam"]
        model = self._new_model(self._A_far if far else self._A, m)
        if far:
            self._far_model = model
        else:
            self._model = model
        model.update(f=self._f, bupper=self._bu[:m], blower=self._bl[:m])
        w, _fval, flag, info = model.solve()
        return w, int(flag), it + int(info["iterations"]), info["lam"]
