"""Kalman filter for the roll, the steady disturbance and the hoist.

State ``x = [dphi, p, d, z, v]`` (rad, rad/s, rad, m, m/s): heel deviation from the operating
point's heel, roll rate, the unknown steady heeling moment as the static heel it causes
(random walk), the container bottom's height above the gantry base and its vertical speed.
Inputs ``[r, dM]``: the speed reference applied over the last sample and a known heeling
moment (N*m, e.g. the part of the container's weight already resting on the deck).

Measurements, each a scalar processed sequentially in the order position, speed, gap, heel,
heel rate (their noises are independent):

* laser gap ``gap = z - (z_deck0 - s*W) - c*dphi`` (``deck = z - gap``; ``W`` the weight on the
  deck, ``s`` the parallel sinkage per newton),
* encoder position ``z`` and speed ``v``,
* inclinometer ``phi0 + dphi`` and roll-rate sensor ``p`` (both optional),
* the deck scanner (`update_scan`, optional): the heel and the deck's rise at the landing
  point fitted to one scan (`controller.deck_scan.fit_scan`; `controller.observer`), each a
  reading of ``dphi - L*p`` for a scan ``L`` old, with the fit's own variances; applied after
  `filter_step` on the time-varying path, gated as the others (their own rejection counts).
  ``L*p`` is the first-order term of the delayed row ``h e^(-A L)``: the next term,
  ``(w L)^2/2`` of the heel for the roll frequency ``w``, is under 1e-3 of it for ``L`` <=
  0.1 s and roll periods over 10 s.

Sensor latency: the laser, inclinometer and roll-rate readings are ``L`` old when they arrive
(``gap_latency_s``, ``heel_latency_s``, ``heel_rate_latency_s``). Each is compared with the
state then, ``y = h x(t - L) = h e^(-A L) x(t) - h e^(-A L) Gamma(L) u`` (the inputs ``u``
held over the last sample, as they are), so its row is ``h e^(-A L)`` plus an input term.
`gap_m` is the gap now (the undelayed row). The encoder is taken as current.

Two paths, the same filter
--------------------------
*Time-varying* (`predict`, `update`): the covariance is propagated and each measurement
updates it. It handles every case exactly: a changing set of measurements (gap dropouts, a
missing inclinometer, gated outliers, encoder faults), irregular time stamps (several
predictions), re-initialisation, a new linearisation; it widens the innovation gates during a
dropout.

*Steady state* (`filter_step`, the controller's hot path): with the same sensors every sample
the covariance converges to the solution of the filter DARE, and the sequential gains and
innovation variances converge with it. They are precomputed (`prepare`) for every sensor set
whose DARE exists (those with the gap or the inclinometer: without either the disturbance is
not observable). While the filter is at that steady state and the sample has exactly that
sensor set, one step is a handful of float operations with the precomputed gains; the
covariance stays at its steady value. Anything else (another sensor set, a rejected reading,
several predictions) runs the time-varying path from the steady covariance, and the filter
returns to the steady path once every covariance entry is within
``steady_state_tolerance * sqrt(P_ii P_jj)`` of the steady state of the current set. Both
paths give the same estimate to round-off where they overlap (tested).

Outliers: a reading whose normalised innovation ``|nu|/sqrt(S)`` exceeds the gate is rejected
(the filter predicts through it). After ``max_rejected_steps`` consecutive rejections of the
same sensor the reading is accepted as a genuine change: the covariance of the states it sees
is reset to the initial one and the measurement is applied (flag ``ESTIMATOR_RESET``).

The filter is deterministic.
"""

from __future__ import annotations

import logging
import math
from enum import IntEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from controller import linalg_cache
from controller.config import EstimatorParams
from controller.kernels import (
    all_finite,
    kalman_filter_step_scans,
    kalman_predict,
    kalman_scan_updates,
    kalman_update,
    scan_z_scores,
)
from controller.observer_kernels import (
    IO_CLOSING,
    IO_DECK_SLOPE,
    IO_FINITE,
    IO_GAP,
    IO_GAP_EXTRA,
    IO_GAP_PREDICTED,
    IO_GATE2,
    IO_HEEL,
    IO_HEEL_RATE,
    IO_MASK,
    IO_MAX_REJECTED,
    IO_MOMENT,
    IO_OUTCOME,
    IO_POSITION,
    IO_SIZE,
    IO_SPEED,
    IO_SPEED_REF,
    IO_STEADY,
    IO_STEPS,
    filter_sample,
    model_stack,
    steady_stack,
)
from controller.prediction import NE, PredictionModel, build_prediction_model, zoh

__all__ = [
    "MAX_SUBSTEPS",
    "NW",
    "ORDER",
    "KalmanFilter",
    "Sensor",
    "ShipFilter",
    "WaveKalmanFilter",
    "make_filter",
    "wave_filter_matrices",
]

#: Most sub-steps per sample of the time-stamp-aware prediction.
MAX_SUBSTEPS = 1000

logger = logging.getLogger(__name__)


class Sensor(IntEnum):
    """Scalar measurements of the filter."""

    GAP = 0
    POSITION = 1
    SPEED = 2
    HEEL = 3
    HEEL_RATE = 4


#: Processing order of the measurements within one sample.
ORDER: tuple[Sensor, ...] = (
    Sensor.POSITION,
    Sensor.SPEED,
    Sensor.GAP,
    Sensor.HEEL,
    Sensor.HEEL_RATE,
)
_NS = len(Sensor)
_S_GAP, _S_POS, _S_SPD, _S_HEEL, _S_RATE = (int(s) for s in Sensor)
_BIT = [1 << int(s) for s in Sensor]  # sensor set as a bitmask (bit = Sensor value)
_POS, _SPD, _GAP, _HEEL, _RATE = (_BIT[int(s)] for s in Sensor)
#: Sensor sets that get a precomputed steady state (encoder plus gap and/or inclinometer).
_STEADY_SETS = tuple(
    _POS | _SPD | extra
    for extra in (
        _GAP,
        _GAP | _HEEL,
        _GAP | _RATE,
        _GAP | _HEEL | _RATE,
        _HEEL,
        _HEEL | _RATE,
    )
)


class _Steady:
    """Precomputed steady state of one sensor set: posterior covariance, gains, gates."""

    __slots__ = ("P", "gains", "mask", "tol")

    def __init__(self, mask: int, P: NDArray, gains: tuple, tol: NDArray) -> None:  # noqa: N803
        self.mask = mask
        #: posterior covariance, shape (5, 5), symmetric
        self.P = P
        #: per sensor (index = Sensor): (k0..k4, gate threshold on nu^2) or None
        self.gains = gains
        #: convergence tolerance per covariance entry, shape (5, 5)
        self.tol = tol


def _seen_states(h_now: NDArray, gap_seen: tuple[int, ...]) -> NDArray[np.bool_]:
    """Per sensor (rows, index = Sensor), the states whose covariance a genuine change of its
    reading resets: those its undelayed row sees, and for the gap ``gap_seen`` (the deck is
    the roll and the disturbances)."""
    seen = np.abs(h_now) > 0.0
    seen[Sensor.GAP, list(gap_seen)] = True
    return np.ascontiguousarray(seen)


def _estimator_continuous(
    model: PredictionModel, p: EstimatorParams
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Continuous ``(Ac, Bc, G, Qc)`` of the estimator model ``[dphi, p, d, z, v]`` (as in
    `build_prediction_model`), inputs ``[r, dM]``, process noises on the roll acceleration, the
    disturbance and the hoist acceleration."""
    A = np.asarray(model.op.roll.A, dtype=float)
    Ac = np.zeros((NE, NE))
    Ac[0, 1] = 1.0
    Ac[1, 0], Ac[1, 1], Ac[1, 2] = A[1, 0], A[1, 1], -A[1, 0]
    Ac[3, 4] = 1.0
    Ac[4, 4] = -1.0 / model.drive_lag_s
    Bc = np.zeros((NE, 2))
    Bc[4, 0] = 1.0 / model.drive_lag_s
    Bc[1, 1] = float(np.asarray(model.op.roll.B, dtype=float)[1, 0])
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
    return Ac, Bc, G, Qc


def _measurement_model(
    Ac: NDArray, Bc: NDArray, model: PredictionModel, p: EstimatorParams
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """``(h_now, h, hu, r, offset)``: each sensor's row now and as it arrives (with its latency,
    `_delayed_row`), the delayed rows' input coefficients ``[r, dM]``, the noise variances and
    the offsets. For any state vector that starts with ``[dphi, p, d, z, v]``."""
    op = model.op
    c = float(op.deck_slope_m_rad)
    h = np.zeros((_NS, Ac.shape[0]))
    h[Sensor.GAP, 0] = -c
    h[Sensor.GAP, 3] = 1.0
    h[Sensor.POSITION, 3] = 1.0
    h[Sensor.SPEED, 4] = 1.0
    h[Sensor.HEEL, 0] = 1.0
    h[Sensor.HEEL_RATE, 1] = 1.0
    h_now = h.copy()
    hu = np.zeros((_NS, 2))
    for s, lat in (
        (Sensor.GAP, p.gap_latency_s),
        (Sensor.HEEL, p.heel_latency_s),
        (Sensor.HEEL_RATE, p.heel_rate_latency_s),
    ):
        if lat > 0.0:
            h[s], hu[s] = _delayed_row(Ac, Bc, h_now[s], lat)
    r = np.array(
        [
            p.gap_noise_m**2,
            p.hoist_position_noise_m**2,
            p.hoist_speed_noise_m_s**2,
            p.heel_noise_rad**2,
            p.heel_rate_noise_rad_s**2,
        ]
    )
    offset = np.zeros(_NS)
    offset[Sensor.GAP] = -op.deck_height_m
    offset[Sensor.HEEL] = op.heel_rad
    return h_now, h, hu, r, offset


def _initial_variances(p: EstimatorParams) -> list[float]:
    """Initial variances of ``[dphi, p, d, z, v]``."""
    return [
        p.initial_heel_std_rad**2,
        p.initial_roll_rate_std_rad_s**2,
        p.initial_disturbance_std_rad**2,
        p.hoist_position_noise_m**2,
        p.hoist_speed_noise_m_s**2,
    ]


def _n_substeps(dt_s: float, p: EstimatorParams) -> int:
    return min(max(int(round(dt_s / p.timestamp_resolution_s)), 1), MAX_SUBSTEPS)


def _composed_substeps(
    A1: NDArray, B1: NDArray, Q1: NDArray, n_sub: int
) -> list[tuple[NDArray, NDArray, NDArray]]:
    """The model over ``j`` sub-steps, ``j = 1..n_sub - 1``, by composing the one-sub-step
    model (exact for held inputs): ``Qd((j+1) d) = Ae(d) Qd(j d) Ae(d)' + Qd(d)``."""
    out = []
    A, B, Q = A1.copy(), B1.copy(), Q1.copy()
    for _ in range(1, n_sub):
        out.append((A, B, 0.5 * (Q + Q.T)))
        A, B, Q = A1 @ A, A1 @ B + B1, A1 @ Q @ A1.T + Q1
    return out


class _FilterModel:
    """The filter's precomputed matrices for one linearisation."""

    def __init__(self, model: PredictionModel, p: EstimatorParams) -> None:
        self.model = model
        op = model.op
        Ac, Bc, G, Qc = _estimator_continuous(model, p)
        self.Qd = _discrete_process_noise(Ac, G, Qc, model.dt_s)
        # writable copies: the kernels take (mutable) C arrays
        self.Ae = np.array(model.Ae, dtype=float, order="C")
        self.AeT = np.ascontiguousarray(model.Ae.T)
        self.Be = np.array(model.Be, dtype=float, order="C")
        self.c = float(op.deck_slope_m_rad)
        #: h_now: the undelayed rows (what the states mean now: gap_m, the reset of what a
        #: sensor sees); h, hu: the rows of the delayed readings and their input coefficients
        self.h_now, self.h, self.hu, self.r, self.offset = _measurement_model(Ac, Bc, model, p)
        h = self.h
        self.P0 = np.diag(_initial_variances(p))
        self.p0_diag = np.ascontiguousarray(np.diag(self.P0))
        # the kernels' arrays (controller.kernels): the delayed rows, their input terms
        self.H = np.ascontiguousarray(h)
        self.HU = np.ascontiguousarray(self.hu)
        self.seen = _seen_states(self.h_now, (0, 1, 2))
        #: the model as `filter_sample` takes it (`controller.observer_kernels.model_stack`)
        self.stack = model_stack(
            self.Ae, self.Be, self.Qd, self.H, self.HU, self.offset, self.r, self.p0_diag
        )
        self.r_list = tuple(float(v) for v in self.r)
        # the hot path's scalars (structure of Ae, Be: prediction.AE_MASK, BE_MASK)
        self.coef = _coef(self.Ae, self.Be)
        self.gap_offset = float(self.offset[Sensor.GAP])
        self.heel0 = float(op.heel_rad)
        # the delayed rows as plain floats: (h0..h4, h_r, h_M) for gap, heel, heel rate
        self.hg = (*(float(v) for v in h[Sensor.GAP]), *(float(v) for v in self.hu[Sensor.GAP]))
        self.hh = (*(float(v) for v in h[Sensor.HEEL]), *(float(v) for v in self.hu[Sensor.HEEL]))
        self.hr = (
            *(float(v) for v in h[Sensor.HEEL_RATE]),
            *(float(v) for v in self.hu[Sensor.HEEL_RATE]),
        )
        #: the row (tuple) of each sensor, None for the encoder's unit rows
        self.rows: list[tuple[float, ...] | None] = [None] * _NS
        self.rows[_S_GAP], self.rows[_S_HEEL], self.rows[_S_RATE] = self.hg, self.hh, self.hr
        self._substeps(model, p, Ac, G, Qc)
        gate2 = p.innovation_gate_sigma**2
        self.steady: dict[int, _Steady] = {}
        tol = p.steady_state_tolerance
        if tol > 0.0:
            for mask in _STEADY_SETS:
                st = self._steady_state(mask, gate2, tol)
                if st is not None:
                    self.steady[mask] = st
        #: the steady states as `filter_sample` takes them
        self.steady_P, self.steady_known = steady_stack(
            NE, {mask: (st.P, st.tol) for mask, st in self.steady.items()}
        )

    def _substeps(
        self, model: PredictionModel, p: EstimatorParams, Ac: NDArray, G: NDArray, Qc: NDArray
    ) -> None:
        """The transition over ``j`` sub-steps of ``dt_s / n_sub``, ``j = 0..n_sub - 1``.

        ``Ae(j d)`` and ``Be(j d)`` by composing the one-sub-step model (exact for held inputs),
        ``Qd((j+1) d) = Ae(d) Qd(j d) Ae(d)' + Qd(d)``: the prediction over a whole number of
        sub-steps is the one a filter discretised at that interval makes.
        """
        n_sub = _n_substeps(model.dt_s, p)
        self.n_sub = n_sub
        self.sub_dt_s = model.dt_s / n_sub
        self.sub: list[tuple[NDArray, NDArray, NDArray] | None] = [None]
        if n_sub == 1:
            return
        m1 = build_prediction_model(model.op, self.sub_dt_s, model.drive_lag_s)
        Q1 = _discrete_process_noise(Ac, G, Qc, self.sub_dt_s)
        for A, B, Q in _composed_substeps(np.asarray(m1.Ae), np.asarray(m1.Be), Q1, n_sub):
            self.sub.append(tuple(np.ascontiguousarray(a) for a in (A, B, Q)))  # type: ignore[arg-type]

    def _steady_state(self, mask: int, gate2: float, tol: float) -> _Steady | None:
        sensors = [s for s in ORDER if mask & _BIT[int(s)]]
        H = self.h[sensors]
        R = np.diag(self.r[sensors])
        try:
            P = linalg_cache.solve_discrete_are(self.AeT, H.T, self.Qd, R)
        except (np.linalg.LinAlgError, ValueError) as exc:  # pragma: no cover - not detectable
            logger.debug("no steady-state filter for sensor set %#x: %s", mask, exc)
            return None
        P = 0.5 * (P + P.T)
        gains: list[tuple[float, ...] | None] = [None] * _NS
        eye = np.eye(NE)
        for s in sensors:
            h, r = self.h[s], self.r[s]
            ph = P @ h
            S = float(h @ ph) + r
            K = ph / S
            ikh = eye - np.outer(K, h)
            P = ikh @ P @ ikh.T + r * np.outer(K, K)
            gains[int(s)] = (*(float(k) for k in K), gate2 * S)
        P = np.ascontiguousarray(0.5 * (P + P.T))
        d = np.sqrt(np.maximum(np.diag(P), 0.0))
        return _Steady(mask, P, tuple(gains), np.ascontiguousarray(tol * np.outer(d, d)))


def _delayed_row(Ac: NDArray, Bc: NDArray, h: NDArray, latency_s: float) -> tuple[NDArray, NDArray]:
    """``(h e^(-A L), -h e^(-A L) Gamma(L))``: a reading of ``h x`` taken ``L`` ago, in terms of
    the state now and the inputs held over ``L`` (``x(t) = e^(A L) x(t - L) + Gamma(L) u``)."""
    n, m = Bc.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ac
    M[:n, n:] = Bc
    E = linalg_cache.expm(M * latency_s)
    back = np.linalg.inv(E[:n, :n])
    row = h @ back
    return row, -(row @ E[:n, n:])


def _coef(Ae: NDArray, Be: NDArray) -> tuple[float, ...]:
    """The hot path's scalars of ``Ae``, ``Be`` (their structure: prediction.AE_MASK, BE_MASK)."""
    return (
        float(Ae[0, 0]),
        float(Ae[0, 1]),
        float(Ae[0, 2]),
        float(Ae[1, 0]),
        float(Ae[1, 1]),
        float(Ae[1, 2]),
        float(Ae[2, 2]),
        float(Ae[3, 3]),
        float(Ae[3, 4]),
        float(Ae[4, 4]),
        float(Be[3, 0]),
        float(Be[4, 0]),
        float(Be[0, 1]),
        float(Be[1, 1]),
    )


def _discrete_process_noise(Ae_c: NDArray, G: NDArray, Qc: NDArray, dt: float) -> NDArray:
    """``Qd = int_0^dt e^(A s) G Qc G' e^(A' s) ds`` by Van Loan's method."""
    n = Ae_c.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -Ae_c
    M[:n, n:] = G @ Qc @ G.T
    M[n:, n:] = Ae_c.T
    E = linalg_cache.expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


#: `KalmanFilter.filter_step` result bits: sensor ``s`` rejected -> bit ``2*s``, accepted after
#: repeated rejections with its covariance reset -> bit ``2*s + 1``.
REJECTED_BIT = tuple(1 << (2 * int(s)) for s in Sensor)
RESET_BIT = tuple(1 << (2 * int(s) + 1) for s in Sensor)
_NAN = math.nan
_isnan = math.isnan


class _SensorGate:
    """The innovation gate of each sensor, and its reset after repeated rejections (both
    filters hold one)."""

    __slots__ = ("gate2", "max_rejected", "rejected")

    def __init__(self, params: EstimatorParams) -> None:
        #: the gate on ``nu^2 / S``
        self.gate2 = params.innovation_gate_sigma**2
        self.max_rejected = params.max_rejected_steps
        #: consecutive rejections per sensor (index: Sensor; an array: the kernels count too)
        self.rejected = np.zeros(_NS, dtype=np.int64)

    def reset(self) -> None:
        self.rejected[:] = 0

    def judge(self, sensor: int, nu: float, S: float) -> int:
        """0: accept the innovation ``nu`` (variance ``S``); 1: reject it as an outlier; 2: accept
        it as a genuine change after ``max_rejected_steps`` rejections in a row (the caller then
        resets the covariance of what the sensor sees)."""
        if nu * nu > self.gate2 * S:
            self.rejected[sensor] += 1
            if self.rejected[sensor] < self.max_rejected:
                return 1
            self.rejected[sensor] = 0
            return 2
        self.rejected[sensor] = 0
        return 0


def _rebase(x: NDArray[np.float64], old: Any, new: Any, moment_states: tuple[int, ...]) -> None:
    """Carry an estimate to a new operating point (`KalmanFilter.set_model`): the absolute heel
    is kept (``dphi += phi0_old - phi0_new``) and each moment state keeps its moment (``*=
    K_old/K_new``)."""
    x[0] += old.heel_rad - new.heel_rad
    k = old.stiffness_n_m_rad / new.stiffness_n_m_rad
    for i in moment_states:
        x[i] *= k


def _mask(gap: float, position: float, speed: float, heel: float, rate: float) -> int:
    """The sensor set (bit ``1 << Sensor``) of the finite readings."""
    mask = 0
    if not _isnan(position):
        mask |= _POS
    if not _isnan(speed):
        mask |= _SPD
    if not _isnan(gap):
        mask |= _GAP
    if not _isnan(heel):
        mask |= _HEEL
    if not _isnan(rate):
        mask |= _RATE
    return mask


def _split_interval(fm: Any, interval_s: float) -> tuple[int, int]:
    """``(steps, substeps)`` of an interval for a prepared model (`KalmanFilter.split_interval`)."""
    n = int(round(interval_s / fm.sub_dt_s)) if interval_s > 0.0 else 0
    return divmod(n, fm.n_sub)


def _gap_now(fm: Any, x: NDArray[np.float64], sinkage_m_n: float, weight_n: float) -> float:
    """The gap the estimate ``x`` gives now (the undelayed row), m."""
    return float(x[3] - fm.c * x[0] + fm.gap_offset + sinkage_m_n * weight_n)


def _reset_seen_covariance(f: Any, fm: Any, sensor: int) -> None:
    """The covariance of the states ``sensor`` sees back to the initial one, uncorrelated (the
    reset after ``max_rejected_steps`` rejections, `kalman_update`), through ``f.P``."""
    P = f.P
    for i in np.flatnonzero(fm.seen[sensor]):
        P[i, :] = 0.0
        P[:, i] = 0.0
        P[i, i] = fm.p0_diag[i]
    f.P = P


def _new_io(params: EstimatorParams) -> NDArray[np.float64]:
    """A filter's `filter_sample` array, its constant inputs set (the deck slope by
    `_set_io_model`)."""
    io = np.zeros(IO_SIZE)
    io[IO_GATE2] = params.innovation_gate_sigma**2
    io[IO_MAX_REJECTED] = params.max_rejected_steps
    return io


def _set_io_model(io: NDArray[np.float64], fm: Any) -> None:
    """The model's inputs of the `filter_sample` array ``io`` (the deck slope)."""
    io[IO_DECK_SLOPE] = fm.c


def _kernel_update(
    x: NDArray, P: NDArray, fm: Any, gate: _SensorGate, s: int, nu: float, r: float
) -> int:
    """Both filters' gated scalar update of sensor ``s`` with innovation ``nu`` and variance
    ``r``: one `kalman_update` on the filter's model ``fm`` and gate, ``x`` and ``P`` in place."""
    return kalman_update(
        x,
        P,
        fm.H[s],
        nu,
        r,
        gate.gate2,
        gate.rejected,
        s,
        gate.max_rejected,
        fm.seen[s],
        fm.p0_diag,
    )


class KalmanFilter:
    """Kalman filter on the estimator model of a `PredictionModel` (see the module docstring).

    The time-varying path runs as compiled kernels on the estimate and the (5, 5) covariance
    (`controller.observer_kernels.filter_sample`: one call a sample); the steady path as plain
    float arithmetic with the precomputed gains.

    Parameters
    ----------
    model : PredictionModel
        Supplies ``Ae``, ``Be`` (discrete, per ``dt_s``), the deck slope and height.
    params : EstimatorParams
        Noise model, gate, steady-state tolerance.
    deck_sinkage_m_n : float
        Parallel sinkage of the deck per newton of weight resting on it (m/N).

    Attributes
    ----------
    x : ndarray, shape (5,)
        The estimate (read only outside the filter).
    initialized : bool
    """

    def __init__(
        self, model: PredictionModel, params: EstimatorParams, deck_sinkage_m_n: float = 0.0
    ) -> None:
        self.params = params
        self.deck_sinkage_m_n = float(deck_sinkage_m_n)
        self.x = np.zeros(NE)
        self._P = np.zeros((NE, NE))
        #: this sample's readings, indexed by Sensor (nan: absent), for the kernel
        self._readings = np.zeros(_NS)
        #: `filter_step`'s inputs and, after it, its outputs for the observer stage (the
        #: gap's prediction, the closing speed, the sensor set, finiteness:
        #: `controller.observer_kernels.IO_GAP_PREDICTED` ...)
        self.io = _new_io(params)
        #: the scan readings' row (dphi, p; the other states' coefficients stay 0)
        self._scan_h = np.zeros(NE)
        #: the inputs [r, dM] held since the last prediction (the delayed readings' input term)
        self._u = (0.0, 0.0)
        self._gate = _SensorGate(params)
        self._scan_gate = _SensorGate(params)
        self.initialized = False
        self._steady: _Steady | None = None
        self.model: PredictionModel = model
        self.set_model(model, rebase=False)

    # ------------------------------------------------------------------ state
    @property
    def P(self) -> NDArray[np.float64]:  # noqa: N802 - textbook name
        """The covariance, shape (5, 5) (a new array)."""
        return self._P.copy()

    @P.setter
    def P(self, value: NDArray[np.float64]) -> None:  # noqa: N802 - textbook name
        # the upper triangle, mirrored
        P = np.triu(np.array(value, dtype=float).reshape(NE, NE))
        self._P = np.ascontiguousarray(P + np.triu(P, 1).T)
        self._steady = None

    @property
    def steady(self) -> bool:
        """Whether the next nominal sample takes the steady-state path."""
        return self._steady is not None

    # ------------------------------------------------------------------ model
    def prepare(self, model: PredictionModel) -> _FilterModel:
        """Precompute the filter's matrices for ``model`` (not hot path: expm, DAREs)."""
        return _FilterModel(model, self.params)

    def set_model(self, model: PredictionModel | _FilterModel, *, rebase: bool = True) -> None:
        """Switch to a new linearisation; cheap when given a `prepare`-d model.

        With ``rebase``, the estimate is carried over: the absolute heel is kept
        (``dphi += phi0_old - phi0_new``) and the disturbance keeps its moment
        (``d *= K_old/K_new``); the covariance is kept (the filter leaves its steady state).
        """
        fm = model if isinstance(model, _FilterModel) else self.prepare(model)
        if rebase and self.initialized:
            _rebase(self.x, self.model.op, fm.model.op, (2,))
        self._fm = fm
        self.model = fm.model
        self.Qd, self.Ae, self.AeT, self.Be = fm.Qd, fm.Ae, fm.AeT, fm.Be
        self._h, self._r, self._offset, self._P0 = fm.h, fm.r, fm.offset, fm.P0
        _set_io_model(self.io, fm)
        self._steady = None

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> None:
        """Forget the estimate (the next `initialize` starts afresh)."""
        self.x[:] = 0.0
        self._P[:] = 0.0
        self._gate.reset()
        self._scan_gate.reset()
        self.initialized = False
        self._steady = None

    def initialize(self, position_m: float, speed_m_s: float) -> None:
        """Start from the encoder: ``z``, ``v`` measured; roll at the operating point, uncertain."""
        self.x[:] = 0.0
        self.x[3] = position_m
        self.x[4] = speed_m_s
        self._P[:] = self._fm.P0
        self._gate.reset()
        self._scan_gate.reset()
        self.initialized = True
        self._steady = None

    # ------------------------------------------------------------------ the hot path
    def filter_step(
        self,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        gap_m: float,
        position_m: float,
        speed_m_s: float,
        heel_rad: float = _NAN,
        heel_rate_rad_s: float = _NAN,
        weight_on_deck_n: float = 0.0,
        substeps: int = 0,
    ) -> int:
        """Predict ``steps`` samples and ``substeps`` sub-steps (`split_interval`), then apply
        the finite readings (``nan`` = absent).

        The steady-state path when possible, else the time-varying one (module docstring).

        Returns
        -------
        int
            Bitmask: `REJECTED_BIT` [sensor] for a reading rejected by the gate,
            `RESET_BIT` [sensor] for one accepted after repeated rejections.

        After it, `io` holds the sample's outputs (`controller.observer_kernels.IO_OUTCOME`
        .. `IO_FINITE`: the gap's prediction after the update, the closing speed, the sensor
        set, finiteness).
        """
        st = self._steady
        if st is not None and steps == 1 and substeps == 0:
            mask = _mask(gap_m, position_m, speed_m_s, heel_rad, heel_rate_rad_s)
            if st.mask == mask and self._steady_step(
                st,
                speed_ref_m_s,
                moment_n_m,
                gap_m,
                position_m,
                speed_m_s,
                heel_rad,
                heel_rate_rad_s,
                weight_on_deck_n,
            ):
                self._steady_outputs(mask, weight_on_deck_n)
                return 0
            # a reading failed its gate: redo this sample on the time-varying path, from the
            # steady covariance (which the filter holds), which rejects the same reading
        self._steady = None
        fm = self._fm
        if 0 < substeps < fm.n_sub:
            self.predict(speed_ref_m_s, moment_n_m, 0, substeps)
        self._u = (speed_ref_m_s, moment_n_m)
        # the inputs into `io`, then one `filter_sample` on the model's stack (both filters
        # write them so, in their own `filter_step`: a helper's call costs 0.4 µs a sample)
        io = self.io
        io[IO_SPEED_REF] = speed_ref_m_s
        io[IO_MOMENT] = moment_n_m
        io[IO_STEPS] = steps
        io[IO_GAP] = gap_m
        io[IO_POSITION] = position_m
        io[IO_SPEED] = speed_m_s
        io[IO_HEEL] = heel_rad
        io[IO_HEEL_RATE] = heel_rate_rad_s
        io[IO_GAP_EXTRA] = self.deck_sinkage_m_n * weight_on_deck_n
        out = filter_sample(
            self.x, self._P, fm.stack, fm.seen, self._gate.rejected, fm.steady_P,
            fm.steady_known, io,
        )  # fmt: skip
        if out == 0 and io.item(IO_STEADY):  # (the covariance is the steady one already)
            self._steady = fm.steady[int(io.item(IO_MASK))]
        return out

    def _steady_outputs(self, mask: int, weight_on_deck_n: float) -> None:
        """`io`'s outputs after a steady-path sample (as `filter_sample` writes them)."""
        io, x = self.io, self.x
        io[IO_OUTCOME] = 0
        io[IO_GAP_PREDICTED] = self._predicted(_S_GAP, weight_on_deck_n, x.tolist())
        io[IO_CLOSING] = self._fm.c * float(x[1]) - float(x[4])
        io[IO_MASK] = mask
        io[IO_FINITE] = 1.0 if all_finite(x, self._P) else 0.0
        io[IO_STEADY] = 1.0

    def filter_step_scans(
        self,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        gap_m: float,
        position_m: float,
        speed_m_s: float,
        heel_rad: float,
        heel_rate_rad_s: float,
        weight_on_deck_n: float,
        substeps: int,
        scans: tuple[Any, ...],
    ) -> int:
        """`filter_step`, then `update_scans` of ``scans``: `filter_step`'s bits (the scans'
        outcomes are not reported; the laser-drift monitor's reference takes them so).

        One compiled call (`kalman_filter_step_scans`) for a scan's two readings when the
        sample takes the time-varying path and cannot return to a steady state (off it, and
        neither a gap nor an inclinometer reading: every steady sensor set has one), the
        laser-free reference's usual sample; else the two calls."""
        one_call = self._steady is None and _isnan(gap_m) and _isnan(heel_rad)
        return _filter_step_scans(
            self,
            one_call,
            _SCAN_SEEN,
            (gap_m, position_m, speed_m_s, heel_rad, heel_rate_rad_s),
            speed_ref_m_s,
            moment_n_m,
            steps,
            substeps,
            weight_on_deck_n,
            scans,
        )

    def _steady_step(
        self,
        st: _Steady,
        r: float,
        moment: float,
        gap: float,
        z: float,
        v: float,
        heel: float,
        rate: float,
        weight: float,
    ) -> bool:
        """One sample with the steady gains; False (nothing changed) if a gate fails."""
        fm = self._fm
        a00, a01, a02, a10, a11, a12, a22, a33, a34, a44, b3, b4, m0, m1 = fm.coef
        x0, x1, x2, x3, x4 = self.x.tolist()
        p0 = a00 * x0 + a01 * x1 + a02 * x2 + m0 * moment
        p1 = a10 * x0 + a11 * x1 + a12 * x2 + m1 * moment
        p2 = a22 * x2
        p3 = a33 * x3 + a34 * x4 + b3 * r
        p4 = a44 * x4 + b4 * r
        g = st.gains
        mask = st.mask
        # position
        k = g[1]
        nu = z - p3
        if nu * nu > k[5]:
            return False
        p0 += k[0] * nu
        p1 += k[1] * nu
        p2 += k[2] * nu
        p3 += k[3] * nu
        p4 += k[4] * nu
        # speed
        k = g[2]
        nu = v - p4
        if nu * nu > k[5]:
            return False
        p0 += k[0] * nu
        p1 += k[1] * nu
        p2 += k[2] * nu
        p3 += k[3] * nu
        p4 += k[4] * nu
        self._u = (r, moment)
        if mask & _GAP:
            k = g[0]
            h = fm.hg
            nu = gap - (
                h[0] * p0
                + h[1] * p1
                + h[2] * p2
                + h[3] * p3
                + h[4] * p4
                + h[5] * r
                + h[6] * moment
                + fm.gap_offset
                + self.deck_sinkage_m_n * weight
            )
            if nu * nu > k[5]:
                return False
            p0 += k[0] * nu
            p1 += k[1] * nu
            p2 += k[2] * nu
            p3 += k[3] * nu
            p4 += k[4] * nu
        if mask & _HEEL:
            k = g[3]
            h = fm.hh
            nu = heel - (
                h[0] * p0
                + h[1] * p1
                + h[2] * p2
                + h[3] * p3
                + h[4] * p4
                + h[5] * r
                + h[6] * moment
                + fm.heel0
            )
            if nu * nu > k[5]:
                return False
            p0 += k[0] * nu
            p1 += k[1] * nu
            p2 += k[2] * nu
            p3 += k[3] * nu
            p4 += k[4] * nu
        if mask & _RATE:
            k = g[4]
            h = fm.hr
            nu = rate - (
                h[0] * p0 + h[1] * p1 + h[2] * p2 + h[3] * p3 + h[4] * p4 + h[5] * r + h[6] * moment
            )
            if nu * nu > k[5]:
                return False
            p0 += k[0] * nu
            p1 += k[1] * nu
            p2 += k[2] * nu
            p3 += k[3] * nu
            p4 += k[4] * nu
        x = self.x
        x[0] = p0
        x[1] = p1
        x[2] = p2
        x[3] = p3
        x[4] = p4
        return True

    def reset_covariance(self, sensor: Sensor | int) -> None:
        """Reset the covariance of the states ``sensor`` sees to the initial one, uncorrelated,
        as after ``max_rejected_steps`` rejections of it: the filter then follows the sensor
        (`controller.monitors.GapTrustMonitor`)."""
        _reset_seen_covariance(self, self._fm, int(sensor))

    def extrapolate(self, speed_ref_m_s: float, moment_n_m: float = 0.0, steps: int = 1) -> None:
        """Propagate the estimate only (no covariance, no measurement): the roll after release.

        Nothing measures the deck once the container rests on it; the controller then uses
        the rope force and this keeps the roll estimate moving. Leaves the steady path.
        """
        self._steady = None
        a00, a01, a02, a10, a11, a12, a22, a33, a34, a44, b3, b4, m0, m1 = self._fm.coef
        x0, x1, x2, x3, x4 = self.x.tolist()
        for _ in range(steps):
            x0, x1, x2, x3, x4 = (
                a00 * x0 + a01 * x1 + a02 * x2 + m0 * moment_n_m,
                a10 * x0 + a11 * x1 + a12 * x2 + m1 * moment_n_m,
                a22 * x2,
                a33 * x3 + a34 * x4 + b3 * speed_ref_m_s,
                a44 * x4 + b4 * speed_ref_m_s,
            )
        x = self.x
        x[0] = x0
        x[1] = x1
        x[2] = x2
        x[3] = x3
        x[4] = x4

    # ------------------------------------------------------------------ time-varying filter
    def split_interval(self, interval_s: float) -> tuple[int, int]:
        """``(steps, substeps)``: a time-stamp interval in whole samples and sub-steps.

        Rounded to the nearest sub-step (``timestamp_resolution_s``); a nominal interval gives
        ``(1, 0)``.
        """
        return _split_interval(self._fm, interval_s)

    def predict(
        self,
        speed_ref_m_s: float,
        moment_n_m: float = 0.0,
        steps: int = 1,
        substeps: int = 0,
    ) -> None:
        """Propagate ``steps`` samples and ``substeps`` sub-steps of ``dt_s / n_sub`` with the
        inputs held (time-varying path; see `split_interval`)."""
        self._steady = None
        self._u = (speed_ref_m_s, moment_n_m)
        fm, x, P = self._fm, self.x, self._P
        if 0 < substeps < fm.n_sub:  # the sub-steps first (the order does not matter: LTI)
            A, B, Q = fm.sub[substeps]  # type: ignore[misc]  # sub[0] is None, never used
            kalman_predict(x, P, A, B, Q, speed_ref_m_s, moment_n_m)
        for _ in range(steps):
            kalman_predict(x, P, fm.Ae, fm.Be, fm.Qd, speed_ref_m_s, moment_n_m)

    def predicted_measurement(self, sensor: Sensor | int, weight_on_deck_n: float = 0.0) -> float:
        """The filter's prediction of one measurement as it arrives (with its latency: the
        reading of the state ``L`` ago, under the inputs held since the last prediction)."""
        return self._predicted(int(sensor), weight_on_deck_n, self.x.tolist())

    def _predicted(self, s: int, weight_on_deck_n: float, xs: list[float]) -> float:
        fm = self._fm
        if s == _S_POS:
            return xs[3]
        if s == _S_SPD:
            return xs[4]
        h: tuple[float, ...] = fm.rows[s]  # type: ignore[assignment]  # not a unit row
        r, m = self._u
        y = h[0] * xs[0] + h[1] * xs[1] + h[2] * xs[2] + h[3] * xs[3] + h[4] * xs[4]
        y += h[5] * r + h[6] * m
        if s == _S_GAP:
            return y + fm.gap_offset + self.deck_sinkage_m_n * weight_on_deck_n
        if s == _S_HEEL:
            return y + fm.heel0
        return y

    def update(self, sensor: Sensor, value: float, weight_on_deck_n: float = 0.0) -> int:
        """Apply one scalar measurement with the innovation gate (time-varying path).

        Returns
        -------
        int
            0 accepted, 1 rejected as an outlier, 2 accepted after repeated rejections with the
            covariance reset (a genuine change).
        """
        self._steady = None
        s, fm, gate = int(sensor), self._fm, self._gate
        nu = float(value) - self._predicted(s, float(weight_on_deck_n), self.x.tolist())
        return _kernel_update(self.x, self._P, fm, gate, s, nu, fm.r_list[s])

    def scan_innovation(
        self, value: float, row: tuple[float, float], offset: float, variance: float
    ) -> tuple[float, float]:
        """The innovation of a scan reading (as `update_scan`) and its variance, the filter
        unchanged: ``(nu, S)``, ``nu = value - offset - row . (dphi, p)``."""
        P = self._P
        h0, h1 = row
        xs = self.x
        nu = value - (offset + h0 * float(xs[0]) + h1 * float(xs[1]))
        ph0 = P.item(0, 0) * h0 + P.item(0, 1) * h1
        ph1 = P.item(1, 0) * h0 + P.item(1, 1) * h1
        return nu, h0 * ph0 + h1 * ph1 + variance

    def update_scan(
        self, value: float, row: tuple[float, float], offset: float, variance: float, gate: int
    ) -> int:
        """Apply one scalar reading of the roll, ``offset + row[0]*dphi + row[1]*p`` (the deck
        scanner's, module docstring), with the innovation gate ``gate`` (0 or 1) of the scan.

        Parameters
        ----------
        value : float
            The reading (rad for the heel, m for the deck).
        row : (float, float)
            Its coefficients on the heel deviation and the roll rate.
        offset : float
            Its value at ``dphi = p = 0``.
        variance : float
            Its noise variance (> 0).
        gate : int
            Which of the scan's two gates (each counts its own rejections).

        Returns
        -------
        int
            As `update`: 0 accepted, 1 rejected, 2 accepted after repeated rejections.
        """
        self._steady = None
        h0, h1 = row
        x, fm, g = self.x, self._fm, self._scan_gate
        nu = value - (offset + h0 * float(x[0]) + h1 * float(x[1]))
        h = self._scan_h
        h[0] = h0
        h[1] = h1
        return kalman_update(
            x,
            self._P,
            h,
            nu,
            variance,
            g.gate2,
            g.rejected,
            gate,
            g.max_rejected,
            _SCAN_SEEN,
            fm.p0_diag,
        )

    def update_scans(self, readings: tuple[Any, ...]) -> int:
        """`update_scan` of each reading ``(value, row, offset, variance, gate)`` in turn (a
        scan's two: one compiled call, `kalman_scan_updates`); outcome ``k`` (as `update`)
        times ``4**k``, summed (0: all accepted)."""
        if readings:
            self._steady = None
        return _update_scans(self, readings, _SCAN_SEEN)

    def scan_z_scores(self, readings: tuple[Any, ...]) -> tuple[float, float, float]:
        """The normalised innovations ``nu / sqrt(S)`` (`scan_innovation`) of a scan's readings
        of gate 0 and of gate 1 (``nan`` where ``S <= 0`` or none), and the largest finite
        ``|z|`` (0 if none), the filter unchanged."""
        return _scan_z_scores(self, readings, False)

    # ------------------------------------------------------------------ outputs
    def gap_m(self, weight_on_deck_n: float = 0.0) -> float:
        """Estimated gap from the container's bottom to the deck now (m)."""
        return _gap_now(self._fm, self.x, self.deck_sinkage_m_n, weight_on_deck_n)

    def gap_std_m(self) -> float:
        """Standard deviation of the estimated gap (m), from the covariance."""
        P = self._P
        c = self._fm.c
        var = P.item(3, 3) - 2.0 * c * P.item(0, 3) + c * c * P.item(0, 0)
        return math.sqrt(var) if var > 0.0 else 0.0

    def deck_speed_m_s(self) -> float:
        """Estimated vertical speed of the deck at the landing point, ``c*p`` (m/s)."""
        return self._fm.c * float(self.x[1])

    def std(self) -> NDArray[np.float64]:
        """Standard deviations of the estimate, shape (5,)."""
        return np.sqrt(np.maximum(np.diag(self._P), 0.0))

    @property
    def is_finite(self) -> bool:
        """Whether the estimate and covariance are finite (checked before use)."""
        return bool(all_finite(self.x, self._P))


#: The states a scan reading's genuine change resets (the roll: heel deviation and rate).
_SCAN_SEEN = np.array([True, True, False, False, False])


def _update_scans(f: Any, readings: tuple[Any, ...], seen: NDArray[np.bool_]) -> int:
    """Both filters' `update_scans` (``seen``: the states a genuine change resets)."""
    if len(readings) != 2:
        out = 0
        for k, r in enumerate(readings):
            out += f.update_scan(*r) << (2 * k)
        return out
    (v0, (a0, b0), o0, s0, g0), (v1, (a1, b1), o1, s1, g1) = readings
    g = f._scan_gate
    return kalman_scan_updates(
        f.x, f._P, f._scan_h,
        v0, a0, b0, o0, s0, g0,
        v1, a1, b1, o1, s1, g1,
        g.gate2, g.rejected, g.max_rejected, seen, f._fm.p0_diag,
    )  # fmt: skip


def _filter_step_scans(
    f: Any,
    one_call: bool,
    seen: NDArray[np.bool_],
    readings: tuple[float, float, float, float, float],
    speed_ref_m_s: float,
    moment_n_m: float,
    steps: int,
    substeps: int,
    weight_on_deck_n: float,
    scans: tuple[Any, ...],
) -> int:
    """Both filters' `filter_step_scans`: with ``one_call`` (the filter's time-varying path
    applies) and two readings, `filter_step` and `update_scans` in one compiled call (as
    `filter_step`'s time-varying path: the sub-steps first, the inputs kept, the readings
    (gap, position, speed, heel, heel rate) through the buffer); else the two calls.
    `filter_step`'s bits."""
    if not one_call or len(scans) != 2:
        out = int(
            f.filter_step(speed_ref_m_s, moment_n_m, steps, *readings, weight_on_deck_n, substeps)
        )
        if scans:
            f.update_scans(scans)
        return out
    fm = f._fm
    if 0 < substeps < fm.n_sub:
        f.predict(speed_ref_m_s, moment_n_m, 0, substeps)
    f._u = (speed_ref_m_s, moment_n_m)
    g = f._gate
    (v0, (a0, b0), o0, s0, g0), (v1, (a1, b1), o1, s1, g1) = scans
    out, _ = kalman_filter_step_scans(
        f.x, f._P, fm.Ae, fm.Be, fm.Qd, steps, speed_ref_m_s, moment_n_m, f._readings,
        *readings, f.deck_sinkage_m_n * weight_on_deck_n, fm.H, fm.HU, fm.offset, fm.r, g.gate2,
        g.rejected, g.max_rejected, fm.seen, fm.p0_diag, f._scan_h,
        v0, a0, b0, o0, s0, g0,
        v1, a1, b1, o1, s1, g1,
        f._scan_gate.rejected, seen,
    )  # fmt: skip
    return int(out)


def _scan_z_scores(
    f: Any, readings: tuple[Any, ...], quadratic_form: bool
) -> tuple[float, float, float]:
    """Both filters' `scan_z_scores` (``quadratic_form``: the wave filter's ``S``)."""
    if len(readings) != 2:
        z = [_NAN, _NAN]
        worst = 0.0
        for value, row, offset, variance, gate in readings:
            nu, S = f.scan_innovation(value, row, offset, variance)
            if S > 0.0:
                zk = nu / math.sqrt(S)
                z[gate] = zk
                if abs(zk) > worst:
                    worst = abs(zk)
        return z[0], z[1], worst
    (v0, (a0, b0), o0, s0, g0), (v1, (a1, b1), o1, s1, g1) = readings
    return scan_z_scores(
        f.x, f._P,
        v0, a0, b0, o0, s0, g0,
        v1, a1, b1, o1, s1, g1,
        quadratic_form,
    )  # fmt: skip


# ---------------------------------------------------------------------------- wave model
#: States of the wave filter: the estimator's five, then the wave moment ``w`` and ``w'``
#: (the static heel the swell's roll moment would cause, rad, and its rate, rad/s).
NW: int = NE + 2
_WAVE, _WAVE_RATE = NE, NE + 1
#: States a persistent gap reading resets in the wave filter (the deck is the roll, the
#: disturbance and the wave moment).
_GAP_SEEN_WAVE = (0, 1, 2, _WAVE, _WAVE_RATE)
#: The states a scan reading's genuine change resets in the wave filter (the roll).
_SCAN_SEEN_WAVE = np.array([True, True, False, False, False, False, False])


def wave_filter_matrices(
    model: PredictionModel, p: EstimatorParams
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Continuous ``(Ac, Bc, G, Qc)`` of the wave filter's model (7 states, inputs ``[r, dM]``).

    The estimator model of `build_prediction_model` with the wave moment as a second
    disturbance, ``p' = a21 (dphi - d - w) + a22 p + b2 dM``, and the resonator
    ``w'' = -wn^2 w - 2 zeta wn w' + n_w`` whose white noise gives ``w`` the stationary standard
    deviation ``wave_moment_std_rad`` (intensity ``4 zeta wn^3 sigma^2``).
    """
    A5, B5, G5, Q5 = _estimator_continuous(model, p)
    wn = 2.0 * math.pi / p.wave_period_s
    zeta = p.wave_damping_ratio
    Ac = np.zeros((NW, NW))
    Ac[:NE, :NE] = A5
    Ac[1, _WAVE] = A5[1, 2]  # the wave moment acts on the roll as d does
    Ac[_WAVE, _WAVE_RATE] = 1.0
    Ac[_WAVE_RATE, _WAVE] = -wn * wn
    Ac[_WAVE_RATE, _WAVE_RATE] = -2.0 * zeta * wn
    Bc = np.zeros((NW, 2))
    Bc[:NE] = B5
    G = np.zeros((NW, 4))
    G[:NE, :3] = G5
    G[_WAVE_RATE, 3] = 1.0
    Qc = np.zeros((4, 4))
    Qc[:3, :3] = Q5
    Qc[3, 3] = 4.0 * zeta * wn**3 * p.wave_moment_std_rad**2
    return Ac, Bc, G, Qc


class _WaveFilterModel:
    """The wave filter's matrices for one linearisation (numpy arrays, no steady state)."""

    def __init__(self, model: PredictionModel, p: EstimatorParams) -> None:
        self.model = model
        op = model.op
        Ac, Bc, G, Qc = wave_filter_matrices(model, p)
        Ae, Be = zoh(Ac, Bc, model.dt_s)
        self.Ae = np.array(Ae, dtype=float, order="C")
        self.Be = np.array(Be, dtype=float, order="C")
        self.AeT = np.ascontiguousarray(self.Ae.T)
        self.Qd = np.ascontiguousarray(_discrete_process_noise(Ac, G, Qc, model.dt_s))
        self.c = float(op.deck_slope_m_rad)
        self.h_now, self.h, self.hu, self.r, self.offset = _measurement_model(Ac, Bc, model, p)
        #: the rows one by one (contiguous), their input terms and noise variances as floats
        self.rows_w = tuple(np.ascontiguousarray(self.h[s]) for s in range(_NS))
        self.hu_w = tuple((float(self.hu[s, 0]), float(self.hu[s, 1])) for s in range(_NS))
        self.r_w = tuple(float(v) for v in self.r)
        wn = 2.0 * math.pi / p.wave_period_s
        sw = p.wave_moment_std_rad
        self.P0 = np.diag([*_initial_variances(p), sw**2, (wn * sw) ** 2])
        self.p0_diag = np.ascontiguousarray(np.diag(self.P0))
        # the kernels' arrays (controller.kernels), as `_FilterModel`'s
        self.H = np.ascontiguousarray(self.h)
        self.HU = np.ascontiguousarray(self.hu)
        self.seen = _seen_states(self.h_now, _GAP_SEEN_WAVE)
        self.stack = model_stack(
            self.Ae, self.Be, self.Qd, self.H, self.HU, self.offset, self.r, self.p0_diag
        )
        self.gap_offset = float(self.offset[Sensor.GAP])
        self.heel0 = float(op.heel_rad)
        self.steady: dict[int, _Steady] = {}
        self.steady_P, self.steady_known = steady_stack(NW, {})
        # sub-steps (`KalmanFilter.split_interval`): the model over j sub-steps, j < n_sub
        n_sub = _n_substeps(model.dt_s, p)
        self.n_sub = n_sub
        self.sub_dt_s = model.dt_s / n_sub
        self.sub: list[tuple[NDArray, NDArray, NDArray] | None] = [None]
        if n_sub > 1:
            A1, B1 = zoh(Ac, Bc, self.sub_dt_s)
            Q1 = _discrete_process_noise(Ac, G, Qc, self.sub_dt_s)
            for A, B, Q in _composed_substeps(A1, B1, Q1, n_sub):
                self.sub.append(tuple(np.ascontiguousarray(a) for a in (A, B, Q)))  # type: ignore[arg-type]


class WaveKalmanFilter:
    """The ship-motion filter with the swell's roll moment as two more states
    (``estimator.wave_period_s``).

    State ``x = [dphi, p, d, z, v, w, w']``: the first five as in `KalmanFilter`, then the wave
    moment as the static heel it would cause and its rate (`wave_filter_matrices`). The filter
    is the time-varying one (no steady-state path: a 7x7 covariance), on the compiled kernels
    of `KalmanFilter`'s time-varying path (`controller.kernels`); the rest
    is as in `KalmanFilter` (sequential scalar updates in `ORDER`, the sensors' latencies, the
    innovation gate and its reset, sub-step predictions), from the same pieces: the
    measurement model, the sensor gate, the rebase and the interval split. It offers the same
    methods (`ShipFilter`). Without the swell's moment in the model the filter reads the roll
    it drives as a mis-predicted free roll and the deck-speed estimate lags
    (controller/README.md §3).
    """

    def __init__(
        self, model: PredictionModel, params: EstimatorParams, deck_sinkage_m_n: float = 0.0
    ) -> None:
        if not params.wave_period_s > 0.0:
            raise ValueError("WaveKalmanFilter needs estimator.wave_period_s > 0")
        self.params = params
        self.deck_sinkage_m_n = float(deck_sinkage_m_n)
        self.x = np.zeros(NW)
        self._P = np.zeros((NW, NW))
        #: the inputs [r, dM] held since the last prediction (the delayed readings' input term)
        self._u = (0.0, 0.0)
        self._gate = _SensorGate(params)
        self._scan_gate = _SensorGate(params)
        self._readings = np.zeros(_NS)
        self.io = _new_io(params)
        self._scan_h = np.zeros(NW)
        self.initialized = False
        self.model: PredictionModel = model
        self.set_model(model, rebase=False)

    # ------------------------------------------------------------------ state
    @property
    def P(self) -> NDArray[np.float64]:  # noqa: N802 - textbook name
        """The covariance (a copy), shape (7, 7)."""
        return self._P.copy()

    @P.setter
    def P(self, value: NDArray[np.float64]) -> None:  # noqa: N802 - textbook name
        P = np.array(value, dtype=float).reshape(NW, NW)
        self._P = np.ascontiguousarray(0.5 * (P + P.T))

    @property
    def steady(self) -> bool:
        """Always False: the wave filter has no steady-state path."""
        return False

    # ------------------------------------------------------------------ model
    def prepare(self, model: PredictionModel) -> _WaveFilterModel:
        """Precompute the wave filter's matrices for ``model`` (not hot path)."""
        return _WaveFilterModel(model, self.params)

    def set_model(self, model: PredictionModel | _WaveFilterModel, *, rebase: bool = True) -> None:
        """As `KalmanFilter.set_model`; the wave moment keeps its moment too."""
        fm = model if isinstance(model, _WaveFilterModel) else self.prepare(model)
        if rebase and self.initialized:
            _rebase(self.x, self.model.op, fm.model.op, (2, _WAVE, _WAVE_RATE))
        self._fm = fm
        self.model = fm.model
        self.Qd, self.Ae, self.AeT, self.Be = fm.Qd, fm.Ae, fm.AeT, fm.Be
        _set_io_model(self.io, fm)

    # ------------------------------------------------------------------ life cycle
    def reset(self) -> None:
        """Forget the estimate (the next `initialize` starts afresh)."""
        self.x[:] = 0.0
        self._P[:] = 0.0
        self._gate.reset()
        self._scan_gate.reset()
        self.initialized = False

    def initialize(self, position_m: float, speed_m_s: float) -> None:
        """As `KalmanFilter.initialize`."""
        self.x[:] = 0.0
        self.x[3] = position_m
        self.x[4] = speed_m_s
        self._P[:] = self._fm.P0
        self._gate.reset()
        self._scan_gate.reset()
        self.initialized = True

    # ------------------------------------------------------------------ the step
    def filter_step(
        self,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        gap_m: float,
        position_m: float,
        speed_m_s: float,
        heel_rad: float = _NAN,
        heel_rate_rad_s: float = _NAN,
        weight_on_deck_n: float = 0.0,
        substeps: int = 0,
    ) -> int:
        """As `KalmanFilter.filter_step` (always the time-varying path)."""
        fm = self._fm
        if 0 < substeps < fm.n_sub:
            self.predict(speed_ref_m_s, moment_n_m, 0, substeps)
        self._u = (speed_ref_m_s, moment_n_m)
        io = self.io  # (as `KalmanFilter.filter_step`)
        io[IO_SPEED_REF] = speed_ref_m_s
        io[IO_MOMENT] = moment_n_m
        io[IO_STEPS] = steps
        io[IO_GAP] = gap_m
        io[IO_POSITION] = position_m
        io[IO_SPEED] = speed_m_s
        io[IO_HEEL] = heel_rad
        io[IO_HEEL_RATE] = heel_rate_rad_s
        io[IO_GAP_EXTRA] = self.deck_sinkage_m_n * weight_on_deck_n
        return int(
            filter_sample(
                self.x,
                self._P,
                fm.stack,
                fm.seen,
                self._gate.rejected,
                fm.steady_P,
                fm.steady_known,
                io,
            )  # fmt: skip
        )

    def filter_step_scans(
        self,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        gap_m: float,
        position_m: float,
        speed_m_s: float,
        heel_rad: float,
        heel_rate_rad_s: float,
        weight_on_deck_n: float,
        substeps: int,
        scans: tuple[Any, ...],
    ) -> int:
        """As `KalmanFilter.filter_step_scans` (one compiled call for any two readings)."""
        return _filter_step_scans(
            self,
            True,
            _SCAN_SEEN_WAVE,
            (gap_m, position_m, speed_m_s, heel_rad, heel_rate_rad_s),
            speed_ref_m_s,
            moment_n_m,
            steps,
            substeps,
            weight_on_deck_n,
            scans,
        )

    def predict(
        self,
        speed_ref_m_s: float,
        moment_n_m: float = 0.0,
        steps: int = 1,
        substeps: int = 0,
    ) -> None:
        """As `KalmanFilter.predict`."""
        self._u = (speed_ref_m_s, moment_n_m)
        fm, x, P = self._fm, self.x, self._P
        if 0 < substeps < fm.n_sub:
            A, B, Q = fm.sub[substeps]  # type: ignore[misc]  # sub[0] is None, never used
            kalman_predict(x, P, A, B, Q, speed_ref_m_s, moment_n_m)
        for _ in range(steps):
            kalman_predict(x, P, fm.Ae, fm.Be, fm.Qd, speed_ref_m_s, moment_n_m)

    def reset_covariance(self, sensor: Sensor | int) -> None:
        """As `KalmanFilter.reset_covariance` (for the gap: the wave states too)."""
        _reset_seen_covariance(self, self._fm, int(sensor))

    def extrapolate(self, speed_ref_m_s: float, moment_n_m: float = 0.0, steps: int = 1) -> None:
        """As `KalmanFilter.extrapolate` (the wave moment goes on oscillating)."""
        fm = self._fm
        u = np.array([speed_ref_m_s, moment_n_m])
        x = self.x
        for _ in range(steps):
            x = fm.Ae @ x + fm.Be @ u
        self.x[:] = x

    def split_interval(self, interval_s: float) -> tuple[int, int]:
        """As `KalmanFilter.split_interval`."""
        return _split_interval(self._fm, interval_s)

    def predicted_measurement(self, sensor: Sensor | int, weight_on_deck_n: float = 0.0) -> float:
        """As `KalmanFilter.predicted_measurement`."""
        return self._predicted(int(sensor), weight_on_deck_n, self.x)

    def _predicted(self, s: int, weight_on_deck_n: float, xs: Any) -> float:
        fm = self._fm
        if s == _S_POS:
            return float(xs[3])
        if s == _S_SPD:
            return float(xs[4])
        r, m = self._u
        hu = fm.hu_w[s]
        y = float(fm.rows_w[s] @ xs) + hu[0] * r + hu[1] * m
        if s == _S_GAP:
            return y + fm.gap_offset + self.deck_sinkage_m_n * weight_on_deck_n
        if s == _S_HEEL:
            return y + fm.heel0
        return y

    def update(self, sensor: Sensor, value: float, weight_on_deck_n: float = 0.0) -> int:
        """As `KalmanFilter.update`."""
        return self._update(int(sensor), float(value), float(weight_on_deck_n))

    def _update(self, s: int, value: float, weight_on_deck_n: float) -> int:
        fm, gate = self._fm, self._gate
        nu = value - self._predicted(s, weight_on_deck_n, self.x)
        return _kernel_update(self.x, self._P, fm, gate, s, nu, fm.r_w[s])

    def scan_innovation(
        self, value: float, row: tuple[float, float], offset: float, variance: float
    ) -> tuple[float, float]:
        """As `KalmanFilter.scan_innovation`."""
        P = self._P
        h0, h1 = row
        nu = value - (offset + h0 * float(self.x[0]) + h1 * float(self.x[1]))
        S = h0 * h0 * P[0, 0] + 2.0 * h0 * h1 * P[0, 1] + h1 * h1 * P[1, 1] + variance
        return nu, float(S)

    def update_scan(
        self, value: float, row: tuple[float, float], offset: float, variance: float, gate: int
    ) -> int:
        """As `KalmanFilter.update_scan`."""
        fm, g, x = self._fm, self._scan_gate, self.x
        nu = value - (offset + row[0] * float(x[0]) + row[1] * float(x[1]))
        h = self._scan_h
        h[0], h[1] = row
        return kalman_update(
            x,
            self._P,
            h,
            nu,
            variance,
            g.gate2,
            g.rejected,
            gate,
            g.max_rejected,
            _SCAN_SEEN_WAVE,
            fm.p0_diag,
        )

    def update_scans(self, readings: tuple[Any, ...]) -> int:
        """As `KalmanFilter.update_scans`."""
        return _update_scans(self, readings, _SCAN_SEEN_WAVE)

    def scan_z_scores(self, readings: tuple[Any, ...]) -> tuple[float, float, float]:
        """As `KalmanFilter.scan_z_scores`."""
        return _scan_z_scores(self, readings, True)

    # ------------------------------------------------------------------ outputs
    def gap_m(self, weight_on_deck_n: float = 0.0) -> float:
        """As `KalmanFilter.gap_m`."""
        return _gap_now(self._fm, self.x, self.deck_sinkage_m_n, weight_on_deck_n)

    def gap_std_m(self) -> float:
        """Standard deviation of the estimated gap (m), from the covariance."""
        h = self._fm.h_now[_S_GAP]
        var = float(h @ self._P @ h)
        return math.sqrt(var) if var > 0.0 else 0.0

    def deck_speed_m_s(self) -> float:
        """As `KalmanFilter.deck_speed_m_s`."""
        return self._fm.c * float(self.x[1])

    def std(self) -> NDArray[np.float64]:
        """Standard deviations of the estimate, shape (7,)."""
        return np.sqrt(np.maximum(np.diag(self._P), 0.0))

    @property
    def is_finite(self) -> bool:
        """Whether the estimate and covariance are finite (checked before use)."""
        return bool(all_finite(self.x, self._P))


class ShipFilter(Protocol):
    """What the observer and the monitors use of a filter (`KalmanFilter`, `WaveKalmanFilter`)."""

    x: NDArray[np.float64]
    #: `filter_step`'s inputs and outputs (`controller.observer_kernels.filter_sample`)
    io: NDArray[np.float64]
    initialized: bool
    model: PredictionModel

    @property
    def P(self) -> NDArray[np.float64]: ...  # noqa: N802 - textbook name

    @P.setter
    def P(self, value: NDArray[np.float64]) -> None: ...  # noqa: N802 - textbook name

    @property
    def is_finite(self) -> bool: ...

    def prepare(self, model: PredictionModel) -> Any: ...

    def set_model(self, model: Any, *, rebase: bool = True) -> None: ...

    def reset(self) -> None: ...

    def initialize(self, position_m: float, speed_m_s: float) -> None: ...

    def filter_step(
        self,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        gap_m: float,
        position_m: float,
        speed_m_s: float,
        heel_rad: float = _NAN,
        heel_rate_rad_s: float = _NAN,
        weight_on_deck_n: float = 0.0,
        substeps: int = 0,
    ) -> int: ...

    def filter_step_scans(
        self,
        speed_ref_m_s: float,
        moment_n_m: float,
        steps: int,
        gap_m: float,
        position_m: float,
        speed_m_s: float,
        heel_rad: float,
        heel_rate_rad_s: float,
        weight_on_deck_n: float,
        substeps: int,
        scans: tuple[Any, ...],
    ) -> int: ...

    def predict(
        self, speed_ref_m_s: float, moment_n_m: float = 0.0, steps: int = 1, substeps: int = 0
    ) -> None: ...

    def update(self, sensor: Sensor, value: float, weight_on_deck_n: float = 0.0) -> int: ...

    def scan_innovation(
        self, value: float, row: tuple[float, float], offset: float, variance: float
    ) -> tuple[float, float]: ...

    def update_scan(
        self, value: float, row: tuple[float, float], offset: float, variance: float, gate: int
    ) -> int: ...

    def update_scans(self, readings: tuple[Any, ...]) -> int: ...

    def scan_z_scores(self, readings: tuple[Any, ...]) -> tuple[float, float, float]: ...

    def extrapolate(
        self, speed_ref_m_s: float, moment_n_m: float = 0.0, steps: int = 1
    ) -> None: ...

    def reset_covariance(self, sensor: Sensor | int) -> None: ...

    def split_interval(self, interval_s: float) -> tuple[int, int]: ...

    def predicted_measurement(
        self, sensor: Sensor | int, weight_on_deck_n: float = 0.0
    ) -> float: ...

    def gap_m(self, weight_on_deck_n: float = 0.0) -> float: ...

    def gap_std_m(self) -> float: ...

    def deck_speed_m_s(self) -> float: ...

    def std(self) -> NDArray[np.float64]: ...


def make_filter(
    model: PredictionModel, params: EstimatorParams, deck_sinkage_m_n: float = 0.0
) -> ShipFilter:
    """The controller's filter: `WaveKalmanFilter` with ``params.wave_period_s > 0``, else
    `KalmanFilter`."""
    if params.wave_period_s > 0.0:
        return WaveKalmanFilter(model, params, deck_sinkage_m_n)
    return KalmanFilter(model, params, deck_sinkage_m_n)
