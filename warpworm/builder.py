"""Host-side builder for assemblies of Cosserat rods.

Describe rods, clamps and constant loads once, then :meth:`RodAssemblyBuilder.finalize` packs
everything into a :class:`~warpworm.model.Model` replicated over ``num_worlds`` worlds.
All quantities are SI: metres, kilograms, seconds, newtons, pascals.

Material model per rod (PyElastica's):

- cross-section area A = pi r^2, second moments I1 = I2 = pi r^4 / 4, I3 = 2 I1;
- shear/stretch stiffness S = diag(alpha_c G A, alpha_c G A, E A) with alpha_c = 27/28;
- bend/twist stiffness B = diag(E I1, E I2, G I3), rest-length-weighted onto Voronoi points;
- node mass: half of each adjacent element's rho A l_hat; element inertia J = rho l_hat diag(I1, I2, I3);
- rest strains sigma_hat and curvatures kappa_hat are those of the initial configuration,
  so any initial shape (e.g. a helix) is stress-free.

Connections (:mod:`warpworm.connections`): spring-damper joints between any two nodes and
rotational springs between any two elements, both with rest values taken from the initial
geometry (an assembled structure is stress-free); muscles are rods that contract between
their end nodes with ``F = A lambda pi r^2`` (activation A and ceiling lambda per world in the
:class:`~warpworm.model.Control`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import warp as wp

from .connections import JointSpec, MuscleSpec, RotationalSpringSpec, pack_connections
from .geometry import directors_from_tangents
from .kernels import wp_dtype
from .kernels.model_arrays import ModelArray, model_arrays, warp_type
from .model import Model, RodInfo, compute_strains

#: Timoshenko shear correction factor of a circular cross-section (PyElastica's alpha_c).
ALPHA_C = 27.0 / 28.0
#: Poisson's ratio assumed when no shear modulus is given (incompressible soft material).
DEFAULT_POISSON_RATIO = 0.5


@dataclass(frozen=True)
class GroundPlane:
    """The model's ground plane (:meth:`RodAssemblyBuilder.add_ground_plane`): a point on it
    ``origin`` [m], its unit ``normal``, the contact's ``stiffness`` [N/m] and ``damping`` [N s/m],
    the kinetic and static friction coefficients (forward, backward, sideways) and
    ``slip_velocity_tol`` [m/s],
    the indices of the ``rods`` in contact (None: all) and PyElastica's ``surface_tol`` [m]."""

    origin: np.ndarray
    normal: np.ndarray
    stiffness: float
    damping: float
    kinetic_friction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    static_friction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    slip_velocity_tol: float = 1.0e-4
    rods: frozenset | None = None
    surface_tol: float = 1.0e-4
    heading: np.ndarray | None = None
    """Unit lab direction that friction's forward/backward is taken along (None: each element's own
    tangent, PyElastica's)."""

    @property
    def has_static_friction(self) -> bool:
        """Whether any static coefficient is non-zero (the static pass runs only then)."""
        return bool(np.any(self.static_friction))

    @property
    def has_friction(self) -> bool:
        """Whether any kinetic or static coefficient is non-zero (the plane then gives couples)."""
        return bool(np.any(self.kinetic_friction)) or self.has_static_friction


@dataclass(frozen=True)
class MuscleTorqueSpec:
    """A travelling wave of muscle torques on one rod (PyElastica's ``MuscleTorques``); every field
    as :meth:`RodAssemblyBuilder.add_muscle_torques` documents it."""

    amplitude: np.ndarray  # (N,) beta(s) of each element's sample [N m], PyElastica's tail-to-head order
    s: np.ndarray  # (N,) s of each element's sample, the same order
    angular_frequency: float  # 2 pi / period [1/s]
    wave_number: float  # [rad per unit s]
    phase_shift: float  # [rad]
    ramp_up_time: float  # [s]
    direction: np.ndarray  # (3,) lab


def muscle_torque_spline(b_coeff, s) -> np.ndarray:
    """PyElastica's muscle-torque amplitude beta(s) (``elastica.utils._bspline``): the cubic
    B-spline whose coefficients are ``b_coeff`` [N m] on knots clamped at 0 and 1 with
    ``len(b_coeff) - 2`` control points spread evenly between them, evaluated at ``s`` in [0, 1]."""
    from scipy.interpolate import BSpline

    c = np.asarray(b_coeff, dtype=np.float64).reshape(-1)
    if c.size < 4:
        raise ValueError(f"b_coeff: a cubic B-spline needs at least 4 coefficients, got {c.size}")
    if not np.all(np.isfinite(c)):
        raise ValueError("b_coeff must be finite")
    degree = 3
    points = np.linspace(0.0, 1.0, c.size - 2)
    knots = np.zeros(c.size + degree + 1)
    knots[:degree] = points[0]
    knots[degree : knots.size - degree] = points
    knots[knots.size - degree :] = points[-1]
    return BSpline(knots, c, degree, extrapolate=False)(np.asarray(s, dtype=np.float64))


@dataclass
class _RodSpec:
    name: str
    nodes: np.ndarray  # (N+1, 3)
    directors: np.ndarray  # (N, 3, 3)
    radius: np.ndarray  # (N,)
    density: float
    youngs_modulus: float
    shear_modulus: float
    damping: np.ndarray  # (N + 1,) gamma_t per node [N s/m]
    rotational_damping: np.ndarray  # (N,) gamma_r per element [N m s]
    clamped_nodes: set = field(default_factory=set)
    clamped_elements: set = field(default_factory=set)
    node_forces: dict = field(default_factory=dict)
    element_couples: dict = field(default_factory=dict)
    muscle_torques: "MuscleTorqueSpec | None" = None

    @property
    def elements(self) -> int:
        return self.directors.shape[0]


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a positive number, got {value!r}") from exc
    if not (np.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def damping_constant_protocol(nodes, radius, density: float, damping_constant: float) -> tuple[np.ndarray, np.ndarray]:
    """``(damping, rotational_damping)`` for :meth:`RodAssemblyBuilder.add_rod` that reproduce
    PyElastica's deprecated ``AnalyticalLinearDamper(damping_constant=c)`` protocol on a rod of
    these ``nodes`` [m], ``radius`` [m] (a number or per element) and ``density`` [kg/m^3]:
    gamma_t = c m per node (so every node's velocity decays as exp(-c dt)) and gamma_r = c m_e per
    element, with PyElastica's element mass (the mean of its two nodes' masses, the end elements
    also taking half of their end node's). ``damping_constant`` c [1/s]; the per-node masses are
    the builder's (half of each adjacent element's rho A l_hat)."""
    c = _non_negative(damping_constant, "damping_constant")
    x = np.asarray(nodes, dtype=np.float64)
    lh = np.linalg.norm(np.diff(x, axis=0), axis=1)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), lh.shape)
    half = 0.5 * _positive(density, "density") * np.pi * r**2 * lh
    mass = np.zeros(lh.size + 1)
    mass[:-1] += half
    mass[1:] += half
    element_mass = 0.5 * (mass[1:] + mass[:-1])
    element_mass[0] += 0.5 * mass[0]
    element_mass[-1] += 0.5 * mass[-1]
    return c * mass, c * element_mass


def _non_negative(value, name: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be >= 0 and finite, got {value!r}")
    return v


def _vector3(value, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _check_directors(directors, elements: int) -> np.ndarray:
    d = np.asarray(directors, dtype=np.float64)
    if d.shape != (elements, 3, 3):
        raise ValueError(f"directors must have shape ({elements}, 3, 3), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError("directors must be finite")
    gram = np.einsum("eij,ekj->eik", d, d)
    if not np.allclose(gram, np.eye(3)[None], atol=1e-8):
        raise ValueError("directors must be orthonormal (rows d1, d2, d3 of unit length, mutually perpendicular)")
    if not np.all(np.linalg.det(d) > 0):
        raise ValueError("directors must be right-handed (d3 = d1 x d2)")
    return d


class RodAssemblyBuilder:
    """Collects rods, boundary conditions and constant loads; ``finalize()`` makes a Model.

    Example::

        b = RodAssemblyBuilder()
        rod = b.add_rod(straight_rod_nodes(0.2, 40), radius=5e-3, density=1e3, youngs_modulus=1e6)
        b.clamp_end(rod)                          # node 0 and element 0
        b.add_node_force(rod, -1, [0, 1e-4, 0])   # tip force [N]
        model = b.finalize(num_worlds=16)
    """

    def __init__(self) -> None:
        self._rods: list[_RodSpec] = []
        self._joints: list[JointSpec] = []
        self._springs: list[RotationalSpringSpec] = []
        self._muscles: list[MuscleSpec] = []
        self._gravity = np.zeros(3)
        self._plane: GroundPlane | None = None

    def add_ground_plane(
        self,
        origin,
        normal,
        *,
        stiffness: float,
        damping: float,
        kinetic_friction=(0.0, 0.0, 0.0),
        static_friction=(0.0, 0.0, 0.0),
        slip_velocity_tol: float = 1.0e-4,
        rods=None,
        heading=None,
    ) -> None:
        """A ground plane through ``origin`` [m] with unit ``normal`` (normalised here) that the
        elements of ``rods`` (default: every rod) cannot pass: PyElastica 1.0's ``Plane`` with
        ``RodPlaneContact(k=stiffness, nu=damping)`` (:mod:`warpworm.kernels.contact`). The plane
        cancels each element's total force into it, plus ``stiffness`` [N/m] times the element's
        penetration below its current radius and ``damping`` [N s/m] times its velocity into the
        plane. One plane per model; its contact reads the total force, so it acts after every other
        load, and a model with a plane runs the per-element passes (``path="passes"``).

        ``kinetic_friction`` and ``static_friction``: PyElastica's ``kinetic_mu_array`` and
        ``static_mu_array`` (forward, backward, sideways) of ``RodPlaneContactWithAnisotropicFriction``,
        forward and backward along each element's tangent in the plane, sideways across it (rolling
        included). Kinetic friction mu_k |R| opposes the unit slip; static friction cancels the
        push along the tangent up to mu_s |R| and gives the no-slip rolling force across it, both
        weighted by the slip function, 1 below ``slip_velocity_tol`` [m/s] and 0 above twice it.

        ``heading``: a lab direction (normalised here, not along ``normal``); where given, forward
        and backward are taken along it, projected into the plane, for every element in contact
        instead of along each element's own tangent, and sideways across it. A departure from
        PyElastica, for bodies whose rods run off their direction of travel (the lattice worm's
        helices cross its axis at ~50 degrees); the rolling slip keeps its formula."""
        if self._plane is not None:
            raise ValueError("the model already has a ground plane; a model takes one")
        o = _vector3(origin, "origin")
        nrm = _vector3(normal, "normal")
        length = float(np.linalg.norm(nrm))
        if length == 0.0:
            raise ValueError("normal must not be the zero vector")
        k = _non_negative(stiffness, "stiffness")
        nu = _non_negative(damping, "damping")
        mu_k = np.asarray(kinetic_friction, dtype=np.float64)
        if mu_k.shape != (3,) or not np.all(np.isfinite(mu_k) & (mu_k >= 0.0)):
            raise ValueError(
                f"kinetic_friction must be three coefficients >= 0 (forward, backward, sideways), "
                f"got {kinetic_friction!r}"
            )
        mu_s = np.asarray(static_friction, dtype=np.float64)
        if mu_s.shape != (3,) or not np.all(np.isfinite(mu_s) & (mu_s >= 0.0)):
            raise ValueError(
                f"static_friction must be three coefficients >= 0 (forward, backward, sideways), "
                f"got {static_friction!r}"
            )
        tol = _positive(slip_velocity_tol, "slip_velocity_tol")
        axis = None
        if heading is not None:
            axis = _vector3(heading, "heading")
            in_plane = axis - (axis @ nrm) * nrm / length**2
            if float(np.linalg.norm(in_plane)) <= 1e-9 * max(float(np.linalg.norm(axis)), 1e-300):
                raise ValueError(f"heading must not be zero or along the plane's normal, got {heading!r}")
            axis = axis / float(np.linalg.norm(axis))
        chosen = None
        if rods is not None:
            chosen = sorted({int(r) for r in rods})
            for r in chosen:
                self._rod(r)
        self._plane = GroundPlane(
            origin=o,
            normal=nrm / length,
            stiffness=k,
            damping=nu,
            kinetic_friction=mu_k,
            static_friction=mu_s,
            slip_velocity_tol=tol,
            rods=None if chosen is None else frozenset(chosen),
            heading=axis,
        )

    def set_gravity(self, gravity) -> None:
        """Uniform gravitational acceleration [m/s^2] (default none); adds ``m g`` to every node's
        constant force."""
        self._gravity = _vector3(gravity, "gravity")

    # ------------------------------------------------------------------ rods
    @property
    def rod_count(self) -> int:
        """Number of rods added so far."""
        return len(self._rods)

    def add_rod(
        self,
        nodes,
        *,
        radius,
        density: float,
        youngs_modulus: float,
        shear_modulus: float | None = None,
        poisson_ratio: float = DEFAULT_POISSON_RATIO,
        directors=None,
        normal=None,
        damping=0.0,
        rotational_damping=None,
        name: str | None = None,
    ) -> int:
        """Add one open rod and return its index.

        Args:
            nodes: ``(N + 1, 3)`` node positions [m], N >= 1 elements; straight or curved.
            radius: cross-section radius [m], a number or ``(N,)`` per element.
            density: mass density rho [kg/m^3].
            youngs_modulus: E [Pa].
            shear_modulus: G [Pa]; default ``E / (2 (1 + poisson_ratio))`` (E/3 for 0.5).
            poisson_ratio: used only when ``shear_modulus`` is None.
            directors: ``(N, 3, 3)`` orthonormal right-handed frames, rows d1, d2, d3 (lab ->
                local); default from the tangents (see :func:`directors_from_tangents`).
            normal: d1 direction for the default directors (projected per element); default
                is a parallel-transported (twist-free) frame.
            damping: translational damping gamma_t [N s/m], a number or ``(N + 1,)`` per node
                (PyElastica's ``AnalyticalLinearDamper``, ``translational_damping_constant``);
                0 = none. :func:`damping_constant_protocol` gives PyElastica's deprecated
                ``damping_constant`` form as per-node and per-element values.
            rotational_damping: gamma_r [N m s], a number or ``(N,)``; default
                ``damping * r^2 / 4`` per element (per-node ``damping``: the mean of the
                element's two nodes), which damps bending rotation at the translational rate
                (our choice).
            name: label for the rod (default ``rod<index>``).
        """
        x = np.asarray(nodes, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 3:
            raise ValueError(f"nodes must have shape (N + 1, 3), got {x.shape}")
        if x.shape[0] < 2:
            raise ValueError(f"nodes must describe at least one element (>= 2 nodes), got {x.shape[0]}")
        if not np.all(np.isfinite(x)):
            raise ValueError("nodes must be finite (found NaN or inf)")
        seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
        if np.any(seg <= 0.0):
            raise ValueError(f"nodes: element {int(np.argmin(seg))} has zero length (repeated node)")
        n_el = x.shape[0] - 1
        r = np.asarray(radius, dtype=np.float64)
        if r.ndim == 0:
            r = np.full(n_el, float(r))
        if r.shape != (n_el,):
            raise ValueError(f"radius must be a number or have shape ({n_el},), got {r.shape}")
        if not np.all(np.isfinite(r) & (r > 0.0)):
            raise ValueError(f"radius must be positive and finite, got {radius!r}")
        rho = _positive(density, "density")
        E = _positive(youngs_modulus, "youngs_modulus")
        if shear_modulus is None:
            nu = float(poisson_ratio)
            if not (-1.0 < nu <= 0.5):
                raise ValueError(f"poisson_ratio must be in (-1, 0.5], got {poisson_ratio!r}")
            G = E / (2.0 * (1.0 + nu))
        else:
            G = _positive(shear_modulus, "shear_modulus")
        if np.ndim(damping) == 0:
            g = _non_negative(damping, "damping")
            gamma_t = np.full(n_el + 1, g)
            default_gamma_r = g * r**2 / 4.0
        else:
            gamma_t = np.asarray(damping, dtype=np.float64)
            if gamma_t.shape != (n_el + 1,):
                raise ValueError(
                    f"damping must be a number or have shape ({n_el + 1},) (one per node), got {gamma_t.shape}"
                )
            if not np.all(np.isfinite(gamma_t) & (gamma_t >= 0.0)):
                raise ValueError("damping must be >= 0 and finite at every node")
            default_gamma_r = 0.5 * (gamma_t[:-1] + gamma_t[1:]) * r**2 / 4.0
        if rotational_damping is None:
            gamma_r = default_gamma_r
        else:
            gamma_r = np.broadcast_to(np.asarray(rotational_damping, dtype=np.float64), (n_el,)).copy()
            if not np.all(np.isfinite(gamma_r) & (gamma_r >= 0.0)):
                raise ValueError(f"rotational_damping must be >= 0 and finite, got {rotational_damping!r}")
        if directors is None:
            Q = directors_from_tangents(x, normal)
        else:
            Q = _check_directors(directors, n_el)
        index = len(self._rods)
        self._rods.append(
            _RodSpec(
                name=name or f"rod{index}",
                nodes=x,
                directors=Q,
                radius=r,
                density=rho,
                youngs_modulus=E,
                shear_modulus=G,
                damping=gamma_t,
                rotational_damping=gamma_r,
            )
        )
        return index

    def _rod(self, rod: int) -> _RodSpec:
        if not isinstance(rod, (int, np.integer)) or not 0 <= rod < len(self._rods):
            raise ValueError(f"rod: no rod with index {rod!r} (have {len(self._rods)})")
        return self._rods[rod]

    @staticmethod
    def _index(i, count: int, what: str) -> int:
        if not isinstance(i, (int, np.integer)) or not -count <= i < count:
            raise ValueError(f"{what}: index {i!r} does not exist (valid: 0..{count - 1} or negative)")
        return int(i) % count

    # ------------------------------------------------------------ boundaries
    def clamp_node(self, rod: int, node: int) -> None:
        """Fix the position of ``node`` (negative counts from the end) at its initial value."""
        spec = self._rod(rod)
        spec.clamped_nodes.add(self._index(node, spec.elements + 1, "node"))

    def clamp_element(self, rod: int, element: int) -> None:
        """Fix the director frame of ``element`` at its initial orientation."""
        spec = self._rod(rod)
        spec.clamped_elements.add(self._index(element, spec.elements, "element"))

    def clamp_end(self, rod: int, end: int = 0) -> None:
        """Clamp one end (``0`` first, ``-1`` last): its node's position and element's frame
        (PyElastica's ``OneEndFixedBC``)."""
        if end not in (0, -1):
            raise ValueError(f"end must be 0 or -1, got {end!r}")
        self.clamp_node(rod, end)
        self.clamp_element(rod, end)

    # ----------------------------------------------------------------- loads
    def add_node_force(self, rod: int, node: int, force) -> None:
        """Add a constant point force [N] (lab frame) on ``node``; repeated calls add up."""
        spec = self._rod(rod)
        i = self._index(node, spec.elements + 1, "node")
        spec.node_forces[i] = spec.node_forces.get(i, 0.0) + _vector3(force, "force")

    def add_element_couple(self, rod: int, element: int, couple) -> None:
        """Add a constant couple [N m] on ``element``, in its local (director) frame; e.g.
        ``[0, 0, T]`` twists about d3."""
        spec = self._rod(rod)
        j = self._index(element, spec.elements, "element")
        spec.element_couples[j] = spec.element_couples.get(j, 0.0) + _vector3(couple, "couple")

    def add_muscle_torques(
        self,
        rod: int,
        *,
        b_coeff,
        period: float,
        wave_number: float,
        phase_shift: float = 0.0,
        ramp_up_time: float,
        direction,
        with_spline: bool = False,
    ) -> None:
        """A travelling wave of muscle torques along ``rod``, PyElastica 1.0's ``MuscleTorques``.

        At time t the wave's sample k (k = 0..N-1) is the lab couple
        ``direction * min(1, t / ramp_up_time) * beta(s_k) * sin(2 pi t / period - wave_number s_k
        + phase_shift)``, with s_k = (l_hat_0 + ... + l_hat_k) / L the rod's rest arc length at
        element k's end over its length, laid out tail to head: element j carries sample N-1-j,
        taken into its frame, and gives it back to element j-1 (element 0 carries none), so the
        couples sum to zero. t is the world's time at the force evaluation of each substep
        (``State.time`` + dt/2, as PyElastica's PositionVerlet evaluates forces).

        Args:
            rod: the rod.
            b_coeff: with ``with_spline``, the cubic B-spline coefficients of beta(s) [N m]
                (:func:`muscle_torque_spline`); without, beta = 1 N m at every sample
                (PyElastica's default, whose b_coeff is then unused).
            period: T [s] of the wave (> 0).
            wave_number: k [rad per unit s]: 2 pi / wavelength, the wavelength in rod lengths.
            phase_shift: phi [rad].
            ramp_up_time: [s] over which the amplitude ramps up linearly (> 0, as PyElastica asserts).
            direction: lab vector of the couple (e.g. the plane's normal).
            with_spline: take beta(s) from b_coeff.

        ``Control.set_muscle_torques`` overrides the amplitudes and the wave number per world."""
        spec = self._rod(rod)
        if spec.muscle_torques is not None:
            raise ValueError(f"rod {rod} already has muscle torques; a rod takes one wave")
        T = _positive(period, "period")
        ramp = _positive(ramp_up_time, "ramp_up_time")
        k = float(wave_number)
        phi = float(phase_shift)
        if not (np.isfinite(k) and np.isfinite(phi)):
            raise ValueError(f"wave_number and phase_shift must be finite, got {wave_number!r}, {phase_shift!r}")
        d = _vector3(direction, "direction")
        lh = np.linalg.norm(np.diff(spec.nodes, axis=0), axis=1)
        s = np.cumsum(lh)
        s /= s[-1]
        beta = muscle_torque_spline(b_coeff, s) if with_spline else np.ones_like(s)
        spec.muscle_torques = MuscleTorqueSpec(
            amplitude=beta[::-1].copy(),
            s=s[::-1].copy(),
            angular_frequency=2.0 * np.pi / T,
            wave_number=k,
            phase_shift=phi,
            ramp_up_time=ramp,
            direction=d,
        )

    # ----------------------------------------------------------- connections
    @property
    def joint_count(self) -> int:
        """Number of node-to-node joints added so far."""
        return len(self._joints)

    @property
    def muscle_count(self) -> int:
        """Number of muscles added so far."""
        return len(self._muscles)

    def add_joint(
        self,
        rod_a: int,
        node_a: int,
        rod_b: int,
        node_b: int,
        *,
        stiffness: float,
        damping: float = 0.0,
        rest_offset=None,
    ) -> int:
        """Join two nodes (same or different rods) by a penalty spring-damper; returns its index.

        The force on node a is ``k (d - d_hat) + nu (v_b - v_a)`` with ``d = x_b - x_a`` (lab
        frame), node b gets the opposite (PyElastica's ``FreeJoint`` when ``d_hat = 0``).

        Args:
            stiffness: k [N/m], > 0.
            damping: nu [N s/m], >= 0.
            rest_offset: d_hat [m]; default: ``x_b - x_a`` of the initial geometry, so the
                assembled structure is stress-free.
        """
        sa, sb = self._rod(rod_a), self._rod(rod_b)
        ia = self._index(node_a, sa.elements + 1, "node_a")
        ib = self._index(node_b, sb.elements + 1, "node_b")
        if rod_a == rod_b and ia == ib:
            raise ValueError("add_joint: node_a and node_b are the same node")
        k = _positive(stiffness, "stiffness")
        nu = _non_negative(damping, "damping")
        offset = sb.nodes[ib] - sa.nodes[ia] if rest_offset is None else _vector3(rest_offset, "rest_offset")
        self._joints.append(JointSpec(int(rod_a), ia, int(rod_b), ib, k, nu, np.asarray(offset, np.float64)))
        return len(self._joints) - 1

    def add_rotational_spring(
        self, rod_a: int, element_a: int, rod_b: int, element_b: int, *, stiffness: float, damping: float = 0.0
    ) -> int:
        """Couple the frames of two elements by a rotational spring-damper; returns its index.

        PyElastica's ``FixedJoint`` torque with ``kt = stiffness`` [N m/rad] and ``nut =
        damping`` [N m s/rad]; the rest relative rotation ``Q_a Q_b^T`` is the initial one.
        """
        sa, sb = self._rod(rod_a), self._rod(rod_b)
        ja = self._index(element_a, sa.elements, "element_a")
        jb = self._index(element_b, sb.elements, "element_b")
        if rod_a == rod_b and ja == jb:
            raise ValueError("add_rotational_spring: element_a and element_b are the same element")
        kt = _positive(stiffness, "stiffness")
        nut = _non_negative(damping, "damping")
        rest = sa.directors[ja] @ sb.directors[jb].T
        self._springs.append(RotationalSpringSpec(int(rod_a), ja, int(rod_b), jb, kt, nut, rest))
        return len(self._springs) - 1

    def add_muscle(self, rod: int, *, force_ceiling: float, name: str | None = None) -> int:
        """Make ``rod`` a muscle and return its muscle index.

        The muscle carries an active tension ``F = A lambda pi r^2`` [N] along each of its
        elements (node 0 pulled toward node 1, the last node back; see
        :mod:`warpworm.kernels.joints`), r = the rod's mean radius. The activation
        A in [0, 1] and the ceiling lambda [Pa] are per world in the Control; ``force_ceiling``
        is the default lambda [Pa], >= 0. The solver tracks each muscle's largest |strain| of
        the end-to-end chord since the last reset (State.muscle_strain_max).
        """
        spec = self._rod(rod)
        if any(m.rod == rod for m in self._muscles):
            raise ValueError(f"add_muscle: rod {rod} is already a muscle")
        lam = _non_negative(force_ceiling, "force_ceiling")
        r = float(np.mean(spec.radius))
        chord = float(np.linalg.norm(spec.nodes[-1] - spec.nodes[0]))
        self._muscles.append(MuscleSpec(int(rod), name or spec.name, np.pi * r * r, chord, lam))
        return len(self._muscles) - 1

    # -------------------------------------------------------------- finalize
    def finalize(self, *, num_worlds: int = 1, device: str = "cpu", dtype="float64") -> Model:
        """Pack all rods into a :class:`Model` replicated over ``num_worlds`` worlds.

        Args:
            num_worlds: number of identical, independent copies (>= 1).
            device: Warp device, e.g. ``"cpu"`` or ``"cuda:0"``.
            dtype: ``"float32"`` (GPU default) or ``"float64"`` (validation).
        """
        if not self._rods:
            raise ValueError("finalize: add at least one rod first")
        if not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an integer >= 1, got {num_worlds!r}")
        scalar = wp_dtype(dtype)
        device = str(wp.get_device(device))
        host = self._pack()
        arrays = _upload(host, scalar, device)
        rods, node0, el0, vor0 = [], 0, 0, 0
        for spec in self._rods:
            rods.append(RodInfo(spec.name, node0, el0, vor0, spec.elements))
            node0, el0, vor0 = node0 + spec.elements + 1, el0 + spec.elements, vor0 + spec.elements - 1
        conn, muscles = pack_connections(
            self._joints,
            self._springs,
            self._muscles,
            [r.node_start for r in rods],
            [r.element_start for r in rods],
            [r.elements for r in rods],
            node0,
            el0,
        )
        for name, values in conn.items():
            setattr(host, name, values)
        _upload_connections(arrays, conn, scalar, device)
        # where each rod starts in the packed arrays (for the per-rod substep kernel)
        layout = dict(
            rod_elem_start=[r.element_start for r in rods],
            rod_elem_count=[r.elements for r in rods],
            rod_node_start=[r.node_start for r in rods],
            rod_vor_start=[r.voronoi_start for r in rods],
        )
        for a in model_arrays(source="layout"):
            setattr(host, a.name, np.asarray(layout[a.name], dtype=np.int32))
            setattr(arrays, a.name, _device_array(getattr(host, a.name), a, scalar, device))
        model = Model(
            num_worlds=int(num_worlds),
            device=device,
            dtype=scalar,
            rods=rods,
            node_count=node0,
            element_count=el0,
            voronoi_count=vor0,
            host=host,
            arrays=arrays,
            default_node_forces=host.node_force,
            default_element_couples=host.elem_couple,
            muscles=muscles,
            pair_count=len(conn["pair_node_a"]),
            spring_count=len(self._springs),
            plane=self._plane,
            default_force_ceilings=np.asarray([m.force_ceiling for m in self._muscles], dtype=np.float64),
        )
        _set_rest_strains(model)
        return model

    def _pack(self) -> SimpleNamespace:
        """Concatenate all rods into float64/int32 NumPy arrays (per world)."""
        cols: dict[str, list] = {a.name: [] for a in model_arrays(source="rods")}
        node0 = el0 = vor0 = 0
        for index, spec in enumerate(self._rods):
            n = spec.elements
            lh = np.linalg.norm(np.diff(spec.nodes, axis=0), axis=1)
            r = spec.radius
            A = np.pi * r**2
            I1 = A * A / (4.0 * np.pi)
            cols["elem_node0"].append(node0 + np.arange(n))
            cols["elem_vor_prev"].append(np.where(np.arange(n) > 0, vor0 + np.arange(n) - 1, -1))
            cols["elem_vor_next"].append(np.where(np.arange(n) < n - 1, vor0 + np.arange(n), -1))
            cols["vor_elem"].append(el0 + np.arange(n - 1))
            cols["rest_len"].append(lh)
            cols["rest_vor_len"].append(0.5 * (lh[1:] + lh[:-1]))
            cols["shear_diag"].append(np.stack([ALPHA_C * spec.shear_modulus * A] * 2 + [spec.youngs_modulus * A], 1))
            B = np.stack([spec.youngs_modulus * I1, spec.youngs_modulus * I1, spec.shear_modulus * 2.0 * I1], 1)
            cols["bend_diag"].append((B[1:] * lh[1:, None] + B[:-1] * lh[:-1, None]) / (lh[1:] + lh[:-1])[:, None])
            cols["inertia_diag"].append(spec.density * lh[:, None] * np.stack([I1, I1, 2.0 * I1], 1))
            mass = np.zeros(n + 1)
            half = 0.5 * spec.density * A * lh
            mass[:-1] += half
            mass[1:] += half
            cols["node_mass"].append(mass)
            cols["node_damping"].append(spec.damping)
            cols["elem_rot_damping"].append(spec.rotational_damping)
            cols["node_clamped"].append(np.isin(np.arange(n + 1), list(spec.clamped_nodes)).astype(np.int32))
            cols["elem_clamped"].append(np.isin(np.arange(n), list(spec.clamped_elements)).astype(np.int32))
            cols["x_rest"].append(spec.nodes)
            cols["Q_rest"].append(spec.directors)
            f = np.zeros((n + 1, 3))
            for i, val in spec.node_forces.items():
                f[i] = val
            c = np.zeros((n, 3))
            for j, val in spec.element_couples.items():
                c[j] = val
            f = f + mass[:, None] * self._gravity[None, :]
            cols["node_force"].append(f)
            cols["elem_couple"].append(c)
            mt = spec.muscle_torques
            on = np.arange(n)
            cols["torque_first"].append(((on > 0) & (mt is not None)).astype(np.int32))
            cols["torque_next"].append(((on < n - 1) & (mt is not None)).astype(np.int32))
            if mt is None:
                for name in (
                    "torque_s",
                    "torque_angular_frequency",
                    "torque_phase",
                    "torque_amplitude",
                    "torque_wave_number",
                ):
                    cols[name].append(np.zeros(n))
                cols["torque_ramp_up_time"].append(np.ones(n))
                cols["torque_direction"].append(np.zeros((n, 3)))
            else:
                cols["torque_s"].append(mt.s)
                cols["torque_amplitude"].append(mt.amplitude)
                cols["torque_angular_frequency"].append(np.full(n, mt.angular_frequency))
                cols["torque_phase"].append(np.full(n, mt.phase_shift))
                cols["torque_ramp_up_time"].append(np.full(n, mt.ramp_up_time))
                cols["torque_wave_number"].append(np.full(n, mt.wave_number))
                cols["torque_direction"].append(np.tile(mt.direction, (n, 1)))
            cols["elem_radius"].append(r)
            cols["elem_volume"].append(np.pi * r**2 * lh)
            in_contact = self._plane is not None and (self._plane.rods is None or index in self._plane.rods)
            cols["elem_contact"].append(np.full(n, int(in_contact), dtype=np.int32))
            heading = self._plane.heading if in_contact else None
            cols["elem_friction_axis"].append(np.zeros((n, 3)) if heading is None else np.tile(heading, (n, 1)))
            node0, el0, vor0 = node0 + n + 1, el0 + n, vor0 + n - 1
        out = {}
        for a in model_arrays(source="rods"):
            out[a.name] = np.concatenate([np.asarray(p) for p in cols[a.name]], axis=0).astype(_host_dtype(a.kind))
        # Voronoi-less assemblies still need correctly shaped (empty) arrays for the kernels' inputs
        for a in model_arrays(source="rods"):
            if out[a.name].shape[0] == 0:
                out[a.name] = np.zeros((0, *_entry_shape(a.kind)), dtype=out[a.name].dtype)
        return SimpleNamespace(**out)


def _host_dtype(kind: str):
    return np.int32 if kind == "int32" else np.float64


def _entry_shape(kind: str) -> tuple[int, ...]:
    return {"int32": (), "scalar": (), "vec3": (3,), "mat33": (3, 3)}[kind]


def _device_array(
    values: np.ndarray, entry: ModelArray, scalar, device: str, *, at_least_one: bool = False
) -> wp.array:
    """``values`` of the declared ``entry`` as a Warp array in the model precision ``scalar``
    (``at_least_one``: an empty array becomes one zero entry, as the kernel inputs of a model
    without connections need)."""
    np_dtype = np.int32 if entry.kind == "int32" else (np.float64 if scalar == wp.float64 else np.float32)
    values = np.asarray(values).astype(np_dtype)
    if at_least_one and values.shape[0] == 0:
        values = np.zeros((1, *values.shape[1:]), dtype=np_dtype)
    return wp.array(np.ascontiguousarray(values), dtype=warp_type(entry.kind, scalar), device=device)


def _upload(host: SimpleNamespace, scalar, device: str) -> SimpleNamespace:
    """Device copies of the packed rod arrays in the model precision (rest strains added later)."""
    out = {
        a.name: _device_array(getattr(host, a.name), a, scalar, device) for a in model_arrays(source="rods") if a.device
    }
    derived = _derived_arrays(host, np.float64 if scalar == wp.float64 else np.float32)
    for a in model_arrays(source="derived"):
        out[a.name] = _device_array(derived[a.name], a, scalar, device)
    return SimpleNamespace(**out)


def _derived_arrays(host: SimpleNamespace, np_dtype) -> dict[str, np.ndarray]:
    """The ``"derived"`` entries of the model arrays, from the packed rod arrays: the inverse
    inertia; the reciprocals of the rest lengths and node masses, divided in the model's precision
    ``np_dtype`` (so each is the value an IEEE division in the kernels would give, on every device);
    and for every node the element it starts and the element it ends (-1: none)."""

    def reciprocal(values):
        return np_dtype(1.0) / np.asarray(values).astype(np_dtype)

    nodes = len(host.node_mass)
    elements = np.arange(len(host.elem_node0), dtype=np.int32)
    node_elem_next = np.full(nodes, -1, dtype=np.int32)
    node_elem_prev = np.full(nodes, -1, dtype=np.int32)
    node_elem_next[host.elem_node0] = elements
    node_elem_prev[host.elem_node0 + 1] = elements
    return dict(
        inv_inertia_diag=1.0 / host.inertia_diag,
        inv_rest_len=reciprocal(host.rest_len),
        inv_rest_vor_len=reciprocal(host.rest_vor_len),
        inv_node_mass=reciprocal(host.node_mass),
        node_elem_next=node_elem_next,
        node_elem_prev=node_elem_prev,
    )


def _upload_connections(arrays: SimpleNamespace, conn: dict, scalar, device: str) -> None:
    """Device copies of the connection arrays (at least one entry each, for kernel inputs)."""
    for a in model_arrays(source="connections"):
        setattr(arrays, a.name, _device_array(conn[a.name], a, scalar, device, at_least_one=True))


def _set_rest_strains(model: Model) -> None:
    """sigma_hat, kappa_hat := strains of the initial configuration, computed by the same
    device functions (and precision) as the solver, so the initial shape is exactly stress-free."""
    t = model.types
    x = wp.array(model.host.x_rest[None].astype(model.np_dtype), dtype=t.vec3, device=model.device)
    Q = wp.array(model.host.Q_rest[None].astype(model.np_dtype), dtype=t.mat33, device=model.device)
    sigma, kappa, _ = compute_strains(model, x, Q)
    model.host.rest_sigma = sigma[0].astype(np.float64)
    model.host.rest_kappa = kappa[0].astype(np.float64)
    model.arrays.rest_sigma = wp.array(sigma[0], dtype=t.vec3, device=model.device)
    kappa0 = kappa[0] if model.voronoi_count else np.zeros((0, 3), dtype=model.np_dtype)
    model.arrays.rest_kappa = wp.array(kappa0, dtype=t.vec3, device=model.device)
