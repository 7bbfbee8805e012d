"""Headless GIFs of crawling worms side by side (matplotlib's Agg backend and Pillow, files only).

Two samplers give the same ``(frames, times, activations)`` (a :class:`CrawlSample`):

- :func:`sample_open_loop`: W worlds of a crawling worm (:func:`~warpworm.crawl.build_crawling_worm`)
  stepped from the model's start pose under per-world activation patterns ``(W, K, M)``, each of
  the K actions held for ``hold_s`` seconds (a gait such as a peristaltic ring wave);
- :func:`sample_policy`: a Gymnasium vector env of the crawl task (``WormCrawlVectorEnv``) stepped
  by ``policy(obs) -> actions`` for whole episodes, through the env's own ``step_recorded``.

:func:`write_crawl_gif` draws one panel per labelled run -- helices as their node polylines,
muscles coloured by activation (0 grey, 1 red), the ground line, the centroid's start and the
distance crawled forward (along the worm's heading at the start, +x as it lies) in mm -- over a
second row that plots each run's forward displacement against time, since a 100 mm worm crawls
only a millimetre or two a second. Example::

    from warpworm.crawl import build_crawling_worm
    from warpworm.recording.crawl_gif import sample_open_loop, write_crawl_gif

    worm = build_crawling_worm(num_worlds=2)
    s = sample_open_loop(worm, worm.solver(), patterns, hold_s=0.1, frame_stride=100)
    write_crawl_gif("crawl.gif", [s.frames[:, 0], s.frames[:, 1]], ["wave", "pulse"], s.times, worm,
                    activations=[s.activations[:, 0], s.activations[:, 1]])
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np
import warp as wp

from ..crawl import body_heading, junction_centroid

VIEWS = {"side": (0, 2, "x", "z"), "top": (0, 1, "x", "y")}
"""Per view: the lab axes drawn horizontally and vertically, and their names."""
STRUCTURE_COLOUR = "#7b3fa0"  # the helices, purple as in warpworm.plotting
RELAXED_COLOUR = "#b4b4b4"  # a muscle at activation 0
ACTIVE_COLOUR = "#d62728"  # a muscle at activation 1
GROUND_COLOUR = "#6b4f2a"
RUN_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf")
"""One per run, in the displacement plot and the panel's centroid marker."""


class CrawlSample(NamedTuple):
    """Sampled frames of crawling worms (host arrays, SI units; unpacks as ``frames, times,
    activations``). ``F`` frames, ``W`` worlds, ``M`` muscles.

    Attributes:
        frames: node positions [m], ``(F, W, nodes, 3)`` float32; frame 0 is the start pose.
        times: simulated time of each frame since the sampling began [s], ``(F,)``.
        activations: the activations in force at each frame, ``(F, W, M)``: those held during
            the substeps that led to it (at frame 0 of an episode, the action about to be held).
        episode: the episode of each frame, ``(F,)`` int (all 0 for :func:`sample_open_loop`).
    """

    frames: np.ndarray
    times: np.ndarray
    activations: np.ndarray
    episode: np.ndarray


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def sample_open_loop(worm, solver, patterns, hold_s: float, frame_stride: int, *, episodes: int = 1) -> CrawlSample:
    """Step every world of ``worm.model`` from its start pose (``model.state()``: the settled pose
    of a crawling worm) under its own activation pattern and sample the node positions.

    Args:
        worm: a :class:`~warpworm.worm.LatticeWorm` (e.g. :func:`~warpworm.crawl.build_crawling_worm`).
        solver: a :class:`~warpworm.RodSolver` of ``worm.model``.
        patterns: ``(W, K, M)`` activations in [0, 1]: world w holds ``patterns[w, k]`` for the k-th
            ``hold_s`` seconds (W = the model's worlds, M = its muscles).
        hold_s: how long each action is held [s], rounded to whole substeps (at least one).
        frame_stride: substeps between frames; frames fall every ``frame_stride`` substeps from the
            start, across the actions, and one more after the last substep.
        episodes: run the patterns this many times, each from the start pose again (as the crawl
            env's episodes do); times run on, an episode's first frame sharing its time with the
            previous episode's last.

    Returns a :class:`CrawlSample`; the model's ceilings and loads are its defaults
    (``model.control()``)."""
    model = worm.model
    if getattr(solver, "model", model) is not model:
        raise ValueError("solver: not a solver of this worm's model")
    p = np.asarray(patterns, dtype=np.float64)
    W, M = model.num_worlds, worm.muscle_count
    if p.ndim != 3 or p.shape[0] != W or p.shape[2] != M or p.shape[1] < 1:
        raise ValueError(f"patterns: expected shape ({W}, K, {M}) with K >= 1 actions, got {p.shape}")
    if not np.all(np.isfinite(p)) or p.min() < 0.0 or p.max() > 1.0:
        raise ValueError("patterns: activations must be finite and lie in [0, 1]")
    if isinstance(hold_s, bool) or not isinstance(hold_s, numbers.Real) or not (math.isfinite(hold_s) and hold_s > 0):
        raise ValueError(f"hold_s must be a positive duration [s], got {hold_s!r}")
    stride = _positive_int(frame_stride, "frame_stride")
    episodes = _positive_int(episodes, "episodes")
    hold = max(1, int(round(float(hold_s) / solver.dt)))
    K = p.shape[1]
    total = K * hold
    control = model.control()
    frames, times, acts, eps = [], [], [], []

    def sample(state, ep: int, taken: int, action: int) -> None:
        frames.append(np.array(state.positions(), dtype=np.float32))
        times.append((ep * total + taken) * solver.dt)
        acts.append(p[:, action].copy())
        eps.append(ep)

    state = model.state()
    for ep in range(episodes):
        if ep:  # back to the start pose, in place (a graph recorded for the state stays valid)
            model.reset_worlds(state, wp.array(np.ones(W, dtype=np.int32), dtype=wp.int32, device=model.device))
        sample(state, ep, 0, 0)
        taken = 0
        while taken < total:
            k = taken // hold
            if taken % hold == 0:
                control.set_activations(p[:, k])
            n = min(stride - taken % stride, (k + 1) * hold - taken)
            solver.step(state, control, n)
            taken += n
            if taken % stride == 0 or taken == total:
                sample(state, ep, taken, k)
    return CrawlSample(np.stack(frames), np.asarray(times), np.stack(acts), np.asarray(eps, dtype=np.int64))


def sample_policy(env, policy: Callable[[np.ndarray], np.ndarray], episodes: int, frame_stride: int) -> CrawlSample:
    """Run ``episodes`` episodes of the crawl vector env ``env`` (every world) with ``policy(obs)
    -> actions (num_envs, M)`` from ``env.reset()`` and sample the node positions every
    ``frame_stride`` substeps of each action (and at its end) through the env's
    ``step_recorded(actions, frame_stride, on_frame)``; frame 0 of each episode is its start
    (the env's start pose). Times run on across episodes (an episode's first frame shares its
    time with the previous episode's last one). An env without ``step_recorded`` is stepped with
    :meth:`step` while a copy of its model's state, under the same activations and ceilings for
    the same substeps per action, is sampled beside it."""
    episodes = _positive_int(episodes, "episodes")
    stride = _positive_int(frame_stride, "frame_stride")
    W, M = int(env.num_envs), int(env.worm.muscle_count)
    K = int(getattr(env, "control_steps", 1))
    S = int(env.substeps_per_action)
    dt = float(env.solver.dt)
    recorded = callable(getattr(env, "step_recorded", None))
    frames, times, acts, eps = [], [], [], []
    clock = dict(t0=0.0, action=np.zeros((W, M)), episode=0)

    def sample(state, t: float) -> None:
        frames.append(np.array(state.positions(), dtype=np.float32))
        times.append(clock["t0"] + t)
        acts.append(clock["action"].copy())
        eps.append(clock["episode"])

    shadow = None
    if not recorded:  # sample a copy of the env's simulation; the env itself is only stepped
        model = env.worm.model
        shadow = dict(state=model.state(), control=model.control())
    obs, _ = env.reset()
    for ep in range(episodes):
        clock["episode"] = ep
        if shadow is not None:
            shadow["state"] = env.worm.model.state()
        for k in range(K):
            raw = np.asarray(policy(obs), dtype=np.float64).reshape(W, M)
            actions = np.clip(np.nan_to_num(raw, nan=0.0), 0.0, 1.0)
            clock["action"] = actions
            if k == 0:
                sample(env.state if shadow is None else shadow["state"], 0.0)
            start = clock["t0"]
            if shadow is None:
                obs, _, term, trunc, _ = env.step_recorded(actions, stride, lambda e, t: sample(e.state, t))
            else:
                ceilings = getattr(env, "ceilings", None)
                if ceilings is not None:
                    shadow["control"].set_force_ceilings(ceilings)
                shadow["control"].set_activations(actions)
                done = 0
                while done < S:
                    n = min(stride, S - done)
                    env.solver.step(shadow["state"], shadow["control"], n)
                    done += n
                    sample(shadow["state"], done * dt)
                obs, _, term, trunc, _ = env.step(actions)
            clock["t0"] = start + S * dt
            if np.any(np.asarray(term) | np.asarray(trunc)) and k < K - 1:
                raise RuntimeError(
                    f"an episode of the env ended after {k + 1} of its {K} actions (a worm went non-finite?): "
                    "the frames of the worlds would part from their episodes"
                )
    return CrawlSample(np.stack(frames), np.asarray(times), np.stack(acts), np.asarray(eps, dtype=np.int64))


def _checked_runs(frames_list, labels, times, worm, activations):
    if isinstance(frames_list, np.ndarray):
        frames_list = [frames_list]
    frames_list, labels = list(frames_list), [str(s) for s in labels]
    if not frames_list:
        raise ValueError("frames_list: give at least one run")
    if len(labels) != len(frames_list):
        raise ValueError(f"labels: {len(labels)} labels for {len(frames_list)} runs")
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if len(t) == 0:
        raise ValueError("times: no frames")
    if not np.all(np.isfinite(t)):
        raise ValueError("times: must be finite")
    N = worm.model.node_count
    runs = []
    for i, f in enumerate(frames_list):
        x = np.asarray(f, dtype=np.float64)
        if x.ndim == 4 and x.shape[1] == 1:
            x = x[:, 0]
        if x.ndim != 3 or x.shape[1:] != (N, 3):
            raise ValueError(f"frames_list[{i}] ({labels[i]!r}): expected shape (F, {N}, 3), got {x.shape}")
        if len(x) == 0:
            raise ValueError(f"frames_list[{i}] ({labels[i]!r}): no frames")
        if len(x) != len(t):
            raise ValueError(f"frames_list[{i}] ({labels[i]!r}): {len(x)} frames for {len(t)} times")
        runs.append(x)
    M = worm.muscle_count
    if activations is None:
        acts = [np.zeros((len(t), M)) for _ in runs]
    else:
        acts = list(activations)
        if len(acts) != len(runs):
            raise ValueError(f"activations: {len(acts)} for {len(runs)} runs")
        for i, a in enumerate(acts):
            a = np.asarray(a, dtype=np.float64)
            if a.ndim == 3 and a.shape[1] == 1:
                a = a[:, 0]
            if a.shape != (len(t), M):
                raise ValueError(f"activations[{i}] ({labels[i]!r}): expected shape ({len(t)}, {M}), got {a.shape}")
            acts[i] = np.clip(np.nan_to_num(a, nan=0.0), 0.0, 1.0)
    return runs, labels, t, acts


def _time_format(t: np.ndarray) -> str:
    """Enough decimals that consecutive distinct times print differently (at least 2)."""
    steps = np.diff(t)
    steps = steps[steps > 0]
    if not len(steps) or steps.min() >= 0.01:
        return "{:.2f}"
    return "{:." + str(min(6, int(math.ceil(-math.log10(steps.min()) - 1e-9)))) + "f}"


def _pillow_writer(fps: float, colors: int | None):
    """matplotlib's PillowWriter; with ``colors``, its frames share one palette of that many colours
    (median cut over a mosaic of up to 8 frames spread over the animation, no dithering), which keeps
    unchanged pixels equal from frame to frame and the GIF a half to a third of the size."""
    from matplotlib.animation import PillowWriter
    from PIL import Image

    class SharedPaletteWriter(PillowWriter):
        def finish(self):
            frames = [f.convert("RGB") for f in self._frames]
            pick = frames[:: max(1, math.ceil(len(frames) / 8))]
            w, h = pick[0].size
            mosaic = Image.new("RGB", (w, h * len(pick)))
            for k, f in enumerate(pick):
                mosaic.paste(f, (0, h * k))
            palette = mosaic.quantize(colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
            self._frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
            super().finish()

    return PillowWriter(fps=fps) if colors is None else SharedPaletteWriter(fps=fps)


def write_crawl_gif(
    path: str | Path,
    frames_list,
    labels,
    times,
    worm,
    *,
    fps: float = 20,
    view: str = "side",
    activations=None,
    episode=None,
    width_px: int = 640,
    dpi: int = 100,
    colors: int | None = 64,
) -> Path:
    """An animated GIF of crawling worms, one panel per labelled run, written to ``path``.

    Args:
        path: the ``.gif`` to write (its folder is made).
        frames_list: per run, node positions [m] ``(F, nodes, 3)`` (e.g. ``sample.frames[:, w]``),
            all with the same F frames.
        labels: per run, its name (the panel's title: "PPO policy", "peristalsis", ...).
        times: ``(F,)`` [s], shared by the runs (the caption, the displacement plot's axis).
        worm: the :class:`~warpworm.worm.LatticeWorm` the frames are of (its rods and muscles).
        fps: frames per second of the GIF.
        view: ``"side"`` (x-z, the ground a line at z = 0) or ``"top"`` (x-y).
        activations: per run ``(F, M)`` in [0, 1], shading the muscles from grey (0) to red (1);
            None: all grey.
        episode: ``(F,)`` the episode of each frame (e.g. ``sample.episode``), shared by the runs:
            distances are then measured from each episode's first frame; None: from frame 0.
        width_px, dpi: the GIF's width in pixels and the figure's dots per inch.
        colors: the size of the palette all frames share (at most 256); None: Pillow's own
            palette per frame (sharper shades, ~2x the file).

    Each panel draws the helices (purple) and muscles as lines (their centrelines: the lowest
    helix lies a rod radius above the ground), the centroid of the junctions at the start (a cross
    on a dotted line) and now (a dot), and in its title the distance the centroid has moved
    forward, along the worm's heading at the start, in mm; below the panels, every run's forward
    displacement against time, a cursor at the current frame; the caption gives the time. Axes in
    mm, equal aspect. Pillow merges consecutive identical frames into one of longer duration.
    Returns the path."""
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"{path}: the animation is written as a GIF, give a path ending in .gif")
    if view not in VIEWS:
        raise ValueError(f"view {view!r}: expected one of {', '.join(VIEWS)}")
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    width_px, dpi = _positive_int(width_px, "width_px"), _positive_int(dpi, "dpi")
    if colors is not None and not 2 <= _positive_int(colors, "colors") <= 256:
        raise ValueError(f"colors must be 2..256 (or None), got {colors!r}")
    runs, labels, t, acts = _checked_runs(frames_list, labels, times, worm, activations)
    F = len(t)
    if episode is None:
        first = np.zeros(F, dtype=np.int64)
    else:
        ep = np.asarray(episode).reshape(-1)
        if ep.shape != (F,):
            raise ValueError(f"episode: expected ({F},) episode indices, got shape {ep.shape}")
        starts = np.r_[True, ep[1:] != ep[:-1]]
        first = np.maximum.accumulate(np.where(starts, np.arange(F), 0))  # each frame's episode start

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LinearSegmentedColormap

    cmap = LinearSegmentedColormap.from_list("activation", [RELAXED_COLOUR, ACTIVE_COLOUR])
    h, v, hname, vname = VIEWS[view]
    n = len(runs)
    mm = [1e3 * x for x in runs]
    centroid = [1e3 * junction_centroid(worm, x) for x in runs]  # (F, 3) mm
    forward = []  # along the heading at the episode's start, as the crawl task measures
    for x, c in zip(runs, centroid):
        heading = body_heading(worm, x[first])  # (F, 3)
        forward.append(np.einsum("fi,fi->f", c - c[first], heading))
    helix_nodes = [worm.model.rods[r].nodes for r in worm.helix_rods]
    muscle_nodes = [worm.model.rods[m.rod].nodes for m in worm.muscles]

    # one box for every panel: everything drawn over all frames, padded
    pad = 1e3 * max(worm.config.structure_radius, worm.config.muscle_radius) + 2.0
    finite = [x[np.all(np.isfinite(x), axis=-1)] for x in mm]
    pts = np.concatenate([q for q in finite if len(q)] or [np.zeros((1, 3))])
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    if view == "side":
        lo[v] = min(lo[v], -3.0)
    span_h, span_v = hi[h] - lo[h], hi[v] - lo[v]

    # layout in inches: caption and titles, the panels, their labels, the displacement row
    W = width_px / dpi
    left, right, gap, top, mid, row, bottom = 0.55, 0.12, 0.35, 0.52, 0.5, 1.2, 0.38
    axw = (W - left - right - gap * (n - 1)) / n
    if axw <= 0.2:
        raise ValueError(f"width_px {width_px}: too narrow for {n} panels at {dpi} dpi")
    axh = min(axw * span_v / span_h, 3.2)
    H = top + axh + mid + row + bottom
    fig = plt.figure(figsize=(W, H), dpi=dpi)
    fs = 7 if n <= 2 else 6

    panels = []
    for i in range(n):
        ax = fig.add_axes([(left + i * (axw + gap)) / W, (bottom + row + mid) / H, axw / W, axh / H])
        ax.set_xlim(lo[h], hi[h])
        ax.set_ylim(lo[v], hi[v])
        ax.set_aspect("equal", adjustable="box")
        ax.tick_params(labelsize=fs - 1, length=2, pad=1)
        ax.set_xlabel(f"{hname} [mm]", fontsize=fs, labelpad=1)
        if i == 0:
            ax.set_ylabel(f"{vname} [mm]", fontsize=fs, labelpad=1)
        if view == "side":
            ax.axhline(0.0, color=GROUND_COLOUR, lw=1.2, zorder=1)
            ax.axhspan(lo[v], 0.0, color=GROUND_COLOUR, alpha=0.12, lw=0, zorder=0)
        colour = RUN_COLOURS[i % len(RUN_COLOURS)]
        c0 = centroid[i][0]
        start_line = ax.axvline(c0[h], color=colour, lw=0.7, ls=":", zorder=2)
        (start,) = ax.plot([c0[h]], [c0[v]], marker="x", color=colour, ms=6, mew=1.5, zorder=5)
        x0 = mm[i][0]
        helices = [
            ax.plot(x0[s, h], x0[s, v], color=STRUCTURE_COLOUR, lw=0.9, alpha=0.85, zorder=3)[0] for s in helix_nodes
        ]
        muscles = [
            ax.plot(x0[s, h], x0[s, v], color=RELAXED_COLOUR, lw=1.8, solid_capstyle="round", zorder=4)[0]
            for s in muscle_nodes
        ]
        (dot,) = ax.plot([c0[h]], [c0[v]], marker="o", color=colour, mec="black", mew=0.5, ms=4, zorder=6)
        title = ax.set_title("", fontsize=fs + 1, pad=3)
        panels.append((helices, muscles, dot, title, start, start_line))

    dax = fig.add_axes([left / W, bottom / H, (W - left - right) / W, row / H])
    cursors = []
    for i in range(n):
        colour = RUN_COLOURS[i % len(RUN_COLOURS)]
        dax.plot(t, forward[i], color=colour, lw=1.2, label=labels[i])
        (cur,) = dax.plot([t[0]], [forward[i][0]], marker="o", color=colour, mec="black", mew=0.5, ms=4)
        cursors.append(cur)
    dax.axhline(0.0, color="0.6", lw=0.6)
    vline = dax.axvline(t[0], color="0.3", lw=0.7, ls="--")
    allf = np.concatenate(forward)
    allf = allf[np.isfinite(allf)]
    f_lo, f_hi = (float(allf.min()), float(allf.max())) if len(allf) else (0.0, 0.0)
    margin = max(0.05, 0.08 * (f_hi - f_lo))
    dax.set_ylim(f_lo - margin, f_hi + margin)
    dax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1e-3)
    dax.set_xlabel("time [s]", fontsize=fs, labelpad=1)
    dax.set_ylabel("forward [mm]", fontsize=fs, labelpad=1)
    dax.tick_params(labelsize=fs - 1, length=2, pad=1)
    dax.grid(True, lw=0.3, alpha=0.5)
    dax.legend(fontsize=fs - 1, loc="upper left", frameon=False, ncol=min(n, 3))
    fmt = _time_format(t)
    caption = fig.text(0.5, 1.0 - 0.06 / H, "", ha="center", va="top", fontsize=fs + 1)

    def draw(f: int) -> None:
        for i, (helices, muscles, dot, title, start, start_line) in enumerate(panels):
            x = mm[i][f]
            for line, s in zip(helices, helix_nodes):
                line.set_data(x[s, h], x[s, v])
            a = acts[i][f]
            for k, (line, s) in enumerate(zip(muscles, muscle_nodes)):
                line.set_data(x[s, h], x[s, v])
                line.set_color(cmap(float(a[k])))
                line.set_linewidth(1.4 + 1.6 * float(a[k]))
            c, c0 = centroid[i][f], centroid[i][first[f]]
            dot.set_data([c[h]], [c[v]])
            start.set_data([c0[h]], [c0[v]])
            start_line.set_xdata([c0[h], c0[h]])
            title.set_text(f"{labels[i]}: {forward[i][f]:+.2f} mm")
            cursors[i].set_data([t[f]], [forward[i][f]])
        vline.set_xdata([t[f], t[f]])
        caption.set_text(f"t = {fmt.format(t[f])} s   (muscles: activation 0 grey, 1 red; x: centroid at start)")

    path.parent.mkdir(parents=True, exist_ok=True)
    writer = _pillow_writer(fps, colors)
    try:
        with writer.saving(fig, str(path), dpi):
            for f in range(F):
                draw(f)
                writer.grab_frame()
    finally:
        plt.close(fig)
    return path


__all__ = ["CrawlSample", "VIEWS", "sample_open_loop", "sample_policy", "write_crawl_gif"]
