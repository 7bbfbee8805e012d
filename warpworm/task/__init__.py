"""The reaching task: rewards, muscle adaptation, Gymnasium environments and the
Stable-Baselines3 adapter. Physics lives in the rest of :mod:`warpworm`; nothing here steps rods.

Registered ids (on ``import warpworm``):

- ``warpworm/LatticeWormReach-v0``: ``gymnasium.make("warpworm/LatticeWormReach-v0", target=8)``
  gives :class:`WormReachEnv`; ``gymnasium.make_vec("warpworm/LatticeWormReach-v0", num_envs=N,
  device="cuda:0")`` gives :class:`WormReachVectorEnv` (one batched simulation).
"""

from __future__ import annotations

import gymnasium as gym

from .adaptation import Adaptation
from .observation import ObservationLayout
from .reward import SUCCESS_RADIUS, UNSTABLE_REWARD, reach_reward, success_tier
from .single_env import WormReachEnv
from .vector_env import WormReachVectorEnv

ENV_ID = "warpworm/LatticeWormReach-v0"


def _make_vector(num_envs: int = 1, **kwargs) -> WormReachVectorEnv:
    if "target" in kwargs:
        kwargs["targets"] = kwargs.pop("target")
    return WormReachVectorEnv(num_envs, **kwargs)


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(
            ENV_ID, entry_point="warpworm.task.single_env:WormReachEnv", vector_entry_point="warpworm.task:_make_vector"
        )


register()

__all__ = [
    "Adaptation",
    "ENV_ID",
    "ObservationLayout",
    "SUCCESS_RADIUS",
    "UNSTABLE_REWARD",
    "WormReachEnv",
    "WormReachVectorEnv",
    "reach_reward",
    "register",
    "success_tier",
]
