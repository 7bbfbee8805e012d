"""``WormReachVectorEnv``: the paper's reaching task for ``num_envs`` lattice worms stepped together in
ONE batched simulation.

Episode (default, the paper's): the agent picks the activations A in [0, 1]^42 once; they are held
for T seconds from the rest state; the reward is read at the end and the episode ends
(``terminated``). With ``control_steps=K`` (beyond the paper) an episode is K actions, each held
for T / K, the reward (zero before) comes with the last one.

- Observation (float32): ``[x_a (J x 3) m, v_a (J x 3) m/s, A_prev (M), lambda / lambda_0 (M),
  x_t (3) m]`` -- junction positions and velocities at the start of the action (the rest shape
  and zero at an episode's start), the previous action (persists across episodes: with one
  action per episode it is the previous episode's), the normalised ceilings and the target;
  with fatigue on, followed by the muscles' capacities f (M) at the start of the action. The
  env's ``observation_layout`` (:class:`.observation.ObservationLayout`) names each slice.
- Action: Box [0, 1]^M; values outside are clipped to [0, 1] (NaN becomes 0).
- Reward: R = -n^2 + phi(n) with n = |x_terminus - x_target| [m], phi = 2.0 (n < d), 0.5
  (d <= n < 2d), else 0, d = 1 mm; a worm that goes non-finite gets R = -2, its episode ends and
  only that worm is reset (the others are bitwise unaffected).
- Autoreset: SAME_STEP (Gymnasium 1.x). For envs whose episode ended, ``infos["final_obs"][i]``
  is the last observation and ``infos["final_info"]`` holds the episode's record (masked by
  ``infos["final_info"]["_<key>"]``): ``distance`` [m], ``success_tier`` (2/1/0), ``unstable``,
  ``reward``, ``lambda`` (ceilings used, Pa), ``strain`` (largest |strain| per muscle),
  ``force`` (A lambda per muscle, Pa; the largest over the episode's actions), ``activation``,
  ``terminus`` [m]. The returned observation of such an env is already that of the next episode.
- Fatigue (off by default; :mod:`warpworm.fatigue`): each muscle's tension is A f lambda pi r^2,
  its capacity f falling with use and recovering with rest within every substep, and recovering
  at rest over the config's ``rest_interval`` between episodes; f starts at 1 with every new
  experiment and persists across episodes like the ceilings. The episode's record then also holds
  ``capacity`` (f at the episode's end), and ``force`` is A f lambda with f at the action's start.
- Adaptation (:mod:`.adaptation`) runs for every adaptive env when its episode ends; the ceilings
  persist across resets (an unseeded ``reset()`` keeps them and ``A_prev``; a seeded one starts
  a new experiment at lambda_0); ``get_state()`` / ``set_state()`` save and restore them.
- Targets per env: a corner number 1-8, an explicit point (3,) [m], or ``"random"`` (uniform in the
  targets' box, drawn per episode from the env's seeded generator).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import warp as wp
from gymnasium.vector import AutoresetMode, VectorEnv

from ..fatigue import MuscleFatigue
from ..kernels import all_kernels
from ..model import upload
from ..worm import LatticeWormConfig, build_lattice_worm
from .adaptation import Adaptation
from .observation import ObservationLayout
from .reward import SUCCESS_RADIUS, reach_reward, success_tier


def _per_env(value, n: int, name: str) -> list:
    if (
        isinstance(value, (list, tuple))
        and len(value) == n
        and not (name == "targets" and len(value) == 3 and all(isinstance(v, (float, np.floating)) for v in value))
    ):
        return list(value)
    if isinstance(value, np.ndarray) and value.ndim == 2:
        if value.shape != (n, 3):
            raise ValueError(f"{name}: expected shape ({n}, 3), got {value.shape}")
        return list(value)
    return [value] * n


class BatchedWormEnv(VectorEnv):
    """What the lattice-worm tasks share, over ``num_envs`` worms in one batched simulation: the
    ceilings' upload, the masked reset (worlds back to the model's start pose, the episode's muscle
    records cleared, the rest between episodes under fatigue), an action's substeps with optional
    frame sampling, and the save/restore of the task state that outlives episodes. A subclass sets
    up ``worm``, ``solver``, ``state``, ``control``, ``ceilings``, ``prev_action``,
    ``episodes_done``, ``adaptive``, ``fatigue`` and the per-episode records these read."""

    def _upload_ceilings(self) -> None:
        if self._ceilings_on_device is None or not np.array_equal(self._ceilings_on_device, self.ceilings):
            self.control.set_force_ceilings(self.ceilings)
            self._ceilings_on_device = self.ceilings.copy()

    def _reset_worlds(self, mask: np.ndarray, *, rest: bool = True) -> None:
        if mask.any():
            upload(self._reset_mask, mask.astype(np.int32))
            self.worm.model.reset_worlds(self.state, self._reset_mask)
            if self.fatigue is not None and rest:  # the rest between two episodes
                scalar = self.worm.model.types.scalar
                wp.launch(
                    self._fatigue_kernels.rest_capacity,
                    dim=(self.num_envs, self.muscle_count),
                    device=self.device,
                    inputs=[
                        self._reset_mask,
                        scalar(self.fatigue.rest_interval),
                        scalar(1.0 / self.fatigue.recovery_time),
                        self.state.muscle_capacity,
                    ],
                )
                self.capacity = self.state.muscle_capacities().astype(np.float64)
        self._step_in_episode[mask] = 0
        self._episode_force[mask] = 0.0
        self._episode_use[mask] = 0.0

    def _simulate_action(self) -> None:
        hook = getattr(self, "_frame_hook", None)
        if hook is None:
            self.solver.step(self.state, self.control, self.substeps_per_action)
            return
        stride, on_frame = hook
        done = 0
        while done < self.substeps_per_action:
            k = min(stride, self.substeps_per_action - done)
            self.solver.step(self.state, self.control, k)
            done += k
            on_frame(self, done * self.solver.dt)

    def step_recorded(self, actions, frame_stride: int, on_frame):
        """:meth:`step`, calling ``on_frame(env, t)`` every ``frame_stride`` substeps during the
        action (t [s] since the action began; ``env.state`` holds that moment). The physics is
        the same as :meth:`step`'s up to rounding (the substeps run in shorter launches)."""
        if not isinstance(frame_stride, (int, np.integer)) or frame_stride < 1:
            raise ValueError(f"frame_stride must be an integer >= 1 substeps, got {frame_stride!r}")
        self._frame_hook = (int(frame_stride), on_frame)
        try:
            return self.step(actions)
        finally:
            self._frame_hook = None

    def get_state(self) -> dict:
        """The task state that outlives episodes: ceilings [Pa], previous action, episode counts
        and, with fatigue on, the muscles' capacities."""
        state = dict(
            ceilings=self.ceilings.copy(),
            prev_action=self.prev_action.copy(),
            episodes_done=self.episodes_done.copy(),
            adaptive=self.adaptive.copy(),
        )
        if self.fatigue is not None:
            state["capacity"] = self.state.muscle_capacities().astype(np.float64)
        return state

    def set_state(self, state: dict) -> None:
        """Restore what :meth:`get_state` returned (shapes are checked); call ``reset()`` after. With
        fatigue on, the capacities are those the next episode starts with (:meth:`get_state` after
        an episode holds them after the rest): the ``reset()`` that follows does not rest them again."""
        lam = np.asarray(state["ceilings"], dtype=np.float64)
        if lam.shape != self.ceilings.shape or not np.all(np.isfinite(lam)) or np.any(lam < 0):
            raise ValueError(f"ceilings: expected {self.ceilings.shape} finite values >= 0 Pa, got {lam.shape}")
        act = np.asarray(state.get("prev_action", np.zeros_like(lam)), dtype=np.float64)
        if act.shape != self.prev_action.shape:
            raise ValueError(f"prev_action: expected shape {self.prev_action.shape}, got {act.shape}")
        self.ceilings = lam.copy()
        self.prev_action = np.clip(act, 0.0, 1.0)
        if "episodes_done" in state:
            self.episodes_done = np.asarray(state["episodes_done"], dtype=np.int64).copy()
        if self.fatigue is not None and "capacity" in state:
            cap = np.asarray(state["capacity"], dtype=np.float64)
            if cap.shape != self.ceilings.shape or not np.all((cap > 0) & (cap <= 1)):
                raise ValueError(f"capacity: expected {self.ceilings.shape} values in (0, 1], got {cap.shape}")
            upload(self.state.muscle_capacity, cap)
            self.capacity = self.state.muscle_capacities().astype(np.float64)
            self._capacity_restored = True

    def close(self, **kwargs) -> None:
        pass


class WormReachVectorEnv(BatchedWormEnv):
    """The reaching task over ``num_envs`` worms in one batched simulation (module docstring).

    Args:
        num_envs: number of worms (>= 1).
        targets: per env (list) or for all: corner 1-8, a point ``(3,)`` [m], or ``"random"``.
        adaptive: per env (list) or for all: muscle adaptation on/off.
        device: Warp device, ``"cpu"`` or ``"cuda:0"``...
        dtype: simulation precision (float32 default).
        control_steps: actions per episode K (1 = the paper).
        episode_duration: T [s] (default: the worm config's, measured).
        dt: substep [s] (default: the worm config's).
        reward_radius: d [m] (1 mm).
        reward_distance_unit: u [m] of the reward's distance term -(n / u)^2 (1 m: the paper's;
            :func:`~warpworm.task.reward.reach_reward`).
        config: a :class:`~warpworm.worm.LatticeWormConfig` (default: the bundled one).
        seed: seed for random targets (also settable through ``reset(seed=...)``).
        atrophy: atrophy from disuse between episodes (off by default; see
            :mod:`warpworm.task.adaptation`; its rate and floor come from the config).
        solver_path: how the physics is stepped (:class:`~warpworm.RodSolver`'s ``path``; default:
            the device's, the one-launch episode kernel on CUDA). ``env.solver.path_reason`` says why.
        fatigue: muscle fatigue within and between episodes (off by default; its times and the rest
            interval come from the config, see :mod:`warpworm.fatigue`); adds f to the observation.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        targets=1,
        adaptive=True,
        device: str = "cpu",
        dtype: str = "float32",
        control_steps: int = 1,
        episode_duration: float | None = None,
        dt: float | None = None,
        reward_radius: float = SUCCESS_RADIUS,
        config: LatticeWormConfig | None = None,
        seed: int | None = None,
        solver_path: str | None = None,
        atrophy: bool = False,
        fatigue: bool = False,
        reward_distance_unit: float = 1.0,
    ):
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not isinstance(control_steps, (int, np.integer)) or control_steps < 1:
            raise ValueError(f"control_steps must be an integer >= 1, got {control_steps!r}")
        if not (reward_radius > 0 and math.isfinite(reward_radius)):
            raise ValueError(f"reward_radius must be a positive length [m], got {reward_radius!r}")
        if not (reward_distance_unit > 0 and math.isfinite(reward_distance_unit)):
            raise ValueError(f"reward_distance_unit must be a positive length [m], got {reward_distance_unit!r}")
        self.num_envs = int(num_envs)
        self.worm = build_lattice_worm(config, num_worlds=self.num_envs, device=device, dtype=dtype)
        cfg = self.worm.config
        self.config = cfg
        self.device = self.worm.model.device
        self.control_steps = int(control_steps)
        self.episode_duration = cfg.episode_duration if episode_duration is None else float(episode_duration)
        self.fatigue = MuscleFatigue.from_config(cfg) if fatigue else None
        self.solver = self.worm.solver(dt, path=solver_path, fatigue=self.fatigue)
        self.substeps_per_action = max(1, int(round(self.episode_duration / self.control_steps / self.solver.dt)))
        self.reward_radius = float(reward_radius)
        self.reward_distance_unit = float(reward_distance_unit)
        self.adaptation = Adaptation.from_config(cfg, atrophy=atrophy)
        self.lambda0 = cfg.force_ceiling
        M, J = self.worm.muscle_count, len(self.worm.junctions)
        self.muscle_count, self.junction_count = M, J
        self._target_spec = [self._check_target(t) for t in _per_env(targets, self.num_envs, "targets")]
        self.adaptive = np.array([bool(a) for a in _per_env(adaptive, self.num_envs, "adaptive")])
        self.observation_layout = ObservationLayout(J, M, fatigue=self.fatigue is not None)
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.observation_layout.size,), np.float32)
        self.single_action_space = gym.spaces.Box(0.0, 1.0, (M,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        # device state, control and buffers: allocated once, overwritten in place
        model = self.worm.model
        self.state, self.control = model.state(), model.control()
        self._reset_mask = wp.zeros(self.num_envs, dtype=wp.int32, device=self.device)
        self._readback = wp.zeros((self.num_envs, 6 * J + M + 1), dtype=model.types.scalar, device=self.device)
        self._junction_a, self._junction_b = (
            wp.array(n, dtype=wp.int32, device=self.device) for n in self.worm.junction_nodes
        )
        self._pack = all_kernels(model.dtype).episode.pack_readback
        self._rest_junctions = np.array([j.rest_position for j in self.worm.junctions])
        self._top = np.array(self.worm.terminus_junctions)
        # host-side task state
        self.ceilings = np.full((self.num_envs, M), self.lambda0)
        self.prev_action = np.zeros((self.num_envs, M))
        self.targets = np.zeros((self.num_envs, 3))
        self._step_in_episode = np.zeros(self.num_envs, dtype=np.int64)
        self._episode_force = np.zeros((self.num_envs, M))
        self._episode_use = np.zeros((self.num_envs, M))  # sum of the episode's activations (atrophy)
        self.capacity = np.ones((self.num_envs, M))  # host copy of state.muscle_capacity (fatigue)
        self._capacity_restored = False  # set_state restored the capacities the next episode starts with
        self._fatigue_kernels = all_kernels(model.dtype).fatigue
        self._ceilings_on_device = None
        self.episodes_done = np.zeros(self.num_envs, dtype=np.int64)
        self.np_random = np.random.default_rng(seed)
        self._obs = np.zeros((self.num_envs, self.observation_layout.size), dtype=np.float32)
        self._draw_targets(np.ones(self.num_envs, bool))

    # ------------------------------------------------------------ helpers
    def _check_target(self, t):
        if isinstance(t, str):
            if t != "random":
                raise ValueError(f"targets: unknown target {t!r} (corner 1-8, a point (3,) in m, or 'random')")
            return t
        if isinstance(t, (int, np.integer)):
            if not 1 <= int(t) <= len(self.worm.targets):
                raise ValueError(f"targets: corner must be 1..{len(self.worm.targets)}, got {t}")
            return int(t)
        p = np.asarray(t, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"targets: a point must be 3 finite numbers [m], got {t!r}")
        return p

    def _draw_targets(self, mask: np.ndarray) -> None:
        lo, hi = self.worm.targets.min(axis=0), self.worm.targets.max(axis=0)
        for i in np.nonzero(mask)[0]:
            spec = self._target_spec[i]
            if isinstance(spec, str):
                self.targets[i] = self.np_random.uniform(lo, hi)
            elif isinstance(spec, int):
                self.targets[i] = self.worm.targets[spec - 1]
            else:
                self.targets[i] = spec

    def _read(self):
        """One device-to-host copy: junction x, v; strain record; non-finite flag."""
        wp.launch(
            self._pack,
            dim=(self.num_envs, self.junction_count + self.muscle_count + 1),
            device=self.device,
            inputs=[
                self._junction_a,
                self._junction_b,
                self.state.x,
                self.state.v,
                self.state.muscle_strain_max,
                self.state.nonfinite,
                self._readback,
            ],
        )
        data = np.array(self._readback.numpy(), dtype=np.float64, copy=True)
        J, M = self.junction_count, self.muscle_count
        jx = data[:, : 3 * J].reshape(-1, J, 3)
        jv = data[:, 3 * J : 6 * J].reshape(-1, J, 3)
        return jx, jv, data[:, 6 * J : 6 * J + M], data[:, 6 * J + M] != 0

    def _observe(self, rows: np.ndarray, jx: np.ndarray | None, jv: np.ndarray | None) -> None:
        """Write the observation of the envs in the boolean mask ``rows`` into ``self._obs``:
        the rest shape and zero velocity where ``jx`` is None, else the read-back junctions."""
        at = self.observation_layout
        idx = np.nonzero(rows)[0]
        if jx is None:
            self._obs[idx, at.positions] = self._rest_junctions.reshape(-1)
            self._obs[idx, at.velocities] = 0.0
        else:
            self._obs[idx, at.positions] = jx[idx].reshape(len(idx), -1)
            self._obs[idx, at.velocities] = jv[idx].reshape(len(idx), -1)
        self._obs[idx, at.previous_activation] = self.prev_action[idx]
        self._obs[idx, at.ceilings] = self.ceilings[idx] / self.lambda0
        self._obs[idx, at.target] = self.targets[idx]
        if at.capacity is not None:
            self._obs[idx, at.capacity] = self.capacity[idx]

    # ---------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a new episode in every env (all worms back at rest).

        The muscles' history (ceilings, previous action) is kept by an unseeded reset -- the
        muscle remembers -- and restarted (lambda_0, A_prev = 0) by a seeded one, which starts a
        new experiment so that the same seed gives the same trajectory. ``options`` may force
        either: ``{"reset_muscles": True}`` or ``{"keep_muscles": True}``."""
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        options = options or {}
        if options.get("reset_muscles") or (seed is not None and not options.get("keep_muscles")):
            self.ceilings[:] = self.lambda0
            self.prev_action[:] = 0.0
            if self.fatigue is not None:
                self.state.reset_muscle_capacity()
        everyone = np.ones(self.num_envs, bool)
        self._reset_worlds(everyone, rest=not self._capacity_restored)  # restored capacities have had their rest
        self._capacity_restored = False
        self._draw_targets(everyone)
        self._observe(everyone, None, None)
        return self._obs.copy(), {"target": self.targets.copy(), "_target": everyone.copy()}

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, self.muscle_count):
            raise ValueError(f"actions: expected shape ({self.num_envs}, {self.muscle_count}), got {a.shape}")
        a = np.clip(np.nan_to_num(a, nan=0.0), 0.0, 1.0)
        self.control.set_activations(a)
        self._upload_ceilings()
        produced = a * self.ceilings if self.fatigue is None else a * self.capacity * self.ceilings
        self._episode_force = np.maximum(self._episode_force, produced)
        self._episode_use += a
        self._simulate_action()
        jx, jv, strain, unstable = self._read()
        if self.fatigue is not None:
            self.capacity = self.state.muscle_capacities().astype(np.float64)
        self._step_in_episode += 1
        self.prev_action = a
        ended = unstable | (self._step_in_episode >= self.control_steps)
        terminus = jx[:, self._top].mean(axis=1)
        distance = np.linalg.norm(terminus - self.targets, axis=1)
        distance[unstable] = np.nan
        rewards = np.where(ended, reach_reward(distance, self.reward_radius, unstable, self.reward_distance_unit), 0.0)
        infos: dict = {}
        everyone = np.ones(self.num_envs, bool)
        if ended.any():
            self._observe(everyone, jx, jv)
            final_obs = self._obs.copy()
            record = dict(
                distance=distance,
                success_tier=success_tier(distance, self.reward_radius),
                unstable=unstable.copy(),
                reward=rewards.copy(),
                **{"lambda": self.ceilings.copy()},
                strain=strain,
                force=self._episode_force.copy(),
                activation=a.copy(),
                terminus=terminus,
                target=self.targets.copy(),
            )
            if self.fatigue is not None:
                record["capacity"] = self.capacity.copy()
            mask = ended.copy()
            infos["final_obs"] = np.array(
                [final_obs[i] if mask[i] else None for i in range(self.num_envs)], dtype=object
            )
            infos["_final_obs"] = mask
            infos["final_info"] = {**record, **{f"_{k}": mask.copy() for k in record}}
            use = self._episode_use / np.maximum(self._step_in_episode, 1)[:, None]
            self.ceilings = self.adaptation.update(
                self.ceilings, strain, self._episode_force, use=use, adaptive=self.adaptive & ended, stable=~unstable
            )
            self.episodes_done += ended
            self._reset_worlds(ended)
            self._draw_targets(ended)
            self._observe(ended, None, None)
            infos["target"], infos["_target"] = self.targets.copy(), ended.copy()
        ongoing = ~ended
        if ongoing.any():
            self._observe(ongoing, jx, jv)
        return self._obs.copy(), rewards, ended.copy(), np.zeros(self.num_envs, bool), infos


__all__ = ["BatchedWormEnv", "WormReachVectorEnv"]
