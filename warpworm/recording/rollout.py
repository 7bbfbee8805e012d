"""Record rollouts of the reaching task as a :class:`Trajectory` (frames of every worm's state).

A rollout runs the task's own vector env (so rewards, adaptation and resets are the task's) and
samples the simulation every ``frame_stride`` substeps through ``WormReachVectorEnv.step_recorded``.
Frame 0 of each episode is the rest state at the episode's start.

How the exporters *draw* a trajectory (never what it holds, which stays physical): every worm of
the env stands at the same place, so :func:`layout_offsets` lays them out side by side for display
(``grid``, the default) or leaves them where they are (``overlay``), and :func:`drawn_radii` thins
the rods (``radius_scale``) so that the lattice's gaps and its muscles show.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..task import WormReachVectorEnv
from .plane import PlaneInfo, plane_of

LAYOUTS = ("grid", "overlay")
"""``grid``: the recorded worms side by side in rows along x (display only); ``overlay``: every
worm drawn where it is simulated (all at the same place)."""
GRID_SPACING = 1.5
"""Default grid spacing, in lattice diameters (1.5 x 75 mm = 112.5 mm for the bundled worm: a
17.5 mm gap between neighbours even at the rods' true 10 mm radius)."""
DEFAULT_RADIUS_SCALE = (0.3, 0.8)
"""Drawn radius / true radius for the helices and the muscles. The bundled worm's same-hand helices
lie 25 mm apart (perpendicular to the strands), so at their true 10 mm radius 80% of the wall is rod
and, front and back layers together, the lattice reads as a solid column; at 0.3 (3 mm) three
quarters of every gap stays open. Muscles (true radius 5 mm) at 0.8 are drawn 4 mm thick, thicker
than the helices, so the coloured ring muscles stand out against them."""
JUNCTION_OVER_RODS = 1.4
"""Junction markers are drawn this many times the thicker drawn rod (at least 1.5 mm), so that they
show where the rods meet."""
JUNCTION_MIN_RADIUS = 1.5e-3


def check_layout(layout: str, spacing: float | None = None) -> None:
    """``layout`` is one of :data:`LAYOUTS`; ``spacing`` [m] (grid only) is a positive number."""
    if layout not in LAYOUTS:
        raise ValueError(f"--layout {layout!r}: expected one of {', '.join(LAYOUTS)}")
    if spacing is None:
        return
    if layout != "grid":
        raise ValueError(
            f"--spacing {spacing}: only --layout grid spaces worms (--layout {layout} draws them all in place)"
        )
    if (
        isinstance(spacing, bool)
        or not isinstance(spacing, numbers.Real)
        or not (math.isfinite(spacing) and spacing > 0)
    ):
        raise ValueError(f"--spacing must be a positive number of metres, got {spacing!r}")


def layout_offsets(count: int, diameter: float, layout: str = "grid", spacing: float | None = None) -> np.ndarray:
    """Display offsets [m] ``(count, 3)`` of ``count`` recorded worms (in recording order).

    ``grid``: ``ceil(sqrt(count))`` columns along +x, rows along -y, ``spacing`` apart (default
    :data:`GRID_SPACING` x ``diameter``, the lattice diameter), centred on the origin (one worm
    stays in place); ``overlay``: all zero."""
    check_layout(layout, spacing)
    offsets = np.zeros((int(count), 3))
    if layout == "overlay" or count <= 1:
        return offsets
    step = GRID_SPACING * float(diameter) if spacing is None else float(spacing)
    cols = math.ceil(math.sqrt(count))
    rows = math.ceil(count / cols)
    k = np.arange(count)
    offsets[:, 0] = (k % cols - 0.5 * (cols - 1)) * step
    offsets[:, 1] = (0.5 * (rows - 1) - k // cols) * step
    return offsets


def radius_scales(value) -> tuple[float, float]:
    """``(structure, muscle)`` drawn-radius factors from a number (both), a pair, or the text
    ``"S"`` / ``"S,M"``; each positive and finite."""
    text = value if isinstance(value, str) else None
    if text is not None:
        try:
            value = [float(v) for v in text.split(",")]
        except ValueError:
            raise ValueError(
                f"--radius-scale {text!r}: expected a number or two comma-separated numbers "
                "(helices,muscles), e.g. 0.3 or 0.3,0.8"
            ) from None
    vals = [value] if isinstance(value, numbers.Real) else list(np.ravel(np.asarray(value, dtype=object)))
    if len(vals) == 1:
        vals = vals * 2
    shown = text if text is not None else value
    if len(vals) != 2 or any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in vals):
        raise ValueError(f"--radius-scale {shown!r}: expected a number or two numbers (helices,muscles)")
    if not all(math.isfinite(v) and v > 0 for v in vals):
        raise ValueError(f"--radius-scale {shown!r}: factors must be positive (1 = true radii)")
    return float(vals[0]), float(vals[1])


def drawn_radii(config, radius_scale=DEFAULT_RADIUS_SCALE) -> dict[str, float]:
    """Radii [m] the exporters draw: ``structure`` and ``muscle`` (true radius x factor) and
    ``junction`` (a marker, :data:`JUNCTION_OVER_RODS` x the thicker of the two)."""
    s_struct, s_musc = radius_scales(radius_scale)
    r_struct, r_musc = s_struct * config.structure_radius, s_musc * config.muscle_radius
    return dict(
        structure=r_struct, muscle=r_musc, junction=max(JUNCTION_MIN_RADIUS, JUNCTION_OVER_RODS * max(r_struct, r_musc))
    )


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
        capacity: each muscle's capacity f per frame, ``(F, W, M)``, where the env has fatigue on;
            else empty ``(0,)``.
        terminus: ``(F, W, 3)`` [m]; distance: to the target, ``(F, W)`` [m].
        targets: ``(E, W, 3)`` [m]; rewards, final_distance: ``(E, W)``; unstable: ``(E, W)`` bool.
        metadata: run name, seed, corner... (written into the files).
        plane: the worm model's ground plane (:class:`~warpworm.recording.plane.PlaneInfo`), or
            None where it has none; the exporters draw it.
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
    capacity: list = field(default_factory=list)
    terminus: list = field(default_factory=list)
    distance: list = field(default_factory=list)
    targets: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    final_distance: list = field(default_factory=list)
    unstable: list = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    plane: PlaneInfo | None = None

    def finish(self) -> "Trajectory":
        """Stack the frame lists into arrays (idempotent)."""
        for name in (
            "time",
            "episode",
            "positions",
            "activation",
            "ceiling",
            "strain",
            "capacity",
            "terminus",
            "distance",
            "targets",
            "rewards",
            "final_distance",
            "unstable",
        ):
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

    def drawn_points(self, offsets: np.ndarray) -> list[np.ndarray]:
        """Every node of each recorded worm over all frames, and its targets, as drawn (moved by
        its row of ``offsets`` ``(W, 3)``): two float64 arrays ``(points, 3)`` per worm."""
        offsets = np.asarray(offsets, dtype=np.float64)
        out = []
        for k in range(len(self.worms)):
            out.append((self.positions[:, k].astype(np.float64) + offsets[k]).reshape(-1, 3))
            out.append(self.targets[:, k].astype(np.float64) + offsets[k])
        return out

    def display_bounds(self, offsets: np.ndarray, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners [m] of everything drawn -- every worm's nodes over all frames and
        its targets, each moved by its display offset ``(W, 3)`` -- padded by ``pad``."""
        offsets = np.asarray(offsets, dtype=np.float64)
        pts = [
            self.positions.min(axis=(0, 2)) + offsets,
            self.positions.max(axis=(0, 2)) + offsets,
            self.targets.min(axis=0) + offsets,
            self.targets.max(axis=0) + offsets,
        ]
        pts = np.concatenate(pts)
        return pts.min(axis=0) - pad, pts.max(axis=0) + pad


def record_rollout(
    env: WormReachVectorEnv,
    policy: Callable[[np.ndarray], np.ndarray],
    *,
    episodes: int = 1,
    frame_stride: int = 10,
    worms=None,
    metadata: dict | None = None,
    progress: bool = False,
) -> Trajectory:
    """Run ``episodes`` episodes of ``env`` with ``policy(obs) -> actions (num_envs, M)`` and
    sample the worms ``worms`` (default all) every ``frame_stride`` substeps. For the reaching task
    the trajectory's terminus and target are the worm's; for an env without targets (the crawl
    task) they are the junction centroid and its position at the episode's start, so the
    recorded distance is how far the worm has moved."""
    if not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    worms = list(range(env.num_envs)) if worms is None else [int(w) for w in worms]
    if not worms or any(not 0 <= w < env.num_envs for w in worms):
        raise ValueError(f"worms: indices must lie in 0..{env.num_envs - 1}, got {worms}")
    worm = env.worm
    traj = Trajectory(
        worm=worm,
        worms=worms,
        frame_dt=frame_stride * env.solver.dt,
        metadata=dict(metadata or {}),
        plane=plane_of(worm.model),
    )
    clock = dict(t0=0.0, episode=0, action=np.zeros((env.num_envs, env.muscle_count)))
    has_targets = hasattr(env, "targets")
    if has_targets:
        marker = worm.terminus_point
    else:
        from ..crawl import junction_centroid

        def marker(x):
            return junction_centroid(worm, x)

    def sample(e, t):
        x = e.state.positions()[worms]
        term = marker(x)
        traj.time.append(clock["t0"] + t)
        traj.episode.append(clock["episode"])
        traj.positions.append(np.array(x, dtype=np.float32))
        traj.activation.append(clock["action"][worms].copy())
        traj.ceiling.append(e.ceilings[worms].copy())
        traj.strain.append(np.array(e.state.muscle_strains()[worms], dtype=np.float64))
        if e.fatigue is not None:
            traj.capacity.append(np.array(e.state.muscle_capacities()[worms], dtype=np.float64))
        traj.terminus.append(term)
        traj.distance.append(np.linalg.norm(term - clock["target"], axis=1))

    obs, _ = env.reset(options={"keep_muscles": True})
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=episodes, unit="episode", desc="recording")
    for ep in range(episodes):
        clock["episode"] = ep
        clock["target"] = env.targets[worms].copy() if has_targets else marker(env.state.positions()[worms])
        traj.targets.append(clock["target"])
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
