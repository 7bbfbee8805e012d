"""Benchmark the reaching task: env episodes/s vs num_envs, and SB3 PPO end-to-end steps/s.

    python scripts/bench_env.py --json out/bench_env.json              # CPU, ~2 minutes
    python scripts/bench_env.py --device cuda:0 --num-envs 1,80,1024,4096 --json out/bench_env_gpu.json
    python scripts/bench_env.py --device cuda:0 --num-envs 1,80,1024,4096 --paths episode,passes --no-ppo

Env: ``WormReachVectorEnv`` with the default episode (one action held T = 0.35 s, 1,750 substeps
of 2e-4 s), random actions in [0, 1], timed after a warm-up step (compilation, graph capture);
episodes/s counts all worms. PPO: the paper's agent (``MlpPolicy``, ``n_steps=2``, SB3
defaults otherwise, policy on the CPU) learning on one worm (and on N worms sharing one policy)
through the SB3 adapter; steps/s = env steps (= episodes) per wall second, including PPO's updates.
``--paths`` times the env on several solver paths side by side (default: the device's own). The
table is printed last.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp


def env_rate(num_envs: int, device: str, episodes: int, path: str | None = None) -> dict:
    from warpworm.task import WormReachVectorEnv

    env = WormReachVectorEnv(num_envs, targets="random", device=device, seed=0, solver_path=path)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    env.step(rng.uniform(0, 1, (num_envs, 42)))  # warm-up
    steps = max(1, episodes // num_envs)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(rng.uniform(0, 1, (num_envs, 42)))
    wall = time.perf_counter() - t0
    return dict(
        num_envs=num_envs,
        path=env.solver.path,
        steps=steps,
        episodes_per_s=steps * num_envs / wall,
        s_per_step=wall / steps,
    )


def ppo_rate(num_envs: int, device: str, episodes: int) -> dict:
    import warnings

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from warpworm.task import WormReachVectorEnv
    from warpworm.task.sb3 import SB3WormVecEnv

    warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
    venv = VecMonitor(SB3WormVecEnv(WormReachVectorEnv(num_envs, targets=8, device=device, seed=0)))
    model = PPO("MlpPolicy", venv, n_steps=2, seed=0, device="cpu")
    model.learn(2 * num_envs)  # warm-up
    t0 = time.perf_counter()
    model.learn(episodes, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    return dict(num_envs=num_envs, episodes=episodes, steps_per_s=episodes / wall)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-envs", default="1,4,16,64")
    p.add_argument("--episodes", type=int, default=64, help="episodes per env timing (at least one step)")
    p.add_argument("--ppo-episodes", type=int, default=200)
    p.add_argument("--json", type=Path)
    p.add_argument("--paths", default="", help="comma-separated solver paths (default: the device's own)")
    p.add_argument("--no-ppo", action="store_true", help="time the env only")
    args = p.parse_args()
    wp.config.quiet = True
    counts = [int(n) for n in args.num_envs.split(",")]
    paths = [q for q in args.paths.split(",") if q] or [None]
    envs = []
    for n in counts:
        for path in paths:
            envs.append(env_rate(n, args.device, max(args.episodes, n), path))
            print(f"  {n} envs, {envs[-1]['path']}: {envs[-1]['episodes_per_s']:.1f} episodes/s", flush=True)
    ppo = [] if args.no_ppo else [ppo_rate(n, args.device, max(args.ppo_episodes, 4 * n)) for n in (1, counts[-1])]
    dev = wp.get_device(args.device)
    result = dict(
        device=str(dev),
        device_name=dev.name,
        warp=wp.__version__,
        date=time.strftime("%Y-%m-%d"),
        command=" ".join(["python"] + sys.argv),
        env=envs,
        ppo=ppo,
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    print(f"\nreaching task on {dev} ({dev.name}), float32, one action per episode held 0.35 s")
    print("| num_envs | solver path | env episodes/s | s per env step |")
    print("|---:|---|---:|---:|")
    for r in envs:
        print(f"| {r['num_envs']} | {r['path']} | {r['episodes_per_s']:.1f} | {r['s_per_step']:.3f} |")
    print("| PPO (n_steps=2) num_envs | end-to-end env steps/s |")
    print("|---:|---:|")
    for r in ppo:
        print(f"| {r['num_envs']} | {r['steps_per_s']:.1f} |")


if __name__ == "__main__":
    main()
