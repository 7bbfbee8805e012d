"""Bad input raises ValueError naming the offending argument."""

import numpy as np
import pytest

import warpworm as ww

NODES = ww.straight_rod_nodes(0.1, 10)
GOOD = dict(radius=5e-3, density=1000.0, youngs_modulus=1e6)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(radius=0.0), "radius"),
        (dict(radius=-1e-3), "radius"),
        (dict(radius=np.ones(3) * 1e-3), "radius"),  # wrong length
        (dict(density=0.0), "density"),
        (dict(density=-5.0), "density"),
        (dict(youngs_modulus=0.0), "youngs_modulus"),
        (dict(youngs_modulus=float("nan")), "youngs_modulus"),
        (dict(shear_modulus=-1.0), "shear_modulus"),
        (dict(damping=-1.0), "damping"),
        (dict(directors=np.zeros((10, 3, 3))), "directors"),
        (dict(directors=np.tile(np.eye(3), (9, 1, 1))), "directors"),  # wrong count
    ],
)
def test_bad_rod_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        ww.RodAssemblyBuilder().add_rod(NODES, **{**GOOD, **kwargs})


def test_bad_nodes():
    b = ww.RodAssemblyBuilder()
    with pytest.raises(ValueError, match="nodes"):
        b.add_rod(NODES[:1], **GOOD)  # fewer than one element
    with pytest.raises(ValueError, match="nodes"):
        b.add_rod(NODES[:, :2], **GOOD)  # not 3-D
    bad = NODES.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="nodes"):
        b.add_rod(bad, **GOOD)
    with pytest.raises(ValueError, match="elements"):
        ww.straight_rod_nodes(0.1, 0)


def test_bad_clamps_and_loads():
    b = ww.RodAssemblyBuilder()
    rod = b.add_rod(NODES, **GOOD)
    with pytest.raises(ValueError, match="node"):
        b.clamp_node(rod, 11)  # 11 nodes: 0..10
    with pytest.raises(ValueError, match="element"):
        b.clamp_element(rod, 10)
    with pytest.raises(ValueError, match="rod"):
        b.clamp_node(5, 0)
    with pytest.raises(ValueError, match="force"):
        b.add_node_force(rod, 0, [1.0, 2.0])
    with pytest.raises(ValueError, match="couple"):
        b.add_element_couple(rod, 0, [np.inf, 0.0, 0.0])


def test_bad_finalize_solver_and_control():
    with pytest.raises(ValueError, match="rod"):
        ww.RodAssemblyBuilder().finalize()
    b = ww.RodAssemblyBuilder()
    b.add_rod(NODES, **GOOD)
    with pytest.raises(ValueError, match="num_worlds"):
        b.finalize(num_worlds=0)
    with pytest.raises(ValueError, match="dtype"):
        b.finalize(dtype="float16")
    model = b.finalize(num_worlds=2)
    with pytest.raises(ValueError, match="dt"):
        ww.RodSolver(model, dt=-1e-5)
    with pytest.raises(ValueError, match="dt"):
        ww.RodSolver(model, dt=1.0)  # far beyond the stability estimate
    solver = ww.RodSolver(model, dt=1e-5)
    state, control = model.state(), model.control()
    with pytest.raises(ValueError, match="num_substeps"):
        solver.step(state, control, 0)
    with pytest.raises(ValueError, match="forces"):
        control.set_node_forces(np.zeros((1, 11, 3)))
    f32 = ww.RodAssemblyBuilder()
    f32.add_rod(NODES, **GOOD)
    with pytest.raises(ValueError, match="forces"):
        f32.finalize(dtype="float32").control().set_node_forces(np.full((1, 11, 3), 1e300))  # inf in float32
    other = ww.RodAssemblyBuilder()
    other.add_rod(NODES, **GOOD)
    with pytest.raises(ValueError, match="state"):
        solver.step(other.finalize(num_worlds=3).state(), control)
