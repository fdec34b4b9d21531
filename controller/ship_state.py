"""One ship state shared by every crane working the ship: identified parameters and announced
load transfers (`ShipStateService`), and the known heeling moment they give a crane's
controller (`MomentSchedule`).

Why
---
A crane's landing heels the ship under the others. Unannounced, another crane's transfer is an
unknown moment step that the landing crane's estimator discovers after the fact (as its
disturbance ``d``). Announced, it is a known moment: the service sums the announced
transfers of the *other* cranes into a piecewise-linear moment schedule over a time window
(`ShipStateService.moment_schedule`), which the landing crane's controller takes as a known
input (`controller.LandingMPC.set_known_moments`) and its identification subtracts from the
heel record (`controller.identification.known_moment_response_rad`).

The moment
----------
A transfer passes ``mass_kg`` to the ship (``"load"``) or takes it off (``"discharge"``)
linearly over ``duration_s`` from ``start_s`` (the ramp of ``sim.operation``; 0: a step). Its
heeling moment in the convention of ``ship_model`` (positive heel lifts port, a weight at
``+y`` heels the ship negatively; ``Ship.static_heel_rad(moment)``) is
``M(t) = -s * m * g * y * f(t)``, with ``s = +1`` for a load, ``-1`` for a discharge and
``f`` the done fraction in [0, 1]. Only the transverse moment is known to the controller: a
load's sinkage (about 1 cm per 36 t on B-354), its trim and its change of KG (and so of GM:
0.2 % per 36 t at 2 m above KG) are not in it.

Determinism and threads
-----------------------
Transfers get sequential integer ids in announcement order; every sum runs over them in id
order, so two services fed the same calls give bit-identical schedules. Every method holds
one lock (`threading.RLock`); what it returns is immutable (frozen dataclasses, tuples,
read-only arrays), a snapshot that later calls do not change. Times are the service's clock,
s (one clock for every crane: the operation's, or a PLC network's); a controller whose clock
is offset takes ``time_offset_s``.

The module imports nothing from ``sim`` or ``gateway``: a PLC gateway imports it as it is.
"""

from __future__ import annotations

import bisect
import enum
import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError, require_finite, require_range

__all__ = [
    "AnnouncedTransfer",
    "IdentificationRecord",
    "MomentSchedule",
    "ShipStateService",
    "TransferKind",
    "TransferState",
]

#: Largest mass of one transfer, kg (a 40 ft box at its maximum gross mass is 30.5 t; a
#: twin lift twice that; 80 t as the scenario's gantry loads).
MAX_TRANSFER_MASS_KG = 80e3
#: Longest transfer ramp, s.
MAX_TRANSFER_DURATION_S = 600.0


class TransferKind(enum.Enum):
    """Whether a transfer puts its mass on the ship or takes it off."""

    LOAD = "load"
    DISCHARGE = "discharge"


class TransferState(enum.Enum):
    """An announced transfer's state: still announced (a plan) or completed (as worked)."""

    ANNOUNCED = "announced"
    COMPLETED = "completed"


@dataclass(frozen=True)
class AnnouncedTransfer:
    """One crane's load transfer, as announced to the service (`ShipStateService.announce`).

    Attributes
    ----------
    id : int
        The service's id (sequential, from 0).
    crane : str
    start_s, duration_s : float
        Start of the linear ramp (service clock) and its duration, s.
    mass_kg : float
        Mass transferred, kg, > 0 (the kind says which way).
    x_m, y_m, z_m : float
        The mass's centre of gravity, ship axes (z above the keel), m.
    kind : TransferKind
    state : TransferState
    """

    id: int
    crane: str
    start_s: float
    duration_s: float
    mass_kg: float
    x_m: float
    y_m: float
    z_m: float
    kind: TransferKind
    state: TransferState = TransferState.ANNOUNCED

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def signed_mass_kg(self) -> float:
        """The mass added to the ship, kg (negative for a discharge)."""
        return self.mass_kg if self.kind is TransferKind.LOAD else -self.mass_kg

    @property
    def full_moment_n_m(self) -> float:
        """The heeling moment once the whole mass has passed, N*m (module docstring)."""
        return -self.signed_mass_kg * G_M_S2 * self.y_m

    def done_fraction(self, t_s: float) -> float:
        """The part of the mass passed by ``t_s``, in [0, 1]."""
        if t_s >= self.end_s:
            return 1.0
        if t_s <= self.start_s:
            return 0.0
        return (t_s - self.start_s) / self.duration_s

    def moment_n_m(self, t_s: float) -> float:
        """Its heeling moment at ``t_s``, N*m."""
        return self.full_moment_n_m * self.done_fraction(t_s)


@dataclass(frozen=True)
class IdentificationRecord:
    """What one crane's landing identified, with when (service clock, s) and which crane.

    ``identified`` is a ``controller.identification.IdentifiedShip`` (``LandingMPC.identified``).
    """

    time_s: float
    crane: str
    identified: Any


@dataclass(frozen=True, eq=False)
class MomentSchedule:
    """A known heeling moment against a controller's clock: piecewise linear between
    breakpoints, constant before the first and after the last.

    Attributes
    ----------
    time_s : ndarray, shape (n,)
        Breakpoints, s, strictly increasing (controller clock).
    moment_n_m : ndarray, shape (n,)
        The moment at each, N*m.

    Raises
    ------
    ConfigError
        On arrays of different shapes, non-finite values or times that do not increase.
    """

    time_s: np.ndarray
    moment_n_m: np.ndarray

    def __post_init__(self) -> None:
        t = np.array(self.time_s, dtype=float).reshape(-1)
        m = np.array(self.moment_n_m, dtype=float).reshape(-1)
        if t.shape != m.shape:
            raise ConfigError(
                f"MomentSchedule.moment_n_m: {m.size} values for {t.size} breakpoints"
            )
        if t.size == 0:
            raise ConfigError("MomentSchedule.time_s: at least one breakpoint is needed")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(m))):
            raise ConfigError("MomentSchedule: time_s and moment_n_m must be finite")
        if t.size > 1 and np.any(np.diff(t) <= 0.0):
            raise ConfigError("MomentSchedule.time_s: breakpoints must increase strictly")
        t.setflags(write=False)
        m.setflags(write=False)
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "moment_n_m", m)
        object.__setattr__(self, "_t", t.tolist())
        object.__setattr__(self, "_m", m.tolist())

    @classmethod
    def zero(cls) -> MomentSchedule:
        """No known moment."""
        return cls(time_s=np.zeros(1), moment_n_m=np.zeros(1))

    @property
    def is_zero(self) -> bool:
        """Whether the moment is zero at every time."""
        return not bool(np.any(self.moment_n_m != 0.0))

    def at(self, t_s: float) -> float:
        """The moment at ``t_s``, N*m (pure float arithmetic: for the controller's tick)."""
        t, m = self._t, self._m  # type: ignore[attr-defined]
        if not t_s > t[0]:  # also a nan time: the first value
            return float(m[0])
        if t_s >= t[-1]:
            return float(m[-1])
        i = bisect.bisect_right(t, t_s)
        t0, t1 = t[i - 1], t[i]
        return float(m[i - 1] + (m[i] - m[i - 1]) * ((t_s - t0) / (t1 - t0)))

    def __call__(self, t_s: float) -> float:
        return self.at(t_s)


def _text(name: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"{name}: expected a non-empty name, got {value!r}")
    return value


class ShipStateService:
    """The ship state the cranes share (module docstring).

    Parameters
    ----------
    length_m, breadth_m : float, optional
        The ship's length and breadth, m, > 0; when given, a transfer's ``x_m`` must lie in
        ``[0, length_m]`` and ``y_m`` in ``[-breadth_m/2, breadth_m/2]``.

    Raises
    ------
    ConfigError
        On a length or breadth that is not positive and finite.
    """

    def __init__(self, *, length_m: float | None = None, breadth_m: float | None = None) -> None:
        self.length_m = (
            None
            if length_m is None
            else require_range("length_m", length_m, 0.0, None, low_inclusive=False, unit="m")
        )
        self.breadth_m = (
            None
            if breadth_m is None
            else require_range("breadth_m", breadth_m, 0.0, None, low_inclusive=False, unit="m")
        )
        self._lock = threading.RLock()
        self._transfers: dict[int, AnnouncedTransfer] = {}
        self._next_id = 0
        self._identifications: list[IdentificationRecord] = []

    @classmethod
    def for_ship(cls, ship: Any) -> ShipStateService:
        """A service that checks positions against ``ship``'s length and breadth."""
        return cls(length_m=float(ship.length_m), breadth_m=float(ship.breadth_m))

    # ------------------------------------------------------------------ transfers
    def _checked(
        self,
        *,
        crane: str,
        start_s: float,
        duration_s: float,
        mass_kg: float,
        x_m: float,
        y_m: float,
        z_m: float,
        kind: TransferKind | str,
    ) -> dict[str, Any]:
        try:
            k = kind if isinstance(kind, TransferKind) else TransferKind(kind)
        except ValueError:
            raise ConfigError(
                f"kind: {kind!r} is not one of {', '.join(m.value for m in TransferKind)}"
            ) from None
        x_lo, x_hi = (None, None) if self.length_m is None else (0.0, self.length_m)
        half = None if self.breadth_m is None else 0.5 * self.breadth_m
        return {
            "crane": _text("crane", crane),
            "start_s": require_finite("start_s", start_s),
            "duration_s": require_range(
                "duration_s", duration_s, 0.0, MAX_TRANSFER_DURATION_S, unit="s"
            ),
            "mass_kg": require_range(
                "mass_kg", mass_kg, 0.0, MAX_TRANSFER_MASS_KG, low_inclusive=False, unit="kg"
            ),
            "x_m": require_range("x_m", x_m, x_lo, x_hi, unit="m"),
            "y_m": require_range("y_m", y_m, None if half is None else -half, half, unit="m"),
            "z_m": require_finite("z_m", z_m),
            "kind": k,
        }

    def announce(
        self,
        *,
        crane: str,
        start_s: float,
        duration_s: float,
        mass_kg: float,
        x_m: float,
        y_m: float,
        z_m: float,
        kind: TransferKind | str = TransferKind.LOAD,
    ) -> int:
        """Announce a load transfer; its id.

        Parameters
        ----------
        crane : str
            The announcing crane.
        start_s : float
            Start of the transfer (service clock), s, finite.
        duration_s : float
            Its ramp, s, in [0, 600].
        mass_kg : float
            Mass, kg, in (0, 80000].
        x_m, y_m, z_m : float
            Centre of gravity, ship axes, m (x, y on the ship when the service knows her).
        kind : TransferKind or str
            ``"load"`` (default) or ``"discharge"``.

        Raises
        ------
        ConfigError
            Naming the field and its allowed range.
        """
        fields = self._checked(
            crane=crane,
            start_s=start_s,
            duration_s=duration_s,
            mass_kg=mass_kg,
            x_m=x_m,
            y_m=y_m,
            z_m=z_m,
            kind=kind,
        )
        with self._lock:
            tid = self._next_id
            self._next_id += 1
            self._transfers[tid] = AnnouncedTransfer(id=tid, **fields)
            return tid

    def _get(self, transfer_id: int) -> AnnouncedTransfer:
        if isinstance(transfer_id, bool) or not isinstance(transfer_id, int | np.integer):
            raise ConfigError(f"transfer_id: expected an int, got {transfer_id!r}")
        tr = self._transfers.get(int(transfer_id))
        if tr is None:
            known = f"0..{self._next_id - 1}" if self._next_id else "none yet"
            raise ConfigError(
                f"transfer_id: {transfer_id} is not an announced transfer (ids {known}; "
                "withdrawn ones are gone)"
            )
        return tr

    def withdraw(self, transfer_id: int) -> AnnouncedTransfer:
        """Withdraw an announced transfer (it will not happen); the transfer withdrawn.

        Raises
        ------
        ConfigError
            For an unknown id, or one already completed (it happened).
        """
        with self._lock:
            tr = self._get(transfer_id)
            if tr.state is TransferState.COMPLETED:
                raise ConfigError(
                    f"transfer_id: {transfer_id} is completed; a transfer that happened "
                    "cannot be withdrawn"
                )
            del self._transfers[tr.id]
            return tr

    def complete(
        self, transfer_id: int, *, start_s: float | None = None, duration_s: float | None = None
    ) -> AnnouncedTransfer:
        """Mark a transfer as worked, with its actual start and duration if they differ from
        the announcement's; the completed transfer.

        Raises
        ------
        ConfigError
            For an unknown id, a bad start or duration (as `announce`).
        """
        with self._lock:
            tr = self._get(transfer_id)
            fields = self._checked(
                crane=tr.crane,
                start_s=tr.start_s if start_s is None else start_s,
                duration_s=tr.duration_s if duration_s is None else duration_s,
                mass_kg=tr.mass_kg,
                x_m=tr.x_m,
                y_m=tr.y_m,
                z_m=tr.z_m,
                kind=tr.kind,
            )
            done = AnnouncedTransfer(id=tr.id, state=TransferState.COMPLETED, **fields)
            self._transfers[tr.id] = done
            return done

    def transfers(
        self,
        start_s: float = -math.inf,
        end_s: float = math.inf,
        *,
        exclude_crane: str | None = None,
    ) -> tuple[AnnouncedTransfer, ...]:
        """The transfers (announced and completed) whose ramp meets ``[start_s, end_s]``, in id
        order, without those of ``exclude_crane``."""
        lo, hi = float(start_s), float(end_s)
        if not lo <= hi:
            raise ConfigError(f"end_s: {end_s!r} is before start_s = {start_s!r}")
        with self._lock:
            return tuple(
                tr
                for tr in self._transfers.values()
                if tr.crane != exclude_crane and tr.end_s >= lo and tr.start_s <= hi
            )

    def moment_n_m(self, t_s: float, *, exclude_crane: str | None = None) -> float:
        """The heeling moment of every transfer (but ``exclude_crane``'s) done by ``t_s``, N*m."""
        t = require_finite("t_s", t_s)
        with self._lock:
            return float(
                sum(
                    tr.moment_n_m(t) for tr in self._transfers.values() if tr.crane != exclude_crane
                )
            )

    def moment_schedule(
        self,
        start_s: float,
        end_s: float,
        *,
        exclude_crane: str | None = None,
        time_offset_s: float = 0.0,
    ) -> MomentSchedule:
        """The other cranes' moment over ``[start_s, end_s]`` as a `MomentSchedule`: the
        history and forecast a landing crane's controller takes as known.

        The moment is the change since ``start_s`` (a controller built on the ship's condition
        at ``start_s`` has what was done by then in its model), exact between the breakpoints
        (every ramp's start and end in the window, and the window's ends). Its times are
        ``t - time_offset_s`` (the controller's clock starting at ``time_offset_s`` of the
        service's).

        Raises
        ------
        ConfigError
            On non-finite or reversed window ends, or a non-finite offset.
        """
        lo = require_finite("start_s", start_s)
        hi = require_finite("end_s", end_s)
        offset = require_finite("time_offset_s", time_offset_s)
        if hi < lo:
            raise ConfigError(f"end_s: {hi:g} s is before start_s = {lo:g} s")
        with self._lock:
            trs = self.transfers(lo, hi, exclude_crane=exclude_crane)
            points = {lo, hi}
            for tr in trs:
                points.update(p for p in (tr.start_s, tr.end_s) if lo < p < hi)
            t = sorted(points)
            base = [tr.moment_n_m(lo) for tr in trs]
            m = [
                float(sum(tr.moment_n_m(ti) - b for tr, b in zip(trs, base, strict=True)))
                for ti in t
            ]
        return MomentSchedule(time_s=np.asarray(t) - offset, moment_n_m=np.asarray(m))

    # ------------------------------------------------------------------ identification
    def publish_identification(self, *, crane: str, time_s: float, identified: Any) -> None:
        """Record what a crane's landing identified (``LandingMPC.identified``) at ``time_s``.

        Raises
        ------
        ConfigError
            On an empty crane name, a non-finite time or ``identified`` None.
        """
        if identified is None:
            raise ConfigError("identified: None (publish only what a landing identified)")
        record = IdentificationRecord(
            time_s=require_finite("time_s", time_s),
            crane=_text("crane", crane),
            identified=identified,
        )
        with self._lock:
            self._identifications.append(record)

    def latest_identification(self, *, crane: str | None = None) -> IdentificationRecord | None:
        """The latest identification (by time, then by publication), of ``crane`` if given."""
        with self._lock:
            recs = [r for r in self._identifications if crane is None or r.crane == crane]
        if not recs:
            return None
        best = max(range(len(recs)), key=lambda i: (recs[i].time_s, i))
        return recs[best]

    def identifications(self) -> tuple[IdentificationRecord, ...]:
        """Every identification, in publication order."""
        with self._lock:
            return tuple(self._identifications)
