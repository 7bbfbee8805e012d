"""What a run ran on: the machine, its CPU model, the GPU and the versions of the packages that
decide its numbers. float32 PPO amplifies rounding, and rounding depends on the CPU's BLAS kernels
and the GPU, so two runs of one command on two machines may part; this record says which machine
made which numbers."""

from __future__ import annotations

import importlib
import os
import platform

PACKAGES = {
    "warp-lang": "warp",
    "torch": "torch",
    "numpy": "numpy",
    "stable-baselines3": "stable_baselines3",
    "gymnasium": "gymnasium",
}
"""Package name -> module whose imported version is recorded (the one that ran, even where an
environment holds two installs of a package)."""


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
    """A JSON-ready record: machine, CPU model and cores, Python, the imported versions of the
    :data:`PACKAGES` (None where one is not installed) and, for a CUDA ``device``, the GPU's name."""
    versions = {}
    for name, module in PACKAGES.items():
        try:
            mod = importlib.import_module(module)
        except ImportError:
            versions[name] = None
            continue
        versions[name] = mod.config.version if module == "warp" else getattr(mod, "__version__", None)
    out = dict(
        machine=f"{platform.machine()} {platform.system()}",
        cpu=cpu_model(),
        cpu_cores=os.cpu_count() or 1,
        python=platform.python_version(),
        packages=versions,
    )
    if str(device).startswith("cuda"):
        import warp as wp

        out["gpu"] = wp.get_device(str(device)).name
    return out


def host_words(host: dict) -> str:
    """One line for a results page: GPU (if any), CPU model and cores, Python and the package
    versions of a :func:`describe_host` record, e.g. ``AMD EPYC 7B13, 2 CPU cores (x86_64 Linux);
    Python 3.11.7; warp-lang 1.20.1, torch 2.13.0+cpu, ...``."""
    cpu = host.get("cpu") or "unknown CPU"
    words = f"{cpu}, {host['cpu_cores']} CPU cores ({host['machine']})"
    if host.get("gpu"):
        words = f"{host['gpu']}; {words}"
    packages = ", ".join(f"{k} {v}" for k, v in host["packages"].items() if v is not None)
    return f"{words}; Python {host['python']}; {packages}"


__all__ = ["PACKAGES", "cpu_model", "describe_host", "host_words"]
