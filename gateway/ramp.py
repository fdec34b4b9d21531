"""The watchdog's stop: a time-optimal speed ramp to zero under acceleration and jerk limits.

The profile is planned once, at the watchdog's trip, from the speed reference ``v0`` and its
acceleration ``a0`` at that moment, and evaluated at the time since the trip by every later
watchdog tick (whatever their spacing). It has at most three constant-jerk segments: jerk
towards braking (``-J`` in the frame where ``v0 > 0``) until the braking acceleration ``a_p``,
a constant-acceleration segment at ``a_p = A`` if the limit is reached, and jerk ``+J`` back
to zero acceleration just as the speed reaches zero.

From a constant speed (``a0 = 0``), with ``A`` = `max_accel_m_s2`, ``J`` = `max_jerk_m_s3`:

* ``v0 >= A**2 / J`` (the acceleration limit is reached): stop time ``T = v0/A + A/J``;
* ``v0 < A**2 / J``: ``T = 2*sqrt(v0/J)`` (peak deceleration ``sqrt(v0*J)``);
* in both cases the acceleration profile is symmetric about ``T/2``, so the distance is
  ``v0*T/2``.

From 1.4 m/s with the default limits (0.6 m/s^2, 2.0 m/s^3): ``T = 2.633 s``, 1.843 m
(gateway/README.md adds the watchdog's detection time).

One case has no stop without overshoot: already braking at ``|a0| > sqrt(2*J*|v0|)`` (at most
``A**2/(2J)`` = 0.09 m/s with the defaults), even releasing the brake at once carries the speed
through zero. The profile then releases at ``+J`` and holds zero from the crossing (the one
acceleration step it leaves, at most ``|a0|``, is smaller than the limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ship_model.errors import require_range

__all__ = ["JerkLimitedStop"]


@dataclass(frozen=True)
class JerkLimitedStop:
    """A planned stop: constant-jerk segments from ``(v0_m_s, a0_m_s2)`` to rest.

    Build one with `plan`. ``segments`` are ``(duration_s, jerk_m_s3)`` in the frame where the
    initial speed is positive (``sign`` maps back).

    Attributes
    ----------
    v0_m_s : float
        Speed reference at the trip, m/s.
    a0_m_s2 : float
        Its acceleration at the trip (clipped to the limit), m/s^2.
    sign : float
        +1.0 or -1.0, the direction of ``v0_m_s``.
    segments : tuple of (float, float)
        ``(duration_s, jerk_m_s3)`` in the positive frame.
    """

    v0_m_s: float
    a0_m_s2: float
    sign: float
    segments: tuple[tuple[float, float], ...]

    @classmethod
    def plan(
        cls,
        *,
        v0_m_s: float,
        a0_m_s2: float,
        max_accel_m_s2: float,
        max_jerk_m_s3: float,
    ) -> JerkLimitedStop:
        """The time-optimal stop from speed ``v0_m_s`` and acceleration ``a0_m_s2``.

        Parameters
        ----------
        v0_m_s : float
            Initial speed, m/s (finite; 0 gives an empty profile).
        a0_m_s2 : float
            Initial acceleration, m/s^2 (clipped to ``+-max_accel_m_s2``; non-finite = 0).
        max_accel_m_s2 : float
            Acceleration limit ``A``, m/s^2, > 0.
        max_jerk_m_s3 : float
            Jerk limit ``J``, m/s^3, > 0.

        Raises
        ------
        ConfigError
            If a limit is not positive and finite or ``v0_m_s`` is not finite.
        """
        A = require_range(
            "stop.max_accel_m_s2", max_accel_m_s2, 0.0, low_inclusive=False, unit="m/s^2"
        )
        J = require_range(
            "stop.max_jerk_m_s3", max_jerk_m_s3, 0.0, low_inclusive=False, unit="m/s^3"
        )
        v0 = require_range("stop.v0_m_s", v0_m_s, unit="m/s")
        a0 = float(a0_m_s2) if math.isfinite(a0_m_s2) else 0.0
        a0 = min(max(a0, -A), A)
        if v0 == 0.0:
            return cls(0.0, a0, 1.0, ())
        sign = 1.0 if v0 > 0.0 else -1.0
        v, a = abs(v0), sign * a0  # positive frame: a > 0 speeds up
        if a < 0.0 and v < a * a / (2.0 * J):
            # Braking too hard to stop without crossing zero: release at once.
            return cls(v0, a0, sign, ((-a / J, J),))
        a_p = math.sqrt(J * v + 0.5 * a * a)  # peak braking without a constant segment
        t2 = 0.0
        if a_p > A:
            a_p = A
            t2 = (v + a * a / (2.0 * J) - A * A / J) / A
        t1 = (a + a_p) / J
        t3 = a_p / J
        segs = tuple((t, j) for t, j in ((t1, -J), (t2, 0.0), (t3, J)) if t > 0.0)
        return cls(v0, a0, sign, segs)

    @property
    def duration_s(self) -> float:
        """Time from the trip to rest, s."""
        return math.fsum(t for t, _ in self.segments)

    def _states(self) -> list[tuple[float, float, float, float, float]]:
        """Per segment: (start time, speed, acceleration, distance, jerk) in the positive frame."""
        out = []
        t0, v, a, x = 0.0, abs(self.v0_m_s), self.sign * self.a0_m_s2, 0.0
        for dt, j in self.segments:
            out.append((t0, v, a, x, j))
            x += v * dt + a * dt * dt / 2.0 + j * dt**3 / 6.0
            v += a * dt + j * dt * dt / 2.0
            a += j * dt
            t0 += dt
        return out

    def speed_at(self, t_s: float) -> float:
        """The speed reference ``t_s`` seconds after the trip, m/s (0 from the end on)."""
        if not self.segments or not t_s < self.duration_s:
            return 0.0
        t = max(t_s, 0.0)
        for t0, v, a, _, j in reversed(self._states()):
            if t >= t0:
                dt = t - t0
                speed = v + a * dt + j * dt * dt / 2.0
                return self.sign * max(speed, 0.0)
        return self.v0_m_s  # pragma: no cover - t >= 0 always meets the first segment

    @property
    def distance_m(self) -> float:
        """Distance travelled from the trip to rest, m (a magnitude)."""
        if not self.segments:
            return 0.0
        t0, v, a, x, j = self._states()[-1]
        dt = self.segments[-1][0]
        if j > 0.0 and a < 0.0 and v + a * dt + j * dt * dt / 2.0 < 0.0:
            # The released case: the speed is held at zero from its crossing.
            disc = a * a - 2.0 * j * v
            dt = (-a - math.sqrt(max(disc, 0.0))) / j
        return x + v * dt + a * dt * dt / 2.0 + j * dt**3 / 6.0
