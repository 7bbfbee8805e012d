"""Headless trajectory export: rollouts of the task recorded as frames (:mod:`.rollout`), any
model's rods recorded as frames (:mod:`.model_rollout`), and either written to Rerun
(:mod:`.rerun_export`, ``.rrd``) and USD (:mod:`.usd_export`, ``.usdc``), a model's ground plane
(:mod:`.plane`) included."""

from .model_rollout import ModelTrajectory, trajectory_of_model
from .plane import PlaneInfo, plane_of
from .rollout import Trajectory, check_output_path, record_rollout

__all__ = [
    "ModelTrajectory",
    "PlaneInfo",
    "Trajectory",
    "check_output_path",
    "plane_of",
    "record_rollout",
    "trajectory_of_model",
]
