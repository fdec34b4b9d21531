"""The closed loop: plant + sensors + a `HoistController`, and its result (`SimResult`).

`run` integrates the plant (`sim.plant`) at ``sim.dt_s`` and calls the controller every
``sim.control_period_s`` (an integer number of plant steps) with a `Measurement` from
`sim.sensors`; the command's speed reference is held until the next tick (zero-order hold),
then delayed and lagged by the plant's drive. Each command is checked against the hoist's
limits (finite, ``|u| <= v_max``, ``|du| <= a_max*period``, and, for a controller with a jerk
limit, ``|du_k - du_{k-1}| <= j_max*period**2``): violations are counted in the metrics and the
reference is clipped to the speed limit before it reaches the drive.

The scenario's ``[faults]`` (`sim.faults`) act between the sensors and the controller (the
measurement), between the controller and the drive (saturation, stuck drive, a slower drive
from a given time on) and inside the MPC (a `sim.faults.FaultyBackend` around its QP backend,
removed again when the run ends).

The deck scanner (`sim.deck_scanner`, ``[deck_scanner]``; fitted by default: it is part of the
standard sensor set) adds its latest delivered scan to each measurement (``scan_y_m``,
``scan_z_m``, ``scan_time_s``), its own faults applied; ``enabled = false`` gives the
laser-only measurements (scan fields ``None``). The baselines ignore the scan.

Announced loads (``[[gantry]]`` with ``announced = true``) go through a ship-state service
(`controller.ship_state.ShipStateService`) to a controller that takes known moments
(``set_known_moments``, the MPC): before the run it gets their heeling moment over the run
(`announced_moments`) and keeps it. Without announced loads the controller is left as it is.

`make_controller` builds the controllers by name: ``"static"`` and ``"reactive"`` (the
baselines of `sim.baselines`) and ``"mpc"`` (`controller.LandingMPC`, built from the
scenario's `LandingTask` by `sim.task.mpc_from_task`). The MPC's QP is bounded by its
iteration budget, not by wall time (`sim.task.budget_backend`; ``[sim] solver_deadline``), so a
run gives the same landing on a loaded machine as on an idle one
(``tests/sim/test_determinism_under_load.py``).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from controller.interface import Command, HoistController, Measurement, Phase
from controller.ship_state import DeckPoint, MomentSchedule, ShipStateService, TransferKind
from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError
from ship_model.motions import ship_motions
from sim.baselines import ReactiveBaseline, StaticBaseline
from sim.deck_scanner import DeckScanner, deck_scanner
from sim.faults import (
    FaultConfig,
    FaultInjector,
    FaultyBackend,
    install_solver_faults,
    uninstall_solver_faults,
)
from sim.metrics import Metrics, compute_metrics, with_transfer_roll
from sim.plant import PlantParams, build_plant, initial_state, kernel
from sim.plant_jit import RECORD_ROWS

if TYPE_CHECKING:
    from sim.plant_jit import CompiledKernel
from sim.provenance import provenance, scenario_config
from sim.scenario import Scenario
from sim.sensors import Sensors
from sim.serialize import json_safe
from sim.task import NO_TIME_LIMIT_S, LandingTask, mpc_from_task

__all__ = ["CONTROLLERS", "SimResult", "announced_moments", "make_controller", "run"]

logger = logging.getLogger(__name__)

#: Controller names understood by `make_controller` (and the CLI).
CONTROLLERS: tuple[str, ...] = ("mpc", "static", "reactive")

#: Plant series recorded at every plant step (name -> meaning).
SERIES: dict[str, str] = {
    "t_s": "time, s",
    "heel_rad": "heel, rad",
    "roll_rate_rad_s": "roll rate, rad/s",
    "heave_m": "parallel sinkage, m (+ deeper)",
    "container_z_m": "container bottom height above the gantry base, m",
    "container_v_m_s": "container vertical speed, m/s",
    "rope_length_m": "unstretched rope length, m",
    "drum_speed_m_s": "drum speed, m/s (+ hoisting)",
    "drive_ref_m_s": "speed reference reaching the drive (after the dead time), m/s",
    "deck_z_m": "landing surface height above the gantry base, m",
    "deck_v_m_s": "landing surface vertical speed, m/s",
    "gap_m": "container bottom minus landing surface, m",
    "rel_velocity_m_s": "container minus deck vertical speed, m/s",
    "rope_force_n": "rope force, N",
    "contact_force_n": "contact force, N",
    "encoder_position_m": "hoist encoder's container height (true, before noise), m",
    "swell_moment_n_m": "swell roll moment, N*m",
    "trim_rad": "trim change from the booked condition, rad (+ bow down; 0 unless 3 DOF)",
}


#: Wall-clock keys of `SimResult.to_dict` (left out with ``timing=False``).
_TIMING_KEYS = ("wall_time_s", "step_time_us", "solve_time_us", "step_time_all_us")
_TIMING_TICKS = ("step_time_s", "solve_time_s", "wall_time_s")


@dataclass(frozen=True, eq=False)
class SimResult:
    """Outcome of one closed-loop run (frozen; arrays read-only).

    Attributes
    ----------
    scenario, controller : str
        Names.
    metrics : Metrics
        See `sim.metrics`.
    series : Mapping[str, ndarray]
        Plant series per plant step (`SERIES`), shape (n_steps + 1,).
    ticks : Mapping[str, ndarray]
        Per controller tick: ``t_s``, ``step`` (plant step), ``hoist_speed_ref_m_s``, ``phase``,
        ``status``, ``flags`` (`controller.interface.StepFlag` bits, 0 for controllers without),
        ``fallback``, ``step_time_s``, ``solve_time_s``, ``iterations`` (of the QP solve),
        ``wall_time_s`` (the sim's own timing of ``step()``), ``gap_meas_m``.
    dt_s, control_period_s, wall_time_s : float
        Plant step, controller period and the run's wall time, s.
    info : Mapping[str, Any]
        The plant's reference figures (roll period, static heels) and what happened in the run
        (first phase change, faults injected); ``gantry_loads`` holds the scenario's other
        gantries' loads, one dict each with ``time_s``, ``ramp_s``, ``mass_kg`` (negative:
        discharged) and ``y_m``, in time order.
    provenance : Mapping[str, Any]
        Seed, version, commit and the resolved configuration (`sim.provenance`).
    """

    scenario: str
    controller: str
    metrics: Metrics
    series: Mapping[str, np.ndarray]
    ticks: Mapping[str, np.ndarray]
    dt_s: float
    control_period_s: float
    wall_time_s: float
    info: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(
        self, *, series: bool = False, series_every_s: float = 0.05, timing: bool = True
    ) -> dict[str, Any]:
        """JSON-ready dict: names, metrics (flattened keys the CLI promises) and optionally the
        series decimated to ``series_every_s``.

        ``timing=False`` leaves out every wall-clock figure (``wall_time_s``, ``step_time_us``,
        ``solve_time_us``, ``step_time_all_us`` and the per-tick times): what remains is a pure
        function of the scenario, its seed and the controller (bit-identical between runs).
        """
        m = self.metrics.to_dict()
        d: dict[str, Any] = {
            "scenario": self.scenario,
            "controller": self.controller,
            "dt_s": self.dt_s,
            "control_period_s": self.control_period_s,
            "wall_time_s": self.wall_time_s,
            **m,
            "info": json_safe(self.info),
            "provenance": json_safe(self.provenance),
        }
        if not timing:
            for key in _TIMING_KEYS:
                d.pop(key, None)
        if series:
            every = max(1, int(round(series_every_s / self.dt_s)))
            d["series"] = {k: json_safe(v[::every]) for k, v in self.series.items()}
            d["ticks"] = {
                k: json_safe(v) for k, v in self.ticks.items() if timing or k not in _TIMING_TICKS
            }
        return d

    def to_json(self, path: str | os.PathLike[str] | None = None, **kwargs: Any) -> str:
        """The `to_dict` as JSON text; written to ``path`` if given."""
        text = json.dumps(self.to_dict(**kwargs), indent=2, allow_nan=False)
        if path is not None:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
        return text


def make_controller(name: str, scenario: Scenario, *, prior: Any = None) -> HoistController:
    """Build a controller by name for a scenario.

    Parameters
    ----------
    name : str
        ``"static"``, ``"reactive"`` or ``"mpc"``.
    scenario : Scenario
        Its `Scenario.task` (and baseline tables / ``[controller]`` table) configure it.
    prior : optional
        The MPC's prior (`controller.LandingMPC`'s argument: what earlier landings
        identified); the baselines take none (ignored).

    Raises
    ------
    ConfigError
        For an unknown name or a bad ``[controller]`` table (naming the scenario's file, if
        it came from one, and ``controller.<key>``).
    """
    task = scenario.task()
    if name == "static":
        return StaticBaseline(task, scenario.static_baseline)
    if name == "reactive":
        return ReactiveBaseline(task, scenario.reactive_baseline)
    if name == "mpc":
        try:
            return _make_mpc(scenario, task, prior)
        except ConfigError as exc:  # name the scenario's file, as its loader does
            if scenario.source is None:
                raise
            raise ConfigError(f"{scenario.source}: {exc}") from exc
    raise ConfigError(f"controller: {name!r} is not one of {', '.join(CONTROLLERS)}")


def _make_mpc(scenario: Scenario, task: LandingTask, prior: Any = None) -> HoistController:
    """`mpc_from_task`, once the ``[controller]`` table's period (if any) is the sim's; its QP
    bounded by iterations (`sim.task.NO_TIME_LIMIT_S`, as `budget_backend`) unless ``[sim]
    solver_deadline = "wall_clock"``."""
    dt = scenario.controller.get("dt_s")
    period = scenario.sim.control_period_s
    if dt is not None and (
        isinstance(dt, bool) or not isinstance(dt, int | float) or abs(dt - period) > 1e-9
    ):
        raise ConfigError(
            f"controller.dt_s: {dt!r} s differs from sim.control_period_s = {period:g} s (the "
            "simulator calls the controller every control period; leave controller.dt_s out "
            "to take it from [sim])"
        )
    # (the budget is given at construction: one backend and one representative solve)
    budget = scenario.sim.solver_deadline == "budget"
    return mpc_from_task(task, solver_time_limit_s=NO_TIME_LIMIT_S if budget else None, prior=prior)


def announced_moments(scenario: Scenario) -> MomentSchedule | None:
    """The heeling moment of the scenario's announced gantry loads over its duration, from
    the ship's condition at the start (each load as the crane ``gantry[i]``); None if none
    is announced. Also the deck's rise at the landing point (their heave, and with
    ``[plant] dof = "3dof"`` their trim: the roll plant keeps the ship level in trim), through
    the plant's heave and pitch modes (`controller.ship_state.DeckPoint`)."""
    loads = [(i, g) for i, g in enumerate(scenario.gantries) if g.announced]
    if not loads:
        return None
    service = ShipStateService.for_ship(scenario.ship)
    for i, g in loads:
        service.announce(
            crane=f"gantry[{i}]",
            start_s=g.time_s,
            duration_s=g.ramp_s,
            mass_kg=abs(g.mass_kg),
            x_m=g.x_m,
            y_m=g.y_m,
            z_m=g.z_m,
            kind=TransferKind.LOAD if g.mass_kg > 0.0 else TransferKind.DISCHARGE,
        )
    three = scenario.plant.dof == "3dof"
    motions = None
    if scenario.ship.kml_m is not None:  # (the heave's mass and damping: `ship_motions`)
        motions = ship_motions(scenario.ship, scenario.plant.motion_params())
    deck = DeckPoint.from_ship(scenario.ship, scenario.container.x_m, motions=motions, trim=three)
    return service.moment_schedule(0.0, max(scenario.sim.duration_s, 0.0), deck_point=deck)


def run(
    scenario: Scenario,
    controller: HoistController,
    *,
    controller_name: str | None = None,
    params: PlantParams | None = None,
    faults: FaultConfig | None = None,
    stop_after_contact_s: float | None = None,
    progress: Callable[[float], object] | None = None,
    transfer_roll: bool = True,
) -> SimResult:
    """Run one closed-loop landing.

    Parameters
    ----------
    scenario : Scenario
        The scenario (plant, sensors, timing).
    controller : HoistController
        Any controller; ``reset()`` is called first.
    controller_name : str, optional
        Name for the result (default: the controller's class name).
    params : PlantParams, optional
        Prebuilt plant parameters (default: `build_plant(scenario)`).
    faults : FaultConfig, optional
        Faults to inject (default: the scenario's ``[faults]``).
    stop_after_contact_s : float, optional
        End the run this long after the first contact (default: run the scenario's duration).
    progress : callable, optional
        Called after every control tick with the simulated time reached, s (a progress bar's
        hook; outside the timed ``step()``).
    transfer_roll : bool
        Whether the metrics get the roll the transfer caused (`sim.metrics.with_transfer_roll`:
        the free twin, about 0.2 s a landing); False leaves ``caused_roll_deg``,
        ``free_roll_deg``, ``heel_change_deg`` and ``caused_roll_fraction`` nan (default True).

    Returns
    -------
    SimResult

    Raises
    ------
    SimulationError
        If the plant leaves its valid range.
    """
    wall0 = time.perf_counter()
    sc = scenario
    P = build_plant(sc) if params is None else params
    loop = _PlantLoop(sc, P, sc.faults if faults is None else faults, stop_after_contact_s)
    ticks = _TickLog()
    jmax = _jerk_limit_m_s3(controller)
    check = _CommandCheck(P.max_speed_m_s, P.max_accel_m_s2, sc.sim.control_period_s, jmax)
    installed = loop.install_solver_faults(controller)
    known = announced_moments(sc)
    set_known = getattr(controller, "set_known_moments", None)
    if known is not None and callable(set_known):
        set_known(known)
    n_held = min(
        loop.n_ticks, int(round(sc.sim.observe_before_descent_s / sc.sim.control_period_s))
    )
    observe = getattr(controller, "observe", None)
    try:
        controller.reset()
        for i in range(n_held):  # the hoist held before the descent ([sim] observe_before_...)
            if callable(observe):
                observe(loop.measure(i))
            loop.advance(check.limit(i, 0.0))
        check.first_commanded = n_held
        for i in range(n_held, loop.n_ticks):
            meas = loop.measure(i)
            w0 = time.perf_counter()
            cmd = controller.step(meas)
            wall = time.perf_counter() - w0
            u = check.limit(i, cmd.hoist_speed_ref_m_s)
            ticks.append(loop.k * loop.dt_s, loop.k, u, cmd, wall, meas)
            loop.advance(u)
            if progress is not None:
                progress(loop.k * loop.dt_s)
            if loop.stop_reached():
                break
    finally:
        if installed is not None and getattr(controller, "backend", None) is installed:
            uninstall_solver_faults(controller)
    series = loop.series()
    tick_arrays = ticks.arrays()
    phi_final = P.loaded_static_heel_rad(condition=-1)
    period = P.natural_period_s(phi_final, condition=-1)
    metrics = _metrics(
        sc,
        series,
        tick_arrays,
        check,
        phi_final,
        period,
        n_held * loop.dt_s * loop.steps_per_control,
    )
    if transfer_roll:
        metrics = with_transfer_roll(
            metrics, params=P, scenario=sc, series=series, roll_period_s=period
        )
    return SimResult(
        scenario=sc.name,
        controller=controller_name or type(controller).__name__,
        metrics=metrics,
        series=MappingProxyType(series),
        ticks=MappingProxyType(tick_arrays),
        dt_s=P.dt_s,
        control_period_s=sc.sim.control_period_s,
        wall_time_s=time.perf_counter() - wall0,
        info=_info(sc, P, tick_arrays, loop, installed, jmax, period),
        provenance=provenance(seed=sc.sim.seed, config=scenario_config(sc, controller)),
    )


class _PlantLoop:
    """The plant, its sensors and the run's faults, advanced one control period at a time.

    Every plant step is recorded (`SERIES`); ``k`` is the current plant step, ``x`` the
    plant's state vector there. One use: built at the start of a run.
    """

    def __init__(
        self,
        sc: Scenario,
        P: PlantParams,
        fcfg: FaultConfig,
        stop_after_contact_s: float | None,
    ) -> None:
        K = kernel(P)
        self.dt_s = P.dt_s
        self.max_speed_m_s = P.max_speed_m_s
        self.steps_per_control = spc = sc.sim.steps_per_control
        self.n_ticks = P.n_steps // spc
        self.n = n = self.n_ticks * spc + 1
        self.sensors = Sensors(
            sc.sensors, dt_s=P.dt_s, duration_s=sc.sim.duration_s, seed=sc.sim.seed
        )
        self.faults = fcfg
        #: The deck scanner, or None (``[deck_scanner] enabled = false``).
        self.scanner: DeckScanner | None = (
            deck_scanner(sc, fcfg) if sc.deck_scanner.enabled else None
        )
        self.injector: FaultInjector | None = None
        if fcfg.active:
            self.injector = FaultInjector(
                fcfg,
                dt_s=P.dt_s,
                control_period_s=sc.sim.control_period_s,
                n_ticks=self.n_ticks,
                seed=sc.sim.seed,
            )
        self._rk4 = K.rk4
        self._k_drive = n + 1  # plant step from which the faulted drive acts
        self._rk4_faulted = None
        P_drive = None
        if self.injector is not None and fcfg.drive_faulted:
            self._k_drive = int(math.ceil(fcfg.drive_fault_start_s / P.dt_s - 1e-9))
            P_drive = dataclasses.replace(
                P,
                hoist_lag_s=P.hoist_lag_s * fcfg.drive_lag_factor,
                max_accel_m_s2=P.max_accel_m_s2 * fcfg.drive_accel_factor,
            )
            self._rk4_faulted = kernel(P_drive).rk4
        #: the compiled kernel (``[sim] plant_kernel = "compiled"``), or None
        self._jit: CompiledKernel | None = None
        if sc.sim.plant_kernel == "compiled":
            from sim.plant_jit import compiled_kernel

            self._jit = compiled_kernel(P, P_drive)
        self._ua = np.zeros(self.steps_per_control)
        self._stop_steps = (
            None
            if stop_after_contact_s is None
            else int(math.ceil(max(0.0, stop_after_contact_s) / P.dt_s))
        )
        self._rec_array = np.zeros((len(RECORD_ROWS), n))
        self.rec, self._record = _recorder(P, K, self._rec_array)
        #: what the sensors read, per plant step
        self.hist = {
            "gap_m": self.rec["gap_m"],
            "encoder_position_m": self.rec["encoder_position_m"],
            "drum_speed_m_s": self.rec["drum_speed_m_s"],
            "rope_force_n": self.rec["rope_force_n"],
            "heel_rad": self.rec["heel_rad"],
        }
        st = initial_state(sc, P)
        self.x = st.vector()
        self._x_array = np.array(self.x, dtype=float)
        self.queue: deque[float] = deque(st.ref_queue)
        self._record(0, self.x, 0.0)
        self.k = 0
        self.contact_step: int | None = None

    def install_solver_faults(self, controller: HoistController) -> FaultyBackend | None:
        """Wrap the controller's QP backend if the faults include the solver's; the wrapper."""
        inj = self.injector
        if inj is not None and self.faults.solver_fault != "none":
            if install_solver_faults(controller, inj):
                return controller.backend  # type: ignore[attr-defined, no-any-return]
        return None

    def measure(self, i: int) -> Measurement:
        """The measurement at controller tick ``i`` (plant step ``k``), faults applied."""
        inj = self.injector
        if inj is None:
            m = self.sensors.measure(self.k, self.hist)
        else:
            m = inj.measure(i, self.k, self.sensors, self.hist)
        if self.scanner is None:
            return m
        scan = self.scanner.scan(self.k, self.rec)
        return dataclasses.replace(m, scan_y_m=scan.y_m, scan_z_m=scan.z_m, scan_time_s=scan.time_s)

    def advance(self, u_m_s: float) -> None:
        """Hold the reference ``u_m_s`` over one control period (the drive's faults and dead
        time between it and the plant), recording every plant step and the first contact."""
        if self._jit is not None:
            self._advance_compiled(u_m_s)
            return
        inj, queue, record, gap = self.injector, self.queue, self._record, self.rec["gap_m"]
        rk4, rk4_faulted, k_drive = self._rk4, self._rk4_faulted, self._k_drive
        dt, vmax = self.dt_s, self.max_speed_m_s
        x, k, contact_step = self.x, self.k, self.contact_step
        for _sub in range(self.steps_per_control):
            ud = u_m_s if inj is None else inj.drive_reference(k * dt, u_m_s, vmax)
            if queue:
                queue.append(ud)
                ua = queue.popleft()
            else:
                ua = ud
            x = rk4(x, k, ua) if k < k_drive else rk4_faulted(x, k, ua)  # type: ignore[misc]
            k += 1
            record(k, x, ua)
            if contact_step is None and gap[k] <= 0.0:
                contact_step = k
        self.x, self.k, self.contact_step = x, k, contact_step

    def _advance_compiled(self, u_m_s: float) -> None:
        """`advance` on the compiled kernel: the drive's references of the period first (the
        faults and the dead time, in Python), then the period's plant steps in one call."""
        inj, queue, ua = self.injector, self.queue, self._ua
        dt, vmax, k = self.dt_s, self.max_speed_m_s, self.k
        for i in range(ua.shape[0]):
            ud = u_m_s if inj is None else inj.drive_reference((k + i) * dt, u_m_s, vmax)
            if queue:
                queue.append(ud)
                ua[i] = queue.popleft()
            else:
                ua[i] = ud
        x = self._x_array
        k, contact = self._jit.advance(x, k, ua, self._rec_array, self._k_drive)  # type: ignore[union-attr]
        self.k = k
        if self.contact_step is None and contact >= 0:
            self.contact_step = contact

    def stop_reached(self) -> bool:
        """Whether the run has gone ``stop_after_contact_s`` past the first contact."""
        return (
            self._stop_steps is not None
            and self.contact_step is not None
            and self.k - self.contact_step >= self._stop_steps
        )

    @property
    def stopped_early(self) -> bool:
        return self.k + 1 < self.n

    def series(self) -> dict[str, np.ndarray]:
        """The recorded series as read-only arrays, up to the last simulated step."""
        end = self.k + 1
        return {key: _ro(np.array(v[:end], dtype=float)) for key, v in self.rec.items()}


def _recorder(
    P: PlantParams, K: Any, rec_array: np.ndarray
) -> tuple[dict[str, np.ndarray], Callable[[int, list[float], float], None]]:
    """The `SERIES` as the rows of ``rec_array`` (`sim.plant_jit.RECORD_ROWS`, one column per
    plant step) and the function that fills step ``k`` from the state vector ``x`` and the
    reference ``ua`` acting on the drive (the reference kernel's; the compiled kernel fills
    the same rows itself)."""
    rec: dict[str, np.ndarray] = {name: rec_array[RECORD_ROWS.index(name)] for name in SERIES}
    r_t, r_phi, r_p, r_s = rec["t_s"], rec["heel_rad"], rec["roll_rate_rad_s"], rec["heave_m"]
    r_zc, r_vc, r_l, r_vh = (
        rec["container_z_m"],
        rec["container_v_m_s"],
        rec["rope_length_m"],
        rec["drum_speed_m_s"],
    )
    r_u, r_zd, r_vd, r_gap = rec["drive_ref_m_s"], rec["deck_z_m"], rec["deck_v_m_s"], rec["gap_m"]
    r_rv, r_tr, r_fc = rec["rel_velocity_m_s"], rec["rope_force_n"], rec["contact_force_n"]
    r_enc, r_sw, r_th = rec["encoder_position_m"], rec["swell_moment_n_m"], rec["trim_rad"]
    forces, swell = K.forces, K.swell
    dt = P.dt_s
    enc_scale = 1.0 + P.container_mass_kg * G_M_S2 / P.rope_ea_n
    enc_off = P.trolley_height_m - P.container_height_m

    def record(k: int, x: list[float], ua: float) -> None:
        zd, vd, gap, tr, fc = forces(*x)
        r_t[k] = k * dt
        r_phi[k], r_p[k], r_s[k], _, r_zc[k], r_vc[k], r_l[k], r_vh[k], r_th[k], _ = x
        r_u[k] = ua
        r_zd[k], r_vd[k], r_gap[k], r_tr[k], r_fc[k] = zd, vd, gap, tr, fc
        r_rv[k] = x[5] - vd
        r_enc[k] = enc_off - x[6] * enc_scale
        r_sw[k] = swell(k)

    return rec, record


class _CommandCheck:
    """Each command checked against the hoist's limits (violations counted), then clipped to
    the speed limit: finite, ``|u| <= v_max``, ``|du| <= a_max*period`` and, with a jerk
    limit, ``|du_k - du_{k-1}| <= j_max*period**2`` from the second commanded tick on
    (``first_commanded``: the first tick after a hold, ``[sim] observe_before_descent_s``;
    the first command's change is from a drive at rest, counted against ``a_max`` only)."""

    def __init__(
        self,
        max_speed_m_s: float,
        max_accel_m_s2: float,
        period_s: float,
        jerk_limit_m_s3: float | None,
    ) -> None:
        self.vmax, self.dv = max_speed_m_s, max_accel_m_s2 * period_s
        self.ddv = math.inf if jerk_limit_m_s3 is None else jerk_limit_m_s3 * period_s**2
        self.violations = 0
        self.jerk_violations = 0
        self.first_commanded = 0
        self._u_prev = 0.0
        self._du_prev = 0.0

    def limit(self, i: int, hoist_speed_ref_m_s: float) -> float:
        """The reference of tick ``i`` that reaches the drive, m/s (0 if not finite)."""
        vmax, u_prev = self.vmax, self._u_prev
        u = float(hoist_speed_ref_m_s)
        unsafe = False
        if not math.isfinite(u):
            unsafe = True
            u = 0.0
        du = u - u_prev
        if abs(u) > vmax * (1.0 + 1e-9) or abs(du) > self.dv * (1.0 + 1e-6) + 1e-12:
            unsafe = True
        self.violations += unsafe
        if (
            i - self.first_commanded >= 2
            and abs(du - self._du_prev) > self.ddv * (1.0 + 1e-6) + 1e-12
        ):
            self.jerk_violations += 1
        u = min(max(u, -vmax), vmax)
        self._du_prev = u - u_prev
        self._u_prev = u
        return u


class _TickLog:
    """Per controller tick: the columns of `SimResult.ticks`."""

    #: column -> dtype of its array
    COLUMNS: dict[str, type] = {
        "t_s": float,
        "step": int,
        "hoist_speed_ref_m_s": float,
        "phase": int,
        "status": int,
        "flags": int,
        "fallback": bool,
        "step_time_s": float,
        "solve_time_s": float,
        "iterations": int,
        "wall_time_s": float,
        "gap_meas_m": float,
    }

    def __init__(self) -> None:
        self.columns: dict[str, list[Any]] = {k: [] for k in self.COLUMNS}

    def append(
        self, t_s: float, step: int, u_m_s: float, cmd: Command, wall_s: float, meas: Measurement
    ) -> None:
        """One tick: its time and plant step, the reference sent, the command, the sim's own
        timing of ``step()``, and the measured gap."""
        tk = self.columns
        tk["t_s"].append(t_s)
        tk["step"].append(step)
        tk["hoist_speed_ref_m_s"].append(u_m_s)
        tk["phase"].append(int(cmd.phase))
        tk["status"].append(int(cmd.status))
        tk["flags"].append(int(getattr(cmd, "flags", 0)))
        tk["fallback"].append(bool(cmd.fallback))
        tk["step_time_s"].append(float(cmd.step_time_s) if cmd.step_time_s > 0 else wall_s)
        tk["solve_time_s"].append(float(cmd.solve_time_s))
        tk["iterations"].append(int(getattr(cmd, "iterations", 0)))
        tk["wall_time_s"].append(wall_s)
        tk["gap_meas_m"].append(meas.gap_m)

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns as read-only arrays."""
        return {key: _ro(np.asarray(v, dtype=self.COLUMNS[key])) for key, v in self.columns.items()}


def _metrics(
    sc: Scenario,
    series: Mapping[str, np.ndarray],
    ticks: Mapping[str, np.ndarray],
    check: _CommandCheck,
    static_heel_final_rad: float,
    roll_period_s: float,
    descent_start_s: float = 0.0,
) -> Metrics:
    """The run's `Metrics` from its series and ticks (and the plant's final static heel and
    roll period there, and when the descent started)."""
    return compute_metrics(
        descent_start_s=descent_start_s,
        t_s=series["t_s"],
        gap_m=series["gap_m"],
        rel_velocity_m_s=series["rel_velocity_m_s"],
        rope_force_n=series["rope_force_n"],
        contact_force_n=series["contact_force_n"],
        heel_rad=series["heel_rad"],
        tick_step=ticks["step"],
        tick_phase=ticks["phase"],
        tick_status=ticks["status"],
        tick_fallback=ticks["fallback"],
        step_time_s=ticks["step_time_s"],
        solve_time_s=ticks["solve_time_s"],
        container_mass_kg=sc.container.mass_kg,
        start_height_m=sc.container.start_height_m,
        max_speed_m_s=sc.hoist.max_speed_m_s,
        max_accel_m_s2=sc.hoist.max_accel_m_s2,
        static_heel_final_rad=static_heel_final_rad,
        roll_period_s=roll_period_s,
        command_violations=check.violations,
        jerk_violations=check.jerk_violations,
        rope_length_m=series["rope_length_m"],
    )


def _info(
    sc: Scenario,
    P: PlantParams,
    ticks: Mapping[str, np.ndarray],
    loop: _PlantLoop,
    installed: FaultyBackend | None,
    jmax: float | None,
    roll_period_s: float,
) -> Mapping[str, Any]:
    """`SimResult.info`: the plant's reference figures and what happened in the run."""
    inj = loop.injector
    return MappingProxyType(
        {
            "roll_period_s": roll_period_s,
            "initial_static_heel_deg": math.degrees(P.static_heel_rad(0.0, condition=0)),
            # the final loading condition with the container's weight still on the hook
            "hanging_static_heel_final_deg": math.degrees(P.static_heel_rad(0.0, condition=-1)),
            "significant_swell_roll_deg": (
                math.degrees(P.swell.significant_roll_rad) if P.swell is not None else 0.0
            ),
            "first_phase_change_s": _first_phase_change(ticks),
            "jerk_limit_m_s3": math.nan if jmax is None else jmax,
            "stopped_early": loop.stopped_early,
            "faults_injected": {} if inj is None else dict(inj.counts),
            "solver_faults_installed": installed is not None,
            # the other gantries' loads, for the plot's event lines
            "gantry_loads": tuple(
                {"time_s": g.time_s, "ramp_s": g.ramp_s, "mass_kg": g.mass_kg, "y_m": g.y_m}
                for g in sc.gantries
            ),
        }
    )


def _jerk_limit_m_s3(controller: Any) -> float | None:
    """The controller's own jerk limit (``config.hoist.max_jerk_m_s3``), if it has one."""
    hoist = getattr(getattr(controller, "config", None), "hoist", None)
    j = getattr(hoist, "max_jerk_m_s3", None)
    if isinstance(j, int | float) and not isinstance(j, bool) and math.isfinite(j) and j > 0:
        return float(j)
    return None


def _first_phase_change(ticks: Mapping[str, np.ndarray]) -> float:
    idx = np.flatnonzero(ticks["phase"] != int(Phase.APPROACH))
    return float(ticks["t_s"][idx[0]]) if idx.size else math.nan


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
