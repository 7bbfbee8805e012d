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

With kinetic friction (PyElastica's ``RodPlaneContactWithAnisotropicFriction`` with zero static
coefficients, as the continuum snake uses it): Coulomb friction of magnitude mu |R| (R: the force
the plane cancels) opposes the unit total slip -- the velocity along the tangent projected into the
plane, plus the rolling slip across it, which includes omega x r -- weighted forward/backward
along the tangent by the sign of that velocity and sideways by its own coefficient, each scaled by
PyElastica's slip function; the sideways friction also gives the element the couple r x F.
"""

import functools
import math
from types import SimpleNamespace

import warp as wp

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
    RodArrays, PairArrays = structs.RodArrays, structs.PairArrays
    segment_length = rod_kernels(dtype).segment_length
    node_forces = integrate_kernels(dtype).node_forces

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
        """PyElastica's kinetic friction on one element in contact: (force [N], couple in its frame [N m])."""
        t = (x_b - x_a) / segment_length(x_a, x_b)
        t_plane = t - normal * wp.dot(normal, t)
        axial = t_plane * (scalar(1.0) / (wp.length(t_plane) + scalar(1.0e-14)))
        v_axial_mag = wp.dot(velocity, axial)
        v_axial = axial * v_axial_mag
        s = sign(v_axial_mag)
        mu = scalar(0.5) * (mu_forward * (scalar(1.0) + s) + mu_backward * (scalar(1.0) - s))
        slip_axial = slip_function(v_axial, slip_tol)
        rolling = wp.cross(axial, normal)
        arm = -normal * radius
        rotation_velocity = wp.transpose(Qj) * wp.cross(om, Qj * arm)
        slip_rolling_mag = wp.dot(velocity, rolling) + wp.dot(rotation_velocity, rolling)
        slip_rolling = rolling * slip_rolling_mag
        slip_side = slip_function(slip_rolling, slip_tol)
        total = slip_rolling + v_axial
        one = scalar(1.0e-14)
        total = total / wp.length(total + vec3(one, one, one))
        f_axial = -((scalar(1.0) - slip_axial) * mu * response_mag * wp.dot(total, axial) * axial)
        f_rolling = -((scalar(1.0) - slip_side) * mu_side * response_mag * wp.dot(total, rolling) * rolling)
        return f_axial, f_rolling, Qj * wp.cross(arm, f_rolling)

    def make(with_pairs: bool):
        start_force, end_force = node_forces[with_pairs]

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
        ):
            """The plane's force [N] and couple (element frame) [N m] on every element in contact, at
            the midpoint state (``kinetic_mu``: forward, backward, sideways; zero: no friction)."""
            w, j = wp.tid()
            zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
            if elem_contact[j] == 0:
                contact_force[w, j] = zero
                contact_couple[w, j] = zero
                return
            n = rods.elem_node0[j]
            vp = rods.elem_vor_prev[j]
            vn = rods.elem_vor_next[j]
            stress = elem_stress[w]
            s_prev = zero
            if vp >= 0:
                s_prev = stress[j - 1]
            offsets, items = pairs.node_pair_offsets, pairs.node_pair_items
            f_a = start_force(node_force_ext[w, n], stress[j], s_prev, vp >= 0, offsets, items, pair_force[w], n)
            f_b = zero
            if vn >= 0:
                f_b = start_force(
                    node_force_ext[w, n + 1], stress[j + 1], stress[j], True, offsets, items, pair_force[w], n + 1
                )
            else:
                f_b = end_force(node_force_ext[w, n + 1], stress[j], offsets, items, pair_force[w], n + 1)
            f_el = element_total_force(f_a, f_b, vp < 0, vn < 0)
            x_a = x[w, n]
            x_b = x[w, n + 1]
            f, response_mag, touching, radius, velocity = plane_response(
                f_el,
                x_a,
                x_b,
                v[w, n],
                v[w, n + 1],
                rods.node_mass[n],
                rods.node_mass[n + 1],
                elem_volume[j],
                origin,
                normal,
                k,
                nu,
                tol,
            )
            couple = zero
            if touching != 0 and (
                kinetic_mu[0] != scalar(0.0) or kinetic_mu[1] != scalar(0.0) or kinetic_mu[2] != scalar(0.0)
            ):
                f_axial, f_rolling, c_rolling = kinetic_friction(
                    response_mag,
                    x_a,
                    x_b,
                    velocity,
                    Q[w, j],
                    omega[w, j],
                    radius,
                    normal,
                    kinetic_mu[0],
                    kinetic_mu[1],
                    kinetic_mu[2],
                    slip_tol,
                )
                f = f + f_axial + f_rolling
                couple = c_rolling
            contact_force[w, j] = f
            contact_couple[w, j] = couple

        return plane_contact_forces

    @wp.kernel(enable_backward=False, module=la.module)
    def add_contact_to_nodes(
        rods: RodArrays,
        node_force_ext: wp.array2d(dtype=vec3),
        contact_force: wp.array2d(dtype=vec3),
        node_force_out: wp.array2d(dtype=vec3),
    ):
        """Every node's external force plus half of each adjacent element's contact force
        (PyElastica's ``_elements_to_nodes_inplace``: the element before first, then its own)."""
        w, j = wp.tid()
        n = rods.elem_node0[j]
        f = node_force_ext[w, n]
        if rods.elem_vor_prev[j] >= 0:
            f = f + scalar(0.5) * contact_force[w, j - 1]
        node_force_out[w, n] = f + scalar(0.5) * contact_force[w, j]
        if rods.elem_vor_next[j] < 0:
            node_force_out[w, n + 1] = node_force_ext[w, n + 1] + scalar(0.5) * contact_force[w, j]

    @wp.kernel(enable_backward=False, module=la.module)
    def add_contact_couples(
        couple_ext: wp.array2d(dtype=vec3), contact_couple: wp.array2d(dtype=vec3), couple_out: wp.array2d(dtype=vec3)
    ):
        """Every element's external couple plus the plane's (its friction's rolling couple)."""
        w, j = wp.tid()
        couple_out[w, j] = couple_ext[w, j] + contact_couple[w, j]

    return SimpleNamespace(
        plane_contact_forces={p: make(p) for p in (False, True)},
        add_contact_to_nodes=add_contact_to_nodes,
        add_contact_couples=add_contact_couples,
        kinetic_friction=kinetic_friction,
        element_total_force=element_total_force,
        plane_response=plane_response,
    )


__all__ = ["SURFACE_TOL", "contact_kernels"]
