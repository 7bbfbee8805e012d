"""Atrophy from disuse in the adaptation step (off by default): the law, its limits, its errors, and
the env applying it after each episode."""

import numpy as np
import pytest

from warpworm.task import WormReachVectorEnv
from warpworm.task.adaptation import Adaptation
from warpworm.worm import LatticeWormConfig

RNG = np.random.default_rng(0)


def test_off_it_is_the_papers_law_to_the_last_bit():
    lam = RNG.uniform(2000.0, 4000.0, (5, 42))
    strain, force = RNG.uniform(0.0, 0.1, (5, 42)), RNG.uniform(0.0, 4000.0, (5, 42))
    paper = np.minimum((1.0 + 1e-6 * np.abs(strain) + 4e-8 * np.abs(force)) * lam, 4000.0)
    new = Adaptation(atrophy=False).update(lam, strain, force, use=RNG.uniform(0.0, 1.0, (5, 42)))
    np.testing.assert_array_equal(new, paper)
    np.testing.assert_array_equal(Adaptation().update(lam, strain, force), paper)


def test_an_unused_muscle_decays_at_the_rate_to_the_floor_and_stays():
    a = Adaptation(atrophy=True, atrophy_rate=0.01, atrophy_floor=0.5)
    lam = np.full(1, 2000.0)
    zero = np.zeros(1)
    history = [lam[0]]
    for _ in range(200):
        lam = a.update(lam, zero, zero, use=zero)
        history.append(lam[0])
    expected = np.maximum(2000.0 * 0.99 ** np.arange(201), 1000.0)
    np.testing.assert_allclose(history, expected, rtol=1e-12)
    assert history[-1] == 1000.0 and history[68] > 1000.0 and history[70] == 1000.0  # 0.99^69 = 0.4998


def test_a_used_muscle_still_grows_and_respects_the_cap():
    a = Adaptation(atrophy=True)
    plain = Adaptation()
    lam = np.array([2000.0, 3999.0])
    strain, force, use = np.array([0.05, 0.05]), np.array([2000.0, 3999.0]), np.ones(2)
    np.testing.assert_array_equal(a.update(lam, strain, force, use=use), plain.update(lam, strain, force))
    assert a.update(lam, strain, force, use=use)[0] > 2000.0
    lam = np.full(2, 3999.9)
    for _ in range(50):
        lam = a.update(lam, strain, np.full(2, 4000.0), use=use)
    assert np.all(lam == 4000.0)
    half = a.update(np.full(1, 2000.0), np.zeros(1), np.full(1, 1000.0), use=np.full(1, 0.5))
    assert half[0] == pytest.approx(2000.0 * (1 + 4e-8 * 1000.0) * (1 - 1e-4 * 0.5), rel=1e-15)


@pytest.mark.parametrize(
    "kwargs", [dict(atrophy_rate=-0.1), dict(atrophy_rate=1.0), dict(atrophy_floor=0.0), dict(atrophy_floor=1.5)]
)
def test_bad_parameters_are_refused(kwargs):
    with pytest.raises(ValueError, match="atrophy_"):
        Adaptation(atrophy=True, **kwargs)


def test_atrophy_needs_the_use():
    with pytest.raises(ValueError, match="use"):
        Adaptation(atrophy=True).update(np.full(2, 2000.0), np.zeros(2), np.zeros(2))


def test_the_env_applies_it_after_each_episode():
    """Half the muscles idle, half fully active: the new ceilings are the law applied to the episode's
    recorded strain, force and activation; the config's rate and floor are used."""
    cfg = LatticeWormConfig.from_toml()
    assert (cfg.atrophy_rate, cfg.atrophy_floor) == (1.0e-4, 0.5)
    env = WormReachVectorEnv(2, targets=8, atrophy=True, episode_duration=0.02, seed=0)
    env.reset(seed=0)
    act = np.zeros((2, 42))
    act[:, ::2] = 1.0
    for _ in range(3):
        before = env.ceilings.copy()
        _, _, _, _, info = env.step(act)
        fi = info["final_info"]
        np.testing.assert_array_equal(fi["lambda"], before)
        expected = Adaptation.from_config(cfg, atrophy=True).update(
            before, fi["strain"], fi["force"], use=fi["activation"]
        )
        np.testing.assert_array_equal(env.ceilings, expected)
    idle, used = env.ceilings[:, 1::2], env.ceilings[:, ::2]
    assert np.all(idle < 2000.0) and np.all(used > 2000.0)


def test_train_and_study_record_the_switch_and_use_it(tmp_path):
    """`warpworm train --atrophy` / `study --atrophy` (through their configs): the switch is stored in
    run.json / study.json (so a resume keeps it), and under it the least used muscles end below
    lambda_0, which the paper's adaptation alone never does."""
    import json

    from warpworm.study import StudyConfig, run_study
    from warpworm.training import RunConfig, train

    ceilings = {}
    for atrophy in (False, True):
        cfg = RunConfig(episodes=8, episode_duration=0.02, checkpoint_every=4, seed=1, atrophy=atrophy)
        run = tmp_path / f"run-{atrophy}"
        train(cfg, run, progress=False)
        assert json.loads((run / "run.json").read_text())["atrophy"] is atrophy
        ceilings[atrophy] = np.load(run / "ceilings.npy")
    assert ceilings[False].min() >= 2000.0 and ceilings[True].min() < 2000.0
    study = tmp_path / "study"
    run_study(
        StudyConfig(
            corners=[8],
            adaptive=[True],
            seeds=1,
            episodes=4,
            checkpoint_every=2,
            workers=1,
            episode_duration=0.02,
            atrophy=True,
        ),
        study,
        progress=False,
    )
    assert json.loads((study / "study.json").read_text())["config"]["atrophy"] is True
