"""Plot of a closed-loop run (matplotlib is imported inside `plot_result` only)."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from controller.interface import Phase
from sim.closed_loop import SimResult
from sim.metrics import RETENSION_FORCE_FRACTION

__all__ = ["plot_result"]

_PHASE_COLOURS = {
    Phase.APPROACH: "#ffffff",
    Phase.TOUCHDOWN: "#fff2cc",
    Phase.LOAD_TRANSFER: "#d9ead3",
    Phase.RELEASED: "#dfe7f5",
}


def _weight_kn(result: SimResult) -> float:
    """The container's weight (kN) from the hanging rope force at the start of the run."""
    return float(result.series["rope_force_n"][0]) / 1e3


def plot_result(result: SimResult, path: str | os.PathLike[str] | None = None) -> Any:
    """Six stacked panels against time with the controller's phases as shaded bands.

    Container and deck height; gap; relative velocity; hoist speed command (and drum speed);
    heel; rope and contact force. Returns the figure; saves it to ``path`` if given (PNG etc.).
    """
    import matplotlib  # optional dependency, imported lazily

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    s, tk, m = result.series, result.ticks, result.metrics
    t = s["t_s"]
    fig, axes = plt.subplots(6, 1, figsize=(10, 13), sharex=True)
    tt, ph = tk["t_s"], tk["phase"]

    def bands(ax: Any) -> None:
        if tt.size == 0:
            return
        edges = np.flatnonzero(np.diff(ph)) + 1
        starts = np.concatenate([[0], edges])
        ends = np.concatenate([edges, [tt.size]])
        for a, b in zip(starts, ends, strict=True):
            t0 = tt[a]
            t1 = tt[b] if b < tt.size else t[-1]
            ax.axvspan(t0, t1, color=_PHASE_COLOURS.get(Phase(int(ph[a])), "#eeeeee"), lw=0)

    for ax in axes:
        bands(ax)
        ax.grid(True, alpha=0.3)
    axes[0].plot(t, s["container_z_m"], label="container bottom")
    axes[0].plot(t, s["deck_z_m"], label="landing surface")
    axes[0].set_ylabel("height, m")
    axes[0].legend(loc="upper right")
    axes[1].plot(t, s["gap_m"], label="true gap")
    gm = tk["gap_meas_m"]
    axes[1].plot(tt, gm, ".", ms=1.5, label="laser gap")
    axes[1].set_ylabel("gap, m")
    axes[1].set_yscale("symlog", linthresh=0.05)
    axes[1].legend(loc="upper right")
    axes[2].plot(t, s["rel_velocity_m_s"])
    if m.landed:
        axes[2].plot(
            [m.landing_time_s],
            [m.touchdown_rel_velocity_m_s],
            "rv",
            label=f"touchdown {m.touchdown_rel_velocity_m_s:+.3f} m/s",
        )
        axes[2].legend(loc="lower right")
    axes[2].set_ylabel("rel. velocity, m/s")
    axes[3].step(tt, tk["hoist_speed_ref_m_s"], where="post", label="speed command")
    axes[3].plot(t, s["drum_speed_m_s"], label="drum speed")
    axes[3].set_ylabel("hoist speed, m/s")
    axes[3].legend(loc="lower right")
    axes[4].plot(t, np.degrees(s["heel_rad"]))
    axes[4].axhline(m.static_heel_final_deg, ls="--", c="k", lw=0.8, label="final static heel")
    axes[4].set_ylabel("heel, deg")
    axes[4].legend(loc="upper right")
    axes[5].plot(t, s["rope_force_n"] / 1e3, label="rope")
    axes[5].plot(t, s["contact_force_n"] / 1e3, label="contact")
    if m.released:
        # a released rope should stay unloaded: the re-tension threshold of the metrics
        w_kn = _weight_kn(result)
        axes[5].axhline(
            RETENSION_FORCE_FRACTION * w_kn,
            ls=":",
            c="k",
            lw=0.8,
            label=f"re-tension ({RETENSION_FORCE_FRACTION:.0%} of weight)",
        )
    axes[5].set_ylabel("force, kN")
    axes[5].set_xlabel("time, s")
    axes[5].legend(loc="upper right")
    rr = m.residual_roll_deg
    fig.suptitle(
        f"{result.scenario} / {result.controller}: touchdown "
        f"{m.touchdown_rel_velocity_m_s:+.3f} m/s, landing {m.landing_time_s:.1f} s "
        f"(optimal {m.time_optimal_s:.1f} s), residual roll "
        f"{'n/a' if not math.isfinite(rr) else f'{rr:.2f} deg'}"
    )
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
