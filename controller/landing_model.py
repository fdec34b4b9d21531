"""What the controller knows of the ship at the landing point, and how it is built from ship data.

`LandingModel` holds two operating points of the linear roll model at the landing point
(container hanging; its weight on the ship); `landing_model_from_ship` builds them from a
``ship_model.Ship`` and a `LandingPoint` (CasADi linearisation: at construction, never in
``step()``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from controller.prediction import OperatingPoint, deck_slope_m_rad
from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError
from ship_model.ranges import RangeTable, check_fields, interval

__all__ = [
    "CONTAINER_HEIGHT_M",
    "LandingModel",
    "LandingPoint",
    "check_point_on_ship",
    "landing_model_from_ship",
]

#: Height of a high-cube ISO container (m): 9 ft 6 in.
CONTAINER_HEIGHT_M = 2.59


def _default_roll_params() -> Any:
    from ship_model import RollParams

    return RollParams()


@dataclass(frozen=True, eq=False)
class LandingModel:
    """What the controller knows about the ship at the landing point.

    Parameters
    ----------
    before : OperatingPoint
        Linear roll model and deck at the static heel with the container hanging.
    after : OperatingPoint
        The same with the container's weight on the ship (its static heel, sinkage).
    container_mass_kg : float
        Mass of the container being landed (kg), in (0, 1e6].
    deck_sinkage_m_n : float
        Parallel sinkage of the deck per newton of weight resting on it, ``1/(rho*g*A_wp)``
        (m/N), in [0, 1e-3].
    """

    before: OperatingPoint
    after: OperatingPoint
    container_mass_kg: float
    deck_sinkage_m_n: float = 0.0

    _RANGES: ClassVar[RangeTable] = {
        "container_mass_kg": interval("(0, 1e6]", "kg"),
        "deck_sinkage_m_n": interval("[0, 1e-3]", "m/N"),
    }

    def __post_init__(self) -> None:
        for name in ("before", "after"):
            if not isinstance(getattr(self, name), OperatingPoint):
                raise ConfigError(f"{name}: expected an OperatingPoint")
        check_fields(self, "", self._RANGES)

    @property
    def weight_n(self) -> float:
        """Container weight ``m*g`` (N)."""
        return self.container_mass_kg * G_M_S2


@dataclass(frozen=True)
class LandingPoint:
    """Where the container lands, and what it is.

    Parameters
    ----------
    x_m, y_m : float
        Ship-fixed position of the landing point (m): x forward from the AP, y to port; on
        the ship (``0 <= x_m <= L``, ``|y_m| <= B/2``: checked against the ship by
        `check_point_on_ship`, which `LandingMPC` calls).
    z_m : float
        Height of the landing surface above the keel (m), in (0, 60].
    mass_kg : float
        Mass of the container being landed (kg), in (0, 80000] (an ISO container's 80 t, the
        scenario files' ``container.mass_t`` range).
    water_level_m : float
        Water surface above the gantry's base level (m; usually negative).
    container_height_m : float
        Height of the container (m), in (0, 10]; its centre of gravity is taken at half of it
        above the landing surface.
    roll_params : ship_model.RollParams
        Roll inertia and damping of the ship (default: ``RollParams()``, the IMO gyration
        radius and 5 % linear damping).
    """

    x_m: float
    y_m: float
    z_m: float
    mass_kg: float
    water_level_m: float = 0.0
    container_height_m: float = CONTAINER_HEIGHT_M
    roll_params: Any = field(default_factory=_default_roll_params)

    _RANGES: ClassVar[RangeTable] = {
        "x_m": interval("(-inf, inf)", "m"),
        "y_m": interval("(-inf, inf)", "m"),
        "z_m": interval("(0, 60]", "m"),
        "mass_kg": interval("(0, 80000]", "kg"),
        "water_level_m": interval("(-inf, inf)", "m"),
        "container_height_m": interval("(0, 10]", "m"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "landing_point", self._RANGES)

    @property
    def point_m(self) -> np.ndarray:
        """The landing point ``(x, y, z)`` (m)."""
        return np.array([self.x_m, self.y_m, self.z_m])


def check_point_on_ship(point: LandingPoint, ship: Any) -> None:
    """Check that the landing point lies on the ship: ``0 <= x_m <= L``, ``|y_m| <= B/2``.

    Raises
    ------
    ConfigError
        Naming ``landing_point.x_m`` or ``landing_point.y_m``, the value and the ship's range.
    """
    length_m, breadth_m = float(ship.length_m), float(ship.breadth_m)
    half = 0.5 * breadth_m
    for name, value, low, high, what in (
        ("x_m", point.x_m, 0.0, length_m, f"the ship's length, L = {length_m:g} m"),
        ("y_m", point.y_m, -half, half, f"the ship's breadth, B = {breadth_m:g} m"),
    ):
        if not low <= value <= high:
            raise ConfigError(
                f"landing_point.{name}: {value:g} m is outside the allowed range "
                f"[{low:g}, {high:g}] m ({what})"
            )


def _operating_point(ship: Any, point: LandingPoint, moment_n_m: float) -> OperatingPoint:
    """Linearise the roll at the static heel under ``moment_n_m`` and the deck at the point."""
    from ship_model import RollModel

    heel = float(ship.static_heel_rad(moment_n_m))
    roll = RollModel(ship, point.roll_params).linearize(heel)
    deck = float(ship.deck_elevation_m(point.point_m, heel, water_level_m=point.water_level_m))
    slope = deck_slope_m_rad(point.y_m, point.z_m, float(ship.draft_m), heel)
    return OperatingPoint(roll, deck, slope, point.y_m)


def landing_model_from_ship(
    ship: Any, point: LandingPoint, *, extra_moment_n_m: float = 0.0
) -> LandingModel:
    """Build the `LandingModel` from ship data (CasADi linearisation; not for the hot path).

    Parameters
    ----------
    ship : ship_model.Ship
        The ship before the container is landed.
    point : LandingPoint
        The landing point, the container and the roll parameters.
    extra_moment_n_m : float
        A known external heeling moment (N*m), e.g. another gantry's load, in both points.
    """
    before = _operating_point(ship, point, extra_moment_n_m)
    loaded = ship.add_mass(
        point.mass_kg, point.x_m, point.y_m, point.z_m + 0.5 * point.container_height_m
    )
    after = _operating_point(loaded, point, extra_moment_n_m)
    sinkage = 1.0 / (float(ship.tpc_kg_m) * G_M_S2)
    return LandingModel(before, after, point.mass_kg, sinkage)
