"""Episode bookkeeping on the device: masked per-world resets and the packed per-step readback."""

import functools
from types import SimpleNamespace

import warp as wp

from .linalg import linalg_funcs


@functools.cache
def episode_kernels(dtype) -> SimpleNamespace:
    """Episode kernels for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33

    @wp.kernel(enable_backward=False, module=la.module)
    def reset_worlds(
        mask: wp.array(dtype=wp.int32),
        x_rest: wp.array(dtype=vec3),
        Q_rest: wp.array(dtype=mat33),
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
        muscle_strain_max: wp.array2d(dtype=scalar),
        nonfinite: wp.array(dtype=wp.int32),
        time: wp.array(dtype=scalar),
    ):
        """Put every world with ``mask[w] != 0`` back at rest in its initial configuration, with a
        fresh strain record, a cleared non-finite flag and its time at 0. Launched over (worlds,
        max(nodes, elements, muscles)); worlds with mask 0 are not touched."""
        w, i = wp.tid()
        if mask[w] == 0:
            return
        zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        if i < x.shape[1]:
            x[w, i] = x_rest[i]
            v[w, i] = zero
        if i < Q.shape[1]:
            Q[w, i] = Q_rest[i]
            omega[w, i] = zero
        if i < muscle_strain_max.shape[1]:
            muscle_strain_max[w, i] = scalar(0.0)
        if i == 0:
            nonfinite[w] = 0
            time[w] = scalar(0.0)

    @wp.kernel(enable_backward=False, module=la.module)
    def pack_readback(
        junction_a: wp.array(dtype=wp.int32),
        junction_b: wp.array(dtype=wp.int32),
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        muscle_strain_max: wp.array2d(dtype=scalar),
        nonfinite: wp.array(dtype=wp.int32),
        out: wp.array2d(dtype=scalar),
    ):
        """One row per world: junction positions (J x 3) [m], junction velocities (J x 3) [m/s]
        (each the mean of its two nodes), muscle strain record (M), non-finite flag (1), so a
        step needs a single device-to-host copy. Launched over (worlds, J + M + 1)."""
        w, i = wp.tid()
        J = junction_a.shape[0]
        M = muscle_strain_max.shape[1]
        if i < J:
            a = junction_a[i]
            b = junction_b[i]
            p = scalar(0.5) * (x[w, a] + x[w, b])
            u = scalar(0.5) * (v[w, a] + v[w, b])
            for k in range(3):
                out[w, 3 * i + k] = p[k]
                out[w, 3 * J + 3 * i + k] = u[k]
        elif i < J + M:
            out[w, 6 * J + i - J] = muscle_strain_max[w, i - J]
        else:
            out[w, 6 * J + M] = scalar(nonfinite[w])

    return SimpleNamespace(reset_worlds=reset_worlds, pack_readback=pack_readback)
