"""The study: end to end on a tiny grid, schema, figures, kill + resume, and lockstep correctness."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_first_rollout_matches
from test_analysis import cli_ok, cli_refuses

from warpworm.analysis.branch import branch as branch_study
from warpworm.study import StudyConfig, read_results, resume_study, run_study, study_timing
from warpworm.study.figures import load, make_all, results_table

ROOT = Path(__file__).resolve().parent.parent
TINY = dict(corners=[2, 7], seeds=1, episodes=30, checkpoint_every=10, episode_duration=0.02, workers=2)
SCHEMA = [
    "episode",
    "agent",
    "corner",
    "adaptive",
    "seed",
    "reward",
    "distance_m",
    "success_tier",
    "unstable",
    "A",
    "lambda",
    "force",
    "strain",
]


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "run"
    summary = run_study(StudyConfig(**TINY), out, progress=False)
    return out, summary


def test_tiny_study_runs_with_the_documented_schema(tiny_study):
    out, summary = tiny_study
    assert summary["agents"] == 4 and summary["episodes"] == 30
    import warp as wp  # the machine it ran on, with the versions that decide its numbers

    host = json.loads((out / "summary.json").read_text())["host"]
    assert host == summary["host"] and host["cpu_cores"] >= 1 and host["machine"] and "gpu" not in host
    assert host["packages"]["warp-lang"] == wp.config.version and set(host["packages"]) >= {"torch", "numpy"}
    t = read_results(out)
    assert t.column_names == SCHEMA and t.num_rows == 4 * 30
    assert t.schema.field("A").type.list_size == 42
    ep = t.column("episode").to_numpy().reshape(4, 30)
    assert (ep == np.arange(30)).all()
    agents = json.loads((out / "study.json").read_text())["agents"]
    assert [(a["corner"], a["adaptive"]) for a in agents] == [(2, True), (2, False), (7, True), (7, False)]
    lam = np.stack(t.column("lambda").to_numpy(zero_copy_only=False)).reshape(4, 30, 42)
    assert np.all(lam[1] == 2000.0) and np.all(lam[0, -1] >= lam[0, 0])  # non-adaptive stays, adaptive grows
    for a in range(4):
        assert (out / "agents" / f"agent{a:03d}_final.zip").exists()


def test_progress_log_tells_the_rate(tiny_study):
    out, summary = tiny_study
    lines = [json.loads(x) for x in (out / "hub" / "progress.jsonl").read_text().splitlines()]
    assert [ln["episode"] for ln in lines] == [10, 20, 30]
    assert all(ln["episodes"] == 30 and ln["agents"] == 4 and ln["segment_start"] == 0 for ln in lines)
    walls = [ln["wall_s"] for ln in lines]
    assert walls == sorted(walls) and walls[-1] <= summary["wall_s"]
    t = study_timing(out)
    assert t["episodes_done"] == 30 and len(t["segments"]) == 1 and t["segments"][0]["episodes"] == 30
    assert t["s_per_tick"] == pytest.approx((walls[2] - walls[0]) / 20)
    assert 0 < t["simulate_s_per_tick"] < t["s_per_tick"] and not t["rate_includes_startup"]
    assert t["setup_s"] > 0 and t["setup_s"] == pytest.approx(summary["setup_s"], abs=1e-4)
    assert t["measured_wall_s"] == pytest.approx(walls[-1] + t["setup_s"])


def test_figures_render(tiny_study):
    out, _ = tiny_study
    paths = make_all(out)
    names = {p.name for p in paths}
    for stem in ("training_curves", "max_reward", "adaptation_history", "activation_heatmap"):
        assert f"{stem}.png" in names and f"{stem}.pdf" in names
    md = (out / "figures" / "results.md").read_text()
    assert (
        "| 2 |" in md
        and "## Per agent" in md
        and "| 3 | 7 | non-adaptive | 101 |" in md
        and "## Time" in md
        and "Measured wall time of the whole study" in md
    )
    assert "Partial" not in md and "Extrapolated" not in md
    import warp as wp  # the machine the study ran on, from summary.json's host record

    assert "## Machine\n\n" in md and f"warp-lang {wp.config.version}" in md and "CPU cores" in md


def test_lockstep_agent_equals_the_same_agent_trained_alone(tmp_path):
    """Agent 2 (corner 7, adaptive, seed 101) inside a 4-agent float64 study vs the same agent trained
    alone through ``warpworm train`` (same seed, float64): the same transitions, bitwise."""
    from warpworm.training import RunConfig, read_episodes, train

    run_study(StudyConfig(**{**TINY, "dtype": "float64"}), tmp_path / "study", progress=False)
    train(
        RunConfig(
            corner=7, adaptive=True, seed=101, episodes=30, dtype="float64", episode_duration=0.02, checkpoint_every=10
        ),
        tmp_path / "alone",
        progress=False,
    )
    batch, alone = read_results(tmp_path / "study"), read_episodes(tmp_path / "alone")
    rows = np.nonzero(batch.column("agent").to_numpy() == 2)[0]
    for col in ("reward", "distance_m"):  # float64 in both files (the CSV keeps 17 significant digits)
        np.testing.assert_array_equal(np.asarray(batch.column(col).to_pylist())[rows], alone[col])
    for col in ("A", "lambda"):  # per-muscle columns are stored as float32 in the study's parquet
        b = np.asarray(batch.column(col).to_pylist(), dtype=np.float32)[rows]
        np.testing.assert_array_equal(b, alone[col].astype(np.float32))


def _kill_after_a_checkpoint(cmd: list[str], out, poll: float) -> None:
    """Run the study command ``cmd`` and SIGKILL it once a checkpoint is complete and more episodes
    ran (at most 180 s)."""
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 180
    while time.time() < deadline:
        if len(list((out / "hub").glob("complete_*"))) >= 1 and len(list((out / "results").glob("part-*"))) >= 2:
            break
        time.sleep(poll)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def test_killed_study_resumes_to_exactly_the_full_set(tmp_path):
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "warpworm",
        "study",
        "--corners",
        "2,7",
        "--seeds",
        "1",
        "--episodes",
        "40",
        "--checkpoint-every",
        "10",
        "--episode-duration",
        "0.02",
        "--workers",
        "2",
        "--out",
        str(out),
        "--no-progress",
    ]
    _kill_after_a_checkpoint(cmd, out, poll=0.05)
    time.sleep(1.0)  # the orphaned workers notice the closed pipe and exit
    partial = study_timing(out)
    assert 10 <= partial["episodes_done"] < 40 and "measured_wall_s" not in partial
    md = results_table(load(out))
    assert "**Partial study**" in md and "of 40 episodes per agent" in md
    resumed = subprocess.run(
        cmd[:-1] + ["--resume", "--no-progress"], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    t = read_results(out)
    pairs = sorted(zip(t.column("agent").to_pylist(), t.column("episode").to_pylist()))
    assert pairs == [(a, e) for a in range(4) for e in range(40)]
    t = study_timing(out)
    assert len(t["segments"]) == 2 and t["episodes_done"] == 40 and t["segments"][1]["start"] >= 10
    assert t["measured_wall_s"] == pytest.approx(sum(s["wall_s"] + s["setup_s"] for s in t["segments"]))
    assert "study: episode 40/40 (4 agents)" in resumed.stdout


def test_batched_learner_study_equals_the_sb3_study(tiny_study, tmp_path):
    """The same tiny study with ``learner="batched"``: the same schema and files; the first rollout
    (episodes 0 and 1, before any update) the SB3 workers' to float32 rounding (same seeds, same
    random streams; bitwise where the CPU's BLAS allows: tests/conftest.py), every later action within float32
    rounding of theirs (the batched value head sums in
    another order: tests/test_batched_ppo.py)."""
    out_sb3, _ = tiny_study
    out = tmp_path / "batched"
    summary = run_study(StudyConfig(**{**TINY, "learner": "batched"}), out, progress=False)
    assert summary["learner"] == "batched" and summary["learner_device"] == "cpu" and summary["agents_s"] > 0
    assert summary["learner_cuda_graph"] is False  # CUDA graphs are for CUDA devices
    assert json.loads((out / "study.json").read_text())["config"]["learner"] == "batched"
    ref, t = read_results(out_sb3), read_results(out)
    assert t.column_names == SCHEMA and t.num_rows == 4 * 30
    for col in ("episode", "agent", "corner", "adaptive", "seed"):
        assert t.column(col).to_pylist() == ref.column(col).to_pylist()
    a_ref = np.asarray(ref.column("A").to_pylist(), dtype=np.float32).reshape(4, 30, 42)
    a = np.asarray(t.column("A").to_pylist(), dtype=np.float32).reshape(4, 30, 42)
    assert_first_rollout_matches(
        a[:, :2],
        a_ref[:, :2],
        np.asarray(t.column("reward").to_pylist()).reshape(4, 30)[:, :2],
        np.asarray(ref.column("reward").to_pylist()).reshape(4, 30)[:, :2],
    )
    np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-5)
    assert sorted(p.name for p in (out / "hub").glob("complete_*")) == ["complete_0000010", "complete_0000020"]
    for a_id in range(4):
        assert (out / "agents" / f"agent{a_id:03d}_final.zip").exists()
    from stable_baselines3 import PPO

    PPO.load(str(out / "agents" / "agent002_final.zip"), device="cpu")
    # an agent's policy read back from the batched checkpoint is the SB3 worker's at the same episode
    import torch

    from warpworm.study.recorded import agent_policy

    data = load(out)
    obs_dim = PPO.load(str(out / "agents" / "agent002_final.zip"), device="cpu").observation_space.shape[0]
    obs = torch.as_tensor(np.random.default_rng(0).normal(size=(3, obs_dim)), dtype=torch.float32)
    batched = agent_policy(out, data, 2, 20, obs_dim, 42)
    sb3 = agent_policy(out_sb3, load(out_sb3), 2, 20, obs_dim, 42)
    with torch.no_grad():
        np.testing.assert_allclose(
            batched.predict_values(obs).numpy(), sb3.predict_values(obs).numpy(), rtol=0, atol=1e-4
        )
    # the batched learner restores its random streams from the checkpoint: a control branch repeats the study
    branch = tmp_path / "branch"
    branch_study(out, 20, branch, {})
    resume_study(branch, progress=False)
    again = load(branch)
    for k in ("A", "lambda", "reward", "distance_m"):
        np.testing.assert_array_equal(again[k], data[k])


def test_killed_batched_study_resumes_to_exactly_the_full_set(tmp_path):
    """SIGKILL a ``--learner batched`` study after a complete checkpoint, resume it: every (agent,
    episode) exactly once, and the results equal an uninterrupted batched study's bitwise (the
    checkpoint holds the random streams)."""
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "warpworm",
        "study",
        "--corners",
        "2,7",
        "--seeds",
        "1",
        "--episodes",
        "40",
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
    _kill_after_a_checkpoint(cmd, out, poll=0.02)
    partial = study_timing(out)
    assert 10 <= partial["episodes_done"] < 40
    resumed = subprocess.run(
        cmd[:-1] + ["--resume", "--no-progress"], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "study: episode 40/40 (4 agents)" in resumed.stdout and "batched learner on cpu" in resumed.stdout
    t = read_results(out)
    pairs = sorted(zip(t.column("agent").to_pylist(), t.column("episode").to_pylist()))
    assert pairs == [(a, e) for a in range(4) for e in range(40)]
    timing = study_timing(out)
    assert len(timing["segments"]) == 2 and timing["episodes_done"] == 40 and timing["segments"][1]["start"] >= 10
    whole = tmp_path / "whole"
    run_study(StudyConfig(**{**TINY, "episodes": 40, "learner": "batched"}), whole, progress=False)
    ref = read_results(whole)
    for col in ("reward", "distance_m", "A", "lambda"):
        assert t.column(col).to_pylist() == ref.column(col).to_pylist(), col


def _progress(out, lines, parts):
    (out / "hub").mkdir(parents=True)
    (out / "results").mkdir()
    (out / "hub" / "progress.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    for a, b in parts:
        (out / "results" / f"part-{a:07d}-{b:07d}.parquet").write_text("")


def _line(episode, start, wall, target=100):
    return dict(
        episode=episode,
        episodes=target,
        agents=4,
        segment_start=start,
        setup_s=3.0,
        wall_s=wall,
        simulate_s=wall / 2,
        agents_s=wall / 4,
        io_s=0.0,
    )


def test_study_timing_edge_cases(tmp_path):
    # one part only: the rate is the first part's, start-up included, and says so
    _progress(tmp_path / "a", [_line(50, 0, 10.0)], [(0, 50)])
    t = study_timing(tmp_path / "a")
    assert t["rate_includes_startup"] and t["s_per_tick"] == pytest.approx(0.2) and t["startup_s"] == 0.0
    assert t["full_run_estimate_s"] == pytest.approx(3.0 + 0.2 * 100) and "measured_wall_s" not in t
    # a run logged its last part, was killed before the checkpoint completed, was resumed from 50 and
    # killed again before its first part: the episodes on disk (50), not the log's furthest (100), count
    _progress(tmp_path / "b", [_line(50, 0, 10.0), _line(100, 0, 18.0)], [(0, 50)])
    t = study_timing(tmp_path / "b")
    assert t["episodes_done"] == 50 and "measured_wall_s" not in t
    assert not t["rate_includes_startup"] and t["s_per_tick"] == pytest.approx(8.0 / 50)
    assert t["startup_s"] == pytest.approx(10.0 - 8.0)
    # resumed twice from the same checkpoint, then completed: three segments, each wall + set-up summed
    lines = [_line(50, 0, 10.0), _line(60, 50, 4.0), _line(60, 50, 5.0), _line(100, 50, 9.0)]
    _progress(tmp_path / "c", lines, [(0, 50), (50, 100)])
    t = study_timing(tmp_path / "c")
    assert [s["start"] for s in t["segments"]] == [0, 50, 50] and t["episodes_done"] == 100
    assert t["measured_wall_s"] == pytest.approx(10.0 + 4.0 + 9.0 + 3 * 3.0)


def test_partial_note_takes_the_slowest_agent_and_the_backend():
    reward = np.full((4, 40), np.nan)
    reward[:2, :20] = 0.0  # shard 0 stopped at 20
    reward[2:, :] = 0.0  # shard 1 finished
    data = dict(
        agents=[dict(agent=i, corner=2, adaptive=True, seed=101) for i in range(4)],
        config=dict(episodes=40),
        backend="ray",
        reward=reward,
    )
    from warpworm.study.figures import _partial_note

    note = " ".join(_partial_note(data))
    assert "20 to 40 of 40 episodes per agent (50.0% complete)" in note and "--resume --backend ray" in note
    data["reward"] = np.zeros((4, 40))
    assert _partial_note(data) == []


def test_progress_command_reports_a_study(tiny_study, capsys, tmp_path):
    from warpworm.cli import main

    out, _ = tiny_study
    assert main(["progress", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Steady state:" in text and "Measured wall time of the whole study" in text and "Last result part" in text
    with pytest.raises(SystemExit) as err:
        main(["progress", str(tmp_path)])
    assert err.value.code == 2 and "no hub/progress.jsonl" in capsys.readouterr().err


def test_results_table_says_how_many_agents_a_first_success_mean_is_over():
    """Corner 1: 2 of 3 adaptive agents succeed (first at episodes 3 and 5), no non-adaptive one."""
    E = 10
    agents = [dict(agent=i, corner=1, adaptive=i < 3, seed=101 + i % 3) for i in range(6)]
    tier = np.zeros((6, E))
    tier[0, 2:] = 2
    tier[1, 4:] = 2
    data = dict(
        agents=agents,
        config=dict(episodes=E),
        backend="local",
        reward=np.where(tier == 2, 2.0, 0.0),
        unstable=np.zeros((6, E)),
        success_tier=tier,
    )
    row = next(line for line in results_table(data).splitlines() if line.startswith("| 1 |"))
    assert "| 4 +- 1 (2 of 3) | never (0 of 3) |" in row


def test_a_comparison_json_stands_in_for_its_study(tiny_study, tmp_path, capfd):
    """``warpworm compare`` takes a study directory or an earlier ``comparison.json``: the same rows,
    the same table; anything else is refused with the reason."""
    study, _ = tiny_study
    cli_ok("compare", study, "--out", tmp_path / "a")
    cli_ok("compare", tmp_path / "a" / "comparison.json", study, "--out", tmp_path / "b")
    rows_a = json.loads((tmp_path / "a" / "comparison.json").read_text())
    rows_b = json.loads((tmp_path / "b" / "comparison.json").read_text())
    assert rows_b == rows_a + rows_a
    table, *sections_a = (tmp_path / "a" / "comparison.md").read_text().split("\n## ")
    table_b, *sections_b = (tmp_path / "b" / "comparison.md").read_text().split("\n## ")
    table = table.splitlines()
    assert table_b.splitlines() == table + table[2:]
    assert sections_b == sections_a and sections_a[0].startswith("Use and ceiling")  # the study given twice once
    assert sections_a[1].startswith("Holding at the end") and (tmp_path / "a" / "holding.json").is_file()
    data = load(study)  # the late activations' bang-bang share, recomputed from the results
    for c, row in rows_a[0]["corners"].items():
        i = next(k for k, ag in enumerate(data["agents"]) if ag["corner"] == int(c) and ag["adaptive"])
        a = data["A"][i, -500:]
        assert row["saturated_last"] == [float(np.mean((a == 0) | (a == 1)))]
        assert row["success_distance_last_mm"] == [None]  # 0.02 s episodes never reach a corner
        assert len(row["seeds"]) == len(row["first_successes"]) == row["agents"]  # each agent's seed, for pairing
        assert sum(f is not None for f in row["first_successes"]) == row["reached"]
    assert "neither a study directory" in cli_refuses(capfd, "compare", tmp_path / "nothing", "--out", tmp_path / "c")
    cli_ok("compare", study, study, "--out", tmp_path / "d", "--figure")  # one condition: nothing pairs
    assert (tmp_path / "d" / "reach.png").stat().st_size > 0 and not (tmp_path / "d" / "paired.json").exists()


def test_where_runs_part_finds_the_first_episode_an_option_changes(tiny_study, tmp_path, capfd):
    """``warpworm where-runs-part``: a study against itself never parts; with atrophy the adaptive
    agents keep episode 1's actions and reward and part where the ceilings do, the fixed agents never."""
    from warpworm.analysis.parting import parting

    out, _ = tiny_study
    atrophy = tmp_path / "atrophy"
    run_study(StudyConfig(**TINY, atrophy=True), atrophy, progress=False)
    a, b = load(out), load(atrophy)
    same = parting(a, a)
    assert (
        len(same["pairs"]) == 4
        and all(p["first_parting"] is None and p["episodes_differing"] == 0 for p in same["pairs"])
        and same["unpaired"] == []
    )
    result = parting(a, b)
    for p in result["pairs"]:
        assert p["episodes"] == 30
        if not p["adaptive"]:
            assert p["first_parting"] is None
            continue
        i = next(k for k, ag in enumerate(a["agents"]) if (ag["corner"], ag["adaptive"]) == (p["corner"], True))
        first = np.nonzero((a["lambda"][i] != b["lambda"][i]).any(axis=1))[0][0] + 1
        assert (
            p["first_parting"] == first
            and "lambda" in p["columns_at_parting"]
            and p["episodes_differing"] >= 30 - first
        )
        assert (a["A"][i, 0] == b["A"][i, 0]).all() and a["reward"][i, 0] == b["reward"][i, 0]
    with pytest.raises(ValueError, match="capacity"):
        parting(a, b, columns=("reward", "capacity"))
    cli_ok("where-runs-part", out, atrophy, "--out", tmp_path / "cmp")
    md = (tmp_path / "cmp" / "part.md").read_text()
    assert md.count("| never |") == 2 and json.loads((tmp_path / "cmp" / "part.json").read_text())["atol"] == 0.0
    assert capfd.readouterr().out.endswith(md + "\n")  # printed as written
    assert "--atol must be at least 0" in cli_refuses(
        capfd, "where-runs-part", out, atrophy, "--out", tmp_path / "x", "--atol", "-1"
    )
    assert "not in both studies" in cli_refuses(
        capfd, "where-runs-part", out, atrophy, "--out", tmp_path / "x", "--columns", "reward,capacity"
    )


def test_first_seed_extends_a_study_with_new_seeds(tmp_path, capsys):
    """`warpworm study --seeds 2 --first-seed 103` runs seeds 103 and 104 (to add to a study of
    101 and 102); a negative first seed is refused with the flag's name."""
    from warpworm.cli import main

    out = tmp_path / "more"
    assert (
        main(
            [
                "study",
                "--corners",
                "8",
                "--adaptive",
                "adaptive",
                "--seeds",
                "2",
                "--first-seed",
                "103",
                "--episodes",
                "2",
                "--checkpoint-every",
                "2",
                "--episode-duration",
                "0.02",
                "--workers",
                "1",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert [a["seed"] for a in json.loads((out / "study.json").read_text())["agents"]] == [103, 104]
    assert sorted(set(read_results(out).column("seed").to_pylist())) == [103, 104]
    with pytest.raises(SystemExit) as stop:
        main(["study", "--first-seed", "-1", "--out", str(tmp_path / "bad")])
    assert stop.value.code == 2 and "--first-seed must be at least 0, got -1" in capsys.readouterr().err


def _refuses_a_fatigue_study(verb: str, out: Path, tmp_path: Path, capfd, words: str) -> tuple[Path, dict]:
    """Run ``warpworm VERB`` on a copy of the study ``out`` marked as run with fatigue on: it must
    refuse with ``words``. Returns the copy's folder and its study.json content."""
    tired = tmp_path / "tired"
    tired.mkdir(exist_ok=True)
    if not (tired / "results").exists():
        (tired / "results").symlink_to(out / "results")
    info = json.loads((out / "study.json").read_text())
    info["config"]["fatigue"] = True
    (tired / "study.json").write_text(json.dumps(info))
    assert words in cli_refuses(capfd, verb, tired, "--out", tmp_path / "x")
    return tired, info


def test_replay_at_ceilings_gives_back_the_recorded_episodes_and_swaps_them(tiny_study, tmp_path, capfd):
    """``warpworm replay``: every replayed episode gives back the study's distance bit for bit; a
    fixed agent's ceilings never move, so swapping them changes nothing; an adaptive agent's only
    grow, so the reference forces need no activation above 1. Bad input is refused by name."""
    from warpworm.analysis.replay import KINDS, replay, replay_cases, replay_error

    out, _ = tiny_study
    data = load(out)
    cases, skipped = replay_cases(data, list(range(len(data["agents"]))), "5", last=3)
    assert skipped == [] and [c["final_episodes"] for c in cases] == [[28, 30]] * 4
    replay(cases, data["config"], None)
    for c in cases:
        assert c["replay_error_mm"] == 0.0 and c["unstable_replays"] == 0
        k = c["kinds"]
        if c["adaptive"]:
            assert c["muscles_clipped"] == 0 and c["driven_ceiling_change"]["min"] >= 1.0
        else:
            assert c["driven_ceiling_change"]["median"] == 1.0
            assert k["ceilings alone"]["median_mm"] == c["reference_mm"] == k["reference forces"]["median_mm"]
            assert k["policy alone"] == k["final, as recorded"]
        assert set(k) == set(KINDS)
    assert replay_cases(data, [0], "last-success", last=3) == ([], [0])  # 0.02 s episodes never reach a corner
    nan = float("nan")  # an unstable episode is given back where its replay is unstable too
    assert replay_error(np.array([1.0, nan]), np.array([1.0, nan])) == 0.0
    assert replay_error(np.array([1.0, 2.0]), np.array([1.0, nan])) == np.inf
    cli_ok("replay", out, "--reference", "5", "--last", "2", "--agents", "1", "--out", tmp_path / "r")
    md = (tmp_path / "r" / "replay.md").read_text()
    assert "| bit for bit |" in md and (tmp_path / "r" / "replay.png").stat().st_size > 0
    rec = json.loads((tmp_path / "r" / "replay.json").read_text())
    assert rec["agents"][0]["agent"] == 1 and rec["command"].startswith(f"warpworm replay {out} --reference 5")
    for bad, words in (
        (["--last", "0"], "--last must be at least 1"),
        (["--agents", "9"], "[9] not in the study"),
        (["--reference", "0"], "episode number >= 1"),
        (["--reference", "31"], "has episodes 1-30"),
        (["--agents", "1,1"], "give each agent once"),
        ([], "none of the chosen agents has a reference episode"),
    ):
        assert words in cli_refuses(capfd, "replay", out, *bad, "--out", tmp_path / "x"), bad
    assert not (tmp_path / "x").exists()
    tired, info = _refuses_a_fatigue_study("replay", out, tmp_path, capfd, "fatigue on cannot be replayed")
    assert "no study.json" in cli_refuses(capfd, "replay", tmp_path, "--out", tmp_path / "x")
    info["config"].update(fatigue=False, worm_config="/elsewhere/worm.toml")  # run with a worm config, copy lost
    (tired / "study.json").write_text(json.dumps(info))
    assert "its copy (worm.toml in the study folder) is missing" in cli_refuses(
        capfd, "replay", tired, "--reference", "5", "--out", tmp_path / "x"
    )


def test_recorded_observations_are_the_ones_the_agents_acted_on(tiny_study):
    """A study's results rebuild every episode's observation: the task's env, stepped through the
    recorded actions from a seeded reset, returns them (the ceilings to float32 rounding, the rest exact)."""
    from warpworm.study.recorded import recorded_observations
    from warpworm.task import WormReachVectorEnv

    out, _ = tiny_study
    data = load(out)
    agents = data["agents"]
    env = WormReachVectorEnv(
        len(agents),
        targets=[a["corner"] for a in agents],
        adaptive=[a["adaptive"] for a in agents],
        episode_duration=TINY["episode_duration"],
    )
    obs, _ = env.reset(seed=0)
    layout = env.observation_layout
    rebuilt = [recorded_observations(data, i, range(30), obs[i], layout, env.lambda0) for i in range(len(agents))]
    ceilings = layout.ceilings
    for e in range(30):
        for i in range(len(agents)):
            np.testing.assert_array_equal(np.delete(rebuilt[i][e], np.r_[ceilings]), np.delete(obs[i], np.r_[ceilings]))
            np.testing.assert_allclose(rebuilt[i][e][ceilings], obs[i][ceilings], rtol=1e-6, atol=0)
        obs, *_ = env.step(data["A"][:, e])
    tired = {**data, "config": {**data["config"], "fatigue": True}}
    with pytest.raises(ValueError, match="capacity"):
        recorded_observations(tired, 0, range(3), obs[0], layout, env.lambda0)


def test_update_signal_reads_each_rollouts_reward_and_value_contrast(tiny_study, tmp_path, capfd):
    """``warpworm update-signal``: pairs within a rollout, their tiers, contrasts and which draw the
    advantage favours, by hand and on the tiny study; bad windows and studies are refused by name."""
    from warpworm.analysis.update_signal import pair_signal, rollout_pairs

    j, l = rollout_pairs(np.arange(10, 16), 2)
    assert j.tolist() == [10, 12, 14] and l.tolist() == [11, 13, 15]
    j, l = rollout_pairs(np.arange(3, 9), 3)  # rollouts 3-5 and 6-8: three pairs each
    assert list(zip(j.tolist(), l.tolist())) == [(3, 4), (3, 5), (4, 5), (6, 7), (6, 8), (7, 8)]
    # pair 1: one tier, the farther draw has the larger advantage (its V is lower); pair 2 straddles d;
    # pair 3: one tier, rewards 1e-10 apart, equal in float32 as SB3 stores them, and equal values: tied
    reward = np.array([0.5 - 1.2e-6, 0.5 - 1.3e-6, 2.0 - 0.8e-6, 0.5 - 1.1e-6, 2.0 - 1.0e-9, 2.0 - 1.1e-9])
    value = np.array([0.5003, 0.5001, 1.0, 1.0, 1.9, 1.9])
    distance = np.sqrt(np.array([1.2e-6, 1.3e-6, 0.8e-6, 1.1e-6, 1.0e-9, 1.1e-9]))
    tier = np.array([1, 1, 2, 1, 2, 2])
    s = pair_signal(reward, value, distance, tier, np.array([0, 2, 4]), np.array([1, 3, 5]))
    assert s["pairs"] == 3 and s["straddling"] == 1
    assert s["aligned_straddling"] == 1.0 and s["tied_straddling"] == 0.0
    assert s["aligned_single_tier"] == 0.0 and s["tied_single_tier"] == 0.5 and s["reward_tied_single_tier"] == 0.5
    assert s["reward_contrast_single_tier"] == pytest.approx((1e-7 + 1e-10) / 2)
    assert s["value_contrast"] == 0.0  # the median of 2e-4, 0 and 0
    out, _ = tiny_study
    cli_ok("update-signal", out, "--last", "20", "--out", tmp_path / "s")
    rows = json.loads((tmp_path / "s" / "signal.json").read_text())["agents"]
    assert [r["agent"] for r in rows] == [0, 1, 2, 3] and all(r["checkpoints"] == [10, 20] for r in rows)
    for r in rows:
        assert (
            r["episodes"] == [11, 30] and r["pairs"] <= 9 and 0.0 <= r["clipped_draws"] <= 1.0
        )  # not the untrained last
        assert r["policy_std"] > 0 and np.isfinite(r["median_value"])
    assert "| 11-30 |" in (tmp_path / "s" / "signal.md").read_text()
    assert (tmp_path / "s" / "signal.png").stat().st_size > 0
    for bad, words in (
        (["--last", "1"], "--last must be at least 2"),
        (["--last", "25"], "no checkpoint"),
        (["--last", "30"], "start at the first episode"),
        (["--agents", "9"], "[9] not in the study"),
    ):
        assert words in cli_refuses(capfd, "update-signal", out, *bad, "--out", tmp_path / "x"), bad
    _refuses_a_fatigue_study("update-signal", out, tmp_path, capfd, "fatigue on cannot be read")


def test_a_branched_study_runs_on_from_its_checkpoint_with_the_changed_reward(tiny_study, tmp_path, capfd):
    """``warpworm branch``: a branch keeps the source's episodes before the checkpoint and
    continues with ``--resume``; with nothing changed (the control) and with the reward's distance
    unit changed it draws the same first actions after the branch point, and its rewards follow
    its own formula. Bad branch points and options are refused by name."""
    from warpworm.task import WormReachVectorEnv
    from warpworm.task.reward import reach_reward, success_tier

    n = np.array([0.4e-3, 1.5e-3, 2.5e-3, np.nan])
    phi = np.array([2.0, 0.5, 0.0, 0.0])
    paper = np.where(np.isfinite(n), -(n * n) + phi, -2.0)
    assert np.array_equal(reach_reward(n), paper) and np.array_equal(reach_reward(n, distance_unit=1.0), paper)
    np.testing.assert_allclose(reach_reward(n, distance_unit=1e-3)[:3], [2 - 0.16, 0.5 - 2.25, -6.25], rtol=1e-12)
    assert success_tier(n).tolist() == [2, 1, 0, 0]
    for bad in (0.0, -1e-3, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="reward_distance_unit must be a positive length"):
            WormReachVectorEnv(1, reward_distance_unit=bad)
    out, _ = tiny_study
    runs = {}
    for name, extra in (("control", []), ("sloped", ["--reward-distance-unit", "0.001"])):
        b = tmp_path / name
        cli_ok("branch", out, "--at", "20", "--out", b, *extra)
        assert f"continue it with: warpworm study --resume --out {b}\n" in capfd.readouterr().out
        assert (b / ".warpworm.lock").read_text() == ""  # written under the folder's lock, let go
        resume_study(b, progress=False)
        runs[name] = load(b)
    src = load(out)
    assert json.loads((tmp_path / "sloped" / "branch.json").read_text())["changes"] == {
        "reward_distance_unit": [1.0, 0.001]
    }
    for name, d in runs.items():
        assert d["A"].shape == src["A"].shape
        for k in ("A", "lambda", "reward", "distance_m"):
            np.testing.assert_array_equal(d[k][:, :20], src[k][:, :20])
        unit = 1e-3 if name == "sloped" else 1.0
        np.testing.assert_array_equal(d["reward"][:, 20:], reach_reward(d["distance_m"][:, 20:], distance_unit=unit))
    np.testing.assert_array_equal(runs["sloped"]["A"][:, 20:22], runs["control"]["A"][:, 20:22])  # the same draws
    assert not np.array_equal(runs["sloped"]["reward"][:, 20:22], runs["control"]["reward"][:, 20:22])
    for bad, words in (
        (["--at", "15"], "no complete checkpoint at episode 15"),
        (["--at", "20", "--episodes", "20"], "more than the branch point"),
        (["--at", "20", "--reward-distance-unit", "0"], "must be a positive length"),
        (["--at", "20", "--out", str(tmp_path / "control")], "exists; branch into a new folder"),
    ):
        if "--out" not in bad:
            bad = [*bad, "--out", str(tmp_path / "x")]
        assert words in cli_refuses(capfd, "branch", out, *bad), bad
    assert not (tmp_path / "x").exists()
    assert "no study.json" in cli_refuses(capfd, "branch", tmp_path, "--at", "20", "--out", tmp_path / "x")
    from warpworm.analysis.branches import markdown
    from warpworm.analysis.compare import condition

    assert condition(runs["control"]["config"]) == "adaptation" == condition({})  # older studies: the paper's reward
    assert condition(runs["sloped"]["config"]) == "adaptation + reward -(n/0.001 m)^2"
    cli_ok("compare-branches", tmp_path / "control", tmp_path / "sloped", "--block", "4", "--out", tmp_path / "cmp")
    got = json.loads((tmp_path / "cmp" / "branches.json").read_text())
    assert [r["label"] for r in got["runs"]] == ["control", "reward_distance_unit 0.001"] and got["at"] == 20
    for r, name in zip(got["runs"], ("control", "sloped")):
        d = runs[name]
        for k, ag in enumerate(r["agents"]):
            assert ag["first_episodes"] == [21, 25, 29]
            assert ag["success"][0] == np.mean(d["success_tier"][k, 20:24] == 2)
            assert ag["median_mm"][2] == pytest.approx(1e3 * np.median(d["distance_m"][k, 28:30]), rel=1e-12)
    assert (tmp_path / "cmp" / "branches.png").stat().st_size > 0
    assert (
        got["command"] == f"warpworm compare-branches {tmp_path / 'control'} {tmp_path / 'sloped'} --block 4 --out "
        f"{tmp_path / 'cmp'}"
    )
    longer = {
        **got,
        "runs": [
            got["runs"][0],
            {
                **got["runs"][1],
                "agents": [  # a branch run on past its control's end
                    {
                        **ag,
                        "first_episodes": [*ag["first_episodes"], 33],
                        "success": [*ag["success"], 1.0],
                        "median_mm": [*ag["median_mm"], 0.5],
                    }
                    for ag in got["runs"][1]["agents"]
                ],
            },
        ],
    }
    rows = markdown(longer, dict(command="c", date="d")).splitlines()
    assert rows[4].endswith("| 21- | 25- | 29- | 33- |")
    assert rows[6].startswith("| 0 |") and rows[6].endswith("| - |") and rows[7].endswith("| 100 % / 0.50 |")
    for bad, words in (
        ([str(tmp_path / "sloped"), str(tmp_path / "control")], "must be the control"),
        ([str(out), str(tmp_path / "sloped")], "not a branch"),
        ([str(tmp_path / "control")], "at least one branch"),
    ):
        assert words in cli_refuses(capfd, "compare-branches", *bad, "--out", tmp_path / "x"), bad


def test_a_branch_of_some_agents_runs_their_episodes_as_a_branch_of_all(tiny_study, tmp_path, capfd):
    """``warpworm branch --agents``: the branch holds only the chosen agents (their episodes, the hub's
    rows, their policies), keeps the grid's agent numbers, and runs on exactly as those agents do in
    a branch of all of them (the worlds do not interact; each SB3 agent has its own stream). The
    figures, compare_branches (over the shared agents) and bad --agents values work by number."""
    from warpworm.study.figures import make_all

    out, _ = tiny_study
    branch = ["branch", out, "--at", "20", "--reward-distance-unit", "0.001"]
    for name, extra in (("all", []), ("some", ["--agents", "3,1"])):
        cli_ok(*branch, "--out", tmp_path / name, *extra)
    assert "agents 1, 3" in capfd.readouterr().out
    some = tmp_path / "some"
    info = json.loads((some / "study.json").read_text())
    assert [a["agent"] for a in info["agents"]] == [1, 3] and info["config"]["agent_ids"] == [1, 3]
    assert json.loads((some / "branch.json").read_text())["agents"] == [1, 3]
    assert sorted(p.name for p in (some / "agents").iterdir()) == ["agent001_ep0000020.zip", "agent003_ep0000020.zip"]
    with np.load(some / "hub" / "state_0000020.npz") as st, np.load(out / "hub" / "state_0000020.npz") as full:
        assert set(st.files) == set(full.files)
        for k in st.files:
            np.testing.assert_array_equal(st[k], full[k][[1, 3]])
    for name in ("all", "some"):
        resume_study(tmp_path / name, progress=False)
    a, b = load(tmp_path / "all"), load(some)
    assert b["reward"].shape == (2, 30) and [x["agent"] for x in b["agents"]] == [1, 3]
    for k in ("A", "lambda", "force", "reward", "distance_m", "success_tier"):
        np.testing.assert_array_equal(b[k], a[k][[1, 3]])  # bit for bit, before and after the branch point
    assert sorted(p.name for p in (some / "agents").glob("*_final.zip")) == ["agent001_final.zip", "agent003_final.zip"]
    make_all(some)
    table = (some / "figures" / "results.md").read_text()
    assert "| 1 | 2 | non-adaptive |" in table and "| 3 | 7 | non-adaptive |" in table
    branch_study(out, 20, tmp_path / "control", {})
    resume_study(tmp_path / "control", progress=False)
    cli_ok("compare-branches", tmp_path / "control", some, "--block", "5", "--out", tmp_path / "cmp")
    got = json.loads((tmp_path / "cmp" / "branches.json").read_text())
    assert [[ag["agent"] for ag in r["agents"]] for r in got["runs"]] == [[1, 3], [1, 3]]
    assert got["runs"][1]["agents"][1]["success"][0] == np.mean(b["success_tier"][1, 20:25] == 2)
    for bad, words in (
        (["--agents", "1,9"], "[9] not in the study"),
        (["--agents", "1,1"], "give each agent once"),
        (["--agents", "one"], "comma-separated agent numbers"),
    ):
        assert words in cli_refuses(capfd, *branch, "--out", tmp_path / "x", *bad), bad


def test_a_branch_of_some_agents_of_a_batched_study_goes_on_with_their_state_and_streams(tmp_path):
    """``warpworm branch --agents`` of a batched-learner study: the branch's learner file holds the
    chosen agents' rows of every per-agent entry (parameters, Adam moments, buffers, streams), and
    run on it draws exactly the random numbers a branch of all agents draws for them (their streams
    at the end are equal, bit for bit), with episodes equal to that branch's to float rounding (the
    batch's size sets the rounding of its matrix products)."""
    import torch

    from warpworm.learners import BatchedPPO

    out = tmp_path / "source"
    run_study(StudyConfig(**{**TINY, "learner": "batched"}), out, progress=False)
    for name, agents in (("all", None), ("some", "3,1")):
        branch_study(out, 20, tmp_path / name, {"reward_distance_unit": 0.001}, agents)
    some = tmp_path / "some"
    assert sorted(p.name for p in (some / "agents").iterdir()) == ["batched_ep0000020.pt"]

    def load_pt(path):
        return torch.load(path, map_location="cpu", weights_only=True)

    full_sd, some_sd = (
        load_pt(out / "agents" / "batched_ep0000020.pt"),
        load_pt(some / "agents" / "batched_ep0000020.pt"),
    )
    assert some_sd["seeds"] == [full_sd["seeds"][1], full_sd["seeds"][3]] and some_sd["names"] == full_sd["names"]
    for k in ("flat", "exp_avg", "exp_avg_sq", "last_obs", "last_episode_starts", "torch_rng", "np_rng_keys"):
        assert torch.equal(some_sd[k], full_sd[k][[1, 3]]), k
    for k in full_sd["buffer"]:
        assert torch.equal(some_sd["buffer"][k], full_sd["buffer"][k][[1, 3]]), k
    for k in ("np_rng_pos", "np_rng_has_gauss", "np_rng_cached"):
        assert some_sd[k] == [full_sd[k][1], full_sd[k][3]], k
    for k in ("adam_step", "pos", "num_timesteps", "n_updates", "progress_remaining"):
        assert some_sd[k] == full_sd[k], k
    for name in ("all", "some"):
        resume_study(tmp_path / name, progress=False)
    a, b = load(tmp_path / "all"), load(some)
    assert [x["agent"] for x in b["agents"]] == [1, 3] and b["reward"].shape == (2, 30)
    for k in ("A", "lambda", "force", "reward", "distance_m", "success_tier"):
        np.testing.assert_array_equal(b[k][:, :20], a[k][[1, 3], :20])  # the copied episodes
    # after the branch point: the same streams drawn in the same order ...
    end_all, end_some = (
        load_pt(tmp_path / "all" / "agents" / "batched_final.pt"),
        load_pt(some / "agents" / "batched_final.pt"),
    )
    for k in ("torch_rng", "np_rng_keys"):
        assert torch.equal(end_some[k], end_all[k][[1, 3]]), k
    assert end_some["np_rng_pos"] == [end_all["np_rng_pos"][1], end_all["np_rng_pos"][3]]
    # ... and the same episodes to float32 rounding, amplified by ten episodes of learning and adaptation
    for k in ("A", "lambda", "distance_m"):
        np.testing.assert_allclose(b[k][:, 20:], a[k][[1, 3], 20:], rtol=1e-4, atol=0)
    np.testing.assert_allclose(end_some["flat"], end_all["flat"][[1, 3]], rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match=r"rows \[4\] of a state of 4 agents"):
        BatchedPPO.select_agents(full_sd, [1, 4])
    with pytest.raises(ValueError, match="unknown state entries"):
        BatchedPPO.select_agents({**full_sd, "extra": 1}, [1])


def test_a_resumed_fatigue_study_keeps_each_muscles_capacity(tmp_path):
    """Resuming (here: a control branch of a batched study, which repeats it exactly) restores each
    muscle's capacity from the checkpoint with the ceilings, so the episodes after it are the study's own."""
    cfg = StudyConfig(
        **{**TINY, "corners": [8], "adaptive": [True], "learner": "batched", "fatigue": True, "atrophy": True}
    )
    out = tmp_path / "tired"
    run_study(cfg, out, progress=False)
    assert "capacity" in np.load(out / "hub" / "state_0000020.npz").files
    branch = tmp_path / "branch"
    branch_study(out, 20, branch, {})
    resume_study(branch, progress=False)
    src, again = load(out), load(branch)
    assert np.all(src["capacity"][:, 19] < 1.0)  # the muscles are tired at the checkpoint
    for k in ("A", "lambda", "reward", "distance_m", "capacity"):
        np.testing.assert_array_equal(again[k], src[k])
