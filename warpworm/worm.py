"""The parametric lattice worm: 2H helices, braided into a cylinder, with
junction springs at every crossing and ring muscles between neighbouring junctions.

Defaults come from ``assets/lattice_worm.toml`` (the paper's Table 1 plus our geometry); every
value can be overridden::

    worm = build_lattice_worm(num_worlds=16, device="cuda:0", dtype="float32", height=0.12)
    state, control = worm.model.state(), worm.model.control()
    control.set_activations(np.ones((16, worm.muscle_count)))
    worm.solver().advance(state, control, worm.config.episode_duration)
    print(worm.terminus(state) - worm.rest_terminus)

Geometry (axis +z, base at z = 0; H = helices_per_hand, t = turns, h = height, R = diameter/2):

- right helix i: theta = 2 pi i / H + 2 pi t z / h;  left helix i: theta = 2 pi i / H - 2 pi t z / h;
- they cross at L = 2 t H + 1 levels z_m = m h / (L - 1); at level m right helix i meets left
  helix (i + m) mod H at theta = 2 pi i / H + pi m / H: junction ``m H + i``. Helix nodes sit
  exactly on the crossings (node index ceil(m N / (L - 1)) at level m, N elements per helix);
- a junction is a spring joint between the right and the left helix node (k, nu);
- ring muscle ``m H + i`` is a straight rod along the chord from junction (m, i) to junction
  (m, i + 1 mod H); each end is spring-attached (k, nu) to that junction's right-helix node;
- the base (level 0) node and element of every helix are clamped;
- the terminus is the centroid of the top-level junctions (each the mean of its two nodes);
- directors: d3 along each element, d1 the outward radial direction (projected), so rotating
  the worm by 2 pi / H maps it onto itself, frames included.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .builder import RodAssemblyBuilder
from .model import Model, State
from .solver import RodSolver

_ASSET = "lattice_worm.toml"


def asset_path(name: str) -> Path:
    """Path of a bundled asset: ``warpworm/assets`` in a wheel, ``assets/`` in a checkout."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "assets" / name, here.parent / "assets" / name):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"asset {name!r} not found beside {here}")


_SECTION_PREFIXES = {
    "structure": "structure_",
    "muscle": "muscle_",
    "targets": "target_",
    "connections": "connection_",
    "ground": "ground_",
}
_RENAMES = {"muscle_force_ceiling": "force_ceiling", "muscle_layout": "muscle_pairs", "ground_plane": "ground"}


def toml_field_name(section: str, key: str) -> str:
    """The :class:`LatticeWormConfig` field of entry ``key`` of TOML table ``[section]``
    (``[muscle] force_ceiling`` -> ``force_ceiling``, ``[structure] radius`` -> ``structure_radius``)."""
    name = _SECTION_PREFIXES.get(section, "") + key
    return _RENAMES.get(name, name)


@dataclass(frozen=True)
class LatticeWormConfig:
    """All parameters of the lattice worm, SI units (see ``assets/lattice_worm.toml`` for the
    default of each field, its unit and whether it is the paper's or ours)."""

    helices_per_hand: int
    turns: float
    height: float
    diameter: float
    structure_elements: int
    muscle_elements: int
    structure_radius: float
    structure_youngs_modulus: float
    structure_poisson_ratio: float
    structure_density: float
    structure_damping: float
    muscle_radius: float
    muscle_youngs_modulus: float
    muscle_poisson_ratio: float
    muscle_density: float
    muscle_damping: float
    force_ceiling: float
    connection_stiffness: float
    connection_damping: float
    force_ceiling_cap: float
    strain_coefficient: float
    force_coefficient: float
    gravity: tuple[float, float, float]
    target_half_width_x: float
    target_half_width_y: float
    target_z_near: float
    target_z_far: float
    dt: float
    episode_duration: float
    muscle_pairs: tuple[tuple[int, int], ...] | None = None
    """Explicit muscle layout as (junction_a, junction_b) pairs; None = the ring layout."""
    clamp_base: bool = True
    """Clamp every helix's base node and element (False: a free-floating worm)."""
    atrophy_rate: float = 1.0e-4
    """Atrophy from disuse, when switched on: fraction of an unused muscle's ceiling lost per episode."""
    atrophy_floor: float = 0.5
    """Atrophy from disuse, when switched on: the lowest ceiling it leads to [x lambda_0]."""
    fatigue_time: float = 10.0
    """Muscle fatigue, when switched on: tau_f [s], a fully active muscle's capacity decays as exp(-t / tau_f)."""
    recovery_time: float = 3.333
    """Muscle fatigue, when switched on: tau_r [s], a resting muscle recovers as 1 - (1 - f) exp(-t / tau_r)."""
    rest_interval: float = 1.0
    """Muscle fatigue, when switched on: the rest between two episodes of the task [s]."""
    lying: bool = False
    """Lay the worm on its side: its axis along +x (the heading), up +z, its lowest helix surface
    touching z = 0 (False: upright, axis +z, the reach task's)."""
    ground: bool = False
    """A ground plane z = 0 (normal +z) under every rod, with the ``ground_*`` contact and friction
    below (PyElastica's ``RodPlaneContactWithAnisotropicFriction``)."""
    ground_stiffness: float = 1.0
    """The plane's contact stiffness k [N/m] (per element, on its penetration)."""
    ground_damping: float = 0.0
    """The plane's contact damping nu [N s/m] (per element, on its velocity into the plane)."""
    ground_kinetic_friction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Kinetic friction coefficients (forward, backward, sideways)."""
    ground_static_friction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Static friction coefficients (forward, backward, sideways)."""
    ground_slip_velocity_tol: float = 1.0e-6
    """Slip speed below which friction fades into its static part [m/s]."""
    settle_time: float = 0.0
    """Time the worm settles under gravity at zero activation before its episodes start [s]
    (:func:`warpworm.crawl.settled_pose`; 0: episodes start from the rest shape)."""
    ground_friction_heading: bool = True
    """Take forward/backward along the worm's heading (+x when lying) instead of each element's
    tangent (:meth:`~warpworm.RodAssemblyBuilder.add_ground_plane`'s ``heading``)."""
    sources: dict = field(default_factory=dict, compare=False, repr=False)
    """Per field: (unit, source, note) as read from the TOML file."""

    # ------------------------------------------------------------ construction
    @classmethod
    def from_toml(cls, path: str | Path | None = None) -> "LatticeWormConfig":
        """Read a config file (default: the bundled ``lattice_worm.toml``). A ``[fabrication]``
        table (the parts list that ``warpworm codesign`` writes beside the layout) is not read."""
        path = Path(path) if path is not None else asset_path(_ASSET)
        with open(path, "rb") as f:
            raw = tomllib.load(f)
        values, sources = {}, {}
        for section, entries in raw.items():
            if section == "fabrication":
                continue  # a pruned design's parts list (warpworm.codesign), for the fabricator; the layout builds
            if not isinstance(entries, dict):
                raise ValueError(f"{path}: {section} must be a table ([{section}] with entries), got {entries!r}")
            for key, entry in entries.items():
                name = toml_field_name(section, key)
                if not isinstance(entry, dict) or "value" not in entry:
                    raise ValueError(f"{path}: [{section}] {key} must be {{ value = ..., unit = ..., source = ... }}")
                values[name] = entry["value"]
                sources[name] = (entry.get("unit", ""), entry.get("source", ""), entry.get("note", ""))
        if values.get("muscle_pairs") == "ring":
            values["muscle_pairs"] = None
        known = {f.name for f in dataclasses.fields(cls)} - {"sources"}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"{path}: unknown config fields {sorted(unknown)}")
        optional = {
            "muscle_pairs",
            "clamp_base",
            "atrophy_rate",
            "atrophy_floor",
            "fatigue_time",
            "recovery_time",
            "rest_interval",
            "lying",
            "ground",
            "ground_stiffness",
            "ground_damping",
            "ground_kinetic_friction",
            "ground_static_friction",
            "ground_slip_velocity_tol",
            "ground_friction_heading",
            "settle_time",
        }
        missing = known - set(values) - optional
        if missing:
            raise ValueError(f"{path}: missing config fields {sorted(missing)}")
        return cls(**_normalise(values), sources=sources).validated()

    def replace(self, **overrides) -> "LatticeWormConfig":
        """A copy with some fields changed (validated); unknown names raise ValueError."""
        known = {f.name for f in dataclasses.fields(self)} - {"sources"}
        unknown = set(overrides) - known
        if unknown:
            raise ValueError(f"unknown LatticeWormConfig fields {sorted(unknown)}; known: {sorted(known)}")
        return dataclasses.replace(self, **_normalise(overrides)).validated()

    # -------------------------------------------------------------- derived
    @property
    def levels(self) -> int:
        """Number of junction levels, 2 t H + 1 (7 for the paper's worm)."""
        return int(round(2.0 * self.turns * self.helices_per_hand)) + 1

    @property
    def junction_count(self) -> int:
        return self.levels * self.helices_per_hand

    @property
    def level_nodes(self) -> list[int]:
        """Helix node index of each level: ceil(m N / (L - 1))."""
        n, s = self.structure_elements, self.levels - 1
        return [-(-m * n // s) for m in range(self.levels)]

    def ring_pairs(self) -> tuple[tuple[int, int], ...]:
        """The default layout: muscle m H + i from junction (m, i) to (m, i + 1 mod H)."""
        H = self.helices_per_hand
        return tuple((m * H + i, m * H + (i + 1) % H) for m in range(self.levels) for i in range(H))

    def validated(self) -> "LatticeWormConfig":
        """Raise ValueError naming the first non-physical field; return self."""
        positive = (
            "turns",
            "height",
            "diameter",
            "structure_radius",
            "structure_youngs_modulus",
            "structure_density",
            "muscle_radius",
            "muscle_youngs_modulus",
            "muscle_density",
            "connection_stiffness",
            "dt",
            "episode_duration",
            "force_ceiling_cap",
            "fatigue_time",
            "recovery_time",
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        non_negative = (
            "structure_damping",
            "muscle_damping",
            "force_ceiling",
            "connection_damping",
            "strain_coefficient",
            "force_coefficient",
            "target_half_width_x",
            "target_half_width_y",
            "target_z_near",
            "target_z_far",
            "rest_interval",
            "settle_time",
        )
        for name in non_negative:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0 and finite, got {v!r}")
        for name in ("structure_poisson_ratio", "muscle_poisson_ratio"):
            v = getattr(self, name)
            if not -1.0 < v <= 0.5:
                raise ValueError(f"{name} must lie in (-1, 0.5], got {v!r}")
        for name in ("helices_per_hand", "structure_elements", "muscle_elements"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if self.helices_per_hand < 2:
            raise ValueError(f"helices_per_hand must be >= 2, got {self.helices_per_hand}")
        crossings = 2.0 * self.turns * self.helices_per_hand
        if abs(crossings - round(crossings)) > 1e-9:
            raise ValueError(f"turns: 2 * turns * helices_per_hand must be an integer (crossings), got {crossings}")
        if self.structure_elements < self.levels - 1:
            raise ValueError(f"structure_elements must be >= {self.levels - 1} (one per segment between levels)")
        if 2 * self.structure_radius >= self.diameter:
            raise ValueError("structure_radius must be smaller than the worm's radius (diameter / 2)")
        for name in ("ground_stiffness", "ground_damping"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0 and finite, got {v!r}")
        if not (math.isfinite(self.ground_slip_velocity_tol) and self.ground_slip_velocity_tol > 0):
            tol = self.ground_slip_velocity_tol
            raise ValueError(f"ground_slip_velocity_tol must be a positive speed [m/s], got {tol!r}")
        for name in ("ground_kinetic_friction", "ground_static_friction"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(m) and m >= 0 for m in v):
                raise ValueError(f"{name} must be three coefficients >= 0 (forward, backward, sideways), got {v!r}")
        if self.ground and not self.lying:
            raise ValueError("ground needs lying = true: the plane z = 0 lies under the worm on its side")
        if len(self.gravity) != 3 or not all(math.isfinite(g) for g in self.gravity):
            raise ValueError(f"gravity must be three finite numbers [m/s^2], got {self.gravity!r}")
        if self.muscle_pairs is not None:
            J = self.junction_count
            for k, pair in enumerate(self.muscle_pairs):
                if len(pair) != 2 or not all(isinstance(j, int) for j in pair):
                    raise ValueError(f"muscle_pairs[{k}] must be two junction indices, got {pair!r}")
                if not all(0 <= j < J for j in pair):
                    raise ValueError(f"muscle_pairs[{k}] = {pair!r} names a missing junction (valid: 0..{J - 1})")
                if pair[0] == pair[1]:
                    raise ValueError(f"muscle_pairs[{k}] = {pair!r} joins a junction to itself")
        return self


def _normalise(values: dict) -> dict:
    out = dict(values)
    for name in ("helices_per_hand", "structure_elements", "muscle_elements"):
        if name in out and isinstance(out[name], float) and out[name].is_integer():
            out[name] = int(out[name])
    for name in ("gravity", "ground_kinetic_friction", "ground_static_friction"):
        if name in out:
            out[name] = tuple(float(g) for g in out[name])
    if out.get("muscle_pairs") is not None:
        out["muscle_pairs"] = tuple(tuple(p) for p in out["muscle_pairs"])
    for name, v in list(out.items()):
        if (
            isinstance(v, int)
            and not isinstance(v, bool)
            and name not in ("helices_per_hand", "structure_elements", "muscle_elements")
        ):
            out[name] = float(v)
    return out


@dataclass(frozen=True)
class Junction:
    """A crossing of a right and a left helix, joined by a spring."""

    index: int
    level: int
    position_index: int
    """i: the right helix that passes through it."""
    right_node: int
    left_node: int
    """Per-world node indices of the two helix nodes."""
    rest_position: np.ndarray


@dataclass(frozen=True)
class Muscle:
    """A muscle of the worm: its index, level, place in the ring and end junctions."""

    index: int
    level: int
    position_index: int
    junction_a: int
    junction_b: int
    rod: int


@dataclass
class LatticeWorm:
    """A built lattice worm: its Model plus the structure's named parts."""

    config: LatticeWormConfig
    model: Model
    junctions: list[Junction]
    muscles: list[Muscle]
    helix_rods: list[int]
    terminus_junctions: list[int]
    rest_terminus: np.ndarray
    targets: np.ndarray
    """The 8 target corners [m], ``(8, 3)``; row c - 1 is corner c."""

    @property
    def muscle_count(self) -> int:
        return len(self.muscles)

    def solver(self, dt: float | None = None, **kwargs) -> RodSolver:
        """A solver with the config's dt (or ``dt`` [s]); ``kwargs`` go to :class:`RodSolver`."""
        return RodSolver(self.model, dt=self.config.dt if dt is None else dt, **kwargs)

    def junction_points(self, points: np.ndarray) -> np.ndarray:
        """Junction values (mean of each junction's two helix nodes) from per-node values
        ``(..., nodes, 3)`` -- positions [m] or velocities [m/s] -- as ``(..., junctions, 3)``."""
        p = np.asarray(points, dtype=np.float64)
        a, b = self.junction_nodes
        return 0.5 * (p[..., a, :] + p[..., b, :])

    def terminus_point(self, positions: np.ndarray) -> np.ndarray:
        """Terminus (centroid of the top junctions) from node positions ``(..., nodes, 3)`` [m]."""
        return self.junction_points(positions)[..., self.terminus_junctions, :].mean(axis=-2)

    @functools.cached_property
    def junction_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-world node indices of each junction's right- and left-helix node, two ``(J,)`` arrays."""
        return (
            np.array([j.right_node for j in self.junctions], dtype=np.int32),
            np.array([j.left_node for j in self.junctions], dtype=np.int32),
        )

    def junction_positions(self, state: State) -> np.ndarray:
        """Junction positions, ``(W, junctions, 3)`` [m]."""
        return self.junction_points(state.positions())

    def junction_velocities(self, state: State) -> np.ndarray:
        """Junction velocities, ``(W, junctions, 3)`` [m/s]."""
        return self.junction_points(state.velocities())

    def terminus(self, state: State) -> np.ndarray:
        """Terminus (centroid of the top junctions) of every world, ``(W, 3)`` [m]."""
        return self.terminus_point(state.positions())


def named_activation(worm: LatticeWorm, name: str, rng=None) -> np.ndarray:
    """An activation pattern ``(muscles,)`` by name: ``all`` (every muscle at 1), ``none``,
    ``side`` (muscles whose midpoint has x > 0), ``level:M`` (the muscles of level M),
    ``muscle:K`` (muscle K alone), ``random`` (uniform in [0, 1]), or a number in [0, 1] for all."""
    M = worm.muscle_count
    if name == "all":
        return np.ones(M)
    if name == "none":
        return np.zeros(M)
    if name == "side":
        mid = np.array(
            [
                worm.junctions[m.junction_a].rest_position[0] + worm.junctions[m.junction_b].rest_position[0]
                for m in worm.muscles
            ]
        )
        return (mid > 1e-9).astype(float)
    if name == "random":
        return (rng or np.random.default_rng()).uniform(0.0, 1.0, M)
    kind, _, arg = name.partition(":")
    if kind in ("level", "muscle") and arg.isdigit():
        k = int(arg)
        if kind == "level":
            if not 0 <= k < worm.config.levels:
                raise ValueError(f"activation {name!r}: levels are 0..{worm.config.levels - 1}")
            return np.array([float(m.level == k) for m in worm.muscles])
        if not 0 <= k < M:
            raise ValueError(f"activation {name!r}: muscles are 0..{M - 1}")
        return np.eye(M)[k]
    try:
        value = float(name)
    except ValueError:
        raise ValueError(
            f"unknown activation pattern {name!r} (all, none, side, level:M, muscle:K, random, or a number in [0, 1])"
        ) from None
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"activation {name!r} must lie in [0, 1]")
    return np.full(M, value)


def _radial_directors(nodes: np.ndarray) -> np.ndarray:
    """Rows d1 (outward radial, projected), d2 = d3 x d1, d3 (tangent) for each element."""
    seg = np.diff(nodes, axis=0)
    d3 = seg / np.linalg.norm(seg, axis=1, keepdims=True)
    mid = 0.5 * (nodes[1:] + nodes[:-1])
    radial = np.stack([mid[:, 0], mid[:, 1], np.zeros(len(mid))], axis=1)
    d1 = radial - np.sum(radial * d3, axis=1, keepdims=True) * d3
    axial = np.linalg.norm(d1, axis=1) < 1e-9 * np.linalg.norm(nodes, axis=1).max()
    if np.any(axial):  # an element on (or pointing at) the axis: take d1 from +z instead
        up = np.array([0.0, 0.0, 1.0])
        d1[axial] = up - (d3[axial] @ up)[:, None] * d3[axial]
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    return np.stack([d1, np.cross(d3, d1), d3], axis=1)


LYING_ROTATION = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
"""The rotation that lays the worm on its side (``lying``): its axis +z onto +x, its x onto -z."""
LYING_HEADING = np.array([1.0, 0.0, 0.0])
"""The lying worm's heading (its axis, base to top) [lab]."""


def worm_pose(config: LatticeWormConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(R, offset)``: a point p of the worm as built (axis +z, base at z = 0) sits at
    ``R p + offset`` [m]. Upright: the identity. Lying: :data:`LYING_ROTATION`, lifted so that the
    lowest helix surface touches z = 0."""
    if not config.lying:
        return np.eye(3), np.zeros(3)
    return LYING_ROTATION, np.array([0.0, 0.0, 0.5 * config.diameter + config.structure_radius])


def lattice_worm_builder(config: LatticeWormConfig) -> tuple[RodAssemblyBuilder, dict]:
    """A builder holding the worm described by ``config``, and the parts' bookkeeping."""
    c = config
    rotation, offset = worm_pose(c)
    H, L, N = c.helices_per_hand, c.levels, c.structure_elements
    R, h = 0.5 * c.diameter, c.height
    level_node = c.level_nodes
    # node heights: uniform within each segment between levels, exactly on the crossings
    z = np.concatenate(
        [
            np.linspace(m * h / (L - 1), (m + 1) * h / (L - 1), level_node[m + 1] - level_node[m] + 1)[:-1]
            for m in range(L - 1)
        ]
        + [np.array([h])]
    )
    b = RodAssemblyBuilder()
    b.set_gravity(c.gravity)
    structure = dict(
        radius=c.structure_radius,
        density=c.structure_density,
        youngs_modulus=c.structure_youngs_modulus,
        poisson_ratio=c.structure_poisson_ratio,
        damping=c.structure_damping,
    )
    right, left, nodes = [], [], {}
    for hand, rods in ((True, right), (False, left)):
        for i in range(H):
            x0 = _helix(R, h, c.turns, N, hand, 2.0 * np.pi * i / H, z)
            x = x0 @ rotation.T + offset
            directors = _radial_directors(x0) @ rotation.T
            rod = b.add_rod(x, directors=directors, name=f"{'right' if hand else 'left'}{i}", **structure)
            if c.clamp_base:
                b.clamp_end(rod, 0)
            rods.append(rod)
            nodes[rod] = x
    junctions = []
    for m in range(L):
        n = level_node[m]
        for i in range(H):
            jr, jl = right[i], left[(i + m) % H]
            b.add_joint(jr, n, jl, n, stiffness=c.connection_stiffness, damping=c.connection_damping)
            pos = 0.5 * (nodes[jr][n] + nodes[jl][n])
            junctions.append(
                dict(index=m * H + i, level=m, position_index=i, right_rod=jr, left_rod=jl, node=n, rest_position=pos)
            )
    pairs = c.muscle_pairs if c.muscle_pairs is not None else c.ring_pairs()
    muscles = []
    for k, (ja, jb) in enumerate(pairs):
        A, B = junctions[ja], junctions[jb]
        xa, xb = A["rest_position"], B["rest_position"]
        if np.linalg.norm(xb - xa) <= 2 * c.muscle_radius:
            raise ValueError(f"muscle_pairs[{k}] = {(ja, jb)}: the junctions are too close for a muscle")
        s = np.linspace(0.0, 1.0, c.muscle_elements + 1)[:, None]
        x = xa[None, :] * (1.0 - s) + xb[None, :] * s
        x0 = (x - offset) @ rotation  # the chord in the worm's own frame, for its radial directors
        rod = b.add_rod(
            x,
            directors=_radial_directors(x0) @ rotation.T,
            radius=c.muscle_radius,
            density=c.muscle_density,
            youngs_modulus=c.muscle_youngs_modulus,
            poisson_ratio=c.muscle_poisson_ratio,
            damping=c.muscle_damping,
            name=f"muscle{k}",
        )
        b.add_muscle(rod, force_ceiling=c.force_ceiling)
        b.add_joint(rod, 0, A["right_rod"], A["node"], stiffness=c.connection_stiffness, damping=c.connection_damping)
        b.add_joint(rod, -1, B["right_rod"], B["node"], stiffness=c.connection_stiffness, damping=c.connection_damping)
        same_level = A["level"] if A["level"] == B["level"] else -1
        muscles.append(
            dict(index=k, level=same_level, position_index=A["position_index"], junction_a=ja, junction_b=jb, rod=rod)
        )
    if c.ground:
        b.add_ground_plane(
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            stiffness=c.ground_stiffness,
            damping=c.ground_damping,
            kinetic_friction=c.ground_kinetic_friction,
            static_friction=c.ground_static_friction,
            slip_velocity_tol=c.ground_slip_velocity_tol,
            heading=LYING_HEADING if c.ground_friction_heading else None,
        )
    return b, dict(right=right, left=left, junctions=junctions, muscles=muscles)


def _helix(R, h, turns, N, right_handed, phase, z):
    from .geometry import helix_nodes

    return helix_nodes(R, h, turns, N, right_handed=right_handed, phase=phase, z=z)


def build_lattice_worm(
    config: LatticeWormConfig | None = None, *, num_worlds: int = 1, device: str = "cpu", dtype="float32", **overrides
) -> LatticeWorm:
    """Build the lattice worm (``config`` or the bundled default, with ``overrides`` applied)
    replicated over ``num_worlds`` worlds on ``device`` in ``dtype``."""
    config = config or LatticeWormConfig.from_toml()
    if overrides:
        config = config.replace(**overrides)
    b, parts = lattice_worm_builder(config)
    model = b.finalize(num_worlds=num_worlds, device=device, dtype=dtype)
    rods = model.rods
    junctions = [
        Junction(
            j["index"],
            j["level"],
            j["position_index"],
            rods[j["right_rod"]].node_start + j["node"],
            rods[j["left_rod"]].node_start + j["node"],
            j["rest_position"],
        )
        for j in parts["junctions"]
    ]
    muscles = [Muscle(**m) for m in parts["muscles"]]
    top = [j.index for j in junctions if j.level == config.levels - 1]
    rest_terminus = np.mean([junctions[j].rest_position for j in top], axis=0)
    return LatticeWorm(
        config,
        model,
        junctions,
        muscles,
        parts["right"] + parts["left"],
        top,
        rest_terminus,
        target_corners(config, rest_terminus),
    )


def target_corners(config: LatticeWormConfig, rest_terminus: np.ndarray) -> np.ndarray:
    """The 8 targets [m], ``(8, 3)``: corners of the box x, y in {-wx, +wx} x {-wy, +wy},
    z in {z_near, z_far} above the rest terminus. Corners 1-4 lie on the far face (z_far),
    5-8 on the near face; both faces are numbered counter-clockwise seen from above starting
    at (+x, +y), so corner c + 4 lies straight below corner c."""
    wx, wy = config.target_half_width_x, config.target_half_width_y
    ring = [(wx, wy), (-wx, wy), (-wx, -wy), (wx, -wy)]
    corners = [(x, y, config.target_z_far) for x, y in ring] + [(x, y, config.target_z_near) for x, y in ring]
    return np.asarray(rest_terminus)[None, :] + np.asarray(corners)


__all__ = [
    "Junction",
    "LatticeWorm",
    "LatticeWormConfig",
    "Muscle",
    "asset_path",
    "build_lattice_worm",
    "lattice_worm_builder",
    "named_activation",
    "target_corners",
]
