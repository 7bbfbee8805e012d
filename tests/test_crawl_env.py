"""The crawling task: Gymnasium API, layout, reward, SAME_STEP autoreset, NaN isolation, adaptation,
solver paths and a gait that crawls. CPU; short episodes except where the default one is the point
(the settled pose is computed once per process and cached)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from warpworm.task import (
    CRAWL_ENV_ID,
    ENV_ID,
    Adaptation,
    CrawlObservationLayout,
    WormCrawlEnv,
    WormCrawlVectorEnv,
    crawl_reward,
)
from warpworm.task.crawl_env import (
    DEFAULT_CONTROL_STEPS,
    DEFAULT_EFFORT_WEIGHT,
    DEFAULT_EPISODE_DURATION,
    DEFAULT_REWARD_DISTANCE_UNIT,
)
from warpworm.worm import LatticeWormConfig

SHORT = dict(episode_duration=0.04, control_steps=2)  # 100 substeps of 2e-4 s per action
J = M = 42
SIZE = 6 * J + 1 + 2 * M  # 337


def _start_obs_checks(env, obs, rows):
    at = env.observation_layout
    rel = obs[rows][:, at.positions].reshape(len(rows), J, 3)
    np.testing.assert_allclose(rel.mean(axis=1), 0.0, atol=1e-7)  # relative to the junction centroid
    assert np.ptp(rel[..., 0]) > 0.09  # the worm's length (0.1 m) lies along its forward axis
    np.testing.assert_array_equal(obs[rows][:, at.velocities], 0.0)  # the settled pose, at rest
    np.testing.assert_array_equal(obs[rows][:, at.phase], 0.0)


def test_defaults_spaces_and_layout():
    assert (DEFAULT_CONTROL_STEPS, DEFAULT_EPISODE_DURATION) == (10, 1.0)
    assert (DEFAULT_REWARD_DISTANCE_UNIT, DEFAULT_EFFORT_WEIGHT) == (1e-4, 0.1)
    env = WormCrawlVectorEnv(2)
    assert (env.control_steps, env.episode_duration, env.substeps_per_action) == (10, 1.0, 500)
    assert env.solver.path == "episode" and env.action_duration == pytest.approx(0.1)
    obs, info = env.reset(seed=0)
    assert obs.shape == (2, SIZE) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert env.single_action_space == gym.spaces.Box(0.0, 1.0, (M,), np.float32)
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    at = env.observation_layout
    assert isinstance(at, CrawlObservationLayout) and at.size == SIZE
    assert (at.positions, at.velocities, at.phase) == (slice(0, 126), slice(126, 252), slice(252, 253))
    assert (at.previous_activation, at.ceilings, at.capacity) == (slice(253, 295), slice(295, 337), None)
    tired = CrawlObservationLayout(J, M, fatigue=True)
    assert tired.capacity == slice(337, 379) and tired.size == 379
    with pytest.raises(ValueError, match="junction"):
        CrawlObservationLayout(0, M)
    _start_obs_checks(env, obs, [0, 1])
    np.testing.assert_array_equal(obs[:, at.previous_activation], 0.0)
    np.testing.assert_allclose(obs[:, at.ceilings], 1.0)
    h = info["heading"]
    assert info["_heading"].all() and h.shape == (2, 3)
    np.testing.assert_allclose(np.linalg.norm(h, axis=1), 1.0)
    assert h[0, 0] > 0.99 and h[0, 2] == 0.0  # the lying worm points along +x, in the plane
    np.testing.assert_array_equal(env.initial_heading, h)


def test_make_vec_make_and_check_env():
    venv = gym.make_vec(CRAWL_ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", adaptive=False, **SHORT)
    assert isinstance(venv, WormCrawlVectorEnv) and venv.num_envs == 2 and not venv.adaptive.any()
    assert CRAWL_ENV_ID in gym.registry and ENV_ID in gym.registry
    check_env(WormCrawlEnv(**SHORT), skip_render_check=True)
    env = gym.make(CRAWL_ENV_ID, **SHORT)
    obs, info = env.reset(seed=0)
    assert obs.shape == (SIZE,) and info["heading"].shape == (3,)
    for k in range(2):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert np.isfinite(rew) and term == (k == 1) and not trunc
    assert {"distance", "lateral", "heading_change", "reward", "final_obs"} <= set(info)


def test_same_step_autoreset_final_info_and_reward():
    env = WormCrawlVectorEnv(2, **SHORT)
    at = env.observation_layout
    obs0, _ = env.reset(seed=0)
    acts = [np.full((2, M), 0.5), np.stack([np.ones(M), np.zeros(M)])]
    obs1, rew1, term, trunc, info = env.step(acts[0])
    assert not term.any() and not trunc.any() and info == {}
    np.testing.assert_array_equal(obs1[:, at.phase], 0.5)
    np.testing.assert_allclose(obs1[:, at.previous_activation], 0.5)
    assert np.abs(obs1[:, at.velocities]).max() > 0  # mid-episode: the junctions move
    obs2, rew2, term, trunc, info = env.step(acts[1])
    assert term.all() and not trunc.any()
    assert info["_final_obs"].all() and info["final_info"]["_distance"].all() and info["_heading"].all()
    final = np.stack(info["final_obs"])
    assert final.dtype == np.float32 and final.shape == (2, SIZE)
    np.testing.assert_array_equal(final[:, at.phase], 1.0)
    assert np.abs(final[:, at.velocities]).max() > 0
    np.testing.assert_array_equal(obs2[:, : at.phase.stop], obs0[:, : at.phase.stop])  # already the next episode
    np.testing.assert_array_equal(obs2[:, at.previous_activation], acts[1])  # the previous action carries over
    fi = info["final_info"]
    expected = {"distance", "lateral", "heading_change", "unstable", "reward", "lambda", "strain", "force"}
    assert {k for k in fi if not k.startswith("_")} == expected | {"activation"}
    assert not fi["unstable"].any() and np.all(np.isfinite(fi["distance"]))
    np.testing.assert_allclose(fi["reward"], rew1 + rew2)
    np.testing.assert_allclose(fi["activation"], 0.5 * (acts[0] + acts[1]))
    np.testing.assert_allclose(fi["force"], np.maximum(acts[0], acts[1]) * 2000.0)
    np.testing.assert_allclose(fi["lambda"], 2000.0)
    assert fi["strain"].shape == (2, M) and np.all(fi["strain"] > 0)
    # per action R = dx / u - w mean(A): the episode's distance is the sum of its actions' dx
    u, w = DEFAULT_REWARD_DISTANCE_UNIT, DEFAULT_EFFORT_WEIGHT
    dx = [(r + w * a.mean(axis=1)) * u for r, a in zip((rew1, rew2), acts)]
    np.testing.assert_allclose(dx[0] + dx[1], fi["distance"], rtol=1e-9, atol=1e-15)
    assert np.all(np.abs(fi["lateral"]) < 1e-3) and np.all(np.abs(fi["heading_change"]) < 0.1)


def test_crawl_reward_values():
    a = np.stack([np.ones(M), np.zeros(M), np.full(M, 0.5)])
    r = crawl_reward([1e-5, 2e-4, -1e-4], a)
    np.testing.assert_allclose(r, [0.1 - 0.1, 2.0, -1.0 - 0.05], atol=1e-12)
    assert crawl_reward([1e-3], a[:1], unstable=[True])[0] == -2.0
    assert crawl_reward([np.nan], a[:1])[0] == -2.0
    np.testing.assert_allclose(crawl_reward([1e-3], a[:1], distance_unit=1e-3, effort_weight=0.0), [1.0])


def test_seeding_is_deterministic_and_a_seeded_reset_restarts():
    def trace(env):
        obs, _ = env.reset(seed=7)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(4):
            obs, rew, *_ = env.step(rng.uniform(0, 1, (2, M)))
            out += [obs, rew]
        return out

    env = WormCrawlVectorEnv(2, **SHORT)
    first = trace(env)
    assert np.any(env.ceilings > 2000.0)
    for a, b in zip(first, trace(env)):  # the same env: a seeded reset starts a new experiment
        np.testing.assert_array_equal(a, b)
    for a, b in zip(first, trace(WormCrawlVectorEnv(2, **SHORT))):  # a fresh env
        np.testing.assert_array_equal(a, b)


def test_actions_are_clipped_and_checked():
    env = WormCrawlVectorEnv(1, **SHORT)
    env.reset(seed=0)
    a = np.full((1, M), 7.0)
    a[0, :3] = [np.nan, -1.0, 0.25]
    env.step(a)
    np.testing.assert_array_equal(env.prev_action[0, :4], [0.0, 0.0, 0.25, 1.0])
    np.testing.assert_array_equal(env.prev_action[0, 3:], 1.0)
    for bad in (np.ones((1, M - 1)), np.ones(M), np.ones((2, M))):
        with pytest.raises(ValueError, match="actions"):
            env.step(bad)
    frames = []
    _, _, term, _, _ = env.step_recorded(np.zeros((1, M)), 50, lambda e, t: frames.append(t))
    assert term.all() and frames == pytest.approx([0.01, 0.02])  # every 50 substeps of the 100-substep action


def test_nan_in_one_env_resets_it_alone_and_leaves_the_others_bitwise_unchanged():
    def run(blow_up):
        env = WormCrawlVectorEnv(3, **SHORT)
        env.reset(seed=0)
        if blow_up:
            env.ceilings[1] = 1e30  # env 1 is driven to NaN
        rng = np.random.default_rng(1)
        out = []
        for _ in range(4):
            obs, rew, term, trunc, info = env.step(rng.uniform(0, 1, (3, M)))
            out.append((obs, rew, term, info))
        return env, out

    _, plain = run(False)
    env, broken = run(True)
    obs, rew, term, info = broken[0]
    assert term.tolist() == [False, True, False] and rew[1] == -2.0
    fi = info["final_info"]
    assert fi["_unstable"].tolist() == [False, True, False] and fi["unstable"][1]
    assert not np.isfinite(fi["distance"][1]) and fi["reward"][1] == -2.0
    assert np.all(env.ceilings[1] == 1e30)  # an unstable episode does not adapt
    _start_obs_checks(env, obs, [1])  # only the broken worm was reset
    assert np.all(np.isfinite(obs))
    for (o1, r1, t1, _), (o2, r2, t2, _) in zip(plain, broken):
        np.testing.assert_array_equal(o1[[0, 2]], o2[[0, 2]])
        np.testing.assert_array_equal(r1[[0, 2]], r2[[0, 2]])
        np.testing.assert_array_equal(t1[[0, 2]], t2[[0, 2]])


def test_ceilings_adapt_persist_and_restore():
    env = WormCrawlVectorEnv(2, adaptive=[True, False], **SHORT)
    env.reset(seed=0)
    ones = np.ones((2, M))
    env.step(ones)
    _, _, term, _, info = env.step(ones)
    assert term.all()
    fi = info["final_info"]
    lam = env.ceilings.copy()
    assert np.all(lam[0] > 2000.0) and np.all(lam[1] == 2000.0)  # non-adaptive stays at lambda_0
    law = Adaptation.from_config(env.config)
    np.testing.assert_array_equal(lam[0], law.update(np.full(M, 2000.0), fi["strain"][0], fi["force"][0]))
    obs, _ = env.reset()  # unseeded: the muscles remember
    np.testing.assert_array_equal(env.ceilings, lam)
    np.testing.assert_allclose(obs[:, env.observation_layout.ceilings], lam / 2000.0, rtol=1e-6)
    np.testing.assert_array_equal(obs[:, env.observation_layout.previous_activation], 1.0)
    saved = env.get_state()
    env.reset(seed=1)  # seeded: a new experiment
    assert np.all(env.ceilings == 2000.0) and np.all(env.prev_action == 0.0)
    env.set_state(saved)
    np.testing.assert_array_equal(env.ceilings, lam)
    np.testing.assert_array_equal(env.prev_action, 1.0)
    obs, _ = env.reset(options={"keep_muscles": True})
    np.testing.assert_allclose(obs[:, env.observation_layout.ceilings], lam / 2000.0, rtol=1e-6)
    with pytest.raises(ValueError, match="ceilings"):
        env.set_state(dict(ceilings=np.ones((3, M))))


def test_fatigue_and_atrophy_options():
    env = WormCrawlVectorEnv(1, fatigue=True, atrophy=True, **SHORT)
    at = env.observation_layout
    obs, _ = env.reset(seed=0)
    assert obs.shape == (1, SIZE + M) and at.capacity == slice(SIZE, SIZE + M)
    np.testing.assert_array_equal(obs[:, at.capacity], 1.0)
    a = np.zeros((1, M))
    a[0, :6] = 1.0  # level 0 on, the rest unused
    env.step(a)
    obs, _, term, _, info = env.step(a)
    fi = info["final_info"]
    assert term.all() and np.all(fi["capacity"][0, :6] < 1.0) and np.all(fi["capacity"][0, 6:] == 1.0)
    assert np.all(env.ceilings[0, :6] > 2000.0) and np.all(env.ceilings[0, 6:] < 2000.0)  # used grow, unused atrophy
    assert np.all(obs[0, at.capacity][:6] > fi["capacity"][0, :6])  # rested between episodes
    assert "capacity" in env.get_state()


def test_bad_env_arguments():
    for kwargs, match in [
        (dict(num_envs=0), "num_envs"),
        (dict(num_envs=1.5), "num_envs"),
        (dict(control_steps=0), "control_steps"),
        (dict(episode_duration=-1.0), "episode_duration"),
        (dict(episode_duration=float("nan")), "episode_duration"),
        (dict(episode_duration=1e-4, control_steps=2), "one substep"),
        (dict(reward_distance_unit=0.0), "reward_distance_unit"),
        (dict(effort_weight=-0.1), "effort_weight"),
        (dict(effort_weight=float("inf")), "effort_weight"),
        (dict(num_envs=2, adaptive=[True, False, True]), "adaptive"),
        (dict(config=LatticeWormConfig.from_toml()), "lying"),
        (dict(solver_path="fastest"), "path"),
    ]:
        kwargs = {"num_envs": 1, **kwargs}
        with pytest.raises(ValueError, match=match):
            WormCrawlVectorEnv(kwargs.pop("num_envs"), **kwargs)


def test_every_solver_path_gives_bitwise_the_same_episodes():
    """A fixed action sequence over two envs and two episodes of 2 x 25 substeps, per path."""
    rng = np.random.default_rng(3)
    actions = rng.uniform(0, 1, (4, 2, M))
    runs = {}
    for path in ("per_rod", "passes", "episode"):
        env = WormCrawlVectorEnv(2, episode_duration=0.01, control_steps=2, solver_path=path)
        assert env.solver.path == path
        obs, _ = env.reset(seed=0)
        out = [obs]
        for a in actions:
            obs, rew, term, _, info = env.step(a)
            out += [obs, rew, term]
            if term.any():
                out += [info["final_info"][k] for k in ("distance", "lateral", "heading_change", "reward", "strain")]
        out.append(env.ceilings)
        runs[path] = out
    for path in ("passes", "episode"):
        for a, b in zip(runs["per_rod"], runs[path]):
            np.testing.assert_array_equal(a, b, err_msg=path)


def test_an_open_loop_gait_crawls_forward_and_rest_stays_put():
    """One default episode (10 actions of 0.1 s): every muscle alternately on and off crawls forward
    (measured ~1.3 mm per 1 s episode); zero activation stays within 0.1 mm."""
    env = WormCrawlVectorEnv(2, adaptive=False)
    env.reset(seed=0)
    total = np.zeros(2)
    for k in range(DEFAULT_CONTROL_STEPS):
        a = np.zeros((2, M))
        a[0] = float(k % 2 == 0)
        _, rew, term, _, info = env.step(a)
        total += rew
    assert term.all()
    fi = info["final_info"]
    assert fi["distance"][0] > 0.3e-3 and fi["reward"][0] > 0.0
    assert abs(fi["distance"][1]) < 1e-4 and abs(fi["lateral"][1]) < 1e-4
    assert abs(fi["reward"][1]) < 1.0
    np.testing.assert_allclose(fi["reward"], total)


def test_sb3_adapter_learns_a_few_steps():
    from stable_baselines3 import PPO

    from warpworm.task.sb3 import SB3WormVecEnv

    venv = SB3WormVecEnv(WormCrawlVectorEnv(2, **SHORT))
    obs = venv.reset()
    assert obs.shape == (2, SIZE) and venv.reset_infos[0]["heading"].shape == (3,)
    done_infos = []
    for _ in range(2):
        venv.step_async(np.full((2, M), 0.5, dtype=np.float32))
        obs, rew, dones, infos = venv.step_wait()
        done_infos += [i for i, d in zip(infos, dones) if d]
    assert len(done_infos) == 2 and rew.dtype == np.float32
    assert {"terminal_observation", "distance", "lateral", "heading_change", "reward"} <= set(done_infos[0])
    assert not done_infos[0]["TimeLimit.truncated"]
    model = PPO("MlpPolicy", venv, n_steps=2, batch_size=4, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=8)
    assert model.num_timesteps >= 8
