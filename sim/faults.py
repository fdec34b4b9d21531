"""Fault injection: what a scenario's ``[faults]`` table does to sensors, drive and solver.

Every key has a default that injects nothing; an unknown key or a bad value raises `ConfigError`
naming ``faults.<key>``, the value and the allowed range. Times are seconds from the start of the
run; a start time of ``inf`` (the default) means never. All random draws are made up front, per
controller tick, each kind of fault from its own stream
``numpy.random.default_rng([seed, seed_offset, kind])``: a seed fixes every fault, whatever the
controller does; adding one fault does not move the draws of another, and a longer run only
appends draws (the first ticks see the same faults).

Random faults (rates per second, drawn independently at each controller tick with probability
``rate*control_period_s``) act only inside the window
``[window_start_s, window_start_s + window_duration_s)``.

Laser gap sensor
    ``gap_dropout_rate_hz``: single missing readings (``nan``). ``gap_burst_start_s`` (a list)
    and ``gap_burst_duration_s`` (at most 2 s): bursts of missing readings. ``gap_spike_rate_hz``
    and ``gap_spike_m``: readings off by ``+-gap_spike_m`` (random sign). ``gap_freeze_start_s``
    and ``gap_freeze_duration_s``: the sensor repeats its last reading from before the start.
    ``gap_bias_start_s`` and ``gap_bias_rate_m_s``: a bias growing linearly from the start.
Any measurement field
    ``corrupt_field`` (a field of `controller.interface.Measurement`: ``time_s``, ``gap_m``,
    ``hoist_position_m``, ``hoist_speed_m_s``, ``rope_force_n``, ``heel_rad``...),
    ``corrupt_value`` (any float: ``nan``, ``inf``, ``-inf``, ``1e300``...),
    ``corrupt_rate_hz``: that field replaced by that value at random ticks.
Timing
    ``latency_jitter_s``: each measurement is taken up to this much before the tick (uniform,
    rounded to plant steps) and stamped with its true sample time (irregular time stamps).
    ``out_of_order_probability``: the tick receives the measurement of two ticks before (the
    time stamp goes backwards). ``stale_probability``: the tick receives the previous tick's
    measurement again (the time stamp does not advance).
Hoist drive (from ``drive_fault_start_s`` on)
    ``drive_speed_factor``: the drive saturates at this fraction of the configured speed limit;
    ``drive_lag_factor``: its speed loop is this much slower; ``drive_accel_factor``: its
    acceleration limit is this fraction of the configured one. ``drive_stuck_start_s`` and
    ``drive_stuck_duration_s``: the drive ignores the reference and brakes to standstill
    (reference 0 through its lag) for that long.
QP solver (a `FaultyBackend` around the MPC's backend)
    ``solver_fault``: ``"none"``, ``"timeout"`` (the solve is cut to
    ``solver_timeout_iterations`` iterations and reported as timed out, as a time limit would) or
    ``"infeasible"`` (the solve reports the problem infeasible, no solution);
    ``solver_fault_start_s``, ``solver_fault_duration_s``, ``solver_fault_probability`` (per
    solve inside that window).
Deck scanner (`sim.deck_scanner`; applied by the scanner itself, at each scan's time)
    ``scanner_lost_start_s`` and ``scanner_lost_duration_s``: scans without a single return.
    ``scanner_freeze_start_s`` and ``scanner_freeze_duration_s``: the last scan before the
    start delivered again, with new time stamps. ``scanner_bias_start_s``,
    ``scanner_range_bias_m`` and ``scanner_tilt_bias_deg``: from the start, every range off by
    the bias and the head tilted (rays turned towards port, points reported along the nominal
    rays: the profile looks heeled the other way). ``scanner_stack_change_s``,
    ``scanner_stack_row`` and ``scanner_stack_tiers``: from that time, the row that many rows
    to port of the landing row (negative: to starboard) holds that many more tiers (negative:
    fewer), another crane working it.

Faults that are plain scenario changes stay in their own tables: a sudden unannounced heeling
moment is a ``[[gantry]]`` load with ``ramp_s = 0`` (another gantry landing 40 t); GM lower than
the controller believes is ``[plant] gm_factor`` (0.7: 30 % lower).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from controller.interface import Measurement
from controller.qp import QPResult, QPStatus
from ship_model.errors import ConfigError
from ship_model.ranges import RangeTable, check_fields, interval

if TYPE_CHECKING:
    from sim.sensors import Sensors

__all__ = [
    "MEASUREMENT_FIELDS",
    "SOLVER_FAULTS",
    "FaultConfig",
    "FaultInjector",
    "FaultyBackend",
    "fault_config_from_dict",
    "install_solver_faults",
    "uninstall_solver_faults",
]

logger = logging.getLogger(__name__)

#: Fields of `controller.interface.Measurement` that ``corrupt_field`` may name.
MEASUREMENT_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Measurement))
#: Values of ``solver_fault``.
SOLVER_FAULTS: tuple[str, ...] = ("none", "timeout", "infeasible")

_INF = math.inf


#: A start time: >= 0 s, or inf (never).
_START = interval("[0, inf]", "s")
#: A duration: > 0 s, or inf (for ever).
_DURATION = interval("(0, inf]", "s")
#: A rate of random events.
_RATE = interval("[0, 20]", "1/s")
#: A probability.
_PROBABILITY = interval("[0, 1]")


@dataclass(frozen=True)
class FaultConfig:
    """The ``[faults]`` table (see the module docstring for what each key does).

    Parameters
    ----------
    seed_offset : int
        Added to the scenario seed for the fault draws, >= 0.
    window_start_s, window_duration_s : float
        Where the random faults act: ``window_start_s`` in [0, inf] s, ``window_duration_s`` in
        (0, inf] s.
    gap_dropout_rate_hz : float
        Single missing gap readings, 1/s, in [0, 20].
    gap_burst_start_s : tuple of float
        Starts of bursts of missing gap readings, s, each >= 0.
    gap_burst_duration_s : float
        Length of each burst, s, in (0, 2].
    gap_spike_rate_hz : float
        Gap spikes, 1/s, in [0, 20].
    gap_spike_m : float
        Size of a spike, m, in (0, 100].
    gap_freeze_start_s, gap_freeze_duration_s : float
        Frozen laser: ``gap_freeze_start_s`` in [0, inf] s, ``gap_freeze_duration_s`` in
        (0, inf] s.
    gap_bias_start_s : float
        Start of the bias drift, s, in [0, inf].
    gap_bias_rate_m_s : float
        Bias drift rate, m/s, in [-1, 1].
    corrupt_field : str
        One of `MEASUREMENT_FIELDS`.
    corrupt_value : float
        Replacement value (any float, non-finite allowed).
    corrupt_rate_hz : float
        Corrupted ticks, 1/s, in [0, 20].
    latency_jitter_s : float
        Largest extra age of a measurement, s, in [0, 1].
    out_of_order_probability, stale_probability : float
        Per tick, in [0, 1].
    drive_fault_start_s : float
        When the drive's speed, lag and acceleration faults begin, s, in [0, inf].
    drive_speed_factor : float
        Saturation speed over the configured limit, in (0, 1].
    drive_lag_factor : float
        Speed-loop lag over the configured one, in [1, 20].
    drive_accel_factor : float
        Acceleration limit over the configured one, in (0, 1].
    drive_stuck_start_s, drive_stuck_duration_s : float
        Stuck drive: ``drive_stuck_start_s`` in [0, inf] s, ``drive_stuck_duration_s`` in
        (0, inf] s.
    solver_fault : str
        One of `SOLVER_FAULTS`.
    solver_fault_start_s, solver_fault_duration_s : float
        Window of the solver fault: ``solver_fault_start_s`` in [0, inf] s,
        ``solver_fault_duration_s`` in (0, inf] s.
    solver_fault_probability : float
        Per solve inside the window, in [0, 1].
    solver_timeout_iterations : int
        Iteration budget of a timed-out solve, in [1, 1000].
    scanner_lost_start_s, scanner_lost_duration_s : float
        Scanner without returns: ``scanner_lost_start_s`` in [0, inf] s,
        ``scanner_lost_duration_s`` in (0, inf] s.
    scanner_freeze_start_s, scanner_freeze_duration_s : float
        Frozen scanner: ``scanner_freeze_start_s`` in [0, inf] s, ``scanner_freeze_duration_s``
        in (0, inf] s.
    scanner_bias_start_s : float
        Start of the scanner's bias, s, in [0, inf].
    scanner_range_bias_m : float
        Range bias, m, in [-2, 2].
    scanner_tilt_bias_rad : float
        Tilt of the head, rad; file key ``scanner_tilt_bias_deg`` in [-10, 10] (deg).
    scanner_stack_change_s : float
        When the stack changes, s, in [0, inf].
    scanner_stack_row : int
        Rows from the landing row (+ to port), in [-20, 20].
    scanner_stack_tiers : int
        Tiers added (negative: removed), in [-10, 10].
    """

    seed_offset: int = 3
    window_start_s: float = 0.0
    window_duration_s: float = _INF
    gap_dropout_rate_hz: float = 0.0
    gap_burst_start_s: tuple[float, ...] = ()
    gap_burst_duration_s: float = 1.0
    gap_spike_rate_hz: float = 0.0
    gap_spike_m: float = 2.0
    gap_freeze_start_s: float = _INF
    gap_freeze_duration_s: float = _INF
    gap_bias_start_s: float = _INF
    gap_bias_rate_m_s: float = 0.0
    corrupt_field: str = "gap_m"
    corrupt_value: float = math.nan
    corrupt_rate_hz: float = 0.0
    latency_jitter_s: float = 0.0
    out_of_order_probability: float = 0.0
    stale_probability: float = 0.0
    drive_fault_start_s: float = _INF
    drive_speed_factor: float = 1.0
    drive_lag_factor: float = 1.0
    drive_accel_factor: float = 1.0
    drive_stuck_start_s: float = _INF
    drive_stuck_duration_s: float = _INF
    solver_fault: str = "none"
    solver_fault_start_s: float = 0.0
    solver_fault_duration_s: float = _INF
    solver_fault_probability: float = 1.0
    solver_timeout_iterations: int = 25
    scanner_lost_start_s: float = _INF
    scanner_lost_duration_s: float = _INF
    scanner_freeze_start_s: float = _INF
    scanner_freeze_duration_s: float = _INF
    scanner_bias_start_s: float = _INF
    scanner_range_bias_m: float = 0.0
    scanner_tilt_bias_rad: float = 0.0
    scanner_stack_change_s: float = _INF
    scanner_stack_row: int = 2
    scanner_stack_tiers: int = -1

    _RANGES: ClassVar[RangeTable] = {
        "seed_offset": interval("[0, inf)"),
        "window_start_s": _START,
        "window_duration_s": _DURATION,
        "gap_dropout_rate_hz": _RATE,
        "gap_burst_duration_s": interval("(0, 2]", "s"),
        "gap_spike_rate_hz": _RATE,
        "gap_spike_m": interval("(0, 100]", "m"),
        "gap_freeze_start_s": _START,
        "gap_freeze_duration_s": _DURATION,
        "gap_bias_start_s": _START,
        "gap_bias_rate_m_s": interval("[-1, 1]", "m/s"),
        "corrupt_rate_hz": _RATE,
        "latency_jitter_s": interval("[0, 1]", "s"),
        "out_of_order_probability": _PROBABILITY,
        "stale_probability": _PROBABILITY,
        "drive_fault_start_s": _START,
        "drive_speed_factor": interval("(0, 1]"),
        "drive_lag_factor": interval("[1, 20]"),
        "drive_accel_factor": interval("(0, 1]"),
        "drive_stuck_start_s": _START,
        "drive_stuck_duration_s": _DURATION,
        "solver_fault_start_s": _START,
        "solver_fault_duration_s": _DURATION,
        "solver_fault_probability": _PROBABILITY,
        "solver_timeout_iterations": interval("[1, 1000]"),
        "scanner_lost_start_s": _START,
        "scanner_lost_duration_s": _DURATION,
        "scanner_freeze_start_s": _START,
        "scanner_freeze_duration_s": _DURATION,
        "scanner_bias_start_s": _START,
        "scanner_range_bias_m": interval("[-2, 2]", "m"),
        "scanner_tilt_bias_rad": interval(
            "[-10, 10]", "deg", key="scanner_tilt_bias_deg", scale=math.pi / 180.0
        ),
        "scanner_stack_change_s": _START,
        "scanner_stack_row": interval("[-20, 20]"),
        "scanner_stack_tiers": interval("[-10, 10]"),
    }

    def __post_init__(self) -> None:
        p = "faults"
        check_fields(self, p, self._RANGES)
        object.__setattr__(self, "gap_burst_start_s", tuple(self.gap_burst_start_s))
        for i, t in enumerate(self.gap_burst_start_s):
            name = f"{p}.gap_burst_start_s[{i}]"
            if isinstance(t, bool) or not isinstance(t, int | float):
                raise ConfigError(f"{name}: expected a number, got {t!r}")
            if t == _INF:
                raise ConfigError(f"{name}: inf s is outside the allowed range [0, inf) s")
            _START.check(name, t)
        if self.corrupt_field not in MEASUREMENT_FIELDS:
            raise ConfigError(
                f"{p}.corrupt_field: {self.corrupt_field!r} is not one of the allowed values "
                f"{list(MEASUREMENT_FIELDS)}"
            )
        if isinstance(self.corrupt_value, bool) or not isinstance(self.corrupt_value, int | float):
            raise ConfigError(f"{p}.corrupt_value: expected a number, got {self.corrupt_value!r}")
        if self.solver_fault not in SOLVER_FAULTS:
            raise ConfigError(
                f"{p}.solver_fault: {self.solver_fault!r} is not one of the allowed values "
                f"{list(SOLVER_FAULTS)}"
            )

    @property
    def active(self) -> bool:
        """Whether anything at all is injected."""
        return self != FaultConfig()

    # ------------------------------------------------------------------ the deck scanner's
    def scanner_lost(self, t_s: float) -> bool:
        """Whether the scanner returns nothing at ``t_s``."""
        t0 = self.scanner_lost_start_s
        return t0 <= t_s < t0 + self.scanner_lost_duration_s

    def scanner_frozen(self, t_s: float) -> bool:
        """Whether the scanner repeats its last scan at ``t_s``."""
        t0 = self.scanner_freeze_start_s
        return t0 <= t_s < t0 + self.scanner_freeze_duration_s

    def scanner_bias(self, t_s: float) -> tuple[float, float]:
        """The scanner's ``(tilt_rad, range_bias_m)`` at ``t_s``."""
        if t_s < self.scanner_bias_start_s:
            return 0.0, 0.0
        return self.scanner_tilt_bias_rad, self.scanner_range_bias_m

    def scanner_stack_changed(self, t_s: float) -> bool:
        """Whether the stack in the scan plane has changed by ``t_s``."""
        return t_s >= self.scanner_stack_change_s and self.scanner_stack_tiers != 0

    @property
    def drive_faulted(self) -> bool:
        """Whether the drive's speed, lag or acceleration changes at ``drive_fault_start_s``."""
        return self.drive_fault_start_s != _INF and (
            self.drive_speed_factor != 1.0
            or self.drive_lag_factor != 1.0
            or self.drive_accel_factor != 1.0
        )


#: File key -> (field, the field's value per file unit), for keys in other units.
_FILE_KEYS: dict[str, tuple[str, float]] = {
    r.key: (name, r.scale) for name, r in FaultConfig._RANGES.items() if r.key is not None
}
_FIELD_NAMES = tuple(
    next((k for k, (fn, _) in _FILE_KEYS.items() if fn == f.name), f.name)
    for f in dataclasses.fields(FaultConfig)
)


def fault_config_from_dict(table: Mapping[str, Any] | None) -> FaultConfig:
    """Build a `FaultConfig` from the ``[faults]`` table of a scenario document.

    Raises
    ------
    ConfigError
        On an unknown key, a wrong type or a value out of range, naming ``faults.<key>``.
    """
    if table is None:
        return FaultConfig()
    if not isinstance(table, Mapping):
        raise ConfigError(f"faults: expected a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(_FIELD_NAMES))
    if unknown:
        raise ConfigError(
            f"faults.{unknown[0]}: unknown key (allowed: {', '.join(sorted(_FIELD_NAMES))})"
        )
    kwargs: dict[str, Any] = {}
    defaults = FaultConfig()
    for file_key, v in table.items():
        key, scale = _FILE_KEYS.get(file_key, (file_key, 1.0))
        d = getattr(defaults, key)
        name = f"faults.{file_key}"
        if isinstance(d, tuple):
            if isinstance(v, int | float) and not isinstance(v, bool):
                v = [v]
            if not isinstance(v, list) or any(
                isinstance(x, bool) or not isinstance(x, int | float) for x in v
            ):
                raise ConfigError(f"{name}: expected a list of numbers, got {v!r}")
            kwargs[key] = tuple(float(x) for x in v)
        elif isinstance(d, str):
            if not isinstance(v, str):
                raise ConfigError(f"{name}: expected a string, got {v!r}")
            kwargs[key] = v
        elif isinstance(d, int) and not isinstance(d, bool):
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f"{name}: expected an integer, got {v!r}")
            kwargs[key] = v
        else:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ConfigError(f"{name}: expected a number, got {v!r}")
            kwargs[key] = float(v) * scale
    return FaultConfig(**kwargs)


# ---------------------------------------------------------------------------- the injector
class FaultInjector:
    """The faults of one run, drawn up front (deterministic for the seed).

    Parameters
    ----------
    config : FaultConfig
    dt_s, control_period_s : float
        Plant step and controller period, s.
    n_ticks : int
        Number of controller ticks of the run.
    seed : int
        The scenario seed.
    """

    def __init__(
        self,
        config: FaultConfig,
        *,
        dt_s: float,
        control_period_s: float,
        n_ticks: int,
        seed: int,
    ) -> None:
        c = config
        self.config = c
        self.dt_s = dt_s
        self.period_s = control_period_s
        n = max(int(n_ticks), 1)
        t = np.arange(n) * control_period_s
        inside = (t >= c.window_start_s) & (t < c.window_start_s + c.window_duration_s)

        def uniform(kind: int) -> np.ndarray:
            return np.random.default_rng([seed, c.seed_offset, kind]).uniform(0.0, 1.0, n)

        def bern(kind: int, rate_hz: float) -> np.ndarray:
            return inside & (uniform(kind) < min(1.0, rate_hz * control_period_s))

        self._dropout = bern(0, c.gap_dropout_rate_hz)
        self._spike = bern(1, c.gap_spike_rate_hz)
        self._spike_sign = np.where(uniform(2) < 0.5, -1.0, 1.0)
        self._corrupt = bern(3, c.corrupt_rate_hz)
        jitter = uniform(4) * c.latency_jitter_s
        self._jitter_steps = np.where(inside, np.round(jitter / dt_s), 0).astype(int)
        self._out_of_order = inside & (uniform(5) < c.out_of_order_probability)
        self._stale = inside & (uniform(6) < c.stale_probability)
        sol = uniform(7) < c.solver_fault_probability
        t_end = c.solver_fault_start_s + c.solver_fault_duration_s
        self._solver = (
            sol & (t >= c.solver_fault_start_s) & (t < t_end)
            if c.solver_fault != "none"
            else np.zeros(n, dtype=bool)
        )
        burst = np.zeros(n, dtype=bool)
        for t0 in c.gap_burst_start_s:
            burst |= (t >= t0 - 1e-9) & (t < t0 + c.gap_burst_duration_s - 1e-9)
        self._burst = burst
        self._clean: list[Measurement] = []
        self._delivered: Measurement | None = None
        self._frozen_gap: float | None = None
        self.tick = 0
        #: What was injected (counts of ticks), for the result's ``info``.
        self.counts: dict[str, int] = dict.fromkeys(
            (
                "gap_dropout",
                "gap_burst",
                "gap_spike",
                "gap_frozen",
                "gap_bias",
                "corrupt",
                "latency_jitter",
                "out_of_order",
                "stale",
                "drive_stuck",
                "drive_faulted",
                "solver_fault",
            ),
            0,
        )

    # ------------------------------------------------------------------ sensors
    def measure(
        self, tick: int, step: int, sensors: Sensors, history: Mapping[str, Sequence[float]]
    ) -> Measurement:
        """The measurement delivered to the controller at ``tick`` (plant step ``step``)."""
        c = self.config
        self.tick = tick
        t = step * self.dt_s
        d = int(self._jitter_steps[tick]) if tick < self._jitter_steps.size else 0
        if d > 0:
            self.counts["latency_jitter"] += 1
        clean = sensors.measure(max(0, step - d), history)
        self._clean.append(clean)
        if tick < self._stale.size and self._stale[tick] and self._delivered is not None:
            self.counts["stale"] += 1
            return self._delivered
        m = clean
        if tick < self._out_of_order.size and self._out_of_order[tick] and tick >= 2:
            self.counts["out_of_order"] += 1
            m = self._clean[tick - 2]
        raw = m.gap_m
        gap = math.nan if raw is None else float(raw)  # None: a dropout, like nan
        changed = False
        # frozen laser: the last reading before the freeze, repeated
        if t < c.gap_freeze_start_s:
            if math.isfinite(gap):
                self._frozen_gap = gap
        elif t < c.gap_freeze_start_s + c.gap_freeze_duration_s:
            self.counts["gap_frozen"] += 1
            gap = self._frozen_gap if self._frozen_gap is not None else math.nan
            changed = True
        if t >= c.gap_bias_start_s and c.gap_bias_rate_m_s != 0.0:
            self.counts["gap_bias"] += 1
            gap += c.gap_bias_rate_m_s * (t - c.gap_bias_start_s)
            changed = True
        if tick < self._spike.size and self._spike[tick]:
            self.counts["gap_spike"] += 1
            gap += float(self._spike_sign[tick]) * c.gap_spike_m
            changed = True
        if tick < self._burst.size and self._burst[tick]:
            self.counts["gap_burst"] += 1
            gap, changed = math.nan, True
        if tick < self._dropout.size and self._dropout[tick]:
            self.counts["gap_dropout"] += 1
            gap, changed = math.nan, True
        if changed:
            m = dataclasses.replace(m, gap_m=gap)
        if tick < self._corrupt.size and self._corrupt[tick]:
            self.counts["corrupt"] += 1
            m = dataclasses.replace(m, **{c.corrupt_field: c.corrupt_value})
        self._delivered = m
        return m

    # ------------------------------------------------------------------ drive
    def drive_stuck(self, t_s: float) -> bool:
        """Whether the drive ignores its reference (and brakes) at ``t_s``."""
        c = self.config
        return c.drive_stuck_start_s <= t_s < c.drive_stuck_start_s + c.drive_stuck_duration_s

    def drive_reference(self, t_s: float, u_m_s: float, max_speed_m_s: float) -> float:
        """The reference the faulty drive acts on at ``t_s`` (after the sim's speed clip)."""
        c = self.config
        if self.drive_stuck(t_s):
            self.counts["drive_stuck"] += 1
            return 0.0
        if t_s >= c.drive_fault_start_s and c.drive_speed_factor < 1.0:
            self.counts["drive_faulted"] += 1
            v = c.drive_speed_factor * max_speed_m_s
            return min(max(u_m_s, -v), v)
        return u_m_s

    # ------------------------------------------------------------------ solver
    def solver_fault_now(self) -> str:
        """The solver fault of the current tick (``"none"`` if none)."""
        if self.tick < self._solver.size and self._solver[self.tick]:
            self.counts["solver_fault"] += 1
            return self.config.solver_fault
        return "none"


class FaultyBackend:
    """A QP backend wrapper that fails on the injector's schedule (see `install_solver_faults`).

    ``"infeasible"``: returns a ``FAILED`` result (no solution) with OSQP's primal-infeasible
    status code, without calling the solver. ``"timeout"``: calls the solver with its iteration
    limit cut to ``solver_timeout_iterations`` (the backend's ``set_iteration_limit``) and
    reports the solve as ``QPStatus.TIMEOUT`` (no usable solution); a solve that already failed
    stays ``FAILED``.
    """

    #: OSQP's status code for a primal infeasible problem.
    INFEASIBLE_RAW_STATUS = -3

    def __init__(self, inner: Any, injector: FaultInjector) -> None:
        self.inner = inner
        self.injector = injector
        self.qp = inner.qp

    def reset(self) -> None:
        self.inner.reset()

    def update_matrices(self) -> None:
        self.inner.update_matrices()

    @property
    def solution(self) -> np.ndarray:
        return self.inner.solution

    def solve(
        self, x0: np.ndarray, free_from: int | None = None, known: np.ndarray | None = None
    ) -> QPResult:
        mode = self.injector.solver_fault_now()
        kw = {} if known is None else {"known": known}
        if mode == "infeasible":
            n = self.qp.N
            raw = self.INFEASIBLE_RAW_STATUS
            return QPResult(QPStatus.FAILED, np.zeros(n), 0.0, 0.0, 0, 0.0, raw)
        if mode == "timeout":
            self.inner.set_iteration_limit(self.injector.config.solver_timeout_iterations)
            try:
                res = self.inner.solve(x0, free_from, **kw)
            finally:
                self.inner.set_iteration_limit(None)
            if res.status is QPStatus.FAILED:
                return res
            return res._replace(status=QPStatus.TIMEOUT)
        return self.inner.solve(x0, free_from, **kw)


def install_solver_faults(controller: Any, injector: FaultInjector) -> bool:
    """Wrap ``controller``'s QP backend in a `FaultyBackend` (in place).

    Returns False (nothing installed) if the controller has no QP backend (the baselines).
    Uses the controller's public hook (`controller.mpc.LandingController.backend` and
    ``set_backend``); `uninstall_solver_faults` puts the inner backend back.
    """
    inner = getattr(controller, "backend", None)
    if inner is None or not hasattr(inner, "solve") or not hasattr(controller, "set_backend"):
        return False
    if isinstance(inner, FaultyBackend):
        inner = inner.inner
    controller.set_backend(FaultyBackend(inner, injector))
    return True


def uninstall_solver_faults(controller: Any) -> bool:
    """Remove a `FaultyBackend` installed by `install_solver_faults`; True if one was removed."""
    wrapper = getattr(controller, "backend", None)
    if not isinstance(wrapper, FaultyBackend):
        return False
    controller.set_backend(wrapper.inner)
    return True
