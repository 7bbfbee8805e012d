"""Compare studies that differ in their muscle options (adaptation, atrophy, fatigue), corner by corner.

    warpworm compare runs/adapt runs/atrophy runs/fatigue --out docs/muscle-options --figure

A run may also be the ``comparison.json`` of an earlier comparison: its rows are taken as they are
(a study summarised where its per-episode results are, compared where the others are).

For each study and corner (adaptive agents): the best rolling mean reward (100 episodes) and the
agents that reached the target (an episode within d = 1 mm) with their mean first-success episode;
at each agent's last episode the ceilings (mean lambda / lambda_0, the muscles below lambda_0 and at
the cap) and, where the study ran with fatigue, the mean capacity f; and the mean activation of the
muscles over the last 500 episodes (the muscles kept in use: mean A >= 0.1). Writes
``comparison.md`` and ``comparison.json`` to ``--out`` and, with ``--figure``, ``comparison.png``:
per study, each muscle's final ceiling against its mean activation over the last 500 episodes, and
``reach.png``: per corner and condition, the share of agents that reached the target and that still
hold it at the end, and every agent's first-success episode.

Paired agents: the same corner and seed start from the same policy in every condition, so the
comparison pairs them across conditions (studies of one condition pooled, e.g. one study per seed) and
counts, for each two conditions, the pairs where only one of the two reached the target, with the
two-sided exact sign test over those pairs; where the rows carry late success rates, the same for
holding the target at the end (see "Holding at the end"), and, pair by pair, the muscles kept in
use (mean A >= ``USED``): the median difference and the sign test over the pairs that differ. They
go under "Paired agents" in ``comparison.md`` and in ``paired.json``. Rows from a
``comparison.json`` written before agents carried their seeds take no part in the pairing (the
table says which).

Pooled: where one condition has several studies (one study per seed, say), ``comparison.md`` also
gets a "Pooled by condition" table, each condition's agents of a corner together (means over the
agents, first successes over those that reached), written to ``pooled.json``; the figure then
draws one panel per condition.

Use and ceiling: per condition, every agent's muscles counted by use over the last 500 episodes
(unused, in part, in full use) and by final ceiling (below 0.6, 0.6-1, 1-1.5, 1.5-2 lambda_0), with
the muscles in full use that end below lambda_0 per agent; in ``comparison.md`` and
``use_by_ceiling.json``.

Holding at the end: per condition and corner (a study given twice once), the agents that reached
the target and, of those, the ones that still hold it at the end (success in at least ``HOLD`` of
their last 500 episodes) and the ones that lost it, with every agent's success rate over those
episodes, the median distance of those late successes [mm] and the share of those episodes'
activations at exactly 0 or 1 (a bang-bang policy); in ``comparison.md`` and ``holding.json``. An
agent can learn a corner and lose it late in training; "reached" alone does not tell. Rows from a
``comparison.json`` written before agents carried their late success rates take no part (the
section names them); rows written before the late distances and bang-bang shares show "n/a" there.
"""

from __future__ import annotations

import argparse
import json
import math
from itertools import combinations
from pathlib import Path

import numpy as np

from ..plotting import _pyplot, save_figure
from ..study.figures import load, rolling_mean
from ..worm import LatticeWormConfig
from .common import write_report

USED = 0.1  # mean activation from which a muscle counts as kept in use
FULL = 0.9  # mean activation from which a muscle counts as in full use
HOLD = 0.5  # success rate over an agent's last 500 episodes from which it holds its corner at the end
NOT_RECORDED = "n/a"
"""An agent's late success distance or bang-bang share that its (older) row does not carry."""
LATE = ("success_distance_last_mm", "saturated_last")
"""Per-agent late measures that rows written before them lack (:data:`NOT_RECORDED` stands in)."""
CEILING_BINS = (0.6, 1.0, 1.5)
"""Edges (x lambda_0) of the ceiling ranges of :func:`use_by_ceiling`: [floor, 0.6), [0.6, 1),
[1, 1.5), [1.5, cap]; with atrophy's floor 0.5 lambda_0, the first is "near the floor"."""


def condition(config: dict) -> str:
    parts = ["adaptation"]
    parts += ["atrophy"] * bool(config.get("atrophy")) + ["fatigue"] * bool(config.get("fatigue"))
    unit = config.get("reward_distance_unit", 1.0)
    parts += [f"reward -(n/{unit:g} m)^2"] * (unit != 1.0)  # beyond the paper's -n^2 in metres
    return " + ".join(parts)


def summarise(run: Path, last: int = 500) -> dict:
    """The study ``run``'s row of the comparison: per corner, its adaptive agents summarised at the
    end (:func:`_corner_summary`) over their last ``last`` episodes."""
    data = load(run)
    worm = LatticeWormConfig.from_toml()
    roll = rolling_mean(data["reward"], data["unstable"])
    out = dict(run=str(run), condition=condition(data["config"]), episodes=int(data["reward"].shape[1]), corners={})
    for c in sorted({a["corner"] for a in data["agents"] if a["adaptive"]}):
        ids = [r for r, a in enumerate(data["agents"]) if a["corner"] == c and a["adaptive"]]  # rows of load()
        ends = [_agent_end(data, i, worm.force_ceiling, last) for i in ids]
        out["corners"][c] = _corner_summary(
            ends,
            [np.nanmax(roll[i]) for i in ids],
            [int(data["agents"][i]["seed"]) for i in ids],
            worm.force_ceiling_cap,
        )
    return out


def _agent_end(data: dict, i: int, lam0: float, last: int) -> dict:
    """Row ``i`` of :func:`~warpworm.study.figures.load`'s arrays at its end: its first success
    (episode, NaN: never), its ceilings at its last episode / ``lam0`` [Pa], and over its last ``last``
    episodes each muscle's mean activation, the success rate, the median distance of the successes
    [mm] (None: none) and the share of activations at exactly 0 or 1; its capacities at its last
    episode where the study has them (else None)."""
    n = int(np.isfinite(data["reward"][i]).sum())
    hit = np.nonzero(data["success_tier"][i, :n] == 2)[0]
    window = slice(max(0, n - last), n)  # the agent's last `last` episodes
    a = data["A"][i, window]
    won = data["success_tier"][i, window] == 2
    return dict(
        first=hit[0] + 1 if len(hit) else np.nan,
        lam_end=data["lambda"][i, n - 1] / lam0,
        used=np.nanmean(a, axis=0),
        late=float(np.mean(won)),
        near=float(1e3 * np.median(data["distance_m"][i, window][won])) if won.any() else None,
        bang=float(np.mean((a == 0.0) | (a == 1.0))),
        capacity=data["capacity"][i, n - 1] if "capacity" in data else None,
    )


def _corner_summary(ends: list[dict], best: list[float], seeds: list[int], cap: float) -> dict:
    """A corner's column values from its agents' :func:`_agent_end` records, their best rolling
    rewards and seeds; ``cap``: the ceilings' cap in lambda_0."""
    lam_end, used = np.array([e["lam_end"] for e in ends]), np.array([e["used"] for e in ends])
    f = np.array([e["first"] for e in ends], float)
    cap_end = [e["capacity"] for e in ends if e["capacity"] is not None]
    return dict(
        agents=len(ends),
        best_reward=float(np.mean(best)),
        reached=int(np.isfinite(f).sum()),
        first_success=float(np.nanmean(f)) if np.isfinite(f).any() else None,
        lambda_mean=float(lam_end.mean()),
        below_lambda0=float(np.mean(np.sum(lam_end < 1.0 - 1e-9, axis=1))),
        at_cap=float(np.mean(np.sum(lam_end >= cap - 1e-6, axis=1))),
        kept_in_use=float(np.mean(np.sum(used >= USED, axis=1))),
        capacity_mean=float(np.mean(cap_end)) if cap_end else None,
        final_lambda=lam_end.tolist(),
        mean_activation=used.tolist(),
        seeds=seeds,
        first_successes=[None if np.isnan(x) else int(x) for x in f],
        success_last=[e["late"] for e in ends],
        success_distance_last_mm=[e["near"] for e in ends],
        saturated_last=[e["bang"] for e in ends],
    )


def sign_test(a_only: int, b_only: int) -> float:
    """Two-sided exact sign test: the chance, with a fair coin for each of the ``a_only + b_only``
    discordant pairs, of a split at least as uneven as the one seen (1.0 when there are none)."""
    if a_only < 0 or b_only < 0:
        raise ValueError(f"pair counts must be >= 0, got {a_only} and {b_only}")
    n, k = a_only + b_only, min(a_only, b_only)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n) if n else 1.0


def _pair_counts(by_condition: dict[str, dict[tuple[int, int], bool]]) -> list[dict]:
    """Per two conditions, over the (corner, seed) keys both have: the pairs, how many are True in
    each, the pairs True in only one, and :func:`sign_test` over those."""
    pairs = []
    for a, b in combinations(by_condition, 2):
        keys = sorted(by_condition[a].keys() & by_condition[b].keys())
        if not keys:
            continue
        ya, yb = by_condition[a], by_condition[b]
        a_only = sum(ya[k] and not yb[k] for k in keys)
        b_only = sum(yb[k] and not ya[k] for k in keys)
        pairs.append(
            dict(
                a=a,
                b=b,
                pairs=len(keys),
                reached_a=sum(ya[k] for k in keys),
                reached_b=sum(yb[k] for k in keys),
                a_only=a_only,
                b_only=b_only,
                p=sign_test(a_only, b_only),
                corners=sorted({c for c, _ in keys}),
                seeds=sorted({s for _, s in keys}),
            )
        )
    return pairs


def paired(rows: list[dict]) -> dict:
    """Agents paired by (corner, seed) across conditions; studies of one condition are pooled, and a
    study given twice (the same ``run``) counts once. Returns ``{"pairs": [...], "held_pairs": [...],
    "kept_pairs": [...], "unpaired_runs": [...]}``: per two conditions the pairs found, how many reached in each,
    the pairs
    where only one did, and :func:`sign_test` over those; ``held_pairs`` the same for holding the
    target at the end (reached, and success in at least :data:`HOLD` of the last 500 episodes; its
    ``reached_a``/``reached_b`` count the agents that hold), over the agents whose rows carry late
    success rates; ``kept_pairs`` per two conditions the median of b's muscles kept in use (mean A
    >= :data:`USED`) minus a's, the pairs where b keeps more or fewer and :func:`sign_test` over
    those, over the agents whose rows carry mean activations."""
    reached: dict[str, dict[tuple[int, int], bool]] = {}
    held: dict[str, dict[tuple[int, int], bool]] = {}
    kept: dict[str, dict[tuple[int, int], int]] = {}
    seen, unpaired = set(), []
    for r in rows:
        if r["run"] in seen:
            continue
        seen.add(r["run"])
        if any("seeds" not in s for s in r["corners"].values()):
            unpaired.append(r["run"])
            continue
        agents = reached.setdefault(r["condition"], {})
        holds = held.setdefault(r["condition"], {})
        uses = kept.setdefault(r["condition"], {})
        for c, s in r["corners"].items():
            late = s.get("success_last", [None] * len(s["seeds"]))
            for i, (seed, first, rate) in enumerate(zip(s["seeds"], s["first_successes"], late)):
                key = (int(c), seed)
                if key in agents:
                    raise ValueError(
                        f"corner {c}, seed {seed} appears twice under {r['condition']!r} "
                        f"(again in {r['run']}): give each agent's study once"
                    )
                agents[key] = first is not None
                if rate is not None:
                    holds[key] = first is not None and rate >= HOLD
                if "mean_activation" in s:
                    uses[key] = int(np.sum(np.asarray(s["mean_activation"][i]) >= USED))
    return dict(
        pairs=_pair_counts(reached), held_pairs=_pair_counts(held), kept_pairs=_kept_pairs(kept), unpaired_runs=unpaired
    )


def _kept_pairs(kept: dict[str, dict[tuple[int, int], int]]) -> list[dict]:
    """Per two conditions, over the (corner, seed) keys both have: the median of b's muscles kept in
    use minus a's, the pairs where b keeps more or fewer, and :func:`sign_test` over those."""
    pairs = []
    for a, b in combinations(kept, 2):
        keys = sorted(kept[a].keys() & kept[b].keys())
        if keys:
            diff = [kept[b][k] - kept[a][k] for k in keys]
            more, fewer = sum(d > 0 for d in diff), sum(d < 0 for d in diff)
            pairs.append(
                dict(
                    a=a,
                    b=b,
                    pairs=len(keys),
                    median_b_minus_a=float(np.median(diff)),
                    b_more=more,
                    b_fewer=fewer,
                    p=sign_test(more, fewer),
                    corners=sorted({c for c, _ in keys}),
                )
            )
    return pairs


def by_condition(rows: list[dict]) -> dict[str, list[dict]]:
    """The rows grouped by condition, in order of appearance; a study given twice (the same ``run``)
    counts once."""
    by: dict[str, list[dict]] = {}
    seen = set()
    for r in rows:
        if r["run"] not in seen:
            seen.add(r["run"])
            by.setdefault(r["condition"], []).append(r)
    return by


def pooled(rows: list[dict]) -> list[dict]:
    """One row per condition, its studies' agents of each corner together (a study given twice counts
    once): agent counts and reached summed, the other columns agent-weighted means (the mean first
    success over the agents that reached; the capacity over the studies that have one), the per-muscle
    lists, seeds and late success rates (with the late distances and bang-bang shares) joined.
    ``[]`` when no condition has more than one study."""
    by = by_condition(rows)
    if all(len(rs) == 1 for rs in by.values()):
        return []

    def mean(parts: list[tuple[float, float]]) -> float | None:
        weight = sum(w for _, w in parts)
        return sum(v * w for v, w in parts) / weight if weight else None

    out = []
    for cond, rs in by.items():
        corners = {}
        for c in sorted({c for r in rs for c in r["corners"]}, key=int):
            ss = [r["corners"][c] for r in rs if c in r["corners"]]
            s = dict(
                agents=sum(x["agents"] for x in ss),
                reached=sum(x["reached"] for x in ss),
                first_success=mean([(x["first_success"], x["reached"]) for x in ss if x["reached"]]),
                capacity_mean=mean([(x["capacity_mean"], x["agents"]) for x in ss if x["capacity_mean"] is not None]),
                final_lambda=[v for x in ss for v in x["final_lambda"]],
                mean_activation=[v for x in ss for v in x["mean_activation"]],
            )
            for key in ("best_reward", "lambda_mean", "below_lambda0", "at_cap", "kept_in_use"):
                s[key] = mean([(x[key], x["agents"]) for x in ss])
            if all("seeds" in x for x in ss):
                s["seeds"] = [v for x in ss for v in x["seeds"]]
                s["first_successes"] = [v for x in ss for v in x["first_successes"]]
            if all("success_last" in x for x in ss):  # per agent, in the order of the studies
                s["success_last"] = [v for x in ss for v in x["success_last"]]
                for key in LATE:
                    s[key] = [v for x in ss for v in x.get(key, [NOT_RECORDED] * x["agents"])]
            corners[c] = s
        out.append(
            dict(
                run=" + ".join(r["run"] for r in rs),
                condition=cond,
                studies=len(rs),
                episodes=sorted({r["episodes"] for r in rs if "episodes" in r}),
                corners=corners,
            )
        )
    return out


def use_by_ceiling(rows: list[dict]) -> list[dict]:
    """Per condition (its studies together, a study given twice once), every adaptive agent's
    muscles counted by use over the last 500 episodes (unused: mean A < USED; in part; in full use:
    mean A >= FULL) and by final ceiling (the ranges of :data:`CEILING_BINS`): do muscles in use
    end below lambda_0, as atrophy lets them when they were idle earlier?"""
    edges = (-np.inf, *CEILING_BINS, np.inf)
    out = []
    for cond, rs in by_condition(rows).items():
        # (an agent's ceilings, its mean activations) per agent; a pruned worm has fewer muscles
        agents = [x for r in rs for c in r["corners"].values() for x in zip(c["final_lambda"], c["mean_activation"])]
        lam = np.concatenate([np.asarray(x[0], float) for x in agents])
        use = np.concatenate([np.asarray(x[1], float) for x in agents])
        cls = dict(unused=use < USED, part=(use >= USED) & (use < FULL), full=use >= FULL)
        counts = {
            k: [int(np.sum(m & (lam >= lo) & (lam < hi))) for lo, hi in zip(edges[:-1], edges[1:])]
            for k, m in cls.items()
        }
        out.append(
            dict(
                condition=cond,
                agents=len(agents),
                muscles=int(lam.size),
                counts=counts,
                full_below_lambda0_per_agent=float(np.sum(cls["full"] & (lam < 1.0 - 1e-9)) / len(agents)),
            )
        )
    return out


def holding(rows: list[dict]) -> dict:
    """Per condition (a study given twice once) and corner: ``agents``, ``reached`` (ever within d),
    ``held`` (reached, and success in at least :data:`HOLD` of the last 500 episodes), ``lost``
    (reached, not held) and every agent's late success rate; ``without`` lists the runs whose rows
    carry no late success rates. Where the rows have them, also every agent's median distance of its
    late successes [mm] (None: no late success) and its share of late activations at exactly 0 or 1
    (:data:`NOT_RECORDED` in rows written before these were recorded)."""
    out, without = [], []
    for cond, rs in by_condition(rows).items():
        corners: dict[str, dict] = {}
        for r in rs:
            if any("success_last" not in c for c in r["corners"].values()):
                without.append(r["run"])
                continue
            for c, x in r["corners"].items():
                k = corners.setdefault(
                    c, dict(agents=0, reached=0, held=0, lost=0, success_last=[], **{key: [] for key in LATE})
                )
                reached = [v is not None for v in x["first_successes"]]
                k["agents"] += x["agents"]
                k["reached"] += sum(reached)
                k["held"] += sum(ok and v >= HOLD for ok, v in zip(reached, x["success_last"]))
                k["success_last"] += x["success_last"]
                for key in LATE:
                    k[key] += x.get(key, [NOT_RECORDED] * x["agents"])
        for k in corners.values():
            k["lost"] = k["reached"] - k["held"]
        if corners:
            out.append(dict(condition=cond, corners=dict(sorted(corners.items(), key=lambda kv: int(kv[0])))))
    return dict(conditions=out, without=without)


def holding_table(result: dict) -> str:
    """``comparison.md``'s "Holding at the end" section ('' when no row has late success rates)."""
    if not result["conditions"]:
        return ""
    lines = [
        "",
        "## Holding at the end",
        "",
        f"Of the agents that reached the target, those that still succeed in at least {HOLD:.0%} of their "
        "last 500 episodes (held) and those that do not (lost); the success rate over those episodes, "
        "agent by agent; the median distance to the target of those successes [mm]; and the share of the "
        "activations of those episodes at exactly 0 or 1 (a bang-bang policy). '-': no late success; "
        "'n/a': a row written before these were recorded.",
        "",
        "| condition | corner | agents | reached | held | lost | success, last 500 episodes | "
        "successes' distance [mm] | activations at 0 or 1 |",
        "|---|---:|---:|---:|---:|---:|---|---|---|",
    ]
    for r in result["conditions"]:
        for c, k in r["corners"].items():
            rates = ", ".join(f"{v:.0%}" for v in k["success_last"])
            near = ", ".join(
                NOT_RECORDED if v == NOT_RECORDED else "-" if v is None else f"{v:.2f}"
                for v in k["success_distance_last_mm"]
            )
            bang = ", ".join(NOT_RECORDED if v == NOT_RECORDED else f"{v:.0%}" for v in k["saturated_last"])
            lines.append(
                f"| {r['condition']} | {c} | {k['agents']} | {k['reached']} | {k['held']} | {k['lost']} | {rates} "
                f"| {near} | {bang} |"
            )
    return _section(lines, "Not counted (no late success rates in these rows)", result["without"])


def _section(lines: list[str], left_out: str, runs: list[str]) -> str:
    """A section of ``comparison.md``: its ``lines``, then, where ``runs`` were left out of it, a line
    ``left_out`` naming them."""
    if runs:
        lines += ["", f"{left_out}: " + ", ".join(runs)]
    return "\n".join(lines) + "\n"


def use_table(result: list[dict]) -> str:
    """``comparison.md``'s "Use and ceiling" section."""
    names = (
        [f"below {CEILING_BINS[0]:g}"]
        + [f"{a:g} to {b:g}" for a, b in zip(CEILING_BINS, CEILING_BINS[1:])]
        + [f"{CEILING_BINS[-1]:g} to the cap"]
    )
    lines = [
        "",
        "## Use and ceiling",
        "",
        f"Every adaptive agent's muscles at its last episode, by use over the last 500 episodes (unused: "
        f"mean A < {USED}; in full use: mean A >= {FULL}) and by ceiling (lambda / lambda_0).",
        "",
        "| condition | agents | use | " + " | ".join(names) + " | in full use below lambda_0, per agent |",
        "|---|---:|---|" + "---:|" * len(names) + "---:|",
    ]
    for r in result:
        for k, label in (("unused", "unused"), ("part", "in part"), ("full", "in full use")):
            last = f"{r['full_below_lambda0_per_agent']:.1f}" if k == "full" else ""
            lines.append(
                f"| {r['condition']} | {r['agents']} | {label} | "
                + " | ".join(str(v) for v in r["counts"][k])
                + f" | {last} |"
            )
    return "\n".join(lines) + "\n"


def _count_rows(pairs: list[dict], yes: str) -> list[str]:
    """The header and rows of a table of :func:`_pair_counts` results; ``yes`` names what is counted."""
    rows = [
        f"| conditions (a; b) | pairs | {yes}, a | {yes}, b | only a | only b | sign test p |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    return rows + [
        f"| {q['a']}; {q['b']} | {q['pairs']} | {q['reached_a']} | {q['reached_b']} | "
        f"{q['a_only']} | {q['b_only']} | {q['p']:.3g} |"
        for q in pairs
    ]


def paired_table(result: dict) -> str:
    """``comparison.md``'s "Paired agents" section ('' when nothing pairs)."""
    if not result["pairs"]:
        return ""
    lines = [
        "",
        "## Paired agents",
        "",
        "Agents of the same corner and seed in two conditions; the sign test (two-sided, exact) is over "
        "the pairs where only one of the two reached the target.",
        "",
        *_count_rows(result["pairs"], "reached"),
    ]
    if result.get("held_pairs"):
        lines += [
            "",
            f"Holding the target at the end (reached, and success in at least {HOLD:.0%} of the last "
            "500 episodes), over the paired agents whose rows carry late success rates; the sign test is over "
            "the pairs where only one of the two holds.",
            "",
            *_count_rows(result["held_pairs"], "hold"),
        ]
    if result.get("kept_pairs"):
        lines += [
            "",
            f"Muscles kept in use (mean A >= {USED} over the last 500 episodes), pair by pair: the median of "
            "b's count minus a's, and the pairs where b keeps more or fewer; the sign test is over those.",
            "",
            "| conditions (a; b) | corners | pairs | median, b - a | b more | b fewer | sign test p |",
            "|---|---|---:|---:|---:|---:|---:|",
        ]
        for q in result["kept_pairs"]:
            lines.append(
                f"| {q['a']}; {q['b']} | {', '.join(map(str, q['corners']))} | {q['pairs']} | "
                f"{q['median_b_minus_a']:g} | {q['b_more']} | {q['b_fewer']} | {q['p']:.3g} |"
            )
    return _section(lines, "Not paired (no seeds in these rows)", result["unpaired_runs"])


def table(rows: list[dict]) -> str:
    lines = [
        "| condition | corner | best rolling reward | reached (first success, episode) | lambda / lambda_0 "
        "at the end (mean) | muscles below lambda_0 | at the cap | kept in use (mean A >= 0.1) | capacity f |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        for c, s in r["corners"].items():
            first = f"{s['reached']} of {s['agents']}" + (f" ({s['first_success']:.0f})" if s["first_success"] else "")
            capf = "-" if s["capacity_mean"] is None else f"{s['capacity_mean']:.3f}"
            lines.append(
                f"| {r['condition']} | {c} | {s['best_reward']:.3f} | {first} | {s['lambda_mean']:.2f} | "
                f"{s['below_lambda0']:.1f} | {s['at_cap']:.1f} | {s['kept_in_use']:.1f} | {capf} |"
            )
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> Path:
    """``comparison.png``: per study (or pooled condition), each muscle's final ceiling
    (lambda / lambda_0) against its mean activation over the last 500 episodes."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.6), sharey=True, squeeze=False)
    for ax, r in zip(axes[0], rows):
        for c, s in r["corners"].items():
            ax.scatter(np.ravel(s["mean_activation"]), np.ravel(s["final_lambda"]), s=8, label=f"corner {c}")
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set_title(r["condition"], fontsize=9)
        ax.set_xlabel("mean activation, last 500 episodes")
    axes[0, 0].set_ylabel("lambda / lambda_0 at the end")
    axes[0, -1].legend(fontsize=7)
    fig.suptitle("each muscle of each adaptive agent: final ceiling against use")
    return save_figure(fig, path, dpi=130)


def reach(rows: list[dict]) -> list[dict]:
    """What ``reach.png`` draws: per condition (its studies pooled, a study given twice once) and
    corner, ``agents``, ``reached``, ``held`` (from :func:`holding`; None where the rows carry no late
    success rates) and every agent's ``first_successes`` (episode, None: never)."""
    held = {(r["condition"], c): k["held"] for r in holding(rows)["conditions"] for c, k in r["corners"].items()}
    out = []
    for cond, rs in by_condition(rows).items():
        corners = {}
        for r in rs:
            for c, x in r["corners"].items():
                k = corners.setdefault(c, dict(agents=0, reached=0, first_successes=[]))
                k["agents"] += x["agents"]
                k["reached"] += x["reached"]
                k["first_successes"] += x.get("first_successes", [])
        for c, k in corners.items():
            k["held"] = held.get((cond, c))
        out.append(dict(condition=cond, corners=dict(sorted(corners.items(), key=lambda kv: int(kv[0])))))
    return out


def reach_figure(result: list[dict], path: Path, episodes: int | None = None) -> Path:
    """``reach.png``: per corner and condition, the share of agents that reached the target (light bar)
    and that still hold it at the end (dark bar; the light bar hatched where that is not known), with
    ``reached/agents`` above each bar; below, every agent's first-success episode (log scale), the
    agents that never reached on the "never" line above ``episodes``."""
    from matplotlib.patches import Patch

    plt = _pyplot()

    corners = sorted({int(c) for r in result for c in r["corners"]})
    n = len(result)
    width = 0.8 / n
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(6.0, 1.1 * len(corners) + 2.5), 6.4), sharex=True)
    firsts = [f for r in result for k in r["corners"].values() for f in k["first_successes"] if f is not None]
    never = 1.6 * max([episodes or 0, *firsts, 1])
    rng = np.random.default_rng(0)  # horizontal jitter of the first-success dots only
    for j, r in enumerate(result):
        colour = f"C{j}"
        for c in corners:
            k = r["corners"].get(str(c))
            if k is None or not k["agents"]:
                continue
            x = c - 0.4 + width * (j + 0.5)
            top.bar(
                x,
                k["reached"] / k["agents"],
                width * 0.92,
                color=colour,
                alpha=0.35,
                hatch=None if k["held"] is not None else "///",
                edgecolor="white",
            )
            if k["held"] is not None:
                top.bar(x, k["held"] / k["agents"], width * 0.92, color=colour)
            top.text(
                x,
                k["reached"] / k["agents"] + 0.02,
                f"{k['reached']}/{k['agents']}",
                ha="center",
                va="bottom",
                fontsize=6,
            )
            f = np.array([never if v is None else v for v in k["first_successes"]], float)
            if f.size:
                bottom.scatter(x + rng.uniform(-0.3, 0.3, f.size) * width, f, s=12, color=colour, marker="o", alpha=0.8)
    top.set_ylim(0, 1.18)
    top.set_ylabel("share of agents")
    top.set_title(
        "reached the target (light) and still held it over the last 500 episodes (dark; hatched: "
        "late success not recorded)",
        fontsize=9,
    )
    top.legend(
        handles=[Patch(color=f"C{j}", label=r["condition"]) for j, r in enumerate(result)],
        fontsize=7,
        loc="upper center",
        ncol=n,
        bbox_to_anchor=(0.5, -0.02),
        frameon=False,
    )
    bottom.set_yscale("log")
    bottom.axhline(never, color="0.6", lw=0.8, ls=":")
    bottom.text(corners[0] - 0.45, never, "never", va="bottom", fontsize=7, color="0.4")
    if episodes:
        bottom.axhline(episodes, color="0.6", lw=0.8)
    bottom.set_ylabel("first success, episode")
    bottom.set_xticks(corners, [f"corner {c}" for c in corners])
    return save_figure(fig, path, dpi=130)


HELP = "compare studies of different muscle options corner by corner, agents paired by corner and seed across them"
"""The command's line in ``warpworm --help``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``warpworm compare``'s arguments."""
    parser.add_argument(
        "runs",
        nargs="+",
        type=Path,
        metavar="STUDY",
        help="study directories, or the comparison.json of an earlier comparison (its rows as they are)",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for comparison.md and its JSON files")
    parser.add_argument("--figure", action="store_true", help="also draw comparison.png and reach.png")


def markdown(rows: list[dict], pool: list[dict], use: list[dict], hold: dict, pairs: dict) -> str:
    """``comparison.md``: the table of the rows, the pooled table (where a condition has several
    studies), then the "Use and ceiling", "Holding at the end" and "Paired agents" sections."""
    md = table(rows)
    if pool:
        md += (
            "\n## Pooled by condition\n\nEach condition's studies together, corner by corner (means over the "
            "agents; the first success over those that reached).\n\n" + table(pool)
        )
    return md + use_table(use) + holding_table(hold) + paired_table(pairs)


def run(args: argparse.Namespace) -> int:
    """``warpworm compare``: summarise the studies, compare them and write the report to ``--out``."""
    rows = [row for r in args.runs for row in (json.loads(r.read_text()) if r.suffix == ".json" else [summarise(r)])]
    pairs, pool, use, hold = paired(rows), pooled(rows), use_by_ceiling(rows), holding(rows)
    md = markdown(rows, pool, use, hold, pairs)
    write_report(
        args.out,
        {
            "comparison.md": md,
            "comparison.json": rows,
            "paired.json": pairs if pairs["pairs"] else None,
            "use_by_ceiling.json": use,
            "holding.json": hold if hold["conditions"] else None,
            "pooled.json": pool or None,
        },
        indent=1,
    )
    print(md)
    if args.figure:
        print(f"wrote {figure(pool or rows, args.out / 'comparison.png')}")
        episodes = max((r.get("episodes", 0) for r in rows), default=0) or None
        print(f"wrote {reach_figure(reach(rows), args.out / 'reach.png', episodes)}")
    return 0
