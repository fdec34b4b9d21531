"""Runtime hoist-speed controller: landing a container on a rolling deck (controller/README.md)."""

from ship_model.errors import ConfigError, GantryMpcError, SolverError

__all__ = ["ConfigError", "GantryMpcError", "SolverError"]
