"""Where each quantity sits in the tasks' observation vectors: one source for the environments and
for the tools that rebuild observations from a study's results (:mod:`warpworm.study.recorded`).

The reaching task's observation of one env (float32, length :attr:`ObservationLayout.size`) is, in
order::

    x_a (J x 3) m | v_a (J x 3) m/s | A_prev (M) | lambda / lambda_0 (M) | x_t (3) m | f (M, fatigue only)

The crawling task's (:class:`CrawlObservationLayout`, :mod:`warpworm.task.crawl_env`), with the
junctions' positions relative to their centroid and both in the worm's frame (forward, left, up)::

    x_a - c (J x 3) m | v_a (J x 3) m/s | k / K (1) | A_prev (M) | lambda / lambda_0 (M) | f (M, fatigue only)
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class _JunctionsFirst:
    """The slices both tasks' observations start with, for a worm of ``junction_count`` junctions
    and ``muscle_count`` muscles; ``fatigue`` adds the muscles' capacities at the end."""

    junction_count: int
    muscle_count: int
    fatigue: bool = False

    def __post_init__(self):
        if self.junction_count < 1 or self.muscle_count < 1:
            raise ValueError(
                f"an observation needs at least one junction and one muscle, got "
                f"junction_count={self.junction_count}, muscle_count={self.muscle_count}"
            )

    @property
    def positions(self) -> slice:
        """Junction positions x_a, flattened (J x 3) [m]."""
        return slice(0, 3 * self.junction_count)

    @property
    def velocities(self) -> slice:
        """Junction velocities v_a, flattened (J x 3) [m/s]."""
        return _after(self.positions, 3 * self.junction_count)


@dataclass(frozen=True)
class ObservationLayout(_JunctionsFirst):
    """The reaching task's slices (module docstring); with ``fatigue`` the muscles' capacities
    follow the target."""

    @property
    def previous_activation(self) -> slice:
        """The previous action's activations A_prev in [0, 1] (M)."""
        return _after(self.velocities, self.muscle_count)

    @property
    def ceilings(self) -> slice:
        """The force ceilings over their starting value, lambda / lambda_0 (M, dimensionless)."""
        return _after(self.previous_activation, self.muscle_count)

    @property
    def target(self) -> slice:
        """The target point x_t (3) [m]."""
        return _after(self.ceilings, 3)

    @property
    def capacity(self) -> slice | None:
        """The muscles' capacities f in (0, 1] (M), or None without fatigue."""
        return _after(self.target, self.muscle_count) if self.fatigue else None

    @property
    def size(self) -> int:
        """The observation's length: the end of its last slice."""
        return (self.capacity or self.target).stop


@dataclass(frozen=True)
class CrawlObservationLayout(_JunctionsFirst):
    """The crawling task's slices (module docstring): :attr:`positions` are the junctions' positions
    relative to their centroid and, like :attr:`velocities`, in the worm's frame (forward, left, up);
    with ``fatigue`` the muscles' capacities follow the ceilings."""

    @property
    def phase(self) -> slice:
        """The action's place in its episode, k / K at the action's start (1, dimensionless): 0 at
        the episode's start, 1 in its last observation (``final_obs``)."""
        return _after(self.velocities, 1)

    @property
    def previous_activation(self) -> slice:
        """The previous action's activations A_prev in [0, 1] (M)."""
        return _after(self.phase, self.muscle_count)

    @property
    def ceilings(self) -> slice:
        """The force ceilings over their starting value, lambda / lambda_0 (M, dimensionless)."""
        return _after(self.previous_activation, self.muscle_count)

    @property
    def capacity(self) -> slice | None:
        """The muscles' capacities f in (0, 1] (M), or None without fatigue."""
        return _after(self.ceilings, self.muscle_count) if self.fatigue else None

    @property
    def size(self) -> int:
        """The observation's length: the end of its last slice."""
        return (self.capacity or self.ceilings).stop


def _after(previous: slice, length: int) -> slice:
    """The ``length`` entries that follow ``previous``."""
    return slice(previous.stop, previous.stop + length)


__all__ = ["CrawlObservationLayout", "ObservationLayout"]
