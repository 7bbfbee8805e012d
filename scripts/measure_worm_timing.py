"""Measure the lattice worm's timing defaults: the stable substep dt and the settling time T.

    python scripts/measure_worm_timing.py --json out/worm_timing.json   # ~3 minutes on 2 CPU cores

1. Stability (float32, the worst case): every muscle at A = 1 with lambda = 2 lambda_0,
   plus 15 worlds of random activations at 2 lambda_0, for 1 s at each candidate dt. A dt is
   stable when no world goes non-finite and the terminus stays within 5 cm of rest. The default
   dt is the largest of DT_CHOICES with at least a 2x margin to the largest stable dt.
2. Settling (float64 and float32, at the chosen dt): A = 1 everywhere and 15 random activations,
   at lambda_0 and at 2 lambda_0, simulated for 1.5 s. A worm has settled at the last time its
   terminus is more than 0.1 mm from its position at 1.5 s. T is the largest settling time,
   rounded up to the next 0.05 s.

The table is printed last; --json saves everything.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import warp as wp
from tqdm.auto import tqdm

from warpworm.solver import RodSolver, stable_dt_estimate
from warpworm.worm import build_lattice_worm

CANDIDATE_DT = [2.0e-4, 3.0e-4, 3.5e-4, 4.0e-4, 4.25e-4, 4.5e-4, 5.0e-4, 6.0e-4]
DT_CHOICES = [5.0e-5, 1.0e-4, 1.25e-4, 1.5e-4, 2.0e-4, 2.5e-4]
WORLDS = 16
SETTLE_TOL = 1.0e-4  # m
HORIZON = 1.5  # s


def activations(rng) -> np.ndarray:
    return np.vstack([np.ones(42), rng.uniform(0.0, 1.0, (WORLDS - 1, 42))])


def stable_at(dt: float, acts: np.ndarray, ceiling: float, device: str) -> dict:
    worm = build_lattice_worm(num_worlds=len(acts), dtype="float32", device=device)
    solver = RodSolver(worm.model, dt=dt, check_stability=False)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(acts)
    control.set_force_ceilings(np.full(acts.shape, ceiling))
    solver.advance(state, control, 1.0, substeps_per_call=500)
    bad = state.nonfinite_worlds()
    with np.errstate(invalid="ignore"):
        far = np.linalg.norm(worm.terminus(state) - worm.rest_terminus, axis=1)
    unstable = bad | ~(far < 0.05)
    return dict(
        dt=dt,
        stable=bool(not unstable.any()),
        unstable_worlds=int(unstable.sum()),
        estimate=stable_dt_estimate(worm.model),
    )


def settling(dt: float, acts: np.ndarray, ceiling: float, dtype: str, device: str) -> dict:
    worm = build_lattice_worm(num_worlds=len(acts), dtype=dtype, device=device)
    solver = RodSolver(worm.model, dt=dt, check_stability=False)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(acts)
    control.set_force_ceilings(np.full(acts.shape, ceiling))
    every = max(1, int(round(0.002 / dt)))
    steps = int(round(HORIZON / dt / every))
    track = np.empty((steps, len(acts), 3))
    for k in range(steps):
        solver.step(state, control, every)
        track[k] = worm.terminus(state)
    times = (np.arange(steps) + 1) * every * dt
    off = np.linalg.norm(track - track[-1], axis=2)  # (steps, worlds)
    settle = np.array(
        [
            times[np.nonzero(off[:, w] > SETTLE_TOL)[0].max()] if (off[:, w] > SETTLE_TOL).any() else 0.0
            for w in range(len(acts))
        ]
    )
    lift = track[-1] - worm.rest_terminus
    overshoot = np.max(np.linalg.norm(track - worm.rest_terminus, axis=2), axis=0) - np.linalg.norm(lift, axis=1)
    return dict(
        dtype=dtype,
        ceiling=ceiling,
        settle_max=float(settle.max()),
        settle_full=float(settle[0]),
        settle_median=float(np.median(settle)),
        lift_full_mm=(1e3 * lift[0]).tolist(),
        overshoot_full_mm=float(1e3 * overshoot[0]),
        nonfinite=int(state.nonfinite_worlds().sum()),
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--json", type=Path)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    wp.config.quiet = True
    rng = np.random.default_rng(0)
    acts = activations(rng)
    lam0 = build_lattice_worm().config.force_ceiling
    stab = [stable_at(dt, acts, 2 * lam0, args.device) for dt in tqdm(CANDIDATE_DT, desc="stability")]
    dt_max = max((s["dt"] for s in stab if s["stable"]), default=min(CANDIDATE_DT))
    first_bad = min((s["dt"] for s in stab if not s["stable"] and s["dt"] > dt_max), default=None)
    dt = max(c for c in DT_CHOICES if c <= 0.5 * dt_max)
    runs = [
        settling(dt, acts, lam, dtype, args.device)
        for dtype in tqdm(("float32", "float64"), desc="settling")
        for lam in (lam0, 2 * lam0)
    ]
    T = math.ceil(max(r["settle_max"] for r in runs) / 0.05 - 1e-9) * 0.05
    result = dict(
        device=args.device,
        stability=stab,
        dt_max_stable=dt_max,
        dt_first_unstable=first_bad,
        dt=dt,
        settling=runs,
        episode_duration=T,
        tolerance_m=SETTLE_TOL,
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    print("\nstability (float32, 16 worlds, lambda = 2 lambda_0, A = 1 + 15 random, 1 s):")
    print("| dt [s] | stable | unstable worlds |")
    print("|---:|:---:|---:|")
    for s in stab:
        print(f"| {s['dt']:.3g} | {'yes' if s['stable'] else 'no'} | {s['unstable_worlds']} |")
    print(
        f"largest stable dt {dt_max:.3g} s (first unstable {first_bad}); stable_dt_estimate "
        f"{stab[0]['estimate']:.3g} s -> default dt = {dt:.3g} s ({dt_max / dt:.2f}x margin)"
    )
    print(f"\nsettling within {SETTLE_TOL * 1e3:.1f} mm at dt = {dt:.3g} s (16 worlds: A = 1 + 15 random):")
    print("| dtype | lambda [Pa] | settle max [s] | settle A=1 [s] | median [s] | A=1 lift [mm] | overshoot [mm] |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in runs:
        print(
            f"| {r['dtype']} | {r['ceiling']:.0f} | {r['settle_max']:.3f} | {r['settle_full']:.3f} | "
            f"{r['settle_median']:.3f} | {r['lift_full_mm'][2]:.2f} | {r['overshoot_full_mm']:.2f} |"
        )
    print(f"-> episode duration T = {T:.2f} s")


if __name__ == "__main__":
    main()
