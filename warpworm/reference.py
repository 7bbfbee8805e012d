"""Rod validation cases built identically in warpworm and in PyElastica 1.0 (the reference).

One :class:`RodCase` describes a single rod (geometry, material, clamp, constant end loads,
damping, dt); :func:`build_warpworm` and :func:`run_pyelastica` turn it into either simulator.
Used by the cross-check tests and ``scripts/bench_rods.py``. PyElastica is an optional
dependency (``pip install -e .[test]``).

How a case maps onto PyElastica's API:

- rod: ``CosseratRod.straight_rod(n, start=nodes[0], direction, normal, base_length,
  base_radius, density, youngs_modulus=E, shear_modulus=G, position=nodes.T,
  directors=Q.transpose(1, 2, 0))`` -- the shear modulus is passed explicitly (PyElastica
  would otherwise assume nu = 0.5, and older releases took a Poisson ratio instead);
- rest state: PyElastica 1.0 leaves ``rest_sigma``/``rest_kappa`` of an open rod at zero even
  for curved positions/directors, so we copy the computed ``sigma``/``kappa`` into them before
  ``finalize`` (warpworm takes them from the initial configuration) -- otherwise a helix unwinds;
- clamp: ``OneEndFixedBC`` on node 0 and element 0 = ``builder.clamp_end(rod, 0)`` (other clamps: ``FixedConstraint``);
- loads: a small ``NoForces`` subclass adding constant arrays to ``external_forces`` (lab frame)
  and ``external_torques`` (local frame), as warpworm's control does;
- damping: ``AnalyticalLinearDamper(translational_damping_constant=gamma_t,
  rotational_damping_constant=gamma_r, time_step=dt)``;
- time stepping: ``PositionVerlet`` with the same dt.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .builder import RodAssemblyBuilder
from .geometry import directors_from_tangents, helix_nodes, straight_rod_nodes
from .solver import RodSolver


@dataclass
class RodCase:
    """A single-rod validation case (SI units)."""

    name: str
    nodes: np.ndarray
    radius: float
    density: float
    youngs_modulus: float
    shear_modulus: float
    dt: float
    damping: float = 0.0
    """Translational damping gamma_t [N s/m]."""
    rotational_damping: float = 0.0
    """Rotational damping gamma_r [N m s]."""
    clamp_base: bool = True
    tip_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Force on the last node [N], lab frame."""
    tip_couple: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Couple on the last element [N m], local frame."""

    @property
    def elements(self) -> int:
        return self.nodes.shape[0] - 1

    @property
    def directors(self) -> np.ndarray:
        return directors_from_tangents(self.nodes)


def cantilever_case(
    *, elements: int = 40, dt: float = 2.0e-5, tip_force=(0.0, 2.0e-3, 0.0), damping: float = 2.0e-3
) -> RodCase:
    """A straight, clamped rod along +z with a lateral tip force (large deflection)."""
    return RodCase(
        name="straight cantilever",
        nodes=straight_rod_nodes(0.2, elements),
        radius=5.0e-3,
        density=1000.0,
        youngs_modulus=1.0e6,
        shear_modulus=1.0e6 / 3.0,
        dt=dt,
        damping=damping,
        rotational_damping=damping * (5.0e-3) ** 2 / 4.0,
        tip_force=np.asarray(tip_force, float),
        tip_couple=np.array([0.0, 0.0, 2.0e-5]),
    )


def helix_case(*, elements: int = 40, dt: float = 1.0e-5, damping: float = 1.0e-3) -> RodCase:
    """A one-turn helix (radius 20 mm, rise 100 mm), clamped at its base, loaded at its end."""
    return RodCase(
        name="helical rod",
        nodes=helix_nodes(0.02, 0.1, 1.0, elements),
        radius=3.0e-3,
        density=1000.0,
        youngs_modulus=1.0e6,
        shear_modulus=1.0e6 / 3.0,
        dt=dt,
        damping=damping,
        rotational_damping=damping * (3.0e-3) ** 2 / 4.0,
        tip_force=np.array([1.0e-3, 0.0, -1.0e-3]),
        tip_couple=np.array([1.0e-5, 0.0, 1.0e-5]),
    )


def add_case_rod(builder: RodAssemblyBuilder, case: RodCase) -> int:
    """Add ``case``'s rod, clamp and loads to ``builder``; returns the rod index."""
    rod = builder.add_rod(
        case.nodes,
        radius=case.radius,
        density=case.density,
        youngs_modulus=case.youngs_modulus,
        shear_modulus=case.shear_modulus,
        damping=case.damping,
        rotational_damping=case.rotational_damping,
        name=case.name,
    )
    if case.clamp_base:
        builder.clamp_end(rod, 0)
    builder.add_node_force(rod, -1, case.tip_force)
    builder.add_element_couple(rod, -1, case.tip_couple)
    return rod


def build_warpworm(
    case: RodCase,
    *,
    num_worlds: int = 1,
    dtype="float64",
    device="cpu",
    rods: int = 1,
    use_graph=None,
    path: str | None = None,
):
    """(model, solver, state, control) for ``rods`` copies of ``case`` in each world (``path``: the
    solver's, default the device's)."""
    b = RodAssemblyBuilder()
    for _ in range(rods):
        add_case_rod(b, case)
    model = b.finalize(num_worlds=num_worlds, dtype=dtype, device=device)
    solver = RodSolver(model, dt=case.dt, use_graph=use_graph, path=path)
    return model, solver, model.state(), model.control()


def pyelastica_simulator(cases: RodCase | list[RodCase]):
    """A finalized PyElastica simulator of one rod per case; returns (sim, rods, stepper).

    All cases must share one dt (the damper is built for it). The cases go through the same
    builder as warpworm's (:func:`add_case_rod`) and :func:`pyelastica_from_builder`.
    """
    cases = [cases] if isinstance(cases, RodCase) else list(cases)
    if len({c.dt for c in cases}) != 1:
        raise ValueError("cases: all cases of one PyElastica simulator need the same dt")
    builder = RodAssemblyBuilder()
    for case in cases:
        add_case_rod(builder, case)
    return pyelastica_from_builder(builder, cases[0].dt)


def run_pyelastica(case: RodCase, steps: int) -> np.ndarray:
    """Node positions ``(N + 1, 3)`` [m] after ``steps`` PyElastica steps of ``case.dt``."""
    sim, rods, stepper = pyelastica_simulator(case)
    time = np.float64(0.0)
    for _ in range(steps):
        time = stepper.step(sim, time, case.dt)
    return rods[0].position_collection.T.copy()


def pyelastica_from_builder(builder: RodAssemblyBuilder, dt: float, activation=None, force_ceiling=None):
    """The same assembly as ``builder`` (one world) in PyElastica 1.0; returns (sim, rods, stepper).

    Rods, clamps, constant loads, gravity, damping, joints, rotational springs and muscles all map
    onto PyElastica objects: rods as ``CosseratRod.straight_rod`` with our positions and directors
    (rest strains copied), base clamps as ``OneEndFixedBC`` (others as ``FixedConstraint``), joints as
    ``FreeJoint`` (or a FreeJoint with our rest offset when it is
    not zero), rotational springs as ``FixedJoint(k=0, nu=0, kt, nut, rest_rotation_matrix)``, and
    each muscle as a forcing that adds the active tension ``A lambda pi r^2`` along each of its
    elements (see :mod:`warpworm.kernels.joints`). ``activation`` / ``force_ceiling`` are per
    muscle (default 0 / the builder's ceilings). This is the reference for the cross-check tests
    and the baseline of ``scripts/bench_worm.py``.
    """
    import elastica as ea

    class _Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.Connections):
        pass

    class _ConstantLoads(ea.NoForces):
        def __init__(self, forces, torques):
            super().__init__()
            self.forces, self.torques = forces, torques

        def apply_forces(self, system, time=np.float64(0.0)):
            system.external_forces += self.forces

        def apply_torques(self, system, time=np.float64(0.0)):
            system.external_torques += self.torques

    class _MuscleTension(ea.NoForces):
        def __init__(self, force):
            super().__init__()
            self.force = np.float64(force)

        def apply_forces(self, system, time=np.float64(0.0)):
            d = np.diff(system.position_collection, axis=1)
            pull = self.force * d / np.linalg.norm(d, axis=0)
            system.external_forces[:, :-1] += pull
            system.external_forces[:, 1:] -= pull

    class _OffsetJoint(ea.FreeJoint):
        def __init__(self, k, nu, rest_offset):
            super().__init__(k, nu)
            self.rest_offset = np.asarray(rest_offset, dtype=np.float64)

        def apply_forces(self, system_one, index_one, system_two, index_two, time=np.float64(0.0)):
            d = system_two.position_collection[..., index_two] - system_one.position_collection[..., index_one]
            dv = system_two.velocity_collection[..., index_two] - system_one.velocity_collection[..., index_one]
            force = self.k * (d - self.rest_offset) + self.nu * dv
            system_one.external_forces[..., index_one] += force
            system_two.external_forces[..., index_two] -= force

    specs = builder._rods
    muscles = builder._muscles
    lam = np.array([m.force_ceiling for m in muscles]) if force_ceiling is None else np.asarray(force_ceiling, float)
    act = np.zeros(len(muscles)) if activation is None else np.asarray(activation, float)
    sim = _Sim()
    rods = []
    for spec in specs:
        n = spec.elements
        if np.ptp(spec.radius) > 0 or np.ptp(spec.rotational_damping) > 0:
            raise ValueError("pyelastica_from_builder: rods need a uniform radius and rotational damping")
        Q = spec.directors
        rod = ea.CosseratRod.straight_rod(
            n,
            spec.nodes[0],
            Q[0, 2],
            Q[0, 0],
            float(np.linalg.norm(spec.nodes[-1] - spec.nodes[0])),
            float(spec.radius[0]),
            spec.density,
            youngs_modulus=spec.youngs_modulus,
            shear_modulus=spec.shear_modulus,
            position=spec.nodes.T.copy(),
            directors=Q.transpose(1, 2, 0).copy(),
        )
        rod.rest_sigma[:] = rod.sigma
        rod.rest_kappa[:] = rod.kappa
        sim.append(rod)
        rods.append(rod)
        if spec.clamped_nodes == {0} and spec.clamped_elements == {0}:  # clamp_end(rod, 0): PyElastica's idiom
            sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
        elif spec.clamped_nodes or spec.clamped_elements:
            sim.constrain(rod).using(
                ea.FixedConstraint,
                constrained_position_idx=tuple(sorted(spec.clamped_nodes)),
                constrained_director_idx=tuple(sorted(spec.clamped_elements)),
            )
        forces = np.zeros((3, n + 1))
        for i, f in spec.node_forces.items():
            forces[:, i] += f
        forces += rod.mass[None, :] * builder._gravity[:, None]
        torques = np.zeros((3, n))
        for j, c in spec.element_couples.items():
            torques[:, j] += c
        if np.any(forces) or np.any(torques):
            sim.add_forcing_to(rod).using(_ConstantLoads, forces=forces, torques=torques)
        if np.any(spec.damping > 0) or np.any(spec.rotational_damping > 0):
            sim.dampen(rod).using(
                ea.AnalyticalLinearDamper,
                translational_damping_constant=_uniform_or_array(spec.damping),
                rotational_damping_constant=_uniform_or_array(spec.rotational_damping),
                time_step=dt,
            )
    for jt in builder._joints:
        connect = sim.connect(rods[jt.rod_a], rods[jt.rod_b], jt.node_a, jt.node_b)
        if np.any(jt.rest_offset != 0.0):
            connect.using(_OffsetJoint, k=jt.stiffness, nu=jt.damping, rest_offset=jt.rest_offset)
        else:
            connect.using(ea.FreeJoint, k=jt.stiffness, nu=jt.damping)
    for sp in builder._springs:
        sim.connect(rods[sp.rod_a], rods[sp.rod_b], sp.element_a, sp.element_b).using(
            ea.FixedJoint, k=0.0, nu=0.0, kt=sp.stiffness, nut=sp.damping, rest_rotation_matrix=sp.rest_rotation
        )
    for m, spec in enumerate(muscles):
        sim.add_forcing_to(rods[spec.rod]).using(_MuscleTension, force=act[m] * lam[m] * spec.area)
    sim.finalize()
    return sim, rods, ea.PositionVerlet()


def _uniform_or_array(values: np.ndarray):
    """A damping constant for PyElastica: one number where every entry is the same, else the array
    (PyElastica's physical protocol divides and multiplies elementwise)."""
    return float(values[0]) if np.all(values == values[0]) else np.asarray(values, dtype=np.float64)


def pyelastica_worm(activation, dt: float, config=None, force_ceiling=None):
    """(sim, rods, stepper, terminus_fn) of the lattice worm in PyElastica with per-muscle activation
    (``config``: a :class:`~warpworm.worm.LatticeWormConfig`, default the bundled worm), built from
    the same description as warpworm's worm (:func:`warpworm.worm.lattice_worm_builder`) through
    :func:`pyelastica_from_builder`: 12 helices + 42 muscles as ``CosseratRod``s, 126 ``FreeJoint``s,
    ``FixedConstraint`` on the helix bases, ``AnalyticalLinearDamper`` on every rod, the muscles'
    active tension as forcing, ``PositionVerlet``. ``terminus_fn()`` is the terminus position [m]."""
    from .worm import LatticeWormConfig, lattice_worm_builder

    config = config or LatticeWormConfig.from_toml()
    builder, parts = lattice_worm_builder(config)
    sim, rods, stepper = pyelastica_from_builder(builder, dt, activation=activation, force_ceiling=force_ceiling)
    top = [j for j in parts["junctions"] if j["level"] == config.levels - 1]

    def terminus() -> np.ndarray:
        pts = [
            0.5
            * (
                rods[j["right_rod"]].position_collection[:, j["node"]]
                + rods[j["left_rod"]].position_collection[:, j["node"]]
            )
            for j in top
        ]
        return np.mean(pts, axis=0)

    return sim, rods, stepper, terminus


def crossing_helices_builder(*, rotational_spring: bool = False) -> RodAssemblyBuilder:
    """A small sub-assembly of the lattice worm for cross-checks: right helix 0 and left helix 1
    (clamped at the base) joined at their level-1 crossing, and one muscle from that junction to
    left helix 1's level-2 node, both ends spring-attached; optionally a rotational spring
    between the two helices' elements at the junction. Worm materials (assets/lattice_worm.toml)."""
    from .worm import LatticeWormConfig, lattice_worm_builder

    cfg = LatticeWormConfig.from_toml()
    full, parts = lattice_worm_builder(cfg)
    right, left = full._rods[parts["right"][0]], full._rods[parts["left"][1]]
    n1, n2 = cfg.level_nodes[1], cfg.level_nodes[2]
    b = RodAssemblyBuilder()
    structure = dict(
        radius=cfg.structure_radius,
        density=cfg.structure_density,
        youngs_modulus=cfg.structure_youngs_modulus,
        poisson_ratio=cfg.structure_poisson_ratio,
        damping=cfg.structure_damping,
    )
    r = b.add_rod(right.nodes, directors=right.directors, name="right0", **structure)
    l_ = b.add_rod(left.nodes, directors=left.directors, name="left1", **structure)
    for rod in (r, l_):
        b.clamp_end(rod, 0)
    k, nu = cfg.connection_stiffness, cfg.connection_damping
    b.add_joint(r, n1, l_, n1, stiffness=k, damping=nu)
    xa, xb = right.nodes[n1], left.nodes[n2]
    s = np.linspace(0.0, 1.0, cfg.muscle_elements + 1)[:, None]
    m = b.add_rod(
        xa * (1 - s) + xb * s,
        radius=cfg.muscle_radius,
        density=cfg.muscle_density,
        youngs_modulus=cfg.muscle_youngs_modulus,
        poisson_ratio=cfg.muscle_poisson_ratio,
        damping=cfg.muscle_damping,
        normal=np.cross(xb - xa, [0.0, 0.0, 1.0]),
        name="muscle",
    )
    b.add_muscle(m, force_ceiling=cfg.force_ceiling)
    b.add_joint(m, 0, r, n1, stiffness=k, damping=nu)
    b.add_joint(m, -1, l_, n2, stiffness=k, damping=nu)
    if rotational_spring:
        b.add_rotational_spring(r, n1 - 1, l_, n1, stiffness=1e-3, damping=1e-6)
    return b


# The cross-check cases shared by the tests and scripts/check_device.py: steps (and dt for the
# crossing helices, whose builder carries no dt of its own).
CROSS_CHECK_ROD_STEPS = 3000
CROSS_CHECK_CROSSING_STEPS = 1000
CROSS_CHECK_CROSSING_DT = 2.0e-4
CROSS_CHECK_CASES = ("cantilever", "helix", "crossing0", "crossing1")


def _check_name(name: str) -> None:
    if name not in CROSS_CHECK_CASES:
        raise ValueError(f"unknown cross-check case {name!r}; expected one of {CROSS_CHECK_CASES}")


def warpworm_cross_check(
    name: str, *, dtype: str = "float64", device: str = "cpu", path: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """warpworm's side of cross-check case ``name`` (as :func:`pyelastica_cross_check`): the node
    positions ``(nodes, 3)`` [m, float64] at the end of the case, and the rest positions
    (``path``: the solver's, default the device's -- the episode kernel on CUDA)."""
    _check_name(name)
    if name in ("cantilever", "helix"):
        model, solver, state, control = build_warpworm(
            (cantilever_case if name == "cantilever" else helix_case)(), dtype=dtype, device=device, path=path
        )
        steps = CROSS_CHECK_ROD_STEPS
    else:
        model = crossing_helices_builder(rotational_spring=name == "crossing1").finalize(dtype=dtype, device=device)
        solver = RodSolver(model, dt=CROSS_CHECK_CROSSING_DT, path=path)
        state, control = model.state(), model.control()
        control.set_activations([[1.0]])
        steps = CROSS_CHECK_CROSSING_STEPS
    solver.step(state, control, steps)
    return state.positions()[0].astype(np.float64), model.host.x_rest


def pyelastica_cross_check(name: str) -> np.ndarray:
    """PyElastica 1.0's node positions ``(nodes, 3)`` [m] at the end of cross-check case ``name``:
    ``cantilever`` / ``helix`` (:func:`cantilever_case` / :func:`helix_case`, 3,000 steps), or
    ``crossing0`` / ``crossing1`` (:func:`crossing_helices_builder` without / with the rotational
    spring, the muscle fully active, 1,000 steps of 2e-4 s; the rods' nodes concatenated).
    ``scripts/check_device.py --make-reference`` stores these for hosts without PyElastica
    (:func:`stored_cross_check` reads them back)."""
    _check_name(name)
    if name in ("cantilever", "helix"):
        return run_pyelastica((cantilever_case if name == "cantilever" else helix_case)(), CROSS_CHECK_ROD_STEPS)
    b = crossing_helices_builder(rotational_spring=name == "crossing1")
    sim, rods, stepper = pyelastica_from_builder(b, CROSS_CHECK_CROSSING_DT, activation=[1.0])
    t = np.float64(0.0)
    for _ in range(CROSS_CHECK_CROSSING_STEPS):
        t = stepper.step(sim, t, CROSS_CHECK_CROSSING_DT)
    return np.concatenate([r.position_collection.T for r in rods])


def stored_cross_check(name: str) -> np.ndarray:
    """The stored result of :func:`pyelastica_cross_check` for ``name``
    (``assets/reference/check_device.npz``), for hosts without PyElastica."""
    from .worm import asset_path

    _check_name(name)
    return np.load(asset_path("reference/check_device.npz"))[name]
