"""A whole ``RodSolver.step(k)`` in ONE launch: one thread block per world, its state in shared memory.

The per-element passes (:mod:`.loads` -> :mod:`.integrate`) read and write every world's state
from device memory twice per substep. Here each block loads its world's state (x, v, Q, omega and
the muscle strain record) into shared-memory tiles once, runs all k substeps with block-wide
barriers between the phases, and writes the state back once:

    load state -> half drift -> k times [ loads | kick + damp + drift ] -> non-finite check -> store

- *loads*: thread i computes element i (stress, couple, dilatation) and, where element i has a
  successor in its rod, the Voronoi point between them (the successor's length recomputed from
  its nodes, as the fused pass does), node pair i (joint spring-damper + muscle tension, and the
  strain record of the muscle's first pair) and rotational spring i. These read the state and
  write the intermediates (shared tiles).
- *kick*: thread j gathers the loads of element j's start node (and end node, for the last element
  of a rod) and of element j, kicks, clamps, damps and drifts them. Each thread reads only the
  state it writes, so the phase needs no barrier before its writes.

Blocks are narrower than a world when the model has more than 1,024 elements: each thread then
takes elements i, i + block_dim, ... (the trip count is uniform over the block, so every thread
reaches every barrier). The arithmetic is the same ``@wp.func`` bodies as the passes, in the same
order per node and element, so the result equals the passes' result up to the compiler's
contraction of multiply-adds (bitwise on the CPU, where the same kernel runs a single lane per
block and walks the elements in order).

Every per-thread write into a shared tile is ``wp.tile_scatter_masked``: all threads call it,
those with nothing to write pass ``has_value=False``, and it ends with a block barrier. The tile
shapes are the model's sizes, so the kernel is built per model (:func:`block_episode_kernel`) in
a Warp module of its own. Shared memory per block: :func:`block_episode_shared_bytes`.
"""

import functools

import warp as wp

from ..compat import kernel_launch_bounds_supported
from .fatigue import fatigue_kernels
from .integrate import integrate_kernels
from .joints import joint_kernels
from .linalg import linalg_funcs
from .model_arrays import model_structs
from .rod import rod_kernels
from .torques import torque_kernels

#: Warp aligns every shared tile to 16 bytes.
_TILE_ALIGN = 16
#: static shared memory of the compiled kernel on top of its tiles (Warp's allocator base, the block
#: reduction's partials, the runtime's own; read from the compiled cubins of the worm's kernel with
#: ``scripts/kernel_registers.py``: 2,304 bytes for sm_70, 3,328 for sm_90), rounded up
STATIC_SHARED_BYTES = 4096


def _tile_bytes(count: int, item_bytes: int) -> int:
    raw = max(1, count) * item_bytes
    return (raw + _TILE_ALIGN - 1) // _TILE_ALIGN * _TILE_ALIGN


def block_episode_shared_bytes(
    scalar_bytes: int,
    nodes: int,
    elements: int,
    voronoi: int,
    pairs: int,
    springs: int,
    muscles: int,
    fatigue: bool = False,
    torques: bool = False,
) -> int:
    """Shared memory [bytes] one block of the episode kernel requests: the state tiles (x, v on
    nodes; Q, omega on elements; the muscle strain record and, with ``fatigue``, the capacities)
    and the intermediates (element stress, couple and dilatation; Voronoi bend and twist couples;
    pair forces; spring couples; with ``torques``, each element's external couple with its muscle
    torque), each padded to 16 bytes, plus Warp's static reservation."""
    v3, m33, s = 3 * scalar_bytes, 9 * scalar_bytes, scalar_bytes
    tiles = [(nodes, v3), (nodes, v3), (elements, m33), (elements, v3), (muscles, s)] + [(muscles, s)] * bool(fatigue)
    tiles += [
        (elements, v3),
        (elements, v3),
        (elements, s),
        (voronoi, v3),
        (voronoi, v3),
        (pairs, v3),
        (springs, v3),
        (springs, v3),
    ] + [(elements, v3)] * bool(torques)
    return sum(_tile_bytes(n, b) for n, b in tiles) + STATIC_SHARED_BYTES


@functools.cache
def block_episode_kernel(
    dtype,
    nodes: int,
    elements: int,
    voronoi: int,
    pair_count: int,
    spring_count: int,
    muscles: int,
    block_dim: int,
    fatigue: bool = False,
    blocks_per_sm: int = 1,
    torques: bool = False,
):
    """The one-launch ``step(k)`` kernel for a model of these sizes (per world) and precision,
    compiled for blocks of ``block_dim`` threads. Launch with ``wp.launch_tiled(..., dim=(worlds,),
    block_dim=block_dim)``; on the CPU a block runs as one lane (the same kernel, serial).
    ``fatigue``: compile in the muscles' capacity (a shared tile, advanced after every kick phase
    by :func:`.fatigue.fatigue_kernels`' ``capacity_after``); without it the kernel is unchanged.
    ``blocks_per_sm``: the resident blocks per multiprocessor the CUDA compiler budgets registers
    for (``__launch_bounds__(block_dim, blocks_per_sm)``); 1 leaves the block size's own cap.
    ``torques``: compile in the muscle torques (:mod:`.torques`: each element's external couple
    plus its muscle torque at the substep's force time, a shared tile written in the loads phase
    and read by the kick); without it the kernel is unchanged."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    rod, joints, integ = rod_kernels(dtype), joint_kernels(dtype), integrate_kernels(dtype)
    element_and_voronoi_loads = rod.element_and_voronoi_loads
    pair_load, spring_couples = joints.pair_load, joints.spring_couples
    element_drift = integ.element_drift
    capacity_after = fatigue_kernels(dtype).capacity_after
    tq = torque_kernels(dtype)
    load_time, muscle_torque_couple = tq.load_time, tq.muscle_torque_couple
    with_torques = bool(torques)
    structs = model_structs(dtype)
    RodArrays, PairArrays, SpringArrays = structs.RodArrays, structs.PairArrays, structs.SpringArrays
    with_pairs, with_springs = pair_count > 0, spring_count > 0
    element_kick = integ.element_kicks[(with_pairs, with_springs)]

    N, E, V = wp.constant(nodes), wp.constant(elements), wp.constant(max(voronoi, 1))
    P, S, M = wp.constant(max(pair_count, 1)), wp.constant(max(spring_count, 1)), wp.constant(max(muscles, 1))
    has_muscles = muscles > 0
    with_fatigue = bool(fatigue) and has_muscles
    E_count, P_count, S_count, M_count = elements, pair_count, spring_count, muscles
    load_count = max(elements, pair_count, spring_count)

    kernel_options = dict(enable_backward=False, module="unique")
    if kernel_launch_bounds_supported():  # registers capped for the block size (and blocks per SM)
        kernel_options["launch_bounds"] = (block_dim, blocks_per_sm) if blocks_per_sm > 1 else block_dim

    @wp.kernel(**kernel_options)
    def block_episode(
        num_substeps: wp.int32,
        dt: scalar,
        half_dt: scalar,
        rods: RodArrays,
        pairs: PairArrays,
        springs: SpringArrays,
        node_force_ext: wp.array2d(dtype=vec3),
        elem_couple_ext: wp.array2d(dtype=vec3),
        activation: wp.array2d(dtype=scalar),
        force_ceiling: wp.array2d(dtype=scalar),
        x: wp.array2d(dtype=vec3),
        v: wp.array2d(dtype=vec3),
        Q: wp.array2d(dtype=mat33),
        omega: wp.array2d(dtype=vec3),
        muscle_strain_max: wp.array2d(dtype=scalar),
        capacity: wp.array2d(dtype=scalar),
        nonfinite: wp.array(dtype=wp.int32),
        time: wp.array(dtype=scalar),
        torque_amplitude: wp.array2d(dtype=scalar),
        torque_wave_number: wp.array2d(dtype=scalar),
    ):
        w, lane = wp.tid()
        stride = wp.block_dim()
        zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))

        # the world's state, loaded once
        xs = wp.tile_load(x[w], shape=N, storage="shared")
        vs = wp.tile_load(v[w], shape=N, storage="shared")
        Qs = wp.tile_load(Q[w], shape=E, storage="shared")
        oms = wp.tile_load(omega[w], shape=E, storage="shared")
        if wp.static(has_muscles):
            strain = wp.tile_load(muscle_strain_max[w], shape=M, storage="shared")
        else:
            strain = wp.tile_zeros(shape=M, dtype=scalar, storage="shared")
        if wp.static(with_fatigue):
            cap_t = wp.tile_load(capacity[w], shape=M, storage="shared")
        # the intermediates of one substep
        stress_t = wp.tile_zeros(shape=E, dtype=vec3, storage="shared")
        couple_t = wp.tile_zeros(shape=E, dtype=vec3, storage="shared")
        dil_t = wp.tile_zeros(shape=E, dtype=scalar, storage="shared")
        bend_t = wp.tile_zeros(shape=V, dtype=vec3, storage="shared")
        twist_t = wp.tile_zeros(shape=V, dtype=vec3, storage="shared")
        pair_t = wp.tile_zeros(shape=P, dtype=vec3, storage="shared")
        spring_a_t = wp.tile_zeros(shape=S, dtype=vec3, storage="shared")
        spring_b_t = wp.tile_zeros(shape=S, dtype=vec3, storage="shared")
        if wp.static(with_torques):
            couple_ext_t = wp.tile_zeros(shape=E, dtype=vec3, storage="shared")
        time_w = time[w]

        act_w = activation[w]
        ceiling_w = force_ceiling[w]
        elem_trips = (E_count + stride - 1) // stride
        muscle_trips = (M_count + stride - 1) // stride
        load_trips = (load_count + stride - 1) // stride

        # opening half drift: x += dt/2 v, Q <- exp(-dt/2 [omega]x) Q, clamps restored
        for it in range(elem_trips):
            j = wp.min(lane + it * stride, E_count - 1)
            valid = lane + it * stride < E_count
            n = rods.elem_node0[j]
            last = rods.elem_vor_next[j] < 0
            x_start = zero
            x_end = zero
            Q_new = rods.Q_rest[j]
            if valid:  # a lane past the last element reads nothing that another lane writes
                x_start, x_end, Q_new = element_drift(rods, j, half_dt, xs, vs, Qs, oms)
            wp.tile_scatter_masked(xs, n, x_start, valid)
            wp.tile_scatter_masked(xs, n + 1, x_end, valid and last)
            wp.tile_scatter_masked(Qs, j, Q_new, valid)

        for step in range(num_substeps):
            drift = dt
            if step == num_substeps - 1:
                drift = half_dt

            # loads at the midpoint: read the state, write the intermediates
            for it in range(load_trips):
                i = lane + it * stride
                on_elem = i < E_count
                j = wp.min(i, E_count - 1)
                stress, couple, e, k, bend, twist = element_and_voronoi_loads(rods, j, xs, vs, Qs, oms)
                wp.tile_scatter_masked(stress_t, j, stress, on_elem)
                wp.tile_scatter_masked(couple_t, j, couple, on_elem)
                wp.tile_scatter_masked(dil_t, j, e, on_elem)
                wp.tile_scatter_masked(bend_t, wp.max(k, 0), bend, on_elem and k >= 0)
                wp.tile_scatter_masked(twist_t, wp.max(k, 0), twist, on_elem and k >= 0)
                if wp.static(with_torques):
                    t_load = load_time(time_w, step, dt)
                    c_ext = elem_couple_ext[w, j] + muscle_torque_couple(
                        rods, j, Qs, t_load, torque_amplitude[w], torque_wave_number[w]
                    )
                    wp.tile_scatter_masked(couple_ext_t, j, c_ext, on_elem)
                if wp.static(with_pairs):
                    on_pair = i < P_count
                    p = wp.min(i, P_count - 1)
                    f_pair = zero
                    m = int(-1)
                    s_new = scalar(0.0)
                    if on_pair:
                        if wp.static(with_fatigue):
                            f_pair, m, s_new = pair_load(pairs, p, xs, vs, act_w, ceiling_w, strain, cap_t)
                        else:  # the capacity is not read: the device row stands in
                            f_pair, m, s_new = pair_load(pairs, p, xs, vs, act_w, ceiling_w, strain, capacity[w])
                    wp.tile_scatter_masked(pair_t, p, f_pair, on_pair)
                    wp.tile_scatter_masked(strain, wp.max(m, 0), s_new, m >= 0)
                if wp.static(with_springs):
                    on_spring = i < S_count
                    q = wp.min(i, S_count - 1)
                    ca = zero
                    cb = zero
                    if on_spring:
                        ja = springs.spring_elem_a[q]
                        jb = springs.spring_elem_b[q]
                        ca, cb = spring_couples(
                            Qs[ja],
                            Qs[jb],
                            oms[ja],
                            oms[jb],
                            springs.spring_stiffness[q],
                            springs.spring_damping[q],
                            springs.spring_rest_rotation[q],
                        )
                    wp.tile_scatter_masked(spring_a_t, q, ca, on_spring)
                    wp.tile_scatter_masked(spring_b_t, q, cb, on_spring)

            # kick, clamp, damp, drift: each thread reads and writes only its own nodes/element
            for it in range(elem_trips):
                j = wp.min(lane + it * stride, E_count - 1)
                valid = lane + it * stride < E_count
                n = rods.elem_node0[j]
                last = rods.elem_vor_next[j] < 0
                v_start = zero
                x_start = zero
                v_end = zero
                x_end = zero
                om_new = zero
                Q_new = rods.Q_rest[j]
                # two calls, not one on an alias: binding the tile to a new name made Warp request more shared memory
                if wp.static(with_torques):  # this substep's external couples, muscle torques included
                    if valid:
                        v_start, x_start, v_end, x_end, om_new, Q_new = element_kick(
                            rods,
                            pairs,
                            springs,
                            j,
                            dt,
                            drift,
                            node_force_ext[w],
                            couple_ext_t,
                            xs,
                            vs,
                            Qs,
                            oms,
                            stress_t,
                            couple_t,
                            dil_t,
                            bend_t,
                            twist_t,
                            pair_t,
                            spring_a_t,
                            spring_b_t,
                        )
                else:
                    if valid:  # a lane past the last element reads nothing that another lane writes
                        v_start, x_start, v_end, x_end, om_new, Q_new = element_kick(
                            rods,
                            pairs,
                            springs,
                            j,
                            dt,
                            drift,
                            node_force_ext[w],
                            elem_couple_ext[w],
                            xs,
                            vs,
                            Qs,
                            oms,
                            stress_t,
                            couple_t,
                            dil_t,
                            bend_t,
                            twist_t,
                            pair_t,
                            spring_a_t,
                            spring_b_t,
                        )
                wp.tile_scatter_masked(vs, n, v_start, valid)
                wp.tile_scatter_masked(xs, n, x_start, valid)
                wp.tile_scatter_masked(vs, n + 1, v_end, valid and last)
                wp.tile_scatter_masked(xs, n + 1, x_end, valid and last)
                wp.tile_scatter_masked(oms, j, om_new, valid)
                wp.tile_scatter_masked(Qs, j, Q_new, valid)

            if wp.static(with_fatigue):  # the muscles' capacities, one substep on (read after the loads)
                for it in range(muscle_trips):
                    mi = wp.min(lane + it * stride, M_count - 1)
                    on_muscle = lane + it * stride < M_count
                    c_new = scalar(1.0)
                    if on_muscle:
                        c_new = capacity_after(
                            cap_t[mi], act_w[mi], pairs.inv_fatigue_time, pairs.inv_recovery_time, dt
                        )
                    wp.tile_scatter_masked(cap_t, mi, c_new, on_muscle)

        # sticky non-finite flag of the world (as ``flag_nonfinite``)
        for it in range(elem_trips):
            if lane + it * stride < E_count:
                j = lane + it * stride
                n = rods.elem_node0[j]
                ok = wp.isfinite(xs[n]) and wp.isfinite(vs[n]) and wp.isfinite(Qs[j]) and wp.isfinite(oms[j])
                if rods.elem_vor_next[j] < 0:
                    ok = ok and wp.isfinite(xs[n + 1]) and wp.isfinite(vs[n + 1])
                if not ok:
                    nonfinite[w] = 1  # lanes that see a bad value all write the same 1

        wp.tile_store(x[w], xs)
        wp.tile_store(v[w], vs)
        wp.tile_store(Q[w], Qs)
        wp.tile_store(omega[w], oms)
        if wp.static(has_muscles):
            wp.tile_store(muscle_strain_max[w], strain)
        if wp.static(with_fatigue):
            wp.tile_store(capacity[w], cap_t)

    return block_episode


__all__ = ["STATIC_SHARED_BYTES", "block_episode_kernel", "block_episode_shared_bytes"]
