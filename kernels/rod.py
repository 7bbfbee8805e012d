"""Cosserat-rod internal loads: PyElastica 1.0's discretisation, batched over worlds.

Index spaces (per world; the static model arrays are shared by all worlds):

- nodes      ``n``: positions x and velocities v                    (state, [m], [m/s])
- elements   ``e``: directors Q and local angular velocities omega  (state, [-], [rad/s])
- Voronoi    ``k``: interior nodes, between elements ``vor_elem[k]`` and ``vor_elem[k] + 1``

All rods of a world are packed back to back: element ``e`` spans nodes ``elem_node0[e]``
and ``elem_node0[e] + 1``. Kernels are launched with ``dim=(num_worlds, count)``.

Formulas (hats are rest values):

    l = |x_{j+1} - x_j| + 1e-14,  t = (x_{j+1} - x_j) / l,  e = l / l_hat
    sigma = e Q t - (0, 0, 1),    n = S (sigma - sigma_hat)              [N, local]
    element stress (lab frame, per unit dilatation)  Q^T n / e           [N]
    e_dot = (x_{j+1} - x_j).(v_{j+1} - v_j) / (l l_hat)                 [1/s]
    element couple (local) = (Q t x n) l_hat + (J w / e) x w + (J w / e^2) e_dot   [N m]
    kappa = inv_rotate(Q_k, Q_{k+1}) / D_hat,  eps = (l_k + l_{k+1}) / (2 D_hat)
    tau = B (kappa - kappa_hat)                                          [N m, local]
    Voronoi bend couple  tau / eps^3,  Voronoi twist couple  (kappa x tau) D_hat / eps^3

(in the kernels each division by l, l_hat, e or D_hat is one reciprocal, multiplied in; those of
the rest values, 1 / l_hat and 1 / D_hat, are the model's arrays ``inv_rest_len`` and
``inv_rest_vor_len``, divided once in the model's precision, so the same values as a division here)

The node force is the two-point difference of the element stress and the element couple adds
the two-point difference of the bend couple and the trapezoidal average of the twist couple;
both are gathered per node/element in :mod:`.integrate` (no atomics). The per-element and
per-Voronoi parts are ``@wp.func``s, launched together by :mod:`.loads`.
"""

import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from .array_entry import array_entry_funcs
from .linalg import linalg_funcs
from .model_arrays import model_structs

#: PyElastica adds this to every element length [m] so that a zero-length element divides
#: safely; kept for bit-level agreement in float64 (it is below float32 resolution).
LENGTH_EPS = 1.0e-14


@functools.cache
def rod_kernels(dtype) -> SimpleNamespace:
    """The rod kernels for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    inv_rotate = la.inv_rotate
    RodArrays = model_structs(dtype).RodArrays
    entry = array_entry_funcs(dtype).entry

    @wp.func
    def segment_length(xa: vec3, xb: vec3):
        """|xb - xa| + LENGTH_EPS [m]: the length of the element between nodes xa and xb."""
        return wp.length(xb - xa) + scalar(LENGTH_EPS)

    @wp.func
    def element_geometry(xa: vec3, xb: vec3, Q: mat33, inv_rest_len: scalar):
        """Return (l, t, e, sigma, 1 / l, 1 / l_hat) of one element from its rest length's
        reciprocal (reciprocals multiplied in: one state-dependent division)."""
        dx = xb - xa
        l = segment_length(xa, xb)
        inv_l = scalar(1.0) / l
        t = dx * inv_l
        inv_lh = inv_rest_len
        e = l * inv_lh
        sigma = e * (Q * t) - vec3(scalar(0.0), scalar(0.0), scalar(1.0))
        return l, t, e, sigma, inv_l, inv_lh

    @wp.func
    def element_load_values(
        xa: vec3,
        xb: vec3,
        va: vec3,
        vb: vec3,
        Qj: mat33,
        om: vec3,
        lh: scalar,
        inv_lh: scalar,
        shear: vec3,
        sigma_hat: vec3,
        inertia: vec3,
    ):
        """One element from its node positions/velocities, directors and angular velocity:
        returns (stress Q^T n / e (lab), element-local couple, dilatation e, length l). ``lh``: the
        rest length l_hat [m], ``inv_lh`` its reciprocal."""
        l, t, e, sigma, inv_l, inv_lh = element_geometry(xa, xb, Qj, inv_lh)
        inv_e = lh * inv_l
        n = wp.cw_mul(shear, sigma - sigma_hat)
        e_dot = wp.dot(xb - xa, vb - va) * (inv_l * inv_lh)
        J_om_e = wp.cw_mul(inertia, om) * inv_e
        couple = wp.cross(Qj * t, n) * lh + wp.cross(J_om_e, om) + J_om_e * (e_dot * inv_e)
        return (wp.transpose(Qj) * n) * inv_e, couple, e, l

    @wp.func
    def rod_element_loads(rods: RodArrays, j: wp.int32, xa: vec3, xb: vec3, va: vec3, vb: vec3, Qj: mat33, om: vec3):
        """:func:`element_load_values` of element j with the model's rest values and stiffness."""
        stress, couple, e, l = element_load_values(
            xa,
            xb,
            va,
            vb,
            Qj,
            om,
            entry(rods.rest_len, j),
            entry(rods.inv_rest_len, j),
            entry(rods.shear_diag, j),
            entry(rods.rest_sigma, j),
            entry(rods.inertia_diag, j),
        )
        return stress, couple, e, l

    @wp.func
    def element_load(
        w: wp.int32,
        j: wp.int32,
        rods: RodArrays,
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
        elem_stress: wp.array2d(dtype=vec3),
        elem_couple: wp.array2d(dtype=vec3),
        elem_dilatation: wp.array2d(dtype=scalar),
    ):
        """Element j: stress Q^T n / e (lab) and the element-local couples; stores e; returns l."""
        n0 = rods.elem_node0[j]
        stress, couple, e, l = rod_element_loads(
            rods, j, x[w, n0], x[w, n0 + 1], v[w, n0], v[w, n0 + 1], Q[w, j], omega[w, j]
        )
        elem_stress[w, j] = stress
        elem_couple[w, j] = couple
        elem_dilatation[w, j] = e
        return l

    @wp.func
    def curvature(Qa: mat33, Qb: mat33, inv_dh: scalar):
        """kappa = inv_rotate(Qa, Qb) / D_hat (as a product with 1 / D_hat): shared by the loads and
        ``voronoi_strains`` (the rest curvature), so that a rod at rest has exactly zero bend couple."""
        return inv_rotate(Qa, Qb) * inv_dh

    @wp.func
    def voronoi_load_values(
        Qa: mat33, Qb: mat33, l_a: scalar, l_b: scalar, dh: scalar, inv_dh: scalar, bend: vec3, kappa_hat: vec3
    ):
        """The Voronoi point between two elements (directors Qa, Qb, lengths l_a, l_b; rest Voronoi
        length dh [m], inv_dh its reciprocal): returns (tau / eps^3, (kappa x tau) D_hat / eps^3), both
        in the local frame."""
        kappa = curvature(Qa, Qb, inv_dh)
        eps = scalar(0.5) * (l_a + l_b) * inv_dh
        tau = wp.cw_mul(bend, kappa - kappa_hat)
        inv_eps3 = scalar(1.0) / (eps * eps * eps)
        return tau * inv_eps3, wp.cross(kappa, tau) * (dh * inv_eps3)

    @wp.func
    def rod_voronoi_loads(rods: RodArrays, k: wp.int32, Qa: mat33, Qb: mat33, l_a: scalar, l_b: scalar):
        """:func:`voronoi_load_values` of Voronoi point k with the model's rest values and stiffness."""
        bend, twist = voronoi_load_values(
            Qa,
            Qb,
            l_a,
            l_b,
            entry(rods.rest_vor_len, k),
            entry(rods.inv_rest_vor_len, k),
            entry(rods.bend_diag, k),
            entry(rods.rest_kappa, k),
        )
        return bend, twist

    @wp.func
    def element_and_voronoi_loads(rods: RodArrays, j: wp.int32, x: Any, v: Any, Q: Any, omega: Any):
        """Element j's loads and, where j has a successor in its rod, those of the Voronoi point k
        between them (the successor's length recomputed from its nodes): returns (stress, couple,
        dilatation, k, bend, twist), k = -1 and zero couples without a successor. ``x``, ``v``,
        ``Q``, ``omega`` are one world's rows (array views or shared tiles)."""
        n0 = entry(rods.elem_node0, j)
        stress, couple, e, l = rod_element_loads(rods, j, x[n0], x[n0 + 1], v[n0], v[n0 + 1], Q[j], omega[j])
        k = entry(rods.elem_vor_next, j)
        bend = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        twist = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        if k >= 0:
            l_next = segment_length(x[n0 + 1], x[n0 + 2])
            bend, twist = rod_voronoi_loads(rods, k, Q[j], Q[j + 1], l, l_next)
        return stress, couple, e, k, bend, twist

    @wp.func
    def voronoi_load(
        w: wp.int32,
        k: wp.int32,
        j: wp.int32,
        l_j: scalar,
        l_next: scalar,
        rods: RodArrays,
        Q: wp.array2d(dtype=mat33),
        vor_bend: wp.array2d(dtype=vec3),
        vor_twist: wp.array2d(dtype=vec3),
    ):
        """Voronoi point k between elements j and j + 1 (lengths l_j, l_next): stores tau / eps^3 and
        (kappa x tau) D_hat / eps^3 (local frame)."""
        bend, twist = rod_voronoi_loads(rods, k, Q[w, j], Q[w, j + 1], l_j, l_next)
        vor_bend[w, k] = bend
        vor_twist[w, k] = twist

    @wp.kernel(enable_backward=False, module=la.module)
    def element_strains(
        elem_node0: wp.array(dtype=wp.int32),
        inv_rest_len: wp.array(dtype=scalar),
        x: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        sigma_out: wp.array2d(dtype=vec3),
        length_out: wp.array2d(dtype=scalar),
    ):
        """Shear/stretch strain sigma = e Q t - d3 and length l of every element."""
        w, j = wp.tid()
        n0 = elem_node0[j]
        l, t, e, sigma, inv_l, inv_lh = element_geometry(x[w, n0], x[w, n0 + 1], Q[w, j], inv_rest_len[j])
        sigma_out[w, j] = sigma
        length_out[w, j] = l

    @wp.kernel(enable_backward=False, module=la.module)
    def voronoi_strains(
        vor_elem: wp.array(dtype=wp.int32),
        inv_rest_vor_len: wp.array(dtype=scalar),
        Q: wp.array2d(dtype=mat33),
        kappa_out: wp.array2d(dtype=vec3),
    ):
        """Curvature/twist kappa [1/m] at every Voronoi point."""
        w, k = wp.tid()
        j = vor_elem[k]
        kappa_out[w, k] = curvature(Q[w, j], Q[w, j + 1], inv_rest_vor_len[k])

    return SimpleNamespace(
        element_load=element_load,
        element_load_values=element_load_values,
        rod_element_loads=rod_element_loads,
        rod_voronoi_loads=rod_voronoi_loads,
        element_and_voronoi_loads=element_and_voronoi_loads,
        voronoi_load_values=voronoi_load_values,
        voronoi_load=voronoi_load,
        segment_length=segment_length,
        element_strains=element_strains,
        voronoi_strains=voronoi_strains,
    )
