"""What a ``--resume`` may change: every setting of a run (:class:`~warpworm.training.RunConfig`) and
of a study (:class:`~warpworm.study.StudyConfig`), classified here and nowhere else.

*Experiment-defining* settings make the run the experiment it is (the task, the worm, the learner
and its seeds, the precision); a resume continues the same experiment, so it keeps them, and a
value given for one that differs from the stored ``run.json`` / ``study.json`` is refused, naming
each field with both values. *Changeable* settings say how far to go and where to run (episodes,
checkpoint and record intervals, devices, threads, worker processes); a resume takes the new value,
writes it into the stored settings and records the change in ``history.jsonl``.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import socket
from pathlib import Path

from .errors import ResumeMismatch

EXPERIMENT = {
    "RunConfig": (
        "task",
        "corner",
        "adaptive",
        "seed",
        "num_envs",
        "dtype",
        "control_steps",
        "episode_duration",
        "normalize",
        "n_steps",
        "atrophy",
        "fatigue",
        "learner",
    ),
    "StudyConfig": (
        "corners",
        "adaptive",
        "seeds",
        "base_seed",
        "agent_ids",
        "dtype",
        "episode_duration",
        "n_steps",
        "atrophy",
        "fatigue",
        "worm_config",
        "reward_distance_unit",
        "learner",
    ),
}
"""Experiment-defining fields, per config class: a resume keeps them."""

CHANGEABLE = {
    "RunConfig": (
        "episodes",
        "checkpoint_every",
        "record_every",
        "record_formats",
        "device",
        "policy_device",
        "torch_threads",
    ),
    "StudyConfig": ("episodes", "checkpoint_every", "device", "policy_device", "workers"),
}
"""Fields a resume may change, per config class."""

FLAGS = {
    "episodes": "--episodes",
    "checkpoint_every": "--checkpoint-every",
    "record_every": "--record-every",
    "record_formats": "--record-format",
    "device": "--device",
    "policy_device": "--policy-device",
    "torch_threads": "--torch-threads",
    "workers": "--workers",
    "base_seed": "--first-seed",
}
"""Command-line spellings that are not the field's name with dashes."""


def flag(name: str) -> str:
    return FLAGS.get(name, "--" + name.replace("_", "-"))


def changeable_flags(kind: str, offered) -> str:
    """The changeable settings of ``kind`` that a command offers as flags (``offered``: field names), for its help."""
    return ", ".join(flag(n) for n in CHANGEABLE[kind] if n in offered)


def _default_episode_duration(folder: Path | None) -> float:
    """T [s] that ``episode_duration=None`` stands for: the folder's worm config (a study's
    ``worm.toml`` copy) or the bundled worm's."""
    from ..worm import LatticeWormConfig

    copy = folder / "worm.toml" if folder is not None else None
    return LatticeWormConfig.from_toml(copy if copy is not None and copy.exists() else None).episode_duration


def _same(name: str, stored, given, folder: Path | None) -> bool:
    if stored == given:
        return True
    if name == "episode_duration" and (stored is None) != (given is None):  # None: the worm config's T
        default = _default_episode_duration(folder)
        return float(default if stored is None else stored) == float(default if given is None else given)
    if name == "worm_config" and stored is not None and given is not None and folder is not None:
        copy = folder / "worm.toml"  # the study's copy of the file it was started with
        try:
            return copy.exists() and Path(given).read_bytes() == copy.read_bytes()
        except OSError:
            return False
    if isinstance(stored, (int, float)) and isinstance(given, (int, float)) and not isinstance(stored, bool):
        return float(stored) == float(given)
    return False


def _given_words(name: str, value) -> str:
    """A setting as the flag that gives it: ``--corner 3``, ``--no-adaptive``."""
    if isinstance(value, bool):
        return flag(name) if value else "--no-" + flag(name)[2:]
    if isinstance(value, list):
        return f"{flag(name)} {','.join(str(int(v)) if isinstance(v, bool) else str(v) for v in value)}"
    return f"{flag(name)} {value}"


def check_resume(cfg_class, stored: dict, given: dict, folder: Path | None = None, offered=None) -> dict:
    """The changes ``given`` (field -> value; only what the user gave) makes to the ``stored``
    settings of the folder: ``{field: (stored, given)}`` for the changeable fields that differ.

    Raises :class:`~warpworm.rundir.errors.ResumeMismatch` naming every experiment-defining field
    whose given value differs from the stored one; its message names the changeable settings among
    ``offered`` (field names; default: all of them)."""
    kind = cfg_class.__name__
    known = {f.name for f in dataclasses.fields(cfg_class)}
    unknown = sorted(set(given) - known)
    if unknown:
        raise ValueError(f"{kind} has no field {', '.join(unknown)}")
    what = "study" if kind == "StudyConfig" else "run"
    wrong = [
        f"{_given_words(n, given[n])} (the {what} has {_given_words(n, stored.get(n))})"
        for n in EXPERIMENT[kind]
        if n in given and not _same(n, stored.get(n), given[n], folder)
    ]
    if wrong:
        where = f"{folder} " if folder is not None else ""
        raise ResumeMismatch(
            f"--resume continues the same experiment, and {where}was started with other settings: {'; '.join(wrong)}. "
            f"Leave these flags out to continue it (only {changeable_flags(kind, offered or known)} may change on a "
            "resume), "
            "or start a new run in another --out"
        )
    return {n: (stored.get(n), given[n]) for n in CHANGEABLE[kind] if n in given and stored.get(n) != given[n]}


def append_history(
    folder: Path, event: str, episode: int, *, device: str, changed: dict | None = None, fell_back: dict | None = None
) -> None:
    """One line in ``folder/history.jsonl`` per start or resume: when, where (host, PID, device), from
    which episode, what a resume changed (``{field: [old, new]}``) and any checkpoint it passed over."""
    line = dict(
        event=event,
        episode=int(episode),
        time=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        host=socket.gethostname(),
        pid=os.getpid(),
        device=str(device),
    )
    if changed:
        line["changed"] = {k: list(v) for k, v in changed.items()}
    if fell_back:
        line["passed_over"] = fell_back
    with open(folder / "history.jsonl", "a") as f:
        f.write(json.dumps(line) + "\n")


def check_classified(cfg_class) -> None:
    """Every field of ``cfg_class`` is either experiment-defining or changeable, not both."""
    kind = cfg_class.__name__
    fields = {f.name for f in dataclasses.fields(cfg_class)}
    exp, chg = set(EXPERIMENT[kind]), set(CHANGEABLE[kind])
    if exp & chg or (exp | chg) != fields:
        raise AssertionError(
            f"{kind}: unclassified {sorted(fields - exp - chg)}, both {sorted(exp & chg)}, "
            f"unknown {sorted((exp | chg) - fields)}"
        )


__all__ = [
    "CHANGEABLE",
    "EXPERIMENT",
    "append_history",
    "changeable_flags",
    "check_classified",
    "check_resume",
    "flag",
]
