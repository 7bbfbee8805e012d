"""PyElastica 1.0's continuum snake (``warpworm.snake_reference``): its average forward and lateral
speed, the wall time of the run, and how far a 1e-15 m move of the initial nodes carries it.

    nice python scripts/pyelastica_snake.py --json assets/reference/continuum_snake.json

Runs the example's set-up (optimised coefficients, 11.01 periods of 2 s, 220199 steps) as the
example does, then once more for each ``--perturb-axis`` with every initial node moved by
``--perturbation`` m along it (x: sideways in the ground plane, z: along the body; the dynamics do
not depend on where the snake lies in x or z, so what differs is rounding). Prints and
(``--json``) saves the speeds (the example's post-processing, ``average_speed``), the node
positions at 0.5 s, the largest node-position difference from the unperturbed run at
``--snapshot-times`` and the forward speeds' relative difference.

Timing: PyElastica's first use compiles its numba kernels (~45 s cold; numba caches them
afterwards). The script first builds a snake and steps it 10 times (the warm-up, timed and
reported apart), then times each 11-period run's stepping loop alone (callbacks included;
building and finalizing the simulator, ~0.01 s, reported apart). Two CPU cores shared with
other work make the wall time noisy: the JSON keeps the 1-minute load average before the run.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import os
import sys
import time

import numpy as np

from warpworm.host import describe_host
from warpworm.snake_reference import EXAMPLE, pyelastica_continuum_snake

AXES = {"x": 0, "y": 1, "z": 2}


def _run(offset, periods: float, dt: float, snapshot_times) -> tuple:
    t0 = time.perf_counter()
    snake = pyelastica_continuum_snake(start=offset, periods=periods, dt=dt)
    build = time.perf_counter() - t0
    return snake, snake.run(snapshot_times=snapshot_times), build


def _node_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between corresponding nodes of two (3, n+1) arrays [m]."""
    return float(np.linalg.norm(a - b, axis=0).max())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="pyelastica_snake.py", description=__doc__.split("\n")[0])
    p.add_argument("--periods", type=float, default=11.0, help="periods of T = 2 s to run (plus 0.01; default 11)")
    p.add_argument("--dt", type=float, default=1e-4, help="the example's time_step [s] (default 1e-4)")
    p.add_argument("--perturbation", type=float, default=1e-15, help="initial node move [m] (default 1e-15)")
    p.add_argument(
        "--perturb-axis",
        choices=sorted(AXES),
        nargs="+",
        default=["x", "z"],
        help="axes of the move, one perturbed run each (default x z: sideways, along the body)",
    )
    p.add_argument(
        "--snapshot-times",
        type=float,
        nargs="+",
        default=[0.5, 4.0],
        help="times [s] at which the two runs' node positions are compared (default 0.5 4.0)",
    )
    p.add_argument("--json", metavar="PATH", help="save the results as JSON")
    args = p.parse_args(argv)
    if args.periods < 3:
        p.error("--periods must be at least 3 (the post-processing skips two periods)")
    if args.dt <= 0:
        p.error("--dt must be positive")
    final_time = (args.periods + 0.01) * 2.0
    if any(not 0 <= t <= final_time for t in args.snapshot_times):
        p.error(f"--snapshot-times must lie in [0, {final_time:g}] s")

    t0 = time.perf_counter()
    warm = pyelastica_continuum_snake(periods=args.periods, dt=args.dt)
    warm.step(10)
    warmup = time.perf_counter() - t0
    print(f"warm-up (numba compile or cache load, build, 10 steps): {warmup:.1f} s")

    kept = sorted({0.5, *args.snapshot_times})  # the stored positions are those at 0.5 s
    load = os.getloadavg()[0]
    snake, run, build = _run((0.0, 0.0, 0.0), args.periods, args.dt, kept)
    s = run.settings
    length = s.base_length
    steps = s.total_steps
    print(f"{EXAMPLE}: {steps} steps of {s.step_dt!r} s to t = {snake.time:.6f} s")
    print(
        f"average forward speed {run.speed.forward:.9g} m/s ({run.speed.forward / length:.6g} L/s), "
        f"lateral {run.speed.lateral:.6g} m/s, heading {np.array2string(run.speed.heading, precision=6)}"
    )
    print(f"wall time {run.wall_s:.2f} s ({run.wall_s / steps * 1e6:.1f} us/step; building {build:.2f} s apart)")

    rounding = {}
    for axis in args.perturb_axis:
        offset = [0.0, 0.0, 0.0]
        offset[AXES[axis]] = args.perturbation
        _, moved, _ = _run(tuple(offset), args.periods, args.dt, kept)
        differences = {}
        for t in args.snapshot_times:
            d = _node_difference(run.snapshots[t], moved.snapshots[t])
            differences[f"{t:g}"] = {"max_node_difference_m": d, "max_node_difference_L": d / length}
            print(
                f"nodes moved by {args.perturbation:g} m along {axis}: at t = {t:g} s the largest node "
                f"difference is {d:.3e} m = {d / length:.3e} L"
            )
        relative = (moved.speed.forward - run.speed.forward) / run.speed.forward
        print(
            f"  forward speed {moved.speed.forward:.9g} m/s: relative difference {relative:.3e} "
            f"({100 * relative:.4f} %); lateral {moved.speed.lateral:.6g} m/s (wall time {moved.wall_s:.2f} s)"
        )
        rounding[axis] = {
            "at": differences,
            "forward_m_per_s": moved.speed.forward,
            "lateral_m_per_s": moved.speed.lateral,
            "forward_relative_difference": relative,
            "run_s": moved.wall_s,
        }

    if args.json:
        speed = run.speed
        wall_note = (
            "run_s: the stepping loop of one 11-period run (callbacks included) after a warm-up that "
            "compiled or loaded numba's kernels; build_s: building and finalizing the simulator"
        )
        rounding_note = (
            "every initial node moved by perturbation_m along the axis (the dynamics do not depend on "
            "the snake's place in x or z): the largest node-position difference from the unperturbed "
            "run at each time, the perturbed run's speeds"
        )
        out = {
            "case": EXAMPLE,
            "command": " ".join(["python scripts/pyelastica_snake.py", *(sys.argv[1:] if argv is None else argv)]),
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "pyelastica": importlib.metadata.version("pyelastica"),
            "numba": importlib.metadata.version("numba"),
            "host": describe_host("cpu"),
            "settings": s.as_dict(),
            "steps": steps,
            "final_time_s": float(snake.time),
            "records": int(run.record["time"].shape[0]),
            "speed": {
                "forward_m_per_s": speed.forward,
                "lateral_m_per_s": speed.lateral,
                "forward_L_per_s": speed.forward / length,
                "heading": speed.heading.tolist(),
                "period_step": speed.period_step,
                "number_of_period": speed.number_of_period,
            },
            "center_of_mass_final_m": run.record["center_of_mass"][-1].tolist(),
            "wall": {
                "run_s": run.wall_s,
                "us_per_step": run.wall_s / steps * 1e6,
                "build_s": build,
                "warmup_s": warmup,
                "load_average_1min_before": load,
                "note": wall_note,
            },
            "positions_at_0_5_s": {
                "time_s": 0.5,
                "step": round(0.5 / s.step_dt),
                "positions_m": run.snapshots[0.5].tolist(),
            },
            "rounding": {"perturbation_m": args.perturbation, "note": rounding_note, **rounding},
        }
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
        print(f"saved {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
