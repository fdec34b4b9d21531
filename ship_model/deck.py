"""Deck elevation: heights of ship-fixed points above the gantry's base (paper Fig. 4 and 7).

Geometry
--------
Ship axes as in `ship_model` (x forward from the aft perpendicular, y to port, z up from the
keel). The ship floats with its waterplane point ``O = (x_f, 0, T)`` (``x_f`` the LCF, ``T`` the
mean draft) on the water surface, which lies ``water_level_m`` above the gantry base. A parallel
sinkage ``s`` lowers ``O`` by ``s``. The ship is rotated about ``O`` by

    R = R_y(trim) @ R_x(heel)        (heel applied first in ship axes, then trim: the usual
                                      z-y-x ship Euler sequence with zero yaw)

with ``R_x`` the right-handed rotation about +x (positive heel lifts port) and ``R_y`` the
right-handed rotation about +y (positive trim puts the bow down). The height of a ship-fixed
point ``p = (x, y, z)`` above the gantry base is the third row of
``O_earth + R (p - O)``:

    z_e = water_level - s - (x - x_f)*sin(trim)
          + cos(trim) * ((z - T)*cos(heel) + y*sin(heel))

With trim = 0 and s = 0 this is the heel-only formula of the design,
``z_wl + (z - T)*cos(heel) + y*sin(heel)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ship_model.errors import ConfigError

__all__ = ["deck_elevation_m"]


def _points(points_m: ArrayLike) -> tuple[np.ndarray, bool]:
    """Return (n, 3) points and whether the input was a single (3,) point."""
    try:
        p = np.asarray(points_m, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"points_m: expected numbers of shape (3,) or (n, 3): {exc}") from exc
    single = p.ndim == 1
    if single:
        p = p[np.newaxis, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ConfigError(
            f"points_m: expected shape (3,) or (n, 3) of (x, y, z) in m, got {np.shape(points_m)}"
        )
    if not np.all(np.isfinite(p)):
        raise ConfigError("points_m: must be finite")
    return p, single


def _series(name: str, value: ArrayLike) -> np.ndarray:
    """A scalar (0-d) or 1-D finite array."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a number or a 1-D array: {exc}") from exc
    if a.ndim > 1:
        raise ConfigError(f"{name}: expected a scalar or a 1-D array (t,), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name}: must be finite")
    return a


def deck_elevation_m(
    points_m: ArrayLike,
    heel_rad: ArrayLike,
    *,
    draft_m: float,
    water_level_m: ArrayLike = 0.0,
    trim_rad: ArrayLike = 0.0,
    sinkage_m: ArrayLike = 0.0,
    lcf_m: float = 0.0,
) -> np.ndarray:
    """Heights above the gantry base of ship-fixed points, for heel (and trim, sinkage) series.

    Parameters
    ----------
    points_m : array_like, shape (3,) or (n, 3)
        Ship-fixed points ``(x, y, z)``: x forward from the AP, y to port, z above the keel (m).
    heel_rad : float or array_like, shape (t,)
        Heel (rad), positive lifts port.
    draft_m : float
        Mean draft T (m) at the waterplane point about which the ship rotates.
    water_level_m : float or array_like, shape (t,)
        Water surface above the gantry base (m); usually negative (the quay is above the water).
    trim_rad : float or array_like, shape (t,)
        Trim (rad) about +y through the waterplane point at the LCF, positive bow down.
    sinkage_m : float or array_like, shape (t,)
        Parallel sinkage (m), positive deeper.
    lcf_m : float
        Longitudinal position of the centre of flotation from the AP (m).

    Returns
    -------
    ndarray
        Heights (m), shape ``(t, n)``; the ``t`` axis is absent when every series is a scalar,
        the ``n`` axis when ``points_m`` has shape (3,) (a numpy scalar when both are absent).

    Raises
    ------
    ConfigError
        Naming the argument whose shape or values are wrong (series of different lengths too).
    """
    p, single = _points(points_m)
    series = {
        "heel_rad": _series("heel_rad", heel_rad),
        "water_level_m": _series("water_level_m", water_level_m),
        "trim_rad": _series("trim_rad", trim_rad),
        "sinkage_m": _series("sinkage_m", sinkage_m),
    }
    lengths = {k: v.shape[0] for k, v in series.items() if v.ndim == 1}
    if len(set(lengths.values())) > 1:
        raise ConfigError(
            "heel_rad, water_level_m, trim_rad, sinkage_m: 1-D series must have the same "
            f"length, got {lengths}"
        )
    scalar_t = not lengths
    heel, wl, trim, sink = (np.atleast_1d(v)[:, np.newaxis] for v in series.values())
    draft = float(draft_m)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    out = (
        wl
        - sink
        - (x - float(lcf_m)) * np.sin(trim)
        + np.cos(trim) * ((z - draft) * np.cos(heel) + y * np.sin(heel))
    )
    if single:
        out = out[:, 0]
    if scalar_t:
        out = out[0]
    return out[()] if isinstance(out, np.ndarray) and out.ndim == 0 else out
