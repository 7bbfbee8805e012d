"""Figures of warpworm (PNG or PDF by the file extension; headless).

    python scripts/figures.py lattice --out out/lattice.png     # the worm and its 8 targets (paper Fig. 2)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from warpworm.plotting import save_lattice_figure
from warpworm.worm import build_lattice_worm


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="figure", required=True)
    lat = sub.add_parser("lattice", help="the lattice worm with numbered targets")
    lat.add_argument("--out", type=Path, default=Path("out/lattice.png"))
    args = p.parse_args()
    if args.figure == "lattice":
        path = save_lattice_figure(build_lattice_worm(), args.out)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
