"""Ship physics for gantry-mpc: ship data, hull hydrostatics, stability, deck elevation, roll model.

Axes, units and the sign convention (written once, here; tested in
``tests/ship_model/test_conventions.py``)
-----------------------------------------------------------------------
* SI inside: m, s, kg, N, N*m, rad. Files may use t, t*m and deg only under keys that say so
  (``displacement_t``, ``heel_deg``, ``free_surface_moment_t_m``); they are converted once at load.
* Ship axes: **x** forward from the aft perpendicular, **y** to port, **z** up from the keel (K).
* **Heel** ``phi`` is the right-handed rotation of the ship about +x. Positive heel lifts the
  port side (+y) and lowers the starboard side: a ship-fixed point (y, z) at heel ``phi`` has
  the earth-frame height  ``z*cos(phi) + y*sin(phi)``  about the (heeled) roll axis.
* **Heeling moment** ``moment_n_m`` is the moment about +x, in the same sense as heel, of the
  forces in the upright ship: a weight ``m*g`` at transverse position ``y`` gives
  ``moment_n_m = -m*g*y``. So a mass placed at +y (port) gives a negative moment and a negative
  heel, and the deck at +y goes **down**. In a heeled ship the lever shrinks with ``cos(phi)``:
  static equilibrium is ``Delta*g*GZ(phi) = moment_n_m*cos(phi)``.
* **Righting lever** ``GZ(phi) = KN(Delta, phi) - KG_fluid*sin(phi)`` is odd in heel and positive
  for positive heel in a stable ship; the restoring moment is ``-Delta*g*GZ(phi)``.
* **Trim** ``trim_rad`` is the right-handed rotation about +y: positive trim puts the bow down
  (trim by the head).
* **Sinkage** ``s`` is the parallel sinkage beyond the condition's draft, positive deeper.
  Heave, pitch and roll as three oscillators about the condition: `ship_model.motions`.
* Deck elevation relative to the gantry's base level, heel only:
  ``z = z_wl + (z_point - T)*cos(phi) + y*sin(phi)`` with ``z_wl`` the water level above the
  gantry base and ``T`` the draft.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ship_model._lazy import lazy_exports as _lazy_exports
from ship_model.constants import G_M_S2, RHO_SEAWATER_KG_M3
from ship_model.errors import ConfigError, GantryMpcError, SolverError

if TYPE_CHECKING:
    from ship_model.deck import deck_elevation_m
    from ship_model.hull import Hull, Hydrostatics
    from ship_model.motions import MotionParams, ShipMotions, ship_motions
    from ship_model.parametric import box_hull, parametric_hull
    from ship_model.roll import (
        LinearRollModel,
        RollModel,
        RollParams,
        discretize_zoh,
        roll_spectrum,
        spectral_peak_period_s,
    )
    from ship_model.ship import LoadingCondition, Ship, load_ship, ship_from_dict

__all__ = [
    "G_M_S2",
    "RHO_SEAWATER_KG_M3",
    "ConfigError",
    "GantryMpcError",
    "Hull",
    "Hydrostatics",
    "LinearRollModel",
    "LoadingCondition",
    "MotionParams",
    "RollModel",
    "RollParams",
    "Ship",
    "ShipMotions",
    "SolverError",
    "box_hull",
    "deck_elevation_m",
    "discretize_zoh",
    "load_ship",
    "parametric_hull",
    "roll_spectrum",
    "ship_from_dict",
    "ship_motions",
    "spectral_peak_period_s",
]

#: Names whose modules import trimesh or CasADi -> their module (imported on first access), so
#: that ``ship_model.errors`` and ``ship_model.constants`` stay light for the real-time side.
_LAZY = {
    "deck_elevation_m": "ship_model.deck",
    "Hull": "ship_model.hull",
    "Hydrostatics": "ship_model.hull",
    "MotionParams": "ship_model.motions",
    "ShipMotions": "ship_model.motions",
    "ship_motions": "ship_model.motions",
    "box_hull": "ship_model.parametric",
    "parametric_hull": "ship_model.parametric",
    "LinearRollModel": "ship_model.roll",
    "RollModel": "ship_model.roll",
    "RollParams": "ship_model.roll",
    "discretize_zoh": "ship_model.roll",
    "roll_spectrum": "ship_model.roll",
    "spectral_peak_period_s": "ship_model.roll",
    "LoadingCondition": "ship_model.ship",
    "Ship": "ship_model.ship",
    "load_ship": "ship_model.ship",
    "ship_from_dict": "ship_model.ship",
}

__getattr__, __dir__ = _lazy_exports(__name__, _LAZY, globals(), __all__)
