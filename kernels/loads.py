"""The fused per-substep load pass: element loads, Voronoi (bend/twist) loads and node-pair forces
(joints, muscles) of every world in ONE launch over ``(num_worlds, max(elements, pairs))``.

Thread ``i`` of world ``w`` computes element ``i`` (if ``i < elements``) and, when element ``i``
has a successor in its rod, the Voronoi point between them -- recomputing the successor's length
from its nodes rather than reading it back, so no intermediate array and no second pass is
needed -- and pair ``i`` (if ``i < pairs``). The arithmetic is exactly that of the separate
passes (:mod:`.rod`, :mod:`.joints`); fusing saves two launches and one pass over the state per
substep (see ``scripts/bench_worm.py``).

The unfused passes (``element_loads`` -> ``voronoi_loads`` -> ``pair_forces``) give bitwise the
same result; the solver picks per device whichever measured faster (``RodSolver(fused_loads=...)``).
"""


import functools
from types import SimpleNamespace

import warp as wp

from .joints import joint_kernels
from .linalg import linalg_funcs
from .rod import rod_kernels


@functools.cache
def load_kernels(dtype) -> SimpleNamespace:
    """The fused load kernel for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    rod, joints = rod_kernels(dtype), joint_kernels(dtype)
    element_load, voronoi_load, element_length = rod.element_load, rod.voronoi_load, rod.element_length
    pair_force = joints.pair_force

    @wp.kernel(enable_backward=False, module=la.module)
    def substep_loads(
        element_count: wp.int32,
        pair_count: wp.int32,
        elem_node0: wp.array(dtype=wp.int32),
        elem_vor_next: wp.array(dtype=wp.int32),
        rest_len: wp.array(dtype=scalar),
        shear_diag: wp.array(dtype=vec3),
        rest_sigma: wp.array(dtype=vec3),
        inertia_diag: wp.array(dtype=vec3),
        rest_vor_len: wp.array(dtype=scalar),
        bend_diag: wp.array(dtype=vec3),
        rest_kappa: wp.array(dtype=vec3),
        pair_node_a: wp.array(dtype=wp.int32),
        pair_node_b: wp.array(dtype=wp.int32),
        pair_stiffness: wp.array(dtype=scalar),
        pair_damping: wp.array(dtype=scalar),
        pair_rest_offset: wp.array(dtype=vec3),
        pair_muscle: wp.array(dtype=wp.int32),
        muscle_area: wp.array(dtype=scalar),
        muscle_rest_length: wp.array(dtype=scalar),
        muscle_first_pair: wp.array(dtype=wp.int32),
        muscle_node_first: wp.array(dtype=wp.int32),
        muscle_node_last: wp.array(dtype=wp.int32),
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
        activation: wp.array2d(dtype=scalar),
        force_ceiling: wp.array2d(dtype=scalar),
        # outputs
        elem_stress: wp.array2d(dtype=vec3),
        elem_couple: wp.array2d(dtype=vec3),
        elem_dilatation: wp.array2d(dtype=scalar),
        vor_bend: wp.array2d(dtype=vec3),
        vor_twist: wp.array2d(dtype=vec3),
        pair_force_out: wp.array2d(dtype=vec3),
        muscle_strain_max: wp.array2d(dtype=scalar),
    ):
        w, i = wp.tid()
        if i < element_count:
            l = element_load(w, i, elem_node0, rest_len, shear_diag, rest_sigma, inertia_diag, x, v, Q, omega,
                             elem_stress, elem_couple, elem_dilatation)
            k = elem_vor_next[i]
            if k >= 0:
                l_next = element_length(x, w, elem_node0[i] + 1)
                voronoi_load(w, k, i, l, l_next, rest_vor_len, bend_diag, rest_kappa, Q, vor_bend, vor_twist)
        if i < pair_count:
            pair_force(w, i, pair_node_a, pair_node_b, pair_stiffness, pair_damping, pair_rest_offset, pair_muscle,
                       muscle_area, muscle_rest_length, muscle_first_pair, muscle_node_first, muscle_node_last,
                       x, v, activation, force_ceiling, pair_force_out, muscle_strain_max)

    @wp.kernel(enable_backward=False, module=la.module)
    def element_loads(
        elem_node0: wp.array(dtype=wp.int32),
        rest_len: wp.array(dtype=scalar),
        shear_diag: wp.array(dtype=vec3),
        rest_sigma: wp.array(dtype=vec3),
        inertia_diag: wp.array(dtype=vec3),
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
        elem_stress: wp.array2d(dtype=vec3),
        elem_couple: wp.array2d(dtype=vec3),
        elem_dilatation: wp.array2d(dtype=scalar),
        elem_length: wp.array2d(dtype=scalar),
    ):
        """Unfused pass 1 of 3: element loads, storing each element's length for pass 2."""
        w, j = wp.tid()
        elem_length[w, j] = element_load(w, j, elem_node0, rest_len, shear_diag, rest_sigma, inertia_diag, x, v, Q,
                                         omega, elem_stress, elem_couple, elem_dilatation)

    @wp.kernel(enable_backward=False, module=la.module)
    def voronoi_loads(
        vor_elem: wp.array(dtype=wp.int32),
        rest_vor_len: wp.array(dtype=scalar),
        bend_diag: wp.array(dtype=vec3),
        rest_kappa: wp.array(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        elem_length: wp.array2d(dtype=scalar),
        vor_bend: wp.array2d(dtype=vec3),
        vor_twist: wp.array2d(dtype=vec3),
    ):
        """Unfused pass 2 of 3: Voronoi loads from the stored element lengths."""
        w, k = wp.tid()
        j = vor_elem[k]
        voronoi_load(w, k, j, elem_length[w, j], elem_length[w, j + 1], rest_vor_len, bend_diag, rest_kappa, Q,
                     vor_bend, vor_twist)

    @wp.kernel(enable_backward=False, module=la.module)
    def pair_forces(
        pair_node_a: wp.array(dtype=wp.int32),
        pair_node_b: wp.array(dtype=wp.int32),
        pair_stiffness: wp.array(dtype=scalar),
        pair_damping: wp.array(dtype=scalar),
        pair_rest_offset: wp.array(dtype=vec3),
        pair_muscle: wp.array(dtype=wp.int32),
        muscle_area: wp.array(dtype=scalar),
        muscle_rest_length: wp.array(dtype=scalar),
        muscle_first_pair: wp.array(dtype=wp.int32),
        muscle_node_first: wp.array(dtype=wp.int32),
        muscle_node_last: wp.array(dtype=wp.int32),
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        activation: wp.array2d(dtype=scalar),
        force_ceiling: wp.array2d(dtype=scalar),
        pair_force_out: wp.array2d(dtype=vec3),
        muscle_strain_max: wp.array2d(dtype=scalar),
    ):
        """Unfused pass 3 of 3: node-pair forces."""
        w, p = wp.tid()
        pair_force(w, p, pair_node_a, pair_node_b, pair_stiffness, pair_damping, pair_rest_offset, pair_muscle,
                   muscle_area, muscle_rest_length, muscle_first_pair, muscle_node_first, muscle_node_last,
                   x, v, activation, force_ceiling, pair_force_out, muscle_strain_max)

    return SimpleNamespace(substep_loads=substep_loads, element_loads=element_loads, voronoi_loads=voronoi_loads,
                           pair_forces=pair_forces)
