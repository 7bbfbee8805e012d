"""Matplotlib figures of the lattice worm (headless: the Agg backend, files only)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

STRUCTURE_COLOUR = "#7b3fa0"  # purple, as in the paper's Fig. 2
MUSCLE_COLOUR = "#d62728"
JUNCTION_COLOUR = "black"
TARGET_COLOUR = "#2ca02c"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_lattice(worm, positions: np.ndarray | None = None, ax=None, *, targets: bool = True, element_dots: bool = True):
    """Draw one worm in 3D: structural rods purple, muscles red, junctions black, targets green
    and numbered (the paper's Fig. 2). ``positions``: node positions ``(nodes, 3)`` [m]
    (default: the rest shape). Axes are in mm."""
    plt = _pyplot()
    if ax is None:
        fig = plt.figure(figsize=(6.5, 7.5))
        ax = fig.add_subplot(projection="3d")
    x = (worm.model.host.x_rest if positions is None else np.asarray(positions)) * 1e3
    muscle_rods = {m.rod for m in worm.muscles}
    for r, rod in enumerate(worm.model.rods):
        pts = x[rod.nodes]
        is_muscle = r in muscle_rods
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
    ax.set_title(f"lattice worm: {len(worm.helix_rods)} helices, {len(worm.junctions)} junctions, "
                 f"{worm.muscle_count} muscles")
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
    fig.suptitle(f"{traj.metadata.get('run', '')}: episode {e}, terminus-target distance {d:.2f} mm "
                 f"(muscle line width and shade: activation)")
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
