"""Did the agent learn? Compare a training run's first and last 100 episodes with a random policy.

    python -m warpworm train --corner 8 --seed 106 --episodes 1000 --out runs/check
    python scripts/learning_check.py runs/check --random-episodes 500

The random policy draws every activation uniformly in [0, 1], on the same task (corner,
adaptation), for ``--random-episodes`` episodes batched over 50 worms.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import warp as wp

from warpworm.task import WormReachVectorEnv
from warpworm.training import load_run_config, read_episodes


def random_policy(corner: int, adaptive: bool, episodes: int, device: str, seed: int = 0) -> np.ndarray:
    worms = min(50, episodes)
    env = WormReachVectorEnv(worms, targets=corner, adaptive=adaptive, device=device, seed=seed)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rewards = []
    for _ in range(-(-episodes // worms)):
        _, r, *_ = env.step(rng.uniform(0.0, 1.0, (worms, env.muscle_count)))
        rewards.append(r)
    return np.concatenate(rewards)[:episodes]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path)
    p.add_argument("--random-episodes", type=int, default=500)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    wp.config.quiet = True
    cfg = load_run_config(args.run)
    ep = read_episodes(args.run)
    r = ep["reward"]
    k = min(100, len(r) // 2)
    rand = random_policy(cfg.corner, cfg.adaptive, args.random_episodes, args.device)
    res = dict(
        run=str(args.run),
        corner=cfg.corner,
        adaptive=cfg.adaptive,
        seed=cfg.seed,
        episodes=int(len(r)),
        first_mean=float(r[:k].mean()),
        last_mean=float(r[-k:].mean()),
        first_success=float((ep["success_tier"][:k] == 2).mean()),
        last_success=float((ep["success_tier"][-k:] == 2).mean()),
        last_distance_mm=float(1e3 * np.nanmean(ep["distance_m"][-k:])),
        first_distance_mm=float(1e3 * np.nanmean(ep["distance_m"][:k])),
        random_mean=float(rand.mean()),
        random_success=float((rand > 1.0).mean()),
        random_episodes=int(len(rand)),
    )
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    print(f"corner {cfg.corner}, {'adaptive' if cfg.adaptive else 'non-adaptive'}, seed {cfg.seed}, {len(r)} episodes")
    print("| policy | mean reward | success rate (n < 1 mm) | mean distance [mm] |")
    print("|---|---:|---:|---:|")
    print(
        f"| PPO, first {k} episodes | {res['first_mean']:.3f} | {100 * res['first_success']:.0f}% | "
        f"{res['first_distance_mm']:.3f} |"
    )
    print(
        f"| PPO, last {k} episodes | {res['last_mean']:.3f} | {100 * res['last_success']:.0f}% | "
        f"{res['last_distance_mm']:.3f} |"
    )
    print(
        f"| uniform random, {len(rand)} episodes | {res['random_mean']:.3f} | {100 * res['random_success']:.0f}% | - |"
    )


if __name__ == "__main__":
    main()
