"""PPO on pruned worms: an ordinary study (:func:`~warpworm.study.runner.run_study`) per design.

For every k with an overall ranking, the overall top-k design is trained, and the full worm with
it as the reference. Each is a study of its own, in ``OUT/train/<design>/``, with the worm config
from that design's TOML (``StudyConfig.worm_config``), over the co-design's corners, adaptive and
non-adaptive, ``seeds`` seeds (101, 102, ...) and ``episodes`` episodes per agent, all of a
design's agents in one batched simulation. Every train folder is a complete study:
``warpworm figures OUT/train/<design>`` draws it.

Per design, corner and mode the summary gives the mean +- sd over seeds of each agent's largest
rolling-50 reward, how many agents reached n < 1 mm in their last ``min(500, episodes)``
episodes, and their mean success rate over those episodes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..study.figures import WINDOW, load, rolling_mean
from ..study.runner import StudyConfig, run_study


def _checkpoint_every(episodes: int) -> int:
    """Every 500 episodes, or once at the end of a shorter run (a multiple of PPO's n_steps = 2)."""
    return 500 if episodes >= 500 else episodes + episodes % 2


def train_design(
    toml: str | Path,
    run_dir: str | Path,
    *,
    corners: list[int],
    episodes: int,
    seeds: int = 1,
    device: str = "cpu",
    dtype: str = "float32",
    episode_duration: float | None = None,
    workers: int = 0,
    learner: str = "sb3",
    progress: bool = True,
) -> dict:
    """Train PPO agents on the worm of design file ``toml`` (a study in ``run_dir``, with the study's
    ``learner``: "sb3" worker processes or "batched"); returns :func:`training_summary` of it."""
    cfg = StudyConfig(
        corners=list(corners),
        adaptive=[True, False],
        seeds=seeds,
        episodes=episodes,
        device=device,
        dtype=dtype,
        workers=workers,
        learner=learner,
        checkpoint_every=_checkpoint_every(episodes),
        episode_duration=episode_duration,
        worm_config=str(toml),
    )
    summary = run_study(cfg, run_dir, progress=progress)
    out = training_summary(run_dir)
    out["wall_s"] = summary["wall_s"]
    return out


def training_summary(run_dir: str | Path, last: int = 500) -> dict:
    """Per corner and mode of a study: max rolling-50 reward (mean, sd, per agent), agents with a
    success (n < 1 mm) among their last ``last`` episodes and their mean success rate there."""
    data = load(run_dir)
    roll = rolling_mean(data["reward"], data["unstable"])
    E = data["reward"].shape[1]
    tail = slice(max(0, E - last), E)
    cells = {}
    for i, a in enumerate(data["agents"]):  # i: the agent's row in load()'s arrays
        key = f"{a['corner']}-{'adaptive' if a['adaptive'] else 'fixed'}"
        cells.setdefault(key, dict(corner=a["corner"], adaptive=a["adaptive"], agents=[]))
        tier = data["success_tier"][i, tail]
        best = np.nanmax(roll[i]) if np.isfinite(roll[i]).any() else float("nan")
        cells[key]["agents"].append(
            dict(
                agent=int(a["agent"]),
                seed=a["seed"],
                max_reward=float(best),
                success_rate_last=float(np.mean(tier == 2)),
                best_distance_m=float(np.nanmin(data["distance_m"][i])),
            )
        )
    for c in cells.values():
        best = np.array([x["max_reward"] for x in c["agents"]])
        c.update(
            max_reward_mean=float(np.mean(best)),
            max_reward_sd=float(np.std(best)),
            agents_succeeding=int(sum(x["success_rate_last"] > 0 for x in c["agents"])),
            success_rate_mean=float(np.mean([x["success_rate_last"] for x in c["agents"]])),
        )
    return dict(run_dir=str(run_dir), episodes=int(E), window=WINDOW, last=min(last, E), cells=cells)


__all__ = ["train_design", "training_summary"]
