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


def test_a_rod_lying_on_the_plane_stays_put(dtype):
    """At zero penetration the plane cancels gravity element by element: nothing moves."""
    model, nodes = _rod_on_plane(RADIUS, dtype)
    state, control = model.state(), model.control()
    solver = RodSolver(model, dt=DT)
    assert solver.path == "passes" and "ground plane" in solver.path_reason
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


def test_the_plane_is_checked_and_the_paths_that_cannot_run_it_say_so():
    b = RodAssemblyBuilder()
    b.add_rod(straight_rod_nodes(L, 4), radius=RADIUS, density=DENSITY, youngs_modulus=E)
    with pytest.raises(ValueError, match="zero vector"):
        b.add_ground_plane([0, 0, 0], [0, 0, 0], stiffness=1.0, damping=0.0)
    with pytest.raises(ValueError, match="stiffness"):
        b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=-1.0, damping=0.0)
    with pytest.raises(ValueError, match="rod"):
        b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=1.0, damping=0.0, rods=[3])
    b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=1.0, damping=0.0)
    with pytest.raises(ValueError, match="already has a ground plane"):
        b.add_ground_plane([0, 0, 0], [0, 1, 0], stiffness=1.0, damping=0.0)
    model = b.finalize()
    for path in ("per_rod", "episode"):
        with pytest.raises(ValueError, match="ground plane"):
            RodSolver(model, dt=1e-5, path=path)
    a = RodSolver(model, dt=1e-5, path="passes")
    assert a.dt_estimate <= 2.0 / np.sqrt(1.0 / model.host.node_mass.min()) + 1e-15


def _continuum_snake(dtype: str = "float64"):
    """PyElastica's continuum snake (examples/ContinuumSnakeCase, warpworm.snake_reference's
    settings) built in warpworm: the rod, gravity, the optimised muscle-torque wave, the plane with
    anisotropic kinetic friction, the deprecated damper (told dt = 1e-4 s while stepping at
    final_time / total_steps, as the example does)."""
    from warpworm import damping_constant_protocol
    from warpworm.snake_reference import stored_continuum_snake

    cfg = stored_continuum_snake()["settings"]
    n, length, r = cfg["n_elem"], cfg["base_length"], cfg["base_radius"]
    nodes = straight_rod_nodes(length, n)
    gamma_t, gamma_r = damping_constant_protocol(nodes, r, cfg["density"], cfg["damping_constant"])
    scale = cfg["dt"] / cfg["step_dt"]  # the damper's dt over the step's
    b = RodAssemblyBuilder()
    rod = b.add_rod(
        nodes,
        radius=r,
        density=cfg["density"],
        youngs_modulus=cfg["youngs_modulus"],
        shear_modulus=cfg["shear_modulus"],
        normal=[0.0, 1.0, 0.0],
        damping=gamma_t * scale,
        rotational_damping=gamma_r * scale,
    )
    b.set_gravity([0.0, cfg["gravitational_acc"], 0.0])
    b.add_muscle_torques(
        rod,
        b_coeff=cfg["b_coeff"],
        period=cfg["period"],
        wave_number=cfg["wave_number"],
        phase_shift=cfg["phase_shift"],
        ramp_up_time=cfg["period"],
        direction=[0.0, 1.0, 0.0],
        with_spline=True,
    )
    b.add_ground_plane(
        [0.0, -r, 0.0],
        [0.0, 1.0, 0.0],
        stiffness=cfg["k"],
        damping=cfg["nu"],
        kinetic_friction=cfg["kinetic_mu_array"],
        static_friction=cfg["static_mu_array"],
        slip_velocity_tol=cfg["slip_velocity_tol"],
    )
    return b.finalize(dtype=dtype), cfg


@pytest.mark.filterwarnings("ignore:dt = .* leaves less than a 2x margin:UserWarning")
def test_the_continuum_snake_crawls_at_pyelastica_s_speed():
    """PyElastica's continuum snake with its optimised gait, 11.01 periods (220,116 steps, sampled
    every 166 as the example does): its average forward speed, by the example's post-processing,
    within 0.5 % of PyElastica 1.0's (stored in assets/reference/continuum_snake.json); and over
    its first 100 steps, before the gait's rounding sensitivity shows, its nodes as PyElastica's
    to 1e-9 L."""
    from warpworm.snake_reference import average_speed, pyelastica_continuum_snake, stored_continuum_snake

    model, cfg = _continuum_snake()
    state, control = model.state(), model.control()
    solver = RodSolver(model, dt=cfg["step_dt"])
    ref = pyelastica_continuum_snake()
    solver.step(state, control, 100)
    ref.step(100)
    assert np.abs(state.positions()[0] - ref.positions.T).max() <= 1e-9 * cfg["base_length"]
    model, cfg = _continuum_snake()
    state, control = model.state(), model.control()
    solver = RodSolver(model, dt=cfg["step_dt"])
    m = model.host.node_mass
    times, com, vcom = [], [], []
    for k in range(0, cfg["total_steps"] + 1, cfg["step_skip"]):
        if k:
            solver.step(state, control, cfg["step_skip"])
        times.append(k * cfg["step_dt"])
        com.append(m @ state.positions()[0] / m.sum())
        vcom.append(m @ state.velocities()[0] / m.sum())
    speed = average_speed(np.array(times), np.array(com), np.array(vcom), cfg["period"])
    forward = stored_continuum_snake()["speed"]["forward_m_per_s"]
    assert speed.forward == pytest.approx(forward, rel=5e-3)
