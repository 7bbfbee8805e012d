"""Ground contact: a rod's elements against a plane, PyElastica 1.0's ``RodPlaneContact``
(``elastica/_contact_functions.py``, ``_calculate_contact_forces_rod_plane``; Gazzola et al. 2018,
eq. 4.8), term for term.

Per element j of a rod in contact, at the substep's midpoint state and after every other load:
the element's total force F_j (the mean of its two nodes' total forces, internal + external +
joints/muscles, with the rod's end elements also taking half of their end node's) is cancelled
into the plane (``-n (n . F_j)`` where ``n . F_j < 0``), plus the spring-damper response
``-k n min(d - r, 0) - nu n (n . v_j)`` on the distance d of the element's midpoint from the
plane, r its current radius ``sqrt(V / l / pi)`` and v_j its mass-weighted velocity; an element
farther than ``surface_tol`` from the plane gets nothing. Half of the force goes to each node.

With friction (PyElastica's ``RodPlaneContactWithAnisotropicFriction``), in its order:

- kinetic: Coulomb friction of magnitude mu_k |R| (R: the force the plane cancels) opposes the
  unit total slip -- the velocity along the tangent projected into the plane, plus the rolling
  slip across it, which includes omega x r -- weighted forward/backward along the tangent by the
  sign of that velocity and sideways by its own coefficient, each scaled by 1 - the slip function
  (0 at rest, 1 beyond twice the slip tolerance); the sideways part gives the couple r x F;
- static (a second pass: it reads the total force and couple after the kinetic friction): along
  the tangent it cancels the push up to s mu_s |R|, across it the no-slip rolling force
  -(r F_roll - 2 T_axial) / (3 r) up to s mu_s,side |R| (s: the slip function), with its couple.
"""

import functools
import math
from types import SimpleNamespace
from typing import Any

import warp as wp

from .array_entry import array_entry_funcs
from .integrate import integrate_kernels
from .linalg import linalg_funcs
from .model_arrays import model_structs
from .rod import rod_kernels

#: PyElastica's surface tolerance of the plane contact [m]
SURFACE_TOL = 1.0e-4


@functools.cache
def contact_kernels(dtype) -> SimpleNamespace:
    """The plane-contact kernels for one precision, per ``with_pairs``."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    structs = model_structs(dtype)
    RodArrays, PairArrays, SpringArrays = structs.RodArrays, structs.PairArrays, structs.SpringArrays
    segment_length = rod_kernels(dtype).segment_length
    node_forces = integrate_kernels(dtype).node_forces
    entry = array_entry_funcs(dtype).entry
    element_couples = integrate_kernels(dtype).element_couples
    element_kicks = integrate_kernels(dtype).element_kicks
    element_and_voronoi_loads = rod_kernels(dtype).element_and_voronoi_loads

    @wp.func
    def element_total_force(f_start: vec3, f_end: vec3, first: wp.bool, last: wp.bool):
        """PyElastica's ``_node_to_element_mass_or_force`` for one element from its nodes' forces."""
        f = scalar(0.5) * (f_start + f_end)
        if first:
            f = f + scalar(0.5) * f_start
        if last:
            f = f + scalar(0.5) * f_end
        return f

    @wp.func
    def plane_response(
        f_el: vec3,
        x_a: vec3,
        x_b: vec3,
        v_a: vec3,
        v_b: vec3,
        m_a: scalar,
        m_b: scalar,
        volume: scalar,
        origin: vec3,
        normal: vec3,
        k: scalar,
        nu: scalar,
        tol: scalar,
    ):
        """The plane's force on one element [N] (zero beyond the surface tolerance)."""
        fn = wp.dot(normal, f_el)
        along = normal * fn
        if fn > scalar(0.0):
            along = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        position = scalar(0.5) * (x_a + x_b)
        distance = wp.dot(normal, position - origin)
        radius = wp.sqrt(volume / segment_length(x_a, x_b) / scalar(math.pi))
        penetration = wp.min(distance - radius, scalar(0.0))
        velocity = (m_b * v_b + m_a * v_a) / (m_b + m_a)
        total = -along + -k * (normal * penetration) + -nu * (normal * wp.dot(normal, velocity))
        response_mag = wp.length(along)
        touching = wp.int32(1)
        if distance - radius > tol:
            total = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
            response_mag = scalar(0.0)
            touching = wp.int32(0)
        return total, response_mag, touching, radius, velocity

    @wp.func
    def slip_function(velocity: vec3, tol: scalar):
        """PyElastica's ``_find_slipping_elements``: 1 at rest, down to 0 beyond twice ``tol``."""
        speed = wp.length(velocity)
        out = scalar(1.0)
        if wp.abs(speed) > tol:
            out = wp.abs(scalar(1.0) - wp.min(scalar(1.0), speed / tol - scalar(1.0)))
        return out

    @wp.func
    def sign(value: scalar):
        out = scalar(0.0)
        if value > scalar(0.0):
            out = scalar(1.0)
        elif value < scalar(0.0):
            out = scalar(-1.0)
        return out

    @wp.func
    def friction_frame(x_a: vec3, x_b: vec3, normal: vec3):
        """The element's axial direction (its tangent projected into the plane, normalised as
        PyElastica does, + 1e-14) and its rolling direction ``axial x normal``."""
        t = (x_b - x_a) / segment_length(x_a, x_b)
        t_plane = t - normal * wp.dot(normal, t)
        axial = t_plane * (scalar(1.0) / (wp.length(t_plane) + scalar(1.0e-14)))
        return axial, wp.cross(axial, normal)

    @wp.func
    def friction_segment(rods: RodArrays, j: wp.int32, x_a: vec3, x_b: vec3):
        """The two points whose direction :func:`friction_frame` takes as forward: element j's own
        nodes (PyElastica's), or the origin and the plane's heading where the model sets one
        (``rods.elem_friction_axis[j]`` non-zero)."""
        axis = rods.elem_friction_axis[j]
        a = x_a
        b = x_b
        if wp.length_sq(axis) > scalar(0.0):
            a = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
            b = axis
        return a, b

    @wp.func
    def rolling_slip(velocity: vec3, Qj: mat33, om: vec3, radius: scalar, normal: vec3, rolling: vec3):
        """The element's slip speed across its axis [m/s]: its velocity plus omega x r at the contact
        point (r = -normal radius), along the rolling direction."""
        arm = -normal * radius
        rotation_velocity = wp.transpose(Qj) * wp.cross(om, Qj * arm)
        return wp.dot(velocity, rolling) + wp.dot(rotation_velocity, rolling)

    @wp.func
    def kinetic_friction(
        response_mag: scalar,
        x_a: vec3,
        x_b: vec3,
        velocity: vec3,
        Qj: mat33,
        om: vec3,
        radius: scalar,
        normal: vec3,
        mu_forward: scalar,
        mu_backward: scalar,
        mu_side: scalar,
        slip_tol: scalar,
    ):
        """PyElastica's kinetic friction on one element in contact: (axial force [N], rolling force
        [N], couple in its frame [N m])."""
        axial, rolling = friction_frame(x_a, x_b, normal)
        v_axial_mag = wp.dot(velocity, axial)
        v_axial = axial * v_axial_mag
        s = sign(v_axial_mag)
        mu = scalar(0.5) * (mu_forward * (scalar(1.0) + s) + mu_backward * (scalar(1.0) - s))
        slip_axial = slip_function(v_axial, slip_tol)
        arm = -normal * radius
        slip_rolling = rolling * rolling_slip(velocity, Qj, om, radius, normal, rolling)
        slip_side = slip_function(slip_rolling, slip_tol)
        total = slip_rolling + v_axial
        one = scalar(1.0e-14)
        total = total / wp.length(total + vec3(one, one, one))
        f_axial = -((scalar(1.0) - slip_axial) * mu * response_mag * wp.dot(total, axial) * axial)
        f_rolling = -((scalar(1.0) - slip_side) * mu_side * response_mag * wp.dot(total, rolling) * rolling)
        return f_axial, f_rolling, Qj * wp.cross(arm, f_rolling)

    @wp.func
    def static_friction(
        response_mag: scalar,
        f_el: vec3,
        torque_local: vec3,
        x_a: vec3,
        x_b: vec3,
        velocity: vec3,
        Qj: mat33,
        om: vec3,
        radius: scalar,
        normal: vec3,
        mu_forward: scalar,
        mu_backward: scalar,
        mu_side: scalar,
        slip_tol: scalar,
    ):
        """PyElastica's static friction on one element in contact, from its total force ``f_el`` [N]
        and total couple ``torque_local`` [N m] (its frame) after the kinetic friction: (axial
        force [N], rolling force [N], couple in its frame [N m]). Axially it cancels the push along
        the tangent up to s mu |R| (s: the slip function, 1 at rest); across, the no-slip rolling
        force -(r F_roll - 2 T_axial) / (3 r) up to s_side mu_side |R|."""
        axial, rolling = friction_frame(x_a, x_b, normal)
        slip_axial = slip_function(axial * wp.dot(velocity, axial), slip_tol)
        slip_side = slip_function(rolling * rolling_slip(velocity, Qj, om, radius, normal, rolling), slip_tol)
        push = wp.dot(f_el, axial)
        s = sign(push)
        mu = scalar(0.5) * (mu_forward * (scalar(1.0) + s) + mu_backward * (scalar(1.0) - s))
        f_axial = -(wp.min(wp.abs(push), slip_axial * mu * response_mag) * s * axial)
        torque_axial = wp.dot(wp.transpose(Qj) * torque_local, axial)
        noslip = -((radius * wp.dot(f_el, rolling) - scalar(2.0) * torque_axial) / scalar(3.0) / radius)
        f_rolling = wp.min(wp.abs(noslip), slip_side * mu_side * response_mag) * sign(noslip) * rolling
        return f_axial, f_rolling, Qj * wp.cross(-normal * radius, f_rolling)

    def make(with_pairs: bool, with_springs: bool):
        node_force = node_forces[with_pairs]
        element_couple = element_couples[(with_pairs, with_springs)]

        @wp.func
        def element_force(
            rods: RodArrays,
            pairs: PairArrays,
            j: wp.int32,
            force_ext: Any,
            stress: Any,
            pair_force: Any,
        ):
            """Element j's total force [N]: PyElastica's ``_node_to_element_mass_or_force`` of its
            nodes' internal + external + joint/muscle forces (``force_ext``, ``stress``,
            ``pair_force``: one world's rows)."""
            n = entry(rods.elem_node0, j)
            f_a = node_force(rods, pairs, n, force_ext, stress, pair_force)
            f_b = node_force(rods, pairs, n + 1, force_ext, stress, pair_force)
            return element_total_force(f_a, f_b, entry(rods.elem_vor_prev, j) < 0, entry(rods.elem_vor_next, j) < 0)

        @wp.func
        def element_contact(
            rods: RodArrays,
            pairs: PairArrays,
            j: wp.int32,
            elem_contact: wp.array(dtype=wp.int32),
            elem_volume: wp.array(dtype=scalar),
            origin: vec3,
            normal: vec3,
            k: scalar,
            nu: scalar,
            tol: scalar,
            kinetic_mu: vec3,
            slip_tol: scalar,
            force_ext: Any,
            pair_force: Any,
            stress: Any,
            x: Any,
            v: Any,
            Q: Any,
            omega: Any,
        ):
            """The plane's force [N] and couple (element frame) [N m] on element j at the midpoint
            state (``kinetic_mu``: forward, backward, sideways; zero: no friction), and the magnitude
            [N] of the force it cancels into the plane (zero out of contact: the static friction's
            bound). Every argument after ``slip_tol`` is one world's row."""
            zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
            f = zero
            couple = zero
            response_mag = scalar(0.0)
            if elem_contact[j] != 0:
                n = rods.elem_node0[j]
                f_el = element_force(rods, pairs, j, force_ext, stress, pair_force)
                x_a = x[n]
                x_b = x[n + 1]
                touching = wp.int32(0)
                radius = scalar(0.0)
                velocity = zero
                f, response_mag, touching, radius, velocity = plane_response(
                    f_el,
                    x_a,
                    x_b,
                    v[n],
                    v[n + 1],
                    rods.node_mass[n],
                    rods.node_mass[n + 1],
                    elem_volume[j],
                    origin,
                    normal,
                    k,
                    nu,
                    tol,
                )
                if touching != 0 and (
                    kinetic_mu[0] != scalar(0.0) or kinetic_mu[1] != scalar(0.0) or kinetic_mu[2] != scalar(0.0)
                ):
                    t_a, t_b = friction_segment(rods, j, x_a, x_b)
                    f_axial, f_rolling, c_rolling = kinetic_friction(
                        response_mag,
                        t_a,
                        t_b,
                        velocity,
                        Q[j],
                        omega[j],
                        radius,
                        normal,
                        kinetic_mu[0],
                        kinetic_mu[1],
                        kinetic_mu[2],
                        slip_tol,
                    )
                    f = f + f_axial + f_rolling
                    couple = c_rolling
            return f, couple, response_mag

        @wp.func
        def element_static(
            rods: RodArrays,
            pairs: PairArrays,
            springs: SpringArrays,
            j: wp.int32,
            elem_contact: wp.array(dtype=wp.int32),
            elem_volume: wp.array(dtype=scalar),
            origin: vec3,
            normal: vec3,
            tol: scalar,
            static_mu: vec3,
            slip_tol: scalar,
            response_mag: scalar,
            c_total: vec3,
            force_total: Any,
            pair_force: Any,
            spring_a: Any,
            spring_b: Any,
            stress: Any,
            couple: Any,
            bend: Any,
            twist: Any,
            x: Any,
            v: Any,
            Q: Any,
            omega: Any,
        ):
            """PyElastica's static friction on element j (after the kinetic friction, which
            ``force_total`` and the element's external couple ``c_total`` already hold): (its static
            force [N], ``c_total`` plus its couple [N m]). Every argument after ``c_total`` is one
            world's row."""
            zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
            f_static = zero
            c_out = c_total
            if elem_contact[j] != 0:
                n = rods.elem_node0[j]
                x_a = x[n]
                x_b = x[n + 1]
                radius = wp.sqrt(elem_volume[j] / segment_length(x_a, x_b) / scalar(math.pi))
                if wp.dot(normal, scalar(0.5) * (x_a + x_b) - origin) - radius <= tol:
                    f_el = element_force(rods, pairs, j, force_total, stress, pair_force)
                    torque = element_couple(rods, springs, j, couple[j], c_total, bend, twist, spring_a, spring_b)
                    m_a = rods.node_mass[n]
                    m_b = rods.node_mass[n + 1]
                    velocity = (m_b * v[n + 1] + m_a * v[n]) / (m_b + m_a)
                    t_a, t_b = friction_segment(rods, j, x_a, x_b)
                    f_axial, f_rolling, c_rolling = static_friction(
                        response_mag,
                        f_el,
                        torque,
                        t_a,
                        t_b,
                        velocity,
                        Q[j],
                        omega[j],
                        radius,
                        normal,
                        static_mu[0],
                        static_mu[1],
                        static_mu[2],
                        slip_tol,
                    )
                    f_static = f_axial + f_rolling
                    c_out = c_total + c_rolling
            return f_static, c_out

        @wp.kernel(enable_backward=False, module=la.module)
        def plane_contact_forces(
            rods: RodArrays,
            pairs: PairArrays,
            elem_contact: wp.array(dtype=wp.int32),
            elem_volume: wp.array(dtype=scalar),
            origin: vec3,
            normal: vec3,
            k: scalar,
            nu: scalar,
            tol: scalar,
            kinetic_mu: vec3,
            slip_tol: scalar,
            node_force_ext: wp.array2d(dtype=vec3),
            pair_force: wp.array2d(dtype=vec3),
            elem_stress: wp.array2d(dtype=vec3),
            x: wp.array2d(dtype=vec3),
            v: wp.array2d(dtype=vec3),
            Q: wp.array2d(dtype=mat33),
            omega: wp.array2d(dtype=vec3),
            contact_force: wp.array2d(dtype=vec3),
            contact_couple: wp.array2d(dtype=vec3),
            contact_response: wp.array2d(dtype=scalar),
        ):
            """:func:`element_contact` of every element: its force, couple and response magnitude."""
            w, j = wp.tid()
            f, couple, response_mag = element_contact(
                rods,
                pairs,
                j,
                elem_contact,
                elem_volume,
                origin,
                normal,
                k,
                nu,
                tol,
                kinetic_mu,
                slip_tol,
                node_force_ext[w],
                pair_force[w],
                elem_stress[w],
                x[w],
                v[w],
                Q[w],
                omega[w],
            )
            contact_force[w, j] = f
            contact_couple[w, j] = couple
            contact_response[w, j] = response_mag

        @wp.kernel(enable_backward=False, module=la.module)
        def plane_static_friction(
            rods: RodArrays,
            pairs: PairArrays,
            springs: SpringArrays,
            elem_contact: wp.array(dtype=wp.int32),
            elem_volume: wp.array(dtype=scalar),
            origin: vec3,
            normal: vec3,
            tol: scalar,
            static_mu: vec3,
            slip_tol: scalar,
            node_force_total: wp.array2d(dtype=vec3),
            pair_force: wp.array2d(dtype=vec3),
            spring_couple_a: wp.array2d(dtype=vec3),
            spring_couple_b: wp.array2d(dtype=vec3),
            elem_stress: wp.array2d(dtype=vec3),
            elem_couple: wp.array2d(dtype=vec3),
            vor_bend: wp.array2d(dtype=vec3),
            vor_twist: wp.array2d(dtype=vec3),
            x: wp.array2d(dtype=vec3),
            v: wp.array2d(dtype=vec3),
            Q: wp.array2d(dtype=mat33),
            omega: wp.array2d(dtype=vec3),
            contact_response: wp.array2d(dtype=scalar),
            static_force: wp.array2d(dtype=vec3),
            couple_total: wp.array2d(dtype=vec3),
        ):
            """:func:`element_static` of every element: its static force into ``static_force`` and
            its couple added to ``couple_total`` in place."""
            w, j = wp.tid()
            f_static, c_out = element_static(
                rods,
                pairs,
                springs,
                j,
                elem_contact,
                elem_volume,
                origin,
                normal,
                tol,
                static_mu,
                slip_tol,
                contact_response[w, j],
                couple_total[w, j],
                node_force_total[w],
                pair_force[w],
                spring_couple_a[w],
                spring_couple_b[w],
                elem_stress[w],
                elem_couple[w],
                vor_bend[w],
                vor_twist[w],
                x[w],
                v[w],
                Q[w],
                omega[w],
            )
            static_force[w, j] = f_static
            couple_total[w, j] = c_out

        element_kick = element_kicks[(with_pairs, with_springs)]

        @wp.kernel(enable_backward=False, module=la.module)
        def rod_substep_on_plane(
            dt: scalar,
            h: scalar,
            rods: RodArrays,
            pairs: PairArrays,
            springs: SpringArrays,
            elem_contact: wp.array(dtype=wp.int32),
            elem_volume: wp.array(dtype=scalar),
            origin: vec3,
            normal: vec3,
            k: scalar,
            nu: scalar,
            tol: scalar,
            kinetic_mu: vec3,
            static_mu: vec3,
            slip_tol: scalar,
            friction: wp.int32,
            with_static: wp.int32,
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
            contact_force: wp.array2d(dtype=vec3),
            contact_response: wp.array2d(dtype=scalar),
            force_total: wp.array2d(dtype=vec3),
            couple_total: wp.array2d(dtype=vec3),
            x: wp.array2d(dtype=vec3),
            v: wp.array2d(dtype=vec3),
            Q: wp.array2d(dtype=mat33),
            omega: wp.array2d(dtype=vec3),
        ):
            """One whole substep of rod r on the plane, one thread per rod (the per-rod path of a
            model with a ground plane): its loads, the plane's contact, the nodes' forces with it,
            the static friction (``with_static``) and the kick, each a walk along the rod through
            the intermediates in device memory, the same ``@wp.func`` bodies as the passes in the
            same order per node and element (bitwise the passes' result on the CPU). Pair forces and
            spring couples are launched before."""
            w, r = wp.tid()
            e0 = rods.rod_elem_start[r]
            ne = rods.rod_elem_count[r]
            for i in range(ne):
                j = e0 + i
                stress, couple, e, kv, bend, twist = element_and_voronoi_loads(rods, j, x[w], v[w], Q[w], omega[w])
                elem_stress[w, j] = stress
                elem_couple[w, j] = couple
                elem_dilatation[w, j] = e
                if kv >= 0:
                    vor_bend[w, kv] = bend
                    vor_twist[w, kv] = twist
            for i in range(ne):
                j = e0 + i
                f_c, c_c, r_c = element_contact(
                    rods,
                    pairs,
                    j,
                    elem_contact,
                    elem_volume,
                    origin,
                    normal,
                    k,
                    nu,
                    tol,
                    kinetic_mu,
                    slip_tol,
                    node_force_ext[w],
                    pair_force[w],
                    elem_stress[w],
                    x[w],
                    v[w],
                    Q[w],
                    omega[w],
                )
                contact_force[w, j] = f_c
                contact_response[w, j] = r_c
                c_ext = elem_couple_ext[w, j]
                if friction != 0:
                    c_ext = c_ext + c_c
                couple_total[w, j] = c_ext
            for i in range(ne):
                j = e0 + i
                f_n, f_end = node_with_contact(rods, j, node_force_ext[w], contact_force[w])
                force_total[w, rods.elem_node0[j]] = f_n
                if rods.elem_vor_next[j] < 0:
                    force_total[w, rods.elem_node0[j] + 1] = f_end
            if with_static != 0:
                for i in range(ne):
                    j = e0 + i
                    f_s, c_s = element_static(
                        rods,
                        pairs,
                        springs,
                        j,
                        elem_contact,
                        elem_volume,
                        origin,
                        normal,
                        tol,
                        static_mu,
                        slip_tol,
                        contact_response[w, j],
                        couple_total[w, j],
                        force_total[w],
                        pair_force[w],
                        spring_couple_a[w],
                        spring_couple_b[w],
                        elem_stress[w],
                        elem_couple[w],
                        vor_bend[w],
                        vor_twist[w],
                        x[w],
                        v[w],
                        Q[w],
                        omega[w],
                    )
                    contact_force[w, j] = f_s
                    couple_total[w, j] = c_s
                for i in range(ne):
                    j = e0 + i
                    f_n, f_end = node_with_contact(rods, j, force_total[w], contact_force[w])
                    force_total[w, rods.elem_node0[j]] = f_n
                    if rods.elem_vor_next[j] < 0:
                        force_total[w, rods.elem_node0[j] + 1] = f_end
            for i in range(ne):  # each element reads only the state it writes
                j = e0 + i
                v_start, x_start, v_end, x_end, om_new, Q_new = element_kick(
                    rods,
                    pairs,
                    springs,
                    j,
                    dt,
                    h,
                    force_total[w],
                    couple_total[w],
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
                omega[w, j] = om_new
                Q[w, j] = Q_new

        return plane_contact_forces, plane_static_friction, element_contact, element_static, rod_substep_on_plane

    @wp.func
    def node_force_with_contact(rods: RodArrays, n: wp.int32, node_force: Any, contact: Any):
        """Node n's force plus half of each adjacent element's contact force, the element it ends
        first, then the one it starts (PyElastica's ``_elements_to_nodes_inplace``).
        ``node_force``, ``contact``: one world's rows."""
        j_prev = entry(rods.node_elem_prev, n)
        j_next = entry(rods.node_elem_next, n)
        f = node_force[n]
        if j_prev >= 0:
            f = f + scalar(0.5) * contact[j_prev]
        if j_next >= 0:
            f = f + scalar(0.5) * contact[j_next]
        return f

    @wp.func
    def node_with_contact(rods: RodArrays, j: wp.int32, node_force: Any, contact: Any):
        """:func:`node_force_with_contact` of element j's start node, and of its rod's end node for the
        last element (zero otherwise): the passes' thread per element."""
        n = entry(rods.elem_node0, j)
        f_end = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        if entry(rods.elem_vor_next, j) < 0:
            f_end = node_force_with_contact(rods, n + 1, node_force, contact)
        return node_force_with_contact(rods, n, node_force, contact), f_end

    @wp.kernel(enable_backward=False, module=la.module)
    def add_contact_to_nodes(
        rods: RodArrays,
        node_force_ext: wp.array2d(dtype=vec3),
        contact_force: wp.array2d(dtype=vec3),
        node_force_out: wp.array2d(dtype=vec3),
    ):
        """Every node's external force plus half of each adjacent element's contact force
        (:func:`node_with_contact`)."""
        w, j = wp.tid()
        f, f_end = node_with_contact(rods, j, node_force_ext[w], contact_force[w])
        node_force_out[w, rods.elem_node0[j]] = f
        if rods.elem_vor_next[j] < 0:
            node_force_out[w, rods.elem_node0[j] + 1] = f_end

    @wp.kernel(enable_backward=False, module=la.module)
    def add_contact_couples(
        couple_ext: wp.array2d(dtype=vec3), contact_couple: wp.array2d(dtype=vec3), couple_out: wp.array2d(dtype=vec3)
    ):
        """Every element's external couple plus the plane's (its friction's rolling couple)."""
        w, j = wp.tid()
        couple_out[w, j] = couple_ext[w, j] + contact_couple[w, j]

    @wp.kernel(enable_backward=False, module=la.module)
    def add_static_to_nodes(rods: RodArrays, static_force: wp.array2d(dtype=vec3), node_force: wp.array2d(dtype=vec3)):
        """Every node's force plus half of each adjacent element's static friction, in place (each
        thread reads and writes only its own nodes)."""
        w, j = wp.tid()
        f, f_end = node_with_contact(rods, j, node_force[w], static_force[w])
        node_force[w, rods.elem_node0[j]] = f
        if rods.elem_vor_next[j] < 0:
            node_force[w, rods.elem_node0[j] + 1] = f_end

    variants = {(p, q): make(p, q) for p in (False, True) for q in (False, True)}
    return SimpleNamespace(
        plane_contact_forces={key: kernels[0] for key, kernels in variants.items()},
        plane_static_friction={key: kernels[1] for key, kernels in variants.items()},
        #: per (with_pairs, with_springs): the per-element bodies, shared with the episode kernel
        element_contact={key: kernels[2] for key, kernels in variants.items()},
        element_static={key: kernels[3] for key, kernels in variants.items()},
        rod_substeps_on_plane={key: kernels[4] for key, kernels in variants.items()},
        node_with_contact=node_with_contact,
        node_force_with_contact=node_force_with_contact,
        add_static_to_nodes=add_static_to_nodes,
        static_friction=static_friction,
        add_contact_to_nodes=add_contact_to_nodes,
        add_contact_couples=add_contact_couples,
        kinetic_friction=kinetic_friction,
        element_total_force=element_total_force,
        plane_response=plane_response,
    )


__all__ = ["SURFACE_TOL", "contact_kernels"]
