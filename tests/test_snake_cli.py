"""``warpworm snake``: the continuum snake's speeds as ``run_snakes`` gives them, and ``--optimize``'s
CMA-ES over the gait -- its outputs, the start gait in the best-of-run, a non-finite world scored
worst without touching its neighbours -- and the one-line errors of bad input (exit code 2,
nothing written). Short horizons (3 periods, the post-processing's least) keep it quick."""

import json
import math

import numpy as np
import pytest

from warpworm import snake_optimize
from warpworm.cli import main
from warpworm.snake import SnakeSettings, build_continuum_snake, run_snakes, snake_solver
from warpworm.snake_optimize import NONFINITE_MARGIN, cma_fitness

PERIODS = "3"


@pytest.fixture(scope="module")
def reference():
    """The example's optimised gait over 3 periods, one world, stepped by ``run_snakes``."""
    settings = SnakeSettings(periods=float(PERIODS))
    model = build_continuum_snake(1, settings=settings)
    run = run_snakes(model, snake_solver(model, settings), model.state(), model.control(), settings)
    assert run.finite.all()
    return run


def test_snake_prints_the_speeds_of_run_snakes(reference, tmp_path, capsys):
    path = tmp_path / "snake.json"
    assert main(["snake", "--periods", PERIODS, "--no-progress", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    forward, lateral = float(reference.forward[0]), float(reference.lateral[0])
    L = SnakeSettings().base_length
    assert f"average forward speed: {forward:.6g} m/s = {forward / L:.6g} L/s" in out
    assert f"average lateral speed: {lateral:.6g} m/s = {lateral / L:.6g} L/s" in out
    assert "the example's optimised gait" in out and " s wall" in out
    rec = json.loads(path.read_text())
    assert rec["speed"]["forward_m_per_s"] == forward and rec["speed"]["lateral_m_per_s"] == lateral
    assert rec["speed"]["forward_L_per_s"] == forward / L
    assert rec["settings"]["periods"] == 3.0 and rec["settings"]["last_record_step"] == 60092
    assert rec["warp"] and rec["host"]["cpu_cores"] >= 1 and rec["date"] and rec["wall_s"] > 0


def test_cma_fitness_scores_non_finite_worlds_worst():
    f = cma_fitness([0.03, np.nan, 0.01, 0.05], [True, False, True, True])
    assert f[[0, 2, 3]].tolist() == [-0.03, -0.01, -0.05]
    assert f[1] == NONFINITE_MARGIN and np.isfinite(f).all()  # max(0, -0.01) + margin
    slow = cma_fitness([-0.2, 0.1], [True, False])  # a finite snake crawling backwards at 0.2 m/s
    assert slow[1] == pytest.approx(0.2 + NONFINITE_MARGIN) and slow[1] > slow[0]
    assert cma_fitness([np.nan, np.nan], [False, False]).tolist() == [NONFINITE_MARGIN] * 2


def test_optimize_writes_the_search_and_scores_a_blown_up_world_worst(reference, tmp_path, capsys, monkeypatch):
    """Generation 1's world 1 gets 1e4 times its amplitudes (it goes non-finite) and world 2 the
    start gait again: world 1 is scored worst, world 2 crawls exactly as the start did."""
    real_set_gaits, calls = snake_optimize.set_gaits, []

    def set_gaits(model, control, b_coeff, wavelength):
        b_coeff, wavelength = np.array(b_coeff), np.array(wavelength)
        if calls:  # generation 1
            b_coeff[1] *= 1e4
            b_coeff[2], wavelength[2] = SnakeSettings().b_coeff, SnakeSettings().wavelength
        calls.append(1)
        real_set_gaits(model, control, b_coeff, wavelength)

    monkeypatch.setattr(snake_optimize, "set_gaits", set_gaits)
    out = tmp_path / "search"
    args = ["snake", "--optimize", "--population", "4", "--generations", "2", "--periods", PERIODS]
    assert main([*args, "--out", str(out), "--no-progress", "--seed", "3"]) == 0
    printed = capsys.readouterr().out
    assert "2 generations x 4 snakes" in printed and "best (generation" in printed
    assert sorted(p.name for p in out.iterdir()) == ["snake_optimize.json", "speed_per_generation.png"]
    assert (out / "speed_per_generation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rec = json.loads((out / "snake_optimize.json").read_text())
    assert rec["complete"] and rec["stop"] == {} and len(calls) == 2
    assert rec["options"] | {"sigma": 0.1, "seed": 3, "population": 4} == rec["options"]
    start = float(reference.forward[0])
    gaits = np.array(rec["populations"]["gaits"])
    forward = rec["populations"]["forward_m_per_s"]
    fitness = np.array(rec["populations"]["fitness"])
    assert gaits.shape == (2, 4, 7) and gaits[0, 0].tolist() == [*SnakeSettings().b_coeff, 1.0]
    # the start gait is generation 0's first member, batched with three others: as alone
    assert rec["start"]["forward_m_per_s"] == forward[0][0] == start
    finite = [v for gen in forward for v in gen if v is not None]
    assert rec["best"]["forward_m_per_s"] == max(finite) >= start
    assert rec["per_generation"]["best_forward_m_per_s"] == [max(v for v in gen if v is not None) for gen in forward]
    assert rec["per_generation"]["nonfinite_worlds"] == [0, 1]
    # the blown-up world: no speed, told to cma as worse than every finite world of its generation
    assert forward[1][1] is None and forward[1][2] == start  # its neighbour is untouched
    others = fitness[1, [0, 2, 3]]
    assert fitness[1, 1] == max(0.0, others.max()) + NONFINITE_MARGIN and math.isfinite(fitness[1, 1])
    assert rec["per_generation"]["mean_forward_m_per_s"][1] == pytest.approx(-others.mean(), rel=1e-12)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--periods", "2"], "--periods must be at least 3"),
        (["--b-coeff", "1e-3", "2e-3", "3e-3"], "--b-coeff '1e-3 2e-3 3e-3': expected 6 numbers, got 3"),
        (["--b-coeff", "1e-3,2e-3,3e-3,4e-3,5e-3,x"], "--b-coeff"),
        (["--wavelength", "0"], "--wavelength must be positive"),
        (["--wavelength", "-1"], "--wavelength must be positive"),
        (["--population", "8"], "--population: only with --optimize"),
        (["--json", "speeds.txt"], ".json"),
        (["--optimize", "--population", "-4"], "--population must be at least 2, got -4"),
        (["--optimize", "--population", "1"], "--population must be at least 2"),
        (["--optimize", "--generations", "0"], "--generations"),
        (["--optimize", "--sigma", "0"], "--sigma must be positive"),
        (["--optimize", "--sigma", "-0.1"], "--sigma must be positive"),
        (["--optimize", "--wavelength-bounds", "2", "1"], "--wavelength-bounds 2 1: expected 0 < LO < HI"),
        (["--optimize", "--wavelength-bounds", "1,1"], "--wavelength-bounds"),
        (["--optimize", "--wavelength-bounds", "1"], "expected 2 numbers, got 1"),
        (["--optimize", "--wavelength", "3"], "within --wavelength-bounds"),
        (["--optimize", "--b-coeff=-1e-3,2e-3,3e-3,4e-3,5e-3,6e-3"], ">= 0"),
        (["--optimize", "--seed", "0"], "--seed"),
        (["--optimize", "--periods", "2.5"], "--periods"),
        (["--optimize", "--json", "x.json"], "--out"),
    ],
)
def test_bad_input_is_a_one_line_error_and_writes_nothing(args, needle, tmp_path, capsys):
    out = tmp_path / "out"
    extra = ["--out", str(out)] if "--optimize" in args else []
    with pytest.raises(SystemExit) as exc:
        main(["snake", *args, *extra])
    assert exc.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("warpworm snake: error:"), lines
    assert needle in lines[0], lines[0]
    assert list(tmp_path.iterdir()) == []


def test_an_out_that_is_a_file_or_holds_a_search_is_refused(tmp_path, capsys):
    file = tmp_path / "a_file"
    file.write_text("keep")
    held = tmp_path / "held"
    held.mkdir()
    (held / "snake_optimize.json").write_text("{}")
    for out, needle in ((file, "is a file, not a folder"), (held, "already holds a gait search")):
        with pytest.raises(SystemExit) as exc:
            main(["snake", "--optimize", "--out", str(out)])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("warpworm snake: error: --out") and needle in err, err
    assert file.read_text() == "keep" and [p.name for p in held.iterdir()] == ["snake_optimize.json"]
