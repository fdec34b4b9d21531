"""The deck scan in the measurement, the observer and the closed loop (`controller.observer`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.estimator import KalmanFilter
from controller.interface import Measurement, StepFlag
from controller.measurement import MeasurementCheck


@pytest.fixture(scope="module")
def check() -> MeasurementCheck:
    from controller.config import MPCConfig

    return MeasurementCheck(MPCConfig())


def _m(**kw: object) -> Measurement:
    base = dict(time_s=1.0, gap_m=5.0, hoist_position_m=10.0, hoist_speed_m_s=0.0)
    base.update(kw)
    return Measurement(**base)  # type: ignore[arg-type]


def test_no_scan_checks_as_none_without_a_flag(check: MeasurementCheck) -> None:
    c = check.check(_m(), rope_force_scale_n=1e6)
    assert c.scan_y_m is None and c.scan_z_m is None and math.isnan(c.scan_time_s)
    assert c.flags == 0


def test_non_finite_points_are_dropped_unflagged(check: MeasurementCheck) -> None:
    c = check.check(
        _m(scan_y_m=(1.0, math.inf, 3.0), scan_z_m=[1.0, 2.0, math.nan], scan_time_s=0.96),
        rope_force_scale_n=1e6,
    )
    assert c.flags == 0
    assert c.scan_y_m is not None and c.scan_z_m is not None
    assert c.scan_y_m[0] == 1.0 and np.isnan(c.scan_y_m[1:]).all()
    assert not c.scan_y_m.flags.writeable


@pytest.mark.parametrize(
    "kw",
    [
        dict(scan_y_m=(1.0, 2.0), scan_z_m=(1.0,), scan_time_s=0.96),  # lengths differ
        dict(scan_y_m=((1.0, 2.0),), scan_z_m=((1.0, 2.0),), scan_time_s=0.96),  # 2-D
        dict(scan_y_m=("a", "b"), scan_z_m=(1.0, 2.0), scan_time_s=0.96),  # not numbers
        dict(scan_y_m=[[1.0], [1.0, 2.0]], scan_z_m=(1.0, 2.0), scan_time_s=0.96),  # ragged
        dict(scan_y_m=(1.0,), scan_z_m=None, scan_time_s=0.96),  # one of the two
        dict(scan_y_m=(1.0,), scan_z_m=(1.0,), scan_time_s=1.5),  # from the future
        dict(scan_y_m=(1.0,), scan_z_m=(1.0,), scan_time_s=-0.5),  # older than 1 s
        dict(scan_y_m=(1.0,), scan_z_m=(1.0,)),  # no time stamp
        dict(scan_y_m=np.zeros(1001), scan_z_m=np.zeros(1001), scan_time_s=0.96),  # too many
    ],
)
def test_a_malformed_scan_is_ignored_with_a_flag(check: MeasurementCheck, kw: dict) -> None:
    c = check.check(_m(**kw), rope_force_scale_n=1e6)
    assert c.scan_y_m is None and c.scan_z_m is None
    assert c.flags == int(StepFlag.BAD_SCAN)


def test_update_scan_is_the_kalman_update_of_its_row(lin) -> None:  # noqa: ANN001
    """Against the textbook update with the explicit row ``[g, -g L, 0, 0, 0]``."""
    from controller.config import EstimatorParams
    from controller.prediction import build_prediction_model

    kf = KalmanFilter(build_prediction_model(lin.model().before, 0.1, 0.3), EstimatorParams())
    kf.initialize(10.0, -0.5)
    kf.predict(-0.5, 0.0, 3)
    x0, P0 = kf.x.copy(), kf.P
    g, age, off, var, value = 2.0, 0.04, 0.01, 1e-6, 0.013
    h = np.array([g, -g * age, 0.0, 0.0, 0.0])
    S = h @ P0 @ h + var
    K = P0 @ h / S
    assert kf.update_scan(value, (g, -g * age), off, var, 0) == 0
    np.testing.assert_allclose(kf.x, x0 + K * (value - off - h @ x0), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(kf.P, P0 - np.outer(K, h @ P0), rtol=1e-10, atol=1e-18)


def _scan_filters(lin, kind: str) -> tuple:  # noqa: ANN001
    """Two filters of ``kind`` in the same state after a few predictions."""
    import dataclasses

    from controller.config import EstimatorParams
    from controller.estimator import WaveKalmanFilter
    from controller.prediction import build_prediction_model

    model = build_prediction_model(lin.model().before, 0.1, 0.3)
    out = []
    for _ in range(2):
        if kind == "plain":
            f = KalmanFilter(model, EstimatorParams())
        else:
            f = WaveKalmanFilter(model, dataclasses.replace(EstimatorParams(), wave_period_s=9.0))
        f.initialize(10.0, -0.5)
        f.predict(-0.5, 0.0, 3)
        out.append(f)
    return tuple(out)


def _scan_pair(heel_rad: float, deck_m: float) -> tuple:
    from controller.observer import ScanReading

    return (
        ScanReading(heel_rad, (1.0, -0.04), 0.001, 2e-7, 0),
        ScanReading(deck_m, (-2.2, 0.088), -0.0005, 4.7e-6, 1),
    )


@pytest.mark.parametrize("kind", ["plain", "wave"])
def test_update_scans_is_update_scan_of_each_reading_to_the_bit(lin, kind) -> None:  # noqa: ANN001
    """Against the scalar `update_scan` in turn: accepted, rejected (a reading 1 rad off) and,
    after ``max_rejected_steps`` rejections, accepted with the covariance reset; the outcomes
    ``o0 + 4 o1``."""
    fast, ref = _scan_filters(lin, kind)
    steps = [_scan_pair(0.002, 0.004), _scan_pair(0.002, 1.0)] + [_scan_pair(1.0, 0.004)] * 12
    outcomes = set()
    for readings in steps:
        expected = sum(ref.update_scan(*r) << (2 * k) for k, r in enumerate(readings))
        got = fast.update_scans(readings)
        assert got == expected
        outcomes.add(got)
        np.testing.assert_array_equal(fast.x, ref.x)
        np.testing.assert_array_equal(fast.P, ref.P)
    assert outcomes >= {0, 4, 1}  # accepted, the deck rejected, the heel rejected
    assert any(o & 3 == 2 for o in outcomes)  # the heel accepted with the reset
    assert fast.update_scans(()) == 0 and fast.update_scans(steps[0][:1]) == ref.update_scan(
        *steps[0][0]
    )
    np.testing.assert_array_equal(fast.x, ref.x)


@pytest.mark.parametrize("kind", ["plain", "wave"])
def test_filter_step_scans_is_filter_step_then_update_scans_to_the_bit(lin, kind) -> None:  # noqa: ANN001
    """Against the two calls: encoder samples (the one-call path), with sub-steps, with a gap
    and an inclinometer reading (the two calls, the steady path possible), a rejected scan."""
    fast, ref = _scan_filters(lin, kind)
    nan = math.nan
    samples = [(nan, nan, 0)] * 30 + [(nan, nan, 3)] + [(7.0, nan, 0)] * 40 + [(nan, 0.02, 0)]
    for k, (gap, heel, substeps) in enumerate(samples):
        scans = _scan_pair(0.002 + 1e-4 * k, 1.0 if k == 12 else 0.004)
        args = (-0.5, 1.0e3, 1, gap, 10.0 - 0.05 * k, -0.5, heel, nan, 0.0, substeps)
        expected = ref.filter_step(*args)
        ref.update_scans(scans)
        assert fast.filter_step_scans(*args, scans) == expected
        np.testing.assert_array_equal(fast.x, ref.x)
        np.testing.assert_array_equal(fast.P, ref.P)
    assert fast.filter_step_scans(*args, ()) == ref.filter_step(*args)
    np.testing.assert_array_equal(fast.x, ref.x)


@pytest.mark.parametrize("kind", ["plain", "wave"])
def test_scan_z_scores_are_the_scan_innovations_normalised_to_the_bit(lin, kind) -> None:  # noqa: ANN001
    """Against ``nu / sqrt(S)`` from `scan_innovation` per gate (``nan`` where ``S <= 0``), the
    largest finite ``|z|``, and the filter unchanged."""
    f, _ = _scan_filters(lin, kind)
    x0, P0 = f.x.copy(), f.P.copy()
    for readings in (
        _scan_pair(0.002, 0.004),
        _scan_pair(-0.5, 3.0),
        (_scan_pair(0.0, 0.0)[0]._replace(variance=-1.0), _scan_pair(0.0, 0.3)[1]),
        (_scan_pair(0.0, 0.0)[1], _scan_pair(0.1, 0.0)[0]),  # gates in the other order
    ):
        z = [math.nan, math.nan]
        worst = 0.0
        for value, row, offset, variance, gate in readings:
            nu, S = f.scan_innovation(value, row, offset, variance)
            if S > 0.0:
                z[gate] = nu / math.sqrt(S)
                worst = max(worst, abs(z[gate]))
        z0, z1, w = f.scan_z_scores(readings)
        np.testing.assert_array_equal([z0, z1, w], [z[0], z[1], worst])
    assert math.isnan(f.scan_z_scores(readings[:1])[0])  # a single reading of gate 1
    np.testing.assert_array_equal(f.x, x0)
    np.testing.assert_array_equal(f.P, P0)


# ---------------------------------------------------------------------------- closed loop
def _flags(res: object) -> int:
    return int(np.bitwise_or.reduce(res.ticks["flags"].astype(np.int64)))  # type: ignore[attr-defined]


def _land(scenario: str, faults: dict | None = None, scanner: bool = True) -> tuple:
    from benchmarks.faults import _doc, apply_patch
    from sim.closed_loop import make_controller, run
    from sim.scenario import scenario_from_dict

    doc = apply_patch(_doc(scenario), {"faults": faults or {}} if faults else {})
    doc.setdefault("deck_scanner", {})["enabled"] = scanner
    sc = scenario_from_dict(doc, name=scenario)
    ctl = make_controller("mpc", sc)
    return run(sc, ctl, stop_after_contact_s=0.5), ctl


@pytest.mark.parametrize("scenario", ["paper", "swell"])
def test_a_scan_fed_landing_lands_softly_and_fuses_to_the_end(scenario: str) -> None:
    res, ctl = _land(scenario)
    m = res.metrics
    assert not m.early_contact
    assert abs(m.touchdown_rel_velocity_m_s) < 0.04
    scan = ctl.observer.scan
    assert scan.profile is not None
    # fused within the timeout of the first contact: no laser-only stretch before it
    assert scan.last_fused_s > m.landing_time_s - 0.5
    before = res.ticks["t_s"] < m.landing_time_s
    assert not (res.ticks["flags"][before].astype(np.int64) & int(StepFlag.SCAN_ABSENT)).any()


def test_laser_only_landing_never_sets_a_scan_flag() -> None:
    res, ctl = _land("paper", scanner=False)
    scan_bits = StepFlag.BAD_SCAN | StepFlag.SCAN_ABSENT | StepFlag.SCAN_FROZEN
    assert _flags(res) & int(scan_bits | StepFlag.SCAN_OUTLIER) == 0
    assert ctl.observer.scan.profile is None


@pytest.mark.parametrize(
    ("faults", "flag"),
    [
        (dict(scanner_lost_start_s=8.0, scanner_lost_duration_s=3.0), StepFlag.SCAN_ABSENT),
        (dict(scanner_freeze_start_s=8.0, scanner_freeze_duration_s=3.0), StepFlag.SCAN_FROZEN),
    ],
    ids=["lost", "frozen"],
)
def test_a_scanner_fault_degrades_to_laser_only_with_a_flag(faults: dict, flag: StepFlag) -> None:
    res, _ = _land("paper", faults)
    m = res.metrics
    assert _flags(res) & int(flag)
    assert _flags(res) & int(StepFlag.SCAN_ABSENT)
    assert not m.early_contact
    assert abs(m.touchdown_rel_velocity_m_s) < 0.04
    # laser-only while the fault lasts (8..11 s), fused again after it
    t = res.ticks["t_s"]
    absent = (res.ticks["flags"].astype(np.int64) & int(StepFlag.SCAN_ABSENT)) != 0
    assert absent[(t > 9.0) & (t < 11.0)].all()
    assert not absent[(t > 12.0) & (t < m.landing_time_s)].any()
