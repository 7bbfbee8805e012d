"""The reaching task: Gymnasium API, reward, adaptation, SAME_STEP autoreset, NaN isolation."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from warpworm.task import (
    ENV_ID,
    Adaptation,
    ObservationLayout,
    WormReachEnv,
    WormReachVectorEnv,
    reach_reward,
    success_tier,
)

SHORT = dict(episode_duration=0.02)  # 100 substeps: fast, the physics is the same


def test_spaces_and_dtypes():
    env = WormReachVectorEnv(3, targets=[1, 5, "random"], **SHORT)
    obs, info = env.reset(seed=0)
    assert env.single_observation_space.shape == (6 * 42 + 2 * 42 + 3,)
    assert obs.shape == (3, 339) and obs.dtype == np.float32
    assert env.single_action_space == gym.spaces.Box(0.0, 1.0, (42,), np.float32)
    assert env.observation_space.contains(obs)
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    np.testing.assert_allclose(obs[0, -3:], env.worm.targets[0], rtol=1e-6)
    np.testing.assert_allclose(obs[:, 6 * 42 + 42 : 6 * 42 + 84], 1.0)  # lambda / lambda_0


def test_observation_layout_names_each_slice():
    """The layout's slices, written out for the 42-muscle worm (42 junctions), tile the observation."""
    plain, tired = ObservationLayout(42, 42), ObservationLayout(42, 42, fatigue=True)
    assert (plain.positions, plain.velocities) == (slice(0, 126), slice(126, 252))
    assert (plain.previous_activation, plain.ceilings, plain.target) == (
        slice(252, 294),
        slice(294, 336),
        slice(336, 339),
    )
    assert plain.capacity is None and plain.size == 339
    assert tired.capacity == slice(339, 381) and tired.size == 381
    with pytest.raises(ValueError, match="junction"):
        ObservationLayout(0, 42)
    env = WormReachVectorEnv(2, targets=[3, 6], **SHORT)
    at = env.observation_layout
    obs, _ = env.reset(seed=0)
    assert (at.junction_count, at.muscle_count, at.size) == (env.junction_count, 42, obs.shape[1])
    np.testing.assert_allclose(obs[:, at.target], env.targets, rtol=1e-6)
    np.testing.assert_allclose(obs[:, at.ceilings], 1.0)
    obs, *_ = env.step(np.full((2, 42), 0.25))
    np.testing.assert_allclose(obs[:, at.previous_activation], 0.25)


def test_seeding_is_deterministic(device):
    runs = []
    for _ in range(2):
        env = WormReachVectorEnv(2, targets="random", device=device, **SHORT)
        obs, _ = env.reset(seed=42)
        rng = np.random.default_rng(0)
        trace = [obs]
        for _ in range(3):
            obs, rew, *_ = env.step(rng.uniform(0, 1, (2, 42)))
            trace += [obs, rew]
        runs.append(trace)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_same_step_autoreset_and_final_info(device):
    env = WormReachVectorEnv(2, targets=[8, 1], control_steps=2, device=device, **SHORT)
    obs0, _ = env.reset(seed=0)
    act = np.full((2, 42), 0.5)
    obs1, rew, term, trunc, info = env.step(act)
    assert not term.any() and not trunc.any() and np.all(rew == 0) and "final_obs" not in info
    assert np.abs(obs1[:, 3 * 42 : 6 * 42]).max() > 0  # mid-episode: junction velocities observed
    obs2, rew, term, trunc, info = env.step(act)
    assert term.all() and not trunc.any()
    assert info["_final_obs"].all() and info["final_info"]["_distance"].all()
    final = np.stack(info["final_obs"])
    assert np.abs(final[:, 3 * 42 : 6 * 42]).max() > 0  # the last observation, mid-motion
    np.testing.assert_array_equal(obs2[:, : 6 * 42], obs0[:, : 6 * 42])  # the returned one is the reset one
    np.testing.assert_allclose(obs2[:, 6 * 42 : 7 * 42], 0.5)  # previous action carried over
    d = info["final_info"]["distance"]
    np.testing.assert_allclose(rew, reach_reward(d))
    assert info["final_info"]["force"].shape == (2, 42) and info["final_info"]["strain"].shape == (2, 42)


def test_actions_are_clipped_and_checked():
    env = WormReachVectorEnv(1, **SHORT)
    env.reset(seed=0)
    env.step(np.full((1, 42), 7.0))
    np.testing.assert_array_equal(env.prev_action, 1.0)
    with pytest.raises(ValueError, match="actions"):
        env.step(np.ones((1, 41)))


def test_reward_values():
    d = 1e-3
    np.testing.assert_allclose(reach_reward([0.5 * d, 1.5 * d, 3 * d]), [2.0 - 0.25e-6, 0.5 - 2.25e-6, -9e-6])
    assert success_tier([0.5 * d, 1.5 * d, 3 * d]).tolist() == [2, 1, 0]
    assert reach_reward([np.nan])[0] == -2.0
    assert reach_reward([0.1 * d], unstable=[True])[0] == -2.0


def test_adaptation_formula_cap_and_masks():
    ad = Adaptation(lambda0=2000.0, strain_coefficient=1e-6, force_coefficient=4e-8, cap=2.0)
    lam = np.array([[2000.0, 3999.9, 2000.0]])
    new = ad.update(lam, strain=np.array([[0.08, 0.0, 0.0]]), force=np.array([[2000.0, 3999.9, 0.0]]))
    np.testing.assert_allclose(new[0, 0], (1 + 1e-6 * 0.08 + 4e-8 * 2000) * 2000)
    assert new[0, 1] == 4000.0  # capped at 2 lambda_0
    assert new[0, 2] == 2000.0  # unused muscle keeps its ceiling
    np.testing.assert_array_equal(ad.update(lam, 0.1, 2000.0, adaptive=[False]), lam)
    np.testing.assert_array_equal(ad.update(lam, np.nan, 2000.0, stable=[False]), lam)


def test_ceilings_adapt_persist_and_restore():
    env = WormReachVectorEnv(2, targets=8, adaptive=[True, False], **SHORT)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.ones((2, 42)))
    lam = env.ceilings.copy()
    assert np.all(lam[0] > 2000.0) and np.all(lam[1] == 2000.0)  # non-adaptive stays at lambda_0
    expected = 2000.0
    for _ in range(3):
        expected *= 1 + 4e-8 * expected  # the strain term adds < 1e-7 per episode
    np.testing.assert_allclose(lam[0], expected, rtol=1e-6)
    env.reset()  # unseeded: the muscles remember
    np.testing.assert_array_equal(env.ceilings, lam)
    saved = env.get_state()
    env.reset(seed=1)  # seeded: a new experiment
    assert np.all(env.ceilings == 2000.0)
    env.set_state(saved)
    np.testing.assert_array_equal(env.ceilings, lam)
    obs, _ = env.reset(options={"keep_muscles": True})
    np.testing.assert_allclose(obs[:, 6 * 42 + 42 : 6 * 42 + 84], lam / 2000.0, rtol=1e-6)
    with pytest.raises(ValueError, match="ceilings"):
        env.set_state(dict(ceilings=np.ones((3, 42))))


def test_nan_in_one_env_leaves_the_others_bitwise_unchanged(device):
    def run(blow_up):
        env = WormReachVectorEnv(3, targets=[8, 1, 5], control_steps=2, device=device, **SHORT)
        env.reset(seed=0)
        if blow_up:
            env.ceilings[1] = 1e30  # env 1 is driven to NaN
        rng = np.random.default_rng(1)
        out = []
        for _ in range(4):
            obs, rew, term, trunc, info = env.step(rng.uniform(0, 1, (3, 42)))
            out.append((obs, rew, term, info))
        return out

    plain, broken = run(False), run(True)
    _, rew, term, info = broken[0]
    assert term.tolist() == [False, True, False] and rew[1] == -2.0
    assert info["final_info"]["unstable"][1] and not np.isfinite(info["final_info"]["distance"][1])
    for (o1, r1, _, _), (o2, r2, _, _) in zip(plain, broken):
        np.testing.assert_array_equal(o1[[0, 2]], o2[[0, 2]])
        np.testing.assert_array_equal(r1[[0, 2]], r2[[0, 2]])


def test_unstable_episode_leaves_ceilings_unchanged():
    env = WormReachVectorEnv(1, targets=8, adaptive=True, **SHORT)
    env.reset(seed=0)
    env.ceilings[:] = 1e30
    env.step(np.ones((1, 42)))
    assert np.all(env.ceilings == 1e30)


def test_make_vec_and_check_env():
    venv = gym.make_vec(ENV_ID, num_envs=2, device="cpu", target=3, **SHORT)
    assert isinstance(venv, WormReachVectorEnv) and venv.num_envs == 2
    np.testing.assert_allclose(venv.targets, venv.worm.targets[[2, 2]])
    check_env(WormReachEnv(target=8, **SHORT), skip_render_check=True)
    env = gym.make(ENV_ID, target=2, **SHORT)
    obs, _ = env.reset(seed=0)
    obs, rew, term, trunc, info = env.step(env.action_space.sample())
    assert term and np.isfinite(rew) and "distance" in info


def test_bad_env_arguments():
    with pytest.raises(ValueError, match="corner"):
        WormReachVectorEnv(1, targets=9)
    with pytest.raises(ValueError, match="num_envs"):
        WormReachVectorEnv(0)
    with pytest.raises(ValueError, match="control_steps"):
        WormReachVectorEnv(1, control_steps=0)
