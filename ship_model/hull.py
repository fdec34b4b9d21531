"""Hull geometry and hydrostatics from a closed triangle mesh.

A `Hull` wraps a watertight `trimesh.Trimesh` in ship axes (see the `ship_model` package
docstring): **x** forward from the aft perpendicular, **y** to port, **z** up from the keel.
Every quantity is computed exactly for the polygonal mesh by clipping its triangles at the
waterplane and summing signed tetrahedra whose apex lies *on* the waterplane, so the (unknown)
waterplane cap contributes nothing and never has to be triangulated.

Requirements on the mesh
------------------------
* **Watertight and consistently wound**: every edge is shared by exactly two faces, normals
  point outwards, so the enclosed volume is positive. Open meshes (a half hull, a hull without a
  deck or transom) are refused with `ConfigError`: the hull must be closed by its deck.
* **Axes**: x and y are taken as given: the mesh's x origin is the aft perpendicular and
  y = 0 is the centreline (KN is measured about the keel point K at y = 0, z = 0).
* **Keel**: the mesh is translated vertically so that its lowest point is at z = 0 (the keel);
  the shift is logged at INFO level. A mesh already with its keel at z = 0 is not moved.

Formulas (s = (p - o).u, o on the waterplane, u the earth "up" in ship axes)
---------------------------------------------------------------------------
* Submerged volume and first moments: sum over the submerged (clipped) triangles ``(a, b, c)``
  of the signed tetrahedra ``(o, a, b, c)``: ``V = sum (a-o).((b-o)x(c-o))/6`` and
  ``int x dV = sum V_t (o + a + b + c)/4``; the waterplane cap, coplanar with ``o``, adds 0.
* Waterplane (upright, u = e_z) by the divergence theorem over the submerged hull surface S
  (outward normal n, the cap's normal is +u):
  ``A_wp = -int_S (u.n) dA`` and for horizontal i, j ``int_cap x_i x_j dA = -int_S x_i x_j
  (u.n) dA``; these are integrated exactly on each flat triangle (edge-midpoint rule).
"""

from __future__ import annotations

import logging
import math
import os
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
import tomli_w
import trimesh
from scipy.optimize import brentq

from ship_model.constants import RHO_SEAWATER_KG_M3
from ship_model.errors import ConfigError, require_finite, require_range
from ship_model.ranges import RangeTable, check_fields, interval
from ship_model.shipfile import WATER_DENSITY_RANGE

__all__ = ["Hull", "Hydrostatics"]

logger = logging.getLogger(__name__)

_PLANE_CACHE_SIZE = 8
_CONDITION_KEYS = ("displacement_t", "kg_m", "free_surface_moment_t_m", "tcg_m", "lcg_m")


@dataclass(frozen=True)
class Hydrostatics:
    """Upright, level-keel hydrostatics at one draft (SI; lengths from the keel and the AP).

    Parameters
    ----------
    draft_m : float
        Draft above the keel, m (> 0).
    volume_m3 : float
        Submerged (moulded) volume, m^3 (> 0).
    displacement_kg : float
        ``rho * volume_m3``, kg (> 0).
    kb_m : float
        Height of the centre of buoyancy above the keel, m.
    bm_m : float
        Transverse metacentric radius ``I_T / V``, m (``I_T`` about the waterplane's centroid).
    km_m : float
        Transverse metacentre above the keel, ``kb_m + bm_m``, m.
    waterplane_area_m2 : float
        Waterplane area, m^2 (> 0).
    tpc_t_cm : float
        Tonnes per centimetre immersion, ``rho * A_wp * 0.01 / 1000``, t/cm (> 0).
    lcb_m : float
        Longitudinal centre of buoyancy from the AP, m.
    lcf_m : float
        Longitudinal centre of flotation (waterplane centroid) from the AP, m.
    bml_m : float
        Longitudinal metacentric radius ``I_L / V`` (``I_L`` about the LCF), m.
    kml_m : float
        Longitudinal metacentre above the keel, ``kb_m + bml_m``, m.
    """

    draft_m: float
    volume_m3: float
    displacement_kg: float
    kb_m: float
    bm_m: float
    km_m: float
    waterplane_area_m2: float
    tpc_t_cm: float
    lcb_m: float
    lcf_m: float
    bml_m: float
    kml_m: float

    _RANGES: ClassVar[RangeTable] = {
        **dict.fromkeys(
            ("draft_m", "volume_m3", "displacement_kg", "waterplane_area_m2", "tpc_t_cm"),
            interval("(0, inf)"),
        ),
        **dict.fromkeys(
            ("kb_m", "bm_m", "km_m", "lcb_m", "lcf_m", "bml_m", "kml_m"), interval("(-inf, inf)")
        ),
    }

    def __post_init__(self) -> None:
        check_fields(self, "", self._RANGES)


def _check_density(water_density_kg_m3: float) -> float:
    return WATER_DENSITY_RANGE.check("water_density_kg_m3", water_density_kg_m3)


def _clip_below(tri: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Clip triangles to their part with ``s < 0`` (s linear on each triangle).

    Parameters
    ----------
    tri : ndarray, shape (n, 3, 3)
        Triangles (vertex, coordinate), outward wound.
    s : ndarray, shape (n, 3)
        Signed distance of each vertex from the cutting plane (negative below).

    Returns
    -------
    ndarray, shape (m, 3, 3)
        The parts below the plane as triangles with the original winding.
    """
    below = s < 0.0
    nb = below.sum(axis=1)
    out = [tri[nb == 3]]
    rng = np.arange(3)
    for count in (1, 2):
        sel = nb == count
        if not np.any(sel):
            continue
        t, ss, bb = tri[sel], s[sel], below[sel]
        # Roll each triangle (a cyclic shift keeps its winding) so that vertex 0 is the lone
        # vertex: the one below the plane (count 1) or the one above it (count 2).
        k = np.argmax(bb, axis=1) if count == 1 else np.argmin(bb, axis=1)
        idx = (k[:, None] + rng[None, :]) % 3
        t = np.take_along_axis(t, idx[:, :, None], axis=1)
        ss = np.take_along_axis(ss, idx, axis=1)
        a, b, c = t[:, 0], t[:, 1], t[:, 2]
        sa, sb, sc = ss[:, 0:1], ss[:, 1:2], ss[:, 2:3]
        # sa and sb (sc) have opposite signs (or sb = 0), so sa - sb != 0.
        p_ab = a + (sa / (sa - sb)) * (b - a)
        p_ac = a + (sa / (sa - sc)) * (c - a)
        if count == 1:
            out.append(np.stack([a, p_ab, p_ac], axis=1))
        else:
            out.append(np.stack([p_ab, b, c], axis=1))
            out.append(np.stack([p_ab, c, p_ac], axis=1))
    return np.concatenate(out, axis=0)


def _tetra_sums(tri: np.ndarray, o: np.ndarray) -> tuple[float, np.ndarray]:
    """Volume and first moment of the tetrahedra ``(o, a, b, c)`` summed over triangles."""
    a = tri[:, 0] - o
    b = tri[:, 1] - o
    c = tri[:, 2] - o
    v = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    vol = float(v.sum())
    moment = (v[:, None] * (a + b + c)).sum(axis=0) / 4.0 + vol * o
    return vol, moment


class _InclinedWaterplane:
    """Submerged volume and centroid for the waterplanes ``p.u = h`` of one direction ``u``.

    Triangles wholly below the plane are summed with prefix sums (sorted by their highest
    vertex), using the exact expansion of the tetrahedron ``(o, a, b, c)`` in the apex ``o``:
    ``6 V_t = D - 2 o.A`` with ``D = a.(b x c)``, ``A = (b-a)x(c-a)/2``, and
    ``24 int_t x dV = (D - 2 o.A)(o + S)``, ``S = a + b + c``. Only triangles cut by the plane
    are clipped, so one evaluation costs O(cut triangles).
    """

    def __init__(self, tri: np.ndarray, u: np.ndarray) -> None:
        self.u = u
        s0 = tri @ u  # (n, 3)
        smax = s0.max(axis=1)
        order = np.argsort(smax, kind="stable")
        self.tri = tri[order]
        self.s0 = s0[order]
        self.smax = smax[order]
        self.smin = self.s0.min(axis=1)
        self.h_low = float(self.smin.min())
        self.h_high = float(self.smax.max())
        a, b, c = self.tri[:, 0], self.tri[:, 1], self.tri[:, 2]
        d = np.einsum("ij,ij->i", a, np.cross(b, c))
        area = 0.5 * np.cross(b - a, c - a)
        ssum = a + b + c

        def prefix(x: np.ndarray) -> np.ndarray:
            z = np.zeros((1,) + x.shape[1:])
            return np.concatenate([z, np.cumsum(x, axis=0)], axis=0)

        self.cd = prefix(d)
        self.cds = prefix(d[:, None] * ssum)
        self.ca = prefix(area)
        self.csa = prefix(ssum[:, :, None] * area[:, None, :])

    def volume_and_moment(self, h: float) -> tuple[float, np.ndarray]:
        o = h * self.u
        n_full = int(np.searchsorted(self.smax, h, side="left"))
        d, ds, a, sa = self.cd[n_full], self.cds[n_full], self.ca[n_full], self.csa[n_full]
        oa = float(o @ a)
        vol = (float(d) - 2.0 * oa) / 6.0
        moment = (o * float(d) + ds - 2.0 * o * oa - 2.0 * (sa @ o)) / 24.0
        tail = slice(n_full, None)
        cut = np.nonzero(self.smin[tail] < h)[0] + n_full
        if cut.size:
            part = _clip_below(self.tri[cut], self.s0[cut] - h)
            v_cut, m_cut = _tetra_sums(part, o)
            vol += v_cut
            moment = moment + m_cut
        return vol, moment

    def solve_level(self, volume_m3: float) -> float:
        """Waterplane level h with the submerged volume ``volume_m3`` (brentq)."""

        def f(h: float) -> float:
            return self.volume_and_moment(h)[0] - volume_m3

        span = self.h_high - self.h_low
        return float(
            brentq(f, self.h_low, self.h_high, xtol=1e-12 * span, rtol=4.0 * np.finfo(float).eps)
        )


def _kn_at(plane: _InclinedWaterplane, volume_m3: float, heel: float) -> float:
    """KN = B_z sin(phi) - B_y cos(phi) at the level holding ``volume_m3`` (free sinkage)."""
    h = plane.solve_level(volume_m3)
    vol, moment = plane.volume_and_moment(h)
    b_y, b_z = moment[1] / vol, moment[2] / vol
    return float(b_z * math.sin(heel) - b_y * math.cos(heel))


class Hull:
    """A closed hull mesh in ship axes with its hydrostatics and KN cross curves.

    Use `Hull.from_mesh` or `Hull.from_stl`; see the module docstring for what is required of
    the mesh (watertight, closed by a deck, outward normals; keel moved to z = 0).

    Attributes
    ----------
    mesh : trimesh.Trimesh
        A copy of the mesh, keel at z = 0 (do not modify it).
    length_m, breadth_m, depth_m : float
        Extents of the mesh in x, y and z (depth = highest point above the keel).
    volume_m3 : float
        Volume enclosed by the mesh (the hull up to its deck), m^3.
    """

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        if not isinstance(mesh, trimesh.Trimesh):
            raise ConfigError(f"mesh: expected a trimesh.Trimesh, got {type(mesh).__name__}")
        if len(mesh.faces) < 4:
            raise ConfigError(f"mesh: has {len(mesh.faces)} faces, a closed hull needs >= 4")
        if not np.all(np.isfinite(mesh.vertices)):
            raise ConfigError("mesh: vertices contain non-finite coordinates")
        if not mesh.is_watertight:
            edges = mesh.edges_sorted
            _, counts = np.unique(edges, axis=0, return_counts=True)
            n_open = int(np.sum(counts != 2))
            raise ConfigError(
                f"mesh: not watertight ({n_open} edges not shared by exactly two faces); "
                "the hull must be closed (deck, transom, stem) with no holes"
            )
        if not mesh.is_winding_consistent:
            raise ConfigError("mesh: face winding is inconsistent (normals must all point out)")
        volume = float(mesh.volume)
        if not volume > 0.0:
            raise ConfigError(
                f"mesh: enclosed volume is {volume:g} m^3, must be > 0 "
                "(faces wound inwards? invert the mesh)"
            )
        mesh = mesh.copy()
        z_keel = float(mesh.vertices[:, 2].min())
        if z_keel != 0.0:
            logger.info("hull mesh translated by %.6g m in z to put the keel at z = 0", -z_keel)
            mesh.apply_translation([0.0, 0.0, -z_keel])
        self._mesh = mesh
        self._tri = np.ascontiguousarray(mesh.triangles, dtype=float)
        lo, hi = mesh.bounds
        self._length_m = float(hi[0] - lo[0])
        self._breadth_m = float(hi[1] - lo[1])
        self._depth_m = float(hi[2])
        self._volume_m3 = volume
        self._x_min = float(lo[0])
        if abs(hi[1] + lo[1]) > 1e-3 * self._breadth_m:
            logger.warning(
                "hull mesh is off-centre: y spans [%.4g, %.4g] m; y = 0 is taken as the centreline",
                lo[1],
                hi[1],
            )
        # A few inclined waterplanes (about 240 bytes per face each) kept for repeated calls.
        self._planes: OrderedDict[float, _InclinedWaterplane] = OrderedDict()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh) -> Hull:
        """Make a hull from a trimesh mesh in ship axes (see the module docstring)."""
        return cls(mesh)

    @classmethod
    def from_stl(cls, path: str | os.PathLike[str], *, scale_to_m: float = 1.0) -> Hull:
        """Read a hull from an STL (or any mesh file trimesh reads) in ship axes.

        Parameters
        ----------
        path : str or PathLike
            Mesh file; duplicate vertices are merged on load.
        scale_to_m : float
            Factor from the file's length unit to metres (e.g. 0.001 for mm), > 0.
        """
        scale = require_range("scale_to_m", scale_to_m, 0.0, None, low_inclusive=False)
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"path: mesh file {str(p)!r} does not exist")
        try:
            mesh = trimesh.load(p, force="mesh", process=True)
        except Exception as exc:  # trimesh raises many types on malformed files
            raise ConfigError(f"path: could not read mesh file {str(p)!r}: {exc}") from exc
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ConfigError(f"path: {str(p)!r} holds no triangle mesh")
        if scale != 1.0:
            mesh.apply_scale(scale)
        return cls(mesh)

    # ------------------------------------------------------------------ properties
    @property
    def mesh(self) -> trimesh.Trimesh:
        return self._mesh

    @property
    def length_m(self) -> float:
        return self._length_m

    @property
    def breadth_m(self) -> float:
        return self._breadth_m

    @property
    def depth_m(self) -> float:
        return self._depth_m

    @property
    def volume_m3(self) -> float:
        return self._volume_m3

    def __repr__(self) -> str:
        return (
            f"Hull(length_m={self._length_m:.4g}, breadth_m={self._breadth_m:.4g}, "
            f"depth_m={self._depth_m:.4g}, faces={len(self._tri)})"
        )

    # ------------------------------------------------------------------ upright hydrostatics
    def _plane(self, heel_rad: float, *, cache: bool = True) -> _InclinedWaterplane:
        key = float(heel_rad)
        plane = self._planes.get(key)
        if plane is not None:
            self._planes.move_to_end(key)
            return plane
        u = np.array([0.0, math.sin(key), math.cos(key)])
        plane = _InclinedWaterplane(self._tri, u)
        if cache:
            self._planes[key] = plane
            while len(self._planes) > _PLANE_CACHE_SIZE:
                self._planes.popitem(last=False)
        return plane

    def _check_draft(self, draft_m: float) -> float:
        return require_range(
            "draft_m",
            draft_m,
            0.0,
            self._depth_m,
            low_inclusive=False,
            high_inclusive=False,
            unit="m",
        )

    def _check_displacement(self, displacement_kg: float, rho: float) -> float:
        return require_range(
            "displacement_kg",
            displacement_kg,
            0.0,
            rho * self._volume_m3,
            low_inclusive=False,
            high_inclusive=False,
            unit="kg",
        )

    def volume_at_draft_m3(self, draft_m: float) -> float:
        """Upright submerged volume at ``draft_m`` (m above the keel), m^3."""
        t = self._check_draft(draft_m)
        return self._plane(0.0).volume_and_moment(t)[0]

    def hydrostatics(
        self, draft_m: float, *, water_density_kg_m3: float = RHO_SEAWATER_KG_M3
    ) -> Hydrostatics:
        """Upright, level-keel hydrostatics at a draft.

        Parameters
        ----------
        draft_m : float
            Draft above the keel, m, in (0, depth_m).
        water_density_kg_m3 : float
            Water density, kg/m^3, in [990, 1050].
        """
        t = self._check_draft(draft_m)
        rho = _check_density(water_density_kg_m3)
        tri = self._tri
        part = _clip_below(tri, tri[:, :, 2] - t)
        o = np.array([0.0, 0.0, t])
        vol, moment = _tetra_sums(part, o)
        if not vol > 0.0:
            raise ConfigError(f"draft_m: {t:g} m gives no submerged volume")
        cob = moment / vol
        # Waterplane by the divergence theorem: int_cap f dA = -int_S f n_z dA for f(x, y).
        a, b, c = part[:, 0], part[:, 1], part[:, 2]
        nz_area = 0.5 * np.cross(b - a, c - a)[:, 2]
        cen = (a + b + c) / 3.0
        mids = np.stack([(a + b) / 2.0, (b + c) / 2.0, (c + a) / 2.0], axis=1)
        area = -float(nz_area.sum())
        if not area > 0.0:
            raise ConfigError(f"draft_m: {t:g} m gives no waterplane")
        mx = -float(nz_area @ cen[:, 0])
        my = -float(nz_area @ cen[:, 1])
        ixx = -float(nz_area @ np.mean(mids[:, :, 0] ** 2, axis=1))
        iyy = -float(nz_area @ np.mean(mids[:, :, 1] ** 2, axis=1))
        lcf = mx / area
        tcf = my / area
        i_t = iyy - area * tcf**2
        i_l = ixx - area * lcf**2
        bm = i_t / vol
        bml = i_l / vol
        kb = float(cob[2])
        return Hydrostatics(
            draft_m=t,
            volume_m3=vol,
            displacement_kg=rho * vol,
            kb_m=kb,
            bm_m=bm,
            km_m=kb + bm,
            waterplane_area_m2=area,
            tpc_t_cm=rho * area * 0.01 / 1000.0,
            lcb_m=float(cob[0]),
            lcf_m=lcf,
            bml_m=bml,
            kml_m=kb + bml,
        )

    def draft_for_displacement_m(
        self, displacement_kg: float, *, water_density_kg_m3: float = RHO_SEAWATER_KG_M3
    ) -> float:
        """Upright, level-keel draft (m above the keel) at which the hull displaces a mass.

        Raises
        ------
        ConfigError
            If the displacement is not in (0, rho * enclosed volume).
        """
        rho = _check_density(water_density_kg_m3)
        disp = self._check_displacement(displacement_kg, rho)
        return self._plane(0.0).solve_level(disp / rho)

    # ------------------------------------------------------------------ cross curves
    def _kn_one(self, volume_m3: float, heel: float, *, cache: bool = True) -> float:
        return _kn_at(self._plane(heel, cache=cache), volume_m3, heel)

    def kn_m(
        self,
        displacement_kg: float,
        heel_rad: npt.ArrayLike,
        *,
        water_density_kg_m3: float = RHO_SEAWATER_KG_M3,
    ) -> np.ndarray:
        """KN cross-curve values at one displacement, free sinkage, **trim held** (level keel).

        For each heel the waterplane ``p.u = h`` with ``u = (0, sin phi, cos phi)`` (earth up
        in ship axes; positive heel lifts port) is moved until the submerged volume equals
        ``displacement / rho`` (brentq on a bracket spanning the whole hull); then
        ``KN = B_z sin(phi) - B_y cos(phi)`` with B the centroid of the submerged volume.
        KN > 0 for phi > 0 and is odd in heel for a hull symmetric about y = 0. The keel stays
        level (no trim is allowed to develop), which is exact for a hull symmetric fore and aft
        and the usual booklet simplification otherwise.

        Parameters
        ----------
        displacement_kg : float
            Displacement, kg, in (0, rho * enclosed volume).
        heel_rad : float or array_like, shape (n,)
            Heel angles, rad (any sign; |heel| <= pi).
        water_density_kg_m3 : float
            Water density, kg/m^3.

        Returns
        -------
        ndarray, shape of ``heel_rad``
            KN, m.
        """
        rho = _check_density(water_density_kg_m3)
        disp = self._check_displacement(displacement_kg, rho)
        heels = np.asarray(heel_rad, dtype=float)
        if not np.all(np.isfinite(heels)) or np.any(np.abs(heels) > math.pi):
            raise ConfigError("heel_rad: must be finite and within [-pi, pi]")
        flat = heels.reshape(-1)
        cache = flat.size <= _PLANE_CACHE_SIZE
        out = np.array([self._kn_one(disp / rho, float(h), cache=cache) for h in flat])
        return out.reshape(heels.shape)

    def cross_curves(
        self,
        displacements_kg: npt.ArrayLike,
        heels_rad: npt.ArrayLike,
        *,
        water_density_kg_m3: float = RHO_SEAWATER_KG_M3,
    ) -> np.ndarray:
        """KN table (trim held, free sinkage; see `kn_m`).

        Parameters
        ----------
        displacements_kg : array_like, shape (n_disp,)
            Displacements, kg.
        heels_rad : array_like, shape (n_heel,)
            Heel angles, rad.
        water_density_kg_m3 : float
            Water density, kg/m^3.

        Returns
        -------
        ndarray, shape (n_disp, n_heel)
            KN, m.
        """
        disps = np.atleast_1d(np.asarray(displacements_kg, dtype=float))
        heels = np.atleast_1d(np.asarray(heels_rad, dtype=float))
        if disps.ndim != 1 or heels.ndim != 1:
            raise ConfigError("displacements_kg, heels_rad: must be 1-D arrays")
        rho = _check_density(water_density_kg_m3)
        volumes = [self._check_displacement(float(d), rho) / rho for d in disps]
        if not np.all(np.isfinite(heels)) or np.any(np.abs(heels) > math.pi):
            raise ConfigError("heels_rad: must be finite and within [-pi, pi]")
        out = np.empty((disps.size, heels.size))
        for j, heel in enumerate(heels):
            plane = self._plane(float(heel), cache=False)
            for i, vol in enumerate(volumes):
                out[i, j] = _kn_at(plane, vol, float(heel))
        return out

    # ------------------------------------------------------------------ ship file
    def to_ship_toml(
        self,
        path: str | os.PathLike[str],
        *,
        name: str,
        condition: Mapping[str, float],
        drafts_m: Sequence[float] | np.ndarray,
        displacements_kg: Sequence[float] | np.ndarray,
        heels_deg: Sequence[float] | np.ndarray,
        water_density_kg_m3: float = RHO_SEAWATER_KG_M3,
        length_m: float | None = None,
        breadth_m: float | None = None,
        depth_m: float | None = None,
        synthetic: bool = True,
        description: str | None = None,
        generated_by: str | None = None,
    ) -> dict[str, Any]:
        """Write a ship file (the format of `ship_model.shipfile`) from this hull.

        Parameters
        ----------
        path : str or PathLike
            Output TOML file (overwritten).
        name : str
            Ship name, ``[ship] name``.
        condition : mapping
            The ``[condition]`` table in file units: ``displacement_t`` and ``kg_m`` required;
            ``free_surface_moment_t_m``, ``tcg_m``, ``lcg_m`` optional.
        drafts_m : array_like, shape (n,)
            Drafts of the hydrostatic table, m, strictly increasing, in (0, depth), n >= 2.
        displacements_kg : array_like, shape (m,)
            Displacements of the cross-curve rows, kg, strictly increasing, m >= 2.
        heels_deg : array_like, shape (k,)
            Heels of the cross-curve columns, deg, strictly increasing from 0 to >= 60.
        water_density_kg_m3 : float
            Water density, kg/m^3.
        length_m, breadth_m, depth_m : float, optional
            Particulars written to ``[ship]`` (default: the mesh's extents). Pass Lpp here
            when the mesh extends beyond the perpendiculars.
        synthetic : bool
            ``[ship] synthetic`` (default True: the tables are computed, not from a booklet).
        description, generated_by : str, optional
            Free text for ``[ship]``.

        Returns
        -------
        dict
            The document written (plain Python types).
        """
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"name: must be a non-empty string, got {name!r}")
        rho = _check_density(water_density_kg_m3)
        drafts = _increasing("drafts_m", drafts_m, min_len=2)
        for t in drafts:
            self._check_draft(float(t))
        disps = _increasing("displacements_kg", displacements_kg, min_len=2)
        for d in disps:
            self._check_displacement(float(d), rho)
        heels = _increasing("heels_deg", heels_deg, min_len=2)
        if heels[0] != 0.0:
            raise ConfigError(f"heels_deg: must start at 0, starts at {heels[0]:g}")
        if heels[-1] < 60.0:
            raise ConfigError(f"heels_deg: must reach at least 60 deg, ends at {heels[-1]:g}")
        if heels[-1] > 180.0:
            raise ConfigError(f"heels_deg: must not exceed 180 deg, ends at {heels[-1]:g}")
        particulars = {}
        for key, value, default in (
            ("length_m", length_m, self._length_m),
            ("breadth_m", breadth_m, self._breadth_m),
            ("depth_m", depth_m, self._depth_m),
        ):
            v = default if value is None else value
            particulars[key] = require_range(key, v, 0.0, None, low_inclusive=False, unit="m")

        hyd = [self.hydrostatics(float(t), water_density_kg_m3=rho) for t in drafts]
        table_t = [h.displacement_kg / 1000.0 for h in hyd]
        cond = _condition_table(condition, table_t[0], table_t[-1])

        kn = self.cross_curves(disps, np.radians(heels), water_density_kg_m3=rho)
        kn0 = kn[:, 0]
        if np.max(np.abs(kn0)) > 1e-3 * self._breadth_m:
            raise ConfigError(
                f"mesh: KN at zero heel is {np.max(np.abs(kn0)):.4g} m (the hull is not "
                "symmetric about y = 0); the ship file needs kn = 0 at heel 0"
            )
        kn[:, 0] = 0.0

        ship: dict[str, Any] = {"name": name, "synthetic": bool(synthetic)}
        if description is not None:
            ship["description"] = str(description)
        if generated_by is not None:
            ship["generated_by"] = str(generated_by)
        ship.update({k: _r(v, 4) for k, v in particulars.items()})
        ship["water_density_kg_m3"] = _r(rho, 3)
        ship["kn_trim"] = "held"
        doc: dict[str, Any] = {
            "ship": ship,
            "condition": cond,
            "hydrostatics": {
                "draft_m": [_r(h.draft_m, 4) for h in hyd],
                "displacement_t": [_r(d, 3) for d in table_t],
                "kb_m": [_r(h.kb_m, 4) for h in hyd],
                "km_m": [_r(h.km_m, 4) for h in hyd],
                "waterplane_area_m2": [_r(h.waterplane_area_m2, 3) for h in hyd],
                "lcb_m": [_r(h.lcb_m, 4) for h in hyd],
                "lcf_m": [_r(h.lcf_m, 4) for h in hyd],
                "kml_m": [_r(h.kml_m, 3) for h in hyd],
            },
            "cross_curves": {
                "heel_deg": [_r(h, 6) for h in heels],
                "displacement_t": [_r(d / 1000.0, 3) for d in disps],
                "kn_m": [[_r(v, 4) for v in row] for row in kn],
            },
        }
        out = Path(path)
        with out.open("wb") as fh:
            tomli_w.dump(doc, fh)
        logger.info("wrote ship file %s", out)
        return doc


def _r(value: float, digits: int) -> float:
    """Round for the file; ``+ 0.0`` turns -0.0 into 0.0."""
    return round(float(value), digits) + 0.0


def _increasing(name: str, values: npt.ArrayLike, *, min_len: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size < min_len:
        raise ConfigError(f"{name}: must be a 1-D sequence of at least {min_len} values")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: must be finite")
    bad = np.nonzero(np.diff(arr) <= 0.0)[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise ConfigError(
            f"{name}: must be strictly increasing (index {i}: {arr[i]:g} after {arr[i - 1]:g})"
        )
    return arr


def _condition_table(condition: Mapping[str, float], disp_lo_t: float, disp_hi_t: float) -> dict:
    if not isinstance(condition, Mapping):
        raise ConfigError(f"condition: expected a mapping, got {type(condition).__name__}")
    unknown = sorted(set(condition) - set(_CONDITION_KEYS))
    if unknown:
        raise ConfigError(f"condition: unknown keys {unknown}; allowed {list(_CONDITION_KEYS)}")
    for key in ("displacement_t", "kg_m"):
        if key not in condition:
            raise ConfigError(f"condition.{key}: required")
    out: dict[str, float] = {}
    out["displacement_t"] = require_range(
        "condition.displacement_t", condition["displacement_t"], disp_lo_t, disp_hi_t, unit="t"
    )
    out["kg_m"] = require_range(
        "condition.kg_m", condition["kg_m"], 0.0, None, low_inclusive=False, unit="m"
    )
    if "free_surface_moment_t_m" in condition:
        out["free_surface_moment_t_m"] = require_range(
            "condition.free_surface_moment_t_m",
            condition["free_surface_moment_t_m"],
            0.0,
            None,
            unit="t*m",
        )
    if "tcg_m" in condition:
        out["tcg_m"] = require_finite("condition.tcg_m", condition["tcg_m"])
    if "lcg_m" in condition:
        out["lcg_m"] = require_finite("condition.lcg_m", condition["lcg_m"])
    return out
