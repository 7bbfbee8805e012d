"""Position-Verlet time stepping with boundary conditions and analytic damping.

One substep of size ``dt`` is PyElastica's ``PositionVerlet`` with ``h = dt / 2``:

1. ``kinematic_half_step``:  x += h v;  Q <- exp(-h [omega]x) Q;  clamped values restored.
2. internal loads at the midpoint (:mod:`.rod`), joint and muscle forces (:mod:`.joints`,
   gathered per node/element here), external loads from the control.
3. ``dynamic_step``:  v += dt f / m;  omega += dt e J^-1 c;  clamped rates zeroed;
   analytic damping  v *= exp(-gamma_t dt / m),  omega *= exp(-gamma_r dt e J^-1)  (per axis,
   PyElastica's ``AnalyticalLinearDamper``); then a drift as in 1 by ``h`` -- the closing half
   step (h = dt/2), or the closing and next opening half steps merged (h = dt).

Both kernels are launched over elements, ``dim=(num_worlds, elements_per_world)``; element
``e`` owns its start node and, if it is the last element of its rod, the end node too, so
every node and element is written by exactly one thread (no atomics, no races).
"""


import functools
from types import SimpleNamespace

import warp as wp

from .linalg import linalg_funcs


@functools.cache
def integrate_kernels(dtype) -> SimpleNamespace:
    """The integrator kernels for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    rotate = la.rotate

    @wp.func
    def drift_node(x_rest: wp.array(dtype=vec3), n: wp.int32, x: vec3, v: vec3, h: scalar, clamped: wp.int32):
        """x + h v, or the clamped rest position (read only for clamped nodes)."""
        if clamped != 0:
            return x_rest[n]
        return x + h * v

    @wp.func
    def drift_element(Q_rest: wp.array(dtype=mat33), j: wp.int32, Q: mat33, om: vec3, h: scalar, clamped: wp.int32):
        """exp(-h [om]x) Q, or the clamped rest frame (read only for clamped elements)."""
        if clamped != 0:
            return Q_rest[j]
        return rotate(Q, om, h)

    @wp.kernel(enable_backward=False, module=la.module)
    def kinematic_half_step(
        h: scalar,
        elem_node0: wp.array(dtype=wp.int32),
        elem_vor_next: wp.array(dtype=wp.int32),
        node_clamped: wp.array(dtype=wp.int32),
        elem_clamped: wp.array(dtype=wp.int32),
        x_rest: wp.array(dtype=vec3),
        Q_rest: wp.array(dtype=mat33),
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
    ):
        """x += h v and Q <- exp(-h [omega]x) Q, then clamped nodes/elements restored."""
        w, j = wp.tid()
        n = elem_node0[j]
        x[w, n] = drift_node(x_rest, n, x[w, n], v[w, n], h, node_clamped[n])
        if elem_vor_next[j] < 0:
            x[w, n + 1] = drift_node(x_rest, n + 1, x[w, n + 1], v[w, n + 1], h, node_clamped[n + 1])
        Q[w, j] = drift_element(Q_rest, j, Q[w, j], omega[w, j], h, elem_clamped[j])

    @wp.func
    def gathered_pair_force(offsets: wp.array(dtype=wp.int32), items: wp.array(dtype=wp.int32),
                            pair_force: wp.array2d(dtype=vec3), w: wp.int32, n: wp.int32):
        """Sum of the pair forces on node ``n``: +F for items ``2p`` (node a), -F for ``2p + 1``."""
        f = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        for i in range(offsets[n], offsets[n + 1]):
            item = items[i]
            if item % 2 == 0:
                f = f + pair_force[w, item // 2]
            else:
                f = f - pair_force[w, item // 2]
        return f

    @wp.func
    def gathered_couple(offsets: wp.array(dtype=wp.int32), items: wp.array(dtype=wp.int32),
                        couple_a: wp.array2d(dtype=vec3), couple_b: wp.array2d(dtype=vec3),
                        w: wp.int32, j: wp.int32):
        """Sum of the element-pair couples on element ``j`` (items ``2s`` side a, ``2s + 1`` side b)."""
        c = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        for i in range(offsets[j], offsets[j + 1]):
            item = items[i]
            if item % 2 == 0:
                c = c + couple_a[w, item // 2]
            else:
                c = c + couple_b[w, item // 2]
        return c

    @wp.func
    def kick_node(
        f: vec3, v: vec3, x: vec3, mass: scalar, damp: scalar, dt: scalar, h: scalar,
        clamped: wp.int32, x_rest: wp.array(dtype=vec3), n: wp.int32,
    ):
        """Return the new (v, x) of one node: kick, clamp, damp, drift, clamp."""
        v_new = v + dt * (f / mass)
        if clamped != 0:
            v_new = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        v_new = v_new * damp
        return v_new, drift_node(x_rest, n, x, v_new, h, clamped)

    def make_dynamic_step(with_pairs: bool, with_springs: bool):
        """``dynamic_step`` with the joint/muscle force gather and the rotational-spring couple
        gather compiled in only when the model has them (each costs ~13% of a rod-only substep on
        the CPU)."""

        @wp.func
        def end_force(node_force_ext: wp.array2d(dtype=vec3), stress: vec3, offsets: wp.array(dtype=wp.int32),
                      items: wp.array(dtype=wp.int32), pair_force: wp.array2d(dtype=vec3), w: wp.int32, m: wp.int32):
            f = node_force_ext[w, m] - stress
            if wp.static(with_pairs):
                f = f + gathered_pair_force(offsets, items, pair_force, w, m)
            return f

        @wp.kernel(enable_backward=False, module=la.module)
        def dynamic_step(
            dt: scalar,
            h: scalar,
            elem_node0: wp.array(dtype=wp.int32),
            elem_vor_prev: wp.array(dtype=wp.int32),
            elem_vor_next: wp.array(dtype=wp.int32),
            node_mass: wp.array(dtype=scalar),
            node_damp_factor: wp.array(dtype=scalar),
            node_clamped: wp.array(dtype=wp.int32),
            x_rest: wp.array(dtype=vec3),
            inv_inertia_diag: wp.array(dtype=vec3),
            elem_damp_rate: wp.array(dtype=vec3),
            elem_clamped: wp.array(dtype=wp.int32),
            Q_rest: wp.array(dtype=mat33),
            node_force_ext: wp.array2d(dtype=vec3),
            elem_couple_ext: wp.array2d(dtype=vec3),
            node_pair_offsets: wp.array(dtype=wp.int32),
            node_pair_items: wp.array(dtype=wp.int32),
            pair_force: wp.array2d(dtype=vec3),
            elem_spring_offsets: wp.array(dtype=wp.int32),
            elem_spring_items: wp.array(dtype=wp.int32),
            spring_couple_a: wp.array2d(dtype=vec3),
            spring_couple_b: wp.array2d(dtype=vec3),
            elem_stress: wp.array2d(dtype=vec3),
            elem_couple: wp.array2d(dtype=vec3),
            elem_dilatation: wp.array2d(dtype=scalar),
            vor_bend: wp.array2d(dtype=vec3),
            vor_twist: wp.array2d(dtype=vec3),
            x: wp.array2d(dtype=vec3),
            v: wp.array2d(dtype=vec3),
            Q: wp.array2d(dtype=mat33),
            omega: wp.array2d(dtype=vec3),
        ):
            """Kick (v, omega) by the loads, clamp rates, damp, then the closing half drift.

            ``node_damp_factor`` is exp(-gamma_t dt / m) per node; ``elem_damp_rate`` is
            -gamma_r dt J^-1 per element axis (the factor is exp(e * rate)).
            """
            w, j = wp.tid()
            vp = elem_vor_prev[j]
            vn = elem_vor_next[j]
            n = elem_node0[j]
            zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))

            # nodes: f = Delta[Q^T n / e] + external + joints/muscles
            stress = elem_stress[w, j]
            f = stress + node_force_ext[w, n]
            if wp.static(with_pairs):
                f = f + gathered_pair_force(node_pair_offsets, node_pair_items, pair_force, w, n)
            if vp >= 0:
                f = f - elem_stress[w, j - 1]
            vn_new, xn_new = kick_node(
                f, v[w, n], x[w, n], node_mass[n], node_damp_factor[n], dt, h, node_clamped[n], x_rest, n
            )
            v[w, n] = vn_new
            x[w, n] = xn_new
            if vn < 0:
                m = n + 1
                v_end, x_end = kick_node(
                    node_force_ext[w, m] - stress + gathered_pair_force(node_pair_offsets, node_pair_items, pair_force, w, m),
                    v[w, m], x[w, m], node_mass[m], node_damp_factor[m],
                    dt, h, node_clamped[m], x_rest, m,
                )
                v[w, m] = v_end
                x[w, m] = x_end

            # element: c = Delta[tau / eps^3] + A[(kappa x tau) D_hat / eps^3] + element couple + external
            bend = zero
            twist = zero
            if vn >= 0:
                bend = vor_bend[w, vn]
                twist = vor_twist[w, vn]
            if vp >= 0:
                bend = bend - vor_bend[w, vp]
                twist = twist + vor_twist[w, vp]
            c = bend + scalar(0.5) * twist + elem_couple[w, j] + elem_couple_ext[w, j]
            if wp.static(with_springs):
                c = c + gathered_couple(elem_spring_offsets, elem_spring_items, spring_couple_a, spring_couple_b, w, j)
            e = elem_dilatation[w, j]
            om = omega[w, j] + dt * (wp.cw_mul(inv_inertia_diag[j], c) * e)
            if elem_clamped[j] != 0:
                om = zero
            rate = elem_damp_rate[j] * e
            om = wp.cw_mul(om, vec3(wp.exp(rate[0]), wp.exp(rate[1]), wp.exp(rate[2])))
            omega[w, j] = om
            Q[w, j] = drift_element(Q_rest, j, Q[w, j], om, h, elem_clamped[j])

        return dynamic_step

    dynamic_steps = {(p, q): make_dynamic_step(p, q) for p in (False, True) for q in (False, True)}
    return SimpleNamespace(kinematic_half_step=kinematic_half_step, dynamic_steps=dynamic_steps,
                           dynamic_step=dynamic_steps[(True, True)])
