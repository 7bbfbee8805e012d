"""``warpworm`` command line (argparse; one subcommand per job).

A user's mistake -- a bad value, a missing run or study folder, an output path that cannot be
written, a Warp device this machine does not have -- ends in one line on stderr,
``warpworm <command>: error: <what is wrong and what to do>``, and exit code 2, before any
simulation starts; ``warpworm --debug ...`` raises it with its traceback instead. Any other
exception is a bug and keeps its traceback. Warp's start-up and module-load lines are shown only
with ``--verbose``.

The commands that read finished studies (``compare``, ``branch``, ``compare-branches``,
``compare-rankings``, ``replay``, ``update-signal``, ``where-runs-part``) are the modules of
:mod:`warpworm.analysis`: each gives its command's arguments and runs it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from .analysis import VERBS as ANALYSES
from .analysis import module as analysis_module
from .rundir.errors import RunFolderError
from .rundir.resume import changeable_flags

USER_ERRORS = (
    ValueError,
    FileNotFoundError,
    FileExistsError,
    NotADirectoryError,
    IsADirectoryError,
    PermissionError,
    RunFolderError,
)
"""Exceptions that mean the command was asked for something it cannot do (reported in one line)."""

_NO_CUDA_DRIVER = "Could not find or load the NVIDIA CUDA driver"


class _Parser(argparse.ArgumentParser):
    """argparse, with its usage errors in the one-line form of every other mistake (exit code 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_global_flags(parser: argparse.ArgumentParser, default) -> None:
    """``--debug`` / ``--verbose``, accepted before the command and after it (``default``:
    ``False`` on the top-level parser, ``SUPPRESS`` on the commands so they do not reset it)."""
    parser.add_argument(
        "--debug",
        action="store_true",
        default=default,
        help="show the Python traceback of an error instead of a one-line message",
    )
    parser.add_argument(
        "--verbose", action="store_true", default=default, help="show Warp's start-up and module-load messages"
    )


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="warpworm", description="Batched Cosserat-rod worms in NVIDIA Warp")
    parser.add_argument("--version", action="version", version=f"warpworm {__version__}")
    _add_global_flags(parser, False)
    common = _Parser(add_help=False)
    _add_global_flags(common, argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = sub.add_parser(
        "demo", parents=[common], help="relax a batch of clamped cantilevers and compare with beam theory"
    )
    demo.add_argument("--worlds", type=int, default=4, help="number of worlds (default 4)")
    demo.add_argument("--device", default="cpu", help='Warp device, e.g. "cpu" or "cuda:0" (default cpu)')
    demo.add_argument("--dtype", default="float64", choices=["float32", "float64"], help="precision (default float64)")
    demo.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    worm = sub.add_parser(
        "worm", parents=[common], help="hold activation patterns on the 42-muscle lattice worm for one episode"
    )
    worm.add_argument(
        "--patterns",
        default=",".join(_default_patterns()),
        help="comma-separated: all, none, side, level:M, muscle:K, random, or a number in [0, 1]",
    )
    worm.add_argument("--ceiling", type=float, default=None, help="force ceiling lambda [Pa] (default lambda_0 = 2000)")
    worm.add_argument("--device", default="cpu", help="Warp device (default cpu)")
    worm.add_argument("--dtype", default="float32", choices=["float32", "float64"], help="precision (default float32)")
    worm.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    _add_snake(sub, common)
    tr = sub.add_parser("train", parents=[common], help="train a PPO agent: the paper's reaching task, or --task crawl")
    # defaults are None where the flag sets a RunConfig field: a --resume compares only what is given
    tr.add_argument(
        "--task",
        default=None,
        choices=["reach", "crawl"],
        help="reach: the paper's task, one target corner (default); crawl: the worm on the ground, "
        "rewarded for the distance it crawls forward (warpworm/LatticeWormCrawl-v0; defaults: 3,000 "
        "episodes of K = 10 actions of 0.1 s, PPO n_steps = 20)",
    )
    tr.add_argument("--corner", type=int, default=None, help="reach: target corner 1-8 (default 8)")
    tr.add_argument(
        "--adaptive", action=argparse.BooleanOptionalAction, default=None, help="muscle adaptation on/off (default on)"
    )
    tr.add_argument("--seed", type=int, default=None, help="PPO and env seed (default 0)")
    tr.add_argument(
        "--episodes", type=int, default=None, help="episodes in all (default 8,500, the paper's; crawl: 3,000)"
    )
    tr.add_argument("--num-envs", type=int, default=None, help="worms stepped together for this agent (default 1)")
    tr.add_argument(
        "--device", default=None, help='simulation device, "cpu" or "cuda:0" (default cpu; on a --resume: the run\'s)'
    )
    tr.add_argument("--dtype", default=None, choices=["float32", "float64"], help="precision (default float32)")
    tr.add_argument(
        "--control-steps", type=int, default=None, help="actions per episode (default 1, the paper's; crawl: 10)"
    )
    tr.add_argument(
        "--episode-duration",
        type=float,
        default=None,
        help="T [s] of an episode (default: the worm config's, 0.35 s; crawl: 1.0 s)",
    )
    tr.add_argument(
        "--normalize",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="wrap the env in SB3's VecNormalize (default off)",
    )
    tr.add_argument(
        "--atrophy",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="atrophy from disuse between episodes (beyond the paper; rate and floor from the worm config; "
        "default off)",
    )
    tr.add_argument(
        "--fatigue",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="muscle fatigue within and rest between episodes (beyond the paper; tau_f, tau_r and the rest "
        "interval from the worm config's [fatigue]); adds each muscle's capacity to the observation "
        "(default off)",
    )
    tr.add_argument("--checkpoint-every", type=int, default=None, help="episodes between checkpoints (default 500)")
    tr.add_argument(
        "--learner",
        default=None,
        choices=["sb3", "batched"],
        help="sb3: SB3's PPO.learn (the reference; default); batched: the study's batched PPO with one "
        "agent, SB3's update for update, its update and rollout step CUDA graphs on the run's "
        "GPU with --device cuda:N (one env, no --normalize)",
    )
    tr.add_argument(
        "--record-every",
        type=int,
        default=None,
        help="record an evaluation rollout every N episodes into RUN/recordings (default 0: off)",
    )
    tr.add_argument("--record-format", default=None, help="rrd, usd or rrd,usd (default rrd)")
    tr.add_argument("--out", default=None, help="run directory (default runs/corner<C>-<adaptive|fixed>-seed<S>)")
    tr.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its newest readable checkpoint, as the same experiment: "
        f"only {changeable_flags('RunConfig', _TRAIN_FIELDS.values())} may differ from the run's own "
        "settings; any other setting flag given must equal the run's",
    )
    tr.add_argument("--no-progress", action="store_true")
    ev = sub.add_parser("eval", parents=[common], help="evaluate a trained run")
    ev.add_argument("run", help="run directory")
    ev.add_argument("--episodes", type=int, default=20)
    ev.add_argument("--device", default=None, help="simulation device (default: the run's)")
    rec = sub.add_parser(
        "record", parents=[common], help="record rollouts to Rerun (.rrd) and/or USD (.usdc), headless"
    )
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
    rec.add_argument(
        "--fatigue",
        action="store_true",
        help="--activation: with muscle fatigue (the capacity f is plotted and written as a USD "
        "primvar); a --run records with its own setting",
    )
    rec.add_argument(
        "--layout",
        default="grid",
        choices=["grid", "overlay"],
        help="how several worms are drawn: grid = side by side (display offsets only; the data stay "
        "physical), overlay = all where they are simulated, on top of each other (default grid)",
    )
    rec.add_argument(
        "--spacing",
        type=float,
        default=None,
        metavar="METRES",
        help="--layout grid: distance between neighbouring worms [m] (default 1.5 x the lattice "
        "diameter: 0.1125 m for the bundled worm)",
    )
    rec.add_argument(
        "--radius-scale",
        default="0.3,0.8",
        metavar="S[,M]",
        help="drawn / true radius, one factor for helices and muscles or S,M for each, so the "
        "lattice's gaps and its muscles show; 1 = the true radii, which the USD keeps as "
        "primvars:radius either way (default 0.3,0.8: helices 3 mm, muscles 4 mm)",
    )
    rec.add_argument("--device", default=None)
    rec.add_argument("--no-progress", action="store_true")
    st = sub.add_parser(
        "study",
        parents=[common],
        help="the paper's study: corners x {adaptive, non-adaptive} x seeds PPO agents, "
        "all worms in one batched simulation; --task crawl: adaptive vs fixed muscles over seeds on the "
        "crawl task, each agent its own run; corners do not apply",
        description="The paper's study (--task reach, the default): corners x {adaptive, non-adaptive} x seeds "
        "PPO agents, all worms in one batched lockstep simulation. --task crawl: adaptive vs fixed muscles "
        "over seeds on the crawl task; each agent its own run; corners do not apply.",
    )
    # defaults are None where the flag sets a StudyConfig field: a --resume compares only what is given
    st.add_argument(
        "--task",
        default=None,
        choices=["reach", "crawl"],
        help="reach: the paper's study, corners x modes x seeds in one batched lockstep simulation (default); "
        "crawl: modes x seeds on the crawl task (warpworm/LatticeWormCrawl-v0), each agent its own run "
        "(warpworm train --task crawl, one after another or --workers at a time, with --num-envs worms each, in "
        "OUT/agents/<adaptive|fixed>-seed<s>/); corners "
        "do not apply, and the reach-only flags (--corners, --atrophy, --fatigue, --worm-config, "
        "--reward-distance-unit, --backend, --ray-address, --shards) are refused. Defaults: 3 seeds from 101, "
        "both modes, 3,000 episodes; OUT/results.md, summary.json, distance_per_episode.png, ceilings.png. "
        "A --resume of a crawl study needs no --task",
    )
    st.add_argument("--corners", default=None, help="comma-separated corners (default all 8: 1,2,3,4,5,6,7,8)")
    st.add_argument(
        "--adaptive",
        "--modes",
        default=None,
        choices=["both", "adaptive", "fixed"],
        help="muscle modes (default both)",
    )
    st.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="seeds per corner and mode (default 5: --first-seed .. --first-seed + 4; crawl: 3)",
    )
    st.add_argument(
        "--first-seed",
        type=int,
        default=None,
        help="the first PPO seed (default 101, the paper's; e.g. 103 with --seeds 2 adds seeds "
        "103 and 104 to a study of seeds 101 and 102)",
    )
    st.add_argument("--episodes", type=int, default=None, help="episodes per agent (default 8,500; crawl: 3,000)")
    st.add_argument("--device", default=None, help="simulation device (default cpu; on a --resume: the study's)")
    st.add_argument("--dtype", default=None, choices=["float32", "float64"], help="precision (default float32)")
    st.add_argument(
        "--learner",
        default=None,
        choices=["sb3", "batched"],
        help="sb3: each agent SB3's own PPO in --workers processes (the reference; default); batched: "
        "all agents' PPO in this process as batched tensor ops (SB3's update for update; on the "
        "study's CUDA device with --device cuda:N); crawl: each agent's run's learner, as warpworm train --learner",
    )
    st.add_argument(
        "--workers",
        type=int,
        default=None,
        help="agent processes of the sb3 learner (default 0: one per core); crawl: agent runs at the same "
        "time, each in its own process (default 1)",
    )
    st.add_argument(
        "--num-envs",
        type=int,
        default=None,
        help="crawl: worms per agent, each with its own muscles, one PPO learning from all (default 1)",
    )
    st.add_argument(
        "--checkpoint-every", type=int, default=None, help="episodes between checkpoints (even; default 500)"
    )
    st.add_argument("--episode-duration", type=float, default=None, help="T [s] (default 0.35)")
    st.add_argument(
        "--atrophy",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="atrophy from disuse between episodes for every worm (beyond the paper; default off)",
    )
    st.add_argument(
        "--fatigue",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="muscle fatigue within and rest between episodes for every worm (beyond the paper; default off)",
    )
    st.add_argument(
        "--worm-config",
        default=None,
        metavar="TOML",
        help="a worm config for every worm, e.g. a design of warpworm codesign (default: the bundled worm)",
    )
    st.add_argument(
        "--reward-distance-unit",
        type=float,
        default=None,
        metavar="U",
        help="u [m] of the reward's distance term -(n/u)^2 (default 1: the paper's -n^2 in metres; "
        "0.001 gives it a slope inside each reward tier, beyond the paper)",
    )
    st.add_argument("--out", default=None, help="run directory (default runs/study; --task crawl: runs/study-crawl)")
    st.add_argument(
        "--resume",
        action="store_true",
        help="continue the study in --out from its newest readable checkpoint, as the same experiment: "
        f"only {changeable_flags('StudyConfig', _STUDY_FIELDS.values())} may differ from the "
        "study's own settings; any other setting flag given must equal the study's",
    )
    st.add_argument(
        "--backend",
        default="local",
        choices=["local", "ray"],
        help="local: one batched simulation here; ray: shard the agents over Ray workers (warpworm[ray])",
    )
    st.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: start a local one)")
    st.add_argument("--shards", type=int, default=None, help="Ray shards (default: one per GPU, else 2)")
    st.add_argument("--no-progress", action="store_true")
    fg = sub.add_parser("figures", parents=[common], help="regenerate a study's figures (PNG + PDF) and results.md")
    fg.add_argument("run", help="study directory")
    fg.add_argument("--agent", type=int, default=None, help="agent for the adaptation history")
    fg.add_argument(
        "--device",
        default="cpu",
        help="Warp device that builds the worm geometry of the heatmap (default cpu; "
        "cuda:0 where no CPU compiler is installed)",
    )
    cd = sub.add_parser(
        "codesign",
        parents=[common],
        help="rank the muscles from a study's successful agents, build worms with only the top k, "
        "and measure their reach (direct search) against random k-subsets",
    )
    cd.add_argument("run", metavar="STUDY_DIR", help="study directory (with its per-episode results/*.parquet)")
    cd.add_argument("--k", default="6,12,20,30", help="comma-separated numbers of muscles to keep (default 6,12,20,30)")
    cd.add_argument("--corners", default=None, help="comma-separated corners (default: the study's)")
    cd.add_argument("--random-subsets", type=int, default=20, help="random k-subsets per k, the baseline (default 20)")
    cd.add_argument("--seed", type=int, default=0, help="seed of the random subsets (default 0)")
    cd.add_argument(
        "--last",
        type=int,
        default=500,
        help="episodes at the end of each agent's run that the score looks at (default 500)",
    )
    cd.add_argument("--iterations", type=int, default=12, help="direct-search iterations per design (default 12)")
    cd.add_argument("--episode-duration", type=float, default=None, help="T [s] (default: the study's, else 0.35)")
    cd.add_argument("--device", default="cpu", help='Warp device, "cpu" or "cuda:0" (default cpu)')
    cd.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    cd.add_argument(
        "--train-episodes",
        type=int,
        default=0,
        help="also train PPO agents (a study per design) on the full worm and each overall top-k "
        "design for this many episodes (default 0: skip)",
    )
    cd.add_argument("--train-seeds", type=int, default=1, help="PPO seeds per corner and mode (default 1)")
    cd.add_argument(
        "--learner",
        choices=["sb3", "batched"],
        default="sb3",
        help="the PPO studies' learner, as for warpworm study (default sb3)",
    )
    cd.add_argument("--workers", type=int, default=0, help="agent processes of the sb3 learner (default: one per core)")
    cd.add_argument("--out", default=None, help="output folder (default STUDY_DIR/codesign)")
    cd.add_argument("--no-progress", action="store_true")
    pg = sub.add_parser(
        "progress",
        parents=[common],
        help="how far a study (running or stopped) is: episodes on disk, measured "
        "rate, time left (from RUN_DIR/hub/progress.jsonl; quick, no figures)",
    )
    pg.add_argument("run", help="study directory")
    _add_analyses(sub, common)
    return parser


def _add_snake(sub, common: argparse.ArgumentParser) -> None:
    """``warpworm snake``: PyElastica's continuum snake, one gait or a CMA-ES search of gaits."""
    sn = sub.add_parser(
        "snake",
        parents=[common],
        help="PyElastica's continuum snake: its average forward and lateral speed for a gait "
        "(default the example's optimised one), or --optimize the gait by CMA-ES",
    )
    sn.add_argument(
        "--b-coeff",
        nargs="+",
        default=None,
        metavar="A",
        help="the six B-spline amplitudes of the muscle torque [N m], space- or comma-separated "
        "(default the example's optimised 3.4e-3 3.3e-3 4.2e-3 2.6e-3 3.6e-3 3.5e-3); with "
        "--optimize: the start",
    )
    sn.add_argument(
        "--wavelength",
        type=float,
        default=None,
        help="wavelength of the torque wave [L] (default the example's optimised 1.0); with --optimize: the start",
    )
    sn.add_argument(
        "--periods",
        type=float,
        default=11.0,
        help="muscle periods simulated, T = 2 s each (default 11, the example's; at least 3, as the "
        "example's post-processing needs)",
    )
    sn.add_argument("--dtype", default="float64", choices=["float32", "float64"], help="precision (default float64)")
    sn.add_argument("--device", default="cpu", help='Warp device, e.g. "cpu" or "cuda:0" (default cpu)')
    sn.add_argument("--json", default=None, metavar="PATH", help="save the run's result here (.json)")
    sn.add_argument(
        "--optimize",
        action="store_true",
        help="search the six amplitudes and the wavelength by CMA-ES (the cma package), each "
        "generation one batched model of --population snakes, the fitness their forward speed",
    )
    sn.add_argument("--population", type=int, default=None, help="--optimize: gaits per generation (default 64)")
    sn.add_argument("--generations", type=int, default=None, help="--optimize: generations (default 20)")
    sn.add_argument(
        "--sigma",
        type=float,
        default=None,
        help="--optimize: CMA-ES's initial step in normalised coordinates, value / the example's "
        "optimised value in each of the seven (default 0.1: 10%% of each)",
    )
    sn.add_argument(
        "--wavelength-bounds",
        nargs="+",
        default=None,
        metavar="L",
        help="--optimize: LO HI, the wavelengths searched [L] (default 0.5 2.0); the amplitudes are bounded >= 0",
    )
    sn.add_argument("--seed", type=int, default=None, help="--optimize: cma's seed, at least 1 (default 1)")
    sn.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="--optimize: output folder for snake_optimize.json (rewritten after every generation) and "
        "speed_per_generation.png; one that already holds a search is refused (default runs/snake-optimize)",
    )
    sn.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def _add_analyses(sub, common: argparse.ArgumentParser) -> None:
    """A command per module of :mod:`warpworm.analysis`, with the module's help line and arguments."""
    for verb in ANALYSES:
        analysis = analysis_module(verb)
        analysis.add_arguments(
            sub.add_parser(verb, parents=[common], help=analysis.HELP, description=analysis.__doc__.split("\n")[0])
        )


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return _run(args)
    except USER_ERRORS as err:
        if args.debug:
            raise
        sys.stdout.flush()
        print(f"warpworm {args.command}: error: {_describe(err)}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None


def _describe(err: BaseException) -> str:
    """The exception as one line (an OSError from ``open``: "PATH: No such file or directory")."""
    if isinstance(err, OSError) and err.filename is not None and err.strerror:
        text = f"{err.filename}: {err.strerror}"
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split())


def _run(args: argparse.Namespace) -> int:
    check = _CHECKS.get(args.command)
    if check is not None:
        check(args)  # every user mistake that can be seen without simulating, before anything runs
    if args.command == "progress":
        return _progress(args)
    _start_warp(args.verbose)
    for device, source, fix in _devices_asked(args):
        _check_device(device, source, fix)
    if args.command in ANALYSES:
        return analysis_module(args.command).run(args)
    if args.command in ("study", "figures"):
        if args.command == "figures":
            from .study.figures import make_all

            for path in make_all(args.run, agent=args.agent, device=args.device):
                print(path)
            return 0
        if args.task == "crawl":
            from .study.crawl import run_from_cli

            return run_from_cli(args)
        from .study import StudyConfig, run_study
        from .study.runner import counted, resume_study_config

        given = _study_settings(args)
        cfg = resume_study_config(args.out, **given) if args.resume else StudyConfig(**given)
        if args.backend == "ray":
            from .study.distributed import run_study_ray

            res = run_study_ray(cfg, args.out, shards=args.shards, address=args.ray_address, resume=args.resume)
            print(
                f"study {args.out}: {counted(res['agents'])} in {counted(res['shards'], 'Ray shard')}, "
                f"{res['wall_s']:.0f} s "
                f"(slowest shard)"
            )
            print(f"results: {args.out}/shards/*/results/*.parquet; figures: warpworm figures {args.out}")
            return 0
        summary = run_study(cfg, args.out, resume=args.resume, progress=not args.no_progress)
        learners = (
            f"batched learner on {summary['learner_device']}"
            + (", its update and rollout step replayed as CUDA graphs" if summary.get("learner_cuda_graph") else "")
            + "".join(
                f"; eager after all: {k} ({why})" for k, why in summary.get("learner_eager_fallbacks", {}).items()
            )
            if summary["learner"] == "batched"
            else counted(summary["workers"], "agent process", "agent processes")
        )
        print(
            f"study {args.out}: {counted(summary['agents'])} x {summary['episodes']} episodes in "
            f"{summary['wall_s']:.0f} s "
            f"(simulation {summary['simulate_s']:.0f} s, learners {summary['agents_s']:.0f} s, "
            f"I/O {summary['io_s']:.0f} s; {learners})"
        )
        print(f"results: {args.out}/results/*.parquet; figures: warpworm figures {args.out}")
        return 0
    if args.command == "codesign":
        return _codesign(args)
    if args.command == "snake":
        return _snake_optimize(args) if args.optimize else _snake(args)
    if args.command == "record":
        from .recording.record import record

        res = record(
            args.run,
            args.activation,
            rrd=args.rrd,
            usd=args.usd,
            corner=args.corner,
            worms=args.worms,
            episodes=args.episodes,
            frame_stride=args.stride,
            include=_index_list(args.include),
            device=args.device,
            progress=not args.no_progress,
            layout=args.layout,
            spacing=args.spacing,
            radius_scale=args.radius_scale,
            fatigue=args.fatigue,
        )
        print(f"recorded {res['frames']} frames x {res['worms']} worms in {res['simulate_s']:.1f} s")
        for kind in ("rrd", "usd"):
            if kind in res:
                print(f"  {res[kind]}: {res[kind + '_bytes'] / 1e6:.1f} MB written in {res[kind + '_s']:.1f} s")
        return 0
    if args.command in ("train", "eval"):
        from . import training

        if args.command == "eval":
            res = training.evaluate(args.run, args.episodes, device=args.device)
            crawl = training.stored_run_config(args.run)["task"] == "crawl"
            print(
                f"{args.run}: {res['episodes']} episodes, reward {res['mean_reward']:.4f} +- {res['std_reward']:.4f}, "
                + (
                    f"distance crawled {res['mean_distance_mm']:.3f} mm per episode"
                    if crawl
                    else f"distance {res['mean_distance_mm']:.3f} mm, success {100 * res['success_rate']:.0f}%"
                )
            )
            return 0
        given = _train_settings(args)
        cfg = training.load_run_config(args.out, **given) if args.resume else training.RunConfig(**given)
        out = args.out or training.default_run_dir(cfg)
        if args.out is None:
            _check_new_run_dir(out, "run", "run.json")
        summary = training.train(cfg, out, resume=args.resume, progress=not args.no_progress)
        crawled = (
            f"; distance crawled per episode, mean of the first 100 {summary['first100_mean_distance_mm']:.3f} mm, "
            f"last 100 {summary['last100_mean_distance_mm']:.3f} mm"
            if cfg.task == "crawl" and summary.get("last100_mean_distance_mm") is not None
            else ""
        )
        print(
            f"run {out}: {summary['episodes']} episodes in {summary['wall_s']:.0f} s; mean reward first 100 "
            f"{summary['first100_mean_reward']:.3f}, last 100 {summary['last100_mean_reward']:.3f}; best distance "
            f"{summary['best_distance_mm']:.3f} mm{crawled}"
        )
        if summary["learner"] == "batched":
            print(
                f"time: simulation {summary['simulate_s']:.1f} s, learner {summary['learner_s']:.1f} s "
                f"({summary['learner_device']}, CUDA graphs {'on' if summary['learner_cuda_graph'] else 'off'}), "
                f"records {summary['io_s']:.1f} s"
            )
        print(
            f"outputs: {out}/episodes.csv (per episode), {out}/model.zip, {out}/ceilings.npy, {out}/tb "
            f"(tensorboard --logdir {out}/tb), {out}/checkpoints/"
        )
        return 0
    if args.command == "worm":
        from .demo import run_worm_demo

        rows = run_worm_demo(
            patterns=args.patterns.split(","),
            ceiling=args.ceiling,
            device=args.device,
            dtype=args.dtype,
            progress=not args.no_progress,
        )
        return 0 if not any(r["nonfinite"] for r in rows) else 1
    if args.command == "demo":
        from .demo import run_demo

        rows = run_demo(worlds=args.worlds, device=args.device, dtype=args.dtype, progress=not args.no_progress)
        return 0 if all(abs(r["error"]) < 0.01 and not r["nonfinite"] for r in rows) else 1
    return 2


_TRAIN_FIELDS = dict(
    task="task",
    corner="corner",
    adaptive="adaptive",
    seed="seed",
    episodes="episodes",
    num_envs="num_envs",
    device="device",
    dtype="dtype",
    control_steps="control_steps",
    episode_duration="episode_duration",
    normalize="normalize",
    atrophy="atrophy",
    fatigue="fatigue",
    checkpoint_every="checkpoint_every",
    learner="learner",
    record_every="record_every",
    record_format="record_formats",
)
"""``warpworm train``'s flags (argparse dest) that set a :class:`~warpworm.training.RunConfig` field."""


def _train_settings(args: argparse.Namespace) -> dict:
    """The RunConfig fields the user gave on the command line (flags left out are None: not given)."""
    return {field: getattr(args, dest) for dest, field in _TRAIN_FIELDS.items() if getattr(args, dest) is not None}


_STUDY_FIELDS = dict(
    corners="corners",
    adaptive="adaptive",
    seeds="seeds",
    first_seed="base_seed",
    episodes="episodes",
    device="device",
    dtype="dtype",
    workers="workers",
    checkpoint_every="checkpoint_every",
    episode_duration="episode_duration",
    atrophy="atrophy",
    fatigue="fatigue",
    worm_config="worm_config",
    reward_distance_unit="reward_distance_unit",
    learner="learner",
)
"""``warpworm study``'s flags (argparse dest) that set a :class:`~warpworm.study.StudyConfig` field."""

_MODES = {"both": [True, False], "adaptive": [True], "fixed": [False]}


def _study_settings(args: argparse.Namespace) -> dict:
    """The StudyConfig fields the user gave on the command line (flags left out are None: not given)."""
    given = {field: getattr(args, dest) for dest, field in _STUDY_FIELDS.items() if getattr(args, dest) is not None}
    if "corners" in given:
        given["corners"] = _corner_list(given["corners"])
    if "adaptive" in given:
        given["adaptive"] = _MODES[given["adaptive"]]
    return given


def _codesign(args: argparse.Namespace) -> int:
    import shlex

    from .codesign.run import parse_ks, run_codesign

    out = Path(args.out) if args.out is not None else Path(args.run) / "codesign"
    rec = run_codesign(
        args.run,
        out,
        ks=parse_ks(args.k),
        corners=None if args.corners is None else _corner_list(args.corners),
        random_subsets=args.random_subsets,
        seed=args.seed,
        last=args.last,
        iterations=args.iterations,
        episode_duration=args.episode_duration,
        dtype=args.dtype,
        device=args.device,
        progress=not args.no_progress,
        command="python -m warpworm " + shlex.join(args.argv),
        train_episodes=args.train_episodes,
        train_seeds=args.train_seeds,
        train_workers=args.workers,
        train_learner=args.learner,
    )
    lam0 = f"{rec['settings']['ceilings'][0]:g}"
    for c in rec["settings"]["corners"]:
        sk = rec["summary"][lam0][str(c)]["smallest_k"]
        ranked = sk["ranked"] if rec["ranking"]["corners"][str(c)]["order"] else "no ranking"
        rnd = (
            f"random (half the subsets) {sk['random_median'] or 'none'}"
            if rec["settings"]["random_subsets"]
            else "no random baseline"
        )
        print(f"corner {c}: smallest k within 1 mm at lambda_0: ranked {ranked or 'none'}, {rnd}")
    print(
        f"outputs: {out}/results.md, {out}/reach_vs_k.png, {out}/ranking.png, {out}/codesign.json, "
        f"{out}/designs/*.toml and *.png"
    )
    return 0


def _snake_settings(args: argparse.Namespace):
    """The snake of ``warpworm snake``: the example's, with the gait and horizon asked for."""
    from .snake import SnakeSettings

    given = {"periods": float(args.periods)}
    if args.b_coeff is not None:
        given["b_coeff"] = tuple(_numbers(args.b_coeff, "--b-coeff", 6))
    if args.wavelength is not None:
        given["wavelength"] = float(args.wavelength)
    return SnakeSettings(**given)


def _describe_gait(settings) -> str:
    from .snake import OPTIMIZED_COEFFICIENTS

    gait = f"amplitudes {', '.join(f'{b:.4g}' for b in settings.b_coeff)} N m, wavelength {settings.wavelength:g} L"
    if (*settings.b_coeff, settings.wavelength) == tuple(OPTIMIZED_COEFFICIENTS):
        gait += " (the example's optimised gait)"
    return gait


def _run_record(args: argparse.Namespace) -> dict:
    """What every ``warpworm snake`` output file records about its run."""
    import datetime
    import shlex

    import warp as wp

    from .host import describe_host

    return dict(
        command="warpworm " + shlex.join(args.argv),
        date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        warp=wp.config.version,
        host=describe_host(args.device),
    )


def _snake(args: argparse.Namespace) -> int:
    import time

    from tqdm.auto import tqdm

    from .snake import EXAMPLE, build_continuum_snake, run_snakes, snake_solver

    settings = _snake_settings(args)
    t0 = time.perf_counter()
    model = build_continuum_snake(1, device=args.device, dtype=args.dtype, settings=settings)
    solver = snake_solver(model, settings)
    state, control = model.state(), model.control()
    build_s = time.perf_counter() - t0
    with tqdm(total=settings.last_record_step, unit="step", desc="snake", disable=args.no_progress) as bar:
        t0 = time.perf_counter()
        run = run_snakes(model, solver, state, control, settings, progress=lambda k: bar.update(k - bar.n))
        wall_s = time.perf_counter() - t0
    forward, lateral, finite = float(run.forward[0]), float(run.lateral[0]), bool(run.finite[0])
    L = settings.base_length
    print(
        f"continuum snake ({args.dtype}, {model.device}): {settings.periods:g} periods, "
        f"{settings.last_record_step} steps of {settings.step_dt:.8g} s to the last of the example's records "
        f"(of its {settings.total_steps}) in {wall_s:.1f} s wall (model built in {build_s:.1f} s)"
    )
    print(f"gait: {_describe_gait(settings)}")
    if finite:
        print(f"average forward speed: {forward:.6g} m/s = {forward / L:.6g} L/s")
        print(f"average lateral speed: {lateral:.6g} m/s = {lateral / L:.6g} L/s")
    else:
        print("the snake went non-finite: no speed")
    if args.json is not None:
        from .rundir.files import write_text_atomic

        record = _run_record(args) | dict(
            case=EXAMPLE,
            dtype=args.dtype,
            device=str(model.device),
            settings=settings.as_dict(),
            finite=finite,
            speed=dict(
                forward_m_per_s=forward if finite else None,
                lateral_m_per_s=lateral if finite else None,
                forward_L_per_s=forward / L if finite else None,
                lateral_L_per_s=lateral / L if finite else None,
            ),
            wall_s=wall_s,
            build_s=build_s,
        )
        Path(args.json).absolute().parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.json, json.dumps(record, indent=1) + "\n")
        print(f"saved: {args.json}")
    return 0 if finite else 1


def _snake_optimize(args: argparse.Namespace) -> int:
    import dataclasses

    from .rundir.files import write_text_atomic
    from .snake_optimize import optimize_gait, plot_speed_per_generation

    settings = _snake_settings(args)
    o = _snake_optimize_options(args)
    out = Path(o.pop("out"))
    record = _run_record(args)

    def save(res) -> None:
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / SNAKE_OPTIMIZE_JSON, json.dumps(record | res.as_dict(), indent=1) + "\n")

    res = optimize_gait(
        settings=settings, device=args.device, dtype=args.dtype, progress=not args.no_progress, callback=save, **o
    )
    plot_speed_per_generation(res, out / "speed_per_generation.png")
    L = settings.base_length
    ran = len(res.forward)
    print(
        f"continuum snake CMA-ES ({args.dtype}, {args.device}): {ran} generation{'s' * (ran != 1)} x "
        f"{res.population} snakes of {settings.periods:g} periods in {res.wall_s:.1f} s wall "
        f"({res.wall_s / ran:.1f} s per generation)"
        + (f"; cma stopped early: {', '.join(res.stop)}" if res.stop else "")
    )
    print(f"start: {_describe_gait(settings)}: forward {res.start_forward:.6g} m/s = {res.start_forward / L:.6g} L/s")
    if res.best_generation >= 0:
        best = dataclasses.replace(settings, b_coeff=res.best_b_coeff, wavelength=res.best_wavelength)
        print(
            f"best (generation {res.best_generation}): {_describe_gait(best)}: forward {res.best_forward:.6g} m/s "
            f"= {res.best_forward / L:.6g} L/s, lateral {res.best_lateral:.6g} m/s"
        )
    else:
        print("best: none -- every snake went non-finite")
    print(f"outputs: {out / SNAKE_OPTIMIZE_JSON}, {out / 'speed_per_generation.png'}")
    return 0 if res.best_generation >= 0 else 1


def _progress(args: argparse.Namespace) -> int:
    import time

    from .study.figures import timing_section

    print(timing_section(args.run).strip())
    logs = _progress_logs(args.run)
    age = time.time() - max(p.stat().st_mtime for p in logs)
    print(f"\nLast result part written {age:.0f} s ago.")
    return 0


# --- Warp: quiet start-up, devices ------------------------------------------------------------


def _start_warp(verbose: bool) -> None:
    """Set Warp's verbosity (before any module loads) and initialise it.

    Quiet unless ``verbose``: no start-up banner, no "Module ... load on device ... took" lines, and
    no "Could not find or load the NVIDIA CUDA driver" warning -- which Warp's native library
    writes straight to the process's stderr on every machine without an NVIDIA driver; a
    ``--device cuda:N`` asked for there is reported by :func:`_check_device` instead. Anything else
    Warp writes while starting is passed on."""
    import warp as wp

    wp.config.quiet = not verbose  # Warp releases without log_level
    if hasattr(wp.config, "log_level"):
        wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING
    if verbose:
        wp.init()
        return
    import tempfile

    with tempfile.TemporaryFile() as captured:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(captured.fileno(), 2)
        try:
            wp.init()
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        text = captured.read().decode(errors="replace")
    kept = [line for line in text.splitlines() if _NO_CUDA_DRIVER not in line]
    if kept:
        print("\n".join(kept), file=sys.stderr)


def _devices_asked(args: argparse.Namespace) -> list[tuple[str, str, str]]:
    """The Warp devices this command will simulate on, each with where it was asked for (--device,
    or a run's own device where --device is left out) and what to do where it is not there."""
    if args.command == "study" and args.backend == "ray" and args.ray_address:
        return []  # the cluster's machines, not this one, simulate
    if args.command in ("train", "study") and args.resume and getattr(args, "device", None) is None:
        stored = _run_config(args.out) if args.command == "train" else _study_info(args.out).get("config", {})
        device = stored.get("device", "cpu")  # --resume goes on where the run was, unless --device moves it
        return [
            (
                device,
                f"the {'run' if args.command == 'train' else 'study'}'s device {device} (its "
                f"{'run' if args.command == 'train' else 'study'}.json)",
                "continue it on a machine that has it, or move it with --device",
            )
        ]
    if getattr(args, "device", None) is not None:
        return [(args.device, f"--device {args.device}", "use --device cpu")]
    if args.command in ("eval", "record") and args.run is not None:
        device = _run_config(args.run).get("device", "cpu")
        return [(device, f"the run's device {device} (its run.json)", "add --device cpu")]
    if args.command == "replay":
        device = _study_info(args.study).get("config", {}).get("device", "cpu")
        return [(device, f"the study's device {device} (its study.json)", "add --device cpu")]
    return []


def _check_device(device: str, source: str, fix: str) -> None:
    import warp as wp

    name = str(device)
    if name.startswith("cuda") and wp.get_cuda_device_count() == 0:
        # (not wp.get_device: where no driver loads, asking it for "cuda" prints native CUDA errors)
        raise ValueError(f"{source}: this machine has no CUDA device (Warp found no NVIDIA GPU or driver); {fix}")
    try:
        wp.get_device(name)
    except (ValueError, RuntimeError):
        if name.startswith("cuda"):
            devices = ", ".join(str(d) for d in wp.get_cuda_devices())
            raise ValueError(f"{source}: no such CUDA device; this machine has {devices} (and cpu); {fix}") from None
        raise ValueError(f"{source}: unknown Warp device; {fix} or --device cuda:N") from None


# --- checks of each command's arguments, before anything runs -----------------------------------


def _at_least(value, low, flag: str) -> None:
    if value is not None and value < low:
        raise ValueError(f"{flag} must be at least {low}, got {value}")


def _positive(value, flag: str) -> None:
    if value is not None and not value > 0:
        raise ValueError(f"{flag} must be positive, got {value}")


def _check_corner(corner: int, flag: str = "--corner") -> None:
    if not 1 <= corner <= 8:
        raise ValueError(f"{flag} must be a corner 1-8 of the target cube, got {corner}")


def _corner_list(text: str) -> list[int]:
    try:
        corners = [int(c) for c in text.split(",")]
    except ValueError:
        raise ValueError(f"--corners {text!r}: expected comma-separated numbers 1-8, e.g. 1,2,8") from None
    for c in corners:
        _check_corner(c, "--corners")
    return corners


def _index_list(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        return [int(i) for i in text.split(",")]
    except ValueError:
        raise ValueError(f"--include {text!r}: expected comma-separated worm indices, e.g. 0,2") from None


def _check_folder(path: str, kind: str) -> Path:
    """``path`` is an existing folder (``kind``: "run" or "study", for the message)."""
    p = Path(path)
    hint = f"give a {kind} folder written by warpworm {'train --out' if kind == 'run' else 'study --out'}"
    if not p.exists():
        raise FileNotFoundError(f"{path}: no such folder; {hint}")
    if not p.is_dir():
        raise NotADirectoryError(f"{path}: is a file, not a folder; {hint}")
    return p


def _run_config(run: str) -> dict:
    p = _check_folder(run, "run")
    if not (p / "run.json").exists():
        raise FileNotFoundError(f"{run}: not a warpworm run (no run.json); give a folder written by warpworm train")
    try:
        return json.loads((p / "run.json").read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{run}/run.json: not readable ({err})") from None


def _check_writable_dir(path: str | Path, flag: str) -> None:
    """``path`` is, or can be made, a folder this process writes into."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise NotADirectoryError(f"{flag} {path}: is a file, not a folder; choose another {flag}")
        if not os.access(p, os.W_OK | os.X_OK):
            raise PermissionError(f"{flag} {path}: this folder is not writable; choose another {flag}")
        return
    parent = p.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise NotADirectoryError(
            f"{flag} {path}: cannot be created, {parent} is a file, not a folder; choose another {flag}"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"{flag} {path}: cannot be created, {parent} is not writable; choose another {flag}")


def _check_new_run_dir(path: str | Path, kind: str, marker: str) -> None:
    _check_writable_dir(path, "--out")
    if (Path(path) / marker).exists():
        raise FileExistsError(f"{path} already holds a {kind}; add --resume to continue it, or choose another --out")


def _numbers(values: list[str], flag: str, count: int) -> list[float]:
    """``count`` finite numbers from a flag's values, each space- or comma-separated."""
    import math

    text = " ".join(values)
    try:
        numbers = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise ValueError(f"{flag} {text!r}: expected {count} numbers") from None
    if len(numbers) != count:
        raise ValueError(f"{flag} {text!r}: expected {count} numbers, got {len(numbers)}")
    if not all(math.isfinite(v) for v in numbers):
        raise ValueError(f"{flag} {text!r}: the numbers must be finite")
    return numbers


SNAKE_OPTIMIZE_JSON = "snake_optimize.json"
_SNAKE_OPTIMIZE_FLAGS = dict(
    population="--population",
    generations="--generations",
    sigma="--sigma",
    wavelength_bounds="--wavelength-bounds",
    seed="--seed",
    out="--out",
)
"""``warpworm snake``'s flags (argparse dest) that only --optimize takes."""


def _snake_optimize_options(args) -> dict:
    """:func:`~warpworm.snake_optimize.optimize_gait`'s options from ``warpworm snake --optimize``'s
    flags (the defaults where left out), and ``out``."""
    from . import snake_optimize as so

    bounds = so.DEFAULT_WAVELENGTH_BOUNDS
    if args.wavelength_bounds is not None:
        bounds = tuple(_numbers(args.wavelength_bounds, "--wavelength-bounds", 2))
    return dict(
        population=so.DEFAULT_POPULATION if args.population is None else args.population,
        generations=so.DEFAULT_GENERATIONS if args.generations is None else args.generations,
        sigma=so.DEFAULT_SIGMA if args.sigma is None else args.sigma,
        wavelength_bounds=bounds,
        seed=so.DEFAULT_SEED if args.seed is None else args.seed,
        out="runs/snake-optimize" if args.out is None else args.out,
    )


def _check_snake(args) -> None:
    import math

    settings = _snake_settings(args)
    if not (math.isfinite(settings.wavelength) and settings.wavelength > 0):
        raise ValueError(f"--wavelength must be positive [L], got {settings.wavelength}")
    if not (math.isfinite(args.periods) and args.periods >= 3):
        raise ValueError(
            f"--periods must be at least 3 (the example's post-processing averages from the third period), "
            f"got {args.periods:g}"
        )
    if not args.optimize:
        given = [flag for dest, flag in _SNAKE_OPTIMIZE_FLAGS.items() if getattr(args, dest) is not None]
        if given:
            raise ValueError(f"{', '.join(given)}: only with --optimize")
        if args.json is not None:
            p = Path(args.json)
            if p.suffix != ".json":
                raise ValueError(f"--json {args.json}: expected a file ending in .json")
            if p.is_dir():
                raise IsADirectoryError(f"--json {args.json}: is a folder; give a file name ending in .json")
            _check_writable_dir(p.absolute().parent, "--json")
        return
    if args.json is not None:
        raise ValueError("--json: --optimize writes its results into --out DIR instead")
    o = _snake_optimize_options(args)
    _at_least(o["population"], 2, "--population")
    _at_least(o["generations"], 1, "--generations")
    if not (math.isfinite(o["sigma"]) and o["sigma"] > 0):
        raise ValueError(f"--sigma must be positive, got {o['sigma']}")
    lo, hi = o["wavelength_bounds"]
    if not 0 < lo < hi:
        raise ValueError(f"--wavelength-bounds {lo:g} {hi:g}: expected 0 < LO < HI [L]")
    if not lo <= settings.wavelength <= hi:
        raise ValueError(
            f"--wavelength {settings.wavelength:g}: the start must lie within --wavelength-bounds {lo:g} {hi:g}"
        )
    if any(b < 0 for b in settings.b_coeff):
        raise ValueError(f"--b-coeff: the start amplitudes must be >= 0 (the search's bound), got {settings.b_coeff}")
    _at_least(o["seed"], 1, "--seed")
    _check_writable_dir(o["out"], "--out")
    if (Path(o["out"]) / SNAKE_OPTIMIZE_JSON).exists():
        raise FileExistsError(
            f"--out {o['out']} already holds a gait search ({SNAKE_OPTIMIZE_JSON}); choose another --out"
        )


def _check_demo(args) -> None:
    _at_least(args.worlds, 1, "--worlds")


def _check_worm(args) -> None:
    _positive(args.ceiling, "--ceiling")


def _check_train(args) -> None:
    _at_least(args.episodes, 1, "--episodes")
    if args.corner is not None:
        _check_corner(args.corner)
        if args.task == "crawl":
            raise ValueError("--corner: the crawl task has no targets (corners are the reach task's)")
    _at_least(args.num_envs, 1, "--num-envs")
    _at_least(args.control_steps, 1, "--control-steps")
    _at_least(args.checkpoint_every, 1, "--checkpoint-every")
    _at_least(args.record_every, 0, "--record-every")
    _positive(args.episode_duration, "--episode-duration")
    if args.record_format is not None:
        formats = [f.strip() for f in args.record_format.split(",")]
        if not formats or any(f not in ("rrd", "usd") for f in formats):
            raise ValueError(f"--record-format {args.record_format!r}: expected rrd, usd or rrd,usd")
    if args.resume:
        if args.out is None:
            raise ValueError("--resume needs --out RUN_DIR, the run to continue")
        _run_config(args.out)
        from .rundir.resume import check_resume
        from .training import RunConfig, stored_run_config

        check_resume(
            RunConfig,
            stored_run_config(args.out),
            _train_settings(args),
            Path(args.out),
            offered=_TRAIN_FIELDS.values(),
        )
        _check_writable_dir(args.out, "--out")
        return
    if args.out is not None:
        _check_new_run_dir(args.out, "run", "run.json")


def _check_eval(args) -> None:
    _at_least(args.episodes, 1, "--episodes")
    _run_config(args.run)
    if not (Path(args.run) / "model.zip").exists():
        raise FileNotFoundError(
            f"{args.run}: the run has no model.zip yet (not finished); let warpworm train "
            f"finish, or continue it with warpworm train --resume --out {args.run}"
        )


def _check_record(args) -> None:
    from .recording.rollout import check_layout, check_output_path, radius_scales

    if args.rrd is None and args.usd is None:
        raise ValueError("nothing to write: give --rrd PATH and/or --usd PATH")
    check_output_path(args.rrd, (".rrd",))
    check_output_path(args.usd, (".usdc", ".usd"))
    _at_least(args.episodes, 1, "--episodes")
    _at_least(args.stride, 1, "--stride")
    _at_least(args.worms, 1, "--worms")
    _check_corner(args.corner)
    check_layout(args.layout, args.spacing)
    radius_scales(args.radius_scale)
    include = _index_list(args.include)
    if args.run is not None:
        worms = int(_run_config(args.run).get("num_envs", 1))
        if not (Path(args.run) / "model.zip").exists():
            raise FileNotFoundError(f"{args.run}: the run has no model.zip yet (not finished)")
    else:
        worms = args.worms
    if include is not None and any(not 0 <= i < worms for i in include):
        raise ValueError(f"--include {args.include}: worm indices are 0..{worms - 1}")


def _check_study(args) -> None:
    from .study import crawl

    if args.out is None:
        args.out = crawl.DEFAULT_OUT if args.task == "crawl" else "runs/study"
    args.task = crawl.cli_task(args)  # --task, or a --resume's study.json
    if args.task == "crawl":
        return crawl.check_cli_args(args)
    if args.num_envs is not None:
        raise ValueError("--num-envs: worms per agent of the crawl study (--task crawl); a reach study has one each")
    if args.corners is not None:
        _corner_list(args.corners)
    _at_least(args.seeds, 1, "--seeds")
    _at_least(args.first_seed, 0, "--first-seed")
    _at_least(args.episodes, 1, "--episodes")
    _at_least(args.workers, 0, "--workers")
    _at_least(args.shards, 1, "--shards")
    _positive(args.episode_duration, "--episode-duration")
    if args.worm_config is not None:
        from .worm import LatticeWormConfig

        try:
            LatticeWormConfig.from_toml(args.worm_config)
        except FileNotFoundError:
            raise FileNotFoundError(f"--worm-config {args.worm_config}: no such file") from None
    from .study.runner import StudyConfig

    n_steps = StudyConfig.n_steps
    if args.checkpoint_every is not None and (args.checkpoint_every < 1 or args.checkpoint_every % n_steps):
        raise ValueError(
            f"--checkpoint-every must be a positive multiple of {n_steps} (checkpoints fall on PPO "
            f"updates, every {n_steps} episodes), got {args.checkpoint_every}"
        )
    if args.resume:
        _check_folder(args.out, "study")
        if not (Path(args.out) / "study.json").exists():
            raise FileNotFoundError(
                f"--resume: {args.out} holds no study (no study.json); give the --out of an earlier warpworm study"
            )
        from .rundir.resume import check_resume
        from .study.runner import StudyConfig, stored_study_config

        check_resume(
            StudyConfig,
            stored_study_config(args.out),
            _study_settings(args),
            Path(args.out),
            offered=_STUDY_FIELDS.values(),
        )
        _check_writable_dir(args.out, "--out")
    else:
        _check_new_run_dir(args.out, "study", "study.json")


def _study_info(run: str) -> dict:
    p = _check_folder(run, "study")
    if not (p / "study.json").exists():
        raise FileNotFoundError(
            f"{run}: not a warpworm study (no study.json); give a folder written by warpworm study --out"
        )
    return json.loads((p / "study.json").read_text())


def _not_a_crawl_study(run, command: str) -> None:
    """``warpworm figures`` and ``progress`` read the reach study's result parts: refuse a crawl
    study with what it has instead."""
    from .study import crawl

    if crawl.is_crawl_study(run):
        raise ValueError(
            f"{run} is a crawl study (warpworm study --task crawl): {command} reads reach studies; the crawl "
            f"study writes its own {', '.join(crawl.FILES)} in {run}, and each agent's run folder in {run}/agents/ "
            "has its episodes.csv"
        )


def _check_figures(args) -> None:
    from .study.runner import result_parts

    _not_a_crawl_study(args.run, "warpworm figures")
    info = _study_info(args.run)
    if not result_parts(args.run):
        raise FileNotFoundError(
            f"{args.run}: the study has written no results yet; try again after its first "
            "checkpoint (warpworm progress shows how far it is)"
        )
    agents = len(info.get("agents", []))
    if args.agent is not None and not 0 <= args.agent < agents:
        raise ValueError(f"--agent {args.agent}: the study's agents are 0..{agents - 1}")


def _check_codesign(args) -> None:
    from .codesign.run import parse_ks
    from .study.runner import result_parts

    info = _study_info(args.run)
    if not result_parts(args.run):
        raise FileNotFoundError(
            f"{args.run}: the study holds no per-episode results (results/part-*.parquet); "
            "codesign ranks the muscles from them"
        )
    parse_ks(args.k)
    if args.corners is not None:
        have = sorted({int(a["corner"]) for a in info.get("agents", [])})
        for c in _corner_list(args.corners):
            if c not in have:
                raise ValueError(
                    f"--corners {args.corners}: the study has no agents for corner {c} "
                    f"(its corners: {','.join(map(str, have))})"
                )
    _at_least(args.random_subsets, 0, "--random-subsets")
    _at_least(args.seed, 0, "--seed")
    _at_least(args.last, 1, "--last")
    _at_least(args.iterations, 1, "--iterations")
    _at_least(args.train_episodes, 0, "--train-episodes")
    _at_least(args.train_seeds, 1, "--train-seeds")
    _at_least(args.workers, 0, "--workers")
    _positive(args.episode_duration, "--episode-duration")
    out = Path(args.out) if args.out is not None else Path(args.run) / "codesign"
    _check_writable_dir(out, "--out")
    if (out / "codesign.json").exists():
        raise FileExistsError(f"--out {out} already holds a codesign (codesign.json); choose another --out")


def _progress_logs(run: str) -> list[Path]:
    p = _check_folder(run, "study")
    logs = sorted(p.glob("hub/progress.jsonl")) + sorted(p.glob("shards/*/hub/progress.jsonl"))
    if not logs:
        if not (p / "study.json").exists():
            raise FileNotFoundError(
                f"{run}: no hub/progress.jsonl and no study.json -- not a warpworm study; "
                "give a folder written by warpworm study --out"
            )
        raise FileNotFoundError(
            f"{run}: no hub/progress.jsonl yet (the study has written no result part); "
            "try again after its first checkpoint"
        )
    return logs


def _check_progress(args) -> None:
    _not_a_crawl_study(args.run, "warpworm progress")
    _progress_logs(args.run)


def _check_study_agents(study: Path, agents: str | None) -> None:
    """``study`` is a study folder and ``agents`` (``--agents``) names some of its agents."""
    from .study.recorded import choose_agents

    choose_agents(_study_info(study), agents)


def _check_compare(args) -> None:
    neither = [
        str(r) for r in args.runs if not (r.suffix == ".json" and r.is_file()) and not (r / "study.json").exists()
    ]
    if neither:
        raise FileNotFoundError(
            "neither a study directory (study.json missing) nor a comparison.json: " + ", ".join(neither)
        )
    _check_writable_dir(args.out, "--out")


def _check_branch(args) -> None:
    _check_study_agents(args.study, args.agents)
    u = args.reward_distance_unit
    if u is not None and not 0 < u < float("inf"):
        raise ValueError(f"--reward-distance-unit must be a positive length [m], got {u}")
    _check_writable_dir(args.out, "--out")


def _check_compare_branches(args) -> None:
    _at_least(args.block, 1, "--block")
    if len(args.runs) < 2:
        raise ValueError("give the control and at least one branch")
    _check_writable_dir(args.out, "--out")


def _check_compare_rankings(args) -> None:
    from .codesign.run import parse_ks

    _check_corner(args.corner)
    for study in args.studies:
        _study_info(study)
    parse_ks(args.k)
    _at_least(args.last, 1, "--last")
    _check_writable_dir(args.out, "--out")


def _check_replay(args) -> None:
    _check_study_agents(args.study, args.agents)
    _at_least(args.last, 1, "--last")
    _check_writable_dir(args.out, "--out")


def _check_update_signal(args) -> None:
    _check_study_agents(args.study, args.agents)
    _at_least(args.last, 2, "--last")
    _check_writable_dir(args.out, "--out")


def _check_where_runs_part(args) -> None:
    from .analysis.parting import parse_columns

    _study_info(args.first)
    _study_info(args.second)
    if not parse_columns(args.columns):
        raise ValueError(f"--columns {args.columns!r}: give comma-separated result columns, e.g. reward,A")
    _at_least(args.atol, 0, "--atol")
    _check_writable_dir(args.out, "--out")


_CHECKS = {
    "demo": _check_demo,
    "snake": _check_snake,
    "worm": _check_worm,
    "train": _check_train,
    "eval": _check_eval,
    "record": _check_record,
    "study": _check_study,
    "figures": _check_figures,
    "progress": _check_progress,
    "codesign": _check_codesign,
    "compare": _check_compare,
    "branch": _check_branch,
    "compare-branches": _check_compare_branches,
    "compare-rankings": _check_compare_rankings,
    "replay": _check_replay,
    "update-signal": _check_update_signal,
    "where-runs-part": _check_where_runs_part,
}


def _default_patterns():
    from .demo import DEFAULT_PATTERNS

    return DEFAULT_PATTERNS


if __name__ == "__main__":
    raise SystemExit(main())
