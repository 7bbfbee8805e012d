"""Direct (non-learning) search for muscle activations that bring the terminus to a target.

Used to show that the task's targets are reachable (``scripts/reach_targets.py``), and as a
baseline for what a controller could achieve. The objective is the terminus position at the
end of one episode (the activation held for ``duration`` seconds from rest), as in the task.

Method: a box-constrained Gauss-Newton / Broyden search over the activations A in
[0, 1]^muscles. The Jacobian d(terminus)/dA is first estimated from single-muscle activations
(one batched simulation of (muscles + 1) x ceiling levels worlds), then every iteration
solves the regularised bounded least-squares step ``min |J A - b|^2 + mu |A - A_k|^2`` with
SciPy's ``lsq_linear``, simulates all problems' candidates in one batch, and applies a
Broyden rank-one update to each problem's Jacobian. The best activation seen is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .worm import LatticeWorm, build_lattice_worm


def episode_termini(worm_kwargs: dict, activations: np.ndarray, ceilings: np.ndarray, duration: float) -> np.ndarray:
    """Terminus ``(B, 3)`` [m] after holding each row of ``activations`` for ``duration`` s from rest
    (all rows in one batched simulation); NaN rows for worlds that went non-finite."""
    activations = np.atleast_2d(activations)
    worm = build_lattice_worm(num_worlds=len(activations), **worm_kwargs)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(activations)
    control.set_force_ceilings(np.broadcast_to(ceilings, activations.shape))
    worm.solver().advance(state, control, duration)
    out = worm.terminus(state)
    out[state.nonfinite_worlds()] = np.nan
    return out


@dataclass
class ReachResult:
    """Best activation found for one target at one force-ceiling level."""

    target: np.ndarray
    ceiling: float
    activation: np.ndarray
    terminus: np.ndarray
    distance: float
    history: list[float]


def reach_targets(
    targets: np.ndarray,
    ceilings: list[float],
    *,
    worm: LatticeWorm | None = None,
    duration: float | None = None,
    iterations: int = 12,
    mu: float = 1e-10,
    dtype: str = "float32",
    device: str = "cpu",
    progress: bool = True,
) -> list[list[ReachResult]]:
    """For every force ceiling (Pa, all muscles) and target ``(T, 3)`` [m], search the activations
    that bring the terminus closest after ``duration`` (default: the worm's episode duration).

    Returns ``results[c][t]`` for ceiling c and target t.
    """
    worm = worm or build_lattice_worm()
    duration = worm.config.episode_duration if duration is None else float(duration)
    kw = dict(config=worm.config, dtype=dtype, device=device)
    M = worm.muscle_count
    targets = np.atleast_2d(np.asarray(targets, dtype=float))
    # Jacobians from single-muscle activations: every ceiling level's probes in one batch
    probes = np.vstack([np.zeros(M), np.eye(M)])
    C = len(ceilings)
    out = episode_termini(
        kw, np.tile(probes, (C, 1)), np.repeat(np.asarray(ceilings, float), M + 1)[:, None] * np.ones((1, M)), duration
    ).reshape(C, M + 1, 3)
    problems = []  # (ceiling index, target index, J, A, best)
    base_by_c = []
    for ci in range(C):
        base = out[ci, 0]
        J = (out[ci, 1:] - base).T  # (3, M)
        base_by_c.append(base)
        for ti in range(len(targets)):
            problems.append(dict(c=ci, t=ti, J=J.copy(), A=np.zeros(M), y=base.copy(), best=None, history=[]))
    from scipy.optimize import lsq_linear

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=iterations, desc="reach search", unit="iter")
    for _ in range(iterations):
        cands = []
        for p in problems:
            b = targets[p["t"]] - p["y"] + p["J"] @ p["A"]
            Jr = np.vstack([p["J"], np.sqrt(mu) * np.eye(M)])
            br = np.concatenate([b, np.sqrt(mu) * p["A"]])
            cands.append(np.clip(lsq_linear(Jr, br, bounds=(0.0, 1.0)).x, 0.0, 1.0))
        cands = np.array(cands)
        lam = np.array([ceilings[p["c"]] for p in problems], dtype=float)[:, None] * np.ones((1, M))
        ys = episode_termini(kw, cands, lam, duration)  # every problem's candidate in one batch
        for p, a, y in zip(problems, cands, ys):
            if not np.all(np.isfinite(y)):
                p["history"].append(float("nan"))
                continue
            da, dy = a - p["A"], y - p["y"]
            if np.dot(da, da) > 1e-14:
                p["J"] += np.outer(dy - p["J"] @ da, da) / np.dot(da, da)
            p["A"], p["y"] = a, y
            dist = float(np.linalg.norm(y - targets[p["t"]]))
            p["history"].append(dist)
            if p["best"] is None or dist < p["best"][2]:
                p["best"] = (a.copy(), y.copy(), dist)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(worst_best_mm=1e3 * max(p["best"][2] if p["best"] else np.inf for p in problems))
    if bar is not None:
        bar.close()
    results = [[None] * len(targets) for _ in ceilings]
    for p in problems:
        a, y, dist = p["best"] if p["best"] else (np.zeros(M), base_by_c[p["c"]], float("nan"))
        results[p["c"]][p["t"]] = ReachResult(targets[p["t"]], ceilings[p["c"]], a, y, dist, p["history"])
    return results


__all__ = ["ReachResult", "episode_termini", "reach_targets"]
