"""The co-design's figures and ``results.md`` (from the record that :func:`.run.run_codesign` builds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..host import host_words
from ..plotting import MUSCLE_COLOUR, PRUNED_COLOUR, STRUCTURE_COLOUR, _pyplot, lattice_unwrapping
from .ranking import top_k_membership

RANKED_COLOUR = MUSCLE_COLOUR
OVERALL_COLOUR = "#ff7f0e"
RANDOM_COLOUR = "#555555"
FLOOR_MM = 1e-3
"""Distances below 1 um are drawn at 1 um (the log axis)."""


def ranking_figure(ranking, worm, path: Path) -> Path:
    """Per ranked corner and overall: the unwrapped lattice, each muscle's line width and shade its
    score relative to the best muscle's; unranked corners say why."""
    plt = _pyplot()
    panels = [(c, s) for c, s in sorted(ranking.corners.items())] + [(None, None)]
    n = len(panels)
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.6 * rows), squeeze=False)
    for k in range(n, rows * cols):
        axes[k // cols, k % cols].axis("off")
    x0 = worm.model.host.x_rest
    unwrap, period = lattice_unwrapping(worm)

    for k, (c, s) in enumerate(panels):
        ax = axes[k // cols, k % cols]
        scores = ranking.overall if c is None else s.scores
        ax.set_title(
            "overall"
            + (f" (corners {', '.join(map(str, ranking.overall_corners))})" if ranking.overall_corners else "")
            if c is None
            else f"corner {c}",
            fontsize=9,
        )
        for r in worm.helix_rods:
            u, z = unwrap(x0[worm.model.rods[r].nodes])
            for shift in (-period, 0.0, period):
                ax.plot(u + shift, z, color=STRUCTURE_COLOUR, lw=0.7, alpha=0.5)
        if scores is None:
            why = s.reason if s is not None else "no corner has a successful agent"
            ax.text(0.5 * period, 50, "no ranking:\n" + why, ha="center", va="center", fontsize=7, wrap=True)
            for m in worm.muscles:
                u, z = unwrap(x0[worm.model.rods[m.rod].nodes])
                for shift in (-period, 0.0, period):
                    ax.plot(u + shift, z, color=PRUNED_COLOUR, lw=1.0)
        else:
            top = float(np.max(scores)) or 1.0
            order = list(ranking.order(c))
            for m in worm.muscles:
                u, z = unwrap(x0[worm.model.rods[m.rod].nodes])
                a = float(np.clip(scores[m.index] / top, 0.0, 1.0))
                for shift in (-period, 0.0, period):
                    ax.plot(u + shift, z, color=MUSCLE_COLOUR, lw=0.8 + 3.2 * a, alpha=0.15 + 0.85 * a)
                if order.index(m.index) < 10:
                    ax.text(
                        float(np.mean(u)) % period,
                        float(np.mean(z)) + 2.5,
                        f"{m.index}",
                        fontsize=6,
                        ha="center",
                        weight="bold",
                    )
        ax.set_xlim(0, period)
        ax.set_xlabel("around the worm [mm]")
        ax.set_ylabel("height [mm]")
    fig.suptitle(
        f"muscle scores (mean A lambda of successful episodes, last {ranking.last} per agent); the top 10 numbered",
        fontsize=10,
    )
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def reach_figure(record: dict, path: Path) -> Path:
    """Per corner: best distance vs k (top) and the fraction of designs within 1 mm (bottom),
    the corner's own ranking, the overall ranking and random subsets (median, min-max band), at
    lambda_0 (solid) and the cap (dashed); the full worm at k = its muscle count."""
    plt = _pyplot()
    s = record["settings"]
    corners, ks, summ = s["corners"], s["ks"], record["summary"]
    lams = [f"{x:g}" for x in s["ceilings"]]
    lam0 = s["ceilings"][0]
    d_mm = 1e3 * s["success_radius_m"]
    cols = min(4, len(corners))
    blocks = -(-len(corners) // cols)
    fig, axes = plt.subplots(
        2 * blocks,
        cols,
        figsize=(4.0 * cols, 5.6 * blocks),
        squeeze=False,
        gridspec_kw=dict(height_ratios=[2, 1] * blocks),
    )
    M = record["ranking"]["muscles"]
    for i in range(len(corners), blocks * cols):
        axes[2 * (i // cols), i % cols].axis("off")
        axes[2 * (i // cols) + 1, i % cols].axis("off")
    for i, c in enumerate(corners):
        top, bottom = axes[2 * (i // cols), i % cols], axes[2 * (i // cols) + 1, i % cols]
        for lam, ls in zip(lams, ("-", "--")):
            rows = summ[lam][str(c)]["by_k"]
            label = _ceiling_name(float(lam), lam0)

            def series(key):
                return np.array([np.nan if rows[str(k)][key] is None else 1e3 * rows[str(k)][key] for k in ks])

            def floored(key):  # the log axis shows distances under 1 um at 1 um
                return np.maximum(series(key), FLOOR_MM)

            top.fill_between(
                ks,
                floored("random_min"),
                floored("random_max"),
                color=RANDOM_COLOUR,
                alpha=0.12 if ls == "-" else 0.06,
                lw=0,
            )
            top.plot(ks, floored("random_median"), ls, color=RANDOM_COLOUR, marker=".", label=f"random, {label}")
            top.plot(ks, floored("overall"), ls, color=OVERALL_COLOUR, marker="s", ms=3, label=f"overall, {label}")
            top.plot(
                ks, floored("ranked"), ls, color=RANKED_COLOUR, marker="o", ms=3, label=f"the corner's ranking, {label}"
            )
            top.scatter(
                [M],
                [max(1e3 * summ[lam][str(c)]["full"], FLOOR_MM)],
                color="black",
                marker="*" if ls == "-" else "x",
                zorder=5,
                label=f"all {M}, {label}",
            )
            frac = np.array([rows[str(k)]["random_reaching"] / max(rows[str(k)]["random_subsets"], 1) for k in ks])
            bottom.plot(ks, frac, ls, color=RANDOM_COLOUR, marker=".")
            for key, colour, mk in (("ranked", RANKED_COLOUR, "o"), ("overall", OVERALL_COLOUR, "s")):
                v = series(key)
                ok = np.where(np.isfinite(v), (v < d_mm).astype(float), np.nan)
                bottom.plot(ks, ok, ls, color=colour, marker=mk, ms=3)
        top.axhline(d_mm, color="#2ca02c", lw=0.8)
        top.set_yscale("log")
        top.set_title(f"corner {c}")
        top.set_ylabel("best distance [mm] (>= 1 um shown)")
        bottom.set_ylim(-0.05, 1.05)
        for ax in (top, bottom):
            ax.set_xlim(0, M + 2)
        bottom.set_xlabel("muscles kept, k")
        bottom.set_ylabel("within 1 mm")
    fig.suptitle(
        f"direct search on pruned worms, ranked vs {s['random_subsets']} random subsets per k\n"
        f"(solid: lambda_0, dashed: the cap; green: d = {d_mm:g} mm; bottom: fraction within d)",
        fontsize=9,
    )
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.1 / blocks, 1, 1))
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def ranking_ties(ranking: dict, ks: list[int]) -> list[str]:
    """'corner 3, k = 6: 6 of 9 tied muscles' for every ranked corner (and the overall ranking) whose
    k-th place falls inside a tie of scores, from a ranking's JSON (:meth:`MuscleRanking.to_json`)."""
    lists = [(f"corner {c}", cs["scores"]) for c, cs in ranking["corners"].items() if cs["scores"] is not None]
    if ranking["overall"] is not None and len(lists) > 1:
        lists.append(("overall", ranking["overall"]))
    out = []
    for name, scores in lists:
        for k in ks:
            if k > len(scores):
                continue
            tie = top_k_membership(np.asarray(scores), k)[1]
            if tie is not None:
                out.append(f"{name}, k = {k}: {tie[1]} of {tie[0]} tied muscles")
    return out


def _ceiling_name(lam: float, lam0: float) -> str:
    ratio = lam / lam0
    return "lambda_0" if ratio == 1 else f"{ratio:g} lambda_0"


def _mm(v) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{1e3 * v:.3f}"


def _k(v) -> str:
    return "none of the k" if v is None else str(v)


def results_markdown(record: dict) -> str:
    s, r = record["settings"], record["ranking"]
    lam0 = s["ceilings"][0]
    lams = [f"{x:g}" for x in s["ceilings"]]
    names = {lam: _ceiling_name(float(lam), lam0) for lam in lams}
    lines = [
        "# Co-design: which muscles to fabricate",
        "",
        f"Study `{record['study']}`; {record['date']}; {record['machine']}; device {record['device']}; "
        f"Warp {record['warp']}; {s['dtype']}.",
        "",
    ]
    if record.get("host"):  # codesign.json files written before the host record lack it
        lines += [f"Ran on: {host_words(record['host'])}.", ""]
    if record.get("command"):
        lines += ["```bash", record["command"], "```", ""]
    if record.get("timing"):
        t = record["timing"]
        lines += [
            f"Wall time {t['wall_s']:.0f} s, of which the direct search of the {t['searched_designs']} "
            f"distinct designs {t['search_s']:.0f} s.",
            "",
        ]
    lines += [
        "## The score",
        "",
        f"Per corner, muscle i scores the mean force per unit area A lambda [Pa] that the corner's successful "
        f"agents had it produce in their successful episodes (n < {1e3 * s['success_radius_m']:g} mm, stable) "
        f"among their last {r['last']} episodes; an agent is successful when it has at least one such "
        "episode. The overall score is the mean over the ranked corners of each corner's share of its summed "
        "score. Muscles rank by descending score, ties by index. A design keeps the top k; the direct search "
        f"(`warpworm.reach`, {s['iterations']} iterations, T = {s['episode_duration']:g} s) measures the best "
        f"distance to each corner at lambda_0 = {lam0:g} Pa and at the cap {s['ceilings'][1]:g} Pa (all muscles); "
        + (
            f"the baseline is {s['random_subsets']} random k-subsets per k (seed {s['seed']}). "
            if s["random_subsets"]
            else "no random baseline was searched (`--random-subsets 0`). "
        )
        + "The search's distance is an upper bound on a design's best reach.",
        "",
        "## Rankings",
        "",
        "| corner | agents | successful agents | episodes scored | top 12 (best first) |",
        "|---:|---:|---:|---:|---|",
    ]
    for c, cs in r["corners"].items():
        top = ", ".join(str(i) for i in cs["order"][:12]) if cs["order"] else f"no ranking: {cs['reason']}"
        lines.append(f"| {c} | {cs['agents']} | {len(cs['successful_agents'])} | {cs['episodes']} | {top} |")
    if r["overall"] is not None:
        lines.append(
            f"| overall (corners {', '.join(map(str, r['overall_corners']))}) | | | | "
            f"{', '.join(str(i) for i in r['overall_order'][:12])} |"
        )
    else:
        lines.append("| overall | | | | no corner has a successful agent: no ranking |")
    ties = ranking_ties(r, s["ks"])
    if ties:
        lines += [
            "",
            "Where a top k ends inside a group of muscles with equal scores, the design keeps the "
            "lowest indices of the group; another choice among them scores the same: " + "; ".join(ties) + ".",
        ]
    lines += [
        "",
        "## Smallest k that still reaches within 1 mm",
        "",
        f"Among k = {', '.join(map(str, s['ks']))}. Random: the smallest k at which at least half the "
        "random subsets reach (and at which any does).",
        "",
        "| corner | ceiling | all muscles [mm] | corner's ranking | overall ranking | random, half | random, any |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    summ = record["summary"]
    for c in s["corners"]:
        for lam in lams:
            e = summ[lam][str(c)]
            sk = e["smallest_k"]
            ranked = _k(sk["ranked"]) if r["corners"][str(c)]["order"] else "no ranking"
            overall = _k(sk["overall"]) if r["overall"] is not None else "no ranking"
            half, any_ = (
                (_k(sk["random_median"]), _k(sk["random_any"]))
                if s["random_subsets"]
                else ("not searched", "not searched")
            )
            lines.append(f"| {c} | {names[lam]} | {_mm(e['full'])} | {ranked} | {overall} | {half} | {any_} |")
    lines += [
        "",
        "## Best distance [mm] per k",
        "",
        "| corner | ceiling | k | corner's ranking | overall ranking | random median (min-max) | random within 1 mm |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for c in s["corners"]:
        for lam in lams:
            for k in s["ks"]:
                e = summ[lam][str(c)]["by_k"][str(k)]
                rnd = (
                    f"{_mm(e['random_median'])} ({_mm(e['random_min'])}-{_mm(e['random_max'])})"
                    if e["random_median"] is not None
                    else "-"
                )
                lines.append(
                    f"| {c} | {names[lam]} | {k} | {_mm(e['ranked'])} | {_mm(e['overall'])} | {rnd} | "
                    f"{e['random_reaching']} of {e['random_subsets']} |"
                )
    if record.get("training"):
        lines += [
            "",
            "## PPO on the pruned worms",
            "",
            f"The full worm and each overall top-k design, trained as studies of their own "
            f"(`train/<design>/`; `warpworm figures` draws each): {s['train_episodes']} episodes per agent, "
            f"{s['train_seeds']} seed(s) per corner and mode, the {s.get('train_learner', 'sb3')} learner. "
            "Max reward: each agent's largest rolling-50 mean "
            "(mean +- sd over seeds); success: agents with an episode within 1 mm among their last episodes "
            "(the last min(500, episodes)), and their mean success rate there.",
            "",
            "| design | k | corner | mode | max reward | agents succeeding | success rate, last episodes |",
            "|---|---:|---:|---|---:|---:|---:|",
        ]
        for name, t in record["training"].items():
            for cell in t["cells"].values():
                lines.append(
                    f"| {name} | {t['k']} | {cell['corner']} | "
                    f"{'adaptive' if cell['adaptive'] else 'non-adaptive'} | "
                    f"{cell['max_reward_mean']:.3f} +- {cell['max_reward_sd']:.3f} | "
                    f"{cell['agents_succeeding']} of {len(cell['agents'])} | "
                    f"{100 * cell['success_rate_mean']:.0f}% |"
                )
    lines += [
        "",
        "## Files",
        "",
        "- `designs/<name>.toml`: each ranked design as a worm config (`LatticeWormConfig.from_toml`), with its "
        "`[fabrication]` parts list; `designs/<name>.png`: the lattice with the left-out muscles grey;",
        "- `ranking.png`: the scores on the unwrapped lattice; `reach_vs_k.png`: distance and success vs k;",
        "- `codesign.json`: every number, the random subsets' muscles and the activations found included.",
        "",
    ]
    return "\n".join(lines)


__all__ = ["ranking_figure", "reach_figure", "results_markdown"]
