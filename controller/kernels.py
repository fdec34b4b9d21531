"""Compiled per-tick kernels: the planner's vector forming and its plan outputs.

Each kernel is a pure function on preallocated arrays, written as the loops it computes, and
compiled by numba (``@njit(cache=True)``, no object mode) with an explicit signature: the
compilation happens when this module is imported (from numba's on-disk cache after the first
process; controller/README.md §5 states the cost), never in a step. Each has a numpy
reference of the same function in ``tests/controller/test_kernels.py``.

The kernels replace chains of small numpy calls (about 1.5 µs each on a 7-vector) by one call;
the sums run in the order of the loops, which is not the BLAS kernels' order, so results can
differ from numpy's in the last bits (the replay's tolerance, tests/controller/test_replay.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["condensed_vectors", "plan_outputs"]


@njit(
    "void(float64[::1], float64[:, ::1], float64[::1], float64[::1], int64, int64, int64,"
    " float64, float64)",
    cache=True,
)
def condensed_vectors(
    x0: NDArray[np.float64],
    GT: NDArray[np.float64],  # noqa: N803 - the map's textbook name
    g0: NDArray[np.float64],
    v: NDArray[np.float64],
    i_hi: int,
    i_ub0: int,
    i_lb0: int,
    ub_first: float,
    lb_first: float,
) -> None:
    """The condensed QP's vectors ``v = x0 @ GT + g0``, the first input's bounds narrowed.

    Parameters
    ----------
    x0 : ndarray, shape (nx,)
        The QP's initial state.
    GT : ndarray, shape (nx, nv)
        The transposed affine map of the vectors (`controller.qp.LandingQP.condensed_gain`).
    g0 : ndarray, shape (nv,)
        Its constant part.
    v : ndarray, shape (nv,)
        Output: ``[f; bu; bl; du_prev + ddu; du_prev - ddu]``.
    i_hi, i_ub0, i_lb0 : int
        Indices of ``du_prev + ddu`` (``du_prev - ddu`` follows it) and of the first input's
        upper and lower bounds in ``v``.
    ub_first, lb_first : float
        The first input's own bounds (m/s): the jerk window ``du_prev +- ddu`` narrows them.
    """
    nx, nv = GT.shape
    for j in range(nv):
        v[j] = 0.0
    for i in range(nx):  # row by row of GT: the inner loop runs along contiguous memory
        for j in range(nv):
            v[j] += x0[i] * GT[i, j]
    for j in range(nv):
        v[j] += g0[j]
    v[i_ub0] = min(v[i_hi], ub_first)
    v[i_lb0] = max(v[i_hi + 1], lb_first)


@njit(
    "UniTuple(float64, 2)(float64[::1], float64[:, ::1], float64[:, ::1], float64[::1],"
    " float64[::1])",
    cache=True,
)
def plan_outputs(
    x0: NDArray[np.float64],
    YxT: NDArray[np.float64],  # noqa: N803 - the map's textbook name
    YuT: NDArray[np.float64],  # noqa: N803
    du: NDArray[np.float64],
    y: NDArray[np.float64],
) -> tuple[float, float]:
    """The plan's outputs ``y = x0 @ YxT + du @ YuT`` and its first contact.

    ``y`` holds three blocks of ``N + 1`` samples (k = 0..N): the gap, the relative velocity
    and the speed reference (`controller.qp.LandingQP`'s output maps). The contact is the
    first sample ``k >= 1`` whose gap is at or below zero, interpolated linearly from ``k - 1``
    (a gap at or below zero at ``k = 0`` is no contact of the plan).

    Parameters
    ----------
    x0 : ndarray, shape (nx,)
    YxT : ndarray, shape (nx, 3 (N + 1))
        The output map of the initial state, transposed (``Yx.T``).
    YuT : ndarray, shape (N, 3 (N + 1))
        The output map of the inputs, transposed (``Yu.T``).
    du : ndarray, shape (N,)
        The planned changes of the speed reference (m/s).
    y : ndarray, shape (3 (N + 1),)
        Output.

    Returns
    -------
    k_contact : float
        Samples from ``k = 0`` to the contact (nan: no contact).
    v_contact_m_s : float
        The relative velocity there (m/s; nan without a contact).
    """
    nx, ny = YxT.shape
    for j in range(ny):
        y[j] = 0.0
    for i in range(nx):  # row by row of the transposed maps: contiguous inner loops
        for j in range(ny):
            y[j] += x0[i] * YxT[i, j]
    for i in range(du.shape[0]):
        for j in range(ny):
            y[j] += du[i] * YuT[i, j]
    n1 = ny // 3
    k = 0
    while k < n1 and not y[k] <= 0.0:
        k += 1
    if k == 0 or k == n1:
        return math.nan, math.nan
    g0, g1 = y[k - 1], y[k]
    w = g0 / (g0 - g1) if g0 > g1 else 1.0
    v0, v1 = y[n1 + k - 1], y[n1 + k]
    return k - 1 + w, v0 + w * (v1 - v0)
