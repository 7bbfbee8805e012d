"""Matplotlib figures of the lattice worm (headless: the Agg backend, files only)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

STRUCTURE_COLOUR = "#7b3fa0"  # purple, as in the paper's Fig. 2
MUSCLE_COLOUR = "#d62728"
JUNCTION_COLOUR = "black"
TARGET_COLOUR = "#2ca02c"
PRUNED_COLOUR = "#b0b0b0"  # grey: a muscle a pruned design leaves out


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path, *, dpi: int = 120) -> Path:
    """Lay out ``fig``, write it to ``path`` and close it; returns the path."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    _pyplot().close(fig)
    return Path(path)


def draw_lattice(
    worm, positions: np.ndarray | None = None, ax=None, *, targets: bool = True, element_dots: bool = True, pruned=()
):
    """Draw one worm in 3D: structural rods purple, muscles red, junctions black, targets green
    and numbered (the paper's Fig. 2). ``positions``: node positions ``(nodes, 3)`` [m]
    (default: the rest shape). ``pruned``: muscle indices drawn grey and thin (a design without
    them). Axes are in mm."""
    plt = _pyplot()
    if ax is None:
        fig = plt.figure(figsize=(6.5, 7.5))
        ax = fig.add_subplot(projection="3d")
    x = (worm.model.host.x_rest if positions is None else np.asarray(positions)) * 1e3
    muscle_rods = {m.rod for m in worm.muscles}
    pruned_rods = {worm.muscles[i].rod for i in pruned}
    for r, rod in enumerate(worm.model.rods):
        pts = x[rod.nodes]
        is_muscle = r in muscle_rods
        if r in pruned_rods:
            ax.plot(*pts.T, color=PRUNED_COLOUR, lw=0.9, alpha=0.7)
            continue
        colour = MUSCLE_COLOUR if is_muscle else STRUCTURE_COLOUR
        ax.plot(*pts.T, color=colour, lw=1.6 if is_muscle else 1.2)
        if element_dots:
            mid = 0.5 * (pts[1:] + pts[:-1])
            ax.scatter(*mid.T, color=colour, s=14 if is_muscle else 8, depthshade=False)
    jx = worm.junction_points(x)
    ax.scatter(*jx.T, color=JUNCTION_COLOUR, s=18, depthshade=False, label="junctions")
    if targets:
        t = worm.targets * 1e3
        ax.scatter(*t.T, color=TARGET_COLOUR, s=40, depthshade=False, label="targets")
        for c, p in enumerate(t, start=1):
            ax.text(p[0] + 0.6, p[1] + 0.6, p[2] + 0.8, str(c), color=TARGET_COLOUR, fontsize=9, weight="bold")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    lim = 0.5 * worm.config.diameter * 1e3 + worm.config.structure_radius * 1e3
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(0, worm.config.height * 1e3 + 10)
    ax.set_box_aspect((2 * lim, 2 * lim, worm.config.height * 1e3 + 10))
    return ax


def save_lattice_figure(worm, path: str | Path, *, with_target_inset: bool = True) -> Path:
    """The lattice worm with its numbered targets, saved to ``path`` (PNG/PDF by extension)."""
    plt = _pyplot()
    path = Path(path)
    fig = plt.figure(figsize=(11, 7.5) if with_target_inset else (6.5, 7.5))
    ax = fig.add_subplot(1, 2 if with_target_inset else 1, 1, projection="3d")
    draw_lattice(worm, ax=ax)
    ax.set_title(
        f"lattice worm: {len(worm.helix_rods)} helices, {len(worm.junctions)} junctions, {worm.muscle_count} muscles"
    )
    if with_target_inset:
        ax2 = fig.add_subplot(1, 2, 2, projection="3d")
        t = (worm.targets - worm.rest_terminus) * 1e3
        ax2.scatter(*t.T, color=TARGET_COLOUR, s=60, depthshade=False)
        ax2.scatter([0], [0], [0], color=JUNCTION_COLOUR, s=40, marker="x")
        ax2.text(0.1, 0.1, -0.4, "rest terminus", fontsize=8)
        for c, p in enumerate(t, start=1):
            ax2.text(p[0] + 0.08, p[1] + 0.08, p[2] + 0.1, str(c), color=TARGET_COLOUR, fontsize=11, weight="bold")
        for a, b in [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]:
            ax2.plot(*np.stack([t[a], t[b]]).T, color=TARGET_COLOUR, lw=0.6, alpha=0.6)
        ax2.set_xlabel("x [mm]")
        ax2.set_ylabel("y [mm]")
        ax2.set_zlabel("z above rest terminus [mm]")
        ax2.set_title("targets (corners 1-4: far face)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def lattice_unwrapping(worm):
    """``(unwrap, period)``: ``unwrap(points (n, 3) [m]) -> (arc length around the axis, height)``
    in mm on the worm's cylinder, and the cylinder's circumference [mm] (where the arc wraps)."""
    R = 0.5 * worm.config.diameter

    def unwrap(p):
        theta = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
        return theta * R * 1e3, p[:, 2] * 1e3

    return unwrap, 2 * np.pi * R * 1e3


def draw_unwrapped_lattice(worm, ax, *, pruned=(), labels: bool = True):
    """The lattice unwrapped onto the plane (arc length around the axis x height, mm): helices
    purple, muscles red and numbered, ``pruned`` muscles grey and dashed."""
    x0 = worm.model.host.x_rest
    unwrap, period = lattice_unwrapping(worm)

    for r in worm.helix_rods:
        u, z = unwrap(x0[worm.model.rods[r].nodes])
        for shift in (-period, 0.0, period):
            ax.plot(u + shift, z, color=STRUCTURE_COLOUR, lw=0.8, alpha=0.6)
    pruned = set(int(i) for i in pruned)
    for m in worm.muscles:
        u, z = unwrap(x0[worm.model.rods[m.rod].nodes])
        off = m.index in pruned
        for shift in (-period, 0.0, period):
            ax.plot(
                u + shift,
                z,
                color=PRUNED_COLOUR if off else MUSCLE_COLOUR,
                lw=1.0 if off else 3.0,
                ls="--" if off else "-",
                alpha=0.8 if off else 1.0,
            )
        if labels:
            uc = float(np.mean(u)) % period
            ax.text(
                uc,
                float(np.mean(z)) + 2.0,
                str(m.index),
                fontsize=6,
                ha="center",
                color="#707070" if off else "black",
                weight="normal" if off else "bold",
            )
    ax.set_xlim(0, period)
    ax.set_xlabel("around the worm [mm]")
    ax.set_ylabel("height [mm]")
    return ax


def save_design_figure(worm, kept, path: str | Path, *, title: str = "") -> Path:
    """A pruned design drawn on the full worm (``worm``): the 3D lattice as in the lattice figure
    and the unwrapped lattice with every muscle numbered; the ``kept`` muscles red, the others
    grey. PNG/PDF by the extension of ``path``."""
    plt = _pyplot()
    path = Path(path)
    kept = set(int(i) for i in kept)
    pruned = [m.index for m in worm.muscles if m.index not in kept]
    fig = plt.figure(figsize=(12, 6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    draw_lattice(worm, ax=ax, targets=False, element_dots=False, pruned=pruned)
    ax.set_title(f"{len(kept)} of {worm.muscle_count} muscles (grey: left out)", fontsize=9)
    ax2 = fig.add_subplot(1, 2, 2)
    draw_unwrapped_lattice(worm, ax2, pruned=pruned)
    ax2.set_title("unwrapped lattice, muscle indices of the full worm", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def save_reaching_figure(traj, path: str | Path, *, worm_index: int = 0, episode: int = -1) -> Path:
    """The paper's reaching figure: front (x-z), side (y-z) and top (y-x) views of one worm at the
    start (top row) and the end (bottom row) of an episode, structural rods purple, muscles red
    (shaded by activation), junctions black, the target green. Axes in mm."""
    plt = _pyplot()
    path = Path(path)
    worm = traj.worm
    eps = np.unique(traj.episode)
    e = eps[episode]
    frames = np.nonzero(traj.episode == e)[0]
    f0, f1 = frames[0], frames[-1]
    views = [("x", "z", 0, 2, "front (x-z)"), ("y", "z", 1, 2, "side (y-z)"), ("y", "x", 1, 0, "top (y-x)")]
    fig, axes = plt.subplots(2, 3, figsize=(12, 8.5))
    target = traj.targets[list(eps).index(e), worm_index] * 1e3
    for row, (f, label) in enumerate(((f0, "t0"), (f1, "tf"))):
        x = traj.positions[f, worm_index].astype(np.float64) * 1e3
        act = traj.activation[f1, worm_index]
        for col, (hx, hy, i, j, title) in enumerate(views):
            ax = axes[row, col]
            for r in worm.helix_rods:
                p = x[worm.model.rods[r].nodes]
                ax.plot(p[:, i], p[:, j], color=STRUCTURE_COLOUR, lw=1.0, alpha=0.8)
            for m in worm.muscles:
                p = x[worm.model.rods[m.rod].nodes]
                a = float(act[m.index]) if row == 1 else 0.0
                ax.plot(p[:, i], p[:, j], color=MUSCLE_COLOUR, lw=1.0 + 2.5 * a, alpha=0.35 + 0.65 * a)
            jx = worm.junction_points(x)
            ax.scatter(jx[:, i], jx[:, j], color=JUNCTION_COLOUR, s=6, zorder=3)
            ax.scatter([target[i]], [target[j]], color=TARGET_COLOUR, s=60, zorder=4, label="target")
            term = traj.terminus[f, worm_index] * 1e3
            ax.scatter([term[i]], [term[j]], color="white", edgecolor="black", s=30, zorder=5, label="terminus")
            ax.set_aspect("equal")
            ax.set_xlabel(f"{hx} [mm]")
            ax.set_ylabel(f"{hy} [mm]")
            ax.set_title(f"{title}, {label}" + (f" = {traj.time[f] - traj.time[f0]:.2f} s" if row else ""))
    d = traj.distance[f1, worm_index] * 1e3
    fig.suptitle(
        f"{traj.metadata.get('run', '')}: episode {e}, terminus-target distance {d:.2f} mm "
        f"(muscle line width and shade: activation)"
    )
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def save_reaching_animation(
    traj,
    path: str | Path,
    *,
    worm_index: int = 0,
    episode: int = -1,
    fps: int = 12,
    hold_frames: int = 12,
    dpi: int = 72,
) -> Path:
    """An animated GIF (Pillow) of one worm during one episode: left, the whole worm in 3D with
    the muscles shaded by their activation; right, the terminus path seen from the front (x-z,
    mm from its rest position) closing on the target and its 1 mm success radius. The last frame
    is held for ``hold_frames`` frames. Headless (Agg)."""
    plt = _pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"the animation is written as a GIF: give a path ending in .gif, got {path}")
    worm = traj.worm
    eps = np.unique(traj.episode)
    e = eps[episode]
    frames = np.nonzero(traj.episode == e)[0]
    act = traj.activation[frames[-1], worm_index]
    rest = worm.rest_terminus * 1e3
    target = traj.targets[list(eps).index(e), worm_index] * 1e3 - rest
    path_mm = traj.terminus[frames, worm_index] * 1e3 - rest
    fig = plt.figure(figsize=(8.0, 3.8))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    x0 = traj.positions[frames[0], worm_index].astype(np.float64) * 1e3
    lines = []
    for r in worm.helix_rods:
        p = x0[worm.model.rods[r].nodes]
        lines.append(ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=STRUCTURE_COLOUR, lw=0.9, alpha=0.8)[0])
    for m in worm.muscles:
        a = float(act[m.index])
        p = x0[worm.model.rods[m.rod].nodes]
        lines.append(
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=MUSCLE_COLOUR, lw=0.8 + 2.2 * a, alpha=0.25 + 0.75 * a)[0]
        )
    rods = [worm.model.rods[r].nodes for r in worm.helix_rods] + [worm.model.rods[m.rod].nodes for m in worm.muscles]
    ax3.set_box_aspect((1, 1, 1.3))
    ax3.set_xlabel("x [mm]", labelpad=-8)
    ax3.set_ylabel("y [mm]", labelpad=-8)
    ax3.set_zlabel("z [mm]", labelpad=-8)
    ax3.tick_params(labelsize=6, pad=-2)
    ax3.set_title("lattice worm, muscles shaded by activation", fontsize=8)
    circle = plt.Circle((target[0], target[2]), 1.0, color=TARGET_COLOUR, alpha=0.15)
    ax2.add_patch(circle)
    ax2.scatter([target[0]], [target[2]], color=TARGET_COLOUR, s=40, zorder=3, label="target (1 mm radius)")
    (trail,) = ax2.plot([], [], color="black", lw=1.2, label="terminus")
    head = ax2.scatter([0.0], [0.0], color="white", edgecolor="black", s=25, zorder=4)
    span = np.vstack([path_mm, target[None], np.zeros((1, 3))])
    lo, hi = span.min(axis=0) - 1.5, span.max(axis=0) + 1.5
    ax2.set_xlim(lo[0], hi[0])
    ax2.set_ylim(lo[2], hi[2])
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [mm] from rest")
    ax2.set_ylabel("z [mm] from rest")
    ax2.legend(loc="lower right", fontsize=7)
    title = ax2.set_title("", fontsize=8)
    order = list(range(len(frames))) + [len(frames) - 1] * hold_frames

    def draw(k):
        f = frames[order[k]]
        x = traj.positions[f, worm_index].astype(np.float64) * 1e3
        for line, nodes in zip(lines, rods):
            p = x[nodes]
            line.set_data_3d(p[:, 0], p[:, 1], p[:, 2])
        upto = path_mm[: order[k] + 1]
        trail.set_data(upto[:, 0], upto[:, 2])
        head.set_offsets(upto[-1:, [0, 2]])
        d = traj.distance[f, worm_index] * 1e3
        title.set_text(f"t = {traj.time[f] - traj.time[frames[0]]:.2f} s, terminus to target {d:.2f} mm")
        return lines + [trail, head, title]

    fig.tight_layout()
    anim = FuncAnimation(fig, draw, frames=len(order), blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    return path


def save_fatigue_figure(traj, path: str | Path, *, muscles, worm_index: int = 0, fatigue=None) -> Path:
    """Capacity f of the given muscles over a recording made with fatigue on (``traj.capacity``),
    against the episodes' activation time, the rest between episodes marked by the jumps; where
    ``fatigue`` (a :class:`~warpworm.fatigue.MuscleFatigue`) is given, the closed-form law through
    the same episodes is drawn dashed for comparison."""
    plt = _pyplot()
    path = Path(path)
    if not np.size(traj.capacity):
        raise ValueError("the recording has no capacity: record it from an env with fatigue on")
    cap = traj.capacity[:, worm_index]
    act = traj.activation[:, worm_index]
    fig, ax = plt.subplots(figsize=(8, 4))
    t = np.asarray(traj.time, dtype=np.float64)
    starts = np.nonzero(np.r_[True, np.diff(traj.episode) != 0])[0]
    for k, m in enumerate(muscles):
        a = float(act[min(1, len(act) - 1), m])
        (line,) = ax.plot(t, cap[:, m], lw=1.5, label=f"muscle {m}: A = {a:.2f}")
        if fatigue is not None:
            model, f = [], 1.0
            for i, s in enumerate(starts):
                end = starts[i + 1] if i + 1 < len(starts) else len(t)
                f = fatigue.after_rest(f) if i > 0 else f
                seg = t[s:end] - t[s]
                model.extend(fatigue.capacity_after(f, a, seg))
                f = float(fatigue.capacity_after(f, a, t[end - 1] - t[s]))
            ax.plot(t, model, ls="--", lw=1.0, color=line.get_color())
    for s in starts[1:]:
        ax.axvline(t[s], color="0.85", lw=0.6, zorder=0)
    ax.set_xlabel("activation time over the episodes [s] (grey: an episode starts after the rest interval)")
    ax.set_ylabel("capacity f [-]")
    ax.set_title("muscle fatigue in the simulator (solid) and its closed form (dashed)")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
