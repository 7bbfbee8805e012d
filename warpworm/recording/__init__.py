"""Headless trajectory export: rollouts of the task recorded as frames (:mod:`.rollout`) and
written to Rerun (:mod:`.rerun_export`, ``.rrd``) and USD (:mod:`.usd_export`, ``.usdc``)."""

from .rollout import Trajectory, check_output_path, record_rollout

__all__ = ["Trajectory", "check_output_path", "record_rollout"]
