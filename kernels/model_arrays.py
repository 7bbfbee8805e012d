"""The model's constant arrays as three ``@wp.struct`` kernel arguments, one per part of the model.

Every world shares them (they are indexed per world's node/element/pair, see :mod:`.rod`), and every
substep kernel reads them, so they travel as three arguments instead of ~40:

- ``RodArrays``    -- nodes, elements, Voronoi points and rods: topology, rest values, stiffness,
  inertia, mass, clamps; and the analytic damping factors of the solver's dt.
- ``PairArrays``   -- node pairs (spring-damper joints, muscle tension) and muscles, with the
  per-node list of the pairs acting on each node, and the fatigue law's constants.
- ``SpringArrays`` -- element pairs (rotational springs), with the per-element list.

The host fills them from :attr:`warpworm.Model.arrays` (:func:`warpworm.solver.pack_model_arrays`).
"""

import functools
from types import SimpleNamespace

import warp as wp

from .linalg import linalg_funcs


@functools.cache
def model_structs(dtype) -> SimpleNamespace:
    """The three struct types for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33

    @wp.struct
    class RodArrays:
        elem_node0: wp.array(dtype=wp.int32)  # start node of each element (its end node is the next)
        elem_vor_prev: wp.array(dtype=wp.int32)  # Voronoi point before the element, or -1
        elem_vor_next: wp.array(dtype=wp.int32)  # Voronoi point after the element, or -1 (last of its rod)
        vor_elem: wp.array(dtype=wp.int32)  # the element before each Voronoi point
        rest_len: wp.array(dtype=scalar)  # [m]
        shear_diag: wp.array(dtype=vec3)  # diag(alpha_c G A, alpha_c G A, E A) [N]
        rest_sigma: wp.array(dtype=vec3)
        inertia_diag: wp.array(dtype=vec3)  # rho l_hat diag(I1, I2, I3) [kg m^2]
        inv_inertia_diag: wp.array(dtype=vec3)
        elem_clamped: wp.array(dtype=wp.int32)
        Q_rest: wp.array(dtype=mat33)
        rest_vor_len: wp.array(dtype=scalar)  # [m]
        bend_diag: wp.array(dtype=vec3)  # diag(E I1, E I2, G I3) [N m^2]
        rest_kappa: wp.array(dtype=vec3)  # [1/m]
        node_mass: wp.array(dtype=scalar)  # [kg]
        node_clamped: wp.array(dtype=wp.int32)
        x_rest: wp.array(dtype=vec3)  # [m]
        node_damp_factor: wp.array(dtype=scalar)  # exp(-gamma_t dt / m)
        elem_damp_rate: wp.array(dtype=vec3)  # -gamma_r dt J^-1 (the factor is exp(e * rate))
        rod_elem_start: wp.array(dtype=wp.int32)
        rod_elem_count: wp.array(dtype=wp.int32)
        rod_node_start: wp.array(dtype=wp.int32)
        rod_vor_start: wp.array(dtype=wp.int32)

    @wp.struct
    class PairArrays:
        node_a: wp.array(dtype=wp.int32)
        node_b: wp.array(dtype=wp.int32)
        stiffness: wp.array(dtype=scalar)  # [N/m]
        damping: wp.array(dtype=scalar)  # [N s/m]
        rest_offset: wp.array(dtype=vec3)  # x_b - x_a at rest [m]
        muscle: wp.array(dtype=wp.int32)  # the muscle whose tension the pair carries, or -1
        muscle_area: wp.array(dtype=scalar)  # pi r^2 [m^2]
        muscle_rest_length: wp.array(dtype=scalar)  # end-to-end chord at rest [m]
        muscle_first_pair: wp.array(dtype=wp.int32)
        muscle_node_first: wp.array(dtype=wp.int32)
        muscle_node_last: wp.array(dtype=wp.int32)
        node_offsets: wp.array(dtype=wp.int32)  # pairs acting on node n: items[offsets[n]:offsets[n+1]]
        node_items: wp.array(dtype=wp.int32)  # 2 p (node a of pair p) or 2 p + 1 (node b)
        fatigue_on: wp.int32  # 1: the tension is scaled by the muscle's capacity (:mod:`.fatigue`)
        inv_fatigue_time: scalar  # 1 / tau_f [1/s]
        inv_recovery_time: scalar  # 1 / tau_r [1/s]
        fatigue_dt: scalar  # the solver's substep [s]

    @wp.struct
    class SpringArrays:
        elem_a: wp.array(dtype=wp.int32)
        elem_b: wp.array(dtype=wp.int32)
        stiffness: wp.array(dtype=scalar)  # [N m/rad]
        damping: wp.array(dtype=scalar)  # [N m s/rad]
        rest_rotation: wp.array(dtype=mat33)
        elem_offsets: wp.array(dtype=wp.int32)  # springs acting on element j
        elem_items: wp.array(dtype=wp.int32)  # 2 s (side a of spring s) or 2 s + 1 (side b)

    return SimpleNamespace(RodArrays=RodArrays, PairArrays=PairArrays, SpringArrays=SpringArrays)


__all__ = ["model_structs"]
