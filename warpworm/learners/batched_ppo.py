"""``BatchedPPO``: N independent Stable-Baselines3 PPO agents trained in ONE process, every forward
pass, advantage estimate and PPO update computed for all agents at once as batched tensor ops.

Nothing is shared between the agents but the tensor op: each agent keeps its own parameters, Adam
moments, rollout buffer and random streams (a ``torch.Generator`` for its action noise, a NumPy
``RandomState`` for its minibatch shuffles), and an agent's numbers do not depend on the other
agents' data (their count sets only the rounding of the batched matrix products: see
:meth:`BatchedPPO.select_agents`). Per agent the algorithm is SB3's ``PPO`` as the study builds it
(``PPO("MlpPolicy", env, n_steps=2, seed=seed)``, otherwise SB3's defaults), step for step:

- the policy is SB3's own ``ActorCriticPolicy``, built by SB3's ``PPO`` with the agent's seed (so
  SB3's orthogonal initialisation, log_std = 0, module order); every hyperparameter is read from
  that ``PPO`` object (:class:`PPOSettings`), none is restated here;
- ``collect_rollouts``: the action is SB3's ``DiagGaussianDistribution`` sample ``loc + eps * std``
  (state-independent log_std), ``eps`` drawn from the agent's own generator exactly as SB3's
  ``Normal.rsample`` draws it from the global one (same shape, dtype, call); the action is clipped
  to the Box before it goes to the env, the unclipped one is stored; a time-limit truncation adds
  ``gamma * V(terminal_observation)`` to the reward; episode starts, values and log-probs are
  stored as SB3's ``RolloutBuffer`` stores them (float32);
- ``compute_returns_and_advantage``: SB3's GAE loop, the same float32 operations in the same order;
- ``train``: the learning rate and clip ranges from SB3's schedules at SB3's
  ``progress_remaining = 1 - num_timesteps / total_timesteps``; ``n_epochs`` passes, each over a
  fresh ``permutation`` of the buffer drawn from the agent's NumPy stream, cut into minibatches of
  ``batch_size`` (the last one truncated); advantage normalisation per minibatch (skipped for a
  minibatch of one, as SB3 does); SB3's clipped surrogate, optional value clipping, value and
  entropy terms; ``clip_grad_norm_`` over that agent's parameters only; torch's Adam arithmetic
  (``lerp_``, ``addcmul_``, SB3's ``eps=1e-5``; the bias corrections computed in Python floats and
  handed to the update as tensors, as torch's ``capturable`` Adam does) on that agent's moments.

On CUDA a rollout's end (the values of its last observations, GAE and every epoch and minibatch
of :meth:`train`) and the policy's rollout step of :meth:`act` are each captured once as a CUDA
graph and replayed (``cuda_graph``, on by default there): a PPO update of two-sample buffers is
~3,700 small tensor ops and a rollout step ~270, and launched one by one from Python they, not the
arithmetic, set the time. What changes from call to call (the last observations and dones, the
minibatch permutations, the clip bounds, the Adam step sizes; the observations and the action
noise) is copied into fixed tensors before each replay, so a captured function and its eager run
are the same function (:meth:`_returns_and_update`, :meth:`_rollout`), which the CPU tests check
against SB3.

Why ``torch.func`` (``stack_module_state`` layout, ``functional_call``, ``vmap``, ``grad``) and not
TorchRL's ensembles: the agents ARE SB3 policies. ``functional_call`` runs SB3's own modules and
methods (``extract_features``, ``mlp_extractor``, ``_get_action_dist_from_latent``,
``evaluate_actions``, ``predict_values``) on the stacked parameters, so nothing of the network or the
distribution is re-implemented and the result can be compared with, and exported to, SB3's ``PPO``
one agent at a time; TorchRL would bring its own modules and its own PPO loss (a different
advantage pipeline and loss reductions) that SB3's numbers could only approximate, and a second RL
dependency.

Shapes: ``N`` agents, ``S = n_steps`` transitions per rollout (one env per agent), ``O`` observation
and ``A`` action size, ``P`` parameters per agent, ``B`` minibatch size. The parameters live in one
``(N, P)`` tensor (``flat``) whose column blocks are the SB3 parameters in ``policy.parameters()``
order; Adam's moments have the same layout. All tensors are on ``device`` (the study's CUDA device,
or the CPU); the random generators stay on the CPU, as SB3's do, and their draws are copied over.
Float32 only: SB3's rollout buffer and its observation preprocessing are float32.
"""

from __future__ import annotations

import contextlib
import copy
import random
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import nn
from torch.func import functional_call, grad, vmap


@dataclass(frozen=True)
class PPOSettings:
    """The hyperparameters of SB3's ``PPO`` that a rollout and an update use, read off a ``PPO``
    object (:meth:`from_sb3`) so they are SB3's by construction."""

    n_steps: int
    """Transitions per rollout (one env per agent)."""
    batch_size: int
    """Minibatch size (SB3 truncates the last minibatch of a pass to what is left)."""
    n_epochs: int
    """Passes over the rollout per update."""
    gamma: float
    """Discount factor."""
    gae_lambda: float
    """GAE lambda."""
    normalize_advantage: bool
    """Normalise advantages per minibatch (SB3 skips minibatches of one)."""
    ent_coef: float
    """Entropy coefficient."""
    vf_coef: float
    """Value-loss coefficient."""
    max_grad_norm: float
    """Gradient-norm clip, per agent."""
    betas: tuple[float, float]
    """Adam's betas."""
    eps: float
    """Adam's epsilon (SB3 sets 1e-5)."""
    lr_schedule: Callable[[float], float]
    """SB3's learning-rate schedule of ``progress_remaining``."""
    clip_range: Callable[[float], float]
    """SB3's clip-range schedule."""
    clip_range_vf: Callable[[float], float] | None
    """SB3's value clip-range schedule (None: no value clipping)."""

    @classmethod
    def from_sb3(cls, model) -> "PPOSettings":
        """Read the settings of an SB3 ``PPO``; refuse the options this learner does not reproduce."""
        if model.target_kl is not None:
            raise NotImplementedError("BatchedPPO: target_kl (early stopping per agent) is not supported")
        if model.use_sde or model.n_envs != 1 or not model.policy.share_features_extractor:
            raise NotImplementedError("BatchedPPO: one env per agent, no gSDE, a shared features extractor")
        opt = model.policy.optimizer
        group = opt.param_groups[0]
        if type(opt) is not torch.optim.Adam or group["weight_decay"] or group["amsgrad"] or group["maximize"]:
            raise NotImplementedError("BatchedPPO: plain Adam (SB3's default optimiser) only")
        return cls(
            n_steps=model.n_steps,
            batch_size=model.batch_size,
            n_epochs=model.n_epochs,
            gamma=float(model.gamma),
            gae_lambda=float(model.gae_lambda),
            normalize_advantage=bool(model.normalize_advantage),
            ent_coef=float(model.ent_coef),
            vf_coef=float(model.vf_coef),
            max_grad_norm=float(model.max_grad_norm),
            betas=tuple(group["betas"]),
            eps=float(group["eps"]),
            lr_schedule=model.lr_schedule,
            clip_range=model.clip_range,
            clip_range_vf=model.clip_range_vf,
        )


def _spaces_only_env(observation_space, action_space):
    """A one-env SB3 ``VecEnv`` that only carries the spaces (SB3's ``PPO`` needs an env to build)."""
    from stable_baselines3.common.vec_env import VecEnv

    from ..task.sb3 import OneEnvMethods

    class SpacesOnly(OneEnvMethods, VecEnv):
        render_mode = None

        def reset(self):
            raise RuntimeError("spaces only")

        def step_async(self, actions):
            raise RuntimeError("spaces only")

        def step_wait(self):
            raise RuntimeError("spaces only")

    return SpacesOnly(1, observation_space, action_space)


def make_sb3_ppo(observation_space, action_space, seed: int, **ppo_kwargs):
    """SB3's ``PPO("MlpPolicy", ...)`` on the CPU for one agent, as the study builds it (``ppo_kwargs``:
    e.g. ``n_steps``); SB3's warning about a minibatch larger than the buffer is silenced."""
    from stable_baselines3 import PPO

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
        return PPO(
            "MlpPolicy",
            _spaces_only_env(observation_space, action_space),
            seed=seed,
            device="cpu",
            verbose=0,
            **ppo_kwargs,
        )


class _Call(nn.Module):
    """``functional_call`` target: calls one method of the wrapped SB3 policy (parameter names get
    the prefix ``policy.``)."""

    def __init__(self, policy: nn.Module, fn: Callable):
        super().__init__()
        self.policy = policy
        self._fn = fn

    def forward(self, *args):
        return self._fn(self.policy, *args)


def _rollout_step(policy, obs: torch.Tensor, eps: torch.Tensor, deterministic: bool):
    """SB3's ``ActorCriticPolicy.forward`` for one agent, the Gaussian noise ``eps`` (1, A) given:
    returns actions (1, A), values (1, 1), log-probs (1,)."""
    features = policy.extract_features(obs)
    latent_pi, latent_vf = policy.mlp_extractor(features)
    values = policy.value_net(latent_vf)
    distribution = policy._get_action_dist_from_latent(latent_pi)
    if deterministic:
        actions = distribution.mode()
    else:  # torch.distributions.Normal.rsample with the agent's own draw of _standard_normal
        d = distribution.distribution
        actions = d.loc + eps * d.scale
    log_prob = distribution.log_prob(actions)
    actions = actions.reshape((-1, *policy.action_space.shape))
    return actions, values, log_prob


@contextlib.contextmanager
def _no_distribution_validation():
    """SB3 builds ``Normal`` with argument validation, a data-dependent check that ``vmap`` cannot
    trace; validation only raises, it changes no number."""
    from torch.distributions import Distribution

    before = Distribution._validate_args
    Distribution.set_default_validate_args(False)
    try:
        yield
    finally:
        Distribution.set_default_validate_args(before)


def minibatch_permutations(rngs: list[np.random.RandomState], n_epochs: int, n: int) -> np.ndarray:
    """(n_epochs, len(rngs), n) int64: each agent's ``np.random.permutation(n)`` of every epoch of an
    update (SB3's minibatch shuffle), drawn from the agent's own stream in SB3's order, epoch after epoch.

    For ``n = 2`` (the study's buffer) one call per agent draws all its epochs: NumPy's legacy shuffle
    of two items takes one 32-bit draw and swaps them where its low bit is 0, so ``randint(0, 2**32,
    n_epochs, uint32)`` takes the same draws (the stream ends in the same state) and gives the same
    permutations with a tenth of the calls (``tests/test_batched_ppo.py`` checks both bitwise)."""
    if n != 2:
        return np.stack([np.stack([rs.permutation(n) for rs in rngs]) for _ in range(n_epochs)])
    draws = np.stack([rs.randint(0, 2**32, size=n_epochs, dtype=np.uint32) for rs in rngs], axis=1)
    swap = (draws & 1) == 0  # (n_epochs, agents)
    return np.where(swap[..., None], np.array([1, 0]), np.array([0, 1])).astype(np.int64)


class BatchedPPO:
    """N SB3 PPO agents, one env each, acting and learning in lockstep (see the module docstring).

    Per tick: :meth:`act` (an action per agent from its current observation), the caller steps the
    envs, :meth:`observe` (stores the transition; when ``n_steps`` are stored: GAE and the PPO update
    of every agent). :meth:`state_dict` / :meth:`save` between ticks capture everything needed to go
    on exactly (parameters, Adam, buffers, observations, counters, random streams).
    """

    def __init__(
        self,
        observation_space,
        action_space,
        seeds: list[int],
        *,
        total_timesteps: int,
        device: str | torch.device = "cpu",
        ppo_kwargs: dict | None = None,
        cuda_graph: bool | None = None,
    ):
        """``seeds``: one per agent (SB3's ``PPO(seed=...)``); ``total_timesteps``: what the agents'
        ``learn`` would be given (the progress schedules use it); ``ppo_kwargs``: passed to SB3's
        ``PPO`` (the study: ``n_steps``); ``cuda_graph``: replay the update and the rollout step
        as captured CUDA graphs (default: on a CUDA device; refused elsewhere)."""
        self.device = torch.device(device)
        if cuda_graph and self.device.type != "cuda":
            raise ValueError(f"BatchedPPO(cuda_graph=True) needs a CUDA device, not {self.device}")
        self.cuda_graph = self.device.type == "cuda" if cuda_graph is None else bool(cuda_graph)
        """Whether :meth:`train` and :meth:`act` replay captured CUDA graphs (each part falls back
        to eager on its own, see :attr:`eager_fallbacks`)."""
        self._graphs: dict = {}
        """The captured graphs by part: ``"returns and update"`` (a rollout's end in :meth:`observe`),
        ``"update"`` (:meth:`train` called on its own), ``"rollout"`` and ``"rollout (deterministic)"``."""
        self.eager_fallbacks: dict[str, str] = {}
        """The parts whose capture failed or whose replay disagreed with the eager run, and why;
        they run eagerly from then on, the others stay graphs."""
        self.observation_space, self.action_space = observation_space, action_space
        self.seeds = [int(s) for s in seeds]
        self.n = N = len(self.seeds)
        self.total_timesteps = int(total_timesteps)
        saved = (torch.get_rng_state(), np.random.get_state(), random.getstate())
        self.torch_rngs: list[torch.Generator] = []
        self.np_rngs: list[np.random.RandomState] = []
        self.models = []
        try:
            for s in self.seeds:  # SB3 seeds the global streams and initialises the policy from them
                self.models.append(make_sb3_ppo(observation_space, action_space, s, **(ppo_kwargs or {})))
                g = torch.Generator()
                g.set_state(torch.get_rng_state())
                rs = np.random.RandomState()
                rs.set_state(np.random.get_state())
                self.torch_rngs.append(g)
                self.np_rngs.append(rs)
        finally:
            torch.set_rng_state(saved[0])
            np.random.set_state(saved[1])
            random.setstate(saved[2])
        self.settings = PPOSettings.from_sb3(self.models[0])
        ref = self.models[0].policy
        self._names = [k for k, _ in ref.named_parameters()]
        self._shapes = [tuple(p.shape) for _, p in ref.named_parameters()]
        self._sizes = [int(np.prod(s)) for s in self._shapes]
        self._offsets = np.concatenate([[0], np.cumsum(self._sizes)]).astype(int)
        P = int(self._offsets[-1])
        self.flat = torch.stack(
            [torch.cat([p.detach().reshape(-1) for p in m.policy.parameters()]) for m in self.models]
        ).to(self.device)
        """(N, P) every agent's parameters."""
        self.exp_avg = torch.zeros(N, P, device=self.device)
        """(N, P) Adam's first moments."""
        self.exp_avg_sq = torch.zeros(N, P, device=self.device)
        """(N, P) Adam's second moments."""
        self.adam_step = 0
        """Adam steps taken (the same for every agent: they update in lockstep)."""
        self._scratch = (torch.empty(N, P, device=self.device), torch.empty(N, P, device=self.device))
        template = copy.deepcopy(ref).to(self.device)
        template.optimizer = None
        self._template = template
        self._rollout_mod = {d: _Call(template, lambda p, o, e, d=d: _rollout_step(p, o, e, d)) for d in (False, True)}
        self._evaluate_mod = _Call(template, lambda p, o, a: p.evaluate_actions(o, a))
        self._values_mod = _Call(template, lambda p, o: p.predict_values(o))
        S, O, A = self.settings.n_steps, int(np.prod(observation_space.shape)), int(np.prod(action_space.shape))
        self.obs_dim, self.act_dim = O, A
        z = dict(device=self.device, dtype=torch.float32)
        self.buffer = dict(
            observations=torch.zeros(N, S, O, **z),
            actions=torch.zeros(N, S, A, **z),
            rewards=torch.zeros(N, S, **z),
            episode_starts=torch.zeros(N, S, **z),
            values=torch.zeros(N, S, **z),
            log_probs=torch.zeros(N, S, **z),
            advantages=torch.zeros(N, S, **z),
            returns=torch.zeros(N, S, **z),
        )
        """The agents' rollout buffers, SB3's ``RolloutBuffer`` fields as (N, S, ...) float32."""
        self.pos = 0
        self.last_obs = torch.zeros(N, O, **z)
        self.last_episode_starts = torch.ones(N, **z)
        self.num_timesteps = 0
        self.progress_remaining = 1.0
        self.n_updates = 0
        self._pending: tuple | None = None
        self._low = torch.as_tensor(action_space.low, device=self.device)
        self._high = torch.as_tensor(action_space.high, device=self.device)
        self._agents = torch.arange(N, device=self.device)
        st = self.settings
        self._minibatches = [(a, min(a + st.batch_size, S)) for a in range(0, S, st.batch_size)]
        self._perm = torch.zeros(st.n_epochs, N, S, dtype=torch.int64, device=self.device)
        """(n_epochs, N, S) each agent's minibatch shuffles of the update (filled by :meth:`train`)."""
        self._clip = torch.zeros(4, device=self.device)
        """(4,) the update's clip bounds: 1 - clip, 1 + clip, -clip_vf, clip_vf."""
        self._adam = torch.zeros(st.n_epochs * len(self._minibatches), 2, device=self.device)
        """(steps, 2) per Adam step of the update: -lr / (1 - beta1^t), sqrt(1 - beta2^t)."""
        self._per_agent_grad = vmap(grad(self._loss()))
        self._rollout_in = (torch.zeros(N, O, **z), torch.zeros(N, 1, A, **z))
        """The fixed inputs of :meth:`_rollout`: observations (N, O) and action noise (N, 1, A)."""
        self._rollout_out = (torch.zeros(N, A, **z), torch.zeros(N, **z), torch.zeros(N, **z))
        """The fixed outputs of :meth:`_rollout`: unclipped actions (N, A), values (N,), log-probs (N,)."""
        self._rollout_end = (torch.zeros(N, O, **z), torch.zeros(N, dtype=torch.bool, device=self.device))
        """The fixed inputs of :meth:`_returns_and_update`: the rollout's last observations (N, O) and dones (N,)."""
        self._noise_host = torch.empty(N, 1, A, dtype=torch.float32)
        if self.cuda_graph:  # page-locked: the noise goes over without waiting for the GPU
            self._noise_host = self._noise_host.pin_memory()

    @staticmethod
    def device_for(simulation_device) -> str:
        """Where the learner of a simulation on ``simulation_device`` runs: on that CUDA device, or
        on the CPU (Warp's ``cpu``)."""
        name = str(simulation_device)
        return name if name.startswith("cuda") else "cpu"

    def report(self) -> dict:
        """The learner's lines of a run's ``summary.json``: its device, whether it replays CUDA
        graphs and the parts that fell back to eager (with why)."""
        return dict(
            learner_device=str(self.device),
            learner_cuda_graph=self.cuda_graph,
            learner_eager_fallbacks=dict(self.eager_fallbacks),
        )

    # -- parameters ---------------------------------------------------------------------------------
    def params(self) -> dict[str, torch.Tensor]:
        """The stacked parameters as ``{"policy.<name>": (N, *shape)}`` views of :attr:`flat`."""
        return {
            f"policy.{k}": self.flat[:, a : a + n].view(self.n, *s)
            for k, a, n, s in zip(self._names, self._offsets, self._sizes, self._shapes)
        }

    def _call(self, mod: nn.Module, *args, in_dims=0):
        with _no_distribution_validation():
            return vmap(lambda p, *a: functional_call(mod, p, a), in_dims=(0, *((in_dims,) * len(args))))(
                self.params(), *args
            )

    def predict_values(self, obs: torch.Tensor) -> torch.Tensor:
        """SB3's ``predict_values`` for every agent: obs (N, O) -> values (N,)."""
        return self._call(self._values_mod, obs[:, None]).reshape(self.n)

    # -- rollout ------------------------------------------------------------------------------------
    def reset(self, obs) -> None:
        """The first observation of every agent (N, O), as SB3's ``learn`` takes it from ``env.reset()``."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != (self.n, self.obs_dim):
            raise ValueError(f"BatchedPPO.reset: observations of shape {obs.shape}, expected {(self.n, self.obs_dim)}")
        self.last_obs = torch.as_tensor(obs, device=self.device).clone()

    def _noise(self) -> torch.Tensor:
        """(N, 1, A) each agent's draw of SB3's ``_standard_normal((1, A))`` from its own generator
        (on the CPU, where the generators are; the tensor is reused by the next call)."""
        for row, g in zip(self._noise_host, self.torch_rngs):  # in place: SB3's draw on a contiguous (1, A)
            row.normal_(generator=g)
        return self._noise_host

    def act(self, deterministic: bool = False) -> np.ndarray:
        """Every agent's action for its current observation, clipped to the action Box: (N, A)
        float32 on the host. The unclipped action, value and log-prob wait for :meth:`observe`."""
        obs, eps = self._rollout_in
        obs.copy_(self.last_obs)
        if deterministic:
            eps.zero_()
        else:  # the host buffer is not drawn into again before the .cpu() below has waited for this copy
            eps.copy_(self._noise(), non_blocking=True)
        self._replay(
            "rollout (deterministic)" if deterministic else "rollout",
            lambda: self._rollout(deterministic),
            self._rollout_out,
        )
        actions, values, log_prob = (t.clone() for t in self._rollout_out)
        self._pending = (actions, values, log_prob)
        return torch.clamp(actions, self._low, self._high).cpu().numpy()

    @torch.no_grad()
    def _rollout(self, deterministic: bool) -> None:
        """SB3's rollout step (``ActorCriticPolicy.forward`` with the agents' own noise) for every
        agent on the fixed tensors: reads :attr:`_rollout_in` and the parameters, writes only
        :attr:`_rollout_out` (so it can be captured as a graph)."""
        obs, eps = self._rollout_in
        actions, values, log_prob = self._call(self._rollout_mod[deterministic], obs[:, None], eps)
        out_actions, out_values, out_log_prob = self._rollout_out
        out_actions.copy_(actions.reshape(self.n, -1))
        out_values.copy_(values.reshape(self.n))
        out_log_prob.copy_(log_prob.reshape(self.n))

    def observe(self, new_obs, rewards, dones, *, timeouts=None, terminal_obs=None) -> bool:
        """Store the transition of the last :meth:`act` (SB3's ``collect_rollouts`` after
        ``env.step``): ``new_obs`` (N, O) the next observations (an ended episode's env already
        reset), ``rewards`` (N,), ``dones`` (N,) bool; ``timeouts`` (N,) bool marks episodes cut by a
        time limit (SB3's ``TimeLimit.truncated``), whose ``terminal_obs`` (N, O) value is bootstrapped.
        When the rollout is full: GAE and :meth:`train`; returns True then."""
        if self._pending is None:
            raise RuntimeError("observe() without act()")
        actions, values, log_prob = self._pending
        self._pending = None
        f32 = dict(device=self.device, dtype=torch.float32)
        self.num_timesteps += 1
        rewards = torch.as_tensor(np.asarray(rewards, dtype=np.float32), **f32).clone()
        dones_t = torch.as_tensor(np.asarray(dones, dtype=bool), device=self.device)
        if timeouts is not None and np.any(np.asarray(timeouts) & np.asarray(dones)):
            cut = np.nonzero(np.asarray(timeouts) & np.asarray(dones))[0]
            term = torch.as_tensor(np.stack([np.asarray(terminal_obs[i], dtype=np.float32) for i in cut]), **f32)
            cut_t = torch.as_tensor(cut, device=self.device)
            with torch.no_grad():
                tv = vmap(lambda p, o: functional_call(self._values_mod, p, (o,)))(
                    {k: v[cut_t] for k, v in self.params().items()}, term[:, None]
                ).reshape(-1)
            rewards[cut_t] += self.settings.gamma * tv
        b, s = self.buffer, self.pos
        b["observations"][:, s] = self.last_obs
        b["actions"][:, s] = actions
        b["rewards"][:, s] = rewards
        b["episode_starts"][:, s] = self.last_episode_starts
        b["values"][:, s] = values
        b["log_probs"][:, s] = log_prob
        self.pos += 1
        self.last_obs = torch.as_tensor(np.asarray(new_obs, dtype=np.float32), **f32).clone()
        self.last_episode_starts = dones_t.to(torch.float32)
        if self.pos < self.settings.n_steps:
            return False
        last_obs, last_dones = self._rollout_end
        last_obs.copy_(self.last_obs)
        last_dones.copy_(dones_t)
        self.progress_remaining = 1.0 - float(self.num_timesteps) / float(self.total_timesteps)
        self.train(returns=True)
        self.pos = 0
        return True

    def _returns_and_update(self) -> None:
        """SB3's end of a rollout on the fixed tensors: the values of the last observations and GAE
        (from :attr:`_rollout_end`), then :meth:`_update` -- one function, so one graph."""
        with torch.no_grad():
            last_values = self.predict_values(self._rollout_end[0])
        self.compute_returns_and_advantage(last_values, self._rollout_end[1])
        self._update()

    def compute_returns_and_advantage(self, last_values: torch.Tensor, dones: torch.Tensor) -> None:
        """SB3's ``RolloutBuffer.compute_returns_and_advantage`` for every agent (float32, SB3's
        operation order): ``last_values`` (N,), ``dones`` (N,) of the rollout's last step."""
        b, gamma, lam = self.buffer, self.settings.gamma, self.settings.gae_lambda
        last_gae_lam: Any = 0
        for step in reversed(range(self.settings.n_steps)):
            if step == self.settings.n_steps - 1:
                next_non_terminal = 1.0 - dones.to(torch.float32)
                next_values = last_values
            else:
                next_non_terminal = 1.0 - b["episode_starts"][:, step + 1]
                next_values = b["values"][:, step + 1]
            delta = b["rewards"][:, step] + gamma * next_values * next_non_terminal - b["values"][:, step]
            last_gae_lam = delta + gamma * lam * next_non_terminal * last_gae_lam
            b["advantages"][:, step] = last_gae_lam
        torch.add(b["advantages"], b["values"], out=b["returns"])

    # -- update -------------------------------------------------------------------------------------
    def _loss(self):
        """One agent's PPO loss on one minibatch, SB3's ``PPO.train`` body line by line; the clip
        bounds come from :attr:`_clip`."""
        st, bounds, evaluate = self.settings, self._clip, self._evaluate_mod  # no reference to self: no cycle
        import torch.nn.functional as F

        def loss(params, obs, actions, old_values, old_log_prob, advantages, returns):
            values, log_prob, entropy = functional_call(evaluate, params, (obs, actions))
            values = values.flatten()
            if st.normalize_advantage and len(advantages) > 1:
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
            ratio = torch.exp(log_prob - old_log_prob)
            policy_loss_1 = advantages * ratio
            policy_loss_2 = advantages * torch.clamp(ratio, bounds[0], bounds[1])
            policy_loss = -torch.min(policy_loss_1, policy_loss_2).mean()
            if st.clip_range_vf is None:
                values_pred = values
            else:
                values_pred = old_values + torch.clamp(values - old_values, bounds[2], bounds[3])
            value_loss = F.mse_loss(returns, values_pred)
            if entropy is None:
                entropy_loss = -torch.mean(-log_prob)
            else:
                entropy_loss = -torch.mean(entropy)
            return policy_loss + st.ent_coef * entropy_loss + st.vf_coef * value_loss

        return loss

    def train(self, *, returns: bool = False) -> None:
        """SB3's ``PPO.train`` for every agent on its full rollout buffer (see the module docstring):
        the update's shuffles, clip bounds and Adam step sizes into :attr:`_perm`, :attr:`_clip` and
        :attr:`_adam`, then :meth:`_update` (replayed as a CUDA graph where :attr:`cuda_graph`).
        With ``returns`` (what :meth:`observe` does at a rollout's end) the values of the rollout's
        last observations and GAE come first, in the same replay (:meth:`_returns_and_update`)."""
        st, pr = self.settings, self.progress_remaining
        lr, clip = st.lr_schedule(pr), st.clip_range(pr)
        clip_vf = 0.0 if st.clip_range_vf is None else st.clip_range_vf(pr)
        perm = minibatch_permutations(self.np_rngs, st.n_epochs, st.n_steps)
        beta1, beta2 = st.betas
        steps = (float(t) for t in range(self.adam_step + 1, self.adam_step + 1 + len(self._adam)))
        adam = np.array([[-(lr / (1 - beta1**t)), (1 - beta2**t) ** 0.5] for t in steps])  # torch's Python floats
        self._perm.copy_(torch.from_numpy(perm))
        self._clip.copy_(torch.tensor([1 - clip, 1 + clip, -clip_vf, clip_vf], dtype=torch.float32))
        self._adam.copy_(torch.from_numpy(adam.astype(np.float32)))
        state = (self.flat, self.exp_avg, self.exp_avg_sq)
        if returns:
            self._replay("returns and update", self._returns_and_update, state)
        else:
            self._replay("update", self._update, state)
        self.adam_step += len(self._adam)
        self.n_updates += st.n_epochs

    def _update(self) -> None:
        """Every epoch and minibatch of one update on the fixed tensors: per-agent gradients, clip and
        Adam step. Reads the buffers, :attr:`_perm`, :attr:`_clip` and :attr:`_adam`; writes only
        :attr:`flat`, the Adam moments and the scratch tensors (so it can be captured as a graph)."""
        b, rows, step = self.buffer, self._agents[:, None], 0
        for epoch in range(self.settings.n_epochs):
            for a, z in self._minibatches:
                idx = self._perm[epoch, :, a:z]
                batch = (
                    b["observations"][rows, idx],
                    b["actions"][rows, idx],
                    b["values"][rows, idx],
                    b["log_probs"][rows, idx],
                    b["advantages"][rows, idx],
                    b["returns"][rows, idx],
                )
                with _no_distribution_validation():
                    grads = self._per_agent_grad(self.params(), *batch)
                self._clip_and_step([grads[f"policy.{k}"] for k in self._names], self._adam[step])
                step += 1

    def _replay(self, part: str, fn: Callable[[], None], state: tuple[torch.Tensor, ...]) -> None:
        """``fn()`` (a function of fixed tensors that writes only ``state`` and scratch tensors),
        eagerly or, where :attr:`cuda_graph`, as the CUDA graph of ``part``. At its first call: one
        eager warm-up run on the learner's own side stream (its effect undone), the capture on that
        stream, then a check that the first replay gives what the eager run gives from the same
        state (the eager result is kept either way). A capture that fails, or a replay that
        disagrees, warns once and leaves that part eager."""
        if part in self._graphs:
            self._graphs[part].replay()
            return
        if not self.cuda_graph or part in self.eager_fallbacks:
            fn()
            return
        kept = [t.clone() for t in state]

        def restore():
            for t, k in zip(state, kept):
                t.copy_(k)

        current = torch.cuda.current_stream(self.device)
        side = torch.cuda.Stream(self.device)
        side.wait_stream(current)
        with torch.cuda.stream(side):
            fn()  # warm-up: cuBLAS handles and first-use allocations outside the capture
        current.wait_stream(side)
        restore()
        graph = torch.cuda.CUDAGraph()
        try:
            with torch.cuda.graph(graph, stream=side):
                fn()
        except Exception as e:  # noqa: BLE001 -- any capture failure: go on eagerly, said once
            torch.cuda.set_stream(current)  # a failed capture_end leaves the capture stream current
            cause = e.__context__ or e
            self._go_eager(part, f"capturing it as a CUDA graph failed ({type(cause).__name__}: {cause})")
            restore()
            fn()
            return
        graph.replay()
        replayed = [t.clone() for t in state]
        restore()
        fn()
        worst = max(float((r - t).abs().max() / t.abs().max().clamp_min(1e-30)) for r, t in zip(replayed, state))
        if not worst <= 1e-6:
            self._go_eager(part, f"its CUDA-graph replay differs from the eager run by {worst:.3g} (relative)")
            return
        self._graphs[part] = graph

    def _go_eager(self, part: str, why: str) -> None:
        self.eager_fallbacks[part] = why
        warnings.warn(
            f"BatchedPPO: its {part} runs eagerly from now on: {why}",
            RuntimeWarning,
            stacklevel=5 if part == "returns and update" else 4,
        )  # the caller of observe() / act() / train()

    @torch.no_grad()
    def _clip_and_step(self, grads: list[torch.Tensor], adam: torch.Tensor) -> None:
        """``clip_grad_norm_`` per agent, then torch's Adam step per agent; ``adam`` (2,): this step's
        -lr / (1 - beta1^t) and sqrt(1 - beta2^t)."""
        st, N = self.settings, self.n
        norms = torch.stack([torch.linalg.vector_norm(g.reshape(N, -1), 2.0, dim=1) for g in grads], dim=1)
        total_norm = torch.linalg.vector_norm(norms, 2.0, dim=1)
        clip_coef = st.max_grad_norm / (total_norm + 1e-6)
        clip_coef_clamped = torch.clamp(clip_coef, max=1.0)
        g = torch.cat([x.reshape(N, -1) for x in grads], dim=1, out=self._scratch[0])
        g.mul_(clip_coef_clamped[:, None])
        beta1, beta2 = st.betas
        self.exp_avg.lerp_(g, 1 - beta1)
        self.exp_avg_sq.mul_(beta2).addcmul_(g, g, value=1 - beta2)
        denom = torch.sqrt(self.exp_avg_sq, out=self._scratch[1]).div_(adam[1]).add_(st.eps)
        # torch's addcdiv_(exp_avg, denom, value=-step_size), (value * exp_avg) / denom, with the value a tensor
        self.flat.add_(torch.mul(self.exp_avg, adam[0], out=self._scratch[0]).div_(denom))

    # -- state --------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything that decides the agents' future (tensors on the CPU, plain Python otherwise)."""

        def cpu(t):
            return t.detach().cpu().clone()

        np_states = [rs.get_state() for rs in self.np_rngs]
        return dict(
            seeds=list(self.seeds),
            names=list(self._names),
            flat=cpu(self.flat),
            exp_avg=cpu(self.exp_avg),
            exp_avg_sq=cpu(self.exp_avg_sq),
            adam_step=self.adam_step,
            buffer={k: cpu(v) for k, v in self.buffer.items()},
            pos=self.pos,
            last_obs=cpu(self.last_obs),
            last_episode_starts=cpu(self.last_episode_starts),
            num_timesteps=self.num_timesteps,
            total_timesteps=self.total_timesteps,
            progress_remaining=self.progress_remaining,
            n_updates=self.n_updates,
            torch_rng=torch.stack([g.get_state() for g in self.torch_rngs]),
            np_rng_keys=torch.as_tensor(np.stack([s[1] for s in np_states]).astype(np.int64)),
            np_rng_pos=[int(s[2]) for s in np_states],
            np_rng_has_gauss=[int(s[3]) for s in np_states],
            np_rng_cached=[float(s[4]) for s in np_states],
        )

    def load_state_dict(self, sd: dict) -> None:
        """Restore :meth:`state_dict` (the same seeds and parameter layout)."""
        if list(sd["seeds"]) != self.seeds or list(sd["names"]) != self._names:
            raise ValueError("BatchedPPO.load_state_dict: another set of agents or another policy layout")

        def dev(t):
            return t.to(self.device).clone()

        for name in ("flat", "exp_avg", "exp_avg_sq"):  # in place: a captured update keeps its tensors
            getattr(self, name).copy_(sd[name])
        self.adam_step, self.pos, self.n_updates = int(sd["adam_step"]), int(sd["pos"]), int(sd["n_updates"])
        for k, v in sd["buffer"].items():
            self.buffer[k].copy_(v)
        self.last_obs, self.last_episode_starts = dev(sd["last_obs"]), dev(sd["last_episode_starts"])
        self.num_timesteps, self.total_timesteps = int(sd["num_timesteps"]), int(sd["total_timesteps"])
        self.progress_remaining = float(sd["progress_remaining"])
        for g, s in zip(self.torch_rngs, sd["torch_rng"]):
            g.set_state(s.clone())
        keys = sd["np_rng_keys"].numpy().astype(np.uint32)
        for i, rs in enumerate(self.np_rngs):
            rs.set_state(("MT19937", keys[i], sd["np_rng_pos"][i], sd["np_rng_has_gauss"][i], sd["np_rng_cached"][i]))
        self._pending = None

    _PER_AGENT = (
        "seeds",
        "flat",
        "exp_avg",
        "exp_avg_sq",
        "buffer",
        "last_obs",
        "last_episode_starts",
        "torch_rng",
        "np_rng_keys",
        "np_rng_pos",
        "np_rng_has_gauss",
        "np_rng_cached",
    )
    """The :meth:`state_dict` entries with one row per agent (the rest are shared counters and the layout)."""
    _SHARED = ("names", "adam_step", "pos", "num_timesteps", "total_timesteps", "progress_remaining", "n_updates")

    @classmethod
    def select_agents(cls, sd: dict, rows: list[int]) -> dict:
        """The :meth:`state_dict` ``sd`` of only the agents at ``rows`` (in that order): what a
        ``BatchedPPO`` of their seeds loads to go on as those agents. Their streams, parameters,
        moments and buffers are theirs alone; the numbers they then compute equal the full batch's to
        float rounding, not bit for bit (a batched matrix product's rounding depends on how many
        agents it holds: on the CPU, 2 agents taken from 4 give value estimates that can differ in
        the last bit from the first step on). Raises ValueError for rows outside ``sd`` or entries
        this layout does not know."""
        n = len(sd["seeds"])
        bad = [r for r in rows if not 0 <= int(r) < n]
        if bad or not rows:
            raise ValueError(f"BatchedPPO.select_agents: rows {bad or rows} of a state of {n} agents")
        unknown = sorted(set(sd) - set(cls._PER_AGENT) - set(cls._SHARED))
        if unknown:
            raise ValueError(f"BatchedPPO.select_agents: unknown state entries {unknown}")
        idx = [int(r) for r in rows]

        def pick(v):
            if isinstance(v, dict):
                return {k: pick(x) for k, x in v.items()}
            if isinstance(v, torch.Tensor):
                return v[torch.as_tensor(idx)].clone()
            return [v[i] for i in idx]

        return {k: pick(v) if k in cls._PER_AGENT else v for k, v in sd.items()}

    def save(self, path: str | Path) -> None:
        """:meth:`state_dict` to ``path`` atomically (written beside it, then renamed)."""
        from ..rundir.files import atomic_output

        with atomic_output(path) as tmp:
            torch.save(self.state_dict(), tmp)

    def load(self, path: str | Path) -> None:
        """Restore a :meth:`save` file."""
        self.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))

    def sb3_model(self, i: int):
        """Agent ``i`` as SB3's ``PPO`` (its policy parameters, Adam state and timestep count)."""
        model = self.models[i]
        opt = model.policy.optimizer
        with torch.no_grad():
            for p, a, n in zip(model.policy.parameters(), self._offsets, self._sizes):
                p.copy_(self.flat[i, a : a + n].view(p.shape).cpu())
                if self.adam_step:
                    opt.state[p] = dict(
                        step=torch.tensor(float(self.adam_step)),
                        exp_avg=self.exp_avg[i, a : a + n].view(p.shape).cpu().clone(),
                        exp_avg_sq=self.exp_avg_sq[i, a : a + n].view(p.shape).cpu().clone(),
                    )
        for group in opt.param_groups:
            group["lr"] = self.settings.lr_schedule(self.progress_remaining)
        model.num_timesteps = self.num_timesteps
        model._current_progress_remaining = self.progress_remaining
        return model


__all__ = ["BatchedPPO", "PPOSettings", "make_sb3_ppo"]
