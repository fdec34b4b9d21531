"""Landing quality over a seeded Monte-Carlo of scenarios: the MPC against both baselines.

``python -m benchmarks.landing [--n 200] [--workers 2] [--out out/landing.json]
[--scheduler ADDRESS] [--seed 0] [--backend active_set] [--config FILE.toml] [--set KEY=VALUE ...]``

Each case is the paper's landing (``sim/scenarios/paper.toml``: B-354, the hatch cover at
x = 70 m) with, drawn from one seeded generator per case (`sample_cases`), in the default case
set ``--cases wide``:

* **ship** (`SHIP_FAMILY`): B-354 in half the cases, else one of the bundled family of
  `tools/make_ship_family.py` (a coaster, GM 0.8 m; a tender feeder, GM 0.5 m, one box heels
  her ~3.5 deg; a stiff ship, GM 2 m, period ~12 s; a large ship, L 330 m), the container at
  half her length on hatch covers 1 m above her depth, within 40 % of her breadth of the
  centreline; the scenario's quadratic roll damping scaled with her roll inertia;
* **ship variant** (what the controller is told, the booked ship): the booked GM x [0.7, 1.35]
  through the loading condition's KG, the roll gyration radius 0.9-1.1 of the IMO ``c*B`` (so
  the roll period varies with both: 10-30 s over the family);
* **initial roll**: amplitude 0-2 deg (a quarter of the cases start calm) at a uniform phase
  of the free roll (heel and rate from the booked natural period);
* **container**: 5-45 t, transverse position -8.8 to +8.8 m (40 % of the breadth either side);
  start height 5-20 m;
* **swell** in half of the cases: JONSWAP, significant roll 0.2-1.2 deg, peak period 8-16 s;
* **plant-versus-model mismatch** (``[plant]``, unknown to the controller): GM x [0.7, 1.3],
  roll inertia x [0.85, 1.15], roll damping x [0.5, 1.5];
* **sensors**: laser noise 2-10 mm, latency 20-60 ms, dropouts 0-5 %; encoder noise 0.5-2 mm
  and 2-10 mm/s; load-cell noise 1-4 kN, latency 0-30 ms; the deck scanner's range noise
  5-10 mm and latency 20-50 ms (used by the ``mpc_scan`` run); a seed per case.

``--cases b354`` is the B-354-only set: booked GM in [0.75, 1.45] m, the container within
+-8.8 m, plant GM x [0.8, 1.2], laser latency 0-60 ms (the same draws otherwise: the wide set
draws its own keys after them). The summary breaks every run down per ship and per family of
cases (calm, free roll, swell; `summarize_by_group`).

Every case is run with the MPC, the static-method baseline and the reactive baseline on the
**same** sampled scenario (same seed: the same swell and sensor noise), and with the
**instant-release reference**: the same MPC with ``landing.transfer_period_factor = 0`` (and
``transfer_strategy = "timed"``, ``transfer_timing = false`` where the controller has them), whose
approach is identical (deterministic controller, same seed) up to the touchdown confirmation,
after which the rope-force reference steps to zero instead of ramping over one roll period.
(Opt-in, ``--runs ...,mpc_hold``: the MPC watching the ship for 45 s with the hoist held
before the descent, `HOLD_RUNS`, as it can during the trolley's travel over the ship, so that
the swell detector (`controller.swell`) can find a swell before the first command; the run is
45 s longer, so its sensors' noise is another realisation. Opt-in, ``--runs ...,mpc_scan``: the
MPC with the crane's deck scanner fitted,
`sim.deck_scanner`, at the case's scan noise and latency. Opt-in, ``--runs ...,mpc_wave``: the
MPC with the wave filter, ``estimator.wave_period_s`` set
to each swell case's peak period, as a crane with a swell forecast runs it; calm cases as
``mpc``. Opt-in, ``--runs ...,mpc_oracle,mpc_scan_oracle``: the MPC told what it cannot know,
`ORACLE_RUNS`, laser-only and with the scanner: a bound on what the observer's learning can buy.)
The force loop (gain 2/s) and the hoist limits then bring the rope force below 2 % of the
weight some 3-5 s after the first contact; a linear ramp of that length leaves
``sin(w*tau/2)/(w*tau/2)`` = 93-98 % of the free roll of a truly instant release at the roll
periods here (13-21 s), so it stands for one. The residual-roll target compares the MPC's
residual roll with that reference, case by case. Beside it the linear prediction from the
plant's own state at the start of the MPC's transfer is reported: the amplitude
``sqrt(e^2 + (p/w)^2)`` of the free roll about the new static heel that an instant release
there would leave (``e`` the heel minus the loaded static heel, ``p`` the roll rate, ``w`` the
plant's natural frequency). And, from the same state, what a transfer can do at all
(`_best_transfer_roll_deg`): the free roll ``a`` about the equilibrium of that moment, the heel
change ``D`` still to come, and ``max(0, a - |D|)``, the least free roll any monotone transfer
of the rest of the load leaves (linear undamped roll, whatever its timing and shape). A roll
larger than the load's heel change can be reduced by ``|D|`` at most; below the 25 % target
only by waiting for the damping. The swell-free cases are reported in two groups: the roll
the load can cancel (``a <= |D|``, where the target is a property of the transfer) and the
rest.

Metrics are those of `sim.metrics` (the summary table gives the transfer duration's and the
cycle time's p50 and p95 per run as well). Every run of a case has the same scenario
length, ``3.5*t_opt + 2.5*T + 10 s`` (``t_opt`` the time-optimal descent, ``T`` the loaded
roll period): one length, because `sim.sensors` draws the noise and dropouts for the scenario's
length, and different lengths would give different realisations. Each run stops ``k*T + 8 s``
after its first contact (``sim.closed_loop.run(stop_after_contact_s=)``; ``k`` = 2.5 for the
MPC: touchdown, the one-period ramp, a full residual-roll window; 1.2 for the others); a
window cut short is counted (``short_residual_window``).

Parallel over local processes (``--workers``, `concurrent.futures.ProcessPoolExecutor`), or on
a Dask cluster with ``--scheduler ADDRESS`` (``dask.distributed``, the optional extra
``dask``). Output: the JSON (``--out``), a summary table on stdout and next to it (``.md``), and
CDF and histogram plots (``<out>_cdf.png``, ``<out>_hist.png``). A progress bar goes to stderr.

**The MPC's configuration**: ``--config FILE.toml`` (a file with a ``[controller]`` table, as
in a scenario file, or an `controller.MPCConfig` file, whose keys are at the top level) and
``--set KEY=VALUE`` (dotted keys into it, ``--set weights.gap_weight_1_m2=10``; the value is
read as TOML: ``10``, ``0.5``, ``true``, ``"osqp"``, a bare word as a string). Both give the
keys the MPC runs change; what they leave out comes from the scenario as in
`sim.task.mpc_from_task` (the control period, the hoist's limits), and the baselines are not
affected. With ``dt_s`` set, the case's control period (``sim.control_period_s``) is that
``dt_s``. Without either, the runs are those of the default controller. The JSON records the
given table and the resolved configuration (``config.controller``, ``config.mpc_config``).
`controller_table` does the same from Python (an `MPCConfig` counts by its fields that differ
from the defaults); ``benchmarks.sweep`` runs this Monte-Carlo over a grid of such tables.

"""

from __future__ import annotations

from benchmarks.common import cap_threads

_CAPS = cap_threads(2, 2)

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import functools  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from collections.abc import Callable, Iterable, Mapping, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from benchmarks.common import (  # noqa: E402
    map_tasks,
    note_commit_change,
    run_metadata,
    summarize,
    write_json,
)
from controller.config import BACKENDS, DEFAULT_BACKEND  # noqa: E402

__all__ = [
    "BENCHMARK",
    "CONTROLLER_RUNS",
    "DEFAULT_RUNS",
    "apply_override",
    "build_case_scenario",
    "controller_table",
    "load_controller_table",
    "parse_override",
    "resolve_mpc_config",
    "run_controller_config",
    "main",
    "run_case",
    "sample_cases",
    "summarize_cases",
]

logger = logging.getLogger(__name__)

#: Name written into the JSON.
BENCHMARK = "landing"
#: The runs of every case: name -> (controller, [controller] overrides, roll periods the run
#: goes on after the first contact: touchdown, transfer and a full residual-roll window).
CONTROLLER_RUNS: dict[str, tuple[str, dict[str, Any], float]] = {
    "mpc": ("mpc", {}, 2.5),
    "static": ("static", {}, 1.2),
    "reactive": ("reactive", {}, 1.2),
    "mpc_instant_release": ("mpc", {"landing": {"transfer_period_factor": 0.0}}, 1.2),
    # opt-in (``--runs``): the MPC with the wave filter at each swell case's peak period, as a
    # crane with a swell forecast runs it (``estimator.wave_period_s``; off in calm cases)
    "mpc_wave": ("mpc", {}, 2.5),
    # opt-in: the MPC with the crane's deck scanner fitted (the case's scan noise and latency)
    "mpc_scan": ("mpc", {}, 2.5),
    # opt-in: the MPC watching the ship for `HOLD_RUNS` s before the descent
    "mpc_hold": ("mpc", {}, 2.5),
    "mpc_timed": ("mpc", {"landing": {"transfer_strategy": "timed"}}, 2.5),
    # opt-in (``--runs``): the MPC with each step strategy of ``landing.transfer_strategy``
    "mpc_instant": ("mpc", {"landing": {"transfer_strategy": "instant"}}, 1.2),
    "mpc_zv": ("mpc", {"landing": {"transfer_strategy": "zv"}}, 2.0),
    "mpc_zvd": ("mpc", {"landing": {"transfer_strategy": "zvd"}}, 2.5),
    "mpc_bangbang": ("mpc", {"landing": {"transfer_strategy": "bangbang"}}, 2.0),
    "mpc_min_time": ("mpc", {"landing": {"transfer_strategy": "min_time"}}, 2.0),
    "mpc_auto": ("mpc", {"landing": {"transfer_strategy": "auto"}}, 2.0),
    # opt-in: the MPC told what it cannot know (`ORACLE_RUNS`), laser-only and with the scanner
    "mpc_oracle": ("mpc", {}, 2.5),
    "mpc_scan_oracle": ("mpc", {}, 2.5),
}
#: Runs whose scenario has the deck scanner fitted.
SCANNER_RUNS: frozenset[str] = frozenset({"mpc_scan", "mpc_scan_oracle"})
#: Runs whose MPC is told what it cannot know, a bound on what learning the ship can buy: the
#: plant has no mismatch to the controller's model (``[plant]`` GM, inertia and damping
#: factors 1), the laser's latency is configured at its true value, and a swell case's peak
#: period is given to the wave filter (as ``mpc_wave``). The sensors' noise is the case's.
ORACLE_RUNS: frozenset[str] = frozenset({"mpc_oracle", "mpc_scan_oracle"})
#: Runs that hold the hoist and let the MPC watch the ship before the descent (s): the
#: trolley's travel over the ship is such a window (``[sim] observe_before_descent_s``).
HOLD_RUNS: dict[str, float] = {"mpc_hold": 45.0}
#: The runs of a case unless ``--runs`` says otherwise.
DEFAULT_RUNS: tuple[str, ...] = ("mpc", "static", "reactive", "mpc_instant_release")
#: Instant release's caused roll at or below which a case has no caused-roll ratio (deg): a
#: light box far inboard heels the ship by less than the twin's error allows to divide by.
MIN_INSTANT_CAUSED_DEG = 0.01
#: Instant-release residual roll above which a calm case counts as a large release (deg).
LARGE_RELEASE_ROLL_DEG = 0.25
#: Scenario length of a case: ``DURATION_T_OPT*t_opt + DURATION_PERIODS*T + 10 s``.
DURATION_T_OPT, DURATION_PERIODS = 3.5, 2.5
_DEG = math.pi / 180.0


# ---------------------------------------------------------------------------- configuration
def _merge_tables(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``extra`` over it, tables merged key by key (neither is modified)."""
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in base.items()}
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = dict(value) if isinstance(value, Mapping) else value
    return out


def _sections() -> dict[str, type]:
    """The tables of `controller.MPCConfig` (``weights``, ``landing``, ...) and their classes."""
    from controller import MPCConfig

    default = MPCConfig()
    return {
        f.name: type(getattr(default, f.name))
        for f in dataclasses.fields(MPCConfig)
        if dataclasses.is_dataclass(getattr(default, f.name))
    }


def check_key(key: str) -> tuple[str, ...]:
    """The parts of a dotted key into the MPC's configuration (``weights.gap_weight_1_m2``).

    Raises
    ------
    ConfigError
        For a key `controller.MPCConfig` does not have, naming the allowed keys.
    """
    from controller import MPCConfig
    from ship_model.errors import ConfigError

    sections = _sections()
    top = [f.name for f in dataclasses.fields(MPCConfig) if f.name not in sections]
    parts = tuple(key.split("."))
    allowed = top + [f"{s}.KEY" for s in sections]
    if len(parts) == 1 and parts[0] in top:
        return parts
    if len(parts) == 2 and parts[0] in sections:
        names = [f.name for f in dataclasses.fields(sections[parts[0]])]
        if parts[1] in names:
            return parts
        raise ConfigError(f"{key}: unknown key {parts[1]!r} in [{parts[0]}]; allowed keys: {names}")
    if len(parts) == 1 and parts[0] in sections:
        raise ConfigError(f"{key}: is a table; give one of its keys ({parts[0]}.KEY)")
    raise ConfigError(f"{key}: unknown controller key; allowed keys: {allowed}")


def parse_value(text: str) -> Any:
    """A value given on the command line, read as TOML (``10``, ``0.5``, ``true``,
    ``"osqp"``); anything TOML does not read as a value is the string itself (``osqp``)."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_override(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` (a dotted key, `check_key`; the value as `parse_value`).

    Raises
    ------
    ConfigError
        Without ``=``, with an empty value, or for an unknown key.
    """
    from ship_model.errors import ConfigError

    key, sep, value = text.partition("=")
    key, value = key.strip(), value.strip()
    if not sep or not key:
        raise ConfigError(f"{text!r}: expected KEY=VALUE, e.g. weights.gap_weight_1_m2=10")
    if not value:
        raise ConfigError(f"{key}: no value given after '='")
    check_key(key)
    return key, parse_value(value)


def apply_override(table: Mapping[str, Any], key: str, value: Any) -> dict[str, Any]:
    """``table`` (a ``[controller]`` table) with the dotted ``key`` set to ``value``."""
    parts = check_key(key)
    if len(parts) == 1:
        return _merge_tables(table, {parts[0]: value})
    return _merge_tables(table, {parts[0]: {parts[1]: value}})


def load_controller_table(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``[controller]`` table of a TOML file, or the whole file if it has none (an
    `controller.MPCConfig` file, keys at the top level); checked by `MPCConfig.from_dict`.

    Raises
    ------
    ConfigError
        If the file cannot be read or parsed, or on an invalid key or value (naming the file
        and the table).
    """
    import tomllib

    from controller import MPCConfig
    from ship_model.errors import ConfigError

    name = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(f"config file {name!r}: cannot be read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {name!r}: invalid TOML: {exc}") from exc
    where = "the file's top level"
    if isinstance(data.get("controller"), dict):
        data, where = data["controller"], "[controller]"
    try:
        MPCConfig.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"config file {name!r}, {where}: {exc}") from exc
    return dict(data)


def controller_table(
    config: Any = None, overrides: Iterable[str | tuple[str, Any]] = ()
) -> dict[str, Any]:
    """The MPC runs' ``[controller]`` table from a configuration and dotted overrides.

    Parameters
    ----------
    config : MPCConfig, mapping, path or None
        An `controller.MPCConfig` (its fields that differ from ``MPCConfig()``: the others
        are the scenario's, as for a table that leaves them out), a ``[controller]`` table
        (nested mapping), a TOML file (`load_controller_table`), or None (no change).
    overrides : iterable of str or (key, value)
        ``"weights.gap_weight_1_m2=10"`` or ``("weights.gap_weight_1_m2", 10)``, applied in
        order over ``config``.

    Raises
    ------
    ConfigError
        On an unknown key or an invalid value (`controller.MPCConfig.from_dict` names it and
        its allowed range).
    """
    from controller import MPCConfig
    from ship_model.errors import ConfigError

    if config is None:
        table: dict[str, Any] = {}
    elif isinstance(config, MPCConfig):
        table = _config_diff(config.to_dict(), MPCConfig().to_dict())
    elif isinstance(config, Mapping):
        table = _merge_tables({}, config)
    elif isinstance(config, str | os.PathLike):
        table = load_controller_table(config)
    else:
        raise ConfigError(
            f"controller config: expected an MPCConfig, a table or a TOML path, got "
            f"{type(config).__name__}"
        )
    for item in overrides:
        key, value = parse_override(item) if isinstance(item, str) else item
        table = apply_override(table, key, value)
    MPCConfig.from_dict(table)
    return table


def _config_diff(cfg: Mapping[str, Any], default: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in cfg.items():
        if isinstance(value, Mapping):
            diff = {k: v for k, v in value.items() if default.get(key, {}).get(k) != v}
            if diff:
                out[key] = diff
        elif default.get(key) != value:
            out[key] = value
    return out


def resolve_mpc_config(
    controller: Mapping[str, Any] | None = None,
    *,
    backend: str | None = DEFAULT_BACKEND,
    case: dict[str, Any] | None = None,
    base: str = "paper",
) -> dict[str, Any]:
    """The full configuration the MPC runs with for a ``[controller]`` table, as a dict
    (`controller.MPCConfig.to_dict`): the table over what the scenario gives (the control
    period, the hoist's limits) for ``case`` (default: case 0 of seed 0; the sampled cases
    share the scenario's control period and hoist, so every case resolves alike).

    It builds the controller (about a second); the runs record the same dict
    (``mpc_config``) at no cost.

    Raises
    ------
    ConfigError
        On an invalid table (naming the key and its allowed range).
    """
    from sim.closed_loop import make_controller

    case = case if case is not None else sample_cases(1)[0]
    ctrl = run_controller_config(case, "mpc", backend, dict(controller or {}))
    sc = build_case_scenario(case, base=base, controller=ctrl)
    config: dict[str, Any] = make_controller("mpc", sc).config.to_dict()
    return config


# ---------------------------------------------------------------------------- sampling
#: The case sets of `sample_cases`: ``"wide"`` (the default: the ship family, GM +-30 %, laser
#: latency 20-60 ms) and ``"b354"`` (B-354 only, GM x 0.8-1.2, latency 0-60 ms).
CASE_SETS: tuple[str, ...] = ("wide", "b354")
#: The ships of the ``"wide"`` set and their shares of the cases: B-354 and the bundled family
#: of `tools/make_ship_family.py` (a small coaster, a tender feeder, a stiff and a large ship).
SHIP_FAMILY: dict[str, float] = {
    "b354": 0.5,
    "coaster": 0.125,
    "feeder": 0.125,
    "stiff": 0.125,
    "large": 0.125,
}


def sample_cases(n: int, seed: int = 0, case_set: str = "wide") -> list[dict[str, Any]]:
    """``n`` cases (plain dicts, JSON-ready), each drawn from its own generator ``(seed, i)``.

    Case ``i`` does not depend on ``n``: the first 20 cases of ``--n 200`` are those of
    ``--n 20``. ``case_set`` is one of `CASE_SETS` (see the module docstring).
    """
    if case_set not in CASE_SETS:
        raise ValueError(f"case_set: {case_set!r}; allowed {list(CASE_SETS)}")
    wide = case_set == "wide"
    ships = list(SHIP_FAMILY)
    shares = np.array(list(SHIP_FAMILY.values()))
    cases = []
    for i in range(int(n)):
        rng = np.random.default_rng([int(seed), i])
        calm = bool(rng.random() < 0.25)
        swell = bool(rng.random() < 0.5)
        case = {
            "index": i,
            "seed": int(seed) * 100_003 + i,
            "gm_m": float(rng.uniform(0.75, 1.45)),
            "gyration_factor": float(rng.uniform(0.9, 1.1)),
            "initial_roll_amplitude_deg": 0.0 if calm else float(rng.uniform(0.0, 2.0)),
            "initial_roll_phase_rad": float(rng.uniform(0.0, 2.0 * math.pi)),
            "container_mass_t": float(rng.uniform(5.0, 45.0)),
            "container_y_m": float(rng.uniform(-8.8, 8.8)),
            "start_height_m": float(rng.uniform(5.0, 20.0)),
            "swell_enabled": swell,
            "swell_roll_amplitude_deg": float(rng.uniform(0.2, 1.2)),
            "swell_peak_period_s": float(rng.uniform(8.0, 16.0)),
            "gm_factor": float(rng.uniform(0.8, 1.2)),
            "inertia_factor": float(rng.uniform(0.85, 1.15)),
            "damping_factor": float(rng.uniform(0.5, 1.5)),
            "gap_noise_std_m": float(rng.uniform(0.002, 0.010)),
            "gap_latency_s": float(rng.uniform(0.0, 0.06)),
            "gap_dropout_probability": float(rng.uniform(0.0, 0.05)),
            "encoder_position_noise_std_m": float(rng.uniform(0.0005, 0.002)),
            "encoder_speed_noise_std_m_s": float(rng.uniform(0.002, 0.010)),
            "load_cell_noise_std_n": float(rng.uniform(1000.0, 4000.0)),
            "load_cell_latency_s": float(rng.uniform(0.0, 0.03)),
        }
        if wide:
            # drawn after the B-354 set's keys, so those draws stay what they were
            ship = ships[int(rng.choice(len(ships), p=shares))]
            gm_scale = float(rng.uniform(0.7, 1.35))
            y_fraction = float(rng.uniform(-0.4, 0.4))
            case.update(
                ship=ship,
                gm_scale=gm_scale,
                container_y_fraction=y_fraction,
                gm_factor=float(rng.uniform(0.7, 1.3)),
                gap_latency_s=float(rng.uniform(0.02, 0.06)),
                scan_noise_std_m=float(rng.uniform(0.005, 0.010)),
                scan_latency_s=float(rng.uniform(0.02, 0.05)),
            )
            del case["gm_m"], case["container_y_m"]  # set from the ship in build_case_scenario
        cases.append(case)
    return cases


def build_case_scenario(
    case: dict[str, Any],
    *,
    base: str = "paper",
    duration_s: float | None = None,
    controller: dict[str, Any] | None = None,
    deck_scanner: bool = False,
    observe_before_descent_s: float = 0.0,
) -> Any:
    """The `sim.scenario.Scenario` of a sampled case (see the module docstring).

    ``controller`` is merged into the scenario's ``[controller]`` table (one level deep); a
    ``dt_s`` in it becomes the scenario's control period (``sim.control_period_s``).
    A case of the ``"wide"`` set names its ship: the container lands at half her length on
    hatch covers 1 m above her depth, ``container_y_fraction`` of her breadth off the
    centreline, and her GM is the booked one times ``gm_scale``. ``deck_scanner`` fits the
    crane's deck scanner (`sim.deck_scanner`) with the case's range noise and latency.
    ``observe_before_descent_s`` holds the hoist that long first (the run's length includes it).
    """
    from ship_model import RollModel, load_ship
    from sim.scenario import RollConfig, SwellConfig, load_scenario

    sc = load_scenario(base)
    ship0 = sc.ship
    container = sc.container
    if "ship" in case:
        if case["ship"] != "b354":
            ship0 = load_ship(case["ship"])
            container = dataclasses.replace(
                container, x_m=0.5 * ship0.length_m, surface_height_m=ship0.depth_m + 1.0
            )
        gm_m = ship0.gm_m * float(case["gm_scale"])
        container = dataclasses.replace(
            container, y_m=float(case["container_y_fraction"]) * ship0.breadth_m
        )
    else:
        gm_m = float(case["gm_m"])
        container = dataclasses.replace(container, y_m=case["container_y_m"])
    cond = ship0.condition
    ship = ship0.with_condition(dataclasses.replace(cond, kg_m=cond.kg_m + (ship0.gm_m - gm_m)))
    k_m = ship.imo_gyration_radius_m * case["gyration_factor"]
    # the scenario's quadratic damping is B-354's, in N*m*s^2: another ship's scales with her
    # roll inertia (Delta*k^2), so that it damps her as much relative to her inertia
    inertia_scale = (ship.displacement_kg * k_m**2) / (
        sc.ship.displacement_kg * (sc.ship.imo_gyration_radius_m * case["gyration_factor"]) ** 2
    )
    params = dataclasses.replace(
        sc.roll.params,
        gyration_radius_m=k_m,
        natural_period_s=None,
        quadratic_damping_n_m_s2=sc.roll.params.quadratic_damping_n_m_s2 * inertia_scale,
    )
    heel0 = float(ship.static_heel_rad(0.0))
    period = RollModel(ship, params).natural_period_s(heel0)
    amp = case["initial_roll_amplitude_deg"] * _DEG
    ph = case["initial_roll_phase_rad"]
    roll = RollConfig(
        initial_heel_rad=heel0 + amp * math.cos(ph),
        initial_rate_rad_s=-amp * (2.0 * math.pi / period) * math.sin(ph),
        params=params,
    )
    swell = SwellConfig(
        enabled=bool(case["swell_enabled"]),
        roll_amplitude_rad=case["swell_roll_amplitude_deg"] * _DEG,
        peak_period_s=case["swell_peak_period_s"],
    )
    container = dataclasses.replace(
        container,
        mass_kg=case["container_mass_t"] * 1000.0,
        start_height_m=case["start_height_m"],
    )
    plant = dataclasses.replace(
        sc.plant,
        gm_factor=case["gm_factor"],
        inertia_factor=case["inertia_factor"],
        damping_factor=case["damping_factor"],
    )
    sensors = dataclasses.replace(
        sc.sensors,
        gap_noise_std_m=case["gap_noise_std_m"],
        gap_latency_s=case["gap_latency_s"],
        gap_dropout_probability=case["gap_dropout_probability"],
        encoder_position_noise_std_m=case["encoder_position_noise_std_m"],
        encoder_speed_noise_std_m_s=case["encoder_speed_noise_std_m_s"],
        load_cell_noise_std_n=case["load_cell_noise_std_n"],
        load_cell_latency_s=case["load_cell_latency_s"],
    )
    scanner = sc.deck_scanner
    if deck_scanner:
        scanner = dataclasses.replace(
            scanner,
            enabled=True,
            range_noise_std_m=float(case.get("scan_noise_std_m", scanner.range_noise_std_m)),
            latency_s=float(case.get("scan_latency_s", scanner.latency_s)),
        )
    sim = dataclasses.replace(
        sc.sim,
        seed=int(case["seed"]),
        duration_s=float(duration_s) if duration_s is not None else sc.sim.duration_s,
        observe_before_descent_s=float(observe_before_descent_s),
    )
    dt = (controller or {}).get("dt_s")
    if dt is not None and not isinstance(dt, bool) and isinstance(dt, int | float):
        sim = dataclasses.replace(sim, control_period_s=float(dt))
    ctrl = dict(sc.controller)
    for key, value in (controller or {}).items():
        ctrl[key] = {**dict(ctrl.get(key, {})), **value} if isinstance(value, dict) else value
    return sc.replace(
        name=f"mc{int(case['index']):04d}",
        ship=ship,
        roll=roll,
        swell=swell,
        container=container,
        plant=plant,
        sensors=sensors,
        sim=sim,
        deck_scanner=scanner,
        controller=ctrl,
    )


# ---------------------------------------------------------------------------- one case
_METRIC_KEYS = (
    "landed",
    "touchdown_rel_velocity_m_s",
    "landing_time_s",
    "time_optimal_s",
    "landing_time_ratio",
    "min_gap_m",
    "early_contact",
    "transfer_before_contact_s",
    "dropped_load",
    "transferred",
    "transfer_time_s",
    "residual_roll_deg",
    "residual_roll_window_s",
    "static_heel_final_deg",
    "command_violations",
    "fallback_steps",
    "released",
    "release_time_s",
    "transfer_duration_s",
    "cycle_time_s",
    "caused_roll_deg",
    "free_roll_deg",
    "heel_change_deg",
    "caused_roll_fraction",
)


def _transfer_start(res: Any) -> tuple[int, float, float, float] | None:
    """The plant step at which the MPC's transfer starts (phase ``LOAD_TRANSFER``), the heel
    (rad) and roll rate (rad/s) there and the plant's natural frequency (rad/s); None if the
    run has no transfer or no roll period."""
    from controller.interface import Phase

    ph = np.asarray(res.ticks["phase"])
    idx = np.flatnonzero(ph >= int(Phase.LOAD_TRANSFER))
    period = float(res.info.get("roll_period_s", math.nan))
    if idx.size == 0 or not math.isfinite(period) or period <= 0.0:
        return None
    k = int(res.ticks["step"][idx[0]])
    heel = float(res.series["heel_rad"][k])
    rate = float(res.series["roll_rate_rad_s"][k])
    return k, heel, rate, 2.0 * math.pi / period


def _linear_instant_release_deg(res: Any) -> float | None:
    """Free-roll amplitude an instant release at the MPC's transfer start would leave (deg)."""
    start = _transfer_start(res)
    if start is None:
        return None
    _, heel, rate, w = start
    e = heel - math.radians(res.metrics.static_heel_final_deg)
    return math.degrees(math.hypot(e, rate / w))


def _best_transfer_roll_deg(res: Any, weight_n: float) -> dict[str, float] | None:
    """The least free roll any transfer of the rest of the load could leave (deg), and its parts.

    From the plant's state at the start of the MPC's transfer (phase ``LOAD_TRANSFER``): the
    equilibrium then, with the part ``f`` of the weight already on the deck, is
    ``phi_0 = phi_h + f*D`` (``phi_h`` the static heel with the container hanging, ``D`` the
    whole change to the loaded static heel); the free roll about it has the amplitude
    ``a = sqrt((phi - phi_0)^2 + (p/w)^2)``. Moving the rest, ``(1 - f)*D``, monotonically
    (the rope force only decreasing) adds to the free roll's phasor the ramp's phasor, whose
    length is at most ``(1 - f)*|D|`` (the linear undamped roll: each increment of the
    equilibrium starts a free oscillation of its own size); the free roll left afterwards is
    at least ``max(0, a - (1 - f)*|D|)``, whatever the timing and the shape of the ramp.
    A lower bound for a free roll only: with swell the roll is forced and the bound does not
    apply (the summary uses it for the swell-free cases).
    """
    start = _transfer_start(res)
    hanging = res.info.get("hanging_static_heel_final_deg")
    if start is None or hanging is None or weight_n <= 0.0:
        return None
    k, heel, rate, w = start
    on_deck = min(1.0, max(0.0, 1.0 - float(res.series["rope_force_n"][k]) / weight_n))
    phi_h = math.radians(float(hanging))
    change = math.radians(res.metrics.static_heel_final_deg) - phi_h
    free = math.hypot(heel - (phi_h + on_deck * change), rate / w)
    rest = (1.0 - on_deck) * abs(change)
    return {
        "free_roll_at_transfer_deg": math.degrees(free),
        "transfer_heel_change_deg": math.degrees(rest),
        "best_transfer_roll_deg": math.degrees(max(0.0, free - rest)),
    }


def run_controller_config(
    case: dict[str, Any],
    run_name: str,
    backend: str | None,
    controller: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``[controller]`` overrides of one run of a case (`CONTROLLER_RUNS`).

    For the MPC's runs: ``controller`` (the benchmark's table, `controller_table`), then the
    run's own overrides over it (the instant release's transfer), then ``backend``. The
    baselines' runs take none of them.
    """
    ctrl_name, overrides, _ = CONTROLLER_RUNS[run_name]
    ctrl_cfg: dict[str, Any] = {}
    if ctrl_name == "mpc":
        ctrl_cfg = _merge_tables(ctrl_cfg, controller or {})
    ctrl_cfg = _merge_tables(ctrl_cfg, overrides)
    if ctrl_name == "mpc" and backend is not None:
        ctrl_cfg["backend"] = backend
    if run_name == "mpc_instant_release" and _has_landing_key("transfer_strategy"):
        # the zero-length ramp, whatever the default strategy
        ctrl_cfg["landing"] = {**ctrl_cfg.get("landing", {}), "transfer_strategy": "timed"}
    if run_name == "mpc_instant_release" and _has_landing_key("transfer_timing"):
        # a controller that times the ramp against the roll would otherwise still wait for
        # the right phase and size the ramp: the reference is an immediate release
        ctrl_cfg["landing"] = {**ctrl_cfg.get("landing", {}), "transfer_timing": False}
    wave = run_name == "mpc_wave" or run_name in ORACLE_RUNS
    if wave and case.get("swell_enabled"):
        est = {**ctrl_cfg.get("estimator", {}), "wave_period_s": float(case["swell_peak_period_s"])}
        ctrl_cfg["estimator"] = est
    if run_name in ORACLE_RUNS:
        est = {**ctrl_cfg.get("estimator", {}), "gap_latency_s": float(case["gap_latency_s"])}
        ctrl_cfg["estimator"] = est
    return ctrl_cfg


def run_case_draws(case: dict[str, Any], run_name: str) -> dict[str, Any]:
    """The case as a run sees it: for `ORACLE_RUNS` without the plant-versus-model mismatch
    (its GM, inertia and damping factors 1); the case itself otherwise."""
    if run_name not in ORACLE_RUNS:
        return case
    return {**case, "gm_factor": 1.0, "inertia_factor": 1.0, "damping_factor": 1.0}


def _one_run(
    case: dict[str, Any],
    run_name: str,
    backend: str | None,
    base: str,
    duration_s: float | None = None,
    controller: dict[str, Any] | None = None,
) -> dict[str, Any]:
    from ship_model.constants import G_M_S2
    from sim.closed_loop import make_controller, run

    ctrl_name, _, periods_after = CONTROLLER_RUNS[run_name]
    ctrl_cfg = run_controller_config(case, run_name, backend, controller)
    case = run_case_draws(case, run_name)
    probe = build_case_scenario(case, base=base)
    period = _loaded_period_s(probe)
    hold = HOLD_RUNS.get(run_name, 0.0)
    duration = hold + (duration_s if duration_s is not None else case_duration_s(case, base))
    stop_after = periods_after * period + 8.0
    sc = build_case_scenario(
        case,
        base=base,
        duration_s=duration,
        controller=ctrl_cfg,
        deck_scanner=run_name in SCANNER_RUNS,
        observe_before_descent_s=hold,
    )
    t0 = time.perf_counter()
    ctrl = make_controller(ctrl_name, sc)
    res = run(sc, ctrl, controller_name=run_name, stop_after_contact_s=stop_after)
    md = res.metrics.to_dict()
    out = {k: md.get(k) for k in _METRIC_KEYS}
    out["step_time_us"] = md.get("step_time_us")
    out["qp_step_time_us"] = _qp_step_stats(res)
    out["solve_time_us"] = md.get("solve_time_us")
    out["status_counts"] = md.get("status_counts")
    out["duration_s"] = duration
    out["stop_after_contact_s"] = stop_after
    out["roll_period_s"] = res.info.get("roll_period_s")
    out["wall_time_s"] = time.perf_counter() - t0
    if ctrl_name == "mpc":
        out["mpc_config"] = ctrl.config.to_dict()
        out["linear_instant_release_deg"] = _linear_instant_release_deg(res)
        out.update(_best_transfer_roll_deg(res, sc.container.mass_kg * G_M_S2) or {})
    return out


def _qp_step_stats(res: Any) -> dict[str, float | int]:
    """``step()`` wall time (the command's own step time) over the steps that solved a QP,
    the first step left out (its solver warms up): ``n``, median, p99, max, mean in us."""
    solve = np.asarray(res.ticks["solve_time_s"])
    qp = solve > 0.0
    qp[:1] = False
    return summarize(np.asarray(res.ticks["step_time_s"])[qp].tolist())


def _has_landing_key(name: str) -> bool:
    """Whether the controller's ``[landing]`` table knows ``name`` (older versions do not)."""
    import dataclasses as dc

    from controller.config import LandingParams

    return name in {f.name for f in dc.fields(LandingParams)}


def case_duration_s(case: dict[str, Any], base: str = "paper") -> float:
    """Scenario length of every run of a case (s): ``3.5*t_opt + 2.5*T + 10 s``.

    One length for all runs, because the sensors' noise and dropouts are drawn for the
    scenario's length: runs of different lengths would not see the same sensor realisation.
    """
    from sim.metrics import time_optimal_descent_s

    sc = build_case_scenario(case, base=base)
    t_opt = time_optimal_descent_s(
        sc.container.start_height_m, sc.hoist.max_speed_m_s, sc.hoist.max_accel_m_s2
    )
    period = _loaded_period_s(sc)
    return DURATION_T_OPT * t_opt + DURATION_PERIODS * period + 10.0


def _loaded_period_s(sc: Any) -> float:
    """Natural roll period of the booked ship with the container on board (s)."""
    from ship_model import RollModel

    c = sc.container
    loaded = sc.ship.add_mass(c.mass_kg, c.x_m, c.y_m, c.surface_height_m + 0.5 * c.height_m)
    heel = loaded.static_heel_rad(0.0)
    period = RollModel(loaded, sc.roll.params).natural_period_s(heel)
    if not math.isfinite(period):  # pragma: no cover - a stable ship has a period
        period = 20.0
    return float(period)


def run_case(
    case: dict[str, Any],
    runs: Sequence[str] = DEFAULT_RUNS,
    backend: str | None = DEFAULT_BACKEND,
    base: str = "paper",
    duration_s: float | None = None,
    controller: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """All runs of one case (module docstring); never raises (a failed run records its error).

    ``duration_s`` fixes the run length (default: `case_duration_s`); ``controller`` is the
    MPC runs' ``[controller]`` table (`run_controller_config`).
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {"case": case, "runs": {}}
    for name in runs:
        try:
            out["runs"][name] = _one_run(case, name, backend, base, duration_s, controller)
        except Exception as exc:  # one failed run must not stop the sweep
            out["runs"][name] = {
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=3),
            }
    out["wall_time_s"] = time.perf_counter() - t0
    out["pid"] = os.getpid()
    return out


# ---------------------------------------------------------------------------- execution
class _Progress:
    """The campaign's progress bar (`sim.progress.progress`: tqdm on stderr when it is a
    terminal, with the time left), counting the cases that failed."""

    def __init__(self, bar: Any) -> None:
        self.bar = bar
        self.failed = 0

    def update(self, failed: bool = False) -> None:
        self.failed += int(failed)
        if self.failed:
            self.bar.set_postfix_str(f"failed {self.failed}", refresh=False)
        self.bar.update(1)


def _failed(result: dict[str, Any]) -> bool:
    return any("error" in r for r in result["runs"].values())


def execute(
    cases: Sequence[dict[str, Any]],
    *,
    workers: int = 2,
    scheduler: str | None = None,
    backend: str | None = DEFAULT_BACKEND,
    runs: Sequence[str] = DEFAULT_RUNS,
    progress: bool = True,
    duration_s: float | None = None,
    controller: dict[str, Any] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run every case: in this process (``workers <= 1``), on local processes, or on Dask.

    ``controller``: the MPC runs' ``[controller]`` table (`controller_table`). Returns the
    results in case order and a description of the executor.
    """
    from sim.progress import progress as progress_bar

    results: dict[int, dict[str, Any]] = {}
    with progress_bar(
        total=len(cases), desc="landing MC", unit="case", enabled=None if progress else False
    ) as tq:
        bar = _Progress(tq)

        def done(res: dict[str, Any]) -> None:
            results[int(res["case"]["index"])] = res
            bar.update(_failed(res))

        task = functools.partial(
            run_case,
            runs=tuple(runs),
            backend=backend,
            duration_s=duration_s,
            controller=controller,
        )
        info = map_tasks(
            task,
            cases,
            done=done,
            workers=workers,
            scheduler=scheduler,
            keys=[f"landing-case-{int(c['index'])}" for c in cases],
            name="benchmarks.landing",
        )
    return [results[int(c["index"])] for c in cases], info


def pop_mpc_configs(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Take the resolved MPC configuration (``mpc_config``) out of every run of ``results``;
    returns it per run name: one dict where every case ran the same configuration (the
    sampled cases share the scenario's control period and hoist limits), else a list in case
    order (``mpc_wave``: each swell case's period)."""
    seen: dict[str, list[Any]] = {}
    for res in results:
        for name, r in res["runs"].items():
            if "mpc_config" in r:
                seen.setdefault(name, []).append(r.pop("mpc_config"))
    return {
        name: cfgs[0] if all(c == cfgs[0] for c in cfgs) else cfgs for name, cfgs in seen.items()
    }


# ---------------------------------------------------------------------------- statistics
def _pct(values: Iterable[float | None]) -> dict[str, float | int | None]:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0, "p50": None, "p95": None, "max": None}
    return {
        "n": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
    }


def summarize_cases(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Distributions per run and the comparisons the targets (`targets`) are judged on."""
    names = list(CONTROLLER_RUNS)
    per: dict[str, Any] = {}
    for name in names:
        rs = [r["runs"][name] for r in results if name in r["runs"]]
        if not rs:  # a run not asked for (``--runs``)
            continue
        ok = [r for r in rs if "error" not in r]
        landed = [r for r in ok if r["landed"]]
        per[name] = {
            "runs": len(rs),
            "errors": len(rs) - len(ok),
            "not_landed": len(ok) - len(landed),
            "early_contacts": int(sum(bool(r["early_contact"]) for r in ok)),
            "dropped_loads": int(sum(bool(r["dropped_load"]) for r in ok)),
            "not_transferred": int(sum(not r["transferred"] for r in landed)),
            "short_residual_window": int(
                sum(
                    1
                    for r in landed
                    if r["transferred"]
                    and r["roll_period_s"]
                    and (r["residual_roll_window_s"] or 0.0) < 0.999 * r["roll_period_s"]
                )
            ),
            "command_violations": int(sum(int(r["command_violations"] or 0) for r in ok)),
            "abs_touchdown_rel_velocity_m_s": _pct(
                abs(r["touchdown_rel_velocity_m_s"]) for r in landed
            ),
            "landing_time_ratio": _pct(r["landing_time_ratio"] for r in landed),
            "landing_time_s": _pct(r["landing_time_s"] for r in landed),
            "residual_roll_deg": _pct(r["residual_roll_deg"] for r in landed),
            "transfer_duration_s": _pct(r.get("transfer_duration_s") for r in landed),
            "cycle_time_s": _pct(r.get("cycle_time_s") for r in landed),
            "transfer_duration_periods": _pct(
                r["transfer_duration_s"] / r["roll_period_s"]
                for r in landed
                if r.get("transfer_duration_s") is not None and r.get("roll_period_s")
            ),
            "caused_roll_deg": _pct(r.get("caused_roll_deg") for r in landed),
            "caused_roll_over_heel_change": _pct(r.get("caused_roll_fraction") for r in landed),
            "step_time_median_us": _pct((r.get("step_time_us") or {}).get("median") for r in ok),
            "step_time_max_us": _pct((r.get("step_time_us") or {}).get("max") for r in ok),
        }
    # residual roll against the instant release, case by case (both transferred)
    ratios, lin_ratios, calm_ratios, large_ratios = [], [], [], []
    cancellable, beyond = [], []
    for r in results:
        m, ref = r["runs"].get("mpc", {}), r["runs"].get("mpc_instant_release", {})
        if "error" in m or "error" in ref or not m.get("transferred") or not ref.get("transferred"):
            continue
        rr, r0 = m["residual_roll_deg"], ref["residual_roll_deg"]
        if rr is None or r0 is None or r0 <= 0.0:
            continue
        ratios.append(rr / r0)
        c = r["case"]
        if c["initial_roll_amplitude_deg"] == 0.0 and not c["swell_enabled"]:
            calm_ratios.append(rr / r0)
            if r0 > LARGE_RELEASE_ROLL_DEG:
                large_ratios.append(rr / r0)
        lin = m.get("linear_instant_release_deg")
        if lin:
            lin_ratios.append(rr / lin)
        free, change = m.get("free_roll_at_transfer_deg"), m.get("transfer_heel_change_deg")
        if not c["swell_enabled"] and free is not None and change is not None:
            # a free roll the rest of the load can cancel (`_best_transfer_roll_deg`), or not
            (cancellable if free <= change else beyond).append(rr / r0)
    mpc, st = per.get("mpc", {}), per.get("static", {})
    comp: dict[str, Any] = {
        **_caused_roll_comparisons(results, per),
        **_cycle_time_comparisons(results, per),
        "residual_roll_over_instant_release": _pct(ratios),
        "residual_roll_over_instant_release_calm_cases": _pct(calm_ratios),
        "residual_roll_over_instant_release_calm_cases_above_0_25_deg": _pct(large_ratios),
        "residual_roll_over_linear_instant_release": _pct(lin_ratios),
        "residual_roll_over_instant_release_swell_free_cancellable": _pct(cancellable),
        "residual_roll_over_instant_release_swell_free_beyond_the_load": _pct(beyond),
    }
    try:
        v_key = "abs_touchdown_rel_velocity_m_s"
        comp["static_p95_abs_v_over_mpc"] = st[v_key]["p95"] / mpc[v_key]["p95"]
        comp["mpc_median_landing_time_over_static"] = (
            mpc["landing_time_s"]["p50"] / st["landing_time_s"]["p50"]
        )
    except (KeyError, TypeError, ZeroDivisionError):
        pass
    return {"per_run": per, "comparisons": comp, "by_group": summarize_by_group(results)}


def case_family(case: dict[str, Any]) -> str:
    """The family of a case: ``"calm"`` (no initial roll, no swell), ``"free roll"`` or
    ``"swell"``."""
    if case["swell_enabled"]:
        return "swell"
    return "calm" if case["initial_roll_amplitude_deg"] == 0.0 else "free roll"


def summarize_by_group(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per ship and per family of cases (`case_family`), for every run: how many landed, early
    contacts, ``|v_td|`` p50/p95/max and the cycle time's p50 (the issue's "the same on ships
    other than B-354" and "in every family of cases")."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in results:
        c = r["case"]
        groups.setdefault(f"ship {c.get('ship', 'b354')}", []).append(r)
        groups.setdefault(f"family {case_family(c)}", []).append(r)
    out: dict[str, Any] = {}
    for group in sorted(groups):
        rows: dict[str, Any] = {}
        for name in CONTROLLER_RUNS:
            rs = [r["runs"][name] for r in groups[group] if name in r["runs"]]
            ok = [r for r in rs if "error" not in r]
            if not rs:
                continue
            landed = [r for r in ok if r["landed"]]
            rows[name] = {
                "runs": len(rs),
                "landed": len(landed),
                "early_contacts": int(sum(bool(r["early_contact"]) for r in ok)),
                "abs_touchdown_rel_velocity_m_s": _pct(
                    abs(r["touchdown_rel_velocity_m_s"]) for r in landed
                ),
                "cycle_time_s": _pct(r.get("cycle_time_s") for r in landed),
            }
        out[group] = rows
    return out


def _caused_roll_comparisons(
    results: Sequence[dict[str, Any]], per: Mapping[str, Any]
) -> dict[str, Any]:
    """Each MPC run's caused roll over the instant release's caused roll on the same case
    (both transferred, the instant one causing more than `MIN_INSTANT_CAUSED_DEG`); and the
    same over the cases whose heel change exceeds the default ``caused_roll_floor_rad``
    (``..._above_floor``), the ones ``"auto"`` shapes: at or below it ``"auto"`` transfers at
    once, a ratio of 1 by design."""
    from controller.config import LandingParams

    floor_deg = math.degrees(LandingParams().caused_roll_floor_rad)
    out: dict[str, Any] = {}
    for name in per:
        if CONTROLLER_RUNS[name][0] != "mpc" or name == "mpc_instant_release":
            continue
        ratios, above = [], []
        for r in results:
            m, ref = r["runs"].get(name, {}), r["runs"].get("mpc_instant_release", {})
            a, b = m.get("caused_roll_deg"), ref.get("caused_roll_deg")
            if a is None or b is None or not b > MIN_INSTANT_CAUSED_DEG:
                continue
            ratios.append(a / b)
            change = ref.get("heel_change_deg")
            if change is not None and abs(change) > floor_deg:
                above.append(a / b)
        out[f"caused_roll_over_instant_release[{name}]"] = _pct(ratios)
        out[f"caused_roll_over_instant_release_above_floor[{name}]"] = _pct(above)
    return out


def _cycle_time_comparisons(
    results: Sequence[dict[str, Any]], per: Mapping[str, Any]
) -> dict[str, Any]:
    """Each run's median cycle time over the static method's, over all cases and per family
    (calm: no initial roll and no swell; free roll: an initial roll, no swell; swell)."""
    out: dict[str, Any] = {}
    fams: dict[str, Callable[[dict[str, Any]], bool]] = {
        "all": lambda c: True,
        "calm": lambda c: c["initial_roll_amplitude_deg"] == 0.0 and not c["swell_enabled"],
        "free_roll": lambda c: c["initial_roll_amplitude_deg"] > 0.0 and not c["swell_enabled"],
        "swell": lambda c: bool(c["swell_enabled"]),
    }
    for name in per:
        if name == "static":
            continue
        for fam, keep in fams.items():
            own, ref = [], []
            for r in results:
                if not keep(r["case"]):
                    continue
                own.append((r["runs"].get(name) or {}).get("cycle_time_s"))
                ref.append((r["runs"].get("static") or {}).get("cycle_time_s"))
            a, b = _pct(own)["p50"], _pct(ref)["p50"]
            key = f"median_cycle_time_over_static[{name}, {fam}]"
            out[key] = None if a is None or b is None or b <= 0.0 else a / b
    return out


def targets(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """The Monte-Carlo's targets (the limits below) evaluated on a summary (`summarize_cases`)."""
    per, comp = summary["per_run"], summary["comparisons"]
    m = per.get("mpc")
    rows: list[dict[str, Any]] = []

    def add(name: str, value: Any, limit: str, met: bool | None) -> None:
        rows.append({"target": name, "value": value, "limit": limit, "met": met})

    if not m:
        return rows
    v = m["abs_touchdown_rel_velocity_m_s"]
    add("p95 |touchdown rel. velocity| m/s", v["p95"], "<= 0.03", _le(v["p95"], 0.03))
    add("max |touchdown rel. velocity| m/s", v["max"], "<= 0.08", _le(v["max"], 0.08))
    add("early contacts", m["early_contacts"], "0", m["early_contacts"] == 0)
    add("dropped loads", m["dropped_loads"], "0", m["dropped_loads"] == 0)
    add("not landed", m["not_landed"] + m["errors"], "0", m["not_landed"] + m["errors"] == 0)
    lt = m["landing_time_ratio"]["p50"]
    add("median landing time / time-optimal", lt, "<= 1.15", _le(lt, 1.15))
    r = comp.get("static_p95_abs_v_over_mpc")
    add("static p95 |v| / MPC p95 |v|", r, ">= 5", None if r is None else r >= 5.0)
    r = comp.get("mpc_median_landing_time_over_static")
    add("MPC median landing time / static", r, "<= 0.75 (25 % faster)", _le(r, 0.75))
    rr = comp["residual_roll_over_instant_release"]
    add("residual roll / instant release, median", rr["p50"], "<= 0.25", _le(rr["p50"], 0.25))
    add("residual roll / instant release, p95", rr["p95"], "<= 0.25", _le(rr["p95"], 0.25))
    rc = comp["residual_roll_over_instant_release_calm_cases"]
    add(
        "  calm cases (no initial roll, no swell), median",
        rc["p50"],
        "<= 0.25",
        _le(rc["p50"], 0.25),
    )
    rl = comp["residual_roll_over_instant_release_calm_cases_above_0_25_deg"]
    add(
        "  calm cases whose instant release leaves > 0.25 deg, median",
        rl["p50"],
        "<= 0.25",
        _le(rl["p50"], 0.25),
    )
    for fam in ("all", "calm", "free_roll", "swell"):
        r = comp.get(f"median_cycle_time_over_static[mpc, {fam}]")
        lim = 0.7 if fam == "all" else 1.0
        add(f"median cycle time / static ({fam.replace('_', ' ')})", r, f"<= {lim}", _le(r, lim))
    tp = m.get("transfer_duration_periods") or {}
    add("transfer duration / roll period, median", tp.get("p50"), "<= 0.5", _le(tp.get("p50"), 0.5))
    add("transfer duration / roll period, p95", tp.get("p95"), "<= 1", _le(tp.get("p95"), 1.0))
    cr = comp.get("caused_roll_over_instant_release[mpc]") or {}
    add(
        "caused roll / instant release's, median",
        cr.get("p50"),
        "<= 0.25",
        _le(cr.get("p50"), 0.25),
    )
    add("caused roll / instant release's, p95", cr.get("p95"), "<= 0.5", _le(cr.get("p95"), 0.5))
    rs = comp.get("residual_roll_over_instant_release_swell_free_cancellable")
    if rs is not None:
        add(
            "  swell-free cases whose free roll the load can cancel, median",
            rs["p50"],
            "<= 0.25",
            _le(rs["p50"], 0.25),
        )
    return rows


def _le(v: float | None, limit: float) -> bool | None:
    return None if v is None else bool(v <= limit)


# ---------------------------------------------------------------------------- report
def _f(v: Any, nd: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def format_report(payload: dict[str, Any]) -> str:
    """The summary tables (markdown)."""
    s = payload["summary"]
    per = s["per_run"]
    meta = payload["metadata"]
    lines = [
        f"# Landing Monte-Carlo: {payload['config']['n']} cases, seed {payload['config']['seed']}"
        f" ({payload['executor']['executor']}, {payload['executor'].get('workers')} workers,"
        f" MPC backend {payload['config']['backend']}, commit {meta.get('git_commit')})",
        "",
        "| run | landed | early contacts | dropped loads | not transferred |"
        " abs v_td p50 m/s | p95 | max | landing/optimal p50 | p95 | max |"
        " landing time p50 s | transfer duration p50 s | p95 | cycle time p50 s | p95 |"
        " residual roll p50 deg | p95 | max | caused roll p50 deg | p95 |"
        " caused / heel change p50 | transfer / period p50 | p95 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        "---|---|---|---|---|",
    ]
    for name, p in per.items():
        v, lt, rr, ts = (
            p["abs_touchdown_rel_velocity_m_s"],
            p["landing_time_ratio"],
            p["residual_roll_deg"],
            p["landing_time_s"],
        )
        landed = p["runs"] - p["errors"] - p["not_landed"]
        # a summary written before these keys existed shows "-"
        td = p.get("transfer_duration_s") or {}
        cy = p.get("cycle_time_s") or {}
        cr = p.get("caused_roll_deg") or {}
        cf = p.get("caused_roll_over_heel_change") or {}
        tp = p.get("transfer_duration_periods") or {}
        lines.append(
            f"| {name} | {landed}/{p['runs']} | {p['early_contacts']} | {p['dropped_loads']} |"
            f" {p['not_transferred']} | {_f(v['p50'], 4)} | {_f(v['p95'], 4)} | {_f(v['max'], 4)} |"
            f" {_f(lt['p50'])} | {_f(lt['p95'])} | {_f(lt['max'])} | {_f(ts['p50'], 1)} |"
            f" {_f(td.get('p50'), 2)} | {_f(td.get('p95'), 2)} | {_f(cy.get('p50'), 1)} |"
            f" {_f(cy.get('p95'), 1)} | {_f(rr['p50'])} | {_f(rr['p95'])} | {_f(rr['max'])} |"
            f" {_f(cr.get('p50'))} | {_f(cr.get('p95'))} | {_f(cf.get('p50'), 2)} |"
            f" {_f(tp.get('p50'), 2)} | {_f(tp.get('p95'), 2)} |"
        )
    c = s["comparisons"]
    lines += [
        "",
        "| comparison | p50 | p95 | max | n |",
        "|---|---|---|---|---|",
    ]
    caused = sorted(k for k in c if k.startswith("caused_roll_over_instant_release"))
    for key in (
        *caused,
        "residual_roll_over_instant_release",
        "residual_roll_over_instant_release_calm_cases",
        "residual_roll_over_instant_release_calm_cases_above_0_25_deg",
        "residual_roll_over_linear_instant_release",
        "residual_roll_over_instant_release_swell_free_cancellable",
        "residual_roll_over_instant_release_swell_free_beyond_the_load",
    ):
        if key not in c:  # a summary written before the key existed
            continue
        d = c[key]
        lines.append(
            f"| {key.replace('_', ' ')} | {_f(d['p50'])} | {_f(d['p95'])} | {_f(d['max'])} |"
            f" {d['n']} |"
        )
    by_group = s.get("by_group") or {}
    if by_group:
        lines += [
            "",
            "| group | run | landed | early contacts | abs v_td p50 m/s | p95 | max |"
            " cycle time p50 s |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for group, rows in by_group.items():
            for name, g in rows.items():
                v, cy = g["abs_touchdown_rel_velocity_m_s"], g["cycle_time_s"]
                lines.append(
                    f"| {group} | {name} | {g['landed']}/{g['runs']} | {g['early_contacts']} |"
                    f" {_f(v['p50'], 4)} | {_f(v['p95'], 4)} | {_f(v['max'], 4)} |"
                    f" {_f(cy['p50'], 1)} |"
                )
    cycle = [k for k in c if k.startswith("median_cycle_time_over_static[")]
    if cycle:
        lines += ["", "| median cycle time / static method's | ratio |", "|---|---|"]
        lines += [f"| {k[len('median_cycle_time_over_static') :]} | {_f(c[k])} |" for k in cycle]
    lines += ["", "| target (issues 5, 18) | value | limit | met |", "|---|---|---|---|"]
    for t in payload["targets"]:
        met = "-" if t["met"] is None else ("yes" if t["met"] else "NO")
        lines.append(f"| {t['target']} | {_f(t['value'])} | {t['limit']} | {met} |")
    return "\n".join(lines)


def write_plots(payload: dict[str, Any], out: Path) -> list[str]:
    """CDFs and histograms of the distributions, next to the JSON; returns the file names."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is in the dev and plot extras
        logger.warning("matplotlib missing: no plots")
        return []
    results = payload["cases"]
    quantities = (
        ("|touchdown rel. velocity|, m/s", lambda r: abs(r["touchdown_rel_velocity_m_s"])),
        ("landing time / time-optimal", lambda r: r["landing_time_ratio"]),
        ("residual roll, deg", lambda r: r["residual_roll_deg"]),
    )

    def values(run: str, fn: Callable[[dict[str, Any]], Any]) -> np.ndarray:
        vals = []
        for res in results:
            r = res["runs"].get(run, {})
            if "error" in r or not r.get("landed"):
                continue
            try:
                v = fn(r)
            except TypeError:
                continue
            if v is not None and math.isfinite(v):
                vals.append(v)
        return np.sort(np.asarray(vals, dtype=float))

    files = []
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for ax, (label, fn) in zip(axes.flat, quantities, strict=False):
        for run in CONTROLLER_RUNS:
            a = values(run, fn)
            if a.size:
                dashed = run == "mpc_instant_release"  # its approach is the MPC's: drawn over it
                ax.step(
                    a,
                    np.arange(1, a.size + 1) / a.size,
                    where="post",
                    label=run,
                    ls="--" if dashed else "-",
                    lw=1.0 if dashed else 1.6,
                )
        ax.set_xlabel(label)
        ax.set_ylabel("fraction of cases")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    axes[0, 0].set_xscale("log")
    ax = axes[1, 1]
    ratios = []
    for res in results:
        m, ref = res["runs"].get("mpc", {}), res["runs"].get("mpc_instant_release", {})
        if m.get("residual_roll_deg") and ref.get("residual_roll_deg"):
            ratios.append(m["residual_roll_deg"] / ref["residual_roll_deg"])
    if ratios:
        a = np.sort(ratios)
        ax.step(a, np.arange(1, a.size + 1) / a.size, where="post", label="MPC / instant release")
        ax.axvline(0.25, ls="--", c="k", lw=0.8, label="target 0.25")
        ax.legend(fontsize=8)
    ax.set_xlabel("residual roll: MPC over instant release")
    ax.grid(True, alpha=0.3)
    fig.suptitle(f"Landing Monte-Carlo, {len(results)} cases (CDFs)")
    fig.tight_layout()
    p = out.with_name(out.stem + "_cdf.png")
    fig.savefig(p, dpi=100)
    plt.close(fig)
    files.append(p.name)

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, (label, fn) in zip(axes, quantities, strict=True):
        data = [values(run, fn) for run in ("mpc", "static", "reactive")]
        allv = np.concatenate([d for d in data if d.size]) if any(d.size for d in data) else None
        if allv is None:
            continue
        bins = np.linspace(float(allv.min()), float(allv.max()) + 1e-12, 30)
        for run, d in zip(("mpc", "static", "reactive"), data, strict=True):
            if d.size:
                ax.hist(d, bins=bins, alpha=0.5, label=run)
        ax.set_xlabel(label)
        ax.set_ylabel("cases")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    p = out.with_name(out.stem + "_hist.png")
    fig.savefig(p, dpi=100)
    plt.close(fig)
    files.append(p.name)
    return files


# ---------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.landing", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--n", type=int, default=200, help="number of cases")
    p.add_argument("--workers", type=int, default=2, help="local processes (1: in process)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--out", type=Path, default=Path("out/landing.json"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--cases",
        default="wide",
        choices=list(CASE_SETS),
        help="the case set: wide (the ship family, GM +-30 %%; default) or b354 (B-354 only)",
    )
    p.add_argument(
        "--backend",
        default=None,
        choices=list(BACKENDS),
        help=f"MPC backend (default: the --config's backend, else {DEFAULT_BACKEND})",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="the MPC's configuration: a TOML file with a [controller] table, or an MPCConfig "
        "file (default: the scenario's controller)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="overrides",
        help="a dotted key of the MPC's configuration over --config, e.g. "
        "weights.gap_weight_1_m2=10 (repeatable)",
    )
    p.add_argument(
        "--runs",
        default=",".join(DEFAULT_RUNS),
        help=f"which runs per case, of {','.join(CONTROLLER_RUNS)}",
    )
    p.add_argument(
        "--duration-s",
        type=float,
        default=None,
        help="fixed run length (smoke tests; default: per case)",
    )
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the Monte-Carlo; returns the exit code."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    caps = cap_threads(2, 2)
    runs = tuple(r.strip() for r in args.runs.split(",") if r.strip())
    unknown = [r for r in runs if r not in CONTROLLER_RUNS]
    if unknown:
        raise SystemExit(f"--runs: unknown {unknown}; allowed {list(CONTROLLER_RUNS)}")
    from ship_model.errors import ConfigError

    try:
        table = controller_table(args.config, args.overrides)
    except ConfigError as exc:
        build_parser().error(str(exc))
    backend = args.backend or str(table.get("backend", DEFAULT_BACKEND))
    t0 = time.perf_counter()
    meta = run_metadata(["dask", "distributed", "matplotlib"])  # the commit the run starts on
    cases = sample_cases(args.n, args.seed, args.cases)
    results, info = execute(
        cases,
        workers=args.workers,
        scheduler=args.scheduler,
        backend=backend,
        runs=runs,
        progress=not args.quiet,
        duration_s=args.duration_s,
        controller=table,
    )
    mpc_configs = pop_mpc_configs(results)
    summary = summarize_cases(results)
    payload: dict[str, Any] = {
        "benchmark": BENCHMARK,
        "metadata": {**note_commit_change(meta), "caps": caps},
        "config": {
            "n": args.n,
            "seed": args.seed,
            "case_set": args.cases,
            "backend": backend,
            "controller": table,
            "mpc_config": mpc_configs,
            "base_scenario": "paper",
            "duration_s": args.duration_s,
            "runs": {
                r: {
                    "controller": CONTROLLER_RUNS[r][0],
                    "overrides": CONTROLLER_RUNS[r][1],
                    "roll_periods_after_contact": CONTROLLER_RUNS[r][2],
                }
                for r in runs
            },
            "sampling": "see benchmarks/landing.py (module docstring, sample_cases)",
        },
        "executor": info,
        "summary": summary,
        "targets": [],
        "cases": results,
        "wall_time_s": 0.0,
    }
    payload["targets"] = targets(summary)
    payload["wall_time_s"] = time.perf_counter() - t0
    from sim.serialize import json_safe

    write_json(args.out, json_safe(payload))
    text = format_report(payload)
    md = Path(args.out).with_suffix(".md")
    plots = [] if args.no_plots else write_plots(payload, Path(args.out))
    md.write_text(text + "\n" + "".join(f"\n![{p}]({p})\n" for p in plots))
    print(text)
    print(f"\nwrote {args.out}, {md.name} {' '.join(plots)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
