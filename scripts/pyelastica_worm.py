"""The lattice worm in PyElastica 1.0 (``warpworm.reference.pyelastica_worm``), the baseline of
``scripts/bench_worm.py``: its terminus displacement and time per step.

    python scripts/pyelastica_worm.py --activation 1.0 --duration 0.4

Built from the same description as warpworm's worm (``warpworm.worm.lattice_worm_builder``)
through ``warpworm.reference.pyelastica_from_builder``: 12 helices + 42 muscles as
``CosseratRod``s, 126 ``FreeJoint``s (42 junctions, 84 muscle attachments), ``FixedConstraint``
on the 12 helix bases, ``AnalyticalLinearDamper`` on every rod, the muscles' active tension as
forcing, ``PositionVerlet``. Prints the terminus displacement and the time per step.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from warpworm.reference import pyelastica_worm
from warpworm.worm import LatticeWormConfig, build_lattice_worm


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--activation", type=float, default=1.0, help="the same activation on all 42 muscles")
    p.add_argument("--duration", type=float, default=0.4, help="simulated time [s]")
    p.add_argument("--dt", type=float, default=None, help="substep [s] (default: the worm's dt)")
    args = p.parse_args()
    cfg = LatticeWormConfig.from_toml()
    dt = args.dt or cfg.dt
    sim, rods, stepper, terminus = pyelastica_worm(np.full(42, args.activation), dt, cfg)
    rest = terminus()
    t, steps = np.float64(0.0), int(round(args.duration / dt))
    t0 = time.perf_counter()
    for _ in range(steps):
        t = stepper.step(sim, t, dt)
    wall = time.perf_counter() - t0
    print(f"terminus displacement after {args.duration} s: {1e3 * (terminus() - rest)} mm")
    print(f"{wall / steps * 1e3:.3f} ms per step (dt = {dt} s, {steps} steps)")
    worm = build_lattice_worm()
    print(f"(warpworm rest terminus {worm.rest_terminus}, PyElastica {rest})")


if __name__ == "__main__":
    main()
