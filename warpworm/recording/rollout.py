"""Record rollouts of the reaching task as a :class:`Trajectory` (frames of every worm's state).

A rollout runs the task's own vector env (so rewards, adaptation and resets are the task's) and
samples the simulation every ``frame_stride`` substeps through ``WormReachVectorEnv.step_recorded``.
Frame 0 of each episode is the rest state at the episode's start.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..task import WormReachVectorEnv


@dataclass
class Trajectory:
    """Sampled frames of a rollout (host arrays, SI units). ``W`` = recorded worms, ``F`` = frames,
    ``E`` = episodes, ``M`` = muscles.

    Attributes:
        worm: the :class:`~warpworm.worm.LatticeWorm` (topology, radii, targets).
        worms: indices of the recorded worms in the env.
        time: simulated time of each frame since the recording began [s], ``(F,)``.
        episode: episode index of each frame, ``(F,)``.
        positions: node positions [m], ``(F, W, nodes, 3)`` float32.
        activation, ceiling, strain: per frame and muscle, ``(F, W, M)`` (ceiling in Pa).
        terminus: ``(F, W, 3)`` [m]; distance: to the target, ``(F, W)`` [m].
        targets: ``(E, W, 3)`` [m]; rewards, final_distance: ``(E, W)``; unstable: ``(E, W)`` bool.
        metadata: run name, seed, corner... (written into the files).
    """

    worm: object
    worms: list[int]
    frame_dt: float
    time: list = field(default_factory=list)
    episode: list = field(default_factory=list)
    positions: list = field(default_factory=list)
    activation: list = field(default_factory=list)
    ceiling: list = field(default_factory=list)
    strain: list = field(default_factory=list)
    terminus: list = field(default_factory=list)
    distance: list = field(default_factory=list)
    targets: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    final_distance: list = field(default_factory=list)
    unstable: list = field(default_factory=list)
    metadata: dict = field(default_factory=dict)

    def finish(self) -> "Trajectory":
        """Stack the frame lists into arrays (idempotent)."""
        for name in ("time", "episode", "positions", "activation", "ceiling", "strain", "terminus", "distance",
                     "targets", "rewards", "final_distance", "unstable"):
            setattr(self, name, np.asarray(getattr(self, name)))
        self.positions = self.positions.astype(np.float32)
        return self

    @property
    def frame_count(self) -> int:
        return len(self.time)

    def structure_strips(self, f: int, w: int) -> list[np.ndarray]:
        """Node polylines of the structural rods of worm ``w`` at frame ``f``."""
        x = self.positions[f, w]
        return [x[self.worm.model.rods[r].nodes] for r in self.worm.helix_rods]

    def muscle_strips(self, f: int, w: int) -> list[np.ndarray]:
        x = self.positions[f, w]
        return [x[self.worm.model.rods[m.rod].nodes] for m in self.worm.muscles]

    def junction_points(self, f: int, w: int) -> np.ndarray:
        return self.worm.junction_points(self.positions[f, w])


def record_rollout(env: WormReachVectorEnv, policy: Callable[[np.ndarray], np.ndarray], *, episodes: int = 1,
                   frame_stride: int = 10, worms=None, metadata: dict | None = None, progress: bool = False) -> Trajectory:
    """Run ``episodes`` episodes of ``env`` with ``policy(obs) -> actions (num_envs, M)`` and
    sample the worms ``worms`` (default all) every ``frame_stride`` substeps."""
    if not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    worms = list(range(env.num_envs)) if worms is None else [int(w) for w in worms]
    if not worms or any(not 0 <= w < env.num_envs for w in worms):
        raise ValueError(f"worms: indices must lie in 0..{env.num_envs - 1}, got {worms}")
    worm = env.worm
    traj = Trajectory(worm=worm, worms=worms, frame_dt=frame_stride * env.solver.dt, metadata=dict(metadata or {}))
    clock = dict(t0=0.0, episode=0, action=np.zeros((env.num_envs, env.muscle_count)))

    def sample(e, t):
        x = e.state.positions()[worms]
        term = worm.terminus_point(x)
        traj.time.append(clock["t0"] + t)
        traj.episode.append(clock["episode"])
        traj.positions.append(np.array(x, dtype=np.float32))
        traj.activation.append(clock["action"][worms].copy())
        traj.ceiling.append(e.ceilings[worms].copy())
        traj.strain.append(np.array(e.state.muscle_strains()[worms], dtype=np.float64))
        traj.terminus.append(term)
        traj.distance.append(np.linalg.norm(term - e.targets[worms], axis=1))

    obs, _ = env.reset(options={"keep_muscles": True})
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=episodes, unit="episode", desc="recording")
    for ep in range(episodes):
        clock["episode"] = ep
        traj.targets.append(env.targets[worms].copy())
        sample(env, 0.0)
        reward = final = unstable = None
        for _ in range(env.control_steps):
            actions = np.clip(np.asarray(policy(obs), dtype=np.float64).reshape(env.num_envs, env.muscle_count), 0, 1)
            clock["action"] = actions
            start = clock["t0"]
            obs, rew, term, trunc, info = env.step_recorded(actions, frame_stride, sample)
            clock["t0"] = start + env.substeps_per_action * env.solver.dt
            if term.any():
                fi = info["final_info"]
                reward, final, unstable = rew[worms], fi["distance"][worms], fi["unstable"][worms]
        traj.rewards.append(reward)
        traj.final_distance.append(final)
        traj.unstable.append(unstable)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return traj.finish()


def check_output_path(path: str | Path | None, suffixes: tuple[str, ...]) -> Path | None:
    """Validate an output path before any work: known suffix, existing writable folder."""
    if path is None:
        return None
    path = Path(path)
    if path.suffix not in suffixes:
        raise ValueError(f"{path}: expected a file ending in {' or '.join(suffixes)}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"{path}: the folder {parent} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{path}: exists and is not writable")
    return path


class atomic_output:
    """Context manager giving a temporary path beside ``path``; renamed onto ``path`` on success,
    removed on failure (no half-written file is ever left under the requested name)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            os.replace(self.tmp, self.path)
        elif self.tmp.exists():
            self.tmp.unlink()
        return False
