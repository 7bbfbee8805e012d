"""``warpworm study --task crawl``: adaptive vs fixed muscles over seeds on the crawl task.

Each agent its own run; corners do not apply. The reach study (:mod:`.runner`) steps every agent's
worm in one batched lockstep simulation of one-action episodes; the crawl task's episodes are K
actions long (:class:`~warpworm.task.crawl_env.WormCrawlVectorEnv`, ``warpworm/LatticeWormCrawl-v0``),
so here each agent is one :func:`warpworm.training.train` run of its own --
``RunConfig(task="crawl", adaptive=..., seed=..., num_envs=1, ...)`` -- and the runs go one after
another in this process, in the order of the agent table: seed by seed, each seed's modes together
(adaptive, then fixed), so a study stopped part-way has both modes of its first seeds.

Study folder (``OUT``, default ``runs/study-crawl``):

- ``study.json``     -- ``task: "crawl"``, the settings (:class:`CrawlStudyConfig`) and the agent
  table (agent, name, adaptive, seed, run);
- ``agents/<adaptive|fixed>-seed<s>/`` -- each agent's run folder, as ``warpworm train`` writes it
  (``run.json``, ``episodes.csv``, checkpoints, ``model.zip``, ``summary.json``; see
  :mod:`warpworm.training`);
- ``results.md``     -- per mode and per agent: the end distance (the mean distance crawled
  forward per episode over the agent's last 100 episodes [mm], unstable episodes left out), the
  episodes to half of it (the first episode at which the agent's rolling-50 mean distance reaches
  half its end distance; defined where the end distance is positive), mean +- sd over seeds (sd:
  over the seeds, ddof 0), the unstable fraction and the ceilings at the end;
- ``summary.json``   -- the same numbers, the settings, wall times (this call's, and each agent's
  last run or resume, from its own ``summary.json``) and ``host`` (:func:`warpworm.host.describe_host`);
- ``distance_per_episode.png`` -- rolling-50 mean distance per episode [mm], mean +- 1 sd over
  seeds per mode (unstable episodes excluded);
- ``ceilings.png``   -- mean lambda / lambda_0 over the muscles per episode, mean +- 1 sd over seeds
  per mode (the runs' ``episodes.csv`` lambda columns);
- ``history.jsonl``  -- one line per start and resume of the study;
- ``.warpworm.lock`` -- the writer lock, held for the whole study (each agent's run folder has its
  own, held while that agent trains).

``--resume`` (``resume=True``) continues the same study: the experiment-defining settings
(:data:`EXPERIMENT`) must equal the stored ones; the episodes, the device and the checkpoint
interval may change (:data:`CHANGEABLE`). Finished agents -- those whose ``summary.json`` counts at
least the study's episodes -- are skipped; an agent with a run folder and no such summary is
resumed with ``train(cfg, run_dir, resume=True)`` and the same ``cfg`` (from its newest readable
checkpoint, as ``warpworm train --resume`` does); an agent not yet started starts.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import socket
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..rundir import ResumeMismatch, WriteFailed, writer_lock
from ..rundir.files import atomic_output, write_text_atomic

TASK = "crawl"
DEFAULT_OUT = "runs/study-crawl"
WINDOW = 50
"""Episodes of the rolling mean (as the reach study's figures)."""
END_EPISODES = 100
"""Episodes at the end of each agent's run whose mean distance is its end distance."""
MODES = {"both": [True, False], "adaptive": [True], "fixed": [False]}
COLOURS = {True: "#d62728", False: "#1f77b4"}
FILES = ("results.md", "summary.json", "distance_per_episode.png", "ceilings.png")

EXPERIMENT = (
    "seeds",
    "base_seed",
    "adaptive",
    "dtype",
    "learner",
    "episode_duration",
    "control_steps",
    "n_steps",
    "num_envs",
)
"""Settings of a crawl study that a resume keeps."""
CHANGEABLE = ("episodes", "device", "checkpoint_every", "workers")
"""Settings of a crawl study that a resume may change."""
_FLAGS = dict(
    seeds="--seeds",
    base_seed="--first-seed",
    adaptive="--modes",
    dtype="--dtype",
    learner="--learner",
    episode_duration="--episode-duration",
    control_steps="control_steps",
    n_steps="n_steps",
    episodes="--episodes",
    device="--device",
    checkpoint_every="--checkpoint-every",
    num_envs="--num-envs",
    workers="--workers",
)
REACH_ONLY = dict(
    corners="--corners",
    atrophy="--atrophy/--no-atrophy",
    fatigue="--fatigue/--no-fatigue",
    worm_config="--worm-config",
    reward_distance_unit="--reward-distance-unit",
    ray_address="--ray-address",
    shards="--shards",
)
"""``warpworm study`` flags (argparse dest) of the reach study that ``--task crawl`` refuses."""


def mode_name(adaptive: bool) -> str:
    return "adaptive" if adaptive else "fixed"


def _modes(modes) -> list[bool]:
    """``"both"`` / ``"adaptive"`` / ``"fixed"`` or a sequence of booleans, as the list of modes."""
    if isinstance(modes, str):
        if modes not in MODES:
            raise ValueError(f"modes must be one of {', '.join(MODES)}, got {modes!r}")
        return list(MODES[modes])
    out = [bool(m) for m in modes]
    if not out or len(set(out)) != len(out):
        raise ValueError(f"modes must be adaptive, fixed or both, each once, got {modes!r}")
    return sorted(out, reverse=True)


def _modes_word(adaptive: list[bool]) -> str:
    return next((k for k, v in MODES.items() if v == list(adaptive)), str(adaptive))


@dataclass
class CrawlStudyConfig:
    """Settings of a crawl study (``None``: the crawl task's default, :data:`warpworm.training.TASK_DEFAULTS`)."""

    seeds: int = 3
    base_seed: int = 101
    adaptive: list[bool] = field(default_factory=lambda: [True, False])
    episodes: int | None = None
    """Episodes per agent (default 3,000: ``TASK_DEFAULTS["crawl"]["episodes"]``)."""
    device: str = "cpu"
    dtype: str = "float32"
    learner: str = "sb3"
    """Each agent's learner: ``"sb3"`` (SB3's ``PPO.learn``) or ``"batched"`` (one-agent BatchedPPO)."""
    episode_duration: float | None = None
    control_steps: int | None = None
    n_steps: int | None = None
    checkpoint_every: int = 500
    num_envs: int = 1
    """Worms per agent, each with its own muscles (adaptation per worm); the agent's PPO learns from
    all of them, and its episodes count over all (as ``warpworm train --num-envs``)."""
    workers: int = 1
    """Agent runs at the same time, each in its own process (1: one after another here)."""

    def __post_init__(self) -> None:
        from ..training import TASK_DEFAULTS

        if self.episodes is None:
            self.episodes = int(TASK_DEFAULTS[TASK]["episodes"])
        self.adaptive = _modes(self.adaptive)

    def validate(self) -> "CrawlStudyConfig":
        from ..training import LEARNERS

        for name in ("seeds", "episodes", "checkpoint_every", "num_envs", "workers"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.base_seed < 0:
            raise ValueError(f"the first seed must be >= 0, got {self.base_seed}")
        if self.learner not in LEARNERS:
            raise ValueError(f"learner must be one of {', '.join(LEARNERS)}, got {self.learner!r}")
        for name in ("control_steps", "n_steps"):
            if getattr(self, name) is not None and int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.episode_duration is not None and not self.episode_duration > 0:
            raise ValueError(f"episode_duration must be positive [s], got {self.episode_duration}")
        return self

    def agents(self) -> list[dict]:
        """The agent table: seed by seed, each seed's modes in turn (adaptive first)."""
        out = []
        for s in range(self.seeds):
            seed = int(self.base_seed + s)
            for adaptive in self.adaptive:
                name = f"{mode_name(adaptive)}-seed{seed}"
                out.append(dict(agent=len(out), name=name, adaptive=bool(adaptive), seed=seed, run=f"agents/{name}"))
        return out

    def run_config(self, agent: dict):
        """The :class:`~warpworm.training.RunConfig` of one agent's run."""
        from ..training import RunConfig

        return RunConfig(
            task=TASK,
            adaptive=bool(agent["adaptive"]),
            seed=int(agent["seed"]),
            episodes=int(self.episodes),
            num_envs=int(self.num_envs),
            device=self.device,
            dtype=self.dtype,
            learner=self.learner,
            episode_duration=self.episode_duration,
            control_steps=self.control_steps,
            n_steps=self.n_steps,
            checkpoint_every=int(self.checkpoint_every),
        )


# --- the study folder ---------------------------------------------------------------------------


def read_study_json(out: str | Path) -> dict | None:
    """``OUT/study.json`` as a dict (None where there is none or it does not read)."""
    path = Path(out) / "study.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def is_crawl_study(out: str | Path) -> bool:
    info = read_study_json(out)
    return isinstance(info, dict) and info.get("task") == TASK


def stored_crawl_config(out: str | Path) -> dict:
    """The settings of the crawl study in ``out`` as a full dict."""
    info = read_study_json(out)
    if info is None:
        raise FileNotFoundError(f"--resume: no study in {out} (study.json missing or unreadable)")
    if info.get("task") != TASK:
        raise ValueError(
            f"--resume --task crawl: {out} holds a reach study, not a crawl study; leave out --task crawl "
            "to continue it, or give the --out of a crawl study"
        )
    return dataclasses.asdict(CrawlStudyConfig(**info["config"]))


def _words(name: str, value) -> str:
    if name == "adaptive":
        return f"--modes {_modes_word(value)}"
    return f"{_FLAGS.get(name, name)} {value}"


def _same(stored, given) -> bool:
    if stored == given:
        return True
    numbers = (int, float)
    if isinstance(stored, numbers) and isinstance(given, numbers) and not isinstance(stored, bool):
        return float(stored) == float(given)
    return False


def check_crawl_resume(stored: dict, given: dict, out: str | Path) -> dict:
    """The changes ``given`` (field -> value: only what was given) makes to the ``stored`` settings:
    ``{field: (stored, given)}`` of the changeable ones that differ. Raises
    :class:`~warpworm.rundir.ResumeMismatch` naming each experiment-defining setting that differs."""
    given = dict(given)
    if "adaptive" in given:
        given["adaptive"] = _modes(given["adaptive"])
    unknown = sorted(set(given) - set(EXPERIMENT) - set(CHANGEABLE))
    if unknown:
        raise ValueError(f"CrawlStudyConfig has no field {', '.join(unknown)}")
    wrong = [
        f"{_words(n, given[n])} (the study has {_words(n, stored.get(n))})"
        for n in EXPERIMENT
        if n in given and not _same(stored.get(n), given[n])
    ]
    if wrong:
        raise ResumeMismatch(
            f"--resume continues the same experiment, and {out} was started with other settings: "
            f"{'; '.join(wrong)}. Leave these flags out to continue it (only "
            f"{', '.join(_FLAGS[n] for n in CHANGEABLE)} may change on a resume), or start a new study in another --out"
        )
    return {n: (stored.get(n), given[n]) for n in CHANGEABLE if n in given and not _same(stored.get(n), given[n])}


def agent_status(run_dir: Path, episodes: int) -> str:
    """``"finished"`` (its ``summary.json`` counts at least ``episodes``), ``"interrupted"`` (a run
    folder with ``run.json`` and no such summary) or ``"new"``."""
    try:
        done = int(json.loads((run_dir / "summary.json").read_text())["episodes"])
    except (OSError, ValueError, KeyError, TypeError):
        done = -1
    if done >= episodes:
        return "finished"
    return "interrupted" if (run_dir / "run.json").exists() else "new"


def _history(out: Path, event: str, cfg: CrawlStudyConfig, changed: dict, finished: list[str]) -> None:
    line = dict(
        event=event,
        time=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        host=socket.gethostname(),
        pid=os.getpid(),
        device=str(cfg.device),
        agents_finished=finished,
    )
    if changed:
        line["changed"] = {k: list(v) for k, v in changed.items()}
    with open(out / "history.jsonl", "a") as f:
        f.write(json.dumps(line) + "\n")


def run_crawl_study(
    out: str | Path = DEFAULT_OUT,
    *,
    seeds: int | None = None,
    first_seed: int | None = None,
    modes=None,
    episodes: int | None = None,
    device: str | None = None,
    dtype: str | None = None,
    learner: str | None = None,
    progress: bool = True,
    resume: bool = False,
    episode_duration: float | None = None,
    control_steps: int | None = None,
    n_steps: int | None = None,
    checkpoint_every: int | None = None,
    num_envs: int | None = None,
    workers: int | None = None,
) -> dict:
    """Run (or ``resume``) a crawl study in ``out``; returns its summary (also ``OUT/summary.json``).

    Each agent its own run; corners do not apply: one :func:`warpworm.training.train` per (seed,
    mode), one after another, in ``OUT/agents/<adaptive|fixed>-seed<s>/``. A setting left None takes
    the default (:class:`CrawlStudyConfig`: 3 seeds from 101, both modes, the crawl task's episodes,
    cpu, float32, the sb3 learner) on a new study and the stored value on a resume, where a value
    given for an experiment-defining setting must equal the stored one. ``modes``: ``"both"``,
    ``"adaptive"``, ``"fixed"`` or a list of booleans. ``episode_duration``, ``control_steps``,
    ``n_steps``, ``checkpoint_every``: the runs' :class:`~warpworm.training.RunConfig` settings
    (short episodes for tests). ``num_envs``: worms per agent (default 1); ``workers``: agent runs
    at the same time, each in its own process (default 1: one after another). Holds ``out``'s writer lock throughout
    (:func:`warpworm.rundir.writer_lock`); ``progress``: a bar over the agents plus each run's own."""
    out = Path(out)
    given = dict(
        seeds=seeds,
        base_seed=first_seed,
        adaptive=None if modes is None else _modes(modes),
        episodes=episodes,
        device=device,
        dtype=dtype,
        learner=learner,
        episode_duration=episode_duration,
        control_steps=control_steps,
        n_steps=n_steps,
        checkpoint_every=checkpoint_every,
        num_envs=num_envs,
        workers=workers,
    )
    given = {k: v for k, v in given.items() if v is not None}
    if resume:
        if not (out / "study.json").exists():
            raise FileNotFoundError(f"--resume: no study in {out} (study.json missing)")
    else:
        CrawlStudyConfig(**given).validate()  # before the folder is made or locked
    with writer_lock(out, "warpworm study"):
        return _run_locked(out, given, resume, progress)


def _run_locked(out: Path, given: dict, resume: bool, progress: bool) -> dict:
    from ..host import describe_host
    from ..training import train

    t0 = time.perf_counter()
    changed = {}
    if resume:
        stored = stored_crawl_config(out)
        changed = check_crawl_resume(stored, given, out)
        cfg = dataclasses.replace(CrawlStudyConfig(**stored), **given).validate()
    elif (out / "study.json").exists():
        raise FileExistsError(f"{out} already holds a study; use --resume or another --out")
    else:
        cfg = CrawlStudyConfig(**given).validate()
    agents = cfg.agents()
    status = {a["name"]: agent_status(out / a["run"], cfg.episodes) for a in agents}
    finished = [n for n, s in status.items() if s == "finished"]
    try:
        (out / "agents").mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "study.json", json.dumps(_study_record(cfg, agents), indent=2))
        _history(out, "resume" if resume else "start", cfg, changed, finished)
    except OSError as err:
        raise _write_failed(err, out) from err
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(agents), initial=len(finished), unit="agent", desc=f"crawl study ({len(agents)} agents)")
    ran = []

    def done(a: dict, s: dict) -> None:
        ran.append(dict(name=a["name"], resumed=status[a["name"]] == "interrupted", wall_s=s["wall_s"]))
        if bar is not None:
            bar.update(1)
        else:
            end = s.get("last100_mean_distance_mm")
            print(
                f"crawl study: agent {a['agent'] + 1}/{len(agents)} {a['name']}: {s['episodes']} episodes in "
                f"{s['wall_s']:.0f} s; distance per episode, last {END_EPISODES}: "
                + (f"{end:.3f} mm" if end is not None else "-"),
                flush=True,
            )

    todo = [a for a in agents if status[a["name"]] != "finished"]
    try:
        if cfg.workers > 1 and len(todo) > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            ctx = multiprocessing.get_context("spawn")  # a fresh Warp (and CUDA context) per process
            with ProcessPoolExecutor(max_workers=min(cfg.workers, len(todo)), mp_context=ctx) as pool:
                futures = {
                    pool.submit(_train_agent, cfg.run_config(a), out / a["run"], status[a["name"]] == "interrupted"): a
                    for a in todo
                }
                for f in as_completed(futures):
                    done(futures[f], f.result())
        else:
            for a in todo:
                if bar is not None:
                    bar.set_postfix_str(a["name"])
                resumed = status[a["name"]] == "interrupted"
                done(a, train(cfg.run_config(a), out / a["run"], resume=resumed, progress=progress))
    finally:
        if bar is not None:
            bar.close()
    try:
        results = crawl_study_results(out)
        summary = dict(
            task=TASK,
            config=dataclasses.asdict(cfg),
            agents=results["agents"],
            modes=results["modes"],
            episodes=cfg.episodes,
            end_episodes=END_EPISODES,
            window=WINDOW,
            skipped=finished,
            ran=ran,
            wall_s=time.perf_counter() - t0,
            agents_wall_s=float(sum(a["wall_s"] or 0.0 for a in results["agents"])),
            host=describe_host(str(cfg.device)),
        )
        write_text_atomic(out / "summary.json", json.dumps(summary, indent=2))
        crawl_study_figures(out)
    except OSError as err:
        raise _write_failed(err, out) from err
    return summary


def _train_agent(run_cfg, run_dir: Path, resume: bool) -> dict:
    """One agent's run in a worker process (no progress bar: several run at once)."""
    from ..training import train

    return train(run_cfg, run_dir, resume=resume, progress=False)


def _study_record(cfg: CrawlStudyConfig, agents: list[dict]) -> dict:
    return dict(
        task=TASK,
        note="each agent its own warpworm train run (agents/<adaptive|fixed>-seed<s>/); corners do not apply",
        config=dataclasses.asdict(cfg),
        learner=cfg.learner,
        agents=agents,
    )


def _write_failed(err: OSError, out: Path) -> WriteFailed:
    return WriteFailed(
        f"could not write to {out} ({err.strerror or err}); the agents' runs finished so far are kept: free space "
        f"or fix the permission, then continue with warpworm study --task crawl --resume --out {out}"
    )


# --- results ------------------------------------------------------------------------------------


def _lambda_0() -> float:
    from ..crawl import crawl_config

    return float(crawl_config().force_ceiling)


def _quiet_nan(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fn(*args, **kwargs)


def agent_numbers(ep: dict, lam0: float) -> dict:
    """One agent's numbers from its episode record (:func:`warpworm.training.read_episodes`)."""
    from .figures import rolling_mean

    d = 1e3 * np.asarray(ep["distance_m"], dtype=float)
    unstable = np.asarray(ep["unstable"], dtype=float)
    n = len(d)
    ok = (unstable == 0) & np.isfinite(d)
    k = min(END_EPISODES, n)
    tail = d[n - k :][ok[n - k :]]
    end = float(tail.mean()) if tail.size else None
    half = None
    if end is not None and end > 0 and n:
        roll = rolling_mean(d[None], unstable[None], WINDOW)[0]
        hit = np.nonzero(roll >= 0.5 * end)[0]
        half = int(hit[0] + 1) if hit.size else None
    lam = np.asarray(ep["lambda"], dtype=float)
    return dict(
        episodes=int(n),
        end_distance_mm=end,
        end_episodes_counted=int(tail.size),
        episodes_to_half=half,
        unstable_fraction=float(unstable.mean()) if n else None,
        lambda_end_over_lambda_0=float(lam[-1].mean() / lam0) if n else None,
    )


def _load_agents(out: Path) -> tuple[dict, list[dict], list[dict | None]]:
    """(study.json, its agent table, each agent's episode record or None where it has none yet)."""
    from ..training import read_episodes

    info = read_study_json(out)
    if info is None or info.get("task") != TASK:
        raise FileNotFoundError(f"{out}: not a crawl study (no study.json with task crawl)")
    records = []
    for a in info["agents"]:
        path = out / a["run"] / "episodes.csv"
        records.append(read_episodes(out / a["run"]) if path.exists() else None)
    return info, info["agents"], records


def _mean_sd(values: list) -> dict:
    v = np.array([x for x in values if x is not None], dtype=float)
    return dict(
        mean=float(v.mean()) if v.size else None, sd=float(v.std()) if v.size else None, n=int(v.size), of=len(values)
    )


def crawl_study_results(out: str | Path) -> dict:
    """The study's numbers from its agents' ``episodes.csv``: ``agents`` (one dict per agent of the
    table: :func:`agent_numbers`, its run's status and wall time) and ``modes`` (per mode: end
    distance and episodes to half, mean +- sd over the seeds that have one)."""
    out = Path(out)
    info, agents, records = _load_agents(out)
    target = int(info["config"]["episodes"])
    lam0 = _lambda_0()
    rows = []
    for a, ep in zip(agents, records):
        run_dir = out / a["run"]
        row = dict(a, status=agent_status(run_dir, target))
        row.update(agent_numbers(ep, lam0) if ep is not None else dict(episodes=0))
        try:
            row["wall_s"] = float(json.loads((run_dir / "summary.json").read_text())["wall_s"])
        except (OSError, ValueError, KeyError, TypeError):
            row["wall_s"] = None
        rows.append(row)
    modes = {}
    for m in info["config"]["adaptive"]:
        mine = [r for r in rows if r["adaptive"] == m]
        modes[mode_name(m)] = dict(
            agents=len(mine),
            seeds=[r["seed"] for r in mine],
            end_distance_mm=_mean_sd([r.get("end_distance_mm") for r in mine]),
            episodes_to_half=_mean_sd([r.get("episodes_to_half") for r in mine]),
            unstable_fraction=_mean_sd([r.get("unstable_fraction") for r in mine]),
        )
    return dict(agents=rows, modes=modes, episodes=target)


def _fmt(x, spec: str = ".3f") -> str:
    return "-" if x is None else format(x, spec)


def _cell(stat: dict, spec: str = ".3f") -> str:
    if stat["mean"] is None:
        return f"- (0 of {stat['of']})"
    text = f"{stat['mean']:{spec}} +- {stat['sd']:{spec}}"
    return text if stat["n"] == stat["of"] else f"{text} ({stat['n']} of {stat['of']})"


def results_markdown(out: str | Path, results: dict | None = None) -> str:
    """``results.md`` of the study in ``out``."""
    from ..host import host_words

    out = Path(out)
    info = read_study_json(out)
    res = results or crawl_study_results(out)
    cfg = info["config"]
    agents = res["agents"]
    seeds = sorted({a["seed"] for a in agents})
    lines = [
        "# Crawl study results",
        "",
        f"{len(agents)} agents: {' and '.join(mode_name(m) for m in cfg['adaptive'])} muscles x {len(seeds)} "
        f"seed{'s' * (len(seeds) != 1)} ({', '.join(map(str, seeds))}), {res['episodes']:,} episodes each; "
        f"learner {cfg['learner']}, {cfg['dtype']} on {cfg['device']}. Each agent its own run "
        "(`agents/<adaptive|fixed>-seed<s>/`, a `warpworm train --task crawl` run folder); corners do not apply.",
        "",
        f"End distance: the mean distance crawled forward per episode over an agent's last {END_EPISODES} "
        f"episodes [mm], unstable episodes left out. Episodes to half: the first episode at which the agent's "
        f"rolling-{WINDOW} mean distance reaches half its end distance (only where the end distance is positive; "
        "'never' where it does not). Mean +- sd over the seeds (sd with ddof 0); '(k of n)': only k of the "
        "mode's n agents have the number.",
        "",
    ]
    unfinished = [a["name"] for a in agents if a["status"] != "finished"]
    if unfinished:
        lines += [
            f"**Partial study**: {', '.join(unfinished)} not finished; `warpworm study --task crawl --resume "
            f"--out {out}` continues it.",
            "",
        ]
    lines += [
        "| mode | agents | end distance [mm] | episodes to half | unstable episodes |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, m in res["modes"].items():
        unstable = m["unstable_fraction"]
        lines.append(
            f"| {name} | {m['agents']} | {_cell(m['end_distance_mm'])} | {_cell(m['episodes_to_half'], '.1f')} | "
            + ("-" if unstable["mean"] is None else f"{100 * unstable['mean']:.2f}%")
            + " |"
        )
    lines += [
        "",
        "## Per agent",
        "",
        "| agent | mode | seed | episodes | end distance [mm] | episodes to half | unstable | "
        "lambda / lambda_0 at the end (mean) | wall [s] |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for a in agents:
        if a["episodes"]:
            end = a["end_distance_mm"]
            half = a["episodes_to_half"]
            half_text = str(half) if half is not None else ("never" if end is not None and end > 0 else "-")
            unstable = f"{100 * a['unstable_fraction']:.2f}%"
            lam = _fmt(a["lambda_end_over_lambda_0"], ".4f")
        else:
            half_text = unstable = lam = "-"
        status = "" if a["status"] == "finished" else f" ({'not started' if not a['episodes'] else 'unfinished'})"
        lines.append(
            f"| {a['agent']} | {mode_name(a['adaptive'])} | {a['seed']} | {a['episodes']}{status} | "
            f"{_fmt(a.get('end_distance_mm'))} | {half_text} | {unstable} | {lam} | {_fmt(a.get('wall_s'), '.1f')} |"
        )
    summary = out / "summary.json"
    if summary.exists():
        s = json.loads(summary.read_text())
        lines += [
            "",
            "## Time and machine",
            "",
            f"This call (start or resume) took {s['wall_s']:.1f} s; the agents' runs {s['agents_wall_s']:.1f} s in all "
            "(each agent's last run or resume, from its own summary.json).",
        ]
        if s.get("host"):
            lines += ["", f"{host_words(s['host'])}."]
    return "\n".join(lines) + "\n"


def _padded(values: list[np.ndarray]) -> np.ndarray:
    E = max((len(v) for v in values), default=0)
    arr = np.full((len(values), E), np.nan)
    for i, v in enumerate(values):
        arr[i, : len(v)] = v
    return arr


def _save_png(fig, path: Path) -> Path:
    from ..plotting import _pyplot

    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    _pyplot().close(fig)
    return path


def _band_figure(out: Path, series: dict, ylabel: str, title: str, name: str, hline: float | None = None) -> Path:
    """Mean +- 1 sd over the rows of ``series[mode]`` ((agents, episodes) arrays) per mode."""
    from ..plotting import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for m, arr in series.items():
        if not arr.size:
            continue
        x = np.arange(arr.shape[1]) + 1
        mu, sd = _quiet_nan(np.nanmean, arr, axis=0), _quiet_nan(np.nanstd, arr, axis=0)
        ax.plot(x, mu, color=COLOURS[m], lw=1.2, label=f"{mode_name(m)} ({arr.shape[0]} seeds)")
        ax.fill_between(x, mu - sd, mu + sd, color=COLOURS[m], alpha=0.2, lw=0)
    if hline is not None:
        ax.axhline(hline, color="0.5", lw=0.8, ls="--")
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_xlabel("episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    if any(arr.size for arr in series.values()):
        ax.legend(fontsize=8)
    return _save_png(fig, out / name)


def crawl_study_figures(out: str | Path) -> list[Path]:
    """``OUT/distance_per_episode.png``, ``OUT/ceilings.png`` and ``OUT/results.md`` from the agents'
    ``episodes.csv`` (of a finished or a partial study); returns their paths."""
    from ..crawl import crawl_config
    from .figures import rolling_mean

    out = Path(out)
    info, agents, records = _load_agents(out)
    lam0 = _lambda_0()
    modes = [bool(m) for m in info["config"]["adaptive"]]
    distance, ceilings = {}, {}
    for m in modes:
        eps = [ep for a, ep in zip(agents, records) if a["adaptive"] == m and ep is not None and len(ep["episode"])]
        distance[m] = _padded(
            [rolling_mean(1e3 * ep["distance_m"][None], ep["unstable"][None], WINDOW)[0] for ep in eps]
        )
        ceilings[m] = _padded([ep["lambda"].mean(axis=1) / lam0 for ep in eps])
    seeds = len({a["seed"] for a in agents})
    paths = [
        _band_figure(
            out,
            distance,
            f"distance crawled per episode [mm] (rolling {WINDOW})",
            f"distance crawled forward per episode: mean +- 1 sd over {seeds} seeds (unstable episodes excluded)",
            "distance_per_episode.png",
        ),
        _band_figure(
            out,
            ceilings,
            "mean lambda / lambda_0 over the muscles",
            "force ceilings per episode: mean over the muscles, mean +- 1 sd over seeds "
            f"(cap {crawl_config().force_ceiling_cap:g} lambda_0)",
            "ceilings.png",
            hline=1.0,
        ),
    ]
    md = out / "results.md"
    write_text_atomic(md, results_markdown(out))
    return paths + [md]


# --- the command line: warpworm study --task crawl ----------------------------------------------


def cli_task(args) -> str:
    """The task of ``warpworm study``: ``--task``, else, for a ``--resume``, the task of the study in
    ``--out`` (a crawl study resumes without ``--task crawl``), else reach."""
    crawl_there = bool(args.resume and args.out is not None and is_crawl_study(args.out))
    if args.task == "reach" and crawl_there:
        raise ValueError(
            f"--resume --task reach: {args.out} holds a crawl study; leave out --task (or give --task crawl) "
            "to continue it"
        )
    if args.task is not None:
        return args.task
    return TASK if crawl_there else "reach"


def _given(args) -> dict:
    return {
        k: v
        for k, v in dict(
            seeds=args.seeds,
            base_seed=args.first_seed,
            adaptive=None if args.adaptive is None else MODES[args.adaptive],
            episodes=args.episodes,
            device=args.device,
            dtype=args.dtype,
            learner=args.learner,
            episode_duration=args.episode_duration,
            checkpoint_every=args.checkpoint_every,
            num_envs=getattr(args, "num_envs", None),
            workers=args.workers,
        ).items()
        if v is not None
    }


def check_cli_args(args) -> None:
    """Every mistake in ``warpworm study --task crawl``'s flags that shows before anything runs."""
    from ..cli import _at_least, _check_folder, _check_new_run_dir, _check_writable_dir, _positive

    given = [flag for dest, flag in REACH_ONLY.items() if getattr(args, dest, None) is not None]
    if getattr(args, "backend", "local") != "local":
        given.append(f"--backend {args.backend}")
    if given:
        raise ValueError(
            f"{', '.join(given)}: reach-study flag{'s' * (len(given) > 1)}; the crawl study (--task crawl) trains "
            "each agent its own run, one after another (no corners, no worker processes or Ray shards, the bundled "
            "crawling worm); leave them out"
        )
    _at_least(args.seeds, 1, "--seeds")
    _at_least(args.first_seed, 0, "--first-seed")
    _at_least(args.episodes, 1, "--episodes")
    _at_least(args.checkpoint_every, 1, "--checkpoint-every")
    _at_least(getattr(args, "num_envs", None), 1, "--num-envs")
    _at_least(args.workers, 1, "--workers")
    _positive(args.episode_duration, "--episode-duration")
    if args.resume:
        _check_folder(args.out, "study")
        if not (Path(args.out) / "study.json").exists():
            raise FileNotFoundError(
                f"--resume: {args.out} holds no study (no study.json); give the --out of an earlier "
                "warpworm study --task crawl"
            )
        check_crawl_resume(stored_crawl_config(args.out), _given(args), Path(args.out))
        _check_writable_dir(args.out, "--out")
    else:
        _check_new_run_dir(args.out, "study", "study.json")


def run_from_cli(args) -> int:
    """``warpworm study --task crawl``: the study, then one line of results."""
    given = _given(args)
    summary = run_crawl_study(
        args.out,
        seeds=given.get("seeds"),
        first_seed=given.get("base_seed"),
        modes=given.get("adaptive"),
        episodes=given.get("episodes"),
        device=given.get("device"),
        dtype=given.get("dtype"),
        learner=given.get("learner"),
        episode_duration=given.get("episode_duration"),
        checkpoint_every=given.get("checkpoint_every"),
        num_envs=given.get("num_envs"),
        workers=given.get("workers"),
        progress=not args.no_progress,
        resume=args.resume,
    )
    ends = "; ".join(
        f"{name} {_cell(m['end_distance_mm'])} mm" for name, m in summary["modes"].items()
    )  # mean +- sd over seeds
    from .runner import counted

    print(
        f"crawl study {args.out}: {counted(len(summary['agents']))} x {summary['episodes']} episodes, each its own run "
        f"({len(summary['ran'])} run now, {len(summary['skipped'])} finished before), {summary['wall_s']:.0f} s; "
        f"distance crawled per episode over the last {END_EPISODES} (mean +- sd over seeds): {ends}"
    )
    print(
        f"outputs: {args.out}/results.md, {args.out}/summary.json, {args.out}/distance_per_episode.png, "
        f"{args.out}/ceilings.png, {args.out}/agents/<adaptive|fixed>-seed<s>/"
    )
    sys.stdout.flush()
    return 0


__all__ = [
    "CHANGEABLE",
    "DEFAULT_OUT",
    "EXPERIMENT",
    "CrawlStudyConfig",
    "agent_numbers",
    "check_crawl_resume",
    "crawl_study_figures",
    "crawl_study_results",
    "results_markdown",
    "run_crawl_study",
]
