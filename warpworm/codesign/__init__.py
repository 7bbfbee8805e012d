"""Co-design: rank the muscles from a study, build worms with only the top k, verify their reach."""

from .design import Design, pruned_config, read_design, write_design
from .ranking import MuscleRanking, rank_muscles, read_study_tail

__all__ = ["Design", "MuscleRanking", "pruned_config", "rank_muscles", "read_design", "read_study_tail", "write_design"]
