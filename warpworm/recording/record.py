"""``warpworm record``: record rollouts of a trained run or of an activation pattern to .rrd / .usdc."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..task import WormReachVectorEnv
from ..worm import named_activation
from .rollout import DEFAULT_RADIUS_SCALE, Trajectory, check_layout, check_output_path, radius_scales, record_rollout


def load_activation(spec: str, worm, worms: int) -> np.ndarray:
    """Activations ``(worms, muscles)`` from a pattern name (see ``named_activation``) or a file
    (.npy, or text/CSV readable by ``numpy.loadtxt``) holding ``(muscles,)`` or ``(worms, muscles)``."""
    path = Path(spec)
    M = worm.muscle_count
    if path.suffix in (".npy", ".txt", ".csv") or path.exists():
        if not path.exists():
            raise FileNotFoundError(f"--activation: no such file {path}")
        a = (
            np.load(path)
            if path.suffix == ".npy"
            else np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None)
        )
        a = np.atleast_2d(np.asarray(a, dtype=np.float64))
        if a.shape[1] != M or a.shape[0] not in (1, worms):
            raise ValueError(f"--activation {path}: expected ({M},) or ({worms}, {M}) values, got {a.shape}")
    else:
        a = named_activation(worm, spec, np.random.default_rng(0))[None]
    if not np.all(np.isfinite(a)) or a.min() < 0 or a.max() > 1:
        raise ValueError(f"--activation: values must lie in [0, 1] (got {a.min():.3g}..{a.max():.3g})")
    return np.broadcast_to(a, (worms, M)).copy()


def rollout_for(
    run: str | Path | None = None,
    activation: str | None = None,
    *,
    corner=8,
    worms: int = 1,
    episodes: int = 1,
    frame_stride: int = 10,
    include=None,
    device: str | None = None,
    dtype: str = "float32",
    episode_duration: float | None = None,
    progress: bool = False,
    fatigue: bool = False,
) -> Trajectory:
    """Record a trajectory of a trained run (its policy, final ceilings and settings, fatigue
    included) or of a fixed activation pattern applied to ``worms`` worms aiming at ``corner``
    (with muscle fatigue where ``fatigue``)."""
    if (run is None) == (activation is None):
        raise ValueError("give exactly one of --run RUN_DIR or --activation PATTERN|FILE")
    if run is not None:
        from ..training import load_policy

        env, policy, cfg = load_policy(run, device=device)
        meta = dict(run=str(run), seed=cfg.seed, corner=cfg.corner, adaptive=cfg.adaptive, source="policy")
    else:
        env = WormReachVectorEnv(
            worms,
            targets=corner,
            adaptive=False,
            device=device or "cpu",
            dtype=dtype,
            episode_duration=episode_duration,
            fatigue=fatigue,
        )
        acts = load_activation(activation, env.worm, worms)
        policy = lambda obs: acts  # noqa: E731
        meta = dict(run=f"activation:{activation}", seed=0, corner=corner, adaptive=False, source="activation")
    meta.update(dt=env.solver.dt, episode_duration=env.episode_duration)
    return record_rollout(
        env, policy, episodes=episodes, frame_stride=frame_stride, worms=include, metadata=meta, progress=progress
    )


def record(
    run=None,
    activation=None,
    *,
    rrd=None,
    usd=None,
    layout: str = "grid",
    spacing: float | None = None,
    radius_scale=DEFAULT_RADIUS_SCALE,
    **kwargs,
) -> dict:
    """Record and write the requested files; returns timings and sizes. ``layout``, ``spacing``
    and ``radius_scale`` choose how the worms are drawn (see
    :func:`~warpworm.recording.rerun_export.write_rrd`); the recorded data stay physical."""
    if rrd is None and usd is None:
        raise ValueError("nothing to write: give --rrd PATH and/or --usd PATH")
    check_layout(layout, spacing)
    radius_scale = radius_scales(radius_scale)
    display = dict(layout=layout, spacing=spacing, radius_scale=radius_scale)
    rrd_path = check_output_path(rrd, (".rrd",))
    usd_path = check_output_path(usd, (".usdc", ".usd"))
    if run is not None and not (Path(run) / "run.json").exists():
        raise FileNotFoundError(f"--run {run}: not a warpworm run directory (run.json missing)")
    t0 = time.perf_counter()
    traj = rollout_for(run, activation, **kwargs)
    out = dict(frames=traj.frame_count, worms=len(traj.worms), simulate_s=time.perf_counter() - t0)
    if rrd_path is not None:
        from .rerun_export import write_rrd

        t0 = time.perf_counter()
        write_rrd(traj, rrd_path, **display)
        out.update(rrd=str(rrd_path), rrd_s=time.perf_counter() - t0, rrd_bytes=rrd_path.stat().st_size)
    if usd_path is not None:
        from .usd_export import write_usd

        t0 = time.perf_counter()
        write_usd(traj, usd_path, **display)
        out.update(usd=str(usd_path), usd_s=time.perf_counter() - t0, usd_bytes=usd_path.stat().st_size)
    return out
