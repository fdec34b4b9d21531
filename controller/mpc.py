"""The landing MPC: phases, ``step()``, measurement checks and fallbacks.

`LandingController` is the core: it takes a `LandingModel` (two operating points of the linear
roll model at the landing point: container hanging, container's weight on the ship) and needs
no ship data. `LandingMPC` builds that model from a ``ship_model.Ship`` and a
`LandingPoint` (CasADi linearisation at construction, never in ``step()``).

Phases (``Command.phase``)
--------------------------
``APPROACH``
    The QP plans the speed reference (see `controller.qp`). Contact is declared when the laser
    gap reads ``<= landing.contact_gap_m`` (during a gap dropout: when the rope force drops by
    ``touchdown_force_drop_fraction`` of the hanging force with the estimated gap that small;
    the rope force alone is no evidence, it also dips when the container accelerates down or
    bounces on the ropes).
``TOUCHDOWN``
    The hoist follows the estimated deck speed, lowering ``touchdown_press_speed_m_s`` relative
    to it, until the rope force has stayed dropped by that fraction, with the gap at contact,
    for ``touchdown_confirm_s`` (without a rope-force reading: the gap at contact for that
    long). A gap reopening beyond ``liftoff_gap_m`` returns to ``APPROACH`` (flag ``LIFTOFF``).
``LOAD_TRANSFER``
    The rope-force reference ramps linearly from the hanging force down by the container's
    weight over ``transfer_period_factor`` undamped roll periods at the loaded static heel (a
    linear ramp of exactly one period leaves no free oscillation of the linear roll model).
    Speed reference: the deck speed plus ``(dF_ref/dt + k_F*(F_ref - F))/k_rope``. The hoist never
    pays out relative to the deck while the laser sees a gap above ``contact_gap_m``; a gap
    beyond ``liftoff_gap_m`` (the container back in the air) returns to ``APPROACH``, and the
    ropes carrying the whole load again (the container not resting) return to ``TOUCHDOWN``.
``RELEASED``
    The container's weight is on the ship. The hook is lowered by the deck's predicted rise
    (from the estimated roll about the loaded static heel) times ``release_slack_factor`` plus
    ``release_slack_margin_m`` and then held, so that the roll never tensions the rope again;
    more slack if it does anyway. Unlocking the spreader and hoisting away are the crane's
    sequence, outside this controller.

Robustness
----------
``step()`` never raises. Each measurement field is checked for type, finiteness and plausible
range; a bad field is ignored for that step (``BAD_MEASUREMENT`` and a ``StepFlag``), a ``nan``
gap is a dropout (the filter predicts through it), a bad or non-advancing time stamp skips the
estimator. When no fresh plan exists the command follows the last good plan for up to
``measurement.max_plan_hold_steps`` steps, then decelerates towards zero speed (in contact
phases: towards the deck speed) under the acceleration and, where possible, the jerk limit.
Every command passes a final guard: finite, inside the speed limits, the change from the
previous command inside the acceleration limit; any clip sets a flag and the status
``COMMAND_LIMITED``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controller.config import MPCConfig
from controller.estimator import REJECTED_BIT, RESET_BIT, KalmanFilter, Sensor, make_filter
from controller.interface import (
    NO_PLAN,
    Command,
    Measurement,
    Phase,
    Status,
    StepFlag,
    read_only,
)
from controller.prediction import (
    NX,
    OperatingPoint,
    PredictionModel,
    build_prediction_model,
    deck_slope_m_rad,
)
from controller.qp import LandingQP, QPCost, QPLimits, QPResult, QPStatus, make_backend
from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError, require_range

__all__ = [
    "LandingController",
    "LandingMPC",
    "LandingModel",
    "LandingPoint",
    "from_landing_task",
    "landing_model_from_ship",
    "max_viable_change",
]

logger = logging.getLogger(__name__)

#: Drive-lag identification: forgetting factor, least |v - r| (m/s) of a sample used.
_LAG_FORGET = 0.98
_LAG_MIN_ERROR_M_S = 0.02
#: Most QP rebuilds for an identified drive lag per landing (`estimator.drive_lag_replan_factor`).
_MAX_LAG_REPLANS = 3
#: Largest gain (1/s) of the blind creep's envelope on the pessimistic gap estimate.
_BLIND_GAIN_1_S = 0.5

#: Most samples the estimator predicts across when time stamps jump (longer gaps re-initialise).
_MAX_PREDICT_STEPS = 50
#: Slack below this is solver round-off, not a violation (m, or m/s).
_SLACK_TOL = 1e-5
#: A clip smaller than this is round-off of the limits themselves (m/s).
_CLIP_TOL = 1e-9
#: Round-off between the jerk window and the braking bound on the edge of the viable set (m/s).
_EDGE_TOL = 1e-12

_NAN = math.nan
_INF = math.inf
#: Time stamps beyond this magnitude are not plausible (s).
_HUGE = 1.0e15
_perf_counter = time.perf_counter

# StepFlag bits as plain ints (IntFlag arithmetic costs microseconds on the hot path)
_F_BAD_TIME = int(StepFlag.BAD_TIME)
_F_BAD_GAP = int(StepFlag.BAD_GAP)
_F_BAD_POSITION = int(StepFlag.BAD_POSITION)
_F_BAD_SPEED = int(StepFlag.BAD_SPEED)
_F_BAD_ROPE_FORCE = int(StepFlag.BAD_ROPE_FORCE)
_F_BAD_HEEL = int(StepFlag.BAD_HEEL)
_F_BAD_HEEL_RATE = int(StepFlag.BAD_HEEL_RATE)
_F_STALE = int(StepFlag.STALE_TIME)
_F_JITTER = int(StepFlag.TIMING_JITTER)
_F_GAP_DROPOUT = int(StepFlag.GAP_DROPOUT)
_F_GAP_OUTLIER = int(StepFlag.GAP_OUTLIER)
_F_HOIST_OUTLIER = int(StepFlag.HOIST_OUTLIER)
_F_HEEL_OUTLIER = int(StepFlag.HEEL_OUTLIER)
_F_EST_RESET = int(StepFlag.ESTIMATOR_RESET)
_F_NOT_INIT = int(StepFlag.NOT_INITIALIZED)
_F_SOLVER_INACCURATE = int(StepFlag.SOLVER_INACCURATE)
_F_SOLVER_FAILED = int(StepFlag.SOLVER_FAILED)
_F_SOLVER_TIMEOUT = int(StepFlag.SOLVER_TIMEOUT)
_F_PLAN_HELD = int(StepFlag.PLAN_HELD)
_F_DECEL = int(StepFlag.DECELERATING)
_F_SLACK = int(StepFlag.CONSTRAINT_SLACK)
_F_SPEED_CLIPPED = int(StepFlag.SPEED_CLIPPED)
_F_ACCEL_CLIPPED = int(StepFlag.ACCEL_CLIPPED)
_F_JERK_EXCEEDED = int(StepFlag.JERK_EXCEEDED)
_F_JERK_RELAXED = int(StepFlag.JERK_RELAXED)
_F_ROPE_MISSING = int(StepFlag.ROPE_FORCE_MISSING)
_F_LIFTOFF = int(StepFlag.LIFTOFF)
_F_INTERNAL = int(StepFlag.INTERNAL_ERROR)
_F_GAP_FROZEN = int(StepFlag.GAP_FROZEN)
_F_BLIND = int(StepFlag.BLIND_TOUCHDOWN)
_F_DRIVE_FAULT = int(StepFlag.DRIVE_FAULT)
_F_GAP_DRIFT = int(StepFlag.GAP_DRIFT)

_BAD = (
    _F_BAD_TIME
    | _F_BAD_GAP
    | _F_BAD_POSITION
    | _F_BAD_SPEED
    | _F_BAD_ROPE_FORCE
    | _F_BAD_HEEL
    | _F_BAD_HEEL_RATE
    | _F_NOT_INIT
    | _F_GAP_FROZEN
    | _F_GAP_DRIFT
)
_LIMITED = _F_SPEED_CLIPPED | _F_ACCEL_CLIPPED | _F_JERK_EXCEEDED
_OUTLIER = _F_GAP_OUTLIER | _F_HOIST_OUTLIER | _F_HEEL_OUTLIER


def max_viable_change(margin_m_s: float, jerk_step_m_s: float) -> float:
    """Largest change ``u >= 0`` of the speed reference that can still be braked within a margin.

    Braking the change at the jerk limit (``u - j, u - 2j, ...`` per step, ``j`` =
    ``jerk_step_m_s``) adds ``sum_i max(u - i*j, 0)`` more speed; this returns the largest ``u``
    for which ``u`` plus that stays within ``margin_m_s`` (closed form; pure float math).
    """
    e = margin_m_s if margin_m_s > 0.0 else 0.0
    j = jerk_step_m_s
    # total speed added by u in [n*j, (n+1)*j): (n+1)*u - j*n*(n+1)/2; find n, then u
    n = int(math.floor((math.sqrt(1.0 + 8.0 * e / j) - 1.0) / 2.0)) if e > 0.0 else 0
    # guard the floor against round-off on either side
    while n > 0 and j * n * (n + 1) / 2.0 > e:
        n -= 1
    while j * (n + 1) * (n + 2) / 2.0 <= e:
        n += 1
    return (e + j * n * (n + 1) / 2.0) / (n + 1)


def _default_roll_params() -> Any:
    from ship_model import RollParams

    return RollParams()


def _braking_speed(u: float, jerk_step_m_s: float) -> float:
    """``u + sum_{i>=1} max(u - i*j, 0)``: the speed a change ``u`` adds when braked at the jerk
    limit (the inverse of `max_viable_change`)."""
    total = u
    i = 1
    while u - i * jerk_step_m_s > 0.0:
        total += u - i * jerk_step_m_s
        i += 1
    return total


@dataclass(frozen=True, eq=False)
class LandingModel:
    """What the controller knows about the ship at the landing point.

    Parameters
    ----------
    before : OperatingPoint
        Linear roll model and deck at the static heel with the container hanging.
    after : OperatingPoint
        The same with the container's weight on the ship (its static heel, sinkage).
    container_mass_kg : float
        Mass of the container being landed (kg), in (0, 1e6].
    deck_sinkage_m_n : float
        Parallel sinkage of the deck per newton of weight resting on it, ``1/(rho*g*A_wp)``
        (m/N), in [0, 1e-3].
    """

    before: OperatingPoint
    after: OperatingPoint
    container_mass_kg: float
    deck_sinkage_m_n: float = 0.0

    def __post_init__(self) -> None:
        for name in ("before", "after"):
            if not isinstance(getattr(self, name), OperatingPoint):
                raise ConfigError(f"{name}: expected an OperatingPoint")
        m = require_range(
            "container_mass_kg", self.container_mass_kg, 0.0, 1e6, low_inclusive=False, unit="kg"
        )
        object.__setattr__(self, "container_mass_kg", m)
        s = require_range("deck_sinkage_m_n", self.deck_sinkage_m_n, 0.0, 1e-3, unit="m/N")
        object.__setattr__(self, "deck_sinkage_m_n", s)

    @property
    def weight_n(self) -> float:
        """Container weight ``m*g`` (N)."""
        return self.container_mass_kg * G_M_S2


@dataclass(frozen=True)
class LandingPoint:
    """Where the container lands, and what it is.

    Parameters
    ----------
    x_m, y_m : float
        Ship-fixed position of the landing point (m): x forward from the AP, y to port.
    z_m : float
        Height of the landing surface above the keel (m), > 0.
    mass_kg : float
        Mass of the container being landed (kg), in (0, 1e6].
    water_level_m : float
        Water surface above the gantry's base level (m; usually negative).
    container_height_m : float
        Height of the container (m), in (0, 10]; its centre of gravity is taken at half of it
        above the landing surface.
    roll_params : ship_model.RollParams
        Roll inertia and damping of the ship (default: ``RollParams()``, the IMO gyration
        radius and 5 % linear damping).
    """

    x_m: float
    y_m: float
    z_m: float
    mass_kg: float
    water_level_m: float = 0.0
    container_height_m: float = 2.59
    roll_params: Any = field(default_factory=_default_roll_params)

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "water_level_m"):
            object.__setattr__(
                self, name, require_range(f"landing_point.{name}", getattr(self, name), unit="m")
            )
        z = require_range("landing_point.z_m", self.z_m, 0.0, None, low_inclusive=False, unit="m")
        object.__setattr__(self, "z_m", z)
        m = require_range(
            "landing_point.mass_kg", self.mass_kg, 0.0, 1e6, low_inclusive=False, unit="kg"
        )
        object.__setattr__(self, "mass_kg", m)
        h = require_range(
            "landing_point.container_height_m",
            self.container_height_m,
            0.0,
            10.0,
            low_inclusive=False,
            unit="m",
        )
        object.__setattr__(self, "container_height_m", h)

    @property
    def point_m(self) -> np.ndarray:
        """The landing point ``(x, y, z)`` (m)."""
        return np.array([self.x_m, self.y_m, self.z_m])


def _operating_point(ship: Any, point: LandingPoint, moment_n_m: float) -> OperatingPoint:
    """Linearise the roll at the static heel under ``moment_n_m`` and the deck at the point."""
    from ship_model import RollModel

    heel = float(ship.static_heel_rad(moment_n_m))
    roll = RollModel(ship, point.roll_params).linearize(heel)
    deck = float(ship.deck_elevation_m(point.point_m, heel, water_level_m=point.water_level_m))
    slope = deck_slope_m_rad(point.y_m, point.z_m, float(ship.draft_m), heel)
    return OperatingPoint(roll, deck, slope, point.y_m)


def landing_model_from_ship(
    ship: Any, point: LandingPoint, *, extra_moment_n_m: float = 0.0
) -> LandingModel:
    """Build the `LandingModel` from ship data (CasADi linearisation; not for the hot path).

    Parameters
    ----------
    ship : ship_model.Ship
        The ship before the container is landed.
    point : LandingPoint
        The landing point, the container and the roll parameters.
    extra_moment_n_m : float
        A known external heeling moment (N*m), e.g. another gantry's load, in both points.
    """
    before = _operating_point(ship, point, extra_moment_n_m)
    loaded = ship.add_mass(
        point.mass_kg, point.x_m, point.y_m, point.z_m + 0.5 * point.container_height_m
    )
    after = _operating_point(loaded, point, extra_moment_n_m)
    sinkage = 1.0 / (float(ship.tpc_kg_m) * G_M_S2)
    return LandingModel(before, after, point.mass_kg, sinkage)


class LandingController:
    """Landing MPC on a `LandingModel` (see the module docstring).

    Parameters
    ----------
    config : MPCConfig
    model : LandingModel

    Raises
    ------
    ConfigError
        On a bad configuration or model (naming the field).
    """

    def __init__(self, config: MPCConfig, model: LandingModel) -> None:
        if not isinstance(config, MPCConfig):
            raise ConfigError(f"config: expected an MPCConfig, got {type(config).__name__}")
        if not isinstance(model, LandingModel):
            raise ConfigError(f"model: expected a LandingModel, got {type(model).__name__}")
        self.config = config
        self.model = model
        cfg = config
        self._dt = cfg.dt_s
        self._N = cfg.horizon_steps
        self._v_lo = -cfg.hoist.max_lowering_speed_m_s
        self._v_hi = cfg.hoist.max_hoisting_speed_m_s
        self._du_max = cfg.hoist.max_acceleration_m_s2 * cfg.dt_s
        self._ddu = cfg.hoist.max_jerk_m_s3 * cfg.dt_s**2
        self._weight = model.weight_n
        # measurement plausibility limits and landing constants as plain floats (hot path)
        lim, lp = cfg.measurement, cfg.landing
        self._lim = (
            lim.gap_min_m,
            lim.gap_max_m,
            lim.hoist_position_min_m,
            lim.hoist_position_max_m,
            lim.max_abs_hoist_speed_m_s,
            lim.min_rope_force_n,
            lim.max_rope_force_factor,
            lim.max_abs_heel_rad,
        )
        # speed margins beyond which the braking bound `max_viable_change` exceeds the
        # acceleration limit (so it need not be evaluated): dmax + sum_i max(dmax - i*j, 0)
        self._far = _braking_speed(self._du_max, self._ddu)
        ql = QPLimits.from_config(cfg)
        self._far_qp = _braking_speed(self._du_max, ql.ddu_max_m_s)
        # the solver's accuracy: a clip or a slack below it is the solver's tolerance (a clip
        # is still applied: the command meets the limit exactly), beyond it a flag. DAQP
        # solves to ~1e-7; OSQP (ADMM) to its tolerances
        acc = cfg.solver.constraint_margin_m_s
        if cfg.backend == "osqp":
            acc = max(acc, 10.0 * max(cfg.solver.osqp_eps_abs, cfg.solver.osqp_eps_rel))
        self._clip_tol = max(_CLIP_TOL, acc)
        self._slack_tol = max(_SLACK_TOL, acc)
        self._rate_max = lim.max_abs_heel_rate_rad_s
        self._timing_tol = lim.timing_tolerance
        self._stale_s = lim.stale_timeout_s
        self._k_rope = lp.rope_stiffness_n_m
        self._tau0 = cfg.hoist.drive_lag_s  # the configured drive lag (> 0, validated)
        self._lag_f_max = cfg.estimator.drive_lag_max_factor
        self._lag_replan = cfg.estimator.drive_lag_replan_factor
        #: the drive lag of the plan's (the QP's) model: the configured one until a flagged
        #: drive's identified lag replaces it (`_replan_for_lag`)
        self._tau_plan = self._tau0
        self._lag_replans = 0
        self._contact_window_s = lp.plan_contact_window_s
        # a predicted contact is used while the plan it came from could still be held
        self._td_memory_s = (lim.max_plan_hold_steps + 1.5) * self._dt
        self._pred_before = self._build(model.before)
        self._pred_after = self._build(model.after)
        self._pred = self._pred_before
        self.qp = LandingQP(
            self._pred, QPCost.from_config(cfg), QPLimits.from_config(cfg), cfg.horizon_steps
        )
        self._backend = make_backend(self.qp, cfg)
        self._acc_applied = 1.0  # the plan's acceleration scale in force (DRIVE_FAULT)
        self.kf: KalmanFilter = make_filter(self._pred, cfg.estimator, model.deck_sinkage_m_n)
        #: the laser-drift monitor's filter: the same model on the encoder and the
        #: inclinometer only (see ``measurement.gap_drift_*``)
        self.kf_no_laser = make_filter(self._pred, cfg.estimator, model.deck_sinkage_m_n)
        #: the plan holds the wave filter's moment estimate over the horizon (in d)
        self._wave = cfg.estimator.wave_period_s > 0.0
        self._kf_before = self.kf.prepare(self._pred_before)
        self._kf_after = self.kf.prepare(self._pred_after)
        self._x0 = np.zeros(NX)
        self._plan = np.zeros(self._N)
        # plan outputs: gap, relative velocity, speed reference at k = 0..N (the QP's maps)
        self._load_output_maps()
        self._y2 = np.zeros(3 * (self._N + 1))
        self._plan_t = read_only(np.arange(self._N + 1, dtype=np.float64) * self._dt)
        self.reset()

    def _load_output_maps(self) -> None:
        self._YxT = np.ascontiguousarray(self.qp.Yx.T)
        self._Yu = np.ascontiguousarray(self.qp.Yu)

    def _build(self, op: OperatingPoint, drive_lag_s: float | None = None) -> PredictionModel:
        lag = self._tau0 if drive_lag_s is None else drive_lag_s
        return build_prediction_model(op, self._dt, lag)

    def _use_plan_model(self, model: PredictionModel) -> None:
        """The QP, its backend and the plan's output maps on ``model`` (not the hot path)."""
        self._pred = model
        self.qp.set_model(model)
        self._backend.update_matrices()  # (keeps its acceleration scale)
        self._load_output_maps()

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> None:
        """Start a new landing: APPROACH, no estimate, zero previous command, fresh solver."""
        if self._tau_plan != self._tau0:  # the plan back on the configured drive lag
            self._tau_plan = self._tau0
            self._use_plan_model(self._pred_before)
        self._lag_replans = 0
        self.kf.set_model(self._kf_before, rebase=False)
        self._backend.reset()
        self.kf.reset()
        self.kf_no_laser.set_model(self._kf_before, rebase=False)
        self.kf_no_laser.reset()
        self.phase = Phase.APPROACH
        self._r_prev = 0.0
        self._du_prev = 0.0
        self._t_last: float | None = None
        self._started = False
        self._plan_valid = False
        self._plan_pos = 0
        self._hold = 0
        self._f_hang = self._weight
        self._f_hang_measured = False
        self._t_contact = 0.0
        self._t_transfer = 0.0
        self._f_start = self._weight
        self._weight_on_deck = 0.0
        self._t_ramp0 = 0.0
        self._T_ramp = 0.0
        self._f_hold = self._weight
        #: (ramp start s, ramp duration s, roll amplitude rad at touchdown) of the transfer
        self.transfer_plan: tuple[float, float, float] = (_NAN, _NAN, _NAN)
        self._z_released = math.nan
        self._payout_target_m = math.nan
        self._t_retension = 0.0
        self._t_above = _NAN
        self._extra_slack_m = 0.0
        #: The slack paid out at release (m; nan before), for diagnostics.
        self.release_slack_m = math.nan
        self._plan = np.zeros(self._N)
        self._plan_out: np.ndarray | None = None  # 3 (N + 1): gap, v_rel, speed reference
        self._td = (_NAN, _NAN)
        self._t_td_pred = _NAN  # absolute time of the contact the last solved plan predicted
        self._t_solved = _NAN  # time of that solve
        self.last_result: QPResult | None = None
        self._reset_monitors()

    def set_operating_points(
        self, before: OperatingPoint | None = None, after: OperatingPoint | None = None
    ) -> None:
        """Re-linearisation (a new static heel: another gantry's load, re-identified roll).

        Not for the hot path. The QP's matrices do not depend on the operating point (the
        roll enters only the vectors' gains, see `controller.qp`); the estimate is carried
        over (`KalmanFilter.set_model`).
        """
        if before is not None:
            self._pred_before = self._build(before)
            self._kf_before = self.kf.prepare(self._pred_before)
            # (a replanned drive lag is kept)
            plan = self._pred_before
            if self._tau_plan != self._tau0:
                plan = self._build(before, self._tau_plan)
            self._use_plan_model(plan)
            if self.phase != Phase.RELEASED:
                self.kf.set_model(self._kf_before, rebase=True)
            self.kf_no_laser.set_model(self._kf_before, rebase=True)
        if after is not None:
            self._pred_after = self._build(after)
            self._kf_after = self.kf.prepare(self._pred_after)
            if self.phase == Phase.RELEASED:
                self.kf.set_model(self._kf_after, rebase=True)
        self.model = dataclasses.replace(
            self.model,
            before=self._pred_before.op,
            after=self._pred_after.op,
        )

    # ------------------------------------------------------------------ backend hook
    @property
    def backend(self) -> Any:
        """The QP backend the controller solves with (`OSQPBackend`, `DAQPBackend`, or one
        installed by `set_backend`)."""
        return self._backend

    def set_backend(self, backend: Any) -> Any:
        """Install another QP backend on the controller's `LandingQP`; returns the previous one.

        For wrappers (fault injection, logging, a solver under test): ``backend`` must offer
        ``solve(x0) -> QPResult``, ``reset()``, ``update_matrices()`` and a ``qp`` attribute
        that is this controller's `LandingQP` (the same problem, so the plan's output maps
        stay valid). Not for the hot path; the warm start is the backend's own.

        Raises
        ------
        ConfigError
            If ``backend`` lacks one of those methods or solves another problem.
        """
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
        previous = self._backend
        self._backend = backend
        want, self._acc_applied = self._acc_applied, _NAN
        self._set_plan_acceleration_scale(want)  # the drive-fault scale holds on the new one
        return previous

    # ------------------------------------------------------------------ diagnostics
    @property
    def prediction_model(self) -> PredictionModel:
        """The approach prediction model (the QP's)."""
        return self._pred

    @property
    def speed_ref_plan_m_s(self) -> np.ndarray:
        """The last plan of the speed reference (m/s), shape (N,) (a copy)."""
        return self._r_prev - self._plan[0] + np.cumsum(self._plan)

    @property
    def transfer_period_s(self) -> float:
        """Duration of the load-transfer ramp (s)."""
        return self.config.landing.transfer_period_factor * self._pred_after.op.natural_period_s

    # ------------------------------------------------------------------ step
    def step(self, measurement: Measurement) -> Command:
        """One controller tick; never raises (see the module docstring)."""
        t0 = _perf_counter()
        try:
            return self._step(measurement, t0)
        except Exception:  # the last line of defence: step() must not raise
            logger.exception("LandingController.step: internal error; safe command returned")
            try:
                return self._emergency(t0)
            except Exception:  # pragma: no cover - pure float math below
                r = min(max(self._r_prev, self._v_lo), self._v_hi)
                if not math.isfinite(r):
                    r = 0.0
                return Command(r, self.phase, Status.SOLVER_FAILED, fallback=True)

    def _emergency(self, t0: float) -> Command:
        self._plan_valid = False
        du = self._toward(0.0)
        return self._finish(du, _F_INTERNAL | _F_DECEL, t0, 0.0, 0, 0.0, True)

    # ------------------------------------------------------------------ measurement checks
    def _read(self, m: Any) -> tuple[float, float, float, float, float, float, float, int]:
        """The fields of ``m`` as floats (nan where missing or implausible) and the flags."""
        g_lo, g_hi, z_lo, z_hi, v_max, f_lo, f_factor, heel_max = self._lim
        flags = 0
        t = _field(m, "time_s")
        if t is None or not -_HUGE < t < _HUGE:
            flags |= _F_BAD_TIME
            t = _NAN
        gap = _field(m, "gap_m")
        if gap is None:
            if getattr(m, "gap_m", 0.0) is None:  # the sensor gave nothing: a dropout
                flags |= _F_GAP_DROPOUT
            else:
                flags |= _F_BAD_GAP
            gap = _NAN
        elif gap != gap:
            flags |= _F_GAP_DROPOUT
        elif not g_lo <= gap <= g_hi:
            flags |= _F_BAD_GAP
            gap = _NAN
        z = _field(m, "hoist_position_m")
        if z is None or not z_lo <= z <= z_hi:
            flags |= _F_BAD_POSITION
            z = _NAN
        v = _field(m, "hoist_speed_m_s")
        if v is None or not -v_max <= v <= v_max:
            flags |= _F_BAD_SPEED
            v = _NAN
        f = _field(m, "rope_force_n")
        if f is None:
            flags |= _F_BAD_ROPE_FORCE
            f = _NAN
        elif f == f and not f_lo <= f <= f_factor * max(self._f_hang, self._weight):
            flags |= _F_BAD_ROPE_FORCE
            f = _NAN
        heel = _field(m, "heel_rad")
        if heel is None:
            flags |= _F_BAD_HEEL
            heel = _NAN
        elif heel == heel and not -heel_max <= heel <= heel_max:
            flags |= _F_BAD_HEEL
            heel = _NAN
        rate = _field(m, "heel_rate_rad_s") if hasattr(m, "heel_rate_rad_s") else _NAN
        if rate is None:
            flags |= _F_BAD_HEEL_RATE
            rate = _NAN
        elif rate == rate and not -self._rate_max <= rate <= self._rate_max:
            flags |= _F_BAD_HEEL_RATE
            rate = _NAN
        return t, gap, z, v, f, heel, rate, flags

    # ------------------------------------------------------------------ the tick
    def _step(self, m: Measurement, t0: float) -> Command:
        t, gap, z, v, f, heel, rate, flags = self._read(m)
        lp = self.config.landing
        phase = self.phase

        # ---- time: the filter predicts over the real interval between the time stamps
        steps = 1
        substeps = 0
        dts = 0.0
        reinit = False
        if flags & _F_BAD_TIME:
            return self._fallback_command(flags, t0)
        t_last = self._t_last
        if t_last is not None:
            if not t > t_last:
                return self._fallback_command(flags | _F_STALE, t0)
            dts = t - t_last
            ratio = dts / self._dt
            if abs(ratio - 1.0) > self._timing_tol:
                flags |= _F_JITTER
            if ratio != 1.0:
                steps, substeps = self.kf.split_interval(dts)
                if steps > _MAX_PREDICT_STEPS:
                    steps, substeps = _MAX_PREDICT_STEPS, 0
            if dts > self._stale_s:
                reinit = True
        self._t_last = t

        # ---- sensor and drive monitors (frozen laser, drive tracking)
        if phase is Phase.APPROACH or phase is Phase.TOUCHDOWN:
            if gap == gap and self._frozen_gap(gap, t, dts):
                flags |= _F_GAP_FROZEN
                gap = _NAN  # not used: the filter runs on the encoder and the model
            if self._gap_drift:
                flags |= _F_GAP_DRIFT
                gap = _NAN
            if self.kf.initialized and not reinit:
                flags |= self._drive_monitor(v, dts)
        else:
            self._dm_v = _NAN
            if self._drive_fault:
                flags |= _F_DRIVE_FAULT

        # ---- estimator
        kf = self.kf
        contact_phase = phase is Phase.TOUCHDOWN or phase is Phase.LOAD_TRANSFER
        f_ok = f == f
        if contact_phase:
            if f_ok:
                w = self._f_hang - f
                self._weight_on_deck = min(max(w, 0.0), self._weight)
        elif phase is Phase.APPROACH:
            self._weight_on_deck = 0.0
        if not kf.initialized or reinit:
            if z != z:
                return self._fallback_command(flags | _F_NOT_INIT, t0)
            v_init = v if v == v else self._r_prev
            kf.initialize(z, v_init)
            if self._heel_seen:
                self.kf_no_laser.initialize(z, v_init)
            flags |= _F_EST_RESET
            if not self._started:
                # bumpless start from the measured speed, unless a command went out already
                self._started = True
                r0 = v_init
                if r0 > self._v_hi or r0 < self._v_lo:
                    flags |= _F_SPEED_CLIPPED
                    r0 = min(max(r0, self._v_lo), self._v_hi)
                self._r_prev = r0
                self._du_prev = 0.0
            gap_used = gap if phase is not Phase.RELEASED else _NAN
            if contact_phase and f_ok and gap_used == gap_used:
                gap_used -= self._weight_on_deck / self._k_rope  # see below
            if gap_used == gap_used or heel == heel or rate == rate:
                out = kf.filter_step(
                    self._r_prev, 0.0, 0, gap_used, _NAN, _NAN, heel, rate, self._weight_on_deck
                )
                flags |= _outcome_flags(out)
        elif phase is Phase.RELEASED:
            # the container rests on the deck: nothing measures it any more; the roll estimate
            # is extrapolated (the RELEASED commands use the rope force and the encoder)
            kf.extrapolate(self._r_prev, 0.0, steps)
        else:
            moment = -self._weight_on_deck * self.model.before.moment_arm_m
            g_eff = gap
            if contact_phase and f_ok and gap == gap:
                # the encoder follows the rope end: in contact it runs below the container by
                # the relieved rope stretch
                g_eff = gap - self._weight_on_deck / self._k_rope
            out = kf.filter_step(
                self._r_prev,
                moment,
                steps,
                g_eff,
                z,
                v,
                heel,
                rate,
                self._weight_on_deck,
                substeps,
            )
            if out:
                flags |= _outcome_flags(out)
            if phase is Phase.APPROACH or phase is Phase.TOUCHDOWN:
                if heel == heel and not self._heel_seen:  # an inclinometer: start the monitor
                    self._heel_seen = True
                    if z == z:
                        self.kf_no_laser.initialize(z, v if v == v else self._r_prev)
                if self._heel_seen:
                    flags |= self._drift_monitor(moment, steps, z, v, heel, rate, substeps, t, gap)
        if not kf.is_finite:  # cannot happen with finite inputs; be safe anyway
            kf.reset()
            return self._fallback_command(flags | _F_EST_RESET | _F_NOT_INIT, t0)

        # ---- hanging force (filtered while clearly in the air)
        gap_ok = gap == gap
        if phase is Phase.APPROACH and f_ok and (not gap_ok or gap > lp.liftoff_gap_m):
            if not self._f_hang_measured:
                self._f_hang = f
                self._f_hang_measured = True
            else:
                self._f_hang += min(1.0, self._dt / 1.0) * (f - self._f_hang)
        f_drop = f_ok and f <= (1.0 - lp.touchdown_force_drop_fraction) * self._f_hang

        # ---- phases
        # contact evidence: the laser gap first; the rope force (which also dips when the
        # container accelerates downwards or bounces on the ropes) only with the gap small or,
        # during a gap dropout, with the estimated gap small
        gap_contact = gap_ok and gap <= lp.contact_gap_m
        if gap_ok or self._t_gap != self._t_gap:
            self._t_gap = t
        if phase is Phase.APPROACH:
            # (a noisy sample may declare it a little early: TOUCHDOWN then closes at the
            # touchdown speed until the laser confirms the contact)
            if gap_contact or (not gap_ok and f_drop and kf.gap_m() <= lp.contact_gap_m):
                self.phase = Phase.TOUCHDOWN
                self._t_contact = t
                self._plan_valid = False
            elif (not gap_ok and self._blind_close(t)) or (
                self._drive_fault and kf.gap_m() < self.config.measurement.blind_gap_margin_m
            ):
                # the gap has not been measured for a while and may be small: creep down on
                # the pessimistic estimate and let the rope force confirm the contact
                self.phase = Phase.TOUCHDOWN
                self._t_contact = t
                self._plan_valid = False
                self._blind = True
        elif phase is Phase.TOUCHDOWN:
            # evidence must hold for touchdown_confirm_s without interruption (a light
            # container's rope force dips by a few per cent when it bounces on the ropes)
            evidence = (f_drop and (gap_contact or not gap_ok)) or (not f_ok and gap_contact)
            lift = lp.liftoff_gap_m
            if self._blind:  # a creep from blind_gap_margin_m: lifted off only above it
                lift += self.config.measurement.blind_gap_margin_m
            if gap_ok and gap > lift:
                self._blind = False
                self.phase = Phase.APPROACH
                flags |= _F_LIFTOFF
            elif not evidence:
                self._t_contact = t
            elif t - self._t_contact >= lp.touchdown_confirm_s - 1e-9:
                self._blind = False
                self.phase = Phase.LOAD_TRANSFER
                self._t_transfer = t
                self._f_start = self._f_hang
                self._plan_transfer(t, f if f_ok else _NAN)
        elif phase is Phase.LOAD_TRANSFER:
            held = f_ok and f >= (1.0 - 0.5 * lp.touchdown_force_drop_fraction) * self._f_hang
            if gap_ok and gap > lp.liftoff_gap_m:
                self.phase = Phase.APPROACH
                flags |= _F_LIFTOFF
            elif held and t - self._t_transfer >= lp.touchdown_confirm_s:
                # the ropes carry the whole load again: the container is not resting on the
                # deck; press again
                self.phase = Phase.TOUCHDOWN
                self._t_contact = t
                flags |= _F_LIFTOFF
            else:
                t_end = self._t_ramp0 + self._T_ramp
                if t >= t_end - 1e-9:
                    f_end = self._f_start - self._weight
                    thr = f_end + lp.release_force_fraction * self._weight
                    if (f_ok and f <= thr) or (not f_ok and t >= t_end + lp.touchdown_confirm_s):
                        self._release(z, t)

        # ---- command
        phase = self.phase
        if phase is Phase.APPROACH:
            return self._mpc_command(flags, t0)
        if phase is Phase.TOUCHDOWN:
            closing = lp.touchdown_press_speed_m_s
            if self._blind:
                # the approach envelope on the pessimistic gap (estimate less 3 sigma)
                flags |= _F_BLIND
                g_pess = kf.gap_m() - 3.0 * kf.gap_std_m() + self._lag_shift_m(float(kf.x[4]))
                # (at no more than _BLIND_GAIN_1_S: without the laser the estimate drifts, and
                # the deck-side gain of the approach envelope would turn that into speed)
                k_blind = min(lp.envelope_gain_1_s, _BLIND_GAIN_1_S)
                blind = lp.touchdown_speed_m_s + k_blind * max(g_pess, 0.0)
                if blind > closing:
                    closing = blind
            elif gap_ok and gap > lp.contact_gap_m and lp.touchdown_speed_m_s > closing:
                # until the laser confirms the contact, close at the envelope's touchdown
                # speed (a noisy sample at the contact gap must not leave the last
                # centimetres to the slower press)
                closing = lp.touchdown_speed_m_s
            target = kf.deck_speed_m_s() - closing
            if self._drive_stuck:
                target = self._v_meas
            du = self._toward(target)
            return self._finish(du, flags, t0, 0.0, 0, 0.0, False)
        if phase is Phase.LOAD_TRANSFER:
            T = self._T_ramp
            tau = t - self._t_ramp0
            f_end = self._f_start - self._weight
            if tau < 0.0:  # waiting for the roll phase: hold the force of the touchdown
                f_ref = self._f_hold
                df_ref = 0.0
            elif T > 0.0 and tau < T:
                f_ref = self._f_hold + (f_end - self._f_hold) * tau / T
                df_ref = (f_end - self._f_hold) / T
            else:
                f_ref = f_end
                df_ref = 0.0
            v_deck = kf.deck_speed_m_s() + self.model.deck_sinkage_m_n * df_ref
            k_rope = self._k_rope
            if f_ok:
                target = v_deck + (df_ref + lp.force_gain_1_s * (f_ref - f)) / k_rope
            else:
                target = v_deck + df_ref / k_rope
                flags |= _F_ROPE_MISSING
            if gap_ok and gap > lp.contact_gap_m:
                target = max(target, v_deck)  # never pay out while the laser sees a gap
            du = self._toward(target)
            return self._finish(du, flags, t0, 0.0, 0, 0.0, False)
        # RELEASED: lower the hook by the slack decided at release, then hold; more slack if
        # the rope takes load again anyway
        if f_ok:
            # the rope takes load again: above a threshold clear of the load cell's noise, for
            # release_retension_s, and at most release_extra_slack_max_m of extra slack in all
            thr = self._f_start - self._weight + lp.release_retension_fraction * self._weight
            if f > thr:
                if self._t_above != self._t_above:
                    self._t_above = t
                if (
                    t - self._t_above >= lp.release_retension_s
                    and t - self._t_retension >= self._dt * 5
                    and self._extra_slack_m + lp.release_slack_margin_m
                    <= lp.release_extra_slack_max_m + 1e-12
                ):
                    self._payout_target_m -= lp.release_slack_margin_m
                    self._extra_slack_m += lp.release_slack_margin_m
                    self._t_retension = t
            else:
                self._t_above = _NAN
        target = 0.0
        if z == z:
            self._z_released = z
        remaining = self._z_released - self._payout_target_m
        if remaining > 0.0:
            target = -min(
                lp.release_payout_speed_m_s,
                math.sqrt(self._du_max / self._dt * remaining),  # braking at half a_max
            )
        du = self._toward(target)
        return self._finish(du, flags, t0, 0.0, 0, 0.0, False)

    def _plan_transfer(self, t_s: float, f_n: float) -> None:
        """When and how fast the rope force ramps down (at the start of LOAD_TRANSFER).

        Untimed: a ramp of ``transfer_period_factor`` roll periods from now (one period leaves
        no free oscillation of the linear roll). Timed (``transfer_timing``, with a roll of
        amplitude ``a`` about the static heel present): a ramp of the moment over ``T`` moves
        the equilibrium by ``dh`` (the static heel change still to come) and leaves the
        oscillation ``-dh S(T) cos(w (t - t_m))`` about it, ``S = sin(wT/2)/(wT/2)``, ``t_m`` the
        ramp's midpoint. With ``|dh S(T)|`` equal to the amplitude at ``t_m`` and ``t_m`` at the
        phase where the two are opposite, the transfer cancels the roll. Both branches of
        ``S`` (positive for ``wT < 2 pi``, negative up to ``4 pi``) are tried; the one that
        ends first wins. A roll larger than ``|dh S(transfer_min_s)|`` is reduced, not
        cancelled.
        """
        lp = self.config.landing
        f_end = self._f_start - self._weight
        f_hold = f_n if f_n == f_n else self._f_start * (1.0 - lp.touchdown_force_drop_fraction)
        f_hold = min(max(f_hold, f_end), self._f_start)
        self._f_hold = f_hold
        self._t_ramp0 = t_s
        self._T_ramp = self.transfer_period_s
        self.transfer_plan = (t_s, self._T_ramp, _NAN)
        if not lp.transfer_timing or self._weight <= 0.0:
            self._f_hold = self._f_start  # the untimed ramp starts at the hanging force
            return
        before, after = self._pred_before.op, self._pred_after.op
        frac = (f_hold - f_end) / self._weight  # the part of the weight still to transfer
        dh = (after.heel_rad - before.heel_rad) * frac
        x = self.kf.x
        e = float(x[0] - x[2])  # roll about the present equilibrium (with the steady moment)
        w = 2.0 * math.pi / after.natural_period_s
        zeta = after.damping_ratio
        a = math.hypot(e, float(x[1]) / w)
        if a < lp.transfer_min_roll_rad or abs(dh) < 1e-9 or a > 2.0 * abs(dh):
            # nothing to cancel, or too little weight to cancel much of it (a light
            # container on a rolling ship): the untimed ramp
            self._f_hold = self._f_start
            return
        phi = math.atan2(float(x[1]) / w, e)  # e(t) = a cos(w (t - t_c) - phi)
        best: tuple[float, float, float] | None = None
        for branch in (1, 2):
            T = lp.transfer_min_s
            t_m = t_s + 0.5 * T
            for _ in range(3):  # the amplitude at t_m decays with the damping: iterate
                a_m = a * math.exp(-zeta * w * (t_m - t_s))
                T = _ramp_duration(a_m / abs(dh), w, branch, lp.transfer_min_s)
                if T != T:
                    break
                s_T = math.sin(0.5 * w * T) / (0.5 * w * T)
                psi = 0.0 if dh * s_T > 0.0 else math.pi  # the free phase to meet at t_m
                k0 = (w * (t_s + 0.5 * T - t_s) - phi - psi) / (2.0 * math.pi)
                t_m = t_s + (phi + psi + 2.0 * math.pi * math.ceil(k0)) / w
            if T != T:
                continue
            end = t_m + 0.5 * T
            if best is None or end < best[0] + best[1]:
                best = (t_m - 0.5 * T, T, a)
        if best is not None:
            self._t_ramp0, self._T_ramp = best[0], best[1]
            self.transfer_plan = best

    def _release(self, z_m: float, t_s: float) -> None:
        """Enter RELEASED: the estimator switches to the precomputed loaded model (no matrices
        are built; the QP keeps the approach model, which RELEASED does not use), and the slack
        to pay out is fixed: the deck's largest rise above its present height over the roll the
        filter estimates about the loaded static heel, ``|c| a - c e`` for the deviation ``e``
        and the amplitude ``a = sqrt(e^2 + (p/w)^2)``, times ``release_slack_factor``, plus
        ``release_slack_margin_m``."""
        lp = self.config.landing
        self.phase = Phase.RELEASED
        self._weight_on_deck = self._weight
        kf = self.kf
        kf.set_model(self._kf_after, rebase=True)
        op = self._pred_after.op
        x = kf.x
        e = float(x[0] - x[2])  # deviation from the equilibrium (with the steady moment)
        w = 2.0 * math.pi / op.natural_period_s
        a = math.hypot(e, float(x[1]) / w)
        c = op.deck_slope_m_rad
        rise = max(0.0, abs(c) * a - c * e)
        slack = lp.release_slack_factor * rise + lp.release_slack_margin_m
        z = z_m if z_m == z_m else float(x[3])
        self._z_released = z
        self._payout_target_m = z - slack
        self.release_slack_m = slack
        self._t_retension = t_s
        self._t_above = _NAN
        self._extra_slack_m = 0.0

    # ------------------------------------------------------------------ monitors
    def _reset_monitors(self) -> None:
        """Forget the frozen-laser, blind-approach and drive-tracking monitors."""
        self._fz_ref = _NAN  # the reading a streak of equal readings started with
        self._fz_t0 = _NAN
        self._fz_motion = 0.0  # gap motion expected from the encoder and the deck over it
        self._gap_frozen = False
        self._gap_drift = False  # the laser drifts: not used until reset
        self._heel_seen = False  # an inclinometer reading has arrived (the monitor runs)
        self._dr_t_bad = _NAN  # since when the two gap estimates disagree
        self._t_gap = _NAN  # last time a gap reading was used
        self._blind = False
        self._dm_v = _NAN  # the drive model's speed (m/s)
        self._dm_t_bad = _NAN  # since when the residual is beyond the threshold
        self._drive_fault = False
        self._drive_stuck = False
        self._v_meas = 0.0
        self._set_plan_acceleration_scale(1.0)
        # the drive lag identified online (`_identify_lag`): least-squares sums and the estimate
        self._lag_v = _NAN  # the encoder speed of the previous sample
        self._lag_sxy = 0.0
        self._lag_sxx = 0.0
        self._lag_dts = self._dt  # the interval of the last sample used

    def _frozen_gap(self, gap: float, t: float, dts: float) -> bool:
        """Whether the laser reading ``gap`` is frozen (see ``measurement.frozen_gap_*``).

        A streak of readings within ``frozen_gap_tolerance_m`` of its first one is frozen once
        it has lasted ``frozen_gap_window_s`` and the gap should have moved by more than
        ``frozen_gap_min_motion_m`` over it: the encoder speed minus the estimated deck speed,
        integrated over the streak. It stays frozen until the reading changes.
        """
        lim = self.config.measurement
        ref = self._fz_ref
        if ref == ref and abs(gap - ref) <= lim.frozen_gap_tolerance_m:
            kf = self.kf
            if kf.initialized:
                self._fz_motion += (float(kf.x[4]) - kf.deck_speed_m_s()) * dts
            if (
                not self._gap_frozen
                and t - self._fz_t0 >= lim.frozen_gap_window_s - 1e-9
                and abs(self._fz_motion) > lim.frozen_gap_min_motion_m
            ):
                self._gap_frozen = True
                logger.warning("laser gap frozen at %.3f m since t = %.2f s", ref, self._fz_t0)
        else:
            self._fz_ref = gap
            self._fz_t0 = t
            self._fz_motion = 0.0
            self._gap_frozen = False
        return self._gap_frozen

    def _drift_monitor(
        self,
        moment: float,
        steps: int,
        z: float,
        v: float,
        heel: float,
        rate: float,
        substeps: int,
        t: float,
        gap: float,
    ) -> int:
        """The laser against the gap from the encoder and the inclinometer (see
        ``measurement.gap_drift_*``); `GAP_DRIFT` once confirmed."""
        ref = self.kf_no_laser
        if not ref.initialized:
            return 0
        ref.filter_step(self._r_prev, moment, steps, _NAN, z, v, heel, rate, 0.0, substeps)
        if not ref.is_finite:  # pragma: no cover - finite inputs
            ref.initialize(z, v)
            return 0
        if self._gap_drift or gap != gap or self.phase is not Phase.APPROACH:
            return 0
        lim = self.config.measurement
        kf = self.kf
        closing = kf.deck_speed_m_s() - float(kf.x[4])
        if abs(closing) > lim.gap_drift_max_closing_speed_m_s:
            self._dr_t_bad = _NAN
            return 0
        diff = kf.gap_m() - ref.gap_m()
        sigma = math.sqrt(kf.gap_std_m() ** 2 + ref.gap_std_m() ** 2)
        if abs(diff) <= lim.gap_drift_sigma * sigma + lim.gap_drift_margin_m:
            self._dr_t_bad = _NAN
            return 0
        if self._dr_t_bad != self._dr_t_bad:
            self._dr_t_bad = t
        if t - self._dr_t_bad < lim.gap_drift_confirm_s - 1e-9:
            return 0
        logger.warning(
            "laser gap disagrees with the encoder and the inclinometer by %.3f m (t = %.2f s): "
            "not used for the rest of the landing",
            diff,
            t,
        )
        self._gap_drift = True
        kf.x[:] = ref.x
        kf.P = ref.P
        return _F_GAP_DRIFT

    def _blind_close(self, t: float) -> bool:
        """No gap reading for ``blind_gap_timeout_s`` and the pessimistic estimated gap (less
        three standard deviations) within ``blind_gap_margin_m``."""
        lim = self.config.measurement
        if not t - self._t_gap > lim.blind_gap_timeout_s:
            return False
        kf = self.kf
        return kf.gap_m() - 3.0 * kf.gap_std_m() < lim.blind_gap_margin_m

    def _drive_monitor(self, v: float, dts: float) -> int:
        """Drive tracking: the encoder speed against a drive model driven by the commands.

        The model ``v_m' = (r - v_m)/tau + (v - v_m)/T`` (``tau`` the configured drive lag,
        ``r`` the reference sent, ``T`` = ``estimator.drive_monitor_time_constant_s``) follows
        the commands and is pulled towards the encoder slowly; a drive that follows its
        reference keeps the residual ``v - v_m`` at the noise. A residual beyond
        ``drive_fault_speed_error_m_s`` against the direction the model accelerates, held for
        ``drive_fault_confirm_s``, flags the drive (``DRIVE_FAULT``; sticky until `reset`):
        the plan's acceleration bounds are scaled by ``drive_fault_acceleration_fraction``.
        While the residual exceeds ``drive_hold_speed_error_m_s`` the drive does not follow at
        all (stuck, braking, saturated): the reference ramps towards the measured speed (a
        stuck drive gets a stop; no wind-up) until the residual is back below
        ``drive_fault_speed_error_m_s``.
        """
        ep = self.config.estimator
        if v != v or not dts > 0.0:
            return _F_DRIVE_FAULT if self._drive_fault else 0
        vm = self._dm_v
        if vm != vm:
            self._dm_v = v
            return _F_DRIVE_FAULT if self._drive_fault else 0
        r = self._r_prev
        tau = self.config.hoist.drive_lag_s
        a = math.exp(-dts / tau) if tau > 0.0 else 0.0
        demand = r - vm  # the direction the model accelerates
        vm = r + (vm - r) * a  # exact lag over dts with r held
        vm += (v - vm) * min(1.0, dts / ep.drive_monitor_time_constant_s)
        self._dm_v = vm
        res = v - vm
        # (against the demanded acceleration; while held, any large residual keeps it)
        bad = abs(res) > ep.drive_fault_speed_error_m_s and (
            res * demand < 0.0 or self._drive_stuck
        )
        t = self._t_last if self._t_last is not None else 0.0
        if bad:
            if self._dm_t_bad != self._dm_t_bad:
                self._dm_t_bad = t
            if t - self._dm_t_bad >= ep.drive_fault_confirm_s - 1e-9:
                if not self._drive_fault:
                    logger.warning("hoist drive does not follow the reference (t = %.2f s)", t)
                    self._drive_fault = True
                    self._set_plan_acceleration_scale(ep.drive_fault_acceleration_fraction)
            # (hysteresis: held until the residual is back below the fault threshold)
            self._drive_stuck = t - self._dm_t_bad >= ep.drive_fault_confirm_s - 1e-9 and (
                self._drive_stuck or abs(res) > ep.drive_hold_speed_error_m_s
            )
        else:
            self._dm_t_bad = _NAN
            self._drive_stuck = False
        self._v_meas = v
        self._identify_lag(v, r, dts)
        return _F_DRIVE_FAULT if self._drive_fault else 0

    def _identify_lag(self, v: float, r: float, dts: float) -> None:
        """The drive's lag from the encoder: the least-squares sums of
        ``v_(k+1) - r = alpha (v_k - r)`` with ``r`` the reference held over the sample (see
        ``estimator.drive_lag_max_factor``; the lag itself: `drive_lag_estimate_s`)."""
        v_prev = self._lag_v
        self._lag_v = v
        if v_prev != v_prev or self._lag_f_max <= 1.0 or self._drive_stuck:
            return
        e0 = v_prev - r
        if abs(e0) < _LAG_MIN_ERROR_M_S:
            return
        self._lag_sxy = _LAG_FORGET * self._lag_sxy + (v - r) * e0
        self._lag_sxx = _LAG_FORGET * self._lag_sxx + e0 * e0
        self._lag_dts = dts

    @property
    def drive_lag_estimate_s(self) -> float:
        """The drive's lag identified from the encoder (s), in ``[1, drive_lag_max_factor]``
        times ``hoist.drive_lag_s`` (the configured lag until a sample is used)."""
        tau0, f_max = self._tau0, self._lag_f_max
        if not self._lag_sxx > 0.0:
            return tau0
        alpha = self._lag_sxy / self._lag_sxx
        if alpha <= 0.0:
            return tau0
        if alpha >= math.exp(-self._lag_dts / (f_max * tau0)):
            return f_max * tau0
        return min(max(-self._lag_dts / math.log(alpha), tau0), f_max * tau0)

    def _lag_shift_m(self, v: float) -> float:
        """How much further (m, negative: down) the flagged drive takes the container than
        the configured lag predicts, at speed ``v`` towards the held reference."""
        if not self._drive_fault:
            return 0.0
        return (v - self._r_prev) * (self.drive_lag_estimate_s - self._tau_plan)

    def _replan_for_lag(self) -> None:
        """Rebuild the QP on the identified drive lag when it differs from the plan's by
        ``estimator.drive_lag_replan_factor`` (a flagged drive; at most three times per
        landing; not the hot path: the QP's construction)."""
        if self._lag_replans >= _MAX_LAG_REPLANS or self._drive_stuck:
            return
        tau = self.drive_lag_estimate_s
        f = self._lag_replan
        if self._tau_plan / f < tau < self._tau_plan * f:
            return
        self._lag_replans += 1
        logger.warning(
            "hoist drive lag identified as %.3f s (configured %.3f s): the plan's model is "
            "rebuilt on it",
            tau,
            self._tau0,
        )
        self._tau_plan = tau
        self._use_plan_model(self._build(self._pred_before.op, tau))

    def _set_plan_acceleration_scale(self, scale: float) -> None:
        """Scale the acceleration bounds of the QP's plan (vectors only, no matrix is built):
        the backend's `set_acceleration_scale` (a wrapper installed by `set_backend` is looked
        through, ``inner``; a backend without the method keeps its bounds)."""
        if scale == self._acc_applied:
            return
        b = self._backend
        while not hasattr(b, "set_acceleration_scale") and hasattr(b, "inner"):
            b = b.inner
        setter = getattr(b, "set_acceleration_scale", None)
        if setter is None:
            self._acc_applied = 1.0
            return
        setter(scale)
        self._acc_applied = scale

    @property
    def drive_fault(self) -> bool:
        """Whether the drive-tracking monitor has flagged the drive (until `reset`)."""
        return self._drive_fault

    @property
    def plan_acceleration_scale(self) -> float:
        """The factor on the plan's acceleration bounds in force (1 unless the drive is
        flagged)."""
        return self._acc_applied

    # ------------------------------------------------------------------ approach
    def _mpc_command(self, flags: int, t0: float) -> Command:
        if self._drive_stuck:  # a drive that does not follow: the reference to its speed
            self._plan_valid = False
            du = self._toward(self._v_meas)
            return self._finish(du, flags | _F_DECEL, t0, 0.0, 0, 0.0, True)
        if self._drive_fault:
            self._replan_for_lag()
        x = self.kf.x
        x0 = self._x0
        x0[0] = x[0]
        x0[1] = x[1]
        x0[2] = x[2] + x[5] if self._wave else x[2]
        x0[3] = x[3] - self._pred.op.deck_height_m + self._lag_shift_m(x[4])
        x0[4] = x[4]
        x0[5] = self._r_prev
        # the QP's hard constraints are feasible iff the previous change can still be braked at
        # the (QP's) jerk limit before the speed limit: sum_{i>=1} max(|du_prev| - i*j, 0) <=
        # margin, i.e. |du_prev| <= max_viable_change(margin, j) + j; otherwise start from less
        du_prev = self._du_prev
        ql = self.qp.limits
        j = ql.ddu_max_m_s
        # (a clamp within the solver's accuracy is its tolerance or round-off of a plan that
        # ends exactly on the bound, not flagged)
        if du_prev > 0.0 and ql.speed_max_m_s - self._r_prev < self._far_qp:
            cap = max_viable_change(ql.speed_max_m_s - self._r_prev, j) + j
            if du_prev > cap:
                if du_prev - cap > self._clip_tol:
                    flags |= _F_JERK_RELAXED
                du_prev = cap
        elif du_prev < 0.0 and self._r_prev - ql.speed_min_m_s < self._far_qp:
            cap = max_viable_change(self._r_prev - ql.speed_min_m_s, j) + j
            if -du_prev > cap:
                if -du_prev - cap > self._clip_tol:
                    flags |= _F_JERK_RELAXED
                du_prev = -cap
        scale = self.plan_acceleration_scale
        if scale < 1.0:
            # reduced acceleration bounds (a drive fault): the first change must be reachable
            # from the previous one at the jerk limit (the command's guard keeps the real one)
            cap = ql.du_max_m_s * scale + j
            if du_prev > cap:
                du_prev = cap
                flags |= _F_JERK_RELAXED
            elif du_prev < -cap:
                du_prev = -cap
                flags |= _F_JERK_RELAXED
        x0[6] = du_prev
        # past the contact the previous plan predicted (plus a window) the envelope and the
        # floor give way to the contact cap (see LandingQP; vectors only)
        t_now = self._t_last if self._t_last is not None else 0.0
        free_from = None
        t_td = self._t_td_pred
        if t_td == t_td and t_now - self._t_solved <= self._td_memory_s:
            k_free = (t_td - t_now + self._contact_window_s) / self._dt
            if k_free < self._N:
                free_from = max(1, int(math.ceil(k_free - 1e-9)))
        be = self._backend
        res = be.solve(x0) if free_from is None else be.solve(x0, free_from)
        self.last_result = res
        st = res.status
        if st is QPStatus.FAILED or st is QPStatus.TIMEOUT:
            flags |= _F_SOLVER_FAILED
            if st is QPStatus.TIMEOUT:
                flags |= _F_SOLVER_TIMEOUT
            return self._fallback_command(flags, t0, res.solve_time_s, res.iterations)
        if st is QPStatus.INACCURATE:
            flags |= _F_SOLVER_INACCURATE
        slack = res.gap_slack_m
        if res.envelope_slack_m_s > slack:
            slack = res.envelope_slack_m_s  # (m/s over one second)
        if slack > self._slack_tol:
            flags |= _F_SLACK
        else:
            slack = 0.0
        plan = res.du_m_s  # a fresh copy: the plan is kept as is
        self._plan = plan
        self._plan_valid = True
        self._plan_pos = 0
        self._hold = 0
        self._plan_outputs(x0, plan)
        self._t_solved = t_now
        td_t = self._td[0]
        self._t_td_pred = t_now + td_t if td_t == td_t else _NAN
        return self._finish(
            float(plan[0]), flags, t0, res.solve_time_s, res.iterations, slack, False, True
        )

    def _plan_outputs(self, x0: np.ndarray, du: np.ndarray) -> None:
        """The predicted gap and speed-reference plan, and the predicted touchdown.

        One array ``Yx x0 + Yu du`` (the QP's output maps) holds the gap, the relative velocity
        and the speed reference at k = 0..N; the command's arrays are read-only views of it.
        """
        n1 = self._N + 1
        y = np.dot(x0, self._YxT)
        np.dot(self._Yu, du, out=self._y2)
        y += self._y2
        y.setflags(write=False)
        self._plan_out = y
        gap = y[:n1]
        # first sample k >= 1 at or below zero gap, interpolated from k - 1
        k = int((gap <= 0.0).argmax())
        if k == 0 or gap[k] > 0.0:
            self._td = (_NAN, _NAN)
            return
        g0, g1 = float(gap[k - 1]), float(gap[k])
        w = g0 / (g0 - g1) if g0 > g1 else 1.0
        v0, v1 = float(y[n1 + k - 1]), float(y[n1 + k])
        self._td = ((k - 1 + w) * self._dt, v0 + w * (v1 - v0))

    # ------------------------------------------------------------------ fallbacks and limits
    def _fallback_command(
        self, flags: int, t0: float, solve_time: float = 0.0, iterations: int = 0
    ) -> Command:
        if (
            self.phase is Phase.APPROACH
            and self._plan_valid
            and self._hold < self.config.measurement.max_plan_hold_steps
            and self._plan_pos + 1 < self._N
        ):
            self._plan_pos += 1
            self._hold += 1
            du = float(self._plan[self._plan_pos])
            return self._finish(
                du, flags | _F_PLAN_HELD, t0, solve_time, iterations, 0.0, True, True
            )
        self._plan_valid = False
        target = 0.0
        if (
            self.phase is Phase.TOUCHDOWN or self.phase is Phase.LOAD_TRANSFER
        ) and self.kf.initialized:
            target = self.kf.deck_speed_m_s()
            if not math.isfinite(target):
                target = 0.0
        du = self._toward(target)
        return self._finish(du, flags | _F_DECEL, t0, solve_time, iterations, 0.0, True)

    def _toward(self, target_m_s: float) -> float:
        """A change of the reference towards ``target_m_s`` within accel, jerk and speed limits."""
        r, up, ddu, dmax = self._r_prev, self._du_prev, self._ddu, self._du_max
        if not math.isfinite(target_m_s):
            target_m_s = 0.0
        target = min(max(target_m_s, self._v_lo), self._v_hi)
        e = target - r
        # the largest change from which the jerk limit can still stop at the target (<= |e|)
        if e >= 0.0:
            u = min(dmax, max_viable_change(e, ddu))
        else:
            u = -min(dmax, max_viable_change(-e, ddu))
        # jerk window around the previous change, then the hard limits (in _finish)
        return min(max(u, up - ddu), up + ddu)

    def _finish(
        self,
        du: float,
        flags: int,
        t0: float,
        solve_time: float,
        iterations: int,
        slack: float,
        fallback: bool,
        keep_plan: bool = False,
    ) -> Command:
        """The final guard: every command within the speed, acceleration and jerk limits.

        The change ``du`` is clamped to the acceleration limit and to what can still be braked
        at the jerk limit before the speed limit (`max_viable_change`; this keeps the speed
        limit now and later), then to the jerk window around the previous change. From a
        viable previous command (every command this guard lets out is one) the jerk window
        always meets the other two; if it did not, speed and acceleration win and
        ``JERK_EXCEEDED`` is set. A clip beyond round-off sets ``ACCEL_CLIPPED`` (acceleration
        or jerk) or ``SPEED_CLIPPED``.
        """
        if not keep_plan:
            self._plan_valid = False
        if du != du or du == _INF or du == -_INF:
            du = 0.0
            flags |= _F_INTERNAL
        r, up, ddu, dmax = self._r_prev, self._du_prev, self._ddu, self._du_max
        tol = self._clip_tol
        # acceleration, then speed with braking at the jerk limit
        e_hi = self._v_hi - r
        e_lo = r - self._v_lo
        far = self._far
        if e_hi >= far:
            hi = dmax
        else:
            hi = max_viable_change(e_hi, ddu) if e_hi > 0.0 else e_hi
            if hi > dmax:
                hi = dmax
        if e_lo >= far:
            lo = -dmax
        else:
            lo = -max_viable_change(e_lo, ddu) if e_lo > 0.0 else -e_lo
            if lo < -dmax:
                lo = -dmax
        if du > hi:
            if du - hi > tol:
                flags |= _F_ACCEL_CLIPPED if hi == dmax else _F_SPEED_CLIPPED
            du = hi
        elif du < lo:
            if lo - du > tol:
                flags |= _F_ACCEL_CLIPPED if lo == -dmax else _F_SPEED_CLIPPED
            du = lo
        # jerk window (a state braking exactly at the jerk limit sits on the edge of the
        # viable set: the two bounds then agree up to round-off, _EDGE_TOL)
        j_hi = up + ddu
        j_lo = up - ddu
        if du > j_hi:
            if j_hi >= lo:
                if du - j_hi > tol:
                    flags |= _F_ACCEL_CLIPPED
                du = j_hi
            else:
                du = lo
                if lo - j_hi > _EDGE_TOL:
                    flags |= _F_JERK_EXCEEDED
        elif du < j_lo:
            if j_lo <= hi:
                if j_lo - du > tol:
                    flags |= _F_ACCEL_CLIPPED
                du = j_lo
            else:
                du = hi
                if j_lo - hi > _EDGE_TOL:
                    flags |= _F_JERK_EXCEEDED
        r = r + du
        if r > self._v_hi:  # round-off of the closed form
            r = self._v_hi
        elif r < self._v_lo:
            r = self._v_lo
        du = r - self._r_prev
        if keep_plan and flags & (_F_ACCEL_CLIPPED | _F_SPEED_CLIPPED):
            self._plan_valid = False
        self._r_prev = r
        self._du_prev = du
        self._started = True  # once a command is out, the next ones continue from it
        if flags & (_F_PLAN_HELD | _F_DECEL | _F_INTERNAL):
            fallback = True
        po = self._plan_out
        if keep_plan and po is not None:
            pos = self._plan_pos
            n1 = self._N + 1
            td_t, td_v = self._td
            # (views of the read-only output array; a held plan shifted by its steps)
            pt = self._plan_t[: n1 - pos] if pos else self._plan_t
            pg = po[pos:n1]
            ps = po[2 * n1 + pos : 3 * n1]
            if pos:
                td_t -= pos * self._dt
                if not td_t > 0.0:
                    td_t = td_v = _NAN
        else:
            pt = pg = ps = NO_PLAN
            td_t = td_v = _NAN
        return Command(
            r,
            self.phase,
            _status(flags),
            fallback,
            solve_time,
            _perf_counter() - t0,
            iterations,
            slack,
            flags,
            td_t,
            td_v,
            pt,
            pg,
            ps,
        )


def _ramp_duration(ratio: float, w: float, branch: int, t_min: float) -> float:
    """The ramp duration ``T`` with ``|S(T)| = ratio``, ``S = sin(x)/x``, ``x = w T/2``.

    Branch 1: ``x`` in (0, pi] (``S`` from 1 down to 0); a ratio above ``S(t_min)`` gives
    ``t_min``. Branch 2: ``x`` in (pi, 4.4934] (``S`` from 0 down to its minimum -0.2172); nan
    when the ratio is beyond it. Bisection (pure floats).
    """
    x_min = 0.5 * w * t_min
    if branch == 1:
        lo, hi = 1e-12, math.pi
        if ratio >= math.sin(max(x_min, 1e-12)) / max(x_min, 1e-12) or x_min >= math.pi:
            return t_min if x_min < math.pi else _NAN
        lo = max(lo, x_min)
        for _ in range(60):  # S decreasing on (0, pi)
            mid = 0.5 * (lo + hi)
            if math.sin(mid) / mid > ratio:
                lo = mid
            else:
                hi = mid
    else:
        lo, hi = max(math.pi, x_min), 4.493409457909064
        if lo >= hi or ratio > -math.sin(hi) / hi:
            return _NAN
        for _ in range(60):  # |S| increasing on (pi, 4.4934)
            mid = 0.5 * (lo + hi)
            if -math.sin(mid) / mid < ratio:
                lo = mid
            else:
                hi = mid
    return 2.0 * 0.5 * (lo + hi) / w


def _field(m: Any, name: str) -> float | None:
    """``m.name`` as a float (``nan`` stays ``nan``); None if missing or not a real number."""
    try:
        v = getattr(m, name)
    except Exception:
        return None
    if type(v) is float:
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    try:
        return float(v)
    except (TypeError, ValueError, OverflowError):
        return None


def _outcome_flags(out: int) -> int:
    """`StepFlag` bits for the estimator's `filter_step` result."""
    flags = 0
    if out & (REJECTED_BIT[Sensor.POSITION] | REJECTED_BIT[Sensor.SPEED]):
        flags |= _F_HOIST_OUTLIER
    if out & REJECTED_BIT[Sensor.GAP]:
        flags |= _F_GAP_OUTLIER
    if out & (REJECTED_BIT[Sensor.HEEL] | REJECTED_BIT[Sensor.HEEL_RATE]):
        flags |= _F_HEEL_OUTLIER
    if out & (RESET_BIT[Sensor.GAP] | RESET_BIT[Sensor.HEEL] | RESET_BIT[Sensor.HEEL_RATE]):
        flags |= _F_EST_RESET
    return flags


def _status(flags: int) -> Status:
    """The single most important status of a step's flags."""
    if not flags:
        return Status.OK
    if flags & (_F_SOLVER_FAILED | _F_INTERNAL):
        return Status.SOLVER_FAILED
    if flags & _F_DRIVE_FAULT:
        return Status.DRIVE_FAULT
    if flags & _F_STALE:
        return Status.STALE_MEASUREMENT
    if flags & _BAD:
        return Status.BAD_MEASUREMENT
    if flags & _LIMITED:
        return Status.COMMAND_LIMITED
    if flags & _F_GAP_DROPOUT:
        return Status.GAP_DROPOUT
    if flags & _OUTLIER:
        return Status.OUTLIER_REJECTED
    if flags & _F_SOLVER_INACCURATE:
        return Status.SOLVER_INACCURATE
    if flags & _F_SLACK:
        return Status.CONSTRAINT_SLACK
    return Status.OK


class LandingMPC(LandingController):
    """The landing MPC built from ship data: ``LandingMPC(ship, landing_point, config)``.

    Parameters
    ----------
    ship : ship_model.Ship
        The ship before the container is landed.
    landing_point : LandingPoint
        Where the container lands (ship axes, surface above the keel), its mass, and the roll
        parameters.
    config : MPCConfig, optional
        Default ``MPCConfig()``.

    Notes
    -----
    The roll model is linearised (CasADi, in ``ship_model``) here, at the two static heels
    (before and after the container's weight is on the ship); ``step()`` calls no CasADi.
    """

    def __init__(
        self, ship: Any, landing_point: LandingPoint, config: MPCConfig | None = None
    ) -> None:
        if not isinstance(landing_point, LandingPoint):
            raise ConfigError(
                f"landing_point: expected a LandingPoint, got {type(landing_point).__name__}"
            )
        cfg = MPCConfig() if config is None else config
        self.ship = ship
        self.landing_point = landing_point
        self._extra_moment_n_m = 0.0
        super().__init__(cfg, landing_model_from_ship(ship, landing_point))

    def update_heeling_moment(self, extra_moment_n_m: float) -> None:
        """A known external heeling moment changed (e.g. another gantry's load), N*m.

        Call it when the moment is applied: the model is re-linearised about the new static
        heel (not for the hot path: CasADi); the QP's vector maps and the estimator's matrices
        are replaced, the QP's matrices are unchanged (the roll is not a QP variable).
        """
        moment = require_range("extra_moment_n_m", extra_moment_n_m, unit="N*m")
        lm = landing_model_from_ship(self.ship, self.landing_point, extra_moment_n_m=moment)
        self._extra_moment_n_m = moment
        self.set_operating_points(lm.before, lm.after)


def from_landing_task(task: Any) -> LandingMPC:
    """Build a `LandingMPC` from a simulator landing task (duck-typed; used by ``sim``).

    Reads ``task.ship``, ``roll_params``, ``x_m``, ``y_m``, ``surface_height_m``,
    ``water_level_m``, ``container_height_m``, ``container_mass_kg``, ``control_period_s``,
    ``controller_config`` (a dict in the `MPCConfig` TOML layout) and, when the config does
    not set them: ``dt_s`` from ``control_period_s`` (with ``horizon_steps`` keeping the default
    horizon of 5 s) and the hoist limits ``task.hoist.max_speed_m_s`` / ``max_accel_m_s2``.
    """
    raw: dict[str, Any] = dict(getattr(task, "controller_config", None) or {})
    cfg = MPCConfig.from_dict(raw)
    if "dt_s" not in raw and getattr(task, "control_period_s", None) is not None:
        dt = float(task.control_period_s)
        n = cfg.horizon_steps
        if "horizon_steps" not in raw:  # keep the default horizon in seconds
            n = min(400, max(10, int(round(MPCConfig().horizon_s / dt))))
        cfg = dataclasses.replace(cfg, dt_s=dt, horizon_steps=n)
    hoist = getattr(task, "hoist", None)
    given = raw.get("hoist", {}) if isinstance(raw.get("hoist", {}), dict) else {}
    changes: dict[str, float] = {}
    if hoist is not None:
        vmax = getattr(hoist, "max_speed_m_s", None)
        amax = getattr(hoist, "max_accel_m_s2", None)
        if vmax is not None and "max_lowering_speed_m_s" not in given:
            changes["max_lowering_speed_m_s"] = float(vmax)
        if vmax is not None and "max_hoisting_speed_m_s" not in given:
            changes["max_hoisting_speed_m_s"] = float(vmax)
        if amax is not None and "max_acceleration_m_s2" not in given:
            changes["max_acceleration_m_s2"] = float(amax)
    if changes:
        cfg = dataclasses.replace(cfg, hoist=dataclasses.replace(cfg.hoist, **changes))
    point = LandingPoint(
        x_m=task.x_m,
        y_m=task.y_m,
        z_m=task.surface_height_m,
        mass_kg=task.container_mass_kg,
        water_level_m=task.water_level_m,
        container_height_m=getattr(task, "container_height_m", 2.59),
        roll_params=task.roll_params,
    )
    return LandingMPC(task.ship, point, cfg)
