"""After release the hook pays out a bounded slack, even with a noisy load cell on a light box."""

from __future__ import annotations

import dataclasses

from sim.closed_loop import make_controller, run
from sim.scenario import load_scenario


def test_light_container_release_pays_out_bounded_slack() -> None:
    # The 4 t box weighs ~39 kN against a 2 kN load-cell noise: noise must not read as the rope
    # taking load again (each noise peak would grow the slack by release_slack_margin_m and
    # lower the hook by metres).
    sc = load_scenario("light_container")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration_s=60.0))
    res = run(sc, make_controller("mpc", sc), controller_name="mpc")
    m = res.metrics
    assert m.released
    assert not m.early_contact and not m.dropped_load
    ctrl_max_extra_m = 1.0  # LandingParams.release_extra_slack_max_m default
    assert 0.0 < m.payout_after_release_m < ctrl_max_extra_m + 0.5
