"""The floor: a bare condensed landing MPC on DAQP, the reference the step-time targets divide by.

Not a script: `benchmarks.solve_time` imports `run_floor`. The problem is the smallest that is
still a landing: no estimator, no envelope, no soft constraints, no terminal cost.

**Model** (4 states, 1 input, sample ``k``)::

    x = [phi, p, h, r]        u = du

* ``phi`` (rad), ``p`` (rad/s): heel deviation and roll rate of a free linear roll oscillator,
  ``phi'' = -wn^2 phi - 2 zeta wn phi'`` with ``wn = 2 pi / T_n``.
* ``h`` (m): container bottom above the deck reference (the landing point's height at
  ``phi = 0``); ``r`` (m/s, positive up): the speed reference applied over the previous sample,
  which is the hoist speed (an ideal drive: no lag).
* ``u = du`` (m/s): the change of the speed reference this sample; ``r + du`` is held over
  ``[k, k+1)`` and becomes the next ``r``.

The deck at the landing point moves as ``c*phi`` (``c``, m/rad, the lever); the gap is
``g = h - c*phi`` and the speed relative to the deck ``s = r - c*p``. The discretisation is
exact: ZOH of the continuous model with ``h' = r + du`` (`controller.prediction.zoh`), then the
jump ``r <- r + du`` at the end of the sample.

**QP** (condensed, inputs ``w = [u_0 ... u_{N-1}]`` only; predicted samples ``i = 1..N``)::

    min  1/2 sum_i [q_gap (g_i - g_target)^2 + q_speed s_i^2] + 1/2 sum_i r_du u_i^2
    s.t. g_i >= 0,  |r_i| <= speed_max,  |u_i| <= accel_max * dt

i.e. ``min 1/2 w'Hw + f'w`` with ``f = F x0 + f0``; the ``|u|`` bounds are DAQP's simple bounds,
the gap and speed rows ``A_g w`` its general rows, with bounds affine in ``x0``.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from benchmarks.common import summarize
from controller.prediction import zoh
from ship_model.errors import ConfigError, SolverError, require_range

__all__ = ["FloorConfig", "FloorMPC", "discrete_model", "initial_state", "run_floor"]

#: State indices.
HEEL, RATE, HEIGHT, REF = range(4)
#: DAQP's infinity (an unbounded side of a row).
INF = 1.0e30
#: DAQP exit flags that mean a solution (optimal, soft optimal).
_DAQP_SOLVED = (1, 2)
#: DAQP's settings: the controller's primal tolerance (`controller.config` ``daqp_primal_tol``).
DAQP_SETTINGS = {"primal_tol": 1.0e-7}
#: The gap may go this far below zero (m) and the run still counts as landed (solver tolerance).
GAP_TOL_M = 1.0e-6
#: Landed: the gap ends within this of zero (m).
LANDED_GAP_M = 0.01
#: Closed-loop length when ``n_steps`` is not given (s): the descent, the landing, then riding.
DEFAULT_RUN_S = 30.0
#: The run's initial state: gap (m) and roll amplitude (rad).
START_GAP_M = 10.0
START_ROLL_RAD = math.radians(1.5)


@dataclass(frozen=True)
class FloorConfig:
    """The floor problem's parameters (validated; `ConfigError` names a bad field).

    Parameters
    ----------
    horizon_steps : int
        ``N``, predicted samples, >= 1.
    dt_s : float
        Sample time (s), > 0.
    natural_period_s : float
        Roll natural period ``T_n`` (s), > 0.
    damping_ratio : float
        Roll damping ratio ``zeta``, in [0, 1].
    lever_m : float
        ``c``: the landing point's deck height per rad of heel (m/rad).
    speed_max_m_s : float
        Speed-reference bound (m/s), > 0.
    accel_max_m_s2 : float
        Acceleration bound (m/s^2), > 0; ``|du| <= accel_max * dt``.
    target_gap_m : float
        The gap the cost tracks (m), >= 0.
    q_gap : float
        Weight on the gap error (1/m^2), >= 0.
    q_speed : float
        Weight on the speed relative to the deck (s^2/m^2), >= 0.
    r_du : float
        Weight on ``du`` (s^2/m^2), > 0 (makes ``H`` positive definite).
    """

    horizon_steps: int = 50
    dt_s: float = 0.1
    natural_period_s: float = 10.2
    damping_ratio: float = 0.05
    lever_m: float = 8.8
    speed_max_m_s: float = 1.5
    accel_max_m_s2: float = 0.8
    target_gap_m: float = 0.0
    q_gap: float = 1.0
    q_speed: float = 1.0
    r_du: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.horizon_steps, int) or self.horizon_steps < 1:
            raise ConfigError(f"horizon_steps: {self.horizon_steps!r} is not an integer >= 1")
        for name, unit in (("dt_s", "s"), ("natural_period_s", "s"), ("speed_max_m_s", "m/s"),
                           ("accel_max_m_s2", "m/s^2"), ("r_du", "")):  # fmt: skip
            require_range(name, getattr(self, name), 0.0, low_inclusive=False, unit=unit)
        require_range("damping_ratio", self.damping_ratio, 0.0, 1.0)
        require_range("lever_m", self.lever_m, unit="m/rad")
        require_range("target_gap_m", self.target_gap_m, 0.0, unit="m")
        require_range("q_gap", self.q_gap, 0.0)
        require_range("q_speed", self.q_speed, 0.0)


def discrete_model(cfg: FloorConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The exact discrete model ``x+ = Ad x + Bd u``: ``Ad`` shape (4, 4), ``Bd`` shape (4,)."""
    wn = 2.0 * math.pi / cfg.natural_period_s
    A = np.zeros((4, 4))
    A[HEEL, RATE] = 1.0
    A[RATE, HEEL], A[RATE, RATE] = -(wn**2), -2.0 * cfg.damping_ratio * wn
    A[HEIGHT, REF] = 1.0
    B = np.zeros((4, 1))
    B[HEIGHT, 0] = 1.0  # h' = r + du over the sample
    Ad, Bd = zoh(A, B, cfg.dt_s)
    Bd[REF, 0] += 1.0  # r <- r + du at the end of the sample
    return Ad, Bd[:, 0].copy()


class FloorMPC:
    """The condensed landing QP, precomputed, solved by DAQP hot-started from its workspace.

    Attributes (the QP data, read by the tests): ``Ad``, ``Bd``; ``Phi`` (4N, 4) and ``Gamma``
    (4N, N) with ``[x_1; ...; x_N] = Phi x0 + Gamma w``; ``H`` (N, N); ``F`` (N, 4) and ``f0``
    (N,); ``A_g`` (2N, N), the gap rows then the speed rows; `vectors` gives ``f`` and the
    bounds for an ``x0``. After `step`: ``exitflag``, ``iterations``, ``solve_time_s`` (DAQP's
    ``solve()`` alone, s) and ``solution`` (the planned ``w``).

    Parameters
    ----------
    cfg : FloorConfig
    """

    def __init__(self, cfg: FloorConfig) -> None:
        import daqp

        self._daqp = daqp
        self.cfg = cfg
        N, c = cfg.horizon_steps, cfg.lever_m
        self.Ad, self.Bd = Ad, Bd = discrete_model(cfg)
        Phi = np.zeros((4 * N, 4))
        Gamma = np.zeros((4 * N, N))
        Ak = np.eye(4)
        for i in range(N):  # block row i is x_{i+1}
            Gamma[4 * i : 4 * i + 4, i] = Bd
            if i:
                Gamma[4 * i : 4 * i + 4, :i] = Ad @ Gamma[4 * i - 4 : 4 * i, :i]
            Ak = Ad @ Ak
            Phi[4 * i : 4 * i + 4] = Ak
        self.Phi, self.Gamma = Phi, Gamma

        def output(row: list[float]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            C = np.kron(np.eye(N), np.array(row))  # (N, 4N): the output at samples 1..N
            return C @ Phi, C @ Gamma

        Pg, Gg = output([-c, 0.0, 1.0, 0.0])  # gap g = h - c*phi
        Ps, Gs = output([0.0, -c, 0.0, 1.0])  # relative speed s = r - c*p
        Pr, Gr = output([0.0, 0.0, 0.0, 1.0])  # speed reference r
        H = cfg.q_gap * Gg.T @ Gg + cfg.q_speed * Gs.T @ Gs + cfg.r_du * np.eye(N)
        self.H = np.array(0.5 * (H + H.T), order="C")  # DAQP wants writable buffers
        self.F = cfg.q_gap * Gg.T @ Pg + cfg.q_speed * Gs.T @ Ps
        self.f0 = -cfg.q_gap * cfg.target_gap_m * Gg.sum(axis=0)
        self.A_g = np.ascontiguousarray(np.vstack([Gg, Gr]))

        # v = M x0 + m0 = [f (N); upper: simple (N), gap (N), speed (N); lower: the same]
        du_max, v_max = cfg.accel_max_m_s2 * cfg.dt_s, cfg.speed_max_m_s
        zero = np.zeros((N, 4))
        M = np.vstack([self.F, zero, zero, -Pr, zero, -Pg, -Pr])
        bounds = [du_max, INF, v_max, -du_max, 0.0, -v_max]  # upper then lower, as in M
        self._m0 = np.concatenate([self.f0, np.repeat(bounds, N)])
        self._MT = np.ascontiguousarray(M.T)  # x0 @ M' is the faster gemv
        self._v = np.zeros(7 * N)
        self._f = self._v[:N]
        self._bu = self._v[N : 4 * N]
        self._bl = self._v[4 * N :]
        self.exitflag, self.iterations, self.solve_time_s = 0, 0, 0.0
        self.solution = np.zeros(N)
        self.reset()

    def vectors(self, x0: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """``f`` (N,), the upper and lower bounds (3N,: simple, gap, speed) for ``x0`` (4,).

        Views of the step's buffer (one matrix-vector product), overwritten by the next call.
        """
        np.dot(x0, self._MT, out=self._v)
        self._v += self._m0
        return self._f, self._bu, self._bl

    def reset(self) -> None:
        """A fresh DAQP workspace (no hot start; not for the hot path)."""
        self.vectors(np.zeros(4))
        self._model = self._daqp.Model()
        sense = np.zeros(self._bu.shape[0], dtype=np.int32)
        flag, _ = self._model.setup(self.H, self._f, self.A_g, self._bu, self._bl, sense)
        if flag < 0:
            raise SolverError(f"DAQP setup failed with exit flag {flag}")
        self._model.settings = DAQP_SETTINGS

    def step(self, x0: NDArray[np.float64]) -> float:
        """The first planned input ``du`` (m/s) for the state ``x0`` (shape (4,)).

        A failed solve (``exitflag`` < 0) gives ``du = 0`` (hold the speed reference).
        """
        f, bu, bl = self.vectors(x0)
        model = self._model
        model.update(f=f, bupper=bu, blower=bl)
        t0 = time.perf_counter()
        w, _fval, flag, info = model.solve()
        self.solve_time_s = time.perf_counter() - t0
        self.exitflag, self.iterations = int(flag), int(info["iterations"])
        if flag not in _DAQP_SOLVED:
            return 0.0
        self.solution = w
        return float(w[0])


def initial_state(cfg: FloorConfig, seed: int = 0) -> NDArray[np.float64]:
    """The run's start: at rest ``START_GAP_M`` above the deck, the ship rolling with amplitude
    ``START_ROLL_RAD`` at a roll phase drawn from ``seed`` (state shape (4,))."""
    theta = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi)
    wn = 2.0 * math.pi / cfg.natural_period_s
    phi, p = START_ROLL_RAD * math.cos(theta), -START_ROLL_RAD * wn * math.sin(theta)
    return np.array([phi, p, START_GAP_M + cfg.lever_m * phi, 0.0])


def _closed_loop(mpc: FloorMPC, x_init: NDArray[np.float64], n: int) -> dict[str, NDArray[Any]]:
    """``n`` steps on the model itself: per step the wall time of `FloorMPC.step` and of the
    solve (s), iterations, exit flag, and after the step the gap (m), ``r`` and ``du`` (m/s)."""
    Ad, Bd, c = mpc.Ad, mpc.Bd, mpc.cfg.lever_m
    out = {k: np.zeros(n) for k in ("step_s", "solve_s", "gap_m", "r_m_s", "du_m_s")}
    its, flags = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    x = x_init.copy()
    for k in range(n):
        t0 = time.perf_counter()
        du = mpc.step(x)
        out["step_s"][k] = time.perf_counter() - t0
        out["solve_s"][k], its[k], flags[k] = mpc.solve_time_s, mpc.iterations, mpc.exitflag
        x = Ad @ x + Bd * du
        out["gap_m"][k], out["r_m_s"][k], out["du_m_s"][k] = x[HEIGHT] - c * x[HEEL], x[REF], du
    return {**out, "iterations": its, "exitflag": flags}


def run_floor(
    horizon_steps: int,
    *,
    dt_s: float = 0.1,
    n_steps: int | None = None,
    warmup_steps: int = 50,
    seed: int = 0,
) -> dict[str, Any]:
    """Time the floor MPC in closed loop with its own model (plant = model).

    An untimed warm-up run of ``warmup_steps`` from the initial state, a fresh DAQP workspace,
    then the timed run of ``n_steps`` from the same state (`initial_state`), the garbage
    collector off. Statistics over the timed steps after the first (which solves cold; its
    times are reported apart).

    Parameters
    ----------
    horizon_steps : int
        ``N`` (>= 1).
    dt_s : float
        Sample time (s).
    n_steps : int, optional
        Timed steps (>= 2); default ``DEFAULT_RUN_S / dt_s``.
    warmup_steps : int
        Untimed warm-up steps (>= 0).
    seed : int
        Seeds the initial roll phase.

    Returns
    -------
    dict
        JSON-serialisable: ``step_time`` and ``solve_time`` (`benchmarks.common.summarize`:
        ``median_us``, ``p99_us``, ``max_us``, ``mean_us``, ``n``), ``first_step_us``,
        ``first_solve_us``, ``iterations`` (median, p99, max, mean), ``exit_flags`` (counts),
        ``n_steps``, ``landed``, ``landing_time_s``, ``min_gap_m``, ``final_gap_m``,
        ``max_abs_speed_ref_m_s``, ``max_abs_du_m_s`` and the ``config``.
    """
    cfg = FloorConfig(horizon_steps=horizon_steps, dt_s=dt_s)
    n = math.ceil(DEFAULT_RUN_S / dt_s) if n_steps is None else n_steps
    if not isinstance(n, int) or n < 2:
        raise ConfigError(f"n_steps: {n_steps!r} is not an integer >= 2")
    if not isinstance(warmup_steps, int) or warmup_steps < 0:
        raise ConfigError(f"warmup_steps: {warmup_steps!r} is not an integer >= 0")
    mpc = FloorMPC(cfg)
    x_init = initial_state(cfg, seed)
    _closed_loop(mpc, x_init, warmup_steps)
    mpc.reset()
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        run = _closed_loop(mpc, x_init, n)
    finally:
        if gc_was_enabled:
            gc.enable()
    gap, its = run["gap_m"], run["iterations"][1:]
    min_gap = float(gap.min())
    landed_at = np.flatnonzero(gap <= LANDED_GAP_M)
    flags, counts = np.unique(run["exitflag"], return_counts=True)
    return {
        "benchmark": "floor",
        "formulation": "x=[phi,p,h,r], u=du; condensed QP in du (N vars, 2N rows); DAQP hot",
        "horizon_steps": horizon_steps,
        "dt_s": dt_s,
        "n_steps": n,
        "warmup_steps": warmup_steps,
        "seed": seed,
        "step_time": summarize(run["step_s"][1:].tolist()),
        "solve_time": summarize(run["solve_s"][1:].tolist()),
        "first_step_us": float(run["step_s"][0] * 1e6),
        "first_solve_us": float(run["solve_s"][0] * 1e6),
        "iterations": {
            "median": float(np.median(its)),
            "p99": float(np.percentile(its, 99)),
            "max": int(its.max()),
            "mean": float(its.mean()),
        },
        "exit_flags": {str(int(f)): int(k) for f, k in zip(flags, counts, strict=True)},
        "landed": bool(
            set(flags.tolist()) <= set(_DAQP_SOLVED)
            and min_gap >= -GAP_TOL_M
            and abs(gap[-1]) <= LANDED_GAP_M
        ),
        "landing_time_s": float((landed_at[0] + 1) * dt_s) if landed_at.size else None,
        "min_gap_m": min_gap,
        "final_gap_m": float(gap[-1]),
        "max_abs_speed_ref_m_s": float(np.abs(run["r_m_s"]).max()),
        "max_abs_du_m_s": float(np.abs(run["du_m_s"]).max()),
        "config": asdict(cfg),
    }
