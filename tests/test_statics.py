"""Statics of a slender clamped rod against beam theory (dynamic relaxation to equilibrium).

Clamp model: ``clamp_end`` fixes node 0 and the frame of element 0, as PyElastica's
``OneEndFixedBC``. Bending and twisting then start at the first Voronoi point, and the
discrete curvature there represents the span from element 0's centre on; so the built-in end
of the equivalent continuum beam is element 0's centre, s = l/2. (Summing the discrete
rotations exactly gives a tip deflection F L^3/(3EI) (1 - 3/(2N) + 1/(2N^2)); beam theory
over L - l/2 gives (1 - 3/(2N) + 3/(4N^2)): the same up to 1/(4N^2).) Couples act at an
element's centre, so a tip couple on the last element twists the span (N - 1) l.
"""

import math

import numpy as np
import pytest

import warpworm as ww

L, N, R, RHO, E = 0.2, 40, 5e-3, 1000.0, 1e6
G = E / 3.0
A, I1 = math.pi * R**2, math.pi * R**4 / 4.0
LH = L / N
DT = 5e-5
ALPHA_C = 27.0 / 28.0
OMEGA1 = 1.8751**2 * math.sqrt(E * I1 / (RHO * A * (L - LH / 2) ** 4))
# translational damping ~critical for the first bending mode: gamma_t / m_node = 2 omega_1
GAMMA_T = 2.0 * OMEGA1 * RHO * A * LH


def tip_y(state):
    return float(state.positions()[0, -1, 1])


def tip_z(state):
    return float(state.positions()[0, -1, 2])


def end_twist(state):
    """Rotation angle [rad] of the last element's d1 about z relative to the clamped element."""
    Q = state.directors()[0].astype(np.float64)
    d1_first, d1_last = Q[0, 0], Q[-1, 0]
    return math.atan2(np.cross(d1_first, d1_last)[2], float(d1_first @ d1_last))


def relaxed_response(device, dtype, response, *, force=(0.0, 0.0, 0.0), couple=(0.0, 0.0, 0.0), seconds=4.0):
    """Relax a damped cantilever under a constant tip load; return the equilibrium ``response``.

    The response is averaged over 40 samples in a final 0.4 s window: in float32 the stiff
    axial modes keep a rounding jitter of some ulps of position (~1e-7 m here) that the mean
    removes. Equilibrium is asserted: both halves of the window agree to 0.1%.
    """
    b = ww.RodAssemblyBuilder()
    rod = b.add_rod(ww.straight_rod_nodes(L, N), radius=R, density=RHO, youngs_modulus=E,
                    shear_modulus=G, damping=GAMMA_T)
    b.clamp_end(rod)
    b.add_node_force(rod, -1, force)
    b.add_element_couple(rod, -1, couple)
    model = b.finalize(dtype=dtype, device=device)
    state, control = model.state(), model.control()
    solver = ww.RodSolver(model, dt=DT)
    solver.advance(state, control, seconds, substeps_per_call=5000)
    samples = []
    for _ in range(40):
        solver.step(state, control, 200)  # 0.01 s
        samples.append(response(state))
    assert not state.nonfinite_worlds().any()
    first, second = np.mean(samples[:20]), np.mean(samples[20:])
    assert abs(second - first) <= 1e-3 * abs(second)
    return float(np.mean(samples))


def test_tip_deflection_matches_beam_theory(device, dtype):
    F = 3.7e-5  # N: tip deflection ~ 1e-3 L, geometric nonlinearity ~1e-6
    deflection = relaxed_response(device, dtype, tip_y, force=(0.0, F, 0.0))
    span = L - LH / 2
    theory = F * span**3 / (3 * E * I1) + F * span / (ALPHA_C * G * A)  # Euler-Bernoulli + shear
    assert deflection == pytest.approx(theory, rel=0.01)


def test_axial_stretch_matches_FL_over_EA(device, dtype):
    F = 1e-3 * E * A  # strain 1e-3
    stretch = relaxed_response(device, dtype, tip_z, force=(0.0, 0.0, F), seconds=1.0) - L
    assert stretch == pytest.approx(F * L / (E * A), rel=0.005)


def test_end_torque_twist_matches_TL_over_GJ(device, dtype):
    GI3 = G * 2 * I1
    T = 0.01 * GI3 / L  # ~0.01 rad of twist
    twist = relaxed_response(device, dtype, end_twist, couple=(0.0, 0.0, T), seconds=2.0)
    assert twist == pytest.approx(T * (N - 1) * LH / GI3, rel=0.01)
