"""Ship-motion observer: the deck at the landing point and the container, from the sensors.

A Kalman filter on the roll model linearised at the operating point (`controller.estimator`;
with ``estimator.wave_period_s`` set, the wave filter, which also models the swell's roll
moment). Its inputs are the checked readings of the laser gap, the hoist encoder and the
optional inclinometer and roll-rate sensor, the speed reference held over the sample and the
known heeling moment (the part of the container's weight already on the deck). Its outputs are
read through methods: the gap and its standard deviation, the deck's and the container's
speeds, the roll state the planner and the load transfer need. The filter's state layout stays
inside this module and `controller.estimator`.

The deck scanner (`DeckScanFusion`): the first scans, from ``SCAN_LEARN_DELAY_S`` after the
first measurement (early, so that the window of the scan's offset against the laser that
follows spans closing speeds from about 0.1 to 1 m/s, which separate the offset from the
laser's latency error; the offset corrects the filter's unsettled pose), teach
the profile (`controller.deck_scan.learn_profile`, ``SCAN_LEARN_SCANS`` scans) at the pose
the filter estimates for the first of them. The profile's pivot is the landing point itself
at the static heel (crane-frame ``y`` = the deck slope ``dz/dphi`` there, ``z`` = the deck's
height), so that a fit's heave is minus the deck's rise at the landing point. Each later scan
(each time stamp once) is fitted (`controller.deck_scan.fit_pose`'s kernel: `fit_scan`'s fit,
on buffers the fusion keeps, started from the previous pose, frozen scans detected) and, if its
quality is `ScanQuality.OK`, fused as two readings of the roll: the heel, and the deck's rise
at the landing point decorrelated from it (the rise less its regression on the heel, by the
fit's covariance), each with the fit's variance plus a floor
(``SCAN_HEEL_STD_FLOOR_RAD``, ``SCAN_DECK_STD_FLOOR_M``: the profile's reference pose is
the filter's estimate, not exact). Those readings reach the observer's filter only once the
laser-drift monitor has estimated the scan's offset against the laser (`calibrate`; until
then, for ``controller.monitors.SCAN_OFFSET_WINDOW_S``, only its laser-free reference), less
that offset. Without a scan the observer is the laser-only filter it always was, to the bit.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from controller.config import MPCConfig
from controller.deck_scan import (
    DeckProfile,
    DeckScanFitConfig,
    ScanFit,
    ScanQuality,
    learn_profile,
)
from controller.deck_scan_kernels import scan_fit_quality
from controller.estimator import ShipFilter, make_filter
from controller.measurement import SampleInterval
from controller.observer_kernels import IO_FINITE, IO_OUTCOME
from controller.prediction import PredictionModel
from controller.status import (
    F_EST_RESET,
    F_SCAN_ABSENT,
    F_SCAN_FROZEN,
    F_SCAN_OUTLIER,
    outcome_flags,
)

__all__ = [
    "MAX_PREDICT_STEPS",
    "SCAN_DECK_STD_FLOOR_M",
    "SCAN_HEEL_STD_FLOOR_RAD",
    "SCAN_LEARN_DELAY_S",
    "SCAN_LEARN_SCANS",
    "SCAN_TIMEOUT_S",
    "DeckScanFusion",
    "ScanReading",
    "ShipMotionObserver",
]

#: The profile is learnt from scans this long after the first measurement, s (see the module
#: docstring; at 1 s the offset's window starts near full speed, and its estimate at zero
#: closing speed is an extrapolation: swell's gap_bias_drift, scanner fitted, touched early).
SCAN_LEARN_DELAY_S = 0.3
#: Scans pooled into the profile.
SCAN_LEARN_SCANS = 5
#: No scan fused for this long (s), once scans have arrived: ``SCAN_ABSENT`` (laser-only).
SCAN_TIMEOUT_S = 0.5
#: Standard deviations added (in quadrature) to the fit's own: the reference pose's error.
SCAN_HEEL_STD_FLOOR_RAD = 1.0e-4
SCAN_DECK_STD_FLOOR_M = 1.0e-3
_NAN = math.nan
_isnan = math.isnan
_isfinite = math.isfinite
_OK, _POOR_FIT, _FROZEN, _FEW_POINTS = (
    int(ScanQuality.OK),
    int(ScanQuality.POOR_FIT),
    int(ScanQuality.FROZEN),
    int(ScanQuality.FEW_POINTS),
)
#: No previous scan; no profile.
_NO_POINTS = np.empty(0)
_NO_TABLE = np.zeros((6, 1))

#: Most samples the estimator predicts across when time stamps jump (longer gaps re-initialise).
MAX_PREDICT_STEPS = 50

# the filter's state (controller.estimator): heel deviation, roll rate, steady disturbance,
# container height, container speed, then (wave filter) the wave moment
_HEEL, _RATE, _STEADY, _HEIGHT, _SPEED, _WAVE = range(6)


class ShipMotionObserver:
    """The landing's estimator (see the module docstring).

    Parameters
    ----------
    config : MPCConfig
        Its ``estimator`` section.
    model : PredictionModel
        The approach model at the hanging static heel.
    deck_sinkage_m_n : float
        Parallel sinkage of the deck per newton resting on it (m/N).
    """

    def __init__(self, config: MPCConfig, model: PredictionModel, deck_sinkage_m_n: float) -> None:
        f = make_filter(model, config.estimator, deck_sinkage_m_n)
        self._deck_sinkage_m_n = float(deck_sinkage_m_n)
        self._bind(f)
        #: The deck scanner's profile and fits.
        self.scan = DeckScanFusion()

    def _bind(self, f: ShipFilter) -> None:
        #: The filter (`KalmanFilter` or `WaveKalmanFilter`, a `ShipFilter`), for diagnostics.
        self.filter: ShipFilter = f
        self._x = f.x
        #: The plan holds the wave filter's moment estimate over the horizon (in the
        #: disturbance).
        self._wave = f.x.size > _WAVE
        # the filter's own methods, bound once (the hot path reads them every step)
        self.gap_m = f.gap_m
        self.gap_std_m = f.gap_std_m
        self.deck_speed_m_s = f.deck_speed_m_s
        self.initialize = f.initialize
        self.prepare = f.prepare
        self.set_model = f.set_model
        self.reset = f.reset
        self.extrapolate = f.extrapolate
        self._split_interval = f.split_interval
        #: `ShipFilter.filter_step` (the tick calls it directly: `update` without its
        #: keyword layer; then `sample_outputs`)
        self.filter_step = f.filter_step

    def use_filter(self, f: ShipFilter, *, carry: bool) -> None:
        """Run on the filter ``f`` from now on (not for the hot path). With ``carry`` it takes
        the present filter's estimate and covariance of the states both have (`restart_from`)
        and starts any others (the wave moment) at zero with their initial variance."""
        old = self.filter
        self._bind(f)
        if carry and old.initialized:
            f.initialize(position_m=float(old.x[_HEIGHT]), speed_m_s=float(old.x[_SPEED]))
            self.restart_from(old)

    @property
    def initialized(self) -> bool:
        """Whether there is an estimate (an encoder reading since `reset`)."""
        return self.filter.initialized

    @property
    def is_finite(self) -> bool:
        return self.filter.is_finite

    def steps(self, interval: SampleInterval) -> tuple[int, int]:
        """``(samples, sub-steps)`` to predict over ``interval`` (at most `MAX_PREDICT_STEPS`
        samples)."""
        if interval.nominal:
            return 1, 0
        steps, substeps = self._split_interval(interval.dt_s)
        if steps > MAX_PREDICT_STEPS:
            return MAX_PREDICT_STEPS, 0
        return steps, substeps

    def update(
        self,
        *,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        substeps: int,
        gap_m: float,
        position_m: float,
        speed_m_s: float,
        heel_rad: float,
        heel_rate_rad_s: float,
        weight_on_deck_n: float,
    ) -> int:
        """Predict over the interval and apply the finite readings; the step's flags
        (outliers rejected, sensors reset); then `sample_outputs` holds the sample's outputs."""
        out = self.filter_step(
            speed_ref_m_s,
            moment_n_m,
            steps,
            gap_m,
            position_m,
            speed_m_s,
            heel_rad,
            heel_rate_rad_s,
            weight_on_deck_n,
            substeps,
        )
        return outcome_flags(out) if out else 0

    def sample_outputs(self) -> tuple[bool, float, float]:
        """After `filter_step` (or `update`): whether the estimate is finite, the laser's prediction
        after the update (m: the reading less it is the gap-trust monitor's residual) and the
        closing speed, deck speed less container speed (m/s), from the filter's kernel
        (`controller.observer_kernels.filter_sample`)."""
        _, predicted, closing, _, finite = self.filter.io[IO_OUTCOME : IO_FINITE + 1].tolist()
        return finite != 0.0, predicted, closing

    def scan_readings(
        self,
        *,
        time_s: float,
        y_m: Any,
        z_m: Any,
        scan_time_s: float,
        weight_on_deck_n: float,
    ) -> tuple[tuple[ScanReading, ...], int]:
        """This step's scan as readings of the roll, and flags (`DeckScanFusion.readings`)."""
        return self.scan.readings(
            time_s=time_s,
            y_m=y_m,
            z_m=z_m,
            scan_time_s=scan_time_s,
            filt=self.filter,
            weight_on_deck_n=weight_on_deck_n,
            deck_sinkage_m_n=self._deck_sinkage_m_n,
        )

    def apply_scan(self, readings: tuple[ScanReading, ...], filt: ShipFilter | None = None) -> int:
        """Fuse a scan's readings (`DeckScanFusion.readings`) into the observer's filter (or
        ``filt``); the flags (``SCAN_OUTLIER`` for a rejected one, ``ESTIMATOR_RESET``)."""
        out = (self.filter if filt is None else filt).update_scans(readings)
        flags = 0
        while out:  # the outcomes, two bits a reading
            if out & 3 == 1:
                flags |= F_SCAN_OUTLIER
            elif out & 3 == 2:
                flags |= F_EST_RESET
            out >>= 2
        if flags & F_SCAN_OUTLIER == 0 and readings:
            self.scan.fused()
        return flags

    def restart_from(self, other: ShipFilter) -> None:
        """Take another filter's estimate and covariance (the same model). Of a filter with
        fewer states (the laser-free reference beside the wave filter) the states both have;
        the others keep their estimate, uncorrelated with those."""
        k = other.x.size
        if k == self._x.size:
            self._x[:] = other.x
            self.filter.P = other.P
            return
        k = min(k, self._x.size)
        P = self.filter.P
        self._x[:k] = other.x[:k]
        P[:k, :] = 0.0
        P[:, :k] = 0.0
        P[:k, :k] = other.P[:k, :k]
        self.filter.P = P

    # ------------------------------------------------------------------ outputs
    def container_speed_m_s(self) -> float:
        """The container's estimated vertical speed (m/s, positive up)."""
        return float(self._x[_SPEED])

    def container_height_m(self) -> float:
        """The container bottom's estimated height above the gantry base (m)."""
        return float(self._x[_HEIGHT])

    def plan_state(self) -> tuple[float, float, float, float, float]:
        """What the plan starts from: heel deviation (rad), roll rate (rad/s), the disturbance
        the plan holds over its horizon (rad: the steady moment's static heel, plus the wave
        moment's with the wave filter), the container's height (m) and speed (m/s)."""
        x = self._x.tolist()
        disturbance = x[_STEADY] + x[_WAVE] if self._wave else x[_STEADY]
        return x[_HEEL], x[_RATE], disturbance, x[_HEIGHT], x[_SPEED]

    def roll_about_equilibrium(self) -> tuple[float, float]:
        """The heel's deviation from the present equilibrium (with the steady moment, rad) and
        the roll rate (rad/s)."""
        x = self._x
        return float(x[_HEEL] - x[_STEADY]), float(x[_RATE])


class ScanReading(NamedTuple):
    """One scalar reading of the roll from a scan: ``offset + row . (dphi, p)`` (see
    `controller.estimator.KalmanFilter.update_scan`)."""

    value: float
    row: tuple[float, float]
    offset: float
    variance: float
    #: which of the scan's two innovation gates (0: heel, 1: deck)
    gate: int


_new_reading = tuple.__new__  # (`ScanReading` from a tuple without its keyword layer)


class DeckScanFusion:
    """The deck scanner's profile, fits and health (see the module docstring).

    Parameters
    ----------
    fit_config : DeckScanFitConfig, optional
        The fit's settings (default ``DeckScanFitConfig()``: 7 mm range noise).
    """

    def __init__(self, fit_config: DeckScanFitConfig | None = None) -> None:
        self.fit_config = DeckScanFitConfig() if fit_config is None else fit_config
        self.reset()

    def reset(self) -> None:
        #: The learnt profile (None until `SCAN_LEARN_SCANS` scans are in).
        self.profile: DeckProfile | None = None
        self._learn: list[tuple[np.ndarray, np.ndarray]] = []
        self._ref_pose = (0.0, 0.0)
        self._ref_deck_height_m = 0.0
        self._pivot = (0.0, 0.0)
        self._start_s = _NAN  # first measurement's time
        self._seen_s = _NAN  # first scan's arrival
        self._last_scan_s = -math.inf  # last scan time stamp handled
        #: Time of the last scan fused (or the end of the learning grace), s.
        self.last_fused_s = _NAN
        self._now_s = _NAN
        self._theta = (0.0, 0.0)
        self._previous = (_NO_POINTS, _NO_POINTS)  # the last scan's points (fitted or learnt)
        # the last fit (`fit_pose`'s numbers, into these buffers) and its scan's time stamp
        self._fit: tuple | None = None
        self._fit_time_s = _NAN
        self._covariance = np.empty((2, 2))
        # the fit's arguments from the profile (table, pivot) and the config (limits)
        self._fit_args: tuple[np.ndarray, float, float] = (_NO_TABLE, 0.0, 0.0)
        self._fit_limits: tuple[float, float, int, int, float, float] = (1.0, 4.0, 6, 1, 0.0, 1.0)
        self._inliers = np.empty(0, dtype=bool)
        #: The scan's offset against the laser is set (`calibrate`): its readings are fused
        #: into the observer. Until then they reach only the laser-drift monitor's reference.
        self.calibrated = False
        self._heel_offset_rad = 0.0

    @property
    def last_fit(self) -> ScanFit | None:
        """The last scan's fit (diagnostics, built when read), or None."""
        f = self._fit
        if f is None:
            return None
        q, iterations, n_points, n_inl, heel, heave, scale, rms, c00, c01, c11 = f
        cov = np.array([[c00, c01], [c01, c11]])
        inliers = self._inliers.copy() if q != _FEW_POINTS else np.zeros(self._inliers.size, bool)
        cov.setflags(write=False)
        inliers.setflags(write=False)
        return ScanFit(
            self._fit_time_s, heel, heave, cov, ScanQuality(q), n_points, n_inl, inliers, rms,
            scale, iterations,
        )  # fmt: skip

    @property
    def seen(self) -> bool:
        """Whether a scan has arrived since `reset`."""
        return not _isnan(self._seen_s)

    def fused(self) -> None:
        """The observer (or, before `calibrate`, the laser-drift monitor's reference) took
        this step's readings."""
        self.last_fused_s = self._now_s

    def calibrate(self, heel_offset_rad: float) -> None:
        """Take ``heel_offset_rad`` off the heel of every later reading (and its share of the
        deck's rise, the deck slope times it): the profile's reference pose corrected by the
        offset estimated against the laser (`controller.monitors.GapDriftMonitor`)."""
        self._heel_offset_rad = float(heel_offset_rad)
        self.calibrated = True

    def absent_flag(self, time_s: float) -> int:
        """``SCAN_ABSENT`` once scans have arrived and none was fused for `SCAN_TIMEOUT_S`."""
        if not self.seen or not time_s - self.last_fused_s > SCAN_TIMEOUT_S:
            return 0
        return F_SCAN_ABSENT

    def readings(
        self,
        *,
        time_s: float,
        y_m: np.ndarray | None,
        z_m: np.ndarray | None,
        scan_time_s: float,
        filt: ShipFilter,
        weight_on_deck_n: float,
        deck_sinkage_m_n: float,
    ) -> tuple[tuple[ScanReading, ...], int]:
        """The readings of this step's scan (none if there is no new usable one) and flags
        (``SCAN_FROZEN``, ``SCAN_OUTLIER`` for a poor fit). ``y_m`` and ``z_m`` are the checked
        measurement's (`controller.measurement.CheckedMeasurement`: 1-D contiguous float64
        arrays of one length, kept as the previous scan). ``filt`` supplies the model (heel
        and deck at the operating point, deck slope) and, while learning, the pose."""
        if _isnan(self._start_s):
            self._start_s = time_s
        self._now_s = time_s
        if y_m is None or z_m is None or not scan_time_s > self._last_scan_s:
            return (), 0
        self._last_scan_s = scan_time_s
        if _isnan(self._seen_s):
            self._seen_s = time_s
            self.last_fused_s = max(time_s, self._start_s + SCAN_LEARN_DELAY_S)
        op = filt.model.op
        age = max(time_s - scan_time_s, 0.0)
        if self.profile is None:
            if time_s - self._start_s < SCAN_LEARN_DELAY_S - 1e-9:
                return (), 0
            if not self._learn:
                c = float(op.deck_slope_m_rad)
                x0, x1 = float(filt.x[0]), float(filt.x[1])
                dphi = x0 - age * x1  # the filter's roll when the scan was taken
                rise = c * dphi - deck_sinkage_m_n * weight_on_deck_n
                self._ref_pose = (float(op.heel_rad) + dphi, -rise)
                self._ref_deck_height_m = float(op.deck_height_m)
                self._pivot = (c, float(op.deck_height_m))
            if np.count_nonzero(np.isfinite(y_m) & np.isfinite(z_m)) >= self.fit_config.min_points:
                self._learn.append((y_m, z_m))
            if len(self._learn) < SCAN_LEARN_SCANS:
                return (), 0
            try:
                self.profile = learn_profile(
                    self._learn,
                    config=self.fit_config,
                    pivot_y_m=self._pivot[0],
                    pivot_z_m=self._pivot[1],
                    heel_rad=self._ref_pose[0],
                    heave_m=self._ref_pose[1],
                )
            except ValueError:  # pragma: no cover - the first scan has enough points
                self._learn.clear()
                return (), 0
            self._theta = self._ref_pose
            self._previous = (y_m, z_m)
            prof, fc = self.profile, self.fit_config
            self._fit_args = (prof._table, prof.pivot_y_m, prof.pivot_z_m)
            self._fit_limits = (
                fc.range_noise_std_m**2,
                fc.gate_sigma,
                int(fc.min_points),
                int(fc.max_iterations),
                fc.min_inlier_fraction,
                fc.max_residual_scale,
            )
            self.last_fused_s = time_s
            return (), 0
        # (`fit_pose`'s call, its arguments kept from the profile's learning)
        py, pz = self._previous
        self._previous = (y_m, z_m)
        n = y_m.size
        if self._inliers.size != n:
            self._inliers = np.empty(n, dtype=bool)
        heel_start, heave_start = self._theta
        if not (_isfinite(heel_start) and _isfinite(heave_start)):
            heel_start, heave_start = 0.0, 0.0
        fit = scan_fit_quality(  # (mypy does not match star-arguments to numba's dispatcher)
            y_m, z_m, py, pz, *self._fit_args, heel_start, heave_start, *self._fit_limits,  # type: ignore[arg-type]
            self._covariance, self._inliers,
        )  # fmt: skip
        self._fit = fit
        self._fit_time_s = scan_time_s
        q = fit[0]
        if q == _OK:
            pass
        elif q == _FROZEN:
            return (), F_SCAN_FROZEN
        elif q == _POOR_FIT:
            return (), F_SCAN_OUTLIER
        else:
            return (), 0
        fit_heel, fit_heave = fit[4], fit[5]
        c00, c01, c11 = fit[8], fit[9], fit[10]
        self._theta = (fit_heel, fit_heave)
        heel0 = float(op.heel_rad)
        c = float(op.deck_slope_m_rad)
        # the deck's rise at the landing point (relative to the operating point's deck
        # height) and its regression on the heel: cov(rise, heel) = -c01; both less the
        # reference pose's offset (`calibrate`)
        d = self._heel_offset_rad
        heel = fit_heel - d
        rise = -fit_heave + self._ref_deck_height_m - float(op.deck_height_m) - c * d
        a = -c01 / c00
        g = c - a
        return (
            _new_reading(
                ScanReading, (heel, (1.0, -age), heel0, c00 + SCAN_HEEL_STD_FLOOR_RAD**2, 0)
            ),
            _new_reading(
                ScanReading,
                (
                    rise - a * heel,
                    (g, -g * age),
                    -deck_sinkage_m_n * weight_on_deck_n - a * heel0,
                    max(c11 - c01 * c01 / c00, 0.0) + SCAN_DECK_STD_FLOOR_M**2,
                    1,
                ),
            ),
        ), 0
