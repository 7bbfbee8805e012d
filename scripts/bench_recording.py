"""Time and size of recordings: ~1,000 frames x 16 worms to .rrd and .usdc.

    python scripts/bench_recording.py --json out/bench_recording.json

16 worms, each with its own random activation (corner 8), 4 episodes of T = 0.35 s sampled every 7 substeps
(251 frames per episode, 1,004 frames); times the simulation+sampling, the Rerun export and the
USD export separately, and reports file sizes.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import warp as wp

from warpworm.recording.record import record


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    wp.config.quiet = True
    with tempfile.TemporaryDirectory() as tmp:
        acts = Path(tmp) / "acts.npy"  # a different random pattern per worm (identical worms would dedupe in USD)
        np.save(acts, np.random.default_rng(0).uniform(0, 1, (16, 42)))
        res = record(
            activation=str(acts),
            rrd=Path(tmp) / "b.rrd",
            usd=Path(tmp) / "b.usdc",
            worms=16,
            episodes=4,
            frame_stride=7,
            corner=8,
            device=args.device,
        )
    res.pop("rrd"), res.pop("usd")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2))
    print(
        "| frames x worms | simulate + sample [s] | .rrd write [s] | .rrd size [MB] | .usdc write [s] "
        "| .usdc size [MB] |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    print(
        f"| {res['frames']} x {res['worms']} | {res['simulate_s']:.1f} | {res['rrd_s']:.1f} | "
        f"{res['rrd_bytes'] / 1e6:.0f} | "
        f"{res['usd_s']:.1f} | {res['usd_bytes'] / 1e6:.0f} |"
    )


if __name__ == "__main__":
    main()
