"""Tests of deck elevation (ship_model.deck, Ship.deck_elevation_m; paper Fig. 4 and 7).

Oracles: hand-computed points, the heel-only formula of the design, explicit rotation
matrices R_y(trim) @ R_x(heel) about the waterplane point, rigid-body distance preservation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ship_model import ConfigError, deck_elevation_m

DEG = math.pi / 180.0


def _rx(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def test_hand_computed_point() -> None:
    # z = -2 + (15 - 9)*cos(3 deg) + 8.8*sin(3 deg) = -2 + 5.991777 + 0.460556 = 4.452333
    z = deck_elevation_m([50.0, 8.8, 15.0], 3 * DEG, draft_m=9.0, water_level_m=-2.0)
    assert z == pytest.approx(4.452333, abs=1e-6)
    # upright: water level + freeboard of the point
    assert deck_elevation_m([0.0, 8.8, 15.0], 0.0, draft_m=9.0, water_level_m=-2.0) == 4.0
    # the keel at the centreline upright sits a draft below the water
    assert deck_elevation_m([0.0, 0.0, 0.0], 0.0, draft_m=9.0) == -9.0


def test_heel_only_formula_fig7_grid(box_ship) -> None:
    """Rise of the deck versus heel and transverse position (paper Fig. 7)."""
    ys = np.linspace(-5.0, 5.0, 11)
    heels = np.linspace(-10.0, 10.0, 21) * DEG
    z_deck = 18.0
    pts = np.column_stack([np.full_like(ys, 40.0), ys, np.full_like(ys, z_deck)])
    t = box_ship.draft_m
    got = box_ship.deck_elevation_m(pts, heels, water_level_m=-1.5)
    assert got.shape == (21, 11)
    expect = -1.5 + (z_deck - t) * np.cos(heels)[:, None] + ys[None, :] * np.sin(heels)[:, None]
    np.testing.assert_allclose(got, expect, rtol=0, atol=1e-12)
    rise = got - box_ship.deck_elevation_m(pts, 0.0, water_level_m=-1.5)
    # at the side (y = 5) 10 deg lifts the deck by 5*sin(10) - 9*(1 - cos(10)) = 0.731 m
    assert rise[-1, -1] == pytest.approx(5 * math.sin(10 * DEG) - 9 * (1 - math.cos(10 * DEG)))


def test_trim_and_heel_against_rotation_matrices() -> None:
    rng = np.random.default_rng(1234)
    pts = rng.uniform([0.0, -11.0, 0.0], [140.0, 11.0, 20.0], size=(7, 3))
    heel = rng.uniform(-0.3, 0.3, size=5)
    trim = rng.uniform(-0.05, 0.05, size=5)
    sink = rng.uniform(-0.2, 0.2, size=5)
    wl = rng.uniform(-3.0, 1.0, size=5)
    draft, lcf = 6.55, 66.0
    got = deck_elevation_m(
        pts, heel, draft_m=draft, water_level_m=wl, trim_rad=trim, sinkage_m=sink, lcf_m=lcf
    )
    assert got.shape == (5, 7)
    o_ship = np.array([lcf, 0.0, draft])
    for k in range(5):
        r = _ry(trim[k]) @ _rx(heel[k])
        o_earth = np.array([0.0, 0.0, wl[k] - sink[k]])
        earth = o_earth + (pts - o_ship) @ r.T
        np.testing.assert_allclose(got[k], earth[:, 2], atol=1e-12)
        # rigid motion: vertical separations are those of a rotated rigid body
        d_ship = np.linalg.norm(pts[0] - pts[1])
        assert np.linalg.norm(earth[0] - earth[1]) == pytest.approx(d_ship, rel=1e-12)


def test_pure_trim_and_sinkage_by_hand(box_ship) -> None:
    # bow at x = 100, LCF 50: trim 0.01 rad lowers it by 50*sin(0.01) = 0.499992 m
    bow = box_ship.deck_elevation_m([100.0, 0.0, 9.0], 0.0, trim_rad=0.01)
    assert bow == pytest.approx(-50.0 * math.sin(0.01), abs=1e-12)
    stern = box_ship.deck_elevation_m([0.0, 0.0, 9.0], 0.0, trim_rad=0.01)
    assert stern == pytest.approx(50.0 * math.sin(0.01), abs=1e-12)
    sunk = box_ship.deck_elevation_m([[20.0, 3.0, 18.0], [80.0, -3.0, 12.0]], 0.0, sinkage_m=0.035)
    np.testing.assert_allclose(sunk, [9.0 - 0.035, 3.0 - 0.035], atol=1e-12)


def test_ship_uses_its_own_draft(box_ship) -> None:
    loaded = box_ship.add_mass(102_500.0, 50.0, 0.0, 18.0)  # 0.1 m deeper
    p = [50.0, 0.0, 18.0]
    assert loaded.deck_elevation_m(p, 0.0) == pytest.approx(
        box_ship.deck_elevation_m(p, 0.0) - 0.1, abs=1e-9
    )


@pytest.mark.parametrize(
    ("points", "heel", "shape"),
    [
        ([1.0, 2.0, 3.0], 0.1, ()),
        ([1.0, 2.0, 3.0], [0.1, 0.2, 0.3, 0.4], (4,)),
        ([[1.0, 2.0, 3.0]] * 5, 0.1, (5,)),
        ([[1.0, 2.0, 3.0]] * 5, [0.1, 0.2, 0.3, 0.4], (4, 5)),
        ([[1.0, 2.0, 3.0]], [0.1], (1, 1)),
    ],
)
def test_vectorised_shapes(points, heel, shape) -> None:
    z = deck_elevation_m(points, heel, draft_m=5.0)
    assert np.shape(z) == shape
    first = deck_elevation_m([1.0, 2.0, 3.0], np.atleast_1d(heel)[0], draft_m=5.0)
    assert np.ravel(z)[0] == pytest.approx(float(first), abs=0.0)


def test_time_series_of_trim_with_scalar_heel() -> None:
    z = deck_elevation_m([[100.0, 0.0, 5.0]] * 2, 0.0, draft_m=5.0, trim_rad=[0.0, 0.01])
    assert z.shape == (2, 2)
    np.testing.assert_allclose(z[:, 0], [0.0, -100.0 * math.sin(0.01)], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"points_m": [1.0, 2.0]}, "points_m"),
        ({"points_m": np.zeros((4, 2))}, "points_m"),
        ({"points_m": np.zeros((2, 2, 3))}, "points_m"),
        ({"points_m": [1.0, math.nan, 2.0]}, "points_m"),
        ({"heel_rad": np.zeros((2, 2))}, "heel_rad"),
        ({"heel_rad": [0.1, math.inf]}, "heel_rad"),
        ({"trim_rad": np.zeros((2, 2))}, "trim_rad"),
        ({"sinkage_m": "deep"}, "sinkage_m"),
        ({"heel_rad": [0.1, 0.2], "water_level_m": [0.0, 0.1, 0.2]}, "same length"),
    ],
)
def test_bad_shapes_name_the_argument(kwargs, name) -> None:
    args = {"points_m": [1.0, 2.0, 3.0], "heel_rad": 0.0, **kwargs}
    with pytest.raises(ConfigError, match=name):
        deck_elevation_m(args.pop("points_m"), args.pop("heel_rad"), draft_m=5.0, **args)
