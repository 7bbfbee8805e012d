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


# The batched learner's first rollout (before any update) against SB3's, on the same seeds and random
# streams: the same numbers to float32 rounding. Bit for bit where the CPU's BLAS gives a batched
# matmul over views of one (N, P) tensor the rounding of one agent's own matmul (as on the x86-64 CPU
# of the batched-learner numbers in docs/study.md). On an AMD EPYC CPU with AVX2 (torch 2.13.0+cpu)
# they part by one float32 ulp in a few activations: the policy's 64 -> 42 action layer for N >= 3
# agents, and for N = 1 in one of `warpworm train`'s first two episodes.
FIRST_ROLLOUT_ATOL = 2e-6  # activations in [0, 1]: a few float32 ulps of 1


def assert_first_rollout_matches(actions, reference, rewards, reference_rewards) -> None:
    """Actions (activations) within :data:`FIRST_ROLLOUT_ATOL` of SB3's, rewards within float32
    rounding of the episode they lead to (relative 1e-5)."""
    np.testing.assert_allclose(actions, reference, rtol=0, atol=FIRST_ROLLOUT_ATOL)
    np.testing.assert_allclose(rewards, reference_rewards, rtol=1e-5, atol=1e-9)


def tip(state) -> np.ndarray:
    """Last node of every world, (W, 3), float64."""
    return state.positions()[:, -1].astype(np.float64)


@pytest.fixture(scope="session")
def pyelastica_reference():
    """``get(name)``: PyElastica 1.0's final node positions for cross-check case ``name``
    (``warpworm.reference.pyelastica_cross_check``), computed once per test run. Where PyElastica is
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
