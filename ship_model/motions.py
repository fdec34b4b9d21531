"""Heave, roll and pitch of a ship as three linear oscillators about her loading condition.

The hydrostatic coefficients come from the ship's data (`ship_model.ship.Ship`); the masses,
inertias and damping the ship data do not hold are `MotionParams` (assumptions, stated below).
About the centre of flotation heave and pitch are hydrostatically uncoupled, and a wall-sided,
symmetric hull uncouples roll from both; what couples the three in this project is the load: a
vertical force ``F`` at a ship-fixed point ``(x, y, z)`` acts on heave with ``F``, on pitch
with ``F*(x - LCF)`` and on roll with ``-F*y`` (the sign convention of `ship_model`).

Equations (small motions, SI; ``s`` sinkage positive deeper, ``theta`` trim positive bow
down, ``phi`` heel positive lifting port)::

    M_h*s''     + c_h*s'     + rho*g*Awp*s       = F
    I_p*theta'' + c_p*theta' + Delta*g*GML*theta = F*(x - LCF)
    I_r*phi''   + D(phi')    + Delta*g*GZ(phi)   = -F*y          (ship_model.roll)

with ``M_h = (1 + a_h)*Delta``, ``I_p = (1 + a_p)*Delta*(k_p*L)^2`` and damping a fraction of
critical, ``c = 2*zeta*sqrt(m*k)``. Their static answers are the booklet's: parallel sinkage
``w/TPC`` and the trim ``w*d/MCT``.

Assumed values (`MotionParams` defaults): heave added mass equal to the displacement
(``a_h = 1``, the order of a full hull form's strip-theory added mass at the heave period) and
20 % of critical damping; pitch gyration radius ``0.25*L`` (the usual radius for merchant
hulls), added inertia equal to the ship's own (``a_p = 1``) and 20 % of critical. On B-354 they
give a heave period of 6.5 s and a pitch period of 6.4 s (GML 238 m, MCT 240 t*m/cm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ship_model.ranges import RangeTable, check_fields, interval
from ship_model.ship import Ship

__all__ = ["MotionParams", "ShipMotions", "ship_motions"]


@dataclass(frozen=True)
class MotionParams:
    """Heave and pitch masses and damping beyond the ship's hydrostatic data.

    Parameters
    ----------
    heave_added_mass_fraction : float
        Heave added mass over the displacement, in [0, 5].
    heave_damping_ratio : float
        Heave damping as a fraction of critical, in [0, 2].
    pitch_gyration_fraction : float
        Pitch gyration radius of the ship's own mass over the length, in (0, 1].
    pitch_added_inertia_fraction : float
        Pitch added inertia over the ship's own pitch inertia, in [0, 5].
    pitch_damping_ratio : float
        Pitch damping as a fraction of critical, in [0, 2].
    """

    heave_added_mass_fraction: float = 1.0
    heave_damping_ratio: float = 0.2
    pitch_gyration_fraction: float = 0.25
    pitch_added_inertia_fraction: float = 1.0
    pitch_damping_ratio: float = 0.2

    _RANGES: ClassVar[RangeTable] = {
        "heave_added_mass_fraction": interval("[0, 5]"),
        "heave_damping_ratio": interval("[0, 2]"),
        "pitch_gyration_fraction": interval("(0, 1]"),
        "pitch_added_inertia_fraction": interval("[0, 5]"),
        "pitch_damping_ratio": interval("[0, 2]"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "motion", self._RANGES)


@dataclass(frozen=True)
class ShipMotions:
    """The heave and pitch oscillators of one loading condition (SI).

    Parameters
    ----------
    heave_mass_kg, heave_stiffness_n_m, heave_damping_n_s_m : float
        ``M_h``, ``rho*g*Awp``, ``c_h``.
    pitch_inertia_kg_m2, pitch_stiffness_n_m_rad, pitch_damping_n_m_s : float
        ``I_p``, ``Delta*g*GML``, ``c_p``.
    lcf_m : float
        Centre of flotation from the AP (m): the axis of pitch.
    """

    heave_mass_kg: float
    heave_stiffness_n_m: float
    heave_damping_n_s_m: float
    pitch_inertia_kg_m2: float
    pitch_stiffness_n_m_rad: float
    pitch_damping_n_m_s: float
    lcf_m: float

    @property
    def heave_period_s(self) -> float:
        """Undamped heave period ``2*pi*sqrt(M_h/(rho*g*Awp))`` (s)."""
        return 2.0 * math.pi * math.sqrt(self.heave_mass_kg / self.heave_stiffness_n_m)

    @property
    def pitch_period_s(self) -> float:
        """Undamped pitch period ``2*pi*sqrt(I_p/(Delta*g*GML))`` (s)."""
        return 2.0 * math.pi * math.sqrt(self.pitch_inertia_kg_m2 / self.pitch_stiffness_n_m_rad)

    @property
    def heave_damping_ratio(self) -> float:
        """Heave damping as a fraction of critical."""
        return self.heave_damping_n_s_m / (
            2.0 * math.sqrt(self.heave_mass_kg * self.heave_stiffness_n_m)
        )

    @property
    def pitch_damping_ratio(self) -> float:
        """Pitch damping as a fraction of critical."""
        return self.pitch_damping_n_m_s / (
            2.0 * math.sqrt(self.pitch_inertia_kg_m2 * self.pitch_stiffness_n_m_rad)
        )

    def static_response(self, force_n: float, x_m: float) -> tuple[float, float]:
        """Static ``(sinkage_m, trim_rad)`` under a vertical force ``force_n`` (+ down on the
        ship, a weight) at ``x_m`` from the AP: ``F/(rho*g*Awp)`` and
        ``F*(x - LCF)/(Delta*g*GML)``."""
        return (
            force_n / self.heave_stiffness_n_m,
            force_n * (x_m - self.lcf_m) / self.pitch_stiffness_n_m_rad,
        )


def ship_motions(ship: Ship, params: MotionParams | None = None) -> ShipMotions:
    """Heave and pitch coefficients of ``ship``'s loading condition (see the module docstring).

    Raises
    ------
    ConfigError
        If the ship has no KML column (no pitch stiffness).
    """
    p = MotionParams() if params is None else params
    delta = ship.displacement_kg
    kh = ship.heave_stiffness_n_m
    mh = (1.0 + p.heave_added_mass_fraction) * delta
    kp = ship.pitch_stiffness_n_m_rad
    radius_m = p.pitch_gyration_fraction * ship.length_m
    ip = (1.0 + p.pitch_added_inertia_fraction) * delta * radius_m**2
    return ShipMotions(
        heave_mass_kg=mh,
        heave_stiffness_n_m=kh,
        heave_damping_n_s_m=2.0 * p.heave_damping_ratio * math.sqrt(mh * kh),
        pitch_inertia_kg_m2=ip,
        pitch_stiffness_n_m_rad=kp,
        pitch_damping_n_m_s=2.0 * p.pitch_damping_ratio * math.sqrt(ip * kp),
        lcf_m=ship.lcf_m,
    )
