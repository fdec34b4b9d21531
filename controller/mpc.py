"""The landing MPC: phases, ``step()``, measurement checks and fallbacks.

`LandingController` is the core: it takes a `LandingModel` (two operating points of the linear
roll model at the landing point: container hanging, container's weight on the ship) and needs
no ship data. `LandingMPC` builds that model from a ``ship_model.Ship``, ``RollParams`` and a
`LandingSite` (CasADi linearisation at construction, never in ``step()``).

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
    The container's weight is on the ship. The hoist keeps following the estimated deck speed
    (the rope stays just relieved while the ship rolls) and pays out further only if the rope
    force rises above the release threshold again; unlocking the spreader and hoisting away
    are the crane's sequence, outside this controller.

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
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.config import MPCConfig
from controller.estimator import KalmanFilter, Sensor
from controller.interface import Command, Measurement, Phase, Status, StepFlag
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
    "LandingSite",
    "from_landing_task",
    "landing_model_from_ship",
    "max_viable_change",
]

logger = logging.getLogger(__name__)

#: Most samples the estimator predicts across when time stamps jump (longer gaps re-initialise).
_MAX_PREDICT_STEPS = 50
#: Slack below this is solver round-off, not a violation (m, or m/s).
_SLACK_TOL = 1e-5
#: A clip smaller than this is round-off of the limits themselves (m/s).
_CLIP_TOL = 1e-9

_BAD = (
    StepFlag.BAD_TIME
    | StepFlag.BAD_GAP
    | StepFlag.BAD_POSITION
    | StepFlag.BAD_SPEED
    | StepFlag.BAD_ROPE_FORCE
    | StepFlag.BAD_HEEL
    | StepFlag.NOT_INITIALIZED
)
_LIMITED = StepFlag.SPEED_CLIPPED | StepFlag.ACCEL_CLIPPED | StepFlag.JERK_EXCEEDED
_OUTLIER = StepFlag.GAP_OUTLIER | StepFlag.HOIST_OUTLIER | StepFlag.HEEL_OUTLIER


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
class LandingSite:
    """Where the container lands.

    Parameters
    ----------
    x_m, y_m : float
        Ship-fixed position of the landing point (m): x forward from the AP, y to port.
    z_m : float
        Height of the landing surface above the keel (m), > 0.
    water_level_m : float
        Water surface above the gantry's base level (m; usually negative).
    container_height_m : float
        Height of the container (m), in (0, 10]; its centre of gravity is taken at half of it
        above the landing surface.
    """

    x_m: float
    y_m: float
    z_m: float
    water_level_m: float = 0.0
    container_height_m: float = 2.59

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "water_level_m"):
            object.__setattr__(
                self, name, require_range(f"site.{name}", getattr(self, name), unit="m")
            )
        object.__setattr__(
            self, "z_m", require_range("site.z_m", self.z_m, 0.0, None, low_inclusive=False)
        )
        h = require_range(
            "site.container_height_m", self.container_height_m, 0.0, 10.0, low_inclusive=False
        )
        object.__setattr__(self, "container_height_m", h)

    @property
    def point_m(self) -> np.ndarray:
        """The landing point ``(x, y, z)`` (m)."""
        return np.array([self.x_m, self.y_m, self.z_m])


def _operating_point(ship: Any, roll_params: Any, site: LandingSite, moment_n_m: float):
    """Linearise the roll at the static heel under ``moment_n_m`` and the deck at the site."""
    from ship_model import RollModel

    heel = float(ship.static_heel_rad(moment_n_m))
    roll = RollModel(ship, roll_params).linearize(heel)
    deck = float(ship.deck_elevation_m(site.point_m, heel, water_level_m=site.water_level_m))
    slope = deck_slope_m_rad(site.y_m, site.z_m, float(ship.draft_m), heel)
    return OperatingPoint(roll, deck, slope, site.y_m)


def landing_model_from_ship(
    ship: Any,
    roll_params: Any,
    site: LandingSite,
    container_mass_kg: float,
    *,
    extra_moment_n_m: float = 0.0,
) -> LandingModel:
    """Build the `LandingModel` from ship data (CasADi linearisation; not for the hot path).

    Parameters
    ----------
    ship : ship_model.Ship
        The ship before the container is landed.
    roll_params : ship_model.RollParams
        Roll inertia and damping.
    site : LandingSite
    container_mass_kg : float
    extra_moment_n_m : float
        A known external heeling moment (N*m), e.g. another gantry's load, in both points.
    """
    mass = require_range("container_mass_kg", container_mass_kg, 0.0, 1e6, low_inclusive=False)
    before = _operating_point(ship, roll_params, site, extra_moment_n_m)
    loaded = ship.add_mass(mass, site.x_m, site.y_m, site.z_m + 0.5 * site.container_height_m)
    after = _operating_point(loaded, roll_params, site, extra_moment_n_m)
    sinkage = 1.0 / (float(ship.tpc_kg_m) * G_M_S2)
    return LandingModel(before, after, mass, sinkage)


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
        self._pred_before = self._build(model.before)
        self._pred_after = self._build(model.after)
        self._pred = self._pred_before
        self.qp = LandingQP(
            self._pred, QPCost.from_config(cfg), QPLimits.from_config(cfg), cfg.horizon_steps
        )
        self._backend = make_backend(self.qp, cfg)
        self.kf = KalmanFilter(self._pred, cfg.estimator, model.deck_sinkage_m_n)
        self._kf_before = self.kf.prepare(self._pred_before)
        self._kf_after = self.kf.prepare(self._pred_after)
        self._x0 = np.zeros(NX)
        self._plan = np.zeros(self._N)
        self.reset()

    def _build(self, op: OperatingPoint) -> PredictionModel:
        return build_prediction_model(op, self._dt, self.config.hoist.drive_lag_s)

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> None:
        """Start a new landing: APPROACH, no estimate, zero previous command, fresh solver."""
        self.kf.set_model(self._kf_before, rebase=False)
        self._backend.reset()
        self.kf.reset()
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
        self._plan[:] = 0.0
        self.last_result: QPResult | None = None

    def set_operating_points(
        self, before: OperatingPoint | None = None, after: OperatingPoint | None = None
    ) -> None:
        """Re-linearisation (a new static heel: another gantry's load, re-identified roll).

        Not for the hot path. The QP keeps its sparsity (matrix values updated in the solver
        workspace) and the estimate is carried over (`KalmanFilter.set_model`).
        """
        if before is not None:
            self._pred_before = self._build(before)
            self._kf_before = self.kf.prepare(self._pred_before)
            self._pred = self._pred_before
            self.qp.set_model(self._pred)
            self._backend.update_matrices()
            if self.phase != Phase.RELEASED:
                self.kf.set_model(self._kf_before, rebase=True)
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
        t0 = time.perf_counter()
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
                return Command(r, Phase(self.phase), Status.SOLVER_FAILED, fallback=True)

    def _emergency(self, t0: float) -> Command:
        self._plan_valid = False
        flags = StepFlag.INTERNAL_ERROR | StepFlag.DECELERATING
        du = self._toward(0.0)
        return self._finish(du, flags, t0, 0.0, 0, 0.0, fallback=True)

    # ------------------------------------------------------------------ measurement checks
    def _read(self, m: Any) -> tuple[float, float, float, float, float, float, StepFlag]:
        lim = self.config.measurement
        flags = StepFlag.NONE

        def num(name: str) -> tuple[float, bool]:
            try:
                v = getattr(m, name)
            except Exception:
                return math.nan, False
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                return math.nan, False
            try:
                f = float(v)
            except (TypeError, ValueError, OverflowError):
                return math.nan, False
            return f, True

        t, ok = num("time_s")
        if not ok or not math.isfinite(t):
            flags |= StepFlag.BAD_TIME
            t = math.nan
        gap, ok = num("gap_m")
        if (
            not ok
            or math.isinf(gap)
            or (math.isfinite(gap) and not (lim.gap_min_m <= gap <= lim.gap_max_m))
        ):
            flags |= StepFlag.BAD_GAP
            gap = math.nan
        elif math.isnan(gap):
            flags |= StepFlag.GAP_DROPOUT
        z, ok = num("hoist_position_m")
        if not ok or not (
            math.isfinite(z) and lim.hoist_position_min_m <= z <= lim.hoist_position_max_m
        ):
            flags |= StepFlag.BAD_POSITION
            z = math.nan
        v, ok = num("hoist_speed_m_s")
        if not ok or not (math.isfinite(v) and abs(v) <= lim.max_abs_hoist_speed_m_s):
            flags |= StepFlag.BAD_SPEED
            v = math.nan
        f, ok = num("rope_force_n")
        f_max = lim.max_rope_force_factor * max(self._f_hang, self._weight)
        if (
            not ok
            or math.isinf(f)
            or (math.isfinite(f) and not (lim.min_rope_force_n <= f <= f_max))
        ):
            flags |= StepFlag.BAD_ROPE_FORCE
            f = math.nan
        heel, ok = num("heel_rad")
        if not ok or math.isinf(heel) or (math.isfinite(heel) and abs(heel) > lim.max_abs_heel_rad):
            flags |= StepFlag.BAD_HEEL
            heel = math.nan
        return t, gap, z, v, f, heel, flags

    # ------------------------------------------------------------------ the tick
    def _step(self, m: Measurement, t0: float) -> Command:
        t, gap, z, v, f, heel, flags = self._read(m)
        cfg = self.config
        lp = cfg.landing

        # ---- time
        steps = 1
        reinit = False
        if flags & StepFlag.BAD_TIME:
            time_ok = False
        elif self._t_last is not None and not t > self._t_last:
            flags |= StepFlag.STALE_TIME
            time_ok = False
        else:
            time_ok = True
            if self._t_last is not None:
                dts = t - self._t_last
                ratio = dts / self._dt
                if abs(ratio - 1.0) > cfg.measurement.timing_tolerance:
                    flags |= StepFlag.TIMING_JITTER
                if dts > cfg.measurement.stale_timeout_s:
                    reinit = True
                steps = max(1, min(_MAX_PREDICT_STEPS, int(round(ratio))))
            self._t_last = t
        if not time_ok:
            return self._fallback_command(flags, t0)

        # ---- estimator
        kf = self.kf
        contact_phase = self.phase in (Phase.TOUCHDOWN, Phase.LOAD_TRANSFER)
        f_ok = math.isfinite(f)
        if contact_phase:
            if f_ok:
                w = self._f_hang - f
                self._weight_on_deck = min(max(w, 0.0), self._weight)
        elif self.phase == Phase.APPROACH:
            self._weight_on_deck = 0.0
        moment = (
            -self._weight_on_deck * self.model.before.moment_arm_m
            if self.phase != Phase.RELEASED
            else 0.0
        )
        if not kf.initialized or reinit:
            if not math.isfinite(z):
                flags |= StepFlag.NOT_INITIALIZED
                return self._fallback_command(flags, t0)
            v_init = v if math.isfinite(v) else self._r_prev
            kf.initialize(z, v_init)
            flags |= StepFlag.ESTIMATOR_RESET
            if not self._started:
                # bumpless start from the measured speed, unless a command went out already
                self._started = True
                r0 = v_init
                if r0 > self._v_hi or r0 < self._v_lo:
                    flags |= StepFlag.SPEED_CLIPPED
                    r0 = min(max(r0, self._v_lo), self._v_hi)
                self._r_prev = r0
                self._du_prev = 0.0
        else:
            kf.predict(self._r_prev, moment, steps)
            if math.isfinite(z):
                if kf.update(Sensor.POSITION, z) == 1:
                    flags |= StepFlag.HOIST_OUTLIER
            if math.isfinite(v):
                if kf.update(Sensor.SPEED, v) == 1:
                    flags |= StepFlag.HOIST_OUTLIER
        if math.isfinite(gap) and self.phase != Phase.RELEASED:
            g_eff = gap
            if contact_phase and f_ok:
                # the encoder follows the rope end: in contact it runs below the container by
                # the relieved rope stretch
                g_eff = gap - self._weight_on_deck / lp.rope_stiffness_n_m
            out = kf.update(Sensor.GAP, g_eff, self._weight_on_deck)
            if out == 1:
                flags |= StepFlag.GAP_OUTLIER
            elif out == 2:
                flags |= StepFlag.ESTIMATOR_RESET
        if math.isfinite(heel):
            out = kf.update(Sensor.HEEL, heel)
            if out == 1:
                flags |= StepFlag.HEEL_OUTLIER
            elif out == 2:
                flags |= StepFlag.ESTIMATOR_RESET
        if not kf.is_finite:  # cannot happen with finite inputs; be safe anyway
            kf.reset()
            flags |= StepFlag.ESTIMATOR_RESET | StepFlag.NOT_INITIALIZED
            return self._fallback_command(flags, t0)

        # ---- hanging force (filtered while clearly in the air)
        gap_ok = math.isfinite(gap)
        if self.phase == Phase.APPROACH and f_ok and (not gap_ok or gap > lp.liftoff_gap_m):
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
        if self.phase == Phase.APPROACH:
            if gap_contact or (not gap_ok and f_drop and kf.gap_m() <= lp.contact_gap_m):
                self.phase = Phase.TOUCHDOWN
                self._t_contact = t
                self._plan_valid = False
        elif self.phase == Phase.TOUCHDOWN:
            # evidence must hold for touchdown_confirm_s without interruption (a light
            # container's rope force dips by a few per cent when it bounces on the ropes)
            evidence = (f_drop and (gap_contact or not gap_ok)) or (not f_ok and gap_contact)
            if gap_ok and gap > lp.liftoff_gap_m:
                self.phase = Phase.APPROACH
                flags |= StepFlag.LIFTOFF
            elif not evidence:
                self._t_contact = t
            elif t - self._t_contact >= lp.touchdown_confirm_s - 1e-9:
                self.phase = Phase.LOAD_TRANSFER
                self._t_transfer = t
                self._f_start = self._f_hang
        elif self.phase == Phase.LOAD_TRANSFER:
            held = f_ok and f >= (1.0 - 0.5 * lp.touchdown_force_drop_fraction) * self._f_hang
            if gap_ok and gap > lp.liftoff_gap_m:
                self.phase = Phase.APPROACH
                flags |= StepFlag.LIFTOFF
            elif held and t - self._t_transfer >= lp.touchdown_confirm_s:
                # the ropes carry the whole load again: the container is not resting on the
                # deck; press again
                self.phase = Phase.TOUCHDOWN
                self._t_contact = t
                flags |= StepFlag.LIFTOFF
            else:
                period = self.transfer_period_s
                if t - self._t_transfer >= period:
                    f_end = self._f_start - self._weight
                    thr = f_end + lp.release_force_fraction * self._weight
                    if (f_ok and f <= thr) or (
                        not f_ok and t - self._t_transfer >= period + lp.touchdown_confirm_s
                    ):
                        self._release()

        # ---- command
        if self.phase == Phase.APPROACH:
            return self._mpc_command(flags, t0)
        if self.phase == Phase.TOUCHDOWN:
            target = kf.deck_speed_m_s() - lp.touchdown_press_speed_m_s
            du = self._toward(target)
            return self._finish(du, flags, t0, 0.0, 0, 0.0, fallback=False)
        if self.phase == Phase.LOAD_TRANSFER:
            period = self.transfer_period_s
            tau = t - self._t_transfer
            if period > 0.0 and tau < period:
                f_ref = self._f_start - self._weight * tau / period
                df_ref = -self._weight / period
            else:
                f_ref = self._f_start - self._weight
                df_ref = 0.0
            v_deck = kf.deck_speed_m_s() + self.model.deck_sinkage_m_n * df_ref
            k_rope = lp.rope_stiffness_n_m
            if f_ok:
                target = v_deck + (df_ref + lp.force_gain_1_s * (f_ref - f)) / k_rope
            else:
                target = v_deck + df_ref / k_rope
                flags |= StepFlag.ROPE_FORCE_MISSING
            if gap_ok and gap > lp.contact_gap_m:
                target = max(target, v_deck)  # never pay out while the laser sees a gap
            du = self._toward(target)
            return self._finish(du, flags, t0, 0.0, 0, 0.0, fallback=False)
        # RELEASED: follow the deck, paying out only if the rope takes load again
        v_deck = kf.deck_speed_m_s()
        target = v_deck
        if f_ok:
            thr = self._f_start - self._weight + lp.release_force_fraction * self._weight
            if f > thr:
                target = v_deck - lp.force_gain_1_s * (f - thr) / lp.rope_stiffness_n_m
        du = self._toward(target)
        return self._finish(du, flags, t0, 0.0, 0, 0.0, fallback=False)

    def _release(self) -> None:
        # the estimator switches to the precomputed loaded model (no matrices are built); the
        # QP keeps the approach model, which RELEASED does not use
        self.phase = Phase.RELEASED
        self._weight_on_deck = self._weight
        self.kf.set_model(self._kf_after, rebase=True)

    # ------------------------------------------------------------------ approach
    def _mpc_command(self, flags: StepFlag, t0: float) -> Command:
        kf = self.kf
        x0 = self._x0
        x0[0:3] = kf.x[0:3]
        x0[3] = kf.x[3] - self._pred.op.deck_height_m
        x0[4] = kf.x[4]
        x0[5] = self._r_prev
        # the QP's hard constraints are feasible iff the previous change can still be braked at
        # the (QP's) jerk limit before the speed limit: sum_{i>=1} max(|du_prev| - i*j, 0) <=
        # margin, i.e. |du_prev| <= max_viable_change(margin, j) + j; otherwise start from less
        du_prev = self._du_prev
        ql = self.qp.limits
        j = ql.ddu_max_m_s
        # (a clamp within 1e-6 m/s is round-off of a plan that ends exactly on the bound; the
        # QP's margin keeps the true jerk limit)
        if du_prev > 0.0:
            cap = max_viable_change(ql.speed_max_m_s - self._r_prev, j) + j
            if du_prev > cap:
                if du_prev - cap > 1e-6:
                    flags |= StepFlag.JERK_RELAXED
                du_prev = cap
        elif du_prev < 0.0:
            cap = max_viable_change(self._r_prev - ql.speed_min_m_s, j) + j
            if -du_prev > cap:
                if -du_prev - cap > 1e-6:
                    flags |= StepFlag.JERK_RELAXED
                du_prev = -cap
        x0[6] = du_prev
        res = self._backend.solve(x0)
        self.last_result = res
        if res.status is QPStatus.FAILED:
            flags |= StepFlag.SOLVER_FAILED
            return self._fallback_command(flags, t0, res.solve_time_s, res.iterations)
        if res.status is QPStatus.INACCURATE:
            flags |= StepFlag.SOLVER_INACCURATE
        slack = max(res.gap_slack_m, res.envelope_slack_m_s * 1.0)
        if slack > _SLACK_TOL:
            flags |= StepFlag.CONSTRAINT_SLACK
        else:
            slack = 0.0
        np.copyto(self._plan, res.du_m_s)
        self._plan_valid = True
        self._plan_pos = 0
        self._hold = 0
        return self._finish(
            float(self._plan[0]),
            flags,
            t0,
            res.solve_time_s,
            res.iterations,
            slack,
            False,
            keep_plan=True,
        )

    # ------------------------------------------------------------------ fallbacks and limits
    def _fallback_command(
        self, flags: StepFlag, t0: float, solve_time: float = 0.0, iterations: int = 0
    ) -> Command:
        lim = self.config.measurement
        if (
            self.phase == Phase.APPROACH
            and self._plan_valid
            and self._hold < lim.max_plan_hold_steps
            and self._plan_pos + 1 < self._N
        ):
            self._plan_pos += 1
            self._hold += 1
            flags |= StepFlag.PLAN_HELD
            du = float(self._plan[self._plan_pos])
            return self._finish(du, flags, t0, solve_time, iterations, 0.0, True, keep_plan=True)
        self._plan_valid = False
        flags |= StepFlag.DECELERATING
        target = 0.0
        if self.phase in (Phase.TOUCHDOWN, Phase.LOAD_TRANSFER) and self.kf.initialized:
            target = self.kf.deck_speed_m_s()
            if not math.isfinite(target):
                target = 0.0
        du = self._toward(target)
        return self._finish(du, flags, t0, solve_time, iterations, 0.0, True)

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
        flags: StepFlag,
        t0: float,
        solve_time: float,
        iterations: int,
        slack: float,
        fallback: bool,
        *,
        keep_plan: bool = False,
    ) -> Command:
        if not keep_plan:
            self._plan_valid = False
        if not math.isfinite(du):
            du = 0.0
            flags |= StepFlag.INTERNAL_ERROR
        if du > self._du_max:
            if du - self._du_max > _CLIP_TOL:
                flags |= StepFlag.ACCEL_CLIPPED
            du = self._du_max
        elif du < -self._du_max:
            if -self._du_max - du > _CLIP_TOL:
                flags |= StepFlag.ACCEL_CLIPPED
            du = -self._du_max
        r = self._r_prev + du
        if r > self._v_hi:
            if r - self._v_hi > _CLIP_TOL:
                flags |= StepFlag.SPEED_CLIPPED
            r = self._v_hi
        elif r < self._v_lo:
            if self._v_lo - r > _CLIP_TOL:
                flags |= StepFlag.SPEED_CLIPPED
            r = self._v_lo
        du = r - self._r_prev
        if abs(du - self._du_prev) > self._ddu * (1.0 + 1e-9) + _CLIP_TOL:
            flags |= StepFlag.JERK_EXCEEDED
        if keep_plan and flags & (StepFlag.ACCEL_CLIPPED | StepFlag.SPEED_CLIPPED):
            self._plan_valid = False
        self._r_prev = r
        self._du_prev = du
        self._started = True  # once a command is out, the next ones continue from it
        status = _status(flags)
        if flags & (StepFlag.PLAN_HELD | StepFlag.DECELERATING | StepFlag.INTERNAL_ERROR):
            fallback = True
        return Command(
            hoist_speed_ref_m_s=r,
            phase=Phase(self.phase),
            status=status,
            fallback=fallback,
            solve_time_s=solve_time,
            step_time_s=time.perf_counter() - t0,
            iterations=int(iterations),
            slack_m=slack,
            flags=int(flags),
        )


def _status(flags: StepFlag) -> Status:
    """The single most important status of a step's flags."""
    if flags & (StepFlag.SOLVER_FAILED | StepFlag.INTERNAL_ERROR):
        return Status.SOLVER_FAILED
    if flags & StepFlag.STALE_TIME:
        return Status.STALE_MEASUREMENT
    if flags & _BAD:
        return Status.BAD_MEASUREMENT
    if flags & _LIMITED:
        return Status.COMMAND_LIMITED
    if flags & StepFlag.GAP_DROPOUT:
        return Status.GAP_DROPOUT
    if flags & _OUTLIER:
        return Status.OUTLIER_REJECTED
    if flags & StepFlag.SOLVER_INACCURATE:
        return Status.SOLVER_INACCURATE
    if flags & StepFlag.CONSTRAINT_SLACK:
        return Status.CONSTRAINT_SLACK
    return Status.OK


class LandingMPC(LandingController):
    """The landing MPC built from ship data.

    Parameters
    ----------
    config : MPCConfig
    ship : ship_model.Ship
        The ship before the container is landed.
    roll_params : ship_model.RollParams
    site : LandingSite
    container_mass_kg : float
        Mass of the container (kg).

    Notes
    -----
    The roll model is linearised (CasADi, in ``ship_model``) here, at the two static heels
    (before and after the container's weight is on the ship); ``step()`` calls no CasADi.
    """

    def __init__(
        self,
        config: MPCConfig,
        ship: Any,
        roll_params: Any,
        site: LandingSite,
        container_mass_kg: float,
    ) -> None:
        if not isinstance(site, LandingSite):
            raise ConfigError(f"site: expected a LandingSite, got {type(site).__name__}")
        self.ship = ship
        self.roll_params = roll_params
        self.site = site
        self._extra_moment_n_m = 0.0
        super().__init__(
            config, landing_model_from_ship(ship, roll_params, site, container_mass_kg)
        )

    def update_heeling_moment(self, extra_moment_n_m: float) -> None:
        """A known external heeling moment changed (e.g. another gantry's load), N*m.

        Call it when the moment is applied: the model is re-linearised about the new static
        heel (not for the hot path: CasADi) and the QP's matrix values are updated in place.
        """
        moment = require_range("extra_moment_n_m", extra_moment_n_m, unit="N*m")
        lm = landing_model_from_ship(
            self.ship,
            self.roll_params,
            self.site,
            self.model.container_mass_kg,
            extra_moment_n_m=moment,
        )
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
    site = LandingSite(
        x_m=task.x_m,
        y_m=task.y_m,
        z_m=task.surface_height_m,
        water_level_m=task.water_level_m,
        container_height_m=getattr(task, "container_height_m", 2.59),
    )
    return LandingMPC(cfg, task.ship, task.roll_params, site, task.container_mass_kg)
