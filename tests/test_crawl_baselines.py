"""The crawl task's open-loop baselines (warpworm.crawl_baselines, scripts/crawl_baselines.py): the
travelling wave's timing in closed form, the one batched distance measurement every baseline uses,
the tuner, the direct search and the random policy on tiny episodes, and bad input. CPU only."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from warpworm import crawl_baselines as cb
from warpworm.crawl import build_crawling_worm, crawl_config
from warpworm.worm import build_lattice_worm

TINY_HOLD = 0.02  # s: 100 substeps of dt = 2e-4 s
LEVELS = 7


@pytest.fixture(scope="module")
def layout():
    """The crawler's muscles (levels, ring layout) without settling it: for the pattern tests."""
    return build_lattice_worm(crawl_config(), num_worlds=1)


@pytest.fixture(scope="module")
def worm2():
    """Two crawling worms from the settled pose (settled once per process)."""
    worm = build_crawling_worm(num_worlds=2)
    return worm, cb.crawl_solver(worm)


# ----------------------------------------------------------------------------- patterns
def test_head_to_tail_wave_in_closed_form():
    # period 4 holds, wavelength 4 levels, duty 1/2: phase / 2 pi = (k + 1/2) / 4 - (6 - l) / 4, so
    # ring l is on at action k exactly where (k + l) mod 4 is 2 or 3
    on = cb.ring_wave(LEVELS, 8, 0.1, 0.4, 4.0, 0.5, "head_to_tail")
    k, l = np.meshgrid(np.arange(8), np.arange(LEVELS), indexing="ij")
    np.testing.assert_array_equal(on, np.isin((k + l) % 4, (2, 3)))
    # the wave travels from the head (level 6) to the tail one level per action: ring l does at
    # action k what ring l + 1 did at action k - 1
    np.testing.assert_array_equal(on[1:, :-1], on[:-1, 1:])
    assert on[0, 6] and not on[0, 5] and on[1, 5] and not on[1, 4]


def test_tail_to_head_wave_in_closed_form():
    on = cb.ring_wave(LEVELS, 8, 0.1, 0.4, 4.0, 0.5, "tail_to_head")
    k, l = np.meshgrid(np.arange(8), np.arange(LEVELS), indexing="ij")
    np.testing.assert_array_equal(on, np.isin((k - l) % 4, (0, 1)))
    np.testing.assert_array_equal(on[1:, 1:], on[:-1, :-1])  # from the tail up, one level per action


def test_standing_waves_and_their_edges(layout):
    # every ring in phase; period 4 holds, duty 1/4: on at the first action of each period
    on = cb.ring_wave(LEVELS, 8, 0.1, 0.4, math.inf, 0.25)
    np.testing.assert_array_equal(on, np.repeat((np.arange(8) % 4 == 0)[:, None], LEVELS, axis=1))
    # period 3 holds: action 1's middle is exactly half a period, the open end of the duty interval
    on = cb.ring_wave(LEVELS, 6, 0.1, 0.3, math.inf, 0.5)
    np.testing.assert_array_equal(on[:, 0], [True, False, False, True, False, False])
    # period 2 holds is the all-on/all-off alternation
    p = cb.peristalsis_pattern(layout, 6, 0.1, 0.2, math.inf)
    np.testing.assert_array_equal(p, cb.alternation_pattern(layout, 6, True))
    np.testing.assert_array_equal(1.0 - p, cb.alternation_pattern(layout, 6, False))


def test_peristalsis_pattern_contracts_whole_rings(layout):
    K = 10
    p = cb.peristalsis_pattern(layout, K, 0.1, 0.5, 3.0, 0.4, "head_to_tail")
    assert p.shape == (K, layout.muscle_count) == (10, 42)
    assert set(np.unique(p)) <= {0.0, 1.0}
    on = cb.ring_wave(LEVELS, K, 0.1, 0.5, 3.0, 0.4, "head_to_tail")
    levels = np.array([m.level for m in layout.muscles])
    assert np.bincount(levels).tolist() == [6] * LEVELS
    np.testing.assert_array_equal(p, on[:, levels].astype(float))
    # a period of 5 holds and duty 0.4: every ring is on for 2 of every 5 actions
    assert np.all(on.sum(axis=0) == 4)


def test_grid_size():
    grid = cb.peristalsis_grid(10, 0.1)
    assert len(grid) == len(cb.DEFAULT_PERIOD_HOLDS) * (2 * len(cb.DEFAULT_WAVELENGTHS) + 1) == 153
    assert [c["period_holds"] for c in grid][:: 2 * len(cb.DEFAULT_WAVELENGTHS) + 1] == list(range(2, 11))
    assert sum(c["direction"] == "standing" for c in grid) == 9
    assert grid[0]["period_s"] == pytest.approx(0.2)


def test_episode_return():
    # the task's reward per action, displacement / 1e-4 m - 0.1 x mean activation, over K actions
    assert cb.episode_return(1e-3, 0.5, 10) == pytest.approx(10.0 - 0.5)


# ----------------------------------------------------------------------------- simulation
def test_rest_stays_and_alternation_and_peristalsis_crawl():
    """Full default episodes (10 actions of 0.1 s): A = 0 moves < 0.1 mm, the all-on/all-off
    alternation and a head-to-tail wave move forward; the same pattern in two worlds of a batch
    gives the same distance."""
    K, hold = cb.DEFAULT_ACTIONS, cb.DEFAULT_EPISODE_DURATION / cb.DEFAULT_ACTIONS
    worm = build_crawling_worm(num_worlds=4)
    alt = cb.alternation_pattern(worm, K)
    wave = cb.peristalsis_pattern(worm, K, hold, 4 * hold, 14.0, 0.5, "head_to_tail")
    r = cb.open_loop_distance(worm, cb.crawl_solver(worm), np.stack([np.zeros_like(alt), alt, wave, alt]), hold)
    assert set(r) == {"distance", "lateral", "finite", "mean_activation"}
    assert r["finite"].all()
    assert abs(r["distance"][0]) < 1e-4 and abs(r["lateral"][0]) < 1e-4
    assert r["distance"][1] > 1e-4 and r["distance"][2] > 1e-4
    assert r["distance"][3] == r["distance"][1]
    np.testing.assert_allclose(r["mean_activation"], [0.0, 0.5, wave.mean(), 0.5])


def test_tuner_picks_the_farthest_of_its_grid():
    res = cb.tune_peristalsis(2, TINY_HOLD, period_holds=(2, 3), wavelengths=(3.0, 14.0), progress=False)
    assert len(res.candidates) == 2 * (2 * 2 + 1) == len(res.distance) == len(res.patterns)
    assert res.patterns.shape == (10, 2, 42)
    assert res.finite.all()
    assert res.best == int(np.argmax(res.distance))
    assert res.best_distance == np.max(res.distance)
    np.testing.assert_array_equal(res.best_pattern, res.patterns[res.best])
    json.dumps(res.as_dict(), allow_nan=False)


def test_search_is_never_worse_than_its_start():
    K = 2
    start = cb.peristalsis_pattern(build_lattice_worm(crawl_config()), K, TINY_HOLD, 2 * TINY_HOLD, 3.0)
    res = cb.direct_search(K, TINY_HOLD, generations=3, population=6, initial=start, seed=3, progress=False)
    assert res.evaluations == 18 and len(res.history) == 3
    np.testing.assert_array_equal(res.patterns[0][0], start)
    assert res.origins[:3] == ["initial", "alternation", "alternation"]
    assert math.isfinite(res.start_distance) and res.start_distance == res.distances[0][0]
    assert res.best_distance >= res.start_distance
    assert np.all(np.diff(res.history) >= 0) and res.history[-1] == res.best_distance
    assert res.best_distance == max(np.nanmax(d) for d in res.distances)
    assert all(0.0 <= p.min() and p.max() <= 1.0 for p in res.patterns)
    # the best pattern alone, in a model of one world, moves the same distance
    again = cb.run_patterns(res.best_pattern[None], TINY_HOLD)
    assert again["distance"][0] == pytest.approx(res.best_distance, rel=1e-6)
    json.dumps(res.as_dict(), allow_nan=False)


def test_random_policy():
    r = cb.random_policy(2, TINY_HOLD, episodes=3, seed=5, progress=False)
    np.testing.assert_array_equal(r["patterns"], np.random.default_rng(5).uniform(0.0, 1.0, (3, 2, 42)))
    assert r["finite"].all() and r["distance"].shape == (3,)
    assert r["mean"] == pytest.approx(np.mean(r["distance"]))
    assert r["sd"] == pytest.approx(np.std(r["distance"], ddof=1))


def test_script_quick(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "crawl_baselines_script", Path(__file__).resolve().parents[1] / "scripts" / "crawl_baselines.py"
    )
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out, fig = tmp_path / "b.json", tmp_path / "b.png"
    assert script.main(["--quick", "--no-progress", "--json", str(out), "--figure", str(fig)]) == 0
    data = json.loads(out.read_text())
    assert fig.stat().st_size > 0
    assert [r["name"].split(" (")[0] for r in data["table"]] == [
        "rest",
        "all-on/all-off alternation",
        "tuned peristalsis",
        "direct search",
        "random policy",
    ]
    assert data["direct_search"]["best_distance_m"] >= data["direct_search"]["start_distance_m"]
    assert data["settings"]["substeps_per_action"] == 100 and data["warp"] and data["host"]


# ----------------------------------------------------------------------------- bad input
def test_bad_patterns_and_holds(worm2):
    worm, solver = worm2
    M = worm.muscle_count
    ok = np.zeros((2, 1, M))
    for bad in (np.zeros((1, 1, M)), np.zeros((2, 1, M - 1)), np.zeros((2, M)), np.zeros((2, 0, M))):
        with pytest.raises(ValueError, match="patterns must be"):
            cb.open_loop_distance(worm, solver, bad, TINY_HOLD)
    with pytest.raises(ValueError, match="finite"):
        cb.open_loop_distance(worm, solver, np.full((2, 1, M), np.nan), TINY_HOLD)
    for value in (1.5, -0.1):
        with pytest.raises(ValueError, match=r"\[0, 1\]"):
            cb.open_loop_distance(worm, solver, np.full((2, 1, M), value), TINY_HOLD)
    for hold in (0.0, -0.1, math.nan, 5e-5, 3e-4):
        with pytest.raises(ValueError, match="hold_s"):
            cb.open_loop_distance(worm, solver, ok, hold)
    other = build_crawling_worm(num_worlds=2)
    with pytest.raises(ValueError, match="solver must step this worm"):
        cb.open_loop_distance(other, solver, ok, TINY_HOLD)


def test_bad_wave_and_grid(layout):
    cases = [
        (dict(K=0), "K"),
        (dict(period_s=0.0), "period_s"),
        (dict(wavelength_levels=0.0), "wavelength"),
        (dict(wavelength_levels=math.nan), "wavelength"),
        (dict(duty=1.5), "duty"),
        (dict(direction="sideways"), "direction"),
        (dict(hold_s=-0.1), "hold_s"),
    ]
    for change, match in cases:
        kw = dict(K=4, hold_s=0.1, period_s=0.4, wavelength_levels=4.0, duty=0.5, direction="head_to_tail") | change
        with pytest.raises(ValueError, match=match):
            cb.peristalsis_pattern(layout, **kw)
    for kw, match in (
        (dict(period_holds=(1,)), "period_holds"),
        (dict(wavelengths=(math.inf,)), "wavelengths"),
        (dict(directions=("up",)), "directions"),
        (dict(duties=(0.0,)), "duties"),
    ):
        with pytest.raises(ValueError, match=match):
            cb.peristalsis_grid(4, 0.1, **kw)
    with pytest.raises(ValueError, match="hold_s"):
        cb.tune_peristalsis(4, 1e-5, progress=False)


def test_bad_search_and_random_options():
    for kw, match in (
        (dict(population=1), "population"),
        (dict(generations=0), "generations"),
        (dict(sigma=0.0), "sigma"),
        (dict(elite=9, population=4), "elite"),
        (dict(initial=np.zeros((3, 42))), "initial"),
        (dict(initial=np.full((2, 42), 2.0)), "initial"),
        (dict(binary_fraction=2.0), "binary_fraction"),
        (dict(seed=-1), "seed"),
    ):
        with pytest.raises(ValueError, match=match):
            cb.direct_search(2, TINY_HOLD, progress=False, **kw)
    with pytest.raises(ValueError, match="hold_s"):
        cb.direct_search(2, 3e-4, progress=False)
    with pytest.raises(ValueError, match="episodes"):
        cb.random_policy(2, TINY_HOLD, episodes=0, progress=False)
    with pytest.raises(ValueError, match="K"):
        cb.random_policy(0, TINY_HOLD, progress=False)
