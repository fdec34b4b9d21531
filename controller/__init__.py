"""Runtime hoist-speed controller for landing a container on a rolling deck.

See controller/README.md for the formulation.
"""

from controller.config import (
    CostWeights,
    EstimatorParams,
    HoistLimits,
    IdentificationParams,
    LandingParams,
    MeasurementLimits,
    MPCConfig,
    SolverSettings,
)
from controller.estimator import KalmanFilter, Sensor
from controller.identification import ConsistencyAlarm, IdentifiedShip
from controller.interface import Command, HoistController, Measurement, Phase, Status, StepFlag
from controller.mpc import (
    LandingController,
    LandingModel,
    LandingMPC,
    LandingPoint,
    landing_model_from_ship,
)
from controller.prediction import (
    OperatingPoint,
    PredictionModel,
    RollLinearization,
    build_prediction_model,
    deck_slope_m_rad,
    oscillator_roll_model,
    zoh,
)
from controller.qp import (
    LandingQP,
    QPCost,
    QPLimits,
    QPResult,
    QPStatus,
    make_backend,
)
from controller.qp_active_set import ActiveSetBackend
from controller.qp_daqp import DAQPBackend
from controller.qp_osqp import OSQPBackend
from ship_model.errors import ConfigError, GantryMpcError, SolverError

__all__ = [
    "ActiveSetBackend",
    "ConsistencyAlarm",
    "IdentificationParams",
    "IdentifiedShip",
    "Command",
    "ConfigError",
    "CostWeights",
    "DAQPBackend",
    "EstimatorParams",
    "GantryMpcError",
    "HoistController",
    "HoistLimits",
    "KalmanFilter",
    "LandingController",
    "LandingMPC",
    "LandingModel",
    "LandingParams",
    "LandingPoint",
    "LandingQP",
    "MPCConfig",
    "Measurement",
    "MeasurementLimits",
    "OSQPBackend",
    "OperatingPoint",
    "Phase",
    "PredictionModel",
    "QPCost",
    "QPLimits",
    "QPResult",
    "QPStatus",
    "RollLinearization",
    "Sensor",
    "SolverError",
    "SolverSettings",
    "Status",
    "StepFlag",
    "build_prediction_model",
    "deck_slope_m_rad",
    "landing_model_from_ship",
    "make_backend",
    "oscillator_roll_model",
    "zoh",
]
