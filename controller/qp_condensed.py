"""The condensed landing QP's data and per-step vectors, shared by the dense backends.

`CondensedVectors` holds what `controller.qp_daqp.DAQPBackend` and
`controller.qp_active_set.ActiveSetBackend` solve: the condensed ``H`` and general rows of
`controller.qp.LandingQP` (with move blocking, ``u = T v``), and one buffer ``[f; bu; bl; ...]``
that a step fills with one matrix-vector product (`controller.kernels.condensed_vectors`);
the solvers read its slices ``_f``, ``_bu`` and ``_bl`` (simple bounds first, DAQP's layout).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from controller.config import MPCConfig
from controller.kernels import condensed_vectors
from controller.prediction import NX
from controller.qp import INF, LandingQP, check_acceleration_scale, move_blocks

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
        G, self._g0 = qp.condensed_gain()
        Gk = qp.condensed_known_gain()
        H, A = qp.H, qp.Ag
        if self._blocked:
            # f -> T' f; the simple bounds of u: those of each block's first step (the same
            # for every step of a block: only the first step's differ, and it is a block of
            # its own); the general rows keep their order (zero rows inside a block stay)
            T = self._T
            n0, m0 = qp.nc, qp.nc + ng
            sel = np.concatenate(
                [
                    n0 + self._first, [n0 + N, n0 + N + 1], np.arange(n0 + qp.nc, n0 + m0),
                    n0 + m0 + self._first, [n0 + m0 + N, n0 + m0 + N + 1],
                    np.arange(n0 + m0 + qp.nc, n0 + 2 * m0), [n0 + 2 * m0, n0 + 2 * m0 + 1],
                ]
            )  # fmt: skip
            G = np.vstack([T.T @ G[:n0], G[sel]])
            Gk = np.vstack([T.T @ Gk[:n0], Gk[sel]])
            self._g0 = np.concatenate([T.T @ self._g0[:n0], self._g0[sel]])
            H = T.T @ H @ T
            A = A @ T
        self._GT = np.ascontiguousarray(G.T)  # x0 @ G' is the faster gemv
        # the known inputs' gain on its nonzero rows alone (no simple bound, speed or jerk row
        # depends on them)
        self._k_rows = np.flatnonzero(np.any(Gk != 0.0, axis=1))
        self._GkT = np.ascontiguousarray(Gk[self._k_rows].T)
        self._v = np.zeros(self._g0.shape[0])
        self._vk = np.zeros(self._k_rows.shape[0])
        self._f = self._v[:nc]
        self._bu = self._v[nc : 2 * nc + ng]
        self._bl = self._v[2 * nc + ng : 3 * nc + 2 * ng]
        self._i_hi = 3 * nc + 2 * ng
        self._i_ub0 = nc
        self._i_lb0 = 2 * nc + ng
        self._nc = nc
        self._H = np.array(0.5 * (H + H.T), order="C")  # (DAQP wants writable buffers)
        self._A = np.array(A, order="C")
        self._scale_acceleration()

    def set_acceleration_scale(self, scale: float) -> None:
        """Scale the plan's acceleration bounds by ``scale`` in (0, 1] (a drive that
        under-achieves its acceleration; vectors only, kept through `update_matrices`)."""
        self.acceleration_scale = check_acceleration_scale(scale)
        self._scale_acceleration()

    def _scale_acceleration(self) -> None:
        qp, nu, c = self.qp, self._nu, self.acceleration_scale
        nc, ng = self._nc, qp.Ag.shape[0]
        first = self._first
        self._g0[nc : nc + nu] = qp.ub0[first] * c
        self._g0[2 * nc + ng : 2 * nc + ng + nu] = qp.lb0[first] * c
        self._ub_first = float(qp.ub0[0]) * c
        self._lb_first = float(qp.lb0[0]) * c

    def _fill(
        self,
        x0: NDArray[np.float64],
        free_from: int | None = None,
        known: NDArray[np.float64] | None = None,
    ) -> None:
        v = self._v
        condensed_vectors(
            x0, self._GT, self._g0, v, self._i_hi, self._i_ub0, self._i_lb0,
            self._ub_first, self._lb_first,
        )  # fmt: skip
        if known is not None:  # (zero gains on the simple bounds and the jerk window)
            np.dot(known, self._GkT, out=self._vk)
            v[self._k_rows] += self._vk
        qp = self.qp
        if free_from is not None and free_from < qp.N:
            gap, env, cap = qp.relaxed_rows(free_from)
            # sparse row r >= r_gap is condensed general row 2N - 1 + (r - r_gap)
            o = 2 * qp.N - 1 - qp.r_gap
            o_u = self._i_ub0 + self._nc + o
            o_l = self._i_lb0 + self._nc + o
            v[gap.start + o_l : gap.stop + o_l] = -INF
            for sl in env:
                v[sl.start + o_u : sl.stop + o_u] = INF
            cg = slice(cap.start + o, cap.stop + o)
            v[cap.start + o_u : cap.stop + o_u] = qp.cap_speed_m_s + qp.Gg[cg] @ x0
            if known is not None:
                v[cap.start + o_u : cap.stop + o_u] += qp.Gk[cg] @ known

    @property
    def solution(self) -> NDArray[np.float64]:
        """The last condensed solution ``w = [u, sg, se]`` (a view)."""
        return self._w
