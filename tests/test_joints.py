"""Joints, rotational springs and muscles: analytic checks and PyElastica cross-checks."""

import numpy as np
import pytest

from warpworm import RodAssemblyBuilder, RodSolver, straight_rod_nodes
from warpworm.reference import warpworm_cross_check
from warpworm.solver import PATHS


def _rod(b, nodes, **kw):
    return b.add_rod(nodes, radius=5e-3, density=1000.0, youngs_modulus=1e6, damping=kw.pop("damping", 0.05), **kw)


def _relax(b, dt, steps, dtype, device, activation=None):
    model = b.finalize(dtype=dtype, device=device)
    solver = RodSolver(model, dt=dt)
    state, control = model.state(), model.control()
    if activation is not None:
        control.set_activations(np.atleast_2d(activation))
    solver.step(state, control, steps)
    assert not state.nonfinite_worlds().any()
    return model, state


def test_joint_in_series_with_rod_matches_spring_theory(device, dtype):
    """A clamped rod pulled through a joint (rest gap 5 mm) at its tip: the free end of the
    spring moves by F/k + F L/(EA) (springs in series); the rod stretches by F L/(EA)."""
    b = RodAssemblyBuilder()
    L, F, k = 0.1, 0.08, 20.0  # rod strain ~1e-3, spring gap 4 mm
    rod = _rod(b, straight_rod_nodes(L, 10))
    b.clamp_end(rod)
    handle = _rod(b, straight_rod_nodes(0.01, 1, start=(0, 0, L + 0.005)), damping=0.02)
    b.add_joint(rod, -1, handle, 0, stiffness=k, damping=0.01)
    b.add_node_force(handle, 0, [0, 0, F])
    b.add_node_force(handle, 1, [0, 0, 0])
    model, state = _relax(b, 2e-5, 60000, dtype, device)
    x = state.positions()[0].astype(np.float64)
    EA = 1e6 * np.pi * 25e-6
    rod_stretch = x[model.rods[0].nodes.stop - 1, 2] - L
    np.testing.assert_allclose(rod_stretch, F * L / (EA - F), rtol=1e-3)  # discrete stretch: F L/(EA - F)
    gap = x[model.rods[1].nodes.start, 2] - x[model.rods[0].nodes.stop - 1, 2]
    np.testing.assert_allclose(gap - 0.005, F / k, rtol=1e-3)


def test_muscle_contracts_to_the_analytic_strain(device, dtype):
    """A free muscle rod (tension F) shrinks until its elastic force balances the active tension:
    EA (e - 1) / e = -F, i.e. strain e - 1 = -(F/EA) / (1 + F/EA); the tracked max strain is at least
    that (the approach overshoots)."""
    b = RodAssemblyBuilder()
    m = _rod(b, straight_rod_nodes(0.04, 2), damping=0.5)
    b.add_muscle(m, force_ceiling=5e4)  # F / EA = 5e4 / 1e6 = 0.05
    model, state = _relax(b, 1e-5, 40000, dtype, device, activation=[1.0])
    x = state.positions()[0].astype(np.float64)
    strain = np.linalg.norm(x[-1] - x[0]) / 0.04 - 1.0
    expected = -0.05 / 1.05
    np.testing.assert_allclose(strain, expected, rtol=1e-3)
    assert state.muscle_strains()[0, 0] >= abs(strain) * (1 - 1e-6)
    # equal and opposite: the centre does not move (float32: a few ulps of 0.02 m)
    assert abs(x.mean(axis=0)[2] - 0.02) < (1e-12 if dtype == "float64" else 5e-8)


def test_rotational_spring_restores_the_rest_angle(device, dtype):
    """Two rods joined at their ends by a rotational spring: a couple T twists rod b relative to the
    clamped rod a; at rest the spring holds T: twist angle = T / kt (+ the rod's own twist T L/(G I3))."""
    b = RodAssemblyBuilder()
    a = _rod(b, straight_rod_nodes(0.02, 2))
    c = _rod(b, straight_rod_nodes(0.02, 2, start=(0, 0, 0.02)))
    b.clamp_end(a, 0)
    b.clamp_element(a, 1)
    b.add_joint(a, -1, c, 0, stiffness=50.0, damping=0.01)
    kt, T = 2e-4, 1e-6
    b.add_rotational_spring(a, 1, c, 0, stiffness=kt, damping=1e-7)
    b.add_element_couple(c, 0, [0, 0, T])
    model, state = _relax(b, 2e-5, 40000, dtype, device)
    Q = state.directors()[0].astype(np.float64)
    angle = np.arctan2(Q[2, 0, 1], Q[2, 0, 0])  # rotation of element c0 about z
    np.testing.assert_allclose(abs(angle), T / kt, rtol=2e-3)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("rotational_spring", [False, True])
def test_crossing_helices_match_pyelastica(rotational_spring, path, dtype, device, pyelastica_reference):
    """Two crossing helices, one junction, one active muscle: warpworm vs PyElastica 1.0, 1,000 steps,
    on every solver path."""
    x, x_rest = warpworm_cross_check(f"crossing{int(rotational_spring)}", dtype=dtype, device=device, path=path)
    ref = pyelastica_reference(f"crossing{int(rotational_spring)}")
    moved = np.abs(ref - x_rest).max()
    assert moved > 1e-4  # the muscle really deformed the assembly
    tol = 1e-6 if dtype == "float64" else 5e-3
    assert np.abs(x - ref).max() <= tol * moved
