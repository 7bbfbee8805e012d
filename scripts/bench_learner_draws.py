"""Time the batched learner's per-tick random draws against the way SB3 makes them, for 80 agents.

    python scripts/bench_learner_draws.py --json out/learner_draws.json

- shuffles, per PPO update (10 epochs of a two-sample buffer): SB3's ``np.random.permutation(2)``
  per epoch and agent (800 calls) against ``warpworm.learners.batched_ppo.minibatch_permutations``
  (one ``randint`` per agent; the same draws, ``tests/test_batched_ppo.py``);
- action noise, per tick: a fresh ``(1, 42)`` tensor per agent and a stack (the earlier learner)
  against each agent's generator drawing into its row of one buffer in place (``BatchedPPO._noise``).

Host wall time, mean over ``--repeats`` calls; the JSON records the platform, CPU count, torch
version, the date and the command.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from warpworm.learners.batched_ppo import minibatch_permutations


def mean_ms(fn, repeats: int) -> float:
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats * 1e3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agents", type=int, default=80, help="agents (default 80, the study's)")
    ap.add_argument("--repeats", type=int, default=200, help="timed calls of each (default 200)")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args(argv)
    if args.agents < 1 or args.repeats < 1:
        ap.error("--agents >= 1, --repeats >= 1")
    rngs = [np.random.RandomState(s) for s in range(args.agents)]
    gens = [torch.Generator().manual_seed(s) for s in range(args.agents)]
    buf = torch.empty(args.agents, 1, 42)

    def noise_in_place():
        for row, g in zip(buf, gens):
            row.normal_(generator=g)

    rows = dict(
        shuffles_per_update_ms=dict(
            sb3=mean_ms(
                lambda: np.stack([np.stack([rs.permutation(2) for rs in rngs]) for _ in range(10)]), args.repeats
            ),
            batched=mean_ms(lambda: minibatch_permutations(rngs, 10, 2), args.repeats),
        ),
        noise_per_tick_ms=dict(
            stacked=mean_ms(
                lambda: torch.stack([torch.empty((1, 42)).normal_(generator=g) for g in gens], out=buf), args.repeats
            ),
            in_place=mean_ms(noise_in_place, args.repeats),
        ),
    )
    for name, r in rows.items():
        print(f"{name}: " + ", ".join(f"{k} {v:.3f}" for k, v in r.items()))
    out = dict(
        date=datetime.date.today().isoformat(),
        command=" ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        platform=platform.platform(),
        cpu_count=os.cpu_count(),
        torch=torch.__version__,
        agents=args.agents,
        repeats=args.repeats,
        **rows,
    )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
