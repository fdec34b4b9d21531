"""The plant in three degrees of freedom (``[plant] dof = "3dof"``) and its compiled kernel.

Oracles: the linear oscillators of `ship_model.motions` (damped heave and pitch periods, log
decrement), the booklet's statics (parallel sinkage w/TPC, trim w*d/MCT, `Ship.add_mass`),
energy conservation without damping, `Ship.deck_elevation_m` with heel, trim and sinkage, and
the reference Python kernel of `sim.plant` for the compiled one (`sim.plant_jit`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ship_model import ConfigError, ship_motions
from ship_model.constants import G_M_S2
from sim import make_controller, run
from sim.closed_loop import SERIES
from sim.plant import PlantParams, PlantState, build_plant, initial_state, outputs, transition
from sim.plant_jit import RECORD_ROWS, compiled_kernel

FAST = {"dt_s": 0.005, "control_period_s": 0.05}


def _run(P: PlantParams, st: PlantState, n: int, u: float = 0.0) -> list[PlantState]:
    out = [st]
    for _ in range(n):
        st = transition(st, u, P)
        out.append(st)
    return out


def _period_and_zeta(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    i = np.flatnonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))
    up = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])
    imax = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
    peaks = y[imax]
    delta = float(np.mean(np.log(peaks[:-1] / peaks[1:])))
    return float(np.mean(np.diff(up))), delta / math.sqrt(4.0 * math.pi**2 + delta**2)


def test_roll_dof_is_the_default_and_keeps_trim_zero(make_scenario):
    sc = make_scenario({"roll": {"initial_heel_deg": 1.0}, "sim": FAST})
    assert sc.plant.dof == "roll"
    P = build_plant(sc)
    assert not P.pitch
    states = _run(P, initial_state(sc, P), 400)
    assert all(s.trim_rad == 0.0 and s.trim_rate_rad_s == 0.0 for s in states)


def test_free_pitch_and_heave_decay_match_the_oscillators(make_scenario):
    sc = make_scenario({"plant": {"dof": "3dof"}, "roll": {"initial_heel_deg": 0.0}, "sim": FAST})
    P = build_plant(sc)
    mo = ship_motions(sc.ship, sc.plant.motion_params())
    st = dataclasses.replace(initial_state(sc, P), trim_rad=1e-3, heave_m=0.02)
    n = int(4.0 * max(mo.pitch_period_s, mo.heave_period_s) / P.dt_s)
    states = _run(P, st, n)
    t = np.arange(n + 1) * P.dt_s
    for y, period, zeta in (
        (np.array([s.trim_rad for s in states]), mo.pitch_period_s, mo.pitch_damping_ratio),
        (np.array([s.heave_m for s in states]), mo.heave_period_s, mo.heave_damping_ratio),
    ):
        # the hanging container's rope is far stiffer than the ship: no coupling to it
        got_period, got_zeta = _period_and_zeta(t, y)
        assert got_period == pytest.approx(period / math.sqrt(1.0 - zeta**2), rel=3e-3)
        assert got_zeta == pytest.approx(zeta, rel=0.02)
    assert 5.0 < mo.pitch_period_s < 8.0  # B-354 with the assumed gyration radius 0.25 L


def test_undamped_pitch_conserves_its_energy(make_scenario):
    sc = make_scenario(
        {"plant": {"dof": "3dof", "pitch_damping_ratio": 0.0}, "roll": {"initial_heel_deg": 0.0}}
        | {"sim": FAST}
    )
    P = build_plant(sc)
    st = dataclasses.replace(initial_state(sc, P), trim_rad=2e-3)

    def energy(s: PlantState) -> float:
        return 0.5 * P.pitch_inertia_kg_m2 * s.trim_rate_rad_s**2 + 0.5 * (
            P.pitch_stiffness_n_m_rad * s.trim_rad**2
        )

    e = np.array([energy(s) for s in _run(P, st, 4000)[::20]])
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-6


def test_container_on_deck_sinks_and_trims_the_ship_as_the_booklet_says(make_scenario):
    sc = make_scenario(
        {
            "plant": {"dof": "3dof", "heave_damping_ratio": 1.0, "pitch_damping_ratio": 1.0},
            "container": {"x_m": 120.0},
            "roll": {"initial_heel_deg": 0.0, "linear_damping_ratio": 1.0},
            "sim": {"dt_s": 0.002, "control_period_s": 0.05},
        }
    )
    P = build_plant(sc)
    st0 = initial_state(sc, P)
    weight = sc.container.mass_kg * G_M_S2
    st = dataclasses.replace(
        st0,
        container_z_m=outputs(st0, P).deck_z_m - weight / P.contact_stiffness_n_m,
        rope_length_m=st0.rope_length_m + 2.0 + sc.container.start_height_m,
    )
    final = _run(P, st, int(60.0 / P.dt_s))[-1]
    ship, c = sc.ship, sc.container
    assert outputs(final, P).contact_force_n == pytest.approx(weight, rel=1e-4)
    trim_mct = c.mass_kg * (c.x_m - ship.lcf_m) / ship.mct_kg_m_per_cm / 100.0 / ship.length_m
    assert final.trim_rad == pytest.approx(trim_mct, rel=2e-3)  # w*d/MCT, first order
    assert final.trim_rad == pytest.approx(P.loaded_static_trim_rad(), rel=2e-3)
    loaded = ship.add_mass(c.mass_kg, c.x_m, c.y_m, c.surface_height_m)
    assert final.trim_rad == pytest.approx(loaded.static_trim_rad, rel=0.02)
    assert final.heave_m == pytest.approx(c.mass_kg / ship.tpc_kg_m, rel=2e-3)  # w/TPC


def test_other_gantry_load_settles_at_its_add_mass_trim(make_scenario):
    load = {"time_s": 0.0, "mass_t": 40.0, "x_m": 130.0, "y_m": 0.0, "z_m": 14.8, "ramp_s": 1.0}
    sc = make_scenario(
        {
            "plant": {"dof": "3dof", "pitch_damping_ratio": 1.0},
            "roll": {"initial_heel_deg": 0.0, "linear_damping_ratio": 1.0},
            "gantry": [load],
            "sim": FAST,
        }
    )
    P = build_plant(sc)
    final = _run(P, initial_state(sc, P), int(40.0 / P.dt_s))[-1]
    loaded = sc.ship.add_mass(40e3, 130.0, 0.0, 14.8)
    assert loaded.static_trim_rad > 1e-4
    assert final.trim_rad == pytest.approx(loaded.static_trim_rad, rel=1e-6)


def test_3dof_deck_height_matches_ship_deck_elevation(make_scenario):
    sc = make_scenario({"plant": {"dof": "3dof"}, "container": {"x_m": 20.0}})
    P = build_plant(sc)
    st0 = initial_state(sc, P)
    c = sc.container
    for heel_deg, sink, trim in ((0.0, 0.0, 0.0), (2.0, 0.01, 1e-3), (-3.5, -0.02, -2e-3)):
        st = dataclasses.replace(st0, heel_rad=math.radians(heel_deg), heave_m=sink, trim_rad=trim)
        want = sc.ship.deck_elevation_m(
            [c.x_m, c.y_m, c.surface_height_m],
            math.radians(heel_deg),
            water_level_m=sc.sim.water_level_m,
            sinkage_m=sink,
            trim_rad=trim,
        )
        assert outputs(st, P).deck_z_m == pytest.approx(float(want), abs=1e-12)


def test_bad_dof_and_plant_kernel_raise(make_scenario):
    with pytest.raises(ConfigError, match=r"plant\.dof"):
        make_scenario({"plant": {"dof": "6dof"}})
    with pytest.raises(ConfigError, match=r"sim\.plant_kernel"):
        make_scenario({"sim": {"plant_kernel": "fortran"}})


# ---------------------------------------------------------------------------- compiled kernel
def _reference_record(P: PlantParams, st: PlantState, refs: np.ndarray) -> np.ndarray:
    """The reference kernel's series (`RECORD_ROWS`) over the references (dead time off)."""
    rec = np.zeros((len(RECORD_ROWS), refs.size + 1))
    k = compiled_kernel(P)  # only its record function, on the reference states
    k.record(rec, 0, np.array(st.vector()), 0.0)
    for i, u in enumerate(refs):
        st = transition(st, float(u), P)
        k.record(rec, i + 1, np.array(st.vector()), float(u))
    return rec


@pytest.mark.parametrize("dof", ["roll", "3dof"])
@pytest.mark.parametrize("name", ["busy_ship", "swell"])
def test_compiled_kernel_matches_the_reference(dof, name):
    import tomllib
    from importlib.resources import files

    from sim.scenario import scenario_from_dict

    doc = tomllib.loads(files("sim.scenarios").joinpath(f"{name}.toml").read_text())
    doc.setdefault("plant", {}).update({"dof": dof, "hoist_dead_time_s": 0.0})
    doc.setdefault("sim", {}).update({"dt_s": 0.002, "control_period_s": 0.05})
    sc = scenario_from_dict(doc)
    P = build_plant(sc)
    st = initial_state(sc, P)
    # descend at full speed, then hold: contact, the other gantries' loads and swell
    n = 9000
    refs = np.where(np.arange(n) < 6500, -1.5, 0.0)
    want = _reference_record(P, st, refs)
    kern = compiled_kernel(P)
    rec = np.zeros_like(want)
    kern.record(rec, 0, np.array(st.vector()), 0.0)
    x = np.array(st.vector())
    k, first = 0, -1
    for j in range(0, n, 25):
        k, c = kern.advance(x, k, refs[j : j + 25], rec, k_drive=n + 1)
        first = c if first < 0 else first
    assert k == n
    gap = want[RECORD_ROWS.index("gap_m")]
    assert first == int(np.flatnonzero(gap <= 0.0)[0])  # the run touches down
    # the same operations in the same order: equal to the last bit on this machine; the
    # stated tolerance allows a libm that rounds sin/cos differently
    np.testing.assert_allclose(rec, want, rtol=1e-12, atol=1e-12)


def test_record_rows_are_the_closed_loop_series():
    assert set(RECORD_ROWS) == set(SERIES)


def test_compiled_kernel_raises_simulation_error(make_scenario):
    from sim.plant import SimulationError

    sc = make_scenario({"sim": FAST})
    P = build_plant(sc)
    kern = compiled_kernel(P)
    x = np.array(initial_state(sc, P).vector())
    x[0] = math.radians(60.0)  # beyond the plant's 45 deg table
    rec = np.zeros((len(RECORD_ROWS), 10))
    with pytest.raises(SimulationError, match="heel"):
        kern.advance(x, 0, np.zeros(5), rec, k_drive=100)
    x = np.array(initial_state(sc, P).vector())
    x[6] = -1.0
    with pytest.raises(SimulationError, match="rope length"):
        kern.advance(x, 0, np.zeros(5), rec, k_drive=100)


def test_closed_loop_same_landing_with_both_kernels(make_scenario):
    results = []
    for kernel_name in ("python", "compiled"):
        sc = make_scenario({"sim": {"plant_kernel": kernel_name, "duration_s": 40.0}})
        results.append(run(sc, make_controller("static", sc), stop_after_contact_s=8.0))
    a, b = results
    assert a.metrics.touchdown_rel_velocity_m_s == pytest.approx(
        b.metrics.touchdown_rel_velocity_m_s, abs=1e-12
    )
    for key in SERIES:
        np.testing.assert_allclose(a.series[key], b.series[key], rtol=1e-12, atol=1e-12)
