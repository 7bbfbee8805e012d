"""Run folders kept whole: one writer at a time, a resume that continues the same experiment,
checkpoints that survive a bad file, a failed command that changes nothing, and files that load
without pickle."""

import csv
import dataclasses
import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from warpworm.cli import main
from warpworm.rundir import LOCK_NAME, FolderLocked, ResumeMismatch, writer_lock
from warpworm.rundir.resume import CHANGEABLE, EXPERIMENT, check_classified
from warpworm.study import StudyConfig, read_results, resume_study, run_study
from warpworm.training import RunConfig, load_run_config, read_episodes, train

ROOT = Path(__file__).resolve().parent.parent
SHORT = dict(episode_duration=0.02)
STUDY = dict(corners=[2, 7], seeds=1, checkpoint_every=10, workers=2, **SHORT)


def _snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (lock file included), by its SHA-1."""
    return {
        str(p.relative_to(folder)): hashlib.sha1(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _cut(path: Path, size: int = 1000) -> None:
    """Truncate ``path`` to ``size`` bytes, as a disk that filled up or a copy that stopped would."""
    data = path.read_bytes()
    path.write_bytes(data[:size])


def _study_pairs(folder: Path) -> list[tuple[int, int]]:
    t = read_results(folder)
    return sorted(zip(t.column("agent").to_pylist(), t.column("episode").to_pylist()))


def _cli(*args: str, timeout: int = 300) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "warpworm", *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


# --- the classification ---------------------------------------------------------------------------


def test_every_setting_is_classified_once():
    check_classified(RunConfig)
    check_classified(StudyConfig)
    assert "episodes" in CHANGEABLE["RunConfig"] and "corner" in EXPERIMENT["RunConfig"]
    assert "worm_config" in EXPERIMENT["StudyConfig"] and "workers" in CHANGEABLE["StudyConfig"]


# --- one writer -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A finished 40-episode run with checkpoints at 10, 20 and 30 (SB3 learner)."""
    out = tmp_path_factory.mktemp("run") / "R"
    train(RunConfig(corner=8, seed=0, episodes=40, checkpoint_every=10, **SHORT), out, progress=False)
    return out


def test_a_second_writer_exits_2_naming_the_holder(small_run, tmp_path, capsys):
    run = tmp_path / "R"
    shutil.copytree(small_run, run)
    before = _snapshot(run)
    with writer_lock(run, "warpworm train"):
        holder = json.loads((run / LOCK_NAME).read_text())
        assert holder["pid"] == os.getpid() and holder["command"] == "warpworm train"
        with pytest.raises(SystemExit) as stop:
            main(["train", "--resume", "--episodes", "60", "--out", str(run), "--no-progress"])
        assert stop.value.code == 2
        line = _error_line(capsys.readouterr().err)
        assert line.startswith("warpworm train: error:") and str(run) in line
        assert f"PID {os.getpid()} on host" in line and "started" in line
        with pytest.raises(FolderLocked):
            train(load_run_config(run, episodes=60), run, resume=True, progress=False)
        assert {k: v for k, v in _snapshot(run).items() if k != LOCK_NAME} == {
            k: v for k, v in before.items() if k != LOCK_NAME
        }
    assert (run / LOCK_NAME).read_text() == ""  # let go: emptied, and the next writer gets it
    assert main(["train", "--resume", "--episodes", "44", "--out", str(run), "--no-progress"]) == 0
    assert read_episodes(run)["episode"].tolist() == list(range(44))


def test_two_train_resumes_at_once_one_runs_one_exits_2(small_run, tmp_path):
    run = tmp_path / "R"
    shutil.copytree(small_run, run)
    args = ["train", "--resume", "--episodes", "120", "--out", str(run), "--no-progress"]
    procs = [_cli(*args), _cli(*args)]
    results = [p.communicate(timeout=300) + (p.returncode,) for p in procs]
    codes = sorted(r[2] for r in results)
    assert codes == [0, 2], results
    loser = next(r for r in results if r[2] == 2)
    line = _error_line(loser[1])
    assert "being written by another warpworm process" in line and "PID" in line
    assert read_episodes(run)["episode"].tolist() == list(range(120))


def test_two_study_resumes_at_once_one_runs_one_exits_2(tmp_path):
    out = tmp_path / "S"
    run_study(StudyConfig(**STUDY, episodes=20), out, progress=False)
    args = ["study", "--resume", "--episodes", "40", "--out", str(out), "--no-progress"]
    procs = [_cli(*args), _cli(*args)]
    results = [p.communicate(timeout=300) + (p.returncode,) for p in procs]
    assert sorted(r[2] for r in results) == [0, 2], results
    line = _error_line(next(r for r in results if r[2] == 2)[1])
    assert line.startswith("warpworm study: error:") and "being written by another warpworm process" in line
    assert _study_pairs(out) == [(a, e) for a in range(4) for e in range(40)]


def test_a_killed_writer_leaves_no_lock_behind(tmp_path):
    out = tmp_path / "R"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "warpworm",
            "train",
            "--episodes",
            "400",
            "--checkpoint-every",
            "10",
            "--episode-duration",
            "0.02",
            "--out",
            str(out),
            "--no-progress",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 180
    while time.time() < deadline and not (out / "checkpoints" / "ckpt_0000020.npz").exists():
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert json.loads((out / LOCK_NAME).read_text())["pid"] == proc.pid  # its line stays, its lock does not
    assert main(["train", "--resume", "--episodes", "50", "--out", str(out), "--no-progress"]) == 0
    assert read_episodes(out)["episode"].tolist() == list(range(50))
    history = [json.loads(x) for x in (out / "history.jsonl").read_text().splitlines()]
    assert [h["event"] for h in history] == ["start", "resume"] and history[1]["episode"] >= 20


def test_a_file_system_without_flock_goes_on_with_a_warning(tmp_path, monkeypatch, capsys):
    from warpworm.rundir import lock

    def refuse(fd, op):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(lock.fcntl, "flock", refuse)
    with writer_lock(tmp_path / "F"):
        pass
    err = capsys.readouterr().err
    assert "does not support flock locks" in err and "would not be stopped" in err


def test_readers_run_beside_a_writer(tmp_path, capsys):
    """progress, figures and eval take no lock: they read a folder whose writer is still running."""
    from warpworm.study.figures import make_all

    study = tmp_path / "S"
    run_study(StudyConfig(**STUDY, episodes=10), study, progress=False)
    with writer_lock(study, "warpworm study"):
        assert main(["progress", str(study)]) == 0
        assert any(p.name == "results.md" for p in make_all(study))
        assert not list((study / "figures").glob(".*partial*"))
    run = tmp_path / "R"
    train(RunConfig(episodes=4, checkpoint_every=2, **SHORT), run, progress=False)
    with writer_lock(run, "warpworm train"):
        assert main(["eval", str(run), "--episodes", "2"]) == 0


# --- a resume continues the same experiment -------------------------------------------------------

TRAIN_CHANGES = [
    ["--corner", "3"],
    ["--no-adaptive"],
    ["--seed", "7"],
    ["--num-envs", "2"],
    ["--dtype", "float64"],
    ["--control-steps", "2"],
    ["--episode-duration", "0.03"],
    ["--normalize"],
    ["--atrophy"],
    ["--fatigue"],
    ["--learner", "batched"],
]


@pytest.mark.parametrize("change", TRAIN_CHANGES, ids=lambda c: c[0])
def test_train_resume_refuses_each_experiment_setting_changed(small_run, tmp_path, capsys, change):
    run = tmp_path / "R"
    shutil.copytree(small_run, run)
    before = _snapshot(run)
    with pytest.raises(SystemExit) as stop:
        main(["train", "--resume", "--episodes", "60", *change, "--out", str(run), "--no-progress"])
    assert stop.value.code == 2
    line = _error_line(capsys.readouterr().err)
    assert line.startswith("warpworm train: error: --resume continues the same experiment") and change[0] in line
    assert "(the run has" in line and "--episodes" in line  # what may change is named too
    assert _snapshot(run) == before


def test_the_default_episode_duration_given_explicitly_is_the_same_experiment(tmp_path):
    """A run started without --episode-duration stores None (the worm config's T, 0.35 s): giving
    that T on a resume is the same experiment; another T is not."""
    from warpworm.rundir.resume import check_resume
    from warpworm.training import stored_run_config
    from warpworm.worm import LatticeWormConfig

    run = tmp_path / "R"
    run.mkdir()
    (run / "run.json").write_text(json.dumps(dataclasses.asdict(RunConfig())))
    stored = stored_run_config(run)
    assert stored["episode_duration"] is None
    check_resume(RunConfig, stored, dict(episode_duration=LatticeWormConfig.from_toml().episode_duration), run)
    with pytest.raises(ResumeMismatch, match="--episode-duration 0.3 "):
        check_resume(RunConfig, stored, dict(episode_duration=0.3), run)


def test_train_resume_takes_the_same_settings_and_the_changeable_ones(small_run, tmp_path):
    run = tmp_path / "R"
    shutil.copytree(small_run, run)
    cfg = load_run_config(run, corner=8, adaptive=True, seed=0, dtype="float32", episodes=44, checkpoint_every=4)
    assert (cfg.episodes, cfg.checkpoint_every, cfg.corner) == (44, 4, 8)
    with pytest.raises(ResumeMismatch, match="--corner 3"):
        train(dataclasses.replace(cfg, corner=3), run, resume=True, progress=False)  # the library checks too
    assert (
        main(
            [
                "train",
                "--resume",
                "--episodes",
                "44",
                "--checkpoint-every",
                "4",
                "--corner",
                "8",
                "--adaptive",
                "--out",
                str(run),
                "--no-progress",
            ]
        )
        == 0
    )
    stored = json.loads((run / "run.json").read_text())
    assert stored["episodes"] == 44 and stored["checkpoint_every"] == 4
    last = json.loads((run / "history.jsonl").read_text().splitlines()[-1])
    assert last["event"] == "resume" and last["changed"] == {"episodes": [40, 44], "checkpoint_every": [10, 4]}
    assert last["device"] == "cpu" and last["host"]


STUDY_CHANGES = [
    ["--corners", "2,8"],
    ["--adaptive", "fixed"],
    ["--seeds", "2"],
    ["--first-seed", "7"],
    ["--dtype", "float64"],
    ["--episode-duration", "0.03"],
    ["--atrophy"],
    ["--fatigue"],
    ["--reward-distance-unit", "0.001"],
    ["--learner", "batched"],
    ["--worm-config", "assets/lattice_worm.toml"],
]


@pytest.fixture(scope="module")
def stored_study(tmp_path_factory):
    """A folder with only a study's study.json (the resume check reads nothing else)."""
    out = tmp_path_factory.mktemp("study") / "S"
    out.mkdir()
    cfg = StudyConfig(**STUDY, episodes=20)
    (out / "study.json").write_text(
        json.dumps(dict(config=dataclasses.asdict(cfg), learner="sb3", agents=cfg.agents()))
    )
    return out


@pytest.mark.parametrize("change", STUDY_CHANGES, ids=lambda c: c[0])
def test_study_resume_refuses_each_experiment_setting_changed(stored_study, capsys, change):
    before = _snapshot(stored_study)
    with pytest.raises(SystemExit) as stop:
        main(["study", "--resume", *change, "--out", str(stored_study), "--no-progress"])
    assert stop.value.code == 2
    line = _error_line(capsys.readouterr().err)
    assert line.startswith("warpworm study: error: --resume continues the same experiment") and change[0] in line
    assert "(the study has" in line
    assert _snapshot(stored_study) == before


def test_study_settings_without_a_flag_are_checked_by_the_library(stored_study):
    from warpworm.study.runner import resume_study_config

    for change in (dict(n_steps=4), dict(agent_ids=[0, 1])):
        with pytest.raises(ResumeMismatch, match=list(change)[0].replace("_", "-")):
            resume_study_config(stored_study, **change)
    cfg = resume_study_config(stored_study, corners=[2, 7], episodes=30, workers=1, device="cpu")
    assert (cfg.episodes, cfg.workers, cfg.seeds) == (30, 1, 1)


# --- checkpoints that survive a bad file ----------------------------------------------------------


@pytest.mark.parametrize("learner, bad", [("sb3", ".zip"), ("batched", ".pt"), ("sb3", ".npz")])
def test_train_falls_back_past_an_unreadable_checkpoint(tmp_path, capsys, learner, bad):
    """The newest checkpoint cut to 1 kB: the resume passes it over in one line, goes on from the
    one before, and gives what a clean resume from that checkpoint gives -- every episode once."""
    base = tmp_path / "base"
    train(RunConfig(corner=6, seed=2, episodes=36, checkpoint_every=10, learner=learner, **SHORT), base, progress=False)
    cut, clean = tmp_path / "cut", tmp_path / "clean"
    shutil.copytree(base, cut)
    shutil.copytree(base, clean)
    _cut(cut / "checkpoints" / f"ckpt_0000030{bad}")
    for p in (clean / "checkpoints").glob("ckpt_0000030.*"):
        p.unlink()  # the clean resume from checkpoint 20
    capsys.readouterr()
    assert main(["train", "--resume", "--episodes", "44", "--out", str(cut), "--no-progress"]) == 0
    note = capsys.readouterr().err.strip().splitlines()
    assert len(note) == 1 and "checkpoint 30 cannot be read" in note[0] and "resuming from checkpoint 20" in note[0]
    assert f"ckpt_0000030{bad}" in note[0]
    assert sorted(p.name for p in (cut / "checkpoints" / "unreadable").iterdir())[0].startswith("ckpt_0000030")
    assert main(["train", "--resume", "--episodes", "44", "--out", str(clean), "--no-progress"]) == 0
    got, ref = read_episodes(cut), read_episodes(clean)
    assert got["episode"].tolist() == list(range(44))
    for key in ("reward", "A", "lambda", "distance_m"):
        np.testing.assert_array_equal(got[key], ref[key])
    history = json.loads((cut / "history.jsonl").read_text().splitlines()[-1])
    assert list(history["passed_over"]) == ["30"]


@pytest.mark.parametrize(
    "learner, bad",
    [
        ("batched", "hub/state_0000020.npz"),
        ("sb3", "agents/agent002_ep0000020.zip"),
        ("batched", "agents/batched_ep0000020.pt"),
    ],
)
def test_study_falls_back_past_an_unreadable_checkpoint(tmp_path, capsys, learner, bad):
    base = tmp_path / "base"
    run_study(StudyConfig(**STUDY, episodes=26, learner=learner), base, progress=False)
    cut, clean = tmp_path / "cut", tmp_path / "clean"
    shutil.copytree(base, cut)
    shutil.copytree(base, clean)
    _cut(cut / bad)
    (clean / "hub" / "complete_0000020").unlink()  # the clean resume from checkpoint 10
    capsys.readouterr()
    resume_study(cut, episodes=30, progress=False)
    note = capsys.readouterr().err.strip().splitlines()
    assert len(note) == 1 and "checkpoint 20 cannot be read" in note[0] and Path(bad).name in note[0]
    assert (cut / "unreadable" / "0000020" / Path(bad).name).exists()
    resume_study(clean, episodes=30, progress=False)
    assert _study_pairs(cut) == [(a, e) for a in range(4) for e in range(30)]
    a, b = read_results(cut), read_results(clean)
    for col in ("reward", "distance_m", "A", "lambda"):
        assert a.column(col).to_pylist() == b.column(col).to_pylist()


def test_train_without_a_readable_checkpoint_changes_nothing(small_run, tmp_path, capsys):
    run = tmp_path / "R"
    shutil.copytree(small_run, run)
    for p in (run / "checkpoints").glob("ckpt_*.zip"):
        _cut(p)
    before = _snapshot(run)
    with pytest.raises(SystemExit) as stop:
        main(["train", "--resume", "--episodes", "60", "--out", str(run), "--no-progress"])
    assert stop.value.code == 2
    line = _error_line(capsys.readouterr().err)
    for n in (10, 20, 30):
        assert f"ckpt_{n:07d}.zip" in line
    assert "nothing was changed" in line
    assert _snapshot(run) == before


def test_study_without_a_readable_checkpoint_changes_nothing(tmp_path, capsys):
    out = tmp_path / "S"
    run_study(StudyConfig(**STUDY, episodes=26, learner="batched"), out, progress=False)
    _cut(out / "results" / "part-0000000-0000010.parquet", 100)  # every checkpoint's episodes 0-9
    before = _snapshot(out)
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main(["study", "--resume", "--episodes", "30", "--out", str(out), "--no-progress"])
    assert stop.value.code == 2
    line = _error_line(capsys.readouterr().err)
    assert "part-0000000-0000010.parquet" in line and "nothing was changed" in line
    assert _snapshot(out) == before


# --- a write that fails ---------------------------------------------------------------------------


def _fail_writing(monkeypatch, name_part: str) -> None:
    """The disk fills up while a file whose name holds ``name_part`` is being written."""
    from warpworm.rundir import files

    real = files.os.fsync

    def fsync(fd):
        if name_part in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(files.os, "fsync", fsync)


@pytest.mark.parametrize("learner", ["sb3", "batched"])
def test_a_failed_checkpoint_write_leaves_the_previous_one(tmp_path, monkeypatch, capsys, learner):
    run = tmp_path / "R"
    _fail_writing(monkeypatch, "ckpt_0000020")
    with pytest.raises(SystemExit) as stop:
        main(
            [
                "train",
                "--episodes",
                "30",
                "--checkpoint-every",
                "10",
                "--episode-duration",
                "0.02",
                "--learner",
                learner,
                "--out",
                str(run),
                "--no-progress",
            ]
        )
    assert stop.value.code == 2
    line = _error_line(capsys.readouterr().err)
    assert "No space left on device" in line and "newest checkpoint, at 10 episodes, is intact" in line
    assert sorted(p.name for p in (run / "checkpoints").iterdir() if p.is_file()) == sorted(
        ["ckpt_0000010.npz", "ckpt_0000010.zip"] + (["ckpt_0000010.pt"] if learner == "batched" else [])
    )
    monkeypatch.undo()
    assert main(["train", "--resume", "--out", str(run), "--no-progress"]) == 0
    assert read_episodes(run)["episode"].tolist() == list(range(30))
    assert json.loads((run / "history.jsonl").read_text().splitlines()[-1])["episode"] == 10


def test_a_failed_study_write_leaves_the_previous_checkpoint(tmp_path, monkeypatch, capsys):
    out = tmp_path / "S"
    _fail_writing(monkeypatch, "state_0000020")
    with pytest.raises(SystemExit) as stop:
        main(
            [
                "study",
                "--corners",
                "2,7",
                "--seeds",
                "1",
                "--episodes",
                "30",
                "--checkpoint-every",
                "10",
                "--episode-duration",
                "0.02",
                "--learner",
                "batched",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
    assert stop.value.code == 2
    line = _error_line(capsys.readouterr().err)
    assert "No space left on device" in line and "newest checkpoint, at 10 episodes, is intact" in line
    assert sorted(p.name for p in (out / "hub").glob("complete_*")) == ["complete_0000010"]
    assert not list(out.rglob(".*partial*"))
    monkeypatch.undo()
    resume_study(out, progress=False)
    assert _study_pairs(out) == [(a, e) for a in range(4) for e in range(30)]


# --- the trust boundary ---------------------------------------------------------------------------

SB3_PICKLES = (
    "model.zip",
    "vecnormalize.pkl",
    "ckpt_*.zip",
    "ckpt_*.vecnormalize.pkl",
    "agent*_final.zip",
    "agent*_ep*.zip",
)
"""SB3's own formats: pickles, loaded only from runs one trusts (docs/design.md)."""


def _load_without_pickle(path: Path) -> str:
    """Load ``path`` whole by what it is; returns its kind. Fails on a kind no rule covers."""
    import tomllib

    import pyarrow.parquet as pq
    import torch

    name = path.name
    if any(path.match(p) for p in SB3_PICKLES):
        return "sb3"
    if name.startswith("events.out.tfevents"):
        from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

        list(EventFileLoader(str(path)).Load())
        return "tensorboard"
    if path.suffix in (".npz", ".npy"):
        data = np.load(path, allow_pickle=False)
        if path.suffix == ".npz":
            [data[k] for k in data.files]
        return "numpy"
    if path.suffix == ".pt":
        torch.load(path, map_location="cpu", weights_only=True)
        return "torch"
    if path.suffix == ".parquet":
        pq.read_table(path)
        return "parquet"
    if path.suffix == ".json" or name.startswith("complete_"):
        json.loads(path.read_text())
        return "json"
    if path.suffix == ".jsonl":
        [json.loads(x) for x in path.read_text().splitlines()]
        return "json"
    if path.suffix == ".csv":
        list(csv.reader(path.open()))
        return "csv"
    if path.suffix == ".toml":
        tomllib.loads(path.read_text())
        return "toml"
    if name == LOCK_NAME:
        return "lock"
    raise AssertionError(f"{path}: a file kind no loading rule covers; say how it loads without pickle")


def test_everything_but_sb3_files_loads_with_pickle_disabled(small_run, tmp_path, monkeypatch):
    import pickle

    study = tmp_path / "S"
    run_study(StudyConfig(**STUDY, episodes=20, learner="batched"), study, progress=False)
    batched = tmp_path / "B"
    train(RunConfig(episodes=8, checkpoint_every=4, learner="batched", **SHORT), batched, progress=False)

    def no_pickle(*args, **kwargs):
        raise AssertionError("pickle used")

    for name in ("load", "loads"):
        monkeypatch.setattr(pickle, name, no_pickle)
    kinds = {}
    for folder in (small_run, batched, study):
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                kinds.setdefault(_load_without_pickle(p), []).append(p.name)
    assert {"numpy", "torch", "parquet", "json", "csv", "sb3", "tensorboard"} <= set(kinds)
