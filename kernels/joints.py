"""Connections between rods: node-pair forces (spring-damper joints and muscle contraction)
and element-pair couples (rotational springs), batched over worlds.

Node pairs ``p`` join node ``a = pair_node_a[p]`` and node ``b = pair_node_b[p]`` of one world
(of the same or different rods). Each pair carries

- a penalty spring-damper (PyElastica's ``FreeJoint`` plus a rest offset):
  ``F = k (d - d_hat) + nu (v_b - v_a)`` with ``d = x_b - x_a`` [N], lab frame;
- optionally a muscle ``m = pair_muscle[p]`` (else -1): one pair per element of the muscle
  rod, carrying the active tension ``F_m = A lambda pi r^2`` [N] along that element (times the
  muscle's capacity f at the substep's midpoint when fatigue is on, :mod:`.fatigue`),
  ``F += F_m (x_b - x_a) / |x_b - x_a|`` (node a pulled toward b, b back toward a). Summed over
  the muscle's elements, node 0 is pulled toward node 1 and the last node back toward the one
  before it, and interior nodes feel the tension's resultant, which is zero
  for a straight muscle and straightens a kinked one (the contraction is a stress inside the
  fibre, so a muscle cannot buckle under its own pull).

``F`` acts on node a, ``-F`` on node b: equal and opposite, so linear momentum is conserved.
The pair force is stored per pair and gathered per node in :mod:`.integrate` through a
compressed list (no atomics, so every device adds in the same order: results are bitwise
reproducible). The first pair of each muscle also records the largest ``|strain|`` of the
muscle's end-to-end chord, ``| |x_last - x_first| / L_hat - 1 |``, seen at any substep midpoint
since the last reset.

Element pairs ``s`` (rotational springs, PyElastica's ``FixedJoint`` torque) couple element
``a`` and ``b``: with the relative rotation ``C = Q_a Q_b^T`` and its rest value ``C_hat``,
the rotation vector ``phi = inv_rotate(I, (C^T C_hat)^T)`` in b's frame is turned to the lab
frame, ``T = kt Q_b^T phi - nut (Q_b^T w_b - Q_a^T w_a)``, and applied as ``-Q_a T`` on a and
``+Q_b T`` on b (local frames).
"""

import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from .array_entry import array_entry_funcs
from .fatigue import fatigue_kernels
from .linalg import linalg_funcs
from .model_arrays import model_structs


@functools.cache
def joint_kernels(dtype) -> SimpleNamespace:
    """The connection kernels for one precision (``wp.float32`` or ``wp.float64``)."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    inv_rotate = la.inv_rotate
    capacity_after = fatigue_kernels(dtype).capacity_after
    entry = array_entry_funcs(dtype).entry
    structs = model_structs(dtype)
    PairArrays, SpringArrays = structs.PairArrays, structs.SpringArrays

    @wp.func
    def pair_force_value(
        xa: vec3,
        xb: vec3,
        va: vec3,
        vb: vec3,
        stiffness: scalar,
        damping: scalar,
        rest_offset: vec3,
        m: wp.int32,
        activation: scalar,
        force_ceiling: scalar,
        muscle_area: scalar,
    ):
        """Force [N] on node a of a pair (node b gets its negative) from the nodes' positions and
        velocities: the spring-damper, plus, if ``m >= 0``, the tension A lambda pi r^2 of muscle m
        (``activation`` A, already scaled by the capacity where fatigue is on; ``force_ceiling``
        lambda [Pa]; ``muscle_area`` pi r^2 [m^2])."""
        d = xb - xa
        f = stiffness * (d - rest_offset) + damping * (vb - va)
        if m >= 0:
            f = f + (activation * force_ceiling * muscle_area / wp.length(d)) * d
        return f

    @wp.func
    def chord_strain(x_first: vec3, x_last: vec3, rest_length: scalar):
        """| |x_last - x_first| / L_hat - 1 |: the strain of a muscle's end-to-end chord [-]."""
        chord = wp.length(x_last - x_first)
        return wp.abs(chord / rest_length - scalar(1.0))

    @wp.func
    def pair_load(
        pairs: PairArrays,
        p: wp.int32,
        x: Any,
        v: Any,
        activation: Any,
        force_ceiling: Any,
        muscle_strain_max: Any,
        capacity: Any,
    ):
        """Pair p: the force on its node a (node b gets its negative) and, for the first pair of a
        muscle, the muscle's new strain record max(old, chord strain). Returns (force, m, record):
        m is the muscle whose record to store, or -1. The arguments after p are one world's rows;
        ``capacity`` (the muscles' capacities at the substep's start) is read only with fatigue on."""
        a = entry(pairs.pair_node_a, p)
        b = entry(pairs.pair_node_b, p)
        m = entry(pairs.pair_muscle, p)
        act = scalar(0.0)
        ceiling = scalar(0.0)
        area = scalar(0.0)
        if m >= 0:
            act = activation[m]
            ceiling = force_ceiling[m]
            area = entry(pairs.muscle_area, m)
            if pairs.fatigue_on != 0:  # the capacity at the substep's midpoint, where the loads are taken
                act = act * capacity_after(
                    capacity[m], act, pairs.inv_fatigue_time, pairs.inv_recovery_time, scalar(0.5) * pairs.fatigue_dt
                )
        f = pair_force_value(
            x[a],
            x[b],
            v[a],
            v[b],
            entry(pairs.pair_stiffness, p),
            entry(pairs.pair_damping, p),
            entry(pairs.pair_rest_offset, p),
            m,
            act,
            ceiling,
            area,
        )
        recorded = int(-1)
        record = scalar(0.0)
        if m >= 0:
            if entry(pairs.muscle_first_pair, m) == p:
                strain = chord_strain(
                    x[entry(pairs.muscle_node_first, m)],
                    x[entry(pairs.muscle_node_last, m)],
                    entry(pairs.muscle_rest_length, m),
                )
                recorded = m
                record = wp.max(muscle_strain_max[m], strain)
        return f, recorded, record

    @wp.func
    def pair_force(
        w: wp.int32,
        p: wp.int32,
        pairs: PairArrays,
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        activation: wp.array2d(dtype=scalar),
        force_ceiling: wp.array2d(dtype=scalar),
        pair_force_out: wp.array2d(dtype=vec3),
        muscle_strain_max: wp.array2d(dtype=scalar),
        capacity: wp.array2d(dtype=scalar),
    ):
        """:func:`pair_load` of pair p in world w, stored."""
        f, m, record = pair_load(
            pairs, p, x[w], v[w], activation[w], force_ceiling[w], muscle_strain_max[w], capacity[w]
        )
        pair_force_out[w, p] = f
        if m >= 0:
            muscle_strain_max[w, m] = record

    @wp.func
    def spring_couples(
        Qa: mat33, Qb: mat33, om_a: vec3, om_b: vec3, stiffness: scalar, damping: scalar, rest_rotation: mat33
    ):
        """The couples (on a, on b; local frames) [N m] of one rotational spring-damper."""
        dev = wp.transpose(Qa * wp.transpose(Qb)) * rest_rotation
        identity = mat33(
            scalar(1.0),
            scalar(0.0),
            scalar(0.0),
            scalar(0.0),
            scalar(1.0),
            scalar(0.0),
            scalar(0.0),
            scalar(0.0),
            scalar(1.0),
        )
        phi = inv_rotate(identity, wp.transpose(dev))
        dev_omega = wp.transpose(Qb) * om_b - wp.transpose(Qa) * om_a
        torque = stiffness * (wp.transpose(Qb) * phi) - damping * dev_omega
        return -(Qa * torque), Qb * torque

    @wp.kernel(enable_backward=False, module=la.module)
    def element_pair_couples(
        springs: SpringArrays,
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
        # outputs (local frames of a and b)
        couple_a: wp.array2d(dtype=vec3),
        couple_b: wp.array2d(dtype=vec3),
    ):
        """Rotational spring-damper couples on both elements of every element pair."""
        w, s = wp.tid()
        ja = springs.spring_elem_a[s]
        jb = springs.spring_elem_b[s]
        ca, cb = spring_couples(
            Q[w, ja],
            Q[w, jb],
            omega[w, ja],
            omega[w, jb],
            springs.spring_stiffness[s],
            springs.spring_damping[s],
            springs.spring_rest_rotation[s],
        )
        couple_a[w, s] = ca
        couple_b[w, s] = cb

    return SimpleNamespace(
        pair_force=pair_force,
        pair_load=pair_load,
        pair_force_value=pair_force_value,
        chord_strain=chord_strain,
        spring_couples=spring_couples,
        element_pair_couples=element_pair_couples,
    )
