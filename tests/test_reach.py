"""The direct activation search finds a reachable point (the response to a known activation)."""

import numpy as np

from warpworm.reach import episode_termini, reach_targets
from warpworm.worm import build_lattice_worm


def test_search_recovers_a_known_reachable_point():
    worm = build_lattice_worm(dtype="float64")
    lam0 = worm.config.force_ceiling
    rng = np.random.default_rng(5)
    known = rng.uniform(0.0, 1.0, worm.muscle_count)
    kw = dict(config=worm.config, dtype="float64", device="cpu")
    target = episode_termini(kw, known, np.full(worm.muscle_count, lam0), 0.1)[0]
    assert np.linalg.norm(target - worm.rest_terminus) > 1e-3
    ((res,),) = reach_targets(
        target[None], [lam0], worm=worm, duration=0.1, iterations=4, dtype="float64", progress=False
    )
    assert res.distance < 2e-5  # 20 um, from a first guess several hundred um off
    assert np.all((res.activation >= 0) & (res.activation <= 1))
    np.testing.assert_allclose(
        episode_termini(kw, res.activation, np.full(worm.muscle_count, lam0), 0.1)[0], res.terminus, atol=1e-12
    )
