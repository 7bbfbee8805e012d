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
    tr = sub.add_parser("train", help="train the paper's PPO agent on the reaching task")
    tr.add_argument("--corner", type=int, default=8, help="target corner 1-8 (default 8)")
    tr.add_argument("--adaptive", action=argparse.BooleanOptionalAction, default=True,
                    help="muscle adaptation on/off (default on)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--episodes", type=int, default=None, help="episodes in all (default 8,500, the paper's)")
    tr.add_argument("--num-envs", type=int, default=1, help="worms stepped together for this agent (default 1)")
    tr.add_argument("--device", default="cpu", help='simulation device, "cpu" or "cuda:0" (default cpu)')
    tr.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    tr.add_argument("--control-steps", type=int, default=1, help="actions per episode (default 1, the paper's)")
    tr.add_argument("--episode-duration", type=float, default=None,
                    help="T [s] an episode's activation is held (default: the worm config's, 0.35 s)")
    tr.add_argument("--normalize", action="store_true", help="wrap the env in SB3's VecNormalize")
    tr.add_argument("--checkpoint-every", type=int, default=500, help="episodes between checkpoints (default 500)")
    tr.add_argument("--record-every", type=int, default=0,
                    help="record an evaluation rollout every N episodes into RUN/recordings (default off)")
    tr.add_argument("--record-format", default="rrd", help="rrd, usd or rrd,usd (default rrd)")
    tr.add_argument("--out", default=None, help="run directory (default runs/corner<C>-<adaptive|fixed>-seed<S>)")
    tr.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    tr.add_argument("--no-progress", action="store_true")
    ev = sub.add_parser("eval", help="evaluate a trained run")
    ev.add_argument("run", help="run directory")
    ev.add_argument("--episodes", type=int, default=20)
    ev.add_argument("--device", default=None, help="simulation device (default: the run's)")
    rec = sub.add_parser("record", help="record rollouts to Rerun (.rrd) and/or USD (.usdc), headless")
    src = rec.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", help="a trained run directory (its policy and final ceilings)")
    src.add_argument("--activation", help="a pattern (all, side, level:M, muscle:K, random, 0.5) or a .npy/.csv file")
    rec.add_argument("--rrd", help="write a Rerun recording here (.rrd)")
    rec.add_argument("--usd", help="write a USD stage here (.usdc)")
    rec.add_argument("--episodes", type=int, default=1)
    rec.add_argument("--stride", type=int, default=10, help="substeps between frames (default 10 = 2 ms)")
    rec.add_argument("--worms", type=int, default=1, help="worms for --activation (default 1)")
    rec.add_argument("--include", default=None, help="comma-separated worm indices to record (default all)")
    rec.add_argument("--corner", type=int, default=8, help="target corner for --activation (default 8)")
    rec.add_argument("--device", default=None)
    rec.add_argument("--no-progress", action="store_true")
    st = sub.add_parser("study", help="the paper's study: corners x {adaptive, non-adaptive} x seeds PPO agents, "
                                      "all worms in one batched simulation")
    st.add_argument("--corners", default="1,2,3,4,5,6,7,8", help="comma-separated corners (default all 8)")
    st.add_argument("--adaptive", default="both", choices=["both", "adaptive", "fixed"])
    st.add_argument("--seeds", type=int, default=5, help="seeds per corner and mode (default 5: 101..105)")
    st.add_argument("--episodes", type=int, default=None, help="episodes per agent (default 8,500)")
    st.add_argument("--device", default="cpu")
    st.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    st.add_argument("--workers", type=int, default=0, help="agent processes (default: one per core)")
    st.add_argument("--checkpoint-every", type=int, default=500, help="episodes between checkpoints (even)")
    st.add_argument("--episode-duration", type=float, default=None, help="T [s] (default 0.35)")
    st.add_argument("--out", default="runs/study", help="run directory (default runs/study)")
    st.add_argument("--resume", action="store_true", help="continue the study in --out from its last checkpoint")
    st.add_argument("--backend", default="local", choices=["local", "ray"],
                    help="local: one batched simulation here; ray: shard the agents over Ray workers (warpworm[ray])")
    st.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: start a local one)")
    st.add_argument("--shards", type=int, default=None, help="Ray shards (default: one per GPU, else 2)")
    st.add_argument("--no-progress", action="store_true")
    fg = sub.add_parser("figures", help="regenerate a study's figures (PNG + PDF) and results.md")
    fg.add_argument("run", help="study directory")
    fg.add_argument("--agent", type=int, default=None, help="agent for the adaptation history")
    fg.add_argument("--device", default="cpu",
                    help="Warp device that builds the worm geometry of the heatmap (default cpu; "
                         "cuda:0 where no CPU compiler is installed)")
    pg = sub.add_parser("progress", help="how far a study (running or stopped) is: episodes on disk, measured "
                                         "rate, time left (from RUN_DIR/hub/progress.jsonl; quick, no figures)")
    pg.add_argument("run", help="study directory")
    args = parser.parse_args(argv)
    if args.command == "progress":
        import time
        from pathlib import Path

        from .study.figures import timing_section

        logs = sorted(Path(args.run).glob("hub/progress.jsonl")) + sorted(Path(args.run).glob("shards/*/hub/progress.jsonl"))
        if not logs:
            parser.error(f"{args.run}: no hub/progress.jsonl (not a study directory, or no result part written yet)")
        print(timing_section(args.run).strip())
        age = time.time() - max(p.stat().st_mtime for p in logs)
        print(f"\nLast result part written {age:.0f} s ago.")
        return 0
    if args.command in ("study", "figures"):
        import warp as wp

        wp.config.quiet = True
        if args.command == "figures":
            from .study.figures import make_all

            for path in make_all(args.run, agent=args.agent, device=args.device):
                print(path)
            return 0
        from .study import StudyConfig, run_study

        modes = {"both": [True, False], "adaptive": [True], "fixed": [False]}[args.adaptive]
        cfg = StudyConfig(corners=[int(c) for c in args.corners.split(",")], adaptive=modes, seeds=args.seeds,
                          episodes=args.episodes or (0 if args.resume else 8500), device=args.device, dtype=args.dtype,
                          workers=args.workers, checkpoint_every=args.checkpoint_every,
                          episode_duration=args.episode_duration)
        if args.backend == "ray":
            from .study.distributed import run_study_ray

            res = run_study_ray(cfg, args.out, shards=args.shards, address=args.ray_address, resume=args.resume)
            print(f"study {args.out}: {res['agents']} agents in {res['shards']} Ray shards, {res['wall_s']:.0f} s "
                  f"(slowest shard)")
            print(f"results: {args.out}/shards/*/results/*.parquet; figures: warpworm figures {args.out}")
            return 0
        summary = run_study(cfg, args.out, resume=args.resume, progress=not args.no_progress)
        print(f"study {args.out}: {summary['agents']} agents x {summary['episodes']} episodes in {summary['wall_s']:.0f} s "
              f"(simulation {summary['simulate_s']:.0f} s, waiting for agents {summary['agents_s']:.0f} s, "
              f"I/O {summary['io_s']:.0f} s; {summary['workers']} agent processes)")
        print(f"results: {args.out}/results/*.parquet; figures: warpworm figures {args.out}")
        return 0
    if args.command == "record":
        import warp as wp

        wp.config.quiet = True
        from .recording.record import record

        include = None if args.include is None else [int(i) for i in args.include.split(",")]
        res = record(args.run, args.activation, rrd=args.rrd, usd=args.usd, corner=args.corner, worms=args.worms,
                     episodes=args.episodes, frame_stride=args.stride, include=include, device=args.device,
                     progress=not args.no_progress)
        print(f"recorded {res['frames']} frames x {res['worms']} worms in {res['simulate_s']:.1f} s")
        for kind in ("rrd", "usd"):
            if kind in res:
                print(f"  {res[kind]}: {res[kind + '_bytes'] / 1e6:.1f} MB written in {res[kind + '_s']:.1f} s")
        return 0
    if args.command in ("train", "eval"):
        import warp as wp

        wp.config.quiet = True
        from . import training

        if args.command == "eval":
            res = training.evaluate(args.run, args.episodes, device=args.device)
            print(f"{args.run}: {res['episodes']} episodes, reward {res['mean_reward']:.4f} +- {res['std_reward']:.4f}, "
                  f"distance {res['mean_distance_mm']:.3f} mm, success {100 * res['success_rate']:.0f}%")
            return 0
        if args.resume:
            if args.out is None:
                parser.error("--resume needs --out RUN_DIR")
            overrides = {} if args.episodes is None else {"episodes": args.episodes}
            cfg = training.load_run_config(args.out, **overrides)
        else:
            cfg = training.RunConfig(corner=args.corner, adaptive=args.adaptive, seed=args.seed,
                                     episodes=8500 if args.episodes is None else args.episodes,
                                     num_envs=args.num_envs, device=args.device, dtype=args.dtype,
                                     control_steps=args.control_steps, normalize=args.normalize,
                                     episode_duration=args.episode_duration, record_every=args.record_every,
                                     record_formats=args.record_format,
                                     checkpoint_every=args.checkpoint_every)
        out = args.out or training.default_run_dir(cfg)
        summary = training.train(cfg, out, resume=args.resume, progress=not args.no_progress)
        print(f"run {out}: {summary['episodes']} episodes in {summary['wall_s']:.0f} s; mean reward first 100 "
              f"{summary['first100_mean_reward']:.3f}, last 100 {summary['last100_mean_reward']:.3f}; best distance "
              f"{summary['best_distance_mm']:.3f} mm")
        print(f"outputs: {out}/episodes.csv (per episode), {out}/model.zip, {out}/ceilings.npy, {out}/tb "
              f"(tensorboard --logdir {out}/tb), {out}/checkpoints/")
        return 0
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
