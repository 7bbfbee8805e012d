"""The model's arrays, each declared once (:data:`MODEL_ARRAYS`), and the three ``@wp.struct`` kernel
arguments derived from that declaration, one per part of the model.

Every world shares them (they are indexed per world's node/element/pair, see :mod:`.rod`), and every
substep kernel reads them, so they travel as three arguments instead of ~40:

- ``RodArrays``    -- nodes, elements, Voronoi points and rods: topology, rest values, stiffness,
  inertia, mass, clamps; and the analytic damping factors of the solver's dt.
- ``PairArrays``   -- node pairs (spring-damper joints, muscle tension) and muscles, with the
  per-node list of the pairs acting on each node, and the fatigue law's constants.
- ``SpringArrays`` -- element pairs (rotational springs), with the per-element list.

An entry of :data:`MODEL_ARRAYS` names the array once for every room: the attribute of
:attr:`warpworm.Model.host` (NumPy, float64 / int32) and :attr:`warpworm.Model.arrays` (Warp, the
model's precision), and the field of its kernel struct. The builder packs and uploads by it
(:mod:`warpworm.builder`), the solver fills the structs by it (:func:`warpworm.solver.pack_model_arrays`).
"""

import functools
from dataclasses import dataclass
from types import SimpleNamespace

import warp as wp

from .linalg import linalg_funcs


@dataclass(frozen=True)
class ModelArray:
    """One array (or scalar) of the model.

    ``kind``: ``"int32"``, ``"scalar"`` (the model's float), ``"vec3"`` or ``"mat33"``; ``length``:
    what it is indexed by (``"nodes"``, ``"elements"``, ``"voronoi"``, ``"rods"``, ``"pairs"``,
    ``"muscles"``, ``"springs"``, ``"nodes + 1"``, ``"2 pairs"``, ...; ``""`` for a scalar); ``unit``:
    SI unit of one entry (``""``: a count, an index or dimensionless); ``struct``: the kernel struct
    holding it (``"rods"``, ``"pairs"``, ``"springs"``; None: host and device arrays only);
    ``source``: who makes it -- ``"rods"`` (the builder's rod packing), ``"derived"`` (computed
    from packed arrays at upload), ``"rest"`` (the rest strains, by the solver's own functions),
    ``"layout"`` (where each rod starts), ``"connections"`` (joints, muscles, springs:
    :mod:`warpworm.connections`), ``"solver"`` (per solver: its dt and fatigue law); ``device``:
    uploaded to :attr:`warpworm.Model.arrays` (False: host only)."""

    name: str
    kind: str
    length: str
    unit: str
    struct: str | None
    source: str
    doc: str
    device: bool = True

    @property
    def is_array(self) -> bool:
        return bool(self.length)


def _a(name, kind, length, unit, struct, source, doc, device=True) -> ModelArray:
    return ModelArray(name, kind, length, unit, struct, source, doc, device)


MODEL_ARRAYS: tuple[ModelArray, ...] = (
    # --- rods: per element, Voronoi point, node and rod (struct field order = this order)
    _a("elem_node0", "int32", "elements", "", "rods", "rods", "start node of each element (its end node is the next)"),
    _a("elem_vor_prev", "int32", "elements", "", "rods", "rods", "Voronoi point before the element, or -1"),
    _a(
        "elem_vor_next",
        "int32",
        "elements",
        "",
        "rods",
        "rods",
        "Voronoi point after the element, or -1 (last of its rod)",
    ),
    _a("vor_elem", "int32", "voronoi", "", "rods", "rods", "the element before each Voronoi point"),
    _a("rest_len", "scalar", "elements", "m", "rods", "rods", "rest length l_hat"),
    _a(
        "inv_rest_len",
        "scalar",
        "elements",
        "1/m",
        "rods",
        "derived",
        "1 / rest_len (divided in the model's precision)",
    ),
    _a("shear_diag", "vec3", "elements", "N", "rods", "rods", "diag(alpha_c G A, alpha_c G A, E A)"),
    _a("rest_sigma", "vec3", "elements", "", "rods", "rest", "shear/stretch strain of the rest shape"),
    _a("inertia_diag", "vec3", "elements", "kg m^2", "rods", "rods", "rho l_hat diag(I1, I2, I3)"),
    _a("inv_inertia_diag", "vec3", "elements", "1/(kg m^2)", "rods", "derived", "1 / inertia_diag"),
    _a("elem_clamped", "int32", "elements", "", "rods", "rods", "1: the element's frame is clamped"),
    _a("Q_rest", "mat33", "elements", "", "rods", "rods", "directors of the rest shape (rows d1, d2, d3)"),
    _a("rest_vor_len", "scalar", "voronoi", "m", "rods", "rods", "rest Voronoi length"),
    _a(
        "inv_rest_vor_len",
        "scalar",
        "voronoi",
        "1/m",
        "rods",
        "derived",
        "1 / rest_vor_len (divided in the model's precision)",
    ),
    _a("bend_diag", "vec3", "voronoi", "N m^2", "rods", "rods", "diag(E I1, E I2, G I3), length-weighted"),
    _a("rest_kappa", "vec3", "voronoi", "1/m", "rods", "rest", "curvature of the rest shape"),
    _a("node_mass", "scalar", "nodes", "kg", "rods", "rods", "lumped node mass"),
    _a(
        "inv_node_mass",
        "scalar",
        "nodes",
        "1/kg",
        "rods",
        "derived",
        "1 / node_mass (divided in the model's precision)",
    ),
    _a(
        "node_elem_next",
        "int32",
        "nodes",
        "",
        "rods",
        "derived",
        "the element the node starts, or -1 (a rod's end node)",
    ),
    _a(
        "node_elem_prev",
        "int32",
        "nodes",
        "",
        "rods",
        "derived",
        "the element the node ends, or -1 (a rod's start node)",
    ),
    _a("node_clamped", "int32", "nodes", "", "rods", "rods", "1: the node's position is clamped"),
    _a("x_rest", "vec3", "nodes", "m", "rods", "rods", "node positions of the rest shape"),
    _a("node_damp_factor", "scalar", "nodes", "", "rods", "solver", "exp(-gamma_t dt / m)"),
    _a(
        "elem_damp_rate",
        "vec3",
        "elements",
        "",
        "rods",
        "solver",
        "-gamma_r dt J^-1 (the damping factor is exp(e * rate))",
    ),
    _a(
        "torque_s",
        "scalar",
        "elements",
        "",
        "rods",
        "rods",
        "s in (0, 1] of the muscle-torque wave's sample the element carries (PyElastica's tail-to-head order)",
    ),
    _a("torque_angular_frequency", "scalar", "elements", "1/s", "rods", "rods", "2 pi / period of its rod's wave"),
    _a("torque_phase", "scalar", "elements", "rad", "rods", "rods", "phase shift of its rod's wave"),
    _a("torque_ramp_up_time", "scalar", "elements", "s", "rods", "rods", "ramp-up time of its rod's wave (1: none)"),
    _a("torque_direction", "vec3", "elements", "", "rods", "rods", "lab direction of its rod's muscle torque"),
    _a("torque_first", "int32", "elements", "", "rods", "rods", "1: the element takes +Q_j tau_j of its own sample"),
    _a("torque_next", "int32", "elements", "", "rods", "rods", "1: the element takes -Q_j tau_j+1 (next sample)"),
    _a("rod_elem_start", "int32", "rods", "", "rods", "layout", "first element of each rod"),
    _a("rod_elem_count", "int32", "rods", "", "rods", "layout", "elements of each rod"),
    _a("rod_node_start", "int32", "rods", "", "rods", "layout", "first node of each rod"),
    _a("rod_vor_start", "int32", "rods", "", "rods", "layout", "first Voronoi point of each rod"),
    # --- rods: host side of the loads and damping (no kernel struct)
    _a("elem_radius", "scalar", "elements", "m", None, "rods", "element radius"),
    _a("node_damping", "scalar", "nodes", "N s/m", None, "rods", "translational damping gamma_t", device=False),
    _a("elem_rot_damping", "scalar", "elements", "N m s", None, "rods", "rotational damping gamma_r", device=False),
    _a(
        "node_force",
        "vec3",
        "nodes",
        "N",
        None,
        "rods",
        "default constant node force, gravity included (the Control's initial value)",
        device=False,
    ),
    _a(
        "elem_couple",
        "vec3",
        "elements",
        "N m",
        None,
        "rods",
        "default constant couple, material frame (the Control's initial value)",
        device=False,
    ),
    _a(
        "torque_amplitude",
        "scalar",
        "elements",
        "N m",
        None,
        "rods",
        "muscle-torque amplitude beta(s) of the element's sample (the Control's initial value)",
        device=False,
    ),
    _a(
        "torque_wave_number",
        "scalar",
        "elements",
        "rad",
        None,
        "rods",
        "wave number of its rod's muscle torque, per unit s (the Control's initial value)",
        device=False,
    ),
    _a("elem_contact", "int32", "elements", "", None, "rods", "1: the element touches the ground plane"),
    _a("elem_volume", "scalar", "elements", "m^3", None, "rods", "pi r^2 l_hat (current radius: sqrt(V / l / pi))"),
    _a(
        "elem_friction_axis",
        "vec3",
        "elements",
        "",
        "rods",
        "rods",
        "unit lab direction of the plane friction's forward (zero: the element's own tangent, PyElastica's)",
    ),
    # --- node pairs (joints and muscle tension) and muscles
    _a("pair_node_a", "int32", "pairs", "", "pairs", "connections", "first node of each pair"),
    _a("pair_node_b", "int32", "pairs", "", "pairs", "connections", "second node of each pair"),
    _a("pair_stiffness", "scalar", "pairs", "N/m", "pairs", "connections", "joint stiffness (0: a muscle element)"),
    _a("pair_damping", "scalar", "pairs", "N s/m", "pairs", "connections", "joint damping"),
    _a("pair_rest_offset", "vec3", "pairs", "m", "pairs", "connections", "x_b - x_a at rest"),
    _a("pair_muscle", "int32", "pairs", "", "pairs", "connections", "the muscle whose tension the pair carries, or -1"),
    _a("muscle_area", "scalar", "muscles", "m^2", "pairs", "connections", "cross-section pi r^2"),
    _a("muscle_rest_length", "scalar", "muscles", "m", "pairs", "connections", "end-to-end chord at rest"),
    _a("muscle_first_pair", "int32", "muscles", "", "pairs", "connections", "the muscle's first pair"),
    _a("muscle_node_first", "int32", "muscles", "", "pairs", "connections", "the muscle's first node"),
    _a("muscle_node_last", "int32", "muscles", "", "pairs", "connections", "the muscle's last node"),
    _a(
        "node_pair_offsets",
        "int32",
        "nodes + 1",
        "",
        "pairs",
        "connections",
        "pairs acting on node n: node_pair_items[offsets[n]:offsets[n+1]]",
    ),
    _a("node_pair_items", "int32", "2 pairs", "", "pairs", "connections", "2 p (node a of pair p) or 2 p + 1 (node b)"),
    _a("fatigue_on", "int32", "", "", "pairs", "solver", "1: the tension is scaled by the muscle's capacity"),
    _a("inv_fatigue_time", "scalar", "", "1/s", "pairs", "solver", "1 / tau_f"),
    _a("inv_recovery_time", "scalar", "", "1/s", "pairs", "solver", "1 / tau_r"),
    _a("fatigue_dt", "scalar", "", "s", "pairs", "solver", "the solver's substep"),
    # --- element pairs (rotational springs)
    _a("spring_elem_a", "int32", "springs", "", "springs", "connections", "first element of each spring"),
    _a("spring_elem_b", "int32", "springs", "", "springs", "connections", "second element of each spring"),
    _a("spring_stiffness", "scalar", "springs", "N m/rad", "springs", "connections", "spring stiffness"),
    _a("spring_damping", "scalar", "springs", "N m s/rad", "springs", "connections", "spring damping"),
    _a("spring_rest_rotation", "mat33", "springs", "", "springs", "connections", "relative rotation at rest"),
    _a(
        "elem_spring_offsets",
        "int32",
        "elements + 1",
        "",
        "springs",
        "connections",
        "springs acting on element j: elem_spring_items[offsets[j]:offsets[j+1]]",
    ),
    _a(
        "elem_spring_items",
        "int32",
        "2 springs",
        "",
        "springs",
        "connections",
        "2 s (side a of spring s) or 2 s + 1 (side b)",
    ),
)
"""Every array of the model, once: name, kind, length, unit, kernel struct, who makes it."""

STRUCTS = {"rods": "RodArrays", "pairs": "PairArrays", "springs": "SpringArrays"}


def model_arrays(*, struct: str | None = None, source: str | None = None) -> tuple[ModelArray, ...]:
    """The entries of :data:`MODEL_ARRAYS` of one kernel ``struct`` and/or one ``source`` (None: any)."""
    return tuple(
        a for a in MODEL_ARRAYS if (struct is None or a.struct == struct) and (source is None or a.source == source)
    )


def warp_type(kind: str, dtype):
    """The Warp type of one entry of ``kind`` in precision ``dtype``."""
    la = linalg_funcs(dtype)
    return {"int32": wp.int32, "scalar": la.scalar, "vec3": la.vec3, "mat33": la.mat33}[kind]


@functools.cache
def model_structs(dtype) -> SimpleNamespace:
    """The three struct types for one precision (``wp.float32`` or ``wp.float64``), their fields
    those of :data:`MODEL_ARRAYS` in its order."""
    out = {}
    for key, name in STRUCTS.items():
        fields = {
            a.name: wp.array(dtype=warp_type(a.kind, dtype)) if a.is_array else warp_type(a.kind, dtype)
            for a in model_arrays(struct=key)
        }
        cls = type(
            name,
            (),
            {
                "__annotations__": fields,
                "__module__": __name__,
                "__qualname__": name,
                "__doc__": f"The model's {key} arrays (warpworm.kernels.model_arrays.MODEL_ARRAYS).",
            },
        )
        out[name] = wp.struct(cls)
    return SimpleNamespace(**out)


__all__ = ["MODEL_ARRAYS", "STRUCTS", "ModelArray", "model_arrays", "model_structs", "warp_type"]
