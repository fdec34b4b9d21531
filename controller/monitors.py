"""Fault monitors: frozen laser, laser drift, scanner bias, blind gap, the laser's trust in the
estimate, drive tracking and the drive's lag.

Each monitor keeps its own state, reads the observer through its public methods and returns
flags; none writes another stage's state. A change a monitor wants elsewhere comes back as a
`Request` that the controller applies in one place (`LandingController`): the plan's
acceleration bounds scaled for a flagged drive, the observer restarted from the laser-free
filter once the laser is found drifting, that filter restarted from the observer once the
deck scanner is found biased, the scan's readings corrected by its offset against the laser
once that is estimated. The thresholds are the ``measurement.frozen_gap_*``,
``gap_drift_*``, ``blind_gap_*`` and ``estimator.drive_*`` fields of `MPCConfig`.
"""

from __future__ import annotations

import logging
import math
from enum import IntEnum
from typing import Any

from controller.config import MPCConfig
from controller.estimator import Sensor
from controller.measurement import TIME_ROUNDING_S
from controller.status import F_DRIVE_FAULT, F_GAP_DRIFT, F_GAP_UNTRUSTED, F_SCAN_BIAS

__all__ = [
    "BlindGapMonitor",
    "DriveMonitor",
    "FrozenGapMonitor",
    "GapDriftMonitor",
    "GapTrustMonitor",
    "Request",
    "ScanBiasMonitor",
]

logger = logging.getLogger(__name__)

#: Drive-lag identification: forgetting factor of the least-squares sums.
LAG_FORGETTING_FACTOR = 0.98
#: Drive-lag identification: least ``|v - r|`` (m/s) of a sample used.
LAG_MIN_SPEED_ERROR_M_S = 0.02
#: Standard deviations taken off the estimated gap for the pessimistic one of the blind creep.
BLIND_GAP_SIGMA = 3.0
#: The laser against the scan: time constant of the averaged innovation (s).
SCAN_DRIFT_TIME_CONSTANT_S = 0.5
#: The laser against the scan: a latency error this large (s) times the closing speed is
#: allowed (the Monte-Carlo's laser latency spans 20-60 ms about the configured one).
SCAN_DRIFT_LATENCY_TOLERANCE_S = 0.03
#: The laser against the scan: innovations beyond this (m) are spikes, not drift (left to
#: the observer's gate).
SCAN_DRIFT_SPIKE_M = 0.3
#: The laser against the scan: the comparison runs while a scan was fused this recently (s).
SCAN_DRIFT_FUSED_WITHIN_S = 0.5
#: The scan's offset against the laser: estimated over this long (s) from the first scan that
#: reaches the reference (`GapDriftMonitor`, "The scan's offset").
SCAN_OFFSET_WINDOW_S = 2.0
#: The scan's offset: fewest laser samples for an estimate (fewer: no correction).
SCAN_OFFSET_MIN_SAMPLES = 10
#: The scan's offset: a deck offset ``e`` at a landing point of deck slope ``c`` is taken as a
#: heel offset ``e*c/(c^2 + L^2)`` with this lever ``L`` (m): the whole of ``e/c`` far from
#: the centreline, less of it near it, where a heel offset moves the deck little.
SCAN_OFFSET_LEVER_M = 1.0
#: The scan against the laser: a scan whose readings are this many standard deviations off
#: the observer's prediction disagrees (the filter's own innovation gate,
#: ``estimator.innovation_gate_sigma``, is the same 6).
SCAN_BIAS_SIGMA = 6.0
#: The scan against the laser: disagreeing scans for this long (s, and at least
#: `SCAN_BIAS_MIN_SCANS` of them) while the laser agrees flag the scanner. Shorter than the
#: filter's persistent-rejection reset (``max_rejected_steps`` 10 x 0.05 s), which would
#: take the biased scan in.
SCAN_BIAS_CONFIRM_S = 0.15
SCAN_BIAS_MIN_SCANS = 3
#: A flagged scanner is fused again once its readings stay within this many standard
#: deviations of the (laser-only) observer for `SCAN_BIAS_CLEAR_S`.
SCAN_BIAS_AGREE_SIGMA = 3.0
SCAN_BIAS_CLEAR_S = 1.0
#: The laser's trust in the estimate (`GapTrustMonitor`): time constant of the averaged
#: residual (s).
GAP_TRUST_TIME_CONSTANT_S = 0.25
#: The laser's trust: the averaged residual's noise allowance (standard deviations of the
#: average of ``estimator.gap_noise_m`` white noise).
GAP_TRUST_SIGMA = 2.0
#: The laser's trust: a latency this much shorter than ``estimator.gap_latency_s`` (s) times
#: the closing speed is allowed (a laser with less latency reads the closing gap shorter).
GAP_TRUST_LATENCY_TOLERANCE_S = 0.01
#: The laser's trust: residuals are clipped to this (m), so that one spurious short return
#: cannot hold the plan off by more than its share of the average.
GAP_TRUST_CLIP_M = 0.05
#: The laser's trust: an averaged residual this far below zero (m) resets the observer's
#: covariance of what the laser sees (`Request.RESET_GAP_COVARIANCE`), at most once in
#: `GAP_TRUST_RESET_HOLD_S`.
GAP_TRUST_RESET_M = 0.03
GAP_TRUST_RESET_HOLD_S = 0.5
_NAN = math.nan
_isnan = math.isnan


class Request(IntEnum):
    """What a monitor asks of another stage (applied by the controller)."""

    #: The drive is flagged: scale the plan's acceleration bounds by
    #: ``estimator.drive_fault_acceleration_fraction``.
    SCALE_PLAN_ACCELERATION = 1
    #: The laser drifts: the observer restarts from the laser-free filter's estimate.
    RESTART_WITHOUT_LASER = 2
    #: The drive is flagged: the plan's model takes the identified lag
    #: (`DriveMonitor.lag_estimate_s`; `Planner.use_drive_lag` decides whether to rebuild).
    #: Raised by the controller before each approach solve while the drive is flagged.
    USE_IDENTIFIED_DRIVE_LAG = 3
    #: The scanner is biased: the laser-drift monitor's laser-free filter restarts from the
    #: observer's estimate (it may have taken the first biased scans in).
    RESTART_REFERENCE_FROM_OBSERVER = 4
    #: The scan's offset against the laser is estimated: the deck scan's readings take
    #: `GapDriftMonitor.scan_heel_offset_rad` off and are fused into the observer from now on.
    CALIBRATE_SCAN = 5
    #: The laser keeps reading the gap far shorter than the estimate (`GapTrustMonitor`): the
    #: observer's covariance of the states the laser sees is reset, so that it follows it.
    RESET_GAP_COVARIANCE = 6


class FrozenGapMonitor:
    """A laser reading that stays constant while the gap must have moved.

    A streak of readings within ``frozen_gap_tolerance_m`` of its first one is frozen once it
    has lasted ``frozen_gap_window_s`` and the gap should have moved by more than
    ``frozen_gap_min_motion_m`` over it: the encoder speed minus the estimated deck speed,
    integrated over the streak. It stays frozen until the reading changes.
    """

    def __init__(self, config: MPCConfig) -> None:
        lim = config.measurement
        self._tolerance_m = lim.frozen_gap_tolerance_m
        self._window_s = lim.frozen_gap_window_s
        self._min_motion_m = lim.frozen_gap_min_motion_m
        self.reset()

    def reset(self) -> None:
        self._streak_gap_m = _NAN  # the reading a streak of equal readings started with
        self._streak_start_s = _NAN
        self._expected_motion_m = 0.0  # gap motion expected from the encoder and the deck
        self.frozen = False

    def update(self, *, gap_m: float, time_s: float, dt_s: float, observer: Any) -> bool:
        """Whether the reading ``gap_m`` (finite) is frozen."""
        ref = self._streak_gap_m
        if not _isnan(ref) and abs(gap_m - ref) <= self._tolerance_m:
            if observer.initialized:
                self._expected_motion_m += (
                    observer.container_speed_m_s() - observer.deck_speed_m_s()
                ) * dt_s
            if (
                not self.frozen
                and time_s - self._streak_start_s >= self._window_s - TIME_ROUNDING_S
                and abs(self._expected_motion_m) > self._min_motion_m
            ):
                self.frozen = True
                logger.warning(
                    "laser gap frozen at %.3f m since t = %.2f s", ref, self._streak_start_s
                )
        else:
            self._streak_gap_m = gap_m
            self._streak_start_s = time_s
            self._expected_motion_m = 0.0
            self.frozen = False
        return self.frozen


class GapDriftMonitor:
    """The laser against the gap from the encoder and the inclinometer or the deck scanner.

    Runs once an inclinometer reading or a fused deck scan has arrived: a second filter
    (``reference``, the same model without the laser) follows the encoder, the inclinometer
    and the scans' readings (`controller.observer.DeckScanFusion`). While one of those has
    reached it within `SCAN_DRIFT_FUSED_WITHIN_S`, a gap difference beyond
    ``gap_drift_sigma`` standard deviations plus ``gap_drift_margin_m``, at closing speeds
    under ``gap_drift_max_closing_speed_m_s``, held for ``gap_drift_confirm_s``, flags the laser
    (``GAP_DRIFT``; not used again until `reset`) and requests the observer's restart from the
    reference. While scans reach the reference, the raw laser reading is also compared with
    the reference's prediction of it at any closing speed (`_scan_check`): on paper and swell
    the drift of ``gap_bias_drift`` (+5 mm/s from 5 s) is flagged at 13.15 s and 12.80 s,
    before contact at 14.96 s and 14.91 s, where the comparison of the estimates alone
    flagged it only after an early contact.

    The scan's offset. The deck profile is learnt at the observer's pose of about 1 s in, so
    the scan reads the deck at the landing point off by that estimate's error (on the wide
    Monte-Carlo 1-2 cm: the laser's latency error times the closing speed then). For
    `SCAN_OFFSET_WINDOW_S` from the first scan that reaches the reference, the scan is not
    fused into the observer and neither check runs; the laser's innovations against the
    reference are fitted as ``nu = b + k*closing`` (``b`` the scan reading the deck ``b``
    high, ``k`` the laser's latency error, with a prior of `SCAN_DRIFT_LATENCY_TOLERANCE_S`
    on it). Then ``b`` is taken off the scan as a heel offset of its reference pose
    (`scan_heel_offset_rad`, `SCAN_OFFSET_LEVER_M`; the reference's heel shifted by it) and
    the scan check runs on ``nu - (b - c*heel) - k*closing``: on the change of the offset, not
    its value. A laser that drifts before the window ends is, in part, taken as the offset.

    Parameters
    ----------
    config : MPCConfig
    reference : ShipFilter
        The laser-free filter (the same kind and model as the observer's).
    """

    def __init__(self, config: MPCConfig, reference: Any) -> None:
        lim = config.measurement
        self._gap_noise_var_m2 = config.estimator.gap_noise_m**2
        self._max_closing_m_s = lim.gap_drift_max_closing_speed_m_s
        self._sigma = lim.gap_drift_sigma
        self._margin_m = lim.gap_drift_margin_m
        self._confirm_s = lim.gap_drift_confirm_s
        self.reference = reference
        self.reset_state()

    def reset_state(self) -> None:
        """Forget the monitor's own state (the reference filter is reset by its owner)."""
        #: The laser drifts: not used until reset.
        self.drifting = False
        #: An inclinometer reading has arrived: the monitor runs.
        self.active = False
        self._disagree_since_s = _NAN
        # the laser against the scan-fed reference (`_scan_check`)
        self._scan_fused_s = _NAN  # the last time scan readings reached the reference
        self._heel_seen_s = _NAN  # the last time an inclinometer reading reached it
        self._scan_last_s = _NAN  # the last sample averaged
        self._scan_innovation_m = 0.0  # averaged raw laser minus the reference's prediction
        self._scan_allowance_m = 0.0  # averaged latency allowance
        self._scan_since_s = _NAN  # beyond the threshold since
        #: The averaged innovation and its threshold at the last comparison (diagnostics), m.
        self.scan_innovation_m = _NAN
        self.scan_threshold_m = _NAN
        # the scan's offset against the laser ("The scan's offset" in the class docstring)
        self._cal_start_s = _NAN  # the window's start
        self._cal_sums = [0.0, 0.0, 0.0, 0.0, 0.0]  # n, sum c, sum c^2, sum nu, sum c*nu
        #: The scan's offset is estimated (the scan's readings are corrected and fused).
        self.scan_calibrated = False
        #: The heel offset taken off the scan's readings (rad).
        self.scan_heel_offset_rad = 0.0
        #: The laser's mean innovation against the corrected scan at zero closing speed (m),
        #: and its slope on the closing speed (s: minus the laser's latency error).
        self.scan_offset_m = 0.0
        self.scan_latency_slope_s = 0.0

    def start(self, *, position_m: float, speed_m_s: float) -> None:
        """(Re)start the reference filter from the encoder."""
        self.reference.initialize(position_m, speed_m_s)

    def update(
        self,
        *,
        observer: Any,
        approaching: bool,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        substeps: int,
        position_m: float,
        speed_m_s: float,
        heel_rad: float,
        heel_rate_rad_s: float,
        gap_m: float,
        time_s: float,
        scan_readings: tuple[Any, ...] = (),
    ) -> tuple[int, Request | None]:
        """Advance the reference filter (the scan's readings after the prediction) and compare
        (flags, request)."""
        ref = self.reference
        if not ref.initialized:
            return 0, None
        ref.filter_step_scans(
            speed_ref_m_s,
            moment_n_m,
            steps,
            _NAN,
            position_m,
            speed_m_s,
            heel_rad,
            heel_rate_rad_s,
            0.0,
            substeps,
            scan_readings,
        )
        if not _isnan(heel_rad):
            self._heel_seen_s = time_s
        if scan_readings:
            self._scan_fused_s = time_s
            if _isnan(self._cal_start_s):
                self._cal_start_s = time_s
        if not ref.is_finite:  # pragma: no cover - finite inputs
            ref.initialize(position_m, speed_m_s)
            return 0, None
        closing = observer.deck_speed_m_s() - observer.container_speed_m_s()
        if not _isnan(self._cal_start_s) and not self.scan_calibrated:
            window_s = time_s - self._cal_start_s
            if self.drifting or window_s >= SCAN_OFFSET_WINDOW_S - TIME_ROUNDING_S:
                return 0, self._calibrate(observer)
            if not (_isnan(gap_m) or not approaching):
                self._collect(gap_m=gap_m, closing_m_s=closing)
            return 0, None
        if self.drifting or _isnan(gap_m) or not approaching:
            return 0, None
        if time_s - self._scan_fused_s <= SCAN_DRIFT_FUSED_WITHIN_S and self._scan_check(
            gap_m=gap_m, closing_m_s=closing, time_s=time_s
        ):
            return self._flag(gap_m - ref.predicted_measurement(Sensor.GAP), time_s)
        if abs(closing) > self._max_closing_m_s or not (
            time_s - self._heel_seen_s <= SCAN_DRIFT_FUSED_WITHIN_S
            or time_s - self._scan_fused_s <= SCAN_DRIFT_FUSED_WITHIN_S
        ):
            # (fast, or the reference has had no deck reading of its own lately: a scanner
            # flagged or lost without an inclinometer leaves it on the encoder and the roll
            # model alone, 0.8 m off after 5 s on a tender feeder, which is no evidence
            # against the laser)
            self._disagree_since_s = _NAN
            return 0, None
        diff = observer.gap_m() - ref.gap_m()
        sigma = math.sqrt(observer.gap_std_m() ** 2 + ref.gap_std_m() ** 2)
        if abs(diff) <= self._sigma * sigma + self._margin_m:
            self._disagree_since_s = _NAN
            return 0, None
        if _isnan(self._disagree_since_s):
            self._disagree_since_s = time_s
        if time_s - self._disagree_since_s < self._confirm_s - TIME_ROUNDING_S:
            return 0, None
        return self._flag(diff, time_s)

    def restart_reference_from(self, filt: Any) -> None:
        """Restart the laser-free filter from ``filt``'s estimate and covariance (the states
        both have; the others keep theirs, uncorrelated) and the scan comparison's average."""
        ref = self.reference
        if not ref.initialized or not filt.initialized:
            return
        k = min(ref.x.size, filt.x.size)
        P = ref.P
        P[:k, :] = 0.0
        P[:, :k] = 0.0
        P[:k, :k] = filt.P[:k, :k]
        ref.x[:k] = filt.x[:k]
        ref.P = P
        self._scan_last_s = _NAN
        self._scan_since_s = _NAN
        self._disagree_since_s = _NAN

    def _collect(self, *, gap_m: float, closing_m_s: float) -> None:
        """One laser sample of the offset's regression (spikes left out)."""
        nu = gap_m - self.reference.predicted_measurement(Sensor.GAP)
        if not abs(nu) <= SCAN_DRIFT_SPIKE_M:
            return
        c = closing_m_s
        s = self._cal_sums
        s[0] += 1.0
        s[1] += c
        s[2] += c * c
        s[3] += nu
        s[4] += c * nu

    def _calibrate(self, observer: Any) -> Request:
        """End the offset's window: fit ``nu = b + k*closing`` (the latency slope ``k`` with a
        prior of `SCAN_DRIFT_LATENCY_TOLERANCE_S`), take the deck offset ``-b`` off the scan
        as a heel offset (`SCAN_OFFSET_LEVER_M`) and shift the reference by it."""
        self.scan_calibrated = True
        n, sc, scc, snu, scnu = self._cal_sums
        if n < SCAN_OFFSET_MIN_SAMPLES or self.drifting:
            return Request.CALIBRATE_SCAN
        lam = self._gap_noise_var_m2 / SCAN_DRIFT_LATENCY_TOLERANCE_S**2
        a11, a12, a22 = n, sc, scc + lam
        det = a11 * a22 - a12 * a12
        b = (a22 * snu - a12 * scnu) / det
        k = (a11 * scnu - a12 * snu) / det
        c = float(observer.filter.model.op.deck_slope_m_rad)
        # the scan reads the deck ``b`` high (the gap ``b`` short: ``gap = z - c*dphi + ...``)
        deck_offset_m = b
        heel = deck_offset_m * c / (c * c + SCAN_OFFSET_LEVER_M**2)
        self.scan_heel_offset_rad = heel
        self.scan_offset_m = b - c * heel  # what the heel offset leaves of the deck's
        self.scan_latency_slope_s = k
        self.reference.x[0] -= heel  # (its deck was the scan's, offset by all of it)
        self._scan_last_s = _NAN
        self._scan_since_s = _NAN
        logger.info(
            "deck scan offset against the laser: %.4f m at the landing point (heel %.4f deg), "
            "latency slope %.4f s over %d samples",
            deck_offset_m,
            math.degrees(heel),
            k,
            int(n),
        )
        return Request.CALIBRATE_SCAN

    def _flag(self, diff_m: float, time_s: float) -> tuple[int, Request]:
        logger.warning(
            "laser gap disagrees with the encoder and the inclinometer or scanner by %.3f m "
            "(t = %.2f s): "
            "not used for the rest of the landing",
            diff_m,
            time_s,
        )
        self.drifting = True
        return F_GAP_DRIFT, Request.RESTART_WITHOUT_LASER

    def _scan_check(self, *, gap_m: float, closing_m_s: float, time_s: float) -> bool:
        """The raw laser against the scan-fed reference's prediction of it (with the laser's
        latency): whether their averaged difference has been beyond its threshold for
        ``gap_drift_confirm_s``.

        The innovation ``gap_m - predicted`` is averaged (first order,
        `SCAN_DRIFT_TIME_CONSTANT_S`); the threshold is ``gap_drift_sigma`` times the
        standard deviation of that average (the reference's gap variance, which does not
        average down, plus the laser noise's averaged share) plus ``gap_drift_margin_m`` plus
        the averaged closing speed times `SCAN_DRIFT_LATENCY_TOLERANCE_S`. Unlike the
        comparison of the two estimates, it runs at any closing speed (the allowance grows
        with it) and on the raw reading, which the drift moves in full.

        One-sided: only a laser reading farther than the scan predicts is flagged. Two sensors
        that disagree do not say which is wrong; falling back to the scan is then the
        cautious choice (the smaller gap), whereas a laser reading shorter is kept (the landing
        ends slower, on the rope force). A scanner biased 5 cm long and tilted 0.2 deg,
        flagged both ways, made the laser look drifting and landed at -0.12 m/s (paper) and
        -0.28 m/s (swell) on the scan.
        """
        ref = self.reference
        nu = gap_m - ref.predicted_measurement(Sensor.GAP)
        if not abs(nu) <= SCAN_DRIFT_SPIKE_M:
            return False
        nu -= self.scan_offset_m + self.scan_latency_slope_s * closing_m_s
        last = self._scan_last_s
        self._scan_last_s = time_s
        allowance = abs(closing_m_s) * SCAN_DRIFT_LATENCY_TOLERANCE_S
        if _isnan(last) or not time_s > last:
            self._scan_innovation_m = nu
            self._scan_allowance_m = allowance
            return False
        a = min(1.0, (time_s - last) / SCAN_DRIFT_TIME_CONSTANT_S)
        self._scan_innovation_m += a * (nu - self._scan_innovation_m)
        self._scan_allowance_m += a * (allowance - self._scan_allowance_m)
        sigma = math.sqrt(ref.gap_std_m() ** 2 + self._gap_noise_var_m2 * a / (2.0 - a))
        threshold = self._sigma * sigma + self._margin_m + self._scan_allowance_m
        self.scan_innovation_m = self._scan_innovation_m
        self.scan_threshold_m = threshold
        if self._scan_innovation_m <= threshold:  # (one-sided: see the docstring)
            self._scan_since_s = _NAN
            return False
        if _isnan(self._scan_since_s):
            self._scan_since_s = time_s
        return time_s - self._scan_since_s >= self._confirm_s - TIME_ROUNDING_S


class ScanBiasMonitor:
    """The deck scan against the laser and the encoder: a scanner that steps away is not fused.

    A scan and the laser that disagree do not say, from their difference alone, which one
    is wrong; the time course does. Before fusing a scan's readings (`ScanReading`: its heel
    and its deck rise at the landing point), each is compared with the observer's prediction
    of it (`ShipFilter.scan_z_scores`: the estimate the laser, the encoder and the earlier
    scans hold), as a normalised innovation ``z = nu / sqrt(S)``. The ship cannot move her
    deck by many standard deviations of that prediction between two scans. So a reading whose
    ``z`` jumps by more than `SCAN_BIAS_SIGMA` from the previous scan's to beyond
    `SCAN_BIAS_SIGMA`, and stays beyond it with the same sign, while the laser's readings of
    those steps pass the observer's gate, means that the scan stepped and the laser did not.
    Held for `SCAN_BIAS_CONFIRM_S` (and `SCAN_BIAS_MIN_SCANS` scans) during the approach, this
    flags the scanner (``SCAN_BIAS``): its readings are then neither fused nor fed to the
    laser-drift monitor (the observer runs laser-only) until they stay within
    `SCAN_BIAS_AGREE_SIGMA` of the observer for `SCAN_BIAS_CLEAR_S`.

    The jump is the evidence: an innovation that grows over several scans is the filter's
    model falling behind the scan (a mismatched ship's heel, fault-free on the wide
    Monte-Carlo), not a scanner fault, and is left to the filter's gate. A drifting laser is
    the other case: the scan keeps agreeing with the fused estimate while the laser's
    difference grows slowly, and `GapDriftMonitor` flags the laser. A scanner bias that grows
    slowly is not caught here (`controller/README.md` §9).
    """

    def __init__(self, config: MPCConfig) -> None:
        self.reset()

    def reset(self) -> None:
        #: The scanner is flagged: its readings are not fused.
        self.biased = False
        self._previous_z = (_NAN, _NAN)  # per reading (gate): the last scan's z
        self._run_gate = -1  # the reading whose jump started the run, or -1
        self._run_sign = 0.0
        self._disagree_since_s = _NAN
        self._disagree_scans = 0
        self._agree_since_s = _NAN
        #: The largest ``|z|`` of the last scan judged (diagnostics).
        self.last_ratio = _NAN

    def _end_run(self) -> None:
        self._run_gate = -1
        self._disagree_since_s = _NAN
        self._disagree_scans = 0

    def update(
        self,
        *,
        readings: tuple[Any, ...],
        filt: Any,
        laser_seen: bool,
        laser_rejected: bool,
        approaching: bool,
        time_s: float,
    ) -> tuple[int, bool, Request | None]:
        """Judge this step's scan readings (non-empty) against the observer's filter ``filt``
        before they are fused: (flags, whether to fuse them, request).

        ``laser_seen``: the observer had a laser reading this step; ``laser_rejected``: its
        gate rejected it. A step without a laser reading neither counts towards the flag nor
        ends a run of disagreeing scans; a rejected laser reading ends it (the laser, not the
        scan, may have stepped)."""
        z0, z1, worst = filt.scan_z_scores(readings)  # worst: the largest finite |z|, or 0
        z = (z0, z1)  # per reading's gate
        previous = self._previous_z
        self._previous_z = z
        self.last_ratio = worst
        if self.biased:
            if worst <= SCAN_BIAS_AGREE_SIGMA:
                if _isnan(self._agree_since_s):
                    self._agree_since_s = time_s
                if time_s - self._agree_since_s >= SCAN_BIAS_CLEAR_S - TIME_ROUNDING_S:
                    self.biased = False
                    self._agree_since_s = _NAN
                    logger.warning("deck scan agrees with the laser again (t = %.2f s)", time_s)
                    return 0, True, None
            else:
                self._agree_since_s = _NAN
            return F_SCAN_BIAS, False, None
        if not approaching or laser_rejected:
            self._end_run()
            return 0, True, None
        g = self._run_gate
        if g >= 0:  # a run: the same reading beyond the band on the same side
            if not z[g] * self._run_sign > SCAN_BIAS_SIGMA:
                self._end_run()
        if self._run_gate < 0:  # a run starts with a jump
            for k in (1, 0):
                if abs(z[k]) > SCAN_BIAS_SIGMA and abs(z[k] - previous[k]) > SCAN_BIAS_SIGMA:
                    self._run_gate = k
                    self._run_sign = 1.0 if z[k] > 0.0 else -1.0
                    self._disagree_since_s = time_s
                    break
            else:
                return 0, True, None
        if laser_seen:
            self._disagree_scans += 1
        if (
            self._disagree_scans < SCAN_BIAS_MIN_SCANS
            or time_s - self._disagree_since_s < SCAN_BIAS_CONFIRM_S - TIME_ROUNDING_S
        ):
            return 0, True, None
        logger.warning(
            "deck scan stepped %.1f sigma away from the laser and the encoder at t = %.2f s: "
            "not fused until it agrees again",
            abs(z[self._run_gate]),
            self._disagree_since_s,
        )
        self.biased = True
        self._end_run()
        return F_SCAN_BIAS, False, Request.RESTART_REFERENCE_FROM_OBSERVER


class GapTrustMonitor:
    """The laser against the observer's gap: a deck the estimate places too low holds the plan
    off.

    The observer's filter trusts its roll model: a deck driven by an unmodelled swell, or a
    steady error the model's states cannot take (a landing point near the centreline, where
    the heel barely moves the deck), leaves its gap estimate centimetres high through the
    braking while its own standard deviation says millimetres, and its innovation gate then
    rejects the laser readings that say so, until the persistent-rejection reset (on the wide
    Monte-Carlo: 7 cm high at 0.13 m above the deck, then contact at -0.27 m/s while still
    approaching). So each approach step's laser residual, the reading less the filter's
    prediction of it after the update (a rejected reading's whole innovation), is averaged
    (first order, `GAP_TRUST_TIME_CONSTANT_S`, clipped at `GAP_TRUST_CLIP_M`). Where the
    average says the gap is shorter than the estimate by more than its noise
    (`GAP_TRUST_SIGMA` standard deviations of the averaged ``estimator.gap_noise_m``) and a
    latency allowance (`GAP_TRUST_LATENCY_TOLERANCE_S` times the closing speed), the plan
    takes the gap that much shorter (`shift_m`, the planner's height shift; flag
    ``GAP_UNTRUSTED``). The estimate itself is left to the filter.

    One-sided, like the drift check: a laser reading longer than the estimate is left to the
    filter (the longer gap is not the cautious one). A plan that takes the gap too short
    reaches the deck slower than planned, and the phase supervisor declares contact on the
    laser itself.

    Parameters
    ----------
    config : MPCConfig
    """

    def __init__(self, config: MPCConfig) -> None:
        self._noise_m = config.estimator.gap_noise_m
        self.reset()

    def reset(self) -> None:
        self._residual_m = 0.0  # the averaged residual
        self._last_s = _NAN  # the last residual averaged (nan: the next one seeds it)
        self._reset_s = _NAN  # the last reset requested
        #: The plan's height shift (m, <= 0: the gap taken that much shorter).
        self.shift_m = 0.0

    def update(
        self, residual_m: float, closing_m_s: float, time_s: float
    ) -> tuple[int, Request | None]:
        """Average one laser residual (m; nan: no reading this step, the average kept) at the
        estimated closing speed (m/s); the flag of the step and the request (a reset of the
        observer's gap covariance, after which the average starts again)."""
        request = None
        if not _isnan(residual_m):
            r = min(max(residual_m, -GAP_TRUST_CLIP_M), GAP_TRUST_CLIP_M)
            last = self._last_s
            self._last_s = time_s
            if _isnan(last) or not time_s > last:
                self._residual_m = r
                a = 1.0
            else:
                a = min(1.0, (time_s - last) / GAP_TRUST_TIME_CONSTANT_S)
                self._residual_m += a * (r - self._residual_m)
            allowance = GAP_TRUST_SIGMA * self._noise_m * math.sqrt(a / (2.0 - a))
            allowance += GAP_TRUST_LATENCY_TOLERANCE_S * abs(closing_m_s)
            self.shift_m = min(0.0, self._residual_m + allowance)
            if self._residual_m < -GAP_TRUST_RESET_M and not (
                time_s - self._reset_s < GAP_TRUST_RESET_HOLD_S - TIME_ROUNDING_S
            ):
                self._reset_s = time_s
                self._last_s = _NAN
                request = Request.RESET_GAP_COVARIANCE
        return (F_GAP_UNTRUSTED if self.shift_m < 0.0 else 0), request


class BlindGapMonitor:
    """No gap reading for ``blind_gap_timeout_s`` close to the deck: the approach should end in
    the blind creep."""

    def __init__(self, config: MPCConfig) -> None:
        lim = config.measurement
        self._timeout_s = lim.blind_gap_timeout_s
        #: Pessimistic gap estimates below this are close (m).
        self.margin_m = lim.blind_gap_margin_m
        self.reset()

    def reset(self) -> None:
        self._last_gap_s = _NAN  # last time a gap reading was used

    def update(self, gap_seen: bool, time_s: float) -> None:
        if gap_seen or _isnan(self._last_gap_s):
            self._last_gap_s = time_s

    def pessimistic_gap_m(self, observer: Any) -> float:
        """The estimated gap less `BLIND_GAP_SIGMA` standard deviations (m)."""
        return observer.gap_m() - BLIND_GAP_SIGMA * observer.gap_std_m()

    def close(self, *, time_s: float, observer: Any) -> bool:
        """No gap reading for the timeout and the pessimistic gap within the margin."""
        if not time_s - self._last_gap_s > self._timeout_s:
            return False
        return self.pessimistic_gap_m(observer) < self.margin_m


class DriveMonitor:
    """Drive tracking: the encoder speed against a drive model driven by the commands.

    The model ``v_m' = (r - v_m)/tau + (v - v_m)/T`` (``tau`` the configured drive lag, ``r``
    the reference sent, ``T`` = ``estimator.drive_monitor_time_constant_s``) follows the
    commands and is pulled towards the encoder slowly; a drive that follows its reference keeps
    the residual ``v - v_m`` at the noise. A residual beyond ``drive_fault_speed_error_m_s``
    against the direction the model accelerates, held for ``drive_fault_confirm_s``, flags the
    drive (``DRIVE_FAULT``; sticky until `reset`) and requests the plan's acceleration bounds
    scaled by ``drive_fault_acceleration_fraction``. While the residual exceeds
    ``drive_hold_speed_error_m_s`` the drive does not follow at all (stuck, braking,
    saturated): ``stuck`` (the controller ramps the reference towards the measured speed: a
    stuck drive gets a stop; no wind-up) until the residual is back below
    ``drive_fault_speed_error_m_s``.

    The drive's lag is identified from the encoder by least squares on
    ``v_(k+1) - r = alpha (v_k - r)``, ``r`` the reference held over the sample
    (`lag_estimate_s`, in ``[1, estimator.drive_lag_max_factor]`` times the configured lag).
    """

    def __init__(self, config: MPCConfig) -> None:
        ep = config.estimator
        self._lag_s = config.hoist.drive_lag_s  # the configured drive lag (> 0, validated)
        self._time_constant_s = ep.drive_monitor_time_constant_s
        self._fault_error_m_s = ep.drive_fault_speed_error_m_s
        self._hold_error_m_s = ep.drive_hold_speed_error_m_s
        self._confirm_s = ep.drive_fault_confirm_s
        self._lag_factor_max = ep.drive_lag_max_factor
        self._dt_s = config.dt_s
        self.reset()

    def reset(self) -> None:
        self._model_speed_m_s = _NAN  # the drive model's speed
        self._bad_since_s = _NAN  # since when the residual is beyond the threshold
        #: The drive is flagged (until reset).
        self.fault = False
        #: The drive does not follow at all: the reference goes to `measured_speed_m_s`.
        self.stuck = False
        #: The last encoder speed used (m/s).
        self.measured_speed_m_s = 0.0
        # the lag identification's least-squares sums
        self._lag_v_prev = _NAN  # the encoder speed of the previous sample
        self._lag_sxy = 0.0
        self._lag_sxx = 0.0
        self._lag_dt_s = self._dt_s  # the interval of the last sample used

    def idle(self) -> int:
        """Outside the approach and the touchdown: the drive model restarts; the fault flag."""
        self._model_speed_m_s = _NAN
        return F_DRIVE_FAULT if self.fault else 0

    def update(
        self, speed_m_s: float, dt_s: float, speed_ref_m_s: float, time_s: float
    ) -> tuple[int, Request | None]:
        """One sample of the encoder speed ``speed_m_s`` after ``dt_s`` with the reference
        ``speed_ref_m_s`` held (flags, request)."""
        v = speed_m_s
        vm = self._model_speed_m_s
        if v != v or not dt_s > 0.0:  # (v nan: no encoder speed)
            return (F_DRIVE_FAULT if self.fault else 0), None
        if vm != vm:  # the model starts at the encoder
            self._model_speed_m_s = v
            return (F_DRIVE_FAULT if self.fault else 0), None
        r = speed_ref_m_s
        tau = self._lag_s
        a = math.exp(-dt_s / tau) if tau > 0.0 else 0.0
        demand = r - vm  # the direction the model accelerates
        vm = r + (vm - r) * a  # exact lag over dt_s with r held
        vm += (v - vm) * min(1.0, dt_s / self._time_constant_s)
        self._model_speed_m_s = vm
        res = v - vm
        request = None
        # (against the demanded acceleration; while held, any large residual keeps it)
        if abs(res) > self._fault_error_m_s and (res * demand < 0.0 or self.stuck):
            t = time_s
            if _isnan(self._bad_since_s):
                self._bad_since_s = t
            if t - self._bad_since_s >= self._confirm_s - TIME_ROUNDING_S:
                if not self.fault:
                    logger.warning("hoist drive does not follow the reference (t = %.2f s)", t)
                    self.fault = True
                    request = Request.SCALE_PLAN_ACCELERATION
            # (hysteresis: held until the residual is back below the fault threshold)
            self.stuck = t - self._bad_since_s >= self._confirm_s - TIME_ROUNDING_S and (
                self.stuck or abs(res) > self._hold_error_m_s
            )
        else:
            self._bad_since_s = _NAN
            self.stuck = False
        self.measured_speed_m_s = v
        # the lag's least squares (class docstring): a sample off the reference by at least
        # LAG_MIN_SPEED_ERROR_M_S after one used (the previous speed nan: none), while the
        # drive follows (inline: a call costs ~0.3 us of a tick)
        e0 = self._lag_v_prev - r
        self._lag_v_prev = v
        if abs(e0) >= LAG_MIN_SPEED_ERROR_M_S and self._lag_factor_max > 1.0 and not self.stuck:
            self._lag_sxy = LAG_FORGETTING_FACTOR * self._lag_sxy + (v - r) * e0
            self._lag_sxx = LAG_FORGETTING_FACTOR * self._lag_sxx + e0 * e0
            self._lag_dt_s = dt_s
        return (F_DRIVE_FAULT if self.fault else 0), request

    @property
    def lag_estimate_s(self) -> float:
        """The drive's lag identified from the encoder (s), in ``[1, drive_lag_max_factor]``
        times ``hoist.drive_lag_s`` (the configured lag until a sample is used)."""
        tau0, f_max = self._lag_s, self._lag_factor_max
        if not self._lag_sxx > 0.0:
            return tau0
        alpha = self._lag_sxy / self._lag_sxx
        if alpha <= 0.0:
            return tau0
        if alpha >= math.exp(-self._lag_dt_s / (f_max * tau0)):
            return f_max * tau0
        return min(max(-self._lag_dt_s / math.log(alpha), tau0), f_max * tau0)
