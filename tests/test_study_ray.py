"""A study sharded over Ray (local, 2 workers): same per-agent results as unsharded; a killed worker
is restarted by Ray from its shard's checkpoint and the study still yields exactly the full set."""

import os
import signal
import threading
import time

import numpy as np
import pytest

from warpworm.study import StudyConfig, read_results, run_study
from warpworm.study.distributed import run_study_ray
from warpworm.study.figures import timing_section


@pytest.fixture(autouse=True)
def _ray_is_installed():
    """These tests need Ray (the test extra installs it: pip install -e ".[test]"). Imported here,
    not at module level, so that a host without Ray (the GPU machine) still collects the rest of
    the suite; where Ray is missing these tests error, they are not skipped."""
    import ray  # noqa: F401


TINY = dict(
    corners=[3, 6], seeds=1, episodes=20, checkpoint_every=10, episode_duration=0.02, workers=1, dtype="float64"
)


def _by_agent(table):
    out = {}
    for a in sorted(set(table.column("agent").to_pylist())):
        rows = np.nonzero(table.column("agent").to_numpy() == a)[0]
        out[a] = {k: np.asarray(table.column(k).to_pylist(), dtype=float)[rows] for k in ("episode", "reward", "A")}
    return out


def test_sharded_equals_unsharded_and_survives_a_killed_worker(tmp_path):
    run_study(StudyConfig(**TINY), tmp_path / "plain", progress=False)
    plain = _by_agent(read_results(tmp_path / "plain"))

    run_study_ray(StudyConfig(**TINY), tmp_path / "sharded", shards=2)
    sharded = _by_agent(read_results(tmp_path / "sharded"))
    assert sorted(sharded) == sorted(plain) == [0, 1, 2, 3]
    for a in plain:
        for k in ("episode", "reward", "A"):
            np.testing.assert_array_equal(sharded[a][k], plain[a][k])

    # kill shard 0's Ray worker once it has a complete checkpoint; Ray restarts the task, which resumes
    out = tmp_path / "killed"
    cfg = StudyConfig(**{**TINY, "episodes": 40})
    shard0 = out / "shards" / "000"
    killed = {}

    def killer():
        deadline = time.time() + 240
        while time.time() < deadline:
            if list((shard0 / "hub").glob("complete_*")) and (shard0 / "worker.pid").exists():
                pid = int((shard0 / "worker.pid").read_text())
                os.kill(pid, signal.SIGKILL)
                killed["pid"] = pid
                return
            time.sleep(0.05)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    run_study_ray(cfg, out, shards=2)
    t.join(timeout=1)
    assert "pid" in killed
    assert int((shard0 / "worker.pid").read_text()) != killed["pid"]  # it ran again in a new worker
    table = read_results(out)
    pairs = sorted(zip(table.column("agent").to_pylist(), table.column("episode").to_pylist()))
    assert pairs == [(a, e) for a in range(4) for e in range(40)]
    md = timing_section(out)  # one section per shard; shard 0 ran in two segments (killed, resumed)
    assert "## Time, shard 000" in md and "## Time, shard 001" in md
    assert md.count("Measured wall time of the whole study") == 2 and "over 2 segment(s)" in md
