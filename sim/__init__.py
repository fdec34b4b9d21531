"""Closed-loop simulator: plant, sensors, scenarios, baselines, metrics and the CLI."""

from ship_model.errors import ConfigError, GantryMpcError

__all__ = ["ConfigError", "GantryMpcError"]
