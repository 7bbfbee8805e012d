"""Worlds are independent: a batch equals single-world runs, and a blow-up stays in its world."""

import numpy as np

from warpworm.reference import build_warpworm, helix_case

LOADS = [(1e-3, 0.0, -1e-3), (0.0, 2e-3, 0.0), (-1e-3, -1e-3, 1e-3), (0.0, 0.0, 0.0)]
STEPS = 2000


def run_single(load, device, dtype):
    model, solver, state, control = build_warpworm(helix_case(), dtype=dtype, device=device)
    forces = control.node_forces.numpy().astype(np.float64)
    forces[0, -1] = load
    control.set_node_forces(forces)
    solver.step(state, control, STEPS)
    return state.positions().copy(), state.directors().copy()


def run_batch(loads, device, dtype):
    model, solver, state, control = build_warpworm(helix_case(), num_worlds=len(loads), dtype=dtype, device=device)
    forces = control.node_forces.numpy().astype(np.float64)
    forces[:, -1] = np.asarray(loads)
    control.set_node_forces(forces)
    solver.step(state, control, STEPS)
    return state


def test_batch_equals_single_world_runs(device, dtype):
    state = run_batch(LOADS, device, dtype)
    x, Q = state.positions(), state.directors()
    for w, load in enumerate(LOADS):
        x1, Q1 = run_single(load, device, dtype)
        # identical arithmetic per world: equal to the last bit (a bound of 1e-12 would do)
        np.testing.assert_array_equal(x[w], x1[0])
        np.testing.assert_array_equal(Q[w], Q1[0])
    assert not state.nonfinite_worlds().any()


def test_unstable_world_is_flagged_and_isolated(device, dtype):
    loads = list(LOADS)
    # absurd: the first substeps fling the tip ~1e25 m (float32) / ~1e195 m (float64), and the
    # squared element length overflows to inf -> NaN. (A merely huge load, say 1 MN, need not
    # blow up: the tip can fly off while every value stays finite.)
    loads[1] = (1e30 if dtype == "float32" else 1e200, 0.0, 0.0)
    state = run_batch(loads, device, dtype)
    flags = state.nonfinite_worlds()
    assert flags.tolist() == [False, True, False, False]
    assert not np.all(np.isfinite(state.positions()[1]))
    x = state.positions()
    for w in (0, 2, 3):
        np.testing.assert_array_equal(x[w], run_single(LOADS[w], device, dtype)[0][0])


def test_graph_replay_equals_plain_launches(device, dtype):
    """step() records a graph on first use and replays it; results equal uncaptured launches."""
    runs = []
    for use_graph in (True, False):
        model, solver, state, control = build_warpworm(
            helix_case(), num_worlds=2, dtype=dtype, device=device, use_graph=use_graph
        )
        for _ in range(3):  # the first call records, later calls replay
            solver.step(state, control, 200)
        runs.append(state.positions().copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_readback_numpy_and_torch(device):
    model, solver, state, control = build_warpworm(helix_case(), num_worlds=3, device=device)
    solver.step(state, control, 10)
    x = state.positions()
    assert x.shape == (3, model.node_count, 3) and x.dtype == np.float64
    tx = state.torch("x")  # zero-copy view of the device array
    assert tuple(tx.shape) == (3, model.node_count, 3) and str(tx.device).startswith(device.split(":")[0])
    tx[0, 0, 0] = 123.0
    assert state.positions()[0, 0, 0] == 123.0
