"""The PyElastica side of the continuum snake (warpworm/snake_reference.py): the set-up is the
example's, the post-processing gives the known answer on a synthetic trajectory, and a short
PyElastica run stays finite and on the plane. The first PyElastica use compiles numba (~45 s
cold, ~2 s once numba has cached it); the run itself is 2000 steps (~0.2 s)."""

import numpy as np
import pytest

from warpworm.snake_reference import (
    OPTIMIZED_B_COEFF,
    OPTIMIZED_WAVELENGTH,
    SnakeSettings,
    average_speed,
    pyelastica_continuum_snake,
    stored_continuum_snake,
)

L = 0.35
T = 2.0


@pytest.fixture(scope="module")
def snake():
    """The example's snake after 0.2 s (2000 steps)."""
    snake = pyelastica_continuum_snake()
    snake.step(2000)
    return snake


def test_settings_are_the_examples():
    """continuum_snake.py's numbers, written out (its lines 63-152 and optimized_coefficients.txt)."""
    s = SnakeSettings()
    np.testing.assert_array_equal(OPTIMIZED_B_COEFF, [3.4e-3, 3.3e-3, 4.2e-3, 2.6e-3, 3.6e-3, 3.5e-3])
    assert OPTIMIZED_WAVELENGTH == 1.0
    assert (s.n_elem, s.base_length, s.density, s.youngs_modulus) == (50, 0.35, 1000.0, 1e6)
    assert s.base_radius == pytest.approx(0.011 * L, rel=1e-15)
    assert s.shear_modulus == pytest.approx(1e6 / 1.5, rel=1e-15)
    mu = L / (T * T * 9.80665 * 0.1)
    np.testing.assert_allclose(s.kinetic_mu_array, [mu, 1.5 * mu, 2.0 * mu], rtol=1e-15)
    np.testing.assert_array_equal(s.static_mu_array, 0.0)
    assert (s.k, s.nu, s.slip_velocity_tol, s.damping_constant, s.dt) == (1.0, 1e-6, 1e-8, 2e-3, 1e-4)
    # final_time = 11.01 T; int(22.02 / 1e-4) = 220199, stepped at 22.02 / 220199 s; a record every 166 steps
    assert (s.final_time, s.total_steps, s.step_skip) == (pytest.approx(22.02, rel=1e-15), 220199, 166)
    assert s.step_dt == pytest.approx(1.0000045413e-4, rel=1e-9)


def test_simulator_is_built_as_the_example(snake):
    rod, s = snake.rod, snake.settings
    assert rod.n_elems == 50
    assert rod.rest_lengths.sum() == pytest.approx(L, rel=1e-12)
    np.testing.assert_allclose(rod.radius, 0.011 * L, rtol=1e-4)  # the radius follows the (tiny) stretch
    assert rod.mass.sum() == pytest.approx(1000.0 * np.pi * (0.011 * L) ** 2 * L, rel=1e-12)
    np.testing.assert_array_equal(snake.plane.normal, [0.0, 1.0, 0.0])
    np.testing.assert_allclose(snake.plane.origin.ravel(), [0.0, -0.011 * L, 0.0], rtol=1e-15)
    m = snake.muscle_kwargs
    assert (m["period"], m["ramp_up_time"], m["phase_shift"], m["with_spline"]) == (T, T, 0.0, True)
    assert m["wave_number"] == pytest.approx(2 * np.pi / OPTIMIZED_WAVELENGTH, rel=1e-15)
    np.testing.assert_array_equal(m["b_coeff"], OPTIMIZED_B_COEFF)
    np.testing.assert_array_equal(m["direction"], [0.0, 1.0, 0.0])
    assert snake.damper_kwargs == {"damping_constant": 2e-3, "time_step": 1e-4}
    assert snake.contact_kwargs["k"] == 1.0 and snake.contact_kwargs["nu"] == 1e-6
    assert s.step_skip == 166


def test_short_run_is_finite_and_on_the_plane(snake):
    """0.2 s of the example: finite, the body lies on the ground (penetration of its surface into
    the plane < 1e-4 m, PyElastica's surface tolerance) and the torque wave has started to bend it."""
    x, v = snake.positions, snake.velocities
    assert snake.steps == 2000 and snake.time == pytest.approx(2000 * snake.step_dt, rel=1e-12)
    assert np.isfinite(x).all() and np.isfinite(v).all()
    r = snake.settings.base_radius
    plane_y = -r
    penetration = plane_y - (x[1] - r)  # lowest surface point of each node's cross-section below the plane
    assert penetration.max() < 1e-4, penetration.max()
    assert np.abs(x[1]).max() < 1e-4  # neither sinks nor lifts off
    assert np.abs(x[0]).max() > 1e-6  # it bends sideways (x): the muscles act
    record = snake.record_arrays()
    np.testing.assert_array_equal(record["step"], np.arange(0, 2001, 166))
    assert record["position"].shape == (13, 3, 51) and record["curvature"].shape == (13, 3, 49)


def _synthetic(forward=0.01, amplitude=0.02, h=1.0 / 64, periods=11.01):
    """A centre of mass moving at ``forward`` m/s along +z with a sideways (x) oscillation of
    period T; sampled every h from t = 0 (1/64 s: binary-exact, so a "period" is 128 samples)."""
    t = np.arange(int(periods * T / h) + 1) * h
    w = 2 * np.pi / T
    com = np.stack([amplitude * np.sin(w * t), np.full_like(t, -1e-3), forward * t], axis=1)
    vel = np.stack([amplitude * w * np.cos(w * t), np.zeros_like(t), np.full_like(t, forward)], axis=1)
    return t, com, vel


def test_average_speed_on_a_known_trajectory():
    t, com, vel = _synthetic()
    speed = average_speed(t, com, vel, T)
    assert (speed.period_step, speed.number_of_period) == (128, 11)
    np.testing.assert_allclose(speed.heading, [0.0, 0.0, 1.0], atol=1e-15)
    assert speed.forward == pytest.approx(0.01, rel=1e-12)
    assert abs(speed.lateral) < 1e-15
    # the sideways oscillation is what is left across the heading
    np.testing.assert_allclose(speed.velocity_across_heading[:, 0], vel[:, 0], atol=1e-15)


def test_average_speed_follows_the_heading_and_its_sign():
    """Heading 30 degrees off +z towards +x: forward and lateral are the mean along-heading
    velocity's z and x components (the example's convention); a snake going -z has forward < 0."""
    t, com, vel = _synthetic(amplitude=0.0)
    a = np.radians(30.0)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    speed = average_speed(t, com @ rot.T, vel @ rot.T, T)
    assert speed.forward == pytest.approx(0.01 * np.cos(a), rel=1e-12)
    assert speed.lateral == pytest.approx(0.01 * np.sin(a), rel=1e-12)
    backwards = average_speed(t, -com, -vel, T)
    assert backwards.forward == pytest.approx(-0.01, rel=1e-12)


def test_average_speed_needs_three_periods():
    t, com, vel = _synthetic(periods=2.5)
    with pytest.raises(ValueError, match="at least 3"):
        average_speed(t, com, vel, T)
    with pytest.raises(ValueError, match="must be"):
        average_speed(t, com[:, :2], vel, T)


def test_stored_measurement_is_the_example():
    """assets/reference/continuum_snake.json: 11 periods of the example, the speed, the 0.5 s nodes."""
    ref = stored_continuum_snake()
    assert ref["pyelastica"] == "1.0.0"
    assert ref["settings"]["total_steps"] == 220199 and ref["settings"]["b_coeff"] == list(OPTIMIZED_B_COEFF)
    assert 0.0 < ref["speed"]["forward_m_per_s"] < 0.1
    assert np.asarray(ref["positions_at_0_5_s"]["positions_m"]).shape == (3, 51)
