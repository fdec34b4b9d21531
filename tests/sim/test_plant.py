"""Plant physics against independent oracles (linear roll theory, energy, statics, contact)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ship_model import ConfigError, RollModel, spectral_peak_period_s
from ship_model.constants import G_M_S2
from sim.plant import (
    PlantParams,
    PlantState,
    build_plant,
    initial_state,
    outputs,
    transition,
)


def _run(P: PlantParams, st: PlantState, n: int, u: float = 0.0) -> list[PlantState]:
    out = [st]
    for _ in range(n):
        st = transition(st, u, P)
        out.append(st)
    return out


def _heel(states: list[PlantState]) -> np.ndarray:
    return np.array([s.heel_rad for s in states])


def _crossings(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Up-crossings of zero, linearly interpolated."""
    i = np.flatnonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


def test_small_free_decay_has_linear_period_damping_and_fft_peak(make_scenario):
    sc = make_scenario(
        {
            "roll": {"initial_heel_deg": 0.5, "quadratic_damping_n_m_s2": 0.0},
            "sim": {"dt_s": 0.005, "control_period_s": 0.05},
        }
    )
    P = build_plant(sc)
    lin = RollModel(sc.ship, sc.roll.params).linearize(0.0)
    w, zeta = lin.natural_frequency_rad_s, lin.damping_ratio
    period_d = 2.0 * math.pi / (w * math.sqrt(1.0 - zeta**2))
    n = int(4.2 * period_d / P.dt_s)
    states = _run(P, initial_state(sc, P), n)
    t = np.arange(n + 1) * P.dt_s
    phi = _heel(states)
    up = _crossings(t, phi)
    assert up.size >= 3
    assert np.mean(np.diff(up)) == pytest.approx(period_d, rel=2e-3)
    # log decrement between successive maxima
    imax = np.flatnonzero((phi[1:-1] > phi[:-2]) & (phi[1:-1] >= phi[2:])) + 1
    peaks = phi[imax]
    delta = np.mean(np.log(peaks[:-1] / peaks[1:]))
    zeta_meas = delta / math.sqrt(4.0 * math.pi**2 + delta**2)
    assert zeta_meas == pytest.approx(zeta, rel=0.02)
    assert spectral_peak_period_s(t, phi) == pytest.approx(period_d, rel=0.02)


def test_undamped_plant_conserves_roll_energy(make_scenario):
    sc = make_scenario(
        {
            "roll": {"initial_heel_deg": 6.0, "quadratic_damping_n_m_s2": 0.0},
            "plant": {"damping_factor": 0.0},
            "sim": {"dt_s": 0.005, "control_period_s": 0.05},
        }
    )
    P = build_plant(sc)
    ship = sc.ship
    wg = ship.displacement_kg * G_M_S2

    def energy(s: PlantState) -> float:
        # kinetic + the ship's own exact integral of GZ (eq. 1), not the plant's table
        return 0.5 * P.inertia_kg_m2 * s.roll_rate_rad_s**2 + wg * float(
            ship.dynamic_stability_m_rad(s.heel_rad)
        )

    states = _run(P, initial_state(sc, P), int(40.0 / P.dt_s))
    e = np.array([energy(s) for s in states[::50]])
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-5
    # the roll is really nonlinear at this amplitude: it swings through to the other side
    assert _heel(states).min() < math.radians(-5.5)


def test_other_gantry_load_settles_at_add_mass_static_heel_and_sinkage(make_scenario):
    load = {"time_s": 0.0, "mass_t": 40.0, "x_m": 35.0, "y_m": -7.0, "z_m": 14.8, "ramp_s": 1.0}
    sc = make_scenario(
        {
            "roll": {"initial_heel_deg": 0.0, "linear_damping_ratio": 1.0},
            "gantry": [load],
            "sim": {"dt_s": 0.005, "control_period_s": 0.05},
        }
    )
    P = build_plant(sc)
    st = _run(P, initial_state(sc, P), int(90.0 / P.dt_s))[-1]
    loaded = sc.ship.add_mass(40e3, 35.0, -7.0, 14.8)
    expected = loaded.static_heel_rad()
    assert expected > math.radians(0.5)  # the load at -y lifts port: positive heel
    assert st.heel_rad == pytest.approx(expected, abs=2e-6)
    assert st.heave_m == pytest.approx(loaded.draft_m - sc.ship.draft_m, abs=1e-5)
    assert st.heave_m == pytest.approx(sc.ship.sinkage_m(40e3), rel=0.02)


def test_container_resting_on_deck_compresses_contact_and_lists_the_ship(make_scenario):
    sc = make_scenario(
        {
            "roll": {"initial_heel_deg": 0.0, "linear_damping_ratio": 1.0},
            "plant": {"heave_damping_ratio": 1.0},
            "sim": {"dt_s": 0.002, "control_period_s": 0.05},
        }
    )
    P = build_plant(sc)
    st0 = initial_state(sc, P)
    weight = sc.container.mass_kg * G_M_S2
    deck0 = outputs(st0, P).deck_z_m
    # container put on the deck with 2 m of slack rope
    st = dataclasses.replace(
        st0,
        container_z_m=deck0 - weight / P.contact_stiffness_n_m,
        rope_length_m=st0.rope_length_m + 2.0 + sc.container.start_height_m,
    )
    states = _run(P, st, int(80.0 / P.dt_s))
    final = outputs(states[-1], P)
    assert final.rope_force_n == 0.0
    assert min(outputs(s, P).rope_force_n for s in states[::100]) == 0.0
    assert final.contact_force_n == pytest.approx(weight, rel=1e-4)
    assert -final.gap_m == pytest.approx(weight / sc.plant.contact_stiffness_n_m, rel=1e-4)
    # the weight on the deck acts like the mass added at the landing surface (ship_model's
    # new loading condition); the plant keeps the booked cross curves, hence 1e-3
    c = sc.container
    loaded = sc.ship.add_mass(c.mass_kg, c.x_m, c.y_m, c.surface_height_m)
    assert states[-1].heel_rad == pytest.approx(loaded.static_heel_rad(), rel=1e-3)
    assert states[-1].heel_rad == pytest.approx(P.loaded_static_heel_rad(), abs=1e-7)
    assert states[-1].heave_m == pytest.approx(sc.ship.sinkage_m(sc.container.mass_kg), rel=1e-3)


def test_hanging_container_rope_holds_weight_and_slack_rope_pulls_nothing(paper):
    P = build_plant(paper)
    st = initial_state(paper, P)
    o = outputs(st, P)
    weight = paper.container.mass_kg * G_M_S2
    assert o.rope_force_n == pytest.approx(weight, rel=1e-12)
    assert o.contact_force_n == 0.0
    assert o.encoder_position_m == pytest.approx(st.container_z_m, abs=1e-9)
    # hold still: the rope stays in equilibrium
    st1 = _run(P, st, 200)[-1]
    assert st1.container_z_m == pytest.approx(st.container_z_m, abs=1e-9)
    # 1 cm of slack (rope longer than the hanging distance): no force, never negative
    hanging_m = st.rope_length_m * (1 + weight / P.rope_ea_n)
    slack = dataclasses.replace(st, rope_length_m=hanging_m + 0.01, container_v_m_s=-0.3)
    assert outputs(slack, P).rope_force_n == 0.0
    falling = _run(P, slack, 20)  # 20 ms of free fall: the slack is not yet taken up
    assert all(outputs(s, P).rope_force_n == 0.0 for s in falling)
    assert falling[-1].container_v_m_s == pytest.approx(-0.3 - G_M_S2 * 20 * P.dt_s, rel=1e-9)


def test_plant_deck_height_matches_ship_deck_elevation(paper):
    P = build_plant(paper)
    st0 = initial_state(paper, P)
    c = paper.container
    for heel_deg, sink in ((0.0, 0.0), (2.0, 0.01), (-3.5, -0.02)):
        st = dataclasses.replace(st0, heel_rad=math.radians(heel_deg), heave_m=sink)
        want = paper.ship.deck_elevation_m(
            [c.x_m, c.y_m, c.surface_height_m],
            math.radians(heel_deg),
            water_level_m=paper.sim.water_level_m,
            sinkage_m=sink,
        )
        assert outputs(st, P).deck_z_m == pytest.approx(float(want), abs=1e-12)


def test_drive_lag_dead_time_and_limits(paper):
    P = build_plant(paper)
    st = initial_state(paper, P)
    states = _run(P, st, int(6.0 / P.dt_s), u=-5.0)  # beyond the speed limit: clipped
    v = np.array([s.drum_speed_m_s for s in states])
    dead = P.dead_steps
    assert dead == round(paper.plant.hoist_dead_time_s / P.dt_s) and dead > 0
    assert np.all(v[: dead + 1] == 0.0) and v[dead + 1] < 0.0
    acc = np.diff(v) / P.dt_s
    assert np.min(acc) >= -paper.hoist.max_accel_m_s2 * (1 + 1e-9)
    assert v[-1] == pytest.approx(-paper.hoist.max_speed_m_s, abs=1e-6)
    assert np.min(v) >= -paper.hoist.max_speed_m_s - 1e-9
    # a small step (no acceleration limiting) follows the first-order lag after the dead time
    u = -0.02
    states = _run(P, st, int(1.0 / P.dt_s), u=u)
    v = np.array([s.drum_speed_m_s for s in states])
    t = (np.arange(v.size) - dead) * P.dt_s
    want = np.where(t > 0, u * (1.0 - np.exp(-np.maximum(t, 0) / paper.plant.hoist_lag_s)), 0.0)
    assert np.max(np.abs(v - want)) < 1e-8


def test_plant_is_pure(paper):
    P = build_plant(paper)
    st = initial_state(paper, P)
    a = transition(st, -1.0, P)
    b = transition(st, -1.0, P)
    assert a == b and a is not b
    assert st.step == 0 and a.step == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.dt_s = 0.1  # type: ignore[misc]


def test_too_large_step_for_the_contact_raises(make_scenario):
    with pytest.raises(ConfigError, match="sim.dt_s"):
        build_plant(
            make_scenario(
                {
                    "plant": {"contact_stiffness_n_m": 1e9},
                    "sim": {"dt_s": 0.01, "control_period_s": 0.05},
                }
            )
        )


def test_gm_factor_moves_the_plant_period(make_scenario):
    base = build_plant(make_scenario())
    soft = build_plant(make_scenario({"plant": {"gm_factor": 0.81}}))
    # the restoring slope scales with GM: the period with 1/sqrt(0.81)
    assert soft.natural_period_s(0.0) / base.natural_period_s(0.0) == pytest.approx(
        1.0 / 0.9, rel=2e-3
    )


def _drop_energy_run(make_scenario, *, damped: bool, dt_s: float, duration_s: float, drop_m: float):
    """Drop the container from ``drop_m`` above the deck on a slack rope, drive at rest.

    Returns (energy per plant step relative to the initial one, in units of m*g*drop_m; gap).
    The energy is kinetic (roll, heave, container) plus potential: the exact integral of the
    plant's restoring table (piecewise linear), the heave spring, gravity on the container, the
    contact spring ``k_c*min(gap, 0)**2/2`` and the rope ``(EA/L)*e**2/2``.
    """
    changes: dict = {
        "roll": {"initial_heel_deg": 0.0, "quadratic_damping_n_m_s2": 0.0},
        "sim": {"dt_s": dt_s, "control_period_s": 0.05},
    }
    if not damped:
        changes["plant"] = {
            "damping_factor": 0.0,
            "heave_damping_ratio": 0.0,
            "contact_damping_ratio": 0.0,
            "rope_damping_ratio": 0.0,
        }
    sc = make_scenario(changes)
    P = build_plant(sc)
    st0 = initial_state(sc, P)
    deck0 = outputs(st0, P).deck_z_m
    st = dataclasses.replace(
        st0,
        container_z_m=deck0 + drop_m,
        rope_length_m=st0.rope_length_m + sc.container.start_height_m - drop_m + 2.0,
    )
    tab = np.asarray(P.restoring_n_m[0])
    h = P.heel_table_step_rad
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (tab[1:] + tab[:-1]) * h)])

    def work(phi: float) -> float:
        u = (phi - P.heel_table_min_rad) / h
        i = int(u)
        f = u - i
        return cum[i] + tab[i] * f * h + (tab[i + 1] - tab[i]) * f * f * h / 2.0

    w0 = work(0.0)
    m = P.container_mass_kg
    top = P.trolley_height_m - P.container_height_m

    def energy(s: PlantState) -> tuple[float, float]:
        o = outputs(s, P)
        e = top - s.container_z_m - s.rope_length_m
        return (
            0.5 * P.inertia_kg_m2 * s.roll_rate_rad_s**2
            + work(s.heel_rad)
            - w0
            + 0.5 * P.heave_mass_kg * s.heave_rate_m_s**2
            + 0.5 * P.heave_stiffness_n_m * s.heave_m**2
            + 0.5 * m * s.container_v_m_s**2
            + m * G_M_S2 * s.container_z_m
            + 0.5 * P.contact_stiffness_n_m * min(o.gap_m, 0.0) ** 2
            + (0.5 * P.rope_ea_n / s.rope_length_m * e * e if e > 0.0 else 0.0)
        ), o.gap_m

    states = _run(P, st, int(round(duration_s / dt_s)))
    eg = np.array([energy(s) for s in states])
    return (eg[:, 0] - eg[0, 0]) / (m * G_M_S2 * drop_m), eg[:, 1]


def test_contact_creates_no_energy_undamped_bounces_conserve_it(make_scenario):
    errs = []
    for dt in (0.002, 0.001):
        de, gap = _drop_energy_run(
            make_scenario, damped=False, dt_s=dt, duration_s=10.0, drop_m=0.5
        )
        # a real elastic bounce: the container leaves the deck again, many times
        bounces = np.sum((gap[1:] > 0.0) & (gap[:-1] <= 0.0))
        assert bounces >= 10
        errs.append(np.max(np.abs(de)))
    # conserved to the integrator's error at the contact kink (second order in dt)
    assert errs[1] < 2e-3
    assert errs[1] < 0.5 * errs[0]


def test_contact_with_damping_never_raises_the_energy(make_scenario):
    de, gap = _drop_energy_run(make_scenario, damped=True, dt_s=0.001, duration_s=10.0, drop_m=0.5)
    assert np.max(de) <= 1e-9
    # the drop's energy is dissipated (the container comes to rest on the deck) ...
    assert de[-1] < -1.0
    assert gap[-1] < 0.0 and np.all(gap[-2000:] < 0.0)
    # ... and the energy never rises between two plant steps by more than round-off
    assert np.max(np.diff(de)) <= 1e-9
