"""The one-launch episode kernel (``RodSolver(path="episode")``, the CUDA default) against the
per-element passes (``path="passes"``, the reference), on every device present.

On the CPU the same kernel runs one lane per block, walking the elements in order, and gives the
passes' result to the last bit (asserted); with Warp's cooperative CPU blocks
(``wp.config.enable_cpu_blocks``) it runs as many lanes that interleave at the barriers, as GPU
threads do, and still gives the passes' result to the last bit (asserted, at two block sizes).
On CUDA the order of operations per node and element is the same, but the compiler may contract
multiply-adds differently in the two kernels, so the
bounds of the worm test apply: after one episode (T = 0.35 s, 1,750 substeps) over 64 random
worlds, positions within 1e-12 m (float64) / 1e-6 m (float32). The bounds on the other state
follow from the position bound (see ``_bounds``).
"""

from pathlib import Path

import numpy as np
import pytest
import warp as wp

from warpworm.builder import RodAssemblyBuilder
from warpworm.reference import CROSS_CHECK_CASES, warpworm_cross_check
from warpworm.solver import RodSolver, choose_path, episode_block_dim, episode_shared_bytes
from warpworm.task.vector_env import WormReachVectorEnv
from warpworm.worm import LatticeWormConfig, build_lattice_worm

POSITION_TOL_M = {"float64": 1e-12, "float32": 1e-6}


def _bounds(dtype: str, dt_estimate: float) -> dict:
    """Bounds per state field implied by the position bound dx: directors dx / r_min (the thinnest
    radius, 5 mm, turns a position error into a frame error), velocities dx * omega_max with the
    fastest resolved mode omega_max = 2 / dt_estimate, angular velocities that over r_min, and the
    muscle strain record 2 dx over a (conservatively short) 20 mm muscle."""
    dx, r_min = POSITION_TOL_M[dtype], 5e-3
    omega_max = 2.0 / dt_estimate
    return dict(x=dx, Q=dx / r_min, v=dx * omega_max, omega=dx * omega_max / r_min, strain=2.0 * dx / 20e-3)


def _state_arrays(state) -> dict:
    return dict(
        x=state.positions(),
        v=state.velocities(),
        Q=state.directors(),
        omega=state.angular_velocities(),
        strain=state.muscle_strains(),
        nonfinite=state.nonfinite_worlds(),
    )


def _worm_episode(
    path: str, dtype: str, device: str, worlds: int = 64, seed: int = 11, loads: bool = True, **solver_options
):
    """One episode of ``worlds`` worms with random activations, per-world ceilings in [lambda0,
    2 lambda0] and (``loads``) random node forces and element couples; returns (terminus, state
    arrays, solver)."""
    rng = np.random.default_rng(seed)
    cfg = LatticeWormConfig.from_toml()
    worm = build_lattice_worm(num_worlds=worlds, dtype=dtype, device=device)
    m = worm.model
    state, control = m.state(), m.control()
    control.set_activations(rng.uniform(0.0, 1.0, (worlds, m.muscle_count)))
    control.set_force_ceilings(cfg.force_ceiling * rng.uniform(1.0, 2.0, (worlds, m.muscle_count)))
    if loads:  # on top of the builder's constant loads (gravity, where configured)
        base = control.node_forces.numpy().astype(np.float64)
        control.set_node_forces(base + rng.normal(0.0, 1e-4, base.shape))  # ~0.1 mN per node
        control.set_element_couples(rng.normal(0.0, 1e-7, (worlds, m.element_count, 3)))  # ~0.1 uN m
    solver = worm.solver(path=path, **solver_options)
    solver.advance(state, control, cfg.episode_duration)
    return worm.terminus(state), _state_arrays(state), solver


def _assert_close(a: dict, b: dict, bounds: dict, exact: bool) -> None:
    for name in a:
        if exact or name == "nonfinite":
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        else:
            err = np.abs(a[name].astype(np.float64) - b[name].astype(np.float64)).max()
            assert err <= bounds[name], f"{name}: max difference {err:.3e} > {bounds[name]:.3e}"


def test_a_blocks_per_sm_launch_bound_changes_no_physics(device):
    """``blocks_per_sm=2`` only re-budgets the CUDA compiler's registers: after one episode over 8
    random worlds (float32) the state equals the default kernel's, bitwise on the CPU (the same
    code) and within the float32 bound on CUDA (another register allocation)."""
    tip_1, st_1, _ = _worm_episode("episode", "float32", device, worlds=8)
    tip_2, st_2, solver = _worm_episode("episode", "float32", device, worlds=8, blocks_per_sm=2)
    assert solver.blocks_per_sm == 2 and solver.path == "episode"
    exact = not device.startswith("cuda")
    _assert_close(st_2, st_1, _bounds("float32", solver.dt_estimate), exact)
    np.testing.assert_array_less(np.linalg.norm(tip_2 - tip_1, axis=1), POSITION_TOL_M["float32"] + 1e-300)


def test_episode_path_matches_the_passes_after_one_episode(device, dtype):
    """64 random worlds, one episode: terminus and full state of the episode kernel vs the passes."""
    tip_e, st_e, solver = _worm_episode("episode", dtype, device)
    tip_p, st_p, _ = _worm_episode("passes", dtype, device)
    assert solver.path == "episode"
    assert not st_e["nonfinite"].any()
    moved = np.abs(tip_p - build_lattice_worm(dtype=dtype, device=device).rest_terminus).max()
    assert moved > 1e-3  # the worms really move (mm)
    np.testing.assert_array_less(np.linalg.norm(tip_e - tip_p, axis=1), POSITION_TOL_M[dtype] + 1e-300)
    _assert_close(st_e, st_p, _bounds(dtype, solver.dt_estimate), exact=wp.get_device(device).is_cpu)


@pytest.mark.parametrize("name", CROSS_CHECK_CASES)
def test_episode_path_matches_the_passes_on_the_cross_check_cases(name, device, dtype):
    """Clamped rods with tip forces and couples, crossing helices with a junction, a muscle and a
    rotational spring: the episode kernel gives the passes' positions (bitwise on the CPU)."""
    x_e, x_rest = warpworm_cross_check(name, dtype=dtype, device=device, path="episode")
    x_p, _ = warpworm_cross_check(name, dtype=dtype, device=device, path="passes")
    assert np.abs(x_p - x_rest).max() > 1e-4
    if wp.get_device(device).is_cpu:
        np.testing.assert_array_equal(x_e, x_p)
    else:
        assert np.abs(x_e - x_p).max() <= POSITION_TOL_M[dtype]


def _stepped(acts: np.ndarray, device: str, calls: int, substeps: int, **solver_kwargs) -> dict:
    """Float32 worms under ``acts`` (written straight into the control, unchecked) after ``calls``
    episode-path calls of ``substeps`` substeps."""
    worm = build_lattice_worm(num_worlds=len(acts), dtype="float32", device=device)
    state, control = worm.model.state(), worm.model.control()
    wp.copy(control.activation, wp.array(acts.astype(np.float32), dtype=wp.float32, device=device))
    solver = worm.solver(path="episode", **solver_kwargs)
    for _ in range(calls):
        solver.step(state, control, substeps)
    return _state_arrays(state)


def test_one_world_going_nonfinite_leaves_the_others_bitwise_unchanged(device):
    """A NaN activation in world 2 flags world 2 only; worlds 0, 1, 3 equal a run without it."""
    acts = np.random.default_rng(3).uniform(0.0, 1.0, (4, 42))
    poisoned_acts = acts.copy()
    poisoned_acts[2, 5] = np.nan  # the activation setter would refuse it
    clean, poisoned = (_stepped(a, device, 1, 300) for a in (acts, poisoned_acts))
    np.testing.assert_array_equal(poisoned["nonfinite"], [False, False, True, False])
    assert not clean["nonfinite"].any()
    for name in ("x", "v", "Q", "omega", "strain"):
        np.testing.assert_array_equal(poisoned[name][[0, 1, 3]], clean[name][[0, 1, 3]], err_msg=name)


def test_episode_graph_replay_equals_direct_launches(device):
    acts = np.random.default_rng(5).uniform(0, 1, (2, 42))
    out = [_stepped(acts, device, 3, 100, use_graph=use_graph) for use_graph in (True, False)]  # record, replay
    for name in out[0]:
        np.testing.assert_array_equal(out[0][name], out[1][name], err_msg=name)


def test_the_task_runs_the_same_on_both_paths(device):
    """The env's masked resets, packed readback, adaptation and recorded steps, on both paths:
    three episodes of 4 worms (random targets), the last one through ``step_recorded``."""
    results = []
    for path in ("episode", "passes"):
        env = WormReachVectorEnv(4, targets="random", device=device, solver_path=path, seed=2)
        assert env.solver.path == path
        obs, _ = env.reset(seed=2)
        rng = np.random.default_rng(9)
        frames = []
        trace = [obs]
        for episode in range(3):
            act = rng.uniform(0.0, 1.0, (4, 42))
            if episode < 2:
                obs, rew, term, trunc, info = env.step(act)
            else:
                obs, rew, term, trunc, info = env.step_recorded(
                    act, 350, lambda e, t: frames.append(e.state.positions()[:, -1].copy())
                )
            trace += [obs, rew, info["final_info"]["distance"]]
        results.append((trace, frames))
    exact = wp.get_device(device).is_cpu
    (trace_e, frames_e), (trace_p, frames_p) = results
    assert len(frames_e) == len(frames_p) == 5
    for a, b in zip(trace_e + frames_e, trace_p + frames_p):
        if exact:
            np.testing.assert_array_equal(a, b)
        else:  # observations hold positions [m] and velocities, rewards are O(1): float32 rounding
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4)


def test_the_default_path_and_its_reason(device):
    worm = build_lattice_worm(num_worlds=2, device=device)
    solver = worm.solver()
    if wp.get_device(device).is_cpu:
        assert solver.path == "per_rod" and "CPU" in solver.path_reason
    else:  # the worm fits an H100's (and a V100's) shared memory in float32
        assert solver.path == "episode" and "fit shared memory" in solver.path_reason
    assert worm.solver(path="passes").path == "passes" and worm.solver(path="passes").path_reason == "requested"
    # a thread per node (618); in float32 more: the elements' 18 warps, 3 for the 84 muscle pairs
    # and 2 for the 126 joints
    assert worm.solver(path="episode").block_dim == episode_block_dim(worm.model) == 736
    worm64 = build_lattice_worm(num_worlds=1, dtype="float64", device=device)
    assert episode_block_dim(worm64.model) == 640
    for old in (dict(per_rod=True), dict(fused_loads=False)):  # one switch: path
        with pytest.raises(TypeError):
            worm.solver(**old)
    with pytest.raises(ValueError, match="path must be one of"):
        worm.solver(path="tiles")
    with pytest.raises(ValueError, match="block_dim"):
        worm.solver(path="episode", block_dim=2048)


def test_a_model_too_large_for_shared_memory_is_refused_with_the_reason():
    """3,000 elements in float64 need ~650 KB per block: more than any GPU (and the CPU tile
    runtime's 256 KiB) offers, so an explicit ``path="episode"`` is refused and says why."""
    b = RodAssemblyBuilder()
    z = np.linspace(0.0, 3.0, 3001)
    b.add_rod(
        np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1), radius=0.01, density=1000.0, youngs_modulus=1e5
    )
    model = b.finalize(dtype="float64", device="cpu")
    assert episode_shared_bytes(model) > 256 * 1024
    with pytest.raises(ValueError, match="shared memory"):
        RodSolver(model, dt=1e-5, path="episode", check_stability=False)
    path, reason = choose_path(model)
    assert path == "per_rod"


# Warp's cooperative CPU blocks came after 1.17 (the oldest Warp supported): the test exists where they do.
if hasattr(wp.config, "enable_cpu_blocks"):

    @pytest.mark.parametrize("block_dim", [128, 576, 640, 736])
    def test_the_episode_kernel_with_cooperating_cpu_lanes_equals_the_passes(dtype, block_dim):
        """Warp's cooperative CPU blocks (``wp.config.enable_cpu_blocks``) run a block as ``block_dim``
        lanes that switch only at barriers, as GPU threads would interleave: the episode kernel must
        still give the passes' result to the last bit, with one node per lane and the node pairs on
        warps of their own in float32 (736, the float32 default: muscle pairs on 3 warps, joints on
        2 in two trips), one node per lane (640, the float64 default; in float32 the muscle pairs on
        its 2 spare warps in two trips), with one element per lane and a second trip for the last 42
        nodes (576), and with several of each per lane (128 lanes for 618 nodes and 564 elements),
        joints, muscles, per-world ceilings and external loads included."""
        previous = wp.config.enable_cpu_blocks
        wp.config.enable_cpu_blocks = True
        try:
            out = {}
            for path in ("episode", "passes"):
                rng = np.random.default_rng(21)
                worm = build_lattice_worm(num_worlds=3, dtype=dtype, device="cpu")
                m = worm.model
                state, control = m.state(), m.control()
                control.set_activations(rng.uniform(0.0, 1.0, (3, m.muscle_count)))
                control.set_force_ceilings(2000.0 * rng.uniform(1.0, 2.0, (3, m.muscle_count)))
                control.set_element_couples(rng.normal(0.0, 1e-7, (3, m.element_count, 3)))
                solver = worm.solver(path=path, block_dim=block_dim, use_graph=False)
                for _ in range(2):
                    solver.step(state, control, 100)
                out[path] = _state_arrays(state)
        finally:
            wp.config.enable_cpu_blocks = previous
        for name in out["passes"]:
            np.testing.assert_array_equal(out["episode"][name], out["passes"][name], err_msg=name)


def test_the_episode_kernels_resources_are_read_from_the_driver(device):
    """Registers, spills and shared memory of the loaded kernel (CUDA driver); on the CPU a clear
    error. On CUDA the block's shared memory covers the tiles and one block fits a multiprocessor."""
    from warpworm.kernel_resources import episode_kernel_resources

    worm = build_lattice_worm(num_worlds=1, dtype="float32", device=device)
    solver = worm.solver(path="episode")
    solver.step(worm.model.state(), worm.model.control(), 1)
    if wp.get_device(device).is_cpu:
        with pytest.raises(ValueError, match="CUDA device"):
            episode_kernel_resources(solver)
        return
    r = episode_kernel_resources(solver)
    assert 0 < r["registers_per_thread"] <= 255 and r["blocks_per_sm"] >= 1 and r["block_dim"] == 736
    assert r["shared_bytes_per_block"] >= episode_shared_bytes(worm.model) - 4096


def test_the_pair_schedule_puts_every_pair_on_one_lane_and_the_muscles_on_spare_warps():
    """The episode kernel's node-pair lanes (``warpworm.episode_layout.pair_schedule``): every pair
    once; in the solver's 736 lanes the worm's 84 muscle pairs on the three warps past its 564
    elements (lanes 576-671, one trip) and its 126 joints on the two after (lanes 672-735, two
    trips); in 640 lanes the muscle pairs on the two spare warps (two trips) and the joints on lanes
    0-125; without spare warps (576 lanes, or not asked for, as in float64) or muscles, pair p on
    lane p % block_dim of trip p // block_dim. A lane empty in trip 0 is empty in every trip."""
    from warpworm.episode_layout import pair_schedule, spare_pair_lanes

    worm = build_lattice_worm(num_worlds=1, dtype="float32", device="cpu")
    m = worm.model
    muscle = m.host.pair_muscle[: m.pair_count]
    s = pair_schedule(muscle, m.element_count, 640)
    assert s.shape == (2, 640) and s.dtype == np.int32
    assert sorted(s[s >= 0].tolist()) == list(range(m.pair_count))
    lanes = np.nonzero(s >= 0)[1]
    on_spare = lanes >= 576
    assert (muscle[s[s >= 0]] >= 0).tolist() == on_spare.tolist()
    assert int((muscle >= 0).sum()) == 84 and s[0, 576:640].min() >= 0 and (s[1, 576:640] >= 0).sum() == 20
    assert spare_pair_lanes(muscle) == 160 and spare_pair_lanes(np.full(5, -1)) == 0
    full = pair_schedule(muscle, m.element_count, 736)
    assert full.shape == (2, 736) and sorted(full[full >= 0].tolist()) == list(range(m.pair_count))
    assert (full[:, :576] == -1).all() and (full[1, :672] == -1).all()  # no pair on an element lane
    assert (muscle[full[0, 576:660]] >= 0).all() and (full[0, 660:672] == -1).all()
    assert (muscle[full[:, 672:][full[:, 672:] >= 0]] < 0).all() and (full[1, 672:] >= 0).sum() == 126 - 64
    for sched in (s, full):  # the kernel skips the pair loop on a lane without a pair in trip 0
        assert (sched[:, sched[0] < 0] == -1).all()
    plain = pair_schedule(muscle, m.element_count, 576)
    assert plain.shape == (1, 576) and plain[0, :210].tolist() == list(range(210)) and (plain[0, 210:] == -1).all()
    unspared = pair_schedule(muscle, m.element_count, 640, spare_warps=False)
    assert unspared.shape == (1, 640) and unspared[0, :210].tolist() == list(range(210))
    joints_only = pair_schedule(np.full(300, -1), 564, 128)
    assert joints_only.shape == (3, 128) and joints_only[2, 300 - 256 - 1] == 299 and joints_only[2, 44:].max() == -1
    with pytest.raises(ValueError, match="pair_muscle"):
        pair_schedule(np.zeros((2, 2)), 564, 640)


def test_the_static_shared_reservation_covers_the_block_size():
    """The episode kernel's static shared memory grows by 4 B per thread (1,024 + 4 per thread on
    sm_90, read from the cubins): the reservation is 4,096 B up to 768 threads and follows the
    threads past them, so a model whose block grows with its pairs is not under-counted."""
    from warpworm.kernels.block_episode import STATIC_SHARED_BYTES, block_episode_shared_bytes, static_shared_bytes

    assert static_shared_bytes() == static_shared_bytes(736) == static_shared_bytes(768) == STATIC_SHARED_BYTES
    assert static_shared_bytes(800) == 4352 and static_shared_bytes(1024) == 1024 + 4 * 1024
    sizes = (4, 618, 564, 510, 210, 0, 42)
    assert block_episode_shared_bytes(*sizes, block_dim=1024) - block_episode_shared_bytes(*sizes) == 1024


def test_the_phase_clocks_build_changes_no_result_and_counts_per_warp_and_part():
    """``RodSolver(phase_clocks=True)`` compiles the episode kernel with its cycle counters: the
    state after a call equals the kernel without them to the last bit, and ``phase_cycles`` holds
    one row per world and warp with a slot per part of a substep (zeros on the CPU, where the
    counter reads 0); without them it is a one-entry placeholder. The profiling script's table
    averages a call's counts over worlds and substeps and keeps only the parts that ran."""
    import importlib.util

    from warpworm.kernels.phase_clocks import PHASE_CLOCK_SLOTS

    out = {}
    for clocks in (False, True):
        worm = build_lattice_worm(num_worlds=2, dtype="float32", device="cpu")
        m = worm.model
        state, control = m.state(), m.control()
        control.set_activations(np.random.default_rng(3).uniform(0.0, 1.0, (2, m.muscle_count)))
        solver = worm.solver(path="episode", phase_clocks=clocks, use_graph=False)
        solver.step(state, control, 20)
        out[clocks] = _state_arrays(state)
        shape = (2, 23, len(PHASE_CLOCK_SLOTS)) if clocks else (1, 1, 1)  # 736 threads: 23 warps
        assert solver.phase_cycles.shape == shape and not solver.phase_cycles.numpy().any()
    for name in out[False]:
        np.testing.assert_array_equal(out[True][name], out[False][name], err_msg=name)

    script = Path(__file__).resolve().parent.parent / "scripts" / "profile_episode.py"
    spec = importlib.util.spec_from_file_location("profile_episode", script)
    profile = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(profile)
    cycles = np.zeros((2, 3, len(PHASE_CLOCK_SLOTS)), dtype=np.int64)
    cycles[:, :, 0] = [[100, 200, 300], [300, 400, 500]]  # elements: 2 worlds x 3 warps, 10 substeps
    cycles[:, :, 5] = 50  # kick
    table = profile.phase_table(cycles, substeps=10)
    assert table["slots"] == ["elements", "kick"]
    assert table["per_warp"] == [[20.0, 5.0], [30.0, 5.0], [40.0, 5.0]]
    assert table["mean"] == [30.0, 5.0] and table["slowest"] == [40.0, 5.0] and table["total"] == [25.0, 35.0, 45.0]
