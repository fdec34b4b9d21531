"""The compiled kernels (`controller.kernels`) against numpy references of the same functions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.kernels import condensed_vectors, plan_outputs


def condensed_vectors_reference(x0, GT, g0, i_hi, i_ub0, i_lb0, ub_first, lb_first):
    """numpy: ``x0 @ GT + g0`` with the first input's bounds narrowed to the jerk window."""
    v = x0 @ GT + g0
    v[i_ub0] = min(v[i_hi], ub_first)
    v[i_lb0] = max(v[i_hi + 1], lb_first)
    return v


def plan_outputs_reference(x0, YxT, Yu, du):
    """numpy: the outputs and the first contact (k >= 1, gap <= 0), interpolated from k - 1."""
    y = x0 @ YxT + Yu @ du
    n1 = y.shape[0] // 3
    gap = y[:n1]
    hits = np.flatnonzero(gap <= 0.0)
    if hits.size == 0 or hits[0] == 0:
        return y, math.nan, math.nan
    k = int(hits[0])
    w = gap[k - 1] / (gap[k - 1] - gap[k]) if gap[k - 1] > gap[k] else 1.0
    v = y[n1 + k - 1] + w * (y[n1 + k] - y[n1 + k - 1])
    return y, k - 1 + w, v


@pytest.mark.parametrize("seed", range(5))
def test_condensed_vectors_is_the_affine_map_with_the_jerk_window(seed: int) -> None:
    rng = np.random.default_rng(seed)
    nv = 40
    x0, GT, g0 = rng.normal(size=7), rng.normal(size=(7, nv)), rng.normal(size=nv)
    i_hi, i_ub0, i_lb0 = nv - 2, 3, 20
    ub_first, lb_first = rng.normal(size=2)
    v = np.full(nv, np.nan)
    condensed_vectors(x0, GT, g0, v, i_hi, i_ub0, i_lb0, ub_first, lb_first)
    ref = condensed_vectors_reference(x0, GT, g0, i_hi, i_ub0, i_lb0, ub_first, lb_first)
    np.testing.assert_allclose(v, ref, rtol=1e-14, atol=1e-14)
    assert v[i_ub0] <= ub_first and v[i_lb0] >= lb_first


@pytest.mark.parametrize("seed", range(5))
def test_plan_outputs_and_the_contact_match_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    N = 12
    n1 = N + 1
    x0, YxT, Yu, du = (
        rng.normal(size=7), rng.normal(size=(7, 3 * n1)), rng.normal(size=(3 * n1, N)),
        rng.normal(size=N),
    )  # fmt: skip
    y = np.empty(3 * n1)
    k, v = plan_outputs(x0, YxT, np.ascontiguousarray(Yu.T), du, y)
    y_ref, k_ref, v_ref = plan_outputs_reference(x0, YxT, Yu, du)
    np.testing.assert_allclose(y, y_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose([k, v], [k_ref, v_ref], rtol=1e-12, atol=1e-12)


def _descent(gaps_m: list[float]) -> tuple[np.ndarray, ...]:
    """``x0``, ``Yx.T``, ``Yu.T`` and ``du`` whose outputs are ``gaps_m`` (gap), ``-1 - k``
    (relative velocity) and zeros."""
    n1 = len(gaps_m)
    YxT = np.zeros((7, 3 * n1))
    YxT[0, :n1] = gaps_m
    YxT[0, n1 : 2 * n1] = -1.0 - np.arange(n1)
    x0 = np.zeros(7)
    x0[0] = 1.0
    return x0, YxT, np.zeros((n1 - 1, 3 * n1)), np.zeros(n1 - 1)


def test_plan_outputs_interpolates_the_first_contact() -> None:
    # gap 3, 2, 1, -1, -2: contact half way between k = 2 and 3, where v_rel = -3.5
    x0, YxT, Yu, du = _descent([3.0, 2.0, 1.0, -1.0, -2.0])
    k, v = plan_outputs(x0, YxT, Yu, du, np.empty(YxT.shape[1]))
    assert (k, v) == (2.5, -3.5)


@pytest.mark.parametrize("gaps", [[1.0, 0.5, 0.2, 0.1], [0.0, 1.0, -1.0, 2.0]])
def test_plan_outputs_without_a_contact_is_nan(gaps: list[float]) -> None:
    # no gap at or below zero, or one at k = 0 only counting (not a contact of the plan)
    x0, YxT, Yu, du = _descent(gaps)
    k, v = plan_outputs(x0, YxT, Yu, du, np.empty(YxT.shape[1]))
    assert math.isnan(k) and math.isnan(v)


@pytest.mark.parametrize("free_from", [None, 7])
def test_daqp_backend_vectors_are_the_qps_reference_vectors(oscillator, free_from) -> None:
    """`DAQPBackend`'s vectors (the kernel) against `LandingQP.condensed_vectors` (numpy)."""
    from controller.config import MPCConfig
    from controller.qp_daqp import DAQPBackend

    cfg = MPCConfig.from_dict({"dt_s": 0.1, "horizon_steps": 20})
    qp = oscillator.qp(cfg)
    be = DAQPBackend(qp, cfg)
    rng = np.random.default_rng(7)
    ng = qp.Ag.shape[0]
    for _ in range(5):
        x0 = np.array([0.01, -0.002, 0.001, 1.0, -0.5, -0.5, 0.01]) * rng.uniform(0.5, 2.0, 7)
        f, lb, ub = np.zeros(qp.nc), np.zeros(qp.nc), np.zeros(qp.nc)
        lg, ug = np.zeros(ng), np.zeros(ng)
        qp.condensed_vectors(x0, f, lb, ub, lg, ug, free_from=free_from)
        be._fill(x0, free_from)
        np.testing.assert_allclose(be._f, f, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(be._bu, np.concatenate([ub, ug]), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(be._bl, np.concatenate([lb, lg]), rtol=1e-13, atol=1e-12)
