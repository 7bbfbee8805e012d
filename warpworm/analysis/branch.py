"""Branch a finished (or stopped) study at one of its checkpoints, with a changed option, to run on.

    warpworm branch runs/adapt --at 8000 --reward-distance-unit 0.001 --out runs/adapt-sloped-8000
    warpworm study --resume --out runs/adapt-sloped-8000 --no-progress

    warpworm branch runs/adapt --at 8000 --out runs/adapt-control-8000   # the control: nothing changed
    warpworm branch runs/adapt --at 8000 --agents 2,3 --reward-distance-unit 0.001 --out runs/adapt-sloped-8000-23

What would the agents have done from episode N on had the task been different? The branch holds
the study's first N episodes (its result parts, the hub's checkpoint N with the ceilings and
previous actions, every agent's policy and optimiser saved at N, the worm config copy) and its
settings with the changes given; ``warpworm study --resume`` then continues it from N like any
stopped study. On resuming, the SB3 workers reseed each agent's random stream at the checkpoint
(seed + N) and the batched learner restores its streams from it, so the branch and a control
branched at the same N with nothing changed draw the same random numbers from N on: compare a
change against that control (the SB3 workers' source itself drew other numbers after N; a batched
study's control branch repeats the source's own episodes exactly, tested).
``branch.json`` in the branch records the source, N, the changes and the agents. The branch is
written under its folder's writer lock (:func:`warpworm.rundir.writer_lock`), its JSON files whole
or not at all.

``--agents`` branches some of the study's agents (numbers as in its ``study.json``): the branch
holds only their episodes, checkpoint and policies, and costs that share of the study to run on.
The worlds do not interact and every agent draws from its own streams, so in an SB3-worker study a
branch of some agents runs their episodes exactly as a branch of all of them would (tested). The
batched learner's agents go on from the same state with the same streams, but their numbers equal
a branch of all agents only to float rounding (a batched matrix product's rounding depends on how
many agents it holds), which the episodes then amplify: compare such a branch with a control of the
same agents branched at the same N, which it matches draw for draw.

Options that can change (the rest define the agents and stay): ``--reward-distance-unit`` (u [m] of
the reward's distance term -(n / u)^2; :func:`warpworm.task.reward.reach_reward`), ``--episodes``
(the study's new end; more than N), ``--atrophy`` / ``--no-atrophy``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
from pathlib import Path

from ..rundir import writer_lock
from ..rundir.files import write_text_atomic
from ..study import StudyConfig
from ..study.recorded import choose_agents


def pick_agents(info: dict, agents: str | None) -> list[int]:
    """Rows (into ``info["agents"]``) of the comma-separated agent numbers ``agents``, in the
    study's order (every row for None). Raises ValueError for bad, repeated or unknown numbers
    (:func:`warpworm.study.recorded.choose_agents`)."""
    return sorted(choose_agents(info, agents))


def _copy_part(src: Path, dst: Path, numbers: set[int] | None) -> None:
    """A result part, whole or with only the rows of the agents ``numbers``."""
    if numbers is None:
        shutil.copy2(src, dst)
        return
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    t = pq.read_table(src)
    pq.write_table(
        t.filter(pc.is_in(t.column("agent"), value_set=pa.array(sorted(numbers), t.column("agent").type))), dst
    )


def _copy_state(src: Path, dst: Path, rows: list[int], n_agents: int) -> None:
    """The hub's checkpoint (ceilings, previous actions, ... one row per agent) for ``rows``."""
    import numpy as np

    with np.load(src) as st:
        arrays = {k: st[k] for k in st.files}
    bad = [k for k, v in arrays.items() if v.shape[:1] != (n_agents,)]
    if bad:
        raise ValueError(f"{src}: {bad[0]} has shape {arrays[bad[0]].shape}, not one row per agent ({n_agents})")
    np.savez(dst, **{k: v[rows] for k, v in arrays.items()})


def _copy_batched(src: Path, dst: Path, rows: list[int]) -> None:
    """The batched learner's checkpoint (every agent's parameters, Adam moments, buffers and
    streams in one file) with only the agents at ``rows``."""
    import torch

    from ..learners import BatchedPPO

    sd = torch.load(src, map_location="cpu", weights_only=True)
    torch.save(BatchedPPO.select_agents(sd, rows), dst)


def _policies(source: Path, info: dict, chosen: list[dict], at: int) -> list[Path]:
    """The policies saved at episode ``at`` of the ``chosen`` agents: SB3 workers' zips, or the batched
    learner's one file of all agents."""
    learner = info.get("learner", info["config"].get("learner", "sb3"))
    agents_dir = source / "agents"
    if learner == "batched":
        return [agents_dir / f"batched_ep{at:07d}.pt"]
    return [agents_dir / f"agent{int(a['agent']):03d}_ep{at:07d}.zip" for a in chosen]


def _check_source(source: Path, at: int, out: Path, policies: list[Path]) -> list[tuple[Path, int, int]]:
    """Raise ValueError where ``source`` cannot be branched at ``at`` into ``out``; else return its
    result parts with their first and last episodes (``part-<a>-<b>``)."""
    complete = sorted(int(p.name.split("_")[1]) for p in (source / "hub").glob("complete_*"))
    if at not in complete:
        raise ValueError(
            f"{source}: no complete checkpoint at episode {at:,} "
            f"(its checkpoints: {', '.join(f'{n:,}' for n in complete) or 'none'})"
        )
    if out.exists():
        raise ValueError(f"{out} exists; branch into a new folder")
    spans = [
        (p, *(int(x) for x in p.stem.split("-")[1:3])) for p in sorted((source / "results").glob("part-*.parquet"))
    ]
    straddling = [p.name for p, a, b in spans if a < at < b]
    if straddling:
        raise ValueError(f"{source}: the result part {straddling[0]} straddles episode {at:,}")
    if (source / "shards").exists():
        raise ValueError(f"{source}: a Ray-sharded study; branch one of its shards instead")
    missing = [p.name for p in policies if not p.is_file()]
    if missing:
        raise ValueError(f"{source}: the policies saved at episode {at:,} are missing ({', '.join(missing[:3])})")
    return spans


def branch(source: Path, at: int, out: Path, changes: dict, agents: str | None = None) -> dict:
    """Copy ``source``'s first ``at`` episodes and its checkpoint ``at`` to ``out`` with the config
    ``changes`` -- of every agent, or of the comma-separated agent numbers ``agents`` -- and return what
    ``branch.json`` records. Raises ValueError (with the reason) where ``source`` has no complete
    checkpoint ``at``, a result part straddles it, ``out`` exists or ``agents`` is not the study's."""
    info = json.loads((source / "study.json").read_text())
    cfg = info["config"]
    rows = pick_agents(info, agents)
    chosen = [info["agents"][r] for r in rows]
    policies = _policies(source, info, chosen, at)
    spans = _check_source(source, at, out, policies)
    new_cfg = {**cfg, **changes}
    if agents is not None:
        new_cfg["agent_ids"] = [int(a["agent"]) for a in chosen]  # the grid's numbers
    if new_cfg["episodes"] <= at:
        raise ValueError(f"--episodes must be more than the branch point {at:,}, got {new_cfg['episodes']:,}")
    defaults = dataclasses.asdict(StudyConfig())  # a study written before an option existed ran with its default
    record = dict(
        source=str(source),
        at=at,
        changes={k: [cfg.get(k, defaults[k]), v] for k, v in changes.items()},
        agents=[int(a["agent"]) for a in chosen],
    )
    with writer_lock(out, "warpworm branch"):
        _copy_checkpoint(source, out, at, spans, rows, info, policies, agents is not None)
        write_text_atomic(out / "study.json", json.dumps({**info, "config": new_cfg, "agents": chosen}, indent=2))
        write_text_atomic(out / "branch.json", json.dumps(record, indent=2))
    return record


def _copy_checkpoint(
    source: Path, out: Path, at: int, spans: list, rows: list[int], info: dict, policies: list[Path], some: bool
) -> None:
    """Into ``out``: the result parts before ``at``, the hub's checkpoint ``at``, the policies saved
    there and the worm config copy, each of the agents at ``rows`` (all of them unless ``some``)."""
    chosen = [info["agents"][r] for r in rows]
    for sub in ("results", "hub", "agents"):
        (out / sub).mkdir(parents=True)
    numbers = {int(a["agent"]) for a in chosen} if some else None
    for p, a, b in spans:
        if b <= at:
            _copy_part(p, out / "results" / p.name, numbers)
    hub = source / "hub"
    shutil.copy2(hub / f"complete_{at:07d}", out / "hub")  # the one checkpoint the branch holds
    _copy_state(hub / f"state_{at:07d}.npz", out / "hub" / f"state_{at:07d}.npz", rows, len(info["agents"]))
    for p in policies:
        if p.suffix == ".pt" and some:
            _copy_batched(p, out / "agents" / p.name, rows)
        else:
            shutil.copy2(p, out / "agents" / p.name)
    if (source / "worm.toml").is_file():
        shutil.copy2(source / "worm.toml", out / "worm.toml")


HELP = (
    "branch a study at one of its checkpoints, with an option changed, into a new study folder to "
    "continue with warpworm study --resume"
)
"""The command's line in ``warpworm --help``."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``warpworm branch``'s arguments."""
    parser.add_argument("study", type=Path, help="the study to branch (with study.json, hub/, agents/ and results/)")
    parser.add_argument("--at", type=int, required=True, help="the checkpoint episode to branch at")
    parser.add_argument("--out", type=Path, required=True, help="the new study folder (must not exist)")
    parser.add_argument(
        "--reward-distance-unit",
        type=float,
        default=None,
        metavar="U",
        help="u [m] of the reward's distance term -(n/u)^2 from the branch point on (the paper's: 1)",
    )
    parser.add_argument(
        "--episodes", type=int, default=None, help="the study's new last episode (default: the source's)"
    )
    parser.add_argument(
        "--atrophy",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="switch atrophy on or off from the branch point on",
    )
    parser.add_argument(
        "--agents",
        default=None,
        metavar="N,N",
        help="branch only these agents (comma-separated numbers from the study's study.json; default all)",
    )


def given_changes(args: argparse.Namespace) -> dict:
    """The study config fields the flags change (those given)."""
    given = dict(reward_distance_unit=args.reward_distance_unit, episodes=args.episodes, atrophy=args.atrophy)
    return {k: v for k, v in given.items() if v is not None}


def run(args: argparse.Namespace) -> int:
    """``warpworm branch``: write the branch and say how to continue it."""
    record = branch(args.study, args.at, args.out, given_changes(args), args.agents)
    words = ", ".join(f"{k}: {a} -> {b}" for k, (a, b) in record["changes"].items()) or "nothing changed (a control)"
    some = "" if args.agents is None else f"; agents {', '.join(map(str, record['agents']))}"
    print(
        f"{args.out}: {args.study} at episode {args.at:,}{some}; {words}\n"
        f"continue it with: warpworm study --resume --out {args.out}"
    )
    return 0
