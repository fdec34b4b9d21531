"""A simulated landing does not depend on the machine's load (`sim.task.budget_backend`).

The scenario is run once on its own and once with busy processes competing for every CPU; the
JSON results, wall-clock figures aside, must be equal bit for bit. The controller's QP deadline
is set to 0.2 ms so that it binds: bounded by wall time instead (``solver_deadline =
"wall_clock"``), 115 of this run's 300 steps ended SOLVER_FAILED on a machine shared with other
work, against 2 under the iteration budget, so what such a run commands depends on how fast
the machine happened to be.
"""

from __future__ import annotations

import copy
import importlib.resources
import json
import os
import subprocess
import sys
import time
import tomllib

import pytest

from sim.closed_loop import make_controller, run
from sim.scenario import scenario_from_dict
from sim.task import NO_TIME_LIMIT_S

#: A deadline that loaded solves overrun in wall time (s).
TIGHT_DEADLINE_S = 2.0e-4


def _scenario(**sim: object):
    text = importlib.resources.files("sim.scenarios").joinpath("swell.toml").read_text()
    doc = copy.deepcopy(tomllib.loads(text))
    doc["container"]["start_height_m"] = 6.0  # a short descent: the landing inside 15 s
    doc["sim"].update({"seed": 3, "duration_s": 15.0, **sim})
    doc.setdefault("controller", {})["deadline_s"] = TIGHT_DEADLINE_S
    return scenario_from_dict(doc, name="swell")


def _run_json(**sim: object) -> str:
    sc = _scenario(**sim)
    res = run(sc, make_controller("mpc", sc), controller_name="mpc")
    return res.to_json(series=True, series_every_s=0.01, timing=False)


def _busy(n: int) -> list[subprocess.Popen]:
    code = "import numpy as np\na = np.random.rand(300, 300)\nwhile True:\n    a = a @ a / 300.0"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]


def test_the_simulator_bounds_the_solve_by_iterations_by_default() -> None:
    sc = _scenario()
    assert sc.sim.solver_deadline == "budget"
    backend = make_controller("mpc", sc).backend
    assert backend.time_limit_s == NO_TIME_LIMIT_S
    # asked for, the wall-clock deadline is the controller's own
    wall = make_controller("mpc", _scenario(solver_deadline="wall_clock")).backend
    assert wall.time_limit_s == pytest.approx(TIGHT_DEADLINE_S)


def test_a_loaded_machine_gives_the_same_landing_bit_for_bit() -> None:
    quiet = _run_json()
    n_busy = 2 * (os.cpu_count() or 2)
    procs = _busy(n_busy)
    try:
        time.sleep(0.5)  # the competitors are running before the second run starts
        assert all(p.poll() is None for p in procs)
        t0 = time.process_time()
        loaded = _run_json()
        assert time.process_time() > t0
        assert all(p.poll() is None for p in procs), "the load ended before the run did"
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()
    assert loaded == quiet
    d = json.loads(loaded)
    assert d["landed"] and len(d["ticks"]["status"]) == 300
