"""The laser told apart from the ship's motion with the deck scan (`GapDriftMonitor`)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.signal

from controller.config import MPCConfig
from controller.interface import StepFlag
from controller.monitors import (
    SCAN_DRIFT_LATENCY_TOLERANCE_S,
    SCAN_DRIFT_TIME_CONSTANT_S,
    SCAN_OFFSET_LEVER_M,
    SCAN_OFFSET_WINDOW_S,
    GapDriftMonitor,
    Request,
)
from controller.observer import ScanReading

DT_S = 0.05
PREDICTED_GAP_M = 2.0
REF_GAP_STD_M = 0.002
DECK_SLOPE_M_RAD = 5.0


class _Reference:
    """A laser-free filter whose prediction of the laser is fixed but for its heel state
    (`GapDriftMonitor` shifts it by the scan's offset), at the deck slope `DECK_SLOPE_M_RAD`."""

    initialized = True
    is_finite = True

    def __init__(self) -> None:
        self.x = np.zeros(5)

    def filter_step_scans(self, *args: object) -> int:
        return 0

    def predicted_measurement(self, sensor: object, weight_on_deck_n: float = 0.0) -> float:
        return self.gap_m()

    def gap_m(self) -> float:
        return PREDICTED_GAP_M - DECK_SLOPE_M_RAD * float(self.x[0])  # (the deck rises)

    def gap_std_m(self) -> float:
        return REF_GAP_STD_M


class _Observer:
    """The observer, closing at ``closing_m_s``; its gap is the reference's unless the run
    makes it follow the laser."""

    def __init__(self, closing_m_s: float) -> None:
        self.closing_m_s = closing_m_s
        self.gap = PREDICTED_GAP_M
        op = SimpleNamespace(deck_slope_m_rad=DECK_SLOPE_M_RAD)
        self.filter = SimpleNamespace(model=SimpleNamespace(op=op))

    def deck_speed_m_s(self) -> float:
        return self.closing_m_s

    def container_speed_m_s(self) -> float:
        return 0.0

    def gap_m(self) -> float:
        return self.gap

    def gap_std_m(self) -> float:
        return REF_GAP_STD_M


def _run(
    bias_m: np.ndarray,
    *,
    closing_m_s: float,
    scans: bool,
    observer_follows: bool = False,
    monitor: GapDriftMonitor | None = None,
    inclinometer: bool = False,
) -> float:
    """The time the monitor flags a laser reading ``PREDICTED_GAP_M + bias_m[k]`` at sample k
    (nan if never); with ``inclinometer`` a heel reading reaches the reference every sample."""
    cfg = MPCConfig()
    mon = GapDriftMonitor(cfg, _Reference()) if monitor is None else monitor
    obs = _Observer(closing_m_s)
    readings = (ScanReading(0.0, (1.0, 0.0), 0.0, 1e-6, 0),) if scans else ()
    for k, b in enumerate(bias_m):
        t = k * DT_S
        gap = PREDICTED_GAP_M + float(b)
        if observer_follows:
            obs.gap = gap
        flags, request = mon.update(
            observer=obs,
            approaching=True,
            speed_ref_m_s=0.0,
            moment_n_m=0.0,
            steps=1,
            substeps=0,
            position_m=10.0,
            speed_m_s=0.0,
            heel_rad=0.0 if inclinometer else math.nan,
            heel_rate_rad_s=math.nan,
            gap_m=gap,
            time_s=t,
            scan_readings=readings,
        )
        if flags:
            assert flags == int(StepFlag.GAP_DRIFT)
            assert request is Request.RESTART_WITHOUT_LASER
            return t
        if request is not None:
            assert request is Request.CALIBRATE_SCAN
            assert t == pytest.approx(SCAN_OFFSET_WINDOW_S)
    return math.nan


def _oracle_flag_time(bias_m: np.ndarray, closing_m_s: float) -> float:
    """The first-order average by scipy's lfilter and the threshold in closed form."""
    cfg = MPCConfig()
    a = DT_S / SCAN_DRIFT_TIME_CONSTANT_S
    avg = scipy.signal.lfilter([a], [1.0, a - 1.0], bias_m, zi=[(1.0 - a) * bias_m[0]])[0]
    sigma = math.sqrt(REF_GAP_STD_M**2 + cfg.estimator.gap_noise_m**2 * a / (2.0 - a))
    m = cfg.measurement
    threshold = (
        m.gap_drift_sigma * sigma
        + m.gap_drift_margin_m
        + closing_m_s * SCAN_DRIFT_LATENCY_TOLERANCE_S
    )
    over = np.flatnonzero(avg[1:] > threshold) + 1  # (the first sample only seeds)
    confirm = int(round(m.gap_drift_confirm_s / DT_S))
    for i in over:
        if np.all(avg[i : i + confirm + 1] > threshold) and i + confirm < bias_m.size:
            return (i + confirm) * DT_S
    return math.nan


@pytest.mark.parametrize("closing_m_s", [0.0, 1.0])
@pytest.mark.parametrize("rate_m_s", [0.005, 0.02])
def test_a_drifting_laser_is_flagged_when_its_average_leaves_the_band(
    closing_m_s: float, rate_m_s: float
) -> None:
    t = np.arange(400) * DT_S
    bias = np.where(t > 3.0, rate_m_s * (t - 3.0), 0.0)
    expected = _oracle_flag_time(bias, closing_m_s)
    assert math.isfinite(expected)
    assert _run(bias, closing_m_s=closing_m_s, scans=True) == pytest.approx(expected, abs=1e-9)


def test_the_scan_offset_against_the_laser_is_taken_off_not_flagged() -> None:
    """A laser reading 5 cm longer than the scan predicts from the start (the profile's
    reference pose off): estimated over the window and taken off, not flagged. At zero
    closing speed the offset is the mean innovation, and the heel offset and the reference's
    shift follow from the deck slope in closed form; the observer follows the laser."""
    offset = np.full(400, 0.05)
    mon = GapDriftMonitor(MPCConfig(), _Reference())
    flagged = _run(offset, closing_m_s=0.0, scans=True, observer_follows=True, monitor=mon)
    assert math.isnan(flagged)
    assert mon.scan_calibrated
    heel = 0.05 * DECK_SLOPE_M_RAD / (DECK_SLOPE_M_RAD**2 + SCAN_OFFSET_LEVER_M**2)
    assert mon.scan_heel_offset_rad == pytest.approx(heel, rel=1e-12)
    assert mon.reference.x[0] == pytest.approx(-heel, rel=1e-12)
    assert mon.scan_offset_m == pytest.approx(0.05 - DECK_SLOPE_M_RAD * heel, rel=1e-12)


def test_a_drift_after_the_offset_window_is_flagged_on_the_change() -> None:
    """The same offset and a drift of 5 mm/s from 3 s, closing at 1 m/s: flagged when the
    average of the change leaves the band (the oracle on the drift alone); the offset alone is
    not."""
    t = np.arange(400) * DT_S
    offset = np.full(t.size, 0.05)
    drift = np.where(t > 3.0, 0.005 * (t - 3.0), 0.0)
    expected = _oracle_flag_time(drift, 1.0)
    assert math.isfinite(expected)
    assert _run(offset + drift, closing_m_s=1.0, scans=True) == pytest.approx(expected, abs=1e-9)
    assert math.isnan(_run(offset, closing_m_s=1.0, scans=True))


def test_a_laser_reading_short_is_kept() -> None:
    """The scan's comparison is one-sided (closing at 1 m/s: the two estimates' comparison,
    two-sided, does not run)."""
    t = np.arange(400) * DT_S
    assert math.isnan(_run(-0.02 * t, closing_m_s=1.0, scans=True))
    assert math.isfinite(_run(0.02 * t, closing_m_s=1.0, scans=True))


def test_noise_and_spikes_inside_the_band_are_not_flagged() -> None:
    rng = np.random.default_rng(3)
    bias = rng.normal(0.0, MPCConfig().estimator.gap_noise_m, 2000)
    bias[::97] = 2.0  # spikes: the observer's gate, not drift
    assert math.isnan(_run(bias, closing_m_s=0.0, scans=True))


def test_without_scans_a_fast_descent_is_not_compared() -> None:
    """The inclinometer's comparison of the two estimates runs only under the closing-speed
    gate (0.3 m/s); the scan's comparison of the raw reading runs at any speed."""
    t = np.arange(400) * DT_S
    bias = 0.02 * t
    assert math.isnan(
        _run(bias, closing_m_s=1.0, scans=False, observer_follows=True, inclinometer=True)
    )
    assert math.isfinite(_run(bias, closing_m_s=1.0, scans=True))
    assert math.isfinite(
        _run(bias, closing_m_s=0.2, scans=False, observer_follows=True, inclinometer=True)
    )


def test_a_reference_without_a_deck_reading_of_its_own_is_not_compared() -> None:
    """Neither scans nor an inclinometer reaching the reference (a scanner flagged or lost,
    no inclinometer): it runs on the encoder and the roll model alone, and a slow closing
    laser 40 cm off it is not flagged; with a heel reading the same run is."""
    t = np.arange(400) * DT_S
    bias = 0.02 * t
    assert math.isnan(_run(bias, closing_m_s=0.2, scans=False, observer_follows=True))
    assert math.isfinite(
        _run(bias, closing_m_s=0.2, scans=False, observer_follows=True, inclinometer=True)
    )


@pytest.mark.parametrize("scenario", ["paper", "swell"])
def test_a_drifting_laser_is_flagged_before_contact_with_the_scanner(scenario: str) -> None:
    from benchmarks.faults import _doc, apply_patch
    from sim.closed_loop import make_controller, run
    from sim.scenario import scenario_from_dict

    patch = {"faults": {"gap_bias_start_s": 5.0, "gap_bias_rate_m_s": 0.005}}
    doc = apply_patch(_doc(scenario), patch)
    doc.setdefault("deck_scanner", {})["enabled"] = True
    sc = scenario_from_dict(doc, name=scenario)
    res = run(sc, make_controller("mpc", sc), stop_after_contact_s=0.5)
    m = res.metrics
    flagged = (res.ticks["flags"].astype(np.int64) & int(StepFlag.GAP_DRIFT)) != 0
    assert flagged.any()
    assert res.ticks["t_s"][np.argmax(flagged)] < m.landing_time_s
    assert not m.early_contact
    assert abs(m.touchdown_rel_velocity_m_s) < 0.04


@pytest.mark.parametrize("index", [5, 8])
def test_no_false_alarm_fault_free_on_the_wide_case_set(index: int) -> None:
    """Fault-free runs of the wide Monte-Carlo (`benchmarks.landing`, seed 0) with the scanner
    fitted: the laser is never flagged drifting and the scans are fused throughout.

    Case 8 (B-354, laser latency 39 ms, closing at 0.7 m/s when the first scan is fused):
    the laser-free reference must start at that tick's encoder reading, not a tick's descent
    below it. Case 5 (the stiff ship): about half the returns fall on the stacks' sides, which
    must not count against a fit's inliers."""
    from benchmarks.landing import (
        build_case_scenario,
        case_duration_s,
        run_controller_config,
        sample_cases,
    )
    from controller.status import F_SCAN_ABSENT
    from sim.closed_loop import make_controller, run

    case = sample_cases(index + 1, 0, "wide")[index]
    sc = build_case_scenario(
        case,
        duration_s=case_duration_s(case),
        controller=run_controller_config(case, "mpc_scan", None, None),
        deck_scanner=True,
    )
    ctrl = make_controller("mpc", sc)
    res = run(sc, ctrl, stop_after_contact_s=0.5)
    flags = res.ticks["flags"].astype(np.int64)
    assert not np.any(flags & int(StepFlag.GAP_DRIFT))
    assert not np.any(flags & F_SCAN_ABSENT)
    assert ctrl.observer.scan.profile is not None
    assert not res.metrics.early_contact
