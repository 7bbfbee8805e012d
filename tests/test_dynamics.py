"""First bending frequency of an undamped cantilever against Euler-Bernoulli theory."""

import math

import numpy as np
import pytest

import warpworm as ww

L, N, R, RHO, E = 0.2, 40, 5e-3, 1000.0, 1e6
A, I1 = math.pi * R**2, math.pi * R**4 / 4.0
LH = L / N
DT = 5e-5


def first_bending_frequency(device, dtype) -> float:
    """Release the rod from its static shape under a tip load and time the tip's zero crossings
    over ~6 periods (that shape is ~98% first mode; averaging over periods removes the rest)."""
    b = ww.RodAssemblyBuilder()
    rod = b.add_rod(ww.straight_rod_nodes(L, N), radius=R, density=RHO, youngs_modulus=E)
    b.clamp_end(rod)
    model = b.finalize(dtype=dtype, device=device)
    state, control = model.state(), model.control()
    # static tip-load shape of a clamped beam (span from element 0's centre, see test_statics)
    s = np.clip(model.host.x_rest[:, 2] - LH / 2, 0.0, None) / (L - LH / 2)
    x = model.host.x_rest.copy()
    x[:, 1] = 1e-4 * s**2 * (3 - s) / 2
    Q = ww.geometry.directors_from_tangents(x)
    Q[0] = model.host.Q_rest[0]
    state.x.assign(x[None].astype(model.np_dtype))
    state.Q.assign(Q[None].astype(model.np_dtype))
    solver = ww.RodSolver(model, dt=DT)
    period_guess = 2 * math.pi / (1.8751**2 * math.sqrt(E * I1 / (RHO * A * L**4)))
    stride = 20
    ys = []
    for _ in range(int(6.5 * period_guess / (DT * stride))):
        solver.step(state, control, stride)
        ys.append(float(state.positions()[0, -1, 1]))
    ys = np.array(ys)
    t = (np.arange(len(ys)) + 1) * DT * stride
    i = np.nonzero(np.sign(ys[1:]) != np.sign(ys[:-1]))[0]
    crossings = t[i] - ys[i] * (t[i + 1] - t[i]) / (ys[i + 1] - ys[i])
    assert len(crossings) >= 10
    half_periods = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    return math.pi / half_periods


def test_first_bending_frequency_matches_euler_bernoulli(device, dtype):
    omega = first_bending_frequency(device, dtype)
    theory = 1.8751**2 * math.sqrt(E * I1 / (RHO * A * (L - LH / 2) ** 4))
    assert omega == pytest.approx(theory, rel=0.02)
