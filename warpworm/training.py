"""``warpworm train`` / ``warpworm eval``: the paper's PPO agent on the reaching task, resumable.

A run directory holds:

- ``run.json``       -- the run's settings (:class:`RunConfig`);
- ``episodes.csv``   -- one row per finished episode: episode, env, reward, distance_m,
  success_tier, unstable, then lambda_i [Pa], A_i, strain_i, force_i [Pa] for every muscle i;
- ``tb/``            -- TensorBoard logs (SB3's, plus episode reward / distance / success);
- ``checkpoints/``   -- ``ckpt_<episodes>.zip`` (PPO model, optimiser included) and
  ``ckpt_<episodes>.npz`` (ceilings, previous action, episode count) [+ ``.vecnormalize.pkl``],
  written at rollout boundaries, i.e. right after a PPO update, so every episode recorded
  before a checkpoint has been learned from;
- ``recordings/``     -- with ``--record-every N``: an evaluation rollout every N episodes;
- ``model.zip``, ``ceilings.npy`` (final, ``(num_envs, muscles)`` Pa), ``summary.json`` (with ``host``,
  the machine it ran on: :func:`warpworm.host.describe_host`);
- ``history.jsonl`` -- one line per start and resume (time, host, PID, device, changed settings);
- ``.warpworm.lock`` -- the writer lock (:mod:`warpworm.rundir.lock`).

Trust: ``model.zip``, ``ckpt_*.zip`` and ``*.vecnormalize.pkl`` are SB3's own formats, which are
pickles: loading a run folder (``eval``, ``record --run``, ``--resume``, :func:`load_policy`) runs
code stored in it, so load only runs you trust. The other files load without pickle.

Two learners train the same agent (``learner``): ``"sb3"`` (default), SB3's own ``PPO.learn``; and
``"batched"``, the study's :class:`~warpworm.learners.BatchedPPO` with one agent, which is SB3's PPO
update for update (``tests/test_batched_ppo.py``) but replays its update and rollout step as CUDA
graphs when the run is on a GPU (the policy on the simulation's device). Its checkpoints add
``ckpt_<episodes>.pt`` (parameters, Adam, buffer and random streams: a resume goes on as if the run
had not stopped); ``model.zip`` and the checkpoints' ``.zip`` are SB3 ``PPO`` files all the same,
so ``warpworm eval`` and :func:`load_policy` read both kinds of run. It takes one env and no
``VecNormalize``; its TensorBoard log has the episode scalars, not SB3's ``train/`` losses.

``--resume`` continues the same experiment from the newest checkpoint that reads whole: the CSV is
cut back to that checkpoint's episode count and training goes on from there, so the record has
every episode exactly once (the episodes between the checkpoint and the kill are simulated again,
with the restored policy). A checkpoint that cannot be read (a truncated or corrupt file) is passed
over with a one-line note and its files kept in ``checkpoints/unreadable/``; nothing in the folder
changes until the checkpoint resumed from has been read completely. Only the settings that
:mod:`warpworm.rundir.resume` calls changeable may differ on a resume. One process writes a run
folder at a time (:func:`warpworm.rundir.writer_lock`); ``history.jsonl`` has a line per start and
resume (host, device, what changed).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import pickle
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .host import describe_host
from .rundir import NoReadableCheckpoint, WriteFailed, writer_lock
from .rundir.files import (
    Unreadable,
    newest_readable,
    read_bytes,
    read_npz,
    read_sb3_zip,
    read_torch,
    rewrite_csv_atomic,
    save_npy_atomic,
    save_sb3_atomic,
    savez_atomic,
    set_aside,
    write_text_atomic,
)
from .rundir.resume import append_history, check_resume
from .task import WormReachVectorEnv
from .task.sb3 import SB3WormVecEnv

LEARNERS = ("sb3", "batched")
_MINI_BATCH_WARNING = r"You have specified a mini-batch size of \d+, but because the `RolloutBuffer` is of size"


TASKS = ("reach", "crawl")
TASK_DEFAULTS = {
    "reach": dict(episodes=8500, control_steps=1, n_steps=2),
    "crawl": dict(episodes=3000, control_steps=10, n_steps=20),
}
"""Per task, the settings a run takes when they are not given. reach: the paper's agent (8,500
one-action episodes, SB3's PPO with ``n_steps=2``). crawl: K = 10 actions per episode
(:data:`~warpworm.task.crawl_env.DEFAULT_CONTROL_STEPS`), ``n_steps = 2 K`` so that PPO updates
after every two episodes as the paper's agent does, and 3,000 episodes (30,000 actions)."""


@dataclass
class RunConfig:
    """Settings of one training run (defaults: the paper's agent; ``None``: the task's default,
    :data:`TASK_DEFAULTS`)."""

    corner: int = 8
    """reach: the target corner 1-8 (crawl: not used)."""
    adaptive: bool = True
    seed: int = 0
    episodes: int | None = None
    """Episodes in all (over all envs)."""
    num_envs: int = 1
    device: str = "cpu"
    dtype: str = "float32"
    control_steps: int | None = None
    episode_duration: float | None = None
    normalize: bool = False
    """Wrap the env in SB3's VecNormalize (observations and rewards); the paper did not."""
    checkpoint_every: int = 500
    """Episodes between checkpoints."""
    record_every: int = 0
    """Episodes between evaluation recordings (0 = none): one deterministic episode of worm 0 with
    the current policy and ceilings, written to ``recordings/episode_<n>.rrd`` (and ``.usdc``)."""
    record_formats: str = "rrd"
    policy_device: str = "cpu"
    n_steps: int | None = None
    torch_threads: int = 1
    """CPU threads for the policy (1: fastest for the paper's small MLP, and bitwise reproducible --
    the same as a study's agent processes)."""
    atrophy: bool = False
    """Atrophy from disuse between episodes (beyond the paper; see :mod:`warpworm.task.adaptation`)."""
    fatigue: bool = False
    """Muscle fatigue within and rest between episodes (beyond the paper; see :mod:`warpworm.fatigue`)."""
    learner: str = "sb3"
    """``"sb3"``: SB3's ``PPO.learn`` (the reference); ``"batched"``: :class:`~warpworm.learners.BatchedPPO`
    with one agent (the same PPO; CUDA graphs and the policy on the GPU when ``device`` is CUDA)."""
    task: str = "reach"
    """``"reach"``: the paper's reaching task (:class:`~warpworm.task.WormReachVectorEnv`);
    ``"crawl"``: the crawling worm (:class:`~warpworm.task.crawl_env.WormCrawlVectorEnv`)."""

    def __post_init__(self) -> None:
        if self.task in TASK_DEFAULTS:
            for name, value in TASK_DEFAULTS[self.task].items():
                if getattr(self, name) is None:
                    setattr(self, name, value)

    def validate(self) -> "RunConfig":
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {', '.join(TASKS)}, got {self.task!r}")
        if not 1 <= self.corner <= 8:
            raise ValueError(f"corner must be 1..8, got {self.corner}")
        for name in ("episodes", "num_envs", "control_steps", "checkpoint_every", "n_steps"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.learner not in LEARNERS:
            raise ValueError(f"learner must be one of {', '.join(LEARNERS)}, got {self.learner!r}")
        if self.learner == "batched" and (self.num_envs != 1 or self.normalize):
            raise ValueError(
                "the batched learner trains one agent on one env without VecNormalize "
                f"(got num_envs={self.num_envs}, normalize={self.normalize}); use the sb3 learner"
            )
        return self


def stored_run_config(run_dir: str | Path) -> dict:
    """``run_dir/run.json`` as a full settings dict (fields a run of an older warpworm lacks: their defaults)."""
    path = Path(run_dir) / "run.json"
    if not path.exists():
        raise FileNotFoundError(f"{run_dir}: no warpworm run here (run.json missing)")
    return dataclasses.asdict(RunConfig(**json.loads(path.read_text())))


def load_run_config(run_dir: str | Path, **given) -> RunConfig:
    """The settings stored in ``run_dir/run.json``, with the changes ``given`` for a resume (e.g. more
    episodes). A given experiment-defining setting that differs from the stored one raises
    :class:`~warpworm.rundir.ResumeMismatch` (:mod:`warpworm.rundir.resume`)."""
    stored = stored_run_config(run_dir)
    check_resume(RunConfig, stored, given, Path(run_dir))
    return dataclasses.replace(RunConfig(**stored), **given)


def default_run_dir(cfg: RunConfig) -> Path:
    where = f"corner{cfg.corner}" if cfg.task == "reach" else cfg.task
    return Path("runs") / f"{where}-{'adaptive' if cfg.adaptive else 'fixed'}-seed{cfg.seed}"


def _csv_header(muscles: int) -> list[str]:
    cols = ["episode", "env", "reward", "distance_m", "success_tier", "unstable"]
    for prefix in ("lambda", "A", "strain", "force"):
        cols += [f"{prefix}_{i}" for i in range(muscles)]
    return cols


def task_env(cfg: RunConfig, *, num_envs: int | None = None, adaptive: bool | None = None, device: str | None = None):
    """The vector env of ``cfg``'s task with its settings (``num_envs``, ``adaptive``, ``device``:
    other values than the run's, e.g. one worm without adaptation for an evaluation)."""
    kwargs = dict(
        adaptive=cfg.adaptive if adaptive is None else adaptive,
        device=cfg.device if device is None else device,
        dtype=cfg.dtype,
        control_steps=cfg.control_steps,
        episode_duration=cfg.episode_duration,
        seed=cfg.seed,
        atrophy=cfg.atrophy,
        fatigue=cfg.fatigue,
    )
    n = cfg.num_envs if num_envs is None else num_envs
    if cfg.task == "crawl":
        from .task.crawl_env import WormCrawlVectorEnv

        return WormCrawlVectorEnv(n, **kwargs)
    return WormReachVectorEnv(n, targets=cfg.corner, **kwargs)


def _tensorboard_dir(run_dir: Path) -> str | None:
    """``run_dir/tb`` where the tensorboard package is installed (SB3 needs it to log there), else None."""
    import importlib.util

    return str(run_dir / "tb") if importlib.util.find_spec("tensorboard") is not None else None


def _make_env(cfg: RunConfig):
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env = task_env(cfg)
    venv = VecMonitor(SB3WormVecEnv(env))
    if cfg.normalize:
        venv = VecNormalize(venv)
    return env, venv


def _checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """``(episodes, ckpt_<episodes>.npz)`` of the run's checkpoints, oldest first (the ``.npz`` is
    written last and marks a checkpoint complete)."""
    found = []
    for p in (run_dir / "checkpoints").glob("ckpt_*.npz"):
        try:
            found.append((int(p.stem.split("_")[1]), p))
        except ValueError:
            continue
    return sorted(found)


class _Checkpoint(NamedTuple):
    """A checkpoint read whole: the env's state, the SB3 model zip's bytes, the VecNormalize wrapper
    (without its env) and the batched learner's state dict."""

    episodes: int
    env_state: dict
    model_zip: bytes
    vecnormalize: object | None
    learner_state: dict | None


def _checkpoint_files(run_dir: Path, n: int) -> list[Path]:
    stem = run_dir / "checkpoints" / f"ckpt_{n:07d}"
    return [stem.with_suffix(s) for s in (".npz", ".zip", ".vecnormalize.pkl", ".pt")]


def _read_checkpoint(run_dir: Path, n: int, cfg: RunConfig) -> _Checkpoint:
    """Every file of checkpoint ``n``, read whole (:class:`~warpworm.rundir.files.Unreadable` if one is not)."""
    stem = run_dir / "checkpoints" / f"ckpt_{n:07d}"
    state = read_npz(stem.with_suffix(".npz"))
    model_zip = read_sb3_zip(stem.with_suffix(".zip"))
    norm = learner = None
    if cfg.normalize:
        path = stem.with_suffix(".vecnormalize.pkl")
        data = read_bytes(path)
        try:
            norm = pickle.loads(data)  # SB3's VecNormalize.load, without its env
        except Exception as err:
            raise Unreadable(path, f"not a readable pickle ({type(err).__name__}: {err})") from None
    if cfg.learner == "batched":
        learner = read_torch(stem.with_suffix(".pt"))
    return _Checkpoint(n, state, model_zip, norm, learner)


def _resume_point(run_dir: Path, cfg: RunConfig) -> tuple[_Checkpoint | None, dict]:
    """The newest checkpoint that reads whole (None if the run has none), and ``{episodes: why}`` of
    the newer ones passed over, whose files are moved to ``checkpoints/unreadable/`` with a one-line
    note on stderr.
    :class:`~warpworm.rundir.NoReadableCheckpoint` if there are checkpoints and none reads."""
    numbers = [n for n, _ in _checkpoints(run_dir)]
    n, ckpt, bad = newest_readable(numbers, lambda m: _read_checkpoint(run_dir, m, cfg))
    if ckpt is None and bad:
        raise NoReadableCheckpoint(
            f"{run_dir}: no checkpoint can be read ({'; '.join(str(e) for _, e in bad)}); nothing was changed. "
            "Restore a good copy of a checkpoint's files, or start a new run in another --out"
        )
    if bad:
        for m, _ in bad:
            set_aside(_checkpoint_files(run_dir, m), run_dir / "checkpoints" / "unreadable")
        print(
            f"warpworm train: {run_dir}: {'; '.join(f'checkpoint {m} cannot be read ({e})' for m, e in bad)}; "
            f"resuming from checkpoint {n}; the unreadable files are kept in {run_dir}/checkpoints/unreadable/",
            file=sys.stderr,
            flush=True,
        )
    return ckpt, {str(m): str(e) for m, e in bad}


class _EpisodeLog:
    """What both learners record of a run: ``episodes.csv`` rows, TensorBoard episode scalars, the
    progress bar and the episode count (``episodes``; ``last_ckpt``: the newest checkpoint's)."""

    def __init__(self, cfg: RunConfig, run_dir: Path, start: int, muscles: int, progress: bool):
        self.cfg, self.episodes, self.last_ckpt, self.rewards = cfg, start, start, []
        path = run_dir / "episodes.csv"
        if path.exists():  # a resume: the rows past its checkpoint go, in one rename
            rewrite_csv_atomic(path, lambda row: int(row[0]) < start)
            self.file = open(path, "a", newline="")
            self.writer = csv.writer(self.file)
        else:
            self.file = open(path, "w", newline="")
            self.writer = csv.writer(self.file)
            self.writer.writerow(_csv_header(muscles))
        self.bar = None
        if progress:
            from tqdm.auto import tqdm

            desc = f"corner {cfg.corner}" if cfg.task == "reach" else cfg.task
            self.bar = tqdm(total=cfg.episodes, initial=start, unit="episode", desc=desc)

    @property
    def full(self) -> bool:
        return self.episodes >= self.cfg.episodes

    def add(self, env_index: int, info: dict, logger) -> None:
        """One finished episode (``info``: SB3's per-env info of its last step, see
        :func:`~warpworm.task.sb3.sb3_infos`)."""
        row = [
            self.episodes,
            int(env_index),
            f"{info['reward']:.17g}",
            f"{info['distance']:.17g}",
            int(info.get("success_tier", 0)),
            int(info["unstable"]),
        ]
        for key in ("lambda", "activation", "strain", "force"):
            row += [f"{v:.17g}" for v in np.asarray(info[key])]
        self.writer.writerow(row)
        self.episodes += 1
        self.rewards.append(float(info["reward"]))
        logger.record_mean("episode/reward", float(info["reward"]))
        if np.isfinite(info["distance"]):
            logger.record_mean("episode/distance_mm", 1e3 * float(info["distance"]))
        if "success_tier" in info:
            logger.record_mean("episode/success", float(info["success_tier"] == 2))
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(reward50=f"{np.mean(self.rewards[-50:]):.3f}")

    def checkpoint_if_due(self, run_dir: Path, env, save_learner) -> None:
        """At a rollout boundary, ``checkpoint_every`` episodes after the last checkpoint: the
        learner's files (``save_learner(stem)``), the CSV flushed, then ``ckpt_<n>.npz`` with the
        env's state, written last because it marks the checkpoint complete."""
        if self.episodes - self.last_ckpt < self.cfg.checkpoint_every:
            return
        stem = run_dir / "checkpoints" / f"ckpt_{self.episodes:07d}"
        save_learner(stem)
        self.file.flush()
        savez_atomic(stem.with_suffix(".npz"), env.get_state())
        self.last_ckpt = self.episodes

    def close(self) -> None:
        self.file.close()
        if self.bar is not None:
            self.bar.close()


class _Recorder:
    """Evaluation recordings every ``cfg.record_every`` episodes: one deterministic episode of worm 0
    with the current policy, in a separate env (the training env, its ceilings and its RNG are not
    touched), to ``recordings/episode_<n>.rrd`` (and ``.usdc``)."""

    def __init__(self, cfg: RunConfig, run_dir: Path, start: int):
        self.cfg, self.run_dir, self.last, self.env = cfg, run_dir, start, None

    def due(self, episodes: int) -> bool:
        return bool(self.cfg.record_every) and episodes - self.last >= self.cfg.record_every

    def record(self, train_env: WormReachVectorEnv, policy, episodes: int) -> None:
        from .recording import record_rollout

        cfg = self.cfg
        if self.env is None:
            self.env = task_env(dataclasses.replace(cfg, atrophy=False), num_envs=1, adaptive=False)
        now = train_env.get_state()
        self.env.set_state({k: now[k][:1] for k in ("ceilings", "prev_action", "capacity") if k in now})
        traj = record_rollout(
            self.env,
            policy,
            episodes=1,
            frame_stride=10,
            metadata=dict(run=str(self.run_dir), seed=cfg.seed, corner=cfg.corner, episode=episodes),
        )
        (self.run_dir / "recordings").mkdir(exist_ok=True)
        stem = self.run_dir / "recordings" / f"episode_{episodes:07d}"
        if "rrd" in cfg.record_formats:
            from .recording.rerun_export import write_rrd

            write_rrd(traj, stem.with_suffix(".rrd"))
        if "usd" in cfg.record_formats:
            from .recording.usd_export import write_usd

            write_usd(traj, stem.with_suffix(".usdc"))
        self.last = episodes


def train(cfg: RunConfig, run_dir: str | Path | None = None, *, resume: bool = False, progress: bool = True) -> dict:
    """Train (or resume) one PPO agent; returns the run summary (also in ``summary.json``).

    Holds ``run_dir``'s writer lock throughout (:func:`warpworm.rundir.writer_lock`). With
    ``resume``, ``cfg``'s experiment-defining settings must equal the stored ones
    (:func:`load_run_config` builds such a ``cfg`` from the changes a user gives)."""
    run_dir = Path(run_dir) if run_dir is not None else default_run_dir(cfg)
    if resume and not (run_dir / "run.json").exists():
        raise FileNotFoundError(f"--resume: no run in {run_dir} (run.json missing)")
    cfg.validate()  # before the folder is made or locked
    with writer_lock(run_dir, "warpworm train"):
        return _train_locked(cfg, run_dir, resume, progress)


def _train_locked(cfg: RunConfig, run_dir: Path, resume: bool, progress: bool) -> dict:
    import torch

    changed = {}
    if resume:
        stored = stored_run_config(run_dir)
        changed = check_resume(RunConfig, stored, dataclasses.asdict(cfg), run_dir)  # raises on another experiment
    elif (run_dir / "run.json").exists():
        raise FileExistsError(f"{run_dir} already holds a run; use --resume to continue it or another --out")
    cfg.validate()
    if cfg.torch_threads:
        torch.set_num_threads(int(cfg.torch_threads))
    t0 = time.perf_counter()
    env, venv = _make_env(cfg)
    ckpt, fell_back = _resume_point(run_dir, cfg) if resume else (None, {})
    # the checkpoint is read whole: from here on the run folder changes
    start = 0 if ckpt is None else ckpt.episodes
    (run_dir / "checkpoints").mkdir(exist_ok=True)
    write_text_atomic(run_dir / "run.json", json.dumps(dataclasses.asdict(cfg), indent=2))
    append_history(
        run_dir, "resume" if resume else "start", start, device=cfg.device, changed=changed, fell_back=fell_back
    )
    if ckpt is not None:
        env.set_state(
            {
                k: ckpt.env_state[k]
                for k in ("ceilings", "prev_action", "episodes_done", "capacity")
                if k in ckpt.env_state
            }
        )
    log = _EpisodeLog(cfg, run_dir, start, env.muscle_count, progress)
    learn = _learn_batched if cfg.learner == "batched" else _learn_sb3
    try:
        model, extra = learn(cfg, run_dir, env, venv, ckpt, log, _Recorder(cfg, run_dir, start))
        log.close()
        save_sb3_atomic(model, run_dir / "model.zip")
        if cfg.normalize:
            save_sb3_atomic(model.get_env(), run_dir / "vecnormalize.pkl")
        save_npy_atomic(run_dir / "ceilings.npy", env.ceilings)
        savez_atomic(run_dir / "final_state.npz", env.get_state())
        summary = summarize(run_dir)
        summary.update(
            wall_s=time.perf_counter() - t0, learner=cfg.learner, **extra, host=describe_host(str(env.device))
        )
        write_text_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
    except OSError as err:
        raise WriteFailed.of(err, run_dir, log.last_ckpt, "train") from err
    finally:
        log.close()
    return summary


def _learn_sb3(
    cfg: RunConfig, run_dir: Path, env, venv, ckpt: _Checkpoint | None, log: _EpisodeLog, recorder: _Recorder
):
    """SB3's ``PPO.learn`` on the run's env; returns (the model, {})."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    if ckpt is not None:
        if cfg.normalize:
            inner, venv = venv.venv, ckpt.vecnormalize
            venv.set_venv(inner)
        model = PPO.load(
            io.BytesIO(ckpt.model_zip), env=venv, device=cfg.policy_device, tensorboard_log=_tensorboard_dir(run_dir)
        )
        set_random_seed(cfg.seed + log.episodes)
    else:
        with warnings.catch_warnings():
            # SB3 warns that batch_size 64 is no factor of n_steps * n_envs (2 with the paper's n_steps=2
            # and one env): that is the paper's setting (SB3's defaults); each epoch is one mini-batch
            warnings.filterwarnings("ignore", message=_MINI_BATCH_WARNING, category=UserWarning)
            model = PPO(
                "MlpPolicy",
                venv,
                n_steps=cfg.n_steps,
                seed=cfg.seed,
                device=cfg.policy_device,
                tensorboard_log=_tensorboard_dir(run_dir),
                verbose=0,
            )

    def save_model(stem: Path) -> None:
        save_sb3_atomic(model, stem.with_suffix(".zip"))
        if cfg.normalize:
            save_sb3_atomic(model.get_env(), stem.with_suffix(".vecnormalize.pkl"))

    def policy(obs):
        venv_now = model.get_env()
        o = venv_now.normalize_obs(obs) if isinstance(venv_now, VecNormalize) else obs
        return model.predict(o, deterministic=True)[0]

    class _Callback(BaseCallback):
        def _on_rollout_start(self) -> None:
            log.checkpoint_if_due(run_dir, env, save_model)
            if recorder.due(log.episodes):
                recorder.record(env, policy, log.episodes)

        def _on_step(self) -> bool:
            infos, dones = self.locals["infos"], self.locals["dones"]
            for i in np.nonzero(dones)[0]:
                if log.full:
                    break
                log.add(int(i), infos[i], self.logger)
            return not log.full

    remaining = cfg.episodes - log.episodes
    total = model.num_timesteps + (remaining + cfg.n_steps * cfg.num_envs) * cfg.control_steps
    if remaining > 0:
        model.learn(
            total_timesteps=total,
            callback=_Callback(),
            reset_num_timesteps=ckpt is None,
            tb_log_name="ppo",
            progress_bar=False,
        )
    return model, {}


def _learn_batched(
    cfg: RunConfig, run_dir: Path, env, venv, ckpt: _Checkpoint | None, log: _EpisodeLog, recorder: _Recorder
):
    """The run's agent as a one-agent :class:`~warpworm.learners.BatchedPPO`, on the simulation's
    device when that is CUDA: SB3's ``learn`` loop step for step (the same transitions, stop,
    checkpoint and recording points). Returns (the agent as SB3's ``PPO``, the time split)."""
    from stable_baselines3.common.utils import configure_logger

    from .learners import BatchedPPO
    from .task.sb3 import sb3_infos
    from .timing import timed

    device = BatchedPPO.device_for(env.device)
    # SB3's learn(total_timesteps) from a fresh start sets the schedules' progress
    total = (cfg.episodes + cfg.n_steps) * cfg.control_steps
    learner = BatchedPPO(
        env.single_observation_space,
        env.single_action_space,
        [cfg.seed],
        device=device,
        total_timesteps=total,
        ppo_kwargs=dict(n_steps=cfg.n_steps),
    )
    if ckpt is not None:
        learner.load_state_dict(ckpt.learner_state)
        learner.total_timesteps = total
    # as SB3's learn resets SB3WormVecEnv: seeded by PPO(seed=...) at the start, unseeded after PPO.load
    obs, _ = env.reset(seed=cfg.seed if ckpt is None else None, options={"keep_muscles": True})
    learner.reset(obs)
    logger = configure_logger(0, _tensorboard_dir(run_dir), "batched", ckpt is None)
    timing = dict(simulate_s=0.0, learner_s=0.0, io_s=0.0)

    def save_learner(stem: Path) -> None:
        learner.save(stem.with_suffix(".pt"))
        save_sb3_atomic(learner.sb3_model(0), stem.with_suffix(".zip"))

    def after_update() -> None:
        """SB3's rollout start: checkpoint, recording, the TensorBoard scalars."""
        logger.record("train/n_updates", learner.n_updates)
        logger.dump(step=learner.num_timesteps)
        log.checkpoint_if_due(run_dir, env, save_learner)
        if recorder.due(log.episodes):
            model = learner.sb3_model(0)
            recorder.record(env, lambda o: model.predict(o, deterministic=True)[0], log.episodes)

    while not log.full:
        with timed(timing, "learner_s"):
            actions = learner.act().astype(np.float64)
        with timed(timing, "simulate_s"):
            obs, rew, term, trunc, infos = env.step(actions)
        dones = term | trunc
        if dones[0]:
            with timed(timing, "io_s"):
                log.add(0, sb3_infos(infos, term, trunc)[0], logger)
        if log.full:  # SB3's callback stops learn() here, before the transition is stored
            break
        with timed(timing, "learner_s"):
            updated = learner.observe(obs, rew, dones, timeouts=trunc & ~term, terminal_obs=infos.get("final_obs"))
        if updated:
            with timed(timing, "io_s"):
                after_update()
    logger.close()
    return learner.sb3_model(0), dict(timing, **learner.report())


def read_episodes(run_dir: str | Path) -> dict[str, np.ndarray]:
    """The run's episode record as arrays: scalars ``(E,)`` and per-muscle ``(E, muscles)``."""
    with open(Path(run_dir) / "episodes.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=np.float64).reshape(-1, len(rows[0]))
    out = {k: body[:, header.index(k)] for k in ("episode", "env", "reward", "distance_m", "success_tier", "unstable")}
    for prefix in ("lambda", "A", "strain", "force"):
        cols = [i for i, h in enumerate(header) if h.startswith(prefix + "_")]
        out[prefix] = body[:, cols]
    return out


def summarize(run_dir: str | Path) -> dict:
    """First/last-100 mean rewards, success rates and the best distance of a run."""
    ep = read_episodes(run_dir)
    r, d = ep["reward"], ep["distance_m"]
    k = min(100, len(r))
    finite = np.isfinite(d)
    crawl = stored_run_config(run_dir)["task"] == "crawl"
    out = dict(
        episodes=int(len(r)),
        first100_mean_reward=float(r[:k].mean()) if k else None,
        last100_mean_reward=float(r[-k:].mean()) if k else None,
        unstable_fraction=float(ep["unstable"].mean()) if k else None,
    )
    if crawl:  # distance travelled forward: the farther the better
        last = d[-k:][np.isfinite(d[-k:])]
        out.update(
            best_distance_mm=float(1e3 * d[finite].max()) if finite.any() else None,
            first100_mean_distance_mm=float(1e3 * np.nanmean(d[:k])) if k and finite[:k].any() else None,
            last100_mean_distance_mm=float(1e3 * last.mean()) if last.size else None,
        )
    else:  # distance to the target: the nearer the better
        out.update(
            last100_success_rate=float((ep["success_tier"][-k:] == 2).mean()) if k else None,
            best_distance_mm=float(1e3 * d[finite].min()) if finite.any() else None,
        )
    return out


def load_policy(run_dir: str | Path, *, device: str | None = None, adaptive: bool | None = None):
    """(env, policy, cfg) of a finished run: a fresh vector env with the run's settings and final
    ceilings / previous action, and ``policy(obs) -> actions`` (deterministic; observations
    normalised with the run's VecNormalize statistics when it used them)."""
    from stable_baselines3 import PPO

    run_dir = Path(run_dir)
    if not (run_dir / "model.zip").exists():
        raise FileNotFoundError(f"{run_dir}: no trained model (model.zip missing)")
    cfg = load_run_config(run_dir)
    env = task_env(cfg, adaptive=adaptive, device=device or cfg.device)
    final = np.load(run_dir / "final_state.npz", allow_pickle=False)
    env.set_state({k: final[k] for k in ("ceilings", "prev_action", "capacity") if k in final.files})
    model = PPO.load(str(run_dir / "model.zip"), device="cpu")
    norm = None
    if (run_dir / "vecnormalize.pkl").exists():
        with open(run_dir / "vecnormalize.pkl", "rb") as f:
            norm = pickle.load(f)

    def policy(obs):
        o = norm.normalize_obs(obs) if norm is not None else obs
        return model.predict(o, deterministic=True)[0]

    return env, policy, cfg


def evaluate(run_dir: str | Path, episodes: int = 20, *, device: str | None = None, deterministic: bool = True) -> dict:
    """Evaluate a trained run: its final policy at its final ceilings, adaptation off."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize

    run_dir = Path(run_dir)
    if not (run_dir / "run.json").exists() or not (run_dir / "model.zip").exists():
        raise FileNotFoundError(f"{run_dir}: not a finished warpworm run (run.json / model.zip missing)")
    cfg = RunConfig(**json.loads((run_dir / "run.json").read_text()))
    cfg = dataclasses.replace(cfg, device=device or cfg.device, adaptive=False, normalize=False)
    env, venv = _make_env(cfg)
    lam = np.load(run_dir / "ceilings.npy", allow_pickle=False)
    final = np.load(run_dir / "final_state.npz", allow_pickle=False)
    env.set_state({"ceilings": lam, **{k: final[k] for k in ("prev_action", "capacity") if k in final.files}})
    if (run_dir / "vecnormalize.pkl").exists():
        venv = VecNormalize.load(str(run_dir / "vecnormalize.pkl"), venv)
        venv.training, venv.norm_reward = False, False
    model = PPO.load(str(run_dir / "model.zip"), env=venv, device="cpu")
    distances, tiers = [], []

    def grab(local, _globals):
        if local["done"]:
            info = local["info"]
            distances.append(info.get("distance", np.nan))
            tiers.append(info.get("success_tier", 0))

    rewards, _ = evaluate_policy(
        model, venv, n_eval_episodes=episodes, deterministic=deterministic, return_episode_rewards=True, callback=grab
    )
    d = np.asarray(distances, dtype=float)
    return dict(
        episodes=len(rewards),
        mean_reward=float(np.mean(rewards)),
        std_reward=float(np.std(rewards)),
        mean_distance_mm=float(1e3 * np.nanmean(d)),
        success_rate=float(np.mean(np.asarray(tiers) == 2)),
        ceilings_mean=float(lam.mean()),
    )


__all__ = [
    "RunConfig",
    "default_run_dir",
    "evaluate",
    "load_policy",
    "load_run_config",
    "read_episodes",
    "summarize",
    "train",
]
