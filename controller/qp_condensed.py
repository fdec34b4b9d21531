"""The condensed landing QP's data and per-step vectors, shared by the dense backends.

`CondensedVectors` holds what `controller.qp_daqp.DAQPBackend` and
`controller.qp_active_set.ActiveSetBackend` solve: the condensed ``H`` and general rows of
`controller.qp.LandingQP` (with move blocking, ``u = T v``), and the maps of the compiled
kernels (`controller.plan_kernels.pack_plan_maps`): a step forms the vectors into one buffer
``[f; bu; bl; ...]`` (`plan_vectors`; the solvers read its slices ``_f``, ``_bu`` and ``_bl``,
simple bounds first, DAQP's layout) and, from the solution, the plan and its outputs in one
fresh array (`plan_from_solution`): ``solve_plan`` returns it as a `controller.qp.PlanSolve`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from controller.config import MPCConfig
from controller.measurement import new_tuple
from controller.plan_kernels import pack_plan_maps, plan_from_solution, plan_vectors
from controller.prediction import NX
from controller.qp import (
    INF,
    LandingQP,
    PlanSolve,
    QPResult,
    QPStatus,
    check_acceleration_scale,
    move_blocks,
    unsolved,
)

#: The kernels' stand-in for no known inputs.
NO_KNOWN = np.zeros(0)
_SOLVED = QPStatus.SOLVED

__all__ = ["CondensedVectors"]


class CondensedVectors:
    """The condensed QP's matrices and its vectors' buffer (see the module docstring).

    Parameters
    ----------
    qp : LandingQP
    cfg : MPCConfig
        ``solver.daqp_move_blocks`` (0: none) sets the blocks.
    """

    def __init__(self, qp: LandingQP, cfg: MPCConfig) -> None:
        self.qp = qp
        self._n_steps = qp.N
        self._w = np.zeros(qp.nc)
        self.acceleration_scale = 1.0
        N, nb = qp.N, cfg.solver.daqp_move_blocks
        #: block lengths of the plan's inputs (all ones without move blocking)
        self.blocks = move_blocks(N, nb) if nb else np.ones(N, dtype=np.int64)
        self._blocked = bool(nb) and self.blocks.shape[0] < N
        self._nu = int(self.blocks.shape[0])  # input variables of the condensed QP
        self._first = np.concatenate([[0], np.cumsum(self.blocks)[:-1]])  # first step of each
        # T: the condensed variables [u; sg; se] from the blocked ones [v; sg; se]
        T = np.zeros((qp.nc, self._nu + 2))
        T[np.arange(N), np.repeat(np.arange(self._nu), self.blocks)] = 1.0
        T[N, self._nu] = T[N + 1, self._nu + 1] = 1.0
        self._T = T
        self._load()

    def representative_state(self) -> NDArray[np.float64]:
        """The initial state of the representative solve (shape (7,)): at rest, twice the
        distance the speed limit covers over the horizon above the deck (m)."""
        qp, lim = self.qp, self.qp.limits
        reach_m = max(abs(lim.speed_min_m_s), abs(lim.speed_max_m_s)) * qp.N * qp.model.dt_s
        x0 = np.zeros(NX)
        x0[3] = 2.0 * reach_m + 1.0
        return x0

    def _load(self) -> None:
        qp = self.qp
        N, nu = qp.N, self._nu
        nc, ng = nu + 2, qp.Ag.shape[0]
        F, f0, Fk = qp.F, qp.f0, qp.Fk
        H, A = qp.H, qp.Ag
        # the simple bounds of u: those of each block's first step (the same for every step of
        # a block: only the first step's differ, and it is a block of its own)
        keep = np.concatenate([self._first, [N, N + 1]])
        if self._blocked:
            # f -> T' f; the general rows keep their order (zero rows inside a block stay)
            T = self._T
            F, f0, Fk = T.T @ F, T.T @ f0, T.T @ Fk
            H = T.T @ H @ T
            A = A @ T
        self._ub0, self._lb0 = qp.ub0[keep], qp.lb0[keep]
        self._FT = np.ascontiguousarray(F.T)  # (the kernels' products run along the rows)
        self._f0 = np.ascontiguousarray(f0)
        self._FkT = np.ascontiguousarray(Fk.T)
        self._v = np.zeros(3 * nc + 3 * ng)  # [f; ub; ug; lb; lg; scratch] (`plan_vectors`)
        self._f = self._v[:nc]
        self._bu = self._v[nc : 2 * nc + ng]
        self._bl = self._v[2 * nc + ng : 3 * nc + 2 * ng]
        self._nc = nc
        self._x0 = np.zeros(NX)  # the initial state of the last vectors formed
        self._n_out = N + 2 + 3 * (N + 1)  # [du; sg; se; outputs] (`plan_from_solution`)
        self._H = np.array(0.5 * (H + H.T), order="C")  # (DAQP wants writable buffers)
        self._A = np.array(A, order="C")
        self._scale_acceleration()

    def set_acceleration_scale(self, scale: float) -> None:
        """Scale the plan's acceleration bounds by ``scale`` in (0, 1] (a drive that
        under-achieves its acceleration; vectors only, kept through `update_matrices`)."""
        self.acceleration_scale = check_acceleration_scale(scale)
        self._scale_acceleration()

    def _scale_acceleration(self) -> None:
        """The kernels' maps with the acceleration bounds scaled (`pack_plan_maps`)."""
        qp, nu, c = self.qp, self._nu, self.acceleration_scale
        ub0, lb0 = self._ub0.copy(), self._lb0.copy()
        ub0[:nu] *= c
        lb0[:nu] *= c
        ddu = min(INF, max(-INF, float(qp.limits.ddu_max_m_s)))
        self._maps, self._lay = pack_plan_maps(
            FT=self._FT, f0=self._f0, GT=np.ascontiguousarray(qp.Gg.T), ub0=ub0, lb0=lb0,
            ug0=qp.ug0, lg0=qp.lg0, FkT=self._FkT, GkT=np.ascontiguousarray(qp.Gk.T),
            YxT=np.ascontiguousarray(qp.Yx.T), YkT=np.ascontiguousarray(qp.Yk.T),
            YuT=np.ascontiguousarray(qp.Yu.T), blocks=self.blocks,
            ub_first=float(qp.ub0[0]) * c, lb_first=float(qp.lb0[0]) * c, ddu_m_s=ddu,
            cap_speed_m_s=float(qp.cap_speed_m_s), g_gap=2 * qp.N - 1, n_env=qp.n_env,
        )  # fmt: skip

    def _fill(
        self,
        x0: NDArray[np.float64],
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> None:
        """The vectors for ``x0`` (`plan_vectors`; ``free_from`` and ``known`` as for
        `controller.qp.LandingQP.condensed_vectors`)."""
        plan_vectors(
            float(x0[0]), float(x0[1]), float(x0[2]), float(x0[3]), float(x0[4]),
            float(x0[5]), float(x0[6]), self._free(free_from), self._known(known),
            self._x0, self._maps, self._lay, self._v,
        )  # fmt: skip

    def _free(self, free_from: int | None) -> int:
        """``free_from`` as the kernels take it (N: none)."""
        return self.qp.N if free_from is None else int(free_from)

    @staticmethod
    def _known(known: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """``known`` as the kernels take it (empty: none)."""
        return NO_KNOWN if known is None else np.ascontiguousarray(known, dtype=np.float64)

    def _plan(
        self,
        w: NDArray[np.float64],
        x0: NDArray[np.float64],
        known: NDArray[np.float64],
        status: QPStatus,
        iterations: int,
        solve_time_s: float,
        raw_status: int,
    ) -> PlanSolve:
        """The plan of the condensed solution ``w`` (`plan_from_solution`) from the initial state
        ``x0``, as a `PlanSolve` (nothing but the status when not solved)."""
        if status is QPStatus.SOLVED:
            out = np.empty(self._n_out)
            ok, sg, se, k, v = plan_from_solution(w, x0, known, self._maps, self._lay, out)
            if ok:
                return self._planned(out, sg, se, k, v, iterations, solve_time_s, raw_status)
            status = QPStatus.FAILED
        return unsolved(status, self.qp.N, iterations, solve_time_s, raw_status)

    def _planned(
        self,
        out: NDArray[np.float64],
        sg: float,
        se: float,
        k_contact: float,
        v_contact_m_s: float,
        iterations: int,
        solve_time_s: float,
        raw_status: int,
    ) -> PlanSolve:
        """A solved `PlanSolve` from `plan_from_solution`'s array ``out`` (a fresh one: the plan and
        the command's arrays are views of it)."""
        out.setflags(write=False)  # (and so every view of it)
        self._w = out
        res = new_tuple(
            QPResult, (_SOLVED, out[: self._n_steps], sg, se, iterations, solve_time_s, raw_status)
        )
        return new_tuple(PlanSolve, (res, out, k_contact, v_contact_m_s))

    @property
    def solution(self) -> NDArray[np.float64]:
        """The last condensed solution ``w = [u, sg, se]`` (a view)."""
        return self._w[: self._n_steps + 2]
