"""How far warpworm's continuum snake is from PyElastica 1.0's, against how far PyElastica's is from
itself when its start moves by 1e-15 m: the gait's rounding floor.

    nice python scripts/snake_rounding.py --json docs/results/continuum-snake/rounding.json \\
        --figure docs/results/continuum-snake/rounding.png

Steps PyElastica's continuum snake (``warpworm.snake_reference``, the example's optimised gait)
and, beside it, the same snake with every initial node moved by ``--perturbation`` m along each of
+-x, +-z, +y and 2x along x (rounding only: the dynamics do not depend on where the snake lies),
and warpworm's snake (float64, CPU) stepped in calls of each ``--splits`` size. At every
checkpoint it records the largest node-coordinate difference from the unperturbed PyElastica run,
in units of L. Prints a table; ``--json`` saves it, ``--figure`` plots it (log scale).
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from warpworm.host import describe_host
from warpworm.snake_reference import SnakeSettings, pyelastica_continuum_snake

SHIFTS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+z": (0, 0, 1), "-z": (0, 0, -1), "+y": (0, 1, 0), "+2x": (2, 0, 0)}


def warpworm_snake(dtype: str = "float64", device: str = "cpu"):
    """warpworm's continuum snake and its solver, the example's set-up."""
    import warpworm

    model = warpworm.build_continuum_snake(1, device=device, dtype=dtype)
    with warnings.catch_warnings():  # the example's dt is 0.8 of the stability estimate, as in PyElastica
        warnings.filterwarnings("ignore", "dt = .* leaves less than a 2x margin")
        return model, warpworm.RodSolver(model, dt=SnakeSettings().step_dt)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="snake_rounding.py", description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, nargs="+", default=[100, 200, 500, 1000, 2000, 3000, 4000, 5000, 7500, 10000])
    p.add_argument("--perturbation", type=float, default=1e-15, help="initial node move [m] (default 1e-15)")
    p.add_argument(
        "--splits", type=int, nargs="+", default=[0, 166, 500], help="warpworm's steps per call (0: one per checkpoint)"
    )
    p.add_argument("--json", help="save the table here")
    p.add_argument("--figure", help="save a plot here (PNG/PDF)")
    args = p.parse_args(argv)
    steps = sorted(set(args.steps))
    if steps[0] < 1 or any(s < 0 for s in args.splits):
        p.error("--steps must be >= 1 and --splits >= 0")
    settings = SnakeSettings()
    length = settings.base_length

    ref = pyelastica_continuum_snake()
    shifted = {k: pyelastica_continuum_snake(start=tuple(args.perturbation * c for c in v)) for k, v in SHIFTS.items()}
    ours = {split: warpworm_snake() for split in args.splits}
    states = {split: (m.state(), m.control()) for split, (m, _) in ours.items()}
    table = {"pyelastica " + k: [] for k in SHIFTS}
    table |= {f"warpworm, calls of {s or 'each checkpoint'}": [] for s in args.splits}
    done = 0
    print(f"{'step':>6} {'t [s]':>7}  PyElastica shifted (max over shifts) [L]   warpworm [L]")
    for target in steps:
        n = target - done
        ref.step(n)
        x_ref = ref.positions.T
        for key, snake in shifted.items():
            snake.step(n)
            move = args.perturbation * np.array(SHIFTS[key], dtype=float)
            table["pyelastica " + key].append(float(np.abs(snake.positions.T - move - x_ref).max() / length))
        for split, (model, solver) in ours.items():
            state, control = states[split]
            left = n
            while left:
                k = min(left, split or left)
                solver.step(state, control, k)
                left -= k
            table[f"warpworm, calls of {split or 'each checkpoint'}"].append(
                float(np.abs(state.positions()[0] - x_ref).max() / length)
            )
        done = target
        floor = max(v[-1] for k, v in table.items() if k.startswith("pyelastica"))
        ww = " ".join(f"{v[-1]:.2e}" for k, v in table.items() if k.startswith("warpworm"))
        print(f"{target:>6} {target * settings.step_dt:>7.3f}  {floor:.2e}{'':31}{ww}", flush=True)

    out = {
        "command": "python scripts/snake_rounding.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "host": describe_host(),
        "measure": "max |x - x_ref| over nodes and coordinates / L (L = 0.35 m), x_ref: unperturbed PyElastica 1.0",
        "perturbation_m": args.perturbation,
        "steps": steps,
        "times_s": [s * settings.step_dt for s in steps],
        "difference_L": table,
    }
    if args.json:
        from warpworm.rundir.files import write_text_atomic

        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.json, json.dumps(out, indent=1) + "\n")
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        shown = False
        for key, values in table.items():
            if key.startswith("pyelastica"):  # one legend entry for all the moved starts
                label = None if shown else f"PyElastica, start moved by {args.perturbation:g} m (each)"
                ax.semilogy(out["times_s"], values, marker=".", color="0.6", lw=1, label=label)
                shown = True
            else:
                ax.semilogy(out["times_s"], values, marker=".", lw=2, label=key)
        ax.axhline(1e-5, color="k", ls=":", lw=1, label="1e-5 L")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("largest node difference from PyElastica [L]")
        ax.set_title("continuum snake: warpworm vs PyElastica's rounding floor", fontsize=10)
        ax.legend(fontsize=7)
        fig.tight_layout()
        Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figure, dpi=120)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
