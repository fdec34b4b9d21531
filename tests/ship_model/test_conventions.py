"""The sign convention of ship_model (package docstring), end to end.

A mass placed at +y (port) must give a negative heeling moment, a negative static heel, and
the deck at +y must go DOWN; the opposite for -y. Computed through the public chain
``add_mass -> static_heel_rad -> deck_elevation_m`` on the closed-form box barge.
"""

from __future__ import annotations

import math

import pytest

from ship_model import G_M_S2

MASS_KG = 36_000.0


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_mass_at_side_heels_towards_it_and_lowers_that_deck(box_ship, side: float) -> None:
    y = side * 0.4 * box_ship.breadth_m
    z_deck = box_ship.depth_m
    x = box_ship.length_m / 2.0
    loaded = box_ship.add_mass(MASS_KG, x, y, z_deck)

    # own moment of the new condition: -Delta*g*tcg = -m*g*y
    assert loaded.heeling_moment_n_m == pytest.approx(-MASS_KG * G_M_S2 * y, rel=1e-12)
    assert math.copysign(1.0, loaded.heeling_moment_n_m) == -side

    heel = loaded.static_heel_rad()
    assert heel != 0.0
    assert math.copysign(1.0, heel) == -side

    # the deck point at the mass goes down, the opposite side goes up (same draft reference)
    here = loaded.deck_elevation_m([x, y, z_deck], heel)
    upright = loaded.deck_elevation_m([x, y, z_deck], 0.0)
    there = loaded.deck_elevation_m([x, -y, z_deck], heel)
    assert here < upright - 0.01
    assert there > upright + 0.01


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_external_moment_of_weight_matches_added_mass(box_ship, side: float) -> None:
    """A weight as an external moment -m*g*y heels the ship the same way as adding it at y;
    both follow the small-angle law tan(phi) = M/(Delta*g*GM) of their own condition."""
    y = side * 4.0
    m_ext = -MASS_KG * G_M_S2 * y
    heel_ext = box_ship.static_heel_rad(m_ext)
    loaded = box_ship.add_mass(MASS_KG, 50.0, y, box_ship.condition.kg_m)
    heel_add = loaded.static_heel_rad()
    assert math.copysign(1.0, heel_ext) == -side
    assert math.copysign(1.0, heel_add) == -side
    wg0 = box_ship.displacement_kg * G_M_S2
    wg1 = loaded.displacement_kg * G_M_S2
    assert math.tan(heel_ext) == pytest.approx(m_ext / (wg0 * box_ship.gm_m), rel=1e-3)
    assert math.tan(heel_add) == pytest.approx(m_ext / (wg1 * loaded.gm_m), rel=1e-3)


def test_positive_heel_lifts_port(box_ship) -> None:
    port = box_ship.deck_elevation_m([50.0, 5.0, 18.0], 0.1)
    stbd = box_ship.deck_elevation_m([50.0, -5.0, 18.0], 0.1)
    up = box_ship.deck_elevation_m([50.0, 5.0, 18.0], 0.0)
    assert port > up > stbd
    assert box_ship.gz_m(0.1) > 0.0  # positive righting lever for positive heel


def test_positive_trim_puts_bow_down(box_ship) -> None:
    bow = box_ship.deck_elevation_m([95.0, 0.0, 18.0], 0.0, trim_rad=0.01)
    stern = box_ship.deck_elevation_m([5.0, 0.0, 18.0], 0.0, trim_rad=0.01)
    level = box_ship.deck_elevation_m([95.0, 0.0, 18.0], 0.0)
    assert bow < level < stern
