"""Irregular roll excitation moment from a JONSWAP-shaped spectrum (swell entering the port).

The moment is a sum of harmonics with random phases,

    M(t) = sum_i a_i * cos(w_i*t + theta_i),    a_i = c*sqrt(2*S(w_i)*dw_i),

with ``S`` the JONSWAP shape (``w**-5 * exp(-1.25*(wp/w)**4) * gamma**r``,
``r = exp(-(w - wp)**2 / (2*sigma**2*wp**2))``, ``sigma`` = 0.07 below and 0.09 above the peak)
over ``[min_frequency_factor, max_frequency_factor]*wp``, ``wp = 2*pi/peak_period_s``. The
frequencies are jittered uniformly inside equal bins (no exact repetition) and the phases are
uniform, both from the seeded generator. The moment spectrum is taken proportional to the
JONSWAP shape (the roll moment of long-crested beam swell on a ship small against the wave
length is proportional to the wave slope; the shape's scale is then set by ``c``):

* by **roll amplitude**: ``c`` makes the *significant roll amplitude* of the plant's linear
  response, ``2*sqrt(m0)`` with ``m0 = sum_i (a_i*|H(w_i)|)**2 / 2`` and
  ``H(w) = 1/(C - I*w**2 + i*b1*w)`` (``C`` the plant's restoring slope at the static heel),
  equal the configured value;
* by **moment amplitude**: ``c`` makes the significant amplitude of ``M`` itself,
  ``2*sqrt(sum_i a_i**2 / 2)``, equal the configured value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ship_model.errors import ConfigError

__all__ = [
    "SwellComponents",
    "jonswap_shape",
    "make_swell_components",
]


def jonswap_shape(omega_rad_s: np.ndarray, peak_period_s: float, gamma: float) -> np.ndarray:
    """JONSWAP spectral shape (unnormalised), shape of ``omega_rad_s``."""
    w = np.asarray(omega_rad_s, dtype=float)
    wp = 2.0 * math.pi / peak_period_s
    sigma = np.where(w <= wp, 0.07, 0.09)
    r = np.exp(-((w - wp) ** 2) / (2.0 * sigma**2 * wp**2))
    return w**-5.0 * np.exp(-1.25 * (wp / w) ** 4) * gamma**r


@dataclass(frozen=True)
class SwellComponents:
    """Harmonic components of the swell moment (read-only arrays, shape (n,)).

    Attributes
    ----------
    amplitude_n_m, omega_rad_s, phase_rad : ndarray
        ``M(t) = sum a*cos(w*t + theta)``.
    significant_moment_n_m : float
        ``2*sqrt(sum a**2/2)``.
    significant_roll_rad : float
        Significant roll amplitude of the linear response used for the scaling, rad.
    response_rad : ndarray of complex, shape (n,)
        ``a_i*H(w_i)``: the linear steady-state roll response per component, rad.
    """

    amplitude_n_m: np.ndarray
    omega_rad_s: np.ndarray
    phase_rad: np.ndarray
    significant_moment_n_m: float
    significant_roll_rad: float
    response_rad: np.ndarray

    def steady_response(self, t_s: float) -> tuple[float, float]:
        """Heel deviation (rad) and rate (rad/s) of the linear steady-state response at ``t_s``."""
        e = np.exp(1j * (self.omega_rad_s * t_s + self.phase_rad)) * self.response_rad
        return float(np.real(np.sum(e))), float(np.real(np.sum(1j * self.omega_rad_s * e)))

    def moment_n_m(self, t_s: np.ndarray | float, *, chunk: int = 8192) -> np.ndarray:
        """``M(t)`` (N*m) at the times ``t_s`` (any 1-D array or scalar)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        out = np.empty_like(t)
        a, w, th = self.amplitude_n_m, self.omega_rad_s, self.phase_rad
        for i in range(0, t.size, chunk):
            tt = t[i : i + chunk]
            out[i : i + chunk] = np.cos(np.outer(tt, w) + th) @ a
        return out if np.ndim(t_s) else out[:1].copy()


def make_swell_components(
    *,
    peak_period_s: float,
    gamma: float,
    n_components: int,
    min_frequency_factor: float,
    max_frequency_factor: float,
    inertia_kg_m2: float,
    stiffness_n_m_rad: float,
    damping_n_m_s: float,
    rng: np.random.Generator,
    significant_roll_rad: float | None = None,
    significant_moment_n_m: float | None = None,
) -> SwellComponents:
    """Draw the swell's harmonics and scale them (see the module docstring).

    Parameters
    ----------
    inertia_kg_m2, stiffness_n_m_rad, damping_n_m_s : float
        The plant's linear roll model ``I*phi'' + b1*phi' + C*phi = M`` for the roll scaling.
    rng : numpy.random.Generator
        Source of the jitter and the phases.
    significant_roll_rad, significant_moment_n_m : float
        Exactly one: the target of the scaling.
    """
    if (significant_roll_rad is None) == (significant_moment_n_m is None):
        raise ConfigError("swell: give exactly one of the roll and the moment amplitude")
    wp = 2.0 * math.pi / peak_period_s
    edges = np.linspace(min_frequency_factor * wp, max_frequency_factor * wp, n_components + 1)
    dw = np.diff(edges)
    w = edges[:-1] + rng.uniform(0.0, 1.0, n_components) * dw
    theta = rng.uniform(0.0, 2.0 * math.pi, n_components)
    a = np.sqrt(2.0 * jonswap_shape(w, peak_period_s, gamma) * dw)
    h = 1.0 / (stiffness_n_m_rad - inertia_kg_m2 * w**2 + 1j * damping_n_m_s * w)
    h2 = np.abs(h) ** 2
    roll_sig_unit = 2.0 * math.sqrt(float(np.sum(a**2 * h2)) / 2.0)
    moment_sig_unit = 2.0 * math.sqrt(float(np.sum(a**2)) / 2.0)
    if significant_moment_n_m is None:
        c = float(significant_roll_rad) / roll_sig_unit  # type: ignore[arg-type]
    else:
        c = float(significant_moment_n_m) / moment_sig_unit
    amp = a * c
    resp = amp * h
    for arr in (amp, w, theta, resp):
        arr.setflags(write=False)
    return SwellComponents(
        amplitude_n_m=amp,
        omega_rad_s=w,
        phase_rad=theta,
        significant_moment_n_m=moment_sig_unit * c,
        significant_roll_rad=roll_sig_unit * c,
        response_rad=resp,
    )
