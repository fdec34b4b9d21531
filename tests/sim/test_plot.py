"""The plot: phase legend, event lines across every panel at the events' times, the landing
window, legends off the data, and a clear error for a result that lacks what the plot draws.

The oracle is a hand-made run whose events are known by construction: the gap closes at 1 m/s
to contact at 6 s, the rope force falls linearly from the weight at 8 s to zero at 10 s (on
deck, <= 2 % of the weight, from 9.96 s), the phases change at 5, 6.5 and 11 s (released at
11 s), and two other gantries' loads start at 1 and 3 s.
"""

from __future__ import annotations

import dataclasses
import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from controller.interface import Phase  # noqa: E402
from ship_model.constants import G_M_S2  # noqa: E402
from sim.closed_loop import SimResult, make_controller, run  # noqa: E402
from sim.metrics import compute_metrics  # noqa: E402
from sim.plot import (  # noqa: E402
    EVENT_GID_PREFIX,
    LANDING_LEAD_S,
    LANDING_TAIL_S,
    PHASE_LABELS,
    PlotDataError,
    landing_window_s,
    plot_result,
)

DT_S = 0.01
PERIOD_S = 0.05
MASS_KG = 36_000.0
T_CONTACT_S = 6.0
T_ON_DECK_S = 9.96  # rope = W*(10 - t)/2 <= 0.02*W
T_RELEASE_S = 11.0
GANTRY_LOADS = (
    {"time_s": 1.0, "ramp_s": 1.0, "mass_kg": 40_000.0, "y_m": -7.0},
    {"time_s": 3.0, "ramp_s": 1.0, "mass_kg": -30_000.0, "y_m": 4.5},
)


def _phase_at(t_s: np.ndarray) -> np.ndarray:
    ph = np.full(t_s.shape, int(Phase.APPROACH))
    ph[t_s >= 5.0 - 1e-9] = int(Phase.TOUCHDOWN)
    ph[t_s >= 6.5 - 1e-9] = int(Phase.LOAD_TRANSFER)
    ph[t_s >= T_RELEASE_S - 1e-9] = int(Phase.RELEASED)
    return ph


@pytest.fixture(scope="module")
def result() -> SimResult:
    """The hand-made run of the module docstring, 20 s."""
    n = 2001
    t = np.arange(n) * DT_S
    weight_n = MASS_KG * G_M_S2
    gap = np.maximum(T_CONTACT_S - t, -1e-3)
    deck = 4.5 + 0.1 * np.sin(0.5 * t)
    rope = weight_n * np.clip((10.0 - t) / 2.0, 0.0, 1.0)
    v_rel = np.where(t < T_CONTACT_S, -1.0, 0.0)
    series = {
        "t_s": t,
        "container_z_m": deck + gap,
        "deck_z_m": deck,
        "gap_m": gap,
        "rel_velocity_m_s": v_rel,
        "drum_speed_m_s": v_rel,
        "heel_rad": np.radians(0.5) * np.cos(0.6 * t),
        "rope_force_n": rope,
        "contact_force_n": weight_n - rope,
        "rope_length_m": 20.0 - np.minimum(t, T_CONTACT_S),
    }
    steps = np.arange(0, n - 1, int(round(PERIOD_S / DT_S)))
    tt = steps * DT_S
    phase = _phase_at(tt)
    ticks = {
        "t_s": tt,
        "step": steps,
        "hoist_speed_ref_m_s": v_rel[steps],
        "phase": phase,
        "status": np.zeros(steps.size, dtype=int),
        "fallback": np.zeros(steps.size, dtype=bool),
        "gap_meas_m": gap[steps],
    }
    metrics = compute_metrics(
        t_s=t,
        gap_m=gap,
        rel_velocity_m_s=v_rel,
        rope_force_n=rope,
        contact_force_n=weight_n - rope,
        heel_rad=series["heel_rad"],
        tick_step=steps,
        tick_phase=phase,
        tick_status=ticks["status"],
        tick_fallback=ticks["fallback"],
        step_time_s=np.full(steps.size, 1e-4),
        solve_time_s=np.full(steps.size, 5e-5),
        container_mass_kg=MASS_KG,
        start_height_m=T_CONTACT_S,
        max_speed_m_s=1.5,
        max_accel_m_s2=0.6,
        static_heel_final_rad=0.0,
        roll_period_s=10.0,
        rope_length_m=series["rope_length_m"],
    )
    return SimResult(
        scenario="hand-made",
        controller="none",
        metrics=metrics,
        series=series,
        ticks=ticks,
        dt_s=DT_S,
        control_period_s=PERIOD_S,
        wall_time_s=0.0,
        info={"gantry_loads": GANTRY_LOADS},
    )


@pytest.fixture(scope="module")
def fig(result):
    f = plot_result(result)
    f.canvas.draw()
    yield f
    plt.close(f)


def _event_lines(ax) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for line in ax.get_lines():
        gid = line.get_gid() or ""
        if gid.startswith(EVENT_GID_PREFIX):
            x = np.asarray(line.get_xdata(), dtype=float)
            assert x[0] == x[-1]  # vertical
            out.setdefault(gid.removeprefix(EVENT_GID_PREFIX), []).append(float(x[0]))
    return out


def test_the_oracle_run_has_the_constructed_events(result):
    m = result.metrics
    assert m.landed and m.transferred and m.released
    assert m.landing_time_s == pytest.approx(T_CONTACT_S, abs=1e-9)
    assert m.transfer_time_s == pytest.approx(T_ON_DECK_S, abs=DT_S + 1e-9)
    assert m.release_time_s == pytest.approx(T_RELEASE_S, abs=1e-9)


def test_event_lines_on_every_panel_at_the_event_times(fig):
    expected = {
        "touchdown": [T_CONTACT_S],
        "transferred": [T_ON_DECK_S],
        "released": [T_RELEASE_S],
        "gantry_load": [1.0],
        "gantry_discharge": [3.0],
    }
    assert len(fig.axes) == 12  # six rows, whole run and landing window
    for ax in fig.axes:
        got = _event_lines(ax)
        assert set(got) == set(expected)
        for kind, times in expected.items():
            assert sorted(got[kind]) == pytest.approx(times, abs=DT_S + 1e-9), kind


def test_figure_legend_names_each_phase_and_event_once(fig):
    (legend,) = fig.legends
    texts = [t.get_text() for t in legend.get_texts()]
    for phase in Phase:  # all four occur in the hand-made run
        assert texts.count(PHASE_LABELS[phase]) == 1
    events = [t for t in texts if " s" in t and not t.startswith("events")]
    assert len(events) == 5
    assert any(t.startswith("touchdown (first contact) 6.00 s") for t in events)
    assert any(t.startswith("released (controller) 11.00 s") for t in events)
    assert any("loads 40 t at 1.0 s" in t for t in events)
    assert any("discharges 30 t at 3.0 s" in t for t in events)
    # the panels' own legends name series only
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is not None:
            for t in leg.get_texts():
                assert t.get_text() not in texts


def test_landing_window_is_zoomed_and_fitted(result, fig):
    t0, t1 = landing_window_s(result)
    assert t0 == pytest.approx(T_CONTACT_S - LANDING_LEAD_S)
    assert t1 == pytest.approx(T_RELEASE_S + LANDING_TAIL_S)
    full, zoom = fig.axes[:6], fig.axes[6:]
    for ax in zoom:
        assert ax.get_xlim() == pytest.approx((t0, t1))
    for ax in full:
        assert ax.get_xlim() == pytest.approx((0.0, 20.0))
    # the window's height panel fits the data inside it: the container starts 4 m above the
    # deck at t0 (gap = 6 - t), not 6 m as at the start of the run
    lo, hi = zoom[0].get_ylim()
    assert 4.5 + 4.0 < hi < 4.5 + 6.0 * 0.9


def test_labels_state_datums_and_signs(fig):
    labels = [ax.get_ylabel() for ax in fig.axes[:6]]
    assert "gantry base" in labels[0]
    assert "container bottom" in labels[1] and "landing surface" in labels[1]
    assert "container" in labels[2] and "deck" in labels[2] and "+ separating" in labels[2]
    assert "+ hoisting" in labels[3]
    assert "+ lifts port" in labels[4]


def test_no_legend_overlaps_a_panel(fig):
    renderer = fig.canvas.get_renderer()
    boxes = [ax.get_window_extent(renderer) for ax in fig.axes]
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert len(legends) == 1 + 6
    for leg in legends:
        lb = leg.get_window_extent(renderer)
        for box in boxes:
            assert not lb.overlaps(box)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda r: dataclasses.replace(r, series={**r.series, "gap_m": np.zeros((2001, 2))}),
            "series['gap_m']: shape",
        ),
        (
            lambda r: dataclasses.replace(
                r, series={k: v for k, v in r.series.items() if k != "heel_rad"}
            ),
            "series: missing 'heel_rad'",
        ),
        (
            lambda r: dataclasses.replace(
                r, ticks={k: v for k, v in r.ticks.items() if k != "phase"}
            ),
            "ticks: missing 'phase'",
        ),
        (
            lambda r: dataclasses.replace(
                r, ticks={**r.ticks, "gap_meas_m": r.ticks["gap_meas_m"][:-1]}
            ),
            "ticks['gap_meas_m']: shape",
        ),
        (lambda r: dataclasses.replace(r, info={}), "info['gantry_loads']: missing"),
        (
            lambda r: dataclasses.replace(r, info={"gantry_loads": ({"time_s": math.nan},)}),
            "info['gantry_loads'][0].time_s",
        ),
        (
            lambda r: dataclasses.replace(r, series={k: v[:1] for k, v in r.series.items()}),
            "at least 2",
        ),
    ],
)
def test_missing_data_is_refused_before_drawing(result, change, message):
    bad = change(result)
    before = plt.get_fignums()
    with pytest.raises(PlotDataError, match=message.replace("[", r"\[").replace("(", r"\(")):
        plot_result(bad)
    assert plt.get_fignums() == before  # no figure left open
    assert issubclass(PlotDataError, ValueError)


def test_closed_loop_records_the_other_gantries_loads(make_scenario):
    loads = [
        {"time_s": 0.2, "mass_t": 40.0, "x_m": 35.0, "y_m": -7.0, "z_m": 14.8},
        {"time_s": 0.1, "mass_t": -30.0, "x_m": 105.0, "y_m": 4.5, "z_m": 15.8, "ramp_s": 0.0},
    ]
    sc = make_scenario({"gantry": loads, "sim": {"duration_s": 0.5}})
    res = run(sc, make_controller("static", sc))
    assert res.info["gantry_loads"] == (  # in time order, SI
        {"time_s": 0.1, "ramp_s": 0.0, "mass_kg": -30_000.0, "y_m": 4.5},
        {"time_s": 0.2, "ramp_s": 1.0, "mass_kg": 40_000.0, "y_m": -7.0},
    )
    bare = make_scenario({"sim": {"duration_s": 0.5}})
    assert run(bare, make_controller("static", bare)).info["gantry_loads"] == ()
