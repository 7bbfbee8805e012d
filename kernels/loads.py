"""The fused per-substep load pass: element loads, Voronoi (bend/twist) loads and node-pair forces
(joints, muscles) of every world in ONE launch over ``(num_worlds, max(elements, pairs))``.

Thread ``i`` of world ``w`` computes element ``i`` (if ``i < elements``) and, when element ``i``
has a successor in its rod, the Voronoi point between them -- recomputing the successor's length
from its nodes rather than reading it back, so no intermediate array and no second pass is
needed -- and pair ``i`` (if ``i < pairs``). The arithmetic is exactly that of the separate
passes (:mod:`.rod`, :mod:`.joints`); fusing saves two launches and one pass over the state per
substep (see ``scripts/bench_worm.py``).

The unfused passes (``element_loads`` -> ``voronoi_loads`` -> ``pair_forces``) give bitwise the
same result (``RodSolver(path="passes_unfused")`` runs them, to time them apart).
"""

import functools
from types import SimpleNamespace

import warp as wp

from .joints import joint_kernels
from .linalg import linalg_funcs
from .model_arrays import model_structs
from .rod import rod_kernels


@functools.cache
def load_kernels(dtype) -> SimpleNamespace:
    """The fused load kernel for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    rod, joints = rod_kernels(dtype), joint_kernels(dtype)
    element_load, voronoi_load = rod.element_load, rod.voronoi_load
    element_and_voronoi_loads = rod.element_and_voronoi_loads
    pair_force = joints.pair_force
    structs = model_structs(dtype)
    RodArrays, PairArrays = structs.RodArrays, structs.PairArrays

    @wp.kernel(enable_backward=False, module=la.module)
    def substep_loads(
        element_count: wp.int32,
        pair_count: wp.int32,
        rods: RodArrays,
        pairs: PairArrays,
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
        capacity: wp.array2d(dtype=scalar),
    ):
        w, i = wp.tid()
        if i < element_count:
            stress, couple, e, k, bend, twist = element_and_voronoi_loads(rods, i, x[w], v[w], Q[w], omega[w])
            elem_stress[w, i] = stress
            elem_couple[w, i] = couple
            elem_dilatation[w, i] = e
            if k >= 0:
                vor_bend[w, k] = bend
                vor_twist[w, k] = twist
        if i < pair_count:
            pair_force(w, i, pairs, x, v, activation, force_ceiling, pair_force_out, muscle_strain_max, capacity)

    @wp.kernel(enable_backward=False, module=la.module)
    def element_loads(
        rods: RodArrays,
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
        elem_length[w, j] = element_load(w, j, rods, x, v, Q, omega, elem_stress, elem_couple, elem_dilatation)

    @wp.kernel(enable_backward=False, module=la.module)
    def voronoi_loads(
        rods: RodArrays,
        Q: wp.array2d(dtype=mat33),
        elem_length: wp.array2d(dtype=scalar),
        vor_bend: wp.array2d(dtype=vec3),
        vor_twist: wp.array2d(dtype=vec3),
    ):
        """Unfused pass 2 of 3: Voronoi loads from the stored element lengths."""
        w, k = wp.tid()
        j = rods.vor_elem[k]
        voronoi_load(w, k, j, elem_length[w, j], elem_length[w, j + 1], rods, Q, vor_bend, vor_twist)

    @wp.kernel(enable_backward=False, module=la.module)
    def pair_forces(
        pairs: PairArrays,
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        activation: wp.array2d(dtype=scalar),
        force_ceiling: wp.array2d(dtype=scalar),
        pair_force_out: wp.array2d(dtype=vec3),
        muscle_strain_max: wp.array2d(dtype=scalar),
        capacity: wp.array2d(dtype=scalar),
    ):
        """Unfused pass 3 of 3: node-pair forces."""
        w, p = wp.tid()
        pair_force(w, p, pairs, x, v, activation, force_ceiling, pair_force_out, muscle_strain_max, capacity)

    return SimpleNamespace(
        substep_loads=substep_loads, element_loads=element_loads, voronoi_loads=voronoi_loads, pair_forces=pair_forces
    )
