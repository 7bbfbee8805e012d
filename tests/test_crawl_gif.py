"""warpworm.recording.crawl_gif and scripts/crawl_gif.py: the samplers' frames and the GIF (CPU; a
barely settled worm, actions of a few substeps, a handful of frames)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from warpworm.crawl import build_crawling_worm, crawl_config
from warpworm.recording.crawl_gif import sample_open_loop, sample_policy, write_crawl_gif
from warpworm.task.crawl_env import WormCrawlVectorEnv

SETTLE = 0.01  # [s]: 50 substeps of settling, so that the start pose is not the rest shape
HOLD = 0.002  # [s]: 10 substeps of 2e-4 s per action
STRIDE = 5


@pytest.fixture(scope="module")
def worm():
    return build_crawling_worm(num_worlds=2, settle_time=SETTLE)


@pytest.fixture(scope="module")
def patterns(worm):
    rng = np.random.default_rng(0)
    return rng.uniform(0.0, 1.0, (2, 3, worm.muscle_count))  # 2 worlds, 3 actions


@pytest.fixture(scope="module")
def sample(worm, patterns):
    return sample_open_loop(worm, worm.solver(), patterns, HOLD, STRIDE)


def test_open_loop_shapes_times_and_start_pose(worm, patterns, sample):
    frames, times, acts = sample[:3]
    F = 1 + 3 * 10 // STRIDE  # frames at substeps 0, 5, ..., 30
    assert frames.shape == (F, 2, worm.model.node_count, 3) and frames.dtype == np.float32
    assert times.shape == (F,) and acts.shape == (F, 2, worm.muscle_count)
    np.testing.assert_allclose(times, np.arange(F) * STRIDE * 2e-4, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(frames[0], worm.model.state().positions())
    assert not np.array_equal(frames[0, 0], worm.model.host.x_rest)  # the settled pose, not the rest shape
    assert np.all(sample.episode == 0)
    # the action in force: frame f at substep 5 f holds action (5 f - 1) // 10 (frame 0: the first)
    held = [0] + [(STRIDE * f - 1) // 10 for f in range(1, F)]
    np.testing.assert_array_equal(acts, patterns[:, held].transpose(1, 0, 2))
    assert np.all(np.isfinite(frames)) and not np.array_equal(frames[-1], frames[0])


def test_open_loop_episodes_restart_from_the_start_pose(worm, patterns, sample):
    s = sample_open_loop(worm, worm.solver(), patterns, HOLD, 10, episodes=2)
    assert s.frames.shape[0] == 2 * 4 and list(s.episode) == [0] * 4 + [1] * 4
    np.testing.assert_array_equal(s.frames[4], s.frames[0])  # episode 1 starts where episode 0 did
    np.testing.assert_array_equal(s.frames[7], s.frames[3])  # and runs the same way
    # frames every 10 substeps: every other one of 5 (to rounding: the substeps ran in other launches)
    np.testing.assert_allclose(s.frames[2], sample.frames[4], rtol=0, atol=1e-7)
    assert s.times[4] == s.times[3]  # times run on across episodes


def test_open_loop_rejects_bad_input(worm, patterns):
    solver = worm.solver()
    with pytest.raises(ValueError, match="patterns"):
        sample_open_loop(worm, solver, patterns[0], HOLD, STRIDE)
    with pytest.raises(ValueError, match="patterns"):
        sample_open_loop(worm, solver, patterns + 1.0, HOLD, STRIDE)
    with pytest.raises(ValueError, match="hold_s"):
        sample_open_loop(worm, solver, patterns, 0.0, STRIDE)
    with pytest.raises(ValueError, match="frame_stride"):
        sample_open_loop(worm, solver, patterns, HOLD, 0)


class _NoRecordedStep:
    """A crawl env seen without its ``step_recorded`` (for the sampler's fallback)."""

    def __init__(self, env):
        self._env = env

    def __getattr__(self, name):
        if name == "step_recorded":
            raise AttributeError(name)
        return getattr(self._env, name)


def test_policy_sampler_matches_open_loop_and_its_fallback(worm, patterns, sample):
    config = crawl_config(settle_time=SETTLE)

    def make():
        return WormCrawlVectorEnv(2, adaptive=False, control_steps=3, episode_duration=3 * HOLD, config=config)

    env = make()
    count = dict(k=0)

    def policy(obs):  # the open-loop patterns, action by action
        assert obs.shape == (2, env.observation_layout.size)
        a = patterns[:, count["k"] % 3]
        count["k"] += 1
        return a

    s = sample_policy(env, policy, 2, STRIDE)
    F = 1 + 3 * 10 // STRIDE
    assert s.frames.shape == (2 * F, 2, worm.model.node_count, 3)
    assert s.times.shape == (2 * F,) and s.activations.shape == (2 * F, 2, worm.muscle_count)
    assert list(s.episode) == [0] * F + [1] * F
    np.testing.assert_array_equal(s.frames[0], env.worm.model.state().positions())  # the start pose
    np.testing.assert_array_equal(s.frames[F], s.frames[0])  # the env's reset
    # the same physics as the open-loop sampler's (same model, path, ceilings and launches)
    np.testing.assert_allclose(s.frames[:F], sample.frames, rtol=0, atol=1e-7)
    np.testing.assert_allclose(s.times[:F], sample.times, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(s.activations[:F], sample.activations)
    count["k"] = 0
    fallback = sample_policy(_NoRecordedStep(make()), policy, 2, STRIDE)
    np.testing.assert_allclose(fallback.frames, s.frames, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(fallback.times, s.times)
    with pytest.raises(ValueError, match="episodes"):
        sample_policy(env, policy, 0, STRIDE)


def _runs(sample):
    return [sample.frames[:, 0], sample.frames[:, 1]], [sample.activations[:, 0], sample.activations[:, 1]]


@pytest.mark.parametrize("view", ["side", "top"])
def test_gif_has_the_frames_asked_for(tmp_path, worm, sample, view):
    frames, acts = _runs(sample)
    labels = ["PPO policy", "peristalsis"]
    path = tmp_path / "sub" / "crawl.gif"
    ep = sample.episode
    path = write_crawl_gif(path, frames, labels, sample.times, worm, view=view, activations=acts, episode=ep)
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == len(sample.times)
        assert im.size[0] == 640
    assert path.stat().st_size < 3e6


def test_gif_without_activations_and_one_run(tmp_path, worm, sample):
    path = write_crawl_gif(tmp_path / "one.gif", [sample.frames[:4, 0]], ["wave"], sample.times[:4], worm, colors=None)
    with Image.open(path) as im:
        assert im.n_frames == 4


def test_gif_rejects_bad_input(tmp_path, worm, sample):
    frames, acts = _runs(sample)
    t = sample.times
    out = tmp_path / "bad.gif"
    with pytest.raises(ValueError, match="labels"):
        write_crawl_gif(out, frames, ["only one"], t, worm)
    with pytest.raises(ValueError, match="at least one run"):
        write_crawl_gif(out, [], [], t, worm)
    empty = np.zeros((0, worm.model.node_count, 3))
    with pytest.raises(ValueError, match="no frames"):
        write_crawl_gif(out, [empty], ["empty"], np.zeros(0), worm)
    with pytest.raises(ValueError, match="frames"):
        write_crawl_gif(out, frames, ["a", "b"], t[:-1], worm)
    with pytest.raises(ValueError, match="shape"):
        write_crawl_gif(out, [frames[0][:, :10]], ["a"], t, worm)
    with pytest.raises(ValueError, match="activations"):
        write_crawl_gif(out, frames, ["a", "b"], t, worm, activations=acts[:1])
    with pytest.raises(ValueError, match="activations"):
        write_crawl_gif(out, frames, ["a", "b"], t, worm, activations=[a[:, :5] for a in acts])
    with pytest.raises(ValueError, match="view"):
        write_crawl_gif(out, frames, ["a", "b"], t, worm, view="front")
    with pytest.raises(ValueError, match="GIF"):
        write_crawl_gif(tmp_path / "bad.png", frames, ["a", "b"], t, worm)
    with pytest.raises(ValueError, match="episode"):
        write_crawl_gif(out, frames, ["a", "b"], t, worm, episode=np.zeros(3))
    assert not out.exists()


def _script():
    path = Path(__file__).resolve().parent.parent / "scripts" / "crawl_gif.py"
    spec = importlib.util.spec_from_file_location("crawl_gif_script", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_script_renders_the_baselines(tmp_path, capsys):
    script = _script()
    np.save(tmp_path / "mine.npy", np.full((2, 42), 0.5))
    out = tmp_path / "crawl.gif"
    args = ["--pattern", "peristalsis", "--pattern", "alternate", "--pattern", str(tmp_path / "mine.npy")]
    args += ["--episodes", "2", "--control-steps", "2", "--episode-duration", "0.004", "--frame-stride", "5"]
    args += ["--settle-time", str(SETTLE), "--period", "0.002", "--out", str(out)]
    script.main(args)
    with Image.open(out) as im:
        assert im.n_frames == 2 * (1 + 2 * 10 // 5)
    text = capsys.readouterr().out
    assert "peristalsis:" in text and "alternate:" in text and "mine:" in text and "wrote" in text


@pytest.mark.parametrize(
    "args, message",
    [
        (["--pattern", "wiggle"], "wiggle"),
        (["--pattern", "missing.npy"], "no such file"),
        (["--frame-stride", "7", "--settle-time", "0"], "divide"),
        (["--out", "x.png"], "gif"),
    ],
)
def test_script_errors(tmp_path, capsys, args, message):
    script = _script()
    with pytest.raises(SystemExit) as e:
        script.main(args + (["--out", str(tmp_path / "a.gif")] if "--out" not in args else []))
    assert e.value.code == 2
    assert message in capsys.readouterr().err
