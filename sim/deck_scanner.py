"""The crane's deck scanner: a 2D laser scanner profiling the ship across her breadth (seeded).

Mounting: fixed to the crane at ``(scanner_y_m, scanner_z_m)`` in the crane's frame (``y``
across the ship, to port, 0 over her centreline; ``z`` up from the gantry's base), scanning the
transverse plane of the crane's bay: ``n_rays`` rays spread evenly over ``fan_deg`` about the
downward vertical, ray ``j`` at angle ``a_j`` (positive towards port) pointing along
``(sin a_j, -cos a_j)``.

What it sees (`DeckGeometry`, built from the ship's breadth and the landing point by
`deck_geometry`): the top outline of the bay's cross-section in ship axes, lowest to highest:

* the side decks (``side_deck_width_m`` inboard of each side), ``hatch_coaming_height_m``
  below the hatch covers, with a lashing bridge on each (``lashing_bridge_width_m`` wide,
  ``lashing_bridge_height_m`` high) against the hatch coaming;
* the hatch covers at the landing surface's height (``[container] surface_height_m``);
* container stacks in rows ``row_pitch_m`` apart, 2.438 m wide, centred on the landing row
  (``[container] y_m``), as many as fit on the hatch covers (the landing row always); each
  row holds ``0..max_tiers`` tiers of the container's height, drawn from the seed, the
  landing row none (its top is the landing surface).

The outline moves with the ship as the plant's deck does (`sim.plant`: heel about her
centreline at the waterline, heave positive deeper): a point ``(y, z)`` of ship axes is seen at
``(y*cos(phi) - (z - T)*sin(phi), z_wl - s + (z - T)*cos(phi) + y*sin(phi))``. The container
being landed hangs level in the scan plane, ``container_width_m = 2.438`` wide over
``[container] y_m`` from its bottom (the plant's ``container_z_m``) to its top, the spreader
(``spreader_width_m`` by ``spreader_height_m``) on it; rays that hit them return them
(occlusion near the landing row, growing as the container comes down).

Each ray returns the nearest surface it hits; the point is reported at the measured range along
the nominal ray. Imperfections, drawn up front per scan and ray from
``default_rng([seed, seed_offset])``: Gaussian range noise (``range_noise_std_m``); dropouts
(``dropout_probability``: ``nan``); spurious returns (``spurious_probability``: a range uniform
in ``[5 %, 100 %]`` of the true one, dust, rain or a rope between scanner and deck); no return
from the water or beyond ``max_range_m``. The scan is instantaneous; scan ``n`` is taken at
``n/rate_hz`` and delivered ``latency_s`` later, stamped with its acquisition time.

Faults (`sim.faults.FaultConfig`, ``scanner_*`` keys): the scanner lost (no returns), frozen
(the last scan before the freeze delivered again with new time stamps), biased (ranges off by
``scanner_range_bias_m``, the head tilted by ``scanner_tilt_bias_deg``), and a stack in the
scan plane changing height (another crane working the row).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ship_model.ranges import RangeTable, check_fields, interval
from sim.faults import FaultConfig

if TYPE_CHECKING:
    from sim.scenario import Scenario

__all__ = [
    "CONTAINER_WIDTH_M",
    "DeckGeometry",
    "DeckScan",
    "DeckScanner",
    "DeckScannerConfig",
    "deck_geometry",
    "deck_scanner",
]

_DEG = math.pi / 180.0
#: Width of an ISO container, m.
CONTAINER_WIDTH_M = 2.438


@dataclass(frozen=True)
class DeckScannerConfig:
    """The deck scanner (file table ``[deck_scanner]``; see `sim.deck_scanner`).

    Parameters
    ----------
    enabled : bool
        Whether the crane carries the scanner and the controller receives its scans. Off by
        default (the figures behind it, and what it adds to the step median:
        controller/README.md §6, "The deck scanner").
    scanner_y_m : float
        Across the ship from her centreline, crane frame (m), in [-50, 50].
    scanner_z_m : float
        Height above the gantry's base (m), in (0, 150]; above the highest stack.
    n_rays : int
        Rays per scan, in [3, 200].
    fan_rad : float
        Full fan angle about the downward vertical (rad); file key ``fan_deg`` in (0, 170]
        (deg).
    rate_hz : float
        Scans per second, in (0, 200].
    latency_s : float
        From acquisition to delivery (s), in [0, 1].
    range_noise_std_m : float
        Range noise (m), in [0, 0.5].
    dropout_probability, spurious_probability : float
        Per ray and scan: no return, or a spurious short one; each in [0, 1).
    max_range_m : float
        No return beyond this range (m), in (0, 500].
    row_pitch_m : float
        Distance between neighbouring container rows (m), in [2.438, 10].
    max_tiers : int
        Most tiers on a row other than the landing row, in [0, 10].
    hatch_coaming_height_m : float
        Hatch covers above the side decks (m), in [0, 5].
    side_deck_width_m : float
        Side decks outside the hatch covers (m), in [0, 5].
    lashing_bridge_height_m, lashing_bridge_width_m : float
        The lashing bridges on the side decks (m), ``lashing_bridge_height_m`` in [0, 10] (0:
        none) and ``lashing_bridge_width_m`` in [0, 5].
    spreader_height_m : float
        The spreader on the container (m), in [0, 3].
    spreader_width_m : float
        The spreader's width across the ship (m), in [0.5, 5].
    seed_offset : int
        Added to the scenario seed for the tiers and the noise, >= 0.
    """

    enabled: bool = False
    scanner_y_m: float = 0.0
    scanner_z_m: float = 40.0
    n_rays: int = 32
    fan_rad: float = 40.0 * _DEG
    rate_hz: float = 25.0
    latency_s: float = 0.04
    range_noise_std_m: float = 0.007
    dropout_probability: float = 0.02
    spurious_probability: float = 0.01
    max_range_m: float = 80.0
    row_pitch_m: float = 2.54
    max_tiers: int = 3
    hatch_coaming_height_m: float = 1.0
    side_deck_width_m: float = 0.8
    lashing_bridge_height_m: float = 2.0
    lashing_bridge_width_m: float = 0.8
    spreader_height_m: float = 0.6
    spreader_width_m: float = 2.5
    seed_offset: int = 3

    _RANGES: ClassVar[RangeTable] = {
        "scanner_y_m": interval("[-50, 50]", "m"),
        "scanner_z_m": interval("(0, 150]", "m"),
        "n_rays": interval("[3, 200]"),
        "fan_rad": interval("(0, 170]", "deg", key="fan_deg", scale=_DEG),
        "rate_hz": interval("(0, 200]", "Hz"),
        "latency_s": interval("[0, 1]", "s"),
        "range_noise_std_m": interval("[0, 0.5]", "m"),
        "dropout_probability": interval("[0, 1)"),
        "spurious_probability": interval("[0, 1)"),
        "max_range_m": interval("(0, 500]", "m"),
        "row_pitch_m": interval(f"[{CONTAINER_WIDTH_M}, 10]", "m"),
        "max_tiers": interval("[0, 10]"),
        "hatch_coaming_height_m": interval("[0, 5]", "m"),
        "side_deck_width_m": interval("[0, 5]", "m"),
        "lashing_bridge_height_m": interval("[0, 10]", "m"),
        "lashing_bridge_width_m": interval("[0, 5]", "m"),
        "spreader_height_m": interval("[0, 3]", "m"),
        "spreader_width_m": interval("[0.5, 5]", "m"),
        "seed_offset": interval("[0, inf)"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "deck_scanner", self._RANGES)

    @property
    def ray_angles_rad(self) -> np.ndarray:
        """The rays' angles from the downward vertical, positive towards port (rad)."""
        half = 0.5 * self.fan_rad
        return np.linspace(-half, half, self.n_rays)


# ---------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class DeckGeometry:
    """The bay's cross-section in ship axes (m) and what hangs in the scan plane.

    Parameters
    ----------
    breadth_m, draft_m, water_level_m : float
        The ship's breadth and draft at rest, the water level above the gantry's base.
    hatch_z_m : float
        Hatch-cover top (the landing surface) above the keel.
    row_y_m : tuple of float
        Row centres, starboard to port.
    row_tiers : tuple of int
        Tiers on each row (the landing row 0).
    landing_row : int
        Index of the landing row in ``row_y_m``.
    tier_height_m : float
        Height of one tier (the container's).
    side_deck_width_m, hatch_coaming_height_m, lashing_bridge_width_m,
    lashing_bridge_height_m : float
        As in `DeckScannerConfig`.
    container_y_m, container_height_m, spreader_width_m, spreader_height_m : float
        The container being landed (crane frame ``y``) and its spreader.
    """

    breadth_m: float
    draft_m: float
    water_level_m: float
    hatch_z_m: float
    row_y_m: tuple[float, ...]
    row_tiers: tuple[int, ...]
    landing_row: int
    tier_height_m: float
    side_deck_width_m: float = 0.8
    hatch_coaming_height_m: float = 1.0
    lashing_bridge_width_m: float = 0.8
    lashing_bridge_height_m: float = 2.0
    container_y_m: float = 0.0
    container_height_m: float = 2.591
    spreader_width_m: float = 2.5
    spreader_height_m: float = 0.6
    _outline: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_outline", self._make_outline(self.row_tiers))

    def with_tiers(self, row: int, change: int) -> DeckGeometry:
        """The same bay with ``change`` tiers added to row ``landing_row + row`` (at least 0)."""
        i = self.landing_row + row
        if not 0 <= i < len(self.row_tiers):
            return self
        tiers = list(self.row_tiers)
        tiers[i] = max(0, tiers[i] + change)
        return DeckGeometry(**{**self._fields(), "row_tiers": tuple(tiers)})

    def _fields(self) -> dict[str, object]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if not k.startswith("_")}

    def boxes(self, tiers: Sequence[int]) -> list[tuple[float, float, float]]:
        """The outline's parts as ``(y_low, y_high, top_z)`` in ship axes."""
        half = 0.5 * self.breadth_m
        deck_z = self.hatch_z_m - self.hatch_coaming_height_m
        inner = half - self.side_deck_width_m
        out = [(-half, half, deck_z), (-inner, inner, self.hatch_z_m)]
        if self.lashing_bridge_height_m > 0.0 and self.lashing_bridge_width_m > 0.0:
            z_lb = deck_z + self.lashing_bridge_height_m
            w = min(self.lashing_bridge_width_m, self.side_deck_width_m)
            out += [(-inner - w, -inner, z_lb), (inner, inner + w, z_lb)]
        hw = 0.5 * CONTAINER_WIDTH_M
        for yc, n in zip(self.row_y_m, tiers, strict=True):
            if n > 0:
                out.append((yc - hw, yc + hw, self.hatch_z_m + n * self.tier_height_m))
        return out

    def _make_outline(self, tiers: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """The top outline as a polyline in ship axes (vertical steps between parts)."""
        parts = self.boxes(tiers)
        cuts = sorted({p for a, b, _ in parts for p in (a, b)})
        ys: list[float] = []
        zs: list[float] = []
        half = 0.5 * self.breadth_m
        ys.append(-half)
        zs.append(self.draft_m)  # the ship's side down to the waterline
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            mid = 0.5 * (a + b)
            top = max(z for lo, hi, z in parts if lo <= mid <= hi)
            ys += [a, b]
            zs += [top, top]
        ys.append(half)
        zs.append(self.draft_m)
        y, z = np.array(ys), np.array(zs)
        y.setflags(write=False)
        z.setflags(write=False)
        return y, z

    def outline(self) -> tuple[np.ndarray, np.ndarray]:
        """The top outline's vertices ``(y_m, z_m)`` in ship axes (z above the keel)."""
        return self._outline

    def top_z_m(self, y_m: float) -> float:
        """Height of the outline above the keel at ``y_m`` (ship axes; the highest part)."""
        return max((z for lo, hi, z in self.boxes(self.row_tiers) if lo <= y_m <= hi), default=0.0)

    def to_crane(
        self, y_m: np.ndarray, z_m: np.ndarray, heel_rad: float, heave_m: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Ship axes to the crane's frame at a pose (heave positive deeper)."""
        c, s = math.cos(heel_rad), math.sin(heel_rad)
        dz = z_m - self.draft_m
        return c * y_m - s * dz, self.water_level_m - heave_m + s * y_m + c * dz

    def segments(
        self,
        heel_rad: float,
        heave_m: float,
        container_z_m: float,
        outline: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every surface in the scan plane as segments in the crane's frame: start points and
        directions, each shape (m, 2): the outline at the pose, then the container and the
        spreader (level, over ``container_y_m``)."""
        oy, oz = self._outline if outline is None else outline
        cy, cz = self.to_crane(oy, oz, heel_rad, heave_m)
        pts = [np.column_stack([cy, cz])]
        top = container_z_m + self.container_height_m
        for w, z0, z1 in (
            (CONTAINER_WIDTH_M, container_z_m, top),
            (self.spreader_width_m, top, top + self.spreader_height_m),
        ):
            if z1 <= z0:
                continue
            y0, y1 = self.container_y_m - 0.5 * w, self.container_y_m + 0.5 * w
            pts.append(np.array([[y0, z0], [y0, z1], [y1, z1], [y1, z0], [y0, z0]]))
        starts = np.concatenate([p[:-1] for p in pts])
        dirs = np.concatenate([np.diff(p, axis=0) for p in pts])
        return starts, dirs


def cast_rays(
    origin_y_m: float,
    origin_z_m: float,
    angles_rad: np.ndarray,
    starts: np.ndarray,
    dirs: np.ndarray,
) -> np.ndarray:
    """Range (m) to the nearest segment along each ray (``inf``: no hit).

    Parameters
    ----------
    origin_y_m, origin_z_m : float
        The scanner, crane frame.
    angles_rad : ndarray, shape (n,)
        Ray angles from the downward vertical, positive towards +y.
    starts, dirs : ndarray, shape (m, 2)
        Segments ``starts + u*dirs``, ``0 <= u <= 1``.
    """
    dy, dz = np.sin(angles_rad)[:, None], -np.cos(angles_rad)[:, None]
    ey, ez = dirs[None, :, 0], dirs[None, :, 1]
    wy, wz = starts[None, :, 0] - origin_y_m, starts[None, :, 1] - origin_z_m
    det = dz * ey - dy * ez
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wz * ey - wy * ez) / det
        u = (dy * wz - dz * wy) / det
    hit = (np.abs(det) > 1e-12) & (t > 0.0) & (u >= -1e-12) & (u <= 1.0 + 1e-12)
    return np.where(hit, t, np.inf).min(axis=1)


def deck_geometry(scenario: Scenario, config: DeckScannerConfig | None = None) -> DeckGeometry:
    """The bay's cross-section for a scenario (tiers drawn from its seed)."""
    sc = scenario
    c = sc.deck_scanner if config is None else config
    ship, ct = sc.ship, sc.container
    half = 0.5 * ship.breadth_m
    inner = half - c.side_deck_width_m
    hw = 0.5 * CONTAINER_WIDTH_M
    k_lo = math.ceil((-inner + hw - ct.y_m) / c.row_pitch_m - 1e-9)
    k_hi = math.floor((inner - hw - ct.y_m) / c.row_pitch_m + 1e-9)
    ks = sorted(set(range(k_lo, k_hi + 1)) | {0})  # the landing row even where it overhangs
    rng = np.random.default_rng([sc.sim.seed, c.seed_offset, 0])
    tiers = [int(v) for v in rng.integers(0, c.max_tiers + 1, len(ks))]
    landing = ks.index(0)
    tiers[landing] = 0
    return DeckGeometry(
        breadth_m=ship.breadth_m,
        draft_m=ship.draft_m,
        water_level_m=sc.sim.water_level_m,
        hatch_z_m=ct.surface_height_m,
        row_y_m=tuple(ct.y_m + k * c.row_pitch_m for k in ks),
        row_tiers=tuple(tiers),
        landing_row=landing,
        tier_height_m=ct.height_m,
        side_deck_width_m=c.side_deck_width_m,
        hatch_coaming_height_m=c.hatch_coaming_height_m,
        lashing_bridge_width_m=c.lashing_bridge_width_m,
        lashing_bridge_height_m=c.lashing_bridge_height_m,
        container_y_m=ct.y_m,
        container_height_m=ct.height_m,
        spreader_width_m=c.spreader_width_m,
        spreader_height_m=c.spreader_height_m,
    )


# ---------------------------------------------------------------------------- the scanner
@dataclass(frozen=True, eq=False)
class DeckScan:
    """One scan as delivered: its acquisition time and the points (crane frame, m).

    ``y_m`` and ``z_m`` have one entry per ray (shape (n_rays,)), ``nan`` where the ray
    returned nothing.
    """

    time_s: float
    y_m: np.ndarray
    z_m: np.ndarray


class DeckScanner:
    """The deck scanner of a run (deterministic for its seed).

    Parameters
    ----------
    config : DeckScannerConfig
    geometry : DeckGeometry
    dt_s, duration_s : float
        Plant step and run length, s (sizes the pre-drawn noise).
    seed : int
        Scenario seed.
    faults : FaultConfig, optional
        Its ``scanner_*`` keys act here.
    """

    def __init__(
        self,
        config: DeckScannerConfig,
        geometry: DeckGeometry,
        *,
        dt_s: float,
        duration_s: float,
        seed: int,
        faults: FaultConfig | None = None,
    ) -> None:
        c = config
        self.config = c
        self.geometry = geometry
        self.faults = FaultConfig() if faults is None else faults
        f = self.faults
        self.dt_s = dt_s
        self.angles_rad = c.ray_angles_rad
        self.angles_rad.setflags(write=False)
        n_scans = int(math.floor(duration_s * c.rate_hz)) + 2
        shape = (n_scans, c.n_rays)
        rng = np.random.default_rng([seed, c.seed_offset, 1])
        self._noise = rng.normal(0.0, 1.0, shape) * c.range_noise_std_m
        self._dropout = rng.uniform(0.0, 1.0, shape) < c.dropout_probability
        self._spurious = rng.uniform(0.0, 1.0, shape) < c.spurious_probability
        self._spurious_fraction = rng.uniform(0.05, 1.0, shape)
        self._changed = geometry.with_tiers(f.scanner_stack_row, f.scanner_stack_tiers)
        self._frozen: DeckScan | None = None
        #: Scans delivered under each scanner fault (counts).
        self.counts: dict[str, int] = dict.fromkeys(
            ("scanner_lost", "scanner_frozen", "scanner_biased", "scanner_stack_changed"), 0
        )

    @property
    def n_scans(self) -> int:
        return int(self._noise.shape[0])

    def sample_index(self, t_s: float) -> int:
        """Index of the latest scan delivered at time ``t_s``."""
        c = self.config
        n = int(math.floor((t_s - c.latency_s) * c.rate_hz + 1e-9))
        return min(max(n, 0), self.n_scans - 1)

    def ranges_m(self, n: int, heel_rad: float, heave_m: float, container_z_m: float) -> np.ndarray:
        """Scan ``n``'s measured ranges at a pose (``nan``: no return), faults applied."""
        c, f, g = self.config, self.faults, self.geometry
        t = n / c.rate_hz
        stack = f.scanner_stack_changed(t)
        geo = self._changed if stack else g
        tilt, bias = f.scanner_bias(t)
        starts, dirs = geo.segments(heel_rad, heave_m, container_z_m)
        true = cast_rays(c.scanner_y_m, c.scanner_z_m, self.angles_rad + tilt, starts, dirs)
        r = true + self._noise[n] + bias
        spurious = self._spurious[n] & np.isfinite(true)
        r = np.where(spurious, self._spurious_fraction[n] * true, r)
        bad = self._dropout[n] | ~np.isfinite(true) | (true > c.max_range_m) | (r <= 0.0)
        return np.where(bad, np.nan, r)

    def scan_sample(
        self, n: int, heel_rad: float, heave_m: float, container_z_m: float
    ) -> DeckScan:
        """Scan ``n`` (taken at ``n/rate_hz``) at the given pose, before delivery faults."""
        r = self.ranges_m(n, heel_rad, heave_m, container_z_m)
        c = self.config
        y = c.scanner_y_m + r * np.sin(self.angles_rad)
        z = c.scanner_z_m - r * np.cos(self.angles_rad)
        y.setflags(write=False)
        z.setflags(write=False)
        return DeckScan(n / c.rate_hz, y, z)

    def scan(self, step: int, history: Mapping[str, Sequence[float]]) -> DeckScan:
        """The scan delivered at plant step ``step`` (time ``step*dt_s``).

        Parameters
        ----------
        step : int
            Current plant step; ``history`` must be filled up to and including it.
        history : Mapping[str, Sequence[float]]
            True signals per plant step: ``heel_rad``, ``heave_m``, ``container_z_m`` (the
            series of `sim.closed_loop.SERIES`).
        """
        c, f = self.config, self.faults
        t = step * self.dt_s
        n = self.sample_index(t)
        ts = n / c.rate_hz
        if f.scanner_frozen(t) and self._frozen is not None:
            self.counts["scanner_frozen"] += 1
            fr = self._frozen
            return DeckScan(ts, fr.y_m, fr.z_m)
        if f.scanner_lost(t):
            self.counts["scanner_lost"] += 1
            empty = np.full(c.n_rays, np.nan)
            empty.setflags(write=False)
            return DeckScan(ts, empty, empty)
        j = min(int(round(ts / self.dt_s)), len(history["heel_rad"]) - 1)
        scan = self.scan_sample(
            n,
            float(history["heel_rad"][j]),
            float(history["heave_m"][j]),
            float(history["container_z_m"][j]),
        )
        if f.scanner_bias(ts) != (0.0, 0.0):
            self.counts["scanner_biased"] += 1
        if f.scanner_stack_changed(ts):
            self.counts["scanner_stack_changed"] += 1
        if not f.scanner_frozen(t):
            self._frozen = scan
        return scan


def deck_scanner(scenario: Scenario, faults: FaultConfig | None = None) -> DeckScanner:
    """The deck scanner of a scenario's run (its ``[deck_scanner]`` and ``[faults]``)."""
    sc = scenario
    return DeckScanner(
        sc.deck_scanner,
        deck_geometry(sc),
        dt_s=sc.sim.dt_s,
        duration_s=sc.sim.duration_s,
        seed=sc.sim.seed,
        faults=sc.faults if faults is None else faults,
    )
