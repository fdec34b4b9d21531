"""The transfer trade-off curves against the closed forms of the linear undamped roll."""

from __future__ import annotations

import math

import pytest

from benchmarks.transfer_shaping import (
    linear_caused_fraction,
    robustness_table,
    tradeoff_curves,
)


def _curve(curves, strategy, e):
    return next(c for c in curves if c["strategy"] == strategy and c["period_error"] == e)


@pytest.mark.parametrize("e", [-0.1, 0.0, 0.1])
def test_tradeoff_curves_match_the_closed_forms(e: float) -> None:
    curves = tradeoff_curves()
    r = 1.0 + e  # model period over true period
    zv, zvd = _curve(curves, "zv", e), _curve(curves, "zvd", e)
    assert zv["duration_periods"] == [pytest.approx(0.5 * r)]
    assert zv["caused_fraction"][0] == pytest.approx(abs(math.cos(0.5 * math.pi * r)), abs=1e-12)
    assert zvd["caused_fraction"][0] == pytest.approx(math.cos(0.5 * math.pi * r) ** 2, abs=1e-12)
    assert _curve(curves, "instant", e)["caused_fraction"] == [pytest.approx(1.0)]
    ramp = _curve(curves, "ramp", e)
    for d, f in zip(ramp["duration_periods"], ramp["caused_fraction"], strict=True):
        x = math.pi * d  # a ramp of duration d true periods: |sin x / x|
        assert f == pytest.approx(abs(math.sin(x) / x) if x > 0 else 1.0, abs=1e-12)
    two = _curve(curves, "auto", e)
    for f_budget, d, f in zip(
        two["budget"], two["duration_periods"], two["caused_fraction"], strict=True
    ):
        if 0.0 < f_budget < 1.0:  # t = (T_m / pi) acos(f), caused |cos(pi t / T)|
            assert d == pytest.approx(r * math.acos(f_budget) / math.pi, rel=1e-9)
            assert f == pytest.approx(abs(math.cos(math.pi * d)), abs=1e-9)
            if e == 0.0:
                assert f == pytest.approx(f_budget, abs=1e-9)
    fast = _curve(curves, "min_time", e)
    for f_budget, d, f in zip(
        fast["budget"], fast["duration_periods"], fast["caused_fraction"], strict=True
    ):
        if f_budget < 1.0:  # bang-bang: t2 = (T_m / pi) acos((1 + f)/2), switch at t2/2;
            # caused |1 - exp(i pi d) + exp(2 i pi d)| = |2 cos(pi d) - 1|, d = t2 / T
            assert d == pytest.approx(r * math.acos(0.5 * (1.0 + f_budget)) / math.pi, rel=1e-9)
            assert f == pytest.approx(abs(2.0 * math.cos(math.pi * d) - 1.0), abs=1e-9)
            if e == 0.0:
                assert f == pytest.approx(f_budget, abs=1e-9)
    bang = _curve(curves, "bangbang", e)
    assert bang["duration_periods"] == [pytest.approx(r / 3.0)]


def test_robustness_table_against_the_closed_forms() -> None:
    rows = {row["profile"]: row for row in robustness_table(errors=(-0.1, 0.0, 0.1))}
    for e, zv, bang in zip(
        (-0.1, 0.0, 0.1),
        rows["ZV"]["caused_fraction"],
        rows["bang-bang, f = 0"]["caused_fraction"],
        strict=True,
    ):
        x = math.pi * (1.0 + e)  # pi * T_model / T_true
        assert zv == pytest.approx(abs(math.cos(0.5 * x)), abs=1e-12)
        assert bang == pytest.approx(abs(2.0 * math.cos(x / 3.0) - 1.0), abs=1e-12)
    assert rows["bang-bang, f = 0"]["duration_periods"] == pytest.approx(1.0 / 3.0)
    assert rows["bang-bang, f = 0.25"]["duration_periods"] == pytest.approx(
        math.acos(0.625) / math.pi
    )


def test_linear_caused_fraction_of_two_half_steps() -> None:
    # |1/2 + 1/2 exp(i w t)| = |cos(pi t / T)|
    for t in (0.0, 0.1, 0.25, 0.5, 0.8):
        steps = ((0.0, 0.5), (t, 0.5))
        assert linear_caused_fraction(steps, 1.0) == pytest.approx(abs(math.cos(math.pi * t)))
