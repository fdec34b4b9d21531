"""Baseline hoist controllers behind the `controller.interface.HoistController` interface.

`StaticBaseline`
    The method the paper criticises: the landing height is computed once, from the *static* heel
    with the container's weight on board (and its parallel sinkage). The hoist runs at full speed
    down a braking profile that reaches creep speed at a conventional slow-down height above that
    level and creeps until the load cell sees the rope unload.
`ReactiveBaseline`
    Gap following without prediction: the lowering speed is proportional to the laser gap,
    limited to ``[creep, max]``, creep below a small gap; the same transfer and release.

Transfer and release, as a crane driver does them today (both baselines):

1. **Landed**: the load cell reads below ``landed_force_fraction`` (80 %) of the container's
   weight (without a load-cell reading: the laser gap below ``contact_gap_m``); phase
   ``LOAD_TRANSFER``.
2. **Pay out at a fixed rate**, ``payout_speed_m_s``, while the container rests (the same
   landed test, and the laser, where it reads, no more than `AIRBORNE_GAP_M` above the deck);
   otherwise hold the hook: a rope never slackens while the container is in the air (the deck
   rolling away under it gives the rope its weight back, and the driver waits).
3. **Release** when the rope is slack: the load cell below ``released_force_fraction`` (2 %)
   of the weight, the metrics' transfer threshold (`sim.metrics.TRANSFER_FORCE_FRACTION`);
   without a reading, after ``blind_payout_m`` of pay-out. The twistlocks open (phase
   ``RELEASED``), then the hook pays out ``slack_m`` more at ``slack_speed_m_s``, so that the
   rolling deck does not take the rope again, and holds: it never hoists after the release (the
   spreader's lift-off is not simulated).

The pay-out rate is an assumption, neither measured nor taken from a published source:
0.1 m/s, the creep speed the baselines land at (7 % of the bundled scenarios' 1.5 m/s hoist
speed), as a driver who keeps the joystick in its landing notch until the slack-rope lamp
lights. The rope's elastic stretch under a 36 t box on 3e8 N of axial stiffness is about
1.2 mm per metre of rope, so on a still deck the rope unloads within a fraction of a second of
the landing detection (0.04-0.7 s in the bundled scenarios).

Both rate-limit their command to the hoist's acceleration limit at their control period, never
raise from `step` and report `Status.BAD_MEASUREMENT` / `Status.GAP_DROPOUT` on bad samples.
Sign: ``hoist_speed_ref_m_s`` positive up (lowering is negative).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import ClassVar

from controller.interface import Command, Measurement, Phase, Status
from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError
from ship_model.ranges import RangeTable, check_fields, interval
from sim.task import LandingTask

__all__ = [
    "AIRBORNE_GAP_M",
    "ReactiveBaseline",
    "ReactiveBaselineConfig",
    "StaticBaseline",
    "StaticBaselineConfig",
]

logger = logging.getLogger(__name__)

#: Laser gap above which a landed container counts as in the air again (m): no pay-out then.
#: Five standard deviations of the noisiest laser in the bundled scenarios and the landing
#: benchmark (10 mm).
AIRBORNE_GAP_M: float = 0.05


#: Ranges of the fields both baselines have.
_COMMON_RANGES: RangeTable = {
    "creep_speed_m_s": interval("(0, 1]"),
    "payout_speed_m_s": interval("(0, 2]"),
    "landed_force_fraction": interval("[0.05, 0.99]"),
    "released_force_fraction": interval("[0, 0.5]"),
    "slack_m": interval("[0, 5]"),
    "blind_payout_m": interval("[0, 5]"),
    "slack_speed_m_s": interval("(0, 2]"),
    "contact_gap_m": interval("[-0.1, 0.5]"),
}


def _check(prefix: str, cfg: StaticBaselineConfig | ReactiveBaselineConfig) -> None:
    check_fields(cfg, prefix, cfg._RANGES)
    if cfg.released_force_fraction >= cfg.landed_force_fraction:
        raise ConfigError(
            f"{prefix}.released_force_fraction: {cfg.released_force_fraction:g} must be below "
            f"landed_force_fraction ({cfg.landed_force_fraction:g})"
        )


@dataclass(frozen=True)
class StaticBaselineConfig:
    """Tuning of `StaticBaseline` (file table ``[static_baseline]``).

    Parameters
    ----------
    slowdown_height_m : float
        Height above the statically computed landing level where creep speed is reached, m,
        in [0, 20].
    creep_speed_m_s : float
        Creep (landing) speed, m/s (magnitude), in (0, 1].
    braking_accel_fraction : float
        Fraction of the hoist's acceleration limit used by the braking profile, (0, 1].
    landed_force_fraction : float
        The load is considered landed when the load cell reads below this fraction of the
        container's weight (or, without a load cell, when the gap falls below ``contact_gap_m``),
        in [0.05, 0.99].
    released_force_fraction : float
        The rope counts as slack (the twistlocks open) below this fraction of the weight, in
        [0, 0.5] and below ``landed_force_fraction``.
    payout_speed_m_s : float
        Fixed pay-out rate from the landing to the release, m/s (magnitude), in (0, 2] (the
        module docstring says where the figure comes from).
    slack_m : float
        Rope paid out after the release, m, in [0, 5]; then the hoist holds. 1 m keeps the rope
        slack under a deck that falls by up to 1 m from where it was at the release: a roll of
        up to 3.2 deg amplitude at the bundled scenarios' 8.8 m from the centreline.
    slack_speed_m_s : float
        Speed of that pay-out, m/s (magnitude), in (0, 2]: 0.3 m/s stays ahead of that deck's
        fall (8.8 m * 3.2 deg * 2 pi / 13 s = 0.24 m/s at the shortest roll period here).
    blind_payout_m : float
        Without a load-cell reading: the pay-out after the landing that counts as a slack
        rope, m, in [0, 5].
    contact_gap_m : float
        Gap reading that counts as contact when no load cell is fitted, m, in [-0.1, 0.5].
    """

    slowdown_height_m: float = 1.5
    creep_speed_m_s: float = 0.1
    braking_accel_fraction: float = 0.8
    landed_force_fraction: float = 0.8
    released_force_fraction: float = 0.02
    payout_speed_m_s: float = 0.1
    slack_m: float = 1.0
    slack_speed_m_s: float = 0.3
    blind_payout_m: float = 0.3
    contact_gap_m: float = 0.01

    _RANGES: ClassVar[RangeTable] = {
        "slowdown_height_m": interval("[0, 20]"),
        "braking_accel_fraction": interval("(0, 1]"),
        **_COMMON_RANGES,
    }

    def __post_init__(self) -> None:
        _check("static_baseline", self)


@dataclass(frozen=True)
class ReactiveBaselineConfig:
    """Tuning of `ReactiveBaseline` (file table ``[reactive_baseline]``).

    Parameters
    ----------
    gain_1_s : float
        Lowering speed per metre of measured gap, 1/s, in (0, 20].
    creep_speed_m_s : float
        Smallest lowering speed (and the speed below ``creep_gap_m``), m/s, in (0, 1].
    creep_gap_m : float
        Below this measured gap the hoist creeps (landing phase), m, in [0, 10].
    landed_force_fraction, released_force_fraction, payout_speed_m_s, contact_gap_m
        As in `StaticBaselineConfig`.
    slack_m, slack_speed_m_s, blind_payout_m
        As in `StaticBaselineConfig`.
    """

    gain_1_s: float = 0.35
    creep_speed_m_s: float = 0.1
    creep_gap_m: float = 0.3
    landed_force_fraction: float = 0.8
    released_force_fraction: float = 0.02
    payout_speed_m_s: float = 0.1
    slack_m: float = 1.0
    slack_speed_m_s: float = 0.3
    blind_payout_m: float = 0.3
    contact_gap_m: float = 0.01

    _RANGES: ClassVar[RangeTable] = {
        "gain_1_s": interval("(0, 20]"),
        "creep_gap_m": interval("[0, 10]"),
        **_COMMON_RANGES,
    }

    def __post_init__(self) -> None:
        _check("reactive_baseline", self)


class _BaselineCore:
    """Shared state machine: landing detection, pay-out, release; rate limit; bad samples."""

    def __init__(
        self, task: LandingTask, cfg: StaticBaselineConfig | ReactiveBaselineConfig
    ) -> None:
        self.task = task
        self.config = cfg
        self._vmax = task.hoist.max_speed_m_s
        self._dv = task.hoist.max_accel_m_s2 * task.control_period_s
        self._weight_n = task.container_mass_kg * G_M_S2
        self._creep = min(cfg.creep_speed_m_s, self._vmax)
        self._payout = min(cfg.payout_speed_m_s, self._vmax)
        self._slack_speed = min(cfg.slack_speed_m_s, self._vmax)
        self.reset()

    def reset(self) -> None:
        self._u = 0.0
        self._phase = Phase.APPROACH
        self._last_gap = math.nan
        self._last_pos = math.nan
        self._last_time = -math.inf
        self._landed_pos = math.nan
        self._release_pos = math.nan

    # -- helpers ------------------------------------------------------------------------
    def _limit(self, v_des: float) -> float:
        v = min(max(v_des, -self._vmax), self._vmax)
        v = min(max(v, self._u - self._dv), self._u + self._dv)
        self._u = v
        return v

    def _gap(self, m: Measurement) -> tuple[float, bool]:
        """Measured gap, or dead reckoning from the encoder through a dropout."""
        g = m.gap_m
        if g is not None and math.isfinite(g):
            self._last_gap = g
            self._last_pos = m.hoist_position_m
            return g, False
        if math.isfinite(self._last_gap):
            return self._last_gap + (m.hoist_position_m - self._last_pos), True
        return math.nan, True

    def _landed(self, m: Measurement, gap_m: float) -> bool:
        if math.isfinite(m.rope_force_n):
            return m.rope_force_n < self.config.landed_force_fraction * self._weight_n
        return math.isfinite(gap_m) and gap_m < self.config.contact_gap_m

    def _after_touchdown(self, m: Measurement, gap_m: float) -> float:
        """Speed demand in LOAD_TRANSFER and RELEASED (module docstring: pay out, release)."""
        cfg = self.config
        pos = m.hoist_position_m
        if self._phase == Phase.RELEASED:
            return -self._slack_speed if self._release_pos - pos < cfg.slack_m else 0.0
        if not math.isfinite(self._landed_pos):
            self._landed_pos = pos
        if math.isfinite(m.rope_force_n):
            slack = m.rope_force_n < cfg.released_force_fraction * self._weight_n
        else:
            slack = self._landed_pos - pos >= cfg.blind_payout_m
        if slack:
            self._phase = Phase.RELEASED  # twistlocks open
            self._release_pos = pos
            return -self._slack_speed if cfg.slack_m > 0.0 else 0.0
        airborne = math.isfinite(m.gap_m) and m.gap_m > AIRBORNE_GAP_M  # type: ignore[arg-type]
        if airborne or not self._landed(m, gap_m):
            return 0.0  # the container is in the air: hold
        return -self._payout

    def _command(self, v_des: float, status: Status, t0: float) -> Command:
        u = self._limit(v_des)
        return Command(
            hoist_speed_ref_m_s=u,
            phase=self._phase,
            status=status,
            fallback=status not in (Status.OK, Status.GAP_DROPOUT),
            step_time_s=time.perf_counter() - t0,
        )

    def _valid(self, m: Measurement) -> bool:
        try:
            ok = (
                math.isfinite(m.time_s)
                and math.isfinite(m.hoist_position_m)
                and math.isfinite(m.hoist_speed_m_s)
                and not math.isinf(m.gap_m)  # type: ignore[arg-type]
                and not math.isinf(m.rope_force_n)
            )
        except (TypeError, AttributeError):
            return False
        return bool(ok)

    def _desired(self, m: Measurement, gap_m: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, measurement: Measurement) -> Command:
        """One control step; never raises on a bad measurement (safe, rate-limited command)."""
        t0 = time.perf_counter()
        m = measurement
        if isinstance(m, Measurement) and m.gap_m is None:  # None: a dropout, like nan
            m = dataclasses.replace(m, gap_m=math.nan)
        if not self._valid(m):
            return self._command(0.0, Status.BAD_MEASUREMENT, t0)
        if m.time_s <= self._last_time:
            return self._command(0.0, Status.STALE_MEASUREMENT, t0)
        self._last_time = m.time_s
        gap, dropout = self._gap(m)
        status = Status.GAP_DROPOUT if dropout else Status.OK
        if self._phase in (Phase.LOAD_TRANSFER, Phase.RELEASED):
            return self._command(self._after_touchdown(m, gap), status, t0)
        if self._phase == Phase.TOUCHDOWN and self._landed(m, gap):
            self._phase = Phase.LOAD_TRANSFER
            return self._command(self._after_touchdown(m, gap), status, t0)
        v = self._desired(m, gap)
        if not math.isfinite(v):
            return self._command(0.0, Status.BAD_MEASUREMENT, t0)
        return self._command(v, status, t0)


class StaticBaseline(_BaselineCore):
    """Conventional landing on the statically computed deck level (see module docstring).

    Parameters
    ----------
    task : LandingTask
        The landing as booked; the target is `LandingTask.static_landing_height_m`.
    config : StaticBaselineConfig
        Slow-down height, creep speed, detection thresholds.
    """

    def __init__(self, task: LandingTask, config: StaticBaselineConfig | None = None) -> None:
        cfg = StaticBaselineConfig() if config is None else config
        #: Landing surface height the method aims at (above the gantry base), m.
        self.target_height_m: float = task.static_landing_height_m()
        self._a_brake = cfg.braking_accel_fraction * task.hoist.max_accel_m_s2
        self._static_cfg = cfg
        super().__init__(task, cfg)

    def _desired(self, m: Measurement, gap_m: float) -> float:
        cfg = self._static_cfg
        h = m.hoist_position_m - self.target_height_m - cfg.slowdown_height_m
        if h > 0.0 and self._phase == Phase.APPROACH:
            return -min(self._vmax, math.sqrt(self._creep**2 + 2.0 * self._a_brake * h))
        self._phase = Phase.TOUCHDOWN
        return -self._creep


class ReactiveBaseline(_BaselineCore):
    """Gap following without prediction (see module docstring).

    Parameters
    ----------
    task : LandingTask
        The landing (hoist limits, control period, container weight).
    config : ReactiveBaselineConfig
        Gain, creep speed and gap, detection thresholds.
    """

    def __init__(self, task: LandingTask, config: ReactiveBaselineConfig | None = None) -> None:
        cfg = ReactiveBaselineConfig() if config is None else config
        self._reactive_cfg = cfg
        super().__init__(task, cfg)

    def _desired(self, m: Measurement, gap_m: float) -> float:
        cfg = self._reactive_cfg
        if not math.isfinite(gap_m):
            return 0.0  # no gap reading ever: hold (a safe stop, reported by the caller)
        if gap_m < cfg.creep_gap_m or self._phase == Phase.TOUCHDOWN:
            self._phase = Phase.TOUCHDOWN
            return -self._creep
        return -min(self._vmax, max(self._creep, cfg.gain_1_s * gap_m))
