"""Peer solvers for the solve-time benchmark: the same landing QP in the tools a user would pick.

Every solver here takes a `controller.LandingQP` (the controller's own QP object, so the
matrices and bounds are *identical*, not re-derived) and solves it for a sequence of initial
states ``x0`` recorded from a closed-loop run. Each ``solve(x0)`` returns a `PeerResult` with the
first planned input, the whole plan where the tool exposes it, the iteration count, the
solver's own time where it reports one and a status string; the caller times the call.

Solvers (`make_peer` names):

``ours_osqp`` / ``ours_daqp`` / ``ours_active_set``
    `controller.OSQPBackend` (sparse form, shifted warm start, the controller's settings),
    `controller.DAQPBackend` (condensed form, hot-started working set) and
    `controller.ActiveSetBackend` (the same condensed form on our compiled dual active-set
    solver).
``osqp_default``
    The naive OSQP use: ``osqp.OSQP().setup(P, q, A, l, u)`` with **default settings**
    (``eps_abs = eps_rel = 1e-3``, no polishing, automatic rho interval) once, then per step
    ``update(q=, l=, u=)`` and ``solve()``; OSQP's own warm start from the previous solution is
    left on (its default), the shifted warm start of ``ours_osqp`` is not done.
``casadi_qpoases``
    ``casadi.conic(..., "qpoases")`` on the condensed matrices (``H``, ``f``, the general rows
    ``Ag`` with their bounds, the simple bounds), ``printLevel = "none"``, otherwise defaults;
    ``H`` and ``Ag`` are passed as prebuilt ``casadi.DM`` each call (the conic interface takes
    them per call). The interface keeps its qpOASES workspace between calls and hot-starts it
    (the iteration counts after the first solve are near zero); the matrices go to qpOASES
    again at every call, which costs a factorisation.
``casadi_opti_ipopt``
    ``casadi.Opti`` with the sparse form written as ``0.5 z'Pz + q(x0)'z`` subject to the
    equality rows (dynamics) and the inequality rows of ``A`` with ``x0`` a parameter, solved by
    IPOPT with default options (output off). No warm start between steps (Opti's default
    initial guess, zero), which is what a plain Opti loop does.
``do_mpc``
    ``do_mpc.controller.MPC`` on a discrete ``do_mpc.model.Model`` with the same ``A, B``, stage
    cost (``stage_cost``), DARE terminal cost (``terminal_cost``), speed, acceleration (a
    time-varying parameter: full limit at the first step, ``plan_du_fraction`` beyond), jerk,
    gap and envelope constraints (every segment of ``LandingQP.envelope``: the last one and the
    chords above it); solved with do-mpc's IPOPT (output off) and its own warm start (the
    previous solution). Its whole plan is returned (``opt_x_num['_u', k, 0]``). How it differs
    from our QP, exactly: (1) do-mpc applies its nonlinear constraints at stage ``k`` to
    ``(x_k, u_k)``; the gap and envelope rows of our QP act on ``x_{k+1}``, so they are written
    as functions of ``A x_k + B u_k`` (the same rows); (2) do-mpc's soft constraints
    (``nl_cons_single_slack``: one slack over the whole horizon per row of a constraint, so one
    for the gap and one per envelope segment, where ours has one for the whole envelope) cost
    ``rho1*eps`` only: our ``rho2*eps^2`` term is missing, which changes nothing while no slack
    is needed and lets slack be cheaper when it is (tests/benchmarks/test_peers.py: the plans
    agree to 1e-4 m/s where DAQP needs no slack); (3) do-mpc keeps the whole state (roll,
    disturbance and hoist) as variables, with ``x_0`` fixed by an equality (our QP eliminates
    the roll, which the hoist cannot move: the same problem, fewer variables), and an
    input-change penalty of zero (``set_rterm(du=0)``).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

logger = logging.getLogger(__name__)

__all__ = [
    "PEERS",
    "PeerResult",
    "PeerUnavailableError",
    "make_peer",
]

#: The QP module's stand-in for an infinite bound, and what counts as infinite here.
_BIG = 1.0e19


class PeerUnavailableError(RuntimeError):
    """A peer solver cannot be built here (package missing, import or setup failure)."""


@dataclass(frozen=True)
class PeerResult:
    """One solve by a peer.

    Attributes
    ----------
    du0_m_s : float
        First planned change of the speed reference (m/s); ``nan`` on failure.
    du_m_s : ndarray or None, shape (N,)
        The whole plan, where the tool exposes it.
    iterations : int
        The solver's iteration count (-1 if not reported).
    solver_time_s : float
        The solver's own time, where it reports one (``nan`` otherwise).
    status : str
        The solver's status, as text.
    ok : bool
        Whether the solver reports success.
    """

    du0_m_s: float
    du_m_s: NDArray[np.float64] | None
    iterations: int
    solver_time_s: float
    status: str
    ok: bool


def _inf(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Map the QP's +-1e30 stand-ins to +-inf (for tools with their own infinity)."""
    out = np.array(a, dtype=float)
    out[out >= _BIG] = np.inf
    out[out <= -_BIG] = -np.inf
    return out


def _c_flush() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no libc: nothing buffered to drop
        pass


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence the C library's writes to file descriptor 1 (qpOASES's banner) for a while."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no usable stdout: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
            _c_flush()  # C stdio buffers a pipe: flush it while it still goes to devnull
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class OursPeer:
    """One of our backends (`controller.OSQPBackend`, `DAQPBackend` or `ActiveSetBackend`) on
    the given QP."""

    def __init__(self, name: str, qp: Any, cfg: Any) -> None:
        from controller import ActiveSetBackend, DAQPBackend, OSQPBackend

        self.name = name
        cls = {"ours_osqp": OSQPBackend, "ours_active_set": ActiveSetBackend}.get(
            name, DAQPBackend
        )
        self._backend = cls(qp, cfg)

    def reset(self) -> None:
        self._backend.reset()

    def solve(self, x0: NDArray[np.float64]) -> PeerResult:
        from controller import QPStatus

        r = self._backend.solve(x0)
        ok = r.status is not QPStatus.FAILED
        return PeerResult(
            float(r.du_m_s[0]) if ok else math.nan,
            r.du_m_s,
            int(r.iterations),
            float(r.solve_time_s),
            r.status.name,
            ok,
        )


class NaiveOSQPPeer:
    """OSQP with default settings on the sparse form; vectors updated, no shifted warm start."""

    name = "osqp_default"

    def __init__(self, qp: Any, cfg: Any = None) -> None:
        import osqp

        self._osqp = osqp
        self.qp = qp
        self._q = np.zeros(qp.n)
        self._l = np.zeros(qp.m)
        self._u = np.zeros(qp.m)
        self.reset()

    def reset(self) -> None:
        qp = self.qp
        self._solver = self._osqp.OSQP()
        self._solver.setup(
            P=qp.P.copy(),
            q=qp.q0.copy(),
            A=qp.A.copy(),
            l=qp.l0.copy(),
            u=qp.u0.copy(),
            verbose=False,
        )

    def solve(self, x0: NDArray[np.float64]) -> PeerResult:
        qp = self.qp
        qp.sparse_vectors(x0, self._q, self._l, self._u)
        self._solver.update(q=self._q, l=self._l, u=self._u)
        res = self._solver.solve(raise_error=False)
        st = res.info.status_val
        ok = st in (
            self._osqp.SolverStatus.OSQP_SOLVED,
            self._osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        )
        x = res.x
        if x is None or not np.all(np.isfinite(x)):
            return PeerResult(
                math.nan, None, int(res.info.iter), math.nan, str(res.info.status), False
            )
        du = np.array(x[qp.iu0 : qp.iu0 + qp.N])
        return PeerResult(
            float(du[0]), du, int(res.info.iter), float(res.info.run_time), str(res.info.status), ok
        )


class QpoasesPeer:
    """CasADi's qpOASES conic interface on the condensed QP (dense ``H`` and rows)."""

    name = "casadi_qpoases"

    def __init__(self, qp: Any, cfg: Any = None) -> None:
        import casadi

        self._ca = casadi
        self.qp = qp
        nc, ng = qp.nc, qp.Ag.shape[0]
        self._H = casadi.DM(np.asarray(qp.H))
        self._A = casadi.DM(np.asarray(qp.Ag))
        self._f = np.zeros(nc)
        self._lb = np.zeros(nc)
        self._ub = np.zeros(nc)
        self._lg = np.zeros(ng)
        self._ug = np.zeros(ng)
        self._opts = {"printLevel": "none", "error_on_fail": False}
        self.reset()

    def reset(self) -> None:
        ca = self._ca
        with _quiet_stdout():  # qpOASES prints its banner when an instance is created
            self._solver = ca.conic(
                "landing_qp",
                "qpoases",
                {"h": self._H.sparsity(), "a": self._A.sparsity()},
                self._opts,
            )

    def solve(self, x0: NDArray[np.float64]) -> PeerResult:
        qp = self.qp
        qp.condensed_vectors(x0, self._f, self._lb, self._ub, self._lg, self._ug)
        args = {
            "h": self._H,
            "g": self._f,
            "a": self._A,
            "lbx": _inf(self._lb),
            "ubx": _inf(self._ub),
            "lba": _inf(self._lg),
            "uba": _inf(self._ug),
        }
        sol = self._solver(**args)
        st = self._solver.stats()
        w = np.asarray(sol["x"]).ravel()
        ok = bool(st.get("success", False))
        du = w[: qp.N].copy()
        return PeerResult(
            float(du[0]) if np.isfinite(du[0]) else math.nan,
            du,
            int(st.get("iter_count", -1)),
            float(st.get("t_wall_solver", st.get("t_wall_total", math.nan))),
            str(st.get("return_status", "")),
            ok,
        )


class OptiIpoptPeer:
    """CasADi Opti + IPOPT on the sparse form, ``x0`` a parameter, no warm start."""

    name = "casadi_opti_ipopt"

    def __init__(self, qp: Any, cfg: Any = None) -> None:
        import casadi

        self._ca = casadi
        self.qp = qp
        self.reset()

    @staticmethod
    def _dm(m: Any) -> Any:
        import casadi

        c = sp.csc_matrix(m)
        c.sort_indices()
        return casadi.DM(
            casadi.Sparsity(c.shape[0], c.shape[1], c.indptr.tolist(), c.indices.tolist()),
            c.data.tolist(),
        )

    def reset(self) -> None:
        ca, qp = self._ca, self.qp
        opti = ca.Opti()
        z = opti.variable(qp.n)
        p = opti.parameter(qp.nx)
        Pfull = (qp.P + sp.triu(qp.P, 1).T).tocsc()
        q = ca.DM(qp.q0) + ca.DM(qp.Qlin) @ p
        opti.minimize(0.5 * ca.bilin(self._dm(Pfull), z, z) + ca.dot(q, z))
        A = sp.csr_matrix(qp.A)
        l0, u0, Lx = np.asarray(qp.l0), np.asarray(qp.u0), np.asarray(qp.Lx)
        eq = np.flatnonzero(l0 == u0)
        lo = np.flatnonzero((l0 != u0) & (l0 > -_BIG))
        hi = np.flatnonzero((l0 != u0) & (u0 < _BIG))
        if eq.size:
            opti.subject_to(self._dm(A[eq]) @ z == ca.DM(l0[eq]) + ca.DM(Lx[eq]) @ p)
        if lo.size:
            opti.subject_to(self._dm(A[lo]) @ z >= ca.DM(l0[lo]) + ca.DM(Lx[lo]) @ p)
        if hi.size:
            opti.subject_to(self._dm(A[hi]) @ z <= ca.DM(u0[hi]) + ca.DM(Lx[hi]) @ p)
        opti.solver(
            "ipopt", {"print_time": False, "record_time": True}, {"print_level": 0, "sb": "yes"}
        )
        self._opti, self._z, self._p = opti, z, p

    def solve(self, x0: NDArray[np.float64]) -> PeerResult:
        qp, opti = self.qp, self._opti
        opti.set_value(self._p, np.asarray(x0, dtype=float))
        try:
            sol = opti.solve()
            z = np.asarray(sol.value(self._z)).ravel()
            st = sol.stats()
        except RuntimeError as exc:  # IPOPT failure raises from Opti.solve
            st = opti.stats()
            return PeerResult(
                math.nan, None, int(st.get("iter_count", -1)), math.nan, str(exc)[:80], False
            )
        du = z[qp.iu0 : qp.iu0 + qp.N].copy()
        return PeerResult(
            float(du[0]),
            du,
            int(st.get("iter_count", -1)),
            float(st.get("t_wall_total", math.nan)),
            str(st.get("return_status", "")),
            bool(st.get("success", False)),
        )


class DoMpcPeer:
    """do-mpc's MPC (IPOPT) on the same linear model, cost and constraints (module docstring)."""

    name = "do_mpc"

    def __init__(self, qp: Any, cfg: Any = None) -> None:
        with warnings.catch_warnings():  # its optional-feature warnings at import
            warnings.simplefilter("ignore")
            import do_mpc
        import casadi

        # do-mpc calls numpy functions on casadi values (casadi's FutureWarning, each step)
        warnings.filterwarnings("ignore", category=FutureWarning, module="casadi")

        self._do_mpc = do_mpc
        self._ca = casadi
        self.qp = qp
        self.reset()

    def reset(self) -> None:
        from controller.prediction import DREF, REF
        from controller.qp import stage_cost, terminal_cost

        ca, do_mpc, qp = self._ca, self._do_mpc, self.qp
        pm, cost, lim = qp.model, qp.cost, qp.limits
        Qd, Sd, R = stage_cost(pm, cost)
        Pd = terminal_cost(pm, cost)
        T = ca.DM(pm.T_dev)
        e0 = np.zeros(6)
        e0[0] = cost.gap_target_m
        model = do_mpc.model.Model("discrete", "SX")
        x = model.set_variable("_x", "x", (qp.nx, 1))
        u = model.set_variable("_u", "du", (1, 1))
        model.set_variable("_tvp", "du_lim", (1, 1))
        A, B = ca.DM(pm.A), ca.DM(pm.B)
        model.set_rhs("x", A @ x + B @ u)
        model.setup()
        xm, um, lim_u = model.x["x"], model.u["du"], model.tvp["du_lim"]
        xi = T @ xm - ca.DM(e0)
        lterm = ca.bilin(ca.DM(Qd), xi, xi) + 2.0 * ca.dot(ca.DM(Sd[:, 0]), xi) * um + R * um**2
        mterm = ca.bilin(ca.DM(Pd), xi, xi)

        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = qp.N
        mpc.settings.t_step = pm.dt_s
        mpc.settings.state_discretization = "discrete"
        mpc.settings.store_full_solution = False
        mpc.settings.nl_cons_single_slack = True  # one slack per soft family, as ours
        mpc.settings.nlpsol_opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": 0,
            "record_time": True,
        }
        mpc.set_objective(lterm=lterm, mterm=mterm)
        mpc.set_rterm(du=0.0)
        du_max, ddu = lim.du_max_m_s, lim.ddu_max_m_s
        frac = lim.plan_du_fraction
        tvp = mpc.get_tvp_template()

        def tvp_fun(_t: float) -> Any:
            for k in range(qp.N + 1):
                tvp["_tvp", k, "du_lim"] = du_max if k == 0 else frac * du_max
            return tvp

        mpc.set_tvp_fun(tvp_fun)
        x_next = A @ xm + B @ um
        c_gap = ca.DM(pm.C_gap).T
        # every envelope segment (the last one and the chords, `LandingQP.envelope`) as one
        # row of a vector constraint: closing - kappa_i*gap <= v_i
        c_env = ca.DM(np.array([-pm.C_vrel - kap * pm.C_gap for _v, kap in qp.envelope]))
        v_env = np.array([[v] for v, _kap in qp.envelope])
        mpc.set_nl_cons("acc_hi", um - lim_u, 0.0)
        mpc.set_nl_cons("acc_lo", -um - lim_u, 0.0)
        mpc.set_nl_cons("speed_hi", xm[REF] + um, lim.speed_max_m_s)
        mpc.set_nl_cons("speed_lo", -(xm[REF] + um), -lim.speed_min_m_s)
        mpc.set_nl_cons("jerk_hi", um - xm[DREF], ddu)
        mpc.set_nl_cons("jerk_lo", -(um - xm[DREF]), ddu)
        rho1 = cost.slack_linear_weight
        if math.isfinite(lim.gap_min_m):
            mpc.set_nl_cons(
                "gap",
                -(c_gap @ x_next),
                -lim.gap_min_m,
                soft_constraint=True,
                penalty_term_cons=rho1,
            )
        if math.isfinite(lim.envelope_speed_m_s):
            mpc.set_nl_cons(
                "envelope",
                c_env @ x_next,
                v_env,
                soft_constraint=True,
                penalty_term_cons=rho1,
            )
        mpc.setup()
        mpc.x0 = np.zeros((qp.nx, 1))
        mpc.set_initial_guess()
        self._mpc = mpc

    def solve(self, x0: NDArray[np.float64]) -> PeerResult:
        mpc = self._mpc
        u0 = mpc.make_step(np.asarray(x0, dtype=float).reshape(-1, 1))
        st = mpc.solver_stats
        du = np.array([float(mpc.opt_x_num["_u", k, 0]) for k in range(self.qp.N)])
        return PeerResult(
            float(np.asarray(u0).ravel()[0]),
            du,
            int(st.get("iter_count", -1)),
            float(st.get("t_wall_total", math.nan)),
            str(st.get("return_status", "")),
            bool(st.get("success", False)),
        )


#: Peer name -> constructor ``(qp, cfg) -> solver``.
PEERS: dict[str, Callable[[Any, Any], Any]] = {
    "ours_daqp": lambda qp, cfg: OursPeer("ours_daqp", qp, cfg),
    "ours_osqp": lambda qp, cfg: OursPeer("ours_osqp", qp, cfg),
    "ours_active_set": lambda qp, cfg: OursPeer("ours_active_set", qp, cfg),
    "osqp_default": NaiveOSQPPeer,
    "casadi_qpoases": QpoasesPeer,
    "casadi_opti_ipopt": OptiIpoptPeer,
    "do_mpc": DoMpcPeer,
}


def make_peer(name: str, qp: Any, cfg: Any) -> Any:
    """Build the peer ``name`` (see `PEERS`) on the QP ``qp`` with the controller's ``cfg``.

    Raises
    ------
    PeerUnavailableError
        If its package is missing or it cannot be set up (the message says why).
    KeyError
        For an unknown name.
    """
    ctor = PEERS[name]
    t0 = time.perf_counter()
    try:
        peer = ctor(qp, cfg)
    except ImportError as exc:
        raise PeerUnavailableError(f"{name}: not installed ({exc})") from exc
    except Exception as exc:  # a peer that fails to set up is reported, not fatal
        raise PeerUnavailableError(f"{name}: setup failed: {type(exc).__name__}: {exc}") from exc
    logger.debug("%s set up in %.2f s", name, time.perf_counter() - t0)
    return peer
