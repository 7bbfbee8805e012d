"""Branches of one study against their control, block by block after the branch point.

    warpworm compare-branches runs/adapt-control-8000 runs/adapt-sloped-8000 --out docs/branch-8000

Each run is a branch made by ``warpworm branch`` (:mod:`warpworm.analysis.branch`) from the same study at the
same episode N
(its ``branch.json`` says so); the first is the control (nothing changed). Per agent and per block
of ``--block`` episodes from N on: the success rate (n < d = 1 mm) and the median distance to the
target [mm], for the control and each branch, over the agents all runs hold (a branch made with
``--agents`` holds some). The runs may end at different episodes (a branch run
on longer than its control): each run's blocks go to its own end, and the table shows "-" where a
run has no such block. Writes ``branches.md``, ``branches.json`` and
``branches.png`` (per agent, the median distance per block against the success radius).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ..plotting import _pyplot, save_figure
from ..study.figures import agent_rows, episodes_per_agent, load
from ..task.reward import SUCCESS_RADIUS
from .common import or_nan, stamp, write_report


def blocks(data: dict, i: int, start: int, block: int) -> dict:
    """Agent ``i``'s success rate and median distance [mm] per block of ``block`` episodes from the
    0-based episode ``start`` to its last (a shorter last block counts as it is)."""
    end = int(episodes_per_agent(data)[i])
    edges = list(range(start, end, block))
    tier, dist = data["success_tier"][i], 1e3 * data["distance_m"][i]
    with np.errstate(invalid="ignore"):
        return dict(
            first_episodes=[e + 1 for e in edges],
            success=[float(np.mean(tier[e : e + block] == 2)) for e in edges],
            median_mm=[
                float(np.nanmedian(dist[e : e + block])) if np.isfinite(dist[e : e + block]).any() else None
                for e in edges
            ],
        )


def compare(runs: list[Path], block: int) -> dict:
    """Every run's :func:`blocks` per agent; raises ValueError unless all are branches of one study
    at one episode, with the first a control. Compares the agents that every run holds (a branch of
    some of the study's agents against a control of all of them, say); raises where there are none."""
    records = []
    for r in runs:
        path = r / "branch.json"
        if not path.is_file():
            raise ValueError(f"{r}: not a branch (no branch.json; make one with warpworm branch)")
        records.append(json.loads(path.read_text()))
    if len({(str(Path(rec["source"]).resolve()), rec["at"]) for rec in records}) != 1:
        raise ValueError(
            "the runs are branches of different studies or points: "
            + ", ".join(f"{rec['source']} at {rec['at']:,}" for rec in records)
        )
    if records[0]["changes"] and set(records[0]["changes"]) != {"episodes"}:
        raise ValueError(
            f"{runs[0]}: the first run must be the control (nothing changed but --episodes), "
            f"it changed {', '.join(records[0]['changes'])}"
        )
    at = int(records[0]["at"])
    datas = [load(r) for r in runs]
    row_maps = [agent_rows(d["agents"]) for d in datas]
    shared = [n for n in row_maps[0] if all(n in rows for rows in row_maps[1:])]  # in the control's order
    if not shared:
        raise ValueError("the runs share no agent (a branch of some agents: branch the control with the same --agents)")
    out = []
    for r, rec, d, row_of in zip(runs, records, datas, row_maps):
        changes = {k: v for k, v in rec["changes"].items() if k != "episodes"}
        label = ", ".join(f"{k} {b}" for k, (_, b) in changes.items()) or "control"
        agents = []
        for n in shared:
            a = d["agents"][row_of[n]]
            agents.append(
                dict(agent=n, corner=int(a["corner"]), seed=int(a["seed"]), **blocks(d, row_of[n], at, block))
            )
        out.append(dict(run=str(r), label=label, changes=changes, agents=agents))
    return dict(source=records[0]["source"], at=at, block=block, runs=out)


def _cell(success: float, median) -> str:
    return f"{100 * success:.0f} % / {'-' if median is None else format(median, '.2f')}"


def markdown(result: dict, meta: dict) -> str:
    lines = [
        f"# Branches of {result['source']} at episode {result['at']:,}",
        "",
        f"`{meta['command']}` ({meta['date']}). Per agent and block of {result['block']} episodes: success "
        "(n < 1 mm) / median distance to the target [mm].",
        "",
    ]
    first = sorted({e for run in result["runs"] for ag in run["agents"] for e in ag["first_episodes"]})
    lines += [
        "| agent | corner | seed | run | " + " | ".join(f"{e:,}-" for e in first) + " |",
        "|---:|---:|---:|---|" + "---|" * len(first),
    ]
    for k, ag in enumerate(result["runs"][0]["agents"]):
        for run in result["runs"]:
            b = run["agents"][k]
            cells = {e: _cell(s, m) for e, s, m in zip(b["first_episodes"], b["success"], b["median_mm"])}
            lines.append(
                f"| {ag['agent']} | {ag['corner']} | {ag['seed']} | {run['label']} | "
                + " | ".join(cells.get(e, "-") for e in first)
                + " |"
            )
    return "\n".join(lines) + "\n"


def figure(result: dict, path: Path) -> Path:
    """``branches.png``: per agent, each run's median distance per block [mm] against the success radius."""
    plt = _pyplot()
    agents = result["runs"][0]["agents"]
    fig, axes = plt.subplots(1, len(agents), figsize=(3.0 * len(agents), 3.2), sharey=True, squeeze=False)
    for k, ax in enumerate(axes[0]):
        for run in result["runs"]:
            b = run["agents"][k]
            ax.plot(b["first_episodes"], or_nan(b["median_mm"]), "o-", ms=3, label=run["label"])
        ax.axhline(1e3 * SUCCESS_RADIUS, color="k", lw=0.8, ls="--")
        ax.set_title(f"agent {agents[k]['agent']}, corner {agents[k]['corner']}", fontsize=9)
        ax.set_xlabel("episode (block start)")
    axes[0, 0].set_ylabel("median distance to target [mm]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{result['source']} branched at episode {result['at']:,}", fontsize=9)
    return save_figure(fig, path)


HELP = "branches of one study against their control, block by block after the branch point"
"""The command's line in ``warpworm --help``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``warpworm compare-branches``' arguments."""
    parser.add_argument(
        "runs", type=Path, nargs="+", metavar="BRANCH", help="the control branch, then the branches to compare with it"
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="folder for branches.md, branches.json and branches.png"
    )
    parser.add_argument("--block", type=int, default=100, help="episodes per block (default 100)")


def run(args: argparse.Namespace) -> int:
    """``warpworm compare-branches``: the blocks of every run, written to ``--out``."""
    result = compare(args.runs, args.block)
    meta = stamp(args)
    md = markdown(result, meta)
    write_report(args.out, {"branches.json": dict(**meta, **result), "branches.md": md}, indent=2)
    figure(result, args.out / "branches.png")
    print(md)
    return 0
