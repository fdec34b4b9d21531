"""Tests of ship_model.hull: hydrostatics and KN of closed meshes.

Oracles: the box barge's closed forms (upright hydrostatics; the wall-sided KN formula while
neither the deck edge immerses nor the bilge emerges; KN = D/2 on its side at 90 deg), the
submerged part cut by an independent engine (manifold3d's trim_by_plane, volume and centroid
from trimesh's mass properties), KN odd in heel, and the small-angle limit KN ~ KM*sin(phi).
"""

from __future__ import annotations

import math
import tomllib

import manifold3d
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from ship_model import ConfigError, Hull, Hydrostatics, box_hull, parametric_hull

RHO = 1025.0
# A deep box: wall-sided to 38.7 deg at T = 8 m (bilge emerges at atan(8/10)).
L, B, D = 100.0, 20.0, 16.0


def _box_mesh(length: float = L, breadth: float = B, depth: float = D) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=(length, breadth, depth))
    mesh.apply_translation((length / 2.0, 0.0, depth / 2.0))
    return mesh


def _wall_sided_kn(draft_m: float, phi: np.ndarray) -> np.ndarray:
    kb = draft_m / 2.0
    bm = B**2 / (12.0 * draft_m)
    return np.sin(phi) * (kb + bm + 0.5 * bm * np.tan(phi) ** 2)


@pytest.fixture(scope="module")
def box() -> Hull:
    return box_hull(L, B, D)


@pytest.fixture(scope="module")
def coarse_ship() -> Hull:
    return parametric_hull(140.0, 22.0, 12.5, 6.55, 0.683, n_stations=10, n_girth=8)


# ---------------------------------------------------------------------------- upright box
@pytest.mark.parametrize("draft_m", [0.5, 4.0, 8.0, 15.0])
def test_box_hydrostatics_closed_forms(box: Hull, draft_m: float) -> None:
    h = box.hydrostatics(draft_m, water_density_kg_m3=RHO)
    t = draft_m
    rel = 1e-10
    assert h.draft_m == t
    assert h.volume_m3 == pytest.approx(L * B * t, rel=rel)
    assert h.displacement_kg == pytest.approx(RHO * L * B * t, rel=rel)
    assert h.kb_m == pytest.approx(t / 2.0, rel=rel)
    assert h.bm_m == pytest.approx(B**2 / (12.0 * t), rel=rel)
    assert h.km_m == pytest.approx(t / 2.0 + B**2 / (12.0 * t), rel=rel)
    assert h.waterplane_area_m2 == pytest.approx(L * B, rel=rel)
    assert h.tpc_t_cm == pytest.approx(RHO * L * B * 0.01 / 1000.0, rel=rel)
    assert h.lcb_m == pytest.approx(L / 2.0, rel=rel)
    assert h.lcf_m == pytest.approx(L / 2.0, rel=rel)
    assert h.bml_m == pytest.approx(L**2 / (12.0 * t), rel=rel)
    assert h.kml_m == pytest.approx(t / 2.0 + L**2 / (12.0 * t), rel=rel)


def test_box_extents_and_draft_for_displacement(box: Hull) -> None:
    assert (box.length_m, box.breadth_m, box.depth_m) == pytest.approx((L, B, D))
    assert box.volume_m3 == pytest.approx(L * B * D)
    for t in (1.0, 7.3, 15.5):
        disp = RHO * L * B * t
        assert box.draft_for_displacement_m(disp) == pytest.approx(t, rel=1e-10)
    # fresh water: deeper for the same mass
    assert box.draft_for_displacement_m(RHO * L * B * 5.0, water_density_kg_m3=1000.0) == (
        pytest.approx(5.0 * RHO / 1000.0, rel=1e-10)
    )


# ---------------------------------------------------------------------------- heeled box
def test_box_kn_wall_sided_through_stl(tmp_path) -> None:
    path = tmp_path / "box.stl"
    _box_mesh().export(path)
    hull = Hull.from_stl(path)
    t = 8.0
    disp = RHO * L * B * t
    heels = np.radians([5.0, 10.0, 20.0, 30.0])
    kn = hull.kn_m(disp, heels)
    np.testing.assert_allclose(kn, _wall_sided_kn(t, heels), rtol=1e-9, atol=1e-9)
    assert kn.shape == heels.shape


def test_box_stl_keel_translated_and_scaled(tmp_path) -> None:
    mesh = _box_mesh()
    mesh.apply_translation((0.0, 0.0, 3.0))  # keel at z = 3 in the file ...
    mesh.apply_scale(1000.0)  # ... and millimetres
    path = tmp_path / "box_mm.stl"
    mesh.export(path)
    hull = Hull.from_stl(path, scale_to_m=0.001)
    assert hull.mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-9)
    assert hull.depth_m == pytest.approx(D)
    hs = hull.hydrostatics(6.0)
    assert hs.kb_m == pytest.approx(3.0, rel=1e-8)
    assert hs.volume_m3 == pytest.approx(L * B * 6.0, rel=1e-8)


@pytest.mark.parametrize("t", [4.0, 8.0, 12.0])
def test_box_kn_wall_sided_small_and_moderate_heel(box: Hull, t: float) -> None:
    # wall-sided while T +- B/2 tan(phi) stays within [0, D]
    limit = math.atan(min(t, D - t) / (B / 2.0))
    heels = np.linspace(0.0, 0.98 * limit, 7)
    kn = box.kn_m(RHO * L * B * t, heels)
    np.testing.assert_allclose(kn, _wall_sided_kn(t, heels), rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("t", [3.0, 8.0, 13.0])
def test_box_kn_on_its_side(box: Hull, t: float) -> None:
    # at 90 deg the box floats on its starboard side: B_z = D/2 and KN = B_z
    kn = box.kn_m(RHO * L * B * t, np.radians([90.0, -90.0]))
    np.testing.assert_allclose(kn, [D / 2.0, -D / 2.0], rtol=1e-10)


def test_box_kn_beyond_deck_edge_against_geometry(box: Hull) -> None:
    # at 60 deg and T = 8 the deck edge is immersed and the bilge emerged: the submerged section
    # is a quadrilateral; check its centroid against an independent 2-D polygon computation.
    t, phi = 8.0, math.radians(60.0)
    kn = float(box.kn_m(RHO * L * B * t, phi))
    u = np.array([math.sin(phi), math.cos(phi)])
    corners = np.array([[-B / 2, 0.0], [B / 2, 0.0], [B / 2, D], [-B / 2, D]])

    def cut(h: float) -> np.ndarray:  # Sutherland-Hodgman clip of the section to p.u <= h
        out = []
        for i in range(4):
            p, q = corners[i], corners[(i + 1) % 4]
            sp, sq = p @ u - h, q @ u - h
            if sp <= 0:
                out.append(p)
            if sp * sq < 0:
                out.append(p + sp / (sp - sq) * (q - p))
        return np.array(out)

    def area_centroid(poly: np.ndarray) -> tuple[float, np.ndarray]:
        x, y = poly[:, 0], poly[:, 1]
        cr = x * np.roll(y, -1) - np.roll(x, -1) * y
        a = cr.sum() / 2.0
        c = np.array([((x + np.roll(x, -1)) * cr).sum(), ((y + np.roll(y, -1)) * cr).sum()])
        return a, c / (6.0 * a)

    lo, hi = -20.0, 30.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if area_centroid(cut(mid))[0] < B * t else (lo, mid)
    _, (cy, cz) = area_centroid(cut(0.5 * (lo + hi)))
    assert kn == pytest.approx(cz * math.sin(phi) - cy * math.cos(phi), rel=1e-9)
    assert kn < float(_wall_sided_kn(t, np.array(phi)))  # the formula overestimates here


# ---------------------------------------------------------------------------- general meshes
@settings(max_examples=20, deadline=None)
@given(st.floats(min_value=0.0, max_value=math.pi, allow_nan=False))
def test_kn_odd_in_heel(phi: float) -> None:
    hull = _COARSE
    disp = 14000e3
    kn = hull.kn_m(disp, np.array([phi, -phi]))
    assert kn[1] == pytest.approx(-kn[0], abs=1e-9)
    if 1e-3 < phi < math.radians(50.0):
        assert kn[0] > 0.0


_COARSE = parametric_hull(140.0, 22.0, 12.5, 6.55, 0.683, n_stations=8, n_girth=7)


def test_kn_small_angle_is_km(coarse_ship: Hull) -> None:
    # the waterplane's second moment (upright code) against the inclined clipping code
    disp = 14124e3
    t = coarse_ship.draft_for_displacement_m(disp)
    km = coarse_ship.hydrostatics(t).km_m
    phi = 1e-3
    assert float(coarse_ship.kn_m(disp, phi)) / math.sin(phi) == pytest.approx(km, rel=1e-5)
    assert float(coarse_ship.kn_m(disp, 0.0)) == pytest.approx(0.0, abs=1e-12)


def _manifold_cut(hull: Hull, u: np.ndarray, h: float) -> tuple[float, np.ndarray]:
    mesh = hull.mesh
    m = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.asarray(mesh.vertices, dtype=np.float64),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint32),
        )
    )
    part = m.trim_by_plane((-u).tolist(), -h).to_mesh64()
    tm = trimesh.Trimesh(np.asarray(part.vert_properties)[:, :3], np.asarray(part.tri_verts))
    return float(tm.volume), np.asarray(tm.center_mass)


@pytest.mark.parametrize("heel_deg", [0.0, 15.0, 45.0, 75.0, 90.0, 130.0])
def test_kn_against_manifold_cut(coarse_ship: Hull, heel_deg: float) -> None:
    disp = 11000e3
    phi = math.radians(heel_deg)
    u = np.array([0.0, math.sin(phi), math.cos(phi)])
    kn = float(coarse_ship.kn_m(disp, phi))
    # find the level with manifold3d's cut alone (bisection), then compare KN
    lo, hi = (
        float((coarse_ship.mesh.vertices @ u).min()),
        float((coarse_ship.mesh.vertices @ u).max()),
    )
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _manifold_cut(coarse_ship, u, mid)[0] < disp / RHO else (lo, mid)
    vol, cob = _manifold_cut(coarse_ship, u, 0.5 * (lo + hi))
    assert vol == pytest.approx(disp / RHO, rel=1e-9)
    kn_ref = cob[2] * math.sin(phi) - cob[1] * math.cos(phi)
    assert kn == pytest.approx(kn_ref, abs=1e-7)


def test_hydrostatics_against_manifold_cut(coarse_ship: Hull) -> None:
    t = 6.55
    hs = coarse_ship.hydrostatics(t)
    vol, cob = _manifold_cut(coarse_ship, np.array([0.0, 0.0, 1.0]), t)
    assert hs.volume_m3 == pytest.approx(vol, rel=1e-10)
    assert hs.kb_m == pytest.approx(cob[2], rel=1e-10)
    assert hs.lcb_m == pytest.approx(cob[0], rel=1e-10)
    # waterplane area and LCF from the slope of the volume curve: dV/dT = A_wp
    dt = 1e-4
    v_hi, v_lo = coarse_ship.volume_at_draft_m3(t + dt), coarse_ship.volume_at_draft_m3(t - dt)
    assert hs.waterplane_area_m2 == pytest.approx((v_hi - v_lo) / (2 * dt), rel=1e-6)
    # d(int x dV)/dT = A_wp * LCF
    m_hi = _manifold_cut(coarse_ship, np.array([0.0, 0.0, 1.0]), t + dt)
    m_lo = _manifold_cut(coarse_ship, np.array([0.0, 0.0, 1.0]), t - dt)
    dmx = (m_hi[0] * m_hi[1][0] - m_lo[0] * m_lo[1][0]) / (2 * dt)
    assert hs.lcf_m == pytest.approx(dmx / hs.waterplane_area_m2, rel=1e-5)


def test_cross_curves_shape_and_rows(coarse_ship: Hull) -> None:
    disps = np.array([9000e3, 14000e3])
    heels = np.radians([0.0, 20.0, 40.0])
    cc = coarse_ship.cross_curves(disps, heels)
    assert cc.shape == (2, 3)
    np.testing.assert_allclose(cc[1], coarse_ship.kn_m(14000e3, heels), rtol=0, atol=0)


# ---------------------------------------------------------------------------- ship file
def test_to_ship_toml_round_trip(tmp_path, coarse_ship: Hull) -> None:
    path = tmp_path / "ship.toml"
    drafts = np.array([4.0, 5.0, 6.0, 7.0, 8.0])
    disps = np.array([9000e3, 12000e3, 15000e3])
    heels = np.arange(0.0, 61.0, 10.0)
    coarse_ship.to_ship_toml(
        path,
        name="test ship",
        condition={"displacement_t": 14124.0, "kg_m": 8.88, "free_surface_moment_t_m": 2439.0},
        drafts_m=drafts,
        displacements_kg=disps,
        heels_deg=heels,
        description="unit test",
        generated_by="tests",
    )
    doc = tomllib.loads(path.read_text())
    assert set(doc) == {"ship", "condition", "hydrostatics", "cross_curves"}
    ship = doc["ship"]
    assert ship["name"] == "test ship"
    assert ship["synthetic"] is True and ship["kn_trim"] == "held"
    assert ship["length_m"] == pytest.approx(140.0) and ship["breadth_m"] == pytest.approx(22.0)
    assert ship["depth_m"] == pytest.approx(12.5) and ship["water_density_kg_m3"] == 1025.0
    assert ship["description"] == "unit test" and ship["generated_by"] == "tests"
    assert doc["condition"] == {
        "displacement_t": 14124.0,
        "kg_m": 8.88,
        "free_surface_moment_t_m": 2439.0,
    }
    hy = doc["hydrostatics"]
    for key in ("draft_m", "displacement_t", "kb_m", "km_m", "waterplane_area_m2", "lcb_m"):
        assert len(hy[key]) == drafts.size
    for i, t in enumerate(drafts):
        ref = coarse_ship.hydrostatics(float(t))
        assert hy["draft_m"][i] == t
        assert hy["displacement_t"][i] == pytest.approx(ref.displacement_kg / 1000.0, abs=1e-3)
        assert hy["km_m"][i] == pytest.approx(ref.km_m, abs=1e-4)
        assert hy["kb_m"][i] == pytest.approx(ref.kb_m, abs=1e-4)
        assert hy["waterplane_area_m2"][i] == pytest.approx(ref.waterplane_area_m2, abs=1e-3)
        assert hy["lcf_m"][i] == pytest.approx(ref.lcf_m, abs=1e-4)
        assert hy["kml_m"][i] == pytest.approx(ref.kml_m, abs=1e-3)
    assert np.all(np.diff(hy["displacement_t"]) > 0)
    cc = doc["cross_curves"]
    assert cc["heel_deg"] == list(heels)
    assert cc["displacement_t"] == [9000.0, 12000.0, 15000.0]
    kn = np.array(cc["kn_m"])
    assert kn.shape == (3, heels.size)
    assert np.all(kn[:, 0] == 0.0)
    np.testing.assert_allclose(kn, coarse_ship.cross_curves(disps, np.radians(heels)), atol=6e-5)


def test_to_ship_toml_bad_arguments(tmp_path, coarse_ship: Hull) -> None:
    path = tmp_path / "bad.toml"
    good = dict(
        name="x",
        condition={"displacement_t": 14124.0, "kg_m": 8.88},
        drafts_m=[4.0, 6.0, 8.0],
        displacements_kg=[10000e3, 14000e3],
        heels_deg=[0.0, 30.0, 60.0],
    )
    cases = [
        ({"heels_deg": [0.0, 20.0, 45.0]}, "heels_deg: must reach at least 60"),
        ({"heels_deg": [5.0, 30.0, 60.0]}, "heels_deg: must start at 0"),
        ({"drafts_m": [4.0, 6.0, 5.0]}, "drafts_m: must be strictly increasing"),
        ({"drafts_m": [4.0, 13.0]}, "draft_m"),
        ({"displacements_kg": [10000e3, 1e9]}, "displacement_kg"),
        ({"condition": {"displacement_t": 14124.0}}, "condition.kg_m"),
        ({"condition": {"displacement_t": 30000.0, "kg_m": 8.0}}, "condition.displacement_t"),
        ({"condition": {"displacement_t": 14124.0, "kg_m": 8.0, "vcg": 1}}, "condition"),
        ({"name": ""}, "name"),
        ({"water_density_kg_m3": 800.0}, "water_density_kg_m3"),
    ]
    for change, match in cases:
        with pytest.raises(ConfigError, match=match):
            coarse_ship.to_ship_toml(path, **{**good, **change})
    assert not path.exists()


# ---------------------------------------------------------------------------- bad input
def test_open_mesh_raises() -> None:
    mesh = _box_mesh()
    mesh.update_faces(np.arange(len(mesh.faces)) != 0)
    with pytest.raises(ConfigError, match="mesh: not watertight"):
        Hull.from_mesh(mesh)


def test_inverted_mesh_raises() -> None:
    mesh = _box_mesh()
    mesh.invert()
    with pytest.raises(ConfigError, match="mesh: enclosed volume .* must be > 0"):
        Hull.from_mesh(mesh)


def test_not_a_mesh_and_missing_file_raise(tmp_path) -> None:
    with pytest.raises(ConfigError, match="mesh: expected a trimesh.Trimesh"):
        Hull.from_mesh("box.stl")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="path: mesh file"):
        Hull.from_stl(tmp_path / "missing.stl")
    with pytest.raises(ConfigError, match="scale_to_m"):
        Hull.from_stl(tmp_path / "missing.stl", scale_to_m=0.0)


def test_bad_arguments_raise(box: Hull) -> None:
    with pytest.raises(ConfigError, match="draft_m"):
        box.hydrostatics(0.0)
    with pytest.raises(ConfigError, match="draft_m"):
        box.hydrostatics(D)
    with pytest.raises(ConfigError, match="water_density_kg_m3"):
        box.hydrostatics(5.0, water_density_kg_m3=2000.0)
    with pytest.raises(ConfigError, match="displacement_kg"):
        box.kn_m(RHO * L * B * D * 1.01, 0.1)
    with pytest.raises(ConfigError, match="displacement_kg"):
        box.draft_for_displacement_m(-1.0)
    with pytest.raises(ConfigError, match="heel_rad"):
        box.kn_m(RHO * L * B * 5.0, [0.1, float("nan")])
    with pytest.raises(ConfigError, match="heel_rad"):
        box.kn_m(RHO * L * B * 5.0, 4.0)


def test_hydrostatics_dataclass_validates() -> None:
    fields = dict(
        draft_m=1.0,
        volume_m3=1.0,
        displacement_kg=1025.0,
        kb_m=0.5,
        bm_m=1.0,
        km_m=1.5,
        waterplane_area_m2=1.0,
        tpc_t_cm=0.01,
        lcb_m=0.5,
        lcf_m=0.5,
        bml_m=1.0,
        kml_m=1.5,
    )
    assert Hydrostatics(**fields).km_m == 1.5
    with pytest.raises(ConfigError, match="volume_m3"):
        Hydrostatics(**{**fields, "volume_m3": -1.0})
    with pytest.raises(ConfigError, match="kb_m"):
        Hydrostatics(**{**fields, "kb_m": float("inf")})
