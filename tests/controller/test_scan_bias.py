"""A deck scanner that steps away from the laser and the encoder (`ScanBiasMonitor`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller.config import EstimatorParams, MPCConfig
from controller.estimator import KalmanFilter, WaveKalmanFilter
from controller.interface import StepFlag
from controller.monitors import (
    SCAN_BIAS_AGREE_SIGMA,
    SCAN_BIAS_CLEAR_S,
    SCAN_BIAS_CONFIRM_S,
    SCAN_BIAS_MIN_SCANS,
    SCAN_BIAS_SIGMA,
    Request,
    ScanBiasMonitor,
)
from controller.observer import ScanReading

#: A scan's readings: its heel (gate 0) and its deck rise (gate 1).
_HEEL = ScanReading(0.0, (1.0, 0.0), 0.0, 1.0, 0)
_DECK = ScanReading(0.0, (1.0, 0.0), 0.0, 1.0, 1)


class _Filter:
    """A filter whose innovation of the reading under test is set by the test (variance 1:
    ``nu`` in sigmas); the other reading agrees."""

    def __init__(self) -> None:
        self.z = 0.0
        self.gate = 1

    def scan_innovation(
        self, value: float, row: tuple[float, float], offset: float, variance: float
    ) -> tuple[float, float]:
        return (self.z if value == self.gate else 0.1), 1.0

    def scan_z_scores(self, readings: tuple) -> tuple[float, float, float]:
        """``nu / sqrt(S)`` per gate and the largest ``|z|``, from `scan_innovation`."""
        z = [math.nan, math.nan]
        for value, row, offset, variance, gate in readings:
            nu, S = self.scan_innovation(value, row, offset, variance)
            z[gate] = nu / math.sqrt(S)
        return z[0], z[1], max(abs(z[0]), abs(z[1]))


def _run(
    z: np.ndarray,
    *,
    dt_s: float,
    laser_seen: np.ndarray | None = None,
    laser_rejected: np.ndarray | None = None,
    approaching: bool = True,
    gate: int = 1,
) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """Per scan (one per step ``dt_s``): flagged, fused; and the times a restart was asked.
    ``z[k]`` is the innovation of reading ``gate`` (0 heel, 1 deck) at scan k."""
    mon = ScanBiasMonitor(MPCConfig())
    filt = _Filter()
    filt.gate = gate
    readings = (_HEEL._replace(value=0.0), _DECK._replace(value=1.0))  # value: the gate
    n = z.size
    seen = np.ones(n, bool) if laser_seen is None else laser_seen
    rejected = np.zeros(n, bool) if laser_rejected is None else laser_rejected
    flagged, fused, restarts = np.zeros(n, bool), np.zeros(n, bool), []
    for k in range(n):
        filt.z = float(z[k])
        t = k * dt_s
        flags, fuse, request = mon.update(
            readings=readings,
            filt=filt,
            laser_seen=bool(seen[k]),
            laser_rejected=bool(rejected[k]),
            approaching=approaching,
            time_s=t,
        )
        flagged[k] = flags == int(StepFlag.SCAN_BIAS)
        assert flags in (0, int(StepFlag.SCAN_BIAS))
        fused[k] = fuse
        if request is not None:
            assert request is Request.RESTART_REFERENCE_FROM_OBSERVER
            restarts.append(t)
    return flagged, fused, restarts


def _step(n: int, k0: int, size: float) -> np.ndarray:
    return np.where(np.arange(n) >= k0, size, 0.3)


@pytest.mark.parametrize("gate", [0, 1], ids=["heel", "deck"])
@pytest.mark.parametrize("dt_s", [0.04, 0.05, 0.1])
@pytest.mark.parametrize("size", [-20.0, 8.0])
def test_a_step_in_the_scan_is_flagged_after_the_confirmation(
    dt_s: float, size: float, gate: int
) -> None:
    """Flagged at the first scan at least `SCAN_BIAS_CONFIRM_S` after the step and the
    `SCAN_BIAS_MIN_SCANS`-th disagreeing one (closed form), then never fused."""
    k0 = 40
    flagged, fused, restarts = _run(_step(200, k0, size), dt_s=dt_s, gate=gate)
    k_flag = k0 + max(math.ceil(SCAN_BIAS_CONFIRM_S / dt_s - 1e-9), SCAN_BIAS_MIN_SCANS - 1)
    assert np.flatnonzero(flagged)[0] == k_flag
    assert flagged[k_flag:].all() and not flagged[:k_flag].any()
    assert fused[:k_flag].all() and not fused[k_flag:].any()
    assert restarts == [pytest.approx(k_flag * dt_s)]


def test_steps_without_a_laser_reading_hold_the_run_but_do_not_count() -> None:
    dt_s, k0 = 0.05, 40
    seen = np.ones(200, bool)
    seen[k0 + 1 : k0 + 4] = False  # three dropouts right after the step
    flagged, _, _ = _run(_step(200, k0, 20.0), dt_s=dt_s, laser_seen=seen)
    # counted: k0, then k0+4, k0+5 (the third disagreeing scan with a laser reading)
    assert np.flatnonzero(flagged)[0] == k0 + 5


def test_a_rejected_laser_reading_ends_the_run() -> None:
    """When the laser too leaves the estimate, the scan is not blamed."""
    rejected = np.zeros(200, bool)
    rejected[40::2] = True
    flagged, fused, _ = _run(_step(200, 40, 20.0), dt_s=0.05, laser_rejected=rejected)
    assert not flagged.any() and fused.all()


def test_a_scan_inside_the_gate_or_outside_the_approach_is_not_flagged() -> None:
    n = 400
    ramp = np.minimum(np.arange(n) * 0.05, SCAN_BIAS_SIGMA - 1e-6)
    flagged, fused, _ = _run(ramp, dt_s=0.05)
    assert not flagged.any() and fused.all()
    flagged, fused, _ = _run(_step(n, 40, 20.0), dt_s=0.05, approaching=False)
    assert not flagged.any() and fused.all()


def test_an_innovation_that_grows_without_a_jump_is_not_flagged() -> None:
    """From 0 to 12 sigma in steps of 1 sigma a scan: the filter's model falling behind, not
    a scanner that stepped (the filter's own gate handles it)."""
    z = np.minimum(np.arange(300) * 1.0, 12.0)
    flagged, fused, _ = _run(z, dt_s=0.05)
    assert not flagged.any() and fused.all()


@pytest.mark.parametrize(("k_change", "value", "k_flag"), [(42, 0.5, 46), (42, -20.0, 45)])
def test_a_run_restarts_when_the_innovation_leaves_the_band_or_changes_sign(
    k_change: int, value: float, k_flag: int
) -> None:
    """Step to +20 sigma at scan 40 (would flag at 43). Back inside the band at 42: the run
    ends, and the jump back at 43 starts another (flag at 43 + 3). At -20 from 42 on: the
    jump starts another run at 42 on the other side (flag at 42 + 3)."""
    z = _step(200, 40, 20.0)
    if value < 0.0:
        z[k_change:] = value
    else:
        z[k_change] = value
    flagged, _, _ = _run(z, dt_s=0.05)
    assert np.flatnonzero(flagged)[0] == k_flag


def test_a_flagged_scan_is_fused_again_once_it_agrees_for_the_clear_time() -> None:
    dt_s, k0, k_back = 0.05, 40, 120
    z = _step(300, k0, 20.0)
    z[k_back:] = SCAN_BIAS_AGREE_SIGMA - 0.1
    z[k_back + 5] = SCAN_BIAS_AGREE_SIGMA + 0.1  # one scan out of the band restarts the clock
    flagged, fused, _ = _run(z, dt_s=dt_s)
    k_clear = k_back + 6 + round(SCAN_BIAS_CLEAR_S / dt_s)
    assert flagged[k_back:k_clear].all()
    assert fused[k_clear:].all() and not flagged[k_clear:].any()
    assert not fused[k_back:k_clear].any()


@pytest.mark.parametrize("kind", ["plain", "wave"])
def test_scan_innovation_is_the_update_s_innovation_and_leaves_the_filter(lin, kind) -> None:  # noqa: ANN001
    """``(nu, S)`` against the textbook ``nu = y - off - h x``, ``S = h P h' + R`` with the
    explicit row, and the state and covariance unchanged."""
    from controller.prediction import build_prediction_model

    model = build_prediction_model(lin.model().before, 0.1, 0.3)
    if kind == "plain":
        kf = KalmanFilter(model, EstimatorParams())
    else:
        kf = WaveKalmanFilter(model, dataclasses.replace(EstimatorParams(), wave_period_s=9.0))
    kf.initialize(10.0, -0.5)
    kf.predict(-0.5, 0.0, 3)
    x0, P0 = kf.x.copy(), kf.P.copy()
    g, age, off, var, value = 2.0, 0.04, 0.01, 1e-6, 0.013
    h = np.zeros(x0.size)
    h[0], h[1] = g, -g * age
    nu, S = kf.scan_innovation(value, (g, -g * age), off, var)
    assert nu == pytest.approx(value - off - h @ x0, rel=1e-12, abs=1e-15)
    assert S == pytest.approx(h @ P0 @ h + var, rel=1e-10)
    np.testing.assert_array_equal(kf.x, x0)
    np.testing.assert_array_equal(kf.P, P0)


# ---------------------------------------------------------------------------- closed loop
def _land(scenario: str, faults: dict, seed: int | None = None) -> tuple:
    from benchmarks.faults import _doc, apply_patch
    from sim.closed_loop import make_controller, run
    from sim.scenario import scenario_from_dict

    doc = apply_patch(_doc(scenario), {"faults": faults} if faults else {})
    doc.setdefault("deck_scanner", {})["enabled"] = True
    if seed is not None:
        doc.setdefault("sim", {})["seed"] = seed
    sc = scenario_from_dict(doc, name=scenario)
    return run(sc, make_controller("mpc", sc), stop_after_contact_s=0.5)


def _first(res: object, flag: StepFlag) -> float:
    ticks = res.ticks  # type: ignore[attr-defined]
    on = (ticks["flags"].astype(np.int64) & int(flag)) != 0
    return float(ticks["t_s"][np.argmax(on)]) if on.any() else math.nan


@pytest.mark.parametrize(
    "faults",
    [
        dict(scanner_bias_start_s=5.0, scanner_range_bias_m=0.05),
        dict(scanner_bias_start_s=5.0, scanner_tilt_bias_deg=0.2),
    ],
    ids=["range_5cm", "tilt_0.2deg"],
)
def test_a_biased_scanner_is_flagged_within_0_3_s_and_the_landing_is_laser_only(
    faults: dict,
) -> None:
    res = _land("paper", faults)
    m = res.metrics
    t_flag = _first(res, StepFlag.SCAN_BIAS)
    assert 5.0 < t_flag <= 5.3
    assert math.isnan(_first(res, StepFlag.GAP_DRIFT))  # the laser is not blamed
    ticks = res.ticks
    t = ticks["t_s"]
    on = (ticks["flags"].astype(np.int64) & int(StepFlag.SCAN_BIAS)) != 0
    assert on[(t >= t_flag) & (t < m.landing_time_s)].all()  # laser-only to the contact
    assert not m.early_contact
    assert abs(m.touchdown_rel_velocity_m_s) < 0.03


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("scenario", ["paper", "swell"])
def test_no_scan_bias_flag_without_a_fault(scenario: str, seed: int) -> None:
    res = _land(scenario, {}, seed=seed)
    assert math.isnan(_first(res, StepFlag.SCAN_BIAS))
    assert not res.metrics.early_contact
