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
    cmd = [sys.executable, "-m", "warpworm", "train", "--corner", "6", "--episodes", "80", "--checkpoint-every", "10",
           "--out", str(out), "--no-progress", "--episode-duration", "0.02"]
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

    def cut_off(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt  # stands for the kill

    target = tmp_path / "checkpoints" / "ckpt_0000010.npz"
    target.parent.mkdir()
    monkeypatch.setattr(training.np, "savez", cut_off)
    with pytest.raises(KeyboardInterrupt):
        training._savez_atomic(target, dict(ceilings=np.ones(3)))
    assert not target.exists() and training._checkpoints(tmp_path) == []
    monkeypatch.undo()
    training._savez_atomic(target, dict(ceilings=np.ones(3)))
    assert training._checkpoints(tmp_path) == [(10, target)]
    assert np.load(target)["ceilings"].tolist() == [1.0, 1.0, 1.0]
