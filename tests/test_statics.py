"""Statics of a slender clamped rod against beam theory (dynamic relaxation to equilibrium).

The cantilever, its theory and the clamp model (built-in end at element 0's centre) are in
:mod:`warpworm.validation`; ``scripts/validate_rods.py`` prints the errors measured here.
"""

import pytest

from warpworm.validation import Cantilever, load_cases, relaxed_response

ROD = Cantilever()
CASES = {name: case for name, *case in load_cases(ROD)}
TOLERANCE = {"tip deflection": 0.01, "axial stretch": 0.005, "end twist": 0.01}


@pytest.mark.parametrize("name", sorted(CASES))
def test_static_response_matches_beam_theory(name, device, dtype):
    response, load, seconds, offset, theory = CASES[name]
    mean, first, second = relaxed_response(ROD, response, device=device, dtype=dtype, seconds=seconds, **load)
    assert abs(second - first) <= 1e-3 * abs(second)  # at equilibrium
    assert mean - offset == pytest.approx(theory, rel=TOLERANCE[name])
