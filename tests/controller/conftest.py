"""Shared fixtures: a B-354-like linear landing model and the controller's own test plant; the
QP tests' oscillator ship; an independent IPOPT solve of the sparse QP.

The plant is the controller's own linear model in continuous time (exact ZOH on sub-steps of
the control period), plus what the controller does not model: contact with the deck, elastic
ropes that hand the container's weight to the deck, the moment and the sinkage that weight
causes, an unknown steady heeling moment, sensor noise.

The test plant samples at 0.1 s, so the tests that run the controller on it configure
``MPCConfig(dt_s=0.1, horizon_steps=50)`` explicitly (the same 5 s horizon as the defaults,
whose 0.05 s and N = 100 are the simulator's, controller/README.md §7).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest

from controller.config import MPCConfig
from controller.interface import Measurement
from controller.mpc import LandingModel
from controller.prediction import (
    OperatingPoint,
    PredictionModel,
    RollLinearization,
    build_prediction_model,
    oscillator_roll_model,
    zoh,
)
from controller.qp import LandingQP, QPCost, QPLimits
from ship_model.constants import G_M_S2

#: B-354 numbers (ship_model b354, IMO gyration radius): roll period 16.7 s, inertia 1.04e9 kg m^2,
#: landing 8.8 m (40 % of B) to port.
PERIOD_S = 16.7
ZETA = 0.05
INERTIA_KG_M2 = 1.04e9
Y_M = 8.8
MASS_KG = 36000.0
DECK_M = 10.0
SINKAGE_M_N = 1.0 / (1025.0 * G_M_S2 * 2200.0)


def b354_like_model() -> LandingModel:
    """Two operating points of a linear oscillator: container hanging / on the deck."""
    before = OperatingPoint(oscillator_roll_model(PERIOD_S, ZETA, INERTIA_KG_M2), DECK_M, Y_M, Y_M)
    k = INERTIA_KG_M2 * (2 * math.pi / PERIOD_S) ** 2
    heel_after = -MASS_KG * G_M_S2 * Y_M / k
    roll_after = oscillator_roll_model(PERIOD_S, ZETA, INERTIA_KG_M2, heel_rad=heel_after)
    roll_after = RollLinearization(roll_after.A, roll_after.B, heel_after, 0.0)
    after = OperatingPoint(
        roll_after,
        DECK_M + Y_M * math.sin(heel_after) - SINKAGE_M_N * MASS_KG * G_M_S2,
        Y_M * math.cos(heel_after),
        Y_M,
    )
    return LandingModel(before, after, MASS_KG, SINKAGE_M_N)


@dataclass
class LinearLandingPlant:
    """Linear roll + hoist drive + contact and elastic ropes; see the module docstring."""

    dt_s: float = 0.1
    substeps: int = 10
    drive_lag_s: float = 0.15
    rope_stiffness_n_m: float = 1.0e7
    heel0_rad: float = 0.02
    rate0_rad_s: float = 0.0
    steady_moment_n_m: float = 0.0
    start_height_m: float = 10.0
    noise: bool = True
    seed: int = 0
    #: age of the laser reading (whole sub-steps; the controller's default gap_latency_s)
    gap_latency_s: float = 0.03
    t_s: float = 0.0
    contact_time_s: float = math.nan
    contact_vrel_m_s: float = math.nan
    heel_log: list = field(default_factory=list)
    weight_log: list = field(default_factory=list)
    #: rope end (the container while it hangs) minus deck, per sub-step
    gap_log: list = field(default_factory=list)

    def __post_init__(self) -> None:
        wn = 2 * math.pi / PERIOD_S
        A = np.array([[0.0, 1.0], [-(wn**2), -2 * ZETA * wn]])
        B = np.array([[0.0], [1.0 / INERTIA_KG_M2]])
        self.k_roll = INERTIA_KG_M2 * wn**2
        h = self.dt_s / self.substeps
        self.Ar, self.Br = zoh(A, B, h)
        Ah = np.array([[0.0, 1.0], [0.0, -1.0 / self.drive_lag_s]])
        Bh = np.array([[0.0], [1.0 / self.drive_lag_s]])
        self.Ah, self.Bh = zoh(Ah, Bh, h)
        self.roll = np.array([self.heel0_rad, self.rate0_rad_s])
        self.hoist = np.array([DECK_M + Y_M * self.heel0_rad + self.start_height_m, 0.0])
        self.weight_on_deck_n = 0.0
        self.rng = np.random.default_rng(self.seed)
        n_lat = int(round(self.gap_latency_s / h))
        self._laser = collections.deque(
            [self.container_m() - self.deck_m()] * (n_lat + 1), n_lat + 1
        )

    # deck and container
    def deck_m(self) -> float:
        return DECK_M + Y_M * self.roll[0] - SINKAGE_M_N * self.weight_on_deck_n

    def deck_speed_m_s(self) -> float:
        return Y_M * self.roll[1]

    def _contact(self) -> None:
        deck = self.deck_m()
        w = self.rope_stiffness_n_m * (deck - self.hoist[0])
        self.weight_on_deck_n = min(max(w, 0.0), MASS_KG * G_M_S2)

    def advance(self, speed_ref_m_s: float) -> None:
        for _ in range(self.substeps):
            m = -self.weight_on_deck_n * Y_M + self.steady_moment_n_m
            self.roll = self.Ar @ self.roll + self.Br[:, 0] * m
            self.hoist = self.Ah @ self.hoist + self.Bh[:, 0] * speed_ref_m_s
            self.t_s += self.dt_s / self.substeps
            if math.isnan(self.contact_time_s) and self.hoist[0] <= self.deck_m():
                self.contact_time_s = self.t_s
                self.contact_vrel_m_s = self.hoist[1] - self.deck_speed_m_s()
            self._contact()
            self.heel_log.append(self.roll[0])
            self.weight_log.append(self.weight_on_deck_n)
            self.gap_log.append(self.hoist[0] - self.deck_m())
            self._laser.append(self.container_m() - self.deck_m())

    def container_m(self) -> float:
        return max(self.hoist[0], self.deck_m()) if self.weight_on_deck_n > 0 else self.hoist[0]

    def measure(self) -> Measurement:
        n = self.rng.normal(size=4) if self.noise else np.zeros(4)
        gap = self._laser[0]  # the reading gap_latency_s old
        return Measurement(
            time_s=self.t_s,
            gap_m=gap + 0.003 * n[0],
            hoist_position_m=self.hoist[0] + 0.001 * n[1],
            hoist_speed_m_s=self.hoist[1] + 0.005 * n[2],
            rope_force_n=MASS_KG * G_M_S2 - self.weight_on_deck_n + 500.0 * n[3],
        )


@pytest.fixture(scope="session")
def lin() -> SimpleNamespace:
    """The test plant class, the model factory and the B-354 numbers (tests import no conftest)."""
    return SimpleNamespace(
        Plant=LinearLandingPlant,
        model=b354_like_model,
        PERIOD_S=PERIOD_S,
        ZETA=ZETA,
        INERTIA_KG_M2=INERTIA_KG_M2,
        Y_M=Y_M,
        MASS_KG=MASS_KG,
        DECK_M=DECK_M,
        SINKAGE_M_N=SINKAGE_M_N,
    )


def oscillator_point(
    slope: float = 8.8, period_s: float = 15.0, zeta: float = 0.05, heel: float = 0.0
) -> OperatingPoint:
    """The QP tests' operating point: a linear roll oscillator of ``period_s`` and ``zeta`` with
    an inertia of 1.4e10 kg m^2, the landing point 10 m above the gantry base and 8.8 m to port,
    the deck there moving ``slope`` m per rad of heel."""
    return OperatingPoint(
        oscillator_roll_model(period_s, zeta, 1.4e10, heel_rad=heel), 10.0, slope, 8.8
    )


def oscillator_model(
    slope: float = 8.8,
    period_s: float = 15.0,
    zeta: float = 0.05,
    heel: float = 0.0,
    dt_s: float = 0.1,
    drive_lag_s: float = 0.15,
) -> PredictionModel:
    """The prediction model at `oscillator_point` (sample ``dt_s``, drive lag ``drive_lag_s``)."""
    return build_prediction_model(oscillator_point(slope, period_s, zeta, heel), dt_s, drive_lag_s)


def oscillator_qp(cfg: MPCConfig, model: PredictionModel | None = None) -> LandingQP:
    """The `LandingQP` of ``cfg`` (its horizon) on ``model`` (default: `oscillator_model`)."""
    return LandingQP(
        model or oscillator_model(),
        QPCost.from_config(cfg),
        QPLimits.from_config(cfg),
        cfg.horizon_steps,
    )


@pytest.fixture(scope="session")
def oscillator() -> SimpleNamespace:
    """``oscillator.point``, ``.model``, ``.qp``: the QP tests' oscillator ship and its QP."""
    return SimpleNamespace(point=oscillator_point, model=oscillator_model, qp=oscillator_qp)


def ipopt_sparse_solve(qp, x0: np.ndarray, equal_inputs=()) -> np.ndarray:
    """The sparse QP of ``qp`` at ``x0`` (P, q, A, l, u as the backends get them) solved by
    CasADi Opti with IPOPT at tight tolerances: an independent solver, an interior point.

    ``equal_inputs``: pairs ``(j, k)`` of inputs held equal (``u_j = u_k``, move blocking).
    """
    import casadi as ca
    import scipy.sparse as sp

    from controller.qp import INF

    q, lo, hi = np.zeros(qp.n), np.zeros(qp.m), np.zeros(qp.m)
    qp.sparse_vectors(x0, q, lo, hi)
    Pfull = (qp.P + sp.triu(qp.P, 1).T).toarray()
    A = qp.A.toarray()
    opti = ca.Opti()
    z = opti.variable(qp.n)
    opti.minimize(0.5 * ca.bilin(ca.DM(Pfull), z, z) + ca.dot(ca.DM(q), z))
    eq = np.flatnonzero(lo == hi)
    ineq_lo = np.flatnonzero((lo != hi) & (lo > -INF / 2))
    ineq_hi = np.flatnonzero((lo != hi) & (hi < INF / 2))
    opti.subject_to(ca.DM(A[eq]) @ z == ca.DM(lo[eq]))
    opti.subject_to(ca.DM(A[ineq_lo]) @ z >= ca.DM(lo[ineq_lo]))
    opti.subject_to(ca.DM(A[ineq_hi]) @ z <= ca.DM(hi[ineq_hi]))
    for j, k in equal_inputs:
        opti.subject_to(z[qp.iu0 + j] == z[qp.iu0 + k])
    opti.solver(
        "ipopt",
        {"print_time": False},
        {"print_level": 0, "sb": "yes", "tol": 1e-12, "acceptable_tol": 1e-12},
    )
    sol = opti.solve()
    assert sol.stats()["success"]
    return np.asarray(sol.value(z)).ravel()


@pytest.fixture(scope="session")
def ipopt_qp():
    """`ipopt_sparse_solve`: the independent reference solve of a `LandingQP`."""
    return ipopt_sparse_solve
