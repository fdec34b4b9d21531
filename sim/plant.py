"""The simulated plant: a rolling, heaving ship, the hoist drive, an elastic rope, deck contact.

Higher fidelity than the controller's linear model. State (SI, heights above the gantry base,
sign convention of `ship_model`):

``heel_rad, roll_rate_rad_s``
    ``I*phi'' + b1*phi' + b2*phi'*|phi'| + Q(phi, t) = -F_c*dz_d/dphi + M_swell(t)`` with the
    net restoring moment ``Q = Delta*g*(GZ(phi) - dKG*sin(phi)) - M_own*cos(phi)`` from the
    ship's **full GZ curve** (``Ship.gz_m``, tabulated every 0.01 deg and interpolated linearly),
    ``dKG = (1 - gm_factor)*GM`` the plant's KG error, ``M_own`` the condition's list moment and
    ``F_c`` the contact force of the container on the deck, acting at the landing point with the
    lever ``dz_d/dphi = y*cos(phi) - (z_p - T_0)*sin(phi)`` (the derivative of the deck height
    below: the contact is a spring between the container and that point, so the coupling is
    conservative, and the weight resting on the deck acts like a mass added at the landing
    surface, ``Ship.add_mass`` at ``z_p``, up to the change of the cross curves with
    displacement). ``I`` and ``b1, b2`` come from
    `ship_model.roll.RollModel` with the scenario's nominal `RollParams` times ``inertia_factor``
    / ``damping_factor``.
    **Other gantries** change the loading condition through `Ship.add_mass` (displacement, KG,
    TCG): each load blends ``Q`` (and the heave equilibrium) linearly from the previous
    condition to the new one over its ``ramp_s``. ``I`` is held at the booked condition's value.
``heave_m, heave_rate_m_s``
    Parallel sinkage ``s`` (positive deeper) with **heave dynamics**:
    ``M_h*s'' + c_h*s' + rho*g*Awp*(s - s_eq(t)) = F_c``, ``M_h = (1 + a_h)*Delta``,
    ``c_h = 2*zeta_h*sqrt(M_h*rho*g*Awp)``, ``s_eq`` the draft change of the other gantries'
    loads (hydrostatic table). At rest under the container's weight ``s = m*g/(rho*g*Awp)``,
    ``Ship.sinkage_m``.
``trim_rad, trim_rate_rad_s``
    Pitch, with ``[plant] dof = "3dof"`` only (otherwise both stay exactly 0): the change of
    trim from the booked condition's, positive bow down, about the LCF (`ship_model.motions`):
    ``I_p*theta'' + c_p*theta' + Delta*g*GML*(theta - theta_eq(t)) = -F_c*dz_d/dtheta``,
    ``theta_eq`` the other gantries' trim (`Ship.static_trim_rad` of their conditions, blended
    like ``s_eq``). The deck height then carries the rotation about the LCF,
    ``z_d = z_wl - s - (x - LCF)*sin(theta) + cos(theta)*((z_p - T_0)*cos(phi) + y*sin(phi))``,
    and the contact's levers are its partial derivatives (heave ``-1``; roll
    ``cos(theta)*dz_d/dphi``; pitch ``-(x - LCF)*cos(theta) - sin(theta)*(...)``), so the
    coupling stays conservative. At rest under the container's weight
    ``theta = m*g*(x - LCF)/(Delta*g*GML)``, the trim ``w*d/MCT``.
``container_z_m, container_v_m_s``
    Height and vertical speed of the container's bottom: ``m*z'' = T + F_c - m*g``. The container
    stays level and its contact is a point at the landing point (no container roll).
``rope_length_m, drum_speed_m_s``
    Unstretched rope length ``L`` (``L' = -v_d``) and the drum's speed ``v_d`` (positive
    hoisting). The speed loop is a first-order lag ``v_d' = clip((u_del - v_d)/tau, +-a_max)`` on
    the reference delayed by the dead time and clipped to ``+-v_max``.

Rope force ``T = max(0, (EA/L)*e + c_r*e')`` for stretch ``e = z_top - z - h_c - L > 0``, else 0
(slack rope: never negative), ``c_r = 2*zeta_r*sqrt((EA/L)*m)``. Contact force
``F_c = max(0, -k_c*g - c_c*g')`` for gap ``g < 0`` (``g`` = container bottom minus landing
surface), else 0; ``c_c = 2*zeta_c*sqrt(k_c*m)``. The deck height at the landing point is
``z_d = z_wl - s + (z_p - T_0)*cos(phi) + y*sin(phi)`` (`Ship.deck_elevation_m`).

Integration: classic RK4 at a fixed step ``dt_s`` (default 1 ms), the drive reference held over
the step; the swell moment is sampled at the half steps. This module's kernel (plain Python) is
the reference; the closed loop steps the same equations with `sim.plant_jit` (numba) unless
``[sim] plant_kernel = "python"``. The physics is pure:
`transition(state, hoist_speed_ref_m_s, params)` returns a new `PlantState` and never mutates
``params`` (a frozen `PlantParams`).
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError, GantryMpcError
from ship_model.motions import ship_motions
from ship_model.roll import RollModel
from sim.scenario import Scenario
from sim.swell import SwellComponents, make_swell_components

__all__ = [
    "PlantOutputs",
    "PlantParams",
    "PlantState",
    "STATE_NAMES",
    "SimulationError",
    "build_plant",
    "initial_state",
    "outputs",
    "transition",
]

logger = logging.getLogger(__name__)

#: Spacing of the plant's restoring-moment table, rad (0.01 deg).
HEEL_TABLE_STEP_RAD: float = math.radians(0.01)
#: Largest heel the plant's table covers, rad.
HEEL_TABLE_LIMIT_RAD: float = math.radians(45.0)
#: Largest ``omega*dt`` accepted for the stiffest mode (container on rope plus contact).
MAX_OMEGA_DT: float = 0.3


class SimulationError(GantryMpcError, RuntimeError):
    """The plant left its valid range (heel beyond its table, rope length not positive)."""


@dataclass(frozen=True, eq=False)
class PlantParams:
    """Frozen plant parameters (SI). Build with `build_plant`.

    Tables are tuples (immutable). ``restoring_n_m[j][i]`` is the net restoring moment ``Q_j`` of
    loading condition ``j`` (0: booked; ``j``: after the first ``j`` other-gantry loads) at heel
    ``heel_table_min_rad + i*heel_table_step_rad``.
    """

    dt_s: float
    inertia_kg_m2: float
    linear_damping_n_m_s: float
    quadratic_damping_n_m_s2: float
    heel_table_min_rad: float
    heel_table_step_rad: float
    restoring_n_m: tuple[tuple[float, ...], ...]
    event_times_s: tuple[float, ...]
    event_ramps_s: tuple[float, ...]
    sinkage_eq_m: tuple[float, ...]
    heave_mass_kg: float
    heave_stiffness_n_m: float
    heave_damping_n_s_m: float
    y_m: float
    surface_rel_m: float
    water_level_m: float
    container_mass_kg: float
    container_height_m: float
    trolley_height_m: float
    rope_ea_n: float
    rope_damping_ratio: float
    contact_stiffness_n_m: float
    contact_damping_n_s_m: float
    hoist_lag_s: float
    dead_steps: int
    max_speed_m_s: float
    max_accel_m_s2: float
    n_steps: int
    swell_half_step_n_m: tuple[float, ...] | None = None
    swell: SwellComponents | None = None
    #: Added to the initial heel and rate (the swell's steady state at t = 0 if asked for).
    initial_heel_offset_rad: float = 0.0
    initial_rate_offset_rad_s: float = 0.0
    #: Pitch (``[plant] dof = "3dof"``): on, inertia, stiffness ``Delta*g*GML``, damping, the
    #: landing point's ``x - LCF`` and the trim equilibrium of each loading condition.
    pitch: bool = False
    pitch_inertia_kg_m2: float = 1.0
    pitch_stiffness_n_m_rad: float = 0.0
    pitch_damping_n_m_s: float = 0.0
    x_rel_m: float = 0.0
    trim_eq_rad: tuple[float, ...] = ()

    # ------------------------------------------------------------------ static helpers
    def restoring_n_m_at(self, heel_rad: float, condition: int = -1) -> float:
        """Net restoring moment ``Q_j(phi)`` (N*m) of condition ``j`` (table interpolation)."""
        tab = self.restoring_n_m[condition]
        u = (heel_rad - self.heel_table_min_rad) / self.heel_table_step_rad
        i = int(u)
        if i < 0 or i >= len(tab) - 1:
            raise SimulationError(f"heel {math.degrees(heel_rad):.2f} deg is outside the table")
        f = u - i
        return tab[i] + f * (tab[i + 1] - tab[i])

    def static_heel_rad(self, moment_n_m: float = 0.0, condition: int = -1) -> float:
        """Plant's static heel (rad): ``Q_j(phi) = moment_n_m*cos(phi)`` near upright."""

        def fun(p: float) -> float:
            return self.restoring_n_m_at(p, condition) - moment_n_m * math.cos(p)

        return _root_near_upright(fun)

    def contact_lever_m(self, heel_rad: float) -> float:
        """``dz_d/dphi`` (m): the lever of a vertical force at the landing point at a heel."""
        return self.y_m * math.cos(heel_rad) - self.surface_rel_m * math.sin(heel_rad)

    def loaded_static_trim_rad(self, condition: int = -1) -> float:
        """Plant's static trim change (rad) with the container's weight on the deck, 3 DOF.

        ``theta_eq_j + m*g*(x - LCF)/(Delta*g*GML)`` to first order (0 without pitch).
        """
        if not self.pitch:
            return 0.0
        w = self.container_mass_kg * G_M_S2
        return self.trim_eq_rad[condition] + w * self.x_rel_m / self.pitch_stiffness_n_m_rad

    def loaded_static_heel_rad(self, condition: int = -1) -> float:
        """Plant's static heel (rad) with the container's whole weight resting on the deck.

        Solves ``Q_j(phi) = -m*g*dz_d/dphi`` (the contact moment of the plant's kernel) near
        upright.
        """
        w = self.container_mass_kg * G_M_S2

        def fun(p: float) -> float:
            return self.restoring_n_m_at(p, condition) + w * self.contact_lever_m(p)

        return _root_near_upright(fun)

    def restoring_slope_n_m_rad(self, heel_rad: float, condition: int = -1) -> float:
        """``dQ_j/dphi`` (N*m/rad) by a central difference over 0.1 deg."""
        h = math.radians(0.1)
        return (
            self.restoring_n_m_at(heel_rad + h, condition)
            - self.restoring_n_m_at(heel_rad - h, condition)
        ) / (2.0 * h)

    def natural_period_s(self, heel_rad: float, condition: int = -1) -> float:
        """Linear undamped roll period (s) of the plant about ``heel_rad``."""
        c = self.restoring_slope_n_m_rad(heel_rad, condition)
        return 2.0 * math.pi * math.sqrt(self.inertia_kg_m2 / c) if c > 0 else math.inf

    def encoder_position_m(self, rope_length_m: float) -> float:
        """Container bottom height from the drum, compensated for the nominal static stretch."""
        w = self.container_mass_kg * G_M_S2
        return (
            self.trolley_height_m
            - self.container_height_m
            - rope_length_m * (1.0 + w / self.rope_ea_n)
        )


def _root_near_upright(fun: Callable[[float], float]) -> float:
    """The root of ``fun`` within +-30 deg closest to upright (rad)."""
    lo, hi = -math.radians(30.0), math.radians(30.0)
    grid = np.linspace(lo, hi, 601)
    vals = np.array([fun(float(p)) for p in grid])
    idx = np.flatnonzero(np.diff(np.sign(vals)) != 0)
    if idx.size == 0:
        raise SimulationError("no static heel within +-30 deg")
    i = int(idx[np.argmin(np.abs(grid[idx]))])
    return float(brentq(fun, float(grid[i]), float(grid[i + 1]), xtol=1e-13))


@dataclass(frozen=True)
class PlantState:
    """Plant state at step ``step`` (time ``step*dt_s``); see the module docstring."""

    step: int
    heel_rad: float
    roll_rate_rad_s: float
    heave_m: float
    heave_rate_m_s: float
    container_z_m: float
    container_v_m_s: float
    rope_length_m: float
    drum_speed_m_s: float
    #: Speed references waiting out the dead time, oldest first (length ``dead_steps``).
    ref_queue: tuple[float, ...] = ()
    trim_rad: float = 0.0
    trim_rate_rad_s: float = 0.0

    def vector(self) -> list[float]:
        """The 10 continuous states as a list (`STATE_NAMES`)."""
        return [
            self.heel_rad,
            self.roll_rate_rad_s,
            self.heave_m,
            self.heave_rate_m_s,
            self.container_z_m,
            self.container_v_m_s,
            self.rope_length_m,
            self.drum_speed_m_s,
            self.trim_rad,
            self.trim_rate_rad_s,
        ]


#: The continuous states in the order of `PlantState.vector`.
STATE_NAMES: tuple[str, ...] = (
    "heel_rad",
    "roll_rate_rad_s",
    "heave_m",
    "heave_rate_m_s",
    "container_z_m",
    "container_v_m_s",
    "rope_length_m",
    "drum_speed_m_s",
    "trim_rad",
    "trim_rate_rad_s",
)


@dataclass(frozen=True)
class PlantOutputs:
    """Derived quantities at a state (SI)."""

    deck_z_m: float
    deck_v_m_s: float
    gap_m: float
    rel_velocity_m_s: float
    rope_force_n: float
    contact_force_n: float
    encoder_position_m: float


# ---------------------------------------------------------------------------- building
def build_plant(scenario: Scenario) -> PlantParams:
    """Plant parameters for a scenario (the swell is drawn from the scenario's seed).

    Raises
    ------
    ConfigError
        If the step is too large for the stiffest mode or the drive lag, or a condition is
        unstable; with ``dof = "3dof"``, if the ship has no ``kml_m``.
    """
    sc = scenario
    ship = sc.ship
    pc = sc.plant
    c = sc.container
    dt = sc.sim.dt_s
    m = c.mass_kg

    rm = RollModel(ship, sc.roll.params)
    inertia = rm.inertia_kg_m2 * pc.inertia_factor
    b1 = rm.linear_damping_n_m_s * pc.damping_factor
    b2 = rm.quadratic_damping_n_m_s2 * pc.damping_factor

    dkg = (1.0 - pc.gm_factor) * ship.gm_m
    limit = min(HEEL_TABLE_LIMIT_RAD, ship.heel_limit_rad)
    n_half = int(math.floor(limit / HEEL_TABLE_STEP_RAD))
    grid = np.arange(-n_half, n_half + 1) * HEEL_TABLE_STEP_RAD
    ships = [ship]
    for g in sc.gantries:
        ships.append(ships[-1].add_mass(g.mass_kg, g.x_m, g.y_m, g.z_m))
    tables = []
    for s in ships:
        wg = s.displacement_kg * G_M_S2
        q = wg * (s.gz_m(grid) - dkg * np.sin(grid)) - s.heeling_moment_n_m * np.cos(grid)
        tables.append(tuple(float(v) for v in q))
    t0 = ship.draft_m
    sinkage_eq = tuple(float(s.draft_m - t0) for s in ships)

    pitch: dict[str, object] = {}
    if pc.dof == "3dof":
        mo = ship_motions(ship, pc.motion_params())
        trim0 = ship.static_trim_rad
        pitch = {
            "pitch": True,
            "pitch_inertia_kg_m2": mo.pitch_inertia_kg_m2,
            "pitch_stiffness_n_m_rad": mo.pitch_stiffness_n_m_rad,
            "pitch_damping_n_m_s": mo.pitch_damping_n_m_s,
            "x_rel_m": c.x_m - mo.lcf_m,
            "trim_eq_rad": tuple(float(s.static_trim_rad - trim0) for s in ships),
        }

    kh = ship.water_density_kg_m3 * G_M_S2 * ship.waterplane_area_m2
    mh = (1.0 + pc.heave_added_mass_fraction) * ship.displacement_kg
    ch = 2.0 * pc.heave_damping_ratio * math.sqrt(mh * kh)

    # stiffest mode: the container on rope and contact together, rope at its start length
    z0 = sc.initial_deck_height_m() + c.start_height_m
    w = m * G_M_S2
    l0 = (pc.trolley_height_m - z0 - c.height_m) / (1.0 + w / pc.rope_ea_n)
    omega = math.sqrt((pc.contact_stiffness_n_m + pc.rope_ea_n / l0) / m)
    if omega * dt > MAX_OMEGA_DT:
        raise ConfigError(
            f"sim.dt_s: {dt:g} s is too large for the stiffest mode (container on rope and "
            f"contact, {omega / (2 * math.pi):.1f} Hz): need omega*dt <= {MAX_OMEGA_DT}, i.e. "
            f"dt_s <= {MAX_OMEGA_DT / omega:.3g} s"
        )
    if dt > pc.hoist_lag_s:
        raise ConfigError(
            f"sim.dt_s: {dt:g} s exceeds plant.hoist_lag_s = {pc.hoist_lag_s:g} s (need dt <= lag)"
        )
    n_steps = int(math.ceil(sc.sim.duration_s / dt - 1e-9))

    swell_series = None
    comps = None
    offsets = (0.0, 0.0)
    if sc.swell.enabled:
        phi_s = float(ship.static_heel_rad(0.0))
        # the plant's linear restoring slope at the booked static heel
        h = math.radians(0.1)
        i0 = (phi_s - grid[0]) / HEEL_TABLE_STEP_RAD
        slope = (
            np.interp(i0 + h / HEEL_TABLE_STEP_RAD, np.arange(grid.size), tables[0])
            - np.interp(i0 - h / HEEL_TABLE_STEP_RAD, np.arange(grid.size), tables[0])
        ) / (2 * h)
        rng = np.random.default_rng([sc.sim.seed, sc.swell.seed_offset])
        comps = make_swell_components(
            peak_period_s=sc.swell.peak_period_s,
            gamma=sc.swell.gamma,
            n_components=sc.swell.n_components,
            min_frequency_factor=sc.swell.min_frequency_factor,
            max_frequency_factor=sc.swell.max_frequency_factor,
            inertia_kg_m2=inertia,
            stiffness_n_m_rad=float(slope),
            damping_n_m_s=b1,
            rng=rng,
            significant_roll_rad=sc.swell.significant_roll_rad,
            significant_moment_n_m=sc.swell.moment_amplitude_n_m,
        )
        t_half = np.arange(2 * n_steps + 3) * (0.5 * dt)
        swell_series = tuple(float(v) for v in comps.moment_n_m(t_half))
        if sc.swell.steady_start:
            offsets = comps.steady_response(0.0)

    return PlantParams(
        dt_s=dt,
        inertia_kg_m2=inertia,
        linear_damping_n_m_s=b1,
        quadratic_damping_n_m_s2=b2,
        heel_table_min_rad=float(grid[0]),
        heel_table_step_rad=HEEL_TABLE_STEP_RAD,
        restoring_n_m=tuple(tables),
        event_times_s=tuple(g.time_s for g in sc.gantries),
        event_ramps_s=tuple(g.ramp_s for g in sc.gantries),
        sinkage_eq_m=sinkage_eq,
        heave_mass_kg=mh,
        heave_stiffness_n_m=kh,
        heave_damping_n_s_m=ch,
        y_m=c.y_m,
        surface_rel_m=c.surface_height_m - t0,
        water_level_m=sc.sim.water_level_m,
        container_mass_kg=m,
        container_height_m=c.height_m,
        trolley_height_m=pc.trolley_height_m,
        rope_ea_n=pc.rope_ea_n,
        rope_damping_ratio=pc.rope_damping_ratio,
        contact_stiffness_n_m=pc.contact_stiffness_n_m,
        contact_damping_n_s_m=2.0
        * pc.contact_damping_ratio
        * math.sqrt(pc.contact_stiffness_n_m * m),
        hoist_lag_s=pc.hoist_lag_s,
        dead_steps=int(round(pc.hoist_dead_time_s / dt)),
        max_speed_m_s=sc.hoist.max_speed_m_s,
        max_accel_m_s2=sc.hoist.max_accel_m_s2,
        n_steps=n_steps,
        swell_half_step_n_m=swell_series,
        swell=comps,
        initial_heel_offset_rad=offsets[0],
        initial_rate_offset_rad_s=offsets[1],
        **pitch,  # type: ignore[arg-type]
    )


def initial_state(scenario: Scenario, params: PlantParams) -> PlantState:
    """The state at t = 0.

    The ship at the scenario's heel and rate (plus the swell's linear steady state if asked for),
    heave at rest at the booked draft; the container hanging at rest ``start_height_m`` above
    the landing surface with the rope statically stretched; the drive at rest.
    """
    sc = scenario
    z0 = sc.initial_deck_height_m() + sc.container.start_height_m
    w = params.container_mass_kg * G_M_S2
    l0 = (params.trolley_height_m - z0 - params.container_height_m) / (1.0 + w / params.rope_ea_n)
    return PlantState(
        step=0,
        heel_rad=sc.initial_heel_rad + params.initial_heel_offset_rad,
        roll_rate_rad_s=sc.roll.initial_rate_rad_s + params.initial_rate_offset_rad_s,
        heave_m=0.0,
        heave_rate_m_s=0.0,
        container_z_m=z0,
        container_v_m_s=0.0,
        rope_length_m=l0,
        drum_speed_m_s=0.0,
        ref_queue=(0.0,) * params.dead_steps,
    )


# ---------------------------------------------------------------------------- the kernel
class _Kernel:
    """RK4 stepper with every parameter bound as a local (built once per `PlantParams`)."""

    def __init__(self, P: PlantParams) -> None:
        g = G_M_S2
        inv_i = 1.0 / P.inertia_kg_m2
        b1, b2 = P.linear_damping_n_m_s, P.quadratic_damping_n_m_s2
        h0, inv_h = P.heel_table_min_rad, 1.0 / P.heel_table_step_rad
        tabs = P.restoring_n_m
        tab0 = tabs[0]
        ntab = len(tab0)
        ev = tuple(zip(P.event_times_s, P.event_ramps_s, range(1, len(tabs)), strict=True))
        seq = P.sinkage_eq_m
        kh, ch, inv_mh = P.heave_stiffness_n_m, P.heave_damping_n_s_m, 1.0 / P.heave_mass_kg
        y, zrel, wl = P.y_m, P.surface_rel_m, P.water_level_m
        m = P.container_mass_kg
        inv_m = 1.0 / m
        top_h = P.trolley_height_m - P.container_height_m
        ea, zr = P.rope_ea_n, P.rope_damping_ratio
        kc, cc = P.contact_stiffness_n_m, P.contact_damping_n_s_m
        inv_lag, amax = 1.0 / P.hoist_lag_s, P.max_accel_m_s2
        dt = P.dt_s
        sw = P.swell_half_step_n_m
        nsw = len(sw) if sw is not None else 0

        pitch = P.pitch
        teq = P.trim_eq_rad if pitch else (0.0,) * len(tabs)
        xr = P.x_rel_m
        inv_ip = 1.0 / P.pitch_inertia_kg_m2
        kp, cp = P.pitch_stiffness_n_m_rad, P.pitch_damping_n_m_s

        def restoring(phi: float, t: float) -> tuple[float, float, float]:
            u = (phi - h0) * inv_h
            i = int(u)
            if i < 0 or i >= ntab - 1:
                raise SimulationError(
                    f"heel {math.degrees(phi):.2f} deg at t = {t:.3f} s is outside the plant's "
                    "GZ table (the ship capsized or the run diverged)"
                )
            f = u - i
            q = tab0[i] + f * (tab0[i + 1] - tab0[i])
            s_eq = 0.0
            th_eq = 0.0
            for t_ev, ramp, j in ev:
                if t < t_ev:
                    break
                a = 1.0 if (ramp <= 0.0 or t >= t_ev + ramp) else (t - t_ev) / ramp
                tj, tp = tabs[j], tabs[j - 1]
                q += a * (tj[i] + f * (tj[i + 1] - tj[i]) - tp[i] - f * (tp[i + 1] - tp[i]))
                s_eq += a * (seq[j] - seq[j - 1])
                th_eq += a * (teq[j] - teq[j - 1])
            return q, s_eq, th_eq

        def contact(zc: float, vc: float, rl: float, vh: float, zd: float, vd: float) -> tuple:
            gap = zc - zd
            fc = 0.0
            if gap < 0.0:
                fc = -kc * gap - cc * (vc - vd)
                if fc < 0.0:
                    fc = 0.0
            e = top_h - zc - rl
            tr = 0.0
            if e > 0.0:
                k = ea / rl
                tr = k * e + 2.0 * zr * math.sqrt(k * m) * (vh - vc)
                if tr < 0.0:
                    tr = 0.0
            return gap, tr, fc

        def forces(
            phi: float,
            p: float,
            s: float,
            sd: float,
            zc: float,
            vc: float,
            rl: float,
            vh: float,
            th: float = 0.0,
            q_th: float = 0.0,
        ) -> tuple[float, float, float, float, float]:
            cphi, sphi = math.cos(phi), math.sin(phi)
            if pitch:
                cth, sth = math.cos(th), math.sin(th)
                roll_part = zrel * cphi + y * sphi
                zd = wl - s - xr * sth + cth * roll_part
                vd = -sd + cth * (y * cphi - zrel * sphi) * p - (xr * cth + sth * roll_part) * q_th
            else:
                zd = wl - s + zrel * cphi + y * sphi
                vd = -sd + (y * cphi - zrel * sphi) * p
            gap, tr, fc = contact(zc, vc, rl, vh, zd, vd)
            return zd, vd, gap, tr, fc

        def deriv(x: list[float], t: float, msw: float, u: float) -> list[float]:
            phi, p, s, sd, zc, vc, rl, vh, th, q_th = x
            if rl <= 0.0:
                raise SimulationError(f"rope length {rl:.3f} m at t = {t:.3f} s is not positive")
            _, _, _, tr, fc = forces(phi, p, s, sd, zc, vc, rl, vh, th, q_th)
            q, s_eq, th_eq = restoring(phi, t)
            lever = y * math.cos(phi) - zrel * math.sin(phi)
            if pitch:
                cth, sth = math.cos(th), math.sin(th)
                lever_th = -(xr * cth + sth * (zrel * math.cos(phi) + y * math.sin(phi)))
                lever = cth * lever
                thdd = (-fc * lever_th - kp * (th - th_eq) - cp * q_th) * inv_ip
            else:
                thdd = 0.0
            pd = (msw - fc * lever - q - b1 * p - b2 * p * abs(p)) * inv_i
            sdd = (fc - kh * (s - s_eq) - ch * sd) * inv_mh
            ac = (tr + fc) * inv_m - g
            a = (u - vh) * inv_lag
            if a > amax:
                a = amax
            elif a < -amax:
                a = -amax
            return [p, pd, sd, sdd, vc, ac, -vh, a, q_th, thdd]

        def rk4(x: list[float], k: int, u: float) -> list[float]:
            t = k * dt
            if nsw:
                j = 2 * k
                if j + 2 >= nsw:
                    j = nsw - 3
                m0, m1, m2 = sw[j], sw[j + 1], sw[j + 2]  # type: ignore[index]
            else:
                m0 = m1 = m2 = 0.0
            hdt = 0.5 * dt
            k1 = deriv(x, t, m0, u)
            k2 = deriv([a + hdt * b for a, b in zip(x, k1, strict=True)], t + hdt, m1, u)
            k3 = deriv([a + hdt * b for a, b in zip(x, k2, strict=True)], t + hdt, m1, u)
            k4 = deriv([a + dt * b for a, b in zip(x, k3, strict=True)], t + dt, m2, u)
            d6 = dt / 6.0
            return [
                a + d6 * (b1_ + 2.0 * b2_ + 2.0 * b3_ + b4_)
                for a, b1_, b2_, b3_, b4_ in zip(x, k1, k2, k3, k4, strict=True)
            ]

        self.forces: Callable[..., tuple[float, float, float, float, float]] = forces
        self.rk4: Callable[[list[float], int, float], list[float]] = rk4
        self.deriv = deriv
        self.swell = (lambda k: sw[min(2 * k, nsw - 1)]) if nsw else (lambda k: 0.0)  # type: ignore[index]


_KERNELS: weakref.WeakKeyDictionary[PlantParams, _Kernel] = weakref.WeakKeyDictionary()


def kernel(params: PlantParams) -> _Kernel:
    """The (cached) RK4 kernel of ``params``."""
    k = _KERNELS.get(params)
    if k is None:
        k = _Kernel(params)
        _KERNELS[params] = k
    return k


def clip_reference(u: float, params: PlantParams) -> float:
    """The drive accepts references within ``+-max_speed_m_s`` (non-finite -> 0)."""
    if not math.isfinite(u):
        return 0.0
    return min(max(u, -params.max_speed_m_s), params.max_speed_m_s)


def transition(state: PlantState, hoist_speed_ref_m_s: float, params: PlantParams) -> PlantState:
    """Advance the plant by one step ``params.dt_s`` (pure: returns a new state).

    Parameters
    ----------
    state : PlantState
        The state at step ``k``.
    hoist_speed_ref_m_s : float
        Speed reference sent to the drive at this step, m/s, positive up; clipped to the drive's
        speed limit and delayed by the dead time.
    params : PlantParams
        Frozen parameters.

    Raises
    ------
    SimulationError
        If the heel leaves the GZ table or the rope length is no longer positive.
    """
    u = clip_reference(hoist_speed_ref_m_s, params)
    if params.dead_steps:
        applied = state.ref_queue[0]
        queue = state.ref_queue[1:] + (u,)
    else:
        applied, queue = u, ()
    phi, p, s, sd, zc, vc, rl, vh, th, q_th = kernel(params).rk4(
        state.vector(), state.step, applied
    )
    return PlantState(
        state.step + 1,
        phi,
        p,
        s,
        sd,
        zc,
        vc,
        rl,
        vh,
        ref_queue=queue,
        trim_rad=th,
        trim_rate_rad_s=q_th,
    )


def outputs(state: PlantState, params: PlantParams) -> PlantOutputs:
    """Deck height and speed, gap, relative velocity, rope and contact force at a state."""
    zd, vd, gap, tr, fc = kernel(params).forces(*state.vector())
    return PlantOutputs(
        deck_z_m=zd,
        deck_v_m_s=vd,
        gap_m=gap,
        rel_velocity_m_s=state.container_v_m_s - vd,
        rope_force_n=tr,
        contact_force_n=fc,
        encoder_position_m=params.encoder_position_m(state.rope_length_m),
    )
