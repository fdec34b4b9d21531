"""The approach envelope (concave, piecewise linear) and the post-contact relaxation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from controller.config import LandingParams, MPCConfig, SolverSettings
from controller.prediction import (
    HEIGHT,
    SPEED,
)
from controller.qp import (
    INF,
    LandingQP,
    QPLimits,
    QPStatus,
    envelope_pieces,
)
from controller.qp_daqp import DAQPBackend
from controller.qp_osqp import OSQPBackend
from ship_model.errors import ConfigError


def _envelope(v_t: float, k0: float, pieces, g: np.ndarray) -> np.ndarray:
    out = v_t + k0 * g
    for v, k in pieces:
        out = np.minimum(out, v + k * g)
    return out


@settings(max_examples=200, deadline=None)
@example(v_t=0.0625, k0=0.5000000000000001, a=1.5, v_max=3.0, n=1)  # a/k0 a rounding below v_max
@given(
    v_t=st.floats(0.005, 0.1),
    k0=st.floats(0.5, 8.0),
    a=st.floats(0.05, 1.5),
    v_max=st.floats(0.3, 3.0),
    n=st.integers(1, 8),
)
def test_envelope_chords_are_concave_continuous_and_within_the_deceleration(v_t, k0, a, v_max, n):
    pieces = envelope_pieces(v_t, k0, a, v_max, n)
    v1 = a / k0
    if not (v_t < v1 < v_max * (1.0 - 1e-2)):  # no chords, or chords spanning under 1 %
        assert pieces == ()
        return
    assert len(pieces) == n
    gains = [k0] + [k for _, k in pieces]
    assert all(g1 > g2 for g1, g2 in zip(gains, gains[1:], strict=False))  # concave
    # breakpoints: consecutive segments meet at closing speeds v1*r^j (geometric), the last
    # at v_max; riding any segment never asks for more than the deceleration a
    segs = [(v_t, k0), *pieces]
    r = (v_max / v1) ** (1.0 / n)
    for j in range(n):
        (va, ka), (vb, kb) = segs[j], segs[j + 1]
        g_meet = (vb - va) / (ka - kb)
        v_meet = va + ka * g_meet
        assert v_meet == pytest.approx(v1 * r**j, rel=1e-9)
        # the deceleration closing*kappa at the segment's top end (its largest) <= a
        assert v_meet * ka <= a * (1 + 1e-9)
    v_top = segs[-1][0] + segs[-1][1] * (
        (v1 * r**n - segs[-1][0]) / segs[-1][1]
    )  # the last chord's top
    assert v_top == pytest.approx(v_max, rel=1e-9)
    assert v_max * segs[-1][1] <= a * (1 + 1e-9)


def test_envelope_is_below_the_braking_curve_and_faster_than_one_line() -> None:
    """Chords of a concave curve lie under it; and the envelope closes faster than a single
    line that keeps within the same deceleration (gain a/v_max)."""
    v_t, k0, a, v_max = 0.02, 3.0, 0.42, 1.5
    pieces = envelope_pieces(v_t, k0, a, v_max, 6)
    g = np.linspace(0.0, 3.0, 301)
    env = _envelope(v_t, k0, pieces, g)
    assert np.all(env <= np.sqrt(v_t**2 + 2 * a * g) + 1e-12)

    # time to close from 2 m along the envelope (dg/dt = -env) against the line alone
    def time_to_close(fn, g0=2.0, dt=1e-4):
        t, x = 0.0, g0
        while x > 1e-3:
            x -= fn(x) * dt
            t += dt
        return t

    t_env = time_to_close(lambda x: min(v_max, float(_envelope(v_t, k0, pieces, np.array(x)))))
    t_line = time_to_close(lambda x: min(v_max, v_t + a / v_max * x))
    t_brake = math.sqrt(2 * 2.0 / a)  # rest-to-rest braking from the curve: lower bound
    assert t_brake * 0.9 < t_env < 0.6 * t_line
    assert envelope_pieces(v_t, k0, a, v_max, 0) == ()


def test_bad_envelope_settings_name_the_key() -> None:
    with pytest.raises(ConfigError, match=r"landing\.envelope_segments.*\[0, 8\]"):
        LandingParams(envelope_segments=9)
    with pytest.raises(ConfigError, match=r"landing\.envelope_deceleration_fraction"):
        LandingParams(envelope_deceleration_fraction=0.0)
    with pytest.raises(ConfigError, match=r"landing\.plan_contact_window_s"):
        LandingParams(plan_contact_window_s=-1.0)
    with pytest.raises(ConfigError, match=r"envelope_pieces\[0\]"):
        QPLimits(-1.0, 1.0, 0.1, 0.01, envelope_pieces=((math.nan, 1.0),))


def _qp(oscillator, N: int = 30) -> tuple[LandingQP, MPCConfig]:
    tight = SolverSettings(
        osqp_eps_abs=1e-9, osqp_eps_rel=1e-9, osqp_max_iter=100000, osqp_polishing=True
    )
    cfg = MPCConfig(dt_s=0.1, horizon_steps=N, solver=tight, deadline_s=0.1)
    return oscillator.qp(cfg), cfg


def test_every_envelope_segment_is_a_row_of_the_qp(oscillator) -> None:
    qp, cfg = _qp(oscillator)
    assert qp.n_env == 1 + cfg.landing.envelope_segments
    assert qp.m == (9 + cfg.landing.envelope_segments) * qp.N + 2
    x0 = np.array([0.0, 0.0, 0.0, 3.0, -1.4, -1.4, 0.0])
    res = DAQPBackend(qp, cfg).solve(x0)
    assert res.status is QPStatus.SOLVED
    X = qp.states_from_inputs(x0, res.du_m_s)
    closing = -X[:, SPEED]  # the deck is at rest (zero roll): v_rel is the hoist speed
    gap = X[:, HEIGHT]
    env = _envelope(qp.envelope[0][0], qp.envelope[0][1], qp.envelope[1:], gap)
    assert np.all(closing <= env + max(res.envelope_slack_m_s, 0.0) + 1e-7)


@pytest.mark.parametrize("free_from", [5, 12])
def test_relaxed_plan_passes_the_floor_at_capped_speed_and_matches_both_backends(
    free_from, oscillator
):
    """Past ``free_from`` the floor and the envelope give way to the contact cap: the plan
    goes below the floor (towards the target depth) closing at no more than v_touch, and the
    two backends still solve the same problem (the reference vectors of `sparse_vectors`)."""
    qp, cfg = _qp(oscillator)
    x0 = np.array([0.0, 0.0, 0.0, 0.15, -0.1, -0.1, 0.0])  # on the envelope's right side
    rd = DAQPBackend(qp, cfg).solve(x0, free_from)
    ro = OSQPBackend(qp, cfg, time_limit_s=30.0).solve(x0, free_from)
    assert rd.status is QPStatus.SOLVED and ro.status is QPStatus.SOLVED
    assert rd.envelope_slack_m_s < 1e-7 and rd.gap_slack_m < 1e-7
    np.testing.assert_allclose(ro.du_m_s, rd.du_m_s, atol=1e-5)
    X = qp.states_from_inputs(x0, rd.du_m_s)
    gap, closing = X[:, HEIGHT], -X[:, SPEED]
    v_t = cfg.landing.touchdown_speed_m_s
    assert np.all(closing[free_from:] <= v_t + 1e-6)  # the cap holds there
    env = _envelope(qp.envelope[0][0], qp.envelope[0][1], qp.envelope[1:], gap)
    assert np.all(closing[:free_from] <= env[:free_from] + 1e-6)
    assert np.all(gap[:free_from] >= qp.limits.gap_min_m - 1e-6)
    # unrelaxed, the same start stops at the floor; relaxed past its contact, it goes on
    # towards the target depth
    X0 = qp.states_from_inputs(x0, DAQPBackend(qp, cfg).solve(x0).du_m_s)
    assert X0[:, HEIGHT].min() >= qp.limits.gap_min_m - 1e-6
    k_contact = int(np.argmax(X0[:, HEIGHT] <= 0.0))
    if free_from > k_contact:
        assert gap[-1] < qp.limits.gap_min_m - 0.01
    # the reference vectors carry the same relaxation
    q, lo, hi = np.zeros(qp.n), np.zeros(qp.m), np.zeros(qp.m)
    qp.sparse_vectors(x0, q, lo, hi, free_from)
    assert np.all(lo[qp.r_gap + free_from : qp.r_gap + qp.N] == -INF)
    assert np.all(hi[qp.r_cap : qp.r_cap + free_from] == INF) and np.all(qp.u0[qp.r_cap :] >= INF)
    assert np.all(hi[qp.r_cap + free_from : qp.r_cap + qp.N] < 1.0)
