"""Co-design: ranking from a study's successful agents, pruned worm TOMLs that build, the direct
search on pruned worms, bad k, and ``warpworm codesign`` end to end on a small synthetic study."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warpworm.cli import main
from warpworm.codesign.design import Design, check_muscles, config_toml, pruned_config, read_design, write_design
from warpworm.codesign.ranking import rank_muscles, read_study_tail, top_k_membership
from warpworm.codesign.run import parse_ks
from warpworm.codesign.verify import random_designs, reach_design
from warpworm.reach import episode_termini
from warpworm.study.runner import MUSCLE_COLUMNS, _write_part
from warpworm.worm import LatticeWormConfig, build_lattice_worm

ROOT = Path(__file__).resolve().parents[1]
EPISODES = 40
USED = [3, 9, 15]
"""The muscles the successful synthetic agent drives hard in its successful episodes."""


def _synthetic_study(path: Path) -> Path:
    """Four agents in the study runner's schema: corner 2 (two agents, neither ever reaches) and
    corner 8 (agent 2 reaches in the even episodes from 20 on, driving muscles 3, 9, 15 hard;
    agent 3 never reaches). Parts of 20 episodes."""
    (path / "results").mkdir(parents=True)
    agents = [
        dict(agent=0, corner=2, adaptive=True, seed=101),
        dict(agent=1, corner=2, adaptive=False, seed=101),
        dict(agent=2, corner=8, adaptive=True, seed=101),
        dict(agent=3, corner=8, adaptive=False, seed=101),
    ]
    cfg = dict(corners=[2, 8], adaptive=[True, False], seeds=1, episodes=EPISODES, episode_duration=0.02)
    (path / "study.json").write_text(json.dumps(dict(config=cfg, agents=agents)))
    rng = np.random.default_rng(0)
    rows = {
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
        )
    }
    for e in range(EPISODES):
        for a in agents:
            A = rng.uniform(0.0, 0.1, 42)
            lam = np.full(42, 2000.0) * (1.0 + 0.01 * e * a["adaptive"])
            tier = 0
            if a["agent"] == 2 and e >= 20:
                A[USED] = [1.0, 0.8, 0.6]
                tier = 2 if e % 2 == 0 else 1
            for k, v in (
                ("episode", e),
                ("agent", a["agent"]),
                ("corner", a["corner"]),
                ("adaptive", a["adaptive"]),
                ("seed", a["seed"]),
                ("reward", 0.0),
                ("distance_m", 2e-3),
                ("success_tier", tier),
                ("unstable", False),
            ):
                rows[k].append(v)
            rows["A"].append(A)
            rows["lambda"].append(lam)
            rows["force"].append(A * lam)
            rows["strain"].append(np.zeros(42))
        if (e + 1) % 20 == 0:
            _write_part(path, rows, e + 1 - 20, e + 1)
            rows = {k: [] for k in rows}
    return path


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return _synthetic_study(tmp_path_factory.mktemp("codesign") / "study")


def test_ranking_scores_the_successful_episodes_of_successful_agents(study):
    r = rank_muscles(study, last=20)
    c8, c2 = r.corners[8], r.corners[2]
    assert c8.successful_agents == [2] and c8.episodes == 10
    assert list(r.order(8)[:3]) == USED and r.top(3, 8) == USED
    # the score is the mean A*lambda over agent 2's successful episodes among its last 20 (20, 22, ..., 38)
    data = read_study_tail(study, 20)
    rows = (data["agent"] == 2) & (data["success_tier"] == 2)
    assert sorted(data["episode"][rows]) == list(range(20, 40, 2))
    np.testing.assert_array_equal(c8.scores, data["force"][rows].mean(axis=0))
    np.testing.assert_allclose(c8.scores[3], np.mean([2000.0 * (1 + 0.01 * e) for e in range(20, 40, 2)]), rtol=1e-6)
    # no successful agent: no ranking, said clearly; the overall ranking is corner 8's share alone
    assert not c2.ranked and c2.scores is None and "none of its 2 agents reached the target" in c2.reason
    with pytest.raises(ValueError, match="corner 2 has no ranking"):
        r.order(2)
    assert r.overall_corners == [8]
    np.testing.assert_allclose(r.overall, c8.scores / c8.scores.sum())
    # a shorter window sees fewer successful episodes; one before the success sees none
    assert rank_muscles(study, last=10).corners[8].episodes == 5
    with pytest.raises(ValueError, match="corner 5 is not in the study"):
        rank_muscles(study, corners=[5])


def test_pruned_design_toml_builds_a_worm_with_exactly_k_muscles(study, tmp_path):
    base = LatticeWormConfig.from_toml()
    full = build_lattice_worm(base)
    r = rank_muscles(study, last=20)
    for k in (1, 6, 30):
        keep = r.top(k, 8)
        path = write_design(
            tmp_path / f"corner8-k{k}.toml",
            base,
            Design(f"corner8-k{k}", keep, "ranked", corner=8),
            full,
            scores=r.corners[8].scores,
        )
        cfg, parts = read_design(path)
        assert cfg == pruned_config(base, keep)
        worm = build_lattice_worm(LatticeWormConfig.from_toml(path))
        assert worm.muscle_count == k and len(worm.model.rods) == 12 + k
        ring = base.ring_pairs()
        assert [(m.junction_a, m.junction_b) for m in worm.muscles] == [ring[i] for i in keep]
        assert [p["full_index"] for p in parts] == keep and [p["muscle"] for p in parts] == list(range(k))
        for p in parts:
            m = full.muscles[p["full_index"]]
            assert p["level"] == m.level and (p["junction_a"], p["junction_b"]) == (m.junction_a, m.junction_b)
            np.testing.assert_allclose(p["position_a_m"], full.junctions[m.junction_a].rest_position, atol=1e-9)
            np.testing.assert_allclose(p["length_m"], 0.0375, atol=1e-9)  # a ring chord: 2 R sin(pi / 6)
        np.testing.assert_array_equal(worm.rest_terminus, full.rest_terminus)
    # the bundled config round-trips through the writer, and a parts list that disagrees is refused
    (tmp_path / "full.toml").write_text(config_toml(base))
    assert LatticeWormConfig.from_toml(tmp_path / "full.toml") == base
    text = (tmp_path / "corner8-k6.toml").read_text()
    broken = tmp_path / "broken.toml"
    broken.write_text(text.rsplit("[[fabrication.muscle]]", 1)[0])  # the last muscle's entry dropped
    with pytest.raises(ValueError, match="does not match the layout"):
        read_design(broken)


def test_direct_search_on_a_pruned_worm():
    base = LatticeWormConfig.from_toml()
    lam0 = base.force_ceiling
    res = reach_design(base, USED, [8, 1], [lam0, 2 * lam0], duration=0.02, iterations=2, dtype="float64")
    d = np.array(res["distance"])
    assert d.shape == (2, 2) and np.all(np.isfinite(d)) and np.all(d > 0)
    # the distance found is the distance of the activation found, on the pruned worm
    cfg = pruned_config(base, USED)
    worm = build_lattice_worm(cfg)
    for ci, lam in enumerate((lam0, 2 * lam0)):
        for ti, corner in enumerate((8, 1)):
            a = np.array(res["activation"][ci][ti])
            assert a.shape == (3,) and np.all((a >= 0) & (a <= 1))
            y = episode_termini(dict(config=cfg, dtype="float64", device="cpu"), a, np.full(3, lam), 0.02)[0]
            assert np.linalg.norm(y - worm.targets[corner - 1]) == pytest.approx(d[ci, ti], abs=1e-12)
    # more muscles reach at least as close on this setting: the full worm beats three muscles
    full = reach_design(base, list(range(42)), [8], [lam0], duration=0.02, iterations=2, dtype="float64")
    assert full["distance"][0][0] < d[0, 0]


def test_random_subsets_are_seeded_and_distinct_muscles():
    a, b = random_designs([3, 6], 20, 42, seed=7), random_designs([3, 6], 20, 42, seed=7)
    assert [d.muscles for d in a] == [d.muscles for d in b]
    assert [d.k for d in a] == [3] * 20 + [6] * 20
    assert all(len(set(d.muscles)) == d.k and d.muscles == sorted(d.muscles) for d in a)
    assert [d.muscles for d in random_designs([3, 6], 20, 42, seed=8)] != [d.muscles for d in a]


@pytest.mark.parametrize(
    "text, needle",
    [
        ("0", "0 muscles is not a design"),
        ("43", "43 muscles is not a design"),
        ("6,12,6", "6 given more than once"),
        ("6.5", "'6.5' is not a whole number"),
        ("six", "'six' is not a whole number"),
        ("", "is not a whole number"),
    ],
)
def test_bad_k_is_a_clear_error(text, needle):
    with pytest.raises(ValueError, match=needle):
        parse_ks(text)


def test_bad_muscle_sets_are_refused():
    for muscles, needle in (([], "at least one"), ([3, 3], "repeat"), ([42], "not a muscle"), ([1.0], "integers")):
        with pytest.raises(ValueError, match=needle):
            check_muscles(muscles, 42)


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run(
        [sys.executable, "-m", "warpworm", "codesign", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--k", "0"], "--k '0'"),
        (["--k", "43"], "43 muscles"),
        (["--k", "6,6"], "more than once"),
        (["--k", "6,x"], "'x' is not a whole number"),
        (["--corners", "3"], "no agents for corner 3"),
        (["--random-subsets", "-1"], "--random-subsets"),
        (["--last", "0"], "--last"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(study, extra, needle):
    res = _cli(str(study), *extra)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and "Traceback" not in res.stderr and len(lines) == 1, res.stderr
    assert lines[0].startswith("warpworm codesign: error:") and needle in lines[0], lines[0]


def test_cli_without_per_episode_results(tmp_path):
    (tmp_path / "study.json").write_text(json.dumps(dict(config={}, agents=[])))
    res = _cli(str(tmp_path))
    assert res.returncode == 2 and "no per-episode results" in res.stderr


def test_codesign_end_to_end(study, tmp_path, capsys):
    out = tmp_path / "cd"
    assert (
        main(
            [
                "codesign",
                str(study),
                "--k",
                "3,6",
                "--random-subsets",
                "2",
                "--seed",
                "1",
                "--last",
                "20",
                "--iterations",
                "2",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "corner 2: smallest k within 1 mm at lambda_0: ranked no ranking" in printed
    rec = json.loads((out / "codesign.json").read_text())
    names = [d["name"] for d in rec["designs"]]
    assert names == [
        "full-k42",
        "overall-k3",
        "corner8-k3",
        "overall-k6",
        "corner8-k6",
        "random-k3-000",
        "random-k3-001",
        "random-k6-000",
        "random-k6-001",
    ]
    assert rec["settings"]["ceilings"] == [2000.0, 4000.0] and rec["settings"]["episode_duration"] == 0.02
    for d in rec["designs"]:
        for lam in ("2000", "4000"):
            assert set(d["distance_m"][lam]) == {"2", "8"}
            assert all(np.isfinite(v) and v > 0 for v in d["distance_m"][lam].values())
    assert rec["ranking"]["corners"]["2"]["order"] is None and rec["ranking"]["corners"]["8"]["order"][:3] == USED
    for lam in ("2000", "4000"):
        for c in ("2", "8"):
            e = rec["summary"][lam][c]
            assert set(e["by_k"]) == {"3", "6"} and set(e["smallest_k"]) == {
                "ranked",
                "overall",
                "random_median",
                "random_any",
            }
    for name in ("overall-k3", "corner8-k3", "overall-k6", "corner8-k6"):
        assert build_lattice_worm(LatticeWormConfig.from_toml(out / "designs" / f"{name}.toml")).muscle_count == int(
            name[-1]
        )
        assert (out / "designs" / f"{name}.png").stat().st_size > 0
    for png in ("reach_vs_k.png", "ranking.png"):
        assert (out / png).stat().st_size > 0
    md = (out / "results.md").read_text()
    assert "## Smallest k that still reaches within 1 mm" in md and "| 2 | lambda_0 |" in md
    assert "no ranking: none of its 2 agents reached the target" in md and "| 8 | 2 lambda_0 | 6 |" in md
    assert "python -m warpworm codesign" in md
    import warp as wp  # the machine it ran on

    assert rec["host"]["packages"]["warp-lang"] == rec["warp"] == wp.config.version
    assert rec["machine"] == f"{rec['host']['machine']}, {rec['host']['cpu_cores']} CPU cores"
    assert "Ran on: " in md and f"warp-lang {wp.config.version}" in md
    # without a random baseline the report says so instead of "none of the k"
    from warpworm.codesign.report import results_markdown

    bare = json.loads(json.dumps(rec))
    bare["settings"]["random_subsets"] = 0
    md0 = results_markdown(bare)
    assert "Ran on: " not in results_markdown({k: v for k, v in bare.items() if k != "host"})  # an older record
    assert "no random baseline was searched" in md0 and "| not searched | not searched |" in md0
    # a top k that ends inside a tie of scores is named (the synthetic agent's used muscles do not tie)
    assert "equal scores" not in md0
    corner8 = bare["ranking"]["corners"]["8"]
    tied = USED + [0, 1]
    corner8["scores"] = [4000.0 if i in tied else v for i, v in enumerate(corner8["scores"])]
    assert "corner 8, k = 3: 3 of 5 tied muscles" in results_markdown(bare)
    assert "k = 6" not in results_markdown(bare)  # the whole tie is in the top 6
    # the same output folder is not overwritten
    res = _cli(str(study), "--out", str(out))
    assert res.returncode == 2 and "already holds a codesign" in res.stderr


def test_codesign_trains_ppo_on_the_pruned_worms(study, tmp_path):
    """--train-episodes: a study of the full worm and of each overall design, with its worm config."""
    from warpworm.study import read_results

    out = tmp_path / "cd"
    assert (
        main(
            [
                "codesign",
                str(study),
                "--k",
                "3",
                "--corners",
                "8",
                "--random-subsets",
                "0",
                "--last",
                "20",
                "--iterations",
                "1",
                "--train-episodes",
                "4",
                "--learner",
                "batched",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    rec = json.loads((out / "codesign.json").read_text())
    assert list(rec["training"]) == ["full-k42", "overall-k3"] and rec["settings"]["train_learner"] == "batched"
    for name, k in (("full-k42", 42), ("overall-k3", 3)):
        run = out / "train" / name
        assert (run / "worm.toml").read_text() == (out / "designs" / f"{name}.toml").read_text()
        t = read_results(run)
        assert t.num_rows == 2 * 4 and t.schema.field("A").type.list_size == k
        cells = rec["training"][name]["cells"]
        assert sorted(cells) == ["8-adaptive", "8-fixed"] and all(len(c["agents"]) == 1 for c in cells.values())
        assert rec["training"][name]["episodes"] == 4
        assert json.loads((run / "summary.json").read_text())["learner"] == "batched"
    assert "## PPO on the pruned worms" in (out / "results.md").read_text()


def test_config_file_with_an_entry_outside_a_table_is_a_clear_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("layout = 1\n")
    with pytest.raises(ValueError, match="layout must be a table"):
        LatticeWormConfig.from_toml(path)


def _study_copy(study: Path, name: str, seed: int | None = None, adaptive: bool | None = None, **config) -> Path:
    """A copy of the synthetic study with its agents' seed or adaptive mode, or its config, changed in
    study.json (the per-episode results are the same)."""
    import shutil

    copy = study.parent / name
    if not copy.exists():
        shutil.copytree(study, copy)
    info = json.loads((study / "study.json").read_text())
    for a in info["agents"]:
        a["seed"] = a["seed"] if seed is None else seed
        a["adaptive"] = a["adaptive"] if adaptive is None else adaptive
    info["config"].update(config)
    (copy / "study.json").write_text(json.dumps(info))
    return copy


def test_compare_rankings_counts_shared_muscles_of_single_agents(study, monkeypatch):
    """``warpworm compare-rankings``: each successful agent ranked on its own; the synthetic study's one
    successful agent of corner 8 (seed 101) compared with itself in a copy of the study shares its
    whole top-k: a "repeat" when the copy is the same condition, "same seed" when it is another
    condition or the other adaptive mode, "same condition" when it is another seed; a pair that
    differs in two ways is left out, and so are the unsuccessful agents; chance is k^2 / 42."""
    from warpworm.analysis import rankings
    from warpworm.analysis.rankings import compare, markdown

    same = study.parent / "." / study.name
    rec = compare([study, same], corner=8, ks=[3, 6], last=20)
    assert rec["agents"] == {str(study): [dict(seed=101, adaptive=True)]} and rec["muscles"] == 42
    assert rec["pairs"] == [] and rec["ties"] == []  # one study under two paths counts once
    copy = _study_copy(study, "copy")
    rec = compare([study, copy], corner=8, ks=[3, 6], last=20)
    assert rec["pairs"] == [
        dict(kind="repeat", studies=[str(study), str(copy)], seeds=[101, 101], adaptive=[True, True], shared=[3, 6])
    ]
    assert rec["chance"] == pytest.approx([9 / 42, 36 / 42])
    assert "(one condition) | 3 | 6 |" in markdown(rec)
    assert "| two random subsets of 42 (mean) | 0.2 | 0.9 |" in markdown(rec) and "equal scores" not in markdown(rec)
    # another seed of the same condition; the same seed under atrophy; both different: no pair
    seed2 = _study_copy(study, "seed2", seed=102)
    atrophy = _study_copy(study, "atrophy", atrophy=True)
    atrophy2 = _study_copy(study, "atrophy2", seed=102, atrophy=True)
    rec = compare([study, seed2, atrophy, atrophy2], corner=8, ks=[3], last=20)
    kinds = [(p["kind"], p["studies"]) for p in rec["pairs"]]
    assert kinds == [
        ("same condition", [str(study), str(seed2)]),
        ("same condition", [str(atrophy), str(atrophy2)]),
        ("same seed", [str(study), str(atrophy)]),
        ("same seed", [str(seed2), str(atrophy2)]),
    ]
    assert "| one condition: " in markdown(rec) and f"| seed 101: {study} and {atrophy} |" in markdown(rec)
    # a key an older study.json lacks takes the study default: still one condition with the copy
    info = json.loads((copy / "study.json").read_text())
    info["config"].pop("atrophy", None)
    (copy / "study.json").write_text(json.dumps(info))
    assert compare([study, copy], corner=8, ks=[3], last=20)["pairs"][0]["kind"] == "repeat"
    # the adaptive mode is part of the condition: the agent marked fixed is the same seed, another mode;
    # under atrophy as well it differs in two ways and is not paired
    fixed = _study_copy(study, "fixed", adaptive=False)
    rec = compare([study, fixed], corner=8, ks=[3], last=20)
    assert rec["agents"][str(fixed)] == [dict(seed=101, adaptive=False)]
    assert [(p["kind"], p["adaptive"]) for p in rec["pairs"]] == [("same seed", [True, False])]
    assert "the adaptive and the fixed agent" in markdown(rec)
    fixed_atrophy = _study_copy(study, "fixed-atrophy", adaptive=False, atrophy=True)
    assert compare([study, fixed_atrophy], corner=8, ks=[3], last=20)["pairs"] == []
    assert compare([study], corner=2, ks=[3], last=20)["agents"] == {str(study): []}
    # another worm (its worm.toml) is another condition; worms with other muscle counts, and a k beyond
    # the worm's muscles, are errors
    pruned = _study_copy(study, "pruned")
    (pruned / "worm.toml").write_text("# another worm\n")
    assert [p["kind"] for p in compare([study, pruned], corner=8, ks=[3], last=20)["pairs"]] == ["same seed"]
    with pytest.raises(ValueError, match="more than the worms' 42 muscles"):
        compare([study], corner=8, ks=[43], last=20)
    full = rankings.agent_scores
    monkeypatch.setattr(
        rankings,
        "agent_scores",
        lambda s, c, n: {k: v[:6] for k, v in full(s, c, n).items()} if s == pruned else full(s, c, n),
    )
    with pytest.raises(ValueError, match=r"different numbers of muscles \(6, 42\)"):
        rankings.compare([study, pruned], corner=8, ks=[3], last=20)


def test_compare_rankings_command_writes_its_tables(study, tmp_path, capfd):
    """``warpworm compare-rankings STUDY... --corner C --out DIR``: rankings.md (printed too) and
    rankings.json; a bad corner or a folder that is not a study is one line on stderr."""
    from test_analysis import cli_ok, cli_refuses

    copy = _study_copy(study, "copy-for-the-command")
    cli_ok("compare-rankings", study, copy, "--corner", "8", "--k", "1,3", "--last", "20", "--out", tmp_path / "r")
    md = (tmp_path / "r" / "rankings.md").read_text()
    assert "(one condition) | 1 | 3 |" in md and md in capfd.readouterr().out
    rec = json.loads((tmp_path / "r" / "rankings.json").read_text())
    assert rec["ks"] == [1, 3] and rec["pairs"][0]["kind"] == "repeat"
    assert "--corner must be a corner 1-8" in cli_refuses(
        capfd, "compare-rankings", study, "--corner", "9", "--out", tmp_path / "x"
    )
    assert "no study.json" in cli_refuses(capfd, "compare-rankings", tmp_path, "--corner", "8", "--out", tmp_path / "x")


def test_compare_rankings_counts_ties_as_the_mean_over_random_tie_breaks():
    """Muscles with equal scores (e.g. at A = 1 and the cap) tie: in the top k each of g tied muscles
    with r places left is in with probability r / g, and two agents' shared count is the mean over
    independent tie-breaks; without ties it is the plain count."""
    from warpworm.analysis.rankings import expected_shared

    x = np.array([4000.0, 4000.0, 4000.0, 10.0, 3000.0])
    p, tie = top_k_membership(x, 2)
    np.testing.assert_allclose(p, [2 / 3, 2 / 3, 2 / 3, 0.0, 0.0])
    assert tie == (3, 2)
    assert top_k_membership(x, 4) == (pytest.approx([1, 1, 1, 0, 1]), None)  # the whole tie fits
    assert expected_shared(x, x, [2, 3]) == pytest.approx([3 * (2 / 3) ** 2, 3.0])
    y = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert expected_shared(y, y[::-1].copy(), [2, 5]) == [0.0, 5.0]
    with pytest.raises(ValueError, match="outside 1..5"):
        top_k_membership(y, 6)
    # unused muscles tie at 0; ties are exact, as in the ranking's order (a score 5e-13 above is above)
    z = np.array([3.0, 2.0, 0.0, 0.0, 0.0])
    assert top_k_membership(z, 4) == (pytest.approx([1, 1, 2 / 3, 2 / 3, 2 / 3]), (3, 2))
    near = np.array([4000.0, 4000.0 * (1 + 5e-13), 4000.0])
    assert top_k_membership(near, 1) == (pytest.approx([0, 1, 0]), None)
    assert list(rank_muscles_order(near)[:1]) == [1]


def rank_muscles_order(scores: np.ndarray) -> np.ndarray:
    """:meth:`MuscleRanking.order` on one corner's scores."""
    from warpworm.codesign.ranking import CornerScore, MuscleRanking

    corner = CornerScore(1, 1, [0], 1, scores, scores, scores)
    return MuscleRanking(len(scores), 1, {1: corner}, scores).order(1)
