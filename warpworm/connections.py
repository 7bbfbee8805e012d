"""Joints, rotational springs and muscles: their specs and how they are packed for the device.

The builder (:class:`warpworm.RodAssemblyBuilder`) records connections by (rod, node) and
(rod, element); :func:`pack_connections` turns them into flat per-world arrays:

- node pairs (one per joint, then one per muscle element; muscle pairs have no spring):
  ``pair_node_a/b``, ``pair_stiffness`` [N/m], ``pair_damping`` [N s/m], ``pair_rest_offset``
  [m], ``pair_muscle`` (muscle index or -1); per muscle ``muscle_area`` [m^2],
  ``muscle_rest_length`` [m] (the end-to-end chord at rest), ``muscle_first_pair`` and its end
  nodes ``muscle_node_first`` / ``muscle_node_last``;
- element pairs (rotational springs): ``spring_elem_a/b``, ``spring_stiffness`` [N m/rad],
  ``spring_damping`` [N m s/rad], ``spring_rest_rotation`` (``Q_a Q_b^T`` at rest);
- compressed per-node / per-element item lists for the gather in the dynamic step:
  ``node_pair_offsets`` (nodes + 1) and ``node_pair_items`` (``2 p`` for side a, ``2 p + 1``
  for side b), likewise ``elem_spring_offsets`` / ``elem_spring_items``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointSpec:
    """Spring-damper between two nodes; force on a is ``k (d - d_hat) + nu (v_b - v_a)``."""

    rod_a: int
    node_a: int
    rod_b: int
    node_b: int
    stiffness: float
    damping: float
    rest_offset: np.ndarray


@dataclass(frozen=True)
class RotationalSpringSpec:
    """Rotational spring-damper between two elements (PyElastica ``FixedJoint`` torque)."""

    rod_a: int
    element_a: int
    rod_b: int
    element_b: int
    stiffness: float
    damping: float
    rest_rotation: np.ndarray


@dataclass(frozen=True)
class MuscleSpec:
    """A rod that contracts: ``F = A lambda area`` between its end nodes."""

    rod: int
    name: str
    area: float
    rest_length: float
    force_ceiling: float


@dataclass(frozen=True)
class MuscleInfo:
    """Where a muscle sits in a Model: its rod, end nodes (per-world node indices) and pairs."""

    name: str
    rod: int
    node_a: int
    node_b: int
    first_pair: int
    area: float
    rest_length: float


def _csr(count: int, owners: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (count + 1) and items grouped by owner, in the order given (deterministic)."""
    offsets = np.zeros(count + 1, dtype=np.int32)
    for owner, _ in owners:
        offsets[owner + 1] += 1
    offsets = np.cumsum(offsets).astype(np.int32)
    items = np.zeros(max(len(owners), 1), dtype=np.int32)
    fill = offsets[:-1].copy()
    for owner, item in owners:
        items[fill[owner]] = item
        fill[owner] += 1
    return offsets, items


def pack_connections(
    joints: list[JointSpec],
    springs: list[RotationalSpringSpec],
    muscles: list[MuscleSpec],
    node_start: list[int],
    elem_start: list[int],
    elements: list[int],
    node_count: int,
    element_count: int,
) -> tuple[dict[str, np.ndarray], list[MuscleInfo]]:
    """Flat host arrays (float64 / int32) of all connections, and the muscles' placement."""
    a, b, k, nu, off, mus = [], [], [], [], [], []
    for jt in joints:
        a.append(node_start[jt.rod_a] + jt.node_a)
        b.append(node_start[jt.rod_b] + jt.node_b)
        k.append(jt.stiffness)
        nu.append(jt.damping)
        off.append(jt.rest_offset)
        mus.append(-1)
    infos = []
    for m, spec in enumerate(muscles):
        na, nb = node_start[spec.rod], node_start[spec.rod] + elements[spec.rod]
        infos.append(MuscleInfo(spec.name, spec.rod, na, nb, len(a), spec.area, spec.rest_length))
        for n in range(na, nb):  # one tension pair per muscle element
            a.append(n)
            b.append(n + 1)
            k.append(0.0)
            nu.append(0.0)
            off.append(np.zeros(3))
            mus.append(m)
    out = {
        "pair_node_a": np.asarray(a, dtype=np.int32).reshape(-1),
        "pair_node_b": np.asarray(b, dtype=np.int32).reshape(-1),
        "pair_stiffness": np.asarray(k, dtype=np.float64).reshape(-1),
        "pair_damping": np.asarray(nu, dtype=np.float64).reshape(-1),
        "pair_rest_offset": np.asarray(off, dtype=np.float64).reshape(-1, 3),
        "pair_muscle": np.asarray(mus, dtype=np.int32).reshape(-1),
        "muscle_area": np.asarray([s.area for s in muscles], dtype=np.float64).reshape(-1),
        "muscle_rest_length": np.asarray([s.rest_length for s in muscles], dtype=np.float64).reshape(-1),
        "muscle_first_pair": np.asarray([i.first_pair for i in infos], dtype=np.int32).reshape(-1),
        "muscle_node_first": np.asarray([i.node_a for i in infos], dtype=np.int32).reshape(-1),
        "muscle_node_last": np.asarray([i.node_b for i in infos], dtype=np.int32).reshape(-1),
        "spring_elem_a": np.asarray([elem_start[s.rod_a] + s.element_a for s in springs], dtype=np.int32).reshape(-1),
        "spring_elem_b": np.asarray([elem_start[s.rod_b] + s.element_b for s in springs], dtype=np.int32).reshape(-1),
        "spring_stiffness": np.asarray([s.stiffness for s in springs], dtype=np.float64).reshape(-1),
        "spring_damping": np.asarray([s.damping for s in springs], dtype=np.float64).reshape(-1),
        "spring_rest_rotation": np.asarray([s.rest_rotation for s in springs], dtype=np.float64).reshape(-1, 3, 3),
    }
    owners = [(int(n), 2 * p) for p, n in enumerate(out["pair_node_a"])]
    owners += [(int(n), 2 * p + 1) for p, n in enumerate(out["pair_node_b"])]
    out["node_pair_offsets"], out["node_pair_items"] = _csr(node_count, sorted(owners, key=lambda o: (o[0], o[1])))
    owners = [(int(j), 2 * s) for s, j in enumerate(out["spring_elem_a"])]
    owners += [(int(j), 2 * s + 1) for s, j in enumerate(out["spring_elem_b"])]
    out["elem_spring_offsets"], out["elem_spring_items"] = _csr(element_count, sorted(owners))
    return out, infos
