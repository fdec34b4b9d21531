"""The bundled ship family (tools/make_ship_family.py) against the particulars it was built to."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ship_model import RollModel, RollParams, load_ship

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import make_ship_family  # noqa: E402


@pytest.mark.parametrize("spec", make_ship_family.FAMILY, ids=lambda s: s.name)
def test_a_family_ship_has_the_particulars_it_was_built_to(spec) -> None:
    ship = load_ship(spec.name)
    assert (ship.length_m, ship.breadth_m, ship.depth_m) == (
        spec.length_m,
        spec.breadth_m,
        spec.depth_m,
    )
    # the design displacement is rho * Cb * L * B * T (the hull's Cb is matched on the mesh)
    rho = make_ship_family.WATER_DENSITY_KG_M3
    volume_m3 = spec.block_coefficient * spec.length_m * spec.breadth_m * spec.draft_m
    assert ship.displacement_kg == pytest.approx(rho * volume_m3, rel=2e-4)
    # the file's tables give back the draft and the GM the condition was set for
    assert ship.draft_m == pytest.approx(spec.draft_m, abs=5e-3)
    assert ship.gm_m == pytest.approx(spec.gm_m, abs=2e-3)
    # small-angle GZ = GM sin(phi) from the cross curves
    phi = math.radians(2.0)
    assert float(ship.gz_m(phi)) == pytest.approx(spec.gm_m * math.sin(phi), rel=0.02)
    # and the roll period is the pendulum's 2 pi k / sqrt(g GM) at the IMO radius
    k = ship.imo_gyration_radius_m
    period = RollModel(ship, RollParams(gyration_radius_m=k)).natural_period_s(0.0)
    assert period == pytest.approx(2 * math.pi * k / math.sqrt(9.80665 * ship.gm_m), rel=0.01)
    assert np.isfinite(period)
