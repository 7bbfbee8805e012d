"""Learners that train many independent agents together (see :mod:`.batched_ppo`)."""

from .batched_ppo import BatchedPPO, PPOSettings

__all__ = ["BatchedPPO", "PPOSettings"]
