"""Figures of warpworm (PNG or PDF by the file extension; headless).

    python scripts/figures.py lattice --out out/lattice.png     # the worm and its 8 targets (paper Fig. 2)
    python scripts/figures.py reaching --run runs/quickstart --out out/reaching.png   # paper Fig. 1
    python scripts/figures.py reaching --activation side --corner 6 --out out/reaching_side.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

from warpworm.plotting import save_lattice_figure, save_reaching_figure
from warpworm.recording.record import rollout_for
from warpworm.worm import build_lattice_worm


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
    args = p.parse_args()
    if args.figure == "reaching":
        traj = rollout_for(args.run, args.activation, corner=args.corner, frame_stride=50)
        print(f"wrote {save_reaching_figure(traj, args.out)}")
    if args.figure == "lattice":
        path = save_lattice_figure(build_lattice_worm(), args.out)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
