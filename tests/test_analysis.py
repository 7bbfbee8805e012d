"""The analyses of finished studies (:mod:`warpworm.analysis`): their tables and counts on rows made
by hand, and their ``warpworm`` commands' one-line errors. The commands on a real study are tested
on the tiny study of tests/test_study.py (and on the synthetic study of tests/test_codesign.py)."""

import json

import pytest

from warpworm.analysis import VERBS
from warpworm.analysis.compare import (
    HOLD,
    condition,
    holding,
    holding_table,
    paired,
    paired_table,
    pooled,
    reach,
    reach_figure,
    sign_test,
    table,
    use_by_ceiling,
    use_table,
)
from warpworm.cli import build_parser, main


def cli_ok(*words) -> None:
    """Run ``warpworm WORDS`` in this process; it must succeed (exit code 0)."""
    assert main([str(w) for w in words]) == 0


def cli_refuses(capfd, *words) -> str:
    """Run ``warpworm WORDS``: it must end with exit code 2 and one line on stderr (no traceback),
    ``warpworm <command>: error: ...``, which is returned."""
    with pytest.raises(SystemExit) as stop:
        main([str(w) for w in words])
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert stop.value.code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"warpworm {words[0]}: error: "), lines[0]
    return lines[0]


def test_every_analysis_is_a_command():
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    assert set(VERBS) <= set(commands)
    for verb in VERBS:  # each one's arguments come from its module
        assert commands[verb].format_usage().startswith(f"usage: warpworm {verb} ")


@pytest.fixture
def fake_study(tmp_path):
    """A folder with a study.json of two agents (0 and 1) and no results."""
    study = tmp_path / "study"
    study.mkdir()
    agents = [dict(agent=a, corner=8, adaptive=True, seed=101 + a) for a in (0, 1)]
    (study / "study.json").write_text(json.dumps(dict(config=dict(episodes=30), agents=agents)))
    return study


@pytest.mark.parametrize(
    "words, needle",
    [
        (["compare", "{missing}", "--out", "{out}"], "neither a study directory"),
        (["compare", "{study}", "--out", "{file}"], "is a file, not a folder"),
        (["branch", "{missing}", "--at", "20", "--out", "{out}"], "no such folder"),
        (["branch", "{study}", "--at", "20", "--reward-distance-unit", "0", "--out", "{out}"], "positive length"),
        (["branch", "{study}", "--at", "20", "--agents", "1,1", "--out", "{out}"], "give each agent once"),
        (["branch", "{study}", "--at", "many", "--out", "{out}"], "--at"),  # argparse's own error, one line too
        (["compare-branches", "{study}", "--out", "{out}"], "at least one branch"),
        (["compare-branches", "{study}", "{study}", "--block", "0", "--out", "{out}"], "--block must be at least 1"),
        (["compare-rankings", "{study}", "--corner", "9", "--out", "{out}"], "--corner"),
        (["compare-rankings", "{study}", "--corner", "8", "--k", "0", "--out", "{out}"], "--k"),
        (["replay", "{study}", "--agents", "9", "--out", "{out}"], "[9] not in the study"),
        (["replay", "{study}", "--reference", "0", "--out", "{out}"], "episode number >= 1"),
        (["replay", "{study}", "--last", "0", "--out", "{out}"], "--last must be at least 1"),
        (["update-signal", "{study}", "--last", "1", "--out", "{out}"], "--last must be at least 2"),
        (["update-signal", "{missing}", "--out", "{out}"], "no such folder"),
        (["where-runs-part", "{study}", "{study}", "--atol", "-1", "--out", "{out}"], "--atol must be at least 0"),
        (["where-runs-part", "{study}", "{missing}", "--out", "{out}"], "no such folder"),
        (["where-runs-part", "{study}", "{study}", "--columns", ",", "--out", "{out}"], "--columns"),
    ],
)
def test_a_bad_argument_is_a_one_line_error_before_anything_is_written(words, needle, fake_study, tmp_path, capfd):
    (tmp_path / "a_file").write_text("not a folder")
    paths = dict(study=fake_study, missing=tmp_path / "missing", out=tmp_path / "out", file=tmp_path / "a_file")
    line = cli_refuses(capfd, *[w.format(**paths) for w in words])
    assert needle in line, line
    assert not (tmp_path / "out").exists()


def test_sign_test_is_the_exact_two_sided_binomial_one():
    """The values quoted in docs/muscle-options.md."""
    assert [round(sign_test(*n), 4) for n in [(10, 0), (0, 8), (2, 0), (9, 1), (7, 1), (2, 1), (0, 0)]] == [
        0.002,
        0.0078,
        0.5,
        0.0215,
        0.0703,
        1.0,
        1.0,
    ]
    with pytest.raises(ValueError, match=">= 0"):
        sign_test(-1, 2)


def test_compare_pairs_agents_by_corner_and_seed_across_conditions():
    """``compare.paired``: studies of one condition pool, a study given twice counts once, rows
    without seeds stay out (and are named), one agent given by two studies is refused."""

    def row(run, condition, **corners):
        return dict(
            run=run,
            condition=condition,
            corners={
                c[1:]: dict(seeds=[s for s, _ in agents], first_successes=[f for _, f in agents])
                for c, agents in corners.items()
            },
        )

    rows = [
        row("s1-adapt", "adaptation", c1=[(101, 5)], c2=[(101, None)]),
        row("s2-adapt", "adaptation", c1=[(102, 7)], c3=[(102, 40)]),
        row("s1-atrophy", "adaptation + atrophy", c1=[(101, None)], c2=[(101, 3)]),
        row("s2-atrophy", "adaptation + atrophy", c1=[(102, None)]),
        row("s1-adapt", "adaptation", c1=[(101, 5)], c2=[(101, None)]),
        dict(
            run="old/comparison.json",
            condition="adaptation + atrophy + fatigue",
            corners={"1": dict(agents=1, reached=0)},
        ),
    ]
    result = paired(rows)
    assert result["unpaired_runs"] == ["old/comparison.json"]
    (q,) = result["pairs"]
    assert (q["a"], q["b"], q["pairs"], q["reached_a"], q["reached_b"], q["a_only"], q["b_only"]) == (
        "adaptation",
        "adaptation + atrophy",
        3,
        2,
        1,
        2,
        1,
    )
    assert q["p"] == 1.0 and q["corners"] == [1, 2] and q["seeds"] == [101, 102]
    md = paired_table(result)
    assert "| adaptation; adaptation + atrophy | 3 | 2 | 1 | 2 | 1 | 1 |" in md and "old/comparison.json" in md
    with pytest.raises(ValueError, match="corner 1, seed 101 appears twice under 'adaptation'"):
        paired(rows + [row("s1-adapt-again", "adaptation", c1=[(101, 9)])])
    assert paired_table(paired(rows[:2])) == ""
    assert result["held_pairs"] == []  # no row carries late success rates

    # holding at the end: reached and success in at least HOLD of the last 500 episodes, paired over
    # the agents whose rows have late success rates (s2's adaptation row has none)
    rows[0]["corners"]["1"]["success_last"] = [0.9]
    rows[0]["corners"]["2"]["success_last"] = [0.0]
    rows[2]["corners"]["1"]["success_last"] = [0.0]
    rows[2]["corners"]["2"]["success_last"] = [0.2]
    rows[3]["corners"]["1"]["success_last"] = [0.0]
    (h,) = paired(rows[:4])["held_pairs"]
    assert (h["pairs"], h["reached_a"], h["reached_b"], h["a_only"], h["b_only"], h["corners"], h["seeds"]) == (
        2,
        1,
        0,
        1,
        0,
        [1, 2],
        [101],
    )
    assert "| adaptation; adaptation + atrophy | 2 | 1 | 0 | 1 | 0 | 1 |" in paired_table(paired(rows[:4]))
    assert paired(rows[:4])["kept_pairs"] == []  # no row carries mean activations

    # muscles kept in use (mean A >= 0.1), pair by pair, over the agents whose rows carry activations
    for r, uses in (
        (rows[0], {"1": [0.1, 0.0, 0.5], "2": [0.0, 0.0, 0.0]}),
        (rows[2], {"1": [0.2, 0.3, 0.9], "2": [0.05, 0.0, 1.0]}),
    ):
        for c, a in uses.items():
            r["corners"][c]["mean_activation"] = [a]
    (k,) = paired(rows[:4])["kept_pairs"]
    assert (k["pairs"], k["median_b_minus_a"], k["b_more"], k["b_fewer"], k["p"], k["corners"]) == (
        2,
        1.0,
        2,
        0,
        0.5,
        [1, 2],
    )
    assert "| adaptation; adaptation + atrophy | 1, 2 | 2 | 1 | 2 | 0 | 0.5 |" in paired_table(paired(rows[:4]))


def test_compare_pools_a_conditions_studies_corner_by_corner():
    """``compare.pooled``: one row per condition with its studies' agents of each corner
    together -- counts summed, agent-weighted means, the first success over the agents that reached,
    per-muscle lists and seeds joined, a study given twice once; nothing when every condition has a
    single study."""

    def corner(agents, reached, first, lam, cap_f, seeds, firsts):
        return dict(
            agents=agents,
            reached=reached,
            first_success=first,
            best_reward=lam,
            lambda_mean=lam,
            below_lambda0=10 * lam,
            at_cap=lam,
            kept_in_use=20 * lam,
            capacity_mean=cap_f,
            final_lambda=[[lam] * 3] * agents,
            mean_activation=[[0.5] * 3] * agents,
            seeds=seeds,
            first_successes=firsts,
        )

    a1 = dict(
        run="s1",
        condition="adaptation",
        episodes=8500,
        corners={"1": corner(1, 1, 100.0, 1.0, None, [101], [100]), "2": corner(1, 0, None, 2.0, None, [101], [None])},
    )
    a2 = dict(
        run="s2",
        condition="adaptation",
        episodes=8500,
        corners={"1": corner(3, 2, 400.0, 2.0, None, [102, 103, 104], [300, None, 500])},
    )
    f1 = dict(
        run="f1",
        condition="adaptation + fatigue",
        episodes=8500,
        corners={"1": corner(1, 0, None, 1.0, 0.9, [101], [None])},
    )
    assert pooled([a1, f1]) == []
    adapt, fatigue = pooled([a1, a2, a1, f1])
    assert (adapt["condition"], adapt["studies"], adapt["run"], adapt["episodes"]) == (
        "adaptation",
        2,
        "s1 + s2",
        [8500],
    )
    c1 = adapt["corners"]["1"]
    assert (c1["agents"], c1["reached"]) == (4, 3)
    assert c1["first_success"] == pytest.approx((100 + 2 * 400) / 3)
    assert c1["lambda_mean"] == pytest.approx((1.0 + 3 * 2.0) / 4) and c1["kept_in_use"] == pytest.approx(35.0)
    assert c1["capacity_mean"] is None and len(c1["final_lambda"]) == 4
    assert c1["seeds"] == [101, 102, 103, 104] and c1["first_successes"] == [100, 300, None, 500]
    assert "success_last" not in c1  # the rows carry no late success rates
    a1["corners"]["1"].update(success_last=[0.9], success_distance_last_mm=[0.8], saturated_last=[0.97])
    a2["corners"]["1"].update(success_last=[0.0, 0.0, 1.0])  # an older row: no late distances
    c1 = pooled([a1, a2])[0]["corners"]["1"]
    assert c1["success_last"] == [0.9, 0.0, 0.0, 1.0] and c1["success_distance_last_mm"] == [0.8] + ["n/a"] * 3
    assert adapt["corners"]["2"]["first_success"] is None and adapt["corners"]["2"]["agents"] == 1
    assert fatigue["corners"]["1"]["capacity_mean"] == pytest.approx(0.9) and fatigue["studies"] == 1
    md = table([adapt, fatigue])
    assert "| adaptation | 1 | 1.750 | 3 of 4 (300) | 1.75 |" in md and "| adaptation + fatigue | 1 |" in md


def test_compare_counts_muscles_by_use_and_ceiling():
    """``compare.use_by_ceiling``: per condition (a study given twice once), each agent's
    muscles by use (unused < 0.1 <= in part < 0.9 <= in full use) and by final ceiling range, and the
    muscles in full use below lambda_0 per agent."""
    a = dict(
        run="s1",
        condition="adaptation + atrophy",
        corners={
            "1": dict(
                final_lambda=[[0.5, 0.55, 0.8, 1.0, 1.6, 2.0]], mean_activation=[[0.0, 0.95, 1.0, 0.5, 0.05, 0.9]]
            ),
            "2": dict(final_lambda=[[0.7, 1.2]], mean_activation=[[0.09, 0.1]]),
        },
    )
    b = dict(run="s2", condition="adaptation", corners={"1": dict(final_lambda=[[1.5]], mean_activation=[[1.0]])})
    atrophy, adapt = use_by_ceiling([a, b, a])
    assert (atrophy["condition"], atrophy["agents"], atrophy["muscles"]) == ("adaptation + atrophy", 2, 8)
    assert atrophy["counts"] == dict(unused=[1, 1, 0, 1], part=[0, 0, 2, 0], full=[1, 1, 0, 1])
    assert atrophy["full_below_lambda0_per_agent"] == pytest.approx(1.0)
    assert adapt["counts"]["full"] == [0, 0, 0, 1] and adapt["full_below_lambda0_per_agent"] == 0.0
    md = use_table([atrophy, adapt])
    assert "| adaptation + atrophy | 2 | in full use | 1 | 1 | 0 | 1 | 1.0 |" in md
    assert "| adaptation | 1 | unused | 0 | 0 | 0 | 0 |  |" in md


def test_compare_tells_agents_that_hold_their_corner_from_those_that_lost_it():
    """``compare.holding``: of the agents that reached, those with success in at least HOLD
    of their last 500 episodes hold their corner, the others lost it; a study given twice counts
    once, and rows without late success rates are named and left out."""
    a = dict(
        run="s1",
        condition="adaptation",
        corners={"7": dict(agents=3, first_successes=[13, 40, None], success_last=[HOLD, HOLD - 0.1, 0.0])},
    )
    b = dict(
        run="s2",
        condition="adaptation",
        corners={
            "7": dict(
                agents=1,
                first_successes=[5],
                success_last=[0.95],
                success_distance_last_mm=[0.83],
                saturated_last=[0.97],
            )
        },
    )
    old = dict(run="s0", condition="adaptation + atrophy", corners={"7": dict(agents=1, first_successes=[9])})
    result = holding([a, b, a, old])
    assert result["without"] == ["s0"] and [r["condition"] for r in result["conditions"]] == ["adaptation"]
    k = result["conditions"][0]["corners"]["7"]
    assert (k["agents"], k["reached"], k["held"], k["lost"]) == (4, 3, 2, 1)
    assert k["success_last"] == [HOLD, HOLD - 0.1, 0.0, 0.95]
    md = holding_table(result)
    assert k["success_distance_last_mm"] == ["n/a"] * 3 + [0.83] and k["saturated_last"][3] == 0.97
    assert "| adaptation | 7 | 4 | 3 | 2 | 1 | 50%, 40%, 0%, 95% | n/a, n/a, n/a, 0.83 | n/a, n/a, n/a, 97% |" in md
    lost = dict(
        run="s3",
        condition="adaptation",
        corners={
            "7": dict(
                agents=1, first_successes=[5], success_last=[0.0], success_distance_last_mm=[None], saturated_last=[1.0]
            )
        },
    )
    assert "| 0% | - | 100% |" in holding_table(holding([lost]))
    assert "rows): s0" in md
    assert holding_table(holding([old])) == ""


def test_compare_reach_counts_what_its_figure_draws(tmp_path):
    """``compare.reach``: per condition and corner, the studies' agents and those that reached
    pooled (a study given twice once), every first success joined, ``held`` from the late success
    rates or None where the rows carry none; ``reach_figure`` draws them."""
    far = dict(
        run="far",
        condition="adaptation",
        episodes=8500,
        corners={"1": dict(agents=2, reached=1, first_successes=[1500, None])},
    )
    near = dict(
        run="near",
        condition="adaptation",
        episodes=8500,
        corners={"7": dict(agents=2, reached=2, first_successes=[5, 13], success_last=[HOLD, 0.0])},
    )
    other = dict(
        run="far-atrophy",
        condition="adaptation + atrophy",
        episodes=8500,
        corners={"1": dict(agents=2, reached=0, first_successes=[None, None])},
    )
    adapt, atrophy = reach([far, near, far, other])
    assert list(adapt["corners"]) == ["1", "7"]
    assert adapt["corners"]["1"] == dict(agents=2, reached=1, first_successes=[1500, None], held=None)
    assert adapt["corners"]["7"] == dict(agents=2, reached=2, first_successes=[5, 13], held=1)
    assert atrophy["condition"] == "adaptation + atrophy" and atrophy["corners"]["1"]["reached"] == 0
    path = reach_figure([adapt, atrophy], tmp_path / "reach.png", episodes=8500)
    assert path.stat().st_size > 10_000


def test_compare_names_a_condition_by_its_options():
    """Older studies (no reward_distance_unit in their config) ran with the paper's reward."""
    assert condition({}) == "adaptation" == condition(dict(reward_distance_unit=1.0, atrophy=False))
    assert condition(dict(atrophy=True, fatigue=True)) == "adaptation + atrophy + fatigue"
    assert condition(dict(reward_distance_unit=0.001)) == "adaptation + reward -(n/0.001 m)^2"
