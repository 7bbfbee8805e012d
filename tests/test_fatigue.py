"""Muscle fatigue (off by default): the capacity follows the closed form of its law in every path on
every device, recovers at rest between episodes, scales the tension, leaves everything bitwise as
it was when off or unused, and reaches the env's observation and records only when switched on."""

import numpy as np
import pytest

import warpworm as ww
from warpworm import MuscleFatigue
from warpworm.solver import PATHS
from warpworm.task import WormReachVectorEnv
from warpworm.worm import LatticeWormConfig, build_lattice_worm

#: fast enough that 150 substeps (0.03 s) move the capacity by tens of percent
FAST = MuscleFatigue(fatigue_time=0.05, recovery_time=0.1, rest_interval=0.02)
TOLERANCE = {"float64": 1e-6, "float32": 1e-4}


def _run(device, dtype, path, activations, fatigue, substeps=(100, 50), worlds=3):
    worm = build_lattice_worm(None, num_worlds=worlds, device=device, dtype=dtype)
    solver = worm.solver(path=path, fatigue=fatigue)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(activations)
    for k in substeps:
        solver.step(state, control, k)
    return worm, solver, state


@pytest.mark.parametrize("path", PATHS)
def test_capacity_follows_the_closed_form_under_constant_activation(device, dtype, path):
    if path == "per_rod" and device != "cpu":
        path = "passes"
    activations = np.random.default_rng(0).uniform(0.0, 1.0, (3, 42))
    activations[0, :3] = (0.0, 1.0, 0.5)
    _, solver, state = _run(device, dtype, path, activations, FAST)
    exact = FAST.capacity_after(1.0, activations, 150 * solver.dt)
    got = state.muscle_capacities()
    assert np.abs(got - exact).max() < TOLERANCE[dtype]
    assert got[0, 0] == 1.0  # an unused muscle keeps its full capacity exactly
    assert got.min() < 0.7  # the test is not vacuous


def test_every_path_gives_the_same_bits_on_the_cpu(dtype):
    activations = np.random.default_rng(1).uniform(0.0, 1.0, (3, 42))
    runs = {p: _run("cpu", dtype, p, activations, FAST)[2] for p in PATHS}
    for p in ("passes", "passes_unfused", "episode"):
        np.testing.assert_array_equal(runs[p].positions(), runs["per_rod"].positions())
        np.testing.assert_array_equal(runs[p].muscle_capacities(), runs["per_rod"].muscle_capacities())


def test_fatigue_weakens_the_pull_and_unused_muscles_change_nothing(device):
    activations = np.zeros((2, 42))
    activations[:, 10:14] = 0.8
    x_off = _run(device, "float64", None, activations, None, (200,), 2)[2].positions()
    x_on = _run(device, "float64", None, activations, FAST, (200,), 2)[2].positions()
    moved_off = np.abs(x_off - x_off[:, :1]).max()
    assert np.abs(x_on - x_off).max() > 1e-9 * max(moved_off, 1.0)
    # with every activation zero the capacity stays exactly 1 and the motion is the same to the bit
    zero = np.zeros((2, 42))
    st_off = _run(device, "float64", None, zero, None, (200,), 2)[2]
    st_on = _run(device, "float64", None, zero, FAST, (200,), 2)[2]
    np.testing.assert_array_equal(st_on.positions(), st_off.positions())
    np.testing.assert_array_equal(st_on.muscle_capacities(), np.ones((2, 42)))


def test_off_the_capacity_is_neither_read_nor_changed():
    activations = np.full((2, 42), 0.6)
    worm = build_lattice_worm(None, num_worlds=2, device="cpu", dtype="float64")
    ref = worm.solver()
    st_ref, c = worm.model.state(), worm.model.control()
    c.set_activations(activations)
    ref.step(st_ref, c, 100)
    solver = worm.solver()
    st = worm.model.state()
    ww.model.upload(st.muscle_capacity, np.full((2, 42), 0.25))  # ignored without fatigue
    solver.step(st, c, 100)
    np.testing.assert_array_equal(st.positions(), st_ref.positions())
    np.testing.assert_array_equal(st.muscle_capacities(), np.full((2, 42), 0.25))
    assert solver.fatigue is None


def test_the_host_law_recovers_at_rest_and_stays_in_range():
    fat = MuscleFatigue(fatigue_time=10.0, recovery_time=3.333, rest_interval=1.0)
    assert fat.after_rest(0.5) == pytest.approx(1.0 - 0.5 * np.exp(-1.0 / 3.333), rel=1e-15)
    assert fat.capacity_after(1.0, 1.0, 7.0) == pytest.approx(np.exp(-0.7), rel=1e-15)
    assert fat.capacity_after(0.3, 0.0, 1e6) == pytest.approx(1.0, abs=1e-15)
    f = fat.capacity_after(
        np.linspace(0.05, 1.0, 20), np.linspace(0.0, 1.0, 20)[:, None], np.linspace(0, 100, 7)[:, None, None]
    )
    assert np.all((f > 0.0) & (f <= 1.0))
    # the ODE itself: a centred difference of the closed form
    f0, a, t, h = 0.7, 0.4, 2.0, 1e-5
    slope = (fat.capacity_after(f0, a, t + h) - fat.capacity_after(f0, a, t - h)) / (2 * h)
    ft = fat.capacity_after(f0, a, t)
    assert slope == pytest.approx(-a * ft / 10.0 + (1 - a) * (1 - ft) / 3.333, rel=1e-8)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(fatigue_time=0.0),
        dict(fatigue_time=float("inf")),
        dict(recovery_time=-1.0),
        dict(rest_interval=-0.5),
        dict(rest_interval=float("nan")),
    ],
)
def test_bad_parameters_are_refused(kwargs):
    with pytest.raises(ValueError, match="fatigue: "):
        MuscleFatigue(**kwargs)


def test_bad_fatigue_argument_and_config_values_are_refused():
    worm = build_lattice_worm(None, num_worlds=1, device="cpu")
    with pytest.raises(TypeError, match="MuscleFatigue"):
        worm.solver(fatigue=True)
    with pytest.raises(ValueError, match="fatigue_time"):
        LatticeWormConfig.from_toml().replace(fatigue_time=0.0)
    with pytest.raises(ValueError, match="rest_interval"):
        LatticeWormConfig.from_toml().replace(rest_interval=-1.0)


def test_the_env_carries_fatigue_across_episodes_and_rests_between_them():
    cfg = LatticeWormConfig.from_toml().replace(fatigue_time=0.5, recovery_time=1.0, rest_interval=0.1)
    env = WormReachVectorEnv(2, targets=[1, 2], config=cfg, fatigue=True, episode_duration=0.02)
    plain = WormReachVectorEnv(2, targets=[1, 2], config=cfg, episode_duration=0.02)
    M = env.muscle_count
    assert env.single_observation_space.shape[0] == plain.single_observation_space.shape[0] + M
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[:, -M:], 1.0)
    action = np.zeros((2, M))
    action[0, :5] = 1.0
    fat = env.fatigue
    expected = np.ones((2, M))
    for episode in range(3):
        lam = env.ceilings.copy()
        obs, _, done, _, info = env.step(action)
        assert done.all()
        end = fat.capacity_after(expected, action, env.substeps_per_action * env.solver.dt)
        np.testing.assert_allclose(info["final_info"]["capacity"], end, atol=1e-5)
        # the force produced: A f lambda with f at the action's start
        np.testing.assert_allclose(info["final_info"]["force"], action * expected * lam, rtol=1e-5)
        expected = fat.after_rest(end)
        np.testing.assert_allclose(obs[:, -M:], expected, atol=1e-5)  # the next episode starts rested by 0.1 s
    assert expected[0, :5].max() < 0.97 and expected[1].min() == 1.0
    saved = env.get_state()
    np.testing.assert_allclose(saved["capacity"], expected, atol=1e-5)
    env.reset(seed=1)  # a new experiment: rested
    np.testing.assert_array_equal(env.state.muscle_capacities(), 1.0)
    env.set_state(saved)
    np.testing.assert_allclose(env.state.muscle_capacities(), expected, atol=1e-5)
    with pytest.raises(ValueError, match="capacity"):
        env.set_state({**saved, "capacity": np.zeros((2, M))})


def test_off_the_env_is_bitwise_what_it_was():
    """fatigue=False: the observation layout, rewards and records equal an env built without the
    argument, and the records hold no capacity."""
    a = WormReachVectorEnv(2, targets=[3, 5], episode_duration=0.02)
    b = WormReachVectorEnv(2, targets=[3, 5], episode_duration=0.02, fatigue=False)
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    np.testing.assert_array_equal(oa, ob)
    act = np.random.default_rng(2).uniform(0, 1, (2, a.muscle_count))
    ra, rb = a.step(act), b.step(act)
    for x, y in zip(ra[:3], rb[:3]):
        np.testing.assert_array_equal(x, y)
    assert "capacity" not in ra[4]["final_info"] and "capacity" not in rb[4]["final_info"]


def test_recordings_show_the_capacity_only_with_fatigue_on(tmp_path):
    from pxr import Usd, UsdGeom

    from warpworm.cli import main
    from warpworm.recording.record import rollout_for
    from warpworm.recording.rerun_export import read_rrd_entities, write_rrd
    from warpworm.recording.usd_export import validate_usd, write_usd

    kw = dict(corner=6, worms=1, episodes=2, frame_stride=25, episode_duration=0.05)
    on = rollout_for(activation="side", fatigue=True, **kw)
    off = rollout_for(activation="side", **kw)
    assert on.capacity.shape == (on.frame_count, 1, 42) and off.capacity.size == 0
    side = on.activation[1, 0] > 0
    assert np.all(np.diff(on.capacity[:11, 0, side], axis=0) < 0)  # used muscles tire within the episode
    assert np.all(on.capacity[:, 0, ~side] == 1.0)
    assert on.capacity[11, 0, side].min() > on.capacity[10, 0, side].max()  # and rest before the next one
    ents = read_rrd_entities(write_rrd(on, tmp_path / "on.rrd"))
    assert "/plots/worm0/capacity" in ents
    assert "/plots/worm0/capacity" not in read_rrd_entities(write_rrd(off, tmp_path / "off.rrd"))
    path = write_usd(on, tmp_path / "on.usdc")
    assert validate_usd(path) == []
    stage = Usd.Stage.Open(str(path))
    muscles = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/worm_0/muscles"))
    cap = UsdGeom.PrimvarsAPI(muscles).GetPrimvar("capacity")
    assert cap.GetInterpolation() == UsdGeom.Tokens.uniform
    np.testing.assert_allclose(np.array(cap.Get(7)), on.capacity[7, 0], rtol=1e-6)
    stage_off = Usd.Stage.Open(str(write_usd(off, tmp_path / "off.usdc")))
    assert not UsdGeom.PrimvarsAPI(stage_off.GetPrimAtPath("/World/worm_0/muscles")).HasPrimvar("capacity")
    assert (
        main(
            [
                "record",
                "--activation",
                "all",
                "--fatigue",
                "--usd",
                str(tmp_path / "cli.usdc"),
                "--stride",
                "175",
                "--no-progress",
            ]
        )
        == 0
    )


def test_train_and_study_record_the_switch_resume_with_it_and_evaluate(tmp_path):
    """`warpworm train --fatigue` / `study --fatigue` (through their configs and the CLI parser):
    stored in run.json / study.json, the capacity saved with the final state and the checkpoints,
    a resume and an evaluation restoring it (the policy sees the capacity in its observation)."""
    import json

    from warpworm.cli import build_parser
    from warpworm.study import StudyConfig, run_study
    from warpworm.training import RunConfig, evaluate, train

    parser = build_parser()
    assert parser.parse_args(["train", "--fatigue"]).fatigue and parser.parse_args(["study", "--fatigue"]).fatigue
    assert not parser.parse_args(["train"]).fatigue
    cfg = RunConfig(episodes=8, episode_duration=0.02, checkpoint_every=4, seed=1, fatigue=True)
    run = tmp_path / "run"
    train(cfg, run, progress=False)
    assert json.loads((run / "run.json").read_text())["fatigue"] is True
    final = np.load(run / "final_state.npz")
    assert final["capacity"].shape == (1, 42) and final["capacity"].min() < 1.0
    train(RunConfig(**{**json.loads((run / "run.json").read_text()), "episodes": 12}), run, resume=True, progress=False)
    assert np.load(run / "final_state.npz")["capacity"].min() <= final["capacity"].min() + 0.05
    assert evaluate(run, episodes=2)["episodes"] == 2
    study = tmp_path / "study"
    run_study(
        StudyConfig(
            corners=[8],
            adaptive=[True],
            seeds=1,
            episodes=4,
            checkpoint_every=2,
            workers=1,
            episode_duration=0.02,
            fatigue=True,
        ),
        study,
        progress=False,
    )
    assert json.loads((study / "study.json").read_text())["config"]["fatigue"] is True
    assert np.load(study / "hub" / "final_state.npz")["capacity"].min() < 1.0
    from warpworm.study import read_results
    from warpworm.study.figures import load, make_all

    table = read_results(study)
    assert "capacity" in table.column_names and "capacity" not in read_results_without_fatigue(tmp_path)
    data = load(study)
    assert data["capacity"].shape == (1, 4, 42) and np.nanmin(data["capacity"]) < 1.0
    assert any(p.name == "adaptation_history.png" for p in make_all(study))


def read_results_without_fatigue(tmp_path):
    from warpworm.study import StudyConfig, read_results, run_study

    plain = tmp_path / "plain"
    run_study(
        StudyConfig(
            corners=[8], adaptive=[True], seeds=1, episodes=2, checkpoint_every=2, workers=1, episode_duration=0.02
        ),
        plain,
        progress=False,
    )
    return read_results(plain).column_names


def test_restored_capacities_are_not_rested_twice():
    """``get_state()`` after an episode holds the capacities after the rest; ``set_state()`` and the
    ``reset()`` after it start the next episode from exactly those (the same observation)."""
    env = WormReachVectorEnv(1, fatigue=True, episode_duration=0.02)
    env.reset(seed=0)
    obs, *_ = env.step(np.ones((1, env.muscle_count)))
    state = env.get_state()
    assert np.all(state["capacity"] < 1.0)
    again = WormReachVectorEnv(1, fatigue=True, episode_duration=0.02)
    again.set_state(state)
    restored, _ = again.reset()
    np.testing.assert_array_equal(restored, obs)
    rested, _ = again.reset()  # a second reset is a rest between two (empty) episodes
    assert np.all(rested[0, -env.muscle_count :] > restored[0, -env.muscle_count :])
