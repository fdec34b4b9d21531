"""Physical constants used throughout (SI)."""

from __future__ import annotations

#: Standard gravity used for all weights and moments, m/s^2 (the paper's 9.81).
G_M_S2: float = 9.81

#: Default sea-water density, kg/m^3 (a ship file may override it).
RHO_SEAWATER_KG_M3: float = 1025.0
