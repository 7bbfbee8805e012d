"""Shared fixtures: every kernel test runs on each device present (CPU always, CUDA if any)."""

import importlib.util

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


@pytest.fixture(scope="session")
def pyelastica_reference():
    """``get(name)``: PyElastica 1.0's final node positions for cross-check case ``name``
    (``warpworm.reference.pyelastica_cross_check``), computed once per session. Where PyElastica is
    not installed (a GPU host running the CUDA variants) it is the stored PyElastica 1.0 result of
    the same case (``assets/reference/check_device.npz``); wherever PyElastica is installed, as in
    CI, the live run is used and ``test_stored_pyelastica_results_equal_a_live_run`` checks that
    the stored file still equals it."""
    from warpworm.reference import pyelastica_cross_check, stored_cross_check

    cache = {}

    def get(name: str) -> np.ndarray:
        if name not in cache:
            if importlib.util.find_spec("elastica") is None:
                cache[name] = stored_cross_check(name)
            else:
                cache[name] = pyelastica_cross_check(name)
        return cache[name]

    return get
