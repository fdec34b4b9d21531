"""Closed-loop scenarios: the TOML file format, its validation and the bundled scenarios.

A scenario file has the tables below; **every key has a default**, an unknown table or key or a
bad value raises `ConfigError` naming it (``"container.mass_t: -3 t is outside the allowed range
(0, 80] t"``). Units are SI except where the key says otherwise (``_t``, ``_deg``).

``[scenario]``
    ``name`` (default: the file's stem), ``description``.
``[ship]``
    ``name`` (a bundled ship, default ``"b354"``) or ``path`` (a ship TOML, relative to the
    scenario file); not both.
``[container]``
    ``mass_t`` (36, in (0, 80]); ``x_m`` (default: half the length), ``y_m`` (0, + to port);
    ``surface_height_m`` (landing surface above the keel, default the moulded depth);
    ``height_m`` (2.591); ``start_height_m`` (container bottom above the landing surface at
    the start, 15).
``[roll]``
    ``initial_heel_deg`` (default: the ship's static heel under her own list),
    ``initial_rate_deg_s`` (0); the nominal `ship_model.roll.RollParams`:
    ``gyration_radius_m``, ``natural_period_s``, ``added_inertia_fraction``,
    ``linear_damping_ratio``, ``quadratic_damping_n_m_s2`` (what the controller believes; the
    plant multiplies them by the ``[plant]`` factors).
``[swell]``
    ``enabled`` (false), ``roll_amplitude_deg`` (significant roll amplitude ``2*sqrt(m0)`` of the
    plant's *linear* response, default 0.5) or ``moment_amplitude_n_m`` (significant amplitude
    of the moment itself), ``peak_period_s`` (14), ``gamma`` (3.3), ``n_components`` (128),
    ``min_frequency_factor`` / ``max_frequency_factor`` (0.5 / 3, band in units of the peak
    frequency), ``seed_offset`` (1), ``steady_start`` (true: the ship starts in the swell's
    linear steady-state roll). See `sim.swell`.
``[[gantry]]``
    Other gantries' loads: ``time_s``, ``mass_t`` (negative: discharge), ``x_m``, ``y_m``,
    ``z_m`` (centre of gravity above the keel), ``ramp_s`` (1: the load passes over linearly),
    ``announced`` (false: the controller is not told; true: the load is announced to the MPC
    as a known moment, `sim.closed_loop.run`).
``[hoist]``
    ``max_speed_m_s`` (1.5), ``max_accel_m_s2`` (0.6): limits the controllers respect and the
    plant's drive enforces.
``[plant]``
    See `PlantConfig` (model-plant mismatch factors, drive lag and dead time, rope, contact,
    heave, ``dof = "roll" | "3dof"``).
``[sensors]``
    See `sim.sensors.SensorConfig`.
``[deck_scanner]``
    The crane's deck scanner and the bay's cross-section it sees; see
    `sim.deck_scanner.DeckScannerConfig`.
``[controller]``
    Passed unparsed to the controller's config loader (MPC keys).
``[static_baseline]``, ``[reactive_baseline]``
    See `sim.baselines.StaticBaselineConfig` / `ReactiveBaselineConfig`.
``[faults]``
    Fault injection (sensors, timing, drive, solver); nothing by default. See `sim.faults`.
``[sim]``
    ``duration_s`` (90), ``dt_s`` (plant step, 0.001), ``control_period_s`` (0.05, an integer
    multiple of ``dt_s``), ``seed`` (0), ``water_level_m`` (water surface above the gantry's
    base, -2.5), ``plant_kernel`` (``"compiled"`` or ``"python"``), ``solver_deadline``.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import logging
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

from ship_model.errors import ConfigError, require_range
from ship_model.motions import MotionParams
from ship_model.ranges import RangeTable, check_fields, interval
from ship_model.roll import RollParams
from ship_model.ship import Ship, load_ship
from sim.baselines import ReactiveBaselineConfig, StaticBaselineConfig
from sim.deck_scanner import DeckScannerConfig
from sim.faults import FaultConfig, fault_config_from_dict
from sim.sensors import SensorConfig
from sim.task import CONTAINER_MASS_RANGE, CONTROL_PERIOD_RANGE, HoistDrive, LandingTask

__all__ = [
    "ContainerConfig",
    "GantryLoad",
    "PlantConfig",
    "RollConfig",
    "Scenario",
    "SimConfig",
    "SwellConfig",
    "list_scenarios",
    "load_scenario",
    "scenario_from_dict",
]

logger = logging.getLogger(__name__)

_DEG = math.pi / 180.0


# ---------------------------------------------------------------------------- tables
@dataclass(frozen=True)
class ContainerConfig:
    """The container being landed and where (SI; validated against the ship by `Scenario`).

    Parameters
    ----------
    mass_kg : float
        Container mass, kg; file key ``mass_t`` in (0, 80] t.
    x_m, y_m : float
        Landing point in ship axes, m.
    surface_height_m : float
        Landing surface above the keel, m, in (0, 60].
    height_m : float
        Container height, m, in [0.5, 4].
    start_height_m : float
        Container bottom above the landing surface at the start, m, in (0, 40].
    """

    mass_kg: float
    x_m: float
    y_m: float
    surface_height_m: float
    height_m: float = 2.591
    start_height_m: float = 15.0

    _RANGES: ClassVar[RangeTable] = {
        "mass_kg": CONTAINER_MASS_RANGE,
        "x_m": interval("(-inf, inf)"),
        "y_m": interval("(-inf, inf)"),
        "surface_height_m": interval("(0, 60]", "m"),
        "height_m": interval("[0.5, 4]", "m"),
        "start_height_m": interval("(0, 40]", "m"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "container", self._RANGES)


@dataclass(frozen=True)
class RollConfig:
    """Initial roll state and the nominal roll parameters.

    Parameters
    ----------
    initial_heel_rad : float or None
        Heel at the start, rad (file ``initial_heel_deg`` in [-30, 30]); None: the static heel.
    initial_rate_rad_s : float
        Roll rate at the start, rad/s (file ``initial_rate_deg_s`` in [-10, 10]).
    params : RollParams
        Nominal inertia and damping (the controller's belief).
    """

    initial_heel_rad: float | None = None
    initial_rate_rad_s: float = 0.0
    params: RollParams = field(default_factory=RollParams)

    _RANGES: ClassVar[RangeTable] = {
        "initial_heel_rad": interval("[-30, 30]", "deg", key="initial_heel_deg", scale=_DEG),
        "initial_rate_rad_s": interval("[-10, 10]", "deg/s", key="initial_rate_deg_s", scale=_DEG),
    }

    def __post_init__(self) -> None:
        check_fields(self, "roll", self._RANGES)


@dataclass(frozen=True)
class SwellConfig:
    """Irregular roll excitation moment (see `sim.swell`).

    Parameters
    ----------
    enabled : bool
        Whether the swell acts at all.
    roll_amplitude_rad : float or None
        Significant roll amplitude ``2*sqrt(m0)`` of the plant's linear response, rad (file
        ``roll_amplitude_deg`` in (0, 15]). Default 0.5 deg unless ``moment_amplitude_n_m`` is
        given.
    moment_amplitude_n_m : float or None
        Alternative: significant amplitude of the moment, N*m, in (0, 1e10].
    peak_period_s : float
        JONSWAP peak period, s, in [2, 40].
    gamma : float
        JONSWAP peak enhancement, in [1, 10].
    n_components : int
        Number of harmonic components, in [8, 4096].
    min_frequency_factor, max_frequency_factor : float
        Frequency band in units of the peak frequency, (0, 1) and (1, 10].
    seed_offset : int
        Added to the scenario seed for the swell's random phases, >= 0.
    steady_start : bool
        Start the ship in the swell's linear steady-state roll (added to ``[roll]``'s initial
        heel and rate) instead of at rest, so that the landing meets the developed sea state.
    """

    enabled: bool = False
    roll_amplitude_rad: float | None = None
    moment_amplitude_n_m: float | None = None
    peak_period_s: float = 14.0
    gamma: float = 3.3
    n_components: int = 128
    min_frequency_factor: float = 0.5
    max_frequency_factor: float = 3.0
    seed_offset: int = 1
    steady_start: bool = True

    _RANGES: ClassVar[RangeTable] = {
        "roll_amplitude_rad": interval("(0, 15]", "deg", key="roll_amplitude_deg", scale=_DEG),
        "moment_amplitude_n_m": interval("(0, 1e10]", "N*m"),
        "peak_period_s": interval("[2, 40]", "s"),
        "gamma": interval("[1, 10]"),
        "n_components": interval("[8, 4096]"),
        "min_frequency_factor": interval("(0, 1)"),
        "max_frequency_factor": interval("(1, 10]"),
        "seed_offset": interval("[0, inf)"),
    }

    def __post_init__(self) -> None:
        if self.roll_amplitude_rad is not None and self.moment_amplitude_n_m is not None:
            raise ConfigError(
                "swell.roll_amplitude_deg / swell.moment_amplitude_n_m: give at most one, got "
                f"{self.roll_amplitude_rad / _DEG:g} deg and {self.moment_amplitude_n_m:g} N*m"
            )
        check_fields(self, "swell", self._RANGES)

    @property
    def significant_roll_rad(self) -> float | None:
        """The roll amplitude the swell is scaled to (None: scaled by the moment)."""
        if self.moment_amplitude_n_m is not None:
            return None
        return 0.5 * _DEG if self.roll_amplitude_rad is None else self.roll_amplitude_rad


@dataclass(frozen=True)
class GantryLoad:
    """A load another gantry puts on (positive) or takes off (negative) the ship.

    Parameters
    ----------
    time_s : float
        Start of the load transfer, s, >= 0.
    mass_kg : float
        Mass added, kg (file ``mass_t`` in [-80, 80] t, not 0); negative: discharged.
    x_m, y_m, z_m : float
        Position of the mass's centre of gravity, ship axes (z above the keel), m.
    ramp_s : float
        Duration of the linear transfer, s, in [0, 60] (0: sudden).
    announced : bool
        Whether the gantry announces the load (through the ship-state service,
        `controller.ship_state`): the MPC then takes its heeling moment as known. Default
        False: the controller is not told.
    """

    time_s: float
    mass_kg: float
    x_m: float
    y_m: float
    z_m: float
    ramp_s: float = 1.0
    announced: bool = False

    _RANGES: ClassVar[RangeTable] = {
        "time_s": interval("[0, inf)", "s"),
        "mass_kg": interval("[-80, 80]", "t", key="mass_t", scale=1000.0),
        "x_m": interval("(-inf, inf)"),
        "y_m": interval("(-inf, inf)"),
        "z_m": interval("(-inf, inf)"),
        "ramp_s": interval("[0, 60]", "s"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "gantry", self._RANGES)
        if not isinstance(self.announced, bool):
            raise ConfigError(f"gantry.announced: expected true or false, got {self.announced!r}")
        if self.mass_kg == 0.0:
            raise ConfigError("gantry.mass_t: 0 t is not allowed (nonzero in [-80, 80] t)")


#: The values of ``[plant] dof`` (see `PlantConfig`).
PLANT_DOFS: tuple[str, ...] = ("roll", "3dof")

#: The values of ``[sim] plant_kernel`` (see `SimConfig`).
PLANT_KERNELS: tuple[str, ...] = ("compiled", "python")


@dataclass(frozen=True)
class PlantConfig:
    """Plant parameters beyond the ship's data (file table ``[plant]``).

    Parameters
    ----------
    gm_factor : float
        Plant GM over the booked GM, (0, 5]; applied as a KG shift
        ``dKG = (1 - gm_factor)*GM`` (the whole GZ curve moves by ``-dKG*sin(phi)``).
    inertia_factor : float
        Plant roll inertia over the nominal one, (0, 5].
    damping_factor : float
        Plant linear and quadratic roll damping over the nominal ones, [0, 10].
    hoist_lag_s : float
        Time constant of the hoist's speed loop (first-order lag), s, in [0.005, 2].
    hoist_dead_time_s : float
        Dead time from speed reference to drive, s, in [0, 1] (rounded to plant steps).
    trolley_height_m : float
        Height of the rope's suspension point (trolley sheaves) above the gantry base, m, in
        [1, 150].
    rope_ea_n : float
        Axial stiffness EA of the rope system (all falls together), N, in [1e5, 1e11];
        ``k = EA/L``.
    rope_damping_ratio : float
        Rope damping as a fraction of critical for the hanging container, [0, 1].
    contact_stiffness_n_m : float
        Stiffness of the container-surface contact, N/m, in [1e5, 1e10].
    contact_damping_ratio : float
        Contact damping as a fraction of critical for the container on the contact spring, [0, 2].
    heave_added_mass_fraction : float
        Heave added mass over the displacement, [0, 5].
    heave_damping_ratio : float
        Heave damping as a fraction of critical, [0, 2].
    dof : str
        The ship's degrees of freedom (`PLANT_DOFS`): ``"roll"`` (default), roll and heave with
        the ship level in trim; ``"3dof"``, roll, heave and pitch, the container's weight
        trimming the ship about the LCF (needs the ship's ``kml_m``); see `sim.plant`.
    pitch_gyration_fraction : float
        Pitch gyration radius of the ship's own mass over her length, (0, 1] (``"3dof"``).
    pitch_added_inertia_fraction : float
        Pitch added inertia over the ship's own, [0, 5] (``"3dof"``).
    pitch_damping_ratio : float
        Pitch damping as a fraction of critical, [0, 2] (``"3dof"``).
    """

    gm_factor: float = 1.0
    inertia_factor: float = 1.0
    damping_factor: float = 1.0
    hoist_lag_s: float = 0.15
    hoist_dead_time_s: float = 0.04
    trolley_height_m: float = 45.0
    rope_ea_n: float = 3.0e8
    rope_damping_ratio: float = 0.03
    contact_stiffness_n_m: float = 5.0e7
    contact_damping_ratio: float = 0.3
    heave_added_mass_fraction: float = 1.0
    heave_damping_ratio: float = 0.2
    dof: str = "roll"
    pitch_gyration_fraction: float = 0.25
    pitch_added_inertia_fraction: float = 1.0
    pitch_damping_ratio: float = 0.2

    _RANGES: ClassVar[RangeTable] = {
        "gm_factor": interval("(0, 5]"),
        "inertia_factor": interval("(0, 5]"),
        "damping_factor": interval("[0, 10]"),
        "hoist_lag_s": interval("[0.005, 2]", "s"),
        "hoist_dead_time_s": interval("[0, 1]", "s"),
        "trolley_height_m": interval("[1, 150]", "m"),
        "rope_ea_n": interval("[1e5, 1e11]", "N"),
        "rope_damping_ratio": interval("[0, 1]"),
        "contact_stiffness_n_m": interval("[1e5, 1e10]", "N/m"),
        "contact_damping_ratio": interval("[0, 2]"),
        "heave_added_mass_fraction": interval("[0, 5]"),
        "heave_damping_ratio": interval("[0, 2]"),
        "pitch_gyration_fraction": interval("(0, 1]"),
        "pitch_added_inertia_fraction": interval("[0, 5]"),
        "pitch_damping_ratio": interval("[0, 2]"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "plant", self._RANGES)
        if self.dof not in PLANT_DOFS:
            raise ConfigError(
                f"plant.dof: {self.dof!r} is not one of {', '.join(map(repr, PLANT_DOFS))}"
            )

    def motion_params(self) -> MotionParams:
        """The heave and pitch parameters as `ship_model.motions.MotionParams`."""
        return MotionParams(
            heave_added_mass_fraction=self.heave_added_mass_fraction,
            heave_damping_ratio=self.heave_damping_ratio,
            pitch_gyration_fraction=self.pitch_gyration_fraction,
            pitch_added_inertia_fraction=self.pitch_added_inertia_fraction,
            pitch_damping_ratio=self.pitch_damping_ratio,
        )


#: The values of ``[sim] solver_deadline`` (see `SimConfig`).
SOLVER_DEADLINES: tuple[str, ...] = ("budget", "wall_clock")


@dataclass(frozen=True)
class SimConfig:
    """Run settings (file table ``[sim]``).

    Parameters
    ----------
    duration_s : float
        Simulated time, s, in (0, 3600].
    dt_s : float
        Plant integration step (RK4), s, in [1e-5, 0.01].
    control_period_s : float
        Controller period, s, an integer multiple of ``dt_s``, in (0, 1].
    seed : int
        Base seed of every random stream (swell, sensors), >= 0.
    water_level_m : float
        Water surface above the gantry's base level, m, in [-30, 10].
    solver_deadline : str
        What bounds the MPC's QP solve (`SOLVER_DEADLINES`): ``"budget"`` (default), its
        iteration cap alone (`sim.task.budget_backend`), so that a run's result does not depend
        on the machine's load; ``"wall_clock"``, the controller's own wall-time deadline as on
        the crane (``controller.solver``/``deadline_s``), for a run that must show what a slow
        machine does.
    plant_kernel : str
        How the closed loop steps the plant (`PLANT_KERNELS`): ``"compiled"`` (default), the
        numba kernel of `sim.plant_jit`; ``"python"``, the reference kernel of `sim.plant`.
        Both integrate the same equations with the same RK4 steps.
    observe_before_descent_s : float
        Time the container is held at its start height before the descent, s, in [0, 600]
        and shorter than ``duration_s`` (part of it): the hoist's reference is 0 and a
        controller with ``observe`` (`controller.LandingController.observe`) watches the
        ship, none is stepped; the landing time counts from its end. 0 (default): the
        descent starts at once.
    """

    duration_s: float = 90.0
    dt_s: float = 0.001
    control_period_s: float = 0.05
    seed: int = 0
    water_level_m: float = -2.5
    solver_deadline: str = "budget"
    plant_kernel: str = "compiled"
    observe_before_descent_s: float = 0.0

    _RANGES: ClassVar[RangeTable] = {
        "duration_s": interval("(0, 3600]", "s"),
        "observe_before_descent_s": interval("[0, 600]", "s"),
        "dt_s": interval("[1e-5, 0.01]", "s"),
        "control_period_s": CONTROL_PERIOD_RANGE,
        "seed": interval("[0, inf)"),
        "water_level_m": interval("[-30, 10]", "m"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "sim", self._RANGES)
        if self.solver_deadline not in SOLVER_DEADLINES:
            raise ConfigError(
                f"sim.solver_deadline: {self.solver_deadline!r} is not one of "
                f"{', '.join(map(repr, SOLVER_DEADLINES))}"
            )
        if self.plant_kernel not in PLANT_KERNELS:
            raise ConfigError(
                f"sim.plant_kernel: {self.plant_kernel!r} is not one of "
                f"{', '.join(map(repr, PLANT_KERNELS))}"
            )
        ratio = self.control_period_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ConfigError(
                f"sim.control_period_s: {self.control_period_s:g} s is not an integer multiple "
                f"of sim.dt_s = {self.dt_s:g} s (ratio {ratio:.6g})"
            )
        if self.observe_before_descent_s >= self.duration_s:
            raise ConfigError(
                f"sim.observe_before_descent_s: {self.observe_before_descent_s:g} s is not "
                f"shorter than sim.duration_s = {self.duration_s:g} s"
            )
        if self.duration_s < self.control_period_s:
            raise ConfigError(
                f"sim.duration_s: {self.duration_s:g} s is shorter than one control period "
                f"({self.control_period_s:g} s)"
            )

    @property
    def steps_per_control(self) -> int:
        """Plant steps per controller period."""
        return int(round(self.control_period_s / self.dt_s))


@dataclass(frozen=True)
class Scenario:
    """A complete closed-loop scenario (SI), as loaded from a file or built in code.

    Cross-checks on construction: the landing point lies on the ship, the container fits under
    the trolley with at least 1 m of rope, other gantries' loads are on the ship and keep her
    stable (`Ship.add_mass`).
    """

    name: str
    ship: Ship
    container: ContainerConfig
    roll: RollConfig = field(default_factory=RollConfig)
    swell: SwellConfig = field(default_factory=SwellConfig)
    gantries: tuple[GantryLoad, ...] = ()
    hoist: HoistDrive = field(default_factory=HoistDrive)
    plant: PlantConfig = field(default_factory=PlantConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    deck_scanner: DeckScannerConfig = field(default_factory=DeckScannerConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    controller: Mapping[str, Any] = field(default_factory=dict)
    static_baseline: StaticBaselineConfig = field(default_factory=StaticBaselineConfig)
    reactive_baseline: ReactiveBaselineConfig = field(default_factory=ReactiveBaselineConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)
    description: str = ""
    ship_source: str = ""
    source: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "gantries", tuple(self.gantries))
        object.__setattr__(self, "controller", MappingProxyType(dict(self.controller)))
        ship, c = self.ship, self.container
        require_range("container.x_m", c.x_m, 0.0, ship.length_m, unit="m")
        require_range("container.y_m", c.y_m, -0.5 * ship.breadth_m, 0.5 * ship.breadth_m, unit="m")
        top = self.initial_deck_height_m() + c.start_height_m + c.height_m
        if top > self.plant.trolley_height_m - 1.0:
            raise ConfigError(
                f"container.start_height_m: {c.start_height_m:g} m puts the container's top at "
                f"{top:.2f} m above the gantry base, less than 1 m below "
                f"plant.trolley_height_m = {self.plant.trolley_height_m:g} m"
            )
        ds = self.deck_scanner
        # the highest stack's top upright at rest, above the gantry's base
        stack_top = (
            self.sim.water_level_m
            - ship.draft_m
            + c.surface_height_m
            + max(ds.max_tiers * c.height_m, ds.lashing_bridge_height_m - ds.hatch_coaming_height_m)
        )
        if ds.enabled and ds.scanner_z_m < stack_top + 1.0:
            raise ConfigError(
                f"deck_scanner.scanner_z_m: {ds.scanner_z_m:g} m is less than 1 m above the "
                f"highest stack's top ({stack_top:.2f} m above the gantry base, with "
                f"deck_scanner.max_tiers = {ds.max_tiers})"
            )
        s = ship
        for i, g in enumerate(self.gantries):
            require_range(f"gantry[{i}].x_m", g.x_m, 0.0, ship.length_m, unit="m")
            require_range(
                f"gantry[{i}].y_m", g.y_m, -0.5 * ship.breadth_m, 0.5 * ship.breadth_m, unit="m"
            )
            try:
                s = s.add_mass(g.mass_kg, g.x_m, g.y_m, g.z_m)
                s.static_heel_rad(0.0)
            except ConfigError as exc:
                raise ConfigError(f"gantry[{i}]: {exc}") from exc

    # ------------------------------------------------------------------ derived
    @property
    def initial_heel_rad(self) -> float:
        """Heel at the start: as given, or the ship's static heel under her own list."""
        if self.roll.initial_heel_rad is not None:
            return self.roll.initial_heel_rad
        return float(self.ship.static_heel_rad(0.0))

    def initial_deck_height_m(self) -> float:
        """Landing surface height above the gantry base at the start, m."""
        c = self.container
        return float(
            self.ship.deck_elevation_m(
                [c.x_m, c.y_m, c.surface_height_m],
                self.initial_heel_rad,
                water_level_m=self.sim.water_level_m,
            )
        )

    def task(self) -> LandingTask:
        """What the controller is told (the booked ship, not the plant's mismatch)."""
        c = self.container
        return LandingTask(
            ship=self.ship,
            x_m=c.x_m,
            y_m=c.y_m,
            surface_height_m=c.surface_height_m,
            container_mass_kg=c.mass_kg,
            container_height_m=c.height_m,
            start_height_m=c.start_height_m,
            water_level_m=self.sim.water_level_m,
            hoist=self.hoist,
            control_period_s=self.sim.control_period_s,
            roll_params=self.roll.params,
            controller_config=dict(self.controller),
        )

    def replace(self, **changes: Any) -> Scenario:
        """`dataclasses.replace` (all checks re-run)."""
        return dataclasses.replace(self, **changes)


# ---------------------------------------------------------------------------- the reader
class _Table:
    """Typed access to one TOML table with unknown-key detection."""

    def __init__(self, doc: Mapping[str, Any], name: str, *, required: bool = False) -> None:
        raw = doc.get(name, {})
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{name}: expected a table, got {type(raw).__name__}")
        self.t = dict(raw)
        self.name = name
        self.used: set[str] = set()

    def _get(self, key: str) -> Any:
        self.used.add(key)
        return self.t.get(key, None)

    def has(self, key: str) -> bool:
        return key in self.t

    def num(self, key: str, default: float | None) -> float | None:
        v = self._get(key)
        if v is None:
            return default
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"{self.name}.{key}: expected a number, got {v!r}")
        return float(v)

    def integer(self, key: str, default: int) -> int:
        v = self._get(key)
        if v is None:
            return default
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{self.name}.{key}: expected an integer, got {v!r}")
        return int(v)

    def boolean(self, key: str, default: bool) -> bool:
        v = self._get(key)
        if v is None:
            return default
        if not isinstance(v, bool):
            raise ConfigError(f"{self.name}.{key}: expected true or false, got {v!r}")
        return v

    def string(self, key: str, default: str | None) -> str | None:
        v = self._get(key)
        if v is None:
            return default
        if not isinstance(v, str):
            raise ConfigError(f"{self.name}.{key}: expected a string, got {v!r}")
        return v

    def finish(self) -> None:
        unknown = sorted(set(self.t) - self.used)
        if unknown:
            allowed = ", ".join(sorted(self.used))
            raise ConfigError(f"{self.name}.{unknown[0]}: unknown key (allowed: {allowed})")


def _fields_table(doc: Mapping[str, Any], name: str, cls: type) -> Any:
    """Read a flat table whose keys are ``cls``'s fields, or the file keys of its ranges."""
    tab = _Table(doc, name)
    ranges: RangeTable = getattr(cls, "_RANGES", {})
    conv = {r.key: (f, r.scale) for f, r in ranges.items() if r.key is not None}
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        file_key = next((k for k, (fn, _) in conv.items() if fn == f.name), f.name)
        scale = conv.get(file_key, (f.name, 1.0))[1]
        default = f.default
        if isinstance(default, bool):
            kwargs[f.name] = tab.boolean(file_key, default)
        elif isinstance(default, str):
            kwargs[f.name] = tab.string(file_key, default)
        elif isinstance(default, int):
            kwargs[f.name] = tab.integer(file_key, default)
        else:
            v = tab.num(file_key, None)
            kwargs[f.name] = default if v is None else v * scale
    tab.finish()
    return cls(**kwargs)


def scenario_from_dict(
    doc: Mapping[str, Any],
    *,
    name: str = "scenario",
    base_dir: str | os.PathLike[str] | None = None,
) -> Scenario:
    """Build a `Scenario` from a parsed scenario document (file units).

    Parameters
    ----------
    doc : Mapping
        The TOML document as a dict.
    name : str
        Name used when the document has no ``[scenario] name``.
    base_dir : path-like, optional
        Directory that ``[ship] path`` is relative to.

    Raises
    ------
    ConfigError
        Naming the table and key of an unknown key or a bad value.
    """
    known = {
        "scenario",
        "ship",
        "container",
        "roll",
        "swell",
        "gantry",
        "hoist",
        "plant",
        "sensors",
        "deck_scanner",
        "controller",
        "static_baseline",
        "reactive_baseline",
        "faults",
        "sim",
    }
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown table (allowed: {', '.join(sorted(known))})")

    meta = _Table(doc, "scenario")
    sc_name = meta.string("name", name) or name
    description = meta.string("description", "") or ""
    meta.finish()

    st = _Table(doc, "ship")
    ship_name = st.string("name", None)
    ship_path = st.string("path", None)
    st.finish()
    if ship_name is not None and ship_path is not None:
        raise ConfigError(
            f"ship.path: give ship.name or ship.path, not both ({ship_name!r}, {ship_path!r})"
        )
    if ship_path is not None:
        p = Path(ship_path)
        if not p.is_absolute() and base_dir is not None:
            p = Path(base_dir) / p
        source = str(p)
    else:
        source = ship_name or "b354"
    try:
        ship = load_ship(source)
    except ConfigError as exc:
        raise ConfigError(f"ship.{'path' if ship_path else 'name'}: {exc}") from exc

    ct = _Table(doc, "container")
    mass_t = ct.num("mass_t", 36.0)
    container = ContainerConfig(
        mass_kg=float(mass_t) * 1000.0,  # type: ignore[arg-type]
        x_m=ct.num("x_m", 0.5 * ship.length_m),  # type: ignore[arg-type]
        y_m=ct.num("y_m", 0.0),  # type: ignore[arg-type]
        surface_height_m=ct.num("surface_height_m", ship.depth_m),  # type: ignore[arg-type]
        height_m=ct.num("height_m", 2.591),  # type: ignore[arg-type]
        start_height_m=ct.num("start_height_m", 15.0),  # type: ignore[arg-type]
    )
    ct.finish()

    rt = _Table(doc, "roll")
    heel_deg = rt.num("initial_heel_deg", None)
    rate_deg = rt.num("initial_rate_deg_s", 0.0)
    rp: dict[str, Any] = {}
    for key in ("gyration_radius_m", "natural_period_s"):
        v = rt.num(key, None)
        if v is not None:
            rp[key] = v
    for key, default in (
        ("added_inertia_fraction", 0.0),
        ("linear_damping_ratio", 0.05),
        ("quadratic_damping_n_m_s2", 0.0),
    ):
        rp[key] = rt.num(key, default)
    rt.finish()
    try:
        params = RollParams(**rp)
    except ConfigError as exc:
        raise ConfigError(f"roll.{exc}") from exc
    roll = RollConfig(
        initial_heel_rad=None if heel_deg is None else heel_deg * _DEG,
        initial_rate_rad_s=float(rate_deg) * _DEG,  # type: ignore[arg-type]
        params=params,
    )

    sw = _Table(doc, "swell")
    amp_deg = sw.num("roll_amplitude_deg", None)
    swell = SwellConfig(
        enabled=sw.boolean("enabled", False),
        roll_amplitude_rad=None if amp_deg is None else amp_deg * _DEG,
        moment_amplitude_n_m=sw.num("moment_amplitude_n_m", None),
        peak_period_s=sw.num("peak_period_s", 14.0),  # type: ignore[arg-type]
        gamma=sw.num("gamma", 3.3),  # type: ignore[arg-type]
        n_components=sw.integer("n_components", 128),
        min_frequency_factor=sw.num("min_frequency_factor", 0.5),  # type: ignore[arg-type]
        max_frequency_factor=sw.num("max_frequency_factor", 3.0),  # type: ignore[arg-type]
        seed_offset=sw.integer("seed_offset", 1),
        steady_start=sw.boolean("steady_start", True),
    )
    sw.finish()

    raw_g = doc.get("gantry", [])
    if isinstance(raw_g, Mapping):
        raw_g = [raw_g]
    if not isinstance(raw_g, list):
        raise ConfigError(f"gantry: expected an array of tables [[gantry]], got {raw_g!r}")
    gantries = []
    for i, g in enumerate(raw_g):
        gt = _Table({f"gantry[{i}]": g}, f"gantry[{i}]")
        vals = {}
        for key in ("time_s", "mass_t", "x_m", "y_m", "z_m"):
            if not gt.has(key):
                raise ConfigError(f"gantry[{i}].{key}: required key missing")
            vals[key] = gt.num(key, None)
        ramp = gt.num("ramp_s", 1.0)
        announced = gt.boolean("announced", False)
        gt.finish()
        try:
            gantries.append(
                GantryLoad(
                    time_s=vals["time_s"],  # type: ignore[arg-type]
                    mass_kg=vals["mass_t"] * 1000.0,  # type: ignore[operator]
                    x_m=vals["x_m"],  # type: ignore[arg-type]
                    y_m=vals["y_m"],  # type: ignore[arg-type]
                    z_m=vals["z_m"],  # type: ignore[arg-type]
                    ramp_s=ramp,  # type: ignore[arg-type]
                    announced=announced,
                )
            )
        except ConfigError as exc:
            raise ConfigError(str(exc).replace("gantry.", f"gantry[{i}].", 1)) from exc
    gantries.sort(key=lambda g: g.time_s)

    hoist = _fields_table(doc, "hoist", HoistDrive)
    plant = _fields_table(doc, "plant", PlantConfig)
    sensors = _fields_table(doc, "sensors", SensorConfig)
    deck_scanner = _fields_table(doc, "deck_scanner", DeckScannerConfig)
    static_cfg = _fields_table(doc, "static_baseline", StaticBaselineConfig)
    reactive_cfg = _fields_table(doc, "reactive_baseline", ReactiveBaselineConfig)
    sim = _fields_table(doc, "sim", SimConfig)
    faults = fault_config_from_dict(doc.get("faults"))

    ctrl = doc.get("controller", {})
    if not isinstance(ctrl, Mapping):
        raise ConfigError(f"controller: expected a table, got {type(ctrl).__name__}")

    return Scenario(
        name=sc_name,
        ship=ship,
        container=container,
        roll=roll,
        swell=swell,
        gantries=tuple(gantries),
        hoist=hoist,
        plant=plant,
        sensors=sensors,
        deck_scanner=deck_scanner,
        sim=sim,
        controller=dict(ctrl),
        static_baseline=static_cfg,
        reactive_baseline=reactive_cfg,
        faults=faults,
        description=description,
        ship_source=source,
    )


def _bundled_dir() -> Any:
    return importlib.resources.files("sim.scenarios")


def list_scenarios() -> list[str]:
    """Names of the bundled scenarios (``sim/scenarios/*.toml``), sorted."""
    return sorted(
        p.name.removesuffix(".toml") for p in _bundled_dir().iterdir() if p.name.endswith(".toml")
    )


def load_scenario(name_or_path: str | os.PathLike[str]) -> Scenario:
    """Load a bundled scenario by name (``"paper"``) or a scenario TOML file.

    Raises
    ------
    ConfigError
        If there is no such scenario or file, the TOML is malformed, or a key is unknown or bad;
        the message starts with the file's name.
    """
    s = os.fspath(name_or_path)
    res = _bundled_dir().joinpath(f"{s}.toml")
    if isinstance(name_or_path, str) and "/" not in s and os.sep not in s and res.is_file():
        text = res.read_text(encoding="utf-8")
        source, stem, base = f"sim/scenarios/{s}.toml", s, None
    else:
        p = Path(s)
        if not p.is_file():
            raise ConfigError(
                f"scenario: {s!r} is neither a bundled scenario ({', '.join(list_scenarios())}) "
                "nor a file"
            )
        text = p.read_text(encoding="utf-8")
        source, stem, base = str(p), p.stem, p.parent
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    try:
        sc = scenario_from_dict(doc, name=stem, base_dir=base)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    return dataclasses.replace(sc, source=source)
