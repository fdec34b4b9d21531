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
``f`` the done fraction in [0, 1].

The deck
--------
Given a landing point (`DeckPoint`), the schedule also carries the deck's static rise there
(`MomentSchedule.deck_offset_m`, m, positive up), following the same ramps: the parallel
sinkage ``m/TPC`` and the trim ``m*(x - LCF)/MCT`` about the LCF (``ship_model``'s
convention, + bow down, ``x`` from the AP) of every transfer,
``z = -m/TPC - (x_land - LCF)*m*(x - LCF)/(Delta*GML)``. On B-354 with the landing at
x = 120 m (57 m from the LCF) the deck there differs by 48.7 mm between 3 DOF and roll-only
on busy_ship. A transfer's change of KG (and so of GM: 0.2 % per 36 t at 2 m above KG) is
not in the schedule.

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
    "DeckPoint",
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
#: Grid of a schedule's deck response through the heave and pitch modes, s (periods of 6 s
#: and more: 120 points a period).
DECK_RESPONSE_STEP_S = 0.05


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


@dataclass(frozen=True)
class DeckPoint:
    """A landing point's static deck rise per mass put on the ship (module docstring).

    Attributes
    ----------
    x_m : float
        The landing point's x from the AP, m.
    lcf_m : float
        The centre of flotation from the AP, m.
    sinkage_m_kg : float
        Parallel sinkage per kg, ``1/TPC`` (m/kg), >= 0.
    trim_rad_kg_m : float
        Trim per kg*m of moment about the LCF, ``1/(Delta*GML)`` (rad/(kg*m)), >= 0 (0: the
        trim is not known, a ship without KML).
    """

    x_m: float
    lcf_m: float
    sinkage_m_kg: float
    trim_rad_kg_m: float
    #: ``(period_s, damping_ratio)`` of the heave and of the pitch oscillator
    #: (``ship_model.ShipMotions``): the deck follows the static rise through them
    #: (`response_m`); None: static, the deck following the transfer's ramp.
    heave_mode: tuple[float, float] | None = None
    pitch_mode: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("x_m", "lcf_m"):
            require_finite(f"DeckPoint.{name}", getattr(self, name))
        for name in ("sinkage_m_kg", "trim_rad_kg_m"):
            require_range(f"DeckPoint.{name}", getattr(self, name), 0.0, None)
        for name in ("heave_mode", "pitch_mode"):
            mode = getattr(self, name)
            if mode is not None:
                require_range(f"DeckPoint.{name}[0]", mode[0], 0.0, None, low_inclusive=False)
                require_range(f"DeckPoint.{name}[1]", mode[1], 0.0, 2.0)

    @classmethod
    def from_ship(
        cls, ship: Any, x_m: float, *, motions: Any = None, trim: bool = True
    ) -> DeckPoint:
        """The landing point at ``x_m`` on ``ship`` (a ``ship_model.Ship``) in its condition:
        ``1/(rho*Awp)``, and ``1/(Delta*GML)`` (0 without a KML column or with ``trim``
        False: a ship kept level in trim). ``motions`` (a ``ship_model.ShipMotions``): the
        heave and pitch modes the deck follows the static rise through; None: static."""
        gml = ship.gml_m
        per_kg_m = 0.0 if gml is None or not trim else 1.0 / (ship.displacement_kg * gml)
        heave = pitch = None
        if motions is not None:
            heave = (float(motions.heave_period_s), float(motions.heave_damping_ratio))
            pitch = (float(motions.pitch_period_s), float(motions.pitch_damping_ratio))
        return cls(
            x_m=float(x_m),
            lcf_m=float(ship.lcf_m),
            sinkage_m_kg=1.0 / float(ship.tpc_kg_m),
            trim_rad_kg_m=float(per_kg_m),
            heave_mode=heave,
            pitch_mode=pitch if per_kg_m > 0.0 else None,
        )

    @property
    def dynamic(self) -> bool:
        """Whether the deck follows the static rise through the heave and pitch modes."""
        return self.heave_mode is not None or self.pitch_mode is not None

    def response_m(
        self, t_s: np.ndarray, mass_kg: np.ndarray, moment_kg_m: np.ndarray
    ) -> np.ndarray:
        """The deck's rise here at the times ``t_s`` (a fine, uniform grid, s) for the mass
        put on the ship by then (kg) and its moment about the LCF (kg*m), both at ``t_s``
        and zero before: each mode's oscillator ``y'' + 2*zeta*wn*y' + wn^2*y = wn^2*u`` (at
        rest at ``t_s[0]``) on its static part ``u``, exact for the input held over each
        interval at its mid value."""
        sink = np.asarray(mass_kg, dtype=float) * self.sinkage_m_kg
        trim = np.asarray(moment_kg_m, dtype=float) * self.trim_rad_kg_m
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape)
        arm = self.x_m - self.lcf_m
        for static, mode, gain in ((sink, self.heave_mode, -1.0), (trim, self.pitch_mode, -arm)):
            out += gain * (static if mode is None else _oscillator(t, static, *mode))
        return out

    def rise_m(self, mass_kg: float, x_m: float) -> float:
        """The deck's static rise here (m, positive up) for ``mass_kg`` (negative: taken off)
        put on the ship at ``x_m``: ``-m/TPC - (x_land - LCF)*m*(x - LCF)/(Delta*GML)``."""
        return (
            -mass_kg * self.sinkage_m_kg
            - (self.x_m - self.lcf_m) * mass_kg * (x_m - self.lcf_m) * self.trim_rad_kg_m
        )


@dataclass(frozen=True, eq=False)
class MomentSchedule:
    """A known heeling moment and deck offset against a controller's clock: piecewise linear
    between breakpoints, constant before the first and after the last.

    Attributes
    ----------
    time_s : ndarray, shape (n,)
        Breakpoints, s, strictly increasing (controller clock).
    moment_n_m : ndarray, shape (n,)
        The moment at each, N*m.
    deck_offset_m : ndarray, shape (n,), optional
        The deck's static rise at the landing point at each, m, positive up (the transfers'
        heave and trim there, `DeckPoint`); default zeros (not known).

    Raises
    ------
    ConfigError
        On arrays of different shapes, non-finite values or times that do not increase.
    """

    time_s: np.ndarray
    moment_n_m: np.ndarray
    deck_offset_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.array(self.time_s, dtype=float).reshape(-1)
        m = np.array(self.moment_n_m, dtype=float).reshape(-1)
        d = (
            np.zeros(t.shape)
            if self.deck_offset_m is None
            else np.array(self.deck_offset_m, dtype=float).reshape(-1)
        )
        if t.shape != m.shape:
            raise ConfigError(
                f"MomentSchedule.moment_n_m: {m.size} values for {t.size} breakpoints"
            )
        if d.shape != t.shape:
            raise ConfigError(
                f"MomentSchedule.deck_offset_m: {d.size} values for {t.size} breakpoints"
            )
        if t.size == 0:
            raise ConfigError("MomentSchedule.time_s: at least one breakpoint is needed")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(m)) and np.all(np.isfinite(d))):
            raise ConfigError("MomentSchedule: time_s, moment_n_m and deck_offset_m must be finite")
        if t.size > 1 and np.any(np.diff(t) <= 0.0):
            raise ConfigError("MomentSchedule.time_s: breakpoints must increase strictly")
        for arr in (t, m, d):
            arr.setflags(write=False)
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "moment_n_m", m)
        object.__setattr__(self, "deck_offset_m", d)
        object.__setattr__(self, "_t", t.tolist())
        object.__setattr__(self, "_m", m.tolist())
        object.__setattr__(self, "_d", d.tolist())

    @classmethod
    def zero(cls) -> MomentSchedule:
        """No known moment."""
        return cls(time_s=np.zeros(1), moment_n_m=np.zeros(1))

    @property
    def is_zero(self) -> bool:
        """Whether the moment and the deck offset are zero at every time."""
        return not bool(np.any(self.moment_n_m != 0.0)) and not self.has_deck_offset

    @property
    def has_deck_offset(self) -> bool:
        """Whether the deck offset is nonzero at some time."""
        return bool(np.any(np.asarray(self.deck_offset_m) != 0.0))

    def deck_at(self, t_s: float) -> float:
        """The deck offset at ``t_s``, m (as `at`)."""
        return _interp(self._t, self._d, t_s)  # type: ignore[attr-defined]

    def sample(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The moment (N*m) and the deck offset (m) at ``times_s`` (fresh arrays)."""
        t = self.time_s
        d = self.deck_offset_m
        assert d is not None  # (set by __post_init__)
        return np.interp(times_s, t, self.moment_n_m), np.interp(times_s, t, d)

    def at(self, t_s: float) -> float:
        """The moment at ``t_s``, N*m (pure float arithmetic: for the controller's tick)."""
        return _interp(self._t, self._m, t_s)  # type: ignore[attr-defined]

    def __call__(self, t_s: float) -> float:
        return self.at(t_s)


def _oscillator(
    t_s: np.ndarray, u: np.ndarray, period_s: float, damping_ratio: float
) -> np.ndarray:
    """``y`` of ``y'' + 2*zeta*wn*y' + wn^2*y = wn^2*u`` at ``t_s``, at rest at ``t_s[0]``,
    ``u`` held over each interval at its mid value (exact ZOH)."""
    from controller.prediction import zoh

    wn = 2.0 * math.pi / period_s
    A = np.array([[0.0, 1.0], [-(wn**2), -2.0 * damping_ratio * wn]])
    B = np.array([[0.0], [wn**2]])
    y = np.zeros(t_s.shape)
    x = np.zeros(2)
    cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for i in range(1, t_s.size):
        h = float(t_s[i] - t_s[i - 1])
        key = round(h, 12)
        if key not in cache:
            cache[key] = zoh(A, B, h)
        Ad, Bd = cache[key]
        x = Ad @ x + Bd[:, 0] * (0.5 * (u[i] + u[i - 1]))
        y[i] = x[0]
    return y


def _interp(t: list[float], m: list[float], t_s: float) -> float:
    """Piecewise-linear ``m`` over breakpoints ``t`` at ``t_s``, constant outside."""
    if not t_s > t[0]:  # also a nan time: the first value
        return float(m[0])
    if t_s >= t[-1]:
        return float(m[-1])
    i = bisect.bisect_right(t, t_s)
    t0, t1 = t[i - 1], t[i]
    return float(m[i - 1] + (m[i] - m[i - 1]) * ((t_s - t0) / (t1 - t0)))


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
        deck_point: DeckPoint | None = None,
    ) -> MomentSchedule:
        """The other cranes' moment over ``[start_s, end_s]`` as a `MomentSchedule`: the
        history and forecast a landing crane's controller takes as known. With
        ``deck_point`` (the crane's landing point), also the deck's rise there (module
        docstring; None: no deck offset).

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
            deck = None
            if deck_point is not None and deck_point.dynamic:
                # the modes' response on a fine grid (the breakpoints kept among its points)
                grid = np.union1d(np.arange(lo, hi, DECK_RESPONSE_STEP_S), t)
                f0 = [tr.done_fraction(lo) for tr in trs]
                mass = np.zeros(grid.shape)
                moment = np.zeros(grid.shape)
                for tr, f in zip(trs, f0, strict=True):
                    done = np.array([tr.done_fraction(ti) - f for ti in grid])
                    mass += tr.signed_mass_kg * done
                    moment += tr.signed_mass_kg * (tr.x_m - deck_point.lcf_m) * done
                deck = deck_point.response_m(grid, mass, moment)
                m = [
                    float(sum(tr.moment_n_m(ti) - b for tr, b in zip(trs, base, strict=True)))
                    for ti in grid
                ]
                t = grid.tolist()
            elif deck_point is not None:
                f0 = [tr.done_fraction(lo) for tr in trs]
                deck = np.asarray(
                    [
                        float(
                            sum(
                                deck_point.rise_m(
                                    tr.signed_mass_kg * (tr.done_fraction(ti) - f), tr.x_m
                                )
                                for tr, f in zip(trs, f0, strict=True)
                            )
                        )
                        for ti in t
                    ]
                )
        return MomentSchedule(
            time_s=np.asarray(t) - offset, moment_n_m=np.asarray(m), deck_offset_m=deck
        )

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
