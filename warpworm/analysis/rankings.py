"""How alike are the muscle rankings of single agents, within a study and across studies?

    warpworm compare-rankings runs/adapt runs/atrophy runs/fatigue --corner 8 --k 6,12,20 --out docs/rankings

Each successful agent of ``--corner`` in each study is ranked on its own by ``warpworm codesign``'s
score (:func:`warpworm.codesign.ranking.rank_muscles`: the mean force per unit area A lambda [Pa] a
muscle produced in the agent's successful episodes among its last ``--last`` episodes). For every
pair of agents the comparison counts the muscles their top-k lists share, for each k, and reports the
pairs grouped as:

- "within": two seeds of one study;
- "same condition": two seeds in two studies of one condition (the same muscle options, task, worm
  and adaptive mode: the config keys in ``CONDITION_KEYS`` and the study's ``worm.toml``), e.g.
  studies of one condition run with different ``--first-seed``;
- "same seed": one seed under two conditions that differ in one way, the study's condition or the
  adaptive mode (the fixed and the adaptive agent of a study with both modes); the agents start
  from the same policy, so what separates them is that difference;
- "repeat": one seed under one condition in two studies (the same agent run twice: what separates
  them is the run, e.g. float32 rounding on another device).

The learner is not part of the condition: the batched learner is SB3's PPO update for update.
Two agents that differ in their seed and their condition, or in both the study's condition and
the adaptive mode, are not paired. All studies must have worms with the same muscles. An agent is its study, seed and
adaptive mode. Two random k-subsets of M muscles share k^2 / M on average, given as "chance".

Muscles with equal scores tie (muscles driven at A = 1 at the 2 lambda_0 cap all score 4000 Pa, as
happens late in long runs). Where an agent's k-th place falls inside such a tie, which of the tied
muscles make its top k is arbitrary (``warpworm codesign`` takes the lower indices), so the count
is the mean over random tie-breaks of both agents (:func:`expected_shared`), and the report names
the ties. Writes ``rankings.md`` and ``rankings.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np

from ..codesign.ranking import DEFAULT_LAST, rank_muscles, read_study_tail, top_k_membership
from ..codesign.run import parse_ks
from ..study.runner import StudyConfig
from .common import write_report

CONDITION_KEYS = ("atrophy", "fatigue", "dtype", "episodes", "episode_duration", "n_steps")
"""The study.json config keys that make two studies one condition (with the study's worm and the
agent's adaptive mode); a key an older study.json lacks takes :class:`StudyConfig`'s default."""


def agent_scores(study: Path, corner: int, last: int) -> dict[tuple[int, bool], np.ndarray]:
    """{(seed, adaptive): the per-muscle score [Pa] of that agent of ``corner``} for the study's
    successful agents."""
    tail = read_study_tail(study, last)
    scores = {}
    for a in tail["agents"]:
        if int(a["corner"]) != corner:
            continue
        ranking = rank_muscles(dict(tail, agents=[a]), last=last, corners=[corner])
        if ranking.corners[corner].scores is not None:
            scores[(int(a["seed"]), bool(a["adaptive"]))] = np.asarray(ranking.corners[corner].scores, dtype=float)
    return scores


def expected_shared(x: np.ndarray, y: np.ndarray, ks: list[int]) -> list[float]:
    """The muscles two agents' top-k lists share, per k, as the mean over independent random
    tie-breaks of each (the plain count unless both k-th places are inside a tie)."""
    return [float(top_k_membership(x, k)[0] @ top_k_membership(y, k)[0]) for k in ks]


def condition(study: Path) -> dict:
    """The study's muscle options and task (``CONDITION_KEYS``) and its worm (the text of its
    ``worm.toml``, None for the default worm)."""
    defaults = {f.name: f.default for f in dataclasses.fields(StudyConfig)}
    config = json.loads((study / "study.json").read_text()).get("config", {})
    worm = study / "worm.toml"
    return {
        **{k: config.get(k, defaults[k]) for k in CONDITION_KEYS},
        "worm": worm.read_text() if worm.exists() else None,
    }


def compare(studies: list[Path], corner: int, ks: list[int], last: int) -> dict:
    """Every informative pair of ``corner``'s successful agents (see the module docstring)."""
    studies = list({Path(s).resolve(): Path(s) for s in studies}.values())  # a study given twice counts once
    scores = {str(s): agent_scores(s, corner, last) for s in studies}
    conditions = {str(s): condition(s) for s in studies}
    agents = [(s, seed, adaptive) for s in scores for seed, adaptive in sorted(scores[s])]
    sizes = sorted({len(x) for per in scores.values() for x in per.values()})
    if len(sizes) > 1:
        raise ValueError(
            f"the studies' worms have different numbers of muscles ({', '.join(map(str, sizes))}): "
            "the rankings of different worms cannot be compared"
        )
    muscles = sizes[0] if sizes else 0
    if muscles and max(ks) > muscles:
        raise ValueError(f"k = {max(ks)} is more than the worms' {muscles} muscles")
    pairs = []
    for (s, a, ma), (t, b, mb) in itertools.combinations(agents, 2):
        same_study, same_mode = conditions[s] == conditions[t], ma == mb
        if a != b and same_study and same_mode:
            kind = "within" if s == t else "same condition"
        elif a == b and same_study and same_mode:
            kind = "repeat"
        elif a == b and same_study != same_mode:
            kind = "same seed"
        else:
            continue
        pairs.append(
            dict(
                kind=kind,
                studies=[s, t],
                seeds=[a, b],
                adaptive=[ma, mb],
                shared=expected_shared(scores[s][(a, ma)], scores[t][(b, mb)], ks),
            )
        )
    ties = []
    for s, seed, adaptive in agents:
        for k in ks:
            tie = top_k_membership(scores[s][(seed, adaptive)], k)[1]
            if tie is not None:
                ties.append(dict(study=s, seed=seed, adaptive=adaptive, k=k, tied=tie[0], in_top_k=tie[1]))
    rank = {"within": 0, "same condition": 1, "same seed": 2, "repeat": 3}
    pairs.sort(key=lambda p: rank[p["kind"]])
    return dict(
        corner=corner,
        ks=ks,
        last=last,
        muscles=muscles,
        chance=[k * k / muscles for k in ks] if muscles else None,
        condition_keys=list(CONDITION_KEYS),
        agents={s: [dict(seed=seed, adaptive=m) for seed, m in sorted(o)] for s, o in scores.items()},
        pairs=pairs,
        ties=ties,
    )


def _agent(study: str, seed: int, adaptive: bool, with_study: bool) -> str:
    mode = "" if adaptive else " (fixed)"
    return f"{study} seed {seed}{mode}" if with_study else f"seed {seed}{mode}"


def markdown(rec: dict) -> str:
    ks = rec["ks"]
    head = " | ".join(f"top {k}" for k in ks)
    lines = [
        f"Corner {rec['corner']}: muscles shared by the top-k lists of two agents, each ranked on its own "
        f"(its last {rec['last']} episodes).",
        "",
        f"| pair | {head} |",
        "|---|" + "---:|" * len(ks),
    ]
    for p in rec["pairs"]:
        (s, t), (a, b), (ma, mb) = p["studies"], p["seeds"], p["adaptive"]
        if p["kind"] == "within":
            name = f"{s}: {_agent(s, a, ma, False)} and {_agent(t, b, mb, False)}"
        elif p["kind"] == "same condition":
            name = f"one condition: {_agent(s, a, ma, True)} and {_agent(t, b, mb, True)}"
        elif ma != mb:
            name = (
                f"{s}, seed {a}: the adaptive and the fixed agent"
                if s == t
                else f"seed {a}, {s}: the {'adaptive' if ma else 'fixed'} and the {'adaptive' if mb else 'fixed'} agent"
            )
        else:
            name = f"{_agent(s, a, ma, False)}: {s} and {t}" + (" (one condition)" if p["kind"] == "repeat" else "")
        lines.append(f"| {name} | " + " | ".join(_count(v) for v in p["shared"]) + " |")
    if rec["chance"]:
        lines.append(
            f"| two random subsets of {rec['muscles']} (mean) | " + " | ".join(f"{v:.1f}" for v in rec["chance"]) + " |"
        )
    if rec["ties"]:
        named = "; ".join(
            f"{_agent(t['study'], t['seed'], t['adaptive'], True)}, top {t['k']}: "
            f"{t['in_top_k']} of {t['tied']} tied muscles"
            for t in rec["ties"]
        )
        lines += [
            "",
            "Where an agent's k-th place falls inside a group of muscles with equal scores, its top k "
            f"is a random choice among them and the count is the mean over such choices: {named}.",
        ]
    return "\n".join(lines) + "\n"


def _count(v: float) -> str:
    return str(int(round(v))) if abs(v - round(v)) < 1e-9 else f"{v:.1f}"


HELP = "how many muscles the top-k rankings of single agents share, within and across studies"
"""The command's line in ``warpworm --help``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``warpworm compare-rankings``' arguments."""
    parser.add_argument(
        "studies", nargs="+", type=Path, metavar="STUDY", help="study directories (with their results/*.parquet)"
    )
    parser.add_argument("--corner", type=int, required=True, help="the corner whose agents are ranked (1-8)")
    parser.add_argument("--k", default="6,12,20", help="comma-separated list lengths (default 6,12,20)")
    parser.add_argument(
        "--last",
        type=int,
        default=DEFAULT_LAST,
        help=f"episodes at the end of each agent's run that the score looks at (default {DEFAULT_LAST})",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for rankings.md and rankings.json")


def run(args: argparse.Namespace) -> int:
    """``warpworm compare-rankings``: the pairs of ``--corner``'s agents, written to ``--out``."""
    rec = compare(args.studies, args.corner, parse_ks(args.k), args.last)
    md = markdown(rec)
    write_report(args.out, {"rankings.md": md, "rankings.json": rec}, indent=1)
    print(md)
    return 0
