"""The ground plane of a recorded model (:meth:`warpworm.RodAssemblyBuilder.add_ground_plane`) as
the exporters draw it: a finite quad in the plane, sized to what the recording shows.

The plane is infinite; the exporters draw the part under everything recorded: every drawn point,
projected onto the plane, inside a rectangle of the plane's own frame (:func:`plane_frame`),
widened by a margin (:func:`plane_quad`). The quad's corners lie exactly in the plane, wound
counter-clockwise seen from the side the normal points to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PLANE_RGBA = (150, 150, 150, 110)
"""Drawn colour of the plane: grey, semi-transparent (alpha 110 / 255)."""
PLANE_LINE_RGB = (105, 105, 105)
"""Colour of its outline and grid lines."""
PLANE_MARGIN = 0.25
"""Margin around the projected extent, as a fraction of its larger side."""
PLANE_GRID_CELLS = 10
"""About this many grid cells along the quad's larger side (cell size rounded to 1, 2 or 5 x 10^k m)."""


@dataclass(frozen=True)
class PlaneInfo:
    """A ground plane: ``origin`` [m], a point on it, and its unit ``normal``, both ``(3,)`` float64."""

    origin: np.ndarray
    normal: np.ndarray

    def __post_init__(self):
        o = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        n = np.asarray(self.normal, dtype=np.float64).reshape(-1)
        if o.shape != (3,) or n.shape != (3,) or not (np.all(np.isfinite(o)) and np.all(np.isfinite(n))):
            raise ValueError(
                f"plane: origin and normal must be three finite numbers, got {self.origin!r}, {self.normal!r}"
            )
        length = float(np.linalg.norm(n))
        if length == 0.0:
            raise ValueError("plane: normal must not be the zero vector")
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "normal", n / length)

    def as_dict(self) -> dict:
        """JSON-ready ``origin`` and ``normal``."""
        return dict(origin=[float(v) for v in self.origin], normal=[float(v) for v in self.normal])


def plane_of(model) -> PlaneInfo | None:
    """The ground plane of ``model`` (its ``plane`` attribute, a
    :class:`~warpworm.builder.GroundPlane`), or None where it has none."""
    plane = getattr(model, "plane", None)
    return None if plane is None else PlaneInfo(origin=plane.origin, normal=plane.normal)


def plane_frame(normal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An orthonormal right-handed frame ``(u, v, n)`` with ``n`` the unit ``normal`` and
    ``u x v = n``: ``u`` is the lab axis least aligned with the normal, made orthogonal to it
    (so a plane normal to y gets u = x, v = -z)."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    e = np.zeros(3)
    e[int(np.argmin(np.abs(n)))] = 1.0
    u = e - (e @ n) * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return u, v, n


def plane_quad(plane: PlaneInfo, points, *, pad: float = 0.0, margin: float = PLANE_MARGIN) -> np.ndarray:
    """The four corners [m] ``(4, 3)`` of the quad drawn for ``plane``: the rectangle of
    :func:`plane_frame`'s (u, v) that holds every one of ``points`` (an array ``(..., 3)`` or a
    list of them; non-finite ones ignored) projected onto the plane, widened on every side by
    ``pad`` plus ``margin`` x its larger side. Counter-clockwise seen from the normal's side."""
    u, v, _ = plane_frame(plane.normal)
    pieces = [points] if isinstance(points, np.ndarray) else list(points)
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for piece in pieces:
        p = np.asarray(piece, dtype=np.float64).reshape(-1, 3)
        p = p[np.all(np.isfinite(p), axis=1)] - plane.origin
        if len(p):
            a, b = p @ u, p @ v
            lo = np.minimum(lo, [a.min(), b.min()])
            hi = np.maximum(hi, [a.max(), b.max()])
    if not np.all(np.isfinite(lo)):  # nothing to cover: around the origin
        lo = hi = np.zeros(2)
    grow = float(pad) + float(margin) * float(np.max(hi - lo))
    if grow <= 0.0 and not np.any(hi - lo):
        grow = 1.0  # a single point: a 2 m square around it
    lo, hi = lo - grow, hi + grow
    corners = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
    return np.array([plane.origin + s * u + t * v for s, t in corners])


def grid_step(length: float, cells: int = PLANE_GRID_CELLS) -> float:
    """A round cell size [m] (1, 2 or 5 x 10^k) giving about ``cells`` cells over ``length``."""
    raw = float(length) / max(int(cells), 1)
    k = np.floor(np.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**k >= raw:
            return float(m * 10.0**k)
    return float(10.0 ** (k + 1))


def plane_grid_lines(plane: PlaneInfo, quad: np.ndarray, cells: int = PLANE_GRID_CELLS) -> list[np.ndarray]:
    """Line segments ``(2, 3)`` [m] in the plane over ``quad`` (from :func:`plane_quad`): its
    outline as one closed strip, then grid lines along u and v at multiples of :func:`grid_step`
    measured from the plane's origin, so that motion across the plane shows."""
    u, v, _ = plane_frame(plane.normal)
    a, b = (quad - plane.origin) @ u, (quad - plane.origin) @ v
    a0, a1, b0, b1 = a.min(), a.max(), b.min(), b.max()
    step = grid_step(max(a1 - a0, b1 - b0), cells)
    lines = [np.vstack([quad, quad[:1]])]
    for s in np.arange(np.ceil(a0 / step), np.floor(a1 / step) + 1) * step:
        lines.append(np.array([plane.origin + s * u + b0 * v, plane.origin + s * u + b1 * v]))
    for t in np.arange(np.ceil(b0 / step), np.floor(b1 / step) + 1) * step:
        lines.append(np.array([plane.origin + a0 * u + t * v, plane.origin + a1 * u + t * v]))
    return lines


def up_direction(plane: PlaneInfo | None) -> np.ndarray:
    """The signed lab axis ``(3,)`` the exporters show as up: the one closest to the plane's
    normal (z first, then x, for a tie), +z without a plane."""
    up = np.array([0.0, 0.0, 1.0])
    if plane is None:
        return up
    n = plane.normal
    k = 2 if abs(n[2]) >= np.abs(n).max() else int(np.argmax(np.abs(n)))
    up[:] = 0.0
    up[k] = 1.0 if n[k] > 0 else -1.0
    return up


def rotation_from_z(up) -> np.ndarray:
    """The smallest rotation ``(3, 3)`` taking +z to the unit vector ``up`` (half a turn about x
    for -z), to turn directions given for a z-up scene into ones for an ``up``-up scene."""
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ up)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(z, up)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)
