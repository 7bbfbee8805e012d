"""The batched learner against Stable-Baselines3's own PPO (CPU, float32).

Criterion: every parameter, Adam moment (exp_avg, exp_avg_sq) and Adam step equals SB3's after the
same updates to 1e-5 relative, measured per tensor as ``max |batched - sb3| <= 1e-5 * max |sb3|``.
An element-wise relative error is not a usable measure here: Adam's first moment passes through
zero (a moving average of gradients of either sign), and at such an element any rounding
difference is an arbitrarily large relative one. The differences there are rounding: SB3's value
head is a 64 -> 1 ``Linear`` that torch computes with a BLAS matrix-vector product, while under
``vmap`` torch batches it into its own small-matrix ``bmm`` kernel, which sums the 64 products in
another order (the policy branch's gradients come out bitwise equal; measured worst case over 50
updates: ~5e-7 relative).

No float64 comparison: SB3's ``PPO.train`` cannot run in float64 -- its ``RolloutBuffer`` stores
rewards, values, log-probs, advantages and returns as float32 and its observation preprocessing
casts Box observations to float32 (``obs.float()``), so a ``policy.double()`` fails with a dtype
mismatch in the first ``Linear``; the batched learner is float32 for the same reason.
"""

import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv

from warpworm.learners.batched_ppo import BatchedPPO, make_sb3_ppo, minibatch_permutations
from warpworm.task.sb3 import OneEnvMethods

O, A = 9, 6
OBS = gym.spaces.Box(-np.inf, np.inf, (O,), np.float32)
ACT = gym.spaces.Box(0.0, 1.0, (A,), np.float32)
SEEDS = [101, 102, 103]
STUDY = dict(n_steps=2)  # the study's PPO: n_steps=2, otherwise SB3's defaults
OPTIONS = dict(
    n_steps=5,
    batch_size=2,
    clip_range_vf=0.1,
    ent_coef=0.01,
    learning_rate=LinearSchedule(3e-4, 1e-4, 1.0),
    clip_range=LinearSchedule(0.3, 0.1, 1.0),
)  # truncated minibatch of one, value clip, schedules


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: the machine's cores are shared, and both sides then reduce alike."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _close(batched: torch.Tensor, sb3: torch.Tensor, what: str) -> None:
    err = float((batched - sb3).abs().max())
    scale = float(sb3.abs().max())
    assert err <= 1e-5 * scale, f"{what}: max |diff| {err:.3g} > 1e-5 x max |sb3| {scale:.3g}"


def _sb3_state(model) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, float]:
    ps = list(model.policy.parameters())
    st = model.policy.optimizer.state
    return (
        torch.cat([p.detach().reshape(-1) for p in ps]),
        torch.cat([st[p]["exp_avg"].reshape(-1) for p in ps]),
        torch.cat([st[p]["exp_avg_sq"].reshape(-1) for p in ps]),
        st[ps[0]]["step"].item(),
    )


def _fill(learner: BatchedPPO, refs: list, rng: np.random.Generator, total: int, *, reward_shift=None) -> None:
    """One rollout of random transitions into both: observations, (out-of-Box) actions, rewards,
    episode starts and dones at random; values and log-probs from each SB3 policy (log-probs
    perturbed so the ratio clip acts); last values from the policies. ``reward_shift``: (agent,
    shift) changes one agent's rewards."""
    S = learner.settings.n_steps
    N = learner.n
    obs = rng.normal(size=(N, S, O)).astype(np.float32)
    acts = rng.uniform(-0.5, 1.5, size=(N, S, A)).astype(np.float32)
    rew = rng.normal(size=(N, S)).astype(np.float32)
    if reward_shift is not None:
        rew[reward_shift[0]] += np.float32(reward_shift[1])
    starts = (rng.uniform(size=(N, S)) < 0.5).astype(np.float32)
    dones = rng.uniform(size=N) < 0.5
    last_obs = rng.normal(size=(N, O)).astype(np.float32)
    noise = (0.1 * rng.normal(size=(N, S))).astype(np.float32)
    for i, m in enumerate(refs):
        buf = m.rollout_buffer
        buf.reset()
        with torch.no_grad():
            for s in range(S):
                v, lp, _ = m.policy.evaluate_actions(
                    torch.as_tensor(obs[i, s][None]), torch.as_tensor(acts[i, s][None])
                )
                lp = lp + float(noise[i, s])
                buf.add(obs[i, s][None], acts[i, s][None], rew[i, s][None], starts[i, s][None], v, lp)
            buf.compute_returns_and_advantage(
                m.policy.predict_values(torch.as_tensor(last_obs[i][None])), dones[i : i + 1]
            )
        m.num_timesteps += S
        m._update_current_progress_remaining(m.num_timesteps, total)
    b = learner.buffer
    for key, src in (
        ("observations", "observations"),
        ("actions", "actions"),
        ("rewards", "rewards"),
        ("episode_starts", "episode_starts"),
        ("values", "values"),
        ("log_probs", "log_probs"),
    ):
        b[key][:] = torch.as_tensor(np.stack([getattr(m.rollout_buffer, src)[:, 0] for m in refs]))
    with torch.no_grad():
        last_values = learner.predict_values(torch.as_tensor(last_obs))
    learner.compute_returns_and_advantage(last_values, torch.as_tensor(dones))
    learner.num_timesteps += S
    learner.progress_remaining = 1.0 - float(learner.num_timesteps) / float(total)


def _sb3_train(refs: list, learner: BatchedPPO) -> None:
    """SB3's ``PPO.train`` per agent, its global NumPy stream being that agent's (as in the study's
    SB3 workers); the learner's own streams are copied in, the learner draws its own."""
    saved = np.random.get_state()
    for m, rs in zip(refs, learner.np_rngs):
        np.random.set_state(rs.get_state())
        m.train()
    np.random.set_state(saved)


def _sync(refs: list, learner: BatchedPPO) -> None:
    """Give each SB3 model the learner's parameters and Adam state (via :meth:`BatchedPPO.sb3_model`)."""
    for i, m in enumerate(refs):
        src = learner.sb3_model(i)
        m.policy.load_state_dict(src.policy.state_dict())
        if learner.adam_step:
            m.policy.optimizer.load_state_dict(src.policy.optimizer.state_dict())


@pytest.mark.parametrize("kwargs,free_running", [(STUDY, True), (OPTIONS, False)], ids=["study", "options"])
def test_fifty_updates_equal_sb3_train(kwargs, free_running):
    """The study's PPO: 50 consecutive updates of both sides from the same initial parameters, never
    re-aligned (measured worst case ~5e-7). The options (value clipping, schedules, entropy, a
    truncated minibatch of one): 50 consecutive updates, each SB3 update starting from the batched
    learner's state before it. Not free-running there because the clipped terms are
    discontinuous: over many updates a rounding-level difference can land an element on the other
    side of a clip boundary and give one minibatch a different gradient term, as it can between any two float32
    computations
    that round differently (measured free-running: one jump to 1.2e-4 in one agent's exp_avg at
    update 17, decaying after); each single update is within ~2e-6."""
    total = 50 * kwargs["n_steps"] + 7
    learner = BatchedPPO(OBS, ACT, SEEDS, total_timesteps=total, ppo_kwargs=kwargs)
    refs = [make_sb3_ppo(OBS, ACT, s, **kwargs) for s in SEEDS]
    for m in refs:
        m.set_logger(configure(None, []))
    for i, m in enumerate(refs):  # SB3's initialisation, bitwise
        assert torch.equal(learner.flat[i], torch.cat([p.detach().reshape(-1) for p in m.policy.parameters()]))
    rng = np.random.default_rng(7)
    for update in range(50):
        if not free_running:
            _sync(refs, learner)
        _fill(learner, refs, rng, total)
        for i, m in enumerate(refs):
            np.testing.assert_allclose(
                learner.buffer["advantages"][i].numpy(), m.rollout_buffer.advantages[:, 0], rtol=1e-5, atol=1e-6
            )
        _sb3_train(refs, learner)
        learner.train()
        for i, m in enumerate(refs):
            p, m1, m2, step = _sb3_state(m)
            _close(learner.flat[i], p, f"update {update}, agent {i}: parameters")
            _close(learner.exp_avg[i], m1, f"update {update}, agent {i}: exp_avg")
            _close(learner.exp_avg_sq[i], m2, f"update {update}, agent {i}: exp_avg_sq")
            assert step == learner.adam_step
            assert m.policy.optimizer.param_groups[0]["lr"] == m.lr_schedule(learner.progress_remaining)
    assert learner.adam_step == 50 * learner.settings.n_epochs * -(-kwargs["n_steps"] // learner.settings.batch_size)
    exported = learner.sb3_model(1)  # SB3's PPO with the learner's agent 1
    _close(torch.cat([q.detach().reshape(-1) for q in exported.policy.parameters()]), _sb3_state(refs[1])[0], "export")


def test_one_agents_data_leaves_the_others_bitwise_unchanged():
    runs = []
    for shift in (None, (1, 3.0)):
        learner = BatchedPPO(OBS, ACT, SEEDS, total_timesteps=100, ppo_kwargs=STUDY)
        refs = [make_sb3_ppo(OBS, ACT, s, **STUDY) for s in SEEDS]  # supply the values and log-probs
        rng = np.random.default_rng(3)
        for _ in range(10):
            _fill(learner, refs, rng, 100, reward_shift=shift)
            learner.train()
        runs.append(learner)
    a, b = runs
    for i in (0, 2):
        assert torch.equal(a.flat[i], b.flat[i]) and torch.equal(a.exp_avg_sq[i], b.exp_avg_sq[i])
    assert not torch.equal(a.flat[1], b.flat[1])


class _ToyEnv(OneEnvMethods, VecEnv):
    """One env: observations a deterministic function of the step and the last action, reward
    -|a - 0.3|^2; an episode ends every 3rd step, every 2nd such end is a time-limit truncation
    (SB3's ``TimeLimit.truncated`` with ``terminal_observation``)."""

    render_mode = None

    def __init__(self, k: int):
        super().__init__(1, OBS, ACT)
        self.k, self.t, self.a, self.seen = k, 0, np.zeros(A, np.float32), []

    def _obs(self):
        x = np.concatenate([np.sin(0.3 * self.t + self.k + np.arange(O - A)), self.a])
        return x.astype(np.float32)

    def reset(self):
        return self._obs()[None]

    def step_async(self, actions):
        self.a = np.asarray(actions, np.float32).reshape(-1)
        self.seen.append(self.a.copy())

    def step_wait(self):
        self.t += 1
        reward = np.array([-np.sum((self.a - 0.3) ** 2)], np.float32)
        done = self.t % 3 == 0
        info = {}
        if done:
            info = {"terminal_observation": self._obs(), "TimeLimit.truncated": self.t % 6 == 3}
            self.a = np.zeros(A, np.float32)
        return self._obs()[None], reward, np.array([done]), [info]


@pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")  # the study's n_steps=2 vs batch_size 64
def test_rollouts_equal_sb3_learn_with_the_same_seeds():
    """SB3's own ``PPO.learn`` per agent vs the batched learner's act/observe loop on the same toy
    envs: the first rollout's sampled actions bitwise (each agent's noise from its own generator
    in SB3's stream), every later action and the final parameters to 1e-5 relative."""
    T = 60
    sb3_envs, sb3 = [], []
    for k, s in enumerate(SEEDS):
        env = _ToyEnv(k)
        model = PPO("MlpPolicy", env, n_steps=2, seed=s, device="cpu", verbose=0)
        model.learn(total_timesteps=T)
        sb3_envs.append(env)
        sb3.append(model)
    envs = [_ToyEnv(k) for k in range(len(SEEDS))]
    learner = BatchedPPO(OBS, ACT, SEEDS, total_timesteps=T, ppo_kwargs=STUDY)
    learner.reset(np.concatenate([e.reset() for e in envs]))
    for _ in range(T):
        actions = learner.act()
        out = []
        for e, a in zip(envs, actions):
            e.step_async(a[None])
            out.append(e.step_wait())
        infos = [o[3][0] for o in out]
        learner.observe(
            np.concatenate([o[0] for o in out]),
            np.concatenate([o[1] for o in out]),
            np.concatenate([o[2] for o in out]),
            timeouts=np.array([i.get("TimeLimit.truncated", False) for i in infos]),
            terminal_obs=[i.get("terminal_observation") for i in infos],
        )
    for i in range(len(SEEDS)):
        seen_sb3, seen = np.array(sb3_envs[i].seen), np.array(envs[i].seen)
        assert seen.shape == (T, A) and seen_sb3.shape == (T, A)
        assert np.array_equal(seen[:2], seen_sb3[:2])
        _close(torch.as_tensor(seen), torch.as_tensor(seen_sb3), f"agent {i}: actions")
        _close(
            learner.flat[i],
            torch.cat([p.detach().reshape(-1) for p in sb3[i].policy.parameters()]),
            f"agent {i}: parameters after learn",
        )
    assert learner.num_timesteps == sb3[0].num_timesteps == T
    obs = learner.last_obs.numpy()
    greedy = learner.act(deterministic=True)  # SB3's predict(deterministic=True): the mean, clipped to the Box
    for i, m in enumerate(sb3):
        _close(torch.as_tensor(greedy[i]), torch.as_tensor(m.predict(obs[i], deterministic=True)[0]), "deterministic")


def test_state_dict_round_trip_continues_exactly(tmp_path):
    """Saving at a rollout boundary and loading into a fresh learner gives the same next rollout
    and update, bitwise (random streams included)."""

    def run(learner, ticks):
        envs = [_ToyEnv(k) for k in range(len(SEEDS))]
        learner.reset(np.concatenate([e.reset() for e in envs]))
        for _ in range(ticks):
            acts = learner.act()
            out = []
            for e, a in zip(envs, acts):
                e.step_async(a[None])
                out.append(e.step_wait())
            learner.observe(*(np.concatenate([o[j] for o in out]) for j in range(3)))
        return acts

    a = BatchedPPO(OBS, ACT, SEEDS, total_timesteps=20, ppo_kwargs=STUDY)
    run(a, 4)
    a.save(tmp_path / "ckpt.pt")
    b = BatchedPPO(OBS, ACT, SEEDS, total_timesteps=20, ppo_kwargs=STUDY)
    b.load(tmp_path / "ckpt.pt")
    last_a, last_b = run(a, 4), run(b, 4)
    assert np.array_equal(last_a, last_b) and torch.equal(a.flat, b.flat) and torch.equal(a.exp_avg, b.exp_avg)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_minibatch_permutations_are_numpys_own_draws(n):
    """The shuffles of an update, drawn for all epochs at once where the buffer holds two samples,
    are bitwise those of ``permutation(n)`` called epoch after epoch (SB3's), update after update,
    and leave every agent's stream where SB3's calls leave it."""
    fast = [np.random.RandomState(s) for s in (0, 7, 101, 2**31 - 1)]
    slow = [np.random.RandomState(s) for s in (0, 7, 101, 2**31 - 1)]
    for _ in range(300):
        got = minibatch_permutations(fast, 10, n)
        want = np.stack([np.stack([rs.permutation(n) for rs in slow]) for _ in range(10)])
        assert got.dtype == np.int64 and np.array_equal(got, want)
    assert all(a.randint(2**31) == b.randint(2**31) for a, b in zip(fast, slow))


def _script(name: str):
    """The benchmark ``scripts/<name>.py`` imported as a module (scripts/ is not a package)."""
    spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_learners_splits_a_tick_into_its_parts(tmp_path):
    """scripts/bench_learners.py --parts: every part of the batched learner's tick is timed, each
    inside the part that calls it, and the methods and functions it wraps are restored after;
    --profile lists the host ops with the most self time (on the CPU no GPU rows)."""
    bench_learners = _script("bench_learners")
    import warpworm.learners.batched_ppo as bp

    shuffles, to_host = bp.minibatch_permutations, torch.Tensor.cpu
    out, threads = tmp_path / "bench.json", torch.get_num_threads()
    try:  # the script sets torch's thread count, as the study's learners use it
        assert (
            bench_learners.main(
                [
                    "--agents",
                    "3",
                    "--obs-dim",
                    str(O),
                    "--learners",
                    "batched",
                    "--parts",
                    "--profile",
                    "--top",
                    "500",
                    "--ticks",
                    "4",
                    "--warmup",
                    "2",
                    "--json",
                    str(out),
                ]
            )
            == 0
        )
    finally:
        torch.set_num_threads(threads)
    assert bp.minibatch_permutations is shuffles and torch.Tensor.cpu is to_host
    row = [r for r in json.loads(out.read_text())["rows"] if r["learner"] == "batched_parts"][0]
    parts = row["parts_ms_per_tick"]
    assert {
        "act",
        "act: noise",
        "act: actions to host",
        "replay: rollout",
        "observe",
        "observe: train",
        "train: shuffles",
        "replay: returns and update",
    } <= set(parts)
    assert parts["act"] >= parts["act: noise"] + parts["replay: rollout"] + parts["act: actions to host"]
    assert parts["observe"] >= parts["observe: train"] >= parts["train: shuffles"] + parts["replay: returns and update"]
    assert row["ticks"] == 4 and row["cuda_graph"] is False
    prof = [r for r in json.loads(out.read_text())["rows"] if r["learner"] == "batched_profile"][0]
    # every op listed (--top 500), so the batched matmuls are in it however a busy machine orders the times
    assert prof["ticks"] == 4 and "gpu_busy_ms_per_tick" not in prof and 12 < len(prof["host_ops"]) < 500
    selfs = [o["self_ms_per_tick"] for o in prof["host_ops"]]
    assert selfs == sorted(selfs, reverse=True) and sum(selfs) <= prof["wall_ms_per_tick_profiled"]
    assert any(o["name"] == "aten::bmm" for o in prof["host_ops"])  # the policies' batched matmuls


def test_bench_learner_draws_times_both_ways(tmp_path):
    """scripts/bench_learner_draws.py times SB3's draws and the learner's and writes them; bad
    arguments are refused."""
    bench_learner_draws = _script("bench_learner_draws")
    out = tmp_path / "draws.json"
    assert bench_learner_draws.main(["--agents", "3", "--repeats", "2", "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert set(rec["shuffles_per_update_ms"]) == {"sb3", "batched"} and set(rec["noise_per_tick_ms"]) == {
        "stacked",
        "in_place",
    }
    assert all(v > 0 for r in (rec["shuffles_per_update_ms"], rec["noise_per_tick_ms"]) for v in r.values())
    with pytest.raises(SystemExit):
        bench_learner_draws.main(["--agents", "0"])


def test_observations_of_the_wrong_shape_are_refused():
    learner = BatchedPPO(OBS, ACT, SEEDS, total_timesteps=100)
    with pytest.raises(ValueError, match=r"expected \(3, "):
        learner.reset(np.zeros((len(SEEDS), O + 1), np.float32))


@pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")
def test_the_update_and_rollout_step_replayed_as_cuda_graphs_equal_the_eager_ones(device):
    """On CUDA, where they are the default, a rollout's end (values, GAE, update) and the rollout
    step captured as CUDA graphs give the eager learner's actions at every tick and its parameters
    and Adam moments, bitwise, over 20 updates with schedules and value clipping (their values
    change from update to update) and a state round trip half-way, which the graphs must survive;
    deterministic actions at the end too, replayed, and two updates of ``train()`` called on its
    own. On the CPU there is no graph, and asking for one is refused."""
    if not device.startswith("cuda"):
        assert BatchedPPO(OBS, ACT, SEEDS, total_timesteps=100, device=device).cuda_graph is False
        with pytest.raises(ValueError, match="needs a CUDA device"):
            BatchedPPO(OBS, ACT, SEEDS, total_timesteps=100, device=device, cuda_graph=True)
        return
    runs = []
    for graph in (True, False):
        learner = BatchedPPO(OBS, ACT, SEEDS, total_timesteps=200, device=device, cuda_graph=graph, ppo_kwargs=OPTIONS)
        rng = np.random.default_rng(5)
        learner.reset(rng.normal(size=(len(SEEDS), O)).astype(np.float32))
        updates, actions = 0, []
        while updates < 20:
            actions.append(learner.act())
            updates += learner.observe(
                rng.normal(size=(len(SEEDS), O)).astype(np.float32),
                rng.normal(size=len(SEEDS)).astype(np.float32),
                rng.uniform(size=len(SEEDS)) < 0.3,
            )
            if updates == 10 and learner.pos == 0:
                learner.load_state_dict(learner.state_dict())
        for _ in range(3):  # the first call captures (and returns the eager result), the others replay
            actions.append(learner.act(deterministic=True))
        for _ in range(2):  # train() on its own (the rollout's end without GAE): captured, then replayed
            learner.train()
        assert learner.cuda_graph is graph and learner.adam_step == 22 * 10 * 3 and learner.eager_fallbacks == {}
        parts = {"returns and update", "update", "rollout", "rollout (deterministic)"}
        assert set(learner._graphs) == (parts if graph else set())
        runs.append((np.stack(actions), [t.cpu() for t in (learner.flat, learner.exp_avg, learner.exp_avg_sq)]))
    (acts_graph, state_graph), (acts_eager, state_eager) = runs
    assert np.array_equal(acts_graph, acts_eager), (
        f"actions: max |graph - eager| {np.abs(acts_graph - acts_eager).max():.3g}"
    )
    for name, a, b in zip(("parameters", "exp_avg", "exp_avg_sq"), state_graph, state_eager):
        assert torch.equal(a, b), f"{name}: max |graph - eager| {float((a - b).abs().max()):.3g}"
