"""What the analyses share: the command line and date their reports record, writing a report's
files, an agent's identity as the reports give it, the arguments of an analysis of one study's
agents, NaN for what a plot has no value of, and the task's env rebuilt for a study's recorded
episodes (its worm, dtype and episode duration T [s])."""

from __future__ import annotations

import argparse
import datetime
import json
import shlex
from pathlib import Path

import numpy as np

from ..rundir.files import write_text_atomic


def stamp(args: argparse.Namespace) -> dict:
    """``command`` (the ``warpworm`` command line that made a report) and ``date`` (today, ISO)."""
    return dict(command="warpworm " + shlex.join(args.argv), date=datetime.date.today().isoformat())


def write_report(out: Path, files: dict, *, indent: int) -> None:
    """Write each ``{name: content}`` into the folder ``out`` (made where missing), whole or not at
    all (:func:`warpworm.rundir.files.write_text_atomic`): a str as it is, anything else as JSON
    with ``indent``; None writes no file."""
    out.mkdir(parents=True, exist_ok=True)
    for name, content in files.items():
        if content is not None:
            write_text_atomic(out / name, content if isinstance(content, str) else json.dumps(content, indent=indent))


def agent_fields(agent: dict) -> dict:
    """An agent of ``study.json`` as a report names it: its number, corner, seed and adaptive mode."""
    return dict(
        agent=int(agent["agent"]),
        corner=int(agent["corner"]),
        seed=int(agent["seed"]),
        adaptive=bool(agent["adaptive"]),
    )


def add_study_arguments(parser: argparse.ArgumentParser, holds: str, writes: str) -> None:
    """The arguments of an analysis of one study's agents: ``STUDY`` (a folder with ``holds``),
    ``--out`` (the folder it ``writes`` into) and ``--agents N,N`` (by their numbers in ``study.json``)."""
    parser.add_argument("study", type=Path, help=f"study directory (with {holds})")
    parser.add_argument("--out", type=Path, required=True, help=f"folder for {writes}")
    parser.add_argument("--agents", default=None, help="comma-separated agent numbers (default: every agent)")


def or_nan(values) -> list:
    """``values`` with None (nothing measured: no late success, an unstable replay) as NaN, for a plot."""
    return [np.nan if v is None else v for v in values]


def task_env(config: dict, corners: list[int], worm_toml: Path | None, device: str = "cpu"):
    """A non-adaptive env of the study's task (``config``: its ``study.json`` config), one world per
    entry of ``corners`` (its target), with the study's worm (``worm_toml``, None: the bundled one),
    dtype and episode duration."""
    from ..task import WormReachVectorEnv
    from ..worm import LatticeWormConfig

    return WormReachVectorEnv(
        len(corners),
        targets=corners,
        adaptive=False,
        device=device,
        dtype=config.get("dtype", "float32"),
        episode_duration=config.get("episode_duration"),
        config=LatticeWormConfig.from_toml(worm_toml) if worm_toml is not None else None,
    )
