"""Rod centre-line generators and director framing (host side, NumPy, SI units)."""

from __future__ import annotations

import numpy as np


def straight_rod_nodes(length: float, elements: int, *, start=(0.0, 0.0, 0.0), direction=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Nodes of a straight rod: ``elements + 1`` points from ``start`` along ``direction``.

    Args:
        length: rod length [m].
        elements: number of elements (>= 1).
        start: first node [m].
        direction: axis (normalised here).

    Returns:
        ``(elements + 1, 3)`` float64 array [m].
    """
    if int(elements) < 1:
        raise ValueError(f"elements must be >= 1, got {elements}")
    if not length > 0:
        raise ValueError(f"length must be > 0 m, got {length}")
    d = np.asarray(direction, dtype=np.float64)
    norm = np.linalg.norm(d)
    if d.shape != (3,) or not norm > 0:
        raise ValueError(f"direction must be a non-zero 3-vector, got {direction!r}")
    s = np.linspace(0.0, float(length), int(elements) + 1)
    return np.asarray(start, dtype=np.float64)[None, :] + s[:, None] * (d / norm)[None, :]


def helix_nodes(
    radius: float,
    height: float,
    turns: float,
    elements: int,
    *,
    right_handed: bool = True,
    phase: float = 0.0,
    z0: float = 0.0,
    z=None,
) -> np.ndarray:
    """Nodes of a circular helix about the z axis, uniformly spaced in height (or at ``z``).

    The angle of a node at height z is ``phase +- 2 pi turns z / height`` (+ right-handed).

    Args:
        radius: helix radius [m].
        height: rise over the whole rod [m].
        turns: number of turns over ``height`` (0.5 = half a turn).
        elements: number of elements (>= 1).
        right_handed: sense of the helix.
        phase: angle of the first node [rad].
        z0: height of the first node [m].
        z: optional node heights above ``z0`` [m], ``elements + 1`` strictly increasing values
            in [0, height] (e.g. to put nodes exactly on a lattice's crossings).

    Returns:
        ``(elements + 1, 3)`` float64 array [m].
    """
    if int(elements) < 1:
        raise ValueError(f"elements must be >= 1, got {elements}")
    if not radius > 0 or not height > 0:
        raise ValueError(f"radius and height must be > 0 m, got radius={radius}, height={height}")
    if z is None:
        z = np.linspace(0.0, float(height), int(elements) + 1)
    else:
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (int(elements) + 1,) or np.any(np.diff(z) <= 0):
            raise ValueError(f"z must hold {int(elements) + 1} strictly increasing heights")
    sign = 1.0 if right_handed else -1.0
    theta = phase + sign * 2.0 * np.pi * float(turns) * z / float(height)
    return np.stack([radius * np.cos(theta), radius * np.sin(theta), z0 + z], axis=1)


def _perpendicular(t: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit vector ``t``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = helper - helper.dot(t) * t
    return p / np.linalg.norm(p)


def directors_from_tangents(nodes: np.ndarray, normal=None) -> np.ndarray:
    """Director matrices (rows d1, d2, d3) for the elements between ``nodes``.

    d3 is the element tangent. With ``normal`` given, d1 is ``normal`` projected onto the
    plane normal to each tangent (PyElastica's rule for a straight rod, where ``normal`` must
    already be perpendicular). Without it, d1 starts perpendicular to the first tangent and is
    parallel-transported along the rod (a twist-free frame). d2 = d3 x d1.

    Returns:
        ``(elements, 3, 3)`` float64 array.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    seg = np.diff(nodes, axis=0)
    t = seg / np.linalg.norm(seg, axis=1, keepdims=True)
    n_el = t.shape[0]
    d1 = np.empty_like(t)
    if normal is not None:
        nrm = np.asarray(normal, dtype=np.float64)
        proj = nrm[None, :] - (t @ nrm)[:, None] * t
        lens = np.linalg.norm(proj, axis=1)
        if np.any(lens < 1e-8 * max(np.linalg.norm(nrm), 1e-300)):
            raise ValueError("normal: parallel to an element tangent; give another normal or directors")
        d1[:] = proj / lens[:, None]
    else:
        d1[0] = _perpendicular(t[0])
        for j in range(1, n_el):
            # parallel transport: rotate d1 by the rotation taking t[j-1] to t[j]
            a, b = t[j - 1], t[j]
            axis = np.cross(a, b)
            s, c = np.linalg.norm(axis), float(np.clip(a.dot(b), -1.0, 1.0))
            prev = d1[j - 1]
            if s < 1e-15:
                rotated = prev
            else:
                k = axis / s
                rotated = prev * c + np.cross(k, prev) * s + k * k.dot(prev) * (1.0 - c)
            rotated = rotated - rotated.dot(b) * b
            d1[j] = rotated / np.linalg.norm(rotated)
    d2 = np.cross(t, d1)
    return np.stack([d1, d2, t], axis=1)
