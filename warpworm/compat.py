"""What warpworm needs from Warp that differs between the releases it supports, in one place.

warpworm runs on warp-lang 1.17 (PyPI's last CUDA 12 build: V100 / sm_70 and R545-R579 drivers)
through the current release (CUDA 13, sm_75 and newer). The differences it meets:

- ``@wp.kernel(launch_bounds=...)``: the episode kernel caps its registers for its block size with
  it where Warp has it (1.17 and later do);
- the CUDA toolkit Warp's NVRTC belongs to decides which GPU architectures can be targeted
  (:func:`cuda_toolkit_version`: CUDA 13 dropped sm_70).
"""

from __future__ import annotations

import inspect

import warp as wp


def warp_version() -> tuple[int, ...]:
    """Warp's version as a tuple of integers, e.g. ``(1, 17, 0)``."""
    return tuple(int(part) for part in wp.__version__.split(".")[:3] if part.isdigit())


def cuda_toolkit_version() -> tuple[int, int]:
    """(major, minor) of the CUDA toolkit Warp was built with (its NVRTC compiles the kernels)."""
    wp.init()
    from warp._src import context  # Warp >= 1.10 keeps its runtime here

    return tuple(context.runtime.toolkit_version)


def kernel_launch_bounds_supported() -> bool:
    """Whether ``@wp.kernel`` takes ``launch_bounds`` (the register cap for a block size)."""
    return "launch_bounds" in inspect.signature(wp.kernel).parameters


__all__ = ["cuda_toolkit_version", "kernel_launch_bounds_supported", "warp_version"]
