"""The simulator's subcommands of the ``gantry-mpc`` command line (`gantry_mpc_cli`).

`add_stability_parser`, `add_simulate_parser` and `add_scenarios_parser` add them to any
``argparse`` subparsers; ``python -m sim.cli`` runs them alone.

Subcommands
-----------
``stability [--ship NAME|FILE] [--container-t T] [--y-fraction F]``
    The stability summary of a ship in its loading condition (GM, roll periods, static and dynamic
    heel for a container at a fraction of the breadth; default the paper's 36 t at 40 %).
``simulate [--scenario NAME|FILE] [--controller mpc|static|reactive] [--json OUT] [--plot PNG]``
    One closed-loop landing (default: the bundled ``paper`` scenario with the MPC); prints the
    metrics, writes them as JSON and plots the run.
``scenarios [--show NAME]``
    The bundled scenarios with their descriptions, or one of them as TOML (a template).
``operation --plan NAME|FILE [--controller mpc|static|reactive] [--json OUT] [--plot PNG]``
    A bay plan worked by its cranes (`sim.operation`); prints the summary (moves per hour per
    crane, cycle time and touchdown percentiles, the largest heel and trim, the alarms).

Errors and exit codes (`EXIT_CODES`, shown in ``--help``): a user error (bad file, value or
option, an output that cannot be written, a missing optional dependency) is one line on stderr,
``gantry-mpc: error: ...``, and exit 2, before any run; a landing that fails (no contact, an
early contact or a dropped load) exits 3 after printing its metrics and writing its outputs.
The helpers for these (`check_output_path`, `check_plot_output`, `run_guarded`) are shared
with the benchmarks.
"""

from __future__ import annotations

import argparse
import errno
import importlib.resources
import logging
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ship_model.constants import G_M_S2
from ship_model.errors import ConfigError, GantryMpcError
from ship_model.ranges import Interval, interval

__all__ = [
    "BENCH_EXIT_CODES",
    "EXIT_CODES",
    "EXIT_INTERRUPTED",
    "EXIT_LANDING_FAILED",
    "EXIT_OK",
    "EXIT_USER_ERROR",
    "HelpFormatter",
    "add_operation_parser",
    "add_scenarios_parser",
    "add_simulate_parser",
    "add_stability_parser",
    "check_output_path",
    "check_plot_output",
    "int_in",
    "int_list",
    "landing_failures",
    "load_scenario_arg",
    "load_ship_arg",
    "main",
    "name_list",
    "ranged",
    "run_command",
    "run_guarded",
]

logger = logging.getLogger(__name__)

#: Exit code: success (for ``simulate``: the container landed, no early contact, no drop).
EXIT_OK = 0
#: Exit code: a user error (bad option, value or file, unwritable output, missing extra).
EXIT_USER_ERROR = 2
#: Exit code: ``simulate`` ran but the landing failed (not landed, early contact, dropped load).
EXIT_LANDING_FAILED = 3
#: Exit code: interrupted (Ctrl-C), as a shell reports SIGINT.
EXIT_INTERRUPTED = 130

#: The exit codes as printed at the end of ``--help``.
EXIT_CODES = f"""exit codes:
  {EXIT_OK}    success (simulate: landed, no early contact, no dropped load)
  1    internal error (a bug: please report it with the traceback)
  {EXIT_USER_ERROR}    user error: bad option, value or file, unwritable output, missing extra
  {EXIT_LANDING_FAILED}    simulate: the landing failed (not landed, early contact, dropped load);
       operation: one of its landings did; the metrics are printed and the outputs
       written first
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)"""

#: The exit codes of the benchmarks (``python -m benchmarks.NAME``, ``gantry-mpc bench NAME``).
BENCH_EXIT_CODES = f"""exit codes:
  {EXIT_OK}    done (the results written)
  1    internal error (a bug), or a requirement failed under --strict (where offered)
  {EXIT_USER_ERROR}    user error: bad option or value, unwritable output, missing extra
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)"""

#: The ``stability`` container mass, t: the scenario files' ``container.mass_t`` range.
_CONTAINER_T = interval("(0, 80]", "t")
#: The ``stability`` transverse position over the breadth: on the ship.
_Y_FRACTION = interval("[-0.5, 0.5]")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help with every option's default (none shown for flags and unset options); a
    description or epilog with line breaks (the exit codes) is printed as written, one
    without is wrapped to the terminal."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if "%(default)" in text or default is None or default is False:
            return text
        if default is argparse.SUPPRESS or not action.option_strings:
            return text
        if isinstance(default, list | tuple):  # a comma-separated option's value
            return f"{text} (default: {','.join(str(v) for v in default)})"
        return super()._get_help_string(action)


# ---------------------------------------------------------------------------- checks
def ranged(rng: Interval, unit: str = "", *, what: str = "a number") -> Callable[[str], float]:
    """An argparse ``type`` that parses a float and checks it against ``rng``.

    A bad value is refused by argparse (usage, then ``argument --opt: VALUE is outside the
    allowed range (0, 80] t``, exit 2), naming the option as the user typed it.
    """
    u = f" {unit}" if unit else ""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}; allowed {rng}{u}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number; allowed {rng}{u}")
        try:
            rng.check("value", v)
        except ConfigError:
            raise argparse.ArgumentTypeError(
                f"{v:g}{u} is outside the allowed range {rng}{u}"
            ) from None
        return v

    parse.__name__ = "number"  # argparse's fallback message names the type
    return parse


def int_in(low: int, high: float = math.inf, *, unit: str = "") -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[low, high]`` (message with the range)."""
    hb = "inf)" if high == math.inf else f"{high:g}]"
    u = f" {unit}" if unit else ""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"{v}{u} is outside the allowed range [{low}, {hb}{u}")
        return v

    parse.__name__ = "integer"
    return parse


def int_list(low: int, high: float = math.inf, *, unit: str = "") -> Callable[[str], list[int]]:
    """An argparse ``type``: comma-separated integers, each in ``[low, high]``."""
    one = int_in(low, high, unit=unit)

    def parse(text: str) -> list[int]:
        out = [one(v.strip()) for v in text.split(",") if v.strip()]
        if not out:
            raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list")
        return out

    parse.__name__ = "list"
    return parse


def name_list(allowed: Sequence[str], *, what: str = "name") -> Callable[[str], list[str]]:
    """An argparse ``type``: comma-separated names, each one of ``allowed``."""

    def parse(text: str) -> list[str]:
        out = [v.strip() for v in text.split(",") if v.strip()]
        bad = [v for v in out if v not in allowed]
        if bad or not out:
            raise argparse.ArgumentTypeError(
                f"{', '.join(map(repr, bad)) or repr(text)}: not a known {what} "
                f"(allowed, comma-separated: {', '.join(allowed)})"
            )
        return out

    parse.__name__ = "list"
    return parse


def check_output_path(
    path: str | os.PathLike[str], option: str, *, make_parents: bool = False
) -> Path:
    """Check, before a run, that a file can be written at ``path``; the path.

    Parameters
    ----------
    path : str or PathLike
        The output file.
    option : str
        The option that named it (``"--json"``), for the message.
    make_parents : bool
        Whether the writer creates missing folders (the benchmarks' `write_json` does): then
        the nearest existing folder above must be writable; otherwise the file's folder must
        exist.

    Raises
    ------
    ConfigError
        Naming the option, the path and what is wrong.
    """
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{option}: {os.fspath(path)!r} is a folder, not a file")
    folder = p.absolute().parent
    if not make_parents and not folder.is_dir():
        raise ConfigError(
            f"{option}: cannot write {os.fspath(path)!r}: the folder {os.fspath(folder)!r} "
            "does not exist"
        )
    existing = folder
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ConfigError(
            f"{option}: cannot write {os.fspath(path)!r}: {os.fspath(existing)!r} is a file, "
            "not a folder"
        )
    if not os.access(existing, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ConfigError(f"{option}: cannot write {os.fspath(path)!r}: permission denied")
    return p


def check_plot_output(path: str | os.PathLike[str], option: str = "--plot") -> Path:
    """Check, before a run, that the plot can be drawn and written at ``path``; the path.

    matplotlib must be installed (the ``plot`` extra) and know the file's format (its
    extension: png, pdf, svg...; none: png).

    Raises
    ------
    GantryMpcError
        If matplotlib is missing (saying how to install it).
    ConfigError
        If the path cannot be written or the format is unknown.
    """
    p = check_output_path(path, option)
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError as exc:
        raise GantryMpcError(
            f"{option}: plotting needs matplotlib, which is not installed ({exc}); "
            "install it with: pip install 'gantry-mpc[plot]'"
        ) from None
    ext = p.suffix.removeprefix(".").lower()
    formats = FigureCanvasBase.get_supported_filetypes()
    if ext and ext not in formats:
        raise ConfigError(
            f"{option}: {os.fspath(path)!r}: unknown image format {ext!r} "
            f"(allowed: {', '.join(sorted(formats))})"
        )
    return p


def landing_failures(metrics: Any, duration_s: float) -> list[str]:
    """Why a landing failed (empty: it did not): no contact, early contact, dropped load."""
    out = []
    if not metrics.landed:
        out.append(f"not landed (no contact within {duration_s:g} s)")
    if metrics.early_contact:
        out.append("early contact (before the controller's landing phase)")
    if metrics.dropped_load:
        out.append("dropped load (rope slack with the container above the deck)")
    return out


def load_scenario_arg(name_or_path: str, option: str = "--scenario") -> Any:
    """`sim.scenario.load_scenario` for a command-line option, its errors naming it."""
    from sim.scenario import load_scenario

    try:
        return load_scenario(name_or_path)
    except ConfigError as exc:
        msg = str(exc)
        if msg.startswith("scenario: "):
            raise ConfigError(f"{option}: {msg.removeprefix('scenario: ')}") from None
        raise


def load_ship_arg(name_or_path: str, option: str = "--ship") -> Any:
    """`ship_model.load_ship` for a command-line option, its errors naming it."""
    from ship_model.ship import load_ship

    try:
        return load_ship(name_or_path)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(
            f"{option}: {msg.removeprefix('name_or_path: ')}"
            if msg.startswith("name_or_path:")
            else msg
        ) from None


def _stability(args: argparse.Namespace) -> int:
    ship = load_ship_arg(args.ship)
    mass_kg = args.container_t * 1000.0
    y_m = args.y_fraction * ship.breadth_m
    # ship_model's convention: a weight at +y (port) gives the moment -m*g*y and a negative heel.
    moment_n_m = -mass_kg * G_M_S2 * y_m
    heel_s = ship.static_heel_rad(moment_n_m)
    heel_d = ship.dynamic_heel_rad(moment_n_m)
    rows = [
        ("ship", ship.name),
        ("displacement", f"{ship.displacement_kg / 1000:.0f} t"),
        ("mean draft", f"{ship.draft_m:.3f} m"),
        ("KG (solid) / KG fluid", f"{ship.condition.kg_m:.3f} / {ship.condition.kg_fluid_m:.3f} m"),
        ("KM", f"{ship.km_m:.3f} m"),
        ("GM (fluid)", f"{ship.gm_m:.3f} m"),
        ("roll period, IMO eq. 3-4", f"{ship.roll_period_imo_s():.2f} s"),
        (
            "roll period, eq. 2 (f = c*B)",
            f"{ship.roll_period_s(ship.imo_gyration_radius_m):.2f} s",
        ),
        (
            "heeling moment",
            f"{moment_n_m / 1e6:.3f} MN*m ({args.container_t:g} t at y = {y_m:+.2f} m)",
        ),
        ("static heel", f"{math.degrees(heel_s):.3f} deg"),
        ("dynamic heel (sudden)", f"{math.degrees(heel_d):.3f} deg"),
        ("deck height change at y (static)", f"{y_m * math.sin(heel_s) * 1000:+.1f} mm"),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"Stability summary: {ship.name}")
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    return 0


def _fmt(v: float, spec: str, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:{spec}}{(' ' + unit) if unit else ''}"


def _simulate(args: argparse.Namespace) -> int:
    from sim.closed_loop import make_controller, run
    from sim.progress import progress

    # every output and optional import checked before the run, which may take a minute
    if args.json:
        check_output_path(args.json, "--json")
    if args.plot:
        check_plot_output(args.plot, "--plot")
    sc = load_scenario_arg(args.scenario)
    changes = {}
    if args.seed is not None or args.duration is not None or args.wall_clock_deadline:
        import dataclasses

        sim_cfg = sc.sim
        if args.seed is not None:
            sim_cfg = dataclasses.replace(sim_cfg, seed=args.seed)
        if args.duration is not None:
            sim_cfg = dataclasses.replace(sim_cfg, duration_s=args.duration)
        if args.wall_clock_deadline:
            sim_cfg = dataclasses.replace(sim_cfg, solver_deadline="wall_clock")
        changes["sim"] = sim_cfg
    if changes:
        sc = sc.replace(**changes)
    controller = make_controller(args.controller, sc)
    with progress(total=sc.sim.duration_s, desc=f"simulate {sc.name}", unit="s") as bar:
        result = run(
            sc,
            controller,
            controller_name=args.controller,
            progress=lambda t_s: bar.update(t_s - bar.n),
        )
    m = result.metrics
    st = m.step_time_us if m.step_time_us.n else m.step_time_all_us  # (a baseline never solves)
    rows = [
        ("scenario", f"{sc.name} ({sc.ship.name})"),
        ("controller", args.controller),
        ("landed", "yes" if m.landed else "NO"),
        ("touchdown relative velocity", _fmt(m.touchdown_rel_velocity_m_s, "+.3f", "m/s")),
        ("landing time", _fmt(m.landing_time_s, ".2f", "s")),
        ("time-optimal descent", _fmt(m.time_optimal_s, ".2f", "s")),
        ("landing time / optimal", _fmt(m.landing_time_ratio, ".2f")),
        ("min gap in approach", _fmt(m.min_gap_m, ".3f", "m")),
        ("early contact", "YES" if m.early_contact else "no"),
        ("load transfer before contact", _fmt(m.transfer_before_contact_s, ".2f", "s")),
        ("dropped load", "YES" if m.dropped_load else "no"),
        ("peak contact force", _fmt(m.peak_contact_force_n / 1e3, ".1f", "kN")),
        ("load transferred at", _fmt(m.transfer_time_s, ".2f", "s")),
        (
            "rope force after transfer, max",
            _fmt(m.rope_force_after_transfer_max_n / 1e3, ".1f", "kN"),
        ),
        ("transfer duration (touchdown to load on deck)", _fmt(m.transfer_duration_s, ".2f", "s")),
        ("released (twistlocks open, rope slack) at", _fmt(m.release_time_s, ".2f", "s")),
        ("cycle time (descent start to release)", _fmt(m.cycle_time_s, ".2f", "s")),
        (
            "rope force after release, max",
            _fmt(m.rope_force_after_release_max_n / 1e3, ".1f", "kN")
            + (
                f" ({m.rope_force_after_release_max_n / (sc.container.mass_kg * G_M_S2):.2f} of "
                f"the weight; above 10 % for {m.rope_retension_s:.1f} s)"
                if m.released
                else ""
            ),
        ),
        ("rope paid out after release", _fmt(m.payout_after_release_m, ".2f", "m")),
        (
            "residual roll",
            f"{_fmt(m.residual_roll_deg, '.3f', 'deg')} about "
            f"{m.static_heel_final_deg:+.3f} deg (window {m.residual_roll_window_s:.1f} s)",
        ),
        (
            "  caused by the transfer / free roll",
            f"{_fmt(m.caused_roll_deg, '.3f', 'deg')} / "
            f"{_fmt(m.free_roll_deg, '.3f', 'deg')} (twin without the transfer; caused / "
            f"heel change {_fmt(m.caused_roll_fraction, '.2f')} of "
            f"{_fmt(m.heel_change_deg, '.3f', 'deg')})",
        ),
        (
            f"step time median / p99 / max ({st.n} steps"
            + (" that solved)" if m.step_time_us.n else ")"),
            f"{_fmt(st.median, '.0f')} / {_fmt(st.p99, '.0f')} / {_fmt(st.max, '.0f')} us",
        ),
        ("command limit violations", f"{m.command_violations} (jerk: {m.jerk_violations})"),
        ("statuses", ", ".join(f"{k} {v}" for k, v in m.status_counts.items())),
        ("wall time", f"{result.wall_time_s:.2f} s"),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"Closed-loop landing: {sc.name} / {args.controller}")
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    if args.json:
        result.to_json(args.json, series=args.json_series, timing=not args.no_timing)
        print(f"  metrics written to {args.json}")
    if args.plot:
        from sim.plot import plot_result

        plot_result(result, args.plot)
        print(f"  plot written to {args.plot}")
    failures = landing_failures(m, sc.sim.duration_s)
    if failures:
        print(f"gantry-mpc: landing failed: {'; '.join(failures)}", file=sys.stderr)
        return EXIT_LANDING_FAILED
    return EXIT_OK


def _scenarios(args: argparse.Namespace) -> int:
    from sim.scenario import list_scenarios, load_scenario

    names = list_scenarios()
    if args.show is not None:
        if args.show not in names:
            raise ConfigError(
                f"--show: {args.show!r} is not a bundled scenario (bundled: {', '.join(names)})"
            )
        res = importlib.resources.files("sim.scenarios").joinpath(f"{args.show}.toml")
        sys.stdout.write(res.read_text(encoding="utf-8"))
        return EXIT_OK
    width = max(len(n) for n in names)
    for n in names:
        sc = load_scenario(n)
        print(f"{n:<{width}}  {sc.description}")
    return EXIT_OK


def add_stability_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``stability`` subcommand to ``subparsers`` (handler: ``args.func``)."""
    p = subparsers.add_parser(
        "stability",
        help="stability summary of a ship in its loading condition",
        description="The stability summary of a ship in her loading condition: displacement, "
        "draft, KG, KM, GM, the roll periods (IMO and the paper's eq. 2), and the static and "
        "dynamic heel under a container placed at a fraction of the breadth.",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    p.add_argument("--ship", default="b354", help="bundled ship name or ship TOML file")
    p.add_argument(
        "--container-t",
        type=ranged(_CONTAINER_T, "t"),
        default=36.0,
        metavar="T",
        help=f"container mass, t, in {_CONTAINER_T}",
    )
    p.add_argument(
        "--y-fraction",
        type=ranged(_Y_FRACTION),
        default=0.4,
        metavar="F",
        help=f"container's transverse position over the breadth B, + to port, in {_Y_FRACTION}",
    )
    p.set_defaults(func=_stability)
    return p


def add_simulate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand to ``subparsers`` (handler: ``args.func``)."""
    from sim.closed_loop import CONTROLLERS
    from sim.scenario import SimConfig

    p = subparsers.add_parser(
        "simulate",
        help="run one closed-loop landing and print its metrics",
        description="One closed-loop landing: the scenario's rolling ship, hoist drive, rope, "
        "contact and sensors, under a hoist controller. Prints the landing metrics; optionally "
        "writes them as JSON and plots the run. The outputs are checked before the run.",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    p.add_argument(
        "--scenario",
        default="paper",
        help="bundled scenario name (gantry-mpc scenarios) or scenario TOML file",
    )
    p.add_argument("--controller", default="mpc", choices=CONTROLLERS, help="hoist controller")
    p.add_argument("--json", metavar="OUT.json", help="write the metrics as JSON to this file")
    p.add_argument("--json-series", action="store_true", help="include the time series in the JSON")
    p.add_argument(
        "--no-timing",
        action="store_true",
        help="leave wall-clock figures out of the JSON (bit-identical for the same seed)",
    )
    p.add_argument(
        "--plot",
        metavar="OUT.png",
        help="plot the run to this image file (png, pdf, svg...; needs matplotlib)",
    )
    p.add_argument(
        "--seed",
        type=_seed,
        metavar="N",
        help="override the scenario's sim.seed, an integer >= 0",
    )
    rng = SimConfig._RANGES["duration_s"]
    p.add_argument(
        "--duration",
        type=ranged(rng, "s"),
        metavar="S",
        help=f"override the scenario's sim.duration_s, s, in {rng}",
    )
    p.add_argument(
        "--wall-clock-deadline",
        action="store_true",
        help="bound the MPC's QP solves by wall time, as on the crane (sim.solver_deadline = "
        "'wall_clock'); by default by their iteration budget, so that the run does not depend "
        "on the machine's load",
    )
    p.set_defaults(func=_simulate)
    return p


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer >= 0") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} is below 0 (allowed: an integer >= 0)")
    return v


def add_scenarios_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``scenarios`` subcommand to ``subparsers`` (handler: ``args.func``)."""
    p = subparsers.add_parser(
        "scenarios",
        help="list the bundled scenarios, or print one as a template",
        description="The bundled scenarios with their descriptions; with --show NAME, that "
        "scenario's TOML file, to copy as a template (its keys are documented in "
        "sim/scenario.py).",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    p.add_argument(
        "--show",
        metavar="NAME",
        help="print the bundled scenario NAME as TOML (e.g. gantry-mpc scenarios --show paper "
        "> my.toml)",
    )
    p.set_defaults(func=_scenarios)
    return p


def _operation(args: argparse.Namespace) -> int:
    from sim.bayplan import load_plan
    from sim.operation import plot_operation, run_operation
    from sim.progress import progress

    if args.json:
        check_output_path(args.json, "--json")
    if args.plot:
        check_plot_output(args.plot, "--plot")
    try:
        plan = load_plan(args.plan)
    except ConfigError as exc:
        msg = str(exc)
        if msg.startswith("plan: "):
            raise ConfigError(f"--plan: {msg.removeprefix('plan: ')}") from None
        raise
    if args.moves is not None:
        import dataclasses

        plan = dataclasses.replace(plan, moves=plan.moves[: args.moves])
    with progress(total=len(plan.moves), desc=f"operation {plan.name}", unit="move") as bar:
        result = run_operation(
            plan,
            controller=args.controller,
            seed=args.seed,
            coordinated=args.coordinated,
            isolated=args.isolated,
            progress=lambda done, _n: bar.update(done - bar.n),
        )
    s = result.summary()
    mode = (
        "coordinated"
        if args.coordinated
        else ("isolated (no other cranes' transfers)" if args.isolated else "uncoordinated")
    )
    print(f"Operation: {plan.name} / {args.controller}, {mode} ({len(plan.cranes)} cranes)")
    print(f"  {'moves':<34}{s['moves']} ({s['landings']} landings)")
    print(f"  {'operation time':<34}{s['operation_s'] / 60:.1f} min")
    print(f"  {'moves per hour, all cranes':<34}{s['moves_per_hour']:.1f}")
    for c, pc in s["per_crane"].items():
        print(f"  {'  ' + c:<34}{pc['moves_per_hour']:.1f} ({pc['moves']} moves)")
    ct, vt = s["cycle_time_s"], s["touchdown_abs_m_s"]
    print(f"  {'cycle time p50 / p95':<34}{_fmt(ct['p50'], '.1f')} / {_fmt(ct['p95'], '.1f')} s")
    print(
        f"  {'touchdown |v| p50 / p95 / max':<34}{_fmt(vt['p50'], '.3f')} / "
        f"{_fmt(vt['p95'], '.3f')} / {_fmt(vt['max'], '.3f')} m/s"
    )
    print(f"  {'largest |heel|':<34}{_fmt(s['max_abs_heel_deg'], '.3f', 'deg')}")
    print(f"  {'largest |static trim|':<34}{_fmt(s['max_abs_trim_deg'], '.3f', 'deg')}")
    print(f"  {'early contacts':<34}{s['early_contacts']}")
    _print_gm(result, table=args.gm_table)
    print(f"  {'alarms':<34}{len(s['alarms']) or 'none'}")
    for a in s["alarms"]:
        print(f"    {a}")
    print(f"  {'wall time':<34}{result.wall_time_s:.1f} s")
    if args.json:
        result.to_json(args.json)
        print(f"  written to {args.json}")
    if args.plot:
        plot_operation(result, args.plot)
        print(f"  plot written to {args.plot}")
    failed = [
        f"move[{r.index}]: " + "; ".join(landing_failures(_LandingFlags(r.landing), 0.0))
        for r in result.moves
        if r.landing is not None
        and (not r.landing["landed"] or r.landing["early_contact"] or r.landing["dropped_load"])
    ]
    if failed:
        print(f"gantry-mpc: landings failed: {', '.join(failed)}", file=sys.stderr)
        return EXIT_LANDING_FAILED
    return EXIT_OK


def _pct_text(d: Any) -> str:
    return f"{_fmt(100.0 * d['p95'], '.1f')} / {_fmt(100.0 * d['max'], '.1f')} %"


def _print_gm(result: Any, *, table: bool) -> None:
    """The GM identified against the plant's (`sim.operation.OperationResult`'s ``gm_error``),
    and with ``table`` every move's."""
    g = result.summary()["gm_error"]
    if g["n"] == 0 and g["landing_fits"]["n"] == 0:
        print(f"  {'GM identified':<34}none")
        return
    print(f"  {'GM |identified - true| / true':<34}p95 / max over {g['n']} moves")
    print(f"  {'  held by the crane':<34}{_pct_text(g)}")
    for c, d in g["per_crane"].items():
        print(f"  {'    ' + c:<34}{_pct_text(d)} (last {_fmt(100.0 * d['last'], '.1f')} %)")
    print(f"  {'  each landing fit':<34}{_pct_text(g['landing_fits'])} ({g['landing_fits']['n']})")
    fates = g.get("fits", {})
    if fates:
        text = ", ".join(f"{k} {v}" for k, v in fates.items())
        print(f"  {'  fits (merge_identified)':<34}{text}")
    if not table:
        return
    print(
        f"    {'move':>5} {'crane':<6} {'kind':<10} {'end s':>8} {'booked':>7} {'true':>7} "
        f"{'ident.':>7} {'error %':>8}"
    )
    for r in result.moves:
        gm = r.gm
        print(
            f"    {r.index:>5} {r.move.crane:<6} {r.move.kind:<10} {r.transfer.end_s:>8.1f} "
            f"{gm['booked_m']:>7.4f} {gm['true_m']:>7.4f} {_fmt(gm['identified_m'], '.4f'):>7} "
            f"{_fmt(100.0 * r.gm_error_fraction, '.2f'):>8}"
        )


class _LandingFlags:
    """A landing's flags as `landing_failures` reads them."""

    def __init__(self, landing: Any) -> None:
        self.landed = landing["landed"]
        self.early_contact = landing["early_contact"]
        self.dropped_load = landing["dropped_load"]


def add_operation_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``operation`` subcommand to ``subparsers`` (handler: ``args.func``)."""
    from sim.bayplan import list_plans
    from sim.closed_loop import CONTROLLERS

    p = subparsers.add_parser(
        "operation",
        help="work a bay plan with its cranes on one ship and print the summary",
        description="A bay plan (sim/bayplan.py) worked by its cranes on one ship: each load a "
        "closed-loop landing on the ship's condition at that moment, with the other cranes' "
        "transfers in its window, each discharge a timed lift; the condition updated after "
        "every move (sim/operation.py). Prints moves per hour per crane, the cycle time and "
        "touchdown percentiles, the largest heel and trim and the alarms; optionally writes "
        "JSON and a timeline plot. The outputs are checked before the run.",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    p.add_argument(
        "--plan",
        required=True,
        help=f"bundled plan name ({', '.join(list_plans())}) or bay-plan TOML file",
    )
    p.add_argument("--controller", default="mpc", choices=CONTROLLERS, help="hoist controller")
    p.add_argument("--json", metavar="OUT.json", help="write the summary and every move as JSON")
    p.add_argument(
        "--plot", metavar="OUT.png", help="plot the timeline (heel, trim, each crane's legs)"
    )
    p.add_argument(
        "--seed",
        type=_seed,
        metavar="N",
        help="base seed (landing k runs with N + k; default the plan's scenario's sim.seed)",
    )
    p.add_argument(
        "--moves",
        type=int_in(1),
        metavar="N",
        help="work only the plan's first N moves",
    )
    p.add_argument(
        "--coordinated",
        action="store_true",
        help="the cranes share one ship state: each landing's MPC is told the other cranes' "
        "transfers in its window (controller/ship_state.py) as known moments",
    )
    p.add_argument(
        "--isolated",
        action="store_true",
        help="each landing without the other cranes' transfers in its window (the bound of "
        "what coordination can buy); not with --coordinated",
    )
    p.add_argument(
        "--gm-table",
        action="store_true",
        help="print every move's GM: booked, the plant's, and what its crane identified",
    )
    p.set_defaults(func=_operation)
    return p


def _user_error_text(exc: BaseException) -> str:
    """The one line a user error prints."""
    if isinstance(exc, OSError) and exc.filename is not None:
        why = exc.strerror or errno.errorcode.get(exc.errno or 0, str(exc))
        return f"{exc.filename}: {why}"
    return str(exc)


def run_guarded(func: Callable[[], int | None], prog: str = "gantry-mpc") -> int:
    """Run ``func`` and return its exit code, user errors as one line on stderr.

    A `GantryMpcError` (bad file, value or option), an ``OSError`` (a file that cannot be read
    or written) or a ``KeyboardInterrupt`` prints ``prog: error: ...`` (or ``interrupted``)
    and gives `EXIT_USER_ERROR` (`EXIT_INTERRUPTED`); a ``SystemExit`` (argparse) passes.
    Any other exception is a bug and keeps its traceback. A result that is not an ``int``
    (``None``, a benchmark's payload) is 0.
    """
    try:
        rc = func()
    except (GantryMpcError, OSError) as exc:
        print(f"{prog}: error: {_user_error_text(exc)}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return rc if isinstance(rc, int) else EXIT_OK


def run_command(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (with ``-v``/``--verbose``) and run the subcommand's ``args.func``.

    Returns its exit code (`EXIT_CODES`); user errors are handled by `run_guarded`.
    """
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    return run_guarded(lambda: args.func(args))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sim.cli stability|simulate|scenarios|operation ...`` (as in ``gantry-mpc``)."""
    parser = argparse.ArgumentParser(
        prog="python -m sim.cli",
        description="The simulator's subcommands of gantry-mpc.",
        formatter_class=HelpFormatter,
        epilog=EXIT_CODES,
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_stability_parser(sub)
    add_simulate_parser(sub)
    add_scenarios_parser(sub)
    add_operation_parser(sub)
    return run_command(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
