"""Shared fixtures: every kernel test runs on each device present (CPU always, CUDA if any)."""

import numpy as np
import pytest
import warp as wp

wp.config.quiet = True
wp.init()


def _devices() -> list[str]:
    return ["cpu"] + [str(d) for d in wp.get_cuda_devices()]


@pytest.fixture(params=_devices())
def device(request) -> str:
    return request.param


@pytest.fixture(params=["float64", "float32"])
def dtype(request) -> str:
    return request.param


def tip(state) -> np.ndarray:
    """Last node of every world, (W, 3), float64."""
    return state.positions()[:, -1].astype(np.float64)
