"""Command guard: every speed reference inside the hoist's speed, acceleration and jerk limits.

The guard owns the last command (``speed_ref_m_s``) and its change (``change_m_s``, per sample).
`CommandGuard.limit` clamps a proposed change to the acceleration limit and to what can still be
braked at the jerk limit before the speed limit (`max_viable_change`: this keeps the speed limit
now and later), then to the jerk window around the previous change. From a viable previous
command (every command this guard lets out is one) the jerk window always meets the other two;
if it did not, speed and acceleration win and ``JERK_EXCEEDED`` is set. A clip beyond the
solver's accuracy sets ``ACCEL_CLIPPED`` (acceleration or jerk) or ``SPEED_CLIPPED``.
`CommandGuard.toward` is the fallbacks' change: towards a target speed as fast as the limits
allow.
"""

from __future__ import annotations

import math

from controller.config import MPCConfig
from controller.status import (
    F_ACCEL_CLIPPED,
    F_INTERNAL,
    F_JERK_EXCEEDED,
    F_SPEED_CLIPPED,
)

__all__ = [
    "CLIP_TOLERANCE_M_S",
    "CommandGuard",
    "braking_speed",
    "max_viable_change",
    "solver_accuracy",
]

_isfinite = math.isfinite

#: A clip smaller than this is round-off of the limits themselves (m/s).
CLIP_TOLERANCE_M_S = 1e-9
#: Round-off between the jerk window and the braking bound on the edge of the viable set (m/s).
EDGE_TOLERANCE_M_S = 1e-12


def max_viable_change(margin_m_s: float, jerk_step_m_s: float) -> float:
    """Largest change ``u >= 0`` of the speed reference that can still be braked within a margin.

    Braking the change at the jerk limit (``u - j, u - 2j, ...`` per step, ``j`` =
    ``jerk_step_m_s``) adds ``sum_i max(u - i*j, 0)`` more speed; this returns the largest ``u``
    for which ``u`` plus that stays within ``margin_m_s`` (closed form; pure float math).
    """
    e = margin_m_s if margin_m_s > 0.0 else 0.0
    j = jerk_step_m_s
    # total speed added by u in [n*j, (n+1)*j): (n+1)*u - j*n*(n+1)/2; find n, then u
    n = int(math.floor((math.sqrt(1.0 + 8.0 * e / j) - 1.0) / 2.0)) if e > 0.0 else 0
    # guard the floor against round-off on either side
    while n > 0 and j * n * (n + 1) / 2.0 > e:
        n -= 1
    while j * (n + 1) * (n + 2) / 2.0 <= e:
        n += 1
    return (e + j * n * (n + 1) / 2.0) / (n + 1)


def braking_speed(u: float, jerk_step_m_s: float) -> float:
    """``u + sum_{i>=1} max(u - i*j, 0)``: the speed a change ``u`` adds when braked at the jerk
    limit (the inverse of `max_viable_change`)."""
    total = u
    i = 1
    while u - i * jerk_step_m_s > 0.0:
        total += u - i * jerk_step_m_s
        i += 1
    return total


def solver_accuracy(config: MPCConfig) -> float:
    """How exactly the QP meets its constraints (m/s): ``solver.constraint_margin_m_s``; for
    OSQP (ADMM) at least ten times its tolerances. DAQP solves to ~1e-7."""
    acc = config.solver.constraint_margin_m_s
    if config.backend == "osqp":
        acc = max(acc, 10.0 * max(config.solver.osqp_eps_abs, config.solver.osqp_eps_rel))
    return acc


class CommandGuard:
    """The hoist's limits per sample, and the last command they were applied to.

    Parameters
    ----------
    config : MPCConfig
        ``hoist`` limits and ``dt_s``; the clip tolerance is the solver's accuracy
        (``solver.constraint_margin_m_s``, for OSQP at least ten times its tolerances): a clip
        below it is the solver's tolerance (still applied, not flagged).
    """

    def __init__(self, config: MPCConfig) -> None:
        hoist = config.hoist
        dt = config.dt_s
        self.speed_min_m_s = -hoist.max_lowering_speed_m_s
        self.speed_max_m_s = hoist.max_hoisting_speed_m_s
        #: Largest change per sample (acceleration limit, m/s).
        self.change_max_m_s = hoist.max_acceleration_m_s2 * dt
        #: Largest change of the change per sample (jerk limit, m/s).
        self.jerk_step_m_s = hoist.max_jerk_m_s3 * dt**2
        # margins to the speed limit beyond which the braking bound exceeds the acceleration
        # limit (so it need not be evaluated)
        self._far_m_s = braking_speed(self.change_max_m_s, self.jerk_step_m_s)
        self.clip_tolerance_m_s = max(CLIP_TOLERANCE_M_S, solver_accuracy(config))
        self.reset()

    def reset(self) -> None:
        #: The last command's speed reference (m/s) and its change from the one before (m/s).
        self.speed_ref_m_s = 0.0
        self.change_m_s = 0.0
        #: Whether a command went out since `reset` (the next continue from it).
        self.started = False

    def start_from(self, speed_m_s: float) -> int:
        """A bumpless start from a measured speed (before the first command); its flags."""
        flags = 0
        r0 = speed_m_s
        if r0 > self.speed_max_m_s or r0 < self.speed_min_m_s:
            flags = F_SPEED_CLIPPED
            r0 = min(max(r0, self.speed_min_m_s), self.speed_max_m_s)
        self.started = True
        self.speed_ref_m_s = r0
        self.change_m_s = 0.0
        return flags

    def toward(self, target_m_s: float) -> float:
        """A change of the reference towards ``target_m_s`` within accel, jerk and speed limits."""
        r, up, ddu, dmax = (
            self.speed_ref_m_s,
            self.change_m_s,
            self.jerk_step_m_s,
            self.change_max_m_s,
        )
        if not math.isfinite(target_m_s):
            target_m_s = 0.0
        target = min(max(target_m_s, self.speed_min_m_s), self.speed_max_m_s)
        e = target - r
        # the largest change from which the jerk limit can still stop at the target (<= |e|)
        if e >= 0.0:
            u = min(dmax, max_viable_change(e, ddu))
        else:
            u = -min(dmax, max_viable_change(-e, ddu))
        # jerk window around the previous change, then the hard limits (in `limit`)
        return min(max(u, up - ddu), up + ddu)

    def limit(self, change_m_s: float) -> int:
        """Apply the change ``change_m_s`` within the limits (see the module docstring); the
        flags of what was clipped. The new command is ``speed_ref_m_s``."""
        du = change_m_s
        flags = 0
        if not _isfinite(du):
            du = 0.0
            flags = F_INTERNAL
        r, up, ddu, dmax = (
            self.speed_ref_m_s,
            self.change_m_s,
            self.jerk_step_m_s,
            self.change_max_m_s,
        )
        v_lo, v_hi = self.speed_min_m_s, self.speed_max_m_s
        tol = self.clip_tolerance_m_s
        # acceleration, then speed with braking at the jerk limit
        e_hi = v_hi - r
        e_lo = r - v_lo
        far = self._far_m_s
        if e_hi >= far:
            hi = dmax
        else:
            hi = max_viable_change(e_hi, ddu) if e_hi > 0.0 else e_hi
            if hi > dmax:
                hi = dmax
        if e_lo >= far:
            lo = -dmax
        else:
            lo = -max_viable_change(e_lo, ddu) if e_lo > 0.0 else -e_lo
            if lo < -dmax:
                lo = -dmax
        if du > hi:
            if du - hi > tol:
                flags |= F_ACCEL_CLIPPED if hi == dmax else F_SPEED_CLIPPED
            du = hi
        elif du < lo:
            if lo - du > tol:
                flags |= F_ACCEL_CLIPPED if lo == -dmax else F_SPEED_CLIPPED
            du = lo
        # jerk window (a state braking exactly at the jerk limit sits on the edge of the
        # viable set: the two bounds then agree up to round-off, EDGE_TOLERANCE_M_S)
        j_hi = up + ddu
        j_lo = up - ddu
        if du > j_hi:
            if j_hi >= lo:
                if du - j_hi > tol:
                    flags |= F_ACCEL_CLIPPED
                du = j_hi
            else:
                du = lo
                if lo - j_hi > EDGE_TOLERANCE_M_S:
                    flags |= F_JERK_EXCEEDED
        elif du < j_lo:
            if j_lo <= hi:
                if j_lo - du > tol:
                    flags |= F_ACCEL_CLIPPED
                du = j_lo
            else:
                du = hi
                if j_lo - hi > EDGE_TOLERANCE_M_S:
                    flags |= F_JERK_EXCEEDED
        r = r + du
        if r > v_hi:  # round-off of the closed form
            r = v_hi
        elif r < v_lo:
            r = v_lo
        self.change_m_s = r - self.speed_ref_m_s
        self.speed_ref_m_s = r
        self.started = True  # once a command is out, the next ones continue from it
        return flags
