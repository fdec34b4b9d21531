"""Where a result comes from: the seed, the code's version and commit, the resolved configuration.

Every JSON result of the simulator and the benchmarks carries a ``provenance`` object
(`provenance`), so that a figure can be traced to what made it and made again:

* ``package``, ``version``: this project as installed (`importlib.metadata`);
* ``git_commit``, ``git_dirty``: the commit of the checkout the code was imported from, and
  whether its tracked files differ from it (None where the code is not in a git checkout, as
  in an installed wheel, or git is not available);
* ``python``, ``packages``: the interpreter's and the numeric packages' versions (the ones the
  results' last bits depend on, `sim.replay.PACKAGES`);
* ``seed``: the run's base seed (None where the result has no random stream);
* ``config``: the full resolved configuration: every table with its defaults filled in, in SI
  units (`scenario_config`), and the controller's complete ``MPCConfig`` where there is one.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.metadata
import platform
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sim.serialize import json_safe

__all__ = ["git_commit", "provenance", "scenario_config"]

#: This project's distribution name.
DISTRIBUTION = "gantry-mpc"
#: The packages whose versions are recorded.
PACKAGES: tuple[str, ...] = ("numpy", "scipy", "casadi", "osqp", "daqp", "control")
_ROOT = Path(__file__).resolve().parents[1]


@functools.cache
def git_commit() -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the checkout this code runs from, or ``(None, None)``."""
    if not (_ROOT / ".git").exists():
        return None, None
    try:
        head = subprocess.run(
            ["git", "-C", str(_ROOT), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5.0,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(_ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5.0,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    return head or None, bool(status.strip())


@functools.cache  # (importlib.metadata reads the installed metadata: ~3 ms a call)
def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def provenance(*, seed: int | None, config: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``provenance`` object of a JSON result (see the module docstring)."""
    commit, dirty = git_commit()
    return {
        "package": DISTRIBUTION,
        "version": _version(DISTRIBUTION),
        "git_commit": commit,
        "git_dirty": dirty,
        "python": platform.python_version(),
        "packages": {p: _version(p) for p in PACKAGES},
        "seed": None if seed is None else int(seed),
        "config": json_safe(dict(config or {}), infinity_as_string=True),
    }


def _table(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _table(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): _table(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_table(v) for v in obj]
    if hasattr(obj, "name") and hasattr(obj, "value") and not isinstance(obj, str | int | float):
        return obj.name  # an enum
    return obj


def scenario_config(scenario: Any, controller: Any = None) -> dict[str, Any]:
    """A scenario's resolved configuration (SI units, defaults filled in) for `provenance`.

    Parameters
    ----------
    scenario : sim.scenario.Scenario
        Its tables, the ship's name and source file, the scenario's source.
    controller : optional
        A controller with a ``config`` holding ``to_dict()`` (the MPC): its complete
        configuration (``controller``) replaces the scenario's ``[controller]`` table, which
        gives only what differs from the defaults.
    """
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "source": scenario.source,
        "ship": {"name": scenario.ship.name, "source": scenario.ship_source},
    }
    for f in dataclasses.fields(scenario):
        if f.name in ("name", "ship", "ship_source", "source", "description"):
            continue
        out[f.name] = _table(getattr(scenario, f.name))
    cfg = getattr(controller, "config", None)
    if cfg is not None and callable(getattr(cfg, "to_dict", None)):
        out["controller"] = _table(cfg.to_dict())
    return out
