"""``warpworm study``: the paper's 80-agent experiment -- 8 corners x {adaptive, non-adaptive} x 5
seeds, one SB3 PPO agent per worm -- with ALL worms in one batched simulation, in lockstep.

Learners (``learner``):

- ``"sb3"`` (the reference): this process (the hub) owns the simulation
  (:class:`~warpworm.task.WormReachVectorEnv` over every agent's worm); ``workers`` agent processes
  (:mod:`.agents`) own the PPO agents, each SB3's own ``model.learn``, and run their updates in
  parallel. Each tick the hub gathers one action per agent, steps all worms at once and sends every
  agent its observation, reward and episode record.
- ``"batched"``: the same agents as one :class:`~warpworm.learners.BatchedPPO` in the hub process
  (on the study's CUDA device when it runs on CUDA, else the CPU): every agent keeps its own
  parameters, Adam state, buffer and random streams, and its PPO is SB3's update for update; the
  forward passes and updates of all agents are batched tensor ops, so no worker processes.

Run directory:

- ``study.json``        -- settings and the agent table (agent, corner, adaptive, seed);
- ``worm.toml``         -- the worm config of a study run with ``worm_config`` (its copy; absent
  for the bundled worm);
- ``results/part-<a>-<b>.parquet`` -- episodes [a, b) of every agent, columnar (pyarrow):
  episode, agent, corner, adaptive, seed, reward, distance_m, success_tier, unstable, and per
  muscle A, lambda [Pa], force [Pa], strain (fixed-size lists of float32, one per muscle: 42 for
  the bundled worm);
- ``agents/agent<id>_ep<n>.zip`` -- each agent's PPO (policy + optimiser) at checkpoint n
  (``sb3``), ``agents/batched_ep<n>.pt`` -- every agent's stacked parameters, Adam state, buffers,
  counters and random streams at checkpoint n (``batched``, written atomically);
  ``agent<id>_final.zip`` -- each agent's final PPO (both learners; SB3's ``PPO.load`` reads it);
- ``hub/state_<n>.npz`` -- ceilings and previous actions at checkpoint n; ``hub/complete_<n>``
  marks a checkpoint whose every file is written;
- ``hub/progress.jsonl`` -- one line per written result part: episode reached, seconds since this
  run (or resumed segment) started and where they went, so a stopped study still tells its rate
  (:func:`study_timing`);
- ``summary.json``       -- counts, the learner and where the wall time went: ``simulate_s``
  (stepping the worms), ``agents_s`` (the learners: waiting for the SB3 worker processes, or the
  batched learner's acting and updates), ``io_s`` (results, checkpoints); and ``host``, the machine
  this segment ran on (:func:`warpworm.host.describe_host`: CPU model, GPU, package versions).

- ``history.jsonl``      -- one line per start and resume (time, host, PID, device, changed settings);
- ``.warpworm.lock``     -- the writer lock: one process writes a study folder at a time
  (:mod:`warpworm.rundir.lock`).

``--resume`` continues the same experiment (:mod:`warpworm.rundir.resume`: only the episodes, the
checkpoint interval, the devices and the worker count may change) from the newest complete
checkpoint that reads whole -- its hub state, every agent's file and every result part before it:
result parts beyond it are dropped and every agent and worm continues from there, so each (agent,
episode) appears exactly once. (``sb3`` agents reload their PPO and are reseeded with seed +
episode; ``batched`` agents restore their random streams, so a resumed batched study goes on as if
it had not stopped.) A checkpoint that does not read whole is passed over with a one-line note, its
files kept in ``unreadable/<episode>/``; nothing in the folder changes before the checkpoint resumed
from has been read.

Trust: the agents' ``*.zip`` files are SB3 pickles (loading them runs code; resume or replay only
studies you trust); everything else loads without pickle.
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing as mp
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..host import describe_host
from ..rundir import NoReadableCheckpoint, WriteFailed, writer_lock
from ..rundir.files import (
    Unreadable,
    atomic_output,
    newest_readable,
    read_npz,
    read_parquet,
    read_sb3_zip,
    read_torch,
    save_sb3_atomic,
    savez_atomic,
    set_aside,
    write_text_atomic,
)
from ..rundir.resume import append_history, check_resume

MUSCLE_COLUMNS = ("A", "lambda", "force", "strain")
LEARNERS = ("sb3", "batched")


@dataclass
class StudyConfig:
    """Settings of a study (defaults: the paper's)."""

    corners: list[int] = field(default_factory=lambda: list(range(1, 9)))
    adaptive: list[bool] = field(default_factory=lambda: [True, False])
    seeds: int = 5
    base_seed: int = 101
    episodes: int = 8500
    device: str = "cpu"
    dtype: str = "float32"
    workers: int = 0
    """Agent processes (0: one per CPU core, at most one per agent)."""
    checkpoint_every: int = 500
    episode_duration: float | None = None
    n_steps: int = 2
    policy_device: str = "cpu"
    agent_ids: list[int] | None = None
    """Run only these agents of the grid (global ids; a shard of a sharded study). None: all."""
    atrophy: bool = False
    """Atrophy from disuse between episodes for every worm (beyond the paper; see
    :mod:`warpworm.task.adaptation`)."""
    fatigue: bool = False
    """Muscle fatigue within and rest between episodes for every worm (beyond the paper; see
    :mod:`warpworm.fatigue`)."""
    worm_config: str | None = None
    """A worm config TOML for every worm (e.g. a pruned design of ``warpworm codesign``); None:
    the bundled ``assets/lattice_worm.toml``. The study keeps a copy as ``RUN_DIR/worm.toml``."""
    reward_distance_unit: float = 1.0
    """u [m] of the reward's distance term -(n / u)^2 (1 m: the paper's -n^2 in metres; see
    :func:`warpworm.task.reward.reach_reward`)."""
    learner: str = "sb3"
    """``"sb3"``: SB3's own PPO per agent in worker processes (the reference); ``"batched"``: all
    agents as one :class:`~warpworm.learners.BatchedPPO` in this process (SB3's PPO update for
    update, batched tensor ops)."""

    def all_agents(self) -> list[dict]:
        """The whole grid: corner x adaptive x seed, numbered in that order."""
        out = []
        for corner in self.corners:
            for adaptive in self.adaptive:
                for s in range(self.seeds):
                    out.append(
                        dict(agent=len(out), corner=int(corner), adaptive=bool(adaptive), seed=int(self.base_seed + s))
                    )
        return out

    def agents(self) -> list[dict]:
        """The agents this run simulates (all, or the shard's ``agent_ids``)."""
        grid = self.all_agents()
        return grid if self.agent_ids is None else [grid[i] for i in self.agent_ids]

    def validate(self) -> "StudyConfig":
        if not self.corners or any(not 1 <= c <= 8 for c in self.corners):
            raise ValueError(f"corners must be numbers 1..8, got {self.corners}")
        if self.seeds < 1 or self.episodes < 1:
            raise ValueError("seeds and episodes must be >= 1")
        if self.learner not in LEARNERS:
            raise ValueError(f"learner must be one of {', '.join(LEARNERS)}, got {self.learner!r}")
        if not (self.reward_distance_unit > 0 and math.isfinite(self.reward_distance_unit)):
            raise ValueError(f"reward_distance_unit must be a positive length [m], got {self.reward_distance_unit!r}")
        if self.checkpoint_every < 1 or self.checkpoint_every % self.n_steps:
            raise ValueError(
                f"checkpoint_every must be a positive multiple of n_steps={self.n_steps} "
                f"(checkpoints fall on PPO update boundaries), got {self.checkpoint_every}"
            )
        return self


def counted(n: int, one: str = "agent", many: str | None = None) -> str:
    """``n`` with its noun in the right number: "1 agent", "4 agents", "1 agent process"."""
    return f"{n} {one if n == 1 else (many or one + 's')}"


def _complete_checkpoints(run_dir: Path) -> list[int]:
    return sorted(int(p.name.split("_")[1]) for p in (run_dir / "hub").glob("complete_*"))


def _write_part(run_dir: Path, rows: dict, start: int, end: int) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not rows["episode"]:
        return
    cols = {}
    for k, v in rows.items():
        if k in MUSCLE_COLUMNS or k == "capacity":
            flat = np.asarray(v, dtype=np.float32)
            cols[k] = pa.FixedSizeListArray.from_arrays(pa.array(flat.reshape(-1)), flat.shape[1])
        else:
            cols[k] = pa.array(v)
    with atomic_output(run_dir / "results" / f"part-{start:07d}-{end:07d}.parquet") as tmp:
        pq.write_table(pa.table(cols), tmp)


def _log_progress(
    run_dir: Path,
    *,
    episode: int,
    cfg: "StudyConfig",
    agents: int,
    segment_start: int,
    setup_s: float,
    wall_s: float,
    timing: dict,
    echo: bool,
    previous: dict | None,
) -> dict:
    """Append one line to ``hub/progress.jsonl`` and return it; with ``echo`` also print it (headless
    logs), with the rate since the ``previous`` line and the ETA at that rate (on a segment's first
    line the rate includes the start-up: worker spawn, imports, first graph capture).

    ``setup_s``: seconds from the call to the first tick (building the batched env, Warp module
    load); ``wall_s`` and ``timing`` count from the first tick."""
    line = dict(
        episode=episode,
        episodes=cfg.episodes,
        agents=agents,
        segment_start=segment_start,
        setup_s=round(setup_s, 4),
        wall_s=round(wall_s, 4),
        **{k: round(v, 4) for k, v in timing.items()},
        unix_time=round(time.time(), 3),
    )
    with open(run_dir / "hub" / "progress.jsonl", "a") as f:
        f.write(json.dumps(line) + "\n")
    if echo:
        ref = previous or dict(episode=segment_start, wall_s=0.0, simulate_s=0.0, agents_s=0.0)
        ticks = max(episode - ref["episode"], 1)
        per_tick = (wall_s - ref["wall_s"]) / ticks
        print(
            f"study: episode {episode:,}/{cfg.episodes:,} ({counted(agents)}), {wall_s:.0f} s, {per_tick:.3f} s per "
            f"tick (simulation {(timing['simulate_s'] - ref['simulate_s']) / ticks:.3f}, learners "
            f"{(timing['agents_s'] - ref['agents_s']) / ticks:.3f}{'' if previous else '; incl. start-up'}), "
            f"ETA {per_tick * (cfg.episodes - episode) / 60:.1f} min",
            flush=True,
        )
    return line


def study_timing(run_dir: str | Path) -> dict | None:
    """Where a study's time went, from ``hub/progress.jsonl`` (None if it has none).

    Returns per segment (a run or a resumed continuation: its first episode, episodes run, wall
    seconds to its last written part, seconds to its first part -- start-up plus one part -- and
    its set-up before the first tick) and over all segments: ``s_per_tick`` (steady state: wall time
    between a segment's first and last part over the episodes between them; every agent does one
    episode per tick; ``rate_includes_startup`` is True when no segment wrote two parts and the rate
    is the first part's, start-up included: an upper bound), ``simulate_s_per_tick`` and
    ``agents_s_per_tick`` likewise, ``episodes_done`` (the episodes whose results are on disk: the
    end of the contiguous result parts from episode 0), ``episodes`` (the study's target) and
    ``full_run_estimate_s`` (the first segment's set-up and start-up plus ``s_per_tick`` times the
    target: an extrapolation, not a measurement, unless the study is complete -- then
    ``measured_wall_s`` is the sum over segments of set-up plus wall to the last written part)."""
    run_dir = Path(run_dir)
    path = run_dir / "hub" / "progress.jsonl"
    if not path.exists():
        return None
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    if not lines:
        return None
    segments: list[list[dict]] = []
    for ln in lines:
        if (
            not segments
            or ln["segment_start"] != segments[-1][0]["segment_start"]
            or ln["episode"] <= segments[-1][-1]["episode"]
        ):
            segments.append([])
        segments[-1].append(ln)
    seg_out, ticks, wall, sim, ag = [], 0, 0.0, 0.0, 0.0
    for seg in segments:
        first, last = seg[0], seg[-1]
        seg_out.append(
            dict(
                start=first["segment_start"],
                episodes=_ticks_of(last),
                wall_s=last["wall_s"],
                first_part_s=first["wall_s"],
                setup_s=first.get("setup_s", 0.0),
            )
        )
        if len(seg) > 1:
            ticks += last["episode"] - first["episode"]
            wall += last["wall_s"] - first["wall_s"]
            sim += last["simulate_s"] - first["simulate_s"]
            ag += last["agents_s"] - first["agents_s"]
    first_part = segments[0][0]
    includes_startup = not ticks
    if includes_startup:  # no segment wrote two parts: the first part's rate, start-up and all
        ticks = _ticks_of(first_part)
        wall, sim, ag = first_part["wall_s"], first_part["simulate_s"], first_part["agents_s"]
    target = lines[-1]["episodes"]
    done = _episodes_on_disk(run_dir)
    out = dict(agents=lines[-1]["agents"], episodes=target, episodes_done=done, segments=seg_out)
    if ticks > 0:
        per = wall / ticks
        startup = 0.0 if includes_startup else max(first_part["wall_s"] - per * _ticks_of(first_part), 0.0)
        setup = first_part.get("setup_s", 0.0)
        out.update(
            s_per_tick=per,
            rate_includes_startup=includes_startup,
            simulate_s_per_tick=sim / ticks,
            agents_s_per_tick=ag / ticks,
            setup_s=setup,
            startup_s=startup,
            full_run_estimate_s=setup + startup + per * target,
        )
    if done >= target:
        out["measured_wall_s"] = sum(s["setup_s"] + s["wall_s"] for s in seg_out)
    return out


def _ticks_of(line: dict) -> int:
    """Ticks from a progress line's segment start to its episode."""
    return line["episode"] - line["segment_start"]


def _episodes_on_disk(run_dir: Path) -> int:
    """Where the contiguous run of result parts from episode 0 ends (0 if there is none)."""
    end = 0
    for a, b, _ in _part_spans(run_dir):
        if a > end:
            break
        end = max(end, b)
    return end


def study_worm_config(cfg: StudyConfig, run_dir: Path, *, resume: bool = False):
    """The worm config of a study: None for the bundled worm, else the config read from
    ``cfg.worm_config``, or on ``resume`` from the study's copy ``RUN_DIR/worm.toml``
    (:func:`keep_worm_config` writes it). Reads only."""
    from ..worm import LatticeWormConfig

    kept = Path(run_dir) / "worm.toml"
    if resume and kept.exists():
        return LatticeWormConfig.from_toml(kept)
    if cfg.worm_config is None:
        return None
    return LatticeWormConfig.from_toml(cfg.worm_config)


def keep_worm_config(cfg: StudyConfig, run_dir: Path, *, resume: bool = False) -> None:
    """Copy the study's worm config file to ``RUN_DIR/worm.toml``: nothing for the bundled worm,
    where the copy is the file itself, or on ``resume`` where the study already keeps one."""
    import shutil

    kept = Path(run_dir) / "worm.toml"
    if cfg.worm_config is None or (kept.exists() and (resume or kept.samefile(cfg.worm_config))):
        return
    shutil.copyfile(cfg.worm_config, kept)


def result_parts(run_dir: str | Path) -> list[Path]:
    """The study's per-episode result files (its own parts, then its Ray shards'), sorted."""
    run_dir = Path(run_dir)
    return sorted(run_dir.glob("results/part-*.parquet")) + sorted(run_dir.glob("shards/*/results/part-*.parquet"))


def read_results(run_dir: str | Path):
    """All episodes of a study as one pyarrow Table, sorted by (agent, episode)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = result_parts(run_dir)
    if not parts:
        raise FileNotFoundError(f"{run_dir}: no results yet")
    table = pa.concat_tables([pq.read_table(p) for p in parts])
    return table.sort_by([("agent", "ascending"), ("episode", "ascending")])


def _new_rows(fatigue: bool = False) -> dict[str, list]:
    """Empty result columns; with ``fatigue`` also ``capacity`` (f per muscle at the episode's end)."""
    return {
        k: []
        for k in (
            "episode",
            "agent",
            "corner",
            "adaptive",
            "seed",
            "reward",
            "distance_m",
            "success_tier",
            "unstable",
            *MUSCLE_COLUMNS,
            *(("capacity",) if fatigue else ()),
        )
    }


def _append_rows(rows: dict, episode: int, agents: list[dict], rew: np.ndarray, final_info: dict) -> None:
    """One tick's episode records (one per agent) onto the columns of the next result part."""
    N = len(agents)
    rows["episode"] += [episode] * N
    for k in ("agent", "corner", "adaptive", "seed"):
        rows[k] += [a[k] for a in agents]
    rows["reward"] += rew.tolist()
    rows["distance_m"] += final_info["distance"].tolist()
    rows["success_tier"] += final_info["success_tier"].astype(int).tolist()
    rows["unstable"] += final_info["unstable"].tolist()
    for k, src in zip(MUSCLE_COLUMNS, ("activation", "lambda", "force", "strain")):
        rows[k] += list(np.asarray(final_info[src], dtype=np.float32))
    if "capacity" in rows:
        rows["capacity"] += list(np.asarray(final_info["capacity"], dtype=np.float32))


def stored_study_config(run_dir: str | Path) -> dict:
    """``run_dir/study.json``'s settings as a full dict (fields a study of an older warpworm lacks: their defaults)."""
    path = Path(run_dir) / "study.json"
    if not path.exists():
        raise FileNotFoundError(f"--resume: no study in {run_dir} (study.json missing)")
    return dataclasses.asdict(StudyConfig(**json.loads(path.read_text())["config"]))


def resume_study_config(run_dir: str | Path, **given) -> StudyConfig:
    """The settings of the study in ``run_dir`` with the changes ``given`` for a resume; a given
    experiment-defining setting that differs from the stored one raises
    :class:`~warpworm.rundir.ResumeMismatch` (:mod:`warpworm.rundir.resume`)."""
    stored = stored_study_config(run_dir)
    check_resume(StudyConfig, stored, given, Path(run_dir))
    return dataclasses.replace(StudyConfig(**stored), **given)


def resume_study(run_dir: str | Path, *, progress: bool = True, **given) -> dict:
    """Resume the study in ``run_dir`` with the changes ``given`` (e.g. ``episodes=...``); returns its summary."""
    return run_study(resume_study_config(run_dir, **given), run_dir, resume=True, progress=progress)


class _StudyCheckpoint:
    """A checkpoint of a study read whole: the hub's env state, and every agent's file checked
    (``sb3``: each zip's CRCs) or loaded (``batched``: the learner's state dict)."""

    def __init__(self, episodes: int, env_state: dict, learner_state: dict | None):
        self.episodes, self.env_state, self.learner_state = episodes, env_state, learner_state


def _checkpoint_files(run_dir: Path, n: int, cfg: StudyConfig, agents: list[dict]) -> list[Path]:
    files = [run_dir / "hub" / f"complete_{n:07d}", run_dir / "hub" / f"state_{n:07d}.npz"]
    if cfg.learner == "batched":
        return files + [run_dir / "agents" / f"batched_ep{n:07d}.pt"]
    return files + [run_dir / "agents" / f"agent{a['agent']:03d}_ep{n:07d}.zip" for a in agents]


def _read_study_checkpoint(
    run_dir: Path, n: int, cfg: StudyConfig, agents: list[dict], parts: dict
) -> _StudyCheckpoint:
    """Checkpoint ``n`` read whole, with the result parts of the episodes before it (``parts``: a
    cache of the parts already read); :class:`~warpworm.rundir.files.Unreadable` if anything is not."""
    state = read_npz(run_dir / "hub" / f"state_{n:07d}.npz")
    learner_state = None
    if cfg.learner == "batched":
        learner_state = read_torch(run_dir / "agents" / f"batched_ep{n:07d}.pt")
    else:
        for a in agents:
            read_sb3_zip(run_dir / "agents" / f"agent{a['agent']:03d}_ep{n:07d}.zip")
    covered = 0
    for a, b, path in _part_spans(run_dir):
        if b > n:
            if a < n:
                raise Unreadable(path, f"a result part that straddles checkpoint {n}")
            continue
        if a > covered:
            raise Unreadable(
                run_dir / "results" / f"part-{covered:07d}-{a:07d}.parquet",
                f"missing (episodes {covered}-{a - 1} of checkpoint {n} have no results)",
            )
        if path not in parts:
            parts[path] = read_parquet(path)
        covered = max(covered, b)
    if covered < n:
        raise Unreadable(
            run_dir / "results" / f"part-{covered:07d}-{n:07d}.parquet",
            f"missing (episodes {covered}-{n - 1} of checkpoint {n} have no results)",
        )
    return _StudyCheckpoint(n, state, learner_state)


def _part_spans(run_dir: Path) -> list[tuple[int, int, Path]]:
    """``(first, end, path)`` of the study's own result parts, in order."""
    spans = []
    for p in (run_dir / "results").glob("part-*.parquet"):
        try:
            a, b = (int(x) for x in p.stem.split("-")[1:3])
        except ValueError:
            continue
        spans.append((a, b, p))
    return sorted(spans)


def _study_resume_point(run_dir: Path, cfg: StudyConfig, agents: list[dict]) -> tuple[_StudyCheckpoint | None, dict]:
    """The newest complete checkpoint that reads whole (None if the study has none) and ``{episode:
    why}`` of newer ones passed over (their files moved to ``unreadable/<episode>/``, with a note).
    :class:`~warpworm.rundir.NoReadableCheckpoint` if there are checkpoints and none reads."""
    parts: dict = {}
    n, ckpt, bad = newest_readable(
        _complete_checkpoints(run_dir), lambda m: _read_study_checkpoint(run_dir, m, cfg, agents, parts)
    )
    if ckpt is None and bad:
        raise NoReadableCheckpoint(
            f"{run_dir}: no complete checkpoint can be read ({'; '.join(f'{m}: {e}' for m, e in bad)}); nothing "
            "was changed. Restore a good copy of the files named, or start a new study in another --out"
        )
    for m, _ in bad:
        set_aside(_checkpoint_files(run_dir, m, cfg, agents), run_dir / "unreadable" / f"{m:07d}")
    if bad:
        print(
            f"warpworm study: {run_dir}: {'; '.join(f'checkpoint {m} cannot be read ({e})' for m, e in bad)}; "
            f"resuming from {'checkpoint ' + str(n) if n is not None else 'the start'}; the unreadable files are "
            f"kept in {run_dir}/unreadable/",
            file=sys.stderr,
            flush=True,
        )
    return ckpt, {str(m): str(e) for m, e in bad}


def run_study(cfg: StudyConfig, run_dir: str | Path, *, resume: bool = False, progress: bool = True) -> dict:
    """Run (or resume) a study; returns its summary.

    Holds ``run_dir``'s writer lock throughout (:func:`warpworm.rundir.writer_lock`). With
    ``resume``, ``cfg``'s experiment-defining settings must equal the stored ones
    (:func:`resume_study` / :func:`resume_study_config` build such a ``cfg`` from the changes given)."""
    t_call = time.perf_counter()
    run_dir = Path(run_dir)
    if resume and not (run_dir / "study.json").exists():
        raise FileNotFoundError(f"--resume: no study in {run_dir} (study.json missing)")
    cfg.validate()
    with writer_lock(run_dir, "warpworm study"):
        return _run_study_locked(cfg, run_dir, resume, progress, t_call)


def _run_study_locked(cfg: StudyConfig, run_dir: Path, resume: bool, progress: bool, t_call: float) -> dict:
    from ..task import WormReachVectorEnv

    changed = {}
    if resume:
        stored = stored_study_config(run_dir)
        changed = check_resume(StudyConfig, stored, dataclasses.asdict(cfg), run_dir)  # raises on another experiment
    elif (run_dir / "study.json").exists():
        raise FileExistsError(f"{run_dir} already holds a study; use --resume or another --out")
    agents = cfg.agents()
    N = len(agents)
    worm_config = study_worm_config(cfg, run_dir, resume=resume)
    env = WormReachVectorEnv(
        N,
        targets=[a["corner"] for a in agents],
        adaptive=[a["adaptive"] for a in agents],
        device=cfg.device,
        dtype=cfg.dtype,
        episode_duration=cfg.episode_duration,
        seed=cfg.base_seed,
        atrophy=cfg.atrophy,
        fatigue=cfg.fatigue,
        config=worm_config,
        reward_distance_unit=cfg.reward_distance_unit,
    )
    ckpt, fell_back = _study_resume_point(run_dir, cfg, agents) if resume else (None, {})
    # the checkpoint is read whole: from here on the study folder changes
    start = 0 if ckpt is None else ckpt.episodes
    for sub in ("results", "agents", "hub"):
        (run_dir / sub).mkdir(parents=True, exist_ok=True)
    keep_worm_config(cfg, run_dir, resume=resume)
    write_text_atomic(
        run_dir / "study.json",
        json.dumps(dict(config=dataclasses.asdict(cfg), learner=cfg.learner, agents=agents), indent=2),
    )
    append_history(
        run_dir, "resume" if resume else "start", start, device=cfg.device, changed=changed, fell_back=fell_back
    )
    if ckpt is not None:
        env.set_state(ckpt.env_state)  # what env.get_state() saved, capacities included
    for a, _, part in _part_spans(run_dir):
        if a >= start:
            part.unlink()  # episodes past the checkpoint are run again
    obs, _ = env.reset(options={"keep_muscles": True})
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=N * cfg.episodes, initial=N * start, unit="episode", desc=f"study ({counted(N)})", smoothing=0.05
        )
    run = _run_batched if cfg.learner == "batched" else _run_sb3_workers
    try:
        timing, extra = run(
            cfg, run_dir, env, agents, obs, start, bar, t_call, None if ckpt is None else ckpt.learner_state
        )
        savez_atomic(run_dir / "hub" / "final_state.npz", env.get_state())
        summary = dict(
            agents=N,
            episodes=cfg.episodes,
            started_at_episode=start,
            learner=cfg.learner,
            **extra,
            setup_s=timing.pop("setup_s"),
            wall_s=timing.pop("wall_s"),
            **timing,
            device=str(env.device),
            host=describe_host(str(env.device)),
        )
        write_text_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
    except OSError as err:
        done = _complete_checkpoints(run_dir)
        raise WriteFailed.of(err, run_dir, done[-1] if done else None, "study") from err
    finally:
        if bar is not None:
            bar.close()
    return summary


class _Parts:
    """The hub's bookkeeping shared by both learners: result rows, parts, the progress log."""

    def __init__(self, cfg: StudyConfig, run_dir: Path, agents: list[dict], start: int, bar, t_call: float):
        self.cfg, self.run_dir, self.agents, self.start, self.bar = cfg, run_dir, agents, start, bar
        self.rows = _new_rows(cfg.fatigue)
        self.timing = dict(simulate_s=0.0, agents_s=0.0, io_s=0.0)
        self.part_start, self.logged = start, None
        self.t_start = time.perf_counter()
        self.setup_s = self.t_start - t_call

    def record(self, episode: int, rew: np.ndarray, final_info: dict, t0: float) -> bool:
        """Append tick ``episode``'s records; at a checkpoint or the end write the part and the
        progress line. Returns True when a checkpoint falls after this tick (not at the end)."""
        _append_rows(self.rows, episode, self.agents, rew, final_info)
        n = episode + 1
        if self.bar is not None:
            self.bar.update(len(self.agents))
        if n % self.cfg.checkpoint_every and n != self.cfg.episodes:
            return False
        _write_part(self.run_dir, self.rows, self.part_start, n)
        now = time.perf_counter()
        self.logged = _log_progress(
            self.run_dir,
            episode=n,
            cfg=self.cfg,
            agents=len(self.agents),
            segment_start=self.start,
            setup_s=self.setup_s,
            wall_s=now - self.t_start,
            timing=dict(self.timing, io_s=self.timing["io_s"] + now - t0),
            echo=self.bar is None,
            previous=self.logged,
        )
        self.rows = _new_rows(self.cfg.fatigue)
        self.part_start = n
        return n < self.cfg.episodes

    def finish(self) -> dict:
        return dict(self.timing, setup_s=self.setup_s, wall_s=time.perf_counter() - self.t_start)


def _run_sb3_workers(cfg, run_dir, env, agents, obs, start, bar, t_call, learner_state=None):
    """The ``sb3`` learner: SB3 PPO agents in worker processes (:mod:`.agents`), in lockstep."""
    from ..task.sb3 import sb3_infos
    from .agents import worker_main

    N = len(agents)
    workers = cfg.workers or max(1, min(os.cpu_count() or 1, N))
    workers = min(workers, N)
    groups = [list(range(w, N, workers)) for w in range(workers)]
    ctx = mp.get_context("spawn")
    conns, procs = [], []
    for g in groups:
        parent, child = ctx.Pipe()
        p = ctx.Process(
            target=worker_main,
            daemon=True,
            args=(
                child,
                [agents[i] for i in g],
                obs.shape[1],
                env.muscle_count,
                {agents[i]["agent"]: obs[i] for i in g},
                str(run_dir),
                cfg.episodes,
                start,
                cfg.checkpoint_every,
                cfg.n_steps,
                cfg.policy_device,
            ),
        )
        p.start()
        child.close()
        conns.append(parent)
        procs.append(p)
    parts = _Parts(cfg, run_dir, agents, start, bar, t_call)
    timing = parts.timing
    episode, pending = start, {}
    local = {a["agent"]: i for i, a in enumerate(agents)}
    try:
        while True:
            t0 = time.perf_counter()
            actions = np.zeros((N, env.muscle_count))
            got, finished = 0, 0
            saved_by: dict[int, int] = {}
            for c in conns:
                kind, acts, saved = c.recv()
                saved_by.update(saved)
                if kind == "error":
                    _raise_worker_error(acts)
                if kind == "done":
                    finished += 1
                    continue
                for aid, a in acts.items():
                    actions[local[aid]] = a
                    got += 1
            timing["agents_s"] += time.perf_counter() - t0
            for n in sorted(pending):
                if len(saved_by) == N and min(saved_by.values()) >= n:
                    write_text_atomic(run_dir / "hub" / f"complete_{n:07d}", json.dumps(dict(episode=n)))
                    del pending[n]
            if finished == len(conns):
                break
            if got != N:
                raise RuntimeError(f"lockstep broken: {got} of {N} agents acted this tick")
            t0 = time.perf_counter()
            obs, rew, term, trunc, infos = env.step(actions)
            timing["simulate_s"] += time.perf_counter() - t0
            per_agent = sb3_infos(infos, term, trunc)
            for c, g in zip(conns, groups):
                c.send(
                    (
                        "results",
                        {
                            agents[i]["agent"]: (obs[i], float(rew[i]), bool(term[i] or trunc[i]), per_agent[i])
                            for i in g
                        },
                    )
                )
            t0 = time.perf_counter()
            if parts.record(episode, rew, infos["final_info"], t0):
                savez_atomic(run_dir / "hub" / f"state_{episode + 1:07d}.npz", env.get_state())
                pending[episode + 1] = True
            episode += 1
            timing["io_s"] += time.perf_counter() - t0
    finally:
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()
    return parts.finish(), dict(workers=workers)


def _raise_worker_error(errors: list) -> None:
    """An agent worker's failure on the hub: a failed write (``("OSError", errno, text)``) as
    :class:`OSError`, so the study reports it as a write that failed; anything else as a bug."""
    for err in errors:
        if isinstance(err, tuple) and err[0] == "OSError":
            raise OSError(err[1], err[2])
    raise RuntimeError(f"an agent worker failed: {errors}")


def _run_batched(cfg, run_dir, env, agents, obs, start, bar, t_call, learner_state=None):
    """The ``batched`` learner: every agent's SB3 PPO as one :class:`~warpworm.learners.BatchedPPO`
    in this process, stepping with the simulation in lockstep (the same transitions, the same
    stop and checkpoint points as the ``sb3`` workers' ``model.learn``)."""
    import torch

    from ..learners import BatchedPPO

    device = BatchedPPO.device_for(env.device)
    threads = torch.get_num_threads()
    # one torch thread, as in the SB3 workers: the agents' ops are small, and torch's thread pool
    # waiting on cores the simulation holds makes every op a scheduler time slice
    torch.set_num_threads(1)
    try:
        return _batched_loop(cfg, run_dir, env, agents, obs, start, bar, t_call, device, learner_state)
    finally:
        torch.set_num_threads(threads)


def _batched_loop(cfg, run_dir, env, agents, obs, start, bar, t_call, device, learner_state):
    from ..learners import BatchedPPO
    from ..timing import timed
    from .agents import _spaces

    obs_space, act_space = _spaces(obs.shape[1], env.muscle_count)
    ckpt_dir = run_dir / "agents"
    # SB3's learn(total_timesteps=episodes + n_steps) from a fresh start sets the schedules' progress
    learner = BatchedPPO(
        obs_space,
        act_space,
        [a["seed"] for a in agents],
        device=device,
        total_timesteps=cfg.episodes + cfg.n_steps,
        ppo_kwargs=dict(n_steps=cfg.n_steps),
    )
    if start:
        learner.load_state_dict(learner_state)
        learner.total_timesteps = cfg.episodes + cfg.n_steps
    learner.reset(obs)
    parts = _Parts(cfg, run_dir, agents, start, bar, t_call)
    timing = parts.timing
    for episode in range(start, cfg.episodes):
        with timed(timing, "agents_s"):
            actions = learner.act().astype(np.float64)
        with timed(timing, "simulate_s"):
            obs, rew, term, trunc, infos = env.step(actions)
        if episode + 1 < cfg.episodes:  # SB3's callback stops learn() at the last episode, before storing it
            with timed(timing, "agents_s"):
                learner.observe(obs, rew, term | trunc, timeouts=trunc & ~term, terminal_obs=infos.get("final_obs"))
        t0 = time.perf_counter()
        if parts.record(episode, rew, infos["final_info"], t0):
            n = episode + 1
            learner.save(ckpt_dir / f"batched_ep{n:07d}.pt")
            savez_atomic(run_dir / "hub" / f"state_{n:07d}.npz", env.get_state())
            write_text_atomic(run_dir / "hub" / f"complete_{n:07d}", json.dumps(dict(episode=n)))
        timing["io_s"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    learner.save(ckpt_dir / "batched_final.pt")
    for i, a in enumerate(agents):
        save_sb3_atomic(learner.sb3_model(i), ckpt_dir / f"agent{a['agent']:03d}_final.zip")
    timing["io_s"] += time.perf_counter() - t0
    return parts.finish(), dict(workers=0, **learner.report())
