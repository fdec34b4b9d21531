"""Kalman filter for the roll, the steady disturbance and the hoist.

State ``x = [dphi, p, d, z, v]`` (rad, rad/s, rad, m, m/s): heel deviation from the operating
point's heel, roll rate, the unknown steady heeling moment as the static heel it causes
(random walk), the container bottom's height above the gantry base and its vertical speed.
Inputs ``[r, dM]``: the speed reference applied over the last sample and a known heeling
moment (N*m, e.g. the part of the container's weight already resting on the deck).

Measurements, each a scalar processed sequentially (their noises are independent):

* laser gap ``gap = z - (z_deck0 - s*W) - c*dphi`` (``deck = z - gap``; ``W`` the weight on the
  deck, ``s`` the parallel sinkage per newton),
* encoder position ``z`` and speed ``v``,
* inclinometer ``phi0 + dphi`` (optional).

Why time-varying and not steady-state: the set of measurements changes from sample to sample
(gap dropouts, a missing inclinometer, gated outliers, encoder faults) and the model is
re-linearised when the static heel changes; the time-varying covariance handles each case
exactly, widens the innovation gates during a dropout and is cheap for five states (a few
5x5 products per sample, numpy only). The filter is deterministic.

Outliers: a reading whose normalised innovation ``|nu|/sqrt(S)`` exceeds the gate is rejected
(the filter predicts through it). After ``max_rejected_steps`` consecutive rejections of the
same sensor the reading is accepted as a genuine change: the covariance of the states it sees
is reset to the initial one and the measurement is applied (flag ``ESTIMATOR_RESET``).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from controller.config import EstimatorParams
from controller.prediction import NE, PredictionModel

__all__ = ["KalmanFilter", "Sensor"]


class Sensor(IntEnum):
    """Scalar measurements of the filter."""

    GAP = 0
    POSITION = 1
    SPEED = 2
    HEEL = 3


class _FilterModel:
    """The filter's precomputed matrices for one linearisation."""

    def __init__(self, model: PredictionModel, p: EstimatorParams) -> None:
        self.model = model
        op = model.op
        A = np.asarray(op.roll.A, dtype=float)
        # continuous estimator matrix (as in build_prediction_model) for the process noise
        Ac = np.zeros((NE, NE))
        Ac[0, 1] = 1.0
        Ac[1, 0], Ac[1, 1], Ac[1, 2] = A[1, 0], A[1, 1], -A[1, 0]
        Ac[3, 4] = 1.0
        Ac[4, 4] = -1.0 / model.drive_lag_s
        G = np.zeros((NE, 3))
        G[1, 0] = 1.0
        G[2, 1] = 1.0
        G[4, 2] = 1.0
        Qc = np.diag(
            [
                p.roll_acceleration_noise_rad_s2**2,
                p.disturbance_walk_rad**2,
                p.hoist_acceleration_noise_m_s2**2,
            ]
        )
        self.Qd = _discrete_process_noise(Ac, G, Qc, model.dt_s)
        self.Ae = np.ascontiguousarray(model.Ae)
        self.AeT = np.ascontiguousarray(model.Ae.T)
        self.Be = np.ascontiguousarray(model.Be)
        c = op.deck_slope_m_rad
        h = np.zeros((4, NE))
        h[Sensor.GAP, 0] = -c
        h[Sensor.GAP, 3] = 1.0
        h[Sensor.POSITION, 3] = 1.0
        h[Sensor.SPEED, 4] = 1.0
        h[Sensor.HEEL, 0] = 1.0
        self.h = h
        self.r = np.array(
            [
                p.gap_noise_m**2,
                p.hoist_position_noise_m**2,
                p.hoist_speed_noise_m_s**2,
                p.heel_noise_rad**2,
            ]
        )
        self.offset = np.zeros(4)
        self.offset[Sensor.GAP] = -op.deck_height_m
        self.offset[Sensor.HEEL] = op.heel_rad
        self.P0 = np.diag(
            [
                p.initial_heel_std_rad**2,
                p.initial_roll_rate_std_rad_s**2,
                p.initial_disturbance_std_rad**2,
                p.hoist_position_noise_m**2,
                p.hoist_speed_noise_m_s**2,
            ]
        )


def _discrete_process_noise(Ae_c: NDArray, G: NDArray, Qc: NDArray, dt: float) -> NDArray:
    """``Qd = int_0^dt e^(A s) G Qc G' e^(A' s) ds`` by Van Loan's method."""
    n = Ae_c.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -Ae_c
    M[:n, n:] = G @ Qc @ G.T
    M[n:, n:] = Ae_c.T
    E = scipy.linalg.expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


class KalmanFilter:
    """Time-varying Kalman filter on the estimator model of a `PredictionModel`.

    Parameters
    ----------
    model : PredictionModel
        Supplies ``Ae``, ``Be`` (discrete, per ``dt_s``), the deck slope and height.
    params : EstimatorParams
        Noise model and gate.
    deck_sinkage_m_n : float
        Parallel sinkage of the deck per newton of weight resting on it (m/N).

    Attributes
    ----------
    x : ndarray, shape (5,)
        The estimate (read only outside the filter).
    P : ndarray, shape (5, 5)
        Its covariance.
    initialized : bool
    """

    def __init__(
        self, model: PredictionModel, params: EstimatorParams, deck_sinkage_m_n: float = 0.0
    ) -> None:
        self.params = params
        self.deck_sinkage_m_n = float(deck_sinkage_m_n)
        self.x = np.zeros(NE)
        self.P = np.zeros((NE, NE))
        self._xp = np.zeros(NE)
        self._tmp = np.zeros((NE, NE))
        self._rejected = np.zeros(4, dtype=np.int64)
        self._eye = np.eye(NE)
        self._ph = np.zeros(NE)
        self._k = np.zeros(NE)
        self._ikh = np.zeros((NE, NE))
        self._t1 = np.zeros((NE, NE))
        self.initialized = False
        self.model: PredictionModel = model
        self.set_model(model, rebase=False)

    # ------------------------------------------------------------------ model
    def prepare(self, model: PredictionModel) -> _FilterModel:
        """Precompute the filter's matrices for ``model`` (not hot path: matrix exponentials)."""
        return _FilterModel(model, self.params)

    def set_model(self, model: PredictionModel | _FilterModel, *, rebase: bool = True) -> None:
        """Switch to a new linearisation; cheap when given a `prepare`-d model.

        With ``rebase``, the estimate is carried over: the absolute heel is kept
        (``dphi += phi0_old - phi0_new``) and the disturbance keeps its moment
        (``d *= K_old/K_new``); the covariance is kept.
        """
        fm = model if isinstance(model, _FilterModel) else self.prepare(model)
        if rebase and self.initialized:
            old = self.model.op
            new = fm.model.op
            self.x[0] += old.heel_rad - new.heel_rad
            self.x[2] *= old.stiffness_n_m_rad / new.stiffness_n_m_rad
        self._fm = fm
        self.model = fm.model
        self.Qd, self.Ae, self.AeT, self.Be = fm.Qd, fm.Ae, fm.AeT, fm.Be
        self._h, self._r, self._offset, self._P0 = fm.h, fm.r, fm.offset, fm.P0

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> None:
        """Forget the estimate (the next `initialize` starts afresh)."""
        self.x[:] = 0.0
        self.P[:] = 0.0
        self._rejected[:] = 0
        self.initialized = False

    def initialize(self, position_m: float, speed_m_s: float) -> None:
        """Start from the encoder: ``z``, ``v`` measured; roll at the operating point, uncertain."""
        self.x[:] = 0.0
        self.x[3] = position_m
        self.x[4] = speed_m_s
        self.P[:] = self._P0
        self._rejected[:] = 0
        self.initialized = True

    # ------------------------------------------------------------------ filter
    def predict(self, speed_ref_m_s: float, moment_n_m: float = 0.0, steps: int = 1) -> None:
        """Propagate ``steps`` samples with the inputs held."""
        for _ in range(steps):
            np.matmul(self.Ae, self.x, out=self._xp)
            self._xp += self.Be[:, 0] * speed_ref_m_s
            self._xp += self.Be[:, 1] * moment_n_m
            self.x[:] = self._xp
            np.matmul(self.Ae, self.P, out=self._tmp)
            np.matmul(self._tmp, self.AeT, out=self.P)
            self.P += self.Qd
        self._symmetrize()

    def _symmetrize(self) -> None:
        np.add(self.P, self.P.T, out=self._tmp)
        np.multiply(self._tmp, 0.5, out=self.P)

    def predicted_measurement(self, sensor: Sensor, weight_on_deck_n: float = 0.0) -> float:
        """The filter's prediction of one measurement."""
        off = self._offset[sensor]
        if sensor == Sensor.GAP:
            off += self.deck_sinkage_m_n * weight_on_deck_n
        return float(self._h[sensor] @ self.x + off)

    def update(self, sensor: Sensor, value: float, weight_on_deck_n: float = 0.0) -> int:
        """Apply one scalar measurement with the innovation gate.

        Returns
        -------
        int
            0 accepted, 1 rejected as an outlier, 2 accepted after repeated rejections with the
            covariance reset (a genuine change).
        """
        h = self._h[sensor]
        r = self._r[sensor]
        nu = value - self.predicted_measurement(sensor, weight_on_deck_n)
        Ph = self._ph
        np.matmul(self.P, h, out=Ph)
        S = float(h @ Ph) + r
        gate = self.params.innovation_gate_sigma
        outcome = 0
        if nu * nu > gate * gate * S:
            self._rejected[sensor] += 1
            if self._rejected[sensor] < self.params.max_rejected_steps:
                return 1
            # persistent: accept as a genuine change, reset what this sensor sees
            seen = np.abs(h) > 0.0
            if sensor == Sensor.GAP:
                seen[:3] = True  # the deck is the roll (and the disturbance)
            idx = np.flatnonzero(seen)
            self.P[idx, :] = 0.0
            self.P[:, idx] = 0.0
            self.P[idx, idx] = self._P0[idx, idx]
            np.matmul(self.P, h, out=Ph)
            S = float(h @ Ph) + r
            outcome = 2
        self._rejected[sensor] = 0
        K = self._k
        np.divide(Ph, S, out=K)
        self.x += K * nu
        # Joseph form, in preallocated buffers: P = (I - K h) P (I - K h)' + r K K'
        IKH, T1 = self._ikh, self._t1
        np.outer(K, h, out=IKH)
        np.subtract(self._eye, IKH, out=IKH)
        np.matmul(IKH, self.P, out=T1)
        np.matmul(T1, IKH.T, out=self.P)
        np.outer(K, K, out=T1)
        T1 *= r
        self.P += T1
        self._symmetrize()
        return outcome

    # ------------------------------------------------------------------ outputs
    def gap_m(self, weight_on_deck_n: float = 0.0) -> float:
        """Estimated gap from the container's bottom to the deck (m)."""
        return self.predicted_measurement(Sensor.GAP, weight_on_deck_n)

    def deck_speed_m_s(self) -> float:
        """Estimated vertical speed of the deck at the landing point, ``c*p`` (m/s)."""
        return float(self.model.op.deck_slope_m_rad * self.x[1])

    def std(self) -> NDArray[np.float64]:
        """Standard deviations of the estimate, shape (5,)."""
        return np.sqrt(np.maximum(np.diag(self.P), 0.0))

    @property
    def is_finite(self) -> bool:
        """Whether the estimate and covariance are finite (checked before use)."""
        return bool(np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.P)))
