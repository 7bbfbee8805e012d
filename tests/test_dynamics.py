"""First bending frequency of an undamped cantilever against Euler-Bernoulli theory
(span from the clamped element's centre, see :mod:`warpworm.validation`)."""

import pytest

from warpworm.validation import Cantilever, measured_bending_frequency


def test_first_bending_frequency_matches_euler_bernoulli(device, dtype):
    rod = Cantilever()
    omega, crossings = measured_bending_frequency(rod, device=device, dtype=dtype)
    assert crossings >= 10  # ~6 periods timed
    assert omega == pytest.approx(rod.first_bending_frequency(), rel=0.02)
