"""Planner: the approach's receding-horizon QP, from the observer's state to a planned change.

Each APPROACH step the planner assembles the QP's initial state ``x0`` (roll, disturbance, the
container's height above the deck at the operating point, its speed, the last command and its
change), relaxes a previous change the jerk limit can no longer brake, frees the envelope and
the floor past the contact the previous plan predicted, solves (`controller.qp`), and keeps the
plan: its outputs (gap, relative velocity, speed reference at ``k = 0..N``, the QP's output
maps), the predicted touchdown, and the plan to hold when a later step cannot solve
(``measurement.max_plan_hold_steps``).

The plan's model is the approach `PredictionModel` at the hanging static heel, on the
configured drive lag until `use_drive_lag` replaces it with an identified one (a flagged
drive); the plan's acceleration bounds can be scaled (`set_acceleration_scale`). Both change
the backend, never in the middle of a solve.
"""

from __future__ import annotations

import logging
import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from controller.config import MPCConfig
from controller.guard import (
    CLIP_TOLERANCE_M_S,
    braking_speed,
    max_viable_change,
    solver_accuracy,
)
from controller.interface import NO_PLAN, read_only
from controller.kernels import plan_outputs
from controller.measurement import new_tuple
from controller.prediction import NX, OperatingPoint, PredictionModel, build_prediction_model
from controller.qp import (
    OUTPUTS_AT,
    LandingQP,
    QPCost,
    QPLimits,
    QPResult,
    QPStatus,
    make_backend,
)
from controller.status import (
    F_JERK_RELAXED,
    F_SLACK,
    F_SOLVER_FAILED,
    F_SOLVER_INACCURATE,
    F_SOLVER_TIMEOUT,
)
from ship_model.errors import ConfigError

__all__ = ["MAX_LAG_REPLANS", "PlanStep", "Planner"]

logger = logging.getLogger(__name__)

#: Most QP rebuilds for an identified drive lag per landing (`estimator.drive_lag_replan_factor`).
MAX_LAG_REPLANS = 3
#: Slack below this is solver round-off, not a violation (m, or m/s).
SLACK_TOLERANCE = 1e-5
#: A predicted contact is used while the plan it came from could still be held: for the hold
#: steps plus this many samples.
_TOUCHDOWN_MEMORY_EXTRA_STEPS = 1.5
#: Round-off of the step index at which the contact window ends (steps).
_STEP_ROUNDING = 1e-9
_NAN = math.nan
_isnan = math.isnan
_FAILED, _TIMEOUT, _INACCURATE = QPStatus.FAILED, QPStatus.TIMEOUT, QPStatus.INACCURATE


class PlanStep(NamedTuple):
    """One solve: the change of the speed reference to command and what the solver said."""

    #: The plan's first change (m/s); nan when the solve gave no usable plan.
    change_m_s: float
    flags: int
    solve_time_s: float
    iterations: int
    #: The largest soft-constraint violation beyond the solver's accuracy (m, or m/s over 1 s).
    slack: float
    #: Whether the plan is usable (False: the caller falls back).
    solved: bool


class Planner:
    """The approach QP, its backend and the plan (see the module docstring).

    Parameters
    ----------
    config : MPCConfig
    before, after : OperatingPoint
        The landing point's operating points: container hanging, container on the ship.
    solver_time_limit_s : float, optional
        The QP solver's wall-time limit instead of ``config.solve_deadline_s`` (s, > 0;
        `controller.qp.make_backend`): a very large one bounds the solve by its iteration cap
        alone (recorded replays, simulations whose result must not depend on the load).
    """

    def __init__(
        self,
        config: MPCConfig,
        before: OperatingPoint,
        after: OperatingPoint,
        *,
        solver_time_limit_s: float | None = None,
    ) -> None:
        self.config = config
        self._dt_s = config.dt_s
        self._n_steps = config.horizon_steps
        self._configured_lag_s = config.hoist.drive_lag_s
        self._lag_replan_factor = config.estimator.drive_lag_replan_factor
        self._hold_steps_max = config.measurement.max_plan_hold_steps
        self._contact_window_s = config.landing.plan_contact_window_s
        self._touchdown_memory_s = (
            self._hold_steps_max + _TOUCHDOWN_MEMORY_EXTRA_STEPS
        ) * self._dt_s
        #: The approach model at the hanging static heel (configured drive lag).
        self.hanging = self._build(before)
        #: The same with the container's weight on the ship (the estimator's after release).
        self.loaded = self._build(after)
        #: The QP's model (`hanging`, or rebuilt on an identified drive lag).
        self.model = self.hanging
        self._deck_height_m = self.model.op.deck_height_m
        #: The drive lag of the QP's model (s).
        self.drive_lag_s = self._configured_lag_s
        self.qp = LandingQP(
            self.model, QPCost.from_config(config), QPLimits.from_config(config), self._n_steps
        )
        self.backend: Any = make_backend(self.qp, config, time_limit_s=solver_time_limit_s)
        self._limits = self.qp.limits  # (fixed for the QP's life)
        self.acceleration_scale = 1.0
        ql = self.qp.limits
        # beyond this margin to the speed limit the QP's jerk limit can brake any change the
        # hoist's acceleration limit allows
        du_max = config.hoist.max_acceleration_m_s2 * config.dt_s
        self._far_m_s = braking_speed(du_max, ql.ddu_max_m_s)
        # the solver's accuracy (see `CommandGuard`): a relaxation or a slack below it is the
        # solver's tolerance, not flagged
        acc = solver_accuracy(config)
        self._relax_tolerance_m_s = max(CLIP_TOLERANCE_M_S, acc)
        self._slack_tolerance = max(SLACK_TOLERANCE, acc)
        self._x0 = np.zeros(NX)
        n1 = self._n_steps + 1
        #: the known inputs of a solve, [moments (N+1); deck offsets (N+1)] (`LandingQP.nk`)
        self._known = np.zeros(2 * n1)
        self._x0k = np.zeros(NX + 2 * n1)
        self._load_output_maps()
        self._n_outputs = 3 * (self._n_steps + 1)
        self._planned_outputs_at = self._n_steps + OUTPUTS_AT  # (`PlanSolve.plan`)
        self._plan_time_s = read_only(np.arange(self._n_steps + 1, dtype=np.float64) * self._dt_s)
        self._lag_replans = 0
        self.reset()

    # ------------------------------------------------------------------ models
    def _build(self, op: OperatingPoint, drive_lag_s: float | None = None) -> PredictionModel:
        lag = self._configured_lag_s if drive_lag_s is None else drive_lag_s
        return build_prediction_model(op, self._dt_s, lag)

    def _load_output_maps(self) -> None:
        self._YxT = np.ascontiguousarray(self.qp.Yx.T)
        self._YuT = np.ascontiguousarray(self.qp.Yu.T)
        # with known inputs: the outputs of [x0; kv] (the plan_outputs kernel on any width)
        self._YxkT = np.ascontiguousarray(np.vstack([self.qp.Yx.T, self.qp.Yk.T]))

    def _use_model(self, model: PredictionModel) -> None:
        """The QP, its backend and the plan's output maps on ``model`` (not the hot path)."""
        self.model = model
        self._deck_height_m = model.op.deck_height_m
        self.qp.set_model(model)
        self.backend.update_matrices()  # (keeps its acceleration scale)
        self._load_output_maps()

    def set_operating_points(
        self, before: OperatingPoint | None = None, after: OperatingPoint | None = None
    ) -> None:
        """New operating points (a re-linearisation; not the hot path). An identified drive
        lag is kept."""
        if before is not None:
            self.hanging = self._build(before)
            model = self.hanging
            if self.drive_lag_s != self._configured_lag_s:
                model = self._build(before, self.drive_lag_s)
            self._use_model(model)
        if after is not None:
            self.loaded = self._build(after)

    def use_drive_lag(self, lag_s: float) -> None:
        """Rebuild the QP on an identified drive lag when it differs from the plan's by
        ``estimator.drive_lag_replan_factor`` (at most `MAX_LAG_REPLANS` times per landing;
        not the hot path: the QP's construction)."""
        if self._lag_replans >= MAX_LAG_REPLANS:
            return
        f = self._lag_replan_factor
        if self.drive_lag_s / f < lag_s < self.drive_lag_s * f:
            return
        self._lag_replans += 1
        logger.warning(
            "hoist drive lag identified as %.3f s (configured %.3f s): the plan's model is "
            "rebuilt on it",
            lag_s,
            self._configured_lag_s,
        )
        self.drive_lag_s = lag_s
        self._use_model(self._build(self.hanging.op, lag_s))

    def lag_shift_m(self, speed_m_s: float, speed_ref_m_s: float, lag_s: float) -> float:
        """How much further (m, negative: down) a drive of lag ``lag_s`` takes the container
        than the plan's model, at speed ``speed_m_s`` towards the held reference."""
        return (speed_m_s - speed_ref_m_s) * (lag_s - self.drive_lag_s)

    # ------------------------------------------------------------------ backend
    def set_backend(self, backend: Any) -> Any:
        """Install another backend on this planner's `LandingQP`; returns the previous one
        (see `LandingController.set_backend`). One whose class defines ``solve_plan`` is
        solved through it (`controller.qp.QPBackend`; a proxy that forwards other attributes
        to a backend is solved through its ``solve``)."""
        for name in ("solve", "reset", "update_matrices"):
            if not callable(getattr(backend, name, None)):
                raise ConfigError(
                    f"backend: {type(backend).__name__} has no method {name}(); expected a QP "
                    "backend (solve, reset, update_matrices)"
                )
        if getattr(backend, "qp", None) is not self.qp:
            raise ConfigError(
                f"backend: {type(backend).__name__}.qp is not this controller's LandingQP"
            )
        previous = self.backend
        self.backend = backend
        want, self.acceleration_scale = self.acceleration_scale, _NAN
        self.set_acceleration_scale(want)  # the drive-fault scale holds on the new one
        return previous

    def set_acceleration_scale(self, scale: float) -> None:
        """Scale the plan's acceleration bounds (vectors only, no matrix is built): the
        backend's `set_acceleration_scale` (a wrapper's ``inner`` is looked through; a backend
        without the method keeps its bounds, and the scale in force stays 1)."""
        if scale == self.acceleration_scale:
            return
        b = self.backend
        while not hasattr(b, "set_acceleration_scale") and hasattr(b, "inner"):
            b = b.inner
        setter = getattr(b, "set_acceleration_scale", None)
        if setter is None:
            self.acceleration_scale = 1.0
            return
        setter(scale)
        self.acceleration_scale = scale

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> None:
        """A new landing: the configured drive lag, a fresh solver, no plan."""
        if self.drive_lag_s != self._configured_lag_s:
            self.drive_lag_s = self._configured_lag_s
            self._use_model(self.hanging)
        self._lag_replans = 0
        self.backend.reset()
        self.set_acceleration_scale(1.0)
        #: The last plan of changes of the speed reference (m/s per step), shape (N,).
        self.plan = np.zeros(self._n_steps)
        #: Whether the plan may be held (no command has left it since it was solved).
        self.valid = False
        self._position = 0  # steps of the plan already used
        self._held = 0  # consecutive steps held
        #: gap, v_rel, speed reference at k = 0..N, from `_outputs_at` on
        self._plan_outputs: NDArray[np.float64] | None = None
        self._outputs_at = 0
        self._touchdown = (_NAN, _NAN)  # (s from the solve, m/s) predicted by the plan
        self._touchdown_at_s = _NAN  # absolute time of that contact
        self._solved_at_s = _NAN  # time of that solve
        self.last_result: QPResult | None = None

    # ------------------------------------------------------------------ the step
    def solve(
        self,
        *,
        roll_state: tuple[float, float, float],
        height_m: float,
        height_shift_m: float,
        speed_m_s: float,
        speed_ref_m_s: float,
        change_m_s: float,
        time_s: float,
        known_moment_n_m: NDArray[np.float64] | None = None,
        deck_offset_m: NDArray[np.float64] | None = None,
    ) -> PlanStep:
        """Plan from the observer's state and the last command.

        Parameters
        ----------
        roll_state : (float, float, float)
            Heel deviation (rad), roll rate (rad/s) and the steady disturbance the plan holds
            (as a static heel, rad) of the observer.
        height_m : float
            The container bottom's estimated height above the gantry base (m).
        height_shift_m : float
            How much further a slower drive than the plan's model takes the container (m;
            `lag_shift_m`, 0 for a drive that follows).
        speed_m_s : float
            The container's vertical speed (m/s).
        speed_ref_m_s, change_m_s : float
            The last command and its change (m/s).
        time_s : float
            The time stamp of the step (s).
        known_moment_n_m : ndarray, shape (N + 1,), optional
            A known heeling moment sampled over the horizon, ``M_k`` at ``time_s + k*dt`` (N*m,
            held over ``[k, k+1)``; ``M_N`` sets the equilibrium the terminal cost is taken
            about): its forced roll response enters the deck's predicted height and speed
            (`controller.qp.LandingQP.known_roll_map`). ``roll_state``'s disturbance is then
            the unknown part alone. None: none.
        deck_offset_m : ndarray, shape (N + 1,), optional
            The deck's known rise at the landing point at ``time_s + k*dt`` (m, positive up;
            heave and trim of announced transfers), relative to the deck the observer's height
            is measured from; its speed by differences (`LandingQP.deck_rate_map`). None: none.
            With neither the solve is the one without known inputs, to the bit.
        """
        known = None
        if known_moment_n_m is not None or deck_offset_m is not None:
            known = self._known_inputs(known_moment_n_m, deck_offset_m)
        flags = 0
        heel, rate, disturbance = roll_state
        height = height_m - self._deck_height_m + height_shift_m
        # the QP's hard constraints are feasible iff the previous change can still be braked
        # at the (QP's) jerk limit before the speed limit: sum_{i>=1} max(|du_prev| - i*j, 0)
        # <= margin, i.e. |du_prev| <= max_viable_change(margin, j) + j; else start from less
        du_prev = change_m_s
        ql = self._limits
        j = ql.ddu_max_m_s
        # (a clamp within the solver's accuracy is its tolerance or round-off of a plan that
        # ends exactly on the bound, not flagged)
        if du_prev > 0.0 and ql.speed_max_m_s - speed_ref_m_s < self._far_m_s:
            cap = max_viable_change(ql.speed_max_m_s - speed_ref_m_s, j) + j
            if du_prev > cap:
                if du_prev - cap > self._relax_tolerance_m_s:
                    flags |= F_JERK_RELAXED
                du_prev = cap
        elif du_prev < 0.0 and speed_ref_m_s - ql.speed_min_m_s < self._far_m_s:
            cap = max_viable_change(speed_ref_m_s - ql.speed_min_m_s, j) + j
            if -du_prev > cap:
                if -du_prev - cap > self._relax_tolerance_m_s:
                    flags |= F_JERK_RELAXED
                du_prev = -cap
        scale = self.acceleration_scale
        if scale < 1.0:
            # reduced acceleration bounds (a drive fault): the first change must be reachable
            # from the previous one at the jerk limit (the command's guard keeps the real one)
            cap = ql.du_max_m_s * scale + j
            if du_prev > cap:
                du_prev = cap
                flags |= F_JERK_RELAXED
            elif du_prev < -cap:
                du_prev = -cap
                flags |= F_JERK_RELAXED
        # past the contact the previous plan predicted (plus a window) the envelope and the
        # floor give way to the contact cap (see LandingQP; vectors only)
        free_from = None
        t_td = self._touchdown_at_s
        if not _isnan(t_td) and time_s - self._solved_at_s <= self._touchdown_memory_s:
            k_free = (t_td - time_s + self._contact_window_s) / self._dt_s
            if k_free < self._n_steps:
                free_from = max(1, int(math.ceil(k_free - _STEP_ROUNDING)))
        x0 = self._x0
        be = self.backend
        # a condensed backend forms the vectors and the plan's outputs in compiled calls
        # around its solve (`CondensedVectors`); any other backend solves, and the outputs
        # are formed here
        planned = None
        if _solves_plans(be):
            planned = be.solve_plan(
                x0, heel, rate, disturbance, height, speed_m_s, speed_ref_m_s, du_prev,
                free_from, known,
            )  # fmt: skip
            res = planned.result
        else:
            x0[0], x0[1], x0[2] = heel, rate, disturbance
            x0[3] = height
            x0[4] = speed_m_s
            x0[5] = speed_ref_m_s
            x0[6] = du_prev
            if known is not None:
                res = be.solve(x0, free_from, known=known)
            else:
                res = be.solve(x0) if free_from is None else be.solve(x0, free_from)
        self.last_result = res
        st = res.status
        if st is _FAILED or st is _TIMEOUT:
            flags |= F_SOLVER_FAILED
            if st is _TIMEOUT:
                flags |= F_SOLVER_TIMEOUT
            return new_tuple(PlanStep, (_NAN, flags, res.solve_time_s, res.iterations, 0.0, False))
        if st is _INACCURATE:
            flags |= F_SOLVER_INACCURATE
        slack = res.gap_slack_m
        if res.envelope_slack_m_s > slack:
            slack = res.envelope_slack_m_s  # (m/s over one second)
        if slack > self._slack_tolerance:
            flags |= F_SLACK
        else:
            slack = 0.0
        plan = res.du_m_s  # a fresh copy: the plan is kept as is
        self.plan = plan
        self.valid = True
        self._position = 0
        self._held = 0
        if planned is None:
            self._predict_outputs(x0, plan, known)
        else:  # (the outputs follow the inputs and the slacks)
            self._plan_outputs = planned.plan
            self._outputs_at = self._planned_outputs_at
            self._touchdown = (planned.k_contact * self._dt_s, planned.v_contact_m_s)
        self._solved_at_s = time_s
        td_t = self._touchdown[0]
        self._touchdown_at_s = time_s + td_t if not _isnan(td_t) else _NAN
        return new_tuple(
            PlanStep, (float(plan[0]), flags, res.solve_time_s, res.iterations, slack, True)
        )

    def _known_inputs(
        self, moment_n_m: NDArray[np.float64] | None, deck_offset_m: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        """The known-input vector ``[M_0..M_N, z_0..z_N]`` of a solve (a reused buffer)."""
        kv = self._known
        n1 = self._n_steps + 1
        for name, arr, sl in (
            ("known_moment_n_m", moment_n_m, slice(0, n1)),
            ("deck_offset_m", deck_offset_m, slice(n1, 2 * n1)),
        ):
            if arr is None:
                kv[sl] = 0.0
                continue
            if np.shape(arr) != (n1,):
                raise ConfigError(
                    f"{name}: expected shape ({n1},) (horizon_steps + 1), got {np.shape(arr)}"
                )
            kv[sl] = arr
        return kv

    def _predict_outputs(
        self,
        x0: NDArray[np.float64],
        du: NDArray[np.float64],
        known: NDArray[np.float64] | None = None,
    ) -> None:
        """The predicted gap and speed-reference plan, and the predicted touchdown.

        One array ``Yx x0 + Yu du`` (the QP's output maps; ``+ Yk kv`` with known inputs)
        holds the gap, the relative velocity and the speed reference at k = 0..N; the
        command's arrays are read-only views of it.
        """
        y = np.empty(self._n_outputs)  # fresh: the command's arrays are views of it
        # (the kernel's types: a backend's plan that is not contiguous float64 is copied)
        du = np.ascontiguousarray(du, dtype=np.float64)
        if known is None:
            k_contact, v_contact_m_s = plan_outputs(x0, self._YxT, self._YuT, du, y)
        else:
            xk = self._x0k
            xk[:NX] = x0
            xk[NX:] = known
            k_contact, v_contact_m_s = plan_outputs(xk, self._YxkT, self._YuT, du, y)
        y.setflags(write=False)
        self._plan_outputs = y
        self._outputs_at = 0
        self._touchdown = (k_contact * self._dt_s, v_contact_m_s)

    def held_change(self) -> float | None:
        """The next change of the last plan, when it may still be held (the step could not
        solve); None when not."""
        if self.valid and self._held < self._hold_steps_max and self._position + 1 < self._n_steps:
            self._position += 1
            self._held += 1
            return float(self.plan[self._position])
        self.valid = False
        return None

    def command_plan(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, float]:
        """The plan a command carries: time offsets, gaps, speed references (read-only views,
        a held plan shifted by its steps) and the predicted touchdown (s from now, m/s)."""
        po = self._plan_outputs
        if po is None:
            return NO_PLAN, NO_PLAN, NO_PLAN, _NAN, _NAN
        pos = self._position
        n1 = self._n_steps + 1
        td_t, td_v = self._touchdown
        pt = self._plan_time_s[: n1 - pos] if pos else self._plan_time_s
        o = self._outputs_at
        pg = po[o + pos : o + n1]
        ps = po[o + 2 * n1 + pos : o + 3 * n1]
        if pos:
            td_t -= pos * self._dt_s
            if not td_t > 0.0:
                td_t = td_v = _NAN
        return pt, pg, ps, td_t, td_v

    @property
    def initial_state(self) -> NDArray[np.float64]:
        """The QP's initial state of the last solve, shape (7,) (a view)."""
        return self._x0


def _solves_plans(backend: Any) -> bool:
    """Whether ``backend``'s class defines ``solve_plan`` (`controller.qp.QPBackend`): not a
    proxy's attribute forwarding, which would pass its own ``solve`` by. Asked each solve:
    ``Planner.backend`` may be replaced directly."""
    return getattr(type(backend), "solve_plan", None) is not None
