"""``warpworm figures RUN_DIR``: every figure of the paper's study, PNG + PDF, and
``results.md``.

- ``training_curves``: per corner, the rolling-50 mean reward (unstable episodes excluded) of each
  agent, then mean +- 1 sd over seeds, adaptive vs non-adaptive;
- ``max_reward``: per corner, each agent's largest rolling-50 mean reward, mean +- sd over seeds;
- ``adaptation_history``: 42 panels, lambda (line) and the force produced A lambda (dots) per
  episode for one agent (``--agent``; default the first adaptive agent of the highest corner);
- ``activation_heatmap``: the unwrapped lattice (angle around the axis x height), structural rods
  purple, each muscle red by its mean activation over the last 100 episodes of the adaptive
  agents of a corner: which muscles a task needs (the co-design map);
- ``results.md``: per corner, max reward adaptive vs non-adaptive (mean +- sd), episodes to the
  first success (n < d; mean +- sd over the agents that succeeded, and how many of the cell's
  agents did), fraction of unstable episodes; per agent its max reward, first success,
  success rate over its last 500 episodes and final ceilings; a study stopped before its last episode is
  labelled partial; where the time went (``hub/progress.jsonl``: measured rate, and the full run
  extrapolated from it, labelled as such) and the machine it ran on (``summary.json``'s ``host``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..host import host_words
from ..plotting import MUSCLE_COLOUR, STRUCTURE_COLOUR, _pyplot
from ..rundir.files import atomic_output, write_text_atomic
from .runner import counted, read_results, study_timing

WINDOW = 50


def load(run_dir: str | Path) -> dict:
    """The study's episodes as NumPy arrays ``[row, episode, ...]`` plus its agent table: row r holds
    the agent ``agents[r]`` (whose number ``agents[r]["agent"]`` need not be r: a study of a subset
    of the grid, such as a shard or a branch of some agents, keeps the grid's numbers)."""
    run_dir = Path(run_dir)
    info = json.loads((run_dir / "study.json").read_text())
    t = read_results(run_dir)
    agents = info["agents"]
    N = len(agents)
    E = int(np.max(t.column("episode").to_numpy())) + 1
    out = {"agents": agents, "config": info["config"], "backend": info.get("backend", "local")}
    row_of = agent_rows(agents)
    numbers = t.column("agent").to_numpy()
    lookup = np.full(max(int(numbers.max()), *row_of) + 1, -1, dtype=np.int64)  # agent number -> row
    lookup[list(row_of)] = list(row_of.values())
    agent = lookup[numbers]
    if (agent < 0).any():
        strangers = np.unique(numbers[agent < 0]).tolist()
        raise ValueError(f"{run_dir}: the results hold agents {strangers[:5]} that study.json does not list")
    episode = t.column("episode").to_numpy()
    for k in ("reward", "distance_m", "success_tier", "unstable"):
        arr = np.full((N, E), np.nan)
        arr[agent, episode] = t.column(k).to_numpy(zero_copy_only=False).astype(float)
        out[k] = arr
    for k in ("A", "lambda", "force", "strain", "capacity"):
        if k not in t.column_names:  # capacity: only a study with fatigue on has it
            continue
        col = t.column(k).combine_chunks()
        flat = col.values.to_numpy().reshape(len(col), -1)
        arr = np.full((N, E, flat.shape[1]), np.nan)
        arr[agent, episode] = flat
        out[k] = arr
    return out


def agent_rows(agents: list[dict]) -> dict[int, int]:
    """Each agent's number -> its row in :func:`load`'s arrays."""
    return {int(a["agent"]): r for r, a in enumerate(agents)}


def rolling_mean(reward: np.ndarray, unstable: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Trailing mean over the last ``window`` episodes of each row, unstable episodes left out."""
    valid = (unstable == 0) & np.isfinite(reward)
    r = np.where(valid, reward, 0.0)
    cs = np.cumsum(np.pad(r, ((0, 0), (1, 0))), axis=1)
    cn = np.cumsum(np.pad(valid.astype(float), ((0, 0), (1, 0))), axis=1)
    E = reward.shape[1]
    hi = np.arange(1, E + 1)
    lo = np.maximum(0, hi - window)
    s, n = cs[:, hi] - cs[:, lo], cn[:, hi] - cn[:, lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / n, np.nan)


def _groups(data):
    agents = data["agents"]
    corners = sorted({a["corner"] for a in agents})
    modes = sorted({a["adaptive"] for a in agents}, reverse=True)
    return corners, modes, lambda c, m: [r for r, a in enumerate(agents) if a["corner"] == c and a["adaptive"] == m]


def _corner_grid(plt, n: int, panel_w: float, panel_h: float, **subplots_kw):
    """A grid of at most 4 columns with one panel per corner (spare panels switched off):
    returns (fig, axes, cols), the panel of corner k being ``axes[k // cols, k % cols]``."""
    cols = min(4, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(panel_w * cols, panel_h * rows), squeeze=False, **subplots_kw)
    for k in range(n, rows * cols):
        axes[k // cols, k % cols].axis("off")
    return fig, axes, cols


def _save(fig, out: Path, name: str) -> list[Path]:
    """Lay out, write ``name``.png and .pdf into ``out`` and close the figure; returns the paths."""
    fig.tight_layout()
    paths = []
    for ext in ("png", "pdf"):
        p = out / f"{name}.{ext}"
        with atomic_output(p) as tmp:  # a study's figures are redrawn beside a running study
            fig.savefig(tmp, dpi=130, format=ext)
        paths.append(p)
    _pyplot().close(fig)
    return paths


def training_curves(data, out: Path) -> list[Path]:
    plt = _pyplot()
    corners, modes, pick = _groups(data)
    roll = rolling_mean(data["reward"], data["unstable"])
    fig, axes, cols = _corner_grid(plt, len(corners), 4, 3.2, sharey=True)
    x = np.arange(roll.shape[1]) + 1
    for k, c in enumerate(corners):
        ax = axes[k // cols, k % cols]
        for m in modes:
            ids = pick(c, m)
            mu, sd = np.nanmean(roll[ids], axis=0), np.nanstd(roll[ids], axis=0)
            colour = "#d62728" if m else "#1f77b4"
            ax.plot(x, mu, color=colour, lw=1.2, label="adaptive" if m else "non-adaptive")
            ax.fill_between(x, mu - sd, mu + sd, color=colour, alpha=0.2, lw=0)
        ax.set_title(f"corner {c}")
        ax.set_xlabel("episode")
        if k % cols == 0:
            ax.set_ylabel(f"reward (rolling {WINDOW})")
    axes[-1, -1 if len(corners) % cols == 0 else len(corners) % cols - 1].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"training curves: mean +- 1 sd over {data['config']['seeds']} seeds (unstable episodes excluded)")
    return _save(fig, out, "training_curves")


def max_rewards(data) -> dict:
    """Per (corner, adaptive): each agent's largest rolling mean reward."""
    corners, modes, pick = _groups(data)
    roll = rolling_mean(data["reward"], data["unstable"])
    return {(c, m): np.nanmax(roll[pick(c, m)], axis=1) for c in corners for m in modes}


def max_reward_figure(data, out: Path) -> list[Path]:
    plt = _pyplot()
    corners, modes, _ = _groups(data)
    best = max_rewards(data)
    fig, ax = plt.subplots(figsize=(1.2 * len(corners) + 2, 3.5))
    width = 0.8 / len(modes)
    for j, m in enumerate(modes):
        mu = [np.mean(best[(c, m)]) for c in corners]
        sd = [np.std(best[(c, m)]) for c in corners]
        ax.bar(
            np.arange(len(corners)) + (j - (len(modes) - 1) / 2) * width,
            mu,
            width,
            yerr=sd,
            capsize=3,
            color="#d62728" if m else "#1f77b4",
            label="adaptive" if m else "non-adaptive",
        )
    ax.set_xticks(np.arange(len(corners)), [f"corner {c}" for c in corners])
    ax.set_ylabel(f"max rolling-{WINDOW} reward")
    ax.legend(fontsize=8)
    ax.set_title("maximum reward per corner (mean +- sd over seeds)")
    return _save(fig, out, "max_reward")


def default_agent(data) -> int:
    adaptive = [a for a in data["agents"] if a["adaptive"]] or data["agents"]
    return max(adaptive, key=lambda a: (a["corner"], -a["seed"]))["agent"]


def adaptation_history(data, out: Path, agent: int | None = None) -> list[Path]:
    """The ceilings and forces of agent number ``agent`` (default :func:`default_agent`)."""
    plt = _pyplot()
    agent = default_agent(data) if agent is None else int(agent)
    row_of = agent_rows(data["agents"])
    if agent not in row_of:
        raise ValueError(f"agent {agent} is not in the study (its agents: {', '.join(map(str, row_of))})")
    lam, force = data["lambda"][row_of[agent]], data["force"][row_of[agent]]
    M = lam.shape[1]
    cols = 6
    rows = -(-M // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 1.6 * rows), sharex=True, sharey=True, squeeze=False)
    x = np.arange(lam.shape[0]) + 1
    capacity = data["capacity"][row_of[agent]] if "capacity" in data else None
    for i in range(M):
        ax = axes[i // cols, i % cols]
        ax.plot(x, lam[:, i], color="#1f77b4", lw=1.0)
        ax.scatter(x, force[:, i], color="#d62728", s=0.5)
        if capacity is not None:  # f on its own axis, 0..1
            twin = ax.twinx()
            twin.plot(x, capacity[:, i], color="#2ca02c", lw=0.8)
            twin.set_ylim(0.0, 1.05)
            twin.tick_params(labelsize=5)
        ax.set_title(f"muscle {i}", fontsize=7)
        ax.tick_params(labelsize=6)
    a = data["agents"][row_of[agent]]
    if capacity is None:
        what = "ceiling lambda (blue) and force A lambda (red) [Pa] per episode"
    else:
        what = "lambda (blue), force A f lambda (red) [Pa], capacity f (green, right axis) per episode"
    fig.suptitle(
        f"adaptation: {what} -- agent {agent} "
        f"(corner {a['corner']}, {'adaptive' if a['adaptive'] else 'non-adaptive'}, seed {a['seed']})",
        fontsize=10 if capacity is not None else None,
    )
    return _save(fig, out, "adaptation_history")


def activation_heatmap(data, out: Path, worm=None, device: str = "cpu") -> list[Path]:
    """Unwrapped lattice per corner: muscles shaded by mean activation (last 100 episodes, adaptive agents).

    ``device`` is the Warp device that builds the worm whose rest geometry is drawn (any device
    gives the same geometry)."""
    from ..worm import build_lattice_worm

    plt = _pyplot()
    worm = worm or build_lattice_worm(device=device)
    corners, modes, pick = _groups(data)
    A = data["A"]
    tail = slice(max(0, A.shape[1] - 100), A.shape[1])
    fig, axes, cols = _corner_grid(plt, len(corners), 4.2, 3.6)
    x0 = worm.model.host.x_rest
    R = 0.5 * worm.config.diameter

    def unwrap(p):
        theta = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
        return theta * R * 1e3, p[:, 2] * 1e3

    for k, c in enumerate(corners):
        ax = axes[k // cols, k % cols]
        ids = pick(c, True) or pick(c, modes[0])
        act = np.nanmean(A[ids][:, tail], axis=(0, 1))
        for r in worm.helix_rods:
            u, z = unwrap(x0[worm.model.rods[r].nodes])
            for shift in (-2 * np.pi * R * 1e3, 0.0, 2 * np.pi * R * 1e3):
                ax.plot(u + shift, z, color=STRUCTURE_COLOUR, lw=0.8, alpha=0.6)
        for m in worm.muscles:
            u, z = unwrap(x0[worm.model.rods[m.rod].nodes])
            a = float(np.clip(act[m.index], 0, 1))
            for shift in (-2 * np.pi * R * 1e3, 0.0, 2 * np.pi * R * 1e3):
                ax.plot(u + shift, z, color=MUSCLE_COLOUR, lw=1 + 3 * a, alpha=0.1 + 0.9 * a)
        ax.set_xlim(0, 2 * np.pi * R * 1e3)
        ax.set_title(f"corner {c}")
        ax.set_xlabel("around the worm [mm]")
        ax.set_ylabel("height [mm]")
    fig.suptitle("unwrapped lattice: mean muscle activation, last 100 episodes, adaptive agents")
    return _save(fig, out, "activation_heatmap")


def results_table(data) -> str:
    corners, modes, pick = _groups(data)
    best = max_rewards(data)
    lines = [
        "# Study results",
        "",
        f"{len(data['agents'])} agents, {_episode_count(data)} episodes each; rolling window {WINDOW}.",
        "",
        *_partial_note(data),
        "| corner | max reward, adaptive | max reward, non-adaptive | first success, adaptive (episode; agents) | "
        "first success, non-adaptive (episode; agents) | unstable, adaptive | unstable, non-adaptive |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def first_success(ids):
        """Mean +- sd of the first-success episode over the agents that ever succeeded, and how
        many of the cell's agents those are (a mean over 1 of 5 must not read like 5 of 5)."""
        firsts = []
        for i in ids:
            hit = np.nonzero(data["success_tier"][i] == 2)[0]
            firsts.append(hit[0] + 1 if len(hit) else np.nan)
        f = np.array(firsts, float)
        k = int(np.isfinite(f).sum())
        if not k:
            return f"never (0 of {len(f)})"
        return f"{np.nanmean(f):.0f} +- {np.nanstd(f):.0f} ({k} of {len(f)})"

    for c in corners:
        cells = []
        for m in (True, False):
            cells.append(f"{np.mean(best[(c, m)]):.3f} +- {np.std(best[(c, m)]):.3f}" if (c, m) in best else "-")
        for m in (True, False):
            cells.append(first_success(pick(c, m)) if pick(c, m) else "-")
        for m in (True, False):
            ids = pick(c, m)
            cells.append(f"{100 * np.nanmean(data['unstable'][ids]):.2f}%" if ids else "-")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def agent_table(data, last: int = 500) -> str:
    """results.md's per-agent table: max rolling reward, first success, the fraction of successful
    episodes among the agent's ``last`` episodes, and its ceilings at its last episode (mean over
    the muscles in lambda_0, and how many are at the cap) -- lambda_0 and the cap from the worm
    config (``assets/lattice_worm.toml``)."""
    from ..worm import LatticeWormConfig

    cfg = LatticeWormConfig.from_toml()
    roll = rolling_mean(data["reward"], data["unstable"])
    lines = [
        "",
        f"## Per agent (success: n < d; last {last} episodes of each agent)",
        "",
        "| agent | corner | mode | seed | max reward | first success (episode) | success, last episodes | "
        "lambda / lambda_0 at the end (mean) | muscles at the cap |",
        "|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for i, a in enumerate(data["agents"]):
        n = int(np.isfinite(data["reward"][i]).sum())
        tier = data["success_tier"][i, :n]
        hit = np.nonzero(tier == 2)[0]
        lam = data["lambda"][i, n - 1] / cfg.force_ceiling
        lines.append(
            f"| {a['agent']} | {a['corner']} | {'adaptive' if a['adaptive'] else 'non-adaptive'} | {a['seed']} | "
            f"{np.nanmax(roll[i]):.3f} | {hit[0] + 1 if len(hit) else 'never'} | "
            f"{100 * np.mean(tier[-last:] == 2):.0f}% | {lam.mean():.2f} | "
            f"{int(np.sum(lam >= cfg.force_ceiling_cap - 1e-6))} |"
        )
    return "\n".join(lines) + "\n"


def episodes_per_agent(data) -> np.ndarray:
    """Episodes with results, per agent (Ray shards advance on their own, so they may differ)."""
    return np.isfinite(data["reward"]).sum(axis=1)


def _episode_count(data, sep: str = "") -> str:
    """Episodes per agent as "N", or "MIN to MAX" where agents differ (``sep=","``: thousands)."""
    counts = episodes_per_agent(data)
    lo, hi = (format(int(c), sep) for c in (counts.min(), counts.max()))
    return lo if lo == hi else f"{lo} to {hi}"


def _partial_note(data) -> list[str]:
    target = int(data["config"].get("episodes", 0))
    counts = episodes_per_agent(data)
    if counts.min() >= target:
        return []
    ray = " --backend ray" if data["backend"] == "ray" else ""
    return [
        f"**Partial study**: {_episode_count(data, ',')} of {target:,} episodes per agent "
        f"({100 * counts.min() / target:.1f}% "
        f"complete); `warpworm study --resume{ray} --out RUN_DIR` continues it from its last complete checkpoint.",
        "",
    ]


def timing_section(run_dir: str | Path) -> str:
    """results.md's "Time" section from ``hub/progress.jsonl`` -- one per Ray shard of a sharded
    study -- ('' if the study logged none)."""
    run_dir = Path(run_dir)
    shards = sorted(run_dir.glob("shards/*/"))
    if shards:
        return "".join(_timing_lines(d, f"Time, shard {d.name}") for d in shards)
    return _timing_lines(run_dir, "Time")


def _timing_lines(run_dir: Path, heading: str) -> str:
    t = study_timing(run_dir)
    if t is None:
        return ""
    lines = [
        "",
        f"## {heading}",
        "",
        "| segment (first episode) | episodes run | set-up [s] | wall to its last part [s] | first part [s] |",
        "|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {s['start']} | {s['episodes']} | {s['setup_s']:.1f} | {s['wall_s']:.1f} | {s['first_part_s']:.1f} |"
        for s in t["segments"]
    ]
    lines.append("")
    if "s_per_tick" in t:
        kind = "First part only, start-up included (an upper bound)" if t["rate_includes_startup"] else "Steady state"
        lines.append(
            f"{kind}: {t['s_per_tick']:.4f} s per lockstep tick ({counted(t['agents'])}, one episode each; "
            f"simulation {t['simulate_s_per_tick']:.4f} s, learners {t['agents_s_per_tick']:.4f} s); "
            f"set-up {t['setup_s']:.0f} s, start-up {t['startup_s']:.0f} s."
        )
    if "measured_wall_s" in t:
        lines.append(
            f"Measured wall time of the whole study: {t['measured_wall_s']:.0f} s over "
            f"{len(t['segments'])} segment(s), each from its set-up to its last written part (a stopped "
            "segment's time after its last part is not in it)."
        )
    elif "full_run_estimate_s" in t:
        left = (t["episodes"] - t["episodes_done"]) * t["s_per_tick"]
        lines.append(
            f"Extrapolated (not measured) time for all {t['episodes']:,} episodes at this rate: "
            f"{t['full_run_estimate_s']:.0f} s ({t['full_run_estimate_s'] / 60:.1f} min); "
            f"{t['episodes_done']:,} are done, the other {t['episodes'] - t['episodes_done']:,} would take "
            f"{left / 60:.1f} min more."
        )
    return "\n".join(lines) + "\n"


def host_section(run_dir: str | Path) -> str:
    """results.md's "Machine" section from ``summary.json``'s ``host`` record -- one line per
    distinct machine of a sharded study's shards -- ('' for a study without one: not finished, or
    written before the record existed)."""
    summary = Path(run_dir) / "summary.json"
    if not summary.exists():
        return ""
    s = json.loads(summary.read_text())
    hosts = [s.get("host")] + [shard.get("host") for shard in s.get("summaries", [])]
    lines = list(dict.fromkeys(host_words(h) for h in hosts if h))
    if not lines:
        return ""
    return "\n## Machine\n\n" + "".join(f"- {line}.\n" if len(lines) > 1 else f"{line}.\n" for line in lines)


def make_all(run_dir: str | Path, *, agent: int | None = None, device: str = "cpu") -> list[Path]:
    """Write every figure (PNG + PDF) and results.md into ``RUN_DIR/figures``; returns the paths.

    ``device``: the Warp device that builds the heatmap's worm geometry."""
    run_dir = Path(run_dir)
    data = load(run_dir)
    out = run_dir / "figures"
    out.mkdir(exist_ok=True)
    paths = []
    paths += training_curves(data, out)
    paths += max_reward_figure(data, out)
    paths += adaptation_history(data, out, agent)
    worm = None
    if (run_dir / "worm.toml").exists():  # a study of another worm (e.g. a pruned design): draw that one
        from ..worm import LatticeWormConfig, build_lattice_worm

        worm = build_lattice_worm(LatticeWormConfig.from_toml(run_dir / "worm.toml"), device=device)
    paths += activation_heatmap(data, out, worm=worm, device=device)
    md = out / "results.md"
    write_text_atomic(md, results_table(data) + agent_table(data) + timing_section(run_dir) + host_section(run_dir))
    return paths + [md]
