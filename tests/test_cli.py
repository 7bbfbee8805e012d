"""The command line's embedded jobs run and fail loudly on bad input; a user's mistake is one line
on stderr (``warpworm <command>: error: ...``) and exit code 2, found before anything is simulated."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warpworm.cli import main
from warpworm.worm import build_lattice_worm, named_activation


def test_worm_job_runs(capsys):
    assert main(["worm", "--patterns", "all,level:6", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "| all |" in out and "| level:6 |" in out


@pytest.mark.parametrize("name", ["level:9", "muscle:42", "1.5", "sideways"])
def test_bad_pattern_names_raise(name):
    with pytest.raises(ValueError, match="activation|pattern"):
        named_activation(build_lattice_worm(), name)


def test_named_patterns():
    worm = build_lattice_worm()
    assert named_activation(worm, "level:2").sum() == 6
    assert named_activation(worm, "muscle:5").tolist() == list(np.eye(42)[5])
    assert 0 < named_activation(worm, "side").sum() < 42


# --- the command line as a user meets it: one-line errors, exit code 2, no traceback ------------

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run(
        [sys.executable, "-m", "warpworm", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120
    )


def _assert_user_error(res: subprocess.CompletedProcess, command: str, *needles: str) -> None:
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f"warpworm {command}: error:"), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["train", "--episodes", "-5"], "--episodes"),
        (["train", "--episodes", "0"], "--episodes"),
        (["train", "--episodes", "many"], "--episodes"),  # argparse's own error, in the same one-line form
        (["train", "--corner", "9"], "--corner"),
        (["train", "--corner", "0"], "1-8"),
        (["train", "--resume"], "--out"),
        (["study", "--corners", "1,9"], "--corners"),
        (["study", "--checkpoint-every", "3"], "--checkpoint-every"),
        (["record", "--activation", "all"], "--rrd"),
        (["demo", "--worlds", "0"], "--worlds"),
    ],
)
def test_bad_values_are_one_line_errors(args, needle):
    _assert_user_error(_cli(*args), args[0], needle)


def test_missing_folders_are_one_line_errors(tmp_path):
    missing = str(tmp_path / "no_such_run")
    _assert_user_error(_cli("eval", missing), "eval", missing, "no such folder")
    _assert_user_error(_cli("eval", str(tmp_path)), "eval", "run.json")  # a folder, but no run
    _assert_user_error(_cli("record", "--run", missing, "--rrd", str(tmp_path / "a.rrd")), "record", missing)
    _assert_user_error(_cli("figures", str(tmp_path)), "figures", "study.json")
    _assert_user_error(_cli("progress", str(tmp_path)), "progress", "study.json")
    _assert_user_error(_cli("progress", missing), "progress", "no such folder")
    _assert_user_error(_cli("study", "--resume", "--out", str(tmp_path)), "study", "study.json")


def test_a_study_resumes_with_its_own_learner(tmp_path):
    (tmp_path / "study.json").write_text(json.dumps(dict(config=dict(learner="batched"))))
    _assert_user_error(
        _cli("study", "--resume", "--learner", "sb3", "--out", str(tmp_path)),
        "study",
        "--learner sb3 (the study has --learner batched)",
    )


def test_unwritable_output_is_a_one_line_error(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    out = str(a_file / "run")
    _assert_user_error(_cli("train", "--episodes", "2", "--out", out), "train", out, "not a folder")
    _assert_user_error(_cli("study", "--episodes", "2", "--out", out), "study", "not a folder")
    _assert_user_error(_cli("record", "--activation", "all", "--rrd", str(a_file / "x.rrd")), "record")


def test_a_run_is_not_overwritten(tmp_path):
    (tmp_path / "run.json").write_text("{}")
    _assert_user_error(_cli("train", "--episodes", "2", "--out", str(tmp_path)), "train", "--resume")


def test_a_device_that_is_not_there_is_a_one_line_error():
    import warp as wp

    if wp.get_cuda_device_count() == 0:
        _assert_user_error(_cli("train", "--episodes", "2", "--device", "cuda:0"), "train", "cuda:0", "--device cpu")
        _assert_user_error(_cli("demo", "--device", "cuda"), "demo", "cuda")
    else:
        bad = f"cuda:{wp.get_cuda_device_count()}"
        _assert_user_error(_cli("train", "--episodes", "2", "--device", bad), "train", bad)
    _assert_user_error(_cli("demo", "--device", "gpu7"), "demo", "gpu7")


def test_debug_shows_the_traceback(tmp_path):
    for args in (["--debug", "eval", str(tmp_path / "none")], ["eval", str(tmp_path / "none"), "--debug"]):
        res = _cli(*args)
        assert res.returncode != 0 and "Traceback" in res.stderr and "FileNotFoundError" in res.stderr


def test_version():
    from warpworm import __version__

    res = _cli("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"warpworm {__version__}" and not res.stderr.strip()


def test_in_process_user_errors_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        main(["eval", str(tmp_path)])
    assert err.value.code == 2
    assert capsys.readouterr().err.startswith("warpworm eval: error:")


def test_warp_is_quiet_unless_verbose():
    quiet = _cli("worm", "--patterns", "all", "--no-progress")
    assert quiet.returncode == 0 and "Module " not in quiet.stdout + quiet.stderr
    assert "Warp CUDA warning" not in quiet.stderr and "initialized" not in quiet.stdout
    loud = _cli("--verbose", "worm", "--patterns", "all", "--no-progress")
    assert loud.returncode == 0 and "Module " in loud.stdout + loud.stderr
