"""The deck scan's rigid-body fit along closed-loop landings: its heel, heave and deck errors,
against the laser-only observer's deck error, and its time per scan.

``python -m benchmarks.deck_scan [--scenarios paper,swell] [--reference-scans 10]
[--out deck_scan.json]``

Each scenario is landed by the MPC (the controller reads no scan: its behaviour is today's),
stopped 1 s after the first contact. The scenario's deck scanner (`sim.deck_scanner`, default
``[deck_scanner]``: 7 mm range noise, dropouts, spurious returns, the container occluding) then
scans the recorded plant at its own rate, and `controller.deck_scan` fits every scan:

* the profile is learnt from the first ``--reference-scans`` scans, the first one's pose given
  as the plant's (what the scan measures is the motion relative to its reference; the absolute
  reference pose is the filter's to supply), each later scan fitted from the previous fit;
* errors are against the plant at each scan's acquisition time (the fit's own error; the
  latency is the filter's to bridge): heel, heave, and the deck height at the landing point
  ``z_wl - s + (z_p - T)*cos(phi) + y*sin(phi)`` from them;
* the laser-only observer's deck error: the MPC's own estimate (container height minus gap) at
  each tick against the plant's deck, over the approach;
* the time of `fit_scan` per scan, BLAS/OpenMP capped at 2 threads.

Median and p95 of the absolute errors, median and p99 of the time; the JSON holds
`benchmarks.common.run_metadata` and every figure.
"""

from __future__ import annotations

from benchmarks.common import cap_threads

_CAPS = cap_threads(2, 2)

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from benchmarks.common import run_metadata, scenarios_provenance, write_json  # noqa: E402

SCHEMA_VERSION = 1


class _Probe:
    """The MPC with its observer's deck estimate recorded after every step."""

    def __init__(self, mpc: Any) -> None:
        self._mpc = mpc
        self.deck_m: list[float] = []
        self.phase: list[int] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._mpc, name)

    def reset(self) -> None:
        self._mpc.reset()
        self.deck_m.clear()
        self.phase.clear()

    def step(self, measurement: Any) -> Any:
        cmd = self._mpc.step(measurement)
        obs = self._mpc.observer
        self.deck_m.append(obs.container_height_m() - obs.gap_m() if obs.initialized else math.nan)
        self.phase.append(int(cmd.phase))
        return cmd


def _stats(err: np.ndarray) -> dict[str, float]:
    a = np.abs(err[np.isfinite(err)])
    if a.size == 0:
        return {"median": math.nan, "p95": math.nan, "max": math.nan, "n": 0}
    return {
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
        "n": int(a.size),
    }


def run_scenario(name: str, reference_scans: int) -> dict[str, Any]:
    """Land ``name``, scan the recorded plant, fit every scan; the figures."""
    from controller.deck_scan import DeckScanFitConfig, ScanQuality, fit_scan, learn_profile
    from controller.interface import Phase
    from sim.closed_loop import make_controller, run
    from sim.deck_scanner import deck_scanner
    from sim.scenario import load_scenario

    sc = load_scenario(name)
    probe = _Probe(make_controller("mpc", sc))
    res = run(sc, probe, controller_name="mpc", stop_after_contact_s=1.0)  # type: ignore[arg-type]
    series = res.series
    contact = float(res.metrics.landing_time_s)
    scanner = deck_scanner(sc)
    cfg = DeckScanFitConfig(range_noise_std_m=max(sc.deck_scanner.range_noise_std_m, 1e-4))
    dt = res.dt_s
    n_last = int(math.floor((len(series["t_s"]) - 1) * dt * sc.deck_scanner.rate_hz))

    def truth(n: int) -> tuple[float, float, float, float]:
        j = min(int(round(n / sc.deck_scanner.rate_hz / dt)), len(series["t_s"]) - 1)
        return (
            float(series["heel_rad"][j]),
            float(series["heave_m"][j]),
            float(series["container_z_m"][j]),
            float(series["deck_z_m"][j]),
        )

    scans = []
    for n in range(n_last + 1):
        heel, heave, zc, _ = truth(n)
        scans.append(scanner.scan_sample(n, heel, heave, zc))
    h0, s0, _, _ = truth(0)
    k = max(1, reference_scans)
    profile = learn_profile(
        [(s.y_m, s.z_m) for s in scans[:k]],
        config=cfg,
        pivot_y_m=0.0,
        pivot_z_m=sc.sim.water_level_m,
        heel_rad=h0,
        heave_m=s0,
    )
    ct = sc.container
    zrel = ct.surface_height_m - sc.ship.draft_m
    theta = (h0, s0)
    e_heel, e_heave, e_deck, fit_s, quality, sd_heel, sd_heave = [], [], [], [], [], [], []
    t_scan = []
    for n in range(k, len(scans)):
        s = scans[n]
        t0 = time.perf_counter()
        fit = fit_scan(profile, s.y_m, s.z_m, config=cfg, time_s=s.time_s, initial=theta)
        fit_s.append(time.perf_counter() - t0)
        quality.append(int(fit.quality))
        if fit.quality >= ScanQuality.POOR_FIT:
            continue
        theta = (fit.heel_rad, fit.heave_m)
        heel, heave, _, deck = truth(n)
        deck_fit = (
            sc.sim.water_level_m
            - fit.heave_m
            + zrel * math.cos(fit.heel_rad)
            + ct.y_m * math.sin(fit.heel_rad)
        )
        e_heel.append(fit.heel_rad - heel)
        e_heave.append(fit.heave_m - heave)
        e_deck.append(deck_fit - deck)
        sd_heel.append(math.sqrt(fit.covariance[0, 0]))
        sd_heave.append(math.sqrt(fit.covariance[1, 1]))
        t_scan.append(s.time_s)
    before = np.array(t_scan) < contact
    ticks = res.ticks
    obs_deck = np.array(probe.deck_m)
    true_deck = series["deck_z_m"][ticks["step"]]
    approach = (np.array(probe.phase) == int(Phase.APPROACH)) & (ticks["t_s"] > 1.0)
    fit_us = 1e6 * np.array(fit_s)
    return {
        "scenario": name,
        "landing_time_s": contact,
        "touchdown_rel_velocity_m_s": float(res.metrics.touchdown_rel_velocity_m_s),
        "n_scans": len(scans) - k,
        "n_rays": sc.deck_scanner.n_rays,
        "rate_hz": sc.deck_scanner.rate_hz,
        "range_noise_std_m": sc.deck_scanner.range_noise_std_m,
        "profile_bins": int(profile.y_m.size),
        "quality_counts": {q.name: quality.count(int(q)) for q in ScanQuality},
        "heel_error_deg": _stats(np.degrees(np.array(e_heel))),
        "heave_error_m": _stats(np.array(e_heave)),
        "deck_error_m": _stats(np.array(e_deck)),
        "deck_error_before_contact_m": _stats(np.array(e_deck)[before]),
        "predicted_sd_heel_deg_median": float(np.degrees(np.median(sd_heel))),
        "predicted_sd_heave_m_median": float(np.median(sd_heave)),
        "observer_deck_error_approach_m": _stats((obs_deck - true_deck)[approach]),
        "fit_time_us": {
            "median": float(np.median(fit_us)),
            "p99": float(np.percentile(fit_us, 99)),
            "max": float(fit_us.max()),
        },
    }


def table(results: list[dict[str, Any]]) -> str:
    head = (
        "| scenario | scans | heel err med / p95 (deg) | heave err med / p95 (mm) | "
        "deck err med / p95 (mm) | laser-only observer deck err med / p95 (mm) | "
        "fit time med / p99 (us) |"
    )
    rows = [head, "|" + "---|" * 7]
    for r in results:
        h, s, d, o, t = (
            r["heel_error_deg"],
            r["heave_error_m"],
            r["deck_error_m"],
            r["observer_deck_error_approach_m"],
            r["fit_time_us"],
        )
        rows.append(
            f"| {r['scenario']} | {r['n_scans']} | {h['median']:.4f} / {h['p95']:.4f} | "
            f"{1e3 * s['median']:.2f} / {1e3 * s['p95']:.2f} | "
            f"{1e3 * d['median']:.2f} / {1e3 * d['p95']:.2f} | "
            f"{1e3 * o['median']:.2f} / {1e3 * o['p95']:.2f} | "
            f"{t['median']:.0f} / {t['p99']:.0f} |"
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="paper,swell")
    parser.add_argument("--reference-scans", type=int, default=10)
    parser.add_argument("--out", default="deck_scan.json")
    args = parser.parse_args(argv)
    names = [s for s in args.scenarios.split(",") if s]
    meta = run_metadata(**scenarios_provenance(names, args))
    results = [run_scenario(s, args.reference_scans) for s in names]
    write_json(
        args.out,
        {
            "benchmark": "deck_scan",
            "schema_version": SCHEMA_VERSION,
            **meta,
            "thread_caps": _CAPS,
            "reference_scans": args.reference_scans,
            "results": results,
        },
    )
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
