"""Record any :class:`~warpworm.model.Model` stepped by a :class:`~warpworm.RodSolver` as a
:class:`ModelTrajectory`: every rod's node positions and current radii over time, and the model's
ground plane, for :func:`~warpworm.recording.rerun_export.write_rrd` and
:func:`~warpworm.recording.usd_export.write_usd`.

The lattice worm's :class:`~warpworm.recording.rollout.Trajectory` is a rollout of the reaching
task (episodes, targets, muscles, rewards, the worm's topology); this one knows only the model's
rods, so it records any assembly (the continuum snake included) under whatever control the caller
set. Example::

    import warnings
    import warpworm
    from warpworm.recording import trajectory_of_model
    from warpworm.recording.rerun_export import write_rrd
    from warpworm.recording.usd_export import write_usd

    model = warpworm.build_continuum_snake(2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the example's dt, near the stability bound
        solver = warpworm.RodSolver(model, dt=warpworm.snake.SnakeSettings().step_dt)
    state, control = model.state(), model.control()
    traj = trajectory_of_model(model, solver, state, control, steps=20000, frame_stride=166)
    write_rrd(traj, "snake.rrd")
    write_usd(traj, "snake.usdc")
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .plane import PlaneInfo, plane_frame, plane_of, up_direction
from .rollout import layout_offsets, radius_scales


@dataclass
class ModelTrajectory:
    """Sampled frames of a model's rods (host arrays, SI units). ``F`` = frames, ``W`` = recorded
    worlds.

    Attributes:
        model: the :class:`~warpworm.model.Model` (its rods, where each sits in the arrays).
        worlds: indices of the recorded worlds.
        dt: the solver's step [s]; frame_stride: steps between frames.
        step: steps taken since the recording began at each frame, ``(F,)`` int64 (0, stride,
            2 stride, ..., and the last step where ``steps`` is not a multiple of the stride).
        time: simulated time of each frame [s], ``(F,)``: the first recorded world's time at the
            start plus ``step * dt``.
        positions: node positions [m], ``(F, W, nodes, 3)`` float32.
        radii: each element's current radius [m], ``(F, W, elements)`` float32: sqrt(V / (pi l))
            of its constant volume V and current length l, the radius the plane contact uses.
        unstable: worlds that went non-finite during the recording, ``(W,)`` bool.
        plane: the model's ground plane (:class:`~warpworm.recording.plane.PlaneInfo`) or None.
        metadata: written into the files.
    """

    model: object
    worlds: list[int]
    dt: float
    frame_stride: int
    step: np.ndarray
    time: np.ndarray
    positions: np.ndarray
    radii: np.ndarray
    unstable: np.ndarray
    plane: PlaneInfo | None = None
    metadata: dict = field(default_factory=dict)

    @property
    def frame_count(self) -> int:
        return len(self.time)

    @property
    def frame_dt(self) -> float:
        """Simulated time between frames [s] (the last one may be closer to its predecessor)."""
        return self.frame_stride * self.dt

    @property
    def time_codes(self) -> np.ndarray:
        """Each frame's USD time code, ``step / frame_stride`` (whole numbers but for a short last frame)."""
        return self.step / self.frame_stride

    def rod_strips(self, f: int, w: int) -> list[np.ndarray]:
        """Node polylines ``(nodes_i, 3)`` of every rod of the ``w``-th recorded world (of
        :attr:`worlds`) at frame ``f``."""
        x = self.positions[f, w]
        return [x[r.nodes] for r in self.model.rods]

    def rod_radii(self, f: int, w: int) -> np.ndarray:
        """Mean current radius [m] of every rod of the ``w``-th recorded world at frame ``f``, ``(rods,)``."""
        r = self.radii[f, w]
        return np.array([r[rod.element_slice].mean() for rod in self.model.rods], dtype=np.float32)

    def node_radii(self, f: int, w: int) -> np.ndarray:
        """Current radius [m] at every node of the ``w``-th recorded world at frame ``f``, ``(nodes,)`` float32: the
        mean of the node's two elements (its one element at a rod's ends)."""
        r = self.radii[f, w].astype(np.float64)
        out = np.zeros(self.model.node_count)
        for rod in self.model.rods:
            e = r[rod.element_slice]
            nodes = np.r_[e[:1], 0.5 * (e[1:] + e[:-1]), e[-1:]]
            out[rod.nodes] = nodes
        return out.astype(np.float32)

    def layout_axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(u, v, up)``: the in-plane axes the grid layout spreads worlds along and the scene's
        up axis -- the plane's frame (:func:`~warpworm.recording.plane.plane_frame`) where the
        model has a plane, else x, y and z."""
        n = self.plane.normal if self.plane is not None else up_direction(None)
        return plane_frame(n)

    def layout_offsets(self, layout: str = "grid", spacing: float | None = None) -> np.ndarray:
        """Display offsets [m] ``(W, 3)`` of the recorded worlds: ``grid`` spreads them as
        :func:`~warpworm.recording.rollout.layout_offsets` does, along the plane's u and v (so that
        every world stays on the plane), ``spacing`` apart (default
        :data:`~warpworm.recording.rollout.GRID_SPACING` x the largest in-plane extent of any one
        world over the recording); ``overlay``: all zero."""
        u, v, _ = self.layout_axes()
        size = 0.0
        for k in range(len(self.worlds)):
            x = self.positions[:, k].reshape(-1, 3).astype(np.float64)
            x = x[np.all(np.isfinite(x), axis=1)]
            if len(x):
                size = max(size, float(np.ptp(x @ u)), float(np.ptp(x @ v)))
        size = max(size, 1e-3) + 2.0 * float(np.nanmax(self.radii, initial=0.0))
        flat = layout_offsets(len(self.worlds), size, layout, spacing)  # x: columns, y: rows
        return flat[:, :1] * u + flat[:, 1:2] * v + 0.0  # (+ 0.0: no negative zeros)

    def drawn_points(self, offsets: np.ndarray) -> list[np.ndarray]:
        """Every node of each recorded world over all frames as drawn (moved by its row of
        ``offsets`` ``(W, 3)``): one ``(F * nodes, 3)`` float64 array per world."""
        offsets = np.asarray(offsets, dtype=np.float64)
        return [(self.positions[:, k].astype(np.float64) + offsets[k]).reshape(-1, 3) for k in range(len(self.worlds))]

    def display_bounds(self, offsets: np.ndarray, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners [m] of every recorded world's nodes over all frames, each moved by
        its display offset ``(W, 3)``, padded by ``pad`` (non-finite positions ignored)."""
        offsets = np.asarray(offsets, dtype=np.float64)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a world all NaN
            lo = np.nanmin(self.positions, axis=(0, 2)).astype(np.float64) + offsets
            hi = np.nanmax(self.positions, axis=(0, 2)).astype(np.float64) + offsets
            lo, hi = np.nanmin(lo, axis=0), np.nanmax(hi, axis=0)
        lo, hi = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)
        return lo - pad, hi + pad


def model_radius_scale(value) -> float:
    """The one drawn / true radius factor of a model's rods, from a number, text or a pair of
    equal numbers (:func:`~warpworm.recording.rollout.radius_scales`)."""
    s, m = radius_scales(value)
    if s != m:
        raise ValueError(f"--radius-scale {value!r}: a model's rods take one factor, got {s} and {m}")
    return s


def current_radii(model, positions: np.ndarray) -> np.ndarray:
    """Each element's current radius [m] sqrt(V / (pi l)) for node positions ``(..., nodes, 3)``,
    ``(..., elements)`` float64 (V: the element's constant volume, l: its current length)."""
    x = np.asarray(positions, dtype=np.float64)
    n0 = np.asarray(model.host.elem_node0, dtype=np.int64)
    length = np.linalg.norm(x[..., n0 + 1, :] - x[..., n0, :], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt(np.asarray(model.host.elem_volume, dtype=np.float64) / (np.pi * length))


def trajectory_of_model(
    model,
    solver,
    state,
    control,
    steps: int,
    frame_stride: int = 100,
    *,
    worlds=None,
    metadata: dict | None = None,
    progress: Callable[[int], None] | None = None,
) -> ModelTrajectory:
    """Step ``state`` by ``steps`` steps of ``solver`` under ``control`` (both the caller's; the
    control stays as given) and record the worlds ``worlds`` (default all): frame 0 is ``state`` as
    given, then one frame every ``frame_stride`` steps and one after the last step.
    ``progress``: called with the steps taken so far after every frame."""
    for name, value, low in (("steps", steps, 0), ("frame_stride", frame_stride, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if solver.model is not model:
        raise ValueError("solver: not a solver of this model")
    W = model.num_worlds
    worlds = list(range(W)) if worlds is None else [int(w) for w in worlds]
    if not worlds or any(not 0 <= w < W for w in worlds):
        raise ValueError(f"worlds: indices must lie in 0..{W - 1}, got {worlds}")
    t0 = float(state.times()[worlds[0]])
    taken, step, positions = 0, [], []

    def sample():
        step.append(taken)
        positions.append(np.array(state.positions()[worlds], dtype=np.float64))

    sample()
    while taken < steps:
        n = min(int(frame_stride), int(steps) - taken)
        solver.step(state, control, n)
        taken += n
        sample()
        if progress is not None:
            progress(taken)
    x = np.stack(positions)
    step = np.asarray(step, dtype=np.int64)
    plane = plane_of(model)
    meta = dict(
        source="model",
        dt=float(solver.dt),
        frame_stride=int(frame_stride),
        steps=int(steps),
        num_worlds=int(W),
        rods=[r.name for r in model.rods],
    )
    meta.update(metadata or {})
    return ModelTrajectory(
        model=model,
        worlds=worlds,
        dt=float(solver.dt),
        frame_stride=int(frame_stride),
        step=step,
        time=t0 + step * float(solver.dt),
        positions=x.astype(np.float32),
        radii=current_radii(model, x).astype(np.float32),
        unstable=state.nonfinite_worlds()[worlds].copy(),
        plane=plane,
        metadata=meta,
    )


__all__ = ["ModelTrajectory", "current_radii", "model_radius_scale", "trajectory_of_model"]
