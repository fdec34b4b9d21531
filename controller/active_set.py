"""A dense dual active-set QP solver, compiled, hot-started from its previous working set.

Problem (``n`` variables, the first ``ms`` with simple bounds, ``mg`` general rows)::

    min  1/2 w'Hw + f'w    s.t.  bl_i <= w_i <= bu_i      i < ms
                                 bl_j <= A_j w <= bu_j    j < mg    (row ms + j)

with ``H`` positive definite. The bounds are one vector of ``m = ms + mg`` entries each, the
simple bounds first (DAQP's layout); an entry at or beyond ``1e29`` in magnitude is no bound.

**The method** (DAQP's: Arnström, Bemporad, Axehill 2022). With ``H = R'R`` and
``u = R w + v``, ``v = R^-T f``, the QP is the least-distance problem ``min 1/2 |u|^2``
subject to ``bl_i + M_i v <= M_i u <= bu_i + M_i v`` with ``M = [I_ms 0; A] R^-1``, each
row normalised to unit length (a bound and its tolerance then read as a distance in
``u``, unit-free, whatever the row's unit). A working set ``W`` of rows held at one of
their bounds gives the multipliers ``lam* = -(M_W M_W')^-1 d_W``; ``M_W M_W' = L D L'`` is
kept factorised and updated by one row at a time (a forward solve to add a row, a rank-one
update to remove one), so an iteration costs ``O(|W| n + |W|^2)``. An iteration: if
``lam*`` has a multiplier of the wrong sign, step from ``lam`` towards it until the first
one reaches zero and drop that row; otherwise ``u = -M_W' lam*`` and the most violated row
joins ``W``. A row that depends on ``W`` (``D`` below ``zero_tol``) moves ``lam`` along the
null direction instead, dropping the first row it zeroes; none: the QP is infeasible.

**Hot start.** ``H`` and the rows do not change from one solve to the next, so neither does
the factor of a working set: a solve starts from the previous solve's ``W``, its factor and
its multipliers as they are (dual feasible by their signs), and costs what its few
iterations cost. Rows of ``W`` whose active bound is now infinite (a relaxation) leave it
first.

**Screening by a bound.** The most violated row is looked for among all rows, as DAQP does,
but without computing every row's value: the workspace keeps the values ``r = M y_ref`` of
all rows at a reference point ``y_ref`` (``y = u - v``: a row's value is ``M_i y``, its
bounds ``s_i bl_i, s_i bu_i`` with ``s_i`` its normalisation). A row has unit length, so
``|M_i y - r_i| <= |y - y_ref|``: a row whose reference value lies further than
``|y - y_ref|`` inside its (current) bounds cannot be violated at ``y`` and is skipped; only
the others get a dot product. When more than `REFRESH_FRACTION` of the rows are left
(``y`` far from the reference), all values are computed at once (one pass over ``M``,
row by row) and ``y`` becomes the reference. The reference does not depend on the
bounds, so it carries over from one solve to the next; the screened rows are those that
can be active, whatever the step changed. Within a solve the bound follows ``y``'s path:
with ``s`` the path's length since the solve's first screening (distance ``delta_1`` to
the reference), a row skipped there cannot be violated before ``s`` reaches its slack
less ``delta_1``, and a row computed at path length ``s'``, its value ``e`` inside its
bounds, not before ``s' + e`` (its ``expiry``, one number a row: each later screening
compares one array with ``s``). ``y`` moves little within a solve, so the later
screenings compute few rows: 224 dot products a solve against 423 with the reference
bound alone, N = 50, the four bundled closed loops. The pivoting is DAQP's (the most
violated row of all), the work that of the few rows near their bounds.

All arrays live in the workspace (`ActiveSetQP`); a solve allocates nothing. The kernels
are compiled at import (``@njit(cache=True)``, from numba's on-disk cache after the first
process). The dot products may be summed in any order (``fastmath`` reassociation, so
numba vectorises them): results are deterministic on one machine, and differ between
machines by rounding only.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ship_model.errors import ConfigError, require_range

__all__ = [
    "EXIT_INFEASIBLE",
    "EXIT_ITERLIMIT",
    "EXIT_NONFINITE",
    "EXIT_OPTIMAL",
    "INF_BOUND",
    "REFRESH_FRACTION",
    "ActiveSetQP",
    "Snapshot",
]

#: Exit flags (DAQP's numbers where DAQP has the same outcome).
EXIT_OPTIMAL = 1
EXIT_INFEASIBLE = -1
EXIT_ITERLIMIT = -4
#: A non-finite linear term or bound.
EXIT_NONFINITE = -8
#: A bound at or beyond this magnitude is no bound (the backends' infinity is 1e30).
INF_BOUND = 1.0e29
#: All rows' values are recomputed (and the reference moved) when more than this fraction of
#: the rows is left by the bound (a dot product each costs about as much as the whole pass
#: over that fraction of ``M``).
REFRESH_FRACTION = 0.25
#: ``sense`` of a row: not in the working set, in it, or never (a zero row of ``M``).
_INACTIVE, _ACTIVE, _IGNORED = 0, 1, 2
#: ``state`` entries (the integer workspace's last block): the working set's size, the
#: position of a dependent row in it (-1: none), the last solve's iterations, the iteration
#: limit, whether ``r`` holds ``M y_ref``, the last solve's passes over all rows and its
#: rows' dot products, the working-set positions whose ``xf`` is valid, a count of the
#: matrices set (a snapshot of other matrices is re-factorised when restored) and the
#: screenings so far in this solve.
_N_ACTIVE, _SING, _ITERATIONS, _LIMIT, _REF_VALID, _PASSES, _DOTS, _REUSE, _MATRICES, _SCREENS = (
    range(10)
)
_N_STATE = 10
#: The dot products' reassociation (vectorised sums); no flag that assumes finite values.
_FASTMATH = {"reassoc", "contract"}
#: Shorthands of the kernels' array types.
FA = NDArray[np.float64]
IA = NDArray[np.int64]


# ---------------------------------------------------------------------------- workspace layout
@njit(cache=True)
def _float_views(fw: FA, n: int, m: int) -> tuple[FA, ...]:
    """The float workspace's parts: per working-set position (``n + 1``: a dependent row may
    sit at position ``n`` until it is resolved) ``D, lam, lam_star, d_w``, ``x`` (scratch)
    and ``xf`` (``L^-1 (-d_W)``, kept for the positions before the first change); per
    variable ``v, u, y, w, y_ref`` and ``y_last`` (the last screening's ``y``); per row
    ``r`` (the rows' values at ``y_ref``), the normalised bounds ``sbu, sbl`` (``+-inf``
    where there is none), ``slack``, the distance of ``r`` inside them (negative: outside),
    and ``expiry``, the path length up to which the row cannot be violated (``+inf`` for a
    row in the working set); then ``path``, the path's length in this solve."""
    k = n + 1
    a = 6 * k  # the per-variable parts start here, the per-row ones at b
    b = a + 6 * n
    return (
        fw[0:k], fw[k : 2 * k], fw[2 * k : 3 * k], fw[3 * k : 4 * k], fw[4 * k : 5 * k],
        fw[5 * k : a], fw[a : a + n], fw[a + n : a + 2 * n], fw[a + 2 * n : a + 3 * n],
        fw[a + 3 * n : a + 4 * n], fw[a + 4 * n : a + 5 * n], fw[a + 5 * n : b],
        fw[b : b + m], fw[b + m : b + 2 * m], fw[b + 2 * m : b + 3 * m],
        fw[b + 3 * m : b + 4 * m], fw[b + 4 * m : b + 5 * m], fw[b + 5 * m : b + 5 * m + 1],
    )  # fmt: skip


@njit(cache=True)
def _int_views(iw: IA, n: int, m: int) -> tuple[IA, ...]:
    """The integer workspace's parts: per working-set position ``W`` (row index) and
    ``upper`` (1: held at its upper bound, 0: lower); per row ``sense`` and ``rows`` (a list
    of row indices); then ``state`` (`_N_ACTIVE` ...)."""
    k = n + 1
    o = 2 * k
    return (
        iw[0:k], iw[k:o], iw[o : o + m], iw[o + m : o + 2 * m],
        iw[o + 2 * m : o + 2 * m + _N_STATE],
    )  # fmt: skip


@njit(cache=True)
def _matrix_views(mw: FA, n: int, m: int) -> tuple[FA, FA, FA, FA, FA]:
    """The matrix workspace's parts: ``M`` (m, n), ``R_inv`` (n, n), the factor ``L``
    (n + 1, n + 1), ``scale`` (m) and ``tol`` (4), each contiguous (``M`` first, so its
    rows keep the array's alignment)."""
    a = m * n
    b = a + n * n
    c = b + (n + 1) * (n + 1)
    return (
        mw[0:a].reshape((m, n)), mw[a:b].reshape((n, n)), mw[b:c].reshape((n + 1, n + 1)),
        mw[c : c + m], mw[c + m : c + m + 4],
    )  # fmt: skip


def matrix_size(n: int, m: int) -> int:
    """Length of the matrix workspace."""
    return m * n + n * n + (n + 1) * (n + 1) + m + 4


def float_size(n: int, m: int) -> int:
    """Length of the float workspace for ``n`` variables and ``m`` rows."""
    return 6 * (n + 1) + 6 * n + 5 * m + 1


def int_size(n: int, m: int) -> int:
    """Length of the integer workspace."""
    return 2 * (n + 1) + 2 * m + _N_STATE


# ---------------------------------------------------------------------------- small kernels
@njit(cache=True, fastmath=_FASTMATH)
def _dot(a: FA, b: FA) -> float:
    s = 0.0
    for j in range(a.shape[0]):
        s += a[j] * b[j]
    return s


@njit(cache=True, fastmath=_FASTMATH)
def _forward(L: FA, b: FA, k: int) -> None:
    """``b = L^-1 b`` on the first ``k`` positions (``L`` unit lower triangular)."""
    for p in range(k):
        s = b[p]
        for q in range(p):
            s -= L[p, q] * b[q]
        b[p] = s


@njit(cache=True, fastmath=_FASTMATH)
def _backward(L: FA, z: FA, out: FA, k: int) -> None:
    """``out = L'^-1 z`` on the first ``k`` positions, row by row of ``L`` (``z`` is
    overwritten)."""
    for q in range(k - 1, -1, -1):
        c = z[q]
        out[q] = c
        row = L[q]
        for p in range(q):
            z[p] -= row[p] * c


@njit(cache=True, error_model="numpy")
def _add(
    M: FA, L: FA, fv: tuple[FA, ...], iv: tuple[IA, ...], i: int, up: int, lam0: float,
    zero_tol: float,
) -> None:  # fmt: skip
    """Row ``i`` joins the working set at its upper (``up`` 1) or lower bound, with the
    multiplier ``lam0``; its factor row by a forward solve. A row that depends on the set
    (``D`` below ``zero_tol``, or ``n`` rows already) is marked singular."""
    n = M.shape[1]
    D, lam, _ls, d_w, x, _xf, v, _u, _y, _w, _yr, _yl, _r, sbu, sbl, _sk, expiry, _s = fv
    W, upper, sense, _rows, state = iv
    k = state[_N_ACTIVE]
    mi = M[i]
    for p in range(k):  # M_W m_i, then L x = M_W m_i
        x[p] = _dot(M[W[p]], mi)
    _forward(L, x, k)
    d = _dot(mi, mi)
    for p in range(k):
        L[k, p] = x[p] / D[p]
        d -= L[k, p] * x[p]
    D[k] = d
    W[k] = i
    upper[k] = up
    lam[k] = lam0
    d_w[k] = (sbu[i] if up == 1 else sbl[i]) + _dot(mi, v)
    sense[i] = _ACTIVE
    expiry[i] = np.inf
    state[_N_ACTIVE] = k + 1
    if d < zero_tol or k == n:
        state[_SING] = k
        D[k] = 0.0


@njit(cache=True, error_model="numpy")
def _remove(L: FA, fv: tuple[FA, ...], iv: tuple[IA, ...], r: int, zero_tol: float) -> None:
    """The row at working-set position ``r`` leaves: the rows after it move up one and the
    trailing block of the factor takes the rank-one update ``D_r l l'`` (``l`` the removed
    column below ``r``; Gill, Golub, Murray, Saunders 1974, method C1), row by row of ``L``
    (contiguous), the columns' multipliers ``p`` and ``beta`` kept in ``lam_star`` and ``x``
    (scratch here)."""
    D, lam, p, d_w, beta, _xf, _v, _u, _y, _w, _yr, _yl, _r, _su, _sl, _sk, expiry, _s = fv
    W, upper, sense, _rows, state = iv
    k = state[_N_ACTIVE]
    sense[W[r]] = _INACTIVE
    expiry[W[r]] = -np.inf  # (looked at in the next screening)
    if r < state[_REUSE]:
        state[_REUSE] = r
    alpha = D[r]
    for i in range(r, k - 1):
        W[i] = W[i + 1]
        upper[i] = upper[i + 1]
        lam[i] = lam[i + 1]
        d_w[i] = d_w[i + 1]
    state[_N_ACTIVE] = k - 1
    state[_SING] = -1
    for t in range(k - r - 1):  # new row r + t: old row r + 1 + t without column r, updated
        i = r + t
        old = L[i + 1]
        row = L[i]
        z = old[r]
        for j in range(r):
            row[j] = old[j]
        for j in range(t):
            zj = old[r + 1 + j]
            z -= p[j] * zj
            row[r + j] = zj + beta[j] * z
        d = D[i + 1]
        d_bar = d + alpha * z * z
        if d_bar > 0.0:
            beta[t] = z * alpha / d_bar
            alpha = d * alpha / d_bar
        else:
            beta[t] = 0.0
            alpha = 0.0
        p[t] = z
        D[i] = d_bar
        if d_bar < zero_tol:
            state[_SING] = i


@njit(cache=True, error_model="numpy", fastmath=_FASTMATH)
def _multipliers(L: FA, D: FA, d_w: FA, xf: FA, x: FA, lam_star: FA, k: int, reuse: int) -> None:
    """``lam* = -(L D L')^-1 d_W`` on the first ``k`` positions. The forward part ``xf =
    L^-1 (-d_W)`` is kept from the last call for the first ``reuse`` positions (a row added
    after them changes neither ``L`` nor ``d_W`` before it); ``x`` is scratch."""
    for p in range(reuse, k):
        s = -d_w[p]
        row = L[p]
        for q in range(p):
            s -= row[q] * xf[q]
        xf[p] = s
    for p in range(k):
        x[p] = xf[p] / D[p]
    _backward(L, x, lam_star, k)


@njit(cache=True)
def _null_direction(L: FA, x: FA, lam_star: FA, upper: IA, k: int) -> None:
    """The direction ``p`` (in ``lam_star``) with ``M_W' p = 0`` and ``p = 1`` on the dependent
    row at position ``k - 1`` (``-1`` if it is held at its lower bound; ``x`` is scratch)."""
    s_last = k - 1
    for p in range(s_last):
        x[p] = -L[s_last, p]
    _backward(L, x, lam_star, s_last)
    lam_star[s_last] = 1.0
    if upper[s_last] == 0:
        for p in range(k):
            lam_star[p] = -lam_star[p]


@njit(cache=True, error_model="numpy")
def _blocking(lam: FA, lam_star: FA, upper: IA, k: int, dual_tol: float, along: bool) -> int:
    """The first multiplier to reach zero on the step from ``lam`` towards ``lam*``, or
    along the direction ``lam_star`` (``along``); ``lam`` moves there. Returns its position
    (-1: none has the wrong sign)."""
    best = np.inf
    r = -1
    for p in range(k):
        ls = lam_star[p]
        if (upper[p] == 1 and ls > -dual_tol) or (upper[p] == 0 and ls < dual_tol):
            continue
        step = -lam[p] / ls if along else -lam[p] / (ls - lam[p])
        if step < best:
            best = step
            r = p
    if r < 0:
        return -1
    for p in range(k):
        lam[p] += best * (lam_star[p] if along else lam_star[p] - lam[p])
    return r


@njit(cache=True, fastmath=_FASTMATH)
def _primal(M: FA, W: IA, lam: FA, v: FA, u: FA, y: FA, k: int) -> None:
    """``u = -M_W' lam`` and ``y = u - v`` (``M y`` are the rows' normalised values)."""
    n = u.shape[0]
    for j in range(n):
        u[j] = 0.0
    for p in range(k):
        row = M[W[p]]
        c = lam[p]
        for j in range(n):
            u[j] -= c * row[j]
    for j in range(n):
        y[j] = u[j] - v[j]


@njit(cache=True)
def _excess(value: float, sbu_i: float, sbl_i: float) -> tuple[float, int]:
    """How far a row of value ``value`` lies beyond the nearer of its normalised bounds
    (negative: inside), and whether that is the upper one."""
    hi = value - sbu_i
    lo = sbl_i - value
    return (hi, 1) if hi >= lo else (lo, 0)


@njit(cache=True, fastmath=_FASTMATH)
def _distance(a: FA, b: FA) -> float:
    s = 0.0
    for j in range(a.shape[0]):
        d = a[j] - b[j]
        s += d * d
    return np.sqrt(s)


@njit(cache=True)
def _most_violated(
    M: FA, fv: tuple[FA, ...], iv: tuple[IA, ...], primal_tol: float, refresh_fraction: float
) -> tuple[int, int]:
    """The most violated row at ``y`` beyond ``primal_tol`` and whether at its upper bound
    (-1: none), screened by the bound on the distance to the reference at the solve's first
    screening, by each row's ``expiry`` along ``y``'s path at the later ones (module
    docstring); all rows computed when more than ``refresh_fraction`` of them are left."""
    m, n = M.shape
    _D, _l, _ls, _d, _x, _xf, _v, _u, y, _w, y_ref, y_last, r, sbu, sbl, slack, expiry, path = fv
    _W, _up, sense, rows, state = iv
    best = primal_tol
    ib = -1
    up = 1
    if state[_REF_VALID] == 1:
        count = 0
        if state[_SCREENS] == 0:  # the solve's first: within delta of a bound at y_ref
            delta = _distance(y, y_ref)
            s_now = 0.0
            for i in range(m):
                inactive = sense[i] == _INACTIVE
                rows[count] = i  # (kept if so: no branch)
                count += (slack[i] < delta) & inactive
                expiry[i] = slack[i] - delta if inactive else np.inf
        else:  # within the path since the first of a bound, at y_ref or at the row's value
            s_now = path[0] + _distance(y, y_last)
            for i in range(m):
                rows[count] = i
                count += expiry[i] <= s_now
        path[0] = s_now
        for j in range(n):
            y_last[j] = y[j]
        state[_SCREENS] += 1
        if count <= refresh_fraction * m:
            state[_DOTS] += count
            for t in range(count):
                i = rows[t]
                e, side = _excess(_dot(M[i], y), sbu[i], sbl[i])
                expiry[i] = s_now - e
                if e > best:
                    best = e
                    ib = i
                    up = side
            return ib, up
    for i in range(m):  # all rows' values, row by row (M is the only matrix a solve reads)
        r[i] = _dot(M[i], y)
    for j in range(n):
        y_ref[j] = y[j]
        y_last[j] = y[j]
    path[0] = 0.0
    state[_REF_VALID] = 1
    state[_SCREENS] = 1
    state[_PASSES] += 1
    for i in range(m):
        e, side = _excess(r[i], sbu[i], sbl[i])
        slack[i] = -e
        expiry[i] = -e if sense[i] == _INACTIVE else np.inf
        if e > best and sense[i] == _INACTIVE:
            best = e
            ib = i
            up = side
    return ib, up


@njit(cache=True)
def _normalised_bounds(
    bu: FA, bl: FA, scale: FA, sbu: FA, sbl: FA, r_ref: FA, slack: FA, primal_tol: float,
    ref_valid: int,
) -> int:  # fmt: skip
    """The normalised bounds ``sbu, sbl`` (``+-inf`` where there is none; an ignored row,
    of scale 0, gets zeros or infinities and is never looked at) and, if ``ref_valid``,
    each row's ``slack`` at the reference. Returns 0, `EXIT_NONFINITE` on a NaN bound, or
    else `EXIT_INFEASIBLE` on crossed bounds."""
    bad = False
    crossed = False
    for i in range(bu.shape[0]):
        b_u = bu[i]
        b_l = bl[i]
        s = scale[i]
        hi = s * b_u if b_u < INF_BOUND else np.inf
        lo = s * b_l if b_l > -INF_BOUND else -np.inf
        bad |= np.isnan(b_u) | np.isnan(b_l)
        crossed |= lo - hi > primal_tol
        sbu[i] = hi
        sbl[i] = lo
        if ref_valid == 1:  # the reference value against the new bounds
            slack[i] = min(hi - r_ref[i], r_ref[i] - lo)
    if bad:
        return EXIT_NONFINITE
    return EXIT_INFEASIBLE if crossed else 0


# ---------------------------------------------------------------------------- the solve
@njit(cache=True, error_model="numpy")
def _ldp_solve(
    M: NDArray[np.float64],  # noqa: N803 - the method's textbook names
    R_inv: NDArray[np.float64],  # noqa: N803
    L: NDArray[np.float64],  # noqa: N803
    scale: NDArray[np.float64],
    f: NDArray[np.float64],
    bu: NDArray[np.float64],
    bl: NDArray[np.float64],
    fw: NDArray[np.float64],
    iw: NDArray[np.int64],
    tol: NDArray[np.float64],
) -> int:
    """One solve from the workspace's working set (see the module docstring).

    Parameters
    ----------
    M : ndarray, shape (m, n)
        The rows in ``u`` (``[I 0; A] R^-1``), each of unit length (zero rows: ``sense``
        `_IGNORED`).
    R_inv : ndarray, shape (n, n)
        ``R^-1``, upper triangular.
    L : ndarray, shape (n + 1, n + 1)
        The working set's factor (updated).
    scale : ndarray, shape (m,)
        ``1 / |row|`` of each row before the normalisation (the bounds' factor).
    f : ndarray, shape (n,)
    bu, bl : ndarray, shape (m,)
        Upper and lower bounds, simple ones first.
    fw, iw : ndarray
        The float and integer workspaces (`_float_views`, `_int_views`; updated: the
        solution ``w``, the working set, the reference values, the state).
    tol : ndarray, shape (4,)
        ``primal_tol`` (a row's normalised violation that adds it), ``dual_tol`` (a
        multiplier's wrong sign that drops it), ``zero_tol`` (a factor pivot below which a
        row depends on the set), the screening's ``refresh_fraction``.

    Returns
    -------
    int
        `EXIT_OPTIMAL`, `EXIT_INFEASIBLE`, `EXIT_ITERLIMIT` or `EXIT_NONFINITE`; the
        iterations in ``state[_ITERATIONS]``.
    """
    m, n = M.shape
    fv = _float_views(fw, n, m)
    iv = _int_views(iw, n, m)
    D, lam, lam_star, d_w, x, xf, v, u, y, w, _yr, _yl, r_ref, sbu, sbl, slack, _ex, _s = fv
    W, upper, sense, _rows, state = iv
    primal_tol, dual_tol, zero_tol, refresh = tol[0], tol[1], tol[2], tol[3]
    state[_ITERATIONS] = 0
    state[_PASSES] = 0
    state[_DOTS] = 0
    limit = state[_LIMIT]
    # v = R^-T f
    for j in range(n):
        v[j] = 0.0
    for i in range(n):
        fi = f[i]
        for j in range(i, n):
            v[j] += R_inv[i, j] * fi
    for j in range(n):
        if not np.isfinite(v[j]):
            return EXIT_NONFINITE
    bad = _normalised_bounds(bu, bl, scale, sbu, sbl, r_ref, slack, primal_tol, state[_REF_VALID])
    if bad != 0:
        return bad
    # the previous working set: a dependent row left over, and rows whose bound is gone, leave
    if state[_SING] >= 0:
        _remove(L, fv, iv, state[_SING], zero_tol)
    for p in range(state[_N_ACTIVE] - 1, -1, -1):
        i = W[p]
        if not abs(sbu[i] if upper[p] == 1 else sbl[i]) < np.inf:
            _remove(L, fv, iv, p, zero_tol)
            if state[_SING] >= 0:
                _remove(L, fv, iv, state[_SING], zero_tol)
    for p in range(state[_N_ACTIVE]):
        i = W[p]
        d_w[p] = (sbu[i] if upper[p] == 1 else sbl[i]) + _dot(M[i], v)
    state[_REUSE] = 0
    state[_SCREENS] = 0

    flag = EXIT_ITERLIMIT
    it = 0
    while it < limit:
        it += 1
        k = state[_N_ACTIVE]
        if state[_SING] >= 0:  # a dependent row: along the null direction
            _null_direction(L, x, lam_star, upper, k)
            r = _blocking(lam, lam_star, upper, k, dual_tol, True)
            if r < 0:
                flag = EXIT_INFEASIBLE
                break
            _remove(L, fv, iv, r, zero_tol)
            continue
        _multipliers(L, D, d_w, xf, x, lam_star, k, state[_REUSE])
        state[_REUSE] = k
        r = _blocking(lam, lam_star, upper, k, dual_tol, False)
        if r >= 0:
            _remove(L, fv, iv, r, zero_tol)
            continue
        for p in range(k):
            lam[p] = lam_star[p]
        _primal(M, W, lam, v, u, y, k)
        i, up = _most_violated(M, fv, iv, primal_tol, refresh)
        if i < 0:
            flag = EXIT_OPTIMAL
            break
        _add(M, L, fv, iv, i, up, 0.0, zero_tol)
    state[_ITERATIONS] = it
    if flag == EXIT_OPTIMAL:
        for i in range(n):  # w = R^-1 y
            w[i] = _dot(R_inv[i, i:], y[i:])
    return flag


@njit(
    "int64(float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1],"
    " float64[::1], float64[::1], float64[::1], float64[::1], int64[::1], float64[::1])",
    cache=True,
    error_model="numpy",
)
def ldp_solve(
    M: NDArray[np.float64],  # noqa: N803 - the method's textbook names
    R_inv: NDArray[np.float64],  # noqa: N803
    L: NDArray[np.float64],  # noqa: N803
    scale: NDArray[np.float64],
    f: NDArray[np.float64],
    bu: NDArray[np.float64],
    bl: NDArray[np.float64],
    fw: NDArray[np.float64],
    iw: NDArray[np.int64],
    tol: NDArray[np.float64],
) -> int:
    """One solve from the workspace's working set, the matrices passed one by one (the
    entry for compiled callers that hold them; `_ldp_solve` documents the arguments)."""
    return _ldp_solve(M, R_inv, L, scale, f, bu, bl, fw, iw, tol)


@njit(
    "int64(float64[::1], float64[::1], int64[::1], float64[::1], float64[::1], float64[::1])",
    cache=True,
)
def ldp_solve_ws(
    mw: NDArray[np.float64],
    fw: NDArray[np.float64],
    iw: NDArray[np.int64],
    f: NDArray[np.float64],
    bu: NDArray[np.float64],
    bl: NDArray[np.float64],
) -> int:
    """One solve from the workspace's working set, the matrices in one array ``mw``
    (`_matrix_views`): six arguments, as `ActiveSetQP.solve` calls it (a compiled call costs
    ~0.1 us an argument from Python)."""
    n, m = f.shape[0], bu.shape[0]
    M, R_inv, L, scale, tol = _matrix_views(mw, n, m)
    return _ldp_solve(M, R_inv, L, scale, f, bu, bl, fw, iw, tol)


@njit(
    "void(float64[:, ::1], float64[:, ::1], float64[::1], int64[::1], int64[::1], int64[::1],"
    " float64)",
    cache=True,
    error_model="numpy",
)
def ldp_start(
    M: NDArray[np.float64],  # noqa: N803
    L: NDArray[np.float64],  # noqa: N803
    fw: NDArray[np.float64],
    iw: NDArray[np.int64],
    rows: NDArray[np.int64],
    upper: NDArray[np.int64],
    zero_tol: float,
) -> None:
    """Empty the working set, then add ``rows`` (at their upper bound where ``upper`` is 1)
    one by one with zero multipliers, leaving out each that depends on those before it (a
    start for the next solve, which fills ``d_W`` from its bounds)."""
    m, n = M.shape
    fv = _float_views(fw, n, m)
    iv = _int_views(iw, n, m)
    _W, _up, sense, _rows, state = iv
    for i in range(m):
        if sense[i] == _ACTIVE:
            sense[i] = _INACTIVE
    state[_N_ACTIVE] = 0
    state[_SING] = -1
    for t in range(rows.shape[0]):
        i = rows[t]
        if sense[i] != _INACTIVE:
            continue
        _add(M, L, fv, iv, i, upper[t], 0.0, zero_tol)
        if state[_SING] >= 0:
            _remove(L, fv, iv, state[_SING], zero_tol)
            state[_SING] = -1


# ---------------------------------------------------------------------------- the workspace
class Snapshot(NamedTuple):
    """A copy of a workspace's state (working set, factor, multipliers, reference)."""

    fw: NDArray[np.float64]
    iw: NDArray[np.int64]
    L: NDArray[np.float64]


class ActiveSetQP:
    """The workspace of one QP's dual active-set solves (see the module docstring).

    Parameters
    ----------
    H : ndarray, shape (n, n)
        Positive definite (symmetrised).
    A : ndarray, shape (mg, n)
        The general rows.
    ms : int
        Variables with simple bounds (the first ``ms``), in [0, n].
    primal_tol : float
        A row joins the working set when violated by more than this, in the row's own unit
        divided by its length in ``u`` (as DAQP's ``primal_tol``), in [1e-14, 1e-3].
    dual_tol : float
        A multiplier of the wrong sign beyond this drops its row, in [0, 1e-3].
    zero_tol : float
        A row whose factor pivot falls below this depends on the working set, in
        [1e-16, 1e-3].
    iteration_limit : int
        Iterations per solve, in [1, 100000] (`set_iteration_limit`).
    refresh_fraction : float
        All rows are computed at a screening that leaves more than this fraction of them, in
        [0, 1] (default `REFRESH_FRACTION`; 0: all at every screening, DAQP's plain search).

    Raises
    ------
    ConfigError
        On shapes that do not fit, a non-finite matrix, ``H`` not positive definite, or a
        setting out of its range.
    """

    def __init__(
        self,
        H: NDArray[np.float64],  # noqa: N803 - textbook names
        A: NDArray[np.float64],  # noqa: N803
        ms: int,
        *,
        primal_tol: float = 1e-7,
        dual_tol: float = 1e-12,
        zero_tol: float = 1e-11,
        iteration_limit: int = 2000,
        refresh_fraction: float = REFRESH_FRACTION,
    ) -> None:
        H = np.asarray(H, dtype=float)
        A = np.asarray(A, dtype=float)
        if H.ndim != 2 or H.shape[0] != H.shape[1] or H.shape[0] < 1:
            raise ConfigError(f"H: shape {H.shape}; expected (n, n) with n >= 1")
        n = H.shape[0]
        if A.ndim != 2 or A.shape[1] != n:
            raise ConfigError(f"A: shape {A.shape}; expected (mg, {n})")
        if isinstance(ms, bool) or not (isinstance(ms, int | np.integer) and 0 <= ms <= n):
            raise ConfigError(f"ms: {ms!r}; allowed an integer in [0, {n}]")
        self.n, self.ms, self.mg = n, int(ms), A.shape[0]
        self.m = self.ms + self.mg
        tol = [
            require_range("primal_tol", primal_tol, 1e-14, 1e-3),
            require_range("dual_tol", dual_tol, 0.0, 1e-3),
            require_range("zero_tol", zero_tol, 1e-16, 1e-3),
            require_range("refresh_fraction", refresh_fraction, 0.0, 1.0),
        ]
        self._mw = np.zeros(matrix_size(n, self.m))
        self._fw = np.zeros(float_size(n, self.m))
        self._iw = np.zeros(int_size(n, self.m), dtype=np.int64)
        self._M, self._R_inv, self._L, self._scale, self._tol = _matrix_views(self._mw, n, self.m)
        self._tol[:] = tol
        views = _float_views(self._fw, n, self.m)
        self._lam, self.w = views[1], views[9]
        self._W, self._upper, self._sense, _rows, self._state = _int_views(self._iw, n, self.m)
        self._state[_SING] = -1
        self.set_iteration_limit(iteration_limit)
        self.set_matrices(H, A)

    # ------------------------------------------------------------------ matrices
    def set_matrices(self, H: NDArray[np.float64], A: NDArray[np.float64]) -> None:  # noqa: N803
        """New ``H`` and rows (same shapes): ``R^-1`` and ``M`` anew; the working set is kept
        where it stays independent (re-factorised), its multipliers start from zero."""
        H = np.asarray(H, dtype=float)
        A = np.asarray(A, dtype=float)
        if H.shape != (self.n, self.n) or A.shape != (self.mg, self.n):
            raise ConfigError(
                f"H, A: shapes {H.shape}, {A.shape}; expected ({self.n}, {self.n}), "
                f"({self.mg}, {self.n})"
            )
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(A))):
            raise ConfigError("H, A: must be finite")
        try:
            R = np.linalg.cholesky(0.5 * (H + H.T)).T  # upper: H = R'R
        except np.linalg.LinAlgError as exc:
            raise ConfigError("H: not positive definite (Cholesky failed)") from exc
        R_inv = np.triu(np.linalg.solve(R, np.eye(self.n)))
        M = np.vstack([R_inv[: self.ms], A @ R_inv])
        norm2 = np.einsum("ij,ij->i", M, M)
        zero = norm2 < self._tol[2]
        scale = 1.0 / np.sqrt(np.where(zero, 1.0, norm2))
        scale[zero] = 0.0
        np.copyto(self._R_inv, R_inv)
        np.copyto(self._M, M * scale[:, None])
        np.copyto(self._scale, scale)
        rows, upper = self.working_set()
        self._sense[:] = np.where(zero, _IGNORED, _INACTIVE)
        self._state[_N_ACTIVE] = 0
        self._state[_SING] = -1
        self._state[_REF_VALID] = 0
        self._state[_MATRICES] += 1
        self.start_from(rows, upper)

    def set_iteration_limit(self, iterations: int) -> None:
        """Iterations per solve, an integer in [1, 100000]."""
        if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer):
            raise ConfigError(f"iterations: expected an integer in [1, 100000], got {iterations!r}")
        self._state[_LIMIT] = int(require_range("iterations", iterations, 1, 100_000))

    @property
    def iteration_limit(self) -> int:
        """Iterations per solve."""
        return int(self._state[_LIMIT])

    # ------------------------------------------------------------------ working set
    def working_set(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The working set's rows and their bounds (1 upper, 0 lower), in the factor's order
        (copies; a dependent row left by an unfinished solve excluded)."""
        k = int(self._state[_N_ACTIVE])
        if self._state[_SING] >= 0:
            k = int(self._state[_SING])
        return self._W[:k].copy(), self._upper[:k].copy()

    def start_from(self, rows: NDArray[np.int64], upper: NDArray[np.int64]) -> None:
        """The next solve starts from the working set ``rows`` (row indices in [0, m), each at
        its upper bound where ``upper`` is 1), zero multipliers; a row that depends on
        those before it is left out."""
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        upper = np.ascontiguousarray(upper, dtype=np.int64)
        if rows.shape != upper.shape or rows.ndim != 1:
            raise ConfigError("rows, upper: expected two 1-D arrays of one length")
        if rows.size and not (rows.min() >= 0 and rows.max() < self.m):
            raise ConfigError(f"rows: row indices must be in [0, {self.m})")
        self._lam[:] = 0.0
        ldp_start(self._M, self._L, self._fw, self._iw, rows, upper, float(self._tol[2]))

    def reset(self) -> None:
        """A cold start: an empty working set."""
        self.start_from(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))

    def snapshot(self) -> Snapshot:
        """A copy of the whole state (to `restore` later; not for the hot path)."""
        return Snapshot(self._fw.copy(), self._iw.copy(), self._L.copy())

    def restore(self, snap: Snapshot) -> None:
        """The state of `snapshot`, in place; the iteration limit stays the current one. A
        snapshot taken before the last `set_matrices` gives its working set, re-factorised on
        the present matrices (zero multipliers), and no reference values."""
        limit, matrices = int(self._state[_LIMIT]), int(self._state[_MATRICES])
        np.copyto(self._fw, snap.fw)
        np.copyto(self._iw, snap.iw)
        np.copyto(self._L, snap.L)
        self._state[_LIMIT] = limit
        if self._state[_MATRICES] != matrices:
            self._state[_MATRICES] = matrices
            self._state[_REF_VALID] = 0
            self._sense[:] = np.where(self._scale == 0.0, _IGNORED, _INACTIVE)
            rows, upper = self.working_set()
            self._state[_N_ACTIVE] = 0
            self._state[_SING] = -1
            self.start_from(rows, upper)

    # ------------------------------------------------------------------ solve
    def solve(
        self, f: NDArray[np.float64], bu: NDArray[np.float64], bl: NDArray[np.float64]
    ) -> int:
        """Solve for ``f`` (shape (n,)) and the bounds (shape (m,), simple ones first), hot from
        the working set the workspace holds. Returns the exit flag (`EXIT_OPTIMAL` ...); the
        solution is `w` (valid after `EXIT_OPTIMAL`), the work `iterations`. Never raises on
        values (contiguous float64 arrays of those shapes are the caller's part)."""
        return int(ldp_solve_ws(self._mw, self._fw, self._iw, f, bu, bl))

    @property
    def iterations(self) -> int:
        """The last solve's iterations."""
        return int(self._state[_ITERATIONS])

    @property
    def row_work(self) -> tuple[int, int]:
        """The last solve's passes over all rows and its single rows' dot products."""
        return int(self._state[_PASSES]), int(self._state[_DOTS])

    @property
    def multipliers(self) -> NDArray[np.float64]:
        """The last solve's multipliers per row (shape (m,); positive: upper bound active,
        negative: lower; in the unscaled rows' units)."""
        out = np.zeros(self.m)
        k = int(self._state[_N_ACTIVE])
        rows = self._W[:k]
        out[rows] = self._lam[:k] * self._scale[rows]
        return out
