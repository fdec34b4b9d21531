"""`controller.linalg_cache`: the kept results are scipy's, to the bit, and safe to change."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from controller import linalg_cache


@pytest.fixture(autouse=True)
def _empty_cache():
    linalg_cache.clear()
    yield
    linalg_cache.clear()


def _dare_problem(seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    a = 0.9 * np.eye(4) + 0.05 * rng.standard_normal((4, 4))
    b = rng.standard_normal((4, 1))
    return a, b, np.eye(4), np.array([[0.5]])


def test_a_kept_result_is_scipys_to_the_bit_and_a_copy() -> None:
    a, b, q, r = _dare_problem(0)
    first = linalg_cache.solve_discrete_are(a, b, q, r)
    assert np.array_equal(first, scipy.linalg.solve_discrete_are(a, b, q, r))
    first[0, 0] = np.nan  # the caller's copy: the kept one is untouched
    again = linalg_cache.solve_discrete_are(a.copy(), b.copy(), q.copy(), r.copy())
    assert np.array_equal(again, scipy.linalg.solve_discrete_are(a, b, q, r))
    assert linalg_cache.cache_info() == {"hits": 1, "misses": 1, "kept": 1}
    m = np.array([[0.0, 1.0], [-4.0, -0.2]]) * 0.05
    assert np.array_equal(linalg_cache.expm(m), scipy.linalg.expm(m))
    assert np.array_equal(linalg_cache.expm(m.copy()), scipy.linalg.expm(m))
    assert linalg_cache.cache_info() == {"hits": 2, "misses": 2, "kept": 2}


def test_inputs_that_differ_in_one_bit_or_in_the_cross_term_are_solved_again() -> None:
    a, b, q, r = _dare_problem(1)
    base = linalg_cache.solve_discrete_are(a, b, q, r)
    a2 = a.copy()
    a2[1, 2] = np.nextafter(a2[1, 2], np.inf)
    moved = linalg_cache.solve_discrete_are(a2, b, q, r)
    assert np.array_equal(moved, scipy.linalg.solve_discrete_are(a2, b, q, r))
    s = np.full((4, 1), 0.01)
    crossed = linalg_cache.solve_discrete_are(a, b, q, r, s=s)
    assert np.array_equal(crossed, scipy.linalg.solve_discrete_are(a, b, q, r, s=s))
    assert not np.array_equal(crossed, base)
    assert linalg_cache.cache_info()["misses"] == 3


def test_a_solve_that_raises_keeps_nothing_and_the_oldest_result_goes_first(monkeypatch) -> None:
    a, b, q, r = _dare_problem(2)
    bad = a.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError):
        linalg_cache.solve_discrete_are(bad, b, q, r)
    assert linalg_cache.cache_info()["kept"] == 0
    monkeypatch.setattr(linalg_cache, "MAX_ENTRIES", 2)
    ms = [np.diag([-1.0, -2.0]) * k for k in (0.1, 0.2, 0.3)]
    for m in ms:
        linalg_cache.expm(m)
    assert linalg_cache.cache_info()["kept"] == 2
    linalg_cache.expm(ms[0])  # dropped: solved again
    assert linalg_cache.cache_info()["misses"] == 4


def test_a_second_controller_of_the_same_model_solves_nothing_again() -> None:
    import dataclasses

    from controller.config import MPCConfig
    from controller.mpc import LandingController
    from sim.closed_loop import make_controller
    from sim.scenario import load_scenario

    ctl = make_controller("mpc", load_scenario("paper"))
    cfg = dataclasses.replace(
        MPCConfig(horizon_steps=20),
        solver=dataclasses.replace(MPCConfig().solver, prime_on_reset=False),
    )
    LandingController(cfg, ctl.model)
    before = linalg_cache.cache_info()
    LandingController(cfg, ctl.model)
    after = linalg_cache.cache_info()
    assert after["misses"] == before["misses"] and after["hits"] > before["hits"]
