"""Phase supervisor: the transitions APPROACH -> TOUCHDOWN -> LOAD_TRANSFER -> RELEASED.

Contact evidence is the laser gap first: contact is declared when it reads
``<= landing.contact_gap_m``. During a gap dropout: when the rope force drops by
``touchdown_force_drop_fraction`` of the hanging force with the estimated gap that small (the
rope force alone is no evidence: it also dips when the container accelerates down or bounces on
the ropes). Without a gap reading for a while near the deck, or with a flagged drive near the
deck, the approach ends in the blind creep (a TOUCHDOWN on the pessimistic gap).

TOUCHDOWN becomes LOAD_TRANSFER once the rope force has stayed dropped, with the gap at
contact, for ``touchdown_confirm_s`` (without a rope-force reading: the gap at contact for that
long); a gap reopening beyond ``liftoff_gap_m`` returns to APPROACH (``LIFTOFF``).
LOAD_TRANSFER returns to APPROACH when the gap reopens, to TOUCHDOWN when the ropes carry the
whole load again (the container is not resting), and becomes RELEASED when the load transfer
says so (`LoadTransfer.ready_to_release`).

The supervisor also keeps the hanging rope force (filtered while the container is clearly in
the air) and the part of the weight resting on the deck.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any

from controller.config import MPCConfig
from controller.interface import Phase
from controller.measurement import TIME_ROUNDING_S

__all__ = ["PhaseSupervisor", "Transition"]

# (the members as module constants: an enum class attribute costs ~0.1 us a read)
_APPROACH = Phase.APPROACH
_TOUCHDOWN = Phase.TOUCHDOWN
_LOAD_TRANSFER = Phase.LOAD_TRANSFER
_RELEASED = Phase.RELEASED

#: Time constant (s) of the hanging-force filter (a first-order lag on the rope force).
HANGING_FORCE_TIME_CONSTANT_S = 1.0
#: In LOAD_TRANSFER, the ropes carry the whole load again when the rope force is back above
#: ``1 - PRESS_AGAIN_DROP_SHARE * touchdown_force_drop_fraction`` of the hanging force.
PRESS_AGAIN_DROP_SHARE = 0.5
#: In APPROACH, the estimated gap at this fraction of ``landing.contact_gap_m`` declares the
#: contact as the laser's reading at the contact gap does (see `PhaseSupervisor.update`).
ESTIMATED_CONTACT_FRACTION = 0.5


class Transition(IntEnum):
    """What changed in a step (`PhaseSupervisor.update`)."""

    NONE = 0
    #: APPROACH -> TOUCHDOWN on contact evidence.
    CONTACT = 1
    #: APPROACH -> TOUCHDOWN as the blind creep.
    BLIND_CONTACT = 2
    #: TOUCHDOWN or LOAD_TRANSFER -> APPROACH: the gap reopened.
    LIFTOFF = 3
    #: TOUCHDOWN -> LOAD_TRANSFER.
    TRANSFER = 4
    #: LOAD_TRANSFER -> TOUCHDOWN: the container is not resting.
    PRESS_AGAIN = 5
    #: LOAD_TRANSFER -> RELEASED.
    RELEASE = 6


_NONE = Transition.NONE
_CONTACT = Transition.CONTACT
_BLIND_CONTACT = Transition.BLIND_CONTACT
_LIFTOFF = Transition.LIFTOFF
_TRANSFER = Transition.TRANSFER
_PRESS_AGAIN = Transition.PRESS_AGAIN
_RELEASE = Transition.RELEASE


class PhaseSupervisor:
    """The landing's phase and its timers (see the module docstring).

    Parameters
    ----------
    config : MPCConfig
        ``landing`` section; ``measurement.blind_gap_margin_m``.
    weight_n : float
        The container's weight (N).
    """

    def __init__(self, config: MPCConfig, weight_n: float) -> None:
        lp = config.landing
        self._contact_gap_m = lp.contact_gap_m
        self._liftoff_gap_m = lp.liftoff_gap_m
        self._confirm_s = lp.touchdown_confirm_s
        self._drop_fraction = lp.touchdown_force_drop_fraction
        #: The rope force's share of the hanging force at and below which it has dropped.
        self._dropped_share = 1.0 - self._drop_fraction
        #: The estimated gap that declares the contact in APPROACH (m; see `update`).
        self._estimated_contact_gap_m = ESTIMATED_CONTACT_FRACTION * self._contact_gap_m
        self._blind_margin_m = config.measurement.blind_gap_margin_m
        self._hang_gain = min(1.0, config.dt_s / HANGING_FORCE_TIME_CONSTANT_S)
        self._weight_n = weight_n
        self.reset()

    def reset(self) -> None:
        self.phase = _APPROACH
        #: The approach ended in the blind creep (until the contact is confirmed or lost).
        self.blind = False
        #: The rope force with the container hanging (N; the weight until measured).
        self.hanging_force_n = self._weight_n
        self._hanging_measured = False
        #: The part of the container's weight resting on the deck (N).
        self.weight_on_deck_n = 0.0
        self._evidence_since_s = 0.0  # TOUCHDOWN: since when the contact evidence holds
        self._transfer_since_s = 0.0

    def load_on_deck(self, rope_force_n: float) -> None:
        """The weight on the deck before this step's estimate, in the contact phases (TOUCHDOWN,
        LOAD_TRANSFER; the controller calls it in those alone): the hanging force less the rope
        force (within [0, weight]). None while approaching (`reset`, a lift-off), all of it
        once released."""
        phase = self.phase
        if (phase is _TOUCHDOWN or phase is _LOAD_TRANSFER) and rope_force_n == rope_force_n:
            w = self.hanging_force_n - rope_force_n
            self.weight_on_deck_n = min(max(w, 0.0), self._weight_n)

    def update(
        self,
        time_s: float,
        gap_m: float,
        rope_force_n: float,
        observer: Any,
        blind_monitor: Any,
        drive_fault: bool,
        transfer: Any,
    ) -> Transition:
        """One step's transition, from the checked gap and rope force (``nan``: none), the
        observer's gap estimate, the blind-gap monitor, whether the drive is flagged, and the
        load transfer's release condition (all read, none written)."""
        t = time_s
        f = rope_force_n
        f_ok = f == f  # (not nan)
        gap_ok = gap_m == gap_m
        phase = self.phase
        if phase is _APPROACH and f_ok and (not gap_ok or gap_m > self._liftoff_gap_m):
            if not self._hanging_measured:
                self.hanging_force_n = f
                self._hanging_measured = True
            else:
                self.hanging_force_n += self._hang_gain * (f - self.hanging_force_n)
        f_drop = f_ok and f <= self._dropped_share * self.hanging_force_n
        gap_contact = gap_ok and gap_m <= self._contact_gap_m
        if phase is _APPROACH:
            # (a noisy sample may declare it a little early: TOUCHDOWN then closes at the
            # touchdown speed until the laser confirms the contact). The estimate's gap is the
            # gap now, the laser's reading its latency old and noisy (on the wide Monte-Carlo
            # a laser of 8 mm noise read 1.0-1.4 cm over the last five samples before a
            # contact at 2.7 cm/s): the estimate at half the contact gap declares it too (at
            # the full one, sooner than the laser, it closed at the touchdown speed on a deck
            # it was still nearing under the plan, 2.4 against under 2 cm/s on the linear
            # plant), while the laser reads under the lift-off gap (which would end the
            # TOUCHDOWN again at once).
            if (
                gap_contact
                or (not gap_ok and f_drop and observer.gap_m() <= self._contact_gap_m)
                or (
                    gap_ok
                    and gap_m <= self._liftoff_gap_m
                    and observer.gap_m() <= self._estimated_contact_gap_m
                )
            ):
                self.phase = _TOUCHDOWN
                self._evidence_since_s = t
                return _CONTACT
            if (not gap_ok and blind_monitor.close(time_s=t, observer=observer)) or (
                drive_fault and observer.gap_m() < self._blind_margin_m
            ):
                # the gap has not been measured for a while and may be small: creep down on
                # the pessimistic estimate and let the rope force confirm the contact
                self.phase = _TOUCHDOWN
                self._evidence_since_s = t
                self.blind = True
                return _BLIND_CONTACT
            return _NONE
        if phase is _TOUCHDOWN:
            # evidence must hold for touchdown_confirm_s without interruption (a light
            # container's rope force dips by a few per cent when it bounces on the ropes)
            evidence = (f_drop and (gap_contact or not gap_ok)) or (not f_ok and gap_contact)
            lift = self._liftoff_gap_m
            if self.blind:  # a creep from blind_gap_margin_m: lifted off only above it
                lift += self._blind_margin_m
            if gap_ok and gap_m > lift:
                self.blind = False
                self.phase = _APPROACH
                self.weight_on_deck_n = 0.0
                return _LIFTOFF
            if not evidence:
                self._evidence_since_s = t
            elif t - self._evidence_since_s >= self._confirm_s - TIME_ROUNDING_S:
                self.blind = False
                self.phase = _LOAD_TRANSFER
                self._transfer_since_s = t
                return _TRANSFER
            return _NONE
        if phase is _LOAD_TRANSFER:
            held = (
                f_ok
                and f >= (1.0 - PRESS_AGAIN_DROP_SHARE * self._drop_fraction) * self.hanging_force_n
            )
            if gap_ok and gap_m > self._liftoff_gap_m:
                self.phase = _APPROACH
                self.weight_on_deck_n = 0.0
                return _LIFTOFF
            if held and t - self._transfer_since_s >= self._confirm_s:
                # the ropes carry the whole load again: the container is not resting on the
                # deck; press again
                self.phase = _TOUCHDOWN
                self._evidence_since_s = t
                return _PRESS_AGAIN
            if transfer.ready_to_release(time_s=t, rope_force_n=f):
                self.phase = _RELEASED
                self.weight_on_deck_n = self._weight_n
                return _RELEASE
        return _NONE
