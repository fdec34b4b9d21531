"""Plot of a closed-loop run (matplotlib is imported inside `plot_result` only).

One figure, six rows of panels against time, in two columns: the whole run on the left and the
landing window on the right (`landing_window_s`: from 4 s before first contact to 3 s after the
later of the load transfer and the release), where the y axes fit the data inside the window.
The controller's phases are shaded bands; the events are vertical lines across every panel:
touchdown (first contact), load transferred, released, and the start of each other gantry's
load or discharge. Phases and events are labelled once, in the figure's legend below the
panels; each row's series are labelled in a legend right of the row, outside the axes.

The gap axes are linear within +-1 cm and logarithmic beyond (the descent's metres and the
contact's millimetres on one axis); in the landing window the relative velocity axis is linear
within +-5 cm/s and logarithmic beyond, so the touchdown speed reads off the axis.

Datums and signs, as the simulator records them (`sim.closed_loop.SERIES`): heights are above
the gantry's base, z up; the gap is container bottom minus landing surface; the relative
velocity is container minus deck vertical speed (+ = separating, - = closing); hoist speeds are
+ when hoisting; heel is + when it lifts the port side (`ship_model`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.interface import Phase
from ship_model.errors import GantryMpcError
from sim.closed_loop import SimResult
from sim.metrics import RETENSION_FORCE_FRACTION, TRANSFER_FORCE_FRACTION

__all__ = [
    "LANDING_LEAD_S",
    "LANDING_TAIL_S",
    "MIN_ZOOM_SPAN_FRACTION",
    "PHASE_LABELS",
    "REQUIRED_SERIES",
    "REQUIRED_TICKS",
    "PlotDataError",
    "PlotEvent",
    "landing_window_s",
    "plot_events",
    "plot_result",
]

#: Plant series `plot_result` draws (`SimResult.series`).
REQUIRED_SERIES: tuple[str, ...] = (
    "t_s",
    "container_z_m",
    "deck_z_m",
    "gap_m",
    "rel_velocity_m_s",
    "drum_speed_m_s",
    "heel_rad",
    "rope_force_n",
    "contact_force_n",
)
#: Controller-tick columns `plot_result` draws (`SimResult.ticks`).
REQUIRED_TICKS: tuple[str, ...] = ("t_s", "phase", "hoist_speed_ref_m_s", "gap_meas_m")

#: The landing window starts this long before first contact, s.
LANDING_LEAD_S: float = 4.0
#: The landing window ends this long after the last of touchdown, transfer and release, s.
LANDING_TAIL_S: float = 3.0

#: Tick values of the landing window's relative velocity (symlog) axis, m/s.
_REL_VELOCITY_TICKS_M_S = (-1.0, -0.3, -0.05, -0.02, 0.0, 0.02, 0.05)
#: Half-width of the linear part of the symlog axes: gap, m; the window's relative velocity, m/s.
_GAP_LINEAR_M = 0.01
_REL_VELOCITY_LINEAR_M_S = 0.05
#: A zoomed panel's y range is at least this fraction of the whole run's.
MIN_ZOOM_SPAN_FRACTION: float = 0.05

#: Legend text of each phase band.
PHASE_LABELS: dict[Phase, str] = {
    Phase.APPROACH: "approach (unshaded)",
    Phase.TOUCHDOWN: "touchdown",
    Phase.LOAD_TRANSFER: "load transfer",
    Phase.RELEASED: "released",
}
_PHASE_COLOURS = {
    Phase.APPROACH: "#ffffff",
    Phase.TOUCHDOWN: "#ffe599",
    Phase.LOAD_TRANSFER: "#d9ead3",
    Phase.RELEASED: "#dfe7f5",
}
#: Line style of each kind of event: colour, dash pattern, width.
_EVENT_STYLES: dict[str, dict[str, Any]] = {
    "touchdown": {"color": "#cc0000", "ls": "-", "lw": 1.1},
    "transferred": {"color": "#38761d", "ls": "--", "lw": 1.3},
    "released": {"color": "#000000", "ls": "-.", "lw": 1.1},
    "gantry_load": {"color": "#7030a0", "ls": ":", "lw": 1.6},
    "gantry_discharge": {"color": "#008b8b", "ls": ":", "lw": 1.6},
}
#: ``Line2D.get_gid()`` of an event line: this prefix and the event's kind.
EVENT_GID_PREFIX = "event:"


class PlotDataError(GantryMpcError, ValueError):
    """A result lacks what the plot draws (a series, a tick column, the gantries' loads)."""


@dataclass(frozen=True)
class PlotEvent:
    """One vertical line of the plot.

    Attributes
    ----------
    kind : str
        ``"touchdown"``, ``"transferred"``, ``"released"``, ``"gantry_load"`` or
        ``"gantry_discharge"`` (another gantry's load put on or taken off the ship).
    time_s : float
        When, s from the scenario's start.
    label : str
        Its legend text.
    """

    kind: str
    time_s: float
    label: str


def _check_data(result: SimResult) -> None:
    """Raise `PlotDataError` naming what is missing or malformed."""
    n = _check_columns("series", result.series, REQUIRED_SERIES, min_len=2)
    _check_columns("ticks", result.ticks, REQUIRED_TICKS, min_len=1)
    t = np.asarray(result.series["t_s"], dtype=float)
    if n and not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise PlotDataError("series['t_s']: must be finite and strictly increasing")
    if "gantry_loads" not in result.info:
        raise PlotDataError(
            "info['gantry_loads']: missing (the other gantries' loads, recorded by "
            "sim.closed_loop.run; an empty tuple when there are none)"
        )
    for i, g in enumerate(result.info["gantry_loads"]):
        for key in ("time_s", "mass_kg"):
            if key not in g or not math.isfinite(float(g[key])):
                raise PlotDataError(f"info['gantry_loads'][{i}].{key}: missing or not finite")


def _check_columns(what: str, table: Any, names: Sequence[str], *, min_len: int) -> int:
    """Every name in ``table``, 1-D, all of one length >= ``min_len``; that length."""
    missing = [k for k in names if k not in table]
    if missing:
        raise PlotDataError(
            f"{what}: missing {', '.join(repr(k) for k in missing)} (the plot needs "
            f"{', '.join(names)})"
        )
    lengths = {k: np.shape(table[k]) for k in names}
    first = lengths[names[0]]
    for k, shape in lengths.items():
        if len(shape) != 1 or shape != first:
            raise PlotDataError(
                f"{what}[{k!r}]: shape {shape}, expected 1-D like {what}[{names[0]!r}] {first}"
            )
    if first[0] < min_len:
        raise PlotDataError(f"{what}: {first[0]} samples, the plot needs at least {min_len}")
    return int(first[0])


def plot_events(result: SimResult) -> list[PlotEvent]:
    """The plot's vertical lines, in time order: touchdown (first contact), load transferred
    (rope force <= `TRANSFER_FORCE_FRACTION` of the weight), released (`sim.metrics`: twistlocks
    open, rope slack; labelled with the cycle time) where they happened, and the start of each
    other gantry's load."""
    m = result.metrics
    events: list[PlotEvent] = []
    if m.landed and math.isfinite(m.landing_time_s):
        events.append(
            PlotEvent(
                "touchdown",
                m.landing_time_s,
                f"touchdown (first contact) {m.landing_time_s:.2f} s",
            )
        )
    if m.transferred and math.isfinite(m.transfer_time_s):
        events.append(
            PlotEvent(
                "transferred",
                m.transfer_time_s,
                f"load on deck (rope <= {TRANSFER_FORCE_FRACTION:.0%} of weight) "
                f"{m.transfer_time_s:.2f} s",
            )
        )
    if m.released and math.isfinite(m.release_time_s):
        events.append(
            PlotEvent(
                "released",
                m.release_time_s,
                f"released (controller) {m.release_time_s:.2f} s, cycle {m.cycle_time_s:.2f} s",
            )
        )
    for g in result.info["gantry_loads"]:
        mass_t = float(g["mass_kg"]) / 1e3
        what = "loads" if mass_t > 0 else "discharges"
        events.append(
            PlotEvent(
                "gantry_load" if mass_t > 0 else "gantry_discharge",
                float(g["time_s"]),
                f"other gantry {what} {abs(mass_t):.0f} t at {float(g['time_s']):.1f} s",
            )
        )
    return sorted(events, key=lambda e: e.time_s)


def landing_window_s(result: SimResult) -> tuple[float, float]:
    """The zoomed window, s: `LANDING_LEAD_S` before first contact to `LANDING_TAIL_S` after
    the last of first contact, load transferred and release, inside the run.

    Without contact, the same lead and tail about the instant of the smallest gap.
    """
    t = np.asarray(result.series["t_s"], dtype=float)
    m = result.metrics
    if m.landed and math.isfinite(m.landing_time_s):
        t_first = m.landing_time_s
        later = [m.transfer_time_s if m.transferred else math.nan]
        later.append(m.release_time_s if m.released else math.nan)
        t_last = max([t_first, *[x for x in later if math.isfinite(x)]])
    else:
        t_first = t_last = float(t[int(np.argmin(result.series["gap_m"]))])
    t0 = max(float(t[0]), t_first - LANDING_LEAD_S)
    t1 = min(float(t[-1]), t_last + LANDING_TAIL_S)
    if t1 <= t0:  # a run cut at the instant itself
        t0, t1 = float(t[0]), float(t[-1])
    return t0, t1


def _phase_spans(result: SimResult) -> list[tuple[float, float, Phase]]:
    """(start, end, phase) of each run of equal phases, s; the last ends with the run."""
    tt, ph = result.ticks["t_s"], result.ticks["phase"]
    t_end = float(result.series["t_s"][-1])
    edges = np.flatnonzero(np.diff(ph)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [tt.size]])
    return [
        (float(tt[a]), float(tt[b]) if b < tt.size else t_end, Phase(int(ph[a])))
        for a, b in zip(starts, ends, strict=True)
    ]


def _fit_y(ax: Any, window_s: tuple[float, float], *, min_span: float, log: bool = False) -> None:
    """Fit the y limits of ``ax`` to its data lines inside ``window_s`` (5 % margins), at
    least ``min_span`` tall (a nearly constant signal is not blown up into noise)."""
    lo, hi = math.inf, -math.inf
    t0, t1 = window_s
    for line in ax.get_lines():
        gid = line.get_gid() or ""
        if gid.startswith(EVENT_GID_PREFIX):
            continue
        y = np.asarray(line.get_ydata(), dtype=float)
        if gid == "ref":  # a horizontal reference line: its level
            vals = y[:1]
        else:
            x = np.asarray(line.get_xdata(), dtype=float)
            # the samples inside, and the one either side (a step line's held value)
            i0 = max(int(np.searchsorted(x, t0, side="right")) - 1, 0)
            i1 = int(np.searchsorted(x, t1, side="left")) + 1
            vals = y[i0:i1]
        vals = vals[np.isfinite(vals)]
        if vals.size:
            lo, hi = min(lo, float(vals.min())), max(hi, float(vals.max()))
    if not math.isfinite(lo):
        return
    if log:  # symlog: margins in the axis's own scale
        ax.set_ylim(lo - 0.05 * abs(lo) - 1e-3, hi + 0.3 * abs(hi) + 1e-3)
        return
    pad = 0.05 * (hi - lo)
    if hi - lo + 2.0 * pad < min_span:
        pad = 0.5 * (min_span - (hi - lo))
    ax.set_ylim(lo - pad, hi + pad)


def _scale_note(ax: Any, text: str) -> None:
    """A legend entry without a symbol, for a note on the axis scale."""
    ax.plot([], [], " ", label=text)


def _draw_row(ax: Any, row: int, result: SimResult, *, zoom: bool) -> None:
    """The data of panel row ``row`` (0-5) on ``ax``; ``zoom``: the landing-window copy."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    s, tk, m = result.series, result.ticks, result.metrics
    t, tt = s["t_s"], tk["t_s"]
    if row == 0:
        ax.plot(t, s["container_z_m"], "C0", label="container bottom")
        ax.plot(t, s["deck_z_m"], "C1", label="landing surface (deck under the container)")
        ax.set_ylabel("height above\ngantry base, z up [m]")
    elif row == 1:
        ax.plot(t, s["gap_m"], "C0", label="true gap")
        ax.plot(tt, tk["gap_meas_m"], ".", color="C1", ms=1.5, label="laser gap (measured)")
        ax.set_yscale("symlog", linthresh=_GAP_LINEAR_M)
        _scale_note(ax, f"y axes: linear within ±{_GAP_LINEAR_M * 100:g} cm, log beyond")
        ax.set_ylabel("gap = container bottom\n- landing surface [m]")
    elif row == 2:
        ax.plot(t, s["rel_velocity_m_s"], "C0", label="container - deck")
        if m.landed:
            ax.plot(
                [m.landing_time_s],
                [m.touchdown_rel_velocity_m_s],
                "v",
                color=_EVENT_STYLES["touchdown"]["color"],
                label=f"at touchdown {m.touchdown_rel_velocity_m_s:+.3f} m/s",
            )
        if zoom:  # linear within ±5 cm/s: the touchdown speed reads off the axis
            ax.set_yscale("symlog", linthresh=_REL_VELOCITY_LINEAR_M_S)
            _scale_note(ax, f"y axis: linear within ±{_REL_VELOCITY_LINEAR_M_S:g} m/s, log beyond")
            ax.yaxis.set_major_locator(FixedLocator(_REL_VELOCITY_TICKS_M_S))
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
            ax.yaxis.set_minor_locator(NullLocator())
        ax.set_ylabel("vertical velocity, container\n- deck [m/s] (+ separating)")
    elif row == 3:
        ax.step(tt, tk["hoist_speed_ref_m_s"], "C0", where="post", label="speed command")
        ax.plot(t, s["drum_speed_m_s"], "C1", label="drum speed")
        ax.set_ylabel("hoist speed\n[m/s] (+ hoisting)")
    elif row == 4:
        ax.plot(t, np.degrees(s["heel_rad"]), "C0", label="heel")
        ax.axhline(
            m.static_heel_final_deg,
            ls="--",
            c="k",
            lw=0.8,
            gid="ref",
            label="static heel, load on deck",
        )
        ax.set_ylabel("heel [deg]\n(+ lifts port)")
    else:
        ax.plot(t, s["rope_force_n"] / 1e3, "C0", label="rope")
        ax.plot(t, s["contact_force_n"] / 1e3, "C1", label="deck contact")
        if m.released:
            # a released rope should stay unloaded: the re-tension threshold of the metrics
            w_kn = float(s["rope_force_n"][0]) / 1e3
            ax.axhline(
                RETENSION_FORCE_FRACTION * w_kn,
                ls=":",
                c="k",
                lw=0.8,
                gid="ref",
                label=f"re-tension threshold ({RETENSION_FORCE_FRACTION:.0%} of weight)",
            )
        ax.set_ylabel("force [kN]")


def _draw_events(axes: Iterable[Any], events: Sequence[PlotEvent]) -> dict[str, Any]:
    """Vertical lines for ``events`` on every axes; the first line of each event (for the
    legend), by its label."""
    firsts: dict[str, Any] = {}
    for ax in axes:
        for ev in events:
            line = ax.axvline(
                ev.time_s, gid=EVENT_GID_PREFIX + ev.kind, zorder=1.5, **_EVENT_STYLES[ev.kind]
            )
            firsts.setdefault(ev.label, line)
    return firsts


def _legend_handles(
    spans: Sequence[tuple[float, float, Phase]], firsts: dict[str, Any]
) -> list[Any]:
    """The figure legend's entries as two columns, each under a heading: the phases seen
    (shading) and the events (lines); the shorter column padded with blank entries."""
    from matplotlib.patches import Patch

    seen = {p for _, _, p in spans}
    phases = [
        Patch(facecolor=_PHASE_COLOURS[p], edgecolor="0.6", label=PHASE_LABELS[p])
        for p in Phase
        if p in seen
    ]
    events = []
    for label, line in firsts.items():
        line.set_label(label)
        events.append(line)

    def heading(text: str) -> Any:
        return Patch(visible=False, label=text)

    left = [heading("controller phase (shading):"), *phases]
    right = [heading("events (lines across all panels):" if events else "events: none"), *events]
    n = max(len(left), len(right))
    left += [heading(" ")] * (n - len(left))
    right += [heading(" ")] * (n - len(right))
    return left + right  # a legend fills its columns one after the other


def _title(result: SimResult) -> str:
    m = result.metrics
    rr = m.residual_roll_deg
    roll = "n/a" if not math.isfinite(rr) else f"{rr:.2f} deg"
    if not m.landed:
        t_end_s = float(result.series["t_s"][-1])
        return f"{result.scenario} / {result.controller}: no contact in {t_end_s:.1f} s"
    return (
        f"{result.scenario} / {result.controller}: touchdown "
        f"{m.touchdown_rel_velocity_m_s:+.3f} m/s, landing {m.landing_time_s:.1f} s "
        f"(optimal {m.time_optimal_s:.1f} s), residual roll {roll}"
    )


def plot_result(result: SimResult, path: str | os.PathLike[str] | None = None) -> Any:
    """Six rows of panels against time, the whole run and the landing window side by side.

    Rows: container and landing-surface height; gap (true and measured); relative velocity;
    hoist speed command and drum speed; heel; rope and contact force. Phases are shaded,
    events drawn across all panels (see the module docstring).

    Parameters
    ----------
    result : SimResult
        A run of `sim.closed_loop.run` (its `REQUIRED_SERIES`, `REQUIRED_TICKS` and
        ``info['gantry_loads']``).
    path : path-like, optional
        Where to save the figure (format from the suffix); the figure is then closed.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    PlotDataError
        If the result lacks a series, a tick column or the gantries' loads, or they are
        malformed.
    """
    _check_data(result)
    import matplotlib  # optional dependency, imported lazily

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(15, 14), layout="constrained")
    grid = fig.add_gridspec(6, 2, width_ratios=[1.0, 1.5])
    full = [fig.add_subplot(grid[r, 0]) for r in range(6)]
    zoom = [fig.add_subplot(grid[r, 1]) for r in range(6)]
    for col in (full, zoom):
        for ax in col[1:]:
            ax.sharex(col[0])
        for ax in col[:-1]:
            ax.tick_params(labelbottom=False)
    spans = _phase_spans(result)
    window = landing_window_s(result)
    for r in range(6):
        for ax, is_zoom in ((full[r], False), (zoom[r], True)):
            for t0, t1, phase in spans:
                if phase is not Phase.APPROACH:
                    ax.axvspan(t0, t1, color=_PHASE_COLOURS[phase], lw=0, zorder=0)
            _draw_row(ax, r, result, zoom=is_zoom)
            ax.grid(True, alpha=0.3)
        zoom[r].set_ylabel("")
        zoom[r].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    firsts = _draw_events([*full, *zoom], plot_events(result))
    zoom[0].set_xlim(*window)
    for r, ax in enumerate(zoom):
        lo, hi = full[r].get_ylim()
        _fit_y(ax, window, min_span=MIN_ZOOM_SPAN_FRACTION * (hi - lo), log=r in (1, 2))
        if r not in (1, 2):
            ax.ticklabel_format(axis="y", useOffset=False)
    full[0].set_xlim(float(result.series["t_s"][0]), float(result.series["t_s"][-1]))
    full[-1].set_xlabel("time from scenario start [s]")
    zoom[-1].set_xlabel("time from scenario start [s]")
    full[0].set_title("whole run", fontsize=10)
    what = "landing window" if result.metrics.landed else "no contact: about the smallest gap"
    zoom[0].set_title(f"{what}, {window[0]:.1f} to {window[1]:.1f} s", fontsize=10)
    fig.legend(
        handles=_legend_handles(spans, firsts),
        loc="outside lower center",
        ncol=2,
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(_title(result))
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
