"""Swell found from the observed roll, without a forecast: the wave filter's period.

`SwellDetector` keeps a sliding window of the roll about its equilibrium (the observer's
estimate, any sensor set) and fits it, every block, with

    y(t) = c0 + free roll (known natural frequency and damping) + a cos(w t) + b sin(w t),

by linear least squares for each candidate period of a log-spaced grid (the period being
the one nonlinear parameter, searched; variable projection). The free roll is the model's
homogeneous solution, ``e^(-zeta wn t) cos(wd t)``, ``e^(-zeta wn t) sin(wd t)``, and its
first derivatives with respect to the decay rate and the frequency, ``t`` times the same
two: a free roll whose period or damping is a few per cent off the model's (a GM or damping
error) is absorbed there rather than read as swell. That is how the swell line is told from
the ship's natural roll, which the model knows: what the free basis can explain is not
swell. A candidate period whose sinusoid the free basis explains to more than
``1 - MIN_DISTINCT_FRACTION`` of its energy over the window (a period close to the natural
one, or a window too short to tell them apart) is not considered.

Detection: the best candidate's sinusoid must reduce the residual by an F ratio above
``f_threshold`` (``((RSS0 - RSS1)/2) / (RSS1/(n - 7))``), have an amplitude above
``min_amplitude_rad``, the window must span ``MIN_PERIODS_IN_WINDOW`` periods of it, and this
must hold in ``CONFIRM_FITS`` consecutive fits. The period reported is the grid's best,
refined by a parabola through the three best points (in log period).

Samples are averaged over blocks of ``BLOCK_S`` (the noise falls, the fit sees a few hundred
points); a fit runs once per block, a single batched numpy evaluation of the whole grid
(~0.3 ms for 120 blocks and 64 periods on the benchmark machine), never more than once per
controller step. The detector is deterministic; `reset` forgets the window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BLOCK_S",
    "CONFIRM_FITS",
    "MIN_DISTINCT_FRACTION",
    "MIN_PERIODS_IN_WINDOW",
    "SwellDetector",
    "SwellEstimate",
]

#: Samples are averaged over blocks this long (s) before the fit.
BLOCK_S = 0.5
#: A candidate's sinusoid must keep this fraction of its energy once the free roll's basis
#: is projected out of it (else it is indistinguishable from the free roll over the window).
MIN_DISTINCT_FRACTION = 0.25
#: The window must span this many periods of the detected swell.
MIN_PERIODS_IN_WINDOW = 2.5
#: Consecutive fits after the first detecting one that must detect, each with a period within
#: ``CONFIRM_AGREEMENT`` of the previous fit's, before the swell is reported.
CONFIRM_FITS = 3
CONFIRM_AGREEMENT = 0.03
#: Candidate periods on the grid.
N_PERIODS = 64
#: Columns of the offset and free-roll basis.
N_FREE = 7


@dataclass(frozen=True)
class SwellEstimate:
    """One fit of the window.

    Attributes
    ----------
    period_s : float
        The best candidate period, s (nan when no candidate could be evaluated).
    amplitude_rad : float
        Its sinusoid's amplitude, rad.
    f_ratio : float
        ``((RSS0 - RSS1)/2) / (RSS1/(n - 7))``: how much the sinusoid explains beyond the
        free roll and the offset.
    detected : bool
        Whether this fit passes the detection tests (before the confirmation count).
    span_s : float
        The window's span, s.
    """

    period_s: float
    amplitude_rad: float
    f_ratio: float
    detected: bool
    span_s: float


class SwellDetector:
    """The swell's period from the roll record (see the module docstring).

    Parameters
    ----------
    natural_period_s : float
        The model's natural roll period, s (> 0).
    damping_ratio : float
        The model's linear damping ratio, in [0, 1).
    window_s : float
        Length of the sliding window, s.
    min_period_s, max_period_s : float
        The candidate periods' range, s.
    f_threshold : float
        The F ratio a swell line must exceed.
    min_amplitude_rad : float
        The amplitude a swell line must exceed, rad.

    Raises
    ------
    ValueError
        On a non-positive period or window, or an empty period range.
    """

    def __init__(
        self,
        *,
        natural_period_s: float,
        damping_ratio: float,
        window_s: float,
        min_period_s: float,
        max_period_s: float,
        f_threshold: float,
        min_amplitude_rad: float,
    ) -> None:
        if not natural_period_s > 0.0 or not window_s > 0.0:
            raise ValueError(
                f"SwellDetector: natural_period_s ({natural_period_s:g} s) and window_s "
                f"({window_s:g} s) must be > 0"
            )
        if not 0.0 < min_period_s < max_period_s:
            raise ValueError(
                f"SwellDetector: need 0 < min_period_s < max_period_s, got {min_period_s:g}, "
                f"{max_period_s:g} s"
            )
        if not 0.0 <= damping_ratio < 1.0:
            raise ValueError(f"SwellDetector: damping_ratio {damping_ratio:g} not in [0, 1)")
        wn = 2.0 * math.pi / natural_period_s
        self._decay_1_s = damping_ratio * wn
        self._wd_rad_s = wn * math.sqrt(1.0 - damping_ratio**2)
        self.window_s = float(window_s)
        self.f_threshold = float(f_threshold)
        self.min_amplitude_rad = float(min_amplitude_rad)
        self.periods_s = np.geomspace(min_period_s, max_period_s, N_PERIODS)
        self._omega = 2.0 * math.pi / self.periods_s
        self._capacity = int(math.ceil(window_s / BLOCK_S)) + 1
        self.reset()

    def reset(self) -> None:
        """Forget the window and the detection."""
        self._t = np.zeros(self._capacity)
        self._y = np.zeros(self._capacity)
        self._n = 0  # blocks in the ring
        self._head = 0  # next slot
        self._block_start_s = math.nan
        self._block_sum_t = 0.0
        self._block_sum_y = 0.0
        self._block_n = 0
        self._confirmed = 0
        self._previous_s = math.nan
        #: The detected swell period (s), nan until detected; kept once detected.
        self.period_s = math.nan
        #: Its sinusoid's amplitude (rad) and the newest block time of the last fit that
        #: confirmed it (s, the caller's clock: when the swell was last seen); nan until
        #: detected.
        self.amplitude_rad = math.nan
        self.found_time_s = math.nan
        #: The last fit (`SwellEstimate`), or None.
        self.last: SwellEstimate | None = None

    @property
    def detected(self) -> bool:
        """Whether swell has been detected since `reset`."""
        return self.period_s == self.period_s

    def update(self, time_s: float, roll_rad: float) -> bool:
        """Add a sample of the roll about equilibrium (rad) at ``time_s`` (s); True when
        this call completed a block and ran a fit."""
        if not (math.isfinite(time_s) and math.isfinite(roll_rad)):
            return False
        if self._block_start_s != self._block_start_s:
            self._block_start_s = time_s
        elif time_s - self._block_start_s >= BLOCK_S - 1e-9:
            self._push(self._block_sum_t / self._block_n, self._block_sum_y / self._block_n)
            self._block_start_s = time_s
            self._block_sum_t = self._block_sum_y = 0.0
            self._block_n = 0
            self._block_sum_t += time_s
            self._block_sum_y += roll_rad
            self._block_n += 1
            self._fit_and_judge()
            return True
        self._block_sum_t += time_s
        self._block_sum_y += roll_rad
        self._block_n += 1
        return False

    def _push(self, t_s: float, y: float) -> None:
        self._t[self._head] = t_s
        self._y[self._head] = y
        self._head = (self._head + 1) % self._capacity
        self._n = min(self._n + 1, self._capacity)

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        """The window's block times (s) and roll (rad), oldest first, within `window_s` of
        the newest."""
        n, cap = self._n, self._capacity
        idx = (self._head - n + np.arange(n)) % cap
        t, y = self._t[idx], self._y[idx]
        keep = t >= t[-1] - self.window_s if n else np.zeros(0, dtype=bool)
        return t[keep], y[keep]

    def _fit_and_judge(self) -> None:
        t, y = self.window()
        est = self.fit(t, y)
        if est is None:
            return
        self.last = est
        agree = abs(est.period_s - self._previous_s) <= CONFIRM_AGREEMENT * est.period_s
        self._confirmed = self._confirmed + 1 if est.detected and agree else 0
        self._previous_s = est.period_s if est.detected else math.nan
        if self._confirmed >= CONFIRM_FITS:
            self.period_s = est.period_s
            self.amplitude_rad = est.amplitude_rad
            self.found_time_s = float(t[-1])

    def assume(self, *, period_s: float, amplitude_rad: float, found_time_s: float) -> None:
        """Take a swell found earlier (an earlier landing's) as detected: `detected` is True
        and `period_s` is ``period_s`` until a fit of this window confirms another line (its
        period, amplitude and time then replace these) or `reset`."""
        self.period_s = float(period_s)
        self.amplitude_rad = float(amplitude_rad)
        self.found_time_s = float(found_time_s)

    def fit(self, t_s: np.ndarray, y: np.ndarray) -> SwellEstimate | None:
        """Fit a record (see the module docstring); None if it is too short (fewer than
        16 samples).

        Parameters
        ----------
        t_s, y : ndarray, shape (n,)
            Times (s, increasing) and the roll about equilibrium (rad).
        """
        n = t_s.size
        if n < 16:
            return None
        tau = t_s - t_s[-1]  # <= 0: the free roll's envelope grows into the past
        span = float(t_s[-1] - t_s[0])
        env = np.exp(-self._decay_1_s * tau)
        c, s = env * np.cos(self._wd_rad_s * tau), env * np.sin(self._wd_rad_s * tau)
        u = tau / max(span, 1.0)
        free = np.column_stack((np.ones(n), c, s, u * c, u * s, u * u * c, u * u * s)[:N_FREE])
        q0, _ = np.linalg.qr(free)
        r0 = y - q0 @ (q0.T @ y)
        rss0 = float(r0 @ r0)
        # every candidate's cosine and sine (columns), then with the free basis projected out
        ph = np.outer(tau, self._omega)
        C, S = np.cos(ph), np.sin(ph)
        Cp, Sp = C - q0 @ (q0.T @ C), S - q0 @ (q0.T @ S)
        m00, m11, m01 = (Cp * Cp).sum(0), (Sp * Sp).sum(0), (Cp * Sp).sum(0)
        b0, b1 = r0 @ Cp, r0 @ Sp
        det = m00 * m11 - m01 * m01
        raw_det = (C * C).sum(0) * (S * S).sum(0) - (C * S).sum(0) ** 2
        distinct = (det > MIN_DISTINCT_FRACTION**2 * raw_det) & (
            span >= MIN_PERIODS_IN_WINDOW * self.periods_s
        )
        if not distinct.any():
            return SwellEstimate(math.nan, 0.0, 0.0, False, span)
        safe = np.where(distinct, det, 1.0)
        a0 = (m11 * b0 - m01 * b1) / safe
        a1 = (m00 * b1 - m01 * b0) / safe
        reduction = np.where(distinct, a0 * b0 + a1 * b1, -math.inf)
        k = int(np.argmax(reduction))
        red = float(reduction[k])
        rss1 = max(rss0 - red, 1e-30)
        f_ratio = (red / 2.0) / (rss1 / max(n - N_FREE - 2, 1))
        amplitude = math.hypot(float(a0[k]), float(a1[k]))
        period = float(self.periods_s[k])
        # a line, not the edge of the range or of the region the free roll explains
        interior = 0 < k < N_PERIODS - 1 and bool(distinct[k - 1] and distinct[k + 1])
        if interior:
            r_m, r_0, r_p = (float(reduction[j]) for j in (k - 1, k, k + 1))
            curv = r_m - 2.0 * r_0 + r_p
            interior = curv < 0.0
            if interior:
                shift = 0.5 * (r_m - r_p) / curv
                step = math.log(self.periods_s[1] / self.periods_s[0])
                period = float(self.periods_s[k] * math.exp(shift * step))
        detected = (
            interior
            and f_ratio > self.f_threshold
            and amplitude > self.min_amplitude_rad
            and span >= MIN_PERIODS_IN_WINDOW * period
        )
        return SwellEstimate(period, amplitude, f_ratio, detected, span)
