"""Muscle torques (PyElastica 1.0's ``MuscleTorques``): a travelling wave of couples along a rod,
against PyElastica in float64, the same on every solver path, time per world in ``State``."""

import numpy as np
import pytest

from warpworm import RodAssemblyBuilder, RodSolver, damping_constant_protocol, straight_rod_nodes
from warpworm.builder import muscle_torque_spline

# the example's dt is 0.8 of this rod's stability estimate: RodSolver warns, as it should
pytestmark = pytest.mark.filterwarnings("ignore:dt = .* leaves less than a 2x margin:UserWarning")

# the continuum snake's rod and gait (PyElastica's examples/ContinuumSnakeCase), free in space
N, L, DENSITY, E = 50, 0.35, 1000.0, 1e6
RADIUS = 0.011 * L
B_COEFF = [3.4e-3, 3.3e-3, 4.2e-3, 2.6e-3, 3.6e-3, 3.5e-3]
PERIOD, WAVELENGTH, RAMP, DT, STEPS = 2.0, 1.0, 0.05, 1e-4, 2000


def _snake_rod(
    num_worlds: int = 1, dtype: str = "float64", *, ramp: float = RAMP, device: str = "cpu", direction=(0.0, 1.0, 0.0)
):
    nodes = straight_rod_nodes(L, N)
    gamma_t, gamma_r = damping_constant_protocol(nodes, RADIUS, DENSITY, 2e-3)
    b = RodAssemblyBuilder()
    rod = b.add_rod(
        nodes,
        radius=RADIUS,
        density=DENSITY,
        youngs_modulus=E,
        shear_modulus=E / 1.5,
        normal=[0.0, 1.0, 0.0],
        damping=gamma_t,
        rotational_damping=gamma_r,
    )
    b.add_muscle_torques(
        rod,
        b_coeff=B_COEFF,
        period=PERIOD,
        wave_number=2 * np.pi / WAVELENGTH,
        ramp_up_time=ramp,
        direction=direction,
        with_spline=True,
    )
    return b.finalize(num_worlds=num_worlds, dtype=dtype, device=device), nodes


def _pyelastica_snake_rod(steps: int, direction=(0.0, 1.0, 0.0)) -> np.ndarray:
    import elastica as ea

    class Sim(ea.BaseSystemCollection, ea.Forcing, ea.Damping):
        pass

    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        N,
        np.zeros(3),
        np.array([0.0, 0.0, 1.0]),
        np.array([0.0, 1.0, 0.0]),
        L,
        RADIUS,
        DENSITY,
        youngs_modulus=E,
        shear_modulus=E / 1.5,
    )
    sim.append(rod)
    sim.add_forcing_to(rod).using(
        ea.MuscleTorques,
        base_length=L,
        b_coeff=np.array(B_COEFF),
        period=PERIOD,
        wave_number=2 * np.pi / WAVELENGTH,
        phase_shift=0.0,
        rest_lengths=rod.rest_lengths,
        ramp_up_time=RAMP,
        direction=np.array(direction),
        with_spline=True,
    )
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=2e-3, time_step=DT)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, DT * steps, steps, progress_bar=False)
    return rod.position_collection.T.copy()


def test_the_spline_is_pyelastica_s():
    from elastica.utils import _bspline

    s = np.linspace(0.0, 1.0, 51)[1:]
    np.testing.assert_array_equal(muscle_torque_spline(B_COEFF, s), _bspline(np.array(B_COEFF))[0](s))


@pytest.mark.parametrize("path", ["per_rod", "passes", "episode"])
def test_a_free_rod_under_muscle_torques_moves_as_in_pyelastica(path, device):
    """The snake's rod and optimised gait, free in space (no gravity, no ground), ramped up over
    0.05 s, for 0.2 s: node positions as PyElastica's in float64, to rounding."""
    model, nodes = _snake_rod(device=device)
    state, control = model.state(), model.control()
    RodSolver(model, dt=DT, path=path).step(state, control, STEPS)
    x_ref = _pyelastica_snake_rod(STEPS)
    displacement = np.abs(x_ref - nodes).max()
    assert displacement > 1e-3  # the wave bends the rod by millimetres
    error = np.abs(state.positions()[0] - x_ref).max() / displacement
    assert error <= 1e-10, error
    assert state.times()[0] == pytest.approx(STEPS * DT, rel=1e-12)


def test_a_wave_about_a_skew_direction_twists_and_bends_as_in_pyelastica():
    """The wave about a lab direction off the rod's normal bends it out of plane and twists it, so
    neighbouring elements' frames differ: each subtracted couple is taken in the frame of the
    element it acts on, as PyElastica does. 0.1 s, float64, to rounding."""
    direction = (0.6, 0.0, 0.8)
    model, nodes = _snake_rod(direction=direction)
    state, control = model.state(), model.control()
    RodSolver(model, dt=DT, path="passes").step(state, control, STEPS // 2)
    x_ref = _pyelastica_snake_rod(STEPS // 2, direction)
    displacement = np.abs(x_ref - nodes).max()
    assert displacement > 1e-4
    error = np.abs(state.positions()[0] - x_ref).max() / displacement
    assert error <= 1e-10, error


def test_every_path_gives_the_same_bits_and_the_call_split_does_not_matter(dtype):
    """Every solver path -- per_rod, the passes, the unfused passes and the one-launch episode
    kernel -- agrees to the last bit on the CPU, with the wave's amplitude and wave number
    overridden per world; three calls of 200 substeps give one call of 600 to rounding (the time
    carried in State: the call boundaries' half drifts round apart from a whole drift)."""
    runs = {}
    for path, calls in (
        ("per_rod", [600]),
        ("passes", [600]),
        ("passes_unfused", [600]),
        ("episode", [600]),
        ("split", [200] * 3),
    ):
        model, _ = _snake_rod(num_worlds=3, dtype=dtype)
        state, control = model.state(), model.control()
        base = model.host.torque_amplitude
        control.set_muscle_torques(
            amplitude=np.stack([base, 2.0 * base, 0.5 * base]), wave_number=2 * np.pi / np.array([1.0, 0.7, 1.4])
        )
        solver = RodSolver(model, dt=DT, path="per_rod" if path == "split" else path)
        for k in calls:
            solver.step(state, control, k)
        runs[path] = state
    for path in ("passes", "passes_unfused", "episode"):
        np.testing.assert_array_equal(runs[path].positions(), runs["per_rod"].positions())
        np.testing.assert_array_equal(runs[path].directors(), runs["per_rod"].directors())
    x = runs["per_rod"].positions()
    assert not np.array_equal(x[0], x[1]) and not np.array_equal(x[0], x[2])  # the overrides act
    split = np.abs(runs["split"].positions() - x).max()
    assert split <= (1e-12 if dtype == "float64" else 1e-6) * L, split / L
    assert runs["episode"].times().tolist() == runs["per_rod"].times().tolist()


def test_a_reset_world_starts_its_wave_again():
    model, _ = _snake_rod(num_worlds=2)
    state, control = model.state(), model.control()
    solver = RodSolver(model, dt=DT, path="per_rod")
    solver.step(state, control, 300)
    import warp as wp

    model.reset_worlds(state, wp.array(np.array([1, 0], dtype=np.int32), dtype=wp.int32, device=model.device))
    assert state.times().tolist() == [0.0, pytest.approx(300 * DT)]
    solver.step(state, control, 300)
    fresh_state = model.state()
    solver.step(fresh_state, control, 300)
    np.testing.assert_array_equal(state.positions()[0], fresh_state.positions()[0])


def test_bad_muscle_torque_arguments_are_refused():
    b = RodAssemblyBuilder()
    rod = b.add_rod(straight_rod_nodes(L, 10), radius=RADIUS, density=DENSITY, youngs_modulus=E)
    good = dict(b_coeff=B_COEFF, period=2.0, wave_number=6.0, ramp_up_time=1.0, direction=[0, 1, 0], with_spline=True)
    for change, match in (
        (dict(ramp_up_time=0.0), "ramp_up_time"),
        (dict(period=-1.0), "period"),
        (dict(b_coeff=[1.0, 2.0]), "at least 4"),
        (dict(direction=[0, 1]), "direction"),
        (dict(wave_number=np.inf), "finite"),
    ):
        with pytest.raises(ValueError, match=match):
            b.add_muscle_torques(rod, **{**good, **change})
    b.add_muscle_torques(rod, **good)
    with pytest.raises(ValueError, match="already has muscle torques"):
        b.add_muscle_torques(rod, **good)
    model = b.finalize()
    with pytest.raises(ValueError, match="expected shape"):
        model.control().set_muscle_torques(amplitude=np.ones(3))
