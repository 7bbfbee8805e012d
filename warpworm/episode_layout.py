"""Which lane of the episode kernel's block computes which node pair.

The episode kernel (:mod:`warpworm.kernels.block_episode`) gives thread t node t and element t. In
its loads phase every element warp computes its elements' loads; a node pair then lengthens the
phase of the warp that computes it, and every other warp waits for that warp at the barrier
behind the phase. A muscle pair costs more than a joint (its tension's direction and, for a
muscle's first pair, the chord strain).

:func:`pair_schedule` puts the muscle pairs on spare warps past the elements', and the joints on
the spare warps past those where any are left, else on the element lanes from lane 0; without
spare warps (or without muscles) pair p sits on lane p % block_dim, trip p // block_dim, as the
kernel does without a schedule. :func:`spare_pair_lanes` is how many spare lanes take every pair
off the element warps: one trip of muscle pairs, :data:`JOINT_TRIPS` of joints. For the lattice
worm's 564 elements, 84 muscle pairs and 126 joints that is 18 element warps, 3 muscle warps and
2 joint warps: 736 threads (the solver's float32 block). Every assignment gives the same forces
to the last bit: each pair is computed alone.

The solver asks for the spare warps in float32 only (docs/performance.md): there the worm's
episode was measured fastest with them; in float64 the block stays at a thread per node (640)
with the pairs on lanes 0, 1, ..., as measured faster than the spare warps of that block, whose
two trips of double-precision muscle pairs outlasted the element warps' phase.
"""

from __future__ import annotations

import numpy as np

#: a warp's lanes
WARP = 32
#: the trips of joint pairs a spare warp takes: a joint costs less than a muscle pair, and the
#: worm's episode was measured fastest with its 126 joints on two warps in two trips, after its
#: muscles' one trip on three (docs/performance.md)
JOINT_TRIPS = 2


def whole_warps(count: int) -> int:
    """``count`` lanes rounded up to whole warps [lanes]."""
    return -(-int(count) // WARP) * WARP


def spare_pair_lanes(pair_muscle: np.ndarray) -> int:
    """The lanes past the elements' that take every node pair off the element warps: whole warps
    for one trip of the muscle pairs and for :data:`JOINT_TRIPS` trips of the joints (0 without
    muscles: then the pairs stay on lanes 0, 1, ...)."""
    pair_muscle = np.asarray(pair_muscle)
    muscles = int(np.count_nonzero(pair_muscle >= 0))
    if muscles == 0:
        return 0
    joints = len(pair_muscle) - muscles
    return whole_warps(muscles) + whole_warps(-(-joints // JOINT_TRIPS))


def pair_schedule(
    pair_muscle: np.ndarray, element_count: int, block_dim: int, *, spare_warps: bool = True
) -> np.ndarray:
    """``schedule[trip, lane]``: the node pair that lane ``lane`` computes in trip ``trip`` of the
    loads phase, or -1; ``pair_muscle[p]`` is pair p's muscle (-1: a joint). int32, at least one
    trip. With ``spare_warps``, muscle pairs go to the whole warps past the elements' (lanes from
    ``ceil(element_count / 32) * 32``) where there are any; the joints to the spare warps past
    enough of those for one trip of muscle pairs, where a spare warp is left for them, else to
    lanes 0, 1, ...; without, pair p to lane p % block_dim of trip p // block_dim. Each group of
    lanes fills a trip before the next, so a lane without a pair in trip 0 has none in any trip
    (the kernel skips the pair loop on it)."""
    pair_muscle = np.asarray(pair_muscle)
    if pair_muscle.ndim != 1:
        raise ValueError(f"pair_muscle must be one muscle index (or -1) per pair, got shape {pair_muscle.shape}")
    if element_count < 0 or block_dim < 1:
        raise ValueError(f"need element_count >= 0 and block_dim >= 1, got {element_count} and {block_dim}")
    pairs = np.arange(len(pair_muscle), dtype=np.int32)
    spare0 = whole_warps(element_count)
    spare = block_dim - spare0
    muscles, joints = pairs[pair_muscle >= 0], pairs[pair_muscle < 0]
    muscle_lanes = whole_warps(len(muscles))  # one trip of muscle pairs
    if not spare_warps or spare < WARP or len(muscles) == 0:
        groups = [(pairs, 0, block_dim)]
    elif spare - muscle_lanes >= WARP and len(joints) > 0:  # warps of joints past the muscles'
        groups = [(muscles, spare0, muscle_lanes), (joints, spare0 + muscle_lanes, spare - muscle_lanes)]
    else:
        groups = [(muscles, spare0, spare), (joints, 0, spare0)]
    trips = max([1] + [-(-len(g) // width) for g, _, width in groups])
    schedule = np.full((trips, block_dim), -1, dtype=np.int32)
    for group, first_lane, width in groups:
        k = np.arange(len(group))
        schedule[k // width, first_lane + k % width] = group
    return schedule


__all__ = ["JOINT_TRIPS", "WARP", "pair_schedule", "spare_pair_lanes", "whole_warps"]
