"""The paper's study: many PPO agents, one batched simulation, and its figures."""

from .runner import StudyConfig, read_results, resume_study, run_study, study_timing

__all__ = ["StudyConfig", "read_results", "resume_study", "run_study", "study_timing"]
