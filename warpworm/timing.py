"""Wall-clock bookkeeping of the training loops: where a run's seconds go."""

from __future__ import annotations

import time
from contextlib import contextmanager


@contextmanager
def timed(timing: dict[str, float], key: str):
    """Add the wall-clock seconds of the ``with`` block to ``timing[key]``."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timing[key] += time.perf_counter() - t0


__all__ = ["timed"]
