"""warpworm: batched Cosserat-rod simulation of muscle-driven lattice worms in NVIDIA Warp.

The host side lives here (builder -> model -> solver); device code lives in
:mod:`warpworm.kernels` (the repository's top-level ``kernels/`` folder).

Quick start::

    import numpy as np
    import warpworm as ww

    b = ww.RodAssemblyBuilder()
    rod = b.add_rod(ww.straight_rod_nodes(length=0.2, elements=40),
                    radius=5e-3, density=1000.0, youngs_modulus=1e6)
    b.clamp_end(rod)
    b.add_node_force(rod, -1, [0.0, 1e-4, 0.0])
    model = b.finalize(num_worlds=4, dtype="float64", device="cpu")
    state, control = model.state(), model.control()
    solver = ww.RodSolver(model, dt=2e-5)
    solver.step(state, control, num_substeps=1000)
    print(state.positions()[:, -1])      # tip of every world, (4, 3) [m]
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


def _attach_source_kernels() -> None:
    """Make the checkout's top-level ``kernels/`` importable as ``warpworm.kernels``.

    A wheel install maps ``kernels/`` to ``warpworm/kernels`` (setuptools ``package-dir``), so
    nothing is needed there. In a source checkout -- an editable install, ``PYTHONPATH=.``, or
    Python started in the repository root, where the flat ``warpworm/`` folder shadows any
    installed mapping -- the folder sits beside this package; load it explicitly under its
    package name so every way of running from a clone sees the same module.
    """
    name = __name__ + ".kernels"
    if name in sys.modules or (Path(__file__).parent / "kernels").is_dir():
        return
    init = Path(__file__).resolve().parent.parent / "kernels" / "__init__.py"
    if not init.is_file():
        raise ImportError(f"warpworm: device code not found (expected {init})")
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(init.parent)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)


_attach_source_kernels()

from . import task  # noqa: E402, F401  (registers warpworm/LatticeWormReach-v0 with Gymnasium)
from .builder import RodAssemblyBuilder, damping_constant_protocol  # noqa: E402
from .fatigue import MuscleFatigue  # noqa: E402
from .geometry import helix_nodes, straight_rod_nodes  # noqa: E402
from .model import Control, Model, State  # noqa: E402
from .snake import build_continuum_snake  # noqa: E402
from .solver import RodSolver  # noqa: E402
from .worm import LatticeWorm, LatticeWormConfig, build_lattice_worm  # noqa: E402

__all__ = [
    "Control",
    "LatticeWorm",
    "LatticeWormConfig",
    "Model",
    "MuscleFatigue",
    "RodAssemblyBuilder",
    "build_continuum_snake",
    "damping_constant_protocol",
    "RodSolver",
    "State",
    "build_lattice_worm",
    "helix_nodes",
    "straight_rod_nodes",
]
__version__ = "0.1.0"
