"""Fuzzing of `LandingMPC.step()` (the controller the simulator builds for the paper scenario).

Hypothesis draws a *program*: a few segments, each a kind of trouble (a plausible landing, a
contact, time going backwards or jumping, non-finite / huge / negative / missing / None / wrong
type fields, no measurement at all) with its own rates and seed; the program is expanded into
exactly `STEPS_PER_EXAMPLE` measurements. The plausible readings come from a small kinematic
plant fed with the controller's own commands (so the phase machine is driven through touchdown
and load transfer), the corruptions are laid over them. Every step must:

* return a `Command` (no exception escapes);
* be finite, inside the speed limits, change by at most the acceleration limit per period and
  change that change by at most the jerk limit per period (from the third command on);
* say what happened: each bad field raises its `StepFlag` (``BAD_TIME``, ``BAD_GAP``...), a
  missing gap ``GAP_DROPOUT``, a time stamp that does not advance ``STALE_TIME``, and the status
  is at least as severe as the worst of them; a clean, advancing measurement is never reported
  bad or stale.

The controller is the one the simulator builds for the bundled paper scenario (5 s horizon),
once with the default backend, the active-set solver (`N_EXAMPLES_ACTIVE_SET` examples: 10,000
steps), with DAQP (`N_EXAMPLES_DAQP`), with OSQP (`N_EXAMPLES_OSQP`: fewer, OSQP spends its
whole iteration budget on absurd states), and with the default backend and the wave filter
(`N_EXAMPLES_WAVE`). Each test counts the steps it ran and asserts the count; together at least
`MIN_FUZZED_STEPS` + 7,500.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.interface import Command, Measurement, Phase, Status, StepFlag
from ship_model.constants import G_M_S2

pytest.importorskip("controller.mpc")

#: Steps per hypothesis example and numbers of examples: 100 x (100 + 25 + 25 + 25) = 17,500
#: steps.
STEPS_PER_EXAMPLE = 100
N_EXAMPLES_ACTIVE_SET = 100
N_EXAMPLES_DAQP = 25
N_EXAMPLES_OSQP = 25
N_EXAMPLES_WAVE = 25
MIN_FUZZED_STEPS = 10_000

_COUNT: dict = {"steps": 0, "examples": 0, "phases": set()}

KINDS = ("landing", "contact", "time", "fields", "garbage")
#: Most severe first (`controller.status.status_of`'s order).
SEVERITY = (
    Status.SOLVER_FAILED,
    Status.STALE_MEASUREMENT,
    Status.BAD_MEASUREMENT,
    Status.COMMAND_LIMITED,
    Status.GAP_DROPOUT,
    Status.OUTLIER_REJECTED,
    Status.SOLVER_INACCURATE,
    Status.CONSTRAINT_SLACK,
    Status.OK,
)
_FIELDS = tuple(f.name for f in dataclasses.fields(Measurement))
BAD_VALUES = (math.nan, math.inf, -math.inf, 1e300, -1e300, -5.0e3, None, "12.5", True, [1.0])


def _mpc(backend: str, wave_period_s: float = 0.0):
    from sim.closed_loop import make_controller
    from sim.scenario import load_scenario

    sc = load_scenario("paper")
    sc = sc.replace(controller={"backend": backend, "estimator": {"wave_period_s": wave_period_s}})
    ctl = make_controller("mpc", sc)
    assert ctl.config.backend == backend and ctl.config.horizon_s == pytest.approx(5.0)
    assert ctl.config.estimator.wave_period_s == wave_period_s
    return ctl, sc


@dataclass
class _Toy:
    """Plausible readings: the container follows the commands, the deck rolls slowly."""

    t: float
    z: float
    weight: float
    deck0: float = 4.7
    amp: float = 0.15
    period: float = 16.0

    def deck(self, t: float) -> tuple[float, float]:
        w = 2 * math.pi / self.period
        return self.deck0 + self.amp * math.sin(w * t), self.amp * w * math.cos(w * t)

    def advance(self, u: float, dt: float) -> None:
        self.t += dt
        self.z += u * dt
        zd, _ = self.deck(self.t)
        self.z = max(self.z, zd - 0.002)  # resting on the deck

    def reading(self, u: float, rng: np.random.Generator) -> Measurement:
        zd, _ = self.deck(self.t)
        gap = self.z - zd
        on_deck = max(0.0, min(1.0, -gap / 0.002)) if gap < 0.0 else 0.0
        return Measurement(
            time_s=self.t,
            gap_m=gap + rng.normal(0.0, 0.005),
            hoist_position_m=self.z + rng.normal(0.0, 0.001),
            hoist_speed_m_s=u + rng.normal(0.0, 0.005),
            rope_force_n=self.weight * (1.0 - on_deck) + rng.normal(0.0, 2000.0),
            heel_rad=math.nan,
        )


segment = st.tuples(
    st.sampled_from(KINDS),
    st.integers(5, 60),  # length (steps)
    st.floats(0.0, 1.0),  # intensity
    st.integers(0, 2**31 - 1),  # seed
)


def _program(segments: list[tuple], n: int) -> list[tuple[str, float, int]]:
    """Expand the segments (cycled) into ``n`` per-step (kind, intensity, seed) entries."""
    out: list[tuple[str, float, int]] = []
    i = 0
    while len(out) < n:
        kind, length, p, seed = segments[i % len(segments)]
        out.extend((kind, p, seed + j) for j in range(length))
        i += 1
    return out[:n]


def _corrupt(
    m: Measurement, kind: str, p: float, rng: np.random.Generator, last_t: float | None
) -> object:
    """Lay a kind of trouble over a plausible measurement."""
    if kind == "time":
        choice = rng.integers(0, 6)
        t = m.time_s
        if choice == 0 and last_t is not None:
            t = last_t - rng.uniform(0.0, 10.0)  # backwards
        elif choice == 1 and last_t is not None:
            t = last_t  # repeated
        elif choice == 2:
            t = m.time_s + rng.uniform(0.5, 100.0)  # a jump ahead
        elif choice == 3:
            t = BAD_VALUES[rng.integers(0, len(BAD_VALUES))]
        return Measurement(t, m.gap_m, m.hoist_position_m, m.hoist_speed_m_s, m.rope_force_n)
    if kind in ("fields", "garbage"):
        vals = {f.name: getattr(m, f.name) for f in dataclasses.fields(Measurement)}
        for key in vals:
            if key == "time_s" and kind == "fields":
                continue
            if rng.uniform() < p:
                if kind == "garbage" and rng.uniform() < 0.5:
                    vals[key] = float(rng.uniform(-1e6, 1e6)) * 10.0 ** rng.integers(-3, 4)
                else:
                    vals[key] = BAD_VALUES[rng.integers(0, len(BAD_VALUES))]
        if kind == "garbage" and rng.uniform() < 0.1 * p:
            return [None, 3.0, "measurement", SimpleNamespace(time_s=m.time_s)][rng.integers(0, 4)]
        return Measurement(**vals)
    return m


def _num(v: object) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
        return None
    return float(v)


def _expected_flags(
    m: object, cfg, last_t: float | None, weight_n: float
) -> tuple[StepFlag, bool, bool]:
    """The flags a measurement must raise, whether its time stamp is accepted, and whether it is
    unambiguous (a rope force above ``max_rope_force_factor`` times the weight may or may not be
    plausible: the limit scales with the hanging force the controller has measured; a time
    stamp far ahead may count as a jump or as implausible)."""
    lim = cfg.measurement
    exp = StepFlag.NONE
    get = (lambda k: getattr(m, k, None)) if m is not None else (lambda k: None)
    t = _num(get("time_s"))
    time_ok = t is not None and math.isfinite(t)
    if not time_ok:
        exp |= StepFlag.BAD_TIME
    elif last_t is not None and not t > last_t:
        exp |= StepFlag.STALE_TIME
        time_ok = False
    clear = True
    if time_ok and (abs(t) > 1e9 or (last_t is not None and t - last_t > lim.stale_timeout_s)):
        clear = False  # a jump far ahead: a re-initialisation or an implausible time stamp
    g = _num(get("gap_m"))
    if m is not None and getattr(m, "gap_m", 0.0) is None:
        exp |= StepFlag.GAP_DROPOUT  # None is a dropout (controller.interface.Measurement)
    elif (
        g is None or math.isinf(g) or (math.isfinite(g) and not lim.gap_min_m <= g <= lim.gap_max_m)
    ):
        exp |= StepFlag.BAD_GAP
    elif math.isnan(g):
        exp |= StepFlag.GAP_DROPOUT
    z = _num(get("hoist_position_m"))
    if (
        z is None
        or not math.isfinite(z)
        or not (lim.hoist_position_min_m <= z <= lim.hoist_position_max_m)
    ):
        exp |= StepFlag.BAD_POSITION
    v = _num(get("hoist_speed_m_s"))
    if v is None or not math.isfinite(v) or abs(v) > lim.max_abs_hoist_speed_m_s:
        exp |= StepFlag.BAD_SPEED
    f = _num(get("rope_force_n"))
    if f is None or math.isinf(f) or (math.isfinite(f) and not lim.min_rope_force_n <= f <= 1e20):
        exp |= StepFlag.BAD_ROPE_FORCE
    elif math.isfinite(f) and f > lim.max_rope_force_factor * weight_n:
        clear = False
    h = _num(get("heel_rad"))
    if h is None or math.isinf(h) or (math.isfinite(h) and abs(h) > lim.max_abs_heel_rad):
        exp |= StepFlag.BAD_HEEL
    rate_lim = getattr(lim, "max_abs_heel_rate_rad_s", None)
    # (an object without the attribute: the gyro is not fitted, like nan)
    if rate_lim is not None and m is not None and hasattr(m, "heel_rate_rad_s"):
        hr = _num(get("heel_rate_rad_s"))
        if hr is None or math.isinf(hr) or (math.isfinite(hr) and abs(hr) > rate_lim):
            exp |= StepFlag.BAD_HEEL_RATE
    if m is not None and not (get("scan_y_m") is None and get("scan_z_m") is None):
        if not _usable_scan(get("scan_y_m"), get("scan_z_m"), _num(get("scan_time_s")), t):
            exp |= StepFlag.BAD_SCAN
    return exp, time_ok, clear


def _usable_scan(y: object, z: object, ts: float | None, t: float | None) -> bool:
    """A deck scan the check takes (controller/measurement.py's docstring): two sequences of
    real numbers of one length in [1, 1000], its time stamp within 1 s before the sample's."""

    def points(v: object) -> int | None:
        if not isinstance(v, list | tuple | np.ndarray) or isinstance(v, str):
            return None
        if not all(_num(x) is not None for x in v):
            return None
        return len(v)

    n = points(y)
    return (
        n is not None
        and n == points(z)
        and 1 <= n <= 1000
        and ts is not None
        and t is not None
        and math.isfinite(ts)
        and t - 1.0 <= ts <= t + 1e-6
    )


def _severity(s: Status) -> int:
    return SEVERITY.index(s)


_BAD = (
    StepFlag.BAD_TIME
    | StepFlag.BAD_GAP
    | StepFlag.BAD_POSITION
    | StepFlag.BAD_SPEED
    | StepFlag.BAD_ROPE_FORCE
    | StepFlag.BAD_HEEL
    | getattr(StepFlag, "BAD_HEEL_RATE", 0)
    | StepFlag.BAD_SCAN
)


def _run_program(ctl, sc, segments: list[tuple]) -> None:
    cfg = ctl.config
    v_lo, v_hi = -cfg.hoist.max_lowering_speed_m_s, cfg.hoist.max_hoisting_speed_m_s
    dv = cfg.hoist.max_acceleration_m_s2 * cfg.dt_s
    ddv = cfg.hoist.max_jerk_m_s3 * cfg.dt_s**2
    weight = sc.container.mass_kg * G_M_S2
    ctl.reset()
    prog = _program(segments, STEPS_PER_EXAMPLE)
    toy = _Toy(t=float(segments[0][3] % 1000), z=4.7 + float(segments[0][2]) * 15.0, weight=weight)
    u_prev, du_prev = 0.0, 0.0
    last_t: float | None = None
    for i, (kind, p, seed) in enumerate(prog):
        rng = np.random.default_rng(seed)
        if kind == "contact":
            toy.z = min(toy.z, toy.deck(toy.t)[0] + 0.03 * p)
        clean = toy.reading(u_prev, rng)
        m = _corrupt(clean, kind, p, rng, last_t)
        exp, time_ok, clear = _expected_flags(m, cfg, last_t, weight)
        cmd = ctl.step(m)  # must not raise
        _COUNT["steps"] += 1
        assert isinstance(cmd, Command)
        r = cmd.hoist_speed_ref_m_s
        assert isinstance(r, float) and math.isfinite(r), (i, m, cmd)
        assert v_lo <= r <= v_hi, (i, m, cmd)
        du = r - u_prev
        assert abs(du) <= dv * (1 + 1e-9) + 1e-15, (i, m, cmd)
        if i >= 2:
            assert abs(du - du_prev) <= ddv * (1 + 1e-6) + 1e-12, (i, m, cmd, du, du_prev)
        assert isinstance(cmd.status, Status) and isinstance(cmd.phase, Phase)
        assert math.isfinite(cmd.solve_time_s) and math.isfinite(cmd.step_time_s)
        flags = StepFlag(cmd.flags)
        t_num = _num(getattr(m, "time_s", None)) if m is not None else None
        time_flags = StepFlag.STALE_TIME | StepFlag.BAD_TIME
        if exp & time_flags and t_num is not None and abs(t_num) > 1e9:
            # an absurd time stamp behind the last one: stale or implausible, either says it
            assert flags & time_flags, (i, m, exp, flags)
            exp = (exp & ~time_flags) | StepFlag.BAD_TIME if flags & StepFlag.BAD_TIME else exp
        assert exp & flags == exp, (i, m, exp, flags)
        if exp & StepFlag.STALE_TIME:
            worst = Status.STALE_MEASUREMENT
        elif exp & _BAD:
            worst = Status.BAD_MEASUREMENT
        elif exp & StepFlag.GAP_DROPOUT:
            worst = Status.GAP_DROPOUT
        else:
            worst = Status.OK
        assert _severity(cmd.status) <= _severity(worst), (i, m, cmd.status, worst)
        if (
            clear
            and worst in (Status.OK, Status.GAP_DROPOUT)
            and not flags & StepFlag.NOT_INITIALIZED
        ):
            assert cmd.status not in (Status.BAD_MEASUREMENT, Status.STALE_MEASUREMENT), (
                i,
                m,
                cmd.status,
                flags,
            )
        if time_ok and not flags & (StepFlag.BAD_TIME | StepFlag.STALE_TIME):
            last_t = _num(getattr(m, "time_s", None))  # the controller took this time stamp
        _COUNT["phases"].add(cmd.phase)
        du_prev, u_prev = du, r
        toy.advance(r, cfg.dt_s)


def _fuzzer(n_examples: int):
    @settings(
        max_examples=n_examples,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(segments=st.lists(segment, min_size=1, max_size=6))
    def fuzz(ctl_sc, segments) -> None:
        _COUNT["examples"] += 1
        _run_program(*ctl_sc, segments)

    return fuzz


@pytest.mark.parametrize(
    ("backend", "wave_period_s", "n_examples", "min_steps"),
    [
        ("active_set", 0.0, N_EXAMPLES_ACTIVE_SET, MIN_FUZZED_STEPS),
        ("daqp", 0.0, N_EXAMPLES_DAQP, 2_500),
        ("osqp", 0.0, N_EXAMPLES_OSQP, 2_500),
        ("active_set", 10.0, N_EXAMPLES_WAVE, 2_500),  # the wave filter (estimator.wave_period_s)
    ],
)
def test_fuzz_step(backend, wave_period_s, n_examples, min_steps) -> None:
    _COUNT.update(steps=0, examples=0, phases=set())
    _fuzzer(n_examples)(_mpc(backend, wave_period_s))
    assert _COUNT["examples"] >= n_examples
    assert _COUNT["steps"] >= min_steps, _COUNT
    assert _COUNT["steps"] == _COUNT["examples"] * STEPS_PER_EXAMPLE
    # the fuzzing reached beyond the approach (the phase machine was exercised)
    assert {Phase.APPROACH, Phase.TOUCHDOWN} <= _COUNT["phases"], _COUNT["phases"]
