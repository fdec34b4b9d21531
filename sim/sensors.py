"""Sensor models: laser gap, hoist encoder, load cell, optional inclinometer (all seeded).

Each sensor samples the plant's true signal at its own rate ``r`` (sample ``n`` at ``n/r``) and
delivers the sample after its latency; a `Measurement` built at a controller tick at time ``t``
holds, for each sensor, the latest sample ``n = floor((t - latency)*r)`` (sample 0 before the
first delivery). Noise is white Gaussian, one draw per sample; all draws are made up front from
``numpy.random.default_rng([seed, seed_offset])`` in a fixed order, so a seed fixes every
reading, whatever the controller does.

* **laser gap**: the true gap (container bottom minus landing surface) plus noise; ``nan`` on a
  dropout (independent per sample, probability ``gap_dropout_probability``) or beyond
  ``gap_max_range_m``.
* **hoist encoder**: the container's height from the drum (rope length and the nominal static
  stretch of the weighed load, `PlantParams.encoder_position_m`, so it ignores the rope's
  dynamic stretch and its unloading after touchdown) plus noise; the drum speed plus noise.
* **load cell**: the rope force plus noise (``nan`` if not fitted).
* **inclinometer**: heel plus bias plus noise (``nan`` if not fitted).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from controller.interface import Measurement
from ship_model.ranges import RangeTable, check_fields, interval

__all__ = ["SensorChannel", "SensorConfig", "Sensors"]

_DEG = math.pi / 180.0


_RATE = interval("(0, 1000]", "Hz")
_LATENCY = interval("[0, 1]", "s")


@dataclass(frozen=True)
class SensorConfig:
    """Sensor models (file table ``[sensors]``; see `sim.sensors`). Rates in Hz, latencies in s.

    Every sensor samples at its own rate; a measurement at a controller tick holds each
    sensor's latest sample taken at least its latency before the tick. Noise is white
    Gaussian (seeded), one draw per sample.

    Parameters
    ----------
    gap_noise_std_m : float
        Laser gap noise (m), in [0, 1].
    gap_dropout_probability : float
        Probability that a laser sample is missing, in [0, 1).
    gap_max_range_m : float
        The laser reads nothing beyond this gap (m), in (0, 200].
    encoder_position_noise_std_m, encoder_speed_noise_std_m_s : float
        Encoder noise: ``encoder_position_noise_std_m`` (m) in [0, 0.1],
        ``encoder_speed_noise_std_m_s`` (m/s) in [0, 1].
    load_cell_enabled, inclinometer_enabled : bool
        Whether the load cell and the ship's inclinometer are fitted.
    load_cell_noise_std_n : float
        Load cell noise (N), in [0, 1e6].
    inclinometer_noise_std_rad, inclinometer_bias_rad : float
        Inclinometer noise and bias (rad); file keys ``inclinometer_noise_std_deg`` in [0, 5]
        and ``inclinometer_bias_deg`` in [-5, 5] (deg).
    gap_rate_hz, encoder_rate_hz, load_cell_rate_hz, inclinometer_rate_hz : float
        Sample rates (Hz), in (0, 1000].
    gap_latency_s, encoder_latency_s, load_cell_latency_s, inclinometer_latency_s : float
        Latencies (s), in [0, 1].
    seed_offset : int
        Added to the scenario seed for the noise draws, >= 0.
    """

    gap_noise_std_m: float = 0.005
    gap_latency_s: float = 0.02
    gap_rate_hz: float = 50.0
    gap_dropout_probability: float = 0.02
    gap_max_range_m: float = 40.0
    encoder_position_noise_std_m: float = 0.001
    encoder_speed_noise_std_m_s: float = 0.005
    encoder_rate_hz: float = 100.0
    encoder_latency_s: float = 0.0
    load_cell_enabled: bool = True
    load_cell_noise_std_n: float = 2000.0
    load_cell_rate_hz: float = 100.0
    load_cell_latency_s: float = 0.01
    inclinometer_enabled: bool = False
    inclinometer_noise_std_rad: float = 0.02 * _DEG
    inclinometer_bias_rad: float = 0.0
    inclinometer_rate_hz: float = 20.0
    inclinometer_latency_s: float = 0.05
    seed_offset: int = 2

    _RANGES: ClassVar[RangeTable] = {
        "gap_noise_std_m": interval("[0, 1]", "m"),
        "gap_latency_s": _LATENCY,
        "gap_rate_hz": _RATE,
        "gap_dropout_probability": interval("[0, 1)"),
        "gap_max_range_m": interval("(0, 200]", "m"),
        "encoder_position_noise_std_m": interval("[0, 0.1]"),
        "encoder_speed_noise_std_m_s": interval("[0, 1]"),
        "encoder_rate_hz": _RATE,
        "encoder_latency_s": _LATENCY,
        "load_cell_noise_std_n": interval("[0, 1e6]", "N"),
        "load_cell_rate_hz": _RATE,
        "load_cell_latency_s": _LATENCY,
        "inclinometer_noise_std_rad": interval(
            "[0, 5]", key="inclinometer_noise_std_deg", scale=_DEG
        ),
        "inclinometer_bias_rad": interval("[-5, 5]", key="inclinometer_bias_deg", scale=_DEG),
        "inclinometer_rate_hz": _RATE,
        "inclinometer_latency_s": _LATENCY,
        "seed_offset": interval("[0, inf)"),
    }

    def __post_init__(self) -> None:
        check_fields(self, "sensors", self._RANGES)


@dataclass(frozen=True)
class SensorChannel:
    """One sampled channel: rate (Hz), latency (s) and the pre-drawn noise per sample."""

    rate_hz: float
    latency_s: float
    noise: np.ndarray

    def sample_index(self, t_s: float) -> int:
        """Index of the latest delivered sample at time ``t_s``."""
        n = int(math.floor((t_s - self.latency_s) * self.rate_hz + 1e-9))
        return min(max(n, 0), self.noise.size - 1)

    def plant_index(self, n: int, dt_s: float) -> int:
        """Plant step at which sample ``n`` was taken."""
        return int(round(n / self.rate_hz / dt_s))


class Sensors:
    """The sensor suite of a run (deterministic for its seed).

    Parameters
    ----------
    config : SensorConfig
        Noise, rates, latencies, dropouts.
    dt_s : float
        Plant step, s.
    duration_s : float
        Run length, s (sizes the pre-drawn noise).
    seed : int
        Scenario seed; the stream is ``default_rng([seed, config.seed_offset])``.
    """

    def __init__(self, config: SensorConfig, *, dt_s: float, duration_s: float, seed: int) -> None:
        self.config = config
        self.dt_s = dt_s
        rng = np.random.default_rng([seed, config.seed_offset])
        c = config

        def n_samples(rate: float) -> int:
            return int(math.floor(duration_s * rate)) + 2

        def chan(rate: float, latency: float, std: float) -> SensorChannel:
            noise = rng.normal(0.0, 1.0, n_samples(rate)) * std
            noise.setflags(write=False)
            return SensorChannel(rate, latency, noise)

        self.gap = chan(c.gap_rate_hz, c.gap_latency_s, c.gap_noise_std_m)
        drop = rng.uniform(0.0, 1.0, self.gap.noise.size) < c.gap_dropout_probability
        drop.setflags(write=False)
        self.gap_dropout: np.ndarray = drop
        self.encoder_position = chan(
            c.encoder_rate_hz, c.encoder_latency_s, c.encoder_position_noise_std_m
        )
        self.encoder_speed = chan(
            c.encoder_rate_hz, c.encoder_latency_s, c.encoder_speed_noise_std_m_s
        )
        self.load_cell = chan(c.load_cell_rate_hz, c.load_cell_latency_s, c.load_cell_noise_std_n)
        self.inclinometer = chan(
            c.inclinometer_rate_hz, c.inclinometer_latency_s, c.inclinometer_noise_std_rad
        )

    def _read(self, ch: SensorChannel, t_s: float, series: Sequence[float]) -> tuple[float, int]:
        n = ch.sample_index(t_s)
        j = min(ch.plant_index(n, self.dt_s), len(series) - 1)
        return float(series[j]) + float(ch.noise[n]), n

    def measure(self, step: int, history: Mapping[str, Sequence[float]]) -> Measurement:
        """The measurement at plant step ``step`` (time ``step*dt_s``).

        Parameters
        ----------
        step : int
            Current plant step; ``history`` must be filled up to and including it.
        history : Mapping[str, Sequence[float]]
            True signals per plant step (lists or arrays): ``gap_m``,
            ``encoder_position_m``, ``drum_speed_m_s``, ``rope_force_n``, ``heel_rad``.
        """
        c = self.config
        t = step * self.dt_s
        gap, n = self._read(self.gap, t, history["gap_m"])
        true_gap = gap - float(self.gap.noise[n])
        if self.gap_dropout[n] or true_gap > c.gap_max_range_m:
            gap = math.nan
        pos, _ = self._read(self.encoder_position, t, history["encoder_position_m"])
        spd, _ = self._read(self.encoder_speed, t, history["drum_speed_m_s"])
        force = math.nan
        if c.load_cell_enabled:
            force, _ = self._read(self.load_cell, t, history["rope_force_n"])
        heel = math.nan
        if c.inclinometer_enabled:
            heel, _ = self._read(self.inclinometer, t, history["heel_rad"])
            heel += c.inclinometer_bias_rad
        return Measurement(
            time_s=t,
            gap_m=gap,
            hoist_position_m=pos,
            hoist_speed_m_s=spd,
            rope_force_n=force,
            heel_rad=heel,
        )
