"""The command line's embedded jobs run and fail loudly on bad input."""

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
