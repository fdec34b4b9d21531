"""Write notebooks/01_ship_stability.ipynb (unexecuted; CI executes it with nbmake).

Usage::

    python tools/make_notebook_01.py [--out notebooks/01_ship_stability.ipynb]

The notebook shows the paper's figures (Krata et al. 2012, Figs. 5, 7, 8, 9) for the bundled
reference ship B-354. It only imports from ``ship_model`` and plots; all physics lives in the
package.
"""

from __future__ import annotations

import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
if str(TOOLS) not in sys.path:  # also under ``python -m tools.make_notebook_01``
    sys.path.insert(0, str(TOOLS))

import _notebook  # noqa: E402

CELLS: list[tuple[str, str]] = [
    (
        "md",
        """# 01 - Stability and roll of the reference ship B-354

The figures of Krata, Szpytko & Weintrit (2012) for the Polish semi-container ship B-354 in loading
condition No. 11, computed with `ship_model`:

* **Fig. 8** - the GZ curve with its metacentric triangle, and the static heel from one 36 t
  container landed at 40 % of the breadth from the centreline;
* **Fig. 5** - the dynamical stability curve (eq. 1) and the dynamic heel when that container's
  moment is applied suddenly;
* **Fig. 7** - the rise of the deck against heel and transverse position;
* **Fig. 9** - the roll history (eq. 6) after the sudden moment, its spectrum, and the roll period
  read off the spectral peak against eq. 2 and the IMO eq. 3-4.

The ship's tables are **synthetic** (a parametric hull matched to the published particulars; the
moulded depth is assumed): see the description printed below.""",
    ),
    (
        "code",
        """%matplotlib inline
import math

import matplotlib.pyplot as plt
import numpy as np

from ship_model import (
    G_M_S2,
    RollModel,
    RollParams,
    load_ship,
    roll_spectrum,
    spectral_peak_period_s,
)

ship = load_ship("b354")
print(ship)
print(ship.description)
print(f"fluid GM = {ship.gm_m:.3f} m, mean draft = {ship.draft_m:.3f} m, "
      f"IMO c = {ship.imo_gyration_coefficient:.4f}, c*B = {ship.imo_gyration_radius_m:.3f} m")""",
    ),
    (
        "md",
        """## The container

A 40 ft container of 36 t (the heaviest in sea transport) in the row at 40 % of the breadth from
the centreline, `y = -0.4*B = -8.8 m`: to **starboard**, so that with the project's sign
convention (a weight at `y` gives the moment `-m*g*y`; positive heel lifts port) the moment and
the heel are positive. Its centre of gravity is **assumed** on the hatch cover:
`z = D + 1.5 m + 2.59 m/2`, i.e. 1.5 m of hatch coaming and cover above the deck at side plus half
the height of an 8'6" container (`D` = 12.5 m, itself assumed). The height only matters for the
loaded condition (KG rises), not for the heeling moment.""",
    ),
    (
        "code",
        """CONTAINER_KG = 36_000.0
Y_M = -0.4 * ship.breadth_m
Z_M = ship.depth_m + 1.5 + 2.59 / 2
X_M = ship.length_m / 2
moment = -CONTAINER_KG * G_M_S2 * Y_M  # N*m, positive

phi0 = ship.static_heel_rad(0.0)
phi_static = ship.static_heel_rad(moment)
phi_dynamic = ship.dynamic_heel_rad(moment)
loaded = ship.add_mass(CONTAINER_KG, X_M, Y_M, Z_M)

print(f"heeling moment           M = {moment / 1e6:.3f} MN*m")
print(f"static heel (moment on the unchanged ship)     {math.degrees(phi_static):.3f} deg")
print(f"static heel (container added: new KG, GM {loaded.gm_m:.3f} m) "
      f"{math.degrees(loaded.static_heel_rad(0.0)):.3f} deg")
print(f"dynamic heel (sudden moment, no damping)       {math.degrees(phi_dynamic):.3f} deg")""",
    ),
    (
        "md",
        """## Fig. 8 - GZ curve, metacentric triangle and static heel

Left: the righting lever over the ship's whole heel range with the metacentric triangle - the
tangent at the origin reaches `GM` at 1 rad (57.3 deg). Right: the first degrees with the heeling
lever `M*cos(phi)/(Delta*g)`; the static heel is where the two cross.""",
    ),
    (
        "code",
        """wg = ship.displacement_kg * G_M_S2
heel_deg = np.linspace(0.0, math.degrees(ship.heel_limit_rad), 721)
gz = ship.gz_m(np.radians(heel_deg))
rad_deg = math.degrees(1.0)

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
ax1.plot(heel_deg, gz, label="GZ")
ax1.plot([0.0, rad_deg], [0.0, ship.gm_m], "k--", lw=1, label="tangent at 0 (slope GM)")
ax1.plot([rad_deg, rad_deg], [0.0, ship.gm_m], "k:", lw=1)
ax1.annotate(f"GM = {ship.gm_m:.3f} m", (rad_deg, ship.gm_m), xytext=(5, 5),
             textcoords="offset points")
ax1.axhline(0.0, color="0.6", lw=0.8)
ax1.set(xlabel="heel (deg)", ylabel="GZ (m)", title="B-354, condition No. 11")
ax1.legend()

zoom = np.linspace(0.0, 4.0, 401)
ax2.plot(zoom, ship.gz_m(np.radians(zoom)), label="GZ")
ax2.plot(zoom, moment * np.cos(np.radians(zoom)) / wg, label="heeling lever, 36 t at 0.4 B")
ax2.plot(math.degrees(phi_static), ship.gz_m(phi_static), "ko")
ax2.annotate(f"static heel {math.degrees(phi_static):.2f} deg",
             (math.degrees(phi_static), ship.gz_m(phi_static)), xytext=(10, -20),
             textcoords="offset points")
ax2.set(xlabel="heel (deg)", ylabel="lever (m)", title="static heel")
ax2.legend()
fig.tight_layout()""",
    ),
    (
        "md",
        """## Fig. 5 - dynamical stability and dynamic heel

The dynamical stability lever `l_d(phi)` is the area under GZ from upright (eq. 1). A moment
applied suddenly does the work `M*sin(phi)/(Delta*g)` (per unit weight) by the time the ship
reaches `phi`; the ship stops, without damping, where the two are equal - the dynamic heel, about
twice the static heel for a moment this small. Left: the equal areas on the GZ curve; right: the
same as the crossing of the two curves.""",
    ),
    (
        "code",
        """fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
h = np.linspace(0.0, 1.5 * math.degrees(phi_dynamic), 601)
r = np.radians(h)
lever = moment * np.cos(r) / wg
ax1.plot(h, ship.gz_m(r), label="GZ")
ax1.plot(h, lever, label="heeling lever")
inside = h <= math.degrees(phi_dynamic)
ax1.fill_between(h[inside], ship.gz_m(r[inside]), lever[inside], alpha=0.25,
                 label="equal areas (net work 0)")
ax1.axvline(math.degrees(phi_static), color="0.5", ls=":", label="static heel")
ax1.axvline(math.degrees(phi_dynamic), color="k", ls="--", label="dynamic heel")
ax1.set(xlabel="heel (deg)", ylabel="lever (m)", title="levers")
ax1.legend(fontsize=8)

ax2.plot(h, ship.dynamic_stability_m_rad(r), label="dynamical stability $l_d$ (eq. 1)")
ax2.plot(h, moment * np.sin(r) / wg, label="work of the heeling moment / ($\\\\Delta g$)")
ax2.plot(math.degrees(phi_dynamic), ship.dynamic_stability_m_rad(phi_dynamic), "ko")
ax2.annotate(f"dynamic heel {math.degrees(phi_dynamic):.2f} deg",
             (math.degrees(phi_dynamic), ship.dynamic_stability_m_rad(phi_dynamic)),
             xytext=(-150, 10), textcoords="offset points")
ax2.set(xlabel="heel (deg)", ylabel="m*rad", title="dynamical stability")
ax2.legend(fontsize=8)
fig.tight_layout()""",
    ),
    (
        "md",
        """## Fig. 7 - rise of the deck against heel and transverse position

The change of deck height (at the deck at side level `z = D`) relative to the gantry's base when
the ship heels, from `Ship.deck_elevation_m`: close to the ship's side a degree of heel moves the
deck by about 19 cm, far more than a container's landing tolerance.""",
    ),
    (
        "code",
        """y = np.linspace(-ship.breadth_m / 2, ship.breadth_m / 2, 45)
points = np.column_stack([np.full_like(y, X_M), y, np.full_like(y, ship.depth_m)])
heels = np.radians(np.linspace(-5.0, 5.0, 201))
rise = ship.deck_elevation_m(points, heels) - ship.deck_elevation_m(points, 0.0)

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
cs = ax1.contourf(y, np.degrees(heels), rise, levels=21, cmap="RdBu_r")
fig.colorbar(cs, ax=ax1, label="deck rise (m)")
ax1.axvline(Y_M, color="k", ls="--", lw=1, label="container row, y = -0.4 B")
ax1.set(xlabel="transverse position y (m, + port)", ylabel="heel (deg)", title="deck rise")
ax1.legend(loc="upper right", fontsize=8)
for frac in (0.1, 0.2, 0.3, 0.4, 0.5):
    j = int(np.argmin(np.abs(y - frac * ship.breadth_m)))
    ax2.plot(np.degrees(heels), rise[:, j], label=f"y = {y[j]:+.1f} m")
ax2.set(xlabel="heel (deg)", ylabel="deck rise (m)", title="deck rise on the port half")
ax2.legend(fontsize=8)
fig.tight_layout()""",
    ),
    (
        "md",
        """## Fig. 9 - roll after the container's moment applied suddenly

The roll equation (eq. 6) `I*phi'' + b1*phi' + Delta*g*GZ(phi) = M*cos(phi)` with the IMO
gyration radius `c*B` (which includes added inertia) and 5 % of critical linear damping, from rest
at the upright static heel, with the container's moment applied at `t = 0` and held. The spectrum
(Hann window, zero-padded) gives the roll period at its peak; it is compared with the period of
the linearised model (from `A`), eq. 2 with `f = c*B`, and the IMO eq. 3.""",
    ),
    (
        "code",
        """roll = RollModel(ship, RollParams(linear_damping_ratio=0.05))
lin_upright = roll.linearize()
lin_loaded = roll.linearize(phi_static)
t = np.arange(0.0, 300.0, 0.05)
heel, rate = roll.simulate([phi0, 0.0], t, moment)
freq, amp = roll_spectrum(t, heel)
period_fft = spectral_peak_period_s(t, heel)
landing_point = [X_M, Y_M, ship.depth_m + 1.5]
deck = ship.deck_elevation_m(landing_point, heel) - ship.deck_elevation_m(landing_point, phi0)

fig, axs = plt.subplot_mosaic(
    [["spectrum", "heel"], ["spectrum", "deck"]],
    figsize=(12, 6),
    width_ratios=[1, 2],
)
ax = axs["spectrum"]
ax.plot(freq, np.degrees(amp))
ax.axvline(1.0 / period_fft, color="k", ls=":", lw=1)
ax.set(xlim=(0.0, 0.2), xlabel="frequency (Hz)", ylabel="amplitude (deg)",
       title=f"roll spectrum, peak at T = {period_fft:.2f} s")
ax = axs["heel"]
ax.plot(t, np.degrees(heel), label="heel (eq. 6)")
ax.axhline(math.degrees(phi_static), color="0.5", ls=":", label="static heel")
ax.axhline(math.degrees(phi_dynamic), color="k", ls="--", lw=1,
           label="dynamic heel (no damping)")
ax.set(ylabel="heel (deg)", title="roll history")
ax.legend(loc="upper right", fontsize=8)
ax = axs["deck"]
ax.plot(t, 100 * deck, color="C3")
ax.set(xlabel="time (s)", ylabel="deck rise (cm)",
       title="deck at the landing point (y = -0.4 B, on the hatch cover)")
fig.tight_layout()

rows = [
    ("linearised at the upright static heel (from A)", lin_upright.natural_period_s),
    ("linearised at the loaded static heel (from A)", lin_loaded.natural_period_s),
    ("damped, at the loaded heel: T/sqrt(1-zeta^2)",
     lin_loaded.natural_period_s / math.sqrt(1.0 - lin_loaded.damping_ratio**2)),
    ("spectral peak of the simulated roll (Fig. 9)", period_fft),
    ("eq. 2 with f = c*B", ship.roll_period_s(ship.imo_gyration_radius_m)),
    ("IMO eq. 3-4: 2*c*B/sqrt(GM)", ship.roll_period_imo_s()),
]
for name, value in rows:
    print(f"{name:<50s} {value:7.3f} s")
print(f"first extreme of the roll {math.degrees(heel.max()):.3f} deg "
      f"(dynamic heel without damping {math.degrees(phi_dynamic):.3f} deg)")""",
    ),
    (
        "md",
        """**Reading the periods.** Eq. 3 is eq. 2 with `2*pi/sqrt(g) = 2.006` rounded to 2,
hence 0.3 % shorter. The linearised period from `A` uses the slope of the GZ curve at the
linearisation heel (from the KN cross curves), eq. 2 the tabulated KM; they differ by a few
hundredths of a per cent. The spectral peak reads the *damped* response about the new static
heel, `1/sqrt(1 - zeta^2)` longer than the undamped linear period there. All agree within 0.5 %.
The container hardly changes the period, but its sudden moment makes the ship roll to almost
twice its static heel, and the deck at the landing row moves by tens of centimetres with a period
of about 17 s: this is what the hoist controller has to predict.""",
    ),
]


def main(argv: list[str] | None = None) -> None:
    """Write the notebook (``--out`` defaults to ``notebooks/01_ship_stability.ipynb``)."""
    _notebook.main(CELLS, "01_ship_stability.ipynb", __doc__, argv)


if __name__ == "__main__":
    main()
