"""``warpworm codesign STUDY_DIR``: rank the muscles, build the top-k worms, verify them against
random k-subsets, and write the designs, a figure, ``results.md`` and ``codesign.json``.

Output folder (``--out``):

- ``designs/<name>.toml`` and ``designs/<name>.png`` for every ranked design: ``corner<c>-k<k>``
  (corner c's top k) and ``overall-k<k>`` (the top k over the corners), and ``full-k42``; each TOML is a worm config
  that ``LatticeWormConfig.from_toml`` / ``build_lattice_worm`` read, with its ``[fabrication]``
  parts list; each PNG draws the full lattice with the left-out muscles grey;
- ``ranking.png``: the per-corner and overall scores on the unwrapped lattice;
- ``reach_vs_k.png``: per corner, the best distance the direct search found and the fraction of
  designs within 1 mm, against k, ranked vs random, at lambda_0 and at the cap;
- ``results.md``: the settings, the rankings, the smallest k per corner that still reaches within
  1 mm (ranked vs random, at both ceilings), and every distance;
- ``codesign.json``: every number (scores, designs, distances, activations, settings);
- with ``train_episodes`` > 0, ``train/<design>/``: a PPO study of the full worm and of each
  overall top-k design (:mod:`.train`), summarised in ``results.md`` and ``codesign.json``.
"""

from __future__ import annotations

import datetime
import json
from pathlib import Path

import numpy as np

from ..host import describe_host
from ..rundir import writer_lock
from ..rundir.files import write_text_atomic
from ..task.reward import SUCCESS_RADIUS
from ..worm import LatticeWormConfig, build_lattice_worm
from .design import Design, check_muscles, write_design
from .ranking import DEFAULT_LAST, MuscleRanking, rank_muscles
from .verify import random_designs, reach_designs


def parse_ks(text: str, total: int = 42) -> list[int]:
    """``--k`` as a list of distinct integers in 1..total, ascending (ValueError naming the fault)."""
    items = [t.strip() for t in str(text).split(",")]
    ks = []
    for t in items:
        try:
            k = int(t)
        except ValueError:
            raise ValueError(
                f"--k {text!r}: {t!r} is not a whole number of muscles; give comma-separated "
                f"integers 1-{total}, e.g. 6,12,20,30"
            ) from None
        if not 1 <= k <= total:
            raise ValueError(
                f"--k {text!r}: {k} muscles is not a design of the {total}-muscle worm; each k must lie in 1-{total}"
            )
        ks.append(k)
    if len(set(ks)) != len(ks):
        dup = sorted({k for k in ks if ks.count(k) > 1})
        raise ValueError(f"--k {text!r}: {', '.join(map(str, dup))} given more than once; give each k once")
    return sorted(ks)


def build_designs(ranking: MuscleRanking, ks: list[int], corners: list[int], subsets: int, seed: int) -> list[Design]:
    """The full worm, then per k the overall top k, each ranked corner's top k and the random subsets."""
    M = ranking.muscles
    designs = [Design(f"full-k{M}", list(range(M)), "full")]
    for k in ks:
        if ranking.overall is not None:
            designs.append(Design(f"overall-k{k}", ranking.top(k), "overall"))
        for c in corners:
            if ranking.corners[c].ranked:
                designs.append(Design(f"corner{c}-k{k}", ranking.top(k, c), "ranked", corner=c))
    designs += random_designs(ks, subsets, M, seed)
    for d in designs:
        check_muscles(d.muscles, M)
    return designs


def run_codesign(study_dir: str | Path, out: str | Path, **kwargs) -> dict:
    """Rank, prune, verify and report (see the module docstring; keywords: :func:`_run_codesign`'s);
    returns the JSON record. Holds ``out``'s writer lock throughout (:func:`warpworm.rundir.writer_lock`);
    the study is only read, and may still be running."""
    out = Path(out)
    with writer_lock(out, "warpworm codesign"):
        if (out / "codesign.json").exists():
            raise FileExistsError(f"{out} already holds a codesign (codesign.json); choose another --out")
        return _run_codesign(Path(study_dir), out, **kwargs)


def _run_codesign(
    study_dir: Path,
    out: Path,
    *,
    ks: list[int],
    corners: list[int] | None = None,
    random_subsets: int = 20,
    seed: int = 0,
    last: int = DEFAULT_LAST,
    iterations: int = 12,
    episode_duration: float | None = None,
    dtype: str = "float32",
    device: str = "cpu",
    progress: bool = True,
    command: str = "",
    train_episodes: int = 0,
    train_seeds: int = 1,
    train_workers: int = 0,
    train_learner: str = "sb3",
) -> dict:
    import time

    t_start = time.perf_counter()
    base = LatticeWormConfig.from_toml()
    ranking = rank_muscles(study_dir, last=last, corners=corners, lambda0=base.force_ceiling)
    corners = sorted(ranking.corners)
    M = ranking.muscles
    full = build_lattice_worm(base, device=device)  # its rest geometry: the drawings and parts lists
    if full.muscle_count != M:
        raise ValueError(
            f"{study_dir}: the study's worms have {M} muscles, the bundled worm {full.muscle_count}; "
            "codesign ranks the bundled worm's muscles"
        )
    ks = sorted(int(k) for k in ks)
    if not ks or any(not 1 <= k <= M for k in ks) or len(set(ks)) != len(ks):
        raise ValueError(f"ks must be distinct numbers of muscles in 1-{M}, got {ks}")
    if not isinstance(random_subsets, int) or random_subsets < 0:
        raise ValueError(f"random_subsets must be an integer >= 0, got {random_subsets!r}")
    for name, v, low in (("train_episodes", train_episodes, 0), ("train_seeds", train_seeds, 1)):
        if not isinstance(v, int) or v < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    if train_learner not in ("sb3", "batched"):
        raise ValueError(f"train_learner must be 'sb3' or 'batched', got {train_learner!r}")
    study_cfg = json.loads((study_dir / "study.json").read_text()).get("config", {})
    if episode_duration is None:
        episode_duration = study_cfg.get("episode_duration") or base.episode_duration
    ceilings = [base.force_ceiling, base.force_ceiling_cap * base.force_ceiling]
    designs = build_designs(ranking, ks, corners, random_subsets, seed)
    (out / "designs").mkdir(parents=True, exist_ok=True)
    files = {}
    from ..plotting import save_design_figure

    written = [d for d in designs if d.kind in ("full", "overall", "ranked")]
    bar = None
    if progress and written:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(written), desc="design files", unit="design")
    for d in written:
        scores = ranking.corners[d.corner].scores if d.kind == "ranked" else ranking.overall
        what = {
            "full": "the full worm, the reference",
            "overall": "the top k over all ranked corners",
            "ranked": f"corner {d.corner}'s top k",
        }[d.kind]
        header = (
            f"warpworm codesign: design {d.name}, {d.k} of {M} muscles ({what}),\n"
            f"ranked from the study {study_dir} (score: {_score_words(ranking)}).\n"
            "Build it with warpworm.worm.build_lattice_worm(LatticeWormConfig.from_toml(this file))."
        )
        toml = write_design(out / "designs" / f"{d.name}.toml", base, d, full, scores=scores, header=header)
        png = save_design_figure(
            full, d.muscles, out / "designs" / f"{d.name}.png", title=f"design {d.name}: {d.k} muscles ({what})"
        )
        files[d.name] = dict(toml=str(toml.relative_to(out)), png=str(png.relative_to(out)))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    t_search = time.perf_counter()
    reach = reach_designs(
        base,
        designs,
        corners,
        ceilings,
        duration=episode_duration,
        iterations=iterations,
        dtype=dtype,
        device=device,
        progress=progress,
    )
    search_s = time.perf_counter() - t_search
    host = describe_host(device)
    record = dict(
        study=str(study_dir),
        command=command,
        date=datetime.date.today().isoformat(),
        machine=f"{host['machine']}, {host['cpu_cores']} CPU cores",
        host=host,
        device=device,
        warp=host["packages"]["warp-lang"],
        settings=dict(
            ks=ks,
            corners=corners,
            random_subsets=random_subsets,
            seed=seed,
            last=last,
            iterations=iterations,
            episode_duration=episode_duration,
            dtype=dtype,
            ceilings=ceilings,
            success_radius_m=SUCCESS_RADIUS,
        ),
        ranking=ranking.to_json(),
        designs=[
            dict(
                name=d.name,
                kind=d.kind,
                corner=d.corner,
                subset=d.subset,
                k=d.k,
                muscles=d.muscles,
                files=files.get(d.name),
                distance_m={
                    f"{lam:g}": {str(c): reach[tuple(d.muscles)]["distance"][ci][ti] for ti, c in enumerate(corners)}
                    for ci, lam in enumerate(ceilings)
                },
                activation={
                    f"{lam:g}": {str(c): reach[tuple(d.muscles)]["activation"][ci][ti] for ti, c in enumerate(corners)}
                    for ci, lam in enumerate(ceilings)
                },
            )
            for d in designs
        ],
    )
    record["summary"] = summarise(record)
    from .report import ranking_figure, reach_figure, results_markdown

    ranking_figure(ranking, full, out / "ranking.png")
    reach_figure(record, out / "reach_vs_k.png")
    if train_episodes:
        from .train import train_design

        t_train = time.perf_counter()
        record["settings"].update(train_episodes=train_episodes, train_seeds=train_seeds, train_learner=train_learner)
        trained = [d for d in designs if d.kind in ("full", "overall")]
        record["training"] = {}
        for d in trained:
            record["training"][d.name] = dict(
                k=d.k,
                **train_design(
                    out / files[d.name]["toml"],
                    out / "train" / d.name,
                    corners=corners,
                    episodes=train_episodes,
                    seeds=train_seeds,
                    device=device,
                    dtype=dtype,
                    episode_duration=episode_duration,
                    workers=train_workers,
                    learner=train_learner,
                    progress=progress,
                ),
            )
        record["timing_train_s"] = time.perf_counter() - t_train
    record["timing"] = dict(search_s=search_s, searched_designs=len(reach), wall_s=time.perf_counter() - t_start)
    write_text_atomic(out / "results.md", results_markdown(record))
    write_text_atomic(out / "codesign.json", json.dumps(record, indent=1))
    return record


def _score_words(ranking: MuscleRanking) -> str:
    return (
        f"mean A*lambda over the successful episodes among the last {ranking.last} of each agent that "
        "reached the target"
    )


def summarise(record: dict) -> dict:
    """Per ceiling, corner and k: the ranked, overall and random distances [m] and whether they reach;
    per ceiling and corner the smallest k that reaches (ranked, overall, random: the median and
    the best subset)."""
    s = record["settings"]
    d_ok = s["success_radius_m"]
    out = {}
    for lam in (f"{x:g}" for x in s["ceilings"]):
        per_lam = {}
        for c in s["corners"]:
            rows = {}
            for k in s["ks"]:

                def dist(kind, corner=None, _k=k, _c=c, _lam=lam):
                    return [
                        d["distance_m"][_lam][str(_c)]
                        for d in record["designs"]
                        if d["kind"] == kind and d["k"] == _k and (corner is None or d["corner"] == corner)
                    ]

                ranked, overall, rnd = dist("ranked", c), dist("overall"), np.array(dist("random"), float)
                finite = rnd[np.isfinite(rnd)]
                rows[str(k)] = dict(
                    ranked=ranked[0] if ranked else None,
                    overall=overall[0] if overall else None,
                    random_median=float(np.median(finite)) if len(finite) else None,
                    random_min=float(finite.min()) if len(finite) else None,
                    random_max=float(finite.max()) if len(finite) else None,
                    random_reaching=int(np.sum(finite < d_ok)),
                    random_subsets=int(len(rnd)),
                )
            full = [d["distance_m"][lam][str(c)] for d in record["designs"] if d["kind"] == "full"][0]

            def smallest(test):
                for k in s["ks"]:
                    if test(rows[str(k)]):
                        return k
                return None

            per_lam[str(c)] = dict(
                by_k=rows,
                full=full,
                smallest_k=dict(
                    ranked=smallest(lambda r: r["ranked"] is not None and r["ranked"] < d_ok),
                    overall=smallest(lambda r: r["overall"] is not None and r["overall"] < d_ok),
                    random_median=smallest(
                        lambda r: r["random_subsets"] > 0 and 2 * r["random_reaching"] >= r["random_subsets"]
                    ),
                    random_any=smallest(lambda r: r["random_reaching"] > 0),
                ),
            )
        out[lam] = per_lam
    return out


__all__ = ["build_designs", "parse_ks", "run_codesign", "summarise"]
