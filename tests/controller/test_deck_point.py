"""The deck's known rise at a landing point from announced transfers (`DeckPoint`, the
schedule's ``deck_offset_m``).

Oracles: ``ship_model`` (``Ship.add_mass(...)``, its ``draft_at_m`` with the static trim) for
the static rise; scipy's ``lsim`` (exact for an input linear between samples) for the heave
and pitch modes' response.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from controller.ship_state import DeckPoint, MomentSchedule, ShipStateService
from ship_model import load_ship
from ship_model.errors import ConfigError
from ship_model.motions import ship_motions


@pytest.fixture(scope="module")
def ship():
    return load_ship("b354")


@pytest.mark.parametrize(
    ("x_land", "mass_kg", "x_load"),
    [(120.0, 40e3, 35.0), (120.0, -30e3, 105.0), (70.0, 36e3, 130.0), (10.0, 60e3, 125.0)],
)
def test_static_rise_is_ship_models_draft_change(ship, x_land, mass_kg, x_load) -> None:
    dp = DeckPoint.from_ship(ship, x_land)
    after = ship.add_mass(mass_kg, x_load, 0.0, 14.0)
    ref = -(float(after.draft_at_m(x_land)) - float(ship.draft_at_m(x_land)))
    got = dp.rise_m(mass_kg, x_load)
    # first order in the mass (ship_model's tables move with the draft, GML with KG)
    assert got == pytest.approx(ref, rel=3e-2, abs=2e-4)
    assert abs(ref) > 2e-3  # centimetres: not a vacuous comparison
    # the parts: parallel sinkage m/TPC, trim m*(x - LCF)/MCT about the LCF
    level = DeckPoint.from_ship(ship, x_land, trim=False)
    assert level.rise_m(mass_kg, x_load) == pytest.approx(-mass_kg / ship.tpc_kg_m, rel=1e-12)


def test_the_schedule_carries_the_rise_along_the_ramps(ship) -> None:
    svc = ShipStateService.for_ship(ship)
    common = {"y_m": 4.0, "z_m": 14.0}
    svc.announce(crane="B", start_s=2.0, duration_s=2.0, mass_kg=40e3, x_m=35.0, kind="load",
                 **common)  # fmt: skip
    svc.announce(crane="C", start_s=6.0, duration_s=1.0, mass_kg=30e3, x_m=105.0,
                 kind="discharge", **common)  # fmt: skip
    dp = DeckPoint.from_ship(ship, 120.0)
    sched = svc.moment_schedule(0.0, 20.0, exclude_crane="A", deck_point=dp)
    first = dp.rise_m(40e3, 35.0)
    second = dp.rise_m(-30e3, 105.0)
    assert sched.deck_at(1.0) == 0.0
    assert sched.deck_at(3.0) == pytest.approx(0.5 * first, rel=1e-12)
    assert sched.deck_at(5.0) == pytest.approx(first, rel=1e-12)
    assert sched.deck_at(10.0) == pytest.approx(first + second, rel=1e-12)
    # without a deck point the schedule is the moment's alone, as before
    plain = svc.moment_schedule(0.0, 20.0, exclude_crane="A")
    np.testing.assert_array_equal(plain.moment_n_m, sched.moment_n_m)
    assert not plain.has_deck_offset and sched.has_deck_offset


def test_the_modes_response_is_lsims(ship) -> None:
    motions = ship_motions(ship)
    dp = DeckPoint.from_ship(ship, 120.0, motions=motions)
    svc = ShipStateService.for_ship(ship)
    svc.announce(crane="B", start_s=2.0, duration_s=1.0, mass_kg=40e3, x_m=35.0, y_m=-7.0,
                 z_m=14.8, kind="load")  # fmt: skip
    sched = svc.moment_schedule(0.0, 30.0, deck_point=dp)
    t = np.arange(0.0, 30.0, 0.01)
    done = np.clip(t - 2.0, 0.0, 1.0)
    ref = np.zeros(t.size)
    arm = 120.0 - dp.lcf_m
    for (period, zeta), static, gain in (
        (dp.heave_mode, 40e3 * dp.sinkage_m_kg * done, -1.0),
        (dp.pitch_mode, 40e3 * (35.0 - dp.lcf_m) * dp.trim_rad_kg_m * done, -arm),
    ):
        wn = 2 * np.pi / period
        sys = signal.lti([wn**2], [1.0, 2 * zeta * wn, wn**2])
        ref += gain * signal.lsim(sys, static, t)[1]
    got = np.array([sched.deck_at(ti) for ti in t])
    static_rise = abs(dp.rise_m(40e3, 35.0))
    assert np.max(np.abs(got - ref)) < 5e-3 * np.max(np.abs(ref))
    # it overshoots the static rise (20 % of critical): the dynamics matter
    assert np.max(np.abs(ref)) > 1.2 * static_rise
    assert got[-1] == pytest.approx(dp.rise_m(40e3, 35.0), rel=2e-2)


def test_bad_schedules_and_points_are_refused() -> None:
    with pytest.raises(ConfigError, match="deck_offset_m: 1 values for 2 breakpoints"):
        MomentSchedule(time_s=[0.0, 1.0], moment_n_m=[0.0, 1.0], deck_offset_m=[0.0])
    with pytest.raises(ConfigError, match="DeckPoint.sinkage_m_kg"):
        DeckPoint(x_m=1.0, lcf_m=0.0, sinkage_m_kg=-1.0, trim_rad_kg_m=0.0)
    with pytest.raises(ConfigError, match=r"DeckPoint.heave_mode\[0\]"):
        DeckPoint(x_m=1.0, lcf_m=0.0, sinkage_m_kg=1.0, trim_rad_kg_m=0.0, heave_mode=(0.0, 0.2))
    deck_only = MomentSchedule(time_s=[0.0, 1.0], moment_n_m=[0.0, 0.0], deck_offset_m=[0, -0.01])
    assert not deck_only.is_zero and deck_only.has_deck_offset
