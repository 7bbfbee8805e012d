"""One solver call of the lattice worm, for a profiler: what limits the GPU physics.

    ncu --clock-control none -k regex:block_episode --launch-skip 1 --launch-count 1 \\
        --section SpeedOfLight --section Occupancy --section WarpStateStats --section LaunchStats \\
        --metrics smsp__sass_thread_inst_executed_op_ffma_pred_on.sum,dram__bytes_read.sum \\
        python scripts/profile_episode.py --worlds 4096 --substeps 200

Builds ``--worlds`` worms with random activations, makes one warm-up call (compilation; the
profiler skips it with ``--launch-skip``) and then one timed call of ``--substeps`` substeps on
``--path`` (default: the episode kernel), without graph capture so that every launch is a kernel
the profiler sees. Prints the wall time per substep of the second call.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import warp as wp

from warpworm.worm import build_lattice_worm


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--substeps", type=int, default=200, help="substeps of the profiled call")
    p.add_argument("--path", default="episode", choices=["episode", "passes", "passes_unfused", "per_rod"])
    p.add_argument("--block-dim", type=int, default=None, help="threads per block of the episode kernel")
    p.add_argument(
        "--blocks-per-sm",
        type=int,
        default=1,
        help="resident blocks per multiprocessor the compiler budgets registers for (episode kernel)",
    )
    args = p.parse_args()
    wp.config.quiet = True
    worm = build_lattice_worm(num_worlds=args.worlds, device=args.device, dtype=args.dtype)
    solver = worm.solver(path=args.path, use_graph=False, block_dim=args.block_dim, blocks_per_sm=args.blocks_per_sm)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(np.random.default_rng(0).uniform(0.0, 1.0, (args.worlds, worm.muscle_count)))
    solver.step(state, control, args.substeps)
    wp.synchronize_device(args.device)
    t0 = time.perf_counter()
    solver.step(state, control, args.substeps)
    wp.synchronize_device(args.device)
    wall = time.perf_counter() - t0
    print(
        f"{args.worlds} worlds, {args.dtype}, path {solver.path} (block {solver.block_dim}): "
        f"{wall / args.substeps * 1e6:.2f} us per substep"
    )


if __name__ == "__main__":
    main()
