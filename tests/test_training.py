"""SB3 on the worms: PPO through VecMonitor + VecNormalize, save/load, evaluate_policy; the
``warpworm train`` run directory, and a killed run resumed without lost or repeated episodes."""

import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_first_rollout_matches
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from warpworm.task import WormReachVectorEnv
from warpworm.task.sb3 import SB3WormVecEnv
from warpworm.training import _MINI_BATCH_WARNING, RunConfig, evaluate, read_episodes, train

SHORT = dict(episode_duration=0.02)
ROOT = Path(__file__).resolve().parent.parent


def test_sb3_adapter_conventions():
    venv = SB3WormVecEnv(WormReachVectorEnv(2, targets=[8, 1], control_steps=2, **SHORT))
    obs = venv.reset()
    assert obs.shape == (2, 339)
    venv.step_async(np.full((2, 42), 0.3))
    obs, rew, done, infos = venv.step_wait()
    assert not done.any() and infos == [{}, {}]  # nothing for envs that did not finish
    venv.step_async(np.full((2, 42), 0.3))
    obs, rew, done, infos = venv.step_wait()
    assert done.all() and rew.dtype == np.float32
    for info in infos:
        assert info["terminal_observation"].shape == (339,) and info["TimeLimit.truncated"] is False
        assert {"distance", "success_tier", "unstable", "lambda", "strain", "force"} <= set(info)


def test_ppo_with_monitor_and_normalize_save_load_evaluate(tmp_path):
    venv = VecNormalize(VecMonitor(SB3WormVecEnv(WormReachVectorEnv(2, targets=8, **SHORT))))
    with warnings.catch_warnings():  # the paper's n_steps=2 leaves SB3's default mini-batch of 64 truncated
        warnings.filterwarnings("ignore", message=_MINI_BATCH_WARNING, category=UserWarning)
        model = PPO("MlpPolicy", venv, n_steps=2, seed=0, device="cpu")
    model.learn(300)
    assert model.num_timesteps >= 300
    model.save(tmp_path / "ppo.zip")
    venv.save(tmp_path / "norm.pkl")
    loaded = PPO.load(tmp_path / "ppo.zip", env=venv, device="cpu")
    venv.training = False
    mean, std = evaluate_policy(loaded, venv, n_eval_episodes=4)
    assert np.isfinite(mean) and np.isfinite(std)


def test_train_writes_a_complete_run_and_eval_reads_it(tmp_path):
    cfg = RunConfig(corner=5, episodes=24, checkpoint_every=10, episode_duration=0.02, seed=3)
    summary = train(cfg, tmp_path / "run", progress=False)
    assert summary["episodes"] == 24
    assert summary["host"]["cpu_cores"] >= 1 and summary["host"]["packages"]["stable-baselines3"]
    ep = read_episodes(tmp_path / "run")
    assert ep["episode"].tolist() == list(range(24)) and ep["lambda"].shape == (24, 42)
    assert np.all(ep["lambda"][1:] >= ep["lambda"][:-1])  # adaptive ceilings only grow
    for name in ("model.zip", "ceilings.npy", "run.json", "summary.json"):
        assert (tmp_path / "run" / name).exists()
    assert list((tmp_path / "run" / "tb").iterdir())  # TensorBoard events
    res = evaluate(tmp_path / "run", episodes=3)
    assert res["episodes"] == 3 and np.isfinite(res["mean_reward"])


def test_killed_run_resumes_without_gap_or_repeat(tmp_path):
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "warpworm",
        "train",
        "--corner",
        "6",
        "--episodes",
        "80",
        "--checkpoint-every",
        "10",
        "--out",
        str(out),
        "--no-progress",
        "--episode-duration",
        "0.02",
    ]
    env = dict(os.environ)
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    csv = out / "episodes.csv"
    deadline = time.time() + 120
    while time.time() < deadline:  # kill it once it is past two checkpoints, mid-interval
        if csv.exists() and len(csv.read_text().splitlines()) > 26:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = len(csv.read_text().splitlines()) - 1
    assert 25 <= killed_at < 80
    done = subprocess.run(cmd[:-2] + ["--resume"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    ep = read_episodes(out)
    assert ep["episode"].tolist() == list(range(80))


def test_a_checkpoint_cut_off_mid_write_is_not_taken_for_complete(tmp_path, monkeypatch):
    """The ckpt_*.npz marks a checkpoint complete, so it must appear whole or not at all (a SIGKILL
    during np.savez once left a truncated one that --resume could not load)."""
    from warpworm import training
    from warpworm.rundir import files

    def cut_off(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt  # stands for the kill

    target = tmp_path / "checkpoints" / "ckpt_0000010.npz"
    target.parent.mkdir()
    monkeypatch.setattr(files.np, "savez", cut_off)
    with pytest.raises(KeyboardInterrupt):
        files.savez_atomic(target, dict(ceilings=np.ones(3)))
    assert not target.exists() and training._checkpoints(tmp_path) == []
    monkeypatch.undo()
    files.savez_atomic(target, dict(ceilings=np.ones(3)))
    assert list(tmp_path.glob("checkpoints/.*")) == [] and training._checkpoints(tmp_path) == [(10, target)]
    assert np.load(target)["ceilings"].tolist() == [1.0, 1.0, 1.0]


def test_the_batched_learner_trains_the_same_agent_and_resumes_exactly(tmp_path, capsys):
    """`warpworm train --learner batched`: the run directory of the SB3 learner (eval reads it); the
    first rollout (episodes 0 and 1, before any update) SB3's to float32 rounding (bitwise where the
    CPU's BLAS allows: tests/conftest.py), every later action within 1e-5 of it; stopped and resumed from a
    checkpoint, the
    run equals the uninterrupted one bitwise (the random streams are in the checkpoint)."""
    import json

    from warpworm.cli import main

    base = dict(corner=4, seed=7, episodes=14, checkpoint_every=4, episode_duration=0.02)
    train(RunConfig(**base), tmp_path / "sb3", progress=False)
    summary = train(RunConfig(**base, learner="batched"), tmp_path / "batched", progress=False)
    assert summary["learner"] == "batched" and summary["learner_device"] == "cpu"
    assert summary["learner_cuda_graph"] is False and summary["learner_s"] > 0 and summary["simulate_s"] > 0
    ref, got = read_episodes(tmp_path / "sb3"), read_episodes(tmp_path / "batched")
    assert got["episode"].tolist() == list(range(14))
    assert_first_rollout_matches(got["A"][:2], ref["A"][:2], got["reward"][:2], ref["reward"][:2])
    np.testing.assert_allclose(got["A"], ref["A"], rtol=0, atol=1e-5)
    run = tmp_path / "batched"
    assert json.loads((run / "run.json").read_text())["learner"] == "batched"
    assert {p.name for p in (run / "checkpoints").iterdir()} >= {
        "ckpt_0000004.pt",
        "ckpt_0000004.zip",
        "ckpt_0000004.npz",
        "ckpt_0000012.pt",
    }
    assert list((run / "tb").iterdir())  # TensorBoard events
    assert evaluate(run, episodes=2)["episodes"] == 2
    # stopped after 10 episodes (newest checkpoint 8), resumed to 14: the same run as without the stop
    stopped = tmp_path / "stopped"
    train(RunConfig(**{**base, "episodes": 10}, learner="batched"), stopped, progress=False)
    assert main(["train", "--resume", "--out", str(stopped), "--episodes", "14", "--no-progress"]) == 0
    assert "learner" in capsys.readouterr().out
    again = read_episodes(stopped)
    assert again["episode"].tolist() == list(range(14))
    for key in ("reward", "A", "lambda"):
        np.testing.assert_array_equal(again[key], got[key])
    # one agent on one env, no VecNormalize: anything else is refused before a file is written
    with pytest.raises(SystemExit):
        main(["train", "--learner", "batched", "--num-envs", "2", "--out", str(tmp_path / "two"), "--no-progress"])
    assert "one agent on one env" in capsys.readouterr().err and not (tmp_path / "two").exists()
