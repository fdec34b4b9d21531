"""The gateway's garbage-collector policy (`GatewayConfig.gc_policy`; gateway/README.md, "The
garbage collector").

With Python's cyclic GC on, the longest controller step of a landing is the tick a collection
lands in, while a landing makes almost no reference cycles (controller/README.md §5; the
gateway's figures in gateway/README.md, "The garbage collector"). So the ``"landing"`` policy
runs the cyclic GC the way real-time Python is run:

* when a gateway starts (the controller built, the server up): ``gc.collect()``, then
  ``gc.freeze()`` (what exists then is never scanned again);
* from the first controller step after the start or a ``Reset()`` to the landing's end (the
  controller's phase ``RELEASED``, a ``Reset()``, the watchdog's trip, a step that raised, the
  server stopping): the cyclic GC disabled;
* at the landing's end: ``gc.collect()`` (its count of unreachable objects is
  ``Diagnostics.gc_unreachable``), and the GC back in the state the first gateway found;
* when the last gateway of the process stops: the GC as found (enabled or not, and
  ``gc.unfreeze()`` if nothing was frozen before).

The GC is one per process, so the state is shared by every ``"landing"`` gateway of the
process (a test or benchmark may run several): the GC is off while any of their landings runs,
and the state found is the one before the first of them started. ``"python"`` leaves the
interpreter's GC alone.
"""

from __future__ import annotations

import gc
import logging
import threading
import time

__all__ = ["GC_POLICIES", "GcPolicy", "LandingGc", "make_gc_policy"]

logger = logging.getLogger(__name__)

#: The values of `GatewayConfig.gc_policy`.
GC_POLICIES: tuple[str, ...] = ("python", "landing")


class _ProcessGc:
    """The process's cyclic GC as the ``"landing"`` gateways share it (module docstring)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.servers = 0  # started "landing" gateways
        self.landings = 0  # of them, those whose landing runs
        self.found_enabled = True
        self.unfreeze = False

    def attach(self) -> None:
        with self.lock:
            if self.servers == 0:
                self.found_enabled = gc.isenabled()
                self.unfreeze = gc.get_freeze_count() == 0
            self.servers += 1
            gc.collect()
            gc.freeze()

    def detach(self) -> None:
        with self.lock:
            self.servers -= 1
            if self.servers == 0:
                if self.unfreeze:
                    gc.unfreeze()
                _set_enabled(self.found_enabled)

    def begin_landing(self) -> None:
        with self.lock:
            self.landings += 1
            gc.disable()

    def end_landing(self) -> int | None:
        """The landing's collection: the objects found unreachable (None: another gateway's
        landing still runs, so neither a collection nor the GC back on)."""
        with self.lock:
            self.landings -= 1
            if self.landings > 0:
                return None
            found = gc.collect()
            _set_enabled(self.found_enabled)
            return found


def _set_enabled(enabled: bool) -> None:
    if enabled:
        gc.enable()
    else:
        gc.disable()


_PROCESS = _ProcessGc()


class GcPolicy:
    """The ``"python"`` policy: the interpreter's GC untouched (every hook does nothing).

    A gateway calls `start` once it is up, `step` before each controller step, `arm` after a
    ``Reset()``, `end_landing` at a landing's end and `stop` when it stops.
    """

    def start(self) -> None:
        """The gateway is up."""

    def arm(self) -> None:
        """A ``Reset()``: the next controller step starts a landing."""

    def step(self) -> None:
        """Before a controller step."""

    def end_landing(self, reason: str) -> int | None:
        """The landing ended (``reason`` for the log); objects the collection found
        unreachable, or None if there was none."""
        return None

    def stop(self) -> None:
        """The gateway stops."""


class LandingGc(GcPolicy):
    """The ``"landing"`` policy (module docstring) for one gateway."""

    def __init__(self) -> None:
        self._started = False
        self._armed = False
        self._in_landing = False

    def start(self) -> None:
        if self._started:
            return
        t0 = time.perf_counter()
        _PROCESS.attach()
        self._started = self._armed = True
        logger.info(
            "gateway: gc.collect() and gc.freeze() at start (%.1f ms, %d objects frozen)",
            (time.perf_counter() - t0) * 1e3,
            gc.get_freeze_count(),
        )

    def arm(self) -> None:
        self._armed = self._started

    def step(self) -> None:
        if self._armed and not self._in_landing:
            _PROCESS.begin_landing()
            self._armed, self._in_landing = False, True

    def end_landing(self, reason: str) -> int | None:
        if not self._in_landing:
            return None
        self._in_landing = False
        t0 = time.perf_counter()
        found = _PROCESS.end_landing()
        if found is not None:
            logger.info(
                "gateway: landing ended (%s): gc.collect() found %d unreachable objects in %.0f us",
                reason,
                found,
                (time.perf_counter() - t0) * 1e6,
            )
        return found

    def stop(self) -> None:
        if not self._started:
            return
        self.end_landing("server stopping")
        self._started = self._armed = False
        _PROCESS.detach()


def make_gc_policy(name: str) -> GcPolicy:
    """The policy object for a `GatewayConfig.gc_policy` value (one of `GC_POLICIES`)."""
    return LandingGc() if name == "landing" else GcPolicy()
