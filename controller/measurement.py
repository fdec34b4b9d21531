"""Measurement check: a `Measurement`'s fields as checked floats and flags, and the sample clock.

Each field is checked for type, finiteness and plausible range (``[measurement]`` of
`MPCConfig`); a bad field becomes ``nan`` for the step with its ``BAD_*`` flag, a missing or
``nan`` gap is a dropout (``GAP_DROPOUT``: the filter predicts through it). The clock turns the
time stamps into the interval the estimator predicts over: a time stamp that does not advance is
stale (``STALE_TIME``), one off the nominal interval by more than the tolerance is jitter
(``TIMING_JITTER``), a gap longer than ``stale_timeout_s`` re-initialises the estimate.

The deck scan (``scan_y_m``, ``scan_z_m``, ``scan_time_s``; all optional) never makes a step
fail: a missing scan is ``None``; non-finite points (and points beyond ``MAX_ABS_SCAN_M``)
become ``nan``, which the fit leaves out; two sequences that are not 1-D real arrays of one
length of at most ``MAX_SCAN_POINTS``, or a time stamp that is not finite or not within
``[time_s - MAX_SCAN_AGE_S, time_s + TIME_ROUNDING_S]``, make the scan ignored for the step
with ``BAD_SCAN``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from controller.config import MPCConfig
from controller.deck_scan_kernels import mask_scan, masked_scan
from controller.interface import Measurement
from controller.status import (
    F_BAD_GAP,
    F_BAD_HEEL,
    F_BAD_HEEL_RATE,
    F_BAD_POSITION,
    F_BAD_ROPE_FORCE,
    F_BAD_SCAN,
    F_BAD_SPEED,
    F_BAD_TIME,
    F_GAP_DROPOUT,
    F_JITTER,
)

__all__ = [
    "CheckedMeasurement",
    "MAX_SCAN_AGE_S",
    "MAX_SCAN_POINTS",
    "MeasurementCheck",
    "SampleClock",
    "SampleInterval",
    "TIME_ROUNDING_S",
    "new_tuple",
]

_NAN = math.nan
_isnan = math.isnan
#: ``tuple.__new__(Cls, values)`` builds a NamedTuple in half the time of ``Cls(*values)``
#: (~0.15 against ~0.3 us here), which counts on the hot path.
new_tuple = tuple.__new__
#: Time stamps beyond this magnitude are not plausible (s).
MAX_ABS_TIME_S = 1.0e15
#: Round-off allowed where two time stamps are compared with a duration (s): a condition held
#: for ``window - 1e-9`` s counts as held for the window (sums of sample times are inexact).
TIME_ROUNDING_S = 1e-9
#: Most points of one scan (a 2D scanner's rays per scan: 10-40 in the simulator).
MAX_SCAN_POINTS = 1000
#: Oldest scan used, s before the measurement's time stamp (a scanner's latency is 20-50 ms).
MAX_SCAN_AGE_S = 1.0
#: Points farther than this from the gantry's base are not plausible (m).
MAX_ABS_SCAN_M = 1.0e4


class CheckedMeasurement(NamedTuple):
    """A measurement's fields as floats (``nan``: missing or implausible) and their flags."""

    time_s: float
    gap_m: float
    hoist_position_m: float
    hoist_speed_m_s: float
    rope_force_n: float
    heel_rad: float
    heel_rate_rad_s: float
    flags: int
    #: The scan's points (read-only float arrays of one length, ``nan`` for no return), or
    #: None (no scan, or a malformed one: ``BAD_SCAN``).
    scan_y_m: np.ndarray | None = None
    scan_z_m: np.ndarray | None = None
    #: The scan's time stamp (``nan`` without a usable scan), s.
    scan_time_s: float = _NAN


class MeasurementCheck:
    """The plausibility limits of ``config.measurement``, applied field by field."""

    def __init__(self, config: MPCConfig) -> None:
        lim = config.measurement
        self._gap_min_m = lim.gap_min_m
        self._gap_max_m = lim.gap_max_m
        self._position_min_m = lim.hoist_position_min_m
        self._position_max_m = lim.hoist_position_max_m
        self._max_abs_speed_m_s = lim.max_abs_hoist_speed_m_s
        self._min_rope_force_n = lim.min_rope_force_n
        self._max_rope_force_factor = lim.max_rope_force_factor
        self._max_abs_heel_rad = lim.max_abs_heel_rad
        self._max_abs_heel_rate_rad_s = lim.max_abs_heel_rate_rad_s

    def check(self, m: Any, rope_force_scale_n: float) -> CheckedMeasurement:
        """The fields of ``m`` checked; rope forces above ``max_rope_force_factor`` times
        ``rope_force_scale_n`` (the larger of the hanging force and the container's weight, N)
        are implausible."""
        # the fields as read (None: not a real number), then checked in place; each check
        # tests the usual case first (a float in its range: one chained comparison)
        t: Any
        gap: Any
        z: Any
        v: Any
        f: Any
        heel: Any
        rate: Any
        if type(m) is Measurement:  # the usual case: its fields read directly, no getattr
            t = m.time_s
            gap = gap_raw = m.gap_m
            z = m.hoist_position_m
            v = m.hoist_speed_m_s
            f = m.rope_force_n
            heel = m.heel_rad
            rate = m.heel_rate_rad_s
            scan_y = m.scan_y_m
            scan_z = m.scan_z_m
            if type(t) is not float:
                t = _number(t)
            if type(gap) is not float:
                gap = _number(gap)
            if type(z) is not float:
                z = _number(z)
            if type(v) is not float:
                v = _number(v)
            if type(f) is not float:
                f = _number(f)
            if type(heel) is not float:
                heel = _number(heel)
            if type(rate) is not float:
                rate = _number(rate)
        else:  # any object with those attributes (a missing one: bad)
            t = _field(m, "time_s")
            gap_raw = getattr(m, "gap_m", 0.0)
            gap = _field(m, "gap_m")
            z = _field(m, "hoist_position_m")
            v = _field(m, "hoist_speed_m_s")
            f = _field(m, "rope_force_n")
            heel = _field(m, "heel_rad")
            rate = _field(m, "heel_rate_rad_s") if hasattr(m, "heel_rate_rad_s") else _NAN
            scan_y = getattr(m, "scan_y_m", None)
            scan_z = getattr(m, "scan_z_m", None) if scan_y is None else None
        flags = 0
        if t is None or not -MAX_ABS_TIME_S < t < MAX_ABS_TIME_S:
            flags = F_BAD_TIME
            t = _NAN
        if gap is not None and self._gap_min_m <= gap <= self._gap_max_m:
            pass
        elif gap is None:
            # (None as read: the sensor gave nothing, a dropout; else not a number)
            flags |= F_GAP_DROPOUT if gap_raw is None else F_BAD_GAP
            gap = _NAN
        elif gap != gap:
            flags |= F_GAP_DROPOUT
        else:
            flags |= F_BAD_GAP
            gap = _NAN
        if z is None or not self._position_min_m <= z <= self._position_max_m:
            flags |= F_BAD_POSITION
            z = _NAN
        v_max = self._max_abs_speed_m_s
        if v is None or not -v_max <= v <= v_max:
            flags |= F_BAD_SPEED
            v = _NAN
        f_max = self._max_rope_force_factor * rope_force_scale_n
        if f is not None and (f != f or self._min_rope_force_n <= f <= f_max):
            pass  # (nan: no load cell)
        else:
            flags |= F_BAD_ROPE_FORCE
            f = _NAN
        heel_max = self._max_abs_heel_rad
        if heel is not None and (heel != heel or -heel_max <= heel <= heel_max):
            pass  # (nan: no inclinometer)
        else:
            flags |= F_BAD_HEEL
            heel = _NAN
        rate_max = self._max_abs_heel_rate_rad_s
        if rate is not None and (rate != rate or -rate_max <= rate <= rate_max):
            pass  # (nan: no gyro)
        else:
            flags |= F_BAD_HEEL_RATE
            rate = _NAN
        if scan_y is None and scan_z is None:
            return new_tuple(
                CheckedMeasurement, (t, gap, z, v, f, heel, rate, flags, None, None, _NAN)
            )
        sy, sz, st = _scan(m, t)
        if sy is None:
            flags |= F_BAD_SCAN
        return new_tuple(CheckedMeasurement, (t, gap, z, v, f, heel, rate, flags, sy, sz, st))


def _scan(m: Any, time_s: float) -> tuple[np.ndarray | None, np.ndarray | None, float]:
    """The scan of ``m`` checked (module docstring): ``(y, z, time)``, or ``(None, None, nan)``
    if malformed. Never raises."""
    try:
        y_in: Any = getattr(m, "scan_y_m", None)
        z_in: Any = getattr(m, "scan_z_m", None)
        ts = _field(m, "scan_time_s")
        try:  # 1-D contiguous float64 arrays (a scanner's usual): copied and masked at once
            y, z = masked_scan(y_in, z_in, MAX_ABS_SCAN_M)
            masked = True
        except TypeError:  # any other sequence, type or layout: converted, masked below
            y = np.array(y_in, dtype=float)
            z = np.array(z_in, dtype=float)
            masked = False
    except Exception:  # a ragged or non-numeric sequence, an object without the fields
        return None, None, _NAN
    if (
        y.ndim != 1
        or y.shape != z.shape
        or not 0 < y.size <= MAX_SCAN_POINTS
        or ts is None
        or _isnan(time_s)
        or not time_s - MAX_SCAN_AGE_S <= ts <= time_s + TIME_ROUNDING_S
    ):
        return None, None, _NAN
    if not masked:
        mask_scan(y, z, MAX_ABS_SCAN_M)  # nan, inf, far: both coordinates nan
    y.setflags(write=False)
    z.setflags(write=False)
    return y, z, ts


def _field(m: Any, name: str) -> float | None:
    """``m.name`` as a float (``nan`` stays ``nan``); None if missing or not a real number."""
    try:
        v = getattr(m, name)
    except Exception:
        return None
    return v if type(v) is float else _number(v)


def _number(v: Any) -> float | None:
    """``v`` as a float (``nan`` stays ``nan``); None if not a real number (bools are not)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    try:
        return float(v)
    except (TypeError, ValueError, OverflowError):
        return None


class SampleInterval(NamedTuple):
    """The interval since the last usable sample (`SampleClock.advance`)."""

    #: Seconds since the last sample (0 at the first).
    dt_s: float
    #: Whether it is exactly the controller's sample time (or the first sample).
    nominal: bool
    #: Longer than ``stale_timeout_s``: the estimate restarts from this sample.
    reinit: bool
    #: ``TIMING_JITTER`` or 0.
    flags: int


class SampleClock:
    """The last usable time stamp, and the interval to each new one."""

    def __init__(self, config: MPCConfig) -> None:
        self._dt_s = config.dt_s
        self._timing_tolerance = config.measurement.timing_tolerance
        self._stale_timeout_s = config.measurement.stale_timeout_s
        #: The time stamp of the last usable sample (s; None before the first).
        self.last_time_s: float | None = None

    def reset(self) -> None:
        self.last_time_s = None

    def advance(self, time_s: float) -> SampleInterval | None:
        """The interval to ``time_s`` (a checked, finite time stamp), or None when it does not
        advance (the step is stale); a usable one becomes the last time stamp."""
        t_last = self.last_time_s
        if t_last is None:  # the first sample
            self.last_time_s = time_s
            return new_tuple(SampleInterval, (0.0, True, False, 0))
        if not time_s > t_last:
            return None
        self.last_time_s = time_s
        dts = time_s - t_last
        ratio = dts / self._dt_s
        return new_tuple(
            SampleInterval,
            (
                dts,
                ratio == 1.0,
                dts > self._stale_timeout_s,
                F_JITTER if abs(ratio - 1.0) > self._timing_tolerance else 0,
            ),
        )
