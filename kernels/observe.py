"""Per-world reductions over the state."""

import functools
from types import SimpleNamespace

import warp as wp

from .linalg import linalg_funcs


@functools.cache
def observe_kernels(dtype) -> SimpleNamespace:
    """Observation kernels for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    vec3, mat33 = la.vec3, la.mat33

    @wp.kernel(enable_backward=False, module=la.module)
    def flag_nonfinite(
        elem_node0: wp.array(dtype=wp.int32),
        elem_vor_next: wp.array(dtype=wp.int32),
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
        nonfinite: wp.array(dtype=wp.int32),
    ):
        """Set ``nonfinite[w] = 1`` when any x, v, Q or omega of world ``w`` is NaN/inf.

        Launched over elements; the flag is sticky (only ever set, cleared by the host).
        """
        w, j = wp.tid()
        n = elem_node0[j]
        ok = wp.isfinite(x[w, n]) and wp.isfinite(v[w, n])
        ok = ok and wp.isfinite(Q[w, j]) and wp.isfinite(omega[w, j])
        if elem_vor_next[j] < 0:
            ok = ok and wp.isfinite(x[w, n + 1]) and wp.isfinite(v[w, n + 1])
        if not ok:
            nonfinite[w] = 1

    return SimpleNamespace(flag_nonfinite=flag_nonfinite)
