"""Demonstration jobs of the command line: `warpworm worm` and `warpworm demo`.

- :func:`run_worm_demo` (``warpworm worm``): the 42-muscle lattice worm under several named
  activation patterns, one world each in one batched simulation, held for one episode.
- :func:`run_demo` (``warpworm demo``): a batch of clamped cantilevers, each world with its own
  tip force, relaxed to equilibrium and compared with beam theory.
"""

from __future__ import annotations

import time

import numpy as np

from .validation import Cantilever

#: Largest lateral tip force [N]; world w of W gets (w + 1) / W of it.
MAX_TIP_FORCE = 1e-4
#: Simulated time [s]: about 5 first-mode periods, critically damped.
DURATION = 4.0


def run_demo(
    *,
    worlds: int = 4,
    device: str = "cpu",
    dtype: str = "float64",
    progress: bool = True,
    rod: Cantilever | None = None,
) -> list[dict]:
    """Run the demo on ``rod`` (default :class:`~warpworm.validation.Cantilever`: 0.2 m, 40
    elements, r 5 mm, E 1 MPa, rho 1000 kg/m^3, dt 5e-5 s); returns one row per world."""
    rod = rod or Cantilever()
    model, solver, state, control = rod.build(
        num_worlds=worlds, device=device, dtype=dtype, damping=rod.critical_damping()
    )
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
        rows.append(
            dict(
                world=w,
                force=F,
                deflection=float(tips[w]),
                theory=theory,
                error=float(tips[w] / theory - 1),
                nonfinite=bool(nonfinite[w]),
            )
        )
    print(
        f"{worlds} cantilevers ({rod.elements} elements, {dtype}, {model.device}): {substeps} substeps of "
        f"{rod.dt} s in {wall:.2f} s wall ({wall / substeps * 1e6:.1f} us/substep)"
    )
    print("| world | tip force [N] | deflection [mm] | beam theory [mm] | error |")
    print("|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['world']} | {r['force']:.3g} | {r['deflection'] * 1e3:.5f} | {r['theory'] * 1e3:.5f} | "
            f"{r['error'] * 100:+.3f}% |"
        )
    return rows


DEFAULT_PATTERNS = ("all", "side", "level:1", "level:3", "level:6", "muscle:27", "random")


def run_worm_demo(
    *,
    patterns=DEFAULT_PATTERNS,
    ceiling: float | None = None,
    device: str = "cpu",
    dtype: str = "float32",
    progress: bool = True,
    seed: int = 0,
) -> list[dict]:
    """Hold each activation pattern (see :func:`warpworm.worm.named_activation`) for one episode
    (T from the worm's config) at force ceiling ``ceiling`` [Pa] (default lambda_0); print and
    return the terminus displacement, the distance to the nearest target and the largest strain."""
    from .worm import build_lattice_worm, named_activation

    patterns = list(patterns)
    worm = build_lattice_worm(num_worlds=len(patterns), device=device, dtype=dtype)
    rng = np.random.default_rng(seed)
    acts = np.stack([named_activation(worm, p, rng) for p in patterns])
    lam = worm.config.force_ceiling if ceiling is None else float(ceiling)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(acts)
    control.set_force_ceilings(np.full(acts.shape, lam))
    solver = worm.solver()
    t0 = time.perf_counter()
    substeps = solver.advance(state, control, worm.config.episode_duration, substeps_per_call=250, progress=progress)
    wall = time.perf_counter() - t0
    d = worm.terminus(state) - worm.rest_terminus
    strain = state.muscle_strains()
    bad = state.nonfinite_worlds()
    rows = []
    for w, p in enumerate(patterns):
        dist = np.linalg.norm(worm.targets - worm.terminus(state)[w], axis=1)
        rows.append(
            dict(
                pattern=p,
                displacement=d[w].tolist(),
                nearest_target=int(np.argmin(dist)) + 1,
                nearest_distance=float(dist.min()),
                max_strain=float(strain[w].max()),
                nonfinite=bool(bad[w]),
            )
        )
    print(
        f"lattice worm ({worm.muscle_count} muscles, lambda = {lam:g} Pa, {dtype}, {worm.model.device}): "
        f"{len(patterns)} worlds x {substeps} substeps of {solver.dt} s (T = {worm.config.episode_duration} s) "
        f"in {wall:.2f} s wall"
    )
    print("| pattern | terminus dx, dy, dz [mm] | nearest target | distance [mm] | max muscle strain |")
    print("|---|---|---:|---:|---:|")
    for r in rows:
        dx = ", ".join(f"{v * 1e3:+.2f}" for v in r["displacement"])
        flag = " (non-finite)" if r["nonfinite"] else ""
        print(
            f"| {r['pattern']}{flag} | {dx} | {r['nearest_target']} | {r['nearest_distance'] * 1e3:.2f} | "
            f"{r['max_strain'] * 100:.1f}% |"
        )
    return rows
