"""``warpworm study --backend ray``: shard a study's agents over Ray workers (``pip install
warpworm[ray]``).

The agent grid is split into ``shards`` (default: one per GPU Ray can see, else 2); every shard is
a Ray task that runs an ordinary single-device study (:func:`~warpworm.study.runner.run_study`)
for its agents -- one batched simulation per GPU (or per CPU worker) -- in
``RUN_DIR/shards/<k>/``, with the same schema as an unsharded run; ``RUN_DIR/study.json`` holds
the whole grid and the shard of each agent, and ``read_results`` / ``warpworm figures`` read all
shards as one study. Agents keep their global ids and seeds, and an agent's transitions do not
depend on the agents it shares a simulation with, so a sharded study gives the same per-agent
results as the unsharded one.

The driver holds the study folder's writer lock; each shard writes only its own folder, under
that folder's lock (so a retried task cannot run beside a shard process that is still alive).

Failures: a shard task whose worker process dies is retried by Ray (``max_retries``) and resumes
from that shard's newest complete checkpoint, so no episode is lost or duplicated. ``--resume``
resumes every shard the same way. With no ``--ray-address`` a local Ray instance starts.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from ..rundir import writer_lock
from ..rundir.files import write_text_atomic
from ..rundir.resume import append_history, check_resume
from .runner import StudyConfig, run_study


def _run_shard(config: dict, shard_dir: str, progress: bool) -> dict:
    """Body of a shard task: (re)start the shard's study, resuming whatever it has on disk."""
    import warp as wp

    wp.config.quiet = True
    shard_dir = Path(shard_dir)
    shard_dir.mkdir(parents=True, exist_ok=True)
    (shard_dir / "worker.pid").write_text(str(os.getpid()))
    resume = (shard_dir / "study.json").exists()
    return run_study(StudyConfig(**config), shard_dir, resume=resume, progress=progress)


def shard_agents(cfg: StudyConfig, shards: int) -> list[list[int]]:
    """Agent ids of each shard (round robin over the grid, so corners and modes mix)."""
    n = len(cfg.all_agents())
    shards = max(1, min(shards, n))
    return [list(range(k, n, shards)) for k in range(shards)]


def run_study_ray(
    cfg: StudyConfig,
    run_dir: str | Path,
    *,
    shards: int | None = None,
    address: str | None = None,
    resume: bool = False,
    max_retries: int = 3,
    progress: bool = False,
) -> dict:
    """Run (or resume) a study sharded over Ray; returns the per-shard summaries.

    The driver holds ``run_dir``'s writer lock throughout; each shard task writes only its own
    ``shards/<k>/`` (under that folder's own lock). With ``resume``, ``cfg``'s experiment-defining
    settings must equal the stored ones (:func:`~warpworm.study.runner.resume_study_config`)."""
    run_dir = Path(run_dir)
    if resume and not (run_dir / "study.json").exists():
        raise FileNotFoundError(f"--resume: no study in {run_dir} (study.json missing)")
    cfg.validate()
    with writer_lock(run_dir, "warpworm study --backend ray"):
        return _run_ray_locked(cfg, run_dir, shards, address, resume, max_retries, progress)


def _run_ray_locked(cfg, run_dir: Path, shards, address, resume: bool, max_retries: int, progress: bool) -> dict:
    import ray

    changed = {}
    if resume:
        saved = json.loads((run_dir / "study.json").read_text())
        stored = dataclasses.asdict(StudyConfig(**saved["config"]))
        changed = check_resume(StudyConfig, stored, dataclasses.asdict(cfg), run_dir)  # raises on another experiment
        groups = saved["shards"]
    elif (run_dir / "study.json").exists():
        raise FileExistsError(f"{run_dir} already holds a study; use --resume or another --out")
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    try:
        gpus = int(ray.cluster_resources().get("GPU", 0))
        on_gpu = cfg.device.startswith("cuda")
        if resume:
            write_text_atomic(
                run_dir / "study.json", json.dumps({**saved, "config": dataclasses.asdict(cfg)}, indent=2)
            )
        else:
            groups = shard_agents(cfg, shards or (gpus if on_gpu and gpus else 2))
            write_text_atomic(
                run_dir / "study.json",
                json.dumps(
                    dict(config=dataclasses.asdict(cfg), agents=cfg.all_agents(), shards=groups, backend="ray"),
                    indent=2,
                ),
            )
        append_history(run_dir, "resume" if resume else "start", 0, device=cfg.device, changed=changed)
        task = ray.remote(max_retries=max_retries, num_gpus=1 if on_gpu else 0, num_cpus=max(1, cfg.workers or 1))(
            _run_shard
        )
        base = dataclasses.asdict(cfg)
        futures = [
            task.remote(
                {**base, "agent_ids": ids, "device": "cuda:0" if on_gpu else cfg.device},
                str(run_dir / "shards" / f"{k:03d}"),
                progress,
            )
            for k, ids in enumerate(groups)
        ]
        summaries = ray.get(futures)
    finally:
        if started_here:
            ray.shutdown()
    out = dict(
        shards=len(groups),
        summaries=summaries,
        wall_s=max(s["wall_s"] for s in summaries),
        agents=sum(s["agents"] for s in summaries),
    )
    write_text_atomic(run_dir / "summary.json", json.dumps(out, indent=2))
    return out
