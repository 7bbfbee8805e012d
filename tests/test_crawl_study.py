"""``warpworm study --task crawl``: adaptive vs fixed muscles over seeds on the crawl task, each agent
its own ``train`` run -- the folder, the numbers against the runs' episodes.csv, the figures, resume,
one writer, and the command line's refusals."""

import csv
import json
import math
import statistics
from pathlib import Path

import pytest
from test_analysis import cli_ok, cli_refuses

from warpworm.cli import _check_study, build_parser
from warpworm.rundir import LOCK_NAME, FolderLocked, ResumeMismatch, writer_lock
from warpworm.study import crawl
from warpworm.study.crawl import crawl_study_figures, run_crawl_study
from warpworm.training import TASK_DEFAULTS

SHORT = dict(episode_duration=0.1, control_steps=2, n_steps=4, checkpoint_every=2)
"""Episodes of 2 actions of 0.05 s; PPO updates every 2 episodes, a checkpoint at each."""
NAMES = ["adaptive-seed101", "fixed-seed101", "adaptive-seed102", "fixed-seed102"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("crawl") / "S"
    summary = run_crawl_study(out, seeds=2, episodes=4, progress=False, **SHORT)
    return out, summary


def _csv(run: Path) -> tuple[list[float], list[int], list[list[float]]]:
    """episode numbers, distance [m], unstable flags and the lambda columns of a run's episodes.csv."""
    with open(run / "episodes.csv", newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], rows[1:]
    lam = [i for i, h in enumerate(head) if h.startswith("lambda_")]
    return (
        [int(r[head.index("episode")]) for r in body],
        [float(r[head.index("distance_m")]) for r in body],
        [int(r[head.index("unstable")]) for r in body],
        [[float(r[i]) for i in lam] for r in body],
    )


def _expected(run: Path) -> tuple[float, int | None]:
    """(end distance [mm], episodes to half) by the definitions, from the CSV alone."""
    _, d, unstable, _ = _csv(run)
    ok = [1e3 * x for x, u in zip(d[-100:], unstable[-100:]) if u == 0 and math.isfinite(x)]
    end = sum(ok) / len(ok)
    for e in range(len(d)):
        window = [1e3 * x for x, u in zip(d[max(0, e - 49) : e + 1], unstable[max(0, e - 49) : e + 1]) if u == 0]
        if window and sum(window) / len(window) >= end / 2:
            return end, e + 1
    return end, None


def test_the_folder_holds_one_train_run_per_agent(study):
    out, summary = study
    info = json.loads((out / "study.json").read_text())
    assert info["task"] == "crawl" and "corners do not apply" in info["note"]
    assert [a["name"] for a in info["agents"]] == NAMES
    assert info["config"]["seeds"] == 2 and info["config"]["base_seed"] == 101
    assert info["config"]["adaptive"] == [True, False] and info["config"]["episodes"] == 4
    for a in info["agents"]:
        run = out / "agents" / a["name"]
        assert a["run"] == f"agents/{a['name']}"
        cfg = json.loads((run / "run.json").read_text())
        assert cfg["task"] == "crawl" and cfg["num_envs"] == 1 and cfg["learner"] == "sb3"
        assert (cfg["adaptive"], cfg["seed"]) == (a["adaptive"], a["seed"])
        assert (cfg["episodes"], cfg["control_steps"], cfg["episode_duration"]) == (4, 2, 0.1)
        assert (run / "summary.json").exists() and (run / "model.zip").exists()
        assert (run / "checkpoints" / "ckpt_0000002.npz").exists()
        assert _csv(run)[0] == [0, 1, 2, 3]
    for name in crawl.FILES + ("history.jsonl",):
        assert (out / name).exists(), name
    assert (out / LOCK_NAME).read_text() == ""  # held for the run, let go after
    assert [json.loads(x)["event"] for x in (out / "history.jsonl").read_text().splitlines()] == ["start"]
    assert summary == json.loads((out / "summary.json").read_text())
    assert summary["host"]["cpu_cores"] >= 1 and summary["wall_s"] > 0 and summary["skipped"] == []
    assert [r["name"] for r in summary["ran"]] == NAMES


def test_the_numbers_are_what_the_runs_episodes_csv_say(study):
    out, summary = study
    md = (out / "results.md").read_text()
    rows = {a["name"]: a for a in summary["agents"]}
    lam0 = 2000.0
    for name in NAMES:
        run = out / "agents" / name
        end, half = _expected(run)
        a = rows[name]
        assert a["episodes"] == 4 and a["status"] == "finished"
        assert a["end_distance_mm"] == pytest.approx(end, rel=1e-12)
        assert a["episodes_to_half"] == half
        assert a["lambda_end_over_lambda_0"] == pytest.approx(statistics.fmean(_csv(run)[3][-1]) / lam0, rel=1e-12)
        assert a["wall_s"] == json.loads((run / "summary.json").read_text())["wall_s"]
        line = next(x for x in md.splitlines() if x.startswith(f"| {a['agent']} | "))
        assert f"| {end:.3f} |" in line and f"| {half if half is not None else 'never'} |" in line
    for mode in ("adaptive", "fixed"):
        ends = [_expected(out / "agents" / n)[0] for n in NAMES if n.startswith(mode)]
        halves = [_expected(out / "agents" / n)[1] for n in NAMES if n.startswith(mode)]
        m = summary["modes"][mode]
        assert m["agents"] == 2 and m["seeds"] == [101, 102]
        assert m["end_distance_mm"]["mean"] == pytest.approx(statistics.fmean(ends), rel=1e-12)
        assert m["end_distance_mm"]["sd"] == pytest.approx(statistics.pstdev(ends), rel=1e-9, abs=1e-15)
        assert m["episodes_to_half"]["mean"] == pytest.approx(statistics.fmean(halves))
        line = next(x for x in md.splitlines() if x.startswith(f"| {mode} | "))
        assert f"{statistics.fmean(ends):.3f} +- {statistics.pstdev(ends):.3f}" in line
    assert "each agent its own run" in md.lower() and "corners do not apply" in md


def test_the_figures_are_drawn(study, tmp_path):
    out, _ = study
    for name in ("distance_per_episode.png", "ceilings.png"):
        data = (out / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000
    paths = crawl_study_figures(out)  # redrawn from the folder alone
    assert [p.name for p in paths] == ["distance_per_episode.png", "ceilings.png", "results.md"]


class _Stop(Exception):
    pass


def test_a_resume_skips_finished_agents_and_finishes_an_interrupted_one(tmp_path, monkeypatch):
    from warpworm import training

    out = tmp_path / "S"
    add = training._EpisodeLog.add

    def stop_fixed_101_at_episode_3(log, *args):
        if not log.cfg.adaptive and log.cfg.seed == 101 and log.episodes == 3:
            raise _Stop()
        add(log, *args)

    monkeypatch.setattr(training._EpisodeLog, "add", stop_fixed_101_at_episode_3)
    with pytest.raises(_Stop):
        run_crawl_study(out, seeds=2, episodes=4, progress=False, **SHORT)
    monkeypatch.setattr(training._EpisodeLog, "add", add)
    agents = out / "agents"
    assert (agents / NAMES[0] / "summary.json").exists()
    assert (agents / NAMES[1] / "run.json").exists() and not (agents / NAMES[1] / "summary.json").exists()
    assert not (agents / NAMES[2]).exists() and not (out / "summary.json").exists()
    assert (out / LOCK_NAME).read_text() == ""
    finished = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in (agents / NAMES[0]).iterdir() if p.is_file()}
    summary = run_crawl_study(out, resume=True, progress=False)
    assert summary["skipped"] == [NAMES[0]]
    assert [(r["name"], r["resumed"]) for r in summary["ran"]] == [
        (NAMES[1], True),
        (NAMES[2], False),
        (NAMES[3], False),
    ]
    now = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in (agents / NAMES[0]).iterdir() if p.is_file()}
    assert now == finished  # the finished agent's folder is untouched
    history = [json.loads(x) for x in (agents / NAMES[1] / "history.jsonl").read_text().splitlines()]
    assert [(h["event"], h["episode"]) for h in history] == [("start", 0), ("resume", 2)]  # from its checkpoint
    for name in NAMES:
        assert _csv(agents / name)[0] == [0, 1, 2, 3]
    events = [json.loads(x) for x in (out / "history.jsonl").read_text().splitlines()]
    assert [(e["event"], e["agents_finished"]) for e in events] == [("start", []), ("resume", [NAMES[0]])]
    assert all(a["status"] == "finished" for a in summary["agents"])
    assert "Partial study" not in (out / "results.md").read_text()
    with pytest.raises(ResumeMismatch, match="--first-seed 7 \\(the study has --first-seed 101\\)"):
        run_crawl_study(out, resume=True, first_seed=7, progress=False)
    again = run_crawl_study(out, resume=True, progress=False)  # everything finished: nothing runs
    assert again["skipped"] == NAMES and again["ran"] == []


def test_a_second_writer_is_refused(study, capfd):
    out, _ = study
    before = (out / "study.json").read_text()
    with writer_lock(out, "warpworm study"):
        with pytest.raises(FolderLocked):
            run_crawl_study(out, resume=True, progress=False)
        line = cli_refuses(capfd, "study", "--resume", "--out", out, "--no-progress")  # a crawl study: no --task
        assert "being written by another warpworm process" in line and "PID" in line
    assert (out / "study.json").read_text() == before


def test_the_command_line_runs_and_resumes_a_crawl_study(tmp_path, capfd):
    out = tmp_path / "C"
    words = ["--episode-duration", "0.1", "--out", out, "--no-progress"]
    cli_ok("study", "--task", "crawl", "--seeds", "1", "--modes", "fixed", "--episodes", "2", *words)
    printed = capfd.readouterr().out
    assert f"crawl study {out}: 1 agent x 2 episodes, each its own run" in printed
    assert f"{out}/results.md" in printed
    info = json.loads((out / "study.json").read_text())
    assert [a["name"] for a in info["agents"]] == ["fixed-seed101"] and info["config"]["control_steps"] is None
    assert json.loads((out / "agents" / "fixed-seed101" / "run.json").read_text())["control_steps"] == 10
    cli_ok("study", "--resume", "--episodes", "3", "--out", out, "--no-progress")  # more episodes: the run goes on
    assert _csv(out / "agents" / "fixed-seed101")[0] == [0, 1, 2]
    events = [json.loads(x) for x in (out / "history.jsonl").read_text().splitlines()]
    assert events[-1]["event"] == "resume" and events[-1]["changed"] == {"episodes": [2, 3]}
    assert json.loads((out / "summary.json").read_text())["agents"][0]["episodes"] == 3


@pytest.mark.parametrize(
    "words, needle",
    [
        (["--corners", "1,2"], "--corners: reach-study flag"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--num-envs", "0"], "--num-envs must be at least 1"),
        (["--no-atrophy"], "--atrophy/--no-atrophy"),
        (["--fatigue"], "--fatigue"),
        (["--backend", "ray"], "--backend ray"),
        (["--reward-distance-unit", "0.001"], "--reward-distance-unit"),
        (["--seeds", "0"], "--seeds must be at least 1"),
        (["--episodes", "0"], "--episodes must be at least 1"),
        (["--first-seed", "-1"], "--first-seed must be at least 0"),
        (["--episode-duration", "0"], "--episode-duration must be positive"),
    ],
)
def test_bad_flags_are_one_line_errors(tmp_path, capfd, words, needle):
    line = cli_refuses(capfd, "study", "--task", "crawl", *words, "--out", tmp_path / "S")
    assert needle in line
    assert not (tmp_path / "S").exists()


def test_agents_in_parallel_processes_with_several_worms_each_give_the_same_records(study, tmp_path):
    """--workers 2: the agents run in two processes at once, each exactly as a run of its own; with
    --num-envs 2 each agent learns from two worms and its episodes count over both."""
    out, _ = study
    par = tmp_path / "P"
    run_crawl_study(par, seeds=2, episodes=4, progress=False, workers=2, **SHORT)
    for name in NAMES:
        assert _csv(par / "agents" / name) == _csv(out / "agents" / name), name
    wide = tmp_path / "W"
    summary = run_crawl_study(wide, seeds=1, modes="adaptive", episodes=4, num_envs=2, progress=False, **SHORT)
    run = json.loads((wide / "agents" / "adaptive-seed101" / "run.json").read_text())
    assert run["num_envs"] == 2 and summary["agents"][0]["episodes"] == 4
    assert sorted({int(r) for r in _envs(wide / "agents" / "adaptive-seed101")}) == [0, 1]
    with pytest.raises(ValueError, match="num_envs"):
        run_crawl_study(tmp_path / "X", num_envs=0, progress=False)


def _envs(run: Path) -> list[str]:
    with open(run / "episodes.csv", newline="") as f:
        rows = list(csv.reader(f))
    return [r[rows[0].index("env")] for r in rows[1:]]


def test_figures_and_progress_name_what_a_crawl_study_has(study, capfd):
    out, _ = study
    for command in ("figures", "progress"):
        line = cli_refuses(capfd, command, out)
        assert "is a crawl study" in line and "results.md" in line and "agents/" in line


def test_reach_study_refuses_num_envs(tmp_path, capfd):
    assert "--num-envs" in cli_refuses(capfd, "study", "--num-envs", "2", "--out", tmp_path / "S")


def test_a_study_folder_is_not_mixed_up(study, tmp_path, capfd):
    out, _ = study
    assert "--resume" in cli_refuses(capfd, "study", "--task", "crawl", "--out", out)  # already holds a study
    line = cli_refuses(capfd, "study", "--resume", "--first-seed", "7", "--out", out)
    assert "--first-seed 7 (the study has --first-seed 101)" in line
    assert "--modes fixed (the study has --modes both)" in cli_refuses(
        capfd, "study", "--resume", "--modes", "fixed", "--out", out
    )
    assert "holds a crawl study" in cli_refuses(capfd, "study", "--task", "reach", "--resume", "--out", out)
    assert "--corners" in cli_refuses(capfd, "study", "--resume", "--corners", "1", "--out", out)
    reach = tmp_path / "R"
    reach.mkdir()
    (reach / "study.json").write_text(json.dumps(dict(config=dict(learner="sb3"), agents=[])))
    assert "holds a reach study" in cli_refuses(capfd, "study", "--task", "crawl", "--resume", "--out", reach)
    assert "study.json" in cli_refuses(capfd, "study", "--task", "crawl", "--resume", "--out", tmp_path)


def test_defaults_and_help(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = build_parser().parse_args(["study", "--task", "crawl"])
    _check_study(args)
    assert args.out == "runs/study-crawl"
    args = build_parser().parse_args(["study"])
    _check_study(args)
    assert args.out == "runs/study" and args.task == "reach"
    cfg = crawl.CrawlStudyConfig()
    assert (cfg.seeds, cfg.base_seed, cfg.adaptive) == (3, 101, [True, False])
    assert cfg.episodes == TASK_DEFAULTS["crawl"]["episodes"] and cfg.learner == "sb3"
    assert [a["name"] for a in cfg.agents()][:2] == ["adaptive-seed101", "fixed-seed101"]
    study = next(a for a in build_parser()._actions if a.dest == "command").choices["study"]
    words = " ".join(study.format_help().split())
    assert "each agent its own run" in words and "corners do not apply" in words and "--modes" in words
    assert "each agent its own run; corners do not apply" in " ".join(crawl.__doc__.lower().split())
    with pytest.raises(ValueError, match="modes"):
        run_crawl_study(tmp_path / "X", modes="sideways", progress=False)
    with pytest.raises(ValueError, match="learner"):
        run_crawl_study(tmp_path / "X", learner="adam", progress=False)
    assert not (tmp_path / "X").exists()
