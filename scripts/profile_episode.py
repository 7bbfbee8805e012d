"""One solver call of the lattice worm, for a profiler: what limits the GPU physics.

    ncu --clock-control none -k regex:block_episode --launch-skip 1 --launch-count 1 \\
        --section SpeedOfLight --section Occupancy --section WarpStateStats --section LaunchStats \\
        --metrics smsp__sass_thread_inst_executed_op_ffma_pred_on.sum,dram__bytes_read.sum \\
        python scripts/profile_episode.py --worlds 4096 --substeps 200

Builds ``--worlds`` worms with random activations, makes one warm-up call (compilation; the
profiler skips it with ``--launch-skip``) and then one timed call of ``--substeps`` substeps on
``--path`` (default: the episode kernel), without graph capture so that every launch is a kernel
the profiler sees. Prints the wall time per substep of the second call.

With ``--phase-clocks`` the episode kernel is compiled with its cycle counters
(:mod:`warpworm.kernels.phase_clocks`, no profiler needed): the timed call's clock cycles per warp
and part of a substep, averaged over worlds and substeps, are printed as a table (one row per warp,
the block's mean, and the slowest warp of each part) and, with ``--json``, saved with the wall time.
The counters add a few instructions per part, so their wall time is a little above the kernel's.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpworm.kernels.phase_clocks import PHASE_CLOCK_SLOTS
from warpworm.worm import build_lattice_worm


def phase_table(cycles: np.ndarray, substeps: int) -> dict:
    """Cycles per substep of each warp and part, averaged over worlds (``cycles``: the solver's
    ``phase_cycles`` of one call, worlds x warps x slots), the block's mean and slowest warp per
    part, and each warp's total (which every warp shares, up to the barriers' skew)."""
    per_warp = cycles.mean(axis=0) / substeps
    used = [i for i in range(len(PHASE_CLOCK_SLOTS)) if per_warp[:, i].any()]
    return dict(
        slots=[PHASE_CLOCK_SLOTS[i] for i in used],
        per_warp=per_warp[:, used].round(1).tolist(),
        mean=per_warp[:, used].mean(axis=0).round(1).tolist(),
        slowest=per_warp[:, used].max(axis=0).round(1).tolist(),
        total=per_warp.sum(axis=1).round(1).tolist(),
    )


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
    p.add_argument(
        "--phase-clocks", action="store_true", help="compile in the cycle counters per warp and phase (episode kernel)"
    )
    p.add_argument("--json", type=Path, help="with --phase-clocks: also write the table here")
    args = p.parse_args()
    if args.phase_clocks and args.path != "episode":
        p.error("--phase-clocks counts the episode kernel's phases: use it with --path episode")
    wp.config.quiet = True
    worm = build_lattice_worm(num_worlds=args.worlds, device=args.device, dtype=args.dtype)
    solver = worm.solver(
        path=args.path,
        use_graph=False,
        block_dim=args.block_dim,
        blocks_per_sm=args.blocks_per_sm,
        phase_clocks=args.phase_clocks,
    )
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(np.random.default_rng(0).uniform(0.0, 1.0, (args.worlds, worm.muscle_count)))
    solver.step(state, control, args.substeps)
    wp.synchronize_device(args.device)
    solver.phase_cycles.zero_()
    t0 = time.perf_counter()
    solver.step(state, control, args.substeps)
    wp.synchronize_device(args.device)
    wall = time.perf_counter() - t0
    print(
        f"{args.worlds} worlds, {args.dtype}, path {solver.path} (block {solver.block_dim}): "
        f"{wall / args.substeps * 1e6:.2f} us per substep"
    )
    if args.phase_clocks:
        table = phase_table(solver.phase_cycles.numpy(), args.substeps)
        print("clock cycles per substep, mean over worlds:")
        print("| warp | " + " | ".join(table["slots"]) + " | total |")
        print("|---:|" + "---:|" * (len(table["slots"]) + 1))
        for i, (row, total) in enumerate(zip(table["per_warp"], table["total"])):
            print(f"| {i} | " + " | ".join(f"{c:.0f}" for c in row) + f" | {total:.0f} |")
        for name in ("mean", "slowest"):
            print(f"| {name} | " + " | ".join(f"{c:.0f}" for c in table[name]) + " | |")
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            record = dict(
                device=wp.get_device(args.device).name,
                warp=wp.__version__,
                dtype=args.dtype,
                worlds=args.worlds,
                substeps=args.substeps,
                block_dim=solver.block_dim,
                us_per_substep=wall / args.substeps * 1e6,
                **table,
            )
            args.json.write_text(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
