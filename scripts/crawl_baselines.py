"""Open-loop baselines for the crawl task (:mod:`warpworm.crawl_baselines`): how far the crawling
lattice worm moves per episode under the tuned peristaltic wave, the best pattern of a direct
(evolutionary) search, and uniform random activations, with the rest pose (A = 0) and the
all-on/all-off alternation for reference.

    python scripts/crawl_baselines.py --json runs/crawl_baselines.json --figure runs/crawl_baselines.png
    python scripts/crawl_baselines.py --quick                    # a tiny smoke run (seconds)
    python scripts/crawl_baselines.py --device cuda:0 --generations 40 --population 256

An episode is ``--control-steps`` K actions (default 10), each the 42 activations held for
``--episode-duration`` / K (default 1 s / 10 = 0.1 s, 500 substeps of dt = 2e-4 s), from the settled
pose; its distance is the junction centroid's displacement along the start heading. Every
baseline is one batched model per batch of episodes (the episode kernel). The default budget is
153 peristalsis candidates + 12 generations x 32 patterns + 32 random episodes + 2 references =
571 episodes of 5,000 substeps: 240 s on a 2-core AMD EPYC CPU with the cores to itself (84 us per
world-substep, Warp 1.20.1, float32), 451 s with other jobs loading the cores (load average ~7).

The table gives each baseline's distance per episode in mm, its lateral drift, its mean
activation and the crawl task's return for that episode (displacement / 0.1 mm - 0.1 x mean
activation, summed over the K actions). ``--json`` saves every pattern run, every distance, the
settings, the device, Warp's version, the date, the host and the wall times; ``--figure`` plots
the distances (random: mean with its sd) and the search's best distance per generation.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
import textwrap
import time
from pathlib import Path

import numpy as np


def _parser() -> argparse.ArgumentParser:
    from warpworm import crawl_baselines as cb

    p = argparse.ArgumentParser(prog="crawl_baselines.py", description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu", help="Warp device (default cpu)")
    p.add_argument("--dtype", default="float32", choices=("float32", "float64"), help="precision (default float32)")
    p.add_argument(
        "--control-steps", type=int, default=cb.DEFAULT_ACTIONS, help="K: actions per episode (default %(default)s)"
    )
    p.add_argument(
        "--episode-duration",
        type=float,
        default=cb.DEFAULT_EPISODE_DURATION,
        help="T: episode duration [s]; each action is held T / K (default %(default)s)",
    )
    p.add_argument(
        "--generations",
        type=int,
        default=cb.DEFAULT_GENERATIONS,
        help="direct search: generations, the start population included (default %(default)s)",
    )
    p.add_argument(
        "--population",
        type=int,
        default=cb.DEFAULT_POPULATION,
        help="direct search: patterns per generation, one batched model (default %(default)s)",
    )
    p.add_argument(
        "--sigma",
        type=float,
        default=cb.DEFAULT_SIGMA,
        help="direct search: largest sd of the Gaussian mutation, activation units; each child draws its own in "
        "[sigma / 8, sigma] (default %(default)s)",
    )
    p.add_argument(
        "--random-episodes",
        type=int,
        default=cb.DEFAULT_RANDOM_EPISODES,
        help="random policy: episodes, one world each (default %(default)s)",
    )
    p.add_argument("--seed", type=int, default=cb.DEFAULT_SEED, help="seed of the search and the random policy")
    p.add_argument("--json", metavar="OUT.json", help="save everything here")
    p.add_argument("--figure", metavar="OUT.png", help="bar chart of the distances and the search's progress")
    p.add_argument(
        "--quick",
        action="store_true",
        help="a tiny smoke run: K = 2 actions of 0.02 s, a 2 x 1 x 2 + 2 grid, 2 generations of 4, 3 random episodes",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def _table(rows: list[dict]) -> str:
    w = max(len("baseline"), *(len(r["name"]) for r in rows))
    head = f"{'baseline':<{w}} {'distance [mm]':>15} {'lateral [mm]':>13} {'mean A':>7} {'return':>8} {'episodes':>9}"
    lines = [head, "-" * len(head)]
    for r in rows:
        d = r["distance_mm"]
        dist = f"{d:.3f}" if r.get("sd_mm") is None else f"{d:.3f} +- {r['sd_mm']:.3f}"
        lines.append(
            f"{r['name']:<{w}} {dist:>15} {r['lateral_mm']:>13.3f} {r['mean_activation']:>7.3f} "
            f"{r['return']:>8.2f} {r['episodes']:>9d}"
        )
    return "\n".join(lines)


def _figure(path: str, rows: list[dict], search, tuned_mm: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.0, 4.2), gridspec_kw=dict(width_ratios=[1.2, 1.0]))
    names = [textwrap.fill(r["name"], 18) for r in rows]
    values = [r["distance_mm"] for r in rows]
    colors = ["0.6", "0.6", "C0", "C1", "C2"][: len(rows)]
    ax.bar(range(len(rows)), values, color=colors)
    for i, r in enumerate(rows):
        if r.get("sd_mm") is not None:
            ax.errorbar(i, r["distance_mm"], yerr=r["sd_mm"], color="k", capsize=4)
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels(names, fontsize=7)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("distance per episode [mm]")
    ax.set_title("open-loop baselines (random: mean +- sd)", fontsize=10)
    g = np.arange(len(search.history))
    bx.plot(g, 1e3 * np.array(search.history, dtype=float), marker="o", label="best so far")
    bx.plot(g, 1e3 * np.array(search.generation_best, dtype=float), marker=".", ls=":", label="best of the generation")
    bx.plot(g, 1e3 * np.array(search.generation_mean, dtype=float), marker=".", ls="--", label="generation mean")
    if math.isfinite(tuned_mm):
        bx.axhline(tuned_mm, color="C0", lw=1, ls="-.", label="tuned peristalsis")
    bx.set_xlabel("generation")
    bx.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    bx.set_ylabel("distance per episode [mm]")
    bx.set_title(f"direct search: {search.generations} generations x {search.population} patterns", fontsize=10)
    bx.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _row(name: str, distance, lateral, mean_activation, K: int, sd=None, episodes: int = 1) -> dict:
    from warpworm.crawl_baselines import episode_return

    return dict(
        name=name,
        distance_mm=1e3 * float(distance),
        sd_mm=None if sd is None else 1e3 * float(sd),
        lateral_mm=1e3 * float(lateral),
        mean_activation=float(mean_activation),
        **{"return": float(episode_return(distance, mean_activation, K))},
        episodes=int(episodes),
    )


def _floats(values) -> list:
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values, dtype=np.float64).ravel()]


def main(argv=None) -> int:
    import warp as wp

    wp.config.quiet = True  # no start-up banner or module-load lines (set before Warp starts)
    if hasattr(wp.config, "log_level"):
        wp.config.log_level = wp.LOG_WARNING
    t_start = time.perf_counter()
    p = _parser()
    args = p.parse_args(argv)
    wp.init()
    from warpworm import crawl_baselines as cb
    from warpworm.crawl import CRAWL_ASSET, build_crawling_worm, crawl_config

    if args.quick:
        args.control_steps, args.episode_duration = 2, 0.04
        args.generations, args.population, args.random_episodes = 2, 4, 3
        grid = dict(period_holds=(2,), wavelengths=(3.0,))
    else:
        grid = dict(period_holds=None, wavelengths=cb.DEFAULT_WAVELENGTHS)
    K = args.control_steps
    if K < 1:
        p.error(f"--control-steps must be >= 1, got {K}")
    if not (math.isfinite(args.episode_duration) and args.episode_duration > 0):
        p.error(f"--episode-duration must be a positive number of seconds, got {args.episode_duration}")
    config = crawl_config()
    hold = args.episode_duration / K
    try:
        substeps = cb.hold_substeps(hold, config.dt)
        if args.generations < 1 or args.population < 2 or args.random_episodes < 1:
            raise ValueError("--generations >= 1, --population >= 2 and --random-episodes >= 1 are needed")
        if not (math.isfinite(args.sigma) and args.sigma > 0):
            raise ValueError(f"--sigma must be > 0, got {args.sigma}")
        if args.seed < 0:
            raise ValueError(f"--seed must be >= 0, got {args.seed}")
        wp.get_device(args.device)
    except (ValueError, RuntimeError) as e:
        p.error(str(e))
    hold = substeps * config.dt  # exactly whole substeps
    progress = not args.no_progress
    common = dict(config=config, device=args.device, dtype=args.dtype)
    walls = {}

    # the settled pose (once per process), the references: rest and the all-on/all-off alternation
    t0 = time.perf_counter()
    worm = build_crawling_worm(config, num_worlds=2, device=args.device, dtype=args.dtype)
    solver = cb.crawl_solver(worm)
    walls["settle_and_build_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref_patterns = np.stack([np.zeros((K, worm.muscle_count)), cb.alternation_pattern(worm, K, True)])
    ref = cb.open_loop_distance(worm, solver, ref_patterns, hold)
    walls["references_s"] = time.perf_counter() - t0

    tuned = cb.tune_peristalsis(K, hold, **grid, progress=progress, **common)
    walls["peristalsis_s"] = tuned.wall_s
    if tuned.best < 0:
        print("crawl_baselines.py: every peristalsis candidate went non-finite", file=sys.stderr)
        return 1
    search = cb.direct_search(
        K,
        hold,
        generations=args.generations,
        population=args.population,
        sigma=args.sigma,
        initial=tuned.best_pattern,
        seed=args.seed,
        progress=progress,
        **common,
    )
    walls["direct_search_s"] = search.wall_s
    rnd = cb.random_policy(K, hold, episodes=args.random_episodes, seed=args.seed, progress=progress, **common)
    walls["random_s"] = rnd["wall_s"]
    walls["total_s"] = time.perf_counter() - t_start

    b = tuned.best_candidate
    lam = b["wavelength_levels"]
    wave = f"{b['period_holds']} holds, {'standing' if not math.isfinite(lam) else f'{lam:g} levels'}"
    if math.isfinite(lam):
        wave += f", {b['direction'].replace('_', ' ')}"
    rows = [
        _row("rest (A = 0)", ref["distance"][0], ref["lateral"][0], ref["mean_activation"][0], K),
        _row("all-on/all-off alternation", ref["distance"][1], ref["lateral"][1], ref["mean_activation"][1], K),
        _row(
            f"tuned peristalsis ({wave})",
            tuned.best_distance,
            tuned.lateral[tuned.best],
            tuned.mean_activation[tuned.best],
            K,
        ),
        _row("direct search (best)", search.best_distance, search.best_lateral, float(np.mean(search.best_pattern)), K),
        _row(
            "random policy",
            rnd["mean"],
            float(np.nanmean(rnd["lateral"])),
            float(np.mean(rnd["mean_activation"])),
            K,
            sd=rnd["sd"],
            episodes=len(rnd["distance"]),
        ),
    ]
    world_episodes = 2 + len(tuned.candidates) + search.evaluations + len(rnd["distance"])
    print()
    print(
        f"crawl baselines: K = {K} actions x {hold:g} s ({substeps} substeps of {config.dt:g} s), "
        f"{args.device} {args.dtype}, solver path {solver.path}"
    )
    print(_table(rows))
    print(
        f"peristalsis grid: {len(tuned.candidates)} candidates; direct search: {search.generations} generations x "
        f"{search.population} = {search.evaluations} episodes (start {1e3 * search.start_distance:.3f} mm); "
        f"random: {len(rnd['distance'])} episodes"
    )
    sim = sum(v for k, v in walls.items() if k not in ("total_s", "settle_and_build_s"))
    print(
        "wall: "
        + ", ".join(f"{k.removesuffix('_s')} {v:.1f} s" for k, v in walls.items())
        + f"; {world_episodes} episodes, {1e6 * sim / (world_episodes * K * substeps):.0f} us per world-substep"
        " (builds included)"
    )

    if args.json:
        try:
            from warpworm.host import describe_host

            host = describe_host(args.device)
        except ImportError:
            host = None
        out = dict(
            command="python scripts/crawl_baselines.py " + " ".join(sys.argv[1:] if argv is None else argv),
            date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            warp=wp.config.version,
            device=args.device,
            device_name=wp.get_device(args.device).name,
            dtype=args.dtype,
            host=host,
            solver_path=solver.path,
            solver_path_reason=solver.path_reason,
            settings=dict(
                config=CRAWL_ASSET,
                control_steps=K,
                episode_duration_s=K * hold,
                hold_s=hold,
                dt_s=config.dt,
                substeps_per_action=substeps,
                settle_time_s=config.settle_time,
                generations=args.generations,
                population=args.population,
                sigma=args.sigma,
                random_episodes=args.random_episodes,
                seed=args.seed,
                quick=bool(args.quick),
                distance="junction centroid displacement along the start heading [m]",
                reward=f"per action: displacement / {cb.DISTANCE_SCALE:g} m - {cb.ACTIVATION_COST:g} x mean activation",
            ),
            table=rows,
            world_episodes=world_episodes,
            wall_s=walls,
            references=dict(
                names=["rest (A = 0)", "all-on/all-off alternation"],
                patterns=ref_patterns.tolist(),
                distance_m=_floats(ref["distance"]),
                lateral_m=_floats(ref["lateral"]),
                finite=[bool(f) for f in ref["finite"]],
            ),
            peristalsis=tuned.as_dict(),
            direct_search=search.as_dict(patterns=True),
            random_policy=dict(
                episodes=len(rnd["distance"]),
                seed=args.seed,
                mean_m=rnd["mean"],
                sd_m=rnd["sd"],
                distance_m=_floats(rnd["distance"]),
                lateral_m=_floats(rnd["lateral"]),
                finite=[bool(f) for f in rnd["finite"]],
                mean_activation=_floats(rnd["mean_activation"]),
                patterns=rnd["patterns"].tolist(),
                wall_s=rnd["wall_s"],
            ),
        )
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out) + "\n")
        print(f"wrote {args.json}")
    if args.figure:
        _figure(args.figure, rows, search, 1e3 * tuned.best_distance)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
