"""The tasks -- reaching and crawling: rewards, muscle adaptation, Gymnasium environments and the
Stable-Baselines3 adapter. Physics lives in the rest of :mod:`warpworm`; nothing here steps rods.

Registered ids (on ``import warpworm``):

- ``warpworm/LatticeWormReach-v0``: ``gymnasium.make("warpworm/LatticeWormReach-v0", target=8)``
  gives :class:`WormReachEnv`; ``gymnasium.make_vec("warpworm/LatticeWormReach-v0", num_envs=N,
  device="cuda:0")`` gives :class:`WormReachVectorEnv` (one batched simulation).
- ``warpworm/LatticeWormCrawl-v0`` (:mod:`.crawl_env`): ``gymnasium.make(...)`` gives
  :class:`WormCrawlEnv`; ``gymnasium.make_vec("warpworm/LatticeWormCrawl-v0", num_envs=N,
  vectorization_mode="vector_entry_point")`` gives :class:`WormCrawlVectorEnv`.
"""

from __future__ import annotations

import gymnasium as gym

from .adaptation import Adaptation
from .crawl_env import WormCrawlEnv, WormCrawlVectorEnv, crawl_reward
from .observation import CrawlObservationLayout, ObservationLayout
from .reward import SUCCESS_RADIUS, UNSTABLE_REWARD, reach_reward, success_tier
from .single_env import WormReachEnv
from .vector_env import WormReachVectorEnv

ENV_ID = "warpworm/LatticeWormReach-v0"
CRAWL_ENV_ID = "warpworm/LatticeWormCrawl-v0"


def _make_vector(num_envs: int = 1, **kwargs) -> WormReachVectorEnv:
    if "target" in kwargs:
        kwargs["targets"] = kwargs.pop("target")
    return WormReachVectorEnv(num_envs, **kwargs)


def register() -> None:
    """Register :data:`ENV_ID` and :data:`CRAWL_ENV_ID` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(
            ENV_ID, entry_point="warpworm.task.single_env:WormReachEnv", vector_entry_point="warpworm.task:_make_vector"
        )
    if CRAWL_ENV_ID not in gym.registry:
        gym.register(
            CRAWL_ENV_ID,
            entry_point="warpworm.task.crawl_env:WormCrawlEnv",
            vector_entry_point="warpworm.task.crawl_env:WormCrawlVectorEnv",
        )


register()

__all__ = [
    "Adaptation",
    "CRAWL_ENV_ID",
    "CrawlObservationLayout",
    "ENV_ID",
    "ObservationLayout",
    "SUCCESS_RADIUS",
    "UNSTABLE_REWARD",
    "WormCrawlEnv",
    "WormCrawlVectorEnv",
    "WormReachEnv",
    "WormReachVectorEnv",
    "crawl_reward",
    "reach_reward",
    "register",
    "success_tier",
]
