"""Figures of warpworm (PNG or PDF by the file extension; headless).

    python scripts/figures.py lattice --out out/lattice.png     # the worm and its 8 targets (paper Fig. 2)
    python scripts/figures.py reaching --run runs/quickstart --out out/reaching.png   # paper Fig. 1
    python scripts/figures.py reaching --activation side --corner 6 --out out/reaching_side.png
    python scripts/figures.py animation --corner 8 --out docs/worm_reaching.gif   # ~1 min on 2 CPU cores
    python scripts/figures.py fatigue --out docs/fatigue.png   # capacity of muscles at A = 1, 0.5, 0 over 30 episodes

``animation`` finds the 42 activations that bring the terminus to the corner's target by direct
search (``warpworm.reach``, at lambda_0, as ``scripts/reach_targets.py``), unless ``--activation`` or
``--run`` gives them, and animates that episode.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from warpworm.plotting import save_fatigue_figure, save_lattice_figure, save_reaching_animation, save_reaching_figure
from warpworm.reach import reach_targets
from warpworm.recording.record import rollout_for
from warpworm.worm import build_lattice_worm


def _searched_activation(corner: int, path: Path) -> Path:
    """Direct search (at lambda_0) for the activations reaching ``corner``; saved to ``path`` (.npy)."""
    if not 1 <= corner <= 8:
        raise SystemExit(f"figures.py animation: error: --corner must be 1-8, got {corner}")
    worm = build_lattice_worm()
    result = reach_targets(worm.targets[corner - 1][None], [worm.config.force_ceiling], worm=worm, iterations=8)[0][0]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, result.activation)
    print(f"direct search: corner {corner} reached to {result.distance * 1e3:.3f} mm; activations in {path}")
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="figure", required=True)
    lat = sub.add_parser("lattice", help="the lattice worm with numbered targets")
    lat.add_argument("--out", type=Path, default=Path("out/lattice.png"))
    rea = sub.add_parser("reaching", help="x-z, y-z, y-x views of a worm at t0 and tf of an episode")
    src = rea.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", help="a trained run directory")
    src.add_argument("--activation", help="an activation pattern or file (see warpworm record)")
    rea.add_argument("--corner", type=int, default=8)
    rea.add_argument("--out", type=Path, default=Path("out/reaching.png"))
    ani = sub.add_parser("animation", help="animated GIF of one episode: the worm and its terminus reaching a target")
    src = ani.add_mutually_exclusive_group()
    src.add_argument("--run", help="a trained run directory (default: activations found by direct search)")
    src.add_argument("--activation", help="an activation pattern or file (see warpworm record)")
    ani.add_argument("--corner", type=int, default=8, help="target corner 1-8 (default 8)")
    ani.add_argument("--stride", type=int, default=35, help="substeps between frames (default 35 = 7 ms)")
    ani.add_argument("--out", type=Path, default=Path("out/worm_reaching.gif"))
    fat = sub.add_parser(
        "fatigue",
        help="capacity of three muscles (A = 1, 0.5, 0) over consecutive episodes, "
        "with the worm config's [fatigue] defaults",
    )
    fat.add_argument("--episodes", type=int, default=30)
    fat.add_argument("--out", type=Path, default=Path("out/fatigue.png"))
    args = p.parse_args()
    if args.figure == "fatigue":
        from warpworm.recording.rollout import record_rollout
        from warpworm.task import WormReachVectorEnv

        env = WormReachVectorEnv(1, targets=8, adaptive=False, fatigue=True)
        action = np.zeros((1, env.muscle_count))
        action[0, 7], action[0, 20] = 1.0, 0.5  # muscle 33 stays at rest
        traj = record_rollout(env, lambda obs: action, episodes=args.episodes, frame_stride=50)
        path = save_fatigue_figure(traj, args.out, muscles=[7, 20, 33], fatigue=env.fatigue)
        print(
            f"wrote {path}; capacity after {args.episodes} episodes: "
            + ", ".join(f"muscle {m} {traj.capacity[-1, 0, m]:.3f}" for m in (7, 20, 33))
        )
    if args.figure == "animation":
        activation = args.activation
        if args.run is None and activation is None:
            activation = str(_searched_activation(args.corner, args.out.with_suffix(".activation.npy")))
        traj = rollout_for(args.run, activation, corner=args.corner, frame_stride=args.stride)
        path = save_reaching_animation(traj, args.out)
        print(
            f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB; terminus to target "
            f"{traj.distance[-1, 0] * 1e3:.2f} mm at the end)"
        )
    if args.figure == "reaching":
        traj = rollout_for(args.run, args.activation, corner=args.corner, frame_stride=50)
        print(f"wrote {save_reaching_figure(traj, args.out)}")
    if args.figure == "lattice":
        path = save_lattice_figure(build_lattice_worm(), args.out)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
