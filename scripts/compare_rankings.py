"""How alike are the muscle rankings of single agents, within a study and across studies?

    python scripts/compare_rankings.py runs/adapt runs/atrophy runs/fatigue --corner 8 --k 6,12,20 --out docs/rankings

Each successful agent of ``--corner`` in each study is ranked on its own by ``warpworm codesign``'s
score (:func:`warpworm.codesign.ranking.rank_muscles`: the mean force per unit area A lambda [Pa] a
muscle produced in the agent's successful episodes among its last ``--last`` episodes). For every
pair of agents the script counts the muscles their top-k lists share, for each k, and reports the
pairs grouped as: two seeds of one study ("within"), and one seed in two studies ("same seed"; the
agents start from the same policy, so what separates them is the studies' difference). Two random
k-subsets of M muscles share k^2 / M on average, given as "chance". Writes ``rankings.md`` and
``rankings.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from warpworm.codesign.ranking import DEFAULT_LAST, rank_muscles, read_study_tail
from warpworm.codesign.run import parse_ks


def agent_orders(study: Path, corner: int, last: int) -> dict[int, list[int]]:
    """{seed: the muscle order of that agent of ``corner``} for the study's successful agents."""
    tail = read_study_tail(study, last)
    orders = {}
    for a in tail["agents"]:
        if int(a["corner"]) != corner:
            continue
        ranking = rank_muscles(dict(tail, agents=[a]), last=last, corners=[corner])
        if ranking.corners[corner].scores is not None:
            orders[int(a["seed"])] = [int(i) for i in ranking.order(corner)]
    return orders


def shared(x: list[int], y: list[int], ks: list[int]) -> list[int]:
    return [len(set(x[:k]) & set(y[:k])) for k in ks]


def compare(studies: list[Path], corner: int, ks: list[int], last: int) -> dict:
    """Every pair of ``corner``'s successful agents (a study given twice counts once)."""
    orders = {str(s): agent_orders(s, corner, last) for s in studies}
    muscles = max((len(o) for per in orders.values() for o in per.values()), default=0)
    pairs = []
    for s in orders:
        for a, b in itertools.combinations(sorted(orders[s]), 2):
            pairs.append(dict(kind="within", study=s, seeds=[a, b], shared=shared(orders[s][a], orders[s][b], ks)))
    for s, t in itertools.combinations(orders, 2):
        for seed in sorted(set(orders[s]) & set(orders[t])):
            pairs.append(dict(kind="same seed", studies=[s, t], seed=seed,
                              shared=shared(orders[s][seed], orders[t][seed], ks)))
    return dict(corner=corner, ks=ks, last=last, muscles=muscles,
                chance=[k * k / muscles for k in ks] if muscles else None,
                agents={s: sorted(o) for s, o in orders.items()}, pairs=pairs)


def markdown(rec: dict) -> str:
    ks = rec["ks"]
    head = " | ".join(f"top {k}" for k in ks)
    lines = [f"Corner {rec['corner']}: muscles shared by the top-k lists of two agents, each ranked on its own "
             f"(its last {rec['last']} episodes).", "",
             f"| pair | {head} |", "|---|" + "---:|" * len(ks)]
    for p in rec["pairs"]:
        if p["kind"] == "within":
            name = f"{p['study']}: seeds {p['seeds'][0]} and {p['seeds'][1]}"
        else:
            name = f"seed {p['seed']}: {p['studies'][0]} and {p['studies'][1]}"
        lines.append(f"| {name} | " + " | ".join(str(v) for v in p["shared"]) + " |")
    if rec["chance"]:
        lines.append(f"| two random subsets of {rec['muscles']} (mean) | "
                     + " | ".join(f"{v:.1f}" for v in rec["chance"]) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("studies", nargs="+", type=Path, help="study directories (with their results/*.parquet)")
    p.add_argument("--corner", type=int, required=True, help="the corner whose agents are ranked (1-8)")
    p.add_argument("--k", default="6,12,20", help="comma-separated list lengths (default 6,12,20)")
    p.add_argument("--last", type=int, default=DEFAULT_LAST,
                   help=f"episodes at the end of each agent's run that the score looks at (default {DEFAULT_LAST})")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    if not 1 <= args.corner <= 8:
        raise SystemExit(f"compare_rankings.py: error: --corner must be 1..8, got {args.corner}")
    missing = [str(s) for s in args.studies if not (s / "study.json").exists()]
    if missing:
        raise SystemExit(f"compare_rankings.py: error: not a study directory (study.json missing): {', '.join(missing)}")
    rec = compare(args.studies, args.corner, parse_ks(args.k), args.last)
    args.out.mkdir(parents=True, exist_ok=True)
    md = markdown(rec)
    (args.out / "rankings.md").write_text(md)
    (args.out / "rankings.json").write_text(json.dumps(rec, indent=1))
    print(md)


if __name__ == "__main__":
    main()
