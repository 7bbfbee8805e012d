"""The embedded default job until training exists: a batch of clamped cantilevers, each world
with its own tip force, relaxed to equilibrium and compared with beam theory."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .builder import ALPHA_C, RodAssemblyBuilder
from .geometry import straight_rod_nodes
from .solver import RodSolver


@dataclass
class CantileverDemo:
    """Defaults of ``warpworm demo`` (SI units)."""

    length: float = 0.2
    """Rod length [m]."""
    elements: int = 40
    """Elements per rod."""
    radius: float = 5e-3
    """Cross-section radius [m]."""
    density: float = 1000.0
    """Density [kg/m^3]."""
    youngs_modulus: float = 1e6
    """Young's modulus [Pa] (shear modulus E/3, Poisson 0.5)."""
    max_tip_force: float = 1e-4
    """Largest lateral tip force [N]; world w gets (w + 1) / W of it."""
    dt: float = 5e-5
    """Substep [s]."""
    duration: float = 4.0
    """Simulated time [s] (about 5 first-mode periods, critically damped)."""


def run_demo(*, worlds: int = 4, device: str = "cpu", dtype: str = "float64", progress: bool = True,
             cfg: CantileverDemo | None = None) -> list[dict]:
    """Run the demo; returns one row per world (force, simulated and theoretical deflection)."""
    cfg = cfg or CantileverDemo()
    lh = cfg.length / cfg.elements
    area, inertia = math.pi * cfg.radius**2, math.pi * cfg.radius**4 / 4
    E, G = cfg.youngs_modulus, cfg.youngs_modulus / 3
    span = cfg.length - lh / 2  # built-in end at the clamped element's centre (tests/test_statics.py)
    omega1 = 1.8751**2 * math.sqrt(E * inertia / (cfg.density * area * span**4))
    b = RodAssemblyBuilder()
    rod = b.add_rod(straight_rod_nodes(cfg.length, cfg.elements), radius=cfg.radius, density=cfg.density,
                    youngs_modulus=E, damping=2 * omega1 * cfg.density * area * lh)
    b.clamp_end(rod)
    model = b.finalize(num_worlds=worlds, device=device, dtype=dtype)
    state, control = model.state(), model.control()
    forces = np.zeros((worlds, model.node_count, 3))
    forces[:, -1, 1] = cfg.max_tip_force * (np.arange(worlds) + 1) / worlds
    control.set_node_forces(forces)
    solver = RodSolver(model, dt=cfg.dt)
    t0 = time.perf_counter()
    substeps = solver.advance(state, control, cfg.duration, substeps_per_call=2000, progress=progress)
    wall = time.perf_counter() - t0
    tips = state.positions()[:, -1, 1].astype(np.float64)
    rows = []
    for w in range(worlds):
        F = float(forces[w, -1, 1])
        theory = F * span**3 / (3 * E * inertia) + F * span / (ALPHA_C * G * area)
        rows.append(dict(world=w, force=F, deflection=float(tips[w]), theory=theory,
                         error=float(tips[w] / theory - 1), nonfinite=bool(state.nonfinite_worlds()[w])))
    print(f"{worlds} cantilevers ({cfg.elements} elements, {dtype}, {model.device}): {substeps} substeps of "
          f"{cfg.dt} s in {wall:.2f} s wall ({wall / substeps * 1e6:.1f} us/substep)")
    print("| world | tip force [N] | deflection [mm] | beam theory [mm] | error |")
    print("|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['world']} | {r['force']:.3g} | {r['deflection'] * 1e3:.5f} | {r['theory'] * 1e3:.5f} | "
              f"{r['error'] * 100:+.3f}% |")
    return rows
