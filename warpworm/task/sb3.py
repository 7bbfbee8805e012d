"""Stable-Baselines3 adapter: :class:`SB3WormVecEnv` wraps a task's vector env
(:class:`~warpworm.task.WormReachVectorEnv`, :class:`~warpworm.task.WormCrawlVectorEnv`) as a
``stable_baselines3.common.vec_env.VecEnv``.

- the vector env's readback per step (the reach task's: one packed device-to-host copy); observations
  stay float32;
- SB3's conventions: ``dones = terminated | truncated``; for finished envs only, ``info
  ["terminal_observation"]`` (the last observation; the returned one already starts the next
  episode) and ``info["TimeLimit.truncated"]``, plus the episode record (``distance``,
  ``success_tier``, ``unstable``, ``lambda``, ``strain``, ``force``, ``activation``, ...);
- ``VecMonitor``, ``VecNormalize``, callbacks and ``evaluate_policy`` work on top of it;
- the first reset after ``seed()`` passes the seed on but keeps the muscles' history
  (``keep_muscles``): a training run restores its ceilings itself when it resumes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from .crawl_env import WormCrawlVectorEnv
from .vector_env import WormReachVectorEnv


class OneEnvMethods:
    """The bookkeeping methods of a one-env SB3 ``VecEnv`` whose env is the object itself (attributes
    and methods looked up on it); put it before ``VecEnv`` in the bases."""

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False]


def sb3_infos(infos: dict, terminated: np.ndarray, truncated: np.ndarray) -> list[dict[str, Any]]:
    """Gymnasium vector infos -> SB3's list of per-env dicts: for finished envs only,
    ``terminal_observation``, ``TimeLimit.truncated`` and the episode record."""
    dones = terminated | truncated
    out: list[dict[str, Any]] = [{} for _ in range(len(dones))]
    final = infos.get("final_info", {})
    for i in np.nonzero(dones)[0]:
        info = out[i]
        info["terminal_observation"] = infos["final_obs"][i]
        info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        for key, values in final.items():
            if not key.startswith("_"):
                v = values[i]
                info[key] = v.item() if np.ndim(v) == 0 else v
    return out


class SB3WormVecEnv(VecEnv):
    """The worms of one task's vector env (:class:`WormReachVectorEnv`, :class:`WormCrawlVectorEnv`)
    as an SB3 ``VecEnv``."""

    render_mode = None

    def __init__(self, env: WormReachVectorEnv | WormCrawlVectorEnv):
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs, info = self.env.reset(seed=seed, options={"keep_muscles": True})
        self.reset_infos = [
            {key: values[i] for key, values in info.items() if not key.startswith("_")} for i in range(self.num_envs)
        ]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.env.step(self._actions)
        dones = terminated | truncated
        return obs, rewards.astype(np.float32), dones, sb3_infos(infos, terminated, truncated)

    def close(self) -> None:
        self.env.close()

    # The worms share one simulation: attributes and methods are those of the vector env.
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)


__all__ = ["SB3WormVecEnv", "sb3_infos"]
