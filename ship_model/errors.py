"""Error classes shared by every package of gantry-mpc.

They live in ``ship_model`` because it is the bottom of the import chain
(``sim -> controller -> ship_model``); ``controller`` and ``sim`` re-export them.
"""

from __future__ import annotations


class GantryMpcError(Exception):
    """Base class of every error raised on purpose by gantry-mpc."""


class ConfigError(GantryMpcError, ValueError):
    """A parameter, file key or argument is missing, malformed or out of its allowed range.

    The message names the field (or file key), the value found and what is allowed.
    """


class SolverError(GantryMpcError, RuntimeError):
    """A numerical solve failed where no safe fallback exists (never raised from ``step()``)."""


def require_finite(name: str, value: float) -> float:
    """Return ``float(value)`` or raise `ConfigError` naming ``name`` if it is not finite."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a real number, got {value!r}") from exc
    if v != v or v in (float("inf"), float("-inf")):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    return v


def require_range(
    name: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
    unit: str = "",
) -> float:
    """Check ``low <= value <= high`` (bounds optional, inclusivity selectable).

    Raises
    ------
    ConfigError
        Naming ``name``, the value and the allowed range, if the value is not finite
        or lies outside the range.
    """
    v = require_finite(name, value)
    lo_ok = low is None or (v >= low if low_inclusive else v > low)
    hi_ok = high is None or (v <= high if high_inclusive else v < high)
    if not (lo_ok and hi_ok):
        lb = "-inf" if low is None else f"{low:g}"
        hb = "inf" if high is None else f"{high:g}"
        lbr = "[" if (low_inclusive and low is not None) else "("
        hbr = "]" if (high_inclusive and high is not None) else ")"
        u = f" {unit}" if unit else ""
        raise ConfigError(f"{name}: {v:g}{u} is outside the allowed range {lbr}{lb}, {hb}{hbr}{u}")
    return v
