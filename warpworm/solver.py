"""RodSolver: advances every world of a Model by position-Verlet substeps.

Launch order (PyElastica's ``PositionVerlet``) for ``step(k)``:

    kinematic_half_step, then k times:
        substep_loads (elements + Voronoi points + joints/muscles) -> [element_pair_couples] -> dynamic_step

``dynamic_step`` ends with the drift that closes one substep and opens the next (dt), or the
closing half drift (dt/2) on the last substep. Each kernel is launched once over
``(num_worlds, max(elements, pairs))`` or ``(num_worlds, elements)``: two launches per substep
(three with rotational springs). No Python loop over worlds, rods or joints.

``path="passes_unfused"`` splits the load launch into its three passes (element loads, Voronoi
loads, pair forces; bitwise the same result), to time them apart.

On the CPU the default is the per-rod form (``path="per_rod"``): ``[pair_forces] ->
[element_pair_couples] -> rod_substep``, the last over ``(num_worlds, rods)``, one thread walking
each rod and doing the loads and the kick/drift of its elements and nodes in one pass (one launch
per substep for rods without connections; bitwise the same result).
After the substeps one ``flag_nonfinite`` launch marks the worlds whose state holds a NaN/inf.

On CUDA the default is the episode kernel (``path="episode"``, :mod:`warpworm.kernels.block_episode`):
the whole ``step(k)`` call is ONE launch, one thread block per world, the world's state loaded into
shared memory once, the k substeps run with block barriers between the load phase and the
kick/drift phase, and the state written back once (the non-finite check included). It is chosen
wherever the model's tiles fit the device's shared memory per block; otherwise the per-element
passes run (``path="passes"``), and :attr:`RodSolver.path_reason` says why.

On devices that support it (CUDA always; CPU with Warp >= 1.19) a whole ``step(k)`` call is
captured once as a graph and replayed on later calls with the same state, control and k.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import warp as wp

from .episode_layout import WARP, pair_schedule, spare_pair_lanes, whole_warps
from .fatigue import MuscleFatigue
from .kernels import all_kernels
from .kernels.block_episode import block_episode_kernel, block_episode_shared_bytes
from .kernels.model_arrays import STRUCTS, model_arrays, model_structs
from .kernels.phase_clocks import PHASE_CLOCK_SLOTS
from .model import Control, Model, State

#: the ways :class:`RodSolver` can run a substep (see its docstring)
PATHS = ("episode", "passes", "passes_unfused", "per_rod")
#: threads per block of the episode kernel are at most this (CUDA's limit)
MAX_BLOCK_DIM = 1024


#: dt above this fraction of :func:`stable_dt_estimate` is rejected (measured: a clamped
#: cantilever and a worm helix both ran 20,000 substeps at 0.9x and blew up at 1.0x).
STABILITY_LIMIT_FRACTION = 0.9
#: dt above this fraction warns: less than the 2x stability margin we recommend.
STABILITY_MARGIN_FRACTION = 0.5


def spare_pair_warps(model: Model) -> bool:
    """Whether the episode kernel computes the node pairs on warps of their own, past the
    elements' (:func:`warpworm.episode_layout.pair_schedule`): the muscle pairs, then the joints, in
    float32, where that was measured faster; in float64 the pairs sit on lanes 0, 1, ...
    (docs/performance.md)."""
    return model.dtype == wp.float32 and model.muscle_count > 0


def episode_block_dim(model: Model) -> int:
    """Threads per block of the episode kernel: one per node (or element, node pair or spring,
    whichever is most), rounded up to whole warps of 32; with :func:`spare_pair_warps`, at least the
    elements' warps plus the spare warps that take the node pairs off them
    (:func:`warpworm.episode_layout.spare_pair_lanes`). At most :data:`MAX_BLOCK_DIM` (larger
    models loop). A thread kicks its node and its element (:mod:`warpworm.kernels.block_episode`)."""
    work = max(model.node_count, model.element_count, model.pair_count, model.spring_count, 1)
    block = whole_warps(work)
    if spare_pair_warps(model):
        spare = spare_pair_lanes(model.host.pair_muscle[: model.pair_count])
        block = max(block, whole_warps(model.element_count) + spare)
    return min(MAX_BLOCK_DIM, block)


def episode_shared_bytes(model: Model, *, fatigue: bool = False) -> int:
    """Shared memory [bytes] one block of the episode kernel needs for ``model`` (state and
    intermediates of one world, with the muscles' capacities where ``fatigue``; see
    :func:`warpworm.kernels.block_episode.block_episode_shared_bytes`)."""
    return block_episode_shared_bytes(
        np.dtype(model.np_dtype).itemsize,
        model.node_count,
        model.element_count,
        model.voronoi_count,
        model.pair_count,
        model.spring_count,
        model.muscle_count,
        fatigue and model.muscle_count > 0,
        model.has_muscle_torques,
        model.plane is not None,
        model.plane is not None and model.plane.has_static_friction,
        block_dim=episode_block_dim(model),
    )


def choose_path(model: Model, requested: str | None = None, *, fatigue: bool = False) -> tuple[str, str]:
    """``(path, reason)``: how :class:`RodSolver` steps ``model`` on its device.

    ``requested=None`` picks the default: on CUDA the episode kernel where one world's tiles fit the
    device's shared memory per block, else the per-element passes; on the CPU the per-rod pass
    (measured fastest there: docs/performance.md).
    An explicit ``"episode"`` that cannot fit raises ``ValueError`` with the reason.
    """
    if requested is not None and requested not in PATHS:
        raise ValueError(f"path must be one of {', '.join(PATHS)} or None, got {requested!r}")
    device = wp.get_device(model.device)
    need = episode_shared_bytes(model, fatigue=fatigue)
    if device.is_cuda:
        limit = int(getattr(device, "max_shared_memory_per_block", 0) or 0)
        where = f"{device.name} ({device.alias}) allows {limit} B per block"
    else:
        limit, where = _CPU_SHARED_BYTES, f"the CPU tile runtime allows {_CPU_SHARED_BYTES} B per block"
    fits = need <= limit
    precision = np.dtype(model.np_dtype).name
    if requested == "episode" and not fits:
        raise ValueError(f"path='episode': one world needs {need} B of shared memory in {precision}; {where}")
    if requested is not None:
        return requested, "requested"
    if device.is_cpu:
        return "per_rod", "CPU default: one thread per rod, measured fastest there"
    if fits:
        return "episode", f"one world's state and intermediates fit shared memory: {need} B in {precision}; {where}"
    return "passes", f"one world needs {need} B of shared memory in {precision}, more than {where}"


#: Warp's CPU tile runtime gives a block a fixed 256 KiB of "shared" memory
_CPU_SHARED_BYTES = 256 * 1024


def pack_model_arrays(
    model: Model,
    node_damp_factor: wp.array,
    elem_damp_rate: wp.array,
    *,
    dt: float = 0.0,
    fatigue: MuscleFatigue | None = None,
) -> tuple:
    """The model's constant arrays as the kernels' three struct arguments (:mod:`warpworm.kernels.model_arrays`):
    rods (with the damping factors of the solver's dt), node pairs and muscles (with the fatigue
    law's constants, ``fatigue_on = 0`` where ``fatigue`` is None), rotational springs."""
    structs = model_structs(model.dtype)
    scalar = model.types.scalar
    made_here = dict(
        node_damp_factor=node_damp_factor,
        elem_damp_rate=elem_damp_rate,
        fatigue_on=wp.int32(0 if fatigue is None else 1),
        inv_fatigue_time=scalar(0.0 if fatigue is None else 1.0 / fatigue.fatigue_time),
        inv_recovery_time=scalar(0.0 if fatigue is None else 1.0 / fatigue.recovery_time),
        fatigue_dt=scalar(dt),
    )
    out = []
    for key, name in STRUCTS.items():
        struct = getattr(structs, name)()
        for entry in model_arrays(struct=key):
            value = made_here[entry.name] if entry.source == "solver" else getattr(model.arrays, entry.name)
            setattr(struct, entry.name, value)
        out.append(struct)
    rods, pairs, springs = out
    return rods, pairs, springs


def stable_dt_estimate(model: Model) -> float:
    """Estimate of the largest stable substep dt [s] of position Verlet for the model's rods.

    Per element the fastest local modes are axial/shear waves across one element,
    omega ~ 2 c / l_hat, and the shear-rotation mode of a thick element,
    omega ~ 2 sqrt(alpha_c G / rho) / r. Verlet is stable for omega dt < 2, so
    dt_max ~ min over elements of 1 / sqrt((c / l_hat)^2 + alpha_c G / (rho r^2)), with
    c = sqrt(E / rho) (elements are never stiffer axially than E). Measured against real
    blow-ups (see :data:`STABILITY_LIMIT_FRACTION`) it is the limit to within 10%, not a
    conservative bound. A joint of stiffness k between nodes of mass m_a, m_b adds the
    two-body spring limit dt < 2 / sqrt(k (1/m_a + 1/m_b)) (clamped nodes count as infinitely
    heavy); a ground plane's contact stiffness k adds dt < 2 / sqrt(k / m) over the nodes in
    contact; muscle forces are loads, not stiffness, and are not included (their effect is
    measured per model, see ``scripts/measure_worm_timing.py``).
    """
    h = model.host
    rho = h.inertia_diag[:, 0] / (h.rest_len * math.pi * h.elem_radius**4 / 4.0)
    E = h.shear_diag[:, 2] / (math.pi * h.elem_radius**2)
    aG = h.shear_diag[:, 0] / (math.pi * h.elem_radius**2)
    rate2 = np.maximum(E, aG) / rho / h.rest_len**2 + aG / (rho * h.elem_radius**2)
    dt = float(np.min(1.0 / np.sqrt(rate2)))
    k = getattr(h, "pair_stiffness", np.zeros(0))
    if np.any(k > 0):
        inv_m = np.where(h.node_clamped != 0, 0.0, 1.0 / h.node_mass)
        omega2 = k * (inv_m[h.pair_node_a] + inv_m[h.pair_node_b])
        if np.any(omega2 > 0):
            dt = min(dt, float(2.0 / np.sqrt(omega2.max())))
    plane = getattr(model, "plane", None)
    if plane is not None and plane.stiffness > 0 and np.any(h.elem_contact):
        # each element in contact is a spring k on its two nodes, half each: k on a node between two
        # such elements (k / 2 at a rod's end)
        nodes = np.unique(np.concatenate([h.elem_node0[h.elem_contact != 0], h.elem_node0[h.elem_contact != 0] + 1]))
        dt = min(dt, float(2.0 / np.sqrt(plane.stiffness / h.node_mass[nodes].min())))
    return dt


class RodSolver:
    """Position-Verlet integrator for all worlds of a :class:`Model`.

    Args:
        model: the packed assembly.
        dt: substep [s]. Checked against :func:`stable_dt_estimate`: above 0.9x of it a
            ``ValueError`` is raised (unless ``check_stability=False``), above 0.5x (less than
            a 2x margin) a ``UserWarning`` is issued.
        use_graph: capture and replay ``step`` calls as graphs (default: on where Warp
            supports it, i.e. CUDA and CPU).
        check_stability: raise for a dt beyond the stability estimate.
        path: ``"episode"`` (the whole ``step(k)`` in one launch, one block per world, its state in
            shared memory: the CUDA default where it fits), ``"passes"`` (the per-element passes,
            two launches per substep: the reference, and the CUDA fallback), ``"passes_unfused"``
            (the same with the load launch split into its three passes, for timing them) or
            ``"per_rod"`` (one thread per rod: the CPU default). All give bitwise the same result on
            the CPU. ``None`` chooses (:func:`choose_path`); :attr:`path` and :attr:`path_reason`
            say what was chosen and why.
        block_dim: threads per block of the episode kernel (default :func:`episode_block_dim`).
        blocks_per_sm: resident blocks per multiprocessor that the CUDA compiler budgets the episode
            kernel's registers for (``__launch_bounds__(block_dim, blocks_per_sm)``, 1-32; default 1:
            the block size's own cap). A tuning hint for CUDA: more resident blocks, fewer registers
            per thread and more spills; the physics is the same (on the CPU it changes nothing;
            measurements in docs/performance.md).
        fatigue: a :class:`~warpworm.fatigue.MuscleFatigue` to scale every muscle's tension by its
            capacity ``state.muscle_capacity`` and advance the capacity every substep (all paths,
            the same law); None (default): no fatigue, the capacity is neither read nor changed.
        phase_clocks: compile the episode kernel with its cycle counters (a profiling aid,
            :mod:`warpworm.kernels.phase_clocks`): every call adds each warp's clock cycles per part
            of a substep to :attr:`phase_cycles` (worlds x warps x
            :data:`~warpworm.kernels.phase_clocks.PHASE_CLOCK_SLOTS`, int64; zeros on the CPU).
            Off (default): the kernel has no counters.
    """

    def __init__(
        self,
        model: Model,
        *,
        dt: float,
        use_graph: bool | None = None,
        check_stability: bool = True,
        path: str | None = None,
        block_dim: int | None = None,
        fatigue: MuscleFatigue | None = None,
        blocks_per_sm: int = 1,
        phase_clocks: bool = False,
    ):
        if fatigue is not None and not isinstance(fatigue, MuscleFatigue):
            raise TypeError(f"fatigue must be a warpworm.MuscleFatigue or None, got {type(fatigue).__name__}")
        self.fatigue = fatigue if model.muscle_count else None
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.model = model
        self.dt = float(dt)
        self.dt_estimate = stable_dt_estimate(model)
        if check_stability and self.dt > STABILITY_LIMIT_FRACTION * self.dt_estimate:
            raise ValueError(
                f"dt = {self.dt:.3g} s is beyond the stability limit of this model (~{self.dt_estimate:.3g} s, "
                "see warpworm.solver.stable_dt_estimate); lower dt or pass check_stability=False"
            )
        if check_stability and self.dt > STABILITY_MARGIN_FRACTION * self.dt_estimate:
            warnings.warn(
                f"dt = {self.dt:.3g} s leaves less than a 2x margin to the stability limit "
                f"~{self.dt_estimate:.3g} s of this model",
                UserWarning,
                stacklevel=2,
            )
        self.use_graph = True if use_graph is None else bool(use_graph)
        self.path, self.path_reason = choose_path(model, path, fatigue=self.fatigue is not None)
        self.block_dim = episode_block_dim(model) if block_dim is None else int(block_dim)
        if not 1 <= self.block_dim <= MAX_BLOCK_DIM:
            raise ValueError(f"block_dim must be 1..{MAX_BLOCK_DIM} threads, got {block_dim!r}")
        whole = isinstance(blocks_per_sm, (int, np.integer)) and not isinstance(blocks_per_sm, bool)
        if not (whole and 1 <= blocks_per_sm <= 32):
            raise ValueError(f"blocks_per_sm must be a whole number of blocks in 1..32, got {blocks_per_sm!r}")
        self.blocks_per_sm = int(blocks_per_sm)
        self._episode = None
        if self.path == "episode":
            self._episode = block_episode_kernel(
                model.dtype,
                model.node_count,
                model.element_count,
                model.voronoi_count,
                model.pair_count,
                model.spring_count,
                model.muscle_count,
                self.block_dim,
                self.fatigue is not None,
                self.blocks_per_sm,
                model.has_muscle_torques,
                model.plane is not None,
                model.plane is not None and model.plane.has_static_friction,
                bool(phase_clocks),
                # constant trip counts in float32 (measured faster); float64's kernel keeps more
                # of its values on the stack with them (docs/performance.md)
                constant_trips=model.dtype == wp.float32,
            )
        warps = whole_warps(self.block_dim) // WARP
        clock_shape = (model.num_worlds, warps, len(PHASE_CLOCK_SLOTS)) if phase_clocks else (1, 1, 1)
        self.phase_cycles = wp.zeros(clock_shape, dtype=wp.int64, device=model.device)
        self._pair_schedule = None  # the episode kernel's node-pair lanes
        if self.path == "episode":  # in float32 the node pairs on warps past the elements' (measured faster)
            schedule = pair_schedule(
                model.host.pair_muscle[: model.pair_count],
                model.element_count,
                self.block_dim,
                spare_warps=spare_pair_warps(model),
            )
            self._pair_schedule = wp.array(schedule, dtype=wp.int32, device=model.device)
        t = model.types
        kernels = all_kernels(model.dtype)
        self._rod, self._int, self._obs = kernels.rod, kernels.integrate, kernels.observe
        self._joints, self._loads, self._fatigue = kernels.joints, kernels.loads, kernels.fatigue
        self._torques, self._contact = kernels.torques, kernels.contact
        E, V, dev = model.element_count, model.voronoi_count, model.device
        # the intermediates of a substep in device memory: every world's for the passes, the pair
        # forces and spring couples for the per-rod pass (all of them on a ground plane, whose
        # contact walks the rod between the loads and the kick); the episode kernel keeps them in
        # shared memory, so its solver holds one-world placeholders
        on_plane = self.path == "per_rod" and model.plane is not None
        passes = self.path in ("passes", "passes_unfused") or on_plane
        W = model.num_worlds if passes else 1
        Wc = model.num_worlds if passes or self.path == "per_rod" else 1
        self.elem_stress = wp.zeros((W, E), dtype=t.vec3, device=dev)
        self.elem_couple = wp.zeros((W, E), dtype=t.vec3, device=dev)
        self.elem_dilatation = wp.ones((W, E), dtype=t.scalar, device=dev)
        self.vor_bend = wp.zeros((W, max(V, 1)), dtype=t.vec3, device=dev)
        self.vor_twist = wp.zeros((W, max(V, 1)), dtype=t.vec3, device=dev)
        W_unfused = model.num_worlds if self.path == "passes_unfused" else 1
        self.elem_length = wp.zeros((W_unfused, E), dtype=t.scalar, device=dev)  # unfused passes only
        self.pair_force = wp.zeros((Wc, max(model.pair_count, 1)), dtype=t.vec3, device=dev)
        self.spring_couple_a = wp.zeros((Wc, max(model.spring_count, 1)), dtype=t.vec3, device=dev)
        self.spring_couple_b = wp.zeros((Wc, max(model.spring_count, 1)), dtype=t.vec3, device=dev)
        # external couples plus the muscle torques of the substep (models with muscle torques)
        Wt = model.num_worlds if model.has_muscle_torques else 1
        self.couple_ext_total = wp.zeros((Wt, E), dtype=t.vec3, device=dev)
        # the plane's force on each element and the nodes' external forces with it (models with a plane)
        Wp = model.num_worlds if model.plane is not None else 1
        self.contact_force = wp.zeros((Wp, E), dtype=t.vec3, device=dev)
        self.force_ext_total = wp.zeros((Wp, model.node_count), dtype=t.vec3, device=dev)
        self.contact_couple = wp.zeros((Wp, E), dtype=t.vec3, device=dev)
        self.couple_ext_contact = wp.zeros((Wp, E), dtype=t.vec3, device=dev)
        self.contact_response = wp.zeros((Wp, E), dtype=t.scalar, device=dev)
        self.static_force = wp.zeros((Wp, E), dtype=t.vec3, device=dev)
        h = model.host
        np_t = model.np_dtype
        self.node_damp_factor = wp.array(
            np.exp(-h.node_damping * self.dt / h.node_mass).astype(np_t), dtype=t.scalar, device=dev
        )
        damp_rate = -h.elem_rot_damping[:, None] * self.dt / h.inertia_diag
        self.elem_damp_rate = wp.array(damp_rate.astype(np_t), dtype=t.vec3, device=dev)
        self._rods, self._pairs, self._springs = pack_model_arrays(
            model, self.node_damp_factor, self.elem_damp_rate, dt=self.dt, fatigue=self.fatigue
        )
        self._graphs: dict = {}

    # ---------------------------------------------------------------- stepping
    def _check(self, state: State, control: Control) -> None:
        m = self.model
        if state.x.shape != (m.num_worlds, m.node_count) or state.Q.shape != (m.num_worlds, m.element_count):
            raise ValueError("state: shapes do not match this solver's model (use model.state())")
        if control.node_forces.shape != (m.num_worlds, m.node_count) or control.element_couples.shape != (
            m.num_worlds,
            m.element_count,
        ):
            raise ValueError("control: shapes do not match this solver's model (use model.control())")
        if (
            control.activation.shape != (m.num_worlds, m.muscle_count)
            or state.muscle_strain_max.shape != (m.num_worlds, m.muscle_count)
            or state.muscle_capacity.shape != (m.num_worlds, m.muscle_count)
        ):
            raise ValueError("state/control: muscle arrays do not match this solver's model")
        if state.x.device != wp.get_device(m.device) or control.node_forces.device != wp.get_device(m.device):
            raise ValueError(f"state/control must live on the model's device {m.device}")

    def _kinematic_half_step(self, state: State) -> None:
        m = self.model
        wp.launch(
            self._int.kinematic_half_step,
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[m.types.scalar(0.5 * self.dt), self._rods, state.x, state.v, state.Q, state.omega],
        )

    def _loads_and_kick(self, state: State, control: Control, drift: float, substep: int) -> None:
        """Internal loads at the midpoint of substep ``substep``, then kick + damping + a drift of
        ``drift`` seconds."""
        couple_ext = self._launch_muscle_torques(state, control, substep)
        if self.path == "per_rod":
            self._launch_connections(state, control)
            if self.model.plane is not None:
                self._launch_rod_substep_on_plane(state, control, drift, couple_ext)
            else:
                self._launch_rod_substep(state, control, drift, couple_ext)
        else:
            self._launch_loads(state, control)
            force_ext, couple_ext = self._launch_plane_contact(state, control, couple_ext)
            self._launch_dynamic(state, control, drift, couple_ext, force_ext)
        if self.fatigue is not None:
            m = self.model
            wp.launch(
                self._fatigue.advance_capacity,
                dim=(m.num_worlds, m.muscle_count),
                device=m.device,
                inputs=[self._pairs, control.activation, state.muscle_capacity],
            )

    def _launch_muscle_torques(self, state: State, control: Control, substep: int) -> wp.array:
        """The external couples of substep ``substep``: the control's, plus the muscle torques at
        the midpoint state where the model has them (then in :attr:`couple_ext_total`)."""
        m = self.model
        if not m.has_muscle_torques:
            return control.element_couples
        wp.launch(
            self._torques.muscle_torque_couples,
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[
                wp.int32(substep),
                m.types.scalar(self.dt),
                self._rods,
                state.time,
                state.Q,
                control.torque_amplitude,
                control.torque_wave_number,
                control.element_couples,
                self.couple_ext_total,
            ],
        )
        return self.couple_ext_total

    def _launch_plane_contact(self, state: State, control: Control, couple_ext: wp.array) -> tuple:
        """The nodes' external forces and the elements' external couples of this substep: the
        control's (``couple_ext``: with the muscle torques), plus the ground plane's contact and
        friction (after every other load: it reads each node's total force) where the model has one."""
        m = self.model
        plane = m.plane
        if plane is None:
            return control.node_forces, couple_ext
        t, a = m.types, m.arrays
        variant = (m.pair_count > 0, m.spring_count > 0)
        wp.launch(
            self._contact.plane_contact_forces[variant],
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[
                self._rods,
                self._pairs,
                a.elem_contact,
                a.elem_volume,
                t.vec3(*plane.origin),
                t.vec3(*plane.normal),
                t.scalar(plane.stiffness),
                t.scalar(plane.damping),
                t.scalar(plane.surface_tol),
                t.vec3(*plane.kinetic_friction),
                t.scalar(plane.slip_velocity_tol),
                control.node_forces,
                self.pair_force,
                self.elem_stress,
                state.x,
                state.v,
                state.Q,
                state.omega,
                self.contact_force,
                self.contact_couple,
                self.contact_response,
            ],
        )
        wp.launch(
            self._contact.add_contact_to_nodes,
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[self._rods, control.node_forces, self.contact_force, self.force_ext_total],
        )
        if not plane.has_friction:
            return self.force_ext_total, couple_ext
        wp.launch(
            self._contact.add_contact_couples,
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[couple_ext, self.contact_couple, self.couple_ext_contact],
        )
        if not plane.has_static_friction:
            return self.force_ext_total, self.couple_ext_contact
        wp.launch(
            self._contact.plane_static_friction[variant],
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[
                self._rods,
                self._pairs,
                self._springs,
                a.elem_contact,
                a.elem_volume,
                t.vec3(*plane.origin),
                t.vec3(*plane.normal),
                t.scalar(plane.surface_tol),
                t.vec3(*plane.static_friction),
                t.scalar(plane.slip_velocity_tol),
                self.force_ext_total,
                self.pair_force,
                self.spring_couple_a,
                self.spring_couple_b,
                self.elem_stress,
                self.elem_couple,
                self.vor_bend,
                self.vor_twist,
                state.x,
                state.v,
                state.Q,
                state.omega,
                self.contact_response,
                self.static_force,
                self.couple_ext_contact,
            ],
        )
        wp.launch(
            self._contact.add_static_to_nodes,
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[self._rods, self.static_force, self.force_ext_total],
        )
        return self.force_ext_total, self.couple_ext_contact

    def _advance_time(self, state: State, num_substeps: int) -> None:
        m = self.model
        wp.launch(
            self._torques.advance_time,
            dim=(m.num_worlds,),
            device=m.device,
            inputs=[state.time, wp.int32(num_substeps), m.types.scalar(self.dt)],
        )

    def _launch_connections(self, state: State, control: Control) -> None:
        """Node-pair forces and rotational-spring couples at the midpoint (per-rod path)."""
        self._launch_pair_forces(state, control)
        self._launch_spring_couples(state)

    def _launch_pair_forces(self, state: State, control: Control) -> None:
        """Joint and muscle forces of every node pair (none launched for a model without pairs)."""
        m = self.model
        if m.pair_count:
            wp.launch(
                self._loads.pair_forces,
                dim=(m.num_worlds, m.pair_count),
                device=m.device,
                inputs=[
                    self._pairs,
                    state.x,
                    state.v,
                    control.activation,
                    control.force_ceiling,
                    self.pair_force,
                    state.muscle_strain_max,
                    state.muscle_capacity,
                ],
            )

    def _launch_spring_couples(self, state: State) -> None:
        """Rotational-spring couples of every element pair (none launched for a model without springs)."""
        m = self.model
        if m.spring_count:
            wp.launch(
                self._joints.element_pair_couples,
                dim=(m.num_worlds, m.spring_count),
                device=m.device,
                inputs=[self._springs, state.Q, state.omega, self.spring_couple_a, self.spring_couple_b],
            )

    def _launch_rod_substep(self, state: State, control: Control, drift: float, couple_ext: wp.array) -> None:
        """Loads, kick, clamp, damp and drift by ``drift`` seconds, one thread per rod."""
        m = self.model
        scalar = m.types.scalar
        kernel = self._int.rod_substeps[(m.pair_count > 0, m.spring_count > 0)]
        wp.launch(
            kernel,
            dim=(m.num_worlds, len(m.rods)),
            device=m.device,
            inputs=[
                scalar(self.dt),
                scalar(drift),
                self._rods,
                self._pairs,
                self._springs,
                control.node_forces,
                couple_ext,
                self.pair_force,
                self.spring_couple_a,
                self.spring_couple_b,
                state.x,
                state.v,
                state.Q,
                state.omega,
            ],
        )

    def _launch_rod_substep_on_plane(self, state: State, control: Control, drift: float, couple_ext) -> None:
        """Loads, the plane's contact and friction, kick, clamp, damp and drift by ``drift`` seconds,
        one thread per rod."""
        m = self.model
        scalar = m.types.scalar
        plane_args = self._plane_arguments()
        wp.launch(
            self._contact.rod_substeps_on_plane[(m.pair_count > 0, m.spring_count > 0)],
            dim=(m.num_worlds, len(m.rods)),
            device=m.device,
            inputs=[
                scalar(self.dt),
                scalar(drift),
                self._rods,
                self._pairs,
                self._springs,
                *plane_args,
                wp.int32(m.plane.has_static_friction),
                control.node_forces,
                couple_ext,
                self.pair_force,
                self.spring_couple_a,
                self.spring_couple_b,
                self.elem_stress,
                self.elem_couple,
                self.elem_dilatation,
                self.vor_bend,
                self.vor_twist,
                self.contact_force,
                self.contact_response,
                self.force_ext_total,
                self.couple_ext_contact,
                state.x,
                state.v,
                state.Q,
                state.omega,
            ],
        )

    def _launch_loads(self, state: State, control: Control) -> None:
        """The load pass (fused, or its three passes with ``path="passes_unfused"``), plus the
        rotational springs where the model has them."""
        m = self.model
        W, E, dev = m.num_worlds, m.element_count, m.device
        if self.path == "passes":
            wp.launch(
                self._loads.substep_loads,
                dim=(W, max(E, m.pair_count)),
                device=dev,
                inputs=[
                    wp.int32(E),
                    wp.int32(m.pair_count),
                    self._rods,
                    self._pairs,
                    state.x,
                    state.v,
                    state.Q,
                    state.omega,
                    control.activation,
                    control.force_ceiling,
                    self.elem_stress,
                    self.elem_couple,
                    self.elem_dilatation,
                    self.vor_bend,
                    self.vor_twist,
                    self.pair_force,
                    state.muscle_strain_max,
                    state.muscle_capacity,
                ],
            )
        else:
            L = self._loads
            wp.launch(
                L.element_loads,
                dim=(W, E),
                device=dev,
                inputs=[
                    self._rods,
                    state.x,
                    state.v,
                    state.Q,
                    state.omega,
                    self.elem_stress,
                    self.elem_couple,
                    self.elem_dilatation,
                    self.elem_length,
                ],
            )
            if m.voronoi_count:
                wp.launch(
                    L.voronoi_loads,
                    dim=(W, m.voronoi_count),
                    device=dev,
                    inputs=[self._rods, state.Q, self.elem_length, self.vor_bend, self.vor_twist],
                )
            self._launch_pair_forces(state, control)
        self._launch_spring_couples(state)

    def _launch_dynamic(
        self, state: State, control: Control, drift: float, couple_ext: wp.array, force_ext: wp.array | None = None
    ) -> None:
        """Kick, clamp, damp and drift by ``drift`` seconds."""
        m = self.model
        scalar = m.types.scalar
        kernel = self._int.dynamic_steps[(m.pair_count > 0, m.spring_count > 0)]
        wp.launch(
            kernel,
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[
                scalar(self.dt),
                scalar(drift),
                self._rods,
                self._pairs,
                self._springs,
                control.node_forces if force_ext is None else force_ext,
                couple_ext,
                self.pair_force,
                self.spring_couple_a,
                self.spring_couple_b,
                self.elem_stress,
                self.elem_couple,
                self.elem_dilatation,
                self.vor_bend,
                self.vor_twist,
                state.x,
                state.v,
                state.Q,
                state.omega,
            ],
        )

    def _flag_nonfinite(self, state: State) -> None:
        m, a = self.model, self.model.arrays
        wp.launch(
            self._obs.flag_nonfinite,
            dim=(m.num_worlds, m.element_count),
            device=m.device,
            inputs=[a.elem_node0, a.elem_vor_next, state.x, state.v, state.Q, state.omega, state.nonfinite],
        )

    def _launch_episode(self, state: State, control: Control, num_substeps: int) -> None:
        """The whole call in one launch of the episode kernel (one block per world)."""
        m = self.model
        scalar = m.types.scalar
        wp.launch_tiled(
            self._episode,
            dim=(m.num_worlds,),
            block_dim=self.block_dim,
            device=m.device,
            inputs=[
                wp.int32(num_substeps),
                scalar(self.dt),
                scalar(0.5 * self.dt),
                self._rods,
                self._pairs,
                self._springs,
                control.node_forces,
                control.element_couples,
                control.activation,
                control.force_ceiling,
                state.x,
                state.v,
                state.Q,
                state.omega,
                state.muscle_strain_max,
                state.muscle_capacity,
                state.nonfinite,
                state.time,
                control.torque_amplitude,
                control.torque_wave_number,
                *self._plane_arguments(),
                self.phase_cycles,
                self._pair_schedule,
            ],
        )

    def _plane_arguments(self) -> list:
        """The episode kernel's ground-plane arguments (placeholders for a model without one)."""
        m = self.model
        t, a, plane = m.types, m.arrays, m.plane
        if plane is None:
            zero, none = t.vec3(0.0, 0.0, 0.0), t.scalar(0.0)
            return [a.elem_contact, a.elem_volume, zero, zero, none, none, none, zero, zero, none, wp.int32(0)]
        return [
            a.elem_contact,
            a.elem_volume,
            t.vec3(*plane.origin),
            t.vec3(*plane.normal),
            t.scalar(plane.stiffness),
            t.scalar(plane.damping),
            t.scalar(plane.surface_tol),
            t.vec3(*plane.kinetic_friction),
            t.vec3(*plane.static_friction),
            t.scalar(plane.slip_velocity_tol),
            wp.int32(plane.has_friction),
        ]

    def _run(self, state: State, control: Control, num_substeps: int) -> None:
        if self.path == "episode":
            self._launch_episode(state, control, num_substeps)
            self._advance_time(state, num_substeps)
            return
        # PyElastica's substep is drift(dt/2) kick drift(dt/2); the closing drift of one substep
        # and the opening drift of the next are merged into one drift(dt) (the same rotation
        # axis, so exp(-dt/2 W) exp(-dt/2 W) = exp(-dt W) exactly; only rounding differs),
        # leaving dt/2 drifts at the ends of the call so the state is at whole substeps.
        self._kinematic_half_step(state)
        for i in range(num_substeps):
            self._loads_and_kick(state, control, self.dt if i < num_substeps - 1 else 0.5 * self.dt, i)
        self._flag_nonfinite(state)
        self._advance_time(state, num_substeps)

    def step(self, state: State, control: Control, num_substeps: int = 1) -> None:
        """Advance ``state`` in place by ``num_substeps`` substeps of ``dt`` under ``control``,
        then update ``state.nonfinite`` and ``state.time``.

        With graphs on, the first call for a given (state, control, num_substeps) records a
        graph, later calls replay it (no per-kernel launch cost). Arrays are updated in place,
        so a recorded graph stays valid while the same State/Control objects are used.
        """
        if not isinstance(num_substeps, (int, np.integer)) or num_substeps < 1:
            raise ValueError(f"num_substeps must be an integer >= 1, got {num_substeps!r}")
        self._check(state, control)
        if not self.use_graph:
            self._run(state, control, int(num_substeps))
            return
        key = (id(state), id(control), int(num_substeps))
        entry = self._graphs.get(key)
        if entry is None:
            if len(self._graphs) >= 8:
                self._graphs.clear()
            # recording does not execute the launches (CPU and CUDA): record, then replay
            with wp.ScopedCapture(device=self.model.device, force_module_load=True) as capture:
                self._run(state, control, int(num_substeps))
            # keep state/control alive with the graph so their ids cannot be reused
            entry = self._graphs[key] = (capture.graph, state, control)
        wp.capture_launch(entry[0])

    def time_per_substep(self, state: State, control: Control, substeps: int, *, chunk: int = 250) -> float:
        """Wall seconds per substep of ``substeps`` substeps in calls of ``chunk`` (after one
        warm-up call that compiles and captures), synchronised with the device; for benchmarks.
        Raises if any world went non-finite."""
        chunk = max(1, min(int(substeps), int(chunk)))
        device = self.model.device
        self.step(state, control, chunk)
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        done = 0
        while done < substeps:
            self.step(state, control, chunk)
            done += chunk
        wp.synchronize_device(device)
        wall = time.perf_counter() - t0
        if state.nonfinite_worlds().any():
            raise RuntimeError("time_per_substep: a world went non-finite; the timing is meaningless")
        return wall / done

    def advance(
        self, state: State, control: Control, duration: float, *, substeps_per_call: int = 1000, progress: bool = False
    ) -> int:
        """Advance by ``duration`` seconds (rounded to whole substeps); returns the substeps run."""
        total = int(round(duration / self.dt))
        if total < 0:
            raise ValueError(f"duration must be >= 0 s, got {duration!r}")
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=total, unit="substep", desc="simulating")
        done = 0
        while done < total:
            k = min(substeps_per_call, total - done)
            self.step(state, control, k)
            done += k
            if bar is not None:
                bar.update(k)
        if bar is not None:
            bar.close()
        return done


__all__ = ["PATHS", "RodSolver", "choose_path", "episode_block_dim", "episode_shared_bytes", "stable_dt_estimate"]
