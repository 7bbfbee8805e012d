"""How alike are the muscle rankings of single agents, within a study and across studies?

    python scripts/compare_rankings.py runs/adapt runs/atrophy runs/fatigue --corner 8 --k 6,12,20 --out docs/rankings

Each successful agent of ``--corner`` in each study is ranked on its own by ``warpworm codesign``'s
score (:func:`warpworm.codesign.ranking.rank_muscles`: the mean force per unit area A lambda [Pa] a
muscle produced in the agent's successful episodes among its last ``--last`` episodes). For every
pair of agents the script counts the muscles their top-k lists share, for each k, and reports the
pairs grouped as:

- "within": two seeds of one study;
- "same condition": two seeds in two studies of one condition (the same muscle options, task and
  adaptive mode: the config keys in ``CONDITION_KEYS``), e.g. studies of one condition run with
  different ``--first-seed``;
- "same seed": one seed under two conditions (two studies, or the fixed and the adaptive agent of a
  study with both modes); the agents start from the same policy, so what separates them is the
  conditions' difference.

Two agents that differ in both seed and condition are not paired. An agent is its study, seed and
adaptive mode. Two random k-subsets of M muscles share k^2 / M on average, given as "chance".
Writes ``rankings.md`` and ``rankings.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from warpworm.codesign.ranking import DEFAULT_LAST, rank_muscles, read_study_tail
from warpworm.codesign.run import parse_ks


CONDITION_KEYS = ("atrophy", "fatigue", "worm_config", "dtype", "episodes", "episode_duration", "n_steps")
"""The study.json config keys that make two studies one condition (with the agent's adaptive mode)."""


def agent_orders(study: Path, corner: int, last: int) -> dict[tuple[int, bool], list[int]]:
    """{(seed, adaptive): the muscle order of that agent of ``corner``} for the study's successful agents."""
    tail = read_study_tail(study, last)
    orders = {}
    for a in tail["agents"]:
        if int(a["corner"]) != corner:
            continue
        ranking = rank_muscles(dict(tail, agents=[a]), last=last, corners=[corner])
        if ranking.corners[corner].scores is not None:
            orders[(int(a["seed"]), bool(a["adaptive"]))] = [int(i) for i in ranking.order(corner)]
    return orders


def condition(study: Path) -> dict:
    """The study's muscle options and task (``CONDITION_KEYS``; a key a study lacks counts as None)."""
    config = json.loads((study / "study.json").read_text()).get("config", {})
    return {k: config.get(k) for k in CONDITION_KEYS}


def shared(x: list[int], y: list[int], ks: list[int]) -> list[int]:
    return [len(set(x[:k]) & set(y[:k])) for k in ks]


def compare(studies: list[Path], corner: int, ks: list[int], last: int) -> dict:
    """Every informative pair of ``corner``'s successful agents (a study given twice counts once)."""
    orders = {str(s): agent_orders(s, corner, last) for s in studies}
    conditions = {str(s): condition(s) for s in studies}
    agents = [(s, seed, adaptive) for s in orders for seed, adaptive in sorted(orders[s])]
    muscles = max((len(o) for per in orders.values() for o in per.values()), default=0)
    pairs = []
    for (s, a, ma), (t, b, mb) in itertools.combinations(agents, 2):
        same = conditions[s] == conditions[t] and ma == mb
        if a != b and same:
            kind = "within" if s == t else "same condition"
        elif a == b:
            kind = "same seed"
        else:
            continue
        pairs.append(dict(kind=kind, studies=[s, t], seeds=[a, b], adaptive=[ma, mb],
                          shared=shared(orders[s][(a, ma)], orders[t][(b, mb)], ks)))
    order = {"within": 0, "same condition": 1, "same seed": 2}
    pairs.sort(key=lambda p: order[p["kind"]])
    return dict(corner=corner, ks=ks, last=last, muscles=muscles,
                chance=[k * k / muscles for k in ks] if muscles else None,
                condition_keys=list(CONDITION_KEYS),
                agents={s: [dict(seed=seed, adaptive=m) for seed, m in sorted(o)] for s, o in orders.items()},
                pairs=pairs)


def _agent(study: str, seed: int, adaptive: bool, with_study: bool) -> str:
    mode = "" if adaptive else " (fixed)"
    return f"{study} seed {seed}{mode}" if with_study else f"seed {seed}{mode}"


def markdown(rec: dict) -> str:
    ks = rec["ks"]
    head = " | ".join(f"top {k}" for k in ks)
    lines = [f"Corner {rec['corner']}: muscles shared by the top-k lists of two agents, each ranked on its own "
             f"(its last {rec['last']} episodes).", "",
             f"| pair | {head} |", "|---|" + "---:|" * len(ks)]
    for p in rec["pairs"]:
        (s, t), (a, b), (ma, mb) = p["studies"], p["seeds"], p["adaptive"]
        if p["kind"] == "within":
            name = f"{s}: {_agent(s, a, ma, False)} and {_agent(t, b, mb, False)}"
        elif p["kind"] == "same condition":
            name = f"one condition: {_agent(s, a, ma, True)} and {_agent(t, b, mb, True)}"
        elif s == t:
            name = f"{s}, seed {a}: the adaptive and the fixed agent"
        else:
            name = f"{_agent(s, a, ma, False)}: {s} and {t}" if ma == mb else \
                f"seed {a}: {_agent(s, a, ma, True)} and {_agent(t, b, mb, True)}"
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
