"""Ship-motion observer: the deck at the landing point and the container, from the sensors.

A Kalman filter on the roll model linearised at the operating point (`controller.estimator`;
with ``estimator.wave_period_s`` set, the wave filter, which also models the swell's roll
moment). Its inputs are the checked readings of the laser gap, the hoist encoder and the
optional inclinometer and roll-rate sensor, the speed reference held over the sample and the
known heeling moment (the part of the container's weight already on the deck). Its outputs are
read through methods: the gap and its standard deviation, the deck's and the container's
speeds, the roll state the planner and the load transfer need. The filter's state layout stays
inside this module and `controller.estimator`.
"""

from __future__ import annotations

from controller.config import MPCConfig
from controller.estimator import ShipFilter, make_filter
from controller.measurement import SampleInterval
from controller.prediction import PredictionModel
from controller.status import outcome_flags

__all__ = ["MAX_PREDICT_STEPS", "ShipMotionObserver"]

#: Most samples the estimator predicts across when time stamps jump (longer gaps re-initialise).
MAX_PREDICT_STEPS = 50

# the filter's state (controller.estimator): heel deviation, roll rate, steady disturbance,
# container height, container speed, then (wave filter) the wave moment
_HEEL, _RATE, _STEADY, _HEIGHT, _SPEED, _WAVE = range(6)


class ShipMotionObserver:
    """The landing's estimator (see the module docstring).

    Parameters
    ----------
    config : MPCConfig
        Its ``estimator`` section.
    model : PredictionModel
        The approach model at the hanging static heel.
    deck_sinkage_m_n : float
        Parallel sinkage of the deck per newton resting on it (m/N).
    """

    def __init__(self, config: MPCConfig, model: PredictionModel, deck_sinkage_m_n: float) -> None:
        f = make_filter(model, config.estimator, deck_sinkage_m_n)
        #: The filter (`KalmanFilter` or `WaveKalmanFilter`, a `ShipFilter`), for diagnostics.
        self.filter: ShipFilter = f
        self._x = f.x
        #: The plan holds the wave filter's moment estimate over the horizon (in the
        #: disturbance).
        self._wave = config.estimator.wave_period_s > 0.0
        # the filter's own methods, bound once (the hot path reads them every step)
        self.gap_m = f.gap_m
        self.gap_std_m = f.gap_std_m
        self.deck_speed_m_s = f.deck_speed_m_s
        self.initialize = f.initialize
        self.prepare = f.prepare
        self.set_model = f.set_model
        self.reset = f.reset
        self.extrapolate = f.extrapolate

    @property
    def initialized(self) -> bool:
        """Whether there is an estimate (an encoder reading since `reset`)."""
        return self.filter.initialized

    @property
    def is_finite(self) -> bool:
        return self.filter.is_finite

    def steps(self, interval: SampleInterval) -> tuple[int, int]:
        """``(samples, sub-steps)`` to predict over ``interval`` (at most `MAX_PREDICT_STEPS`
        samples)."""
        if interval.nominal:
            return 1, 0
        steps, substeps = self.filter.split_interval(interval.dt_s)
        if steps > MAX_PREDICT_STEPS:
            return MAX_PREDICT_STEPS, 0
        return steps, substeps

    def update(
        self,
        *,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        substeps: int,
        gap_m: float,
        position_m: float,
        speed_m_s: float,
        heel_rad: float,
        heel_rate_rad_s: float,
        weight_on_deck_n: float,
    ) -> int:
        """Predict over the interval and apply the finite readings; the step's flags
        (outliers rejected, sensors reset)."""
        out = self.filter.filter_step(
            speed_ref_m_s,
            moment_n_m,
            steps,
            gap_m,
            position_m,
            speed_m_s,
            heel_rad,
            heel_rate_rad_s,
            weight_on_deck_n,
            substeps,
        )
        return outcome_flags(out) if out else 0

    def restart_from(self, other: ShipFilter) -> None:
        """Take another filter's estimate and covariance (the same kind and model)."""
        self._x[:] = other.x
        self.filter.P = other.P

    # ------------------------------------------------------------------ outputs
    def container_speed_m_s(self) -> float:
        """The container's estimated vertical speed (m/s, positive up)."""
        return float(self._x[_SPEED])

    def container_height_m(self) -> float:
        """The container bottom's estimated height above the gantry base (m)."""
        return float(self._x[_HEIGHT])

    def plan_state(self) -> tuple[float, float, float, float, float]:
        """What the plan starts from: heel deviation (rad), roll rate (rad/s), the disturbance
        the plan holds over its horizon (rad: the steady moment's static heel, plus the wave
        moment's with the wave filter), the container's height (m) and speed (m/s)."""
        x = self._x.tolist()
        disturbance = x[_STEADY] + x[_WAVE] if self._wave else x[_STEADY]
        return x[_HEEL], x[_RATE], disturbance, x[_HEIGHT], x[_SPEED]

    def roll_about_equilibrium(self) -> tuple[float, float]:
        """The heel's deviation from the present equilibrium (with the steady moment, rad) and
        the roll rate (rad/s)."""
        x = self._x
        return float(x[_HEEL] - x[_STEADY]), float(x[_RATE])
