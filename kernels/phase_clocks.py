"""Clock cycles per phase of the episode kernel, per warp: where a substep's time goes on a GPU.

Compiled in only on request (``block_episode_kernel(..., phase_clocks=True)``, the solver's
``phase_clocks=True``; ``scripts/profile_episode.py --phase-clocks``): lane 0 of every warp reads
the multiprocessor's cycle counter (``clock64()``) at the end of each part of a substep and adds
the cycles since its previous reading to ``clocks[world, warp, slot]`` (an atomic add whose result
is not waited for). A part's cycles are the warp's own time in it: the work of a phase, or the wait
at the barrier behind it. On the CPU the counter reads 0 and every slot stays 0.

The slots, in the order of a substep (:data:`PHASE_CLOCK_SLOTS`): the loads phase's elements and
Voronoi points (with the muscle torques, where compiled in), its node pairs, its rotational
springs, the barrier after the loads; the ground plane's phases with their barriers (where compiled
in); the kick; the muscles' fatigue; the barrier after the kick.
"""

import warp as wp

#: what each slot of ``clocks[world, warp, :]`` counts, in the order of a substep
PHASE_CLOCK_SLOTS = (
    "elements",
    "pairs",
    "springs",
    "loads barrier",
    "plane",
    "kick",
    "fatigue",
    "kick barrier",
)

_CLOCK = """
#if defined(__CUDA_ARCH__)
return clock64();
#else
return 0;
#endif
"""


@wp.func_native(_CLOCK)
def clock_cycles() -> wp.int64:
    """The multiprocessor's cycle counter (``clock64()``) on CUDA; 0 on the CPU."""
    ...


@wp.func
def add_cycles(clocks: wp.array3d(dtype=wp.int64), w: wp.int32, lane: wp.int32, slot: wp.int32, since: wp.int64):
    """Lane 0 of each warp adds the cycles since ``since`` to ``clocks[w, warp, slot]``; returns the
    counter now (the next part's ``since``)."""
    now = clock_cycles()
    if lane % 32 == 0:
        wp.atomic_add(clocks, w, lane // 32, slot, now - since)
    return now


__all__ = ["PHASE_CLOCK_SLOTS", "add_cycles", "clock_cycles"]
