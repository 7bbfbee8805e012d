"""Analytic validation of the rod engine: a slender clamped cantilever against beam theory.

Shared by ``tests/test_statics.py``, ``tests/test_dynamics.py`` (which assert the bounds),
``scripts/validate_rods.py`` (which prints the measured errors quoted in the README) and
``warpworm demo``.

Clamp model: ``clamp_end`` fixes node 0 and the frame of element 0, as PyElastica's
``OneEndFixedBC``. Bending and twisting start at the first Voronoi point, and the discrete
curvature there represents the span from element 0's centre on, so the built-in end of the
equivalent continuum beam is element 0's centre, s = l/2. (Summing the discrete rotations
exactly gives a tip deflection F L^3/(3EI) (1 - 3/(2N) + 1/(2N^2)); beam theory over L - l/2
gives (1 - 3/(2N) + 3/(4N^2)): the same up to 1/(4N^2).) Couples act at an element's centre,
so a tip couple on the last element twists the span (N - 1) l.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .builder import ALPHA_C, RodAssemblyBuilder
from .geometry import directors_from_tangents, straight_rod_nodes
from .solver import RodSolver

#: beta_1 L of a clamped-free Euler-Bernoulli beam's first mode.
BETA1_L = 1.8751


@dataclass(frozen=True)
class Cantilever:
    """A straight rod along +z, clamped at z = 0 (SI units)."""

    length: float = 0.2
    """Rod length [m]."""
    elements: int = 40
    """Number of elements."""
    radius: float = 5e-3
    """Cross-section radius [m]."""
    density: float = 1000.0
    """Density [kg/m^3]."""
    youngs_modulus: float = 1e6
    """E [Pa]; the shear modulus is E/3 (Poisson 0.5)."""
    dt: float = 5e-5
    """Substep [s] (0.36x the stability limit)."""

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / 3.0

    @property
    def area(self) -> float:
        return math.pi * self.radius**2

    @property
    def second_moment(self) -> float:
        """I1 = I2 = pi r^4 / 4 [m^4]."""
        return math.pi * self.radius**4 / 4.0

    @property
    def element_length(self) -> float:
        return self.length / self.elements

    @property
    def span(self) -> float:
        """Beam-theory span: from the clamped element's centre to the tip [m]."""
        return self.length - self.element_length / 2

    def first_bending_frequency(self) -> float:
        """Euler-Bernoulli omega_1 over :attr:`span` [rad/s]."""
        E, I, rho, A = self.youngs_modulus, self.second_moment, self.density, self.area
        return BETA1_L**2 * math.sqrt(E * I / (rho * A * self.span**4))

    def critical_damping(self) -> float:
        """gamma_t [N s/m] with gamma_t / m_node = 2 omega_1 (~critical for the first mode)."""
        return 2.0 * self.first_bending_frequency() * self.density * self.area * self.element_length

    def tip_deflection(self, force: float) -> float:
        """Tip deflection [m] under a small lateral tip force [N]: Euler-Bernoulli + shear."""
        E, G, I, A, s = self.youngs_modulus, self.shear_modulus, self.second_moment, self.area, self.span
        return force * s**3 / (3 * E * I) + force * s / (ALPHA_C * G * A)

    def axial_stretch(self, force: float) -> float:
        """F L / (E A) [m]."""
        return force * self.length / (self.youngs_modulus * self.area)

    def twist(self, torque: float) -> float:
        """T (N - 1) l / (G I3) [rad] for a couple about d3 on the last element."""
        GI3 = self.shear_modulus * 2 * self.second_moment
        return torque * (self.elements - 1) * self.element_length / GI3

    def build(
        self,
        *,
        num_worlds: int = 1,
        device: str = "cpu",
        dtype: str = "float64",
        damping: float = 0.0,
        force=(0.0, 0.0, 0.0),
        couple=(0.0, 0.0, 0.0),
    ):
        """(model, solver, state, control) with a constant tip force [N] and tip couple [N m]."""
        b = RodAssemblyBuilder()
        rod = b.add_rod(
            straight_rod_nodes(self.length, self.elements),
            radius=self.radius,
            density=self.density,
            youngs_modulus=self.youngs_modulus,
            shear_modulus=self.shear_modulus,
            damping=damping,
        )
        b.clamp_end(rod)
        b.add_node_force(rod, -1, force)
        b.add_element_couple(rod, -1, couple)
        model = b.finalize(num_worlds=num_worlds, device=device, dtype=dtype)
        return model, RodSolver(model, dt=self.dt), model.state(), model.control()


def tip_y(state) -> float:
    """Lateral (y) position of world 0's tip [m]."""
    return float(state.positions()[0, -1, 1])


def tip_z(state) -> float:
    """Axial (z) position of world 0's tip [m]."""
    return float(state.positions()[0, -1, 2])


def end_twist(state) -> float:
    """Rotation angle [rad] of the last element's d1 about z relative to the clamped element."""
    Q = state.directors()[0].astype(np.float64)
    d1_first, d1_last = Q[0, 0], Q[-1, 0]
    return math.atan2(np.cross(d1_first, d1_last)[2], float(d1_first @ d1_last))


def relaxed_response(
    rod: Cantilever,
    response,
    *,
    device="cpu",
    dtype="float64",
    force=(0.0, 0.0, 0.0),
    couple=(0.0, 0.0, 0.0),
    seconds: float = 4.0,
) -> tuple[float, float, float]:
    """Relax the critically damped cantilever under a constant tip load.

    Returns ``(mean, first_half, second_half)`` of ``response(state)`` over 40 samples in a
    final 0.4 s window: in float32 the stiff axial modes keep a rounding jitter of some ulps of
    position (~1e-7 m) that the mean removes; the two half-window means show equilibrium.
    """
    model, solver, state, control = rod.build(
        device=device, dtype=dtype, damping=rod.critical_damping(), force=force, couple=couple
    )
    solver.advance(state, control, seconds, substeps_per_call=5000)
    samples = []
    for _ in range(40):
        solver.step(state, control, int(round(0.01 / rod.dt)))
        samples.append(response(state))
    if state.nonfinite_worlds().any():
        raise FloatingPointError("relaxed_response: the cantilever produced NaN/inf")
    return float(np.mean(samples)), float(np.mean(samples[:20])), float(np.mean(samples[20:]))


def measured_bending_frequency(rod: Cantilever, *, device="cpu", dtype="float64") -> tuple[float, int]:
    """First bending frequency [rad/s] of the undamped cantilever, and the zero crossings used.

    Released from the static tip-load shape of a clamped beam (span from element 0's centre),
    which is ~98% first mode; timing the tip's zero crossings over ~6 periods averages the rest out.
    """
    model, solver, state, control = rod.build(device=device, dtype=dtype)
    s = np.clip(model.host.x_rest[:, 2] - rod.element_length / 2, 0.0, None) / rod.span
    x = model.host.x_rest.copy()
    x[:, 1] = 1e-4 * s**2 * (3 - s) / 2
    Q = directors_from_tangents(x)
    Q[0] = model.host.Q_rest[0]
    state.x.assign(x[None].astype(model.np_dtype))
    state.Q.assign(Q[None].astype(model.np_dtype))
    period_guess = 2 * math.pi / rod.first_bending_frequency()
    stride = 20
    ys = []
    for _ in range(int(6.5 * period_guess / (rod.dt * stride))):
        solver.step(state, control, stride)
        ys.append(tip_y(state))
    ys = np.array(ys)
    t = (np.arange(len(ys)) + 1) * rod.dt * stride
    i = np.nonzero(np.sign(ys[1:]) != np.sign(ys[:-1]))[0]
    crossings = t[i] - ys[i] * (t[i + 1] - t[i]) / (ys[i + 1] - ys[i])
    if len(crossings) < 2:
        raise RuntimeError("measured_bending_frequency: the tip did not oscillate")
    half_period = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    return math.pi / half_period, len(crossings)


def load_cases(rod: Cantilever) -> list[tuple]:
    """The static load cases of the tests and the README table, as tuples
    ``(name, response, load kwargs, seconds to relax, response offset, theory)``; the measured
    value is ``relaxed mean - offset``."""
    F_bend = 3.7e-5  # N: tip deflection ~1e-3 L, geometric nonlinearity ~1e-6
    F_axial = 1e-3 * rod.youngs_modulus * rod.area  # strain 1e-3
    T = 0.01 * rod.shear_modulus * 2 * rod.second_moment / rod.length  # ~0.01 rad of twist
    return [
        ("tip deflection", tip_y, dict(force=(0.0, F_bend, 0.0)), 4.0, 0.0, rod.tip_deflection(F_bend)),
        ("axial stretch", tip_z, dict(force=(0.0, 0.0, F_axial)), 1.0, rod.length, rod.axial_stretch(F_axial)),
        ("end twist", end_twist, dict(couple=(0.0, 0.0, T)), 2.0, 0.0, rod.twist(T)),
    ]
