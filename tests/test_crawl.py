"""The crawling lattice worm (``warpworm.crawl``): the bundled config, the lying pose on the plane,
settling at rest, the settled start pose of states and resets, and the heading and frame helpers."""

import numpy as np
import pytest
import warp as wp

from warpworm.crawl import (
    body_heading,
    build_crawling_worm,
    crawl_config,
    crawl_solver,
    junction_centroid,
    settled_pose,
    worm_frame,
)
from warpworm.worm import LYING_HEADING, build_lattice_worm


def test_the_bundled_config_lays_the_worm_free_on_the_ground():
    c = crawl_config()
    assert c.lying and c.ground and not c.clamp_base and c.ground_friction_heading
    assert c.gravity == pytest.approx((0.0, 0.0, -9.80665 * (1 - 1007 / 1070)), rel=1e-3)
    assert c.ground_kinetic_friction[1] == pytest.approx(3 * c.ground_kinetic_friction[0])
    for name in ("lying", "ground", "ground_stiffness", "ground_damping", "ground_kinetic_friction", "settle_time"):
        unit, source, note = c.sources[name]
        assert source in ("ours", "measured") and note, name  # every value with its reason
    worm = build_lattice_worm(c, dtype="float64")
    x = worm.model.host.x_rest
    assert x[:, 0].min() == pytest.approx(0.0, abs=1e-12) and x[:, 0].max() == pytest.approx(c.height)
    assert x[:, 2].min() == pytest.approx(c.structure_radius)  # the lowest helix surface on z = 0
    plane = worm.model.plane
    assert np.array_equal(plane.normal, [0, 0, 1]) and np.array_equal(plane.heading, LYING_HEADING)
    assert not worm.model.host.node_clamped.any() and not worm.model.host.elem_clamped.any()
    with pytest.raises(ValueError, match="ground needs lying"):
        c.replace(lying=False)
    with pytest.raises(ValueError, match="must not be clamped"):
        build_crawling_worm(c.replace(clamp_base=True))


def test_the_upright_worm_is_built_as_before():
    """The reach worm's rest shape and frames do not pass through the lying rotation's arithmetic."""
    a = build_lattice_worm(dtype="float64").model.host
    b = build_lattice_worm(dtype="float64", lying=False).model.host
    assert np.array_equal(a.x_rest, b.x_rest) and np.array_equal(a.Q_rest, b.Q_rest)
    assert not np.any(a.elem_friction_axis)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_settled_at_zero_activation_the_centroid_drifts_less_than_0_1_mm_over_2_s(dtype):
    """After the config's settle time under gravity on the plane, 2 s more at zero activation move
    the junction centroid less than 0.1 mm horizontally (measured: a few micrometres)."""
    worm = build_crawling_worm(dtype=dtype)
    state, control = worm.model.state(), worm.model.control()
    x0 = state.positions()
    np.testing.assert_array_equal(x0[0], settled_pose(worm.config, dtype, "cpu")[0].astype(x0.dtype))
    crawl_solver(worm).step(state, control, int(round(2.0 / worm.config.dt)))
    assert not state.nonfinite_worlds().any()
    drift = junction_centroid(worm, state.positions()) - junction_centroid(worm, x0)
    assert np.hypot(drift[..., 0], drift[..., 1]).max() < 1e-4, drift
    z = state.positions()[0][:, 2]
    assert z.min() > worm.config.structure_radius - 2e-3  # it rests on the plane, it does not sink


def test_states_and_resets_start_from_the_settled_pose():
    worm = build_crawling_worm(num_worlds=2)
    x_settled, Q_settled = settled_pose(worm.config, "float32", "cpu")
    assert not np.allclose(x_settled, worm.model.host.x_rest, atol=1e-4)  # it sagged
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(np.ones((2, worm.muscle_count)))
    crawl_solver(worm).step(state, control, 50)
    mask = wp.array(np.array([0, 1], dtype=np.int32), device="cpu")
    worm.model.reset_worlds(state, mask)
    x = state.positions()
    assert np.array_equal(x[1], x_settled.astype(np.float32)) and not np.array_equal(x[0], x[1])
    assert np.array_equal(state.directors()[1], Q_settled.astype(np.float32))
    assert not np.any(state.velocities()[1])
    with pytest.raises(ValueError, match="start pose"):
        worm.model.set_start_pose(x_settled[:-1], Q_settled)
    worm.model.set_start_pose(None, None)
    assert np.array_equal(worm.model.state().positions()[0], worm.model.host.x_rest.astype(np.float32))


def test_heading_and_frame():
    worm = build_crawling_worm()
    x = worm.model.state().positions()
    h = body_heading(worm, x)
    assert h.shape == (1, 3) and h[0] @ LYING_HEADING > 0.999 and h[0, 2] == 0.0
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 degrees about z
    assert body_heading(worm, x @ turn.T)[0] == pytest.approx(turn @ h[0], abs=1e-9)
    F = worm_frame(h[0])
    assert F @ F.T == pytest.approx(np.eye(3), abs=1e-12)
    assert F[2] == pytest.approx([0, 0, 1]) and np.cross(F[0], F[1]) == pytest.approx(F[2])


def test_a_crawl_config_writes_and_reads_back_as_toml(tmp_path):
    """warpworm's config writer (the co-design's) keeps the crawler's fields, and a reach config's
    file has none of them."""
    from warpworm.codesign.design import config_toml
    from warpworm.worm import LatticeWormConfig

    assert "[ground]" not in config_toml(LatticeWormConfig.from_toml())
    path = tmp_path / "crawl.toml"
    path.write_text(config_toml(crawl_config()))
    assert LatticeWormConfig.from_toml(path) == crawl_config()
