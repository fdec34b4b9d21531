"""The plant's RK4 compiled with numba: the closed loop's fast path.

The same equations, the same RK4 step and the same order of floating-point operations as the
reference kernel in `sim.plant` (its module docstring holds the physics), written as plain
loops over float64 arrays and compiled once (``@njit(cache=True)``: the machine code is cached
beside this file, so only the first run on a machine pays the ~2 s compilation).
`tests/sim/test_plant_jit.py` holds the two kernels together step by step.

The closed loop hands one control period at a time to `advance`: the references acting on
the drive at each plant step (after the dead time and the drive's faults, worked out in
Python), and the recorded series as the rows of one preallocated array (`RECORD_ROWS`).

numba is imported on the first `compiled_kernel` call, not with `sim`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ship_model.constants import G_M_S2
from sim.plant import PlantParams, SimulationError

__all__ = ["RECORD_ROWS", "CompiledKernel", "compiled_kernel", "pack_params"]

#: Rows of the record array, in order: the `sim.closed_loop.SERIES` the kernel fills.
RECORD_ROWS: tuple[str, ...] = (
    "t_s",
    "heel_rad",
    "roll_rate_rad_s",
    "heave_m",
    "container_z_m",
    "container_v_m_s",
    "rope_length_m",
    "drum_speed_m_s",
    "drive_ref_m_s",
    "deck_z_m",
    "deck_v_m_s",
    "gap_m",
    "rel_velocity_m_s",
    "rope_force_n",
    "contact_force_n",
    "encoder_position_m",
    "swell_moment_n_m",
    "trim_rad",
)

# indices of the scalar parameter vector (`pack_params`)
_PARAM_NAMES = (
    "dt",
    "inv_i",
    "b1",
    "b2",
    "h0",
    "inv_h",
    "kh",
    "ch",
    "inv_mh",
    "y",
    "zrel",
    "wl",
    "m",
    "inv_m",
    "top_h",
    "ea",
    "zr",
    "kc",
    "cc",
    "inv_lag",
    "amax",
    "g",
    "pitch",
    "xr",
    "inv_ip",
    "kp",
    "cp",
    "enc_off",
    "enc_scale",
)
_I = {name: i for i, name in enumerate(_PARAM_NAMES)}


def pack_params(P: PlantParams) -> tuple[np.ndarray, ...]:
    """``(par, tabs, ev_t, ev_r, seq, teq, sw)``: the kernel's arrays of ``P``.

    ``par`` the scalars (`_PARAM_NAMES`), ``tabs`` the restoring tables (conditions x heels),
    the events' times and ramps, the sinkage and trim equilibria per condition, the swell
    moment at the half steps (empty without swell).
    """
    v = {
        "dt": P.dt_s,
        "inv_i": 1.0 / P.inertia_kg_m2,
        "b1": P.linear_damping_n_m_s,
        "b2": P.quadratic_damping_n_m_s2,
        "h0": P.heel_table_min_rad,
        "inv_h": 1.0 / P.heel_table_step_rad,
        "kh": P.heave_stiffness_n_m,
        "ch": P.heave_damping_n_s_m,
        "inv_mh": 1.0 / P.heave_mass_kg,
        "y": P.y_m,
        "zrel": P.surface_rel_m,
        "wl": P.water_level_m,
        "m": P.container_mass_kg,
        "inv_m": 1.0 / P.container_mass_kg,
        "top_h": P.trolley_height_m - P.container_height_m,
        "ea": P.rope_ea_n,
        "zr": P.rope_damping_ratio,
        "kc": P.contact_stiffness_n_m,
        "cc": P.contact_damping_n_s_m,
        "inv_lag": 1.0 / P.hoist_lag_s,
        "amax": P.max_accel_m_s2,
        "g": G_M_S2,
        "pitch": 1.0 if P.pitch else 0.0,
        "xr": P.x_rel_m,
        "inv_ip": 1.0 / P.pitch_inertia_kg_m2,
        "kp": P.pitch_stiffness_n_m_rad,
        "cp": P.pitch_damping_n_m_s,
        "enc_off": P.trolley_height_m - P.container_height_m,
        "enc_scale": 1.0 + P.container_mass_kg * G_M_S2 / P.rope_ea_n,
    }
    par = np.array([v[name] for name in _PARAM_NAMES], dtype=np.float64)
    tabs = np.array(P.restoring_n_m, dtype=np.float64)
    ncond = tabs.shape[0]
    teq = np.array(P.trim_eq_rad if P.pitch else (0.0,) * ncond, dtype=np.float64)
    sw = np.array(P.swell_half_step_n_m or (), dtype=np.float64)
    return (
        par,
        tabs,
        np.array(P.event_times_s, dtype=np.float64),
        np.array(P.event_ramps_s, dtype=np.float64),
        np.array(P.sinkage_eq_m, dtype=np.float64),
        teq,
        sw,
    )


# ---------------------------------------------------------------------------- the kernel
# The functions below are compiled by `_compile`; as plain Python they are the same code.
def _restoring(phi, t, par, tabs, ev_t, ev_r, seq, teq, out):
    """Net restoring moment, sinkage and trim equilibria at ``(phi, t)`` into ``out[0:3]``;
    returns False if the heel is outside the table."""
    u = (phi - par[4]) * par[5]
    i = int(u)
    ntab = tabs.shape[1]
    if i < 0 or i >= ntab - 1:
        return False
    f = u - i
    q = tabs[0, i] + f * (tabs[0, i + 1] - tabs[0, i])
    s_eq = 0.0
    th_eq = 0.0
    for e in range(ev_t.shape[0]):
        t_ev = ev_t[e]
        ramp = ev_r[e]
        j = e + 1
        if t < t_ev:
            break
        a = 1.0 if (ramp <= 0.0 or t >= t_ev + ramp) else (t - t_ev) / ramp
        q += a * (
            tabs[j, i]
            + f * (tabs[j, i + 1] - tabs[j, i])
            - tabs[j - 1, i]
            - f * (tabs[j - 1, i + 1] - tabs[j - 1, i])
        )
        s_eq += a * (seq[j] - seq[j - 1])
        th_eq += a * (teq[j] - teq[j - 1])
    out[0] = q
    out[1] = s_eq
    out[2] = th_eq
    return True


def _forces(x, par, out):
    """Deck height and speed, gap, rope and contact force of state ``x`` into ``out[0:5]``."""
    phi, p, s, sd, zc, vc, rl, vh = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
    y, zrel, wl = par[9], par[10], par[11]
    cphi, sphi = math.cos(phi), math.sin(phi)
    if par[22] != 0.0:
        th, q_th, xr = x[8], x[9], par[23]
        cth, sth = math.cos(th), math.sin(th)
        roll_part = zrel * cphi + y * sphi
        zd = wl - s - xr * sth + cth * roll_part
        vd = -sd + cth * (y * cphi - zrel * sphi) * p - (xr * cth + sth * roll_part) * q_th
    else:
        zd = wl - s + zrel * cphi + y * sphi
        vd = -sd + (y * cphi - zrel * sphi) * p
    gap = zc - zd
    fc = 0.0
    if gap < 0.0:
        fc = -par[17] * gap - par[18] * (vc - vd)
        if fc < 0.0:
            fc = 0.0
    e = par[14] - zc - rl
    tr = 0.0
    if e > 0.0:
        k = par[15] / rl
        tr = k * e + 2.0 * par[16] * math.sqrt(k * par[12]) * (vh - vc)
        if tr < 0.0:
            tr = 0.0
    out[0] = zd
    out[1] = vd
    out[2] = gap
    out[3] = tr
    out[4] = fc


def _deriv(x, t, msw, u, par, tabs, ev_t, ev_r, seq, teq, dx, work):
    """State derivative into ``dx``; returns 0, or 1 (heel off the table), 2 (rope <= 0)."""
    if x[6] <= 0.0:
        return 2
    _forces(x, par, work)
    tr, fc = work[3], work[4]
    if not _restoring(x[0], t, par, tabs, ev_t, ev_r, seq, teq, work[5:8]):
        return 1
    q, s_eq, th_eq = work[5], work[6], work[7]
    phi, p = x[0], x[1]
    y, zrel = par[9], par[10]
    lever = y * math.cos(phi) - zrel * math.sin(phi)
    if par[22] != 0.0:
        th, q_th = x[8], x[9]
        cth, sth = math.cos(th), math.sin(th)
        lever_th = -(par[23] * cth + sth * (zrel * math.cos(phi) + y * math.sin(phi)))
        lever = cth * lever
        thdd = (-fc * lever_th - par[25] * (th - th_eq) - par[26] * q_th) * par[24]
    else:
        thdd = 0.0
    pd = (msw - fc * lever - q - par[2] * p - par[3] * p * abs(p)) * par[1]
    sdd = (fc - par[6] * (x[2] - s_eq) - par[7] * x[3]) * par[8]
    ac = (tr + fc) * par[13] - par[21]
    a = (u - x[7]) * par[19]
    amax = par[20]
    if a > amax:
        a = amax
    elif a < -amax:
        a = -amax
    dx[0] = p
    dx[1] = pd
    dx[2] = x[3]
    dx[3] = sdd
    dx[4] = x[5]
    dx[5] = ac
    dx[6] = -x[7]
    dx[7] = a
    dx[8] = x[9]
    dx[9] = thdd
    return 0


def _rk4(x, k, u, par, tabs, ev_t, ev_r, seq, teq, sw, ks, xs, work):
    """One RK4 step of ``x`` (in place) from plant step ``k``; returns the `_deriv` code."""
    dt = par[0]
    t = k * dt
    nsw = sw.shape[0]
    if nsw:
        j = 2 * k
        if j + 2 >= nsw:
            j = nsw - 3
        m0, m1, m2 = sw[j], sw[j + 1], sw[j + 2]
    else:
        m0 = m1 = m2 = 0.0
    hdt = 0.5 * dt
    n = x.shape[0]
    k1, k2, k3, k4 = ks[0], ks[1], ks[2], ks[3]
    code = _deriv(x, t, m0, u, par, tabs, ev_t, ev_r, seq, teq, k1, work)
    if code:
        return code
    for i in range(n):
        xs[i] = x[i] + hdt * k1[i]
    code = _deriv(xs, t + hdt, m1, u, par, tabs, ev_t, ev_r, seq, teq, k2, work)
    if code:
        return code
    for i in range(n):
        xs[i] = x[i] + hdt * k2[i]
    code = _deriv(xs, t + hdt, m1, u, par, tabs, ev_t, ev_r, seq, teq, k3, work)
    if code:
        return code
    for i in range(n):
        xs[i] = x[i] + dt * k3[i]
    code = _deriv(xs, t + dt, m2, u, par, tabs, ev_t, ev_r, seq, teq, k4, work)
    if code:
        return code
    d6 = dt / 6.0
    for i in range(n):
        x[i] = x[i] + d6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return 0


def _record(rec, k, x, ua, par, sw, work):
    """Fill column ``k`` of the record array (`RECORD_ROWS`) from state ``x``."""
    _forces(x, par, work)
    rec[0, k] = k * par[0]
    rec[1, k] = x[0]
    rec[2, k] = x[1]
    rec[3, k] = x[2]
    rec[4, k] = x[4]
    rec[5, k] = x[5]
    rec[6, k] = x[6]
    rec[7, k] = x[7]
    rec[8, k] = ua
    rec[9, k] = work[0]
    rec[10, k] = work[1]
    rec[11, k] = work[2]
    rec[12, k] = x[5] - work[1]
    rec[13, k] = work[3]
    rec[14, k] = work[4]
    rec[15, k] = par[27] - x[6] * par[28]
    nsw = sw.shape[0]
    rec[16, k] = sw[min(2 * k, nsw - 1)] if nsw else 0.0
    rec[17, k] = x[8]


def _advance(x, k0, ua, k_drive, par, par_drive, tabs, ev_t, ev_r, seq, teq, sw, rec, status):
    """``len(ua)`` plant steps from step ``k0`` (``x`` in place), recording each new step.

    ``par_drive`` replaces ``par`` from plant step ``k_drive`` on (a faulted drive).
    ``status[0]`` gets the error code (0 ok), ``status[1]`` the first step with gap <= 0 in
    this call (-1 none). Returns the plant step reached.
    """
    ks = np.empty((4, x.shape[0]))
    xs = np.empty(x.shape[0])
    work = np.empty(8)
    status[0] = 0
    status[1] = -1
    k = k0
    for i in range(ua.shape[0]):
        p = par if k < k_drive else par_drive
        code = _rk4(x, k, ua[i], p, tabs, ev_t, ev_r, seq, teq, sw, ks, xs, work)
        if code:
            status[0] = code
            return k
        k += 1
        _record(rec, k, x, ua[i], par, sw, work)
        if status[1] < 0 and rec[11, k] <= 0.0:
            status[1] = k
    return k


_COMPILED: dict[str, Callable[..., Any]] = {}


def _compile() -> dict[str, Callable[..., Any]]:
    """Compile the kernel (once per process; numba's cache makes later processes fast)."""
    if not _COMPILED:
        from numba import njit

        jit = njit(cache=True)
        g = globals()
        for name in ("_restoring", "_forces", "_deriv", "_rk4", "_record", "_advance"):
            # compiled in call order so that each sees its callees compiled
            g[name] = jit(g[name])
            _COMPILED[name] = g[name]
    return _COMPILED


class CompiledKernel:
    """The compiled plant of one `PlantParams` (and of its faulted drive, if any)."""

    def __init__(self, P: PlantParams, P_drive: PlantParams | None = None) -> None:
        fns = _compile()
        self._advance = fns["_advance"]
        self._record = fns["_record"]
        self._forces = fns["_forces"]
        self.par, self.tabs, self.ev_t, self.ev_r, self.seq, self.teq, self.sw = pack_params(P)
        self.par_drive = self.par if P_drive is None else pack_params(P_drive)[0]
        self.dt_s = P.dt_s
        self._status = np.zeros(2, dtype=np.int64)
        self._work = np.empty(8)

    def record(self, rec: np.ndarray, k: int, x: np.ndarray, ua: float) -> None:
        """Fill column ``k`` of ``rec`` (`RECORD_ROWS`) from the state ``x``."""
        self._record(rec, k, x, ua, self.par, self.sw, self._work)

    def forces(self, x: np.ndarray) -> tuple[float, float, float, float, float]:
        """``(deck_z, deck_v, gap, rope_force, contact_force)`` at the state ``x``."""
        w = self._work
        self._forces(x, self.par, w)
        return float(w[0]), float(w[1]), float(w[2]), float(w[3]), float(w[4])

    def advance(
        self, x: np.ndarray, k0: int, ua: np.ndarray, rec: np.ndarray, k_drive: int
    ) -> tuple[int, int]:
        """Step ``x`` (in place) over the references ``ua`` from plant step ``k0``, recording
        each step into ``rec``; ``(step reached, first contact step in this call or -1)``.

        Raises
        ------
        SimulationError
            If the heel leaves the table or the rope length is no longer positive.
        """
        st = self._status
        k = self._advance(
            x,
            k0,
            ua,
            k_drive,
            self.par,
            self.par_drive,
            self.tabs,
            self.ev_t,
            self.ev_r,
            self.seq,
            self.teq,
            self.sw,
            rec,
            st,
        )
        code = int(st[0])
        if code == 1:
            raise SimulationError(
                f"heel {math.degrees(float(x[0])):.2f} deg at t = {k * self.dt_s:.3f} s is "
                "outside the plant's GZ table (the ship capsized or the run diverged)"
            )
        if code == 2:
            raise SimulationError(
                f"rope length {float(x[6]):.3f} m at t = {k * self.dt_s:.3f} s is not positive"
            )
        return int(k), int(st[1])


def compiled_kernel(P: PlantParams, P_drive: PlantParams | None = None) -> CompiledKernel:
    """The compiled kernel of ``P`` (``P_drive`` from the faulted drive's start on)."""
    return CompiledKernel(P, P_drive)
