"""Where do two studies' runs of the same agents part? Episode by episode, agent by agent.

    warpworm where-runs-part runs/adapt runs/atrophy --out docs/part-adapt-atrophy

Agents are paired by (corner, seed, adaptive mode): in two studies they start from the same policy,
so their episodes agree until something separates them -- another muscle option (atrophy changes
the ceilings from the first adaptation step on), another device or Warp version (float32 rounding,
which PPO then amplifies), or a bug that couples agents. For every pair, over the episodes both
studies have, the analysis reports the first episode (1-based) in which any of ``--columns`` differs
by more than ``--atol`` (0: bit for bit), which columns differ there, and in how many of the
compared episodes the two runs differ. Vector columns (A, lambda, force, strain, capacity: one value
per muscle) differ where any muscle does. Agents of one study without a partner in the other are
listed, not compared. Writes ``part.md`` and ``part.json`` to ``--out`` and prints the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..study.figures import load
from .common import write_report

COLUMNS = ("reward", "distance_m", "A", "lambda")
"""Compared by default: what the agent did (A, its activations), what it got (reward, distance in m)
and what adaptation made of it (lambda, the ceilings in Pa)."""


def _differs(x: np.ndarray, y: np.ndarray, atol: float) -> np.ndarray:
    """Per episode: True where x and y differ by more than ``atol`` (NaN equals NaN)."""
    both_nan = np.isnan(x) & np.isnan(y)
    with np.errstate(invalid="ignore"):
        d = ~both_nan & ~(np.abs(x - y) <= atol)
    return d.reshape(d.shape[0], int(np.prod(d.shape[1:]))).any(axis=1)  # (also for no episodes)


def parting(a: dict, b: dict, columns=COLUMNS, atol: float = 0.0) -> dict:
    """Pair the agents of two :func:`warpworm.study.figures.load` results and find where each pair
    parts. Returns ``pairs`` (one dict per pair, in the first study's agent order) and ``unpaired``
    (agent keys found in one study only)."""
    missing = [c for c in columns if c not in a or c not in b]
    if missing:
        raise ValueError(f"column(s) {missing} not in both studies (a study without fatigue has no capacity)")
    key = lambda ag: (int(ag["corner"]), int(ag["seed"]), bool(ag["adaptive"]))  # noqa: E731
    index_b = {key(ag): i for i, ag in enumerate(b["agents"])}
    pairs = []
    for i, ag in enumerate(a["agents"]):
        k = key(ag)
        if k not in index_b:
            continue
        j = index_b[k]
        n = int(min(np.isfinite(a["reward"][i]).sum(), np.isfinite(b["reward"][j]).sum()))
        diff = {c: _differs(a[c][i, :n], b[c][j, :n], atol) for c in columns}
        any_diff = np.any(np.stack([diff[c] for c in columns]), axis=0)
        hit = np.nonzero(any_diff)[0]
        first = int(hit[0]) if len(hit) else None
        pairs.append(
            dict(
                corner=k[0],
                seed=k[1],
                adaptive=k[2],
                episodes=n,
                first_parting=None if first is None else first + 1,
                columns_at_parting=[] if first is None else [c for c in columns if diff[c][first]],
                episodes_differing=int(any_diff.sum()),
            )
        )
    keys_a = {key(ag) for ag in a["agents"]}
    unpaired = sorted([[*k, "first"] for k in keys_a - set(index_b)] + [[*k, "second"] for k in set(index_b) - keys_a])
    return dict(pairs=pairs, unpaired=unpaired)


def table(result: dict, names: tuple[str, str]) -> str:
    """``part.md``: one row per pair, then a line per agent without a partner."""
    lines = [
        f"# Where the runs of {names[0]} and {names[1]} part",
        "",
        "| corner | seed | adaptive | episodes compared | first episode that differs | columns that differ there "
        "| episodes that differ |",
        "|---:|---:|---|---:|---:|---|---:|",
    ]
    for p in result["pairs"]:
        first = "never" if p["first_parting"] is None else f"{p['first_parting']:,}"
        lines.append(
            f"| {p['corner']} | {p['seed']} | {'yes' if p['adaptive'] else 'no'} | {p['episodes']:,} | {first} | "
            f"{', '.join(p['columns_at_parting'])} | {p['episodes_differing']:,} |"
        )
    for corner, seed, adaptive, where in result["unpaired"]:
        lines.append(
            f"\nUnpaired: corner {corner}, seed {seed}, {'adaptive' if adaptive else 'fixed'}, "
            f"only in the {where} study."
        )
    return "\n".join(lines) + "\n"


HELP = "the first episode in which two studies' runs of the same agents differ"
"""The command's line in ``warpworm --help``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``warpworm where-runs-part``'s arguments."""
    parser.add_argument("first", type=Path, metavar="STUDY_A", help="a study directory (with study.json and results/)")
    parser.add_argument("second", type=Path, metavar="STUDY_B", help="another study directory")
    parser.add_argument(
        "--columns",
        default=",".join(COLUMNS),
        help=f"result columns to compare, comma-separated (default: {','.join(COLUMNS)})",
    )
    parser.add_argument(
        "--atol",
        type=float,
        default=0.0,
        help="absolute difference above which a value counts as different, in the column's "
        "unit (default 0: bit for bit)",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for part.md and part.json")


def parse_columns(text: str) -> tuple[str, ...]:
    """``--columns``: the comma-separated column names, blanks left out."""
    return tuple(c.strip() for c in text.split(",") if c.strip())


def run(args: argparse.Namespace) -> int:
    """``warpworm where-runs-part``: pair the two studies' agents and write where they part to ``--out``."""
    names = parse_columns(args.columns)
    result = parting(load(args.first), load(args.second), names, args.atol)
    md = table(result, (str(args.first), str(args.second)))
    write_report(
        args.out,
        {
            "part.md": md,
            "part.json": dict(
                first=str(args.first), second=str(args.second), columns=list(names), atol=args.atol, **result
            ),
        },
        indent=1,
    )
    print(md)
    return 0
