"""``warpworm`` command line (argparse; one subcommand per job)."""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="warpworm", description="Batched Cosserat-rod worms in NVIDIA Warp")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="relax a batch of clamped cantilevers and compare with beam theory")
    demo.add_argument("--worlds", type=int, default=4, help="number of worlds (default 4)")
    demo.add_argument("--device", default="cpu", help='Warp device, e.g. "cpu" or "cuda:0" (default cpu)')
    demo.add_argument("--dtype", default="float64", choices=["float32", "float64"], help="precision (default float64)")
    demo.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    if args.command == "demo":
        import warp as wp

        wp.config.quiet = True
        from .demo import run_demo

        rows = run_demo(worlds=args.worlds, device=args.device, dtype=args.dtype, progress=not args.no_progress)
        return 0 if all(abs(r["error"]) < 0.01 and not r["nonfinite"] for r in rows) else 1
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
