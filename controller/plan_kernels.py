"""Compiled kernels of the approach plan: the condensed QP's vectors from the plan's state, the
plan's outputs from the solution, and both around the active-set solve in one call.

A condensed backend's step (`controller.qp_condensed.CondensedVectors`) is three pieces of
arithmetic around its solver: the initial state ``x0`` and the QP's vectors (``f`` and the
bounds, affine in ``x0``, in the known inputs and relaxed past the predicted contact), then,
from the solution, the plan (the blocked inputs expanded step by step) and its outputs (gap,
relative velocity and speed reference at ``k = 0..N``, `controller.qp.LandingQP`'s output maps)
with the first predicted contact. `plan_vectors` and `plan_from_solution` are those two pieces;
`active_set_plan` is both around `controller.active_set.ldp_solve`, compiled into one call, so
that the active-set backend's step crosses from Python into compiled code once.

**Arguments.** A compiled call costs about 0.1 µs per array passed (and little per scalar), so
each kernel takes few arrays: the backend's read-only maps packed in one float array ``maps``
and their sizes and offsets in one integer array ``lay`` (`pack_plan_maps` builds both;
`_maps` unpacks them into views, the way `controller.active_set` lays out its workspace), the
vectors' buffer ``v``, the fresh output array ``out`` and the plan state as scalars.

**Arithmetic.** The general rows' bounds share their ``x0`` part (``bu_g = Gg x0 + ug0``,
``bl_g = Gg x0 + lg0``): it is formed once, and the simple bounds, which do not depend on
``x0``, are copied. Every entry of a product is the sum of its terms in index order from 0
(``x0``'s seven terms unrolled, `NX_STATE`; the known inputs' and the inputs' terms added row
by row of the transposed map, along contiguous memory): the same bits as the loops of
`controller.kernels` (the vectors differ from BLAS's by an ulp only in the contact cap's
relaxed rows and in the known inputs' part, which BLAS summed before).

**Cache.** numba's on-disk cache of a function is keyed on its own file only, and
`active_set_plan` compiles `controller.active_set.ldp_solve` into itself: `SOLVER_SOURCE_SHA256`
is the hash of ``controller/active_set.py`` it was compiled from, and a test fails when the
solver's file changes without this one (editing the hash here rebuilds the cache).

Each kernel has a numpy reference in ``tests/controller/test_plan_kernels.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from controller.active_set import EXIT_OPTIMAL, ldp_solve

__all__ = [
    "INF",
    "LAYOUT_SIZE",
    "SOLVER_SOURCE_SHA256",
    "active_set_plan",
    "pack_plan_maps",
    "plan_from_solution",
    "plan_vectors",
]

#: sha256 of controller/active_set.py, whose `ldp_solve` `active_set_plan` is compiled with
#: (see the module docstring; `tests/controller/test_plan_kernels.py` checks it).
SOLVER_SOURCE_SHA256 = "a41012604d548b89081677d71dc1825dcd23142ae8e98f1080c83f10001a0b67"

#: The backends' infinite bound (`controller.qp.INF`).
INF = 1.0e30

# ---------------------------------------------------------------------------- layout
# ``lay`` entries: sizes, then offsets into ``maps``, then offsets into ``lay`` itself.
(
    _NX,  # the initial state's entries (7)
    _NK,  # known inputs (2 (N + 1)); 0: no known-input maps
    _N,  # the horizon's steps
    _NU,  # input variables of the condensed QP (block count; N without move blocking)
    _NG,  # general rows
    _G_KNOWN,  # first general row with a known-input gain (the rows before have none)
    _G_GAP,  # first gap row (then the envelope segments' rows, then the contact cap's), N each
    _N_ENV,  # envelope segments
    _O_FT,  # (nx, nc) the linear term's gain on x0, transposed
    _O_F0,  # (nc,) its constant
    _O_GT,  # (nx, ng) the general rows' gain on x0, transposed
    _O_UB0,  # (nc,) the simple upper bounds
    _O_LB0,  # (nc,) the simple lower bounds
    _O_UG0,  # (ng,) the general rows' upper bounds' constant
    _O_LG0,  # (ng,) their lower bounds' constant
    _O_FKT,  # (nk, nc) the linear term's gain on the known inputs, transposed
    _O_GKT,  # (nk, ng - g_known) the general rows' gain on them, transposed
    _O_YXT,  # (nx, ny) the outputs' map of x0, transposed
    _O_YKT,  # (nk, ny) of the known inputs
    _O_YUT,  # (N, ny) of the inputs
    _O_PAR,  # (4,) the first input's own bounds, the jerk step, the contact cap's speed
    _L_BLOCKS,  # (nu,) in ``lay``: the block lengths
) = range(22)
#: Entries of ``lay`` before its integer data.
LAYOUT_SIZE = 22
#: Rows of a map added per pass over the outputs (`_axpy_rows`, written for four).
_ROWS_PER_PASS = 4
_NPAR = 4
#: The initial state's entries (`controller.prediction.NX`): a constant, so that the compiler
#: unrolls the sums over them (a loop of a run-time length is summed one entry at a time;
#: unrolled, it is vectorised across the outputs: 1.1 instead of 6.0 µs for the 549 general
#: rows at N = 50).
NX_STATE = 7


def pack_plan_maps(
    *,
    FT: NDArray[np.float64],  # noqa: N803 - the maps' textbook names
    f0: NDArray[np.float64],
    GT: NDArray[np.float64],  # noqa: N803
    ub0: NDArray[np.float64],
    lb0: NDArray[np.float64],
    ug0: NDArray[np.float64],
    lg0: NDArray[np.float64],
    FkT: NDArray[np.float64],  # noqa: N803
    GkT: NDArray[np.float64],  # noqa: N803
    YxT: NDArray[np.float64],  # noqa: N803
    YkT: NDArray[np.float64],  # noqa: N803
    YuT: NDArray[np.float64],  # noqa: N803
    blocks: NDArray[np.int64],
    ub_first: float,
    lb_first: float,
    ddu_m_s: float,
    cap_speed_m_s: float,
    g_gap: int,
    n_env: int,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The kernels' ``(maps, lay)`` (not the hot path; see the module docstring).

    Parameters
    ----------
    FT, f0 : ndarray, shapes (nx, nc), (nc,)
        The condensed linear term ``f = FT' x0 + f0`` (blocked where the inputs are).
    GT : ndarray, shape (nx, ng)
        The general rows' bounds' gain: ``bu_g = GT' x0 + ug0``, ``bl_g = GT' x0 + lg0``.
    ub0, lb0 : ndarray, shape (nc,)
        The simple bounds (the first input's narrowed per step to the jerk window).
    ug0, lg0 : ndarray, shape (ng,)
    FkT, GkT : ndarray, shapes (nk, nc), (nk, ng)
        The same gains on the known inputs (`controller.qp.LandingQP.nk`); the general rows
        before the first with a nonzero gain are left out.
    YxT, YkT, YuT : ndarray, shapes (nx, ny), (nk, ny), (N, ny)
        The outputs' maps, transposed: ``y = YxT' x0 + YkT' kv + YuT' du``, three blocks of
        ``N + 1`` samples.
    blocks : ndarray of int, shape (nu,)
        The input blocks' lengths (summing to N).
    ub_first, lb_first : float
        The first input's own bounds (m/s), narrowed to ``x0[-1] +- ddu_m_s``.
    ddu_m_s : float
        The jerk step (m/s).
    cap_speed_m_s : float
        The contact cap's closing speed (m/s) where it applies (the relaxed samples).
    g_gap : int
        The general row of the first gap row (then ``n_env`` envelope segments', then the cap's,
        N rows each).
    n_env : int
        The envelope's segments.
    """
    nx, nc = FT.shape
    if nx != NX_STATE:
        raise ValueError(f"pack_plan_maps: the state has {nx} entries, the kernels {NX_STATE}")
    ng = GT.shape[1]
    nk = FkT.shape[0]
    N, ny = YuT.shape
    nonzero = np.flatnonzero(np.any(GkT != 0.0, axis=0))
    g_known = int(nonzero[0]) if nonzero.size else ng
    if YxT.shape != (nx, ny) or YkT.shape != (nk, ny) or ny % 3:
        raise ValueError("pack_plan_maps: the output maps' shapes do not fit")
    if int(np.sum(blocks)) != N:
        raise ValueError("pack_plan_maps: the blocks do not sum to the horizon")
    parts = [
        FT, f0, GT, ub0, lb0, ug0, lg0, FkT, GkT[:, g_known:], YxT, YkT, YuT,
        np.array([ub_first, lb_first, ddu_m_s, cap_speed_m_s]),
    ]  # fmt: skip
    offsets = np.cumsum([0] + [p.size for p in parts])
    maps = np.ascontiguousarray(np.concatenate([np.ravel(p) for p in parts]), dtype=np.float64)
    nu = blocks.shape[0]
    head = [nx, nk, N, nu, ng, g_known, int(g_gap), int(n_env)]
    head += [int(o) for o in offsets[:-1]] + [LAYOUT_SIZE]
    lay = np.concatenate([np.array(head, dtype=np.int64), np.asarray(blocks, dtype=np.int64)])
    return maps, np.ascontiguousarray(lay)


@njit(cache=True)
def _maps(maps: NDArray[np.float64], lay: NDArray[np.int64]) -> tuple[NDArray[np.float64], ...]:
    """The parts of ``maps``: ``FT, f0, GT, ub0, lb0, ug0, lg0, FkT, GkT, YxT, YkT, YuT, par``
    (`pack_plan_maps`; each matrix flat, row after row: `_axpy_rows` takes its rows as
    slices, which costs less than a reshaped view's two-dimensional indexing)."""
    nx, nk, N, nc, ng = lay[_NX], lay[_NK], lay[_N], lay[_NU] + 2, lay[_NG]
    ngk = ng - lay[_G_KNOWN]
    ny = 3 * (N + 1)
    o = lay
    return (
        maps[o[_O_FT] : o[_O_FT] + nx * nc],
        maps[o[_O_F0] : o[_O_F0] + nc],
        maps[o[_O_GT] : o[_O_GT] + nx * ng],
        maps[o[_O_UB0] : o[_O_UB0] + nc],
        maps[o[_O_LB0] : o[_O_LB0] + nc],
        maps[o[_O_UG0] : o[_O_UG0] + ng],
        maps[o[_O_LG0] : o[_O_LG0] + ng],
        maps[o[_O_FKT] : o[_O_FKT] + nk * nc],
        maps[o[_O_GKT] : o[_O_GKT] + nk * ngk],
        maps[o[_O_YXT] : o[_O_YXT] + nx * ny],
        maps[o[_O_YKT] : o[_O_YKT] + nk * ny],
        maps[o[_O_YUT] : o[_O_YUT] + N * ny],
        maps[o[_O_PAR] : o[_O_PAR] + _NPAR],
    )


@njit(cache=True)
def _state_product(
    x0: NDArray[np.float64], AT: NDArray[np.float64], y: NDArray[np.float64]
) -> None:  # noqa: N803
    """``y = AT' x0`` for ``AT`` of `NX_STATE` rows stored flat, row by row: each entry the
    sum of its terms in index order, from 0."""
    n = y.shape[0]
    for j in range(n):
        s = 0.0
        for i in range(NX_STATE):
            s += x0[i] * AT[i * n + j]
        y[j] = s


@njit(cache=True)
def _axpy_rows(x: NDArray[np.float64], AT: NDArray[np.float64], y: NDArray[np.float64]) -> None:  # noqa: N803
    """``y += AT' x`` for ``AT`` of ``x.shape[0]`` rows stored flat, row by row.

    `_ROWS_PER_PASS` rows per pass over ``y``: each entry still adds its terms one at a time
    in index order (the same bits as a pass per row), but is loaded and stored once per four
    rows (the inputs' 50 rows at N = 50: 1.4 -> 0.8 µs).
    """
    n = y.shape[0]
    m = x.shape[0]
    i = 0
    while i + _ROWS_PER_PASS <= m:
        x0, x1, x2, x3 = x[i], x[i + 1], x[i + 2], x[i + 3]
        r0 = AT[i * n : (i + 1) * n]
        r1 = AT[(i + 1) * n : (i + 2) * n]
        r2 = AT[(i + 2) * n : (i + 3) * n]
        r3 = AT[(i + 3) * n : (i + 4) * n]
        for j in range(n):
            y[j] = y[j] + x0 * r0[j] + x1 * r1[j] + x2 * r2[j] + x3 * r3[j]
        i += _ROWS_PER_PASS
    while i < m:
        xi = x[i]
        row = AT[i * n : (i + 1) * n]
        for j in range(n):
            y[j] += xi * row[j]
        i += 1


@njit(cache=True)
def _vectors(
    x0: NDArray[np.float64],
    free_from: int,
    known: NDArray[np.float64],
    maps: NDArray[np.float64],
    lay: NDArray[np.int64],
    v: NDArray[np.float64],
) -> None:
    """The condensed QP's vectors for ``x0`` into ``v`` (`plan_vectors`)."""
    FT, f0, GT, ub0, lb0, ug0, lg0, FkT, GkT, _yx, _yk, _yu, par = _maps(maps, lay)
    nc, ng, N = lay[_NU] + 2, lay[_NG], lay[_N]
    f = v[:nc]
    ub = v[nc : 2 * nc]
    ug = v[2 * nc : 2 * nc + ng]
    lb = v[2 * nc + ng : 3 * nc + ng]
    lg = v[3 * nc + ng : 3 * nc + 2 * ng]
    pk = v[3 * nc + 2 * ng : 3 * nc + 3 * ng]  # (scratch: the known inputs' part)
    _state_product(x0, FT, f)
    for j in range(nc):
        f[j] += f0[j]
        ub[j] = ub0[j]
        lb[j] = lb0[j]
    ddu = par[2]
    ub[0] = min(x0[x0.shape[0] - 1] + ddu, par[0])  # the jerk window on the first input
    lb[0] = max(x0[x0.shape[0] - 1] - ddu, par[1])
    _state_product(x0, GT, ug)  # (the x0 part, both bounds')
    for j in range(ng):
        lg[j] = ug[j] + lg0[j]
    # past the predicted contact (samples k >= free_from): the gap floor and the envelope give
    # way to the contact cap (`controller.qp.LandingQP.relaxed_rows`), whose upper bound is
    # its speed plus its x0 part
    j0 = max(free_from, 0)
    relax = j0 < N
    g_gap, n_env = lay[_G_GAP], lay[_N_ENV]
    cap = ug[g_gap + (1 + n_env) * N + j0 : g_gap + (2 + n_env) * N]
    if relax:
        for k in range(cap.shape[0]):
            pk[k] = cap[k]
    for j in range(ng):
        ug[j] = ug[j] + ug0[j]
    if relax:
        for k in range(cap.shape[0]):
            cap[k] = par[3] + pk[k]
    if known.shape[0] > 0:
        _axpy_rows(known, FkT, f)
        g_k = lay[_G_KNOWN]
        pkg = pk[: ng - g_k]
        pkg[:] = 0.0
        _axpy_rows(known, GkT, pkg)
        ugk = ug[g_k:]
        lgk = lg[g_k:]
        for j in range(pkg.shape[0]):
            ugk[j] += pkg[j]
            lgk[j] += pkg[j]
    if relax:
        lg[g_gap + j0 : g_gap + N] = -INF
        for s in range(n_env):
            ug[g_gap + (1 + s) * N + j0 : g_gap + (2 + s) * N] = INF


@njit(
    "void(float64, float64, float64, float64, float64, float64, float64, int64, float64[::1],"
    " float64[::1], float64[::1], int64[::1], float64[::1])",
    cache=True,
)
def plan_vectors(
    heel_rad: float,
    roll_rate_rad_s: float,
    disturbance_rad: float,
    height_m: float,
    speed_m_s: float,
    speed_ref_m_s: float,
    change_m_s: float,
    free_from: int,
    known: NDArray[np.float64],
    x0: NDArray[np.float64],
    maps: NDArray[np.float64],
    lay: NDArray[np.int64],
    v: NDArray[np.float64],
) -> None:
    """The plan's initial state ``x0`` and the condensed QP's vectors for it.

    ``v = [f; ub; ug; lb; lg; scratch]``: ``f = FT' x0 + f0`` (+ the known inputs' part), the
    simple bounds with the first input's narrowed to the jerk window ``x0[6] +- ddu``, and the
    general rows' bounds ``GT' x0 + ug0``, ``GT' x0 + lg0`` (+ the known inputs' part); from
    sample ``free_from`` on the gap rows' lower and the envelope rows' upper bounds are
    ``-+INF`` and the contact cap's upper bound is its speed plus its ``x0`` (and known) part.

    Parameters
    ----------
    heel_rad, roll_rate_rad_s, disturbance_rad, height_m, speed_m_s, speed_ref_m_s, change_m_s
        ``x0`` (`controller.prediction`'s state: the height above the deck at the operating
        point, the previous change of the reference).
    free_from : int
        The first relaxed sample; N or more: none.
    known : ndarray, shape (nk,) or (0,)
        The known inputs ``[M_0..M_N, z_0..z_N]``; empty: none.
    x0 : ndarray, shape (7,)
        Output: the initial state.
    maps, lay : ndarray
        `pack_plan_maps`.
    v : ndarray, shape (3 nc + 3 ng,)
        Output.
    """
    x0[0] = heel_rad
    x0[1] = roll_rate_rad_s
    x0[2] = disturbance_rad
    x0[3] = height_m
    x0[4] = speed_m_s
    x0[5] = speed_ref_m_s
    x0[6] = change_m_s
    _vectors(x0, free_from, known, maps, lay, v)


@njit(cache=True)
def _outputs(
    w: NDArray[np.float64],
    x0: NDArray[np.float64],
    known: NDArray[np.float64],
    maps: NDArray[np.float64],
    lay: NDArray[np.int64],
    out: NDArray[np.float64],
) -> tuple[bool, float, float, float, float]:
    """`plan_from_solution`."""
    _ft, _f0, _gt, _ub, _lb, _ug, _lg, _fk, _gk, YxT, YkT, YuT, _par = _maps(maps, lay)
    N, nu = lay[_N], lay[_NU]
    nan = math.nan
    if not math.isfinite(w[0] + w[nu] + w[nu + 1]):
        return False, 0.0, 0.0, nan, nan
    du = out[:N]
    blocks = lay[lay[_L_BLOCKS] : lay[_L_BLOCKS] + nu]
    k = 0
    for b in range(nu):
        for _ in range(blocks[b]):
            du[k] = w[b]
            k += 1
    ny = 3 * (N + 1)
    n1 = N + 1
    out[N] = w[nu]
    out[N + 1] = w[nu + 1]
    y = out[N + 2 : N + 2 + ny]
    _state_product(x0, YxT, y)
    if known.shape[0] > 0:
        _axpy_rows(known, YkT, y)
    _axpy_rows(du, YuT, y)
    sg, se = w[nu], w[nu + 1]
    sg = sg if sg > 0.0 else 0.0
    se = se if se > 0.0 else 0.0
    k = 0
    while k < n1 and not y[k] <= 0.0:
        k += 1
    if k == 0 or k == n1:
        return True, sg, se, nan, nan
    g0, g1 = y[k - 1], y[k]
    a = g0 / (g0 - g1) if g0 > g1 else 1.0
    v0, v1 = y[n1 + k - 1], y[n1 + k]
    return True, sg, se, k - 1 + a, v0 + a * (v1 - v0)


_OUT = "Tuple((boolean, float64, float64, float64, float64))"


@njit(
    _OUT + "(float64[::1], float64[::1], float64[::1], float64[::1], int64[::1], float64[::1])",
    cache=True,
)
def plan_from_solution(
    w: NDArray[np.float64],
    x0: NDArray[np.float64],
    known: NDArray[np.float64],
    maps: NDArray[np.float64],
    lay: NDArray[np.int64],
    out: NDArray[np.float64],
) -> tuple[bool, float, float, float, float]:
    """The plan from a condensed solution, its outputs and its first contact.

    ``out = [du; sg; se; y]``: the inputs ``du`` (N; each block's variable repeated over its
    steps), the two slacks (as solved) and ``y = YxT' x0 + YkT' kv + YuT' du`` (3 (N + 1):
    the gap, the relative velocity and the speed reference at k = 0..N). The contact is the
    first sample ``k >= 1`` whose gap is at or below zero, interpolated linearly from
    ``k - 1`` (a gap at or below zero at ``k = 0`` is no contact of the plan).

    Parameters
    ----------
    w : ndarray, shape (nu + 2,)
        The condensed solution ``[v; sg; se]``.
    x0, known, maps, lay
        As `plan_vectors` (``x0`` the solve's initial state).
    out : ndarray, shape (N + 2 + 3 (N + 1),)
        Output (written only when ``w`` is usable).

    Returns
    -------
    usable : bool
        Whether the first input and the slacks are finite (else nothing is written).
    gap_slack_m, envelope_slack_m_s : float
        The slacks, negative ones (round-off) as 0.
    k_contact : float
        Samples from ``k = 0`` to the contact (nan: no contact).
    v_contact_m_s : float
        The relative velocity there (m/s; nan without a contact).
    """
    return _outputs(w, x0, known, maps, lay, out)


@njit(
    "Tuple((int64, boolean, float64, float64, float64, float64))(float64, float64, float64,"
    " float64, float64, float64, float64, int64, float64[::1], float64[::1], float64[::1],"
    " int64[::1], float64[::1], float64[::1], float64[:, ::1], float64[:, ::1],"
    " float64[:, ::1], float64[::1], float64[::1], int64[::1], float64[::1], float64[::1])",
    cache=True,
    error_model="numpy",
)
def active_set_plan(
    heel_rad: float,
    roll_rate_rad_s: float,
    disturbance_rad: float,
    height_m: float,
    speed_m_s: float,
    speed_ref_m_s: float,
    change_m_s: float,
    free_from: int,
    known: NDArray[np.float64],
    x0: NDArray[np.float64],
    maps: NDArray[np.float64],
    lay: NDArray[np.int64],
    v: NDArray[np.float64],
    out: NDArray[np.float64],
    M: NDArray[np.float64],  # noqa: N803 - the solver's names
    R_inv: NDArray[np.float64],  # noqa: N803
    L: NDArray[np.float64],  # noqa: N803
    scale: NDArray[np.float64],
    fw: NDArray[np.float64],
    iw: NDArray[np.int64],
    tol: NDArray[np.float64],
    w: NDArray[np.float64],
) -> tuple[int, bool, float, float, float, float]:
    """`plan_vectors`, the active-set solve (`controller.active_set.ldp_solve`, hot from the
    workspace ``fw, iw, L``) and, when it is optimal, `plan_from_solution`: one call.

    Parameters
    ----------
    heel_rad ... out
        As `plan_vectors` and `plan_from_solution`.
    M, R_inv, L, scale, fw, iw, tol
        The solver's arrays (`controller.active_set.ActiveSetQP`).
    w : ndarray, shape (nu + 2,)
        The solver's solution (a view of ``fw``).

    Returns
    -------
    flag : int
        The solver's exit flag.
    usable, gap_slack_m, envelope_slack_m_s, k_contact, v_contact_m_s
        As `plan_from_solution` (``usable`` False and ``out`` unwritten unless optimal).
    """
    x0[0] = heel_rad
    x0[1] = roll_rate_rad_s
    x0[2] = disturbance_rad
    x0[3] = height_m
    x0[4] = speed_m_s
    x0[5] = speed_ref_m_s
    x0[6] = change_m_s
    _vectors(x0, free_from, known, maps, lay, v)
    nc, ng = lay[_NU] + 2, lay[_NG]
    flag = ldp_solve(
        M, R_inv, L, scale, v[:nc], v[nc : 2 * nc + ng], v[2 * nc + ng : 3 * nc + 2 * ng],
        fw, iw, tol,
    )  # fmt: skip
    if flag != EXIT_OPTIMAL:
        return flag, False, 0.0, 0.0, math.nan, math.nan
    ok, sg, se, k, vc = _outputs(w, x0, known, maps, lay, out)
    return flag, ok, sg, se, k, vc
