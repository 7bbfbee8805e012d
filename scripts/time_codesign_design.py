"""Time the direct search of one co-design design (all 8 corners, lambda_0 and 2 lambda_0) for a few k.

    python scripts/time_codesign_design.py --k 42,20,6 --device cpu

The designs: the full worm for k = 42, else the first random k-subset of ``warpworm codesign``'s
baseline with seed 0 (``warpworm.codesign.verify.random_designs``). Defaults: T from
assets/lattice_worm.toml, 12 iterations, float32, as ``warpworm codesign`` runs them. Prints the
wall time of each design's search (after one warm-up search that loads the kernels) and the best
distance per corner [mm] at each ceiling.
"""

from __future__ import annotations

import argparse
import time

from warpworm.codesign.verify import random_designs, reach_design
from warpworm.worm import LatticeWormConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", default="42,20,6")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--iterations", type=int, default=12)
    args = ap.parse_args()
    base = LatticeWormConfig.from_toml()
    lam0 = base.force_ceiling
    reach_design(base, [0, 1], [8], [lam0], duration=0.002, iterations=1, device=args.device)  # warm-up
    for k in (int(x) for x in args.k.split(",")):
        muscles = list(range(42)) if k == 42 else random_designs([k], 1, 42, 0)[0].muscles
        t = time.perf_counter()
        r = reach_design(
            base,
            muscles,
            list(range(1, 9)),
            [lam0, 2 * lam0],
            duration=base.episode_duration,
            iterations=args.iterations,
            device=args.device,
        )
        wall = time.perf_counter() - t
        print(
            f"k = {k:2d}: {wall:.1f} s; best distance [mm], corners 1-8, lambda_0: "
            f"{', '.join(f'{1e3 * d:.3f}' for d in r['distance'][0])}; 2 lambda_0: "
            f"{', '.join(f'{1e3 * d:.3f}' for d in r['distance'][1])}",
            flush=True,
        )


if __name__ == "__main__":
    main()
