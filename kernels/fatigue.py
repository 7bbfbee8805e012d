"""Muscle fatigue: a per-world, per-muscle capacity f in (0, 1] that scales the muscle's tension,
F = A f lambda pi r^2, and evolves within every substep by

    df/dt = -A f / tau_f + (1 - A) (1 - f) / tau_r

(activation A in [0, 1], fatigue time tau_f and recovery time tau_r in s). A is held over a
``RodSolver.step`` call, so over any interval t of constant A the law has the closed form

    f(t) = f_inf + (f_0 - f_inf) exp(-r t),   r = A / tau_f + (1 - A) / tau_r,   f_inf = (1 - A) / (tau_r r)

which :func:`capacity_after` evaluates; the kernels use it for the substep (t = dt, the capacity
stored at whole substeps) and for the substep's midpoint, where the loads are evaluated
(t = dt / 2). The substep update is therefore exact for constant A, with no time-step error, and
so is the rest between episodes (A = 0 over the rest interval: f recovers toward 1 with tau_r).

The capacity is read by the muscle tension in :func:`.joints.pair_load` and advanced by
``advance_capacity`` (the passes and the per-rod path, one thread per world and muscle) or inside
the episode kernel (:mod:`.block_episode`): the same ``@wp.func`` in every path. With fatigue off
(``PairArrays.fatigue_on == 0``) the tension is not touched and nothing is launched.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .linalg import linalg_funcs
from .model_arrays import model_structs


@functools.cache
def fatigue_kernels(dtype) -> SimpleNamespace:
    """The fatigue functions and kernels for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar = la.scalar
    PairArrays = model_structs(dtype).PairArrays

    @wp.func
    def capacity_after(f0: scalar, activation: scalar, inv_fatigue_time: scalar, inv_recovery_time: scalar, t: scalar):
        """The capacity [-] after t seconds at constant activation from capacity f0 (closed form)."""
        rest = scalar(1.0) - activation
        rate = activation * inv_fatigue_time + rest * inv_recovery_time  # > 0: both times are finite
        f_inf = rest * inv_recovery_time / rate
        return f_inf + (f0 - f_inf) * wp.exp(-rate * t)

    @wp.kernel(enable_backward=False, module=la.module)
    def advance_capacity(
        pairs: PairArrays,
        activation: wp.array2d(dtype=scalar),
        capacity: wp.array2d(dtype=scalar),
    ):
        """One substep (``pairs.fatigue_dt``) of the fatigue law for every world and muscle."""
        w, m = wp.tid()
        capacity[w, m] = capacity_after(
            capacity[w, m], activation[w, m], pairs.inv_fatigue_time, pairs.inv_recovery_time, pairs.fatigue_dt
        )

    @wp.kernel(enable_backward=False, module=la.module)
    def rest_capacity(
        mask: wp.array(dtype=wp.int32),
        rest_time: scalar,
        inv_recovery_time: scalar,
        capacity: wp.array2d(dtype=scalar),
    ):
        """Recovery over ``rest_time`` seconds at rest (A = 0) of every muscle of the worlds with
        ``mask[w] != 0``: f <- 1 - (1 - f) exp(-rest_time / tau_r)."""
        w, m = wp.tid()
        if mask[w] == 0:
            return
        capacity[w, m] = capacity_after(capacity[w, m], scalar(0.0), scalar(0.0), inv_recovery_time, rest_time)

    return SimpleNamespace(
        capacity_after=capacity_after, advance_capacity=advance_capacity, rest_capacity=rest_capacity
    )


__all__ = ["fatigue_kernels"]
