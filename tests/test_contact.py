"""Ground contact (PyElastica 1.0's ``Plane`` with ``RodPlaneContact``, and with the kinetic part of
``RodPlaneContactWithAnisotropicFriction``): a closed form, a dropped rod and the continuum snake
against PyElastica in float64."""

import numpy as np
import pytest

from warpworm import RodAssemblyBuilder, RodSolver, straight_rod_nodes

N, L, RADIUS, DENSITY, E, G = 20, 0.35, 0.00385, 1000.0, 1e6, 1e6 / 1.5
K, NU, DT, STEPS = 1.0, 1e-6, 5e-5, 4000


def _geometry(height: float, tilt: float):
    """Start, unit direction, normal and length of a straight rod from (0, height, 0) rising by
    ``tilt`` [m] over its length L along z."""
    d = np.array([0.0, tilt, L])
    length = float(np.linalg.norm(d))
    return np.array([0.0, height, 0.0]), d / length, np.array([0.0, L, -tilt]) / length, length


def _rod_on_plane(height: float, dtype: str = "float64", *, tilt: float = 0.0):
    """A straight rod along z whose axis starts ``height`` [m] above the plane y = 0 and rises by
    ``tilt`` [m] over its length, under gravity along -y."""
    start, direction, normal, length = _geometry(height, tilt)
    nodes = straight_rod_nodes(length, N, start=start, direction=direction)
    b = RodAssemblyBuilder()
    b.add_rod(nodes, radius=RADIUS, density=DENSITY, youngs_modulus=E, shear_modulus=G, normal=normal)
    b.set_gravity([0.0, -9.80665, 0.0])
    b.add_ground_plane([0.0, 0.0, 0.0], [0.0, 2.0, 0.0], stiffness=K, damping=NU)
    return b.finalize(dtype=dtype), nodes


@pytest.mark.parametrize("path", ["per_rod", "passes", "episode"])
def test_a_rod_lying_on_the_plane_stays_put(dtype, path):
    """At zero penetration the plane cancels gravity element by element: nothing moves."""
    model, nodes = _rod_on_plane(RADIUS, dtype)
    state, control = model.state(), model.control()
    solver = RodSolver(model, dt=DT, path=path)
    solver.step(state, control, STEPS)
    assert np.abs(state.positions()[0] - nodes).max() <= (1e-12 if dtype == "float64" else 1e-7)


def test_a_rod_dropped_at_an_angle_lands_as_in_pyelastica():
    """A rod released 1 mm above the plane at one end and 4 mm at the other falls, lands and sinks
    into the soft plane (k = 1 N/m, nu = 1e-6 N s/m: the continuum snake's): node positions as
    PyElastica's for 0.2 s, float64 (measured 1.9e-13 of the displacement at dt = 1e-4 s)."""
    import elastica as ea

    model, nodes = _rod_on_plane(RADIUS + 1e-3, tilt=3e-3)
    state, control = model.state(), model.control()
    RodSolver(model, dt=DT).step(state, control, STEPS)

    class Sim(ea.BaseSystemCollection, ea.Contact, ea.Forcing):
        pass

    sim = Sim()
    start, direction, normal, length = _geometry(RADIUS + 1e-3, 3e-3)
    rod = ea.CosseratRod.straight_rod(
        N, start, direction, normal, length, RADIUS, DENSITY, youngs_modulus=E, shear_modulus=G
    )
    plane = ea.Plane(plane_origin=np.zeros(3), plane_normal=np.array([0.0, 1.0, 0.0]))
    sim.append(rod)
    sim.append(plane)
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, -9.80665, 0.0]))
    sim.detect_contact_between(rod, plane).using(ea.RodPlaneContact, k=K, nu=NU)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, DT * STEPS, STEPS, progress_bar=False)
    x_ref = rod.position_collection.T
    displacement = np.abs(x_ref - nodes).max()
    assert displacement > 5e-4  # it fell
    assert x_ref[:, 1].min() < RADIUS  # and touched the plane,
    assert displacement < 0.1 * 0.5 * 9.80665 * (DT * STEPS) ** 2  # which held it (free fall: 0.196 m)
    error = np.abs(state.positions()[0] - x_ref).max() / displacement
    assert error <= 1e-9, error


def test_the_plane_is_checked():
    b = RodAssemblyBuilder()
    b.add_rod(straight_rod_nodes(L, 4), radius=RADIUS, density=DENSITY, youngs_modulus=E)
    with pytest.raises(ValueError, match="zero vector"):
        b.add_ground_plane([0, 0, 0], [0, 0, 0], stiffness=1.0, damping=0.0)
    with pytest.raises(ValueError, match="stiffness"):
        b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=-1.0, damping=0.0)
    with pytest.raises(ValueError, match="rod"):
        b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=1.0, damping=0.0, rods=[3])
    for name in ("kinetic_friction", "static_friction"):
        for bad in ((0.1, -0.1, 0.2), (0.1, 0.2), (0.1, np.nan, 0.2)):
            with pytest.raises(ValueError, match=name):
                b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=1.0, damping=0.0, **{name: bad})
    b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=1.0, damping=0.0)
    with pytest.raises(ValueError, match="already has a ground plane"):
        b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=1.0, damping=0.0)
    model = b.finalize()
    a = RodSolver(model, dt=1e-5, path="passes")
    assert a.dt_estimate <= 2.0 / np.sqrt(1.0 / model.host.node_mass.min()) + 1e-15


@pytest.mark.filterwarnings("ignore:dt = .* leaves less than a 2x margin:UserWarning")
def test_the_continuum_snake_crawls_at_pyelastica_s_speed():
    """PyElastica's continuum snake with its optimised gait, ``build_continuum_snake``, against
    PyElastica 1.0 (live, and as stored in assets/reference/continuum_snake.json by
    scripts/pyelastica_snake.py):

    - its first 100 steps, before the gait's rounding sensitivity grows: nodes to 1e-12 L
      (measured 1.6e-13 L; PyElastica's own run with its start moved by 1e-15 m differs from
      itself by 5.0e-14 L there, and a muscle couple taken in the wrong element's frame by 1e-10 L);
    - at 0.5 s, nodes to 2e-5 L: from 0.05 s on the gait is at its rounding floor, where
      PyElastica's own 1e-15 m moved starts differ from it by up to 2.0e-5 L (9.4e-6 L at 0.5 s)
      and warpworm by 4e-6 to 1.5e-5 L depending on how the steps are split into calls
      (scripts/snake_rounding.py, docs/contact.md);
    - over the example's 11.01 periods (220,199 steps, sampled every 166 steps as the example
      does), its average forward speed, by the example's post-processing, within 0.5 % of
      PyElastica's."""
    from warpworm import build_continuum_snake
    from warpworm.snake import SnakeSettings, run_snakes
    from warpworm.snake_reference import pyelastica_continuum_snake, stored_continuum_snake

    settings, stored = SnakeSettings(), stored_continuum_snake()
    snapshot = stored["positions_at_0_5_s"]
    model = build_continuum_snake()
    state, control = model.state(), model.control()
    solver = RodSolver(model, dt=settings.step_dt)
    ref = pyelastica_continuum_snake()
    solver.step(state, control, 100)
    ref.step(100)
    assert np.abs(state.positions()[0] - ref.positions.T).max() <= 1e-12 * settings.base_length
    solver.step(state, control, snapshot["step"] - 100)
    error = np.abs(state.positions()[0] - np.array(snapshot["positions_m"]).T).max() / settings.base_length
    assert error <= 2e-5, error

    run = run_snakes(model, solver, model.state(), control, settings)
    assert run.finite.all()
    assert run.forward[0] == pytest.approx(stored["speed"]["forward_m_per_s"], rel=5e-3)
