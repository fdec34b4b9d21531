"""The ship-state service: announcements, their moment and its schedule, identifications.

Oracles: the moment of one transfer by hand (``-m*g*y*f``); the schedule against the service's
own point sums at random times (a brute-force reference of the piecewise-linear sum); the sign
against ``ship_model`` (a load to port heels the ship to port, the deck at ``+y`` going down).
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.ship_state import (
    MomentSchedule,
    ShipStateService,
    TransferKind,
    TransferState,
)
from ship_model import load_ship
from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError


def _service() -> ShipStateService:
    s = ShipStateService(length_m=140.0, breadth_m=22.0)
    s.announce(crane="A", start_s=10.0, duration_s=4.0, mass_kg=36e3, x_m=50, y_m=8.8, z_m=14)
    s.announce(
        crane="B",
        start_s=12.0,
        duration_s=2.0,
        mass_kg=20e3,
        x_m=90,
        y_m=-5.0,
        z_m=14,
        kind="discharge",
    )
    s.announce(crane="C", start_s=30.0, duration_s=0.0, mass_kg=10e3, x_m=20, y_m=3.0, z_m=9)
    return s


def test_one_transfer_moment_by_hand() -> None:
    s = _service()
    m_full = -36e3 * G_M_S2 * 8.8
    assert s.moment_n_m(9.0, exclude_crane="B") == 0.0
    assert s.moment_n_m(11.0, exclude_crane="B") == pytest.approx(0.25 * m_full, rel=1e-12)
    assert s.moment_n_m(20.0, exclude_crane="B") == pytest.approx(m_full, rel=1e-12)
    # a discharge to starboard takes weight off -y: the same sign as a load to port
    m_b = 20e3 * G_M_S2 * (-5.0)  # -(signed mass -20 t) * g * y
    assert s.moment_n_m(13.0, exclude_crane="A") == pytest.approx(0.5 * m_b, rel=1e-12)
    assert m_b < 0.0
    # a step (duration 0) is done at its start
    assert s.moment_n_m(30.0) == pytest.approx(m_full + m_b - 10e3 * G_M_S2 * 3.0, rel=1e-12)


def test_load_to_port_heels_the_deck_at_port_down() -> None:
    ship = load_ship("b354")
    s = ShipStateService.for_ship(ship)
    s.announce(crane="A", start_s=0.0, duration_s=0.0, mass_kg=36e3, x_m=70, y_m=8.8, z_m=14)
    heel = float(ship.static_heel_rad(s.moment_n_m(1.0)))
    assert heel < 0.0
    deck = float(ship.deck_elevation_m((70.0, 8.8, 13.5), heel))
    level = float(ship.deck_elevation_m((70.0, 8.8, 13.5), 0.0))
    assert deck < level


@settings(max_examples=40, deadline=None)
@given(
    lo=st.floats(0.0, 40.0),
    span=st.floats(0.5, 40.0),
    probe=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20),
)
def test_schedule_equals_the_point_sums(lo: float, span: float, probe: list[float]) -> None:
    s = _service()
    hi = lo + span
    sched = s.moment_schedule(lo, hi, exclude_crane="C", time_offset_s=lo)
    base = s.moment_n_m(lo, exclude_crane="C")
    for f in probe:
        t = lo + f * span
        ref = s.moment_n_m(t, exclude_crane="C") - base
        assert sched.at(t - lo) == pytest.approx(ref, rel=1e-9, abs=1e-3)
    # constant outside the window: the moment at its ends
    assert sched.at(-1.0) == pytest.approx(0.0, abs=1e-9)
    end = s.moment_n_m(hi, exclude_crane="C") - base
    assert sched.at(span + 100.0) == pytest.approx(end, rel=1e-9, abs=1e-3)


def test_schedule_breakpoints_and_exclusion() -> None:
    s = _service()
    sched = s.moment_schedule(0.0, 60.0, exclude_crane="A")
    np.testing.assert_array_equal(sched.time_s, [0.0, 12.0, 14.0, 30.0, 60.0])
    assert sched.moment_n_m[0] == 0.0
    assert not sched.is_zero
    assert s.moment_schedule(0.0, 5.0).is_zero  # nothing before 10 s
    assert MomentSchedule.zero().at(3.0) == 0.0


def test_withdraw_and_complete() -> None:
    s = _service()
    before = s.moment_n_m(100.0)
    tr = s.withdraw(2)
    assert tr.crane == "C"
    assert s.moment_n_m(100.0) == pytest.approx(before + 10e3 * G_M_S2 * 3.0, rel=1e-12)
    done = s.complete(0, start_s=11.0, duration_s=6.0)
    assert done.state is TransferState.COMPLETED
    assert s.transfers(exclude_crane="B")[0].start_s == 11.0
    assert s.moment_n_m(14.0, exclude_crane="B") == pytest.approx(
        -36e3 * G_M_S2 * 8.8 * 0.5, rel=1e-12
    )
    with pytest.raises(ConfigError, match="completed"):
        s.withdraw(0)
    with pytest.raises(ConfigError, match="transfer_id: 2 is not"):
        s.complete(2)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("crane", "", "crane"),
        ("start_s", math.nan, "start_s"),
        ("duration_s", -1.0, r"duration_s: -1 s is outside the allowed range \[0, 600\]"),
        ("mass_kg", 0.0, r"mass_kg: 0 kg is outside the allowed range \(0, 80000\]"),
        ("mass_kg", 9e4, "mass_kg"),
        ("x_m", 141.0, r"x_m: 141 m is outside the allowed range \[0, 140\]"),
        ("y_m", -11.5, r"y_m: -11.5 m is outside the allowed range \[-11, 11\]"),
        ("z_m", math.inf, "z_m"),
        ("kind", "lift", "kind: 'lift' is not one of load, discharge"),
    ],
)
def test_bad_announcements_name_the_field(field: str, value: object, match: str) -> None:
    s = ShipStateService(length_m=140.0, breadth_m=22.0)
    args = dict(crane="A", start_s=0.0, duration_s=1.0, mass_kg=1e3, x_m=1.0, y_m=1.0, z_m=1.0)
    args[field] = value
    with pytest.raises(ConfigError, match=match):
        s.announce(**args)  # type: ignore[arg-type]


def test_bad_construction_and_schedule_name_the_field() -> None:
    with pytest.raises(ConfigError, match="breadth_m"):
        ShipStateService(breadth_m=0.0)
    with pytest.raises(ConfigError, match="end_s"):
        _service().moment_schedule(10.0, 5.0)
    with pytest.raises(ConfigError, match="strictly"):
        MomentSchedule(time_s=np.array([0.0, 0.0]), moment_n_m=np.zeros(2))
    with pytest.raises(ConfigError, match="identified"):
        _service().publish_identification(crane="A", time_s=0.0, identified=None)


def test_threads_get_unique_ids_and_sum_deterministically() -> None:
    s = ShipStateService()
    ids: list[int] = []
    lock = threading.Lock()

    def worker(k: int) -> None:
        for j in range(50):
            tid = s.announce(
                crane=f"C{k}",
                start_s=float(j),
                duration_s=1.0,
                mass_kg=1e3 + j,
                x_m=1.0,
                y_m=float(k - 2),
                z_m=1.0,
                kind=TransferKind.LOAD,
            )
            with lock:
                ids.append(tid)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert sorted(ids) == list(range(200))
    # the same transfers announced in id order from one thread: the same schedule, bit for bit
    ref = ShipStateService()
    for tr in s.transfers():
        ref.announce(
            crane=tr.crane,
            start_s=tr.start_s,
            duration_s=tr.duration_s,
            mass_kg=tr.mass_kg,
            x_m=tr.x_m,
            y_m=tr.y_m,
            z_m=tr.z_m,
        )
    a, b = s.moment_schedule(0.0, 60.0), ref.moment_schedule(0.0, 60.0)
    np.testing.assert_array_equal(a.moment_n_m, b.moment_n_m)
    np.testing.assert_array_equal(a.time_s, b.time_s)


def test_latest_identification() -> None:
    s = ShipStateService()
    assert s.latest_identification() is None
    s.publish_identification(crane="A", time_s=100.0, identified="a1")
    s.publish_identification(crane="B", time_s=90.0, identified="b1")
    s.publish_identification(crane="B", time_s=100.0, identified="b2")
    assert s.latest_identification().identified == "b2"  # same time: the later publication
    assert s.latest_identification(crane="A").identified == "a1"
    assert len(s.identifications()) == 3
