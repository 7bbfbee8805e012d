"""What a run ran on: the machine, its CPU model, the GPU and the versions of the packages that
decide its numbers. float32 PPO amplifies rounding, and rounding depends on the CPU's BLAS kernels
and the GPU, so two runs of one command on two machines may part; this record says which machine
made which numbers."""

from __future__ import annotations

import os
import platform
from importlib import metadata

PACKAGES = ("warp-lang", "torch", "numpy", "stable-baselines3", "gymnasium")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`), or ''."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def describe_host(device: str = "cpu") -> dict:
    """A JSON-ready record: machine, CPU model and cores, Python, the package versions of
    :data:`PACKAGES` (None where one is not installed) and, for a CUDA ``device``, the GPU's name."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    out = dict(machine=f"{platform.machine()} {platform.system()}", cpu=cpu_model(), cpu_cores=os.cpu_count() or 1,
               python=platform.python_version(), packages=versions)
    if str(device).startswith("cuda"):
        import warp as wp

        out["gpu"] = wp.get_device(str(device)).name
    return out


__all__ = ["PACKAGES", "cpu_model", "describe_host"]
