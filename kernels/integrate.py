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
from typing import Any

import warp as wp

from .array_entry import array_entry_funcs
from .linalg import linalg_funcs
from .model_arrays import model_structs
from .rod import rod_kernels


@functools.cache
def integrate_kernels(dtype) -> SimpleNamespace:
    """The integrator kernels for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    rotate, exp_near0 = la.rotate, la.exp_near0
    entry = array_entry_funcs(dtype).entry
    rod = rod_kernels(dtype)
    structs = model_structs(dtype)
    RodArrays, PairArrays, SpringArrays = structs.RodArrays, structs.PairArrays, structs.SpringArrays
    rod_element_loads, rod_voronoi_loads = rod.rod_element_loads, rod.rod_voronoi_loads

    @wp.func
    def drift_node(x_rest: wp.array(dtype=vec3), n: wp.int32, x: vec3, v: vec3, h: scalar, clamped: wp.int32):
        """x + h v, or the clamped rest position (read only for clamped nodes)."""
        if clamped != 0:
            return entry(x_rest, n)
        return x + h * v

    @wp.func
    def drift_element(Q_rest: wp.array(dtype=mat33), j: wp.int32, Q: mat33, om: vec3, h: scalar, clamped: wp.int32):
        """exp(-h [om]x) Q, or the clamped rest frame (read only for clamped elements)."""
        if clamped != 0:
            return entry(Q_rest, j)
        return rotate(Q, om, h)

    @wp.func
    def rod_node_drift(rods: RodArrays, n: wp.int32, h: scalar, x: Any, v: Any):
        """x += h v at node n, its clamp restored: the new position. ``x``, ``v``: one world's rows."""
        return drift_node(rods.x_rest, n, x[n], v[n], h, entry(rods.node_clamped, n))

    @wp.func
    def rod_element_drift(rods: RodArrays, j: wp.int32, h: scalar, Q: Any, omega: Any):
        """Q <- exp(-h [omega]x) Q of element j, its clamp restored: the new frame. ``Q``, ``omega``:
        one world's rows."""
        return drift_element(rods.Q_rest, j, Q[j], omega[j], h, entry(rods.elem_clamped, j))

    @wp.func
    def element_drift(rods: RodArrays, j: wp.int32, h: scalar, x: Any, v: Any, Q: Any, omega: Any):
        """x += h v at element j's start node (and end node, for a rod's last element) and
        Q <- exp(-h [omega]x) Q, clamps restored: returns (x_start, x_end, Q), x_end zero unless the
        element is its rod's last. ``x``, ``v``, ``Q``, ``omega``: one world's rows."""
        n = entry(rods.elem_node0, j)
        x_start = rod_node_drift(rods, n, h, x, v)
        x_end = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        if entry(rods.elem_vor_next, j) < 0:
            x_end = rod_node_drift(rods, n + 1, h, x, v)
        return x_start, x_end, rod_element_drift(rods, j, h, Q, omega)

    @wp.kernel(enable_backward=False, module=la.module)
    def kinematic_half_step(
        h: scalar,
        rods: RodArrays,
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
    ):
        """x += h v and Q <- exp(-h [omega]x) Q, then clamped nodes/elements restored."""
        w, j = wp.tid()
        x_start, x_end, Q_new = element_drift(rods, j, h, x[w], v[w], Q[w], omega[w])
        n = rods.elem_node0[j]
        x[w, n] = x_start
        if rods.elem_vor_next[j] < 0:
            x[w, n + 1] = x_end
        Q[w, j] = Q_new

    @wp.func
    def gathered_pair_force(
        offsets: wp.array(dtype=wp.int32), items: wp.array(dtype=wp.int32), pair_force: Any, n: wp.int32
    ):
        """Sum of the pair forces on node ``n``: +F for items ``2p`` (node a), -F for ``2p + 1``.
        ``pair_force`` is one world's row of pair forces: an array view or a shared-memory tile."""
        f = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        for i in range(entry(offsets, n), entry(offsets, n + 1)):
            item = entry(items, i)
            # f + F or f - F as f + (+-1) F: the same sum to the last bit (a product with +-1 is
            # exact), without a branch; items are >= 0, so the shift and the mask are // 2 and % 2
            sign = wp.where(item & 1 == 0, scalar(1.0), scalar(-1.0))
            f = f + sign * pair_force[item >> 1]
        return f

    @wp.func
    def gathered_couple(
        offsets: wp.array(dtype=wp.int32), items: wp.array(dtype=wp.int32), couple_a: Any, couple_b: Any, j: wp.int32
    ):
        """Sum of the element-pair couples on element ``j`` (items ``2s`` side a, ``2s + 1`` side b);
        ``couple_a``/``couple_b`` are one world's rows (array views or shared-memory tiles)."""
        c = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        for i in range(entry(offsets, j), entry(offsets, j + 1)):
            item = entry(items, i)
            if item & 1 == 0:  # items are >= 0: the mask and the shift are % 2 and // 2
                c = c + couple_a[item >> 1]
            else:
                c = c + couple_b[item >> 1]
        return c

    @wp.func
    def kick_node(
        f: vec3,
        v: vec3,
        x: vec3,
        inv_mass: scalar,
        damp: scalar,
        dt: scalar,
        h: scalar,
        clamped: wp.int32,
        x_rest: wp.array(dtype=vec3),
        n: wp.int32,
    ):
        """Return the new (v, x) of one node (``inv_mass``: 1 / its mass [1/kg]): kick, clamp, damp,
        drift, clamp."""
        v_new = v + dt * (f * inv_mass)
        if clamped != 0:
            v_new = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        v_new = v_new * damp
        return v_new, drift_node(x_rest, n, x, v_new, h, clamped)

    @wp.func
    def kick_element(
        c: vec3,
        om: vec3,
        e: scalar,
        inv_inertia: vec3,
        damp_rate: vec3,
        dt: scalar,
        h: scalar,
        clamped: wp.int32,
        Q: mat33,
        Q_rest: wp.array(dtype=mat33),
        j: wp.int32,
    ):
        """Return the new (omega, Q) of one element under the local couple c: kick, clamp, damp, drift."""
        om_new = om + dt * (wp.cw_mul(inv_inertia, c) * e)
        if clamped != 0:
            om_new = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        rate = damp_rate * e
        om_new = wp.cw_mul(om_new, exp_near0(rate))
        return om_new, drift_element(Q_rest, j, Q, om_new, h, clamped)

    @wp.func
    def kick_rod_node(rods: RodArrays, n: wp.int32, f: vec3, v: vec3, x: vec3, dt: scalar, h: scalar):
        """:func:`kick_node` of node n with the model's mass, damping and clamp."""
        v_new, x_new = kick_node(
            f,
            v,
            x,
            entry(rods.inv_node_mass, n),
            entry(rods.node_damp_factor, n),
            dt,
            h,
            entry(rods.node_clamped, n),
            rods.x_rest,
            n,
        )
        return v_new, x_new

    @wp.func
    def kick_rod_element(rods: RodArrays, j: wp.int32, c: vec3, om: vec3, e: scalar, Q: mat33, dt: scalar, h: scalar):
        """:func:`kick_element` of element j with the model's inertia, damping and clamp."""
        om_new, Q_new = kick_element(
            c,
            om,
            e,
            entry(rods.inv_inertia_diag, j),
            entry(rods.elem_damp_rate, j),
            dt,
            h,
            entry(rods.elem_clamped, j),
            Q,
            rods.Q_rest,
            j,
        )
        return om_new, Q_new

    @wp.func
    def element_couple_sum(
        bend_next: vec3,
        twist_next: vec3,
        bend_prev: vec3,
        twist_prev: vec3,
        has_prev: wp.bool,
        couple: vec3,
        couple_ext: vec3,
    ):
        """Delta[tau / eps^3] + A[(kappa x tau) D_hat / eps^3] + element couple + external; the
        Voronoi terms of a missing neighbour are passed as zeros (and has_prev False)."""
        bend = bend_next
        twist = twist_next
        if has_prev:
            bend = bend - bend_prev
            twist = twist + twist_prev
        return bend + scalar(0.5) * twist + couple + couple_ext

    def make_dynamic_step(with_pairs: bool, with_springs: bool):
        """``dynamic_step`` (and its per-rod CPU form ``rod_substep``) with the joint/muscle force
        gather and the rotational-spring couple gather compiled in only when the model has them
        (a model without them pays nothing for them)."""

        @wp.func
        def start_force(
            force_ext: vec3,
            stress: vec3,
            stress_prev: vec3,
            has_prev: wp.bool,
            offsets: wp.array(dtype=wp.int32),
            items: wp.array(dtype=wp.int32),
            pair_force: Any,
            n: wp.int32,
        ):
            """Force on the start node n of an element: its stress minus the previous element's
            (if any) + the external force ``force_ext`` + joints/muscles (``pair_force``: one
            world's row, an array view or a shared-memory tile)."""
            f = stress + force_ext
            if wp.static(with_pairs):
                f = f + gathered_pair_force(offsets, items, pair_force, n)
            if has_prev:
                f = f - stress_prev
            return f

        @wp.func
        def end_force(
            force_ext: vec3,
            stress: vec3,
            offsets: wp.array(dtype=wp.int32),
            items: wp.array(dtype=wp.int32),
            pair_force: Any,
            m: wp.int32,
        ):
            """Force on the end node m of a rod: minus the last element's stress + external + joints."""
            f = force_ext - stress
            if wp.static(with_pairs):
                f = f + gathered_pair_force(offsets, items, pair_force, m)
            return f

        @wp.func
        def total_couple(
            bend_next: vec3,
            twist_next: vec3,
            bend_prev: vec3,
            twist_prev: vec3,
            has_prev: wp.bool,
            couple: vec3,
            couple_ext: vec3,
            spring_offsets: wp.array(dtype=wp.int32),
            spring_items: wp.array(dtype=wp.int32),
            spring_couple_a: Any,
            spring_couple_b: Any,
            j: wp.int32,
        ):
            """The couple on element j: Voronoi bend/twist terms, its own couple, the external couple
            ``couple_ext`` and the rotational springs (one world's rows of their couples)."""
            c = element_couple_sum(bend_next, twist_next, bend_prev, twist_prev, has_prev, couple, couple_ext)
            if wp.static(with_springs):
                c = c + gathered_couple(spring_offsets, spring_items, spring_couple_a, spring_couple_b, j)
            return c

        @wp.func
        def element_couple(
            rods: RodArrays,
            springs: SpringArrays,
            j: wp.int32,
            couple_j: vec3,
            couple_ext_j: vec3,
            bend: Any,
            twist: Any,
            spring_a: Any,
            spring_b: Any,
        ):
            """:func:`total_couple` of element j with its Voronoi neighbours' bend and twist couples
            gathered from one world's rows (``bend``, ``twist``, ``spring_a``, ``spring_b``: array
            views or shared tiles); ``couple_j`` its own couple, ``couple_ext_j`` its external one."""
            zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
            vp = entry(rods.elem_vor_prev, j)
            vn = entry(rods.elem_vor_next, j)
            bend_next = zero
            twist_next = zero
            bend_prev = zero
            twist_prev = zero
            if vn >= 0:
                bend_next = bend[vn]
                twist_next = twist[vn]
            if vp >= 0:
                bend_prev = bend[vp]
                twist_prev = twist[vp]
            return total_couple(
                bend_next,
                twist_next,
                bend_prev,
                twist_prev,
                vp >= 0,
                couple_j,
                couple_ext_j,
                springs.elem_spring_offsets,
                springs.elem_spring_items,
                spring_a,
                spring_b,
                j,
            )

        @wp.func
        def node_force(
            rods: RodArrays,
            pairs: PairArrays,
            n: wp.int32,
            force_ext: Any,
            stress: Any,
            pair_force: Any,
        ):
            """The total force on node n: :func:`start_force` where it starts an element (with the
            stress of the element it ends, if any), else :func:`end_force` (a rod's end node) -- the
            same sums in the same order, ((stress + external) + pairs) - previous stress and
            (external - stress) + pairs, with the pairs gathered once for either kind of node (a
            warp that holds both kinds runs one gather, not one per kind). ``force_ext``,
            ``stress``, ``pair_force``: one world's rows."""
            j = entry(rods.node_elem_next, n)
            jp = entry(rods.node_elem_prev, n)
            s_prev = stress[wp.max(jp, 0)]  # read only where jp >= 0
            f = force_ext[n] - s_prev
            if j >= 0:
                f = stress[j] + force_ext[n]
            if wp.static(with_pairs):
                f = f + gathered_pair_force(pairs.node_pair_offsets, pairs.node_pair_items, pair_force, n)
            if j >= 0 and jp >= 0:
                f = f - s_prev
            return f

        @wp.func
        def node_kick(
            rods: RodArrays,
            pairs: PairArrays,
            n: wp.int32,
            dt: scalar,
            h: scalar,
            force_ext: Any,
            x: Any,
            v: Any,
            stress: Any,
            pair_force: Any,
        ):
            """Kick, clamp, damp and drift (by h) of node n under :func:`node_force`: the new (v, x).
            The arguments after h are one world's rows (array views or shared tiles)."""
            f = node_force(rods, pairs, n, force_ext, stress, pair_force)
            v_new, x_new = kick_rod_node(rods, n, f, v[n], x[n], dt, h)
            return v_new, x_new

        @wp.func
        def frame_kick(
            rods: RodArrays,
            springs: SpringArrays,
            j: wp.int32,
            dt: scalar,
            h: scalar,
            couple_ext: Any,
            Q: Any,
            omega: Any,
            couple: Any,
            dilatation: Any,
            bend: Any,
            twist: Any,
            spring_a: Any,
            spring_b: Any,
        ):
            """Kick, clamp, damp and drift (by h) of element j's frame under its total couple
            c = Delta[tau / eps^3] + A[(kappa x tau) D_hat / eps^3] + element couple + external (+
            springs): the new (omega, Q). The arguments after h are one world's rows."""
            c = element_couple(rods, springs, j, couple[j], couple_ext[j], bend, twist, spring_a, spring_b)
            om_new, Q_new = kick_rod_element(rods, j, c, omega[j], dilatation[j], Q[j], dt, h)
            return om_new, Q_new

        @wp.func
        def element_kick(
            rods: RodArrays,
            pairs: PairArrays,
            springs: SpringArrays,
            j: wp.int32,
            dt: scalar,
            h: scalar,
            force_ext: Any,
            couple_ext: Any,
            x: Any,
            v: Any,
            Q: Any,
            omega: Any,
            stress: Any,
            couple: Any,
            dilatation: Any,
            bend: Any,
            twist: Any,
            pair_force: Any,
            spring_a: Any,
            spring_b: Any,
        ):
            """Kick, clamp, damp and drift (by h) of element j, its start node and, for the last element
            of a rod, its end node. Every argument after h is one world's row (an array view in the
            passes, a shared tile in the episode kernel). Returns the new (v, x) of the start node,
            (v, x) of the end node (zeros unless the element is its rod's last) and (omega, Q)."""
            n = entry(rods.elem_node0, j)
            zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
            v_start, x_start = node_kick(rods, pairs, n, dt, h, force_ext, x, v, stress, pair_force)
            v_end = zero
            x_end = zero
            if entry(rods.elem_vor_next, j) < 0:
                v_end, x_end = node_kick(rods, pairs, n + 1, dt, h, force_ext, x, v, stress, pair_force)
            om_new, Q_new = frame_kick(
                rods, springs, j, dt, h, couple_ext, Q, omega, couple, dilatation, bend, twist, spring_a, spring_b
            )
            return v_start, x_start, v_end, x_end, om_new, Q_new

        @wp.kernel(enable_backward=False, module=la.module)
        def dynamic_step(
            dt: scalar,
            h: scalar,
            rods: RodArrays,
            pairs: PairArrays,
            springs: SpringArrays,
            node_force_ext: wp.array2d(dtype=vec3),
            elem_couple_ext: wp.array2d(dtype=vec3),
            pair_force: wp.array2d(dtype=vec3),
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
            v_start, x_start, v_end, x_end, om, Qn = element_kick(
                rods,
                pairs,
                springs,
                j,
                dt,
                h,
                node_force_ext[w],
                elem_couple_ext[w],
                x[w],
                v[w],
                Q[w],
                omega[w],
                elem_stress[w],
                elem_couple[w],
                elem_dilatation[w],
                vor_bend[w],
                vor_twist[w],
                pair_force[w],
                spring_couple_a[w],
                spring_couple_b[w],
            )
            n = rods.elem_node0[j]
            v[w, n] = v_start
            x[w, n] = x_start
            if rods.elem_vor_next[j] < 0:
                v[w, n + 1] = v_end
                x[w, n + 1] = x_end
            omega[w, j] = om
            Q[w, j] = Qn

        @wp.kernel(enable_backward=False, module=la.module)
        def rod_substep(
            dt: scalar,
            h: scalar,
            rods: RodArrays,
            pairs: PairArrays,
            springs: SpringArrays,
            node_force_ext: wp.array2d(dtype=vec3),
            elem_couple_ext: wp.array2d(dtype=vec3),
            pair_force: wp.array2d(dtype=vec3),
            spring_couple_a: wp.array2d(dtype=vec3),
            spring_couple_b: wp.array2d(dtype=vec3),
            x: wp.array2d(dtype=vec3),
            v: wp.array2d(dtype=vec3),
            Q: wp.array2d(dtype=mat33),
            omega: wp.array2d(dtype=vec3),
        ):
            """One whole substep of rod r (element + Voronoi loads, kick, damping, drift) in one
            pass along the rod: thread (w, r) walks its elements in order, keeping the previous
            element's state, loads and lengths and the previous Voronoi loads in registers, so each
            element and Voronoi point is evaluated once, nothing intermediate goes through memory,
            and each node/element is kicked as soon as its loads are complete (after it has been
            read at the midpoint by both its neighbours). The arithmetic is that of ``element_loads``
            -> ``voronoi_loads`` -> ``dynamic_step`` (the same ``@wp.func``s): bitwise the same
            result. Pair forces and spring couples (other rods' midpoint state) are launched before.
            For the CPU, where a launch runs its threads one after another."""
            w, r = wp.tid()
            e0 = rods.rod_elem_start[r]
            ne = rods.rod_elem_count[r]
            n0 = rods.rod_node_start[r]
            k0 = rods.rod_vor_start[r]
            zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))

            # element e0 and its start node n0 (no predecessor)
            xa = x[w, n0]
            va = v[w, n0]
            xb = x[w, n0 + 1]
            vb = v[w, n0 + 1]
            Qa = Q[w, e0]
            oma = omega[w, e0]
            stress_a, couple_a, e_a, l_a = rod_element_loads(rods, e0, xa, xb, va, vb, Qa, oma)
            f = start_force(
                node_force_ext[w, n0],
                stress_a,
                zero,
                False,
                pairs.node_pair_offsets,
                pairs.node_pair_items,
                pair_force[w],
                n0,
            )
            v_new, x_new = kick_rod_node(rods, n0, f, va, xa, dt, h)
            v[w, n0] = v_new
            x[w, n0] = x_new

            bend_prev = zero
            twist_prev = zero
            has_prev = wp.bool(False)
            for i in range(1, ne):
                # element j (nodes n, n + 1) and the Voronoi point k between elements j - 1 and j
                j = e0 + i
                n = n0 + i
                k = k0 + i - 1
                xc = x[w, n + 1]
                vc = v[w, n + 1]
                Qb = Q[w, j]
                omb = omega[w, j]
                stress_b, couple_b, e_b, l_b = rod_element_loads(rods, j, xb, xc, vb, vc, Qb, omb)
                bend, twist = rod_voronoi_loads(rods, k, Qa, Qb, l_a, l_b)
                # node n: both adjacent elements are done
                f = start_force(
                    node_force_ext[w, n],
                    stress_b,
                    stress_a,
                    True,
                    pairs.node_pair_offsets,
                    pairs.node_pair_items,
                    pair_force[w],
                    n,
                )
                v_new, x_new = kick_rod_node(rods, n, f, vb, xb, dt, h)
                v[w, n] = v_new
                x[w, n] = x_new
                # element j - 1: both adjacent Voronoi points are done
                c = total_couple(
                    bend,
                    twist,
                    bend_prev,
                    twist_prev,
                    has_prev,
                    couple_a,
                    elem_couple_ext[w, j - 1],
                    springs.elem_spring_offsets,
                    springs.elem_spring_items,
                    spring_couple_a[w],
                    spring_couple_b[w],
                    j - 1,
                )
                om_new, Q_new = kick_rod_element(rods, j - 1, c, oma, e_a, Qa, dt, h)
                omega[w, j - 1] = om_new
                Q[w, j - 1] = Q_new
                # slide the window by one element
                xb = xc
                vb = vc
                Qa = Qb
                oma = omb
                stress_a = stress_b
                couple_a = couple_b
                e_a = e_b
                l_a = l_b
                bend_prev = bend
                twist_prev = twist
                has_prev = wp.bool(True)

            # the last element and the end node
            jl = e0 + ne - 1
            c = total_couple(
                zero,
                zero,
                bend_prev,
                twist_prev,
                has_prev,
                couple_a,
                elem_couple_ext[w, jl],
                springs.elem_spring_offsets,
                springs.elem_spring_items,
                spring_couple_a[w],
                spring_couple_b[w],
                jl,
            )
            om_new, Q_new = kick_rod_element(rods, jl, c, oma, e_a, Qa, dt, h)
            omega[w, jl] = om_new
            Q[w, jl] = Q_new
            m = n0 + ne
            f = end_force(
                node_force_ext[w, m], stress_a, pairs.node_pair_offsets, pairs.node_pair_items, pair_force[w], m
            )
            v_new, x_new = kick_rod_node(rods, m, f, vb, xb, dt, h)
            v[w, m] = v_new
            x[w, m] = x_new

        return dynamic_step, rod_substep, element_kick, node_force, element_couple, node_kick, frame_kick

    variants = {(p, q): make_dynamic_step(p, q) for p in (False, True) for q in (False, True)}
    dynamic_steps = {key: kernels[0] for key, kernels in variants.items()}
    rod_substeps = {key: kernels[1] for key, kernels in variants.items()}
    #: per (with_pairs, with_springs): the kick of one element and its nodes (the passes' thread per
    #: element), shared with the plane's passes (:mod:`.contact`)
    element_kicks = {key: kernels[2] for key, kernels in variants.items()}
    #: per (with_pairs, with_springs): the kick of one node, and of one element's frame (the parts of
    #: ``element_kicks``), for the episode kernel's threads that own a node and an element apart
    node_kicks = {key: kernels[5] for key, kernels in variants.items()}
    frame_kicks = {key: kernels[6] for key, kernels in variants.items()}
    #: per with_pairs: the total force on a node (internal + external + joints/muscles), shared with
    #: the plane contact (:mod:`.contact`)
    node_forces = {p: variants[(p, False)][3] for p in (False, True)}
    #: per (with_pairs, with_springs): the total couple on an element (internal + external + springs),
    #: shared by the kick and the plane's static rolling friction (:mod:`.contact`)
    element_couples = {key: kernels[4] for key, kernels in variants.items()}
    return SimpleNamespace(
        node_forces=node_forces,
        element_couples=element_couples,
        kinematic_half_step=kinematic_half_step,
        dynamic_steps=dynamic_steps,
        dynamic_step=dynamic_steps[(True, True)],
        rod_substeps=rod_substeps,
        element_kicks=element_kicks,
        node_kicks=node_kicks,
        frame_kicks=frame_kicks,
        element_drift=element_drift,
        rod_node_drift=rod_node_drift,
        rod_element_drift=rod_element_drift,
    )
