"""A GIF of crawling lattice worms side by side: a trained crawl policy and/or open-loop baselines.

    python scripts/crawl_gif.py --out docs/crawl.gif                  # baselines only: peristalsis, alternate
    python scripts/crawl_gif.py --run runs/crawl-adaptive-seed0 --pattern peristalsis --out docs/crawl.gif
    python scripts/crawl_gif.py --pattern peristalsis --period 0.5 --wavelength 7 --view top --out /tmp/top.gif
    python scripts/crawl_gif.py --pattern best.npy --episodes 1 --out /tmp/best.gif   # a (K, 42) pattern file

``--run``: a run of ``warpworm train --task crawl``; its policy (``warpworm.training.load_policy``)
drives world 0 of the run's env for ``--episodes`` episodes (``sample_policy``), labelled "PPO
policy". ``--pattern`` (repeatable; default peristalsis and alternate without ``--run``):

- ``peristalsis``: the earthworm's ring wave from the head (level 6, at +x) to the tail, every ring
  at A = 1 for ``--duty`` of its cycle (``warpworm.crawl_baselines.peristalsis_pattern``), period
  ``--period`` [s] and wavelength ``--wavelength`` [levels];
- ``alternate``: every muscle on and off in turn, action by action
  (``warpworm.crawl_baselines.alternation_pattern``);
- ``FILE.npy``: a ``(K, 42)`` activation pattern, one row per action.

The baselines run on a crawling worm of the run's config (or the bundled crawler), one world each,
at lambda_0, from the settled pose (``sample_open_loop``), each episode from that pose again as
the env's are: K actions (the run's ``control_steps``, else ``--control-steps``) of T / K each
(T: the run's episode duration, else ``--episode-duration``). Frames every ``--frame-stride``
substeps (which must divide the substeps per action). Headless: writes the GIF and prints each
run's distance crawled per episode (along the heading at the episode's start, as the crawl task
measures it). The first command (2 baselines, 2 episodes of 1 s, 102 frames, a 1.4 MB GIF at 640 px)
takes ~1 min on 2 CPU cores (Warp 1.20.1, kernels cached): the settling (~15 s), the simulation and
~0.3 s per frame to draw.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from warpworm.task.crawl_env import DEFAULT_CONTROL_STEPS as DEFAULT_ACTIONS  # K without --run (10)
from warpworm.task.crawl_env import DEFAULT_EPISODE_DURATION  # T without --run [s] (1.0)

PATTERNS = ("peristalsis", "alternate")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="crawl_gif.py", description=__doc__.split("\n")[0])
    p.add_argument("--run", type=Path, help="a trained `warpworm train --task crawl` run folder")
    p.add_argument(
        "--pattern",
        action="append",
        default=None,
        metavar="peristalsis|alternate|FILE.npy",
        help="an open-loop baseline beside the policy (repeatable; default without --run: peristalsis and alternate)",
    )
    p.add_argument("--episodes", type=int, default=2, help="episodes to record (default %(default)s)")
    p.add_argument(
        "--frame-stride", type=int, default=100, help="substeps between frames (default %(default)s = 20 ms)"
    )
    p.add_argument("--out", type=Path, default=Path("docs/crawl.gif"), help="the GIF (default %(default)s)")
    p.add_argument("--device", default="cpu", help="Warp device (default cpu; with --run: the run's env on it)")
    p.add_argument(
        "--dtype",
        default=None,
        choices=("float32", "float64"),
        help="precision of the baselines (default: the run's, else float32)",
    )
    p.add_argument(
        "--period",
        type=float,
        default=0.4,
        help="peristalsis: the wave's period [s] (default 0.4: the best of crawl_baselines.py's grid at K = 10)",
    )
    p.add_argument(
        "--wavelength",
        type=float,
        default=10.0,
        help="peristalsis: the wave's length [levels] (default 10: the same grid's best)",
    )
    p.add_argument(
        "--duty", type=float, default=0.5, help="peristalsis: fraction of a cycle a ring is on (default 0.5)"
    )
    p.add_argument(
        "--control-steps",
        type=int,
        default=None,
        help=f"without --run: K actions per episode (default {DEFAULT_ACTIONS}); with --run the run's",
    )
    p.add_argument(
        "--episode-duration",
        type=float,
        default=None,
        help=f"without --run: T [s] (default {DEFAULT_EPISODE_DURATION}); with --run the run's",
    )
    p.add_argument(
        "--settle-time",
        type=float,
        default=None,
        help="without --run: settle the worm this long [s] before it crawls (default: the config's, 2 s; "
        "shorter for a quick look)",
    )
    p.add_argument("--view", choices=("side", "top"), default="side", help="side (x-z, default) or top (x-y)")
    p.add_argument("--fps", type=float, default=20.0, help="GIF frames per second (default 20)")
    p.add_argument("--width", type=int, default=640, help="GIF width in pixels (default 640)")
    return p


def check_pattern_name(name: str) -> None:
    """ValueError unless ``name`` is a known pattern or an existing ``.npy`` file."""
    if name in PATTERNS:
        return
    path = Path(name)
    if path.suffix != ".npy":
        raise ValueError(f"--pattern {name!r}: expected {', '.join(PATTERNS)} or a .npy file")
    if not path.is_file():
        raise ValueError(f"--pattern {name}: no such file")


def pattern_for(name: str, worm, K: int, hold_s: float, args) -> tuple[str, np.ndarray]:
    """(label, (K, M) activations) of one --pattern for ``worm``, K actions of ``hold_s`` [s];
    ``args``: the parsed command line (``period``, ``wavelength``, ``duty``)."""
    from warpworm import crawl_baselines as cb

    check_pattern_name(name)
    if name == "peristalsis":
        return "peristalsis", cb.peristalsis_pattern(worm, K, hold_s, args.period, args.wavelength, duty=args.duty)
    if name == "alternate":
        return "alternate", cb.alternation_pattern(worm, K)
    a = np.load(name, allow_pickle=False)
    if a.ndim == 3 and a.shape[0] == 1:
        a = a[0]
    if a.shape != (K, worm.muscle_count):
        raise ValueError(f"--pattern {name}: expected ({K}, {worm.muscle_count}) activations, got {a.shape}")
    if not np.all(np.isfinite(a)) or a.min() < 0 or a.max() > 1:
        raise ValueError(f"--pattern {name}: activations must be finite and lie in [0, 1]")
    return Path(name).stem, a.astype(np.float64)


def _per_episode(worm, sample, w: int) -> list[float]:
    """Distance [mm] the junction centroid of world ``w`` of ``sample`` crawled in each episode,
    along the worm's heading at the episode's start (as the crawl task measures it)."""
    from warpworm.crawl import body_heading, junction_centroid

    out = []
    for e in np.unique(sample.episode):
        f = np.flatnonzero(sample.episode == e)
        x0, x1 = sample.frames[f[0], w], sample.frames[f[-1], w]
        d = junction_centroid(worm, x1) - junction_centroid(worm, x0)
        out.append(1e3 * float(d @ body_heading(worm, x0)))
    return out


def main(argv=None) -> None:
    p = _parser()
    args = p.parse_args(argv)
    try:
        run(args)
    except (ValueError, FileNotFoundError) as e:
        p.error(str(e))


def run(args) -> Path:
    from warpworm import crawl_baselines as cb
    from warpworm.crawl import build_crawling_worm, crawl_config
    from warpworm.recording.crawl_gif import sample_open_loop, sample_policy, write_crawl_gif
    from warpworm.recording.rollout import check_output_path

    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.frame_stride < 1:
        raise ValueError(f"--frame-stride must be >= 1 substeps, got {args.frame_stride}")
    check_output_path(args.out, (".gif",))
    names = args.pattern if args.pattern is not None else ([] if args.run else list(PATTERNS))
    if args.run is None and not names:
        raise ValueError("nothing to draw: give --run and/or --pattern")
    for name in names:
        check_pattern_name(name)
    if not (args.period > 0 and args.wavelength > 0 and 0 <= args.duty <= 1):
        raise ValueError("--period and --wavelength must be > 0, --duty in [0, 1]")

    runs, labels, acts, samples = [], [], [], []
    if args.run is not None:
        from warpworm import training

        if args.control_steps is not None or args.episode_duration is not None or args.settle_time is not None:
            raise ValueError("--control-steps, --episode-duration and --settle-time are the run's with --run")
        env, policy, cfg = training.load_policy(args.run, device=args.device)
        K, dt = int(env.control_steps), float(env.solver.dt)
        S = int(env.substeps_per_action)
        hold_s, config, dtype = S * dt, env.worm.config, args.dtype or cfg.dtype
        if S % args.frame_stride:
            raise ValueError(f"--frame-stride {args.frame_stride} must divide the {S} substeps of an action")
        print(f"{args.run}: {args.episodes} episode(s) of {K} actions x {hold_s:g} s, world 0 of {env.num_envs}")
        s = sample_policy(env, policy, args.episodes, args.frame_stride)
        runs.append(s.frames[:, 0])
        labels.append("PPO policy")
        acts.append(s.activations[:, 0])
        samples.append((s, 0, "PPO policy"))
    else:
        K = DEFAULT_ACTIONS if args.control_steps is None else args.control_steps
        T = DEFAULT_EPISODE_DURATION if args.episode_duration is None else args.episode_duration
        if K < 1 or not T > 0:
            raise ValueError(f"--control-steps must be >= 1 and --episode-duration > 0, got {K} and {T}")
        settle = {} if args.settle_time is None else dict(settle_time=args.settle_time)
        config, dtype = crawl_config(**settle), args.dtype or "float32"
        hold_s = T / K
        cb.hold_substeps(hold_s, config.dt)  # a whole number of substeps, or ValueError
        S = int(round(hold_s / config.dt))
        if S % args.frame_stride:
            raise ValueError(f"--frame-stride {args.frame_stride} must divide the {S} substeps of an action")
    if names:
        print(f"baselines {', '.join(names)}: settling the crawling worm ({config.settle_time:g} s) ...")
        worm = build_crawling_worm(config, num_worlds=len(names), device=args.device, dtype=dtype)
        named = [pattern_for(n, worm, K, hold_s, args) for n in names]
        patterns = np.stack([a for _, a in named])
        s = sample_open_loop(worm, cb.crawl_solver(worm), patterns, hold_s, args.frame_stride, episodes=args.episodes)
        if runs and (len(s.times) != len(samples[0][0].times) or not np.allclose(s.times, samples[0][0].times)):
            raise ValueError("the baselines' frames do not fall at the policy's times (check --frame-stride)")
        for w, (label, _) in enumerate(named):
            runs.append(s.frames[:, w])
            labels.append(label)
            acts.append(s.activations[:, w])
            samples.append((s, w, label))
    else:
        worm = env.worm
    times = samples[0][0].times
    for s, w, label in samples:
        d = _per_episode(worm, s, w)
        print(f"  {label}: " + ", ".join(f"{x:+.3f}" for x in d) + " mm per episode")
    path = write_crawl_gif(
        args.out,
        runs,
        labels,
        times,
        worm,
        fps=args.fps,
        view=args.view,
        activations=acts,
        episode=samples[0][0].episode,
        width_px=args.width,
    )
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB, {len(times)} frames, {times[-1]:.2f} s simulated)")
    return path


if __name__ == "__main__":
    sys.exit(main())
