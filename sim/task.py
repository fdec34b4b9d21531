"""What a hoist controller is told about the landing it must make (`LandingTask`).

The task is the controller's *belief*: the ship as booked (no knowledge of the plant's
``gm_factor`` etc. or of other gantries' future loads), the landing point, the container, the
hoist's limits and the control period. The baselines and the MPC (`mpc_from_task`) are built
from it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from controller import LandingMPC, LandingPoint, MPCConfig
from controller.config import HORIZON_STEPS_RANGE
from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError
from ship_model.ranges import RangeTable, check_fields, interval
from ship_model.roll import RollParams
from ship_model.ship import Ship

__all__ = [
    "CONTAINER_MASS_RANGE",
    "CONTROL_PERIOD_RANGE",
    "HoistDrive",
    "LandingTask",
    "bound_by_iterations",
    "budget_backend",
    "mpc_from_task",
]

#: Container masses (checked in t, file key ``mass_t``), for the task and the scenario.
CONTAINER_MASS_RANGE = interval("(0, 80]", "t", key="mass_t", scale=1000.0)
#: Controller periods (s), for the task and the scenario.
CONTROL_PERIOD_RANGE = interval("(0, 1]", "s")


@dataclass(frozen=True)
class HoistDrive:
    """The crane's hoist drive as rated (the scenario's ``[hoist]`` table): the speed and
    acceleration limits that every controller must respect and the plant's drive enforces.

    The MPC's own limits (`controller.HoistLimits`: lowering and hoisting speed, acceleration,
    jerk) are set from these by `mpc_from_task` where its config does not give them.

    Parameters
    ----------
    max_speed_m_s : float
        Largest hoist speed magnitude, m/s, in (0, 5].
    max_accel_m_s2 : float
        Largest hoist acceleration magnitude, m/s^2, in (0, 5].
    """

    max_speed_m_s: float = 1.5
    max_accel_m_s2: float = 0.6

    _RANGES: ClassVar[RangeTable] = {
        "max_speed_m_s": interval("(0, 5]"),
        "max_accel_m_s2": interval("(0, 5]"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "hoist", self._RANGES)


@dataclass(frozen=True)
class LandingTask:
    """The landing as the controller knows it (SI; heights above the gantry's base level).

    Parameters
    ----------
    ship : Ship
        The ship in her booked loading condition (without the container being landed).
    x_m, y_m : float
        Landing point, ship axes (x from the AP, y to port), m.
    surface_height_m : float
        Landing surface height above the keel at the landing point, m.
    container_mass_kg : float
        Mass of the container being landed, kg (checked in t: in (0, 80]).
    container_height_m : float
        Container height, m (the spreader holds its top; the gap is measured at its bottom).
    start_height_m : float
        Container bottom above the landing surface at the start, m.
    water_level_m : float
        Water surface above the gantry's base level, m (usually negative).
    hoist : HoistDrive
        Speed and acceleration limits of the hoist drive.
    control_period_s : float
        Controller period, s, in (0, 1].
    roll_params : RollParams
        The nominal roll parameters (gyration radius or period, damping).
    controller_config : Mapping[str, Any]
        The scenario's ``[controller]`` table, unparsed (MPC keys).
    """

    ship: Ship
    x_m: float
    y_m: float
    surface_height_m: float
    container_mass_kg: float
    container_height_m: float
    start_height_m: float
    water_level_m: float
    hoist: HoistDrive
    control_period_s: float
    roll_params: RollParams = field(default_factory=RollParams)
    controller_config: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        CONTAINER_MASS_RANGE.check("container.mass_t", self.container_mass_kg)
        CONTROL_PERIOD_RANGE.check("sim.control_period_s", self.control_period_s)
        object.__setattr__(
            self, "controller_config", MappingProxyType(dict(self.controller_config))
        )

    @property
    def landing_point_m(self) -> np.ndarray:
        """Ship-fixed landing point ``(x, y, z above keel)``, shape (3,), m."""
        return np.array([self.x_m, self.y_m, self.surface_height_m])

    @property
    def container_moment_n_m(self) -> float:
        """Heeling moment of the container resting on the landing point (upright), N*m."""
        return -self.container_mass_kg * G_M_S2 * self.y_m

    def deck_height_m(self, heel_rad: float, sinkage_m: float = 0.0) -> float:
        """Landing surface height above the gantry's base level at a heel, m."""
        return float(
            self.ship.deck_elevation_m(
                self.landing_point_m,
                heel_rad,
                water_level_m=self.water_level_m,
                sinkage_m=sinkage_m,
            )
        )

    def static_landing_height_m(self) -> float:
        """Landing surface height once the container's weight is on board and roll has died out.

        The static heel under the container's moment (with the ship's own list) and the
        parallel sinkage under its weight; what the conventional method aims at.
        """
        heel = self.ship.static_heel_rad(self.container_moment_n_m)
        return self.deck_height_m(heel, self.ship.sinkage_m(self.container_mass_kg))


def mpc_from_task(
    task: LandingTask, *, solver_time_limit_s: float | None = None, prior: Any = None
) -> LandingMPC:
    """The `controller.LandingMPC` for a landing task (``solver_time_limit_s``: the QP
    solver's wall-time limit, `controller.LandingMPC`'s argument; `NO_TIME_LIMIT_S` bounds it
    by iterations alone, as `budget_backend` does; ``prior``: what earlier landings
    identified, `controller.LandingMPC`'s argument).

    The config is ``MPCConfig.from_dict(task.controller_config)`` (the scenario's
    ``[controller]`` table), completed from the task where the table is silent: ``dt_s`` is the
    control period, with ``horizon_steps`` keeping the default horizon in seconds (within
    ``horizon_steps``' allowed range) unless the table sets it; the hoist's speed limits (both
    directions) and acceleration limit are the task's. The landing point is the task's point,
    container mass and height, water level and roll parameters.

    Raises
    ------
    ConfigError
        On a bad ``[controller]`` table (naming it and the key: ``controller.weights.x``).
    """
    try:
        cfg = _mpc_config(task)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith("controller") else f"controller.{msg}") from exc
    point = LandingPoint(
        x_m=task.x_m,
        y_m=task.y_m,
        z_m=task.surface_height_m,
        mass_kg=task.container_mass_kg,
        water_level_m=task.water_level_m,
        container_height_m=task.container_height_m,
        roll_params=task.roll_params,
    )
    return LandingMPC(task.ship, point, cfg, prior=prior, solver_time_limit_s=solver_time_limit_s)


def _mpc_config(task: LandingTask) -> MPCConfig:
    """The MPC's config: the task's ``[controller]`` table completed from the task."""
    raw: dict[str, Any] = dict(task.controller_config)
    cfg = MPCConfig.from_dict(raw, table="controller")
    if "dt_s" not in raw:
        dt = float(task.control_period_s)
        n = cfg.horizon_steps
        if "horizon_steps" not in raw:  # keep the default horizon in seconds
            lo, hi = HORIZON_STEPS_RANGE
            n = min(hi, max(lo, int(round(MPCConfig().horizon_s / dt))))
        cfg = dataclasses.replace(cfg, dt_s=dt, horizon_steps=n)
    given = raw.get("hoist", {}) if isinstance(raw.get("hoist", {}), dict) else {}
    changes: dict[str, float] = {}
    if "max_lowering_speed_m_s" not in given:
        changes["max_lowering_speed_m_s"] = float(task.hoist.max_speed_m_s)
    if "max_hoisting_speed_m_s" not in given:
        changes["max_hoisting_speed_m_s"] = float(task.hoist.max_speed_m_s)
    if "max_acceleration_m_s2" not in given:
        changes["max_acceleration_m_s2"] = float(task.hoist.max_accel_m_s2)
    if changes:
        cfg = dataclasses.replace(cfg, hoist=dataclasses.replace(cfg.hoist, **changes))
    return cfg


#: A time limit no solve reaches (s): the iteration cap is the budget (`budget_backend`).
NO_TIME_LIMIT_S = 1.0e6


def budget_backend(controller: Any) -> Any:
    """A QP backend of the controller's kind on its QP, bounded by iterations, not wall time.

    The solve's budget is the iteration cap alone: OSQP's ``solver.osqp_max_iter``, DAQP's and
    the active-set backend's ``min(solver.daqp_iter_limit, deadline /
    solver.daqp_iteration_time_s)`` (the deadline
    turned into iterations by a model of the time one takes). What a run commands is then the
    same on a loaded machine as on an idle one; install it with
    ``controller.set_backend(budget_backend(controller))`` on a built controller
    (`sim.closed_loop.make_controller` builds its controller with the same limit,
    ``mpc_from_task(task, solver_time_limit_s=NO_TIME_LIMIT_S)``, unless ``[sim]
    solver_deadline = "wall_clock"``).
    """
    from controller.qp import make_backend

    return make_backend(controller.qp, controller.config, time_limit_s=NO_TIME_LIMIT_S)


def bound_by_iterations(controller: Any) -> None:
    """Install `budget_backend` on ``controller`` unless it runs another kind of backend (a
    fault injector, a timing proxy), which is kept."""
    from controller.qp_active_set import ActiveSetBackend
    from controller.qp_daqp import DAQPBackend
    from controller.qp_osqp import OSQPBackend

    if type(controller.backend) in (DAQPBackend, OSQPBackend, ActiveSetBackend):
        controller.set_backend(budget_backend(controller))
