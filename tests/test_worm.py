"""The 42-muscle lattice worm: structure, rest, conservation, symmetry, response and batching."""

import numpy as np
import pytest

from warpworm.worm import LatticeWormConfig, build_lattice_worm

EPISODE = 0.3  # s of simulated time for response tests (the worm is near its final shape by then)


def _run(activations, *, dtype="float64", device="cpu", duration=EPISODE, ceilings=None, **overrides):
    activations = np.atleast_2d(np.asarray(activations, dtype=float))
    worm = build_lattice_worm(num_worlds=len(activations), dtype=dtype, device=device, **overrides)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(activations)
    if ceilings is not None:
        control.set_force_ceilings(ceilings)
    worm.solver().advance(state, control, duration)
    return worm, state


def test_structure_counts_and_indices():
    worm = build_lattice_worm()
    cfg = worm.config
    assert (cfg.levels, len(worm.junctions), worm.muscle_count, len(worm.helix_rods)) == (7, 42, 42, 12)
    assert worm.model.pair_count == 42 + 2 * 42 + 42 * cfg.muscle_elements  # junctions, attachments, tension
    assert cfg.level_nodes == [0, 7, 14, 20, 27, 34, 40]
    for m in worm.muscles:  # muscle 6 m + i spans junctions (m, i) and (m, i + 1)
        assert m.index == 6 * m.level + m.position_index
        assert (m.junction_a, m.junction_b) == (
            6 * m.level + m.position_index,
            6 * m.level + (m.position_index + 1) % 6,
        )
    x0 = worm.model.host.x_rest
    gaps = [np.linalg.norm(x0[j.right_node] - x0[j.left_node]) for j in worm.junctions]
    assert max(gaps) < 1e-15  # helix nodes lie exactly on the crossings
    np.testing.assert_allclose(worm.rest_terminus, [0, 0, cfg.height], atol=1e-15)
    d = worm.targets - worm.rest_terminus
    np.testing.assert_allclose(d[:4, 2], 4.5e-3)
    np.testing.assert_allclose(d[4:, 2], 1.5e-3)
    np.testing.assert_allclose(d[:4, :2], d[4:, :2])  # corner c + 4 lies below corner c


def test_worm_at_rest_stays_at_rest(device):
    worm, state = _run(np.zeros(42), device=device, duration=1.0)
    assert np.abs(state.positions()[0] - worm.model.host.x_rest).max() < 1e-9


def test_free_worm_conserves_linear_momentum():
    """No clamps, no damping: muscle tension and joints are internal forces."""
    rng = np.random.default_rng(3)
    worm, state = _run(
        rng.uniform(0, 1, 42),
        duration=0.1,
        clamp_base=False,
        structure_damping=0.0,
        muscle_damping=0.0,
        connection_damping=0.0,
    )
    mass = worm.model.host.node_mass
    v = state.velocities()[0]
    momentum = (mass[:, None] * v).sum(axis=0)
    scale = (mass * np.linalg.norm(v, axis=1)).sum()
    assert scale > 1e-6  # it is moving
    assert np.linalg.norm(momentum) <= 1e-9 * scale


def test_level_activation_moves_the_terminus_along_the_axis():
    worm, state = _run(np.r_[np.zeros(24), np.ones(6), np.zeros(12)])  # level 4
    d = worm.terminus(state)[0] - worm.rest_terminus
    assert d[2] > 1e-4
    assert np.abs(d[:2]).max() <= 1e-9 * abs(d[2])


def test_rotating_the_pattern_rotates_the_response():
    rng = np.random.default_rng(7)
    pattern = rng.uniform(0, 1, (7, 6))
    rotated = np.roll(pattern, 1, axis=1)  # muscle (m, i) -> (m, i + 1): the worm turned by 60 degrees
    worm, state = _run(np.stack([pattern.ravel(), rotated.ravel()]))
    d = worm.terminus(state) - worm.rest_terminus
    c, s = np.cos(np.pi / 3), np.sin(np.pi / 3)
    turned = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ d[0]
    np.testing.assert_allclose(d[1], turned, atol=1e-8 * np.linalg.norm(d[0]))


def test_full_activation_lengthens_and_one_side_bends():
    """Braided lattice: shrinking the rings lengthens the worm. Muscles on one side lift the terminus
    and push it away from that side. Measured (float64, 0.3 s, lambda_0): all 42 muscles +5.06 mm in z,
    max strain 8.1%; the 17 muscles of the +x half -2.24 mm in x, +2.12 mm in z."""
    worm = build_lattice_worm()
    mid_x = np.array(
        [
            0.5 * (worm.junctions[m.junction_a].rest_position[0] + worm.junctions[m.junction_b].rest_position[0])
            for m in worm.muscles
        ]
    )
    one_side = (mid_x > 1e-6).astype(float)
    worm, state = _run(np.stack([np.ones(42), one_side]))
    d = worm.terminus(state) - worm.rest_terminus
    assert 1e-3 < d[0, 2] < 2e-2  # a few mm of extension
    assert np.abs(d[0, :2]).max() < 1e-9  # and straight
    assert d[1, 2] > 1e-4 and d[1, 0] < -1e-4 and abs(d[1, 0]) < 1e-2
    assert np.abs(state.muscle_strains()).max() < 0.1  # strains stay below 10%


def test_level_zero_muscles_do_nothing():
    worm, state = _run(np.r_[np.ones(6), np.zeros(36)])
    assert (
        np.abs(
            state.positions()[0, : worm.model.rods[12].node_start]
            - worm.model.host.x_rest[: worm.model.rods[12].node_start]
        ).max()
        < 1e-12
    )


def test_batched_worms_equal_single_runs_and_blow_up_stays_local(device, dtype):
    rng = np.random.default_rng(11)
    acts = rng.uniform(0, 1, (3, 42))
    ceilings = np.full((3, 42), 2000.0)
    ceilings[1] = 1e30 if dtype == "float32" else 1e200  # world 1 is driven to blow up
    worm, state = _run(
        acts,
        dtype=dtype,
        device=device,
        duration=0.05,
        ceilings=ceilings,
    )
    assert state.nonfinite_worlds().tolist() == [False, True, False]
    x = state.positions()
    for w in (0, 2):
        _, single = _run(acts[w], dtype=dtype, device=device, duration=0.05)
        np.testing.assert_array_equal(x[w], single.positions()[0])


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.full((1, 42), 1.5), "activations must lie in"),
        (np.full((1, 42), -0.1), "activations must lie in"),
        (np.ones((1, 41)), "expected shape"),
        (np.full((1, 42), np.nan), "finite"),
    ],
)
def test_bad_activations_raise(bad, match):
    control = build_lattice_worm().model.control()
    with pytest.raises(ValueError, match=match):
        control.set_activations(bad)


def test_negative_ceiling_raises():
    control = build_lattice_worm().model.control()
    with pytest.raises(ValueError, match="force_ceilings"):
        control.set_force_ceilings(np.full((1, 42), -1.0))


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("muscle_pairs", [[0, 42]], "muscle_pairs"),
        ("muscle_pairs", [[3, 3]], "muscle_pairs"),
        ("height", -0.1, "height"),
        ("structure_youngs_modulus", 0.0, "structure_youngs_modulus"),
        ("muscle_poisson_ratio", 0.7, "muscle_poisson_ratio"),
        ("turns", 0.3, "turns"),
        ("structure_elements", 4, "structure_elements"),
        ("connection_stiffness", float("nan"), "connection_stiffness"),
        ("force_ceiling", -5.0, "force_ceiling"),
        ("dt", 0.0, "dt"),
        ("no_such_field", 1.0, "unknown"),
    ],
)
def test_bad_config_raises_naming_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        build_lattice_worm(**{field: value})


def test_config_records_units_and_sources():
    cfg = LatticeWormConfig.from_toml()
    assert cfg.sources["height"][:2] == ("m", "paper")
    assert cfg.sources["turns"][1] == "ours"
    assert cfg.sources["dt"][1] == "measured"
    assert cfg.replace(height=0.12).height == 0.12 and cfg.height == 0.1


def test_custom_layout_and_smaller_worm():
    worm = build_lattice_worm(
        helices_per_hand=4, turns=0.5, structure_elements=16, muscle_pairs=[[4, 5], [8, 10], [12, 13]]
    )
    assert worm.config.levels == 5 and len(worm.junctions) == 20 and worm.muscle_count == 3
    assert worm.muscles[1].level == 2
    worm2, state = _run(np.ones(3), helices_per_hand=4, structure_elements=16, muscle_pairs=[[4, 5], [8, 10], [12, 13]])
    assert not state.nonfinite_worlds().any()


def test_every_muscle_lifts_and_pushes_away_from_its_side():
    """One muscle at a time (42 worlds): levels 1-6 lift the terminus (measured >= 48 um) and push it
    away from the muscle's side (measured >= 98 um); level-0 muscles do nothing."""
    worm, state = _run(np.eye(42), duration=0.35)
    d = worm.terminus(state) - worm.rest_terminus
    mid = np.array(
        [
            0.5 * (worm.junctions[m.junction_a].rest_position + worm.junctions[m.junction_b].rest_position)
            for m in worm.muscles
        ]
    )
    side = mid[:, :2] / np.linalg.norm(mid[:, :2], axis=1, keepdims=True)
    assert np.abs(d[:6]).max() < 1e-12
    assert d[6:, 2].min() > 2e-5
    assert np.sum(d[6:, :2] * side[6:], axis=1).max() < -5e-5


def test_captured_graph_equals_plain_launches_for_the_worm(device):
    rng = np.random.default_rng(2)
    acts = rng.uniform(0, 1, (2, 42))
    runs = []
    for use_graph in (True, False):
        worm = build_lattice_worm(num_worlds=2, dtype="float32", device=device)
        state, control = worm.model.state(), worm.model.control()
        control.set_activations(acts)
        solver = worm.solver(use_graph=use_graph)
        for _ in range(3):  # record, then replay
            solver.step(state, control, 100)
        runs.append((state.positions().copy(), state.muscle_strains().copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_float32_and_float64_termini_agree_after_an_episode(device):
    """64 random activations, one episode (T): float32 within 0.1 mm of float64 (measured on CPU and
    CUDA: 2.6e-7 m)."""
    acts = np.random.default_rng(4).uniform(0, 1, (64, 42))
    ends = []
    for dtype in ("float32", "float64"):
        worm, state = _run(acts, dtype=dtype, device=device, duration=LatticeWormConfig.from_toml().episode_duration)
        ends.append(worm.terminus(state))
    assert np.linalg.norm(ends[0] - ends[1], axis=1).max() < 1e-4


def test_fused_and_unfused_load_passes_agree_bitwise(device):
    acts = np.random.default_rng(6).uniform(0, 1, (3, 42))
    out = []
    for path in ("passes", "passes_unfused"):
        worm = build_lattice_worm(num_worlds=3, dtype="float32", device=device)
        state, control = worm.model.state(), worm.model.control()
        control.set_activations(acts)
        worm.solver(path=path).step(state, control, 200)
        out.append((state.positions(), state.muscle_strains()))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_per_rod_and_per_element_substeps_agree_bitwise(device, dtype):
    """The per-rod substep kernel (the CPU default) gives the per-element passes' result to the
    last bit, joints, muscles and rotational springs included."""
    acts = np.random.default_rng(7).uniform(0, 1, (3, 42))
    out = []
    for path in ("per_rod", "passes"):
        worm = build_lattice_worm(num_worlds=3, dtype=dtype, device=device)
        state, control = worm.model.state(), worm.model.control()
        control.set_activations(acts)
        worm.solver(path=path).step(state, control, 200)
        out.append(
            (
                state.positions(),
                state.velocities(),
                state.directors(),
                state.angular_velocities(),
                state.muscle_strains(),
            )
        )
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)
