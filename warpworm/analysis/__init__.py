"""Analyses of finished studies (the folders ``warpworm study`` writes), one module per
``warpworm`` command:

- :mod:`.compare` (``warpworm compare``): studies of different muscle options, corner by corner,
  with agents paired across them by corner and seed;
- :mod:`.branch` (``warpworm branch``): a new study folder that goes on from a study's checkpoint
  with an option changed;
- :mod:`.branches` (``warpworm compare-branches``): such branches against their control, block by
  block;
- :mod:`.rankings` (``warpworm compare-rankings``): how many muscles single agents' top-k lists share;
- :mod:`.replay` (``warpworm replay``): recorded episodes replayed with ceilings and actions swapped;
- :mod:`.update_signal` (``warpworm update-signal``): what ordered each PPO update, reward tiers
  against the value net;
- :mod:`.parting` (``warpworm where-runs-part``): the first episode where two studies' runs of the
  same agents differ.

Each module has ``HELP`` (its command's line in ``warpworm --help``), ``add_arguments(parser)``
(the command's arguments) and ``run(args)`` (the command, after :mod:`warpworm.cli` has checked
its arguments); its other functions can be called on their own.
"""

from __future__ import annotations

import importlib
from types import ModuleType

VERBS = {
    "compare": "compare",
    "branch": "branch",
    "compare-branches": "branches",
    "compare-rankings": "rankings",
    "replay": "replay",
    "update-signal": "update_signal",
    "where-runs-part": "parting",
}
"""``warpworm`` command -> the module of :mod:`warpworm.analysis` that it runs."""


def module(verb: str) -> ModuleType:
    """The analysis module of the ``warpworm`` command ``verb``."""
    return importlib.import_module(f"{__name__}.{VERBS[verb]}")


__all__ = ["VERBS", "module"]
