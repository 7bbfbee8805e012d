"""The rotation maps in kernels/linalg.py against closed forms (SciPy-free NumPy Rodrigues)."""

import numpy as np
import pytest
import warp as wp

from warpworm.kernels import linalg_funcs


def rodrigues(axis_angle: np.ndarray) -> np.ndarray:
    """Standard rotation matrix exp([a]x) (counter-clockwise about a)."""
    theta = np.linalg.norm(axis_angle)
    if theta == 0:
        return np.eye(3)
    k = axis_angle / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def make_apply(scalar):
    """A test kernel applying rotate(Qa, om, 1) and inv_rotate(Qa, Qb) for one precision."""
    la = linalg_funcs(scalar)
    vec3, mat33, rotate, inv_rotate = la.vec3, la.mat33, la.rotate, la.inv_rotate

    @wp.kernel(module=la.module + "_test")
    def apply(
        one: scalar,
        om: wp.array(dtype=vec3),
        Qa: wp.array(dtype=mat33),
        Qb: wp.array(dtype=mat33),
        rotated: wp.array(dtype=mat33),
        logs: wp.array(dtype=vec3),
    ):
        i = wp.tid()
        rotated[i] = rotate(Qa[i], om[i], one)
        logs[i] = inv_rotate(Qa[i], Qb[i])

    return la, apply


@pytest.fixture(scope="module")
def kernels():
    return {"float64": make_apply(wp.float64), "float32": make_apply(wp.float32)}


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.3, 2.0, 3.1, np.pi - 1e-3, np.pi - 1e-6])
def test_rotate_and_inv_rotate(kernels, device, dtype, angle):
    la, apply = kernels[dtype]
    rng = np.random.default_rng(7)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    om = axis * angle
    Qa = rodrigues(rng.normal(size=3))
    # PyElastica convention: rotate(Q, w, 1) = exp(-[w]x) Q, and inv_rotate(Qa, Qb) = -log(Qb Qa^T)
    Qb = rodrigues(-om) @ Qa
    npt = np.float64 if dtype == "float64" else np.float32
    arrays = [
        wp.array(om[None].astype(npt), dtype=la.vec3, device=device),
        wp.array(Qa[None].astype(npt), dtype=la.mat33, device=device),
        wp.array(Qb[None].astype(npt), dtype=la.mat33, device=device),
        wp.zeros(1, dtype=la.mat33, device=device),
        wp.zeros(1, dtype=la.vec3, device=device),
    ]
    wp.launch(apply, dim=1, inputs=[la.scalar(1.0), *arrays], device=device)
    tol = 1e-12 if dtype == "float64" else 2e-6
    np.testing.assert_allclose(arrays[3].numpy()[0], Qb, atol=tol)
    log = arrays[4].numpy()[0]
    near_pi_tol = 1e-5 if dtype == "float64" else 2e-3  # the axis is ill-conditioned at pi
    np.testing.assert_allclose(log, om, atol=near_pi_tol if angle > 3.0 else 10 * tol)
