"""Shaped load transfers (``landing.transfer_strategy``): the shapers against a linear damped
roll oscillator, the textbook sensitivity curve, the rope-force reference, closed-loop landings.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve, minimize

from controller.config import TRANSFER_STRATEGIES, LandingParams, MPCConfig
from controller.prediction import OperatingPoint, oscillator_roll_model
from controller.transfer import (
    INTEGRAL_HOLD_GAINS,
    LoadTransfer,
    budget_steps,
    min_time_steps,
    shaper_steps,
)
from ship_model.errors import ConfigError
from sim.closed_loop import make_controller, run
from sim.scenario import load_scenario

PERIOD_S = 10.0


def _residual_amplitude(
    steps: tuple[tuple[float, float], ...], *, period_s: float, damping_ratio: float
) -> float:
    """Free-oscillation amplitude about the final equilibrium after the last step, relative to
    that of a single unit step at the last step's time (Singer and Seering's convention), of
    ``x'' + 2 zeta w x' + w^2 x = w^2 u(t)`` (``u`` the steps' sum), integrated step by step
    with scipy."""
    w = 2.0 * math.pi / period_s
    wd = w * math.sqrt(1.0 - damping_ratio**2)

    def rhs(_t: float, y: np.ndarray, u: float) -> list[float]:
        return [y[1], w * w * (u - y[0]) - 2.0 * damping_ratio * w * y[1]]

    times = [t for t, _ in steps]
    t_end = times[-1] + 0.37 * period_s  # any time after the last step
    y = np.zeros(2)
    u = 0.0
    for i, (t0, amplitude) in enumerate(steps):
        u += amplitude
        t1 = times[i + 1] if i + 1 < len(steps) else t_end
        if t1 > t0:
            sol = solve_ivp(rhs, (t0, t1), y, args=(u,), rtol=1e-12, atol=1e-14, method="DOP853")
            y = sol.y[:, -1]
    e, de = y[0] - 1.0, y[1]
    shaped = math.hypot(e, (de + damping_ratio * w * e) / wd)
    single = math.exp(-damping_ratio * w * (t_end - times[-1])) / math.sqrt(1.0 - damping_ratio**2)
    return shaped / single


def _textbook_residual(
    steps: tuple[tuple[float, float], ...], *, period_s: float, damping_ratio: float
) -> float:
    """Singer and Seering's residual vibration ratio of an impulse sequence on a damped mode:
    ``V = exp(-zeta w t_n) sqrt(C^2 + S^2)``,
    ``C, S = sum A_i exp(zeta w t_i) (cos, sin)(wd t_i)``."""
    w = 2.0 * math.pi / period_s
    wd = w * math.sqrt(1.0 - damping_ratio**2)
    c = sum(a * math.exp(damping_ratio * w * t) * math.cos(wd * t) for t, a in steps)
    s = sum(a * math.exp(damping_ratio * w * t) * math.sin(wd * t) for t, a in steps)
    return math.exp(-damping_ratio * w * steps[-1][0]) * math.hypot(c, s)


@pytest.mark.parametrize("strategy", ["zv", "zvd"])
@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.2])
def test_shapers_leave_no_residual_roll_at_the_exact_period(strategy: str, zeta: float) -> None:
    steps = shaper_steps(strategy=strategy, period_s=PERIOD_S, damping_ratio=zeta)
    assert math.fsum(a for _, a in steps) == pytest.approx(1.0, abs=1e-15)
    assert _residual_amplitude(steps, period_s=PERIOD_S, damping_ratio=zeta) < 1e-9
    # an instant transfer leaves the full free oscillation
    one = shaper_steps(strategy="instant", period_s=PERIOD_S, damping_ratio=zeta)
    assert _residual_amplitude(one, period_s=PERIOD_S, damping_ratio=zeta) == pytest.approx(1.0)


@pytest.mark.parametrize("error", [-0.1, 0.1])
@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_period_error_residual_follows_the_sensitivity_curve(error: float, zeta: float) -> None:
    true_period_s = PERIOD_S * (1.0 + error)
    found = {}
    for strategy in ("zv", "zvd"):
        steps = shaper_steps(strategy=strategy, period_s=PERIOD_S, damping_ratio=zeta)
        found[strategy] = _residual_amplitude(steps, period_s=true_period_s, damping_ratio=zeta)
        expected = _textbook_residual(steps, period_s=true_period_s, damping_ratio=zeta)
        assert found[strategy] == pytest.approx(expected, rel=1e-7)
    if zeta == 0.0:  # the undamped curves: ZV |cos(pi/2 r)|, ZVD cos^2(pi/2 r), r = w/w_model
        r = PERIOD_S / true_period_s
        assert found["zv"] == pytest.approx(abs(math.cos(0.5 * math.pi * r)), rel=1e-7)
        assert found["zvd"] == pytest.approx(math.cos(0.5 * math.pi * r) ** 2, rel=1e-7)
    assert found["zvd"] < 0.035  # 10 % off: ZVD leaves about 2-3 % of an instant transfer's
    assert found["zvd"] < 0.25 * found["zv"]


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.2])
@pytest.mark.parametrize("fraction", [0.1, 0.25, 0.5, 0.9])
def test_budget_steps_cause_the_allowed_fraction_of_an_instant_transfers_roll(
    zeta: float, fraction: float
) -> None:
    # oracle: the scipy-integrated damped oscillator; the instant transfer's roll compared at
    # the same time as the two steps' (a unit step at 0, not at the last step's time)
    steps = budget_steps(period_s=PERIOD_S, damping_ratio=zeta, fraction=fraction)
    assert len(steps) == 2 and sum(a for _, a in steps) == pytest.approx(1.0, abs=1e-15)
    t_last = steps[-1][0]
    w = 2.0 * math.pi / PERIOD_S
    r = _residual_amplitude(steps, period_s=PERIOD_S, damping_ratio=zeta)
    assert r * math.exp(zeta * w * t_last) == pytest.approx(fraction, rel=1e-6)
    if zeta == 0.0:  # the closed form: |D| |cos(pi t/T)| = f D
        assert t_last == pytest.approx(PERIOD_S / math.pi * math.acos(fraction), rel=1e-12)
    # shorter than ZV, longer for a tighter budget
    zv = shaper_steps(strategy="zv", period_s=PERIOD_S, damping_ratio=zeta)
    assert t_last < zv[-1][0]
    tighter = budget_steps(period_s=PERIOD_S, damping_ratio=zeta, fraction=0.5 * fraction)
    assert tighter[-1][0] > t_last


def test_budget_steps_limits() -> None:
    assert budget_steps(period_s=PERIOD_S, damping_ratio=0.05, fraction=1.0) == ((0.0, 1.0),)
    assert budget_steps(period_s=PERIOD_S, damping_ratio=0.05, fraction=0.0) == shaper_steps(
        strategy="zv", period_s=PERIOD_S, damping_ratio=0.05
    )
    with pytest.raises(ValueError, match="fraction"):
        budget_steps(period_s=PERIOD_S, damping_ratio=0.05, fraction=1.5)


def _phasor_residual(x: np.ndarray, *, zeta: float, b: float) -> float:
    """``|1 - b exp(lambda t1) + b exp(lambda t2)|``, ``lambda = zeta w - i w_d``: the caused
    roll of the profile 1 / 1 - b / 1 over an instant transfer's (numpy, for scipy)."""
    w = 2.0 * math.pi / PERIOD_S
    lam = zeta * w - 1j * w * math.sqrt(1.0 - zeta**2)
    return float(abs(1.0 - b * np.exp(lam * x[0]) + b * np.exp(lam * x[1])))


def _scipy_min_time(*, zeta: float, fraction: float, b: float) -> np.ndarray:
    """The shortest ``(t1, t2)`` with the residual at most ``fraction``, independently: SLSQP
    on ``t2`` from a grid of starts (``fraction`` > 0), or the root of the complex residual
    from the undamped bang-bang's switch times (``fraction`` = 0)."""
    if fraction == 0.0:
        w = 2.0 * math.pi / PERIOD_S
        lam = zeta * w - 1j * w * math.sqrt(1.0 - zeta**2)

        def g(x: np.ndarray) -> list[float]:
            z = 1.0 - b * np.exp(lam * x[0]) + b * np.exp(lam * x[1])
            return [float(z.real), float(z.imag)]

        return np.asarray(fsolve(g, [PERIOD_S / 6.0, PERIOD_S / 3.0], xtol=1e-13))
    best: np.ndarray | None = None
    for t1 in np.linspace(0.05, 0.4, 4) * PERIOD_S:
        for t2 in np.linspace(0.1, 0.5, 4) * PERIOD_S:
            if t2 <= t1:
                continue
            res = minimize(
                lambda x: x[1],
                [t1, t2],
                method="SLSQP",
                constraints=[
                    {
                        "type": "ineq",
                        "fun": lambda x: fraction**2 - _phasor_residual(x, zeta=zeta, b=b) ** 2,
                    },
                    {"type": "ineq", "fun": lambda x: x[1] - x[0]},
                    {"type": "ineq", "fun": lambda x: x[0]},
                ],
                options={"ftol": 1e-13, "maxiter": 500},
            )
            ok = res.success and _phasor_residual(res.x, zeta=zeta, b=b) <= fraction + 1e-7
            if ok and (best is None or res.x[1] < best[1]):
                best = res.x
    assert best is not None
    return best


def test_bangbang_undamped_switches_at_a_sixth_of_the_period() -> None:
    steps = shaper_steps(strategy="bangbang", period_s=PERIOD_S, damping_ratio=0.0)
    assert steps == min_time_steps(period_s=PERIOD_S, damping_ratio=0.0, fraction=0.0)
    (t0, a0), (t1, a1), (t2, a2) = steps
    assert (t0, a0, a1, a2) == (0.0, 1.0, -1.0, 1.0)
    assert t1 == pytest.approx(PERIOD_S / 6.0, abs=1e-9)
    assert t2 - t1 == pytest.approx(PERIOD_S / 6.0, abs=1e-9)
    # oracle: the scipy-integrated oscillator comes to rest at the final equilibrium
    assert _residual_amplitude(steps, period_s=PERIOD_S, damping_ratio=0.0) < 1e-9


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.2])
@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.25, 0.5])
@pytest.mark.parametrize("low", [0.0, 0.05, 0.3])
def test_min_time_steps_against_an_independent_solve(
    zeta: float, fraction: float, low: float
) -> None:
    steps = min_time_steps(
        period_s=PERIOD_S, damping_ratio=zeta, fraction=fraction, low_fraction=low
    )
    b = 1.0 - low
    assert [a for _, a in steps] == [1.0, -b, b]
    t1, t2 = steps[1][0], steps[2][0]
    expected = _scipy_min_time(zeta=zeta, fraction=fraction, b=b)
    assert t1 == pytest.approx(expected[0], abs=1e-5 * PERIOD_S)
    assert t2 == pytest.approx(expected[1], abs=1e-6 * PERIOD_S)
    # the residual of the returned steps, integrated: the budget (0: none), the instant
    # transfer's roll compared at the same time (a unit step at 0)
    w = 2.0 * math.pi / PERIOD_S
    r = _residual_amplitude(steps, period_s=PERIOD_S, damping_ratio=zeta) * math.exp(zeta * w * t2)
    assert r == pytest.approx(fraction, abs=1e-8)
    if zeta == 0.0 and low == 0.0:  # the closed form: t1 = t2/2, cos(w t2/2) = (1 + f)/2
        assert t2 == pytest.approx(
            PERIOD_S / math.pi * math.acos(0.5 * (1.0 + fraction)), rel=1e-12
        )
        assert t1 == pytest.approx(0.5 * t2, rel=1e-12)
    # shorter than the two monotone steps with the same budget
    assert t2 < budget_steps(period_s=PERIOD_S, damping_ratio=zeta, fraction=fraction)[-1][0]


def test_min_time_steps_limits() -> None:
    assert min_time_steps(period_s=PERIOD_S, damping_ratio=0.05, fraction=1.0) == ((0.0, 1.0),)
    # a dip to 0.49 of the weight still cancels the first step's roll, in nearly ZV's time
    # (undamped: |1 - b e^(-i w t1) + b e^(-i w t2)| >= 1 - 2 b, zero only up to b = 1/2)
    steps = min_time_steps(period_s=PERIOD_S, damping_ratio=0.0, fraction=0.0, low_fraction=0.49)
    assert _residual_amplitude(steps, period_s=PERIOD_S, damping_ratio=0.0) < 1e-9
    assert 0.45 * PERIOD_S < steps[-1][0] < 0.5 * PERIOD_S
    for field, kwargs in (
        ("fraction", {"fraction": 1.5}),
        ("low_fraction", {"fraction": 0.2, "low_fraction": 0.5}),
        ("low_fraction", {"fraction": 0.2, "low_fraction": -0.1}),
        ("period_s", {"fraction": 0.2, "period_s": 0.0}),
        ("damping_ratio", {"fraction": 0.2, "damping_ratio": 1.0}),
    ):
        args: dict[str, float] = {"period_s": PERIOD_S, "damping_ratio": 0.05, **kwargs}
        with pytest.raises(ValueError, match=field):
            min_time_steps(**args)


def test_shaper_steps_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="strategy"):
        shaper_steps(strategy="ramp", period_s=PERIOD_S, damping_ratio=0.0)
    with pytest.raises(ValueError, match="period_s"):
        shaper_steps(strategy="zv", period_s=0.0, damping_ratio=0.0)
    with pytest.raises(ValueError, match="damping_ratio"):
        shaper_steps(strategy="zv", period_s=PERIOD_S, damping_ratio=1.0)


def test_transfer_strategy_config() -> None:
    assert LandingParams().transfer_strategy == "auto"
    assert set(TRANSFER_STRATEGIES) == {
        "timed",
        "instant",
        "ramp",
        "zv",
        "zvd",
        "bangbang",
        "auto",
        "min_time",
    }
    cfg = MPCConfig.from_dict({"landing": {"transfer_strategy": "zvd"}})
    assert cfg.landing.transfer_strategy == "zvd"
    with pytest.raises(ConfigError, match=r"landing\.transfer_strategy.*'zvd'"):
        LandingParams(transfer_strategy="zvdd")
    with pytest.raises(ConfigError, match=r"landing\.transfer_strategy"):
        MPCConfig.from_dict({"landing": {"transfer_strategy": 1}})


#: The force loop proportional only (no integral), for reading the reference back.
P_LOOP = {"force_integral_gain_1_s2": 0.0}


def _force_reference(transfer: LoadTransfer, time_s: float, *, force_gain_1_s: float) -> float:
    """The rope-force reference, read back from the speed command with the rope at zero force
    (deck still, no gap reading): ``v = k_F (F_ref - 0) / k_rope`` between steps, on a
    proportional loop (`P_LOOP`)."""
    k_rope = LandingParams().rope_stiffness_n_m
    v, _ = transfer.transfer_speed_m_s(
        time_s=time_s, rope_force_n=0.0, gap_m=math.nan, deck_speed_m_s=0.0
    )
    return v * k_rope / force_gain_1_s


@pytest.mark.parametrize("strategy", ["instant", "zv", "zvd"])
def test_force_reference_steps_down_on_the_model_period(strategy: str) -> None:
    zeta = 0.05
    cfg = MPCConfig.from_dict({"landing": {"transfer_strategy": strategy, **P_LOOP}})
    weight_n = 353e3
    transfer = LoadTransfer(cfg, weight_n, 0.0)
    before = OperatingPoint(
        roll=oscillator_roll_model(PERIOD_S, zeta, 1e10, 0.0),
        deck_height_m=0.0,
        deck_slope_m_rad=8.8,
    )
    after = OperatingPoint(
        roll=oscillator_roll_model(PERIOD_S, zeta, 1e10, -0.01),
        deck_height_m=0.0,
        deck_slope_m_rad=8.8,
    )
    f_hold = 0.9 * weight_n  # the rope already eased by 10 % at touchdown
    t0 = 3.0
    transfer.start(
        time_s=t0,
        rope_force_n=f_hold,
        hanging_force_n=weight_n,
        before=before,
        after=after,
        roll=(0.0, 0.0),
    )
    k = cfg.landing.force_gain_1_s
    steps = shaper_steps(strategy=strategy, period_s=PERIOD_S, damping_ratio=zeta)
    done = 0.0
    for i, (t_s, a) in enumerate(steps):
        done += a
        t_next = steps[i + 1][0] if i + 1 < len(steps) else t_s + 5.0
        for tau in np.linspace(t_s + 1e-6, t_next - 1e-6, 7):
            f_ref = _force_reference(transfer, t0 + tau, force_gain_1_s=k)
            # the steps shape the whole weight from the hanging force; the part the touchdown
            # already took off counts towards the first; the last asks for a slack rope
            slack = cfg.landing.transfer_slack_fraction * weight_n if i == len(steps) - 1 else 0.0
            expected = min(weight_n * (1.0 - done) - slack, f_hold)
            assert f_ref == pytest.approx(expected, abs=1e-6 * weight_n)
    assert transfer.ramp_end_s == pytest.approx(t0 + steps[-1][0])
    # monotone: never re-tension during the transfer
    refs = [
        _force_reference(transfer, t0 + tau, force_gain_1_s=k)
        for tau in np.linspace(0, steps[-1][0] + 1, 400)
    ]
    assert np.all(np.diff(refs) <= 1e-9 * weight_n)


def test_bangbang_force_reference_takes_weight_back_up_to_the_touchdown_force() -> None:
    zeta = 0.05
    # no least deck share beyond the touchdown's: the step back up goes to the touchdown's force
    cfg = MPCConfig.from_dict(
        {"landing": {"transfer_strategy": "bangbang", "transfer_deck_share_min": 0.0, **P_LOOP}}
    )
    lp = cfg.landing
    weight_n = 353e3
    transfer = LoadTransfer(cfg, weight_n, 0.0)
    ops = [
        OperatingPoint(
            roll=oscillator_roll_model(PERIOD_S, zeta, 1e10, heel),
            deck_height_m=0.0,
            deck_slope_m_rad=8.8,
        )
        for heel in (0.0, -0.01)
    ]
    f_hold = 0.9 * weight_n  # the touchdown left 10 % on the deck
    t0 = 3.0
    transfer.start(
        time_s=t0,
        rope_force_n=f_hold,
        hanging_force_n=weight_n,
        before=ops[0],
        after=ops[1],
        roll=(0.0, 0.0),
    )
    # the steps: the deck's share 1, then 0.1 (the touchdown's), then 1
    steps = min_time_steps(period_s=PERIOD_S, damping_ratio=zeta, fraction=0.0, low_fraction=0.1)
    (_, _), (t1, a1), (t2, a2) = steps
    assert (a1, a2) == (pytest.approx(-0.9), pytest.approx(0.9))
    k = lp.force_gain_1_s
    expected = [
        (0.0, t1, 0.0),  # the end force, no slack: a step back up follows
        (t1, t2, f_hold),  # the rope takes the weight back to the touchdown's force, no more
        (t2, t2 + 5.0, -lp.transfer_slack_fraction * weight_n),  # the last: a slack rope
    ]
    for start, end, f_expected in expected:
        for tau in np.linspace(start + 1e-6, end - 1e-6, 7):
            f_ref = _force_reference(transfer, t0 + tau, force_gain_1_s=k)
            assert f_ref == pytest.approx(f_expected, abs=1e-6 * weight_n)
    assert transfer.ramp_end_s == pytest.approx(t0 + t2)
    # with the rope at the end force after the first step, the release still waits for the last
    assert not transfer.ready_to_release(time_s=t0 + 0.5 * (t1 + t2), rope_force_n=0.0)
    assert not transfer.ready_to_release(time_s=t0 + t2 - 0.01, rope_force_n=0.0)
    assert transfer.ready_to_release(time_s=t0 + t2, rope_force_n=0.0)
    # going back up is hoisting relative to the (still) deck
    v, _ = transfer.transfer_speed_m_s(
        time_s=t0 + 0.5 * (t1 + t2), rope_force_n=0.2 * weight_n, gap_m=0.0, deck_speed_m_s=0.0
    )
    assert v == pytest.approx(k * (f_hold - 0.2 * weight_n) / lp.rope_stiffness_n_m, rel=1e-12)
    assert v > 0.0
    # a second transfer in the same landing (after a press-again) steps down monotonically: ZV
    transfer.start(
        time_s=t0,
        rope_force_n=f_hold,
        hanging_force_n=weight_n,
        before=ops[0],
        after=ops[1],
        roll=(0.0, 0.0),
    )
    zv = shaper_steps(strategy="zv", period_s=PERIOD_S, damping_ratio=zeta)
    assert transfer.ramp_end_s == pytest.approx(t0 + zv[-1][0])
    refs = [
        _force_reference(transfer, t0 + tau, force_gain_1_s=k)
        for tau in np.linspace(0, zv[-1][0] + 1, 200)
    ]
    assert np.all(np.diff(refs) <= 1e-9 * weight_n)


def test_bangbang_keeps_the_least_deck_share() -> None:
    # default transfer_deck_share_min: the rope takes back at most 1 - 0.4 of the weight
    cfg = MPCConfig.from_dict({"landing": {"transfer_strategy": "bangbang", **P_LOOP}})
    lp = cfg.landing
    weight_n, zeta = 353e3, 0.05
    transfer = LoadTransfer(cfg, weight_n, 0.0)
    ops = [
        OperatingPoint(
            roll=oscillator_roll_model(PERIOD_S, zeta, 1e10, heel),
            deck_height_m=0.0,
            deck_slope_m_rad=8.8,
        )
        for heel in (0.0, -0.01)
    ]
    transfer.start(
        time_s=0.0,
        rope_force_n=0.95 * weight_n,
        hanging_force_n=weight_n,
        before=ops[0],
        after=ops[1],
        roll=(0.0, 0.0),
    )
    low = lp.transfer_deck_share_min
    steps = min_time_steps(period_s=PERIOD_S, damping_ratio=zeta, fraction=0.0, low_fraction=low)
    t_mid = 0.5 * (steps[1][0] + steps[2][0])
    f_ref = _force_reference(transfer, t_mid, force_gain_1_s=lp.force_gain_1_s)
    assert f_ref == pytest.approx((1.0 - low) * weight_n, abs=1e-6 * weight_n)
    assert transfer.ramp_end_s == pytest.approx(steps[2][0])


@pytest.mark.parametrize("feedforward", [True, False])
def test_the_force_loop_feeds_the_deck_acceleration_forward(feedforward: bool) -> None:
    # oracle: the roll model's acceleration a21 e + a22 p + b2 dM (dM = -W_deck y, the known
    # moment of the weight on the deck), times the deck slope, times the lead (drive lag plus
    # half a control period), on top of the deck speed and the loop term
    cfg = MPCConfig.from_dict(
        {"landing": {"transfer_strategy": "instant", "deck_feedforward": feedforward}}
    )
    weight_n, zeta, y_m, c = 353e3, 0.05, 8.8, 8.9
    before = OperatingPoint(
        roll=oscillator_roll_model(PERIOD_S, zeta, 1e10, 0.0),
        deck_height_m=0.0,
        deck_slope_m_rad=c,
        moment_arm_m=y_m,
    )
    transfer = LoadTransfer(cfg, weight_n, 0.0)
    transfer.start(
        time_s=0.0,
        rope_force_n=weight_n,
        hanging_force_n=weight_n,
        before=before,
        after=before,
        roll=(0.0, 0.0),
    )
    e, p, on_deck, f, v_deck = 0.01, -0.004, 0.4 * weight_n, 0.3 * weight_n, -0.05
    v, _ = transfer.transfer_speed_m_s(
        time_s=1.0,
        rope_force_n=f,
        gap_m=math.nan,
        deck_speed_m_s=v_deck,
        roll=(e, p),
        weight_on_deck_n=on_deck,
    )
    A = np.asarray(before.roll.A, dtype=float)
    B = np.asarray(before.roll.B, dtype=float)
    accel = c * (A[1, 0] * e + A[1, 1] * p + B[1, 0] * (-on_deck * y_m))
    lead = cfg.hoist.drive_lag_s + 0.5 * cfg.dt_s if feedforward else 0.0
    lp = cfg.landing
    f_ref = -lp.transfer_slack_fraction * weight_n
    loop = lp.force_gain_1_s * (f_ref - f) / lp.rope_stiffness_n_m
    assert v == pytest.approx(v_deck + lead * accel + loop, rel=1e-12)
    assert abs(accel) * 0.1 > 1e-3  # the term is there to be tested (m/s over 0.1 s)
    # with a gap in view the hook never pays out faster than the deck (predicted) moves
    v_air, _ = transfer.transfer_speed_m_s(
        time_s=1.0,
        rope_force_n=f,
        gap_m=0.2,
        deck_speed_m_s=v_deck,
        roll=(e, p),
        weight_on_deck_n=on_deck,
    )
    assert v_air == pytest.approx(v_deck + lead * accel, rel=1e-12)


@pytest.fixture(scope="module")
def paper_calm_results() -> dict[str, object]:
    sc = load_scenario("paper")
    sc = dataclasses.replace(sc, roll=dataclasses.replace(sc.roll, initial_heel_rad=0.0))
    out = {}
    for strategy in TRANSFER_STRATEGIES:
        s = sc.replace(controller={"landing": {"transfer_strategy": strategy}})
        out[strategy] = run(
            s, make_controller("mpc", s), controller_name="mpc", stop_after_contact_s=40.0
        ).metrics
    return out


@pytest.mark.parametrize("strategy", TRANSFER_STRATEGIES)
def test_closed_loop_landing_transfers_and_releases(
    strategy: str, paper_calm_results: dict[str, object]
) -> None:
    m = paper_calm_results[strategy]
    assert m.landed and not m.early_contact and not m.dropped_load  # type: ignore[attr-defined]
    assert m.transferred and m.released  # type: ignore[attr-defined]
    assert m.rope_retension_s == 0.0  # type: ignore[attr-defined]
    w = 36000.0 * 9.80665  # the paper's box
    assert m.rope_force_after_release_max_n <= 0.1 * w  # type: ignore[attr-defined]


def test_closed_loop_instant_transfer_causes_the_heel_change(
    paper_calm_results: dict[str, object],
) -> None:
    # oracle (linear roll): a transfer of duration tau << T causes |D| sin(x)/x, x = pi tau/T
    # (here tau ~ 1.6 s of T = 16.9 s: sin(x)/x > 0.98); the window's maximum comes at most
    # a quarter period after the window opens, over which the plant's damping (zeta ~ 0.05
    # linear, plus quadratic) takes off at most 1 - exp(-0.1 * pi / 2) = 15 %
    m = paper_calm_results["instant"]
    assert 0.85 < m.caused_roll_fraction <= 1.02  # type: ignore[attr-defined]
    # calm ship: the residual roll is the caused roll
    assert m.free_roll_deg < 1e-3  # type: ignore[attr-defined]
    for strategy in ("zv", "zvd"):
        shaped = paper_calm_results[strategy].caused_roll_deg  # type: ignore[attr-defined]
        assert shaped < 0.2 * m.caused_roll_deg, strategy  # type: ignore[attr-defined]


def test_closed_loop_shaped_transfers_cause_less_roll_than_instant(
    paper_calm_results: dict[str, object],
) -> None:
    # calm ship: all the roll after the transfer is the transfer's own
    instant = paper_calm_results["instant"].residual_roll_deg  # type: ignore[attr-defined]
    for strategy in ("ramp", "zv", "zvd"):
        resid = paper_calm_results[strategy].residual_roll_deg  # type: ignore[attr-defined]
        assert resid < 0.3 * instant, strategy


def test_benchmark_scenario_sets_the_period_error_and_strategy() -> None:
    from benchmarks.transfer_shaping import scenario

    base = load_scenario("paper")
    sc = scenario("paper_calm", "zvd", 0.1, 0)
    # period ~ sqrt(inertia): the model's period is 10 % longer than the plant's
    assert math.sqrt(base.plant.inertia_factor / sc.plant.inertia_factor) == pytest.approx(1.1)
    assert sc.roll.initial_heel_rad == 0.0
    assert MPCConfig.from_dict(sc.controller).landing.transfer_strategy == "zvd"


def _taut_rope_loop(
    *, integral_gain_1_s2: float, speed_error_m_s: float, duration_s: float, gap_m: float = math.nan
) -> tuple[float, float, LoadTransfer]:
    """The force loop on a taut rope resting on a deck that rises at 0.02 m/s, whose estimated
    speed is ``speed_error_m_s`` off, the drum following its reference within the sample:
    ``F = F0 + k_rope (z_hook - z_deck)``. ZV steps on a 200 s period hold the first step's
    reference (half the weight, above the end force) for 100 s. Returns the final force
    error ``F_ref - F`` (N), the reference, and the transfer."""
    cfg = MPCConfig.from_dict(
        {"landing": {"transfer_strategy": "zv", "force_integral_gain_1_s2": integral_gain_1_s2}}
    )
    weight_n, dt = 353e3, cfg.dt_s
    op = OperatingPoint(
        roll=oscillator_roll_model(200.0, 0.0, 1e10, 0.0), deck_height_m=0.0, deck_slope_m_rad=0.0
    )
    transfer = LoadTransfer(cfg, weight_n, 0.0)
    transfer.start(
        time_s=0.0,
        rope_force_n=weight_n,
        hanging_force_n=weight_n,
        before=op,
        after=op,
        roll=(0, 0),
    )
    f_ref = weight_n * (1.0 - shaper_steps(strategy="zv", period_s=200.0, damping_ratio=0.0)[0][1])
    k_rope, v_deck = cfg.landing.rope_stiffness_n_m, 0.02
    f = weight_n
    for k in range(round(duration_s / dt)):
        v, _ = transfer.transfer_speed_m_s(
            time_s=k * dt, rope_force_n=f, gap_m=gap_m, deck_speed_m_s=v_deck + speed_error_m_s
        )
        f += k_rope * (v - v_deck) * dt
    return f_ref - f, f_ref, transfer


def test_the_force_loop_integral_takes_out_the_deck_speed_error() -> None:
    # oracle: a proportional loop settles where k_F e = -k_rope dv (the closed form of
    # dF/dt = k_rope dv + k_F e at rest); the integral drives the error to zero
    lp = LandingParams()
    dv = 0.002
    e_p, f_ref, _ = _taut_rope_loop(integral_gain_1_s2=0.0, speed_error_m_s=dv, duration_s=30.0)
    closed_form = -lp.rope_stiffness_n_m * dv / lp.force_gain_1_s
    assert e_p == pytest.approx(closed_form, rel=1e-6)
    assert abs(closed_form) > 0.02 * f_ref  # 10 kN: a force error worth taking out
    e_pi, _, _ = _taut_rope_loop(
        integral_gain_1_s2=lp.force_integral_gain_1_s2, speed_error_m_s=dv, duration_s=30.0
    )
    assert abs(e_pi) < 1e-3 * abs(closed_form)


def test_the_force_loop_integral_is_clamped_and_holds_in_the_air() -> None:
    lp = LandingParams()
    cap = lp.force_integral_max_m_s
    dv = cap + 0.003  # beyond what the integral may take out: the rest as a proportional error
    e, _, transfer = _taut_rope_loop(
        integral_gain_1_s2=lp.force_integral_gain_1_s2, speed_error_m_s=dv, duration_s=60.0
    )
    assert e == pytest.approx(-lp.rope_stiffness_n_m * (dv - cap) / lp.force_gain_1_s, rel=1e-6)
    # the laser sees a gap: the integral learns nothing
    _, _, in_air = _taut_rope_loop(
        integral_gain_1_s2=lp.force_integral_gain_1_s2,
        speed_error_m_s=dv,
        duration_s=5.0,
        gap_m=0.2,
    )
    assert in_air._integral_m_s == 0.0


def test_the_force_loop_integral_holds_after_a_step_and_above_the_touchdown_force() -> None:
    lp = LandingParams()
    weight_n, k_rope = 353e3, lp.rope_stiffness_n_m
    op = OperatingPoint(
        roll=oscillator_roll_model(PERIOD_S, 0.0, 1e10, 0.0),
        deck_height_m=0.0,
        deck_slope_m_rad=0.0,
    )
    hold_s = INTEGRAL_HOLD_GAINS / lp.force_gain_1_s

    def integral_after(strategy: str, touchdown_force_n: float, times_s: list[float]) -> float:
        cfg = MPCConfig.from_dict({"landing": {"transfer_strategy": strategy}})
        transfer = LoadTransfer(cfg, weight_n, 0.0)
        transfer.start(
            time_s=0.0,
            rope_force_n=touchdown_force_n,
            hanging_force_n=weight_n,
            before=op,
            after=op,
            roll=(0.0, 0.0),
        )
        for t in times_s:  # the rope held at the touchdown's force: a constant error
            transfer.transfer_speed_m_s(
                time_s=t, rope_force_n=touchdown_force_n, gap_m=math.nan, deck_speed_m_s=0.0
            )
        return transfer._integral_m_s

    dt = 0.05
    # ZV: the first step (half the weight) at 0; nothing is integrated within the hold
    during = [k * dt for k in range(round(0.9 * hold_s / dt))]
    assert integral_after("zv", weight_n, during) == 0.0
    after = [k * dt for k in range(round((hold_s + 1.0) / dt))]
    first_ref = weight_n * (
        1.0 - shaper_steps(strategy="zv", period_s=PERIOD_S, damping_ratio=0.0)[0][1]
    )
    n_after = sum(1 for t in after if t >= hold_s - 1e-9)  # each adds the interval before it
    expected = lp.force_integral_gain_1_s2 * (first_ref - weight_n) * dt * n_after / k_rope
    assert integral_after("zv", weight_n, after) == pytest.approx(expected, rel=1e-9)
    # the ramp starts at the hanging force, above a touchdown at 80 %: held while above it
    t_ramp = [k * dt for k in range(round(0.15 * PERIOD_S / dt))]  # reference above 0.85 W
    assert integral_after("ramp", 0.8 * weight_n, t_ramp) == 0.0
