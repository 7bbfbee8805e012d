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


def test_damping_constant_protocol_equals_pyelastica_deprecated_damper():
    """PyElastica's deprecated ``AnalyticalLinearDamper(damping_constant=c)`` (the continuum snake's
    damper: every node's velocity decays as exp(-c dt), each element's rotation as exp(-c dt m_e
    J^-1)) is the per-node ``damping`` and per-element ``rotational_damping`` of
    :func:`warpworm.damping_constant_protocol`: a cantilever with a tip force under the continuum
    snake's damper (c = 2e-3 1/s, which damps rotation far more than translation)
    moves as PyElastica's, in float64, to rounding."""
    import elastica as ea

    from warpworm import RodAssemblyBuilder, RodSolver, damping_constant_protocol, straight_rod_nodes

    n, length, radius, density, E, c, dt, steps = 20, 0.35, 0.004, 1000.0, 1e6, 2e-3, 5e-5, 6000
    nodes = straight_rod_nodes(length, n)
    gamma_t, gamma_r = damping_constant_protocol(nodes, radius, density, c)
    assert np.allclose(gamma_t / gamma_t[1], [0.5] + [1.0] * (n - 1) + [0.5])  # c m per node
    b = RodAssemblyBuilder()
    with pytest.raises(ValueError, match="one per node"):
        b.add_rod(nodes, radius=radius, density=density, youngs_modulus=E, damping=gamma_t[:-1])
    with pytest.raises(ValueError, match="every node"):
        b.add_rod(nodes, radius=radius, density=density, youngs_modulus=E, damping=-gamma_t)
    rod = b.add_rod(
        nodes,
        radius=radius,
        density=density,
        youngs_modulus=E,
        shear_modulus=E / 1.5,
        normal=[1.0, 0.0, 0.0],
        damping=gamma_t,
        rotational_damping=gamma_r,
    )
    b.clamp_end(rod)
    b.add_node_force(rod, -1, [0.0, 2e-3, 0.0])
    model = b.finalize(dtype="float64")
    state, control = model.state(), model.control()
    RodSolver(model, dt=dt, path="passes").step(state, control, steps)

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass

    sim = Sim()
    ref = ea.CosseratRod.straight_rod(
        n,
        np.zeros(3),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 0.0, 0.0]),
        length,
        radius,
        density,
        youngs_modulus=E,
        shear_modulus=E / 1.5,
    )
    sim.append(ref)
    sim.constrain(ref).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
    sim.add_forcing_to(ref).using(ea.EndpointForces, np.zeros(3), np.array([0.0, 2e-3, 0.0]), ramp_up_time=1e-12)
    sim.dampen(ref).using(ea.AnalyticalLinearDamper, damping_constant=c, time_step=dt)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, dt * steps, steps, progress_bar=False)
    x_ref = ref.position_collection.T
    displacement = np.abs(x_ref - nodes).max()
    assert displacement > 1e-4
    error = np.abs(state.positions()[0] - x_ref).max() / displacement
    assert error <= 1e-9, error
