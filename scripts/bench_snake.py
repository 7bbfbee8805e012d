"""Time warpworm's continuum snake (the PyElastica example's optimised gait, 11.01 periods of 2 s)
on one device: one snake per solver path and a generation of ``--population`` snakes as one
batched model, with each run's average forward speed against PyElastica 1.0's stored one.

    python scripts/bench_snake.py --device cuda:0 --json snake_bench.json
    python scripts/bench_snake.py --device cpu --population 0          # one snake per path only

Each timing covers ``run_snakes`` (all the steps plus the example's record every 166 steps, the
host reading the centre of mass back each time) after a warm-up call that compiles the kernels.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpworm.host import describe_host
from warpworm.snake import SnakeSettings, build_continuum_snake, run_snakes, snake_solver
from warpworm.snake_reference import stored_continuum_snake


def _time_run(num_worlds: int, device: str, dtype: str, path: str | None, settings: SnakeSettings) -> dict:
    model = build_continuum_snake(num_worlds, device=device, dtype=dtype, settings=settings)
    solver = snake_solver(model, settings) if path is None else None
    if solver is None:
        import warnings

        from warpworm import RodSolver

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "dt = .* leaves less than a 2x margin")
            solver = RodSolver(model, dt=settings.step_dt, path=path)
    state, control = model.state(), model.control()
    solver.step(state, control, 2)  # compile and load the kernels
    wp.synchronize_device(device)
    state = model.state()
    t0 = time.perf_counter()
    run = run_snakes(model, solver, state, control, settings)
    wall = time.perf_counter() - t0
    steps = settings.last_record_step
    return {
        "worlds": num_worlds,
        "dtype": dtype,
        "path": solver.path,
        "wall_s": wall,
        "steps": steps,
        "us_per_step": 1e6 * wall / steps,
        "forward_m_per_s": run.forward.tolist(),
        "lateral_m_per_s": run.lateral.tolist(),
        "finite": run.finite.tolist(),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="bench_snake.py", description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu", help="Warp device (default cpu)")
    p.add_argument("--paths", nargs="+", default=None, help="solver paths for one snake (default: every path)")
    p.add_argument("--population", type=int, default=64, help="snakes in the batched generation (0: none)")
    p.add_argument("--periods", type=float, default=11.0, help="periods of 2 s (default 11)")
    p.add_argument("--json", help="save the results here")
    args = p.parse_args(argv)
    wp.init()
    settings = SnakeSettings(periods=args.periods)
    paths = args.paths or ["per_rod", "passes", "episode"]
    reference = stored_continuum_snake()["speed"]["forward_m_per_s"]
    out = {
        "command": "python scripts/bench_snake.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "warp": wp.__version__,
        "device": wp.get_device(args.device).name,
        "host": describe_host(),
        "pyelastica_forward_m_per_s": reference if args.periods == 11.0 else None,
        "runs": [],
    }
    jobs = [(1, "float64", path) for path in paths] + [(1, "float32", None)]
    if args.population > 0:
        jobs += [(args.population, "float64", None), (args.population, "float32", None)]
    for worlds, dtype, path in jobs:
        r = _time_run(worlds, args.device, dtype, path, settings)
        f = np.array(r["forward_m_per_s"])
        rel = float(np.max(np.abs(f / reference - 1.0))) if args.periods == 11.0 else None
        r["forward_vs_pyelastica_max_rel"] = rel
        out["runs"].append(r)
        print(
            f"{worlds:>4} snake(s) {dtype} {r['path']:>14}: {r['wall_s']:8.2f} s ({r['us_per_step']:.1f} us/step), "
            f"forward {f[0]:.6f} m/s" + ("" if rel is None else f", max |rel| vs PyElastica {rel:.2e}"),
            flush=True,
        )
        if args.json:  # written after every run, so a long measurement keeps what it has
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
