"""The landing MPC: one controller tick as a pipeline of stages.

`LandingController` wires the stages; each is a module with its own state and ``reset()``:

====================  ==================================================  =========================
stage                 what it does                                        module
====================  ==================================================  =========================
measurement check     fields -> checked floats and flags; time stamps     `controller.measurement`
                      -> the interval to predict over
monitors              frozen laser, laser drift, scanner bias, blind      `controller.monitors`
                      gap, the laser's trust in the estimate, drive
                      tracking and lag; flags and requests
ship-motion observer  the Kalman filter: deck, container, roll            `controller.observer`
phase supervisor      APPROACH -> TOUCHDOWN -> LOAD_TRANSFER -> RELEASED  `controller.supervisor`
planner               the approach QP and its plan                        `controller.planner`
load transfer         the touchdown press, the force ramp, the release    `controller.transfer`
command guard         speed, acceleration and jerk limits                 `controller.guard`
====================  ==================================================  =========================

A monitor that wants another stage changed returns a `Request`; `LandingController._apply`
carries them all out. `LandingController` takes a `LandingModel` (`controller.landing_model`)
and needs no ship data; `LandingMPC` builds that model from a ``ship_model.Ship`` and a
`LandingPoint` (CasADi linearisation at construction, never in ``step()``).

Robustness
----------
``step()`` never raises. A bad field is ignored for that step (``BAD_MEASUREMENT`` and a
``StepFlag``), a ``nan`` gap is a dropout (the filter predicts through it), a bad or
non-advancing time stamp skips the estimator. When no fresh plan exists the command follows the
last good plan for up to ``measurement.max_plan_hold_steps`` steps, then decelerates towards
zero speed (in contact phases: towards the deck speed) under the acceleration and, where
possible, the jerk limit. Every command passes the guard: finite, inside the speed limits, the
change from the previous command inside the acceleration limit; any clip sets a flag and the
status ``COMMAND_LIMITED``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import deque
from typing import Any

import numpy as np

from controller.config import MPCConfig
from controller.estimator import Sensor, WaveKalmanFilter, make_filter
from controller.guard import CommandGuard, max_viable_change
from controller.interface import NO_PLAN, Command, Measurement, Phase, Status, make_command
from controller.landing_model import (
    LandingModel,
    LandingPoint,
    check_point_on_ship,
    landing_model_from_ship,
)
from controller.measurement import (
    CheckedMeasurement,
    MeasurementCheck,
    SampleClock,
    SampleInterval,
)
from controller.monitors import (
    BlindGapMonitor,
    DriveMonitor,
    FrozenGapMonitor,
    GapDriftMonitor,
    GapTrustMonitor,
    Request,
    ScanBiasMonitor,
)
from controller.observer import ShipMotionObserver
from controller.planner import Planner
from controller.prediction import OperatingPoint, PredictionModel
from controller.qp import LandingQP, QPResult
from controller.ship_state import MomentSchedule
from controller.status import (
    F_ACCEL_CLIPPED,
    F_BAD_TIME,
    F_BLIND,
    F_DECEL,
    F_EST_RESET,
    F_GAP_DRIFT,
    F_GAP_FROZEN,
    F_GAP_OUTLIER,
    F_INTERNAL,
    F_LIFTOFF,
    F_NOT_INIT,
    F_PLAN_HELD,
    F_SPEED_CLIPPED,
    F_STALE,
    F_SWELL,
    STATUS_FLAGS,
    outcome_flags,
    status_of,
)
from controller.supervisor import PhaseSupervisor, Transition
from controller.swell import SwellDetector
from controller.transfer import LoadTransfer
from ship_model.errors import ConfigError, require_range

__all__ = [
    "LandingController",
    "LandingMPC",
    "LandingModel",
    "LandingPoint",
    "landing_model_from_ship",
    "max_viable_change",
]

logger = logging.getLogger(__name__)

_NAN = math.nan
_isnan = math.isnan
_S_GAP = int(Sensor.GAP)
_perf_counter = time.perf_counter
# (the members as module constants: an enum class attribute costs ~0.1 us a read, a global
# ~10 ns)
_APPROACH = Phase.APPROACH
_TOUCHDOWN = Phase.TOUCHDOWN
_LOAD_TRANSFER = Phase.LOAD_TRANSFER
_RELEASED = Phase.RELEASED
_NO_TRANSITION = Transition.NONE
_OK = Status.OK
#: Clips that leave the plan: a command the guard changed is not the plan's (not held later).
_PLAN_BREAKING_CLIPS = F_ACCEL_CLIPPED | F_SPEED_CLIPPED
#: Flags that make a command a fallback.
_FALLBACK_FLAGS = F_PLAN_HELD | F_DECEL | F_INTERNAL
#: The swell periods the detector looks for (s), and the F ratio a line must pass
#: (`controller.swell`).
SWELL_MIN_PERIOD_S = 4.0
SWELL_MAX_PERIOD_S = 30.0
SWELL_F_THRESHOLD = 20.0
#: Ticks stepped at construction before the final `reset` (`LandingController._warm_up`), and
#: by the primer at every `reset` (`LandingController._prime`).
WARM_UP_TICKS = 3


class LandingController:
    """Landing MPC on a `LandingModel` (see the module docstring).

    Parameters
    ----------
    config : MPCConfig
    model : LandingModel
    solver_time_limit_s : float, optional
        The QP solver's wall-time limit instead of ``config.solve_deadline_s`` (s, > 0; see
        `controller.planner.Planner`).

    Raises
    ------
    ConfigError
        On a bad configuration or model (naming the field).
    """

    #: The heel record `step` keeps (`LandingMPC`'s, for `identified`; None: none): (time s,
    #: measured heel rad, phase) of each tick with a heel reading.
    _heel_log: deque[tuple[float, float, int]] | None = None

    def __init__(
        self, config: MPCConfig, model: LandingModel, *, solver_time_limit_s: float | None = None
    ) -> None:
        if not isinstance(config, MPCConfig):
            raise ConfigError(f"config: expected an MPCConfig, got {type(config).__name__}")
        if not isinstance(model, LandingModel):
            raise ConfigError(f"model: expected a LandingModel, got {type(model).__name__}")
        self.config = config
        self.model = model
        self._weight_n = model.weight_n
        self._rope_stiffness_n_m = config.landing.rope_stiffness_n_m
        self._fault_acceleration_fraction = config.estimator.drive_fault_acceleration_fraction
        # the stages
        self.measurement_check = MeasurementCheck(config)
        self.clock = SampleClock(config)
        self.planner = Planner(
            config, model.before, model.after, solver_time_limit_s=solver_time_limit_s
        )
        planner = self.planner
        self.observer = ShipMotionObserver(config, planner.hanging, model.deck_sinkage_m_n)
        self._hanging_filter_model = self.observer.prepare(planner.hanging)
        self._loaded_filter_model = self.observer.prepare(planner.loaded)
        self.frozen_gap = FrozenGapMonitor(config)
        self.gap_drift = GapDriftMonitor(
            config, make_filter(planner.hanging, config.estimator, model.deck_sinkage_m_n)
        )
        self.blind_gap = BlindGapMonitor(config)
        self.gap_trust = GapTrustMonitor(config)
        self.scan_bias = ScanBiasMonitor(config)
        self.drive = DriveMonitor(config)
        self.supervisor = PhaseSupervisor(config, self._weight_n)
        self.transfer = LoadTransfer(config, self._weight_n, model.deck_sinkage_m_n)
        self.guard = CommandGuard(config)
        # swell found without a forecast (controller.swell): the detector, and the filter the
        # landing starts on (restored by reset)
        self.swell = _swell_detector(config, planner.hanging)
        roll = planner.hanging.op.roll
        #: static heel deviation per N*m of known moment (rad/(N*m)), b2 / -a21
        self._moment_heel_rad_n_m = float(np.asarray(roll.B)[1, 0]) / -float(
            np.asarray(roll.A)[1, 0]
        )
        #: other cranes' announced moments against the controller's clock (`set_known_moments`)
        self._known_moments: MomentSchedule | None = None
        self._known_heel_rad_n_m = self._moment_heel_rad_n_m
        #: the plan's samples (s from the tick): the deck's, and the moment's (the middle of
        #: each step, over which the plan holds it)
        self._horizon_time_s = np.arange(config.horizon_steps + 1) * config.dt_s
        self._horizon_mid_s = self._horizon_time_s + 0.5 * config.dt_s
        self._base_filter = (
            self.observer.filter,
            self._hanging_filter_model,
            self._loaded_filter_model,
        )
        self._wave_switched = False
        #: a swell found before this landing (`carry_swell`): (period s, amplitude rad, time
        #: found s), taken at the first step of every landing if not older than
        #: ``estimator.swell_prior_max_age_s``
        self._swell_prior: tuple[float, float, float] | None = None
        self._swell_prior_pending = False
        #: the private controller `reset` steps at rest (``solver.prime_on_reset``): the same
        #: config and model, with no primer of its own; None: off
        self._primer: LandingController | None = None
        self.reset()
        if config.solver.prime_on_reset:  # (after the first reset: `_warm_up`'s reset primes)
            self._primer = LandingController(
                dataclasses.replace(
                    config, solver=dataclasses.replace(config.solver, prime_on_reset=False)
                ),
                model,
                solver_time_limit_s=solver_time_limit_s,
            )
        self._warm_up()

    def _rest_measurement(self, k: int) -> Measurement:
        """Tick ``k`` of a container hanging at rest high above the deck: twice the horizon's
        reach at the speed limit, measured by the laser, the encoder and the load cell."""
        cfg, before = self.config, self.model.before
        lim = self.planner.qp.limits
        reach_m = max(abs(lim.speed_min_m_s), abs(lim.speed_max_m_s)) * cfg.horizon_s
        gap_m = 2.0 * reach_m + 1.0
        return Measurement(
            time_s=k * cfg.dt_s,
            gap_m=gap_m,
            hoist_position_m=before.deck_height_m + gap_m,
            hoist_speed_m_s=0.0,
            rope_force_n=self._weight_n,
        )

    def _warm_up(self) -> None:
        """Step `WARM_UP_TICKS` ticks at rest (`_rest_measurement`), then `reset`: the first
        real step after construction runs code that has run before (the interpreter's
        specialised bytecode, numba's dispatch, both DAQP workspaces, the filter's
        initialisation) instead of paying for it (controller/README.md §5).

        `reset` then restores every stage (the same measurements after `reset` give
        bit-identical commands, and `tests/controller/test_mpc.py` compares a warmed and an
        unwarmed controller).
        """
        for k in range(WARM_UP_TICKS):
            LandingController.step(self, self._rest_measurement(k))
        self.reset()

    def _prime(self) -> None:
        """Step the primer (``solver.prime_on_reset``) `WARM_UP_TICKS` ticks at rest from its
        own reset: the landing's first step after this `reset` then runs code that has just
        run, in the caches whatever ran before the reset left cold (controller/README.md §5,
        "The first step"). This controller's state is not touched."""
        primer = self._primer
        if primer is None:
            return
        primer.reset()
        for k in range(WARM_UP_TICKS):
            LandingController.step(primer, primer._rest_measurement(k))

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> None:
        """Start a new landing: APPROACH, no estimate, zero previous command, fresh solver,
        the configured filter and no swell found; then the primer's ticks (`_prime`)."""
        self.planner.reset()
        obs = self.observer
        if self._wave_switched:
            base, self._hanging_filter_model, self._loaded_filter_model = self._base_filter
            obs.use_filter(base, carry=False)
            self._wave_switched = False
        if self.swell is not None:
            self.swell.reset()
        self._swell_prior_pending = self._swell_prior is not None
        self._commanded = False  # no step() since reset: `observe` may run
        obs.set_model(self._hanging_filter_model, rebase=False)
        obs.reset()
        ref = self.gap_drift.reference
        ref.set_model(self._hanging_filter_model, rebase=False)
        ref.reset()
        self.gap_drift.reset_state()
        obs.scan.reset()
        self.scan_bias.reset()
        self.frozen_gap.reset()
        self.blind_gap.reset()
        self.gap_trust.reset()
        self.drive.reset()
        self.supervisor.reset()
        self.transfer.reset()
        self.guard.reset()
        self.clock.reset()
        self._prime()

    def set_operating_points(
        self, before: OperatingPoint | None = None, after: OperatingPoint | None = None
    ) -> None:
        """Re-linearisation (a new static heel: another gantry's load, re-identified roll).

        Not for the hot path. The QP's matrices do not depend on the operating point (the
        roll enters only the vectors' gains, see `controller.qp`); the estimate is carried
        over (`KalmanFilter.set_model`).
        """
        planner, obs = self.planner, self.observer
        released = self.supervisor.phase is Phase.RELEASED
        planner.set_operating_points(before, after)
        if before is not None:
            self._hanging_filter_model = obs.prepare(planner.hanging)
            if not released:
                obs.set_model(self._hanging_filter_model, rebase=True)
            self.gap_drift.reference.set_model(self._hanging_filter_model, rebase=True)
        if after is not None:
            self._loaded_filter_model = obs.prepare(planner.loaded)
            if released:
                obs.set_model(self._loaded_filter_model, rebase=True)
        self.model = dataclasses.replace(
            self.model, before=planner.hanging.op, after=planner.loaded.op
        )
        roll = planner.hanging.op.roll
        self._known_heel_rad_n_m = float(np.asarray(roll.B)[1, 0]) / -float(
            np.asarray(roll.A)[1, 0]
        )

    # ------------------------------------------------------------------ known moments
    def set_known_moments(self, schedule: MomentSchedule | None) -> None:
        """Known external heeling moments (N*m) against the controller's clock (the
        measurements' ``time_s``): the other cranes' announced load transfers
        (`controller.ship_state.ShipStateService.moment_schedule`), relative to the condition
        the model is built on. None (or an all-zero schedule): none known.

        Not for the hot path, but cheap (no matrices change): kept across `reset`. On every
        tick the observer takes the moment at the tick's time as a known input (with the
        weight on deck's), so its disturbance estimate keeps only the unknown part; the plan
        takes the schedule sampled over its horizon (the moment at the middle of each sample,
        `Planner.solve`'s ``known_moment_n_m``: it sees a ramp starting ahead of it). A
        schedule with a deck offset (`MomentSchedule.deck_offset_m`, the transfers' heave and
        trim at the landing point) moves the plan's deck by its change from the tick on
        (``deck_offset_m``); the observer tracks the deck as measured (a static rise fed to it
        as known made busy_ship's touchdowns harder where the heave and pitch modes lag or
        overshoot it). The load transfer's roll timing is taken about the equilibrium under
        the moment.

        Raises
        ------
        ConfigError
            If ``schedule`` is neither None nor a `MomentSchedule`.
        """
        if schedule is not None and not isinstance(schedule, MomentSchedule):
            raise ConfigError(
                f"schedule: expected a MomentSchedule or None, got {type(schedule).__name__}"
            )
        self._known_moments = None if schedule is None or schedule.is_zero else schedule

    @property
    def known_moments(self) -> MomentSchedule | None:
        """The known moments in use (`set_known_moments`), None if none."""
        return self._known_moments

    def _roll_about_equilibrium(self, time_s: float) -> tuple[float, float]:
        """The observer's roll about the equilibrium, with the known moment's static heel."""
        roll, rate = self.observer.roll_about_equilibrium()
        known = self._known_moments
        if known is not None:
            roll -= self._known_heel_rad_n_m * known.at(time_s)
        return roll, rate

    # ------------------------------------------------------------------ backend hook
    @property
    def backend(self) -> Any:
        """The QP backend the controller solves with (`OSQPBackend`, `DAQPBackend`, or one
        installed by `set_backend`)."""
        return self.planner.backend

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
        return self.planner.set_backend(backend)

    # ------------------------------------------------------------------ diagnostics
    @property
    def phase(self) -> Phase:
        """The landing's phase (`PhaseSupervisor`)."""
        return self.supervisor.phase

    @property
    def qp(self) -> LandingQP:
        """The approach QP (`Planner`)."""
        return self.planner.qp

    @property
    def prediction_model(self) -> PredictionModel:
        """The approach prediction model (the QP's)."""
        return self.planner.model

    @property
    def last_result(self) -> QPResult | None:
        """The last QP result (None before the first solve after `reset`)."""
        return self.planner.last_result

    @property
    def speed_ref_plan_m_s(self) -> np.ndarray:
        """The last plan of the speed reference (m/s), shape (N,) (a copy)."""
        plan = self.planner.plan
        return self.guard.speed_ref_m_s - plan[0] + np.cumsum(plan)

    @property
    def transfer_period_s(self) -> float:
        """Duration of the untimed load-transfer ramp (s)."""
        return self.config.landing.transfer_period_factor * self.planner.loaded.op.natural_period_s

    @property
    def transfer_plan(self) -> tuple[float, float, float]:
        """(ramp start s, ramp duration s, roll amplitude rad at touchdown) of the transfer."""
        return self.transfer.plan

    @property
    def release_slack_m(self) -> float:
        """The slack paid out at release (m; nan before)."""
        return self.transfer.release_slack_m

    @property
    def swell_period_s(self) -> float:
        """The swell period found in the observed roll (s; `controller.swell`), nan if none
        was found since `reset` or the detector is off (``estimator.swell_detection``, or a
        configured ``estimator.wave_period_s``)."""
        return math.nan if self.swell is None else self.swell.period_s

    @property
    def wave_filter_period_s(self) -> float:
        """The period the wave filter runs at (s): the configured ``wave_period_s``, the one
        found during this approach, or 0 (no wave filter)."""
        f = self.observer.filter
        return f.params.wave_period_s if isinstance(f, WaveKalmanFilter) else 0.0

    @property
    def drive_fault(self) -> bool:
        """Whether the drive-tracking monitor has flagged the drive (until `reset`)."""
        return self.drive.fault

    @property
    def drive_lag_estimate_s(self) -> float:
        """The drive's lag identified from the encoder (s; `DriveMonitor.lag_estimate_s`)."""
        return self.drive.lag_estimate_s

    @property
    def plan_acceleration_scale(self) -> float:
        """The factor on the plan's acceleration bounds in force (1 unless the drive is
        flagged)."""
        return self.planner.acceleration_scale

    def carry_swell(self, *, period_s: float, amplitude_rad: float, found_time_s: float) -> bool:
        """A swell found before this landing (an earlier landing's, `LandingMPC`'s ``prior``).

        From the first step of each landing (after `reset`) whose time is at most
        ``estimator.swell_prior_max_age_s`` after ``found_time_s`` (same clock as
        ``Measurement.time_s``; a negative age, another clock, is not used), the observer runs
        the wave filter at ``period_s`` and every step carries ``StepFlag.SWELL_DETECTED``, as
        if the detector had found it; the detector keeps looking and a line it confirms
        replaces this one in `swell_period_s`. Ignored (False) when the detector is off
        (``swell_detection`` false or a configured ``wave_period_s``) or the period is not a
        finite value in the wave filter's range [2, 60] s.
        """
        if self.swell is None or not (2.0 <= period_s <= 60.0) or not math.isfinite(found_time_s):
            return False
        self._swell_prior = (float(period_s), float(amplitude_rad), float(found_time_s))
        self._swell_prior_pending = self.supervisor.phase is Phase.APPROACH and not (
            self.observer.initialized or self._wave_switched
        )
        return True

    def _take_swell_prior(self, time_s: float) -> int:
        """At a landing's first step: the carried swell's wave filter and flag, if recent."""
        self._swell_prior_pending = False
        prior, det = self._swell_prior, self.swell
        if prior is None or det is None:  # pragma: no cover - carry_swell checks
            return 0
        period_s, amplitude_rad, found_s = prior
        age_s = time_s - found_s
        max_age_s = self.config.estimator.swell_prior_max_age_s
        if not (0.0 <= age_s <= max_age_s) or max_age_s <= 0.0:
            logger.info("swell prior (%.2f s) not used: %.0f s old", period_s, age_s)
            return 0
        det.assume(period_s=period_s, amplitude_rad=amplitude_rad, found_time_s=found_s)
        self._use_wave_filter(period_s)
        return F_SWELL

    # ------------------------------------------------------------------ observe
    def observe(self, measurement: Measurement) -> int:
        """Watch the ship before the descent, the container held on the hoist; never raises.

        For the ticks between `reset` and a landing's first `step`, while the hoist stands
        still (held by the drive, not by this controller): the measurement check, the clock,
        the laser's and the drive's monitors, the observer and the swell detector run as in
        `step` (the observer predicts with a zero speed reference: the hoist is held), so the
        estimate is settled and the detector's window already spans this time when the
        descent starts; a swell found here switches the wave filter on before the first
        command. The planner, the phase supervisor and the command guard do not run: nothing
        is commanded. After the first `step` it does nothing (returns 0).

        Returns
        -------
        int
            The tick's `StepFlag` bits.
        """
        if self._commanded:
            return 0
        try:
            return self._observe_only(measurement)
        except Exception:  # observe() must not raise either
            logger.exception("LandingController.observe: internal error; estimate reset")
            self.observer.reset()
            return F_INTERNAL | F_EST_RESET

    def _observe_only(self, m: Measurement) -> int:
        """`observe`: `_step`'s stages up to the observer."""
        return self._sense(m)[2]

    def _sense(self, m: Measurement) -> tuple[CheckedMeasurement | None, float, int, bool]:
        """The tick's stages up to the observer (`step` and `observe` share them): the checked
        measurement (None when its time is bad or stale: nothing else ran), the gap the
        monitors passed on, the flags, and whether the estimate is usable."""
        sup = self.supervisor
        hanging_n, weight_n = sup.hanging_force_n, self._weight_n
        checked = self.measurement_check.check(m, weight_n if weight_n > hanging_n else hanging_n)
        flags = checked.flags
        if flags & F_BAD_TIME:
            return None, _NAN, flags, False
        interval = self.clock.advance(checked.time_s)
        if interval is None:
            return None, _NAN, flags | F_STALE, False
        flags |= interval.flags
        if self._swell_prior_pending:
            flags |= self._take_swell_prior(checked.time_s)
        phase = sup.phase
        gap_m, monitor_flags, request = self._monitor(checked, interval, phase)
        flags |= monitor_flags
        if phase is _TOUCHDOWN or phase is _LOAD_TRANSFER:
            sup.load_on_deck(checked.rope_force_n)
        flags, usable = self._observe(
            checked=checked, gap=gap_m, interval=interval, phase=phase, flags=flags
        )
        if request is not None:
            self._apply(request)
        return checked, gap_m, flags, usable

    # ------------------------------------------------------------------ step
    def step(self, measurement: Measurement) -> Command:
        """One controller tick; never raises (see the module docstring)."""
        self._commanded = True
        t0 = _perf_counter()
        try:  # the tick, stage by stage
            checked, gap_m, flags, usable = self._sense(measurement)
            if checked is None or not usable:
                command = self._fallback(flags=flags, t0=t0)
            else:
                flags |= self._supervise(checked, gap_m)
                command = self._phase_command(checked, gap_m, flags, t0)
        except Exception:  # the last line of defence: step() must not raise
            logger.exception("LandingController.step: internal error; safe command returned")
            command = self._safe_command(t0)
        log = self._heel_log
        if log is not None:  # `LandingMPC`'s heel record (here, not in an override: a call less)
            try:
                heel = float(measurement.heel_rad)
                if heel == heel:  # not nan
                    log.append((float(measurement.time_s), heel, int(command.phase)))
            except Exception:  # a malformed measurement: nothing to keep (never raises)
                pass
        return command

    def _safe_command(self, t0: float) -> Command:
        """After an internal error: towards zero speed (`_emergency`), or if even that fails,
        the last command within the speed limits."""
        try:
            return self._emergency(t0)
        except Exception:  # pragma: no cover - pure float math below
            g = self.guard
            r = min(max(g.speed_ref_m_s, g.speed_min_m_s), g.speed_max_m_s)
            if not math.isfinite(r):
                r = 0.0
            return Command(
                hoist_speed_ref_m_s=r,
                phase=self.supervisor.phase,
                status=Status.SOLVER_FAILED,
                fallback=True,
            )

    def _emergency(self, t0: float) -> Command:
        self.planner.valid = False
        change = self.guard.toward(0.0)
        return self._command(change_m_s=change, flags=F_INTERNAL | F_DECEL, t0=t0, fallback=True)

    def _monitor(
        self, checked: CheckedMeasurement, interval: SampleInterval, phase: Phase
    ) -> tuple[float, int, Request | None]:
        """The laser's and the drive's monitors: the gap the observer may use, flags, and the
        drive monitor's request."""
        if not (phase is _APPROACH or phase is _TOUCHDOWN):
            return checked.gap_m, self.drive.idle(), None
        t, gap, dt_s = checked.time_s, checked.gap_m, interval.dt_s
        flags = 0
        obs = self.observer
        if gap == gap and self.frozen_gap.update(gap_m=gap, time_s=t, dt_s=dt_s, observer=obs):
            flags = F_GAP_FROZEN
            gap = _NAN  # not used: the filter runs on the encoder and the model
        if self.gap_drift.drifting:
            flags |= F_GAP_DRIFT
            gap = _NAN
        if obs.filter.initialized and not interval.reinit:
            drive_flags, request = self.drive.update(
                checked.hoist_speed_m_s, dt_s, self.guard.speed_ref_m_s, t
            )
            return gap, flags | drive_flags, request
        return gap, flags, None

    def _observe(
        self,
        *,
        checked: CheckedMeasurement,
        gap: float,
        interval: SampleInterval,
        phase: Phase,
        flags: int,
    ) -> tuple[int, bool]:
        """The observer's update (and the laser-drift monitor's, which runs beside it); the
        flags, and whether there is a usable estimate."""
        obs, guard = self.observer, self.guard
        t, _, z, v, f, heel, rate = checked[:7]
        on_deck = self.supervisor.weight_on_deck_n
        contact_phase = phase is _TOUCHDOWN or phase is _LOAD_TRANSFER
        f_ok = not _isnan(f)
        steps, substeps = (1, 0) if interval.nominal else obs.steps(interval)
        if not obs.initialized or interval.reinit:
            if _isnan(z):
                return flags | F_NOT_INIT, False
            v_init = v if not _isnan(v) else guard.speed_ref_m_s
            obs.initialize(position_m=z, speed_m_s=v_init)
            if self.gap_drift.active:
                self.gap_drift.start(position_m=z, speed_m_s=v_init)
            flags |= F_EST_RESET
            if not guard.started:
                # bumpless start from the measured speed, unless a command went out already
                flags |= guard.start_from(v_init)
            gap_used = gap if phase is not _RELEASED else _NAN
            if contact_phase and f_ok and not _isnan(gap_used):
                gap_used -= on_deck / self._rope_stiffness_n_m  # see below
            if not (_isnan(gap_used) and _isnan(heel) and _isnan(rate)):
                flags |= obs.update(
                    speed_ref_m_s=guard.speed_ref_m_s,
                    moment_n_m=0.0,
                    steps=0,
                    substeps=0,
                    gap_m=gap_used,
                    position_m=_NAN,
                    speed_m_s=_NAN,
                    heel_rad=heel,
                    heel_rate_rad_s=rate,
                    weight_on_deck_n=on_deck,
                )
        elif phase is _RELEASED:
            # the container rests on the deck: nothing measures it any more; the roll estimate
            # is extrapolated (the RELEASED commands use the rope force and the encoder)
            known = self._known_moments
            obs.extrapolate(
                speed_ref_m_s=guard.speed_ref_m_s,
                moment_n_m=0.0 if known is None else known.at(t),
                steps=steps,
            )
            if self.swell is not None and self.swell.detected:
                flags |= F_SWELL  # a swell found stays flagged until `reset`
        else:
            moment = -on_deck * self.model.before.moment_arm_m
            if self._known_moments is not None:
                moment += self._known_moments.at(t)
            g_eff = gap
            if contact_phase and f_ok and not _isnan(gap):
                # the encoder follows the rope end: in contact it runs below the container by
                # the relieved rope stretch
                g_eff = gap - on_deck / self._rope_stiffness_n_m
            out = obs.filter_step(
                guard.speed_ref_m_s, moment, steps, g_eff, z, v, heel, rate, on_deck, substeps
            )
            obs_flags = outcome_flags(out) if out else 0
            flags |= obs_flags
            # (the filter's outputs after the sample: `KalmanFilter.io`; the estimate is
            # finite unless a stage below changes the filter: `touched`)
            finite, gap_predicted, closing = obs.sample_outputs()
            touched = False
            if phase is _APPROACH:
                residual = _NAN if _isnan(g_eff) else g_eff - gap_predicted
                trust_flags, trust_request = self.gap_trust.update(residual, closing, t)
                flags |= trust_flags
                if trust_request is not None:
                    self._apply(trust_request)
                    flags |= F_EST_RESET
                    touched = True
            readings: tuple = ()
            bias_request = None
            scan = obs.scan
            if checked.scan_y_m is not None or scan.seen:
                touched = True
                readings, scan_flags = obs.scan_readings(
                    time_s=t,
                    y_m=checked.scan_y_m,
                    z_m=checked.scan_z_m,
                    scan_time_s=checked.scan_time_s,
                    weight_on_deck_n=on_deck,
                )
                if readings and not scan.calibrated:
                    # (until its offset against the laser is estimated, the scan reaches only
                    # the laser-drift monitor's reference)
                    scan.fused()
                elif readings:
                    bias_flags, fuse, bias_request = self.scan_bias.update(
                        readings=readings,
                        filt=obs.filter,
                        laser_seen=not _isnan(g_eff),
                        laser_rejected=obs_flags & F_GAP_OUTLIER != 0,
                        approaching=phase is _APPROACH,
                        time_s=t,
                    )
                    scan_flags |= bias_flags
                    if fuse:
                        scan_flags |= obs.apply_scan(readings)
                    else:
                        readings = ()
                flags |= scan_flags | scan.absent_flag(t)
            if phase is _APPROACH or phase is _TOUCHDOWN:
                drift = self.gap_drift
                drift_steps, drift_substeps = steps, substeps
                if (not _isnan(heel) or readings) and not drift.active:  # start it
                    drift.active = True
                    if not _isnan(z):
                        drift.start(
                            position_m=z,
                            speed_m_s=v if not _isnan(v) else guard.speed_ref_m_s,
                        )
                        if _isnan(heel):
                            # started by the first fused scan, mid-descent: the reference is
                            # at this tick's encoder reading already, and predicting it over
                            # the tick would put its container v*dt low (3 cm at 0.63 m/s,
                            # read as the laser drifting). An inclinometer starts it at the
                            # approach's first tick, the hoist at rest.
                            drift_steps, drift_substeps = 0, 0
                if drift.active:
                    drift_flags, drift_request = drift.update(
                        observer=obs,
                        approaching=phase is _APPROACH,
                        speed_ref_m_s=guard.speed_ref_m_s,
                        moment_n_m=moment,
                        steps=drift_steps,
                        substeps=drift_substeps,
                        position_m=z,
                        speed_m_s=v,
                        heel_rad=heel,
                        heel_rate_rad_s=rate,
                        gap_m=gap,
                        time_s=t,
                        scan_readings=readings,
                    )
                    flags |= drift_flags
                    if drift_request is not None:
                        self._apply(drift_request)
                        touched = True
            if bias_request is not None:  # (after the laser-free filter's step of this tick)
                self._apply(bias_request)
            if self.swell is not None:
                wave_switched = self._wave_switched
                flags |= self._look_for_swell(t, moment, phase)
                touched = touched or self._wave_switched != wave_switched
            if not touched:
                if finite:
                    return flags, True
                obs.reset()
                return flags | F_EST_RESET | F_NOT_INIT, False
        if not obs.is_finite:  # cannot happen with finite inputs; be safe anyway
            obs.reset()
            return flags | F_EST_RESET | F_NOT_INIT, False
        return flags, True

    def _look_for_swell(self, time_s: float, moment_n_m: float, phase: Phase) -> int:
        """Feed the swell detector the roll about its equilibrium; once swell is found, the
        flag, and during the approach the switch to the wave filter at its period."""
        det = self.swell
        if det is None:  # pragma: no cover - the caller checks
            return 0
        x0, _, x2 = self.observer.filter.x[:3].tolist()
        det.update(time_s, x0 - x2 - self._moment_heel_rad_n_m * moment_n_m)
        if not det.detected:
            return 0
        if not self._wave_switched and phase is _APPROACH:
            self._use_wave_filter(det.period_s)
        return F_SWELL

    def _use_wave_filter(self, period_s: float) -> None:
        """Switch the observer to the wave filter at ``period_s`` (the estimate carried
        over; builds the filter's matrices: a one-off step of a few milliseconds)."""
        planner, obs = self.planner, self.observer
        params = dataclasses.replace(self.config.estimator, wave_period_s=period_s)
        f = WaveKalmanFilter(planner.hanging, params, self.model.deck_sinkage_m_n)
        hanging = f.prepare(planner.hanging)
        f.set_model(hanging, rebase=False)
        obs.use_filter(f, carry=True)
        self._hanging_filter_model = hanging
        self._loaded_filter_model = f.prepare(planner.loaded)
        self._wave_switched = True
        logger.info("swell found: the wave filter runs at %.2f s", period_s)

    def _supervise(self, checked: CheckedMeasurement, gap: float) -> int:
        """The phase supervisor's transition and what it does to the other stages; flags."""
        t = checked.time_s
        blind = self.blind_gap
        blind.update(gap == gap, t)
        transition = self.supervisor.update(
            t, gap, checked.rope_force_n, self.observer, blind, self.drive.fault, self.transfer
        )
        if transition is _NO_TRANSITION:
            return 0
        return self._enter(
            transition,
            time_s=t,
            rope_force_n=checked.rope_force_n,
            position_m=checked.hoist_position_m,
        )

    def _phase_command(
        self, checked: CheckedMeasurement, gap: float, flags: int, t0: float
    ) -> Command:
        """The command of the phase the supervisor is in."""
        sup = self.supervisor
        phase = sup.phase
        if phase is _APPROACH:
            return self._approach_command(flags=flags, t0=t0, time_s=checked.time_s)
        obs, guard = self.observer, self.guard
        t, f = checked.time_s, checked.rope_force_n
        if phase is _TOUCHDOWN:
            pessimistic_gap_m = _NAN
            if sup.blind:
                flags |= F_BLIND
                pessimistic_gap_m = self.blind_gap.pessimistic_gap_m(obs) + self._lag_shift_m(
                    obs.container_speed_m_s()
                )
            target = self.transfer.touchdown_speed_m_s(
                deck_speed_m_s=obs.deck_speed_m_s(),
                gap_m=gap,
                blind=sup.blind,
                pessimistic_gap_m=pessimistic_gap_m,
            )
            if self.drive.stuck:
                target = self.drive.measured_speed_m_s
            return self._command(change_m_s=guard.toward(target), flags=flags, t0=t0)
        if phase is _LOAD_TRANSFER:
            target, transfer_flags = self.transfer.transfer_speed_m_s(
                time_s=t,
                rope_force_n=f,
                gap_m=gap,
                deck_speed_m_s=obs.deck_speed_m_s(),
                roll=obs.roll_about_equilibrium(),
                weight_on_deck_n=sup.weight_on_deck_n,
            )
            return self._command(
                change_m_s=guard.toward(target), flags=flags | transfer_flags, t0=t0
            )
        target = self.transfer.released_speed_m_s(
            time_s=t, rope_force_n=f, position_m=checked.hoist_position_m
        )
        return self._command(change_m_s=guard.toward(target), flags=flags, t0=t0)

    # ------------------------------------------------------------------ requests, transitions
    def _apply(self, request: Request) -> None:
        """Carry out a monitor's request (the one place where a stage changes another)."""
        if request is Request.SCALE_PLAN_ACCELERATION:
            self.planner.set_acceleration_scale(self._fault_acceleration_fraction)
        elif request is Request.RESTART_WITHOUT_LASER:
            self.observer.restart_from(self.gap_drift.reference)
        elif request is Request.USE_IDENTIFIED_DRIVE_LAG:
            self.planner.use_drive_lag(self.drive.lag_estimate_s)
        elif request is Request.RESTART_REFERENCE_FROM_OBSERVER:
            self.gap_drift.restart_reference_from(self.observer.filter)
        elif request is Request.CALIBRATE_SCAN:
            self.observer.scan.calibrate(self.gap_drift.scan_heel_offset_rad)
        elif request is Request.RESET_GAP_COVARIANCE:
            self.observer.filter.reset_covariance(_S_GAP)

    def _enter(
        self, transition: Transition, *, time_s: float, rope_force_n: float, position_m: float
    ) -> int:
        """What a phase change does to the other stages; its flags."""
        if transition is Transition.CONTACT or transition is Transition.BLIND_CONTACT:
            self.planner.valid = False
            return 0
        if transition is Transition.LIFTOFF or transition is Transition.PRESS_AGAIN:
            return F_LIFTOFF
        planner, obs = self.planner, self.observer
        if transition is Transition.TRANSFER:
            self.transfer.start(
                time_s=time_s,
                rope_force_n=rope_force_n,
                hanging_force_n=self.supervisor.hanging_force_n,
                before=planner.hanging.op,
                after=planner.loaded.op,
                roll=self._roll_about_equilibrium(time_s),
            )
        elif transition is Transition.RELEASE:
            # the estimator switches to the precomputed loaded model (no matrices are built;
            # the QP keeps the approach model, which RELEASED does not use)
            obs.set_model(self._loaded_filter_model, rebase=True)
            self.transfer.release(
                time_s=time_s,
                position_m=position_m,
                estimated_height_m=obs.container_height_m(),
                after=planner.loaded.op,
                roll=self._roll_about_equilibrium(time_s),
            )
        return 0

    def _lag_shift_m(self, speed_m_s: float) -> float:
        """How much further (m) the flagged drive takes the container than the plan's model."""
        if not self.drive.fault:
            return 0.0
        return self.planner.lag_shift_m(
            speed_m_s, self.guard.speed_ref_m_s, self.drive.lag_estimate_s
        )

    # ------------------------------------------------------------------ commands
    def _approach_command(self, *, flags: int, t0: float, time_s: float) -> Command:
        planner, guard, drive = self.planner, self.guard, self.drive
        if drive.stuck:  # a drive that does not follow: the reference to its speed
            planner.valid = False
            change = guard.toward(drive.measured_speed_m_s)
            return self._command(change_m_s=change, flags=flags | F_DECEL, t0=t0, fallback=True)
        if drive.fault:  # (here, not with the monitor: the blind creep keeps the plan's lag)
            self._apply(Request.USE_IDENTIFIED_DRIVE_LAG)
        heel, rate, disturbance, height, speed = self.observer.plan_state()
        known = self._known_moments
        moments = deck = None
        if known is not None:  # sampled over the horizon (`set_known_moments`)
            moments = known.sample(time_s + self._horizon_mid_s)[0]
            if known.has_deck_offset:  # the deck's rise from now on (see above)
                deck = known.sample(time_s + self._horizon_time_s)[1]
                deck -= deck[0]
        # (a deck the laser keeps reading closer than the estimate: the plan takes the gap
        # that much shorter, `GapTrustMonitor`)
        shift = self.gap_trust.shift_m
        if drive.fault:
            shift += self._lag_shift_m(speed)
        plan = planner.solve(
            roll_state=(heel, rate, disturbance),
            height_m=height,
            height_shift_m=shift,
            speed_m_s=speed,
            speed_ref_m_s=guard.speed_ref_m_s,
            change_m_s=guard.change_m_s,
            time_s=time_s,
            known_moment_n_m=moments,
            deck_offset_m=deck,
        )
        flags |= plan.flags
        if not plan.solved:
            return self._fallback(
                flags=flags, t0=t0, solve_time_s=plan.solve_time_s, iterations=plan.iterations
            )
        return self._command(
            change_m_s=plan.change_m_s,
            flags=flags,
            t0=t0,
            solve_time_s=plan.solve_time_s,
            iterations=plan.iterations,
            slack=plan.slack,
            keep_plan=True,
        )

    def _fallback(
        self, *, flags: int, t0: float, solve_time_s: float = 0.0, iterations: int = 0
    ) -> Command:
        """No fresh plan: the last one held (APPROACH), else towards zero speed (in contact
        phases: the deck's speed)."""
        phase = self.supervisor.phase
        if phase is _APPROACH:
            held = self.planner.held_change()
            if held is not None:
                return self._command(
                    change_m_s=held,
                    flags=flags | F_PLAN_HELD,
                    t0=t0,
                    solve_time_s=solve_time_s,
                    iterations=iterations,
                    fallback=True,
                    keep_plan=True,
                )
        else:
            self.planner.valid = False
        target = 0.0
        obs = self.observer
        if (phase is _TOUCHDOWN or phase is _LOAD_TRANSFER) and obs.initialized:
            target = obs.deck_speed_m_s()
            if not math.isfinite(target):
                target = 0.0
        return self._command(
            change_m_s=self.guard.toward(target),
            flags=flags | F_DECEL,
            t0=t0,
            solve_time_s=solve_time_s,
            iterations=iterations,
            fallback=True,
        )

    def _command(
        self,
        *,
        change_m_s: float,
        flags: int,
        t0: float,
        solve_time_s: float = 0.0,
        iterations: int = 0,
        slack: float = 0.0,
        fallback: bool = False,
        keep_plan: bool = False,
    ) -> Command:
        """The guarded command of the step (`CommandGuard.limit`) with its status and plan."""
        planner = self.planner
        guard = self.guard
        flags |= guard.limit(change_m_s)
        if keep_plan:
            if flags & _PLAN_BREAKING_CLIPS:
                planner.valid = False
            plan_t, plan_gap, plan_speed, td_t, td_v = planner.command_plan()
        else:
            planner.valid = False
            plan_t = plan_gap = plan_speed = NO_PLAN
            td_t = td_v = _NAN
        return make_command(
            guard.speed_ref_m_s,
            self.supervisor.phase,
            status_of(flags) if flags & STATUS_FLAGS else _OK,
            fallback or flags & _FALLBACK_FLAGS != 0,
            solve_time_s,
            _perf_counter() - t0,
            iterations,
            slack,
            flags,
            td_t,
            td_v,
            plan_t,
            plan_gap,
            plan_speed,
        )


def _swell_detector(config: MPCConfig, model: PredictionModel) -> SwellDetector | None:
    """The swell detector on the model's natural roll (None when it is off or a wave period
    is configured)."""
    ep = config.estimator
    if not ep.swell_detection or ep.wave_period_s > 0.0:
        return None
    A = np.asarray(model.op.roll.A, dtype=float)
    wn = math.sqrt(-float(A[1, 0]))
    return SwellDetector(
        natural_period_s=2.0 * math.pi / wn,
        damping_ratio=min(max(-float(A[1, 1]) / (2.0 * wn), 0.0), 0.99),
        window_s=ep.swell_window_s,
        min_period_s=SWELL_MIN_PERIOD_S,
        max_period_s=SWELL_MAX_PERIOD_S,
        f_threshold=SWELL_F_THRESHOLD,
        min_amplitude_rad=ep.swell_min_amplitude_rad,
    )


class LandingMPC(LandingController):
    """The landing MPC built from ship data: ``LandingMPC(ship, landing_point, config)``.

    Parameters
    ----------
    ship : ship_model.Ship
        The ship before the container is landed, as booked.
    landing_point : LandingPoint
        Where the container lands (ship axes, surface above the keel), its mass, and the roll
        parameters; the point must lie on the ship (``0 <= x_m <= L``, ``|y_m| <= B/2``).
    config : MPCConfig, optional
        Default ``MPCConfig()``.
    prior : controller.identification.IdentifiedShip, optional
        What earlier landings identified (``mpc.identified``): the model is built on the ship
        and roll parameters of `controller.identification.apply_prior` (each identified value
        that is confident and differs replaces the booked one; the model's matrix values
        change, its structure does not). None (the default): the booked data.
    solver_time_limit_s : float, optional
        The QP solver's wall-time limit instead of ``config.solve_deadline_s`` (s, > 0; see
        `controller.planner.Planner`).

    Raises
    ------
    ConfigError
        If the landing point is not a `LandingPoint` or lies off the ship (naming the field
        and the ship's range).

    Notes
    -----
    The roll model is linearised (CasADi, in ``ship_model``) here, at the two static heels
    (before and after the container's weight is on the ship); ``step()`` calls no CasADi.
    ``step()`` keeps the measured heel (``Measurement.heel_rad``, an inclinometer or the deck
    scanner) and the phase of each tick since `reset`, from which `identified` learns the
    ship's condition once the container is released.
    """

    #: Most ticks of heel kept for `identified` (at 20 Hz, 50 min).
    HEEL_LOG_TICKS = 60_000

    def __init__(
        self,
        ship: Any,
        landing_point: LandingPoint,
        config: MPCConfig | None = None,
        *,
        prior: Any = None,
        solver_time_limit_s: float | None = None,
    ) -> None:
        if not isinstance(landing_point, LandingPoint):
            raise ConfigError(
                f"landing_point: expected a LandingPoint, got {type(landing_point).__name__}"
            )
        check_point_on_ship(landing_point, ship)
        cfg = MPCConfig() if config is None else config
        self.ship = ship
        self.landing_point = landing_point
        self.prior = prior
        self._model_ship, self._model_point = ship, landing_point
        if prior is not None:
            from controller.identification import apply_prior

            model_ship, params = apply_prior(
                ship, landing_point.roll_params, prior, cfg.identification
            )
            self._model_ship = model_ship
            self._model_point = dataclasses.replace(landing_point, roll_params=params)
        self._extra_moment_n_m = 0.0
        self._heel_log: deque[tuple[float, float, int]] = deque(maxlen=self.HEEL_LOG_TICKS)
        super().__init__(
            cfg,
            landing_model_from_ship(self._model_ship, self._model_point),
            solver_time_limit_s=solver_time_limit_s,
        )
        swell_s = getattr(prior, "swell_period_s", math.nan)
        if prior is not None and swell_s == swell_s:
            self.carry_swell(
                period_s=swell_s,
                amplitude_rad=prior.swell_amplitude_rad,
                found_time_s=prior.swell_time_s,
            )

    def reset(self) -> None:
        """`LandingController.reset`, and a fresh heel log."""
        super().reset()
        self._heel_log.clear()

    @property
    def model_ship(self) -> Any:
        """The ship the model is built on (the booked one, or its KG corrected by the prior)."""
        return self._model_ship

    @property
    def model_roll_params(self) -> Any:
        """The roll parameters the model is built on (the booked ones, or from the prior)."""
        return self._model_point.roll_params

    @property
    def identified(self) -> Any:
        """What this landing taught about the ship (`controller.identification`), or None.

        Computed on access (least-squares fits, not for the hot path) from the heel log: the
        record before the first contact and the one after the release
        (`controller.identification.identify_landing`, against the booked ship). None without
        a measured heel, before the release, or if a record is too short to fit.

        With known moments (`set_known_moments`), the heel they cause
        (`controller.identification.known_moment_response_rad` on the model's linear roll,
        the hanging one up to the first contact, the loaded one after) is subtracted from the
        record first: the fits then see the ship as if only this landing had changed her.

        A swell the detector found (or took from the prior, `carry_swell`) is recorded in
        ``swell_period_s``, ``swell_amplitude_rad`` and ``swell_time_s`` (the measurements'
        clock), the rest ``nan`` if the heel record gave nothing: as ``prior`` it starts the
        next landing on the wave filter at that period (controller/README.md §3).
        """
        from controller.identification import IdentifiedShip

        ship = self._identified_ship()
        det = self.swell
        if det is None or not det.detected:
            return ship
        swell: dict[str, Any] = {
            "swell_period_s": det.period_s,
            "swell_amplitude_rad": det.amplitude_rad,
            "swell_time_s": det.found_time_s,
        }
        return IdentifiedShip(**swell) if ship is None else dataclasses.replace(ship, **swell)

    def _found_swell(self) -> dict[str, float]:
        """The swell the detector found (amplitude, period), for the fits' stds; {} if none."""
        det = self.swell
        if det is None or not det.detected:
            return {}
        return {"swell_amplitude_rad": det.amplitude_rad, "swell_period_s": det.period_s}

    def _identified_ship(self) -> Any:
        """`identified` without the swell: the heel record's fits, or None."""
        from controller.identification import identify_landing, known_moment_response_rad

        log = np.array(self._heel_log, dtype=float).reshape(-1, 3)
        if log.shape[0] < 32:
            return None
        phase = log[:, 2]
        contact = np.flatnonzero(phase != int(Phase.APPROACH))
        released = np.flatnonzero(phase == int(Phase.RELEASED))
        if contact.size == 0 or released.size == 0:
            return None
        heel = log[:, 1]
        contact_s = float(log[contact[0], 0])
        known = self._known_moments
        try:
            if known is not None:
                t = log[:, 0]
                hanging, loaded = self.planner.hanging.op.roll, self.planner.loaded.op.roll
                heel = heel - known_moment_response_rad(
                    t,
                    np.array([known.at(float(ti)) for ti in t]),
                    A=hanging.A,
                    B=hanging.B,
                    switch_time_s=contact_s,
                    A_after=loaded.A,
                    B_after=loaded.B,
                )
            return identify_landing(
                ship=self.ship,
                point=self.landing_point,
                t_s=log[:, 0],
                heel_rad=heel,
                contact_time_s=contact_s,
                settled_time_s=float(log[released[0], 0]),
                params=self.config.identification,
                **self._found_swell(),
            )
        except (ConfigError, np.linalg.LinAlgError, ValueError):
            logger.warning("LandingMPC.identified: the heel record could not be fitted")
            return None

    def update_heeling_moment(self, extra_moment_n_m: float) -> None:
        """A known external heeling moment changed (e.g. another gantry's load), N*m.

        Call it when the moment is applied: the model is re-linearised about the new static
        heel (not for the hot path: CasADi); the QP's vector maps and the estimator's matrices
        are replaced, the QP's matrices are unchanged (the roll is not a QP variable).
        """
        moment = require_range("extra_moment_n_m", extra_moment_n_m, unit="N*m")
        lm = landing_model_from_ship(self._model_ship, self._model_point, extra_moment_n_m=moment)
        self._extra_moment_n_m = moment
        self.set_operating_points(lm.before, lm.after)
