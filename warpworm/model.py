"""Model (static, shared by all worlds), State (per world, changes every substep) and
Control (per world, set by the user or the task).

A :class:`Model` comes from :meth:`warpworm.RodAssemblyBuilder.finalize`. Its device arrays
are indexed by the *per-world* node/element/Voronoi index and shared by every world (the
worlds are identical copies); state and control arrays are 2-D, ``[world, index]``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from .kernels import all_kernels, linalg_funcs

if TYPE_CHECKING:
    from .connections import MuscleInfo


@dataclass(frozen=True)
class RodInfo:
    """Where one rod sits in the packed per-world arrays."""

    name: str
    node_start: int
    element_start: int
    voronoi_start: int
    elements: int

    @property
    def nodes(self) -> slice:
        """Slice of this rod's nodes in a world's node arrays."""
        return slice(self.node_start, self.node_start + self.elements + 1)

    @property
    def element_slice(self) -> slice:
        """Slice of this rod's elements in a world's element arrays."""
        return slice(self.element_start, self.element_start + self.elements)

    @property
    def voronoi(self) -> slice:
        """Slice of this rod's Voronoi points (interior nodes)."""
        return slice(self.voronoi_start, self.voronoi_start + self.elements - 1)


def _to_numpy(array: wp.array) -> np.ndarray:
    return array.numpy()


@dataclass
class State:
    """Per-world dynamic state. Arrays are ``[world, index]`` Warp arrays on the model's device.

    Attributes:
        x: node positions [m], ``(W, nodes)`` vec3.
        v: node velocities [m/s], ``(W, nodes)`` vec3.
        Q: element director matrices (rows d1, d2, d3; lab -> local), ``(W, elements)`` mat33.
        omega: element angular velocities in the local frame [rad/s], ``(W, elements)`` vec3.
        nonfinite: 1 for every world in which a NaN/inf has appeared, ``(W,)`` int32. Set by
            :meth:`warpworm.RodSolver.step`; cleared only by :meth:`clear_nonfinite`.
        muscle_strain_max: largest |strain| of each muscle's end-to-end chord seen at any
            substep since the last :meth:`reset_muscle_strain`, ``(W, muscles)`` [-].
        muscle_capacity: each muscle's capacity f in (0, 1] (its tension is A f lambda pi r^2), 1 at
            the start and changed only by a solver with fatigue on (:mod:`warpworm.fatigue`),
            ``(W, muscles)`` [-]; back to 1 by :meth:`reset_muscle_capacity`.
        time: each world's simulated time [s], ``(W,)``: 0 at the start, advanced by every
            :meth:`warpworm.RodSolver.step`, back to 0 where :meth:`Model.reset_worlds` resets the
            world (time-dependent loads such as muscle torques read it).
    """

    x: wp.array
    v: wp.array
    Q: wp.array
    omega: wp.array
    nonfinite: wp.array
    muscle_strain_max: wp.array
    muscle_capacity: wp.array
    time: wp.array

    def times(self) -> np.ndarray:
        """Each world's simulated time as NumPy, ``(W,)`` [s]."""
        return _to_numpy(self.time)

    def positions(self) -> np.ndarray:
        """Node positions as NumPy, ``(W, nodes, 3)`` [m] (a view on CPU, a copy from CUDA)."""
        return _to_numpy(self.x)

    def velocities(self) -> np.ndarray:
        """Node velocities as NumPy, ``(W, nodes, 3)`` [m/s]."""
        return _to_numpy(self.v)

    def directors(self) -> np.ndarray:
        """Director matrices as NumPy, ``(W, elements, 3, 3)``."""
        return _to_numpy(self.Q)

    def angular_velocities(self) -> np.ndarray:
        """Local-frame angular velocities as NumPy, ``(W, elements, 3)`` [rad/s]."""
        return _to_numpy(self.omega)

    def nonfinite_worlds(self) -> np.ndarray:
        """Boolean mask ``(W,)`` of worlds whose state has had a NaN/inf."""
        return _to_numpy(self.nonfinite).astype(bool)

    def muscle_strains(self) -> np.ndarray:
        """Largest |strain| per world and muscle since the last reset, ``(W, muscles)``."""
        return _to_numpy(self.muscle_strain_max)

    def muscle_capacities(self) -> np.ndarray:
        """Each muscle's capacity f per world, ``(W, muscles)`` [-]."""
        return _to_numpy(self.muscle_capacity)

    def reset_muscle_capacity(self) -> None:
        """Every muscle of every world fully rested again (f = 1)."""
        self.muscle_capacity.fill_(1.0)

    def reset_muscle_strain(self) -> None:
        """Start a new strain record (all muscles of all worlds back to 0)."""
        self.muscle_strain_max.zero_()

    def clear_nonfinite(self) -> None:
        """Reset the non-finite flags of all worlds to 0."""
        self.nonfinite.zero_()

    def torch(self, name: str):
        """Zero-copy ``torch.Tensor`` view of ``x``, ``v``, ``Q``, ``omega`` or ``nonfinite``."""
        if name not in _STATE_FIELDS:
            raise ValueError(f"name must be one of {', '.join(_STATE_FIELDS)}; got {name!r}")
        return wp.to_torch(getattr(self, name))

    def assign(self, other: "State") -> None:
        """Copy every array of ``other`` (same model) into this state."""
        for name in _STATE_FIELDS:
            wp.copy(getattr(self, name), getattr(other, name))


_STATE_FIELDS = ("x", "v", "Q", "omega", "nonfinite", "muscle_strain_max", "muscle_capacity", "time")


@dataclass
class Control:
    """Per-world external loads, constant over a :meth:`RodSolver.step` call.

    Attributes:
        node_forces: point force on each node, lab frame [N], ``(W, nodes)`` vec3.
        element_couples: couple on each element, local (director) frame [N m],
            ``(W, elements)`` vec3.
        activation: muscle activation A in [0, 1], ``(W, muscles)``.
        force_ceiling: muscle force ceiling lambda [Pa] (active stress; the force is
            ``A lambda pi r^2``), ``(W, muscles)``, >= 0.
        torque_amplitude: muscle-torque amplitude beta of the wave sample each element carries
            [N m], ``(W, elements)`` (0 on rods without muscle torques; see
            :meth:`warpworm.RodAssemblyBuilder.add_muscle_torques`).
        torque_wave_number: wave number of the muscle torques each element carries [rad per unit
            arc length s], ``(W, elements)``.

    The setters check shapes and values; the arrays may also be written directly (e.g. from
    torch on the GPU), in which case the caller keeps A in [0, 1] and lambda >= 0.
    """

    node_forces: wp.array
    element_couples: wp.array
    activation: wp.array
    force_ceiling: wp.array
    torque_amplitude: wp.array
    torque_wave_number: wp.array

    def set_muscle_torques(self, amplitude=None, wave_number=None) -> None:
        """Override the muscle-torque wave per world: ``amplitude`` [N m] as ``(W, elements)``
        (each element's sample, PyElastica's tail-to-head order: element j carries sample N-1-j
        of its rod) and/or ``wave_number`` [rad per unit s] as ``(W,)`` (every rod with muscle
        torques) or ``(W, elements)``. Elements of rods without muscle torques are not used."""
        if amplitude is not None:
            upload(self.torque_amplitude, _checked_scalars(self.torque_amplitude, amplitude, "amplitude"))
        if wave_number is not None:
            k = np.asarray(wave_number, dtype=np.float64)
            if k.shape == (self.torque_wave_number.shape[0],):
                k = np.repeat(k[:, None], self.torque_wave_number.shape[1], axis=1)
            upload(self.torque_wave_number, _checked_scalars(self.torque_wave_number, k, "wave_number"))

    def set_node_forces(self, forces) -> None:
        """Overwrite all node forces from an array ``(W, nodes, 3)`` [N]."""
        _assign_checked(self.node_forces, forces, "forces")

    def set_element_couples(self, couples) -> None:
        """Overwrite all element couples from an array ``(W, elements, 3)`` [N m]."""
        _assign_checked(self.element_couples, couples, "couples")

    def set_activations(self, activations) -> None:
        """Overwrite all muscle activations from an array ``(W, muscles)`` of values in [0, 1]."""
        arr = _checked_scalars(self.activation, activations, "activations")
        if np.any(arr < 0.0) or np.any(arr > 1.0):
            bad = arr[(arr < 0.0) | (arr > 1.0)]
            raise ValueError(f"activations must lie in [0, 1]; got values such as {bad.flat[0]!r}")
        upload(self.activation, arr)

    def set_force_ceilings(self, ceilings) -> None:
        """Overwrite all muscle force ceilings lambda [Pa] from an array ``(W, muscles)``, >= 0."""
        arr = _checked_scalars(self.force_ceiling, ceilings, "force_ceilings")
        if np.any(arr < 0.0):
            raise ValueError(f"force_ceilings must be >= 0 Pa; got {arr[arr < 0].flat[0]!r}")
        upload(self.force_ceiling, arr)


def _checked_scalars(dst: wp.array, values, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape != tuple(dst.shape):
        raise ValueError(f"{name}: expected shape {tuple(dst.shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite (found NaN or inf)")
    np_scalar = np.float64 if dst.dtype == wp.float64 else np.float32
    return arr.astype(np_scalar)


_STAGING: dict = {}


def upload(dst: wp.array, values: np.ndarray) -> None:
    """Copy host ``values`` (already of ``dst``'s shape and scalar type) into the device array
    ``dst`` in place, without allocating device memory: a direct write on the CPU device, a copy
    from a reused pinned host buffer on CUDA (so captured graphs keep pointing at ``dst``)."""
    if not dst.device.is_cuda:
        dst.numpy()[...] = values.reshape(dst.numpy().shape)
        return
    key = (dst.ptr, dst.shape, dst.dtype)
    host = _STAGING.get(key)
    if host is None:
        host = _STAGING[key] = wp.empty(dst.shape, dtype=dst.dtype, device="cpu", pinned=True)
    else:  # the previous copy from this buffer may still be queued: let it finish first
        wp.synchronize_stream(wp.get_stream(dst.device))
    host.numpy()[...] = values.reshape(host.numpy().shape)
    wp.copy(dst, host)


def _assign_checked(dst: wp.array, values, name: str) -> None:
    arr = np.asarray(values, dtype=np.float64)
    expected = (*dst.shape, 3)
    if arr.shape != expected:
        raise ValueError(f"{name}: expected shape {expected}, got {arr.shape}")
    np_scalar = np.float64 if dst.dtype._wp_scalar_type_ == wp.float64 else np.float32
    with np.errstate(over="ignore"):
        cast = arr.astype(np_scalar)
    if not np.all(np.isfinite(cast)):
        raise ValueError(f"{name}: must be finite in the model's precision ({np.dtype(np_scalar).name})")
    upload(dst, cast)


@dataclass
class Model:
    """Static description of ``num_worlds`` identical rod assemblies, packed for the device.

    Attributes:
        num_worlds: number of independent copies simulated together.
        device: Warp device string (``"cpu"``, ``"cuda:0"``...).
        dtype: Warp scalar type, ``wp.float32`` or ``wp.float64``.
        rods: where each rod sits in the per-world arrays (:class:`RodInfo`).
        node_count, element_count, voronoi_count: sizes per world.
        muscles: placement of each muscle (:class:`~warpworm.connections.MuscleInfo`).
        pair_count: node pairs per world (joints + muscles); spring_count: rotational springs.
        host: float64 NumPy copies of the packed model arrays (names as in ``arrays``).
        arrays: device arrays of the packed model (see :mod:`warpworm.kernels.rod`).
    """

    num_worlds: int
    device: str
    dtype: type
    rods: list[RodInfo]
    node_count: int
    element_count: int
    voronoi_count: int
    host: SimpleNamespace
    arrays: SimpleNamespace
    default_node_forces: np.ndarray = field(repr=False)
    default_element_couples: np.ndarray = field(repr=False)
    muscles: list["MuscleInfo"] = field(default_factory=list)
    pair_count: int = 0
    spring_count: int = 0
    default_force_ceilings: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    plane: object | None = None
    """The ground plane (:class:`warpworm.builder.GroundPlane`), or None."""
    start_pose: tuple | None = field(default=None, repr=False)
    """Device arrays ``(x (N,) vec3, Q (E,) mat33)`` that new states and resets start from
    (:meth:`set_start_pose`); None: the rest configuration ``arrays.x_rest`` / ``arrays.Q_rest``."""

    def set_start_pose(self, positions, directors) -> None:
        """Start every new :meth:`state` and every :meth:`reset_worlds` from ``positions``
        ``(nodes, 3)`` [m] and ``directors`` ``(elements, 3, 3)`` at rest (zero velocities), e.g. a
        pose settled under gravity on the ground plane, instead of the rest configuration. The rest
        shape (strains, clamps) is unchanged. ``None, None``: back to the rest configuration."""
        if positions is None and directors is None:
            self.start_pose = None
            return
        x = np.asarray(positions, dtype=np.float64)
        Q = np.asarray(directors, dtype=np.float64)
        if x.shape != (self.node_count, 3) or Q.shape != (self.element_count, 3, 3):
            raise ValueError(
                f"start pose: positions must be ({self.node_count}, 3) and directors ({self.element_count}, 3, 3), "
                f"got {x.shape} and {Q.shape}"
            )
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(Q))):
            raise ValueError("start pose: positions and directors must be finite")
        t = self.types
        self.start_pose = (
            wp.array(x.astype(self.np_dtype), dtype=t.vec3, device=self.device),
            wp.array(Q.astype(self.np_dtype), dtype=t.mat33, device=self.device),
        )

    def _start_arrays(self) -> tuple:
        if self.start_pose is not None:
            return self.start_pose
        return self.arrays.x_rest, self.arrays.Q_rest

    @property
    def muscle_count(self) -> int:
        """Number of muscles per world."""
        return len(self.muscles)

    @functools.cached_property
    def has_muscle_torques(self) -> bool:
        """Whether any rod carries muscle torques (:meth:`RodAssemblyBuilder.add_muscle_torques`);
        read at every substep, so computed once."""
        return bool(np.any(self.host.torque_first) or np.any(self.host.torque_next))

    @property
    def np_dtype(self) -> type:
        """NumPy dtype matching :attr:`dtype`."""
        return np.float64 if self.dtype == wp.float64 else np.float32

    @property
    def types(self) -> SimpleNamespace:
        """The Warp scalar/vec3/mat33 types of this model's precision."""
        return linalg_funcs(self.dtype)

    def _tile(self, values: np.ndarray, dtype) -> wp.array:
        tiled = np.broadcast_to(values, (self.num_worlds, *values.shape)).astype(self.np_dtype)
        return wp.array(np.ascontiguousarray(tiled), dtype=dtype, device=self.device)

    def state(self) -> State:
        """A new state at rest in the initial configuration (or the :meth:`set_start_pose`), in every world."""
        t = self.types
        if self.start_pose is None:
            x0, Q0 = self.host.x_rest, self.host.Q_rest
        else:
            x0, Q0 = (p.numpy() for p in self.start_pose)
        return State(
            x=self._tile(x0, t.vec3),
            v=wp.zeros((self.num_worlds, self.node_count), dtype=t.vec3, device=self.device),
            Q=self._tile(Q0, t.mat33),
            omega=wp.zeros((self.num_worlds, self.element_count), dtype=t.vec3, device=self.device),
            nonfinite=wp.zeros(self.num_worlds, dtype=wp.int32, device=self.device),
            muscle_strain_max=wp.zeros((self.num_worlds, self.muscle_count), dtype=t.scalar, device=self.device),
            muscle_capacity=wp.ones((self.num_worlds, self.muscle_count), dtype=t.scalar, device=self.device),
            time=wp.zeros(self.num_worlds, dtype=t.scalar, device=self.device),
        )

    def control(self) -> Control:
        """A new control holding the builder's constant loads in every world."""
        t = self.types
        return Control(
            node_forces=self._tile(self.default_node_forces, t.vec3),
            element_couples=self._tile(self.default_element_couples, t.vec3),
            activation=wp.zeros((self.num_worlds, self.muscle_count), dtype=t.scalar, device=self.device),
            force_ceiling=self._tile(self.default_force_ceilings, t.scalar),
            torque_amplitude=self._tile(self.host.torque_amplitude, t.scalar),
            torque_wave_number=self._tile(self.host.torque_wave_number, t.scalar),
        )

    def reset_worlds(self, state: State, mask: wp.array) -> None:
        """Put the worlds with ``mask[w] != 0`` (int32 device array ``(W,)``) back at rest in
        the initial configuration (or the :meth:`set_start_pose`), with a fresh muscle-strain
        record and a cleared non-finite flag; the other worlds are not touched. No host round
        trip (graph-capturable)."""
        k = all_kernels(self.dtype).episode
        width = max(self.node_count, self.element_count, self.muscle_count)
        wp.launch(
            k.reset_worlds,
            dim=(self.num_worlds, width),
            device=self.device,
            inputs=[
                mask,
                *self._start_arrays(),
                state.x,
                state.v,
                state.Q,
                state.omega,
                state.muscle_strain_max,
                state.nonfinite,
                state.time,
            ],
        )

    def strains(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Shear/stretch strains ``sigma (W, elements, 3)`` and curvatures ``kappa (W, voronoi, 3)``
        [1/m] of ``state``, computed on the device (the same functions the solver uses)."""
        return compute_strains(self, state.x, state.Q)[:2]


def compute_strains(model: Model, x: wp.array, Q: wp.array) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sigma ``(W, E, 3)``, kappa ``(W, V, 3)`` and element lengths ``(W, E)`` for positions
    ``x`` and directors ``Q`` of shape ``(W, ...)`` (Warp arrays on the model's device)."""
    t = model.types
    k = all_kernels(model.dtype).rod
    a = model.arrays
    worlds = x.shape[0]
    sigma = wp.zeros((worlds, model.element_count), dtype=t.vec3, device=model.device)
    length = wp.zeros((worlds, model.element_count), dtype=t.scalar, device=model.device)
    kappa = wp.zeros((worlds, max(model.voronoi_count, 1)), dtype=t.vec3, device=model.device)
    wp.launch(
        k.element_strains,
        dim=(worlds, model.element_count),
        inputs=[a.elem_node0, a.inv_rest_len, x, Q, sigma, length],
        device=model.device,
    )
    if model.voronoi_count:
        wp.launch(
            k.voronoi_strains,
            dim=(worlds, model.voronoi_count),
            inputs=[a.vor_elem, a.inv_rest_vor_len, Q, kappa],
            device=model.device,
        )
    return sigma.numpy(), kappa.numpy()[:, : model.voronoi_count], length.numpy()
