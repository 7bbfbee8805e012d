"""A whole ``RodSolver.step(k)`` in ONE launch: one thread block per world, its state in shared memory.

The per-element passes (:mod:`.loads` -> :mod:`.integrate`) read and write every world's state
from device memory twice per substep. Here each block loads its world's state (x, v, Q, omega and
the muscle strain record) into shared-memory tiles once, runs all k substeps with block-wide
barriers between the phases, and writes the state back once:

    load state -> half drift | k times [ loads | (contact | nodes [| static | nodes]) kick ] -> check -> store

(``|``: a block barrier). The load and the store are plain per-thread loops (thread t copies nodes,
elements and muscles t, t + block_dim, ...; one barrier after the load), not ``wp.tile_load`` /
``wp.tile_store``: those unroll their copy paths over the block and precompute each thread's
offsets, which the compiler kept live from the load across the substep loop to the store (in float32
the worm's kernel, at the 96 registers its block allows, spilled them: a 312-byte stack frame on
sm_90, 48 bytes without). The intermediates' tiles are ``wp.tile_empty``: each substep writes every
entry its phases read before they read it. One block per world, so no grid-stride loop (Warp's
``grid_stride=False``, where this Warp takes it). The phases, and why their barriers suffice:

- *half drift* (opening): thread t drifts node t and element t's frame, reading only the state it
  writes. One barrier after: the loads read the neighbours' nodes.
- *loads*: thread i computes element i (stress, couple, dilatation) and, where element i has a
  successor in its rod, the Voronoi point between them (the successor's length recomputed from
  its nodes, as the fused pass does), with muscle torques element i's external couple, and
  rotational spring i; then the node pairs (joint spring-damper + muscle tension, and the strain
  record of the muscle's first pair) on the lanes of the solver's schedule
  (:func:`warpworm.episode_layout.pair_schedule`: in float32 the muscle pairs and then the joints
  on warps of their own past the elements'; pair p on lane p where the block runs as one lane).
  They read the state (and, with
  fatigue, the capacities) at any index and write only the intermediates, which no load reads; the
  strain record of muscle m is read and written by the thread of its first pair alone. One
  barrier after: the next phases read the intermediates at other threads' indices, and the kick
  overwrites the state read here.
- *contact* (ground plane): thread j's element contact force and couple (and the response the
  static friction is bounded by) from the loads (the neighbouring elements' stresses, the pair
  forces) and the state; it reads the external couple of element j only, which it writes. One
  barrier after: the nodes read the previous element's contact force, and the kick overwrites the
  state read here at the next element's nodes.
- *nodes*: thread t's node's external force plus half of each adjacent element's contact force.
  Without static friction the kick follows with no barrier: it reads only the force of the node
  its own thread has just written. With static friction, a barrier: the static phase reads
  element j's nodes, which other threads own.
- *static* friction: thread j's static force and couple from the total forces and couples;
  writes element j's contact force and couple only (the contact force is read by no static
  thread). A barrier after: the second node phase reads the previous element's static force,
  overwrites the node forces read here, and the kick the state read here.
- *nodes* again: thread t's node's force updated in place (each thread reads and writes only its
  own node), then the kick with no barrier, as above.
- *kick*: thread t gathers the loads of node t (the stresses of the elements it starts and ends,
  its pairs, its external force) and kicks, clamps, damps and drifts it, then does the same for
  element t's frame (:func:`.integrate.integrate_kernels`' ``node_kicks`` and ``frame_kicks``, the
  parts of the passes' ``element_kick``); with fatigue, then thread m advances muscle m's
  capacity. Each thread reads only the state (and capacity) it writes, so the phase needs no
  barrier before its writes. One barrier after: the next substep's loads (or the check and store)
  read the state at every index, and overwrite the intermediates read here.

That is 2 barriers per substep (the reach worm, with or without fatigue), 3 with a ground plane,
5 with its static friction; ``tests/test_episode_barriers.py`` counts them in the compiled PTX.

The block has a thread per node, and in float32 at least the elements' warps plus the node pairs'
(:func:`warpworm.solver.episode_block_dim`). Blocks are narrower
than a world when the model has more than 1,024 nodes: each thread then takes nodes t,
t + block_dim, ... and elements t, t + block_dim, ... in every phase alike (the same thread owns
the same node and element in all of them; the trip counts are uniform over the block, so every
thread reaches every barrier). The arithmetic is the same ``@wp.func`` bodies as the passes, in the same order per
node and element, so the result equals the passes' result up to the compiler's contraction of
multiply-adds (bitwise on the CPU, where the same kernel runs a single lane per block and walks the
elements in order, and with Warp's cooperative CPU blocks, whose lanes switch at the barriers).

Every per-thread write into a shared tile is :mod:`.shared_write`'s ``tile_write`` (the store of
``wp.tile_scatter_masked`` without its barrier): all threads call it, those with nothing to write
pass ``mask=False``; each phase ends with one ``block_barrier()`` where the next one needs it. The
tile shapes are the model's sizes, so the kernel is built per model (:func:`block_episode_kernel`)
in a Warp module of its own. Shared memory per block: :func:`block_episode_shared_bytes`.
"""

import functools
import inspect

import warp as wp

from ..compat import kernel_launch_bounds_supported
from .contact import contact_kernels
from .fatigue import fatigue_kernels
from .integrate import integrate_kernels
from .joints import joint_kernels
from .linalg import linalg_funcs
from .model_arrays import model_structs
from .phase_clocks import PHASE_CLOCK_SLOTS, add_cycles, clock_cycles
from .rod import rod_kernels
from .shared_write import shared_write_funcs
from .torques import torque_kernels

#: Warp aligns every shared tile to 16 bytes.
_TILE_ALIGN = 16
#: static shared memory of the compiled kernel on top of its tiles (Warp's allocator base, the block
#: reduction's partials, the runtime's own; read from the compiled cubins of the worm's kernel with
#: ``scripts/kernel_registers.py``: 4 bytes per thread on sm_70, 1,024 + 4 per thread on sm_90, so
#: 3,968 bytes at the float32 worm's 736 threads), rounded up: enough for blocks up to 768 threads
#: (:func:`static_shared_bytes` grows it past those)
STATIC_SHARED_BYTES = 4096
#: per thread of the block, on top of the base, in the compiled kernels' static shared memory
_STATIC_SHARED_BASE, _STATIC_SHARED_PER_THREAD = 1024, 4


def static_shared_bytes(block_dim: int = 0) -> int:
    """The static shared memory [bytes] reserved for a block of ``block_dim`` threads:
    :data:`STATIC_SHARED_BYTES`, or 1,024 + 4 per thread (sm_90's, the larger) rounded up to 256
    bytes where that is more (blocks of more than 768 threads)."""
    need = _STATIC_SHARED_BASE + _STATIC_SHARED_PER_THREAD * max(0, int(block_dim))
    return max(STATIC_SHARED_BYTES, (need + 255) // 256 * 256)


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
    plane: bool = False,
    plane_static: bool = False,
    block_dim: int = 0,
) -> int:
    """Shared memory [bytes] one block of the episode kernel requests: the state tiles (x, v on
    nodes; Q, omega on elements; the muscle strain record and, with ``fatigue``, the capacities)
    and the intermediates (element stress, couple and dilatation; Voronoi bend and twist couples;
    pair forces; spring couples; with ``torques``, each element's external couple with its muscle
    torque; with a ``plane``, each element's contact force, each node's external force with it and,
    without torques, the external couples with the friction's; with ``plane_static``, the plane's
    response per element), each padded to 16 bytes, plus Warp's static reservation for a block of
    ``block_dim`` threads (:func:`static_shared_bytes`)."""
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
    ] + [(elements, v3)] * bool(torques or plane)
    tiles += [(elements, v3), (nodes, v3)] * bool(plane) + [(elements, s)] * bool(plane and plane_static)
    return sum(_tile_bytes(n, b) for n, b in tiles) + static_shared_bytes(block_dim)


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
    plane: bool = False,
    plane_static: bool = False,
    phase_clocks: bool = False,
    constant_trips: bool = False,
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
    and read by the kick); without it the kernel is unchanged. ``plane``: compile in the ground
    plane's contact and kinetic friction (:mod:`.contact`: two phases after the loads, the
    elements' contact forces, then each node's external force with them), ``plane_static`` its
    static friction (two more: the static forces, then the nodes again); without them the kernel is
    unchanged. ``phase_clocks``: compile in the cycle counts per warp and phase (:mod:`.phase_clocks`),
    added to the kernel's last argument ``clocks`` (worlds x warps x slots); without it ``clocks`` is
    not touched. ``constant_trips``: the threads per block read as the compiled constant
    (:func:`.shared_write.block_threads`), so the loops over a thread's nodes, elements and pairs
    have trip counts the compiler resolves; without it they are read at run time
    (``wp.block_dim()``), the same value."""
    la = linalg_funcs(dtype)
    scalar, vec3, mat33 = la.scalar, la.vec3, la.mat33
    rod, joints, integ = rod_kernels(dtype), joint_kernels(dtype), integrate_kernels(dtype)
    element_and_voronoi_loads = rod.element_and_voronoi_loads
    pair_load, spring_couples = joints.pair_load, joints.spring_couples
    rod_node_drift, rod_element_drift = integ.rod_node_drift, integ.rod_element_drift
    capacity_after = fatigue_kernels(dtype).capacity_after
    tq = torque_kernels(dtype)
    load_time, muscle_torque_couple = tq.load_time, tq.muscle_torque_couple
    with_torques = bool(torques)
    with_plane = bool(plane)
    with_static = with_plane and bool(plane_static)
    with_couple_tile = with_torques or with_plane
    with_clocks = bool(phase_clocks)
    with_constant_trips = bool(constant_trips)
    slot = {name: wp.constant(i) for i, name in enumerate(PHASE_CLOCK_SLOTS)}
    SLOT_ELEMENTS, SLOT_PAIRS, SLOT_SPRINGS = slot["elements"], slot["pairs"], slot["springs"]
    SLOT_LOADS_BARRIER, SLOT_PLANE, SLOT_KICK = slot["loads barrier"], slot["plane"], slot["kick"]
    SLOT_FATIGUE, SLOT_KICK_BARRIER = slot["fatigue"], slot["kick barrier"]
    structs = model_structs(dtype)
    RodArrays, PairArrays, SpringArrays = structs.RodArrays, structs.PairArrays, structs.SpringArrays
    with_pairs, with_springs = pair_count > 0, spring_count > 0
    node_kick = integ.node_kicks[(with_pairs, with_springs)]
    frame_kick = integ.frame_kicks[(with_pairs, with_springs)]
    contact = contact_kernels(dtype)
    element_contact = contact.element_contact[(with_pairs, with_springs)]
    element_static = contact.element_static[(with_pairs, with_springs)]
    node_force_with_contact = contact.node_force_with_contact
    shared = shared_write_funcs(dtype)
    tile_write, block_barrier, block_threads = shared.tile_write, shared.block_barrier, shared.block_threads
    fresh_index = shared.fresh_index

    N, E, V = wp.constant(nodes), wp.constant(elements), wp.constant(max(voronoi, 1))
    BLOCK_DIM = wp.constant(block_dim)
    P, S, M = wp.constant(max(pair_count, 1)), wp.constant(max(spring_count, 1)), wp.constant(max(muscles, 1))
    has_muscles = muscles > 0
    with_fatigue = bool(fatigue) and has_muscles
    N_count, E_count, P_count, S_count, M_count = nodes, elements, pair_count, spring_count, muscles
    load_count = max(elements, spring_count)

    kernel_options = dict(enable_backward=False, module="unique")
    if kernel_launch_bounds_supported():  # registers capped for the block size (and blocks per SM)
        kernel_options["launch_bounds"] = (block_dim, blocks_per_sm) if blocks_per_sm > 1 else block_dim
    if "grid_stride" in inspect.signature(wp.kernel).parameters:  # one block per world: no grid-stride loop
        kernel_options["grid_stride"] = False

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
        elem_contact: wp.array(dtype=wp.int32),
        elem_volume: wp.array(dtype=scalar),
        plane_origin: vec3,
        plane_normal: vec3,
        plane_k: scalar,
        plane_nu: scalar,
        plane_tol: scalar,
        kinetic_mu: vec3,
        static_mu: vec3,
        slip_tol: scalar,
        friction: wp.int32,
        clocks: wp.array3d(dtype=wp.int64),
        pair_schedule: wp.array2d(dtype=wp.int32),
    ):
        w, lane = wp.tid()
        stride = wp.block_dim()
        if wp.static(with_constant_trips):  # a constant: the trip counts below are the compiler's to resolve
            stride = block_threads()
        zero = vec3(scalar(0.0), scalar(0.0), scalar(0.0))

        # the world's state, loaded once: thread t copies nodes, elements and muscles t, t + stride, ...
        # (plain per-thread loops, not tile_load: its unrolled copy paths precompute per-thread offsets
        # that the compiler keeps live across the substep loop for the tile_store at the end)
        xs = wp.tile_empty(shape=N, dtype=vec3, storage="shared")
        vs = wp.tile_empty(shape=N, dtype=vec3, storage="shared")
        Qs = wp.tile_empty(shape=E, dtype=mat33, storage="shared")
        oms = wp.tile_empty(shape=E, dtype=vec3, storage="shared")
        if wp.static(has_muscles):
            strain = wp.tile_empty(shape=M, dtype=scalar, storage="shared")
        else:
            strain = wp.tile_zeros(shape=M, dtype=scalar, storage="shared")
        if wp.static(with_fatigue):
            cap_t = wp.tile_empty(shape=M, dtype=scalar, storage="shared")
        for it in range((N_count + stride - 1) // stride):
            n = wp.min(lane + it * stride, N_count - 1)
            on_node = lane + it * stride < N_count
            tile_write(xs, n, x[w, n], on_node)
            tile_write(vs, n, v[w, n], on_node)
        for it in range((E_count + stride - 1) // stride):
            j = wp.min(lane + it * stride, E_count - 1)
            on_elem = lane + it * stride < E_count
            tile_write(Qs, j, Q[w, j], on_elem)
            tile_write(oms, j, omega[w, j], on_elem)
        if wp.static(has_muscles):
            for it in range((M_count + stride - 1) // stride):
                mi = wp.min(lane + it * stride, M_count - 1)
                on_muscle = lane + it * stride < M_count
                tile_write(strain, mi, muscle_strain_max[w, mi], on_muscle)
                if wp.static(with_fatigue):
                    tile_write(cap_t, mi, capacity[w, mi], on_muscle)
        # the intermediates of one substep, uninitialized: each substep writes every entry its phases read
        # before they read them (the one-entry stand-ins of a model without Voronoi points, pairs or
        # springs are never read)
        stress_t = wp.tile_empty(shape=E, dtype=vec3, storage="shared")
        couple_t = wp.tile_empty(shape=E, dtype=vec3, storage="shared")
        dil_t = wp.tile_empty(shape=E, dtype=scalar, storage="shared")
        bend_t = wp.tile_empty(shape=V, dtype=vec3, storage="shared")
        twist_t = wp.tile_empty(shape=V, dtype=vec3, storage="shared")
        pair_t = wp.tile_empty(shape=P, dtype=vec3, storage="shared")
        spring_a_t = wp.tile_empty(shape=S, dtype=vec3, storage="shared")
        spring_b_t = wp.tile_empty(shape=S, dtype=vec3, storage="shared")
        if wp.static(with_couple_tile):
            couple_ext_t = wp.tile_empty(shape=E, dtype=vec3, storage="shared")
        if wp.static(with_plane):
            contact_t = wp.tile_empty(shape=E, dtype=vec3, storage="shared")
            force_t = wp.tile_empty(shape=N, dtype=vec3, storage="shared")
        if wp.static(with_static):
            response_t = wp.tile_empty(shape=E, dtype=scalar, storage="shared")
        time_w = time[w]

        act_w = activation[w]
        ceiling_w = force_ceiling[w]
        elem_trips = (E_count + stride - 1) // stride
        node_trips = (N_count + stride - 1) // stride
        # the node pairs' lanes: the solver's schedule (warpworm.episode_layout) where the block runs
        # as compiled, else pair p on lane p % stride (a CPU block of one lane)
        scheduled = stride == BLOCK_DIM
        pair_trips = (P_count + stride - 1) // stride
        first_pair = int(-1)  # the lane's pair in the first trip, read once for all substeps
        if scheduled:
            pair_trips = pair_schedule.shape[0]
            first_pair = pair_schedule[0, lane]
            if first_pair < 0:  # the schedule fills a trip before the next: no pair in any trip
                pair_trips = 0
        muscle_trips = (M_count + stride - 1) // stride
        load_trips = (load_count + stride - 1) // stride

        block_barrier()  # the drift reads nodes that other threads loaded

        # opening half drift: x += dt/2 v, Q <- exp(-dt/2 [omega]x) Q, clamps restored (each thread
        # its own nodes and elements; a lane past the last one reads nothing that another lane writes)
        for it in range(node_trips):
            n = wp.min(lane + it * stride, N_count - 1)
            on_node = lane + it * stride < N_count
            if on_node:
                tile_write(xs, n, rod_node_drift(rods, n, half_dt, xs, vs), True)
        for it in range(elem_trips):
            j = wp.min(lane + it * stride, E_count - 1)
            if lane + it * stride < E_count:
                tile_write(Qs, j, rod_element_drift(rods, j, half_dt, Qs, oms), True)
        block_barrier()  # the loads read the neighbours' drifted nodes

        t_clock = wp.int64(0)
        if wp.static(with_clocks):
            t_clock = clock_cycles()
        for step in range(num_substeps):
            drift = dt
            if step == num_substeps - 1:
                drift = half_dt

            # loads at the midpoint: read the state, write the intermediates
            for it in range(load_trips):
                i = lane + it * stride
                on_elem = i < E_count
                j = wp.min(i, E_count - 1)
                # the writes inside the branch: a lane past the last element (a whole warp of them
                # skips) writes nothing, and a lane that computes needs no select of defaults
                if on_elem:
                    stress, couple, e, k, bend, twist = element_and_voronoi_loads(rods, j, xs, vs, Qs, oms)
                    tile_write(stress_t, j, stress, True)
                    tile_write(couple_t, j, couple, True)
                    tile_write(dil_t, j, e, True)
                    tile_write(bend_t, wp.max(k, 0), bend, k >= 0)
                    tile_write(twist_t, wp.max(k, 0), twist, k >= 0)
                if wp.static(with_torques):
                    t_load = load_time(time_w, step, dt)
                    c_ext = elem_couple_ext[w, j] + muscle_torque_couple(
                        rods, j, Qs, t_load, torque_amplitude[w], torque_wave_number[w]
                    )
                    tile_write(couple_ext_t, j, c_ext, on_elem)
                if wp.static(with_clocks):
                    t_clock = add_cycles(clocks, w, lane, SLOT_ELEMENTS, t_clock)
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
                    tile_write(spring_a_t, q, ca, on_spring)
                    tile_write(spring_b_t, q, cb, on_spring)
                if wp.static(with_clocks):
                    t_clock = add_cycles(clocks, w, lane, SLOT_SPRINGS, t_clock)
            # the node pairs (joints, muscles) on the lanes of the schedule: the muscles' on the
            # warps past the elements' (and the joints' past those, or on element lanes after their
            # elements); a lane without pairs skips the loop
            if wp.static(with_pairs):
                for it in range(pair_trips):
                    i = lane + it * stride
                    if scheduled:
                        i = first_pair
                        if it > 0:
                            i = pair_schedule[it, lane]
                    if i >= 0 and i < P_count:  # a warp without pairs in this trip skips it whole
                        f_pair = zero
                        m = int(-1)
                        s_new = scalar(0.0)
                        if wp.static(with_fatigue):
                            f_pair, m, s_new = pair_load(pairs, i, xs, vs, act_w, ceiling_w, strain, cap_t)
                        else:  # the capacity is not read: the device row stands in
                            f_pair, m, s_new = pair_load(pairs, i, xs, vs, act_w, ceiling_w, strain, capacity[w])
                        tile_write(pair_t, i, f_pair, True)
                        tile_write(strain, wp.max(m, 0), s_new, m >= 0)
            if wp.static(with_clocks):
                t_clock = add_cycles(clocks, w, lane, SLOT_PAIRS, t_clock)
            # the next phases read the intermediates at other threads' indices, and the kick
            # overwrites the state the loads read at other threads' indices
            block_barrier()
            if wp.static(with_clocks):
                t_clock = add_cycles(clocks, w, lane, SLOT_LOADS_BARRIER, t_clock)

            if wp.static(with_plane):
                # the plane's contact (after every other load: it reads each node's total force)
                for it in range(elem_trips):
                    j = wp.min(lane + it * stride, E_count - 1)
                    valid = lane + it * stride < E_count
                    f_c = zero
                    c_c = zero
                    r_c = scalar(0.0)
                    if valid:
                        f_c, c_c, r_c = element_contact(
                            rods,
                            pairs,
                            j,
                            elem_contact,
                            elem_volume,
                            plane_origin,
                            plane_normal,
                            plane_k,
                            plane_nu,
                            plane_tol,
                            kinetic_mu,
                            slip_tol,
                            node_force_ext[w],
                            pair_t,
                            stress_t,
                            xs,
                            vs,
                            Qs,
                            oms,
                        )
                    c_ext = elem_couple_ext[w, j]
                    if wp.static(with_torques):
                        c_ext = couple_ext_t[j]
                    if friction != 0:
                        c_ext = c_ext + c_c
                    tile_write(contact_t, j, f_c, valid)
                    tile_write(couple_ext_t, j, c_ext, valid)
                    if wp.static(with_static):
                        tile_write(response_t, j, r_c, valid)
                # the nodes read the neighbouring element's contact force; the kick overwrites the
                # nodes and frames the contact read at the neighbours
                block_barrier()
                # each node's external force with half of each adjacent element's contact force
                for it in range(node_trips):
                    n = wp.min(lane + it * stride, N_count - 1)
                    on_node = lane + it * stride < N_count
                    tile_write(force_t, n, node_force_with_contact(rods, n, node_force_ext[w], contact_t), on_node)
                # without static friction the kick follows with no barrier: it reads only the
                # forces of the nodes its own thread has just written
                if wp.static(with_static):
                    # the static friction reads the next element's start node and overwrites the
                    # contact forces the nodes read at the previous element
                    block_barrier()
                    # static friction: reads the forces and couples with the kinetic friction in them
                    for it in range(elem_trips):
                        j = wp.min(lane + it * stride, E_count - 1)
                        valid = lane + it * stride < E_count
                        f_s = zero
                        c_s = couple_ext_t[j]
                        if valid:
                            f_s, c_s = element_static(
                                rods,
                                pairs,
                                springs,
                                j,
                                elem_contact,
                                elem_volume,
                                plane_origin,
                                plane_normal,
                                plane_tol,
                                static_mu,
                                slip_tol,
                                response_t[j],
                                c_s,
                                force_t,
                                pair_t,
                                spring_a_t,
                                spring_b_t,
                                stress_t,
                                couple_t,
                                bend_t,
                                twist_t,
                                xs,
                                vs,
                                Qs,
                                oms,
                            )
                        tile_write(contact_t, j, f_s, valid)
                        tile_write(couple_ext_t, j, c_s, valid)
                    # the nodes read the previous element's static force and overwrite the nodes'
                    # forces the static friction read at the neighbours; the kick overwrites the
                    # nodes and frames it read there
                    block_barrier()
                    # each thread reads and writes only its own nodes (in place), then kicks them
                    for it in range(node_trips):
                        n = wp.min(lane + it * stride, N_count - 1)
                        on_node = lane + it * stride < N_count
                        tile_write(force_t, n, node_force_with_contact(rods, n, force_t, contact_t), on_node)

            if wp.static(with_clocks and with_plane):
                t_clock = add_cycles(clocks, w, lane, SLOT_PLANE, t_clock)
            # kick, clamp, damp, drift: each thread reads and writes only its own nodes and elements
            # (two calls, not one on an alias: binding a tile to a new name made Warp request more
            # shared memory); a lane past the last node or element reads nothing another lane writes
            for it in range(node_trips):
                n = wp.min(lane + it * stride, N_count - 1)
                on_node = lane + it * stride < N_count
                if on_node:  # the writes inside the branch: no select of defaults
                    if wp.static(with_plane):  # the nodes' forces with the plane's
                        v_new, x_new = node_kick(rods, pairs, n, dt, drift, force_t, xs, vs, stress_t, pair_t)
                    else:
                        v_new, x_new = node_kick(rods, pairs, n, dt, drift, node_force_ext[w], xs, vs, stress_t, pair_t)
                    tile_write(vs, n, v_new, True)
                    tile_write(xs, n, x_new, True)
            for it in range(elem_trips):
                j = wp.min(lane + it * stride, E_count - 1)
                valid = lane + it * stride < E_count
                if valid:  # the writes inside the branch: no select of defaults
                    if wp.static(with_couple_tile):  # this substep's couples: muscle torques, the plane's friction
                        om_new, Q_new = frame_kick(
                            rods,
                            springs,
                            j,
                            dt,
                            drift,
                            couple_ext_t,
                            Qs,
                            oms,
                            couple_t,
                            dil_t,
                            bend_t,
                            twist_t,
                            spring_a_t,
                            spring_b_t,
                        )
                    else:
                        om_new, Q_new = frame_kick(
                            rods,
                            springs,
                            j,
                            dt,
                            drift,
                            elem_couple_ext[w],
                            Qs,
                            oms,
                            couple_t,
                            dil_t,
                            bend_t,
                            twist_t,
                            spring_a_t,
                            spring_b_t,
                        )
                    tile_write(oms, j, om_new, True)
                    tile_write(Qs, j, Q_new, True)
            if wp.static(with_clocks):
                t_clock = add_cycles(clocks, w, lane, SLOT_KICK, t_clock)

            # the muscles' capacities, one substep on: each thread reads and writes its own muscles, which
            # only the loads read (before the barrier behind them), so no barrier of their own
            if wp.static(with_fatigue):
                for it in range(muscle_trips):
                    mi = wp.min(lane + it * stride, M_count - 1)
                    on_muscle = lane + it * stride < M_count
                    c_new = scalar(1.0)
                    if on_muscle:
                        c_new = capacity_after(
                            cap_t[mi], act_w[mi], pairs.inv_fatigue_time, pairs.inv_recovery_time, dt
                        )
                    tile_write(cap_t, mi, c_new, on_muscle)
                if wp.static(with_clocks):
                    t_clock = add_cycles(clocks, w, lane, SLOT_FATIGUE, t_clock)
            # the state and capacities before the next loads (or the store), the intermediates
            # free to be overwritten
            block_barrier()
            if wp.static(with_clocks):
                t_clock = add_cycles(clocks, w, lane, SLOT_KICK_BARRIER, t_clock)

        # the world and lane anew: the store's addresses are computed here, not kept live (or
        # spilled) across the substep loop from the load's
        w = fresh_index(w)
        lane = fresh_index(lane)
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

        # the state written back, each thread its own nodes, elements and muscles, as loaded
        for it in range((N_count + stride - 1) // stride):
            if lane + it * stride < N_count:
                n = lane + it * stride
                x[w, n] = xs[n]
                v[w, n] = vs[n]
        for it in range((E_count + stride - 1) // stride):
            if lane + it * stride < E_count:
                j = lane + it * stride
                Q[w, j] = Qs[j]
                omega[w, j] = oms[j]
        if wp.static(has_muscles):
            for it in range((M_count + stride - 1) // stride):
                if lane + it * stride < M_count:
                    mi = lane + it * stride
                    muscle_strain_max[w, mi] = strain[mi]
                    if wp.static(with_fatigue):
                        capacity[w, mi] = cap_t[mi]

    return block_episode


__all__ = ["STATIC_SHARED_BYTES", "block_episode_kernel", "block_episode_shared_bytes", "static_shared_bytes"]
