"""Closed-loop simulator: plant, sensors, scenarios, baselines, metrics and the CLI."""

from ship_model.errors import ConfigError, GantryMpcError
from sim.baselines import (
    ReactiveBaseline,
    ReactiveBaselineConfig,
    StaticBaseline,
    StaticBaselineConfig,
)
from sim.closed_loop import CONTROLLERS, SimResult, make_controller, run
from sim.deck_scanner import (
    DeckGeometry,
    DeckScan,
    DeckScanner,
    DeckScannerConfig,
    deck_geometry,
    deck_scanner,
)
from sim.faults import (
    FaultConfig,
    FaultInjector,
    FaultyBackend,
    fault_config_from_dict,
    install_solver_faults,
    uninstall_solver_faults,
)
from sim.metrics import Metrics, TimeStats, compute_metrics, time_optimal_descent_s
from sim.plant import (
    PlantOutputs,
    PlantParams,
    PlantState,
    SimulationError,
    build_plant,
    initial_state,
    outputs,
    transition,
)
from sim.scenario import (
    ContainerConfig,
    GantryLoad,
    PlantConfig,
    RollConfig,
    Scenario,
    SimConfig,
    SwellConfig,
    list_scenarios,
    load_scenario,
    scenario_from_dict,
)
from sim.sensors import SensorConfig, Sensors
from sim.serialize import json_safe
from sim.task import HoistDrive, LandingTask, mpc_from_task

__all__ = [
    "CONTROLLERS",
    "ConfigError",
    "ContainerConfig",
    "DeckGeometry",
    "DeckScan",
    "DeckScanner",
    "DeckScannerConfig",
    "FaultConfig",
    "FaultInjector",
    "FaultyBackend",
    "GantryLoad",
    "GantryMpcError",
    "HoistDrive",
    "LandingTask",
    "Metrics",
    "PlantConfig",
    "PlantOutputs",
    "PlantParams",
    "PlantState",
    "ReactiveBaseline",
    "ReactiveBaselineConfig",
    "RollConfig",
    "Scenario",
    "SensorConfig",
    "Sensors",
    "SimConfig",
    "SimResult",
    "SimulationError",
    "StaticBaseline",
    "StaticBaselineConfig",
    "SwellConfig",
    "TimeStats",
    "build_plant",
    "compute_metrics",
    "deck_geometry",
    "deck_scanner",
    "fault_config_from_dict",
    "initial_state",
    "json_safe",
    "install_solver_faults",
    "list_scenarios",
    "load_scenario",
    "make_controller",
    "mpc_from_task",
    "outputs",
    "run",
    "scenario_from_dict",
    "time_optimal_descent_s",
    "transition",
    "uninstall_solver_faults",
]
