"""Configuration of the landing MPC: frozen dataclasses, validated on construction, TOML in/out.

Every key has a default; a TOML file (or dict) only lists what it changes. Unknown keys and
tables are rejected, wrong types and out-of-range values raise `ConfigError` naming the field
(``section.key``), the value and the allowed range. Sweeps use `dataclasses.replace`::

    cfg = MPCConfig.from_toml("tuning.toml")
    fast = dataclasses.replace(cfg, hoist=dataclasses.replace(cfg.hoist, max_jerk_m_s3=3.0))

Layout of the TOML file (all tables optional)::

    dt_s = 0.05
    horizon_steps = 100
    backend = "active_set"    # or "daqp", "osqp"
    [hoist]       # HoistLimits
    [weights]     # CostWeights
    [landing]     # LandingParams
    [estimator]   # EstimatorParams
    [measurement] # MeasurementLimits
    [solver]      # SolverSettings
    [identification]  # IdentificationParams
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ship_model.errors import ConfigError
from ship_model.ranges import Interval, RangeTable, check_fields, interval

__all__ = [
    "BACKENDS",
    "DEFAULT_BACKEND",
    "HORIZON_STEPS_RANGE",
    "TERMINAL_COSTS",
    "TRANSFER_STRATEGIES",
    "CostWeights",
    "EstimatorParams",
    "HoistLimits",
    "IdentificationParams",
    "LandingParams",
    "MPCConfig",
    "MeasurementLimits",
    "SolverSettings",
]

#: QP backends selectable with ``MPCConfig.backend``.
BACKENDS: tuple[str, ...] = ("osqp", "daqp", "active_set")

#: The default of ``MPCConfig.backend`` (why: controller/README.md §7).
DEFAULT_BACKEND = "active_set"

#: Terminal costs selectable with ``CostWeights.terminal_cost``.
TERMINAL_COSTS: tuple[str, ...] = ("dare", "stage", "none")

#: Load-transfer strategies selectable with ``LandingParams.transfer_strategy``.
TRANSFER_STRATEGIES: tuple[str, ...] = (
    "timed",
    "instant",
    "ramp",
    "zv",
    "zvd",
    "bangbang",
    "auto",
    "min_time",
)

#: Allowed prediction horizons ``MPCConfig.horizon_steps`` (steps), inclusive.
HORIZON_STEPS_RANGE: tuple[int, int] = (10, 400)


def _require_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ConfigError(f"{name}: expected true or false, got {value!r}")


def _require_choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ConfigError(f"{name}: {value!r} is not one of the allowed values {list(allowed)}")


def _from_mapping(cls: type, data: Any, section: str) -> Any:
    """Build the dataclass ``cls`` from a mapping, rejecting unknown keys."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{section}: expected a table of keys, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{section}: unknown key(s) {unknown}; allowed keys: {sorted(names)}")
    return cls(**dict(data))


@dataclass(frozen=True)
class HoistLimits:
    """Hoist drive limits and dynamics (section ``[hoist]``).

    Parameters
    ----------
    max_lowering_speed_m_s : float
        Largest lowering speed of the loaded hoist (m/s, a magnitude), in (0, 10].
    max_hoisting_speed_m_s : float
        Largest hoisting speed of the loaded hoist (m/s), in (0, 10].
    max_acceleration_m_s2 : float
        Limit on the change of the speed reference per second (m/s^2), in (0, 10].
    max_jerk_m_s3 : float
        Limit on the change of that acceleration per second (m/s^3), in (0, 100].
    drive_lag_s : float
        Time constant of the drive's first-order lag from speed reference to speed (s), in
        [0.001, 5].
    """

    max_lowering_speed_m_s: float = 1.5
    max_hoisting_speed_m_s: float = 1.5
    max_acceleration_m_s2: float = 0.8
    max_jerk_m_s3: float = 2.0
    drive_lag_s: float = 0.15

    _RANGES: ClassVar[RangeTable] = {
        "max_lowering_speed_m_s": interval("(0, 10]", "m/s"),
        "max_hoisting_speed_m_s": interval("(0, 10]", "m/s"),
        "max_acceleration_m_s2": interval("(0, 10]", "m/s^2"),
        "max_jerk_m_s3": interval("(0, 100]", "m/s^3"),
        "drive_lag_s": interval("[0.001, 5]", "s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "hoist", self._RANGES)


@dataclass(frozen=True)
class CostWeights:
    """Weights of the MPC cost (section ``[weights]``).

    The stage cost, summed over the horizon, is
    ``dt*(w_g*(gap - gap_target)**2 + w_v*v_rel**2 + w_a*a**2 + w_j*j**2)`` with ``a`` and ``j``
    the acceleration and jerk of the speed reference; slack ``s`` on a soft constraint costs
    ``rho_1*s + rho_2*s**2`` per step (exact L1 penalty plus a small quadratic part that keeps
    the Hessian positive definite for DAQP).

    Parameters
    ----------
    gap_weight_1_m2 : float
        ``w_g`` (1/m^2), in [0, 1e6].
    relative_velocity_weight_s2_m2 : float
        ``w_v`` (s^2/m^2) on the container-minus-deck vertical velocity, in [0, 1e6].
    acceleration_weight_s4_m2 : float
        ``w_a`` (s^4/m^2), in (0, 1e6] (positive: it makes the input Hessian definite).
    jerk_weight_s6_m2 : float
        ``w_j`` (s^6/m^2), in [0, 1e6].
    slack_linear_weight : float
        ``rho_1`` per metre (gap) or metre per second (envelope) of violation per step, in
        [1, 1e8]. Must exceed the constraint's multiplier for the penalty to be exact.
    slack_quadratic_weight : float
        ``rho_2``, in (0, 1e8].
    terminal_cost : str
        ``"dare"`` (infinite-horizon LQ cost-to-go, see controller/README.md), ``"stage"`` (one
        more stage weight) or ``"none"``.
    """

    gap_weight_1_m2: float = 10.0
    relative_velocity_weight_s2_m2: float = 0.3
    acceleration_weight_s4_m2: float = 1.0
    jerk_weight_s6_m2: float = 0.05
    slack_linear_weight: float = 1.0e2
    slack_quadratic_weight: float = 1.0e1
    terminal_cost: str = "dare"

    _RANGES: ClassVar[RangeTable] = {
        "gap_weight_1_m2": interval("[0, 1e6]", "1/m^2"),
        "relative_velocity_weight_s2_m2": interval("[0, 1e6]", "s^2/m^2"),
        "acceleration_weight_s4_m2": interval("(0, 1e6]", "s^4/m^2"),
        "jerk_weight_s6_m2": interval("[0, 1e6]", "s^6/m^2"),
        "slack_linear_weight": interval("[1, 1e8]"),
        "slack_quadratic_weight": interval("(0, 1e8]"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "weights", self._RANGES)
        _require_choice("weights.terminal_cost", self.terminal_cost, TERMINAL_COSTS)


@dataclass(frozen=True)
class LandingParams:
    """Landing targets, the approach envelope, touchdown detection, load transfer (``[landing]``).

    Parameters
    ----------
    gap_target_m : float
        Gap the cost pulls towards (m), in [-1, 0): slightly below zero so that the plan makes
        contact instead of hovering (see controller/README.md).
    touchdown_speed_m_s : float
        ``v_touch`` (m/s), in (0, 0.5]: the approach envelope's closing speed at zero gap.
    envelope_gain_1_s : float
        ``k`` (1/s), in (0, 20]: the envelope's last segment, at the deck, is
        ``closing speed <= v_touch + k*gap``.
    envelope_segments : int
        Chords of a braking curve above that last segment, in [0, 8] (0: the envelope is the
        last segment alone). With ``S`` chords the envelope is the concave piecewise-linear
        ``min(v_touch + k*gap, v_i + k_i*gap)``: it lets the hoist brake late and hard instead
        of approaching the deck exponentially (see controller/README.md, "The approach
        envelope").
    envelope_deceleration_fraction : float
        Deceleration of a plan riding the envelope, as a fraction of
        ``hoist.max_acceleration_m_s2``, in (0, 1]: no segment asks for more (the rest is the
        reserve for the deck's own acceleration and what the model does not predict).
    plan_contact_window_s : float
        The plan keeps the envelope and the gap floor this long (s) past the contact it
        predicted at the previous step, in [0, 60]; later samples only cap the closing speed
        at ``v_touch``. Without it every plan must stop at the floor within the horizon and
        the container creeps over its last centimetres. A window at least the horizon's
        length keeps the envelope everywhere.
    plan_acceleration_fraction : float
        Beyond its first step the plan uses only this fraction of the acceleration limit, in
        (0, 1]: a reserve that keeps a plan braking at the limit along the envelope feasible
        when the deck or the drive do a little worse than predicted.
    contact_gap_m : float
        Measured gap at or below which contact is declared (m), in [0, 0.2].
    liftoff_gap_m : float
        Measured gap above which the container is back in the air after a touchdown (m), in
        (contact_gap_m, 1].
    touchdown_force_drop_fraction : float
        Rope-force drop, as a fraction of the hanging force, that confirms contact, in (0, 0.5].
    touchdown_confirm_s : float
        Without a rope-force reading: time in contact that confirms the touchdown (s), in [0, 5].
    touchdown_press_speed_m_s : float
        Lowering speed relative to the deck while contact is being confirmed (m/s), in [0, 0.1].
    rope_stiffness_n_m : float
        Vertical stiffness of the hoist ropes with the container on the deck (N/m), in
        [1e4, 1e10]; converts a rope-force rate into a pay-out speed.
    force_gain_1_s : float
        Proportional gain of the rope-force loop during load transfer (1/s), in [0, 50].
    force_integral_gain_1_s2 : float
        Integral gain of the rope-force loop during load transfer (1/s^2), in [0, 100]; 0: a
        proportional loop. The integral takes out the error of the deck's estimated speed,
        which the proportional loop alone turns into a force error of ``rope_stiffness_n_m``
        times that error over ``force_gain_1_s`` (controller/README.md, "The force loop").
    force_integral_max_m_s : float
        Largest pay-out or hoisting speed (m/s) the integral may add, in [0, 1].
    transfer_period_factor : float
        Duration of the rope-force ramp as a multiple of the undamped roll period at the
        loaded static heel, in [0, 10]; 1 (one period) leaves no residual free oscillation in
        the linear model. 0 releases at once.
    transfer_timing : bool
        Time and size the rope-force ramp against the roll already present at touchdown so
        that the oscillation the ramp leaves cancels it (see controller/README.md); false: the
        ramp of ``transfer_period_factor`` periods starts at once.
    transfer_min_roll_rad : float
        Below this estimated roll amplitude about the static heel (rad), in [0, 0.1], the
        ramp is not timed (one that starts at once leaves about this much).
    transfer_min_s : float
        Shortest timed ramp (s), in [0.1, 60].
    transfer_strategy : str
        Shape of the rope-force reference over the transfer, one of `TRANSFER_STRATEGIES`
        (controller/README.md, "Shaped transfers"): ``"auto"`` (default, below);
        ``"timed"`` the ramp of
        ``transfer_period_factor`` periods, timed to the roll when ``transfer_timing`` is on;
        ``"instant"`` the whole weight at once; ``"ramp"`` the ramp of
        ``transfer_period_factor`` periods started at once; ``"zv"`` two steps half a damped
        roll period apart (zero-vibration input shaping); ``"zvd"`` three steps over one damped
        period (zero vibration and zero derivative: robust to an error in the period);
        ``"bangbang"`` the time-optimal zero-residual transfer: all the weight to the deck at
        once, the touchdown's force back on the rope from ``t1``, all the weight to the deck
        again from ``t2`` (undamped ``T/6``, ``T/3``: `controller.transfer.min_time_steps`);
        ``"auto"`` the shortest two steps whose caused roll is ``caused_roll_fraction_max`` of
        an instant transfer's (`controller.transfer.budget_steps`), or the instant transfer
        when the heel change (an instant transfer's caused roll) is at most
        ``caused_roll_floor_rad``; ``"min_time"`` as ``"auto"`` with the bang-bang shortened
        to that budget (`controller.transfer.min_time_steps`) instead of the two steps. A
        transfer started again in the same landing steps down monotonically (``"bangbang"``:
        ZV; ``"min_time"``: ``"auto"``'s two steps).
    caused_roll_fraction_max : float
        ``"auto"``, ``"min_time"``: the roll the transfer may cause, as a fraction of an
        instant transfer's, in [0, 1] (0: ZV, the bang-bang; 1: instant).
    transfer_deck_share_min : float
        ``"bangbang"``, ``"min_time"``: the least share of the container's weight the deck
        keeps once the transfer has started, in [0, 0.5) (the step back up asks the rope for
        at most the rest, and never more than the touchdown's force). The force loop, taking
        the weight back from a slack rope at its full rate behind the drive's lag, overshoots
        the step by about ``force_gain_1_s`` times the lag (0.19 s): 36 % on a tender feeder
        (40.9 t, heel change 4.6 deg), where a step to 75 % of the weight lifted the box
        (102 %) and the supervisor pressed again; to 60 %, it did not.
    caused_roll_floor_rad : float
        ``"auto"``, ``"min_time"``: a heel change up to this (rad, in [0, 0.05]; default
        0.1 deg) is transferred at once.
    deck_feedforward : bool
        During a transfer in steps (``"instant"``, ``"zv"``, ``"zvd"``, ``"bangbang"``,
        ``"auto"``, ``"min_time"``; the ramps
        keep the deck's speed now), feed the deck's predicted speed forward to the force loop: the
        speed now plus its rate of change (the observer's roll model) times the drive's lag
        ``hoist.drive_lag_s`` and half a control period, so that the drum, lagging its
        reference, moves with the deck (controller/README.md, "The force loop"). False: the
        deck's estimated speed now.
    transfer_slack_fraction : float
        The transfer's last rope-force reference lies this fraction of the container's weight
        below the end force (a slack rope), in [0, 0.5]: the force loop crosses the release
        threshold at its full rate instead of approaching it exponentially. The laser's gap
        check still forbids paying out in the air.
    release_force_fraction : float
        Rope force, as a fraction of the hanging force, below which the load counts as
        transferred, in (0, 0.5].
    release_slack_factor : float
        After release the hook is lowered by this multiple of the deck's predicted rise at the
        landing point (from the estimated roll amplitude about the loaded static heel), in
        [1, 10], plus ``release_slack_margin_m``, then held: the deck's roll (and a swell a
        little larger than the roll seen at release) never tensions the rope again.
    release_slack_margin_m : float
        Extra slack paid out after release (m), in [0, 2]; also the step by which the slack
        grows if the rope takes load again anyway.
    release_payout_speed_m_s : float
        Lowering speed of that pay-out (m/s), in (0, 2].
    release_retension_fraction : float
        After release, a rope force above the tare plus this fraction of the container's weight,
        held for ``release_retension_s``, counts as the rope taking load again, in (0, 1]. It
        must sit well above the load cell's noise (a light box's weight is only a few kN).
    release_retension_s : float
        How long the rope force must stay above that threshold (s), in [0, 5].
    release_extra_slack_max_m : float
        Most slack added after release on top of the slack paid out at release (m), in
        [0, 10]: the hook never keeps running down onto the container.
    """

    gap_target_m: float = -0.05
    touchdown_speed_m_s: float = 0.02
    envelope_gain_1_s: float = 2.0
    envelope_segments: int = 6
    envelope_deceleration_fraction: float = 0.7
    plan_contact_window_s: float = 0.2
    plan_acceleration_fraction: float = 0.85
    contact_gap_m: float = 0.01
    liftoff_gap_m: float = 0.05
    touchdown_force_drop_fraction: float = 0.05
    touchdown_confirm_s: float = 0.3
    touchdown_press_speed_m_s: float = 0.01
    rope_stiffness_n_m: float = 1.0e7
    force_gain_1_s: float = 4.0
    force_integral_gain_1_s2: float = 4.0
    force_integral_max_m_s: float = 0.1
    transfer_period_factor: float = 1.0
    transfer_timing: bool = True
    transfer_min_roll_rad: float = 0.002
    transfer_min_s: float = 2.0
    transfer_strategy: str = "auto"
    caused_roll_fraction_max: float = 0.25
    transfer_deck_share_min: float = 0.4
    caused_roll_floor_rad: float = 0.0017
    deck_feedforward: bool = True
    transfer_slack_fraction: float = 0.25
    release_force_fraction: float = 0.02
    release_slack_factor: float = 1.5
    release_slack_margin_m: float = 0.1
    release_payout_speed_m_s: float = 0.3
    release_retension_fraction: float = 0.1
    release_retension_s: float = 0.2
    release_extra_slack_max_m: float = 1.0

    _RANGES: ClassVar[RangeTable] = {
        "gap_target_m": interval("[-1, 0)", "m"),
        "touchdown_speed_m_s": interval("(0, 0.5]", "m/s"),
        "envelope_gain_1_s": interval("(0, 20]", "1/s"),
        "envelope_segments": interval("[0, 8]"),
        "envelope_deceleration_fraction": interval("(0, 1]"),
        "plan_contact_window_s": interval("[0, 60]", "s"),
        "plan_acceleration_fraction": interval("(0, 1]"),
        "contact_gap_m": interval("[0, 0.2]", "m"),
        "liftoff_gap_m": interval("(0, 1]", "m"),
        "touchdown_force_drop_fraction": interval("(0, 0.5]"),
        "touchdown_confirm_s": interval("[0, 5]", "s"),
        "touchdown_press_speed_m_s": interval("[0, 0.1]", "m/s"),
        "rope_stiffness_n_m": interval("[1e4, 1e10]", "N/m"),
        "force_gain_1_s": interval("[0, 50]", "1/s"),
        "force_integral_gain_1_s2": interval("[0, 100]", "1/s^2"),
        "force_integral_max_m_s": interval("[0, 1]", "m/s"),
        "transfer_period_factor": interval("[0, 10]"),
        "transfer_min_roll_rad": interval("[0, 0.1]", "rad"),
        "transfer_min_s": interval("[0.1, 60]", "s"),
        "transfer_slack_fraction": interval("[0, 0.5]"),
        "caused_roll_fraction_max": interval("[0, 1]"),
        "transfer_deck_share_min": interval("[0, 0.5)"),
        "caused_roll_floor_rad": interval("[0, 0.05]", "rad"),
        "release_force_fraction": interval("(0, 0.5]"),
        "release_slack_factor": interval("[1, 10]"),
        "release_slack_margin_m": interval("[0, 2]", "m"),
        "release_retension_fraction": interval("(0, 1]"),
        "release_retension_s": interval("[0, 5]", "s"),
        "release_extra_slack_max_m": interval("[0, 10]", "m"),
        "release_payout_speed_m_s": interval("(0, 2]", "m/s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "landing", self._RANGES)
        _require_bool("landing.transfer_timing", self.transfer_timing)
        _require_bool("landing.deck_feedforward", self.deck_feedforward)
        _require_choice("landing.transfer_strategy", self.transfer_strategy, TRANSFER_STRATEGIES)
        if not self.liftoff_gap_m > self.contact_gap_m:
            raise ConfigError(
                f"landing.liftoff_gap_m: {self.liftoff_gap_m:g} m must exceed "
                f"landing.contact_gap_m = {self.contact_gap_m:g} m; allowed ({self.contact_gap_m:g}"
                ", 1] m"
            )


@dataclass(frozen=True)
class EstimatorParams:
    """Kalman filter noise model and outlier gate (section ``[estimator]``).

    Standard deviations of white measurement noise per sample, of the process noise as
    intensities (per square root of a second), and of the initial estimate.

    Parameters
    ----------
    gap_noise_m : float
        Laser gap noise (m), in (0, 1].
    hoist_position_noise_m : float
        Encoder position noise (m), in (0, 1].
    hoist_speed_noise_m_s : float
        Encoder speed noise (m/s), in (0, 1].
    heel_noise_rad : float
        Inclinometer noise (rad), in (0, 0.1].
    heel_rate_noise_rad_s : float
        Roll-rate sensor (gyro) noise (rad/s), in (0, 0.1].
    roll_acceleration_noise_rad_s2 : float
        Unmodelled roll acceleration (waves, other cargo), rad/s^2/sqrt(Hz), in (0, 1].
    disturbance_walk_rad : float
        Random walk of the steady disturbance, expressed as the static heel it causes,
        rad/sqrt(s), in (0, 1].
    hoist_acceleration_noise_m_s2 : float
        Unmodelled hoist acceleration, m/s^2/sqrt(Hz), in (0, 10].
    initial_heel_std_rad, initial_roll_rate_std_rad_s, initial_disturbance_std_rad : float
        Initial uncertainty of the roll states, in (0, 1].
    innovation_gate_sigma : float
        A measurement whose normalised innovation exceeds this many standard deviations is
        rejected as an outlier, in [2, 1000].
    max_rejected_steps : int
        After this many consecutive rejections of the same sensor the filter accepts it again
        with the covariance reset (a real change, not an outlier), in [1, 1000].
    steady_state_tolerance : float
        The filter runs on its precomputed steady-state gains while the sensor set is the same
        as in the previous steps; after a change (dropout, rejection, re-initialisation) it
        runs time-varying until every covariance entry is within this fraction of
        ``sqrt(P_ii P_jj)`` of the steady state, in [0, 0.1] (0: never steady-state).
    timestamp_resolution_s : float
        The filter predicts over the real interval between two measurement time stamps, in
        whole samples plus sub-steps of ``dt_s / round(dt_s / timestamp_resolution_s)`` (at most
        1000 sub-steps per sample; precomputed), s, in [1e-5, 0.1].
    drive_monitor_time_constant_s : float
        Time constant of the drive-tracking monitor: the encoder speed is compared with a model
        of the drive (first-order lag ``hoist.drive_lag_s`` driven by the commands sent) that is
        pulled towards the encoder with this time constant (s), in [0.05, 10].
    drive_fault_speed_error_m_s : float
        A monitor residual (encoder minus model speed) against the direction of the commanded
        acceleration beyond this, for ``drive_fault_confirm_s``, flags ``DRIVE_FAULT``
        (m/s), in (0, 5].
    drive_fault_confirm_s : float
        How long the residual must persist (s), in [0, 10].
    drive_fault_acceleration_fraction : float
        While the drive is flagged the plan's acceleration bounds are scaled by this fraction
        (a drive that under-achieves its acceleration must brake earlier), in (0, 1].
    drive_hold_speed_error_m_s : float
        A monitor residual against the commanded acceleration beyond this (m/s), for
        ``drive_fault_confirm_s``, means the drive does not follow at all (stuck, braking,
        saturated): the reference is ramped towards the measured speed (a stuck drive gets a
        stop, no wind-up) until the residual falls below it again, in (0, 5].
    drive_lag_max_factor : float
        The drive's lag is identified online from the encoder and the commands (least squares
        on ``v_(k+1) - r = alpha (v_k - r)``, forgetting factor 0.98, samples with
        ``|v - r| > 2 cm/s``) and clipped to ``[1, drive_lag_max_factor]`` times
        ``hoist.drive_lag_s``. While the drive is flagged (``DRIVE_FAULT``) the plan starts from
        where the slower drive will take the container, ``z + (v - r)(tau_est - tau)``, and the
        creep's pessimistic gap is shifted the same way; in [1, 20] (1: off).
    drive_lag_replan_factor : float
        While the drive is flagged, an identified lag this many times (or 1/this) the lag the
        plan's model has makes the controller rebuild the QP with the identified lag (at most
        three times per landing; the step that does it takes tens of milliseconds, the QP's
        construction: N = 100, about 35 ms on the benchmark machine). The plan then predicts
        the slow drive itself and the height shift above uses the remaining difference. The
        estimator keeps the configured lag (the encoder corrects its speed every sample);
        `reset` restores the configured lag. In [1, 100] (above ``drive_lag_max_factor``: off).
    gap_latency_s, heel_latency_s, heel_rate_latency_s : float
        Mean age of the laser, inclinometer and roll-rate readings when they reach the
        controller (the sensor's latency plus half its sample period when it is sampled
        slower than the controller), s, in [0, 0.5]. The filter compares each reading with
        the state that long ago (``h e^(-A L) x`` less the inputs over ``L``): a laser that
        lags by 30 ms reads 4.5 cm long while the container descends at 1.5 m/s, which the
        filter would otherwise put into the heel. The encoder is taken as current.
    wave_period_s : float
        Period of the wave-moment resonator (s): 0 (no wave model) or in [2, 60]. With a
        period the filter adds the swell's roll moment as two states, expressed as the static
        heel it would cause (``w``, ``w'``), a damped oscillator driven by white noise,
        ``w'' = -wn^2 w - 2 zeta wn w' + noise`` (``wn = 2 pi / wave_period_s``), acting on the
        roll like the disturbance ``d``. Set it to the swell's peak period (a forecast or a wave
        buoy); a period 25 % off still does most of the good (controller/README.md §3). The
        plan holds the estimated moment over the horizon. With 0 and ``swell_detection``, the
        period is found from the observed roll (`controller.swell`).
    wave_damping_ratio : float
        The resonator's damping ratio, in (0, 1]: the bandwidth of the swell it expects.
    wave_moment_std_rad : float
        Standard deviation of the resonator's stationary moment, as the static heel it would
        cause (rad), in (0, 0.1]: sets its process noise and initial uncertainty.
    swell_detection : bool
        With ``wave_period_s`` 0: look for swell in the observed roll (`controller.swell`)
        and, once found during the approach, switch the wave filter on at the period found
        (``StepFlag.SWELL_DETECTED`` from then on). Off: the filter never changes.
    swell_window_s : float
        The detector's sliding window (s), in [30, 600]: a swell line is reported once the
        window spans 2.5 of its periods and tells it from the natural roll.
    swell_min_amplitude_rad : float
        The smallest roll amplitude reported as swell (rad), in (0, 0.1].
    swell_prior_max_age_s : float
        The oldest swell a prior may carry into a landing (s), in [0, 86400]: with detection
        on, a ``LandingMPC(..., prior=...)`` whose swell was found at most this long before
        the landing's first step (on the measurements' clock) starts the landing with the wave
        filter at that period (controller/README.md §3). 0: a prior's swell is never used.
    """

    gap_noise_m: float = 0.005
    hoist_position_noise_m: float = 0.002
    hoist_speed_noise_m_s: float = 0.01
    heel_noise_rad: float = 5.0e-4
    heel_rate_noise_rad_s: float = 2.0e-4
    roll_acceleration_noise_rad_s2: float = 2.0e-4
    disturbance_walk_rad: float = 2.0e-4
    hoist_acceleration_noise_m_s2: float = 0.2
    initial_heel_std_rad: float = 0.03
    initial_roll_rate_std_rad_s: float = 0.01
    initial_disturbance_std_rad: float = 0.03
    innovation_gate_sigma: float = 6.0
    max_rejected_steps: int = 10
    steady_state_tolerance: float = 1.0e-2
    timestamp_resolution_s: float = 1.0e-3
    drive_monitor_time_constant_s: float = 1.0
    drive_fault_speed_error_m_s: float = 0.1
    drive_fault_confirm_s: float = 0.3
    drive_fault_acceleration_fraction: float = 0.45
    drive_hold_speed_error_m_s: float = 0.3
    drive_lag_max_factor: float = 5.0
    drive_lag_replan_factor: float = 1.25
    gap_latency_s: float = 0.03
    heel_latency_s: float = 0.075
    heel_rate_latency_s: float = 0.0
    wave_period_s: float = 0.0
    wave_damping_ratio: float = 0.3
    wave_moment_std_rad: float = 0.005
    swell_detection: bool = True
    swell_window_s: float = 120.0
    swell_min_amplitude_rad: float = 1.5e-3
    swell_prior_max_age_s: float = 1200.0

    _RANGES: ClassVar[RangeTable] = {
        "gap_noise_m": interval("(0, 1]", "m"),
        "hoist_position_noise_m": interval("(0, 1]", "m"),
        "hoist_speed_noise_m_s": interval("(0, 1]", "m/s"),
        "heel_noise_rad": interval("(0, 0.1]", "rad"),
        "heel_rate_noise_rad_s": interval("(0, 0.1]", "rad/s"),
        "roll_acceleration_noise_rad_s2": interval("(0, 1]", "rad/s^2"),
        "disturbance_walk_rad": interval("(0, 1]", "rad"),
        "hoist_acceleration_noise_m_s2": interval("(0, 10]", "m/s^2"),
        "initial_heel_std_rad": interval("(0, 1]", "rad"),
        "initial_roll_rate_std_rad_s": interval("(0, 1]", "rad/s"),
        "initial_disturbance_std_rad": interval("(0, 1]", "rad"),
        "innovation_gate_sigma": interval("[2, 1000]"),
        "max_rejected_steps": interval("[1, 1000]"),
        "steady_state_tolerance": interval("[0, 0.1]"),
        "timestamp_resolution_s": interval("[1e-5, 0.1]", "s"),
        "drive_monitor_time_constant_s": interval("[0.05, 10]", "s"),
        "drive_fault_speed_error_m_s": interval("(0, 5]", "m/s"),
        "drive_fault_confirm_s": interval("[0, 10]", "s"),
        "drive_fault_acceleration_fraction": interval("(0, 1]"),
        "drive_hold_speed_error_m_s": interval("(0, 5]", "m/s"),
        "drive_lag_max_factor": interval("[1, 20]"),
        "drive_lag_replan_factor": interval("[1, 100]"),
        "gap_latency_s": interval("[0, 0.5]", "s"),
        "heel_latency_s": interval("[0, 0.5]", "s"),
        "heel_rate_latency_s": interval("[0, 0.5]", "s"),
        "wave_period_s": interval("[0, 60]", "s"),
        "wave_damping_ratio": interval("(0, 1]"),
        "wave_moment_std_rad": interval("(0, 0.1]", "rad"),
        "swell_window_s": interval("[30, 600]", "s"),
        "swell_min_amplitude_rad": interval("(0, 0.1]", "rad"),
        "swell_prior_max_age_s": interval("[0, 86400]", "s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "estimator", self._RANGES)
        _require_bool("estimator.swell_detection", self.swell_detection)
        if 0.0 < self.wave_period_s < 2.0:
            raise ConfigError(
                f"estimator.wave_period_s: {self.wave_period_s:g} s is outside the allowed "
                "values: 0 (no wave model) or [2, 60] s"
            )


@dataclass(frozen=True)
class MeasurementLimits:
    """Plausibility limits on measurements and the timing rules (section ``[measurement]``).

    A reading outside its range is treated as missing for this step (status
    ``BAD_MEASUREMENT``), never clipped into range.

    Parameters
    ----------
    gap_min_m, gap_max_m : float
        Plausible laser gap (m); ``gap_min_m`` in [-1, 0], ``gap_max_m`` in (0, 1000].
    hoist_position_min_m, hoist_position_max_m : float
        Plausible container height above the gantry base (m), in [-1000, 1000], min < max.
    max_abs_hoist_speed_m_s : float
        Plausible encoder speed magnitude (m/s), in (0, 50].
    max_abs_heel_rad : float
        Plausible inclinometer reading magnitude (rad), in (0, 1.5].
    max_abs_heel_rate_rad_s : float
        Plausible roll-rate reading magnitude (rad/s), in (0, 5].
    max_rope_force_factor : float
        Plausible rope force as a multiple of the container's weight, in (1, 100].
    min_rope_force_n : float
        Plausible lowest rope force reading (N), in [-1e7, 0].
    timing_tolerance : float
        Time-stamp steps outside ``[1 - tol, 1 + tol] * dt_s`` raise the ``TIMING`` flag, in
        [0, 1).
    stale_timeout_s : float
        A time-stamp step longer than this re-initialises the estimator (s), in (0, 3600].
    max_plan_hold_steps : int
        How many steps a previous plan may be followed when a step cannot solve (bad time stamp,
        solver failure) before the command decelerates to zero, in [0, 400].
    frozen_gap_window_s : float
        A laser gap that stays within ``frozen_gap_tolerance_m`` of one value for this long
        while the encoder and the deck estimate say it must have moved by more than
        ``frozen_gap_min_motion_m`` is declared frozen (``GAP_FROZEN``): it is not used (a
        dropout) until it changes again (s), in (0, 10]. Longer than the laser's own sample
        period (a slower laser repeats its readings legitimately).
    frozen_gap_tolerance_m : float
        What counts as the same reading (m), in [0, 0.1].
    frozen_gap_min_motion_m : float
        The motion of the gap (from the encoder and the deck estimate) over the window beyond
        which a constant reading is implausible (m), in (0, 10].
    blind_gap_timeout_s : float
        A gap not measured (dropouts, a frozen laser) for longer than this while the estimated
        gap is within ``blind_gap_margin_m`` plus three standard deviations of its
        uncertainty makes the approach end in a creep: the controller enters ``TOUCHDOWN``
        (the touchdown press speed relative to the estimated deck) and waits for the rope
        force (s), in [0, 10].
    blind_gap_margin_m : float
        See ``blind_gap_timeout_s`` (m), in [0, 10]. Also where a flagged drive
        (``DRIVE_FAULT``) ends its approach in that creep: with the drive not doing what the
        plan assumes, the last part is closed on the measured gap.
    gap_drift_sigma, gap_drift_margin_m, gap_drift_max_closing_speed_m_s, gap_drift_confirm_s
        The laser-drift monitor, which runs only while an inclinometer reading arrives (with
        the laser and the encoder alone a drift cannot be told from the ship heeling away). A
        second filter runs on the encoder and the inclinometer only; while the closing speed
        is below ``gap_drift_max_closing_speed_m_s`` (m/s, in (0, 5]: a laser latency other
        than the configured one biases a fast descent), a difference between the two gap
        estimates beyond ``gap_drift_sigma`` (in [1, 100]) standard deviations (the two
        filters' variances added) plus ``gap_drift_margin_m`` (m, in [0, 1]), held for
        ``gap_drift_confirm_s`` (s, in [0, 10]), flags ``GAP_DRIFT``: the laser is not used for
        the rest of the landing and the estimate restarts from the laser-free one.
    """

    gap_min_m: float = -0.2
    gap_max_m: float = 100.0
    hoist_position_min_m: float = -100.0
    hoist_position_max_m: float = 200.0
    max_abs_hoist_speed_m_s: float = 5.0
    max_abs_heel_rad: float = 0.6
    max_abs_heel_rate_rad_s: float = 0.5
    max_rope_force_factor: float = 4.0
    min_rope_force_n: float = -1.0e5
    timing_tolerance: float = 0.5
    stale_timeout_s: float = 1.0
    max_plan_hold_steps: int = 5
    frozen_gap_window_s: float = 0.25
    frozen_gap_tolerance_m: float = 1.0e-4
    frozen_gap_min_motion_m: float = 0.02
    blind_gap_timeout_s: float = 0.2
    blind_gap_margin_m: float = 0.3
    gap_drift_sigma: float = 3.0
    gap_drift_margin_m: float = 0.01
    gap_drift_max_closing_speed_m_s: float = 0.3
    gap_drift_confirm_s: float = 0.2

    _RANGES: ClassVar[RangeTable] = {
        "gap_min_m": interval("[-1, 0]", "m"),
        "gap_max_m": interval("(0, 1000]", "m"),
        "hoist_position_min_m": interval("[-1000, 1000]", "m"),
        "hoist_position_max_m": interval("[-1000, 1000]", "m"),
        "max_abs_hoist_speed_m_s": interval("(0, 50]", "m/s"),
        "max_abs_heel_rad": interval("(0, 1.5]", "rad"),
        "max_abs_heel_rate_rad_s": interval("(0, 5]", "rad/s"),
        "max_rope_force_factor": interval("(1, 100]"),
        "min_rope_force_n": interval("[-1e7, 0]", "N"),
        "timing_tolerance": interval("[0, 1)"),
        "stale_timeout_s": interval("(0, 3600]", "s"),
        "max_plan_hold_steps": interval("[0, 400]"),
        "frozen_gap_window_s": interval("(0, 10]", "s"),
        "frozen_gap_tolerance_m": interval("[0, 0.1]", "m"),
        "frozen_gap_min_motion_m": interval("(0, 10]", "m"),
        "blind_gap_timeout_s": interval("[0, 10]", "s"),
        "blind_gap_margin_m": interval("[0, 10]", "m"),
        "gap_drift_sigma": interval("[1, 100]"),
        "gap_drift_margin_m": interval("[0, 1]", "m"),
        "gap_drift_max_closing_speed_m_s": interval("(0, 5]", "m/s"),
        "gap_drift_confirm_s": interval("[0, 10]", "s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "measurement", self._RANGES)
        if not self.hoist_position_max_m > self.hoist_position_min_m:
            raise ConfigError(
                f"measurement.hoist_position_max_m: {self.hoist_position_max_m:g} m must exceed "
                f"measurement.hoist_position_min_m = {self.hoist_position_min_m:g} m"
            )


@dataclass(frozen=True)
class SolverSettings:
    """QP solver settings (section ``[solver]``).

    Parameters
    ----------
    osqp_eps_abs, osqp_eps_rel : float
        OSQP absolute and relative tolerances, in [1e-10, 1e-2].
    osqp_max_iter : int
        OSQP iteration limit, in [10, 100000].
    osqp_polishing : bool
        Polish OSQP's solution (an active-set refinement; gives exact active constraints).
    osqp_rho : float
        OSQP's initial ADMM step, in [1e-6, 1e6].
    osqp_adaptive_rho_interval : int
        Iterations between rho updates, in [1, 10000]; a fixed number keeps the solve
        deterministic (OSQP's automatic choice depends on the measured setup time).
    osqp_check_termination : int
        Iterations between OSQP's termination checks, in [1, 1000].
    osqp_scaling_iterations : int
        Ruiz equilibration iterations at setup, in [0, 100].
    osqp_shift_dual : bool
        Warm-start OSQP's dual with the previous one shifted by one step (true) or as it was
        (false); the primal is always shifted.
    daqp_iter_limit : int
        DAQP iteration limit, in [10, 100000].
    daqp_primal_tol : float
        DAQP primal feasibility tolerance, in [1e-12, 1e-3].
    daqp_iteration_time_s : float
        Nominal cost of one DAQP iteration (s), in [1e-8, 1e-2]: DAQP's iteration cap is
        ``min(daqp_iter_limit, deadline_s / daqp_iteration_time_s)`` (a deterministic bound
        beside DAQP's own time limit).
    daqp_move_blocks : int
        Move blocking for the condensed backends (``"active_set"`` and ``"daqp"``), 0 (off,
        the default) or in [2, horizon_steps]:
        the plan's speed changes are held constant over this many blocks of the horizon, of
        lengths growing from one step (`controller.qp.move_blocks`), so the condensed QP has
        ``daqp_move_blocks + 2`` variables instead of ``N + 2``. The first block is the first
        step alone: the command sent is as free as without blocking. OSQP ignores it.
    constraint_margin_m_s : float
        The hard limits on the speed reference, its change and the change of that change are
        tightened by this much inside the QP (m/s), in [0, 0.01], so that a solution that is
        only accurate to the solver's tolerance still meets the true limits (the command's
        final guard then clips nothing). Same for both backends.
    prime_on_reset : bool
        Keep a private second controller (built at construction from the same config and
        model) and step it a few ticks at rest at every ``reset``, so that the landing's first
        step runs code that has just run, in warm caches (controller/README.md §5, "The first
        step", with what it costs: a second construction, the second controller's memory, and
        its reset and ticks in every ``reset``). The commands do not depend on it (tested).
        Off for runs with no deadline (sweeps, tests of something else).
    """

    osqp_eps_abs: float = 1.0e-4
    osqp_eps_rel: float = 1.0e-4
    osqp_max_iter: int = 4000
    osqp_polishing: bool = False
    osqp_rho: float = 0.1
    osqp_adaptive_rho_interval: int = 25
    osqp_check_termination: int = 5
    osqp_scaling_iterations: int = 10
    osqp_shift_dual: bool = False
    daqp_iter_limit: int = 2000
    daqp_primal_tol: float = 1.0e-7
    daqp_iteration_time_s: float = 2.0e-6
    daqp_move_blocks: int = 0
    constraint_margin_m_s: float = 1.0e-4
    prime_on_reset: bool = True

    _RANGES: ClassVar[RangeTable] = {
        "osqp_eps_abs": interval("[1e-10, 1e-2]"),
        "osqp_eps_rel": interval("[1e-10, 1e-2]"),
        "osqp_max_iter": interval("[10, 100000]"),
        "osqp_rho": interval("[1e-6, 1e6]"),
        "osqp_adaptive_rho_interval": interval("[1, 10000]"),
        "osqp_check_termination": interval("[1, 1000]"),
        "osqp_scaling_iterations": interval("[0, 100]"),
        "daqp_iter_limit": interval("[10, 100000]"),
        "daqp_primal_tol": interval("[1e-12, 1e-3]"),
        "daqp_iteration_time_s": interval("[1e-8, 1e-2]", "s"),
        "daqp_move_blocks": interval("[0, 400]"),
        "constraint_margin_m_s": interval("[0, 0.01]", "m/s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "solver", self._RANGES)
        _require_bool("solver.osqp_polishing", self.osqp_polishing)
        _require_bool("solver.osqp_shift_dual", self.osqp_shift_dual)
        _require_bool("solver.prime_on_reset", self.prime_on_reset)


@dataclass(frozen=True)
class IdentificationParams:
    """The ship's condition learnt from the landings: thresholds (section ``[identification]``).

    Used by `controller.identification` (the consistency alarm, and when an identified value
    replaces the booked one in the next landing's model). None of it acts inside ``step()``.

    Parameters
    ----------
    heel_tolerance_rad : float
        Consistency alarm: a measured static heel (before the landing) further than this from
        the booked one is flagged (rad), in (0, 0.2].
    heel_change_tolerance_fraction : float
        Consistency alarm: a measured static heel change under the container's moment that
        differs from the booked change by more than this fraction of it is flagged, in (0, 1].
    period_tolerance_fraction : float
        Consistency alarm: a measured natural roll period that differs from the booked one by
        more than this fraction is flagged, in (0, 1].
    confidence_sigmas : float
        An identified value replaces the booked one only when it differs from it by more than
        this many of its standard deviations, in [0, 10].
    max_relative_std : float
        ... and when its standard deviation is at most this fraction of it, in (0, 1].
    min_decay_cycles : float
        Shortest roll record (in periods of the booked roll) from which the period and the
        damping are identified, in [0.5, 20]; a shorter one gives only a static heel (with
        the booked period and damping held fixed in its fit).
    gm_relative_std_floor : float
        Least standard deviation of a landing's GM fit, as a fraction of it, in [0, 0.5]: what
        its heel record's model leaves out even on a clean record (the linear roll model, the
        container's centre of gravity at half its height, an inclinometer's alignment).
    gm_plausible_min_factor, gm_plausible_max_factor : float
        A landing's GM fit outside these factors of the booked GM is not physical for a ship
        whose booklet is in service and is rejected (`controller.identification.GMRejection`):
        min in (0, 1], max in [1, 100]. The issue's mismatches are -30 % / +20 %; a fit below
        0.3x or above 3x is a record the inclining principle cannot read (another crane's
        moment, a swell), not a booklet's error.
    merge_gate_sigmas : float
        `controller.identification.merge_identified` keeps the held GM when the latest fit
        differs from it by more than this many combined standard deviations, in (0, 20]: at 3,
        a Gaussian fit with an honest std is kept out 0.27 % of the time.
    booked_gm_relative_std : float
        The booked GM's standard deviation as a fraction of it, in (0, 1]: the held estimate
        before the first landing's fit (`controller.identification.merge_identified`). A
        booklet's GM is off by its KG error; at 0.1 a plant 15 % off (the Monte-Carlo's
        largest) is 1.5 of its stds away and a fit with an honest 1 % std moves the held GM
        to within 0.15 % of its own value.
    gm_change_fits : int
        How many kept-out fits that agree with each other (within the same gate) replace the
        held GM as a genuine change, in [2, 10]. At 2, two fits biased alike by other cranes'
        unannounced moments passed for a change on B-354's 200-move plan; at 3 a wrong held
        GM is left after three clean landings.
    """

    heel_tolerance_rad: float = 0.005
    heel_change_tolerance_fraction: float = 0.15
    period_tolerance_fraction: float = 0.1
    confidence_sigmas: float = 2.0
    max_relative_std: float = 0.25
    min_decay_cycles: float = 1.5
    gm_relative_std_floor: float = 0.01
    gm_plausible_min_factor: float = 0.3
    gm_plausible_max_factor: float = 3.0
    merge_gate_sigmas: float = 3.0
    booked_gm_relative_std: float = 0.1
    gm_change_fits: int = 3

    _RANGES: ClassVar[RangeTable] = {
        "heel_tolerance_rad": interval("(0, 0.2]", "rad"),
        "heel_change_tolerance_fraction": interval("(0, 1]"),
        "period_tolerance_fraction": interval("(0, 1]"),
        "confidence_sigmas": interval("[0, 10]"),
        "max_relative_std": interval("(0, 1]"),
        "min_decay_cycles": interval("[0.5, 20]"),
        "gm_relative_std_floor": interval("[0, 0.5]"),
        "gm_plausible_min_factor": interval("(0, 1]"),
        "gm_plausible_max_factor": interval("[1, 100]"),
        "merge_gate_sigmas": interval("(0, 20]"),
        "booked_gm_relative_std": interval("(0, 1]"),
        "gm_change_fits": interval("[2, 10]"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "identification", self._RANGES)


_SECTIONS: dict[str, type] = {
    "hoist": HoistLimits,
    "weights": CostWeights,
    "landing": LandingParams,
    "estimator": EstimatorParams,
    "measurement": MeasurementLimits,
    "solver": SolverSettings,
    "identification": IdentificationParams,
}


@dataclass(frozen=True)
class MPCConfig:
    """Everything the landing controller is configured with (frozen; see the module docstring).

    Parameters
    ----------
    dt_s : float
        Controller sample time (s), in [0.005, 2]; `LandingMPC.step` is called once per sample.
    horizon_steps : int
        Prediction horizon ``N`` (steps), in [10, 400].
    backend : str
        QP backend: ``"active_set"`` (the default: the condensed QP on our compiled dual
        active-set solver, `controller.active_set`; controller/README.md §2), ``"daqp"`` (the
        same condensed QP on DAQP) or ``"osqp"`` (the sparse QP). Why the default:
        controller/README.md §7.
    deadline_s : float or None
        Time limit of one QP solve (s), in (0, dt_s]; None (the default, omitted in TOML): the
        sample time ``dt_s``. OSQP's ``time_limit``; DAQP's time limit and iteration cap. A
        solve that hits it is not used: the command follows the previous plan shifted by one
        step (see controller/README.md, fallbacks). A limit that can trigger in normal
        operation makes the commands depend on the machine's load (wall time): keep it a
        safety bound, well above the measured solve times. `solve_deadline_s` is the value
        in force.
    hoist, weights, landing, estimator, measurement, solver, identification
        The sections (see their classes).
    """

    dt_s: float = 0.05
    horizon_steps: int = 100
    backend: str = DEFAULT_BACKEND
    deadline_s: float | None = None
    hoist: HoistLimits = field(default_factory=HoistLimits)
    weights: CostWeights = field(default_factory=CostWeights)
    landing: LandingParams = field(default_factory=LandingParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    measurement: MeasurementLimits = field(default_factory=MeasurementLimits)
    solver: SolverSettings = field(default_factory=SolverSettings)
    identification: IdentificationParams = field(default_factory=IdentificationParams)

    _RANGES: ClassVar[RangeTable] = {
        "dt_s": interval("[0.005, 2]", "s"),
        "horizon_steps": Interval(*HORIZON_STEPS_RANGE, unit="steps"),
        "deadline_s": interval("(0, 2]", "s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "", self._RANGES)
        _require_choice("backend", self.backend, BACKENDS)
        if self.deadline_s is not None and self.deadline_s > self.dt_s:
            raise ConfigError(
                f"deadline_s: {self.deadline_s:g} s exceeds dt_s = {self.dt_s:g} s; allowed "
                f"(0, {self.dt_s:g}] s (a solve must end within the sample)"
            )
        for name, cls in _SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ConfigError(f"{name}: expected a {cls.__name__}, got {type(value).__name__}")
        blocks = self.solver.daqp_move_blocks
        if blocks != 0 and not 2 <= blocks <= self.horizon_steps:
            raise ConfigError(
                f"solver.daqp_move_blocks: {blocks} is neither 0 (off) nor in "
                f"[2, {self.horizon_steps}] (2 to horizon_steps)"
            )

    # ------------------------------------------------------------------ derived
    @property
    def solve_deadline_s(self) -> float:
        """The QP's time limit in force (s): ``deadline_s``, or ``dt_s`` when it is None."""
        return self.dt_s if self.deadline_s is None else float(self.deadline_s)

    @property
    def horizon_s(self) -> float:
        """Prediction horizon in seconds, ``dt_s * horizon_steps``."""
        return self.dt_s * self.horizon_steps

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, table: str = "") -> MPCConfig:
        """Build a config from a nested mapping (the TOML layout); missing keys take defaults.

        Parameters
        ----------
        data : Mapping
            The config's keys and tables.
        table : str
            Name of the table ``data`` was read from (``"controller"`` for a scenario's
            ``[controller]``); it prefixes every key in messages (``controller.weights.x``).
            ``""`` (default): the keys are named as in a config file of their own.

        Raises
        ------
        ConfigError
            On an unknown key or table, a wrong type or a value out of range (naming it).
        """
        if not table:
            return cls._from_dict(data, "config")
        try:
            return cls._from_dict(data, table)
        except ConfigError as exc:
            msg = str(exc)
            if not msg.startswith(f"{table}:"):
                msg = f"{table}.{msg}"
            raise ConfigError(msg) from exc

    @classmethod
    def _from_dict(cls, data: Mapping[str, Any], name: str) -> MPCConfig:
        """`from_dict`, with ``name`` for the mapping itself in messages."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{name}: expected a table of keys, got {type(data).__name__}")
        top = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - top)
        if unknown:
            raise ConfigError(f"{name}: unknown key(s) {unknown}; allowed keys: {sorted(top)}")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key in _SECTIONS:
                kwargs[key] = _from_mapping(_SECTIONS[key], value, key)
            else:
                if isinstance(value, Mapping):
                    raise ConfigError(f"{key}: expected a value, got a table")
                kwargs[key] = value
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> MPCConfig:
        """Load a config from a TOML file (see the module docstring for the layout).

        Raises
        ------
        ConfigError
            If the file cannot be read or parsed, or on any invalid key or value; the message
            starts with the file's name, then the key with its table
            (``"config file 'mpc.toml': weights.gap_weight_1_m2: ..."``; a key outside any
            table is named alone, an unknown one as ``top level: unknown key(s) ...``).
        """
        where = f"config file {os.fspath(path)!r}"
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except OSError as exc:
            raise ConfigError(f"{where}: cannot be read: {exc.strerror or exc}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{where}: invalid TOML: {exc}") from exc
        try:
            return cls._from_dict(data, "top level")
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from exc

    def to_dict(self) -> dict[str, Any]:
        """The config as a nested dict of plain values (the TOML layout; inverse of from_dict)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in _SECTIONS:
                out[f.name] = {g.name: getattr(value, g.name) for g in dataclasses.fields(value)}
            elif value is not None:  # (TOML has no null: an omitted key is its default)
                out[f.name] = value
        return out
