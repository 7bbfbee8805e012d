"""Show that the 8 targets are reachable: best terminus distance per corner at lambda_0 and 2 lambda_0.

    python scripts/reach_targets.py --json out/reach.json      # ~2 minutes on 2 CPU cores

A direct search over the 42 activations (``warpworm.reach``: Broyden / bounded least squares,
not PPO) with every muscle's ceiling at lambda_0, then at 2 lambda_0; the terminus is read
after one episode (T from assets/lattice_worm.toml) exactly as the task does. Prints a table
of the best distance per corner [um] and the activation used (number of muscles above 0.05).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import warp as wp

from warpworm.reach import reach_targets
from warpworm.worm import build_lattice_worm


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--json", type=Path)
    p.add_argument("--iterations", type=int, default=12)
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    wp.config.quiet = True
    worm = build_lattice_worm()
    lam0 = worm.config.force_ceiling
    ceilings = [lam0, 2 * lam0]
    res = reach_targets(
        worm.targets, ceilings, worm=worm, iterations=args.iterations, dtype=args.dtype, device=args.device
    )
    rows = []
    for c, target in enumerate(worm.targets, start=1):
        r1, r2 = res[0][c - 1], res[1][c - 1]
        rows.append(
            dict(
                corner=c,
                target_mm=(1e3 * (target - worm.rest_terminus)).tolist(),
                distance_lambda0_mm=1e3 * r1.distance,
                distance_2lambda0_mm=1e3 * r2.distance,
                activation_lambda0=r1.activation.tolist(),
                activation_2lambda0=r2.activation.tolist(),
                history_lambda0_mm=[1e3 * h for h in r1.history],
                history_2lambda0_mm=[1e3 * h for h in r2.history],
            )
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                dict(
                    dtype=args.dtype,
                    episode_duration=worm.config.episode_duration,
                    dt=worm.config.dt,
                    lambda0=lam0,
                    corners=rows,
                ),
                indent=2,
            )
        )
    print(
        f"\nbest terminus distance to each target after one episode (T = {worm.config.episode_duration} s, "
        f"{args.dtype}); success radius d = 1 mm"
    )
    print(
        "| corner | target - rest terminus [mm] | lambda_0: distance [um] | muscles used | "
        "2 lambda_0: distance [um] | muscles used |"
    )
    print("|---:|---|---:|---:|---:|---:|")
    for r in rows:
        t = ", ".join(f"{v:+.1f}" for v in r["target_mm"])
        n1 = int(np.sum(np.asarray(r["activation_lambda0"]) > 0.05))
        n2 = int(np.sum(np.asarray(r["activation_2lambda0"]) > 0.05))
        print(
            f"| {r['corner']} | ({t}) | {1e3 * r['distance_lambda0_mm']:.1f} | {n1} | "
            f"{1e3 * r['distance_2lambda0_mm']:.1f} | {n2} |"
        )


if __name__ == "__main__":
    main()
