"""The operation runner (`sim.operation`): the timeline, the ship's condition move by move, the
landings inside it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from controller.identification import IdentifiedShip
from ship_model.errors import ConfigError
from sim.bayplan import plan_from_dict
from sim.closed_loop import make_controller, run
from sim.operation import BLAS_THREADS, Transfer, _rebased, run_operation, ship_at
from sim.task import bound_by_iterations

# crane A's legs are the defaults of `Crane`; crane B picks up nothing at the quay (lift 0,
# quay 0), so that its landing starts before A's lift-off ends
CRANES = [{"name": "A"}, {"name": "B", "quay_time_s": 0.0, "lift_height_m": 0.0}]


def _plan(moves, cranes=CRANES):
    return plan_from_dict(
        {
            "plan": {"name": "t", "scenario": "paper", "settle_s": 20.0},
            "crane": cranes,
            "sequence": {"moves": moves},
        }
    )


def _discharge_legs_s(y_m, gantry_m=0.0):
    """A default crane's discharge, by hand: trolley 4 m/s from 30 m outreach, hoist 1.5 m/s
    over the 15 m descent, lock 10 s, lift-off 2 s, 20 m at the quay, set-down 20 s."""
    trolley = (30.0 + y_m) / 4.0
    return [gantry_m / 0.75, trolley, 10.0, 10.0, 2.0, 10.0, trolley, 20.0 / 1.5, 20.0]


def test_a_two_crane_timeline_against_a_hand_computation():
    plan = _plan(
        [
            {
                "crane": "A",
                "x_m": 40.0,
                "y_m": 3.75,
                "tier": 2,
                "mass_t": 20.0,
                "kind": "discharge",
                "earliest_s": 5.0,
            },
            {
                "crane": "B",
                "x_m": 100.0,
                "y_m": -8.75,
                "tier": 1,
                "mass_t": 25.0,
                "earliest_s": 6.0,
            },
            {
                "crane": "A",
                "x_m": 53.0,
                "y_m": -6.25,
                "tier": 1,
                "mass_t": 15.0,
                "kind": "discharge",
                "earliest_s": 500.0,
            },
        ]
    )
    res = run_operation(plan)
    by = {r.index: r for r in res.moves}
    assert [r.index for r in res.moves] == [0, 1, 2]  # by start time
    legs0 = _discharge_legs_s(3.75)
    assert by[0].start_s == 5.0
    assert by[0].end_s == pytest.approx(5.0 + sum(legs0), abs=1e-9)
    lift0 = 5.0 + sum(legs0[:4])
    assert (by[0].transfer.start_s, by[0].transfer.ramp_s) == (pytest.approx(lift0), 2.0)
    # A's second move waits for its earliest start, then gantries 13 m
    legs2 = _discharge_legs_s(-6.25, gantry_m=13.0)
    assert by[2].start_s == 500.0
    assert by[2].end_s == pytest.approx(500.0 + sum(legs2), abs=1e-9)
    # B's load: no gantry, no quay legs, trolley out (30 - 8.75)/4 s, then the landing
    rec = by[1]
    t0 = 6.0 + (30.0 - 8.75) / 4.0
    lnd = rec.landing
    assert [leg[0] for leg in rec.legs][3:5] == ["trolley out", "landing"]
    assert rec.legs[4][1] == pytest.approx(t0) and lnd["landed"]
    assert rec.legs[4][2] == pytest.approx(t0 + lnd["release_time_s"])
    assert rec.end_s == pytest.approx(t0 + lnd["release_time_s"] + 15.0 / 1.5 + (30 - 8.75) / 4)
    assert rec.transfer.start_s == pytest.approx(t0 + lnd["landing_time_s"])
    assert rec.transfer.ramp_s == pytest.approx(lnd["transfer_duration_s"])
    # A's lift-off falls in B's window: one gantry load in B's plant
    assert lnd["gantry_loads"] == 1
    s = res.summary()
    assert s["per_crane"]["A"]["moves_per_hour"] == pytest.approx(
        3600.0 * 2 / (by[2].end_s - by[0].start_s)
    )
    assert s["cycle_time_s"]["n"] == 3 and s["touchdown_abs_m_s"]["n"] == 1


def test_the_condition_after_the_plan_is_add_mass_of_every_move():
    moves = [
        {"crane": "A", "x_m": 30.0 + 13 * k, "y_m": y, "tier": t, "mass_t": m, "kind": kind}
        for k, (y, t, m, kind) in enumerate(
            [
                (3.75, 1, 22.0, "load"),
                (-6.25, 3, 18.0, "discharge"),
                (8.75, 2, 30.0, "discharge"),
                (-1.25, 1, 12.5, "discharge"),
            ]
        )
    ]
    plan = _plan(moves, cranes=[{"name": "A"}])
    res = run_operation(plan, controller="static")
    ship = plan.scenario.ship
    h = plan.scenario.container.height_m
    for mv in moves:  # an independent loop over the plan, in its order
        sign = 1.0 if mv["kind"] == "load" else -1.0
        z = 13.5 + (mv["tier"] - 1) * h + 0.5 * h
        ship = ship.add_mass(sign * mv["mass_t"] * 1e3, mv["x_m"], mv["y_m"], z)
    got, want = res.conditions[-1], ship.condition
    for f in ("displacement_kg", "kg_m", "tcg_m", "lcg_m", "free_surface_moment_kg_m"):
        assert getattr(got, f) == pytest.approx(getattr(want, f), rel=1e-12, abs=1e-12), f
    assert len(res.conditions) == len(moves) + 1
    # the heel and trim traces end on the final condition's static values
    final = plan.scenario.ship.with_condition(got)
    assert res.static_heel_rad[-1] == pytest.approx(final.static_heel_rad(0.0))
    assert res.trim_rad[-1] == pytest.approx(final.static_trim_rad)


def test_the_plants_gm_is_the_ship_with_her_own_kg_raised_through_every_move():
    # a plant GM 10 % low: the ship's own mass 0.1*GM_0 higher than booked; the oracle adds
    # the plan's masses to that ship (Ship.add_mass) and reads her GM
    moves = [
        {"crane": "A", "x_m": 30.0 + 13 * k, "y_m": y, "tier": t, "mass_t": m, "kind": kind}
        for k, (y, t, m, kind) in enumerate(
            [
                (-6.25, 3, 18.0, "discharge"),
                (8.75, 2, 30.0, "discharge"),
                (3.75, 1, 22.0, "load"),
                (-1.25, 1, 12.5, "discharge"),
            ]
        )
    ]
    plan = _plan(moves, cranes=[{"name": "A"}])
    sc = plan.scenario
    plan = dataclasses.replace(
        plan, scenario=sc.replace(plant=dataclasses.replace(sc.plant, gm_factor=0.9))
    )
    res = run_operation(plan, controller="static")
    ship = sc.ship
    true = ship.with_condition(
        dataclasses.replace(ship.condition, kg_m=ship.condition.kg_m + 0.1 * ship.gm_m)
    )
    h = sc.container.height_m
    for mv, r in zip(moves, res.moves, strict=True):
        if r.landing is not None:  # its plant, on the condition at its start
            assert r.landing["true_gm_m"] == pytest.approx(true.gm_m, rel=1e-12)
            assert r.landing["booked_gm_m"] == pytest.approx(ship.gm_m, rel=1e-12)
        sign = 1.0 if mv["kind"] == "load" else -1.0
        z = 13.5 + (mv["tier"] - 1) * h + 0.5 * h
        ship = ship.add_mass(sign * mv["mass_t"] * 1e3, mv["x_m"], mv["y_m"], z)
        true = true.add_mass(sign * mv["mass_t"] * 1e3, mv["x_m"], mv["y_m"], z)
        assert r.gm["booked_m"] == pytest.approx(ship.gm_m, rel=1e-12)
        assert r.gm["true_m"] == pytest.approx(true.gm_m, rel=1e-12)
        assert np.isnan(r.gm["identified_m"])  # the static method identifies nothing
    assert res.moves[2].landing is not None
    assert res.summary()["gm_error"]["n"] == 0


def test_a_landing_inside_the_operation_is_the_landing_run_alone():
    plan = _plan(
        [{"crane": "A", "x_m": 70.0, "y_m": 6.25, "tier": 2, "mass_t": 28.0, "earliest_s": 3.0}],
        cranes=[{"name": "A"}],
    )
    res = run_operation(plan, seed=7)
    # the same landing, built by hand from the paper scenario
    base = plan.scenario
    h = base.container.height_m
    sc = base.replace(
        container=dataclasses.replace(
            base.container, mass_kg=28e3, x_m=70.0, y_m=6.25, surface_height_m=13.5 + h
        ),
        sensors=dataclasses.replace(base.sensors, inclinometer_enabled=True),
        roll=dataclasses.replace(base.roll, initial_heel_rad=None),
        sim=dataclasses.replace(base.sim, seed=7),
    )
    with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):  # as the operation runs
        alone = run(sc, make_controller("mpc", sc), stop_after_contact_s=20.0).metrics
    lnd = res.moves[0].landing
    assert lnd["touchdown_rel_velocity_m_s"] == alone.touchdown_rel_velocity_m_s
    assert lnd["release_time_s"] == alone.release_time_s
    assert lnd["gantry_loads"] == 0
    # a clean landing's GM fit is taken (the first of the crane: nothing to gate against)
    assert lnd["gm_rejection"] == "taken"
    assert res.summary()["gm_error"]["fits"] == {"taken": 1}


def _paper_landing(seed, **container):
    base = _plan([], cranes=[{"name": "A"}]).scenario
    return base.replace(
        container=dataclasses.replace(base.container, **container),
        sensors=dataclasses.replace(base.sensors, inclinometer_enabled=True),
        sim=dataclasses.replace(base.sim, seed=seed),
    )


def test_the_mpc_built_on_a_prior_lands_as_the_one_rebuilt_on_it():
    # make_controller(prior=...) builds the MPC once; the reference builds it booked, then a
    # second LandingMPC on the prior with its QP bounded by iterations afterwards
    from controller import LandingMPC

    sc = _paper_landing(4, mass_kg=22e3, y_m=-6.25)
    gm = float(sc.ship.gm_m)
    prior = IdentifiedShip(gm_m=0.9 * gm, gm_std_m=0.005, kg_shift_m=0.1 * gm, booked_gm_m=gm)
    booked = make_controller("mpc", sc)
    ref = LandingMPC(booked.ship, booked.landing_point, booked.config, prior=prior)
    bound_by_iterations(ref)
    once = make_controller("mpc", sc, prior=prior)
    assert once.model_ship.gm_m == ref.model_ship.gm_m
    assert once.model_ship.gm_m == pytest.approx(0.9 * gm)  # the prior is in the model
    got = run(sc, once, stop_after_contact_s=20.0)
    want = run(sc, ref, stop_after_contact_s=20.0)
    assert got.metrics.touchdown_rel_velocity_m_s == want.metrics.touchdown_rel_velocity_m_s
    assert np.array_equal(got.ticks["hoist_speed_ref_m_s"], want.ticks["hoist_speed_ref_m_s"])
    assert np.array_equal(got.series["gap_m"], want.series["gap_m"])


def test_ship_at_adds_the_done_part_of_each_transfer():
    ship = _plan([], cranes=[{"name": "A"}]).scenario.ship
    ledger = [
        Transfer(0.0, 10.0, 20e3, 40.0, 5.0, 15.0, 0),
        Transfer(4.0, 0.0, -8e3, 90.0, -3.0, 16.0, 1),
    ]
    at = ship_at(ship, ledger, 5.0)
    want = ship.condition.add_mass(10e3, 40.0, 5.0, 15.0).add_mass(-8e3, 90.0, -3.0, 16.0)
    assert at.condition == want
    assert ship_at(ship, ledger, -1.0) is ship
    # from the conditions after each whole transfer: the same additions from the done prefix
    whole = [ship.condition, ship.condition.add_mass(20e3, 40.0, 5.0, 15.0)]
    whole.append(whole[1].add_mass(-8e3, 90.0, -3.0, 16.0))
    for t in (-1.0, 4.0, 5.0, 10.0, 12.0):
        assert ship_at(ship, ledger, t, conditions=whole).condition == (
            ship_at(ship, ledger, t).condition
        )
    assert ship_at(ship, ledger, 12.0, conditions=whole).condition is whole[2]


def test_a_prior_is_rebased_on_the_new_condition():
    ship = _plan([], cranes=[{"name": "A"}]).scenario.ship
    prior = IdentifiedShip(gm_m=1.0, gm_std_m=0.01, kg_shift_m=0.1, booked_gm_m=1.1)
    heavier = ship.add_mass(500e3, 70.0, 0.0, 16.0)
    out = _rebased(prior, ship.displacement_kg, heavier)
    dkg = 0.1 * ship.displacement_kg / heavier.displacement_kg
    assert out.kg_shift_m == pytest.approx(dkg)
    assert out.gm_m == pytest.approx(heavier.gm_m - dkg)
    assert out.booked_gm_m == heavier.gm_m and out.gm_std_m == 0.01
    # the merge gate's candidate is the same mass's KG error: rebased alike
    pending = dataclasses.replace(prior, gm_candidate_m=0.9, gm_candidate_std_m=0.01)
    out = _rebased(pending, ship.displacement_kg, heavier)
    want = heavier.gm_m - (1.1 - 0.9) * ship.displacement_kg / heavier.displacement_kg
    assert out.gm_candidate_m == pytest.approx(want)
    assert abs(ship.static_trim_rad) < 1e-12  # even keel
    bow = ship.add_mass(100e3, 130.0, 0.0, 14.0)
    assert bow.static_trim_rad > 0.0  # bow down
    assert np.isfinite(bow.static_trim_rad)


def test_coordinated_cranes_announce_the_transfers_of_each_window():
    # B's landing has A's lift-off in its window; A's later load has nothing in its window
    # (and no prior: A's first move is a discharge)
    moves = [
        {
            "crane": "A",
            "x_m": 40.0,
            "y_m": 3.75,
            "tier": 2,
            "mass_t": 20.0,
            "kind": "discharge",
            "earliest_s": 5.0,
        },
        {"crane": "B", "x_m": 100.0, "y_m": -8.75, "tier": 1, "mass_t": 25.0, "earliest_s": 6.0},
        {"crane": "A", "x_m": 90.0, "y_m": 6.25, "tier": 1, "mass_t": 25.0, "earliest_s": 400.0},
    ]
    plan = _plan(moves)
    unc, coo = run_operation(plan), run_operation(plan, coordinated=True)
    assert not unc.info["coordinated"] and coo.info["coordinated"]
    by_u, by_c = {r.index: r for r in unc.moves}, {r.index: r for r in coo.moves}
    assert by_c[1].landing["gantry_loads"] == 1
    # the landing with a transfer in its window changes, the one without is the same

    def figures(r):
        return {k: v for k, v in r.landing.items() if k != "wall_time_s"}

    assert figures(by_c[1]) != figures(by_u[1])
    assert by_c[2].landing["gantry_loads"] == 0
    assert figures(by_c[2]) == figures(by_u[2])
    # isolated: B's landing without A's lift-off in its plant, on the same condition
    iso = {r.index: r for r in run_operation(plan, isolated=True).moves}
    assert iso[1].landing["gantry_loads"] == 0 and figures(iso[1]) != figures(by_u[1])
    assert iso[1].landing["booked_gm_m"] == by_u[1].landing["booked_gm_m"]
    assert figures(iso[2]) == figures(by_u[2])
    with pytest.raises(ConfigError, match="isolated"):
        run_operation(plan, coordinated=True, isolated=True)
    # the summary's legs partition the summed cycle; the landing legs are the release times
    s = unc.summary()
    assert sum(s["legs_s"].values()) == pytest.approx(s["cycle_sum_s"], rel=1e-12)
    assert s["cycle_sum_s"] == pytest.approx(sum(r.cycle_time_s for r in unc.moves), rel=1e-12)
    releases = [r.landing["release_time_s"] for r in unc.moves if r.landing is not None]
    assert s["legs_s"]["landing"] == pytest.approx(sum(releases), rel=1e-12)
