"""Anisotropic Coulomb friction on the ground plane (PyElastica 1.0's
``RodPlaneContactWithAnisotropicFriction``): closed forms for a rod lying on the plane, and rods
sliding sideways, pushed sideways and dropped at an angle against PyElastica in float64."""

import numpy as np
import pytest
import warp as wp

from warpworm import RodAssemblyBuilder, RodSolver, straight_rod_nodes

N, L, RADIUS, DENSITY, E = 20, 0.35, 0.00385, 1000.0, 1e6
G = 9.80665
K, NU, SLIP_TOL = 10.0, 1e-4, 1e-6
KINETIC = (0.4, 0.6, 0.8)  # forward, backward, sideways
STATIC = (0.5, 0.7, 0.9)
DT = 2e-5


def _warpworm_rod(acc, *, kinetic=KINETIC, static=STATIC, height=RADIUS, tilt=0.0, dtype="float64", heading=None):
    """A straight rod along +z from (0, height, 0), rising by ``tilt`` [m] over its length, on the
    plane y = 0, under the uniform acceleration ``acc`` [m/s^2] (gravity plus any push)."""
    d = np.array([0.0, tilt, L])
    length = float(np.linalg.norm(d))
    nodes = straight_rod_nodes(length, N, start=np.array([0.0, height, 0.0]), direction=d / length)
    b = RodAssemblyBuilder()
    b.add_rod(
        nodes,
        radius=RADIUS,
        density=DENSITY,
        youngs_modulus=E,
        shear_modulus=E / 1.5,
        normal=np.array([0.0, L, -tilt]) / length,
    )
    b.set_gravity(acc)
    b.add_ground_plane(
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        stiffness=K,
        damping=NU,
        kinetic_friction=kinetic,
        static_friction=static,
        slip_velocity_tol=SLIP_TOL,
        heading=heading,
    )
    return b.finalize(dtype=dtype), nodes


def _start(model, velocity=None, omega=None):
    state, control = model.state(), model.control()
    if velocity is not None:
        v = np.broadcast_to(np.asarray(velocity, dtype=model.np_dtype), (1, model.node_count, 3))
        state.v.assign(wp.array(np.ascontiguousarray(v), dtype=model.types.vec3, device=model.device))
    if omega is not None:
        w = np.broadcast_to(np.asarray(omega, dtype=model.np_dtype), (1, model.element_count, 3))
        state.omega.assign(wp.array(np.ascontiguousarray(w), dtype=model.types.vec3, device=model.device))
    return state, control


def _pyelastica_rod(acc, steps, *, velocity=None, omega=None, height=RADIUS, tilt=0.0, shift=0.0):
    """The same rod in PyElastica 1.0, stepped ``steps`` times by DT: (positions, velocities) (n+1, 3).
    ``shift`` [m]: every initial node moved along x (rounding only)."""
    import elastica as ea

    class Sim(ea.BaseSystemCollection, ea.Contact, ea.Forcing):
        pass

    d = np.array([0.0, tilt, L])
    length = float(np.linalg.norm(d))
    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        N,
        np.array([shift, height, 0.0]),
        d / length,
        np.array([0.0, L, -tilt]) / length,
        length,
        RADIUS,
        DENSITY,
        youngs_modulus=E,
        shear_modulus=E / 1.5,
    )
    if velocity is not None:
        rod.velocity_collection[:] = np.asarray(velocity, dtype=np.float64)[:, None]
    if omega is not None:
        rod.omega_collection[:] = np.asarray(omega, dtype=np.float64)[:, None]
    plane = ea.Plane(plane_origin=np.zeros(3), plane_normal=np.array([0.0, 1.0, 0.0]))
    sim.append(rod)
    sim.append(plane)
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.asarray(acc, dtype=np.float64))
    sim.detect_contact_between(rod, plane).using(
        ea.RodPlaneContactWithAnisotropicFriction,
        k=K,
        nu=NU,
        slip_velocity_tol=SLIP_TOL,
        static_mu_array=np.array(STATIC),
        kinetic_mu_array=np.array(KINETIC),
    )
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, DT * steps, steps, progress_bar=False)
    return rod.position_collection.T.copy() - np.array([shift, 0.0, 0.0]), rod.velocity_collection.T.copy()


@pytest.mark.parametrize("direction, mu", [(1.0, KINETIC[0]), (-1.0, KINETIC[1])], ids=["forward", "backward"])
def test_a_rod_sliding_along_its_axis_decelerates_at_mu_k_g(direction, mu, dtype):
    """A rod lying on the plane, sliding along its own axis at 0.1 m/s: every node decelerates at
    mu_k g (the forward coefficient sliding towards +tangent, the backward one towards -tangent),
    no rolling, no lift, while the static friction (slip function 0 when sliding) does nothing."""
    model, nodes = _warpworm_rod([0.0, -G, 0.0], dtype=dtype)
    v0 = 0.1 * direction
    state, control = _start(model, velocity=[0.0, 0.0, v0])
    steps = 500  # 0.01 s, before it stops at 0.1 / (mu g) >= 0.017 s
    RodSolver(model, dt=DT).step(state, control, steps)
    t = steps * DT
    v = state.velocities()[0]
    expected = v0 - direction * mu * G * t
    tol = 1e-9 if dtype == "float64" else 3e-3  # float32: the contact cancels rounding-level stresses
    np.testing.assert_allclose(v[:, 2], expected, rtol=0, atol=tol * abs(v0))
    assert np.abs(v[:, :2]).max() <= tol * abs(v0)
    x = state.positions()[0]
    np.testing.assert_allclose(x[:, 2] - nodes[:, 2], v0 * t - 0.5 * direction * mu * G * t * t, atol=tol * abs(v0) * t)
    assert np.abs(state.angular_velocities()[0]).max() <= tol


@pytest.mark.parametrize("direction, mu", [(1.0, KINETIC[0]), (-1.0, KINETIC[1])], ids=["forward", "backward"])
def test_with_a_heading_a_rod_sliding_across_its_axis_along_the_heading_decelerates_at_mu_k_g(direction, mu, dtype):
    """The plane's ``heading`` option: forward and backward are taken along a lab direction, not the
    element's tangent. A rod lying along z, sliding along x = the heading at 0.1 m/s, decelerates at
    the forward (or backward) coefficient times g, not the sideways one it would get from its own
    tangent, without rolling (the kinetic force along the heading gives no couple)."""
    model, nodes = _warpworm_rod([0.0, -G, 0.0], dtype=dtype, heading=[2.0, 0.0, 0.0])
    assert np.array_equal(model.plane.heading, [1.0, 0.0, 0.0])
    v0 = 0.1 * direction
    state, control = _start(model, velocity=[v0, 0.0, 0.0])
    steps = 500
    RodSolver(model, dt=DT).step(state, control, steps)
    t = steps * DT
    v = state.velocities()[0]
    tol = 1e-9 if dtype == "float64" else 3e-3
    np.testing.assert_allclose(v[:, 0], v0 - direction * mu * G * t, rtol=0, atol=tol * abs(v0))
    assert np.abs(v[:, 1:]).max() <= tol * abs(v0)
    assert np.abs(state.angular_velocities()[0]).max() <= tol


def test_a_heading_along_the_normal_is_refused():
    with pytest.raises(ValueError, match="heading must not be zero or along the plane's normal"):
        _warpworm_rod([0.0, -G, 0.0], heading=[0.0, -3.0, 0.0])
    with pytest.raises(ValueError, match="heading"):
        _warpworm_rod([0.0, -G, 0.0], heading=[0.0, 0.0])


def test_a_rod_pushed_along_its_axis_below_the_static_threshold_stays_put(dtype):
    """A rod at rest on the plane pushed along its axis (a uniform acceleration a: every node's
    force m a): below mu_s g the static friction cancels the push and it does not move; above, it
    slides against the kinetic friction."""
    for fraction, moves in ((0.9, False), (1.2, True)):
        model, nodes = _warpworm_rod([0.0, -G, fraction * STATIC[0] * G], dtype=dtype)
        state, control = _start(model)
        RodSolver(model, dt=DT).step(state, control, 500)
        moved = np.abs(state.positions()[0] - nodes).max()
        if moves:
            t = 500 * DT  # it slips at once; then a = (1.2 mu_s - mu_k) g, to within the slip ramp
            assert moved == pytest.approx(0.5 * (1.2 * STATIC[0] - KINETIC[0]) * G * t * t, rel=0.05)
        else:
            assert moved <= (1e-12 if dtype == "float64" else 1e-7), moved


def test_a_rod_pushed_sideways_below_the_static_threshold_rolls_without_slipping(dtype):
    """A rod at rest pushed sideways (every node's force m a) below the static threshold: the
    no-slip force -F/3 leaves a solid cylinder rolling, its axis accelerating at 2 a / 3 and its
    spin at 2 a / (3 r); the threshold is F / 3 <= mu_s m g."""
    a = 0.5 * 3.0 * STATIC[2] * G
    model, nodes = _warpworm_rod([a, -G, 0.0], dtype=dtype)
    state, control = _start(model)
    steps = 500
    RodSolver(model, dt=DT).step(state, control, steps)
    t = steps * DT
    v = state.velocities()[0]
    tol = 1e-6 if dtype == "float64" else 1e-4
    np.testing.assert_allclose(v[:, 0], 2.0 * a * t / 3.0, rtol=tol)
    spin = np.abs(state.angular_velocities()[0]).max(axis=1)
    np.testing.assert_allclose(spin, 2.0 * a * t / (3.0 * RADIUS), rtol=tol)


def _compare(acc, steps, *, velocity=None, omega=None, height=RADIUS, tilt=0.0):
    """warpworm against PyElastica, and PyElastica against itself moved by 1e-15 m along x:
    (warpworm's error, PyElastica's rounding spread, displacement) [m] and PyElastica's nodes."""
    model, nodes = _warpworm_rod(acc, height=height, tilt=tilt)
    state, control = _start(model, velocity=velocity, omega=omega)
    RodSolver(model, dt=DT).step(state, control, steps)
    x_ref, _ = _pyelastica_rod(acc, steps, velocity=velocity, omega=omega, height=height, tilt=tilt)
    x_moved, _ = _pyelastica_rod(acc, steps, velocity=velocity, omega=omega, height=height, tilt=tilt, shift=1e-15)
    return (
        np.abs(state.positions()[0] - x_ref).max(),
        np.abs(x_moved - x_ref).max(),
        np.abs(x_ref - nodes).max(),
        x_ref,
    )


def test_a_rod_sliding_sideways_rolls_as_in_pyelastica():
    """A rod on the plane thrown sideways at 0.05 m/s: the sideways friction slows it and its
    couple sets it rolling; over 0.02 s (1000 steps) node positions as PyElastica's to 1e-9 of the
    displacement (measured 6.8e-15), a horizon where PyElastica's own 1e-15 m move changes them by
    rounding only (1.1e-14)."""
    error, spread, displacement, _ = _compare([0.0, -G, 0.0], 1000, velocity=[0.05, 0.0, 0.0])
    assert displacement > 5e-4
    assert spread <= 1e-12 * displacement
    assert error <= 1e-9 * displacement, error / displacement


def test_a_rod_pushed_sideways_below_the_static_threshold_rolls_as_in_pyelastica():
    """A rod at rest pushed sideways at half the static threshold: PyElastica's no-slip rolling
    force (and its couple) keeps it rolling without slipping; over 0.02 s node positions as
    PyElastica's to 1e-9 of the displacement (measured 5e-15)."""
    acc = [0.5 * STATIC[2] * G, -G, 0.0]
    error, spread, displacement, _ = _compare(acc, 1000)
    assert displacement > 1e-4
    assert spread <= 1e-12 * displacement
    assert error <= 1e-9 * displacement, error / displacement


def test_a_rod_dropped_at_an_angle_with_friction_lands_as_in_pyelastica():
    """A rod dropped 1 mm above the plane at one end and 4 mm at the other, moving forward and
    sideways: it lands, first one end then the other, slides and rolls; over 0.03 s (1500 steps,
    both ends down) as PyElastica to 1e-9 of its displacement (measured 2.2e-12; PyElastica's own
    1e-15 m move gives 4e-16 here, and 2.5e-5 by 0.04 s, once slips cross the slip tolerance)."""
    error, spread, displacement, x_ref = _compare(
        [0.0, -G, 0.0], 1500, velocity=[0.02, 0.0, 0.03], height=RADIUS + 1e-3, tilt=3e-3
    )
    assert displacement > 1e-3
    assert x_ref[:, 1].max() < RADIUS + 1e-4  # both ends are down
    assert spread <= 1e-12 * displacement
    assert error <= 1e-9 * displacement, error / displacement


def _rod_with_everything(num_worlds, dtype, heading=None):
    """A rod lying on the plane with kinetic and static friction and a muscle-torque wave (friction
    along ``heading`` if given)."""
    nodes = straight_rod_nodes(L, N, start=np.array([0.0, RADIUS, 0.0]))
    b = RodAssemblyBuilder()
    rod = b.add_rod(nodes, radius=RADIUS, density=DENSITY, youngs_modulus=E, shear_modulus=E / 1.5, normal=[0, 1, 0])
    b.set_gravity([0.0, -G, 0.0])
    b.add_muscle_torques(
        rod,
        b_coeff=[3.4e-3, 3.3e-3, 4.2e-3, 2.6e-3, 3.6e-3, 3.5e-3],
        period=0.2,
        wave_number=2 * np.pi,
        ramp_up_time=0.01,
        direction=[0.0, 1.0, 0.0],
        with_spline=True,
    )
    b.add_ground_plane(
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        stiffness=K,
        damping=NU,
        kinetic_friction=KINETIC,
        static_friction=STATIC,
        slip_velocity_tol=SLIP_TOL,
        heading=heading,
    )
    return b.finalize(num_worlds=num_worlds, dtype=dtype)


@pytest.mark.parametrize("heading", [None, (1.0, 0.0, 1.0)], ids=["tangent", "heading"])
def test_every_path_gives_the_same_bits_on_the_plane_and_a_nan_world_stays_apart(dtype, heading):
    """Contact, kinetic and static friction and muscle torques: the per-rod path, the passes, the
    unfused passes and the one-launch episode kernel agree to the last bit on the CPU, with the
    wave's amplitude set per world; a world started with a NaN velocity goes non-finite alone."""
    runs = {}
    for path in ("per_rod", "passes", "passes_unfused", "episode"):
        model = _rod_with_everything(3, dtype, heading)
        state, control = model.state(), model.control()
        base = model.host.torque_amplitude
        control.set_muscle_torques(amplitude=np.stack([base, 2.0 * base, 0.5 * base]))
        v = np.zeros((3, model.node_count, 3))
        v[1, 4, 0] = np.nan
        state.v.assign(wp.array(v.astype(model.np_dtype), dtype=model.types.vec3, device=model.device))
        RodSolver(model, dt=DT, path=path).step(state, control, 400)
        runs[path] = state
    ref = runs["per_rod"]
    for path, state in runs.items():
        for w in (0, 2):
            np.testing.assert_array_equal(state.positions()[w], ref.positions()[w], err_msg=path)
            np.testing.assert_array_equal(state.directors()[w], ref.directors()[w], err_msg=path)
        assert state.nonfinite_worlds().tolist() == [False, True, False], path
    x = ref.positions()
    assert np.abs(x[0] - x[2]).max() > 1e-6  # the per-world amplitudes act
    clean = _rod_with_everything(1, dtype, heading)
    state, control = clean.state(), clean.control()
    RodSolver(clean, dt=DT, path="passes").step(state, control, 400)
    np.testing.assert_array_equal(state.positions()[0], x[0])
