"""``WormReachEnv``: one lattice worm as a plain ``gymnasium.Env`` (the vector env with one world)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from .vector_env import WormReachVectorEnv


class WormReachEnv(gym.Env):
    """The reaching task for a single worm; takes the keyword arguments of
    :class:`~warpworm.task.WormReachVectorEnv` (``target`` instead of ``targets``)."""

    metadata = {"render_modes": []}

    def __init__(self, *, target=1, adaptive: bool = True, **kwargs):
        self.vector = WormReachVectorEnv(1, targets=[target], adaptive=[adaptive], **kwargs)
        self.observation_space = self.vector.single_observation_space
        self.action_space = self.vector.single_action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.vector.reset(seed=seed, options=options)
        return obs[0], {"target": info["target"][0]}

    def step(self, action):
        obs, rew, term, trunc, infos = self.vector.step(np.asarray(action, dtype=np.float64)[None])
        info = {}
        if "final_info" in infos:
            info = {
                k: (v[0].item() if np.ndim(v[0]) == 0 else v[0])
                for k, v in infos["final_info"].items()
                if not k.startswith("_")
            }
            info["final_obs"] = infos["final_obs"][0]
        return obs[0], float(rew[0]), bool(term[0]), bool(trunc[0]), info

    @property
    def ceilings(self) -> np.ndarray:
        """This worm's force ceilings [Pa], ``(muscles,)``."""
        return self.vector.ceilings[0]
