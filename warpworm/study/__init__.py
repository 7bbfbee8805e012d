"""The paper's study (SPEC section 4): many PPO agents, one batched simulation, and its figures."""

from .runner import StudyConfig, read_results, run_study

__all__ = ["StudyConfig", "read_results", "run_study"]
