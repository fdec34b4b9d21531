"""Parametric hull meshes: a box barge and a merchant-ship form matched to a block coefficient.

Both return a `Hull` (watertight, outward normals, keel at z = 0, x from the aft perpendicular at
x = 0 to the forward perpendicular at x = L, y to port, flat deck at z = depth).

The merchant form (`parametric_hull`)
-------------------------------------
Along the length the hull has a run (aft), a parallel midbody and an entrance (forward). With ``t``
the distance into an end, 0 where the midbody stops and 1 at the perpendicular, and the fullness
exponent ``p`` (the one shape parameter that is solved), every section is

* wall-sided above its bilge, up to the flat deck at ``depth_m``, with half-breadth ``b(x)``;
* a flat bottom of half-width ``c = b - r_y`` at height ``z0(x)`` and a quarter-elliptic bilge of
  radii ``r_y`` (across) and ``r_z`` (up): U-shaped sections.

The end shapes use the fullness function ``G(t, e) = 1 - t**e`` for ``e >= 1`` (tangent to the
midbody) and ``(1 - t)**(1/e)`` for ``e < 1`` (fine, hollow ends), which falls from 1 to 0 over
the end and rises with ``e``. Midbody: ``b = B/2``, ``z0 = 0``, ``r_y = r_z = r`` (the bilge
radius). Entrance: the waterline ``b = B/2 * (e_s + (1 - e_s) G(t, q))`` with
``q = waterline_exponent_ratio * p`` (full waterlines) closes to a narrow stem
(``e_s`` = ``stem_breadth_fraction``); the flat of bottom narrows and the bilge deepens,
``r_y = b - (b - r) G(t, p)``, ``r_z = r + (k_s T - r)(1 - G(t, p))`` (``k_s`` =
``stem_bilge_depth_fraction``), so the forward sections are deep U's. Run: the waterline narrows
only to the transom, ``b = B/2 * (f + (1 - f) G(t, q))`` (``f`` = ``transom_breadth_fraction``),
and the bottom rises to the transom's lower edge, ``z0 = h_tr T (1 - G(t, p))`` (``h_tr`` =
``transom_height_fraction``, < 1: an immersed transom, which with the wide waterline aft gives
the full waterplane of a modern container ship). Every term grows fuller with ``p``, so the
block coefficient at the design draft rises monotonically with ``p`` and brentq finds it in
``p`` in [0.3, 40].

The mesh is symmetric about y = 0 (mirrored vertices and quad diagonals), so KN is odd in heel
and zero upright to rounding. Stations are clustered towards the perpendiculars; the prismatic
midbody needs few. Refining ``n_stations`` and ``n_girth`` converges the tables at second order.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh
from scipy.optimize import brentq

from ship_model.errors import ConfigError, require_range
from ship_model.hull import Hull, _clip_below, _tetra_sums

__all__ = ["box_hull", "parametric_hull"]

_P_BRACKET = (0.3, 40.0)


def _fullness(t: float, e: float) -> float:
    """End fullness 1 -> 0 over t in [0, 1]: ``1 - t**e`` (e >= 1: full, tangent to the midbody)
    or ``(1 - t)**(1/e)`` (e < 1: fine, hollow towards the end); continuous and increasing in e.
    """
    if e >= 1.0:
        return 1.0 - t**e
    return (1.0 - t) ** (1.0 / e)


def box_hull(length_m: float, breadth_m: float, depth_m: float) -> Hull:
    """A rectangular box barge: x in [0, L], y in [-B/2, B/2], z in [0, D].

    Parameters
    ----------
    length_m, breadth_m, depth_m : float
        Length, breadth and depth, m (> 0).
    """
    length = require_range("length_m", length_m, 0.0, None, low_inclusive=False, unit="m")
    breadth = require_range("breadth_m", breadth_m, 0.0, None, low_inclusive=False, unit="m")
    depth = require_range("depth_m", depth_m, 0.0, None, low_inclusive=False, unit="m")
    mesh = trimesh.creation.box(extents=(length, breadth, depth))
    mesh.apply_translation((length / 2.0, 0.0, depth / 2.0))
    return Hull.from_mesh(mesh)


def _section_curve(b: float, z0: float, r_y: float, r_z: float, depth: float, n: int) -> np.ndarray:
    """Half section (y >= 0) from the keel on the centreline to the deck edge, ``n + 1`` points
    equally spaced in arc length; returns shape (n + 1, 2) of (y, z)."""
    r_y = min(r_y, b)
    r_z = min(r_z, 0.98 * (depth - z0))
    c = b - r_y
    theta = np.linspace(0.0, 0.5 * math.pi, 64)
    parts = [
        np.column_stack([np.linspace(0.0, c, 8), np.full(8, z0)]),
        np.column_stack([c + r_y * np.sin(theta), z0 + r_z * (1.0 - np.cos(theta))]),
        np.column_stack([np.full(8, b), np.linspace(z0 + r_z, depth, 8)]),
    ]
    dense = np.concatenate(parts)
    seg = np.hypot(*np.diff(dense, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-12])
    dense = dense[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dense, axis=0).T))])
    target = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(target, s, dense[:, 0]), np.interp(target, s, dense[:, 1])])


def _loop_mesh(xs: np.ndarray, halves: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of the closed hull through station half sections.

    Each station's loop runs starboard deck edge -> keel -> port deck edge (2n + 1 vertices); the
    loops are joined by quads (the last edge, port to starboard deck edge, makes the deck) and
    the two end loops are closed by fans about their centroids.
    """
    loops = []
    for x, half in zip(xs, halves, strict=True):
        y, z = half[:, 0], half[:, 1]
        ys = np.concatenate([-y[:0:-1], y])
        zs = np.concatenate([z[:0:-1], z])
        loops.append(np.column_stack([np.full(ys.size, x), ys, zs]))
    m = loops[0].shape[0]
    ns = len(loops)
    centres = np.array([loops[0].mean(axis=0), loops[-1].mean(axis=0)])
    centres[:, 1] = 0.0  # on the centreline exactly
    verts = np.concatenate(loops + [centres])
    i = np.arange(ns - 1)[:, None]
    k = np.arange(m)[None, :]
    k1 = (k + 1) % m
    v00 = i * m + k
    v01 = i * m + k1
    v10 = (i + 1) * m + k
    v11 = (i + 1) * m + k1
    # Port edges (k >= n) and the flat deck edge get the diagonal v00-v11, starboard edges the
    # mirror image v01-v10, so the mesh is exactly symmetric about y = 0 (a non-planar quad's two
    # triangulations enclose different volumes).
    n = (m - 1) // 2
    stbd = np.broadcast_to(k < n, v00.shape)
    t1 = np.where(stbd[..., None], np.stack([v00, v01, v10], -1), np.stack([v00, v01, v11], -1))
    t2 = np.where(stbd[..., None], np.stack([v01, v11, v10], -1), np.stack([v00, v11, v10], -1))
    quads = np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)])
    c_aft, c_fwd = ns * m, ns * m + 1
    kk = np.arange(m)
    fan_aft = np.column_stack([np.full(m, c_aft), (kk + 1) % m, kk])
    last = (ns - 1) * m
    fan_fwd = np.column_stack([np.full(m, c_fwd), last + kk, last + (kk + 1) % m])
    faces = np.concatenate([quads, fan_aft, fan_fwd])
    tri = verts[faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    if vol < 0.0:
        faces = faces[:, ::-1]
    return verts, faces


class _Form:
    """The geometry of `parametric_hull` for one fullness exponent ``p``."""

    def __init__(
        self,
        length: float,
        breadth: float,
        depth: float,
        draft: float,
        midbody: float,
        entrance: float,
        bilge: float,
        transom_b: float,
        transom_h: float,
        stem_b: float,
        wl_ratio: float,
        stem_rz: float,
        n_stations: int,
        n_girth: int,
    ) -> None:
        self.length, self.breadth, self.depth, self.draft = length, breadth, depth, draft
        self.bilge, self.transom_b, self.transom_h = bilge, transom_b, transom_h
        self.stem_b, self.wl_ratio, self.stem_rz = stem_b, wl_ratio, stem_rz
        self.n_girth = n_girth
        ends = 1.0 - midbody
        self.x_fwd = length * (1.0 - ends * entrance)  # entrance starts here
        self.x_aft = length * ends * (1.0 - entrance)  # run ends here
        n_end = max(3, n_stations)
        s = np.linspace(0.0, 1.0, n_end + 1)
        t = np.sin(0.5 * math.pi * s)  # clustered towards the perpendiculars
        run = self.x_aft * (1.0 - t[::-1])
        ent = self.x_fwd + (length - self.x_fwd) * t
        n_mid = max(1, int(round(n_stations * midbody / max(ends, 1e-9) / 4.0)))
        mid = np.linspace(self.x_aft, self.x_fwd, n_mid + 1)
        xs = np.concatenate([run, mid[1:], ent[1:]])
        self.xs = np.unique(xs)

    def section(self, x: float, p: float) -> tuple[float, float, float, float]:
        """(b, z0, r_y, r_z) at station x."""
        half = self.breadth / 2.0
        r = self.bilge
        q = self.wl_ratio * p
        if x > self.x_fwd:
            t = (x - self.x_fwd) / (self.length - self.x_fwd)
            b = half * (self.stem_b + (1.0 - self.stem_b) * _fullness(t, q))
            g = _fullness(t, p)
            r_y = b - (b - r) * g if b > r else b
            r_z = r + (self.stem_rz * self.draft - r) * (1.0 - g)
            return b, 0.0, r_y, r_z
        if x < self.x_aft and self.x_aft > 0.0:
            t = (self.x_aft - x) / self.x_aft
            b = half * (self.transom_b + (1.0 - self.transom_b) * _fullness(t, q))
            z0 = self.transom_h * self.draft * (1.0 - _fullness(t, p))
            return b, z0, r, r
        return half, 0.0, r, r

    def vertices_faces(self, p: float) -> tuple[np.ndarray, np.ndarray]:
        halves = []
        for x in self.xs:
            b, z0, r_y, r_z = self.section(float(x), p)
            halves.append(_section_curve(b, z0, r_y, r_z, self.depth, self.n_girth))
        return _loop_mesh(self.xs, halves)

    def block_coefficient(self, p: float) -> float:
        verts, faces = self.vertices_faces(p)
        tri = verts[faces]
        part = _clip_below(tri, tri[:, :, 2] - self.draft)
        vol, _ = _tetra_sums(part, np.array([0.0, 0.0, self.draft]))
        return vol / (self.length * self.breadth * self.draft)


def parametric_hull(
    length_m: float,
    breadth_m: float,
    depth_m: float,
    draft_m: float,
    block_coefficient: float,
    *,
    parallel_midbody_fraction: float | None = None,
    entrance_fraction: float = 0.55,
    bilge_radius_m: float | None = None,
    transom_breadth_fraction: float = 0.8,
    transom_height_fraction: float = 0.85,
    stem_breadth_fraction: float = 0.01,
    waterline_exponent_ratio: float = 2.0,
    stem_bilge_depth_fraction: float = 1.0,
    n_stations: int = 30,
    n_girth: int = 24,
) -> Hull:
    """A merchant-ship hull (see the module docstring) with a given block coefficient.

    The fullness exponent is solved with brentq so that ``V(T) / (L B T)`` on the mesh equals
    ``block_coefficient`` (brentq on the exponent, far tighter than 1e-4).

    Parameters
    ----------
    length_m : float
        Length between perpendiculars, m (> 0); the mesh spans x in [0, L].
    breadth_m : float
        Moulded breadth, m (> 0).
    depth_m : float
        Moulded depth to the flat deck, m (> draft_m).
    draft_m : float
        Design draft at which the block coefficient holds, m, in (0, depth_m).
    block_coefficient : float
        Target block coefficient at ``draft_m``, in (0.35, 0.95).
    parallel_midbody_fraction : float, optional
        Length of the parallel midbody / L, in [0, 0.8]; default ``clip(2.5 (Cb - 0.64), 0,
        0.5)``.
    entrance_fraction : float
        Share of the non-parallel length taken by the entrance (the rest is the run), (0, 1).
    bilge_radius_m : float, optional
        Midship bilge radius, m, in (0, min(B/2, draft)); default ``min(0.09 B, 0.4 T)``.
    transom_breadth_fraction : float
        Transom half-breadth / (B/2), in [0.05, 1].
    transom_height_fraction : float
        Height of the transom's lower edge / draft, in [0, 1.5].
    stem_breadth_fraction : float
        Half-breadth at the forward perpendicular / (B/2), in (0, 0.2].
    waterline_exponent_ratio : float
        Waterline exponent / section exponent, in [0.5, 4]; > 1 gives fuller waterlines.
    stem_bilge_depth_fraction : float
        Vertical bilge radius at the stem / draft, in (0, 1.5].
    n_stations : int
        Stations in each end (entrance, run), >= 3; the midbody gets proportionally fewer.
    n_girth : int
        Points along each half girth, keel to deck edge, >= 6.

    Returns
    -------
    Hull

    Raises
    ------
    ConfigError
        Naming the argument, for an argument outside its range or a block coefficient the
        form cannot reach with the other arguments.
    """
    length = require_range("length_m", length_m, 0.0, None, low_inclusive=False, unit="m")
    breadth = require_range("breadth_m", breadth_m, 0.0, None, low_inclusive=False, unit="m")
    depth = require_range("depth_m", depth_m, 0.0, None, low_inclusive=False, unit="m")
    draft = require_range(
        "draft_m", draft_m, 0.0, depth, low_inclusive=False, high_inclusive=False, unit="m"
    )
    cb = require_range(
        "block_coefficient",
        block_coefficient,
        0.35,
        0.95,
        low_inclusive=False,
        high_inclusive=False,
    )
    if parallel_midbody_fraction is None:
        midbody = min(max(2.5 * (cb - 0.64), 0.0), 0.5)
    else:
        midbody = require_range("parallel_midbody_fraction", parallel_midbody_fraction, 0.0, 0.8)
    entrance = require_range(
        "entrance_fraction",
        entrance_fraction,
        0.0,
        1.0,
        low_inclusive=False,
        high_inclusive=False,
    )
    if bilge_radius_m is None:
        bilge = min(0.09 * breadth, 0.4 * draft)
    else:
        bilge = require_range(
            "bilge_radius_m",
            bilge_radius_m,
            0.0,
            min(breadth / 2.0, draft),
            low_inclusive=False,
            high_inclusive=False,
            unit="m",
        )
    transom_b = require_range("transom_breadth_fraction", transom_breadth_fraction, 0.05, 1.0)
    transom_h = require_range("transom_height_fraction", transom_height_fraction, 0.0, 1.5)
    if transom_h * draft >= 0.9 * depth:
        raise ConfigError(
            f"transom_height_fraction: {transom_h:g} puts the transom's lower edge at "
            f"{transom_h * draft:g} m, must be below 0.9 * depth_m = {0.9 * depth:g} m"
        )
    stem_b = require_range(
        "stem_breadth_fraction", stem_breadth_fraction, 0.0, 0.2, low_inclusive=False
    )
    wl_ratio = require_range("waterline_exponent_ratio", waterline_exponent_ratio, 0.5, 4.0)
    stem_rz = require_range(
        "stem_bilge_depth_fraction", stem_bilge_depth_fraction, 0.0, 1.5, low_inclusive=False
    )
    for name, value, low in (("n_stations", n_stations, 3), ("n_girth", n_girth, 6)):
        if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < low:
            raise ConfigError(f"{name}: must be an integer >= {low}, got {value!r}")

    form = _Form(
        length=length,
        breadth=breadth,
        depth=depth,
        draft=draft,
        midbody=midbody,
        entrance=entrance,
        bilge=bilge,
        transom_b=transom_b,
        transom_h=transom_h,
        stem_b=stem_b,
        wl_ratio=wl_ratio,
        stem_rz=stem_rz,
        n_stations=int(n_stations),
        n_girth=int(n_girth),
    )
    p_lo, p_hi = _P_BRACKET
    cb_lo, cb_hi = form.block_coefficient(p_lo), form.block_coefficient(p_hi)
    if not cb_lo < cb < cb_hi:
        raise ConfigError(
            f"block_coefficient: {cb:g} is outside the range ({cb_lo:.4f}, {cb_hi:.4f}) this "
            "form reaches with the other arguments (change parallel_midbody_fraction or the "
            "bilge radius)"
        )
    p = brentq(lambda x: form.block_coefficient(x) - cb, p_lo, p_hi, xtol=1e-10, rtol=1e-12)
    verts, faces = form.vertices_faces(p)
    return Hull.from_mesh(trimesh.Trimesh(verts, faces, process=False))
