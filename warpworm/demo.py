"""The embedded default job until training exists: a batch of clamped cantilevers, each world
with its own tip force, relaxed to equilibrium and compared with beam theory."""

from __future__ import annotations

import time

import numpy as np

from .validation import Cantilever

#: Largest lateral tip force [N]; world w of W gets (w + 1) / W of it.
MAX_TIP_FORCE = 1e-4
#: Simulated time [s]: about 5 first-mode periods, critically damped.
DURATION = 4.0


def run_demo(*, worlds: int = 4, device: str = "cpu", dtype: str = "float64", progress: bool = True,
             rod: Cantilever | None = None) -> list[dict]:
    """Run the demo on ``rod`` (default :class:`~warpworm.validation.Cantilever`: 0.2 m, 40
    elements, r 5 mm, E 1 MPa, rho 1000 kg/m^3, dt 5e-5 s); returns one row per world."""
    rod = rod or Cantilever()
    model, solver, state, control = rod.build(num_worlds=worlds, device=device, dtype=dtype,
                                              damping=rod.critical_damping())
    forces = np.zeros((worlds, model.node_count, 3))
    forces[:, -1, 1] = MAX_TIP_FORCE * (np.arange(worlds) + 1) / worlds
    control.set_node_forces(forces)
    t0 = time.perf_counter()
    substeps = solver.advance(state, control, DURATION, substeps_per_call=2000, progress=progress)
    wall = time.perf_counter() - t0
    tips = state.positions()[:, -1, 1].astype(np.float64)
    nonfinite = state.nonfinite_worlds()
    rows = []
    for w in range(worlds):
        F = float(forces[w, -1, 1])
        theory = rod.tip_deflection(F)
        rows.append(dict(world=w, force=F, deflection=float(tips[w]), theory=theory,
                         error=float(tips[w] / theory - 1), nonfinite=bool(nonfinite[w])))
    print(f"{worlds} cantilevers ({rod.elements} elements, {dtype}, {model.device}): {substeps} substeps of "
          f"{rod.dt} s in {wall:.2f} s wall ({wall / substeps * 1e6:.1f} us/substep)")
    print("| world | tip force [N] | deflection [mm] | beam theory [mm] | error |")
    print("|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['world']} | {r['force']:.3g} | {r['deflection'] * 1e3:.5f} | {r['theory'] * 1e3:.5f} | "
              f"{r['error'] * 100:+.3f}% |")
    return rows
