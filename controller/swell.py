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
points); a fit of the window runs once per block. In the controller it runs spread over the
next samples (`update`), a fixed share of the work per sample, so that no controller step
carries the whole fit (`fit`, the one-shot evaluation, costs 0.4-1.6 ms for 80-240 blocks and
64 periods on the benchmark machine, mostly the 2 x 64 x n cosines and sines):

1. when a block completes, its cosines and sines of every candidate are computed once, at
   its time from the first block since `reset` (``cos(w (t - t0))``, ``sin(w (t - t0))``), and
   kept in the ring beside it: 128 evaluations a block instead of 128 n a fit;
2. the next samples, a stage each (`_FitJob`, eight stages; two a sample when a block has
   fewer than nine samples, ``dt_s`` > 0.055 s): the window, its free basis, the basis' QR
   and the roll's residual (`controller.observer_kernels.swell_basis`); then in six stages,
   a sixth of the window's blocks each, every candidate's projections of its two columns on
   the free basis and on the residual and their Gram sums
   (`controller.observer_kernels.swell_candidate_sums`, which ends with the projected Gram
   matrices); the best candidate and the judgement. Compiled, on the detector's buffers
   (a landing's 33-block window, a loaded machine): a share of the sums 2.4-3.1 µs a
   sample, the judgement 4 µs, the basis 8 µs, the block's push 3.5 µs (as numpy calls
   13-34 µs a stage, 15 µs the push), so that the stages add little to the step's median.

The sums of the fit do not depend on the time origin of the sinusoids (a rotation of the
pair ``cos, sin``: the F ratio, the amplitude and the ``distinct`` test are invariant), so
the staged fit gives `fit`'s result to round-off (the phases ``w (t - t0)`` of a landing's
minutes lose about 1e-13 rad; tested against `fit`). Its result arrives eight samples after
the block (0.4 s at ``dt_s`` = 0.05 s); a block completing while a fit is pending first
finishes that fit in one go. The detector is deterministic; `reset` forgets the window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgeqrf, dorgqr

from controller.observer_kernels import (
    SWELL_ACC_ROWS,
    SWELL_B0,
    SWELL_B1,
    SWELL_DET,
    SWELL_M00,
    SWELL_M01,
    SWELL_M11,
    SWELL_RAW_DET,
    SWELL_SUM_ROWS,
    swell_basis,
    swell_best,
    swell_candidate_sums,
    swell_push,
)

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
        self._log_step = math.log(self.periods_s[1] / self.periods_s[0])
        # the candidates' pairs and reductions (`controller.kernels.swell_reductions`)
        self._a0, self._a1 = np.zeros(N_PERIODS), np.zeros(N_PERIODS)
        self._reduction = np.zeros(N_PERIODS)
        self.reset()

    def reset(self) -> None:
        """Forget the window and the detection."""
        cap = self._capacity
        # each block's time, roll, and cosines and sines of the candidates (rows), stored twice
        # (slots k and k + capacity) so that the window is always one contiguous slice
        self._t = np.zeros(2 * cap)
        self._y = np.zeros(2 * cap)
        self._cos = np.zeros((2 * cap, N_PERIODS))
        self._sin = np.zeros((2 * cap, N_PERIODS))
        # the staged fit's buffers (`_FitJob`): the window's orthonormal free basis, the
        # roll's residual, the candidates' sums (`controller.observer_kernels`)
        self._q0 = np.zeros((cap, N_FREE))
        self._r0 = np.zeros(cap)
        self._acc = np.zeros((SWELL_ACC_ROWS, N_PERIODS))
        self._sums = np.zeros((SWELL_SUM_ROWS, N_PERIODS))
        self._t0_s = math.nan  # the sinusoids' time origin: the first block's time
        self._job: _FitJob | None = None
        self._stages_per_sample = 1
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
        """Add a sample of the roll about equilibrium (rad) at ``time_s`` (s) and do this
        sample's share of a pending fit (module docstring); True when a fit was judged."""
        if not (math.isfinite(time_s) and math.isfinite(roll_rad)):
            return False
        judged = False
        if self._block_start_s != self._block_start_s:
            self._block_start_s = time_s
        elif time_s - self._block_start_s >= BLOCK_S - 1e-9:
            if self._job is not None:  # the samples of a block did not suffice: finish it
                while self._job is not None:
                    self._advance()
                judged = True
            self._push(self._block_sum_t / self._block_n, self._block_sum_y / self._block_n)
            # the fit's stages over the next block's samples but its last (which starts the
            # next fit): as many a sample as it takes, with as many samples as this block had
            self._stages_per_sample = -(-_FitJob.N_STAGES // max(self._block_n - 1, 1))
            self._block_start_s = time_s
            self._block_sum_t = self._block_sum_y = 0.0
            self._block_n = 0
            self._job = _FitJob(self)
        elif self._job is not None:
            for _ in range(self._stages_per_sample):
                judged = self._advance()
                if self._job is None:
                    break
        self._block_sum_t += time_s
        self._block_sum_y += roll_rad
        self._block_n += 1
        return judged

    def _advance(self) -> bool:
        """One stage of the pending fit; True when it was judged (and is no longer pending)."""
        job = self._job
        if job is None:  # pragma: no cover - the callers check
            return False
        est = job.advance()
        if not job.done:
            return False
        self._job = None
        if est is not None:
            self._judge(est, job.newest_s)
        return True

    def _push(self, t_s: float, y: float) -> None:
        if self._t0_s != self._t0_s:
            self._t0_s = t_s
        h, cap = self._head, self._capacity
        swell_push(self._t, self._y, self._cos, self._sin, self._omega, h, t_s, y, self._t0_s)
        self._head = (h + 1) % cap
        self._n = min(self._n + 1, cap)

    def _ring(self) -> slice:
        """The slots of the blocks in the ring, oldest first (one slice of the doubled ring)."""
        start = (self._head - self._n) % self._capacity
        return slice(start, start + self._n)

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        """The window's block times (s) and roll (rad), oldest first, within `window_s` of
        the newest (copies)."""
        ring = self._ring()
        t, y = self._t[ring], self._y[ring]
        keep = t >= t[-1] - self.window_s if t.size else np.zeros(0, dtype=bool)
        return t[keep], y[keep]

    def _judge(self, est: SwellEstimate, newest_s: float) -> None:
        """Count a fit of the window whose newest block is at ``newest_s`` towards the
        detection."""
        self.last = est
        agree = abs(est.period_s - self._previous_s) <= CONFIRM_AGREEMENT * est.period_s
        self._confirmed = self._confirmed + 1 if est.detected and agree else 0
        self._previous_s = est.period_s if est.detected else math.nan
        if self._confirmed >= CONFIRM_FITS:
            self.period_s = est.period_s
            self.amplitude_rad = est.amplitude_rad
            self.found_time_s = float(newest_s)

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
        span = float(t_s[-1] - t_s[0])
        tau = t_s - t_s[-1]
        q0, r0, rss0 = _residual(self._free_columns(t_s), y)
        # every candidate's cosine and sine (columns), then with the free basis projected out
        ph = np.outer(tau, self._omega)
        C, S = np.cos(ph), np.sin(ph)
        Cp, Sp = C - q0 @ (q0.T @ C), S - q0 @ (q0.T @ S)
        m00, m11, m01 = (Cp * Cp).sum(0), (Sp * Sp).sum(0), (Cp * Sp).sum(0)
        b0, b1 = r0 @ Cp, r0 @ Sp
        det = m00 * m11 - m01 * m01
        raw_det = (C * C).sum(0) * (S * S).sum(0) - (C * S).sum(0) ** 2
        sums = np.empty((SWELL_SUM_ROWS, N_PERIODS))
        for row, value in (
            (SWELL_M00, m00), (SWELL_M11, m11), (SWELL_M01, m01), (SWELL_B0, b0),
            (SWELL_B1, b1), (SWELL_DET, det), (SWELL_RAW_DET, raw_det),
        ):  # fmt: skip
            sums[row] = value
        return self._best(n=n, span=span, rss0=rss0, sums=sums)

    def _free_columns(self, t_s: np.ndarray) -> np.ndarray:
        """The offset and free-roll basis (n, 7) at the window's times."""
        n = t_s.size
        tau = t_s - t_s[-1]  # <= 0: the free roll's envelope grows into the past
        span = float(t_s[-1] - t_s[0])
        env = np.exp(-self._decay_1_s * tau)
        c, s = env * np.cos(self._wd_rad_s * tau), env * np.sin(self._wd_rad_s * tau)
        u = tau / max(span, 1.0)
        return np.column_stack((np.ones(n), c, s, u * c, u * s, u * u * c, u * u * s)[:N_FREE])

    def _best(
        self,
        *,
        n: int,
        span: float,
        rss0: float,
        sums: np.ndarray,
    ) -> SwellEstimate:
        """The best candidate and the detection tests (module docstring), from each
        candidate's projected Gram matrix ``[[m00, m01], [m01, m11]]``, its correlations
        ``b0, b1`` with the residual and the Gram determinants with and without the
        projection (``sums``' rows, `controller.observer_kernels.SWELL_M00` ...)."""
        a0, a1, reduction = self._a0, self._a1, self._reduction
        # the best candidate and whether it is a line, not the edge of the range or of the
        # region the free roll explains (`controller.observer_kernels.swell_best`)
        k, interior, shift = swell_best(
            sums, self.periods_s, span, MIN_DISTINCT_FRACTION**2, MIN_PERIODS_IN_WINDOW, a0, a1,
            reduction,
        )  # fmt: skip
        if k < 0:
            return SwellEstimate(math.nan, 0.0, 0.0, False, span)
        red = reduction.item(k)
        rss1 = max(rss0 - red, 1e-30)
        f_ratio = (red / 2.0) / (rss1 / max(n - N_FREE - 2, 1))
        amplitude = math.hypot(a0.item(k), a1.item(k))
        period = self.periods_s.item(k)
        if interior:
            period = float(self.periods_s[k] * math.exp(shift * self._log_step))
        detected = (
            interior
            and f_ratio > self.f_threshold
            and amplitude > self.min_amplitude_rad
            and span >= MIN_PERIODS_IN_WINDOW * period
        )
        return SwellEstimate(period, amplitude, f_ratio, detected, span)


_EMPTY = np.zeros(0)


class _FitJob:
    """One fit of a detector's window in `N_STAGES` stages (the module docstring's step 2),
    `advance` doing the next one; `done` once judged.

    The sums are `SwellDetector.fit`'s, with the candidates' columns taken from the ring's
    cosines and sines at the blocks' own times (their time origin drops out): for the two
    columns ``C, S`` of a candidate and the free basis ``Q0``, ``m00 = C'C - |Q0'C|^2``,
    ``m01 = C'S - (Q0'C).(Q0'S)``, ``m11 = S'S - |Q0'S|^2``, ``b = r0'[C S]`` (``r0`` is
    orthogonal to ``Q0``) and the raw determinant ``C'C S'S - (C'S)^2``. Compiled
    (`controller.observer_kernels`): the window, its basis and the residual in the first stage
    (`swell_basis`), the candidates' sums in the next `SUM_STAGES`, a share of the window's
    blocks each (`swell_candidate_sums`), the best candidate and the judgement in the last; into the
    detector's buffers (no allocation a sample but the basis' QR).
    """

    #: The stages: the window, its free basis and the roll's residual; the candidates' sums
    #: in `SUM_STAGES` shares; the best candidate and the judgement.
    N_STAGES = 8
    SUM_STAGES = N_STAGES - 2

    def __init__(self, det: SwellDetector) -> None:
        self._det = det
        self._stage = 0
        self.done = False
        self.newest_s = math.nan
        self._m = 0
        self._span_s = 0.0
        self._rss0 = 0.0
        # the window's views: the basis, the residual, the candidates' cosines and sines
        self._q0 = self._r0 = self._cos = self._sin = _EMPTY

    def advance(self) -> SwellEstimate | None:
        """Do the next stage; the estimate at the last one (None while pending, or for a
        window too short to fit)."""
        det = self._det
        stage = self._stage
        self._stage += 1
        if stage == 0:
            ring = det._ring()
            t = det._t[ring]
            first, self._rss0 = swell_basis(
                t, det._y[ring], det.window_s, det._decay_1_s, det._wd_rad_s, det._q0, det._r0
            )
            m = t.size - first
            if m < 16:
                self.done = True
                return None
            self._m = m
            self.newest_s = float(t[-1])
            self._span_s = float(t[-1] - t[first])
            rows = slice(ring.start + first, ring.stop)
            self._q0, self._r0 = det._q0[:m], det._r0[:m]
            self._cos, self._sin = det._cos[rows], det._sin[rows]
            return None
        if stage <= self.SUM_STAGES:  # this stage's share of the window's blocks
            k, m = stage - 1, self._m
            i0, i1 = k * m // self.SUM_STAGES, (k + 1) * m // self.SUM_STAGES
            swell_candidate_sums(
                self._q0, self._r0, self._cos, self._sin, i0, i1, det._acc, det._sums
            )
            return None
        self.done = True
        return det._best(n=self._m, span=self._span_s, rss0=self._rss0, sums=det._sums)


def _orthonormal(free: np.ndarray) -> np.ndarray:
    """The reduced QR's ``Q`` of ``free`` (n, k): LAPACK's ``dgeqrf`` and ``dorgqr``, as
    ``np.linalg.qr`` calls them (the same ``Q`` to the bit), without its wrapper's overhead
    (8 against 23 µs for 241 x 7)."""
    qr, tau, _, _ = dgeqrf(free)
    q, _, _ = dorgqr(qr, tau)
    return np.ascontiguousarray(q)


def _residual(free: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The orthonormal basis of ``free``'s columns, the residual of ``y`` after it and the
    residual's sum of squares."""
    q0 = _orthonormal(free)
    r0 = y - q0 @ (q0.T @ y)
    return q0, r0, float(r0 @ r0)
