"""A rod built in any shape is stress-free at rest: it must not move without load."""

import numpy as np
import pytest

import warpworm as ww


@pytest.mark.parametrize("shape", ["straight", "helix"])
def test_unloaded_rod_stays_at_rest(shape, device, dtype):
    if shape == "straight":
        nodes = ww.straight_rod_nodes(0.2, 40, direction=(1.0, 1.0, 0.5))
    else:
        nodes = ww.helix_nodes(0.0375, 0.1, 0.5, 40)  # one of the worm's helices
    b = ww.RodAssemblyBuilder()
    b.add_rod(nodes, radius=5e-3, density=1000.0, youngs_modulus=1e6, damping=1e-3)
    model = b.finalize(num_worlds=2, dtype=dtype, device=device)
    state, control = model.state(), model.control()
    solver = ww.RodSolver(model, dt=2e-5)
    x0 = state.positions().astype(np.float64).copy()
    for _ in range(10):
        solver.step(state, control, 1000)  # 10,000 substeps
    drift = np.abs(state.positions().astype(np.float64) - x0).max()
    # the rest strains are computed by the solver's own functions in the solver's precision,
    # so internal loads vanish exactly and nothing moves, in float32 as in float64
    assert drift < 1e-10, drift
    assert not state.nonfinite_worlds().any()
