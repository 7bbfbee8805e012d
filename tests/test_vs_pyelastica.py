"""Cross-check against PyElastica 1.0 on the same cases with the same dt.

Cases (warpworm/reference.py builds both simulators from one description; its docstring
says how each part maps onto PyElastica's API):

- straight cantilever: 40 elements, clamped (OneEndFixedBC), tip force 2 mN lateral plus a
  tip twist couple, AnalyticalLinearDamper; dt = 2e-5 s, 3,000 steps;
- helical rod: one turn, radius 20 mm, rise 100 mm, 40 elements, clamped base, tip force and
  couple, damped; dt = 1e-5 s, 3,000 steps. Its rest strains/curvatures are copied from the
  initial state in PyElastica (1.0 leaves them at zero), as warpworm does by construction.

Error measure: max over nodes of |x_warpworm - x_pyelastica| divided by the largest node
displacement in the PyElastica run (a stricter measure than relative to |x|).

float64 must agree to 1e-6 (measured ~3e-12 and ~4e-13: the same arithmetic up to rounding).
float32 tolerance, 5e-3: float32 resolves the strain e Q t - d3, a difference of O(1)
numbers, only to ~1e-7 while these strains are 1e-5..1e-3, and each substep's position
increment v dt (~1e-7 m) is a few ulps of |x| (~0.1 m, ulp ~1e-8 m); both give an expected
error of order 1e-3 of the displacement, which is what we measure (~9e-4 and ~2e-4).
"""

import numpy as np
import pytest

from warpworm.reference import CROSS_CHECK_CASES, stored_cross_check, warpworm_cross_check
from warpworm.solver import PATHS

TOLERANCE = {"float64": 1e-6, "float32": 5e-3}


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("name", ["cantilever", "helix"])
def test_matches_pyelastica(name, path, device, dtype, pyelastica_reference):
    """Every solver path (per-rod, per-element passes, the one-launch episode kernel)."""
    x_ref = pyelastica_reference(name)
    x, x_rest = warpworm_cross_check(name, dtype=dtype, device=device, path=path)
    displacement = np.abs(x_ref - x_rest).max()
    assert displacement > 1e-4  # the case really moves (~1.3 mm)
    error = np.abs(x - x_ref).max() / displacement
    assert error <= TOLERANCE[dtype], error


@pytest.mark.parametrize("name", CROSS_CHECK_CASES)
def test_stored_pyelastica_results_equal_a_live_run(name, pyelastica_reference):
    """The stored PyElastica 1.0 results (``assets/reference/check_device.npz``, read by
    ``scripts/check_device.py`` and by the cross-check tests on hosts without PyElastica) equal a
    live PyElastica run of the same case (to rounding: another CPU may fuse multiply-adds)."""
    import elastica  # noqa: F401  -- this check needs the real thing: no fallback here

    stored, live = stored_cross_check(name), pyelastica_reference(name)
    assert stored.shape == live.shape
    assert np.abs(stored - live).max() <= 1e-12 * np.abs(live).max()
