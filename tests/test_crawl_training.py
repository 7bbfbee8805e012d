"""``warpworm train --task crawl``: PPO learns to crawl (a tiny run improves its reward over a fixed
seed), the run folder and summary speak of distance crawled, ``eval`` reads it, and the reach-only
flags are refused."""

import json

import numpy as np
import pytest
from test_analysis import cli_ok, cli_refuses

from warpworm.training import TASK_DEFAULTS, RunConfig, default_run_dir, read_episodes, train

TINY = dict(task="crawl", num_envs=8, control_steps=2, episode_duration=0.1, n_steps=4, seed=0)
"""Episodes of 2 actions of 0.05 s over 8 worms; PPO updates every 2 episodes of each worm."""


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("crawl") / "R"
    summary = train(RunConfig(episodes=480, checkpoint_every=240, **TINY), run, progress=False)
    return run, summary


def test_a_tiny_training_run_improves_the_reward_over_a_fixed_seed(tiny_run):
    """480 episodes (about 25 s on 2 CPU cores): the last 80 episodes' mean reward is well above
    the first 80's (measured 0.68 -> 2.17), and so is the distance crawled."""
    run, summary = tiny_run
    ep = read_episodes(run)
    r, d = ep["reward"], ep["distance_m"]
    assert len(r) == 480 and not ep["unstable"].any()
    assert r[-80:].mean() > 1.5 * r[:80].mean() > 0, (r[:80].mean(), r[-80:].mean())
    assert d[-80:].mean() > 1.5 * d[:80].mean() > 0
    assert summary["last100_mean_distance_mm"] == pytest.approx(1e3 * d[-100:].mean())
    assert summary["best_distance_mm"] == pytest.approx(1e3 * d.max())
    assert "last100_success_rate" not in summary  # no targets in the crawl task


def test_the_run_folder_records_the_task(tiny_run):
    run, _ = tiny_run
    stored = json.loads((run / "run.json").read_text())
    assert stored["task"] == "crawl" and stored["control_steps"] == 2 and stored["n_steps"] == 4
    assert (run / "model.zip").is_file() and (run / "checkpoints" / "ckpt_0000240.npz").is_file()
    assert np.load(run / "ceilings.npy").shape == (8, 42)


def test_task_defaults():
    cfg = RunConfig(task="crawl")
    assert (cfg.episodes, cfg.control_steps, cfg.n_steps) == (3000, 10, 20) == tuple(TASK_DEFAULTS["crawl"].values())
    assert (RunConfig().episodes, RunConfig().control_steps, RunConfig().n_steps) == (8500, 1, 2)
    assert str(default_run_dir(RunConfig(task="crawl", adaptive=False, seed=3))) == "runs/crawl-fixed-seed3"
    with pytest.raises(ValueError, match="task must be one of reach, crawl"):
        RunConfig(task="swim").validate()


def test_eval_and_the_command_line(tiny_run, tmp_path, capfd):
    run, _ = tiny_run
    capfd.readouterr()
    cli_ok("eval", run, "--episodes", "8")
    out = capfd.readouterr().out
    assert "distance crawled" in out and "success" not in out
    assert "the crawl task has no targets" in cli_refuses(capfd, "train", "--task", "crawl", "--corner", "3")
    line = cli_refuses(capfd, "train", "--resume", "--task", "reach", "--out", run)
    assert "--task reach (the run has --task crawl)" in line


def test_a_crawl_run_records_to_rerun_and_usd(tiny_run, tmp_path):
    """``warpworm record --run`` on a crawl run: the worm on its plane, the junction centroid as the
    marker and its start as the target, so the recorded distance is how far it moved."""
    from warpworm.recording.record import record

    run, _ = tiny_run
    res = record(run, None, rrd=tmp_path / "c.rrd", usd=tmp_path / "c.usdc", include=[0], frame_stride=50)
    assert res["worms"] == 1 and (tmp_path / "c.rrd").stat().st_size > 0 and (tmp_path / "c.usdc").is_file()
