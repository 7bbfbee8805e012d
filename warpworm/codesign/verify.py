"""Verify designs: how close each one gets to each target, by the direct search of :mod:`warpworm.reach`.

For every design (a set of kept muscles) the pruned worm is built and
:func:`~warpworm.reach.reach_targets` searches, for every corner and every force ceiling (all
muscles at lambda_0, and all at the cap 2 lambda_0, the most adaptation can give), the
activations that bring the terminus closest at the end of one episode. The distance it finds is
an upper bound on the design's best reach (the search is local; the full worm's is the
reference). A design *reaches* a corner when that distance is below d = 1 mm, the task's success
radius. Identical muscle sets are searched once.

The baseline: ``subsets`` random k-subsets per k (NumPy ``default_rng(seed)``, drawn in the order
of ``ks``, each ``rng.choice(muscles, k, replace=False)``).
"""

from __future__ import annotations

import numpy as np

from ..reach import reach_targets
from ..worm import LatticeWormConfig, build_lattice_worm
from .design import Design, pruned_config


def random_designs(ks: list[int], subsets: int, total: int, seed: int) -> list[Design]:
    """``subsets`` random k-subsets of ``total`` muscles for each k (seeded; see the module docstring)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in ks:
        for n in range(subsets):
            pick = sorted(int(i) for i in rng.choice(total, size=k, replace=False))
            out.append(Design(f"random-k{k}-{n:03d}", pick, "random", subset=n))
    return out


def reach_design(
    base: LatticeWormConfig,
    muscles: list[int],
    corners: list[int],
    ceilings: list[float],
    *,
    duration: float,
    iterations: int = 12,
    dtype: str = "float32",
    device: str = "cpu",
) -> dict:
    """Direct search on the worm with only ``muscles``: per ceiling and corner the best distance
    [m] and the activation ``(k,)`` that gave it; ``distance[c][t]`` for ceiling c, corner t."""
    worm = build_lattice_worm(pruned_config(base, muscles), device=device, dtype=dtype)
    targets = worm.targets[[c - 1 for c in corners]]
    res = reach_targets(
        targets,
        ceilings,
        worm=worm,
        duration=duration,
        iterations=iterations,
        dtype=dtype,
        device=device,
        progress=False,
    )
    return dict(
        distance=[[float(r.distance) for r in row] for row in res],
        activation=[[[float(a) for a in r.activation] for r in row] for row in res],
    )


def reach_designs(
    base: LatticeWormConfig,
    designs: list[Design],
    corners: list[int],
    ceilings: list[float],
    *,
    duration: float,
    iterations: int = 12,
    dtype: str = "float32",
    device: str = "cpu",
    progress: bool = True,
) -> dict[tuple[int, ...], dict]:
    """:func:`reach_design` for every distinct muscle set of ``designs``, keyed by the sorted tuple."""
    unique = list(dict.fromkeys(tuple(d.muscles) for d in designs))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(unique), desc="direct search per design", unit="design")
    out = {}
    for muscles in unique:
        out[muscles] = reach_design(
            base, list(muscles), corners, ceilings, duration=duration, iterations=iterations, dtype=dtype, device=device
        )
        if bar is not None:
            bar.update(1)
            bar.set_postfix(k=len(muscles))
    if bar is not None:
        bar.close()
    return out


__all__ = ["random_designs", "reach_design", "reach_designs"]
