"""Contact phases: the touchdown press, the load-transfer ramp and the release.

TOUCHDOWN
    The hoist follows the estimated deck speed, lowering ``touchdown_press_speed_m_s``
    relative to it (until the laser confirms the contact: the envelope's
    ``touchdown_speed_m_s``; in the blind creep: the approach envelope on the pessimistic gap,
    at a gain of at most `BLIND_GAIN_1_S`).
LOAD_TRANSFER
    The rope-force reference ramps from the force at touchdown down by the container's weight
    (`LoadTransfer.start`, ``transfer_strategy`` "timed": untimed over
    ``transfer_period_factor`` roll periods, or timed to cancel the roll present), or steps
    (``"instant"``, ``"zv"``, ``"zvd"``, ``"bangbang"``: `shaper_steps`; ``"auto"``:
    `budget_steps`; ``"min_time"``: `min_time_steps` at the caused-roll budget); the bang-bang's
    second step goes back up to the touchdown's force (the rope
    takes weight back: the hook hoists relative to the deck); the last reference lies
    ``transfer_slack_fraction`` of the weight below the end force (a slack rope). Speed
    reference: the deck's predicted speed plus ``(dF_ref/dt + k_F*(F_ref - F) + k_I*int(F_ref -
    F))/k_rope`` (the integral clamped, held on the slack reference and in the air: it takes out
    the error of the deck's estimated speed; controller/README.md, "The force loop's gains");
    never paying out relative to the deck while the laser sees a gap. The deck's predicted speed
    (``deck_feedforward``, for the steps: `FEEDFORWARD_STRATEGIES`) is its estimated speed plus
    its acceleration (the roll model's
    ``p' = a21 e + a22 p + b2 dM``, times the deck slope) times the drive's lag and half a
    control period: a proportional loop behind a lagging drive would otherwise hold a force
    error of ``k_rope * a_deck * lag / k_F`` (11 % of a 36 t box's weight on the paper
    scenario's rolling deck, 0.04 m/s^2), which the loop then works off for seconds.
RELEASED
    The hook is lowered by the slack fixed at release (`LoadTransfer.release`) and held; more
    slack when the roll tensions the rope again anyway.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from controller.config import MPCConfig
from controller.measurement import TIME_ROUNDING_S
from controller.prediction import OperatingPoint
from controller.status import F_ROPE_MISSING

__all__ = ["BLIND_GAIN_1_S", "LoadTransfer", "budget_steps", "min_time_steps", "shaper_steps"]

#: Largest gain (1/s) of the blind creep's envelope on the pessimistic gap estimate: without
#: the laser the estimate drifts, and the deck-side gain of the approach envelope would turn
#: that into speed.
BLIND_GAIN_1_S = 0.5
#: The strategies whose force loop feeds the deck's acceleration forward (``deck_feedforward``):
#: the steps. The ramps keep the deck's speed now: the timed ramp's plan, timed against the
#: present roll, cancels it worse with the feed-forward (paper scenario, 1.5 deg free roll:
#: residual 0.193 deg against 0.037 deg), and the untimed ramp's reference moves slowly.
FEEDFORWARD_STRATEGIES = ("instant", "zv", "zvd", "bangbang", "auto", "min_time")
#: After a step of the rope-force reference the force loop's integral holds for this many
#: proportional time constants (1/force_gain_1_s): e^-3, 5 % of the step, is left.
INTEGRAL_HOLD_GAINS = 3.0
#: The least gain (1/s) that hold is computed with (a proportional gain of 0 holds 30 s).
INTEGRAL_HOLD_GAIN_MIN_1_S = 0.1
#: Least static-heel change (rad) a timed transfer is planned for.
MIN_HEEL_CHANGE_RAD = 1e-9
#: Round-off allowed on the extra slack's cap (m).
SLACK_CAP_ROUNDING_M = 1e-12
#: Extra slack is added at most once per this many samples.
RETENSION_INTERVAL_STEPS = 5
#: The largest |sin(x)/x| past its first zero (at x = 4.4934): the second branch's limit.
_SINC_SECOND_EXTREMUM_X = 4.493409457909064
_SINC_BISECTIONS = 60
#: Smallest x of the bisection on the first branch (sin(x)/x is 1 to round-off below it).
_SINC_X_MIN = 1e-12
#: Round-off of the steps' summed fractions: the last step lands exactly on the end force.
_FRACTION_ROUNDING = 1e-12
#: Largest damping ratio a shaper is planned for (a critically damped model would put the
#: second step at an infinite time; at 0.99 its weight is 3e-10 of the first).
_SHAPER_DAMPING_MAX = 0.99
#: Newton iterations of `min_time_steps` (it converges in at most 6 from the undamped closed
#: form for damping ratios up to 0.2 and budgets up to 0.99).
_MIN_TIME_ITERATIONS = 30
#: Newton's stopping step, relative to the period, and the residual's tolerance on the
#: returned steps (else the two-step `budget_steps`).
_MIN_TIME_STEP_TOL = 1e-14
_MIN_TIME_RESIDUAL_TOL = 1e-9
#: Largest ``low_fraction`` of `min_time_steps`: from 1/2 on, the dip to it cannot cancel the
#: first step's oscillation (undamped: ``|1 - b e^(-i w t1) + b e^(-i w t2)| >= 1 - 2 b``,
#: ``b = 1 - low_fraction``).
LOW_FRACTION_MAX = 0.5
_NAN = math.nan
_isnan = math.isnan


class LoadTransfer:
    """The contact phases' commands and the release (see the module docstring).

    Parameters
    ----------
    config : MPCConfig
        ``landing`` section, ``dt_s`` and the hoist's acceleration limit.
    weight_n : float
        The container's weight (N).
    deck_sinkage_m_n : float
        Parallel sinkage of the deck per newton resting on it (m/N).
    """

    def __init__(self, config: MPCConfig, weight_n: float, deck_sinkage_m_n: float) -> None:
        self._lp = config.landing
        self._dt_s = config.dt_s
        self._change_max_m_s = config.hoist.max_acceleration_m_s2 * config.dt_s
        #: how far ahead the deck's speed is fed forward (s): the drive's lag and the zero-order
        #: hold's half period
        lp = config.landing
        self._lead_s = (
            config.hoist.drive_lag_s + 0.5 * config.dt_s
            if lp.deck_feedforward and lp.transfer_strategy in FEEDFORWARD_STRATEGIES
            else 0.0
        )
        self._weight_n = weight_n
        self._sinkage_m_n = deck_sinkage_m_n
        self.reset()

    def reset(self) -> None:
        #: The hanging force when the transfer started (N).
        self.start_force_n = self._weight_n
        self._ramp_start_s = 0.0
        self._ramp_duration_s = 0.0
        self._hold_force_n = self._weight_n  # the force held until the ramp starts
        #: shaped transfer: (time after the start s, rope-force reference from then N) per step
        self._steps: tuple[tuple[float, float], ...] = ()
        #: (ramp start s, ramp duration s, roll amplitude rad at touchdown) of the transfer.
        self.plan: tuple[float, float, float] = (_NAN, _NAN, _NAN)
        self._released_height_m = _NAN
        self._payout_target_m = _NAN
        self._retension_s = 0.0
        self._above_since_s = _NAN
        self._extra_slack_m = 0.0
        #: The slack paid out at release (m; nan before).
        self.release_slack_m = _NAN
        #: the hanging model's roll acceleration per (heel deviation, rate, weight on deck)
        #: (1/s^2, 1/s, rad/s^2/N) and its deck slope (m/rad): the deck's acceleration
        self._deck_accel = (0.0, 0.0, 0.0, 0.0)
        #: transfers started since the reset (a landing's second one steps down monotonically)
        self._starts = 0
        #: the force loop's integral, as the speed it adds (m/s), and its last sample time (s)
        self._integral_m_s = 0.0
        self._integral_time_s = _NAN
        self._integral_ref_n = _NAN
        self._integral_hold_until_s = _NAN
        self._touchdown_force_n = _NAN

    # ------------------------------------------------------------------ TOUCHDOWN
    def touchdown_speed_m_s(
        self,
        *,
        deck_speed_m_s: float,
        gap_m: float,
        blind: bool,
        pessimistic_gap_m: float,
    ) -> float:
        """The press's speed reference: the deck's speed less the closing speed."""
        lp = self._lp
        closing = lp.touchdown_press_speed_m_s
        if blind:
            # the approach envelope on the pessimistic gap
            k_blind = min(lp.envelope_gain_1_s, BLIND_GAIN_1_S)
            creep = lp.touchdown_speed_m_s + k_blind * max(pessimistic_gap_m, 0.0)
            if creep > closing:
                closing = creep
        elif not _isnan(gap_m) and gap_m > lp.contact_gap_m and lp.touchdown_speed_m_s > closing:
            # until the laser confirms the contact, close at the envelope's touchdown speed (a
            # noisy sample at the contact gap must not leave the last centimetres to the
            # slower press)
            closing = lp.touchdown_speed_m_s
        return deck_speed_m_s - closing

    # ------------------------------------------------------------------ LOAD_TRANSFER
    @property
    def ramp_end_s(self) -> float:
        return self._ramp_start_s + self._ramp_duration_s

    def start(
        self,
        *,
        time_s: float,
        rope_force_n: float,
        hanging_force_n: float,
        before: OperatingPoint,
        after: OperatingPoint,
        roll: tuple[float, float],
    ) -> None:
        """When and how fast the rope force ramps down (at the start of LOAD_TRANSFER).

        Untimed: a ramp of ``transfer_period_factor`` roll periods from now (one period leaves
        no free oscillation of the linear roll). Timed (``transfer_timing``, with a roll of
        amplitude ``a`` about the static heel present): a ramp of the moment over ``T`` moves
        the equilibrium by ``dh`` (the static heel change still to come) and leaves the
        oscillation ``-dh S(T) cos(w (t - t_m))`` about it, ``S = sin(wT/2)/(wT/2)``, ``t_m`` the
        ramp's midpoint. With ``|dh S(T)|`` equal to the amplitude at ``t_m`` and ``t_m`` at the
        phase where the two are opposite, the transfer cancels the roll. Both branches of
        ``S`` (positive for ``wT < 2 pi``, negative up to ``4 pi``) are tried; the one that
        ends first wins. A roll larger than ``|dh S(transfer_min_s)|`` is reduced, not
        cancelled.

        ``roll``: the heel's deviation from the present equilibrium (rad) and the roll rate
        (rad/s), from the observer; ``rope_force_n`` nan when not measured.
        """
        lp = self._lp
        weight = self._weight_n
        self._starts += 1
        self.start_force_n = hanging_force_n
        f_end = self.start_force_n - weight
        f_hold = (
            rope_force_n
            if not _isnan(rope_force_n)
            else self.start_force_n * (1.0 - lp.touchdown_force_drop_fraction)
        )
        f_hold = min(max(f_hold, f_end), self.start_force_n)
        self._hold_force_n = f_hold
        self._touchdown_force_n = f_hold
        self._ramp_start_s = time_s
        self._ramp_duration_s = lp.transfer_period_factor * after.natural_period_s
        self.plan = (time_s, self._ramp_duration_s, _NAN)
        self._deck_accel = _deck_acceleration_terms(before)
        self._steps = ()
        self._integral_m_s = 0.0
        self._integral_time_s = _NAN
        self._integral_ref_n = _NAN
        self._integral_hold_until_s = _NAN
        strategy = lp.transfer_strategy
        if strategy != "timed" and strategy != "ramp":
            self._start_steps(
                time_s=time_s,
                f_hold=f_hold,
                f_end=f_end,
                heel_change_rad=after.heel_rad - before.heel_rad,
                after=after,
                strategy=strategy,
            )
            return
        if strategy == "ramp" or not lp.transfer_timing or weight <= 0.0:
            self._hold_force_n = self.start_force_n  # the untimed ramp starts at the hanging force
            return
        frac = (f_hold - f_end) / weight  # the part of the weight still to transfer
        dh = (after.heel_rad - before.heel_rad) * frac
        e, p = roll  # roll about the present equilibrium (with the steady moment)
        w = 2.0 * math.pi / after.natural_period_s
        zeta = after.damping_ratio
        a = math.hypot(e, p / w)
        if a < lp.transfer_min_roll_rad or abs(dh) < MIN_HEEL_CHANGE_RAD or a > 2.0 * abs(dh):
            # nothing to cancel, or too little weight to cancel much of it (a light
            # container on a rolling ship): the untimed ramp
            self._hold_force_n = self.start_force_n
            return
        phi = math.atan2(p / w, e)  # e(t) = a cos(w (t - t_c) - phi)
        best: tuple[float, float, float] | None = None
        t_s = time_s
        for branch in (1, 2):
            T = lp.transfer_min_s
            t_m = t_s + 0.5 * T
            for _ in range(3):  # the amplitude at t_m decays with the damping: iterate
                a_m = a * math.exp(-zeta * w * (t_m - t_s))
                T = _ramp_duration(a_m / abs(dh), w, branch, lp.transfer_min_s)
                if _isnan(T):
                    break
                s_T = math.sin(0.5 * w * T) / (0.5 * w * T)
                psi = 0.0 if dh * s_T > 0.0 else math.pi  # the free phase to meet at t_m
                k0 = (w * (t_s + 0.5 * T - t_s) - phi - psi) / (2.0 * math.pi)
                t_m = t_s + (phi + psi + 2.0 * math.pi * math.ceil(k0)) / w
            if _isnan(T):
                continue
            end = t_m + 0.5 * T
            if best is None or end < best[0] + best[1]:
                best = (t_m - 0.5 * T, T, a)
        if best is not None:
            self._ramp_start_s, self._ramp_duration_s = best[0], best[1]
            self.plan = best

    def _start_steps(
        self,
        *,
        time_s: float,
        f_hold: float,
        f_end: float,
        heel_change_rad: float,
        after: OperatingPoint,
        strategy: str,
    ) -> None:
        """A transfer in steps of the rope force down to ``f_end`` (N).

        The steps shape the whole weight from the hanging force: the part the touchdown has
        already taken off (``f_hold`` below it, a few per cent within a second of the start)
        counts towards the first step, and no step asks for more force than ``f_hold``. A
        negative step (bang-bang's second) asks the rope to take weight back, up to ``f_hold``
        at most: the deck keeps the touchdown's share and the container never lifts off.
        Paper scenario, calm ship, ZVD: residual roll 0.06 deg against 0.17 deg with the steps
        shaped on the rest from ``f_hold`` alone.
        """
        lp = self._lp
        zeta = min(after.damping_ratio, _SHAPER_DAMPING_MAX)
        period_s = after.natural_period_s
        weight = self._weight_n
        f_start = self.start_force_n
        # the least share of the weight a step back up (bang-bang) leaves on the deck: the
        # touchdown's, at least transfer_deck_share_min
        low = min(max((f_start - f_hold) / weight, 0.0), 1.0) if weight > 0.0 else 0.0
        low = max(low, lp.transfer_deck_share_min)
        # a transfer started again in the same landing (the ropes took the whole load back,
        # or the gap reopened) steps down monotonically: the step back up of the bang-bang is
        # what may have lifted the box
        bang = low < LOW_FRACTION_MAX and self._starts <= 1
        if strategy == "auto" or strategy == "min_time":
            if abs(heel_change_rad) <= lp.caused_roll_floor_rad:
                steps = shaper_steps(strategy="instant", period_s=period_s, damping_ratio=zeta)
            elif strategy == "min_time" and bang:
                steps = min_time_steps(
                    period_s=period_s,
                    damping_ratio=zeta,
                    fraction=lp.caused_roll_fraction_max,
                    low_fraction=low,
                )
            else:
                steps = budget_steps(
                    period_s=period_s, damping_ratio=zeta, fraction=lp.caused_roll_fraction_max
                )
        elif strategy == "bangbang":
            steps = (
                min_time_steps(
                    period_s=period_s, damping_ratio=zeta, fraction=0.0, low_fraction=low
                )
                if bang
                else shaper_steps(strategy="zv", period_s=period_s, damping_ratio=zeta)
            )
        else:
            steps = shaper_steps(strategy=strategy, period_s=period_s, damping_ratio=zeta)
        slack_n = lp.transfer_slack_fraction * weight
        done = 0.0
        refs = []
        last = len(steps) - 1
        for i, (t_s, amplitude) in enumerate(steps):
            done += amplitude
            # only the last reference asks for a slack rope: an earlier one that reaches the
            # end force (bang-bang's first) is followed by a step back up
            f_ref = f_end - slack_n if i == last else f_start - weight * done
            refs.append((t_s, min(f_ref, f_hold)))
        self._steps = tuple(refs)
        self._ramp_duration_s = steps[-1][0]
        self.plan = (time_s, self._ramp_duration_s, _NAN)

    def transfer_speed_m_s(
        self,
        *,
        time_s: float,
        rope_force_n: float,
        gap_m: float,
        deck_speed_m_s: float,
        roll: tuple[float, float] = (0.0, 0.0),
        weight_on_deck_n: float = 0.0,
    ) -> tuple[float, int]:
        """The ramp's speed reference (m/s) and flags (``ROPE_FORCE_MISSING``).

        ``roll``: the heel's deviation from the present equilibrium (rad) and the roll rate
        (rad/s), from the observer, and ``weight_on_deck_n`` the weight resting on the deck
        (N): the deck's acceleration fed forward (module docstring; zero roll: none).
        """
        lp = self._lp
        T = self._ramp_duration_s
        tau = time_s - self._ramp_start_s
        f_end = self.start_force_n - self._weight_n
        f_hold = self._hold_force_n
        if self._steps:  # a shaped transfer: the reference of the last step reached
            f_ref = f_hold
            for t_step_s, f_step_n in self._steps:
                if tau >= t_step_s - TIME_ROUNDING_S:
                    f_ref = f_step_n
            df_ref = 0.0
        elif tau < 0.0:  # waiting for the roll phase: hold the force of the touchdown
            f_ref = f_hold
            df_ref = 0.0
        elif T > 0.0 and tau < T:
            f_ref = f_hold + (f_end - f_hold) * tau / T
            df_ref = (f_end - f_hold) / T
        else:
            f_ref = f_end - lp.transfer_slack_fraction * self._weight_n
            df_ref = 0.0
        a_e, a_p, a_w, c = self._deck_accel
        e, p = roll
        deck_accel = c * (a_e * e + a_p * p + a_w * weight_on_deck_n)
        v_deck = deck_speed_m_s + self._lead_s * deck_accel + self._sinkage_m_n * df_ref
        k_rope = lp.rope_stiffness_n_m
        flags = 0
        in_air = not _isnan(gap_m) and gap_m > lp.contact_gap_m
        if not _isnan(rope_force_n):
            error_n = f_ref - rope_force_n
            self._integrate(
                time_s=time_s, rope_force_n=rope_force_n, f_ref=f_ref, f_end=f_end, in_air=in_air
            )
            target = v_deck + (df_ref + lp.force_gain_1_s * error_n) / k_rope + self._integral_m_s
        else:
            target = v_deck + df_ref / k_rope + self._integral_m_s
            flags = F_ROPE_MISSING
        if in_air:
            target = max(target, v_deck)  # never pay out while the laser sees a gap
        return target, flags

    def _integrate(
        self, *, time_s: float, rope_force_n: float, f_ref: float, f_end: float, in_air: bool
    ) -> None:
        """The force loop's integral of ``F_ref - F`` over the sample since the last (its
        speed, clamped to ``force_integral_max_m_s``): in contact, the error of the deck's
        estimated speed. It holds where the error is not that:

        * while the reference asks for a slack rope (below the end force: the error is the
          slack) and while the laser sees a gap;
        * for `INTEGRAL_HOLD_GAINS` over ``force_gain_1_s`` after the reference steps (the
          proportional loop's own transient: ZVD's second step wound it up to 0.033 m/s of
          pay-out and its transfer caused 0.66 deg against 0.05 deg on the calm paper case);
        * while the reference asks for more than the rope held at the transfer's start (the
          ramps start at the hanging force, above the touchdown's: the integral would take the
          whole weight back onto the rope).
        """
        lp = self._lp
        last, self._integral_time_s = self._integral_time_s, time_s
        if f_ref != self._integral_ref_n:
            self._integral_ref_n = f_ref
            self._integral_hold_until_s = time_s + INTEGRAL_HOLD_GAINS / max(
                lp.force_gain_1_s, INTEGRAL_HOLD_GAIN_MIN_1_S
            )
        if (
            _isnan(last)
            or lp.force_integral_gain_1_s2 <= 0.0
            or in_air
            or f_ref < f_end
            or f_ref > self._touchdown_force_n
            or time_s < self._integral_hold_until_s - TIME_ROUNDING_S
        ):
            return
        dt = time_s - last
        if not dt > 0.0:
            return
        error_n = f_ref - rope_force_n
        v = self._integral_m_s + lp.force_integral_gain_1_s2 * error_n * dt / lp.rope_stiffness_n_m
        cap = lp.force_integral_max_m_s
        self._integral_m_s = min(max(v, -cap), cap)

    def ready_to_release(self, *, time_s: float, rope_force_n: float) -> bool:
        """The ramp has ended and the rope force is down to ``release_force_fraction`` of the
        weight above its end (without a reading: ``touchdown_confirm_s`` after the end)."""
        lp = self._lp
        t_end = self.ramp_end_s
        if not time_s >= t_end - TIME_ROUNDING_S:
            return False
        f_end = self.start_force_n - self._weight_n
        thr = f_end + lp.release_force_fraction * self._weight_n
        if not _isnan(rope_force_n):
            return rope_force_n <= thr
        return time_s >= t_end + lp.touchdown_confirm_s

    # ------------------------------------------------------------------ RELEASED
    def release(
        self,
        *,
        time_s: float,
        position_m: float,
        estimated_height_m: float,
        after: OperatingPoint,
        roll: tuple[float, float],
    ) -> None:
        """Fix the slack to pay out: the deck's largest fall below its present height over the
        roll the observer estimates about the loaded static heel (``roll``: deviation ``e``,
        rate ``p``), ``|c| a + c e`` for the amplitude ``a = sqrt(e^2 + (p/w)^2)``, times
        ``release_slack_factor``, plus ``release_slack_margin_m``. A deck that falls away under
        the held hook takes the container with it and tensions the rope; one that rises slackens
        it further. (Paper scenario, instant transfer, released 2.0 deg above the loaded heel:
        the deck falls 0.66 m after release; a slack sized on its rise, 0.03 m, let the rope
        lift the whole weight again for 1.2 s.)"""
        lp = self._lp
        e, p = roll
        w = 2.0 * math.pi / after.natural_period_s
        a = math.hypot(e, p / w)
        c = after.deck_slope_m_rad
        fall = max(0.0, abs(c) * a + c * e)
        slack = lp.release_slack_factor * fall + lp.release_slack_margin_m
        z = position_m if not _isnan(position_m) else estimated_height_m
        self._released_height_m = z
        self._payout_target_m = z - slack
        self.release_slack_m = slack
        self._retension_s = time_s
        self._above_since_s = _NAN
        self._extra_slack_m = 0.0

    def released_speed_m_s(self, *, time_s: float, rope_force_n: float, position_m: float) -> float:
        """Lower the hook by the slack decided at release, then hold; more slack if the rope
        takes load again (above ``release_retension_fraction`` of the weight, for
        ``release_retension_s``, at most ``release_extra_slack_max_m`` in all)."""
        lp = self._lp
        t = time_s
        f = rope_force_n
        if not _isnan(f):
            thr = (
                self.start_force_n - self._weight_n + lp.release_retension_fraction * self._weight_n
            )
            if f > thr:
                if _isnan(self._above_since_s):
                    self._above_since_s = t
                if (
                    t - self._above_since_s >= lp.release_retension_s
                    and t - self._retension_s >= self._dt_s * RETENSION_INTERVAL_STEPS
                    and self._extra_slack_m + lp.release_slack_margin_m
                    <= lp.release_extra_slack_max_m + SLACK_CAP_ROUNDING_M
                ):
                    self._payout_target_m -= lp.release_slack_margin_m
                    self._extra_slack_m += lp.release_slack_margin_m
                    self._retension_s = t
            else:
                self._above_since_s = _NAN
        target = 0.0
        if not _isnan(position_m):
            self._released_height_m = position_m
        remaining = self._released_height_m - self._payout_target_m
        if remaining > 0.0:
            target = -min(
                lp.release_payout_speed_m_s,
                math.sqrt(self._change_max_m_s / self._dt_s * remaining),  # braking at half a_max
            )
        return target


def shaper_steps(
    *, strategy: str, period_s: float, damping_ratio: float
) -> tuple[tuple[float, float], ...]:
    """The steps of a shaped transfer: (time after the start s, fraction of the heel change).

    The input is the heel change ``D`` of the load (proportional to the rope force taken off).
    For a linear roll of undamped period ``T_n`` and damping ratio ``zeta`` (damped period
    ``T_d = T_n / sqrt(1 - zeta^2)``, ``K = exp(-zeta pi / sqrt(1 - zeta^2))``):

    * ``"instant"``: ``D`` at once;
    * ``"zv"`` (zero vibration): ``1/(1+K)`` at 0 and ``K/(1+K)`` at ``T_d/2`` (1/2, 1/2
      undamped); the second step's free oscillation cancels the first's;
    * ``"zvd"`` (zero vibration and derivative): ``1, 2K, K^2`` over ``(1+K)^2`` at 0,
      ``T_d/2`` and ``T_d`` (1/4, 1/2, 1/4 undamped): the residual also has zero slope in the
      frequency, so a roll period 10 % off leaves ``cos^2(pi/2 * 1.1)`` = 2.4 % of an instant
      transfer's roll (ZV: 16 %), at the price of twice the duration;
    * ``"bangbang"``: the time-optimal transfer with zero residual, ``D`` at 0, ``-D`` at
      ``t1``, ``D`` at ``t2`` (the deck's share of the weight 1, 0, 1; undamped ``T/6``,
      ``T/3``): `min_time_steps` with no budget and nothing kept on the deck.

    Parameters
    ----------
    strategy : str
        ``"instant"``, ``"zv"``, ``"zvd"`` or ``"bangbang"``.
    period_s : float
        Undamped natural roll period ``T_n`` (s), > 0.
    damping_ratio : float
        Roll damping ratio ``zeta``, in [0, 1).

    Returns
    -------
    tuple of (float, float)
        Step times (s, increasing from 0) and fractions (summing to 1; ``"bangbang"``'s
        second is negative).

    Raises
    ------
    ValueError
        On an unknown strategy, a period not > 0 or a damping ratio outside [0, 1).
    """
    if not period_s > 0.0 or not math.isfinite(period_s):
        raise ValueError(f"period_s: {period_s!r} s; allowed (0, inf)")
    if not 0.0 <= damping_ratio < 1.0:
        raise ValueError(f"damping_ratio: {damping_ratio!r}; allowed [0, 1)")
    if strategy == "instant":
        return ((0.0, 1.0),)
    root = math.sqrt(1.0 - damping_ratio * damping_ratio)
    half_s = 0.5 * period_s / root
    k = math.exp(-damping_ratio * math.pi / root)
    if strategy == "zv":
        return ((0.0, 1.0 / (1.0 + k)), (half_s, k / (1.0 + k)))
    if strategy == "zvd":
        n = (1.0 + k) * (1.0 + k)
        return ((0.0, 1.0 / n), (half_s, 2.0 * k / n), (2.0 * half_s, k * k / n))
    if strategy == "bangbang":
        return min_time_steps(period_s=period_s, damping_ratio=damping_ratio, fraction=0.0)
    raise ValueError(f"strategy: {strategy!r}; allowed 'instant', 'zv', 'zvd', 'bangbang'")


def budget_steps(
    *, period_s: float, damping_ratio: float, fraction: float
) -> tuple[tuple[float, float], ...]:
    """The shortest two-step transfer whose caused roll is ``fraction`` of an instant one's.

    Two steps ``A1 = 1/(1+K_t)`` at 0 and ``A2 = K_t/(1+K_t)`` at ``t``, ``K_t = exp(-zeta
    w_n t)`` (the second step's oscillation as large as the first's has become by then), leave
    ``(2/(1+K_t)) |cos(pi t/T_d)|`` of the roll an instant transfer leaves at the same time
    (the phasors ``A1 + A2 exp(zeta w_n t) exp(i w_d t)`` against 1), ``T_d`` the damped period.
    Undamped: ``|cos(pi t/T)|``, met first at ``t = (T/pi) acos(fraction)``; ``fraction = 0``
    is ZV (``t = T_d/2``), ``fraction >= 1`` the instant transfer. ``t`` by bisection on
    ``(0, T_d/2]``, where the residual falls monotonically.

    Parameters
    ----------
    period_s : float
        Undamped natural roll period ``T_n`` (s), > 0.
    damping_ratio : float
        Roll damping ratio, in [0, 1).
    fraction : float
        Caused roll allowed, as a fraction of an instant transfer's, in [0, 1].

    Returns
    -------
    tuple of (float, float)
        (time after the start s, fraction of the heel change) per step.
    """
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction: {fraction!r}; allowed [0, 1]")
    zv = shaper_steps(strategy="zv", period_s=period_s, damping_ratio=damping_ratio)
    if fraction >= 1.0:
        return ((0.0, 1.0),)
    if fraction <= 0.0:
        return zv
    root = math.sqrt(1.0 - damping_ratio * damping_ratio)
    wn = 2.0 * math.pi / period_s
    td = period_s / root

    def residual(t_s: float) -> float:
        k = math.exp(-damping_ratio * wn * t_s)
        return 2.0 / (1.0 + k) * abs(math.cos(math.pi * t_s / td))

    lo, hi = 0.0, 0.5 * td
    if residual(lo) <= fraction:
        return ((0.0, 1.0),)
    for _ in range(_SINC_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if residual(mid) > fraction:
            lo = mid
        else:
            hi = mid
    k = math.exp(-damping_ratio * wn * hi)
    return ((0.0, 1.0 / (1.0 + k)), (hi, k / (1.0 + k)))


def min_time_steps(
    *, period_s: float, damping_ratio: float, fraction: float, low_fraction: float = 0.0
) -> tuple[tuple[float, float], ...]:
    """The shortest transfer with the deck's share of the weight in ``[low_fraction, 1]`` whose
    caused roll is ``fraction`` of an instant one's: 1 from 0, ``low_fraction`` from ``t1``, 1
    from ``t2`` (bang-bang).

    A transfer need not be monotone while the container sits on the deck: the rope may take
    weight back (up to the touchdown's force, ``low_fraction`` left on the deck) before the
    release. With ``b = 1 - low_fraction`` and ``lambda = zeta w_n - i w_d`` the steps leave
    ``|g|``, ``g = 1 - b exp(lambda t1) + b exp(lambda t2)``, of the roll an instant transfer
    leaves at the same time (the phasors of `budget_steps`). The shortest ``t2`` with ``|g| =
    fraction`` has ``d|g|/dt1 = 0`` there, so ``g = fraction (i lambda / w_n)
    exp(-i w_d t1)``: a complex equation in ``t1, t2``, solved by Newton from the undamped
    closed form (``cos(w t2) = ((b + f)^2 - 1 - b^2) / (2 b)``, ``t1`` at the phase of ``1 + b
    exp(-i w t2)``). Undamped, ``low_fraction = 0``: ``t1 = t2/2``, ``t2 = (T/pi) acos((1 +
    f)/2)``: ``T/3`` for ``f = 0`` (a phase-plane argument: no input in [0, 1] brings the
    oscillator to rest sooner), 0.315 ``T`` for 0.1, 0.285 ``T`` for 0.25, 0.230 ``T`` for
    0.5; two monotone steps (`budget_steps`) need ``T/2``, 0.468 ``T``, 0.420 ``T``, 0.333 ``T``.
    Pure floats, a few microseconds; where no such profile exists (a ``low_fraction`` near 1/2
    with little budget) or Newton does not converge, the two steps of `budget_steps`.

    Parameters
    ----------
    period_s : float
        Undamped natural roll period ``T_n`` (s), > 0.
    damping_ratio : float
        Roll damping ratio, in [0, 1).
    fraction : float
        Caused roll allowed, as a fraction of an instant transfer's, in [0, 1].
    low_fraction : float, optional
        The deck's least share of the weight during the transfer, in [0, 1/2).

    Returns
    -------
    tuple of (float, float)
        ``((0, 1), (t1, -b), (t2, b))``, (time after the start s, fraction of the heel change)
        per step; ``((0, 1),)`` for ``fraction`` 1.

    Raises
    ------
    ValueError
        On a period not > 0, a damping ratio outside [0, 1), a fraction outside [0, 1] or a
        low fraction outside [0, 1/2).
    """
    if not period_s > 0.0 or not math.isfinite(period_s):
        raise ValueError(f"period_s: {period_s!r} s; allowed (0, inf)")
    if not 0.0 <= damping_ratio < 1.0:
        raise ValueError(f"damping_ratio: {damping_ratio!r}; allowed [0, 1)")
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction: {fraction!r}; allowed [0, 1]")
    if not 0.0 <= low_fraction < LOW_FRACTION_MAX:
        raise ValueError(f"low_fraction: {low_fraction!r}; allowed [0, {LOW_FRACTION_MAX:g})")
    if fraction >= 1.0:
        return ((0.0, 1.0),)
    times = _min_time_switches(
        period_s=period_s, damping_ratio=damping_ratio, fraction=fraction, b=1.0 - low_fraction
    )
    if times is None:
        return budget_steps(period_s=period_s, damping_ratio=damping_ratio, fraction=fraction)
    b = 1.0 - low_fraction
    return ((0.0, 1.0), (times[0], -b), (times[1], b))


def _min_time_switches(
    *, period_s: float, damping_ratio: float, fraction: float, b: float
) -> tuple[float, float] | None:
    """``(t1, t2)`` of `min_time_steps` (s), or None where Newton finds no valid pair."""
    wn = 2.0 * math.pi / period_s
    wd = wn * math.sqrt(1.0 - damping_ratio * damping_ratio)
    lam = complex(damping_ratio * wn, -wd)
    tilt = complex(wd, damping_ratio * wn) / wn  # i lambda / w_n
    f = fraction
    cos_t2 = ((b + f) * (b + f) - 1.0 - b * b) / (2.0 * b)
    if not -1.0 < cos_t2 < 1.0:
        return None
    theta2 = math.acos(cos_t2)
    theta1 = math.atan2(b * math.sin(theta2), 1.0 + b * math.cos(theta2))
    t1, t2 = theta1 / wd, theta2 / wd
    t_max = 2.0 * math.pi / wd  # a damped period: beyond it the guess has wandered off
    for _ in range(_MIN_TIME_ITERATIONS):
        z1 = cmath.exp(lam * t1)
        z2 = cmath.exp(lam * t2)
        r1 = cmath.exp(complex(0.0, -wd * t1))
        g = 1.0 - b * z1 + b * z2 - f * tilt * r1
        d1 = -b * lam * z1 + f * tilt * complex(0.0, wd) * r1
        d2 = b * lam * z2
        det = d1.real * d2.imag - d2.real * d1.imag
        if det == 0.0:
            return None
        s1 = (g.real * d2.imag - d2.real * g.imag) / det
        s2 = (d1.real * g.imag - g.real * d1.imag) / det
        t1 -= s1
        t2 -= s2
        if not 0.0 < t1 < t2 < t_max:
            return None
        if abs(s1) + abs(s2) <= _MIN_TIME_STEP_TOL * period_s:
            break
    residual = abs(1.0 - b * cmath.exp(lam * t1) + b * cmath.exp(lam * t2))
    if not abs(residual - f) <= _MIN_TIME_RESIDUAL_TOL:
        return None
    return t1, t2


def _deck_acceleration_terms(op: OperatingPoint) -> tuple[float, float, float, float]:
    """``(a21, a22, -b2*y, c)`` of the operating point's roll model: the roll acceleration
    ``a21 e + a22 p - b2 y W`` for a weight ``W`` resting at the landing point (the filter's
    known moment ``-W y``), and the deck slope ``c`` that turns it into the deck's."""
    A = np.asarray(op.roll.A, dtype=float)
    B = np.asarray(op.roll.B, dtype=float)
    return (
        float(A[1, 0]),
        float(A[1, 1]),
        -float(B[1, 0]) * op.moment_arm_m,
        op.deck_slope_m_rad,
    )


def _ramp_duration(ratio: float, w: float, branch: int, t_min: float) -> float:
    """The ramp duration ``T`` with ``|S(T)| = ratio``, ``S = sin(x)/x``, ``x = w T/2``.

    Branch 1: ``x`` in (0, pi] (``S`` from 1 down to 0); a ratio above ``S(t_min)`` gives
    ``t_min``. Branch 2: ``x`` in (pi, 4.4934] (``S`` from 0 down to its minimum -0.2172); nan
    when the ratio is beyond it. Bisection (pure floats).
    """
    x_min = 0.5 * w * t_min
    if branch == 1:
        lo, hi = _SINC_X_MIN, math.pi
        if ratio >= math.sin(max(x_min, _SINC_X_MIN)) / max(x_min, _SINC_X_MIN) or x_min >= math.pi:
            return t_min if x_min < math.pi else _NAN
        lo = max(lo, x_min)
        for _ in range(_SINC_BISECTIONS):  # S decreasing on (0, pi)
            mid = 0.5 * (lo + hi)
            if math.sin(mid) / mid > ratio:
                lo = mid
            else:
                hi = mid
    else:
        lo, hi = max(math.pi, x_min), _SINC_SECOND_EXTREMUM_X
        if lo >= hi or ratio > -math.sin(hi) / hi:
            return _NAN
        for _ in range(_SINC_BISECTIONS):  # |S| increasing on (pi, 4.4934)
            mid = 0.5 * (lo + hi)
            if -math.sin(mid) / mid < ratio:
                lo = mid
            else:
                hi = mid
    return 2.0 * 0.5 * (lo + hi) / w
