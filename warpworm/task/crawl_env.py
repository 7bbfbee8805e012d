"""``WormCrawlVectorEnv``: the crawling task (SPEC section 8) for ``num_envs`` crawling lattice worms
(:mod:`warpworm.crawl`: the paper's worm unclamped, lying on its side on a ground plane with
friction about its heading) stepped together in ONE batched simulation.

Every choice below is ours (the paper has no crawling task); units are SI.

- Worms: :func:`warpworm.crawl.build_crawling_worm` of ``config`` (default
  :func:`~warpworm.crawl.crawl_config`). Every episode starts from the cached settled pose, at rest
  (the model's start pose; a masked reset puts only the worlds it names back there).
- Episode: K = ``control_steps`` actions (default :data:`DEFAULT_CONTROL_STEPS` = 10), each the 42
  activations A in [0, 1] held for T / K, T = ``episode_duration`` (default
  :data:`DEFAULT_EPISODE_DURATION` = 1.0 s), stepped at the config's dt (2e-4 s: 500 substeps per
  action, 5,000 per episode); T / K is rounded to whole substeps (``action_duration`` [s] says what
  is held). ``terminated`` is true at the K-th action, ``truncated`` never.
- Observation (float32), named by ``observation_layout``
  (:class:`~warpworm.task.observation.CrawlObservationLayout`)::

      x_a - c (J x 3) m | v_a (J x 3) m/s | k / K (1) | A_prev (M) | lambda / lambda_0 (M) | f (M, fatigue only)

  the junction positions relative to the junction centroid c and the junction velocities, both in
  the worm's frame (forward, left, up) of that moment (:func:`~warpworm.crawl.body_heading`,
  :func:`~warpworm.crawl.worm_frame`), at the start of the action; the action's index k over K at
  its start (0 at an episode's start, 1 in its ``final_obs``); the previous action (persists
  across episodes, as the reach env's; zero after a seeded reset); the normalised force ceilings;
  with fatigue on, the capacities f at the start.
- Action: Box [0, 1]^M; values outside are clipped to [0, 1] (NaN becomes 0).
- Reward per action (:func:`crawl_reward`): R = dx / u - w mean(A) with dx [m] the displacement of
  the junction centroid over the action along the episode's initial heading h_0 (the settled
  worm's :func:`~warpworm.crawl.body_heading` at the episode's start, in the plane, stored per env as
  ``initial_heading``), u = ``reward_distance_unit`` (default :data:`DEFAULT_REWARD_DISTANCE_UNIT` =
  1e-4 m: a good gait moves ~0.1 mm per 0.1 s action, so rewards are of order 1) and w =
  ``effort_weight`` (default :data:`DEFAULT_EFFORT_WEIGHT` = 0.1) on the action's mean activation.
  The activation is the muscles' metabolic cost (their ATP use scales with the active force,
  here A lambda); the weight keeps any gait that moves forward by more than 0.01 mm per action at
  full activation of every muscle net positive, and breaks ties between gaits of equal distance
  toward the cheaper one. The penalty is on A, not A lambda / lambda_0: a muscle that adaptation
  made stronger costs no more to drive.
  Measured: every muscle alternately on and off for 0.1 s each crawls 1.3 mm forward in a 1 s
  episode (rewards ~1.2 per action), zero activation 0.002 mm (float32, CPU).
- Non-finite worlds: a worm whose state goes non-finite gets R =
  :data:`~warpworm.task.reward.UNSTABLE_REWARD` (-2) for that action, its episode ends and only it
  is reset; the other worms are bitwise unaffected.
- Autoreset: SAME_STEP (Gymnasium 1.x). For envs whose episode ended, ``infos["final_obs"][i]`` is
  the last observation and ``infos["final_info"]`` (masked by ``infos["final_info"]["_<key>"]``)
  the episode's record: ``distance`` [m] (the centroid's displacement along h_0 over the episode;
  NaN if unstable), ``lateral`` [m] (along the left of h_0), ``heading_change`` [rad] (from h_0 to
  the final heading, counter-clockwise seen from above), ``unstable``, ``reward`` (the episode's
  sum), ``lambda`` (the ceilings used, Pa), ``strain`` (largest |strain| per muscle over the
  episode), ``force`` (A lambda per muscle, Pa, the largest over the episode's actions; A f lambda
  with f at the action's start under fatigue), ``activation`` (the mean over the episode's actions)
  and, with fatigue, ``capacity`` (f at the episode's end). The returned observation of such an env
  is already that of its next episode; ``infos["heading"]`` (masked by ``"_heading"``) holds the
  new episode's h_0, as ``reset()``'s info does for every env.
- Adaptation, atrophy, fatigue: as the reach env's (:mod:`.adaptation`, :mod:`warpworm.fatigue`):
  the ceilings of every adaptive env are updated when its episode ends, from the episode's largest
  strain per muscle and largest force over its actions (its mean activation is the use atrophy
  reads); an unstable episode leaves them unchanged. They persist across resets (an unseeded
  ``reset()`` keeps them and A_prev; a seeded one starts a new experiment at lambda_0);
  ``get_state()`` / ``set_state()`` save and restore them (the reach env's own methods).
- Solver: :func:`~warpworm.crawl.crawl_solver`, the one-launch episode kernel wherever one world
  fits it, on the CPU too: measured fastest there for this worm
  (two worlds on a 2-core x86-64 CPU: ~170 us per substep, against ~1,200 us per rod and ~2,300 us
  on the per-element passes); ``solver_path`` picks another (all are bitwise equal on the CPU).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import warp as wp
from gymnasium.vector import AutoresetMode

from ..crawl import UP, body_heading, build_crawling_worm, crawl_solver, junction_centroid, worm_frame
from ..fatigue import MuscleFatigue
from ..kernels import all_kernels
from ..worm import LatticeWormConfig
from .adaptation import Adaptation
from .observation import CrawlObservationLayout
from .reward import UNSTABLE_REWARD
from .single_env import WormReachEnv
from .vector_env import BatchedWormEnv

DEFAULT_CONTROL_STEPS = 10
"""K, actions per episode: with T = 1 s each is held 0.1 s, so a peristaltic cycle of 0.2-0.5 s
spans 2-5 actions and fits the episode several times."""
DEFAULT_EPISODE_DURATION = 1.0
"""T [s]: several peristaltic cycles of 0.2-0.5 s and ~1 mm of crawling per episode for a good gait,
in 5,000 substeps of 2e-4 s, few enough to keep training on the CPU possible."""
DEFAULT_REWARD_DISTANCE_UNIT = 1.0e-4
"""u [m] = 0.1 mm: a good gait moves ~0.1 mm per 0.1 s action, so the distance term is of order 1."""
DEFAULT_EFFORT_WEIGHT = 0.1
"""w [-]: at full activation of every muscle an action must move the worm 0.01 mm forward to pay."""


def crawl_reward(
    forward,
    activation,
    unstable=None,
    distance_unit: float = DEFAULT_REWARD_DISTANCE_UNIT,
    effort_weight: float = DEFAULT_EFFORT_WEIGHT,
) -> np.ndarray:
    """R = dx / u - w mean(A) per env (module docstring): ``forward`` dx [m] ``(W,)``, ``activation``
    A in [0, 1] ``(W, M)``; :data:`~warpworm.task.reward.UNSTABLE_REWARD` where ``unstable`` is true
    or dx is not finite."""
    dx = np.asarray(forward, dtype=np.float64)
    effort = np.mean(np.asarray(activation, dtype=np.float64), axis=-1)
    with np.errstate(invalid="ignore"):
        r = dx / distance_unit - effort_weight * effort
    bad = ~np.isfinite(dx) if unstable is None else (np.asarray(unstable, bool) | ~np.isfinite(dx))
    return np.where(bad, UNSTABLE_REWARD, r)


def _whole(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _positive(name: str, value, unit: str, *, zero: bool = False) -> float:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and (value > 0 or (zero and value == 0))):
        raise ValueError(f"{name} must be a {'non-negative' if zero else 'positive'} finite {unit}, got {value!r}")
    return float(value)


def _flags(value, n: int, name: str) -> np.ndarray:
    """One boolean for every env, or one per env (``(n,)``)."""
    a = np.asarray(value)
    if a.ndim > 1 or (a.ndim == 1 and a.shape[0] != n):
        raise ValueError(f"{name}: one flag for every env or one per env ({n}), got {value!r}")
    return np.broadcast_to(a.astype(bool), (n,)).copy()


def _activations(actions, shape: tuple[int, int]) -> np.ndarray:
    """The actions as activations in [0, 1] (float64), NaN -> 0; a wrong shape raises ValueError."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"actions: expected shape {shape}, got {a.shape}")
    return np.clip(np.nan_to_num(a, nan=0.0), 0.0, 1.0)


def _object_rows(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A ``(W,)`` object array holding row i of ``values`` where ``mask[i]``, else None."""
    out = np.full(len(mask), None, dtype=object)
    for i in np.nonzero(mask)[0]:
        out[i] = values[i].copy()
    return out


def _signed_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle [rad] from in-plane directions ``a`` to ``b`` ``(..., 3)``, counter-clockwise seen from above."""
    return np.arctan2(np.cross(a, b) @ UP, np.sum(a * b, axis=-1))


class WormCrawlVectorEnv(BatchedWormEnv):
    """The crawling task over ``num_envs`` crawling worms in one batched simulation (module docstring).

    Args:
        num_envs: number of worms (>= 1).
        adaptive: per env (a sequence of ``num_envs``) or for all: muscle adaptation on/off.
        device: Warp device, ``"cpu"`` or ``"cuda:0"``...
        dtype: simulation precision (float32 default).
        control_steps: actions per episode K (default :data:`DEFAULT_CONTROL_STEPS`).
        episode_duration: T [s] (default, and for None: :data:`DEFAULT_EPISODE_DURATION`); T / K
            must be at least one substep.
        dt: substep [s] (default: the config's, 2e-4 s; the settled pose is always the config's,
            settled at its dt).
        reward_distance_unit: u [m] of the reward's distance term dx / u (default
            :data:`DEFAULT_REWARD_DISTANCE_UNIT`).
        effort_weight: w [-] on the action's mean activation (>= 0; default :data:`DEFAULT_EFFORT_WEIGHT`).
        config: a crawling :class:`~warpworm.worm.LatticeWormConfig` (default:
            :func:`~warpworm.crawl.crawl_config`).
        seed: seeds ``np_random`` (the task itself draws nothing; also settable through
            ``reset(seed=...)``, which starts a new experiment).
        solver_path: how the physics is stepped (:class:`~warpworm.RodSolver`'s ``path``; default:
            the episode kernel where one world fits it, else the device's default).
            ``env.solver.path`` and ``env.solver.path_reason`` say what ran and why.
        atrophy: atrophy from disuse between episodes (off by default; rate and floor from the config).
        fatigue: muscle fatigue within and between episodes (off by default; times and rest interval
            from the config, :mod:`warpworm.fatigue`); adds f to the observation.

    Attributes (besides the reach env's ``ceilings`` [Pa], ``prev_action``, ``capacity``,
    ``episodes_done``, ``adaptive``, ``worm``, ``solver``, ``state``, ``control``):
        initial_heading: h_0 of each env's current episode, ``(num_envs, 3)`` unit vectors [lab].
        action_duration: the time each action is held [s] (T / K in whole substeps).
        observation_layout: the observation's slices (:class:`~warpworm.task.observation.CrawlObservationLayout`).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        adaptive=True,
        device: str = "cpu",
        dtype: str = "float32",
        control_steps: int = DEFAULT_CONTROL_STEPS,
        episode_duration: float | None = DEFAULT_EPISODE_DURATION,
        dt: float | None = None,
        reward_distance_unit: float = DEFAULT_REWARD_DISTANCE_UNIT,
        effort_weight: float = DEFAULT_EFFORT_WEIGHT,
        config: LatticeWormConfig | None = None,
        seed: int | None = None,
        solver_path: str | None = None,
        atrophy: bool = False,
        fatigue: bool = False,
    ):
        self.num_envs = _whole("num_envs", num_envs)
        self.control_steps = _whole("control_steps", control_steps)
        duration = DEFAULT_EPISODE_DURATION if episode_duration is None else episode_duration
        self.episode_duration = _positive("episode_duration", duration, "time [s]")
        self.reward_distance_unit = _positive("reward_distance_unit", reward_distance_unit, "length [m]")
        self.effort_weight = _positive("effort_weight", effort_weight, "weight", zero=True)
        self.adaptive = _flags(adaptive, self.num_envs, "adaptive")
        self.worm = build_crawling_worm(config, num_worlds=self.num_envs, device=device, dtype=dtype)
        cfg = self.config = self.worm.config
        model = self.worm.model
        self.device = model.device
        self.fatigue = MuscleFatigue.from_config(cfg) if fatigue else None
        self.solver = crawl_solver(self.worm, solver_path, dt=dt, fatigue=self.fatigue)
        per_action = self.episode_duration / self.control_steps
        self.substeps_per_action = int(round(per_action / self.solver.dt))
        if self.substeps_per_action < 1:
            raise ValueError(
                f"episode_duration / control_steps = {per_action:.3g} s is shorter than one substep "
                f"(dt = {self.solver.dt:.3g} s): lengthen the episode or take fewer actions"
            )
        self.action_duration = self.substeps_per_action * self.solver.dt
        self.adaptation = Adaptation.from_config(cfg, atrophy=atrophy)
        self.lambda0 = cfg.force_ceiling
        M, J = self.worm.muscle_count, len(self.worm.junctions)
        self.muscle_count, self.junction_count = M, J
        self.observation_layout = CrawlObservationLayout(J, M, fatigue=self.fatigue is not None)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.observation_layout.size,), np.float32)
        self.single_action_space = gym.spaces.Box(0.0, 1.0, (M,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        # device state and control, allocated once
        self.state, self.control = model.state(), model.control()
        self._reset_mask = wp.zeros(self.num_envs, dtype=wp.int32, device=self.device)
        self._fatigue_kernels = all_kernels(model.dtype).fatigue
        self._ceilings_on_device = None
        # the start pose (every episode's), as read back from a reset world
        start = self.state.positions()[:1].astype(np.float64)
        self._start_heading = body_heading(self.worm, start)[0]
        self._start_centroid = junction_centroid(self.worm, start)[0]
        self._start_positions = self._in_worm_frame(start, np.zeros_like(start))[0][0]
        # host-side task state: the muscles' history (outlives episodes) ...
        self.ceilings = np.full((self.num_envs, M), self.lambda0)
        self.prev_action = np.zeros((self.num_envs, M))
        self.capacity = np.ones((self.num_envs, M))  # host copy of state.muscle_capacity (fatigue)
        self._capacity_restored = False  # set_state restored the capacities the next episode starts with
        self.episodes_done = np.zeros(self.num_envs, dtype=np.int64)
        # ... and the episode's
        self._step_in_episode = np.zeros(self.num_envs, dtype=np.int64)
        self._episode_force = np.zeros((self.num_envs, M))
        self._episode_use = np.zeros((self.num_envs, M))  # sum of the episode's activations
        self._episode_reward = np.zeros(self.num_envs)
        self.initial_heading = np.tile(self._start_heading, (self.num_envs, 1))  # h_0 per env
        self._episode_start = np.tile(self._start_centroid, (self.num_envs, 1))  # centroid at the episode's start
        self._centroid = self._episode_start.copy()  # centroid at the action's start
        self.np_random = np.random.default_rng(seed)
        self._obs = np.zeros((self.num_envs, self.observation_layout.size), dtype=np.float32)
        self._observe(np.ones(self.num_envs, bool))

    # ------------------------------------------------------------ helpers
    def _in_worm_frame(self, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """From node positions and velocities ``(n, nodes, 3)``: the junction positions relative to
        their centroid and the junction velocities in the worm's frame, flattened ``(n, 3 J)``
        [m, m/s], and the heading ``(n, 3)``."""
        with np.errstate(invalid="ignore", over="ignore"):
            heading = body_heading(self.worm, x)
            frame = worm_frame(heading)
            jx, jv = self.worm.junction_points(x), self.worm.junction_points(v)
            rel = jx - jx.mean(axis=-2, keepdims=True)
            n = len(x)
            return (
                np.einsum("nij,nkj->nki", frame, rel).reshape(n, -1),
                np.einsum("nij,nkj->nki", frame, jv).reshape(n, -1),
                heading,
            )

    def _reset_worlds(self, mask: np.ndarray, *, rest: bool = True) -> None:
        """The reach env's masked reset (worlds back to the start pose, the episode's records cleared,
        the rest between episodes under fatigue), then this task's episode records."""
        super()._reset_worlds(mask, rest=rest)
        self._episode_reward[mask] = 0.0
        self.initial_heading[mask] = self._start_heading
        self._episode_start[mask] = self._start_centroid
        self._centroid[mask] = self._start_centroid

    def _read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Node positions and velocities ``(W, nodes, 3)`` [m, m/s], the strain record ``(W, M)``
        and the non-finite flags ``(W,)``, as float64 copies."""
        s = self.state
        x = np.array(s.positions(), dtype=np.float64)
        v = np.array(s.velocities(), dtype=np.float64)
        return x, v, np.array(s.muscle_strains(), dtype=np.float64), s.nonfinite_worlds()

    def _observe(self, rows: np.ndarray, x: np.ndarray | None = None, v: np.ndarray | None = None):
        """Write the observation of the envs in the boolean mask ``rows`` into ``self._obs``: the
        start pose at rest where ``x`` is None, else from node positions ``x`` and velocities ``v``."""
        at = self.observation_layout
        idx = np.nonzero(rows)[0]
        if x is None:
            self._obs[idx, at.positions] = self._start_positions
            self._obs[idx, at.velocities] = 0.0
        else:
            self._obs[idx, at.positions], self._obs[idx, at.velocities], _ = self._in_worm_frame(x[idx], v[idx])
        muscles = [
            (at.phase, (self._step_in_episode[idx] / self.control_steps)[:, None]),
            (at.previous_activation, self.prev_action[idx]),
            (at.ceilings, self.ceilings[idx] / self.lambda0),
            (at.capacity, self.capacity[idx]),
        ]
        for where, values in muscles:
            if where is not None:
                self._obs[idx, where] = values

    def _heading_info(self, mask: np.ndarray) -> dict:
        return {"heading": self.initial_heading.copy(), "_heading": mask.copy()}

    # ---------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a new episode in every env (every worm back at the settled pose, at rest).

        The muscles' history (ceilings, previous action, capacities) is kept by an unseeded reset
        and restarted (lambda_0, A_prev = 0, f = 1) by a seeded one, which starts a new experiment
        so that the same seed gives the same trajectory. ``options`` may force either:
        ``{"reset_muscles": True}`` or ``{"keep_muscles": True}``. The info holds each env's
        initial heading (``"heading"``, ``(num_envs, 3)``)."""
        options = options or {}
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        if options.get("reset_muscles") or (seed is not None and not options.get("keep_muscles")):
            self._new_experiment()
        everyone = np.ones(self.num_envs, bool)
        self._reset_worlds(everyone, rest=not self._capacity_restored)  # restored capacities have had their rest
        self._capacity_restored = False
        self._observe(everyone)
        return self._obs.copy(), self._heading_info(everyone)

    def _new_experiment(self) -> None:
        self.ceilings[:] = self.lambda0
        self.prev_action[:] = 0.0
        if self.fatigue is not None:
            self.state.reset_muscle_capacity()

    def step(self, actions):
        """Hold ``actions`` ``(num_envs, M)`` for T / K in every env (module docstring)."""
        a = _activations(actions, (self.num_envs, self.muscle_count))
        x, v, strain, unstable = self._hold(a)
        with np.errstate(invalid="ignore", over="ignore"):
            centroid = junction_centroid(self.worm, x)
            unstable = unstable | ~np.all(np.isfinite(centroid), axis=1)
            forward = np.sum((centroid - self._centroid) * self.initial_heading, axis=1)
        rewards = crawl_reward(forward, a, unstable, self.reward_distance_unit, self.effort_weight)
        self._episode_reward += rewards
        self._centroid = centroid
        ended = unstable | (self._step_in_episode >= self.control_steps)
        everyone = np.ones(self.num_envs, bool)
        self._observe(everyone, x, v)
        infos: dict = {}
        if ended.any():
            infos.update(self._end_episodes(ended, unstable, x, strain))
        return self._obs.copy(), rewards, ended.copy(), np.zeros(self.num_envs, bool), infos

    def _hold(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Hold activations ``a`` for one action, as the reach env's step does (the episode's force
        and use records, the capacities under fatigue, the action count, A_prev); :meth:`_read` after."""
        self.control.set_activations(a)
        self._upload_ceilings()
        produced = a * self.ceilings if self.fatigue is None else a * self.capacity * self.ceilings
        self._episode_force = np.maximum(self._episode_force, produced)
        self._episode_use += a
        self._simulate_action()
        if self.fatigue is not None:
            self.capacity = self.state.muscle_capacities().astype(np.float64)
        self._step_in_episode += 1
        self.prev_action = a
        return self._read()

    def _end_episodes(self, ended: np.ndarray, unstable: np.ndarray, x: np.ndarray, strain: np.ndarray) -> dict:
        """The record and last observation of the episodes in ``ended``; then adapt their ceilings,
        reset their worlds and observe their next episodes' start."""
        h0 = self.initial_heading
        with np.errstate(invalid="ignore", over="ignore"):
            moved = self._centroid - self._episode_start
            heading_change = _signed_angle(h0, body_heading(self.worm, x))
        left = worm_frame(h0)[:, 1]
        nan = np.where(unstable, np.nan, 0.0)  # the record of an unstable episode's motion is NaN
        use = self._episode_use / np.maximum(self._step_in_episode, 1)[:, None]
        record = dict(
            distance=np.sum(moved * h0, axis=1) + nan,
            lateral=np.sum(moved * left, axis=1) + nan,
            heading_change=heading_change + nan,
            unstable=unstable.copy(),
            reward=self._episode_reward.copy(),
            **{"lambda": self.ceilings.copy()},
            strain=strain,
            force=self._episode_force.copy(),
            activation=use,
        )
        if self.fatigue is not None:
            record["capacity"] = self.capacity.copy()
        infos = dict(
            final_obs=_object_rows(self._obs, ended),
            _final_obs=ended.copy(),
            final_info={**record, **{f"_{key}": ended.copy() for key in record}},
        )
        self.ceilings = self.adaptation.update(
            self.ceilings, strain, self._episode_force, use=use, adaptive=self.adaptive & ended, stable=~unstable
        )
        self.episodes_done += ended
        self._reset_worlds(ended)
        self._observe(ended)
        return {**infos, **self._heading_info(ended)}


class WormCrawlEnv(gym.Env):
    """The crawling task for a single worm (the vector env with one world); takes the keyword
    arguments of :class:`WormCrawlVectorEnv` (``adaptive`` one flag)."""

    metadata = {"render_modes": []}

    def __init__(self, *, adaptive: bool = True, **kwargs):
        self.vector = WormCrawlVectorEnv(1, adaptive=[adaptive], **kwargs)
        self.observation_space = self.vector.single_observation_space
        self.action_space = self.vector.single_action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.vector.reset(seed=seed, options=options)
        return obs[0], {"heading": info["heading"][0]}

    # the reach env's single-worm step (its final_info per key, final_obs) and ceilings, as they are
    step = WormReachEnv.step
    ceilings = WormReachEnv.ceilings


__all__ = [
    "DEFAULT_CONTROL_STEPS",
    "DEFAULT_EFFORT_WEIGHT",
    "DEFAULT_EPISODE_DURATION",
    "DEFAULT_REWARD_DISTANCE_UNIT",
    "WormCrawlEnv",
    "WormCrawlVectorEnv",
    "crawl_reward",
]
