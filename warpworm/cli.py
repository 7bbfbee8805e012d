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
    worm = sub.add_parser("worm", help="hold activation patterns on the 42-muscle lattice worm for one episode")
    worm.add_argument("--patterns", default=",".join(_default_patterns()),
                      help="comma-separated: all, none, side, level:M, muscle:K, random, or a number in [0, 1]")
    worm.add_argument("--ceiling", type=float, default=None, help="force ceiling lambda [Pa] (default lambda_0 = 2000)")
    worm.add_argument("--device", default="cpu", help='Warp device (default cpu)')
    worm.add_argument("--dtype", default="float32", choices=["float32", "float64"], help="precision (default float32)")
    worm.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    if args.command == "worm":
        import warp as wp

        wp.config.quiet = True
        from .demo import run_worm_demo

        rows = run_worm_demo(patterns=args.patterns.split(","), ceiling=args.ceiling, device=args.device,
                             dtype=args.dtype, progress=not args.no_progress)
        return 0 if not any(r["nonfinite"] for r in rows) else 1
    if args.command == "demo":
        import warp as wp

        wp.config.quiet = True
        from .demo import run_demo

        rows = run_demo(worlds=args.worlds, device=args.device, dtype=args.dtype, progress=not args.no_progress)
        return 0 if all(abs(r["error"]) < 0.01 and not r["nonfinite"] for r in rows) else 1
    return 2


def _default_patterns():
    from .demo import DEFAULT_PATTERNS

    return DEFAULT_PATTERNS


if __name__ == "__main__":
    raise SystemExit(main())
