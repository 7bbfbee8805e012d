"""A finished study read back into the task: its worm, its agents, the observations its agents saw
and their policies at a checkpoint.

A study's results hold, per (agent, episode), the action A that was simulated and the ceilings
lambda it ran with (:func:`warpworm.study.figures.load`). With one action per episode from rest
(the study's task) that is enough to rebuild each episode's observation: ``[rest junctions, zero
velocities, A of the previous episode (0 before the first), lambda / lambda_0, target]``
(:class:`warpworm.task.ObservationLayout`), exact but for lambda / lambda_0, which the results' float32
ceilings give to within one float32 rounding (tested). With fatigue on the observation also
holds each muscle's capacity at the episode's start, which the results do not: such studies are
refused where the observation is needed.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..task.observation import ObservationLayout


def worm_config_copy(run_dir: str | Path, config: dict) -> Path | None:
    """The worm config the study ran with: its copy in the study folder (or a Ray shard's), None
    for the bundled worm. Raises ValueError where the study ran with a worm config whose copy is
    missing (the replay would use another worm)."""
    run_dir = Path(run_dir)
    copies = [run_dir / "worm.toml", *sorted(run_dir.glob("shards/*/worm.toml"))]
    found = [c for c in copies if c.is_file()]
    if found:
        return found[0]
    if config.get("worm_config"):
        raise ValueError(
            f"{run_dir}: the study ran with the worm config {config['worm_config']}, but its copy "
            "(worm.toml in the study folder) is missing; the replay would use another worm"
        )
    return None


def choose_agents(data: dict, text: str | None) -> list[int]:
    """Indices into ``data["agents"]`` of the comma-separated agent numbers ``text`` (every agent for
    None), in the order given. Raises ValueError for bad, repeated or unknown numbers."""
    numbers = [int(a["agent"]) for a in data["agents"]]
    if text is None:
        return list(range(len(numbers)))
    try:
        wanted = [int(t) for t in text.split(",")]
    except ValueError:
        raise ValueError(f"--agents must be comma-separated agent numbers, got {text!r}") from None
    if len(set(wanted)) != len(wanted):
        raise ValueError(f"--agents: give each agent once, got {text!r}")
    unknown = sorted(set(wanted) - set(numbers))
    if unknown:
        raise ValueError(f"--agents: {unknown} not in the study (its agents: {', '.join(map(str, numbers))})")
    return [numbers.index(a) for a in wanted]


def read_study(
    run_dir: str | Path, agents: str | None = None, *, fatigue_refusal: str | None = None
) -> tuple[dict, list[int], Path | None]:
    """A finished study for a script that reads it back: its results (:func:`~warpworm.study.figures.load`),
    the chosen agents (:func:`choose_agents`) and its worm config copy (:func:`worm_config_copy`).
    Raises ValueError, with the reason, for a folder that is not a study, missing results, bad
    agents, a lost worm config, or, where ``fatigue_refusal`` gives the reason, a study with fatigue on."""
    from .figures import load

    run_dir = Path(run_dir)
    if not (run_dir / "study.json").is_file():
        raise ValueError(f"{run_dir}: not a study directory (no study.json)")
    try:
        data = load(run_dir)
    except FileNotFoundError as e:
        raise ValueError(str(e)) from None
    if fatigue_refusal and data["config"].get("fatigue"):
        raise ValueError(f"{run_dir}: a study with fatigue on {fatigue_refusal}")
    return data, choose_agents(data, agents), worm_config_copy(run_dir, data["config"])


def recorded_observations(
    data: dict, i: int, episodes: range, start_obs: np.ndarray, layout: ObservationLayout, lambda0: float
) -> np.ndarray:
    """The observation (float32, ``[len(episodes), layout.size]``) agent ``i`` acted on at the start of
    each of ``episodes`` (0-based): ``start_obs`` (an observation of the agent's env at rest, e.g. from
    a seeded ``reset()``: the rest junctions, zero velocities and the target) with the previous
    episode's action and the episode's ceilings / ``lambda0`` written in where ``layout`` (the env's
    ``observation_layout``) puts them."""
    if data["config"].get("fatigue") or layout.fatigue:
        raise ValueError(
            "a study with fatigue on: the observation holds each muscle's capacity at the "
            "episode's start, which the results do not"
        )
    if np.shape(start_obs) != (layout.size,):
        raise ValueError(f"start_obs: expected shape ({layout.size},) for this layout, got {np.shape(start_obs)}")
    ep = np.asarray(episodes)
    obs = np.repeat(np.asarray(start_obs, dtype=np.float32)[None], len(ep), axis=0)
    prev = np.zeros((len(ep), layout.muscle_count))
    has_prev = ep > 0
    prev[has_prev] = data["A"][i, ep[has_prev] - 1]
    obs[:, layout.previous_activation] = prev
    obs[:, layout.ceilings] = data["lambda"][i, ep] / lambda0
    return obs


def checkpoints(run_dir: str | Path, agent: int) -> list[int]:
    """The episodes (sorted) at which agent number ``agent``'s policy was saved: SB3 workers'
    ``agents/agent<id>_ep<n>.zip`` or the batched learner's ``agents/batched_ep<n>.pt``."""
    ckpt = Path(run_dir) / "agents"
    found = {int(p.stem.rsplit("_ep", 1)[1]) for p in ckpt.glob(f"agent{agent:03d}_ep*.zip")}
    found |= {int(p.stem.rsplit("_ep", 1)[1]) for p in ckpt.glob("batched_ep*.pt")}
    return sorted(found)


@functools.lru_cache(maxsize=1)
def _batched_learner(path: str, seeds: tuple[int, ...], obs_dim: int, muscle_count: int, episodes: int, n_steps: int):
    """The batched learner of checkpoint ``path`` (all agents at once), loaded once for the many
    agents read from it in turn."""
    from ..learners import BatchedPPO
    from .agents import _spaces

    learner = BatchedPPO(
        *_spaces(obs_dim, muscle_count),
        list(seeds),
        device="cpu",
        total_timesteps=episodes + n_steps,
        ppo_kwargs=dict(n_steps=n_steps),
    )
    learner.load(path)
    return learner


def agent_policy(run_dir: str | Path, data: dict, i: int, episode: int, obs_dim: int, muscle_count: int):
    """Agent ``i``'s SB3 ``ActorCriticPolicy`` (CPU, eval mode) as saved after ``episode`` episodes,
    from the SB3 workers' zip or the batched learner's checkpoint. Raises FileNotFoundError naming
    the checkpoints there are."""
    run_dir = Path(run_dir)
    ag = data["agents"][i]
    zip_path = run_dir / "agents" / f"agent{int(ag['agent']):03d}_ep{episode:07d}.zip"
    batched = run_dir / "agents" / f"batched_ep{episode:07d}.pt"
    if zip_path.is_file():
        from stable_baselines3 import PPO

        policy = PPO.load(str(zip_path), device="cpu").policy
    elif batched.is_file():
        cfg = data["config"]
        learner = _batched_learner(
            str(batched),
            tuple(int(a["seed"]) for a in data["agents"]),
            obs_dim,
            muscle_count,
            int(cfg["episodes"]),
            int(cfg["n_steps"]),
        )
        policy = learner.sb3_model(i).policy
    else:
        there = checkpoints(run_dir, int(ag["agent"]))
        raise FileNotFoundError(
            f"{run_dir}: no checkpoint of agent {ag['agent']} at episode {episode:,} "
            f"(its checkpoints: {', '.join(f'{n:,}' for n in there) or 'none'})"
        )
    policy.set_training_mode(False)
    return policy


__all__ = ["agent_policy", "checkpoints", "choose_agents", "read_study", "recorded_observations", "worm_config_copy"]
