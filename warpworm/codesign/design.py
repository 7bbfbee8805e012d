"""Pruned designs: a worm that has only some of the full worm's muscles.

A design is a list of the full worm's muscle indices to keep. :func:`pruned_config` turns it into
a :class:`~warpworm.worm.LatticeWormConfig` whose ``muscle_pairs`` hold only those muscles' two
junctions (in index order, so muscle j of the pruned worm is the j-th kept muscle); the structure,
the junctions, the targets and every other parameter stay the full worm's.

:func:`write_design` writes the config as a TOML file in the format of
``assets/lattice_worm.toml`` -- every entry ``{ value, unit, source, note }``, the layout as
``[[junction_a, junction_b], ...]`` -- that :meth:`LatticeWormConfig.from_toml` and so
``build_lattice_worm`` read back unchanged, followed by a ``[fabrication]`` table (which the
loader skips): per kept muscle its index in the design and in the full worm, its level, its two
junctions and their rest positions, its midpoint and rest length in metres, and its score.
:func:`read_design` reads both and checks that they agree.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..worm import LatticeWorm, LatticeWormConfig, asset_path, build_lattice_worm, toml_field_name


@dataclass
class Design:
    """One set of muscles to build: its name, the kept full-worm muscle indices and where it came from."""

    name: str
    muscles: list[int]
    """Kept muscles, indices of the full worm, ascending."""
    kind: str
    """'ranked' (a corner's top k), 'overall' (the top k over all corners), 'random' or 'full'."""
    corner: int | None = None
    """The corner whose ranking chose it ('ranked' only)."""
    subset: int | None = None
    """The random subset's number ('random' only)."""

    @property
    def k(self) -> int:
        return len(self.muscles)


def check_muscles(muscles, total: int) -> list[int]:
    """``muscles`` as a sorted list of distinct integer indices in 0..total-1 (ValueError otherwise)."""
    out = []
    for m in muscles:
        if isinstance(m, (bool, np.bool_)) or not isinstance(m, (int, np.integer)):
            raise ValueError(f"muscle indices must be integers, got {m!r}")
        if not 0 <= m < total:
            raise ValueError(f"muscle index {m} is not a muscle of the worm (valid: 0..{total - 1})")
        out.append(int(m))
    if len(set(out)) != len(out):
        raise ValueError(f"muscle indices repeat: {sorted(out)}")
    if not out:
        raise ValueError("a design needs at least one muscle")
    return sorted(out)


def base_pairs(config: LatticeWormConfig) -> tuple[tuple[int, int], ...]:
    """The full worm's muscle layout: its ``muscle_pairs``, or the ring layout."""
    return config.muscle_pairs if config.muscle_pairs is not None else config.ring_pairs()


def pruned_config(config: LatticeWormConfig, muscles) -> LatticeWormConfig:
    """``config`` with only the muscles ``muscles`` (indices into its layout), in index order."""
    pairs = base_pairs(config)
    keep = check_muscles(muscles, len(pairs))
    return config.replace(muscle_pairs=tuple(pairs[i] for i in keep))


def fabrication_list(full_worm: LatticeWorm, muscles, scores=None) -> list[dict]:
    """Per kept muscle (design order): its index in the design and in the full worm, its level
    (-1: its junctions lie on different levels), its two junctions, their rest positions, its
    midpoint and rest length [m] (to the nanometre), and its score (``scores[index]`` where given)."""
    keep = check_muscles(muscles, full_worm.muscle_count)
    rows = []
    for j, i in enumerate(keep):
        m = full_worm.muscles[i]
        a = full_worm.junctions[m.junction_a].rest_position
        b = full_worm.junctions[m.junction_b].rest_position
        row = dict(
            muscle=j,
            full_index=i,
            level=int(m.level),
            junction_a=int(m.junction_a),
            junction_b=int(m.junction_b),
            position_a_m=_nm(a),
            position_b_m=_nm(b),
            midpoint_m=_nm(0.5 * (a + b)),
            length_m=_nm([np.linalg.norm(b - a)])[0],
        )
        if scores is not None:
            row["score_pa"] = float(scores[i])
        rows.append(row)
    return rows


def _nm(values) -> list[float]:
    """Lengths [m] rounded to the nanometre (no -0.0)."""
    return [round(float(v), 9) + 0.0 for v in values]


def _toml_value(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"cannot write the non-finite number {v} to a design file")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")


def _entry(key: str, value, unit: str, source: str, note: str) -> str:
    parts = [f"value = {_toml_value(value)}", f"unit = {_toml_value(unit)}", f"source = {_toml_value(source)}"]
    if note:
        parts.append(f"note = {_toml_value(note)}")
    return f"{key} = {{ " + ", ".join(parts) + " }"


_CRAWL_FIELDS = {
    "lying": ("pose", "lying"),
    "ground": ("ground", "plane"),
    "ground_stiffness": ("ground", "stiffness"),
    "ground_damping": ("ground", "damping"),
    "ground_kinetic_friction": ("ground", "kinetic_friction"),
    "ground_static_friction": ("ground", "static_friction"),
    "ground_slip_velocity_tol": ("ground", "slip_velocity_tol"),
    "ground_friction_heading": ("ground", "friction_heading"),
    "settle_time": ("pose", "settle_time"),
}
"""The crawler's config fields: (TOML table, key), as ``assets/lattice_worm_crawl.toml`` writes them."""


def config_toml(config: LatticeWormConfig, *, header: str = "", layout_note: str = "") -> str:
    """``config`` as TOML in the format of ``assets/lattice_worm.toml``: the bundled file's tables
    and entries in its order, each ``{ value, unit, source, note }`` (unit, source and note from
    ``config.sources``), then any field the bundled file leaves out (``clamp_base``)."""
    with open(asset_path("lattice_worm.toml"), "rb") as f:
        template = tomllib.load(f)
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    written = {"sources"}
    for section, entries in template.items():
        if section == "fabrication":
            continue
        lines += ["", f"[{section}]"]
        for key, entry in entries.items():
            name = toml_field_name(section, key)
            value = getattr(config, name)
            unit, source, note = config.sources.get(
                name, (entry.get("unit", ""), entry.get("source", ""), entry.get("note", ""))
            )
            if name == "muscle_pairs":
                value = "ring" if value is None else [list(p) for p in value]
                if layout_note:
                    source, note = "ours", layout_note
            lines.append(_entry(key, value, unit, source, note))
            written.add(name)
        if section == "geometry":
            lines.append(
                _entry("clamp_base", config.clamp_base, "-", "ours", "clamp every helix's base node and element")
            )
            written.add("clamp_base")
    # the crawler's fields (assets/lattice_worm_crawl.toml's [pose], [ground] and settle_time), written
    # only where they differ from the upright worm's defaults, so a reach design's file is unchanged
    extra = {}
    for f in fields(config):
        if f.name in written or f.name not in _CRAWL_FIELDS:
            continue
        written.add(f.name)
        if getattr(config, f.name) != f.default:
            extra.setdefault(_CRAWL_FIELDS[f.name][0], []).append(f.name)
    for section, names in extra.items():
        lines += ["", f"[{section}]"]
        for name in names:
            unit, source, note = config.sources.get(name, ("", "ours", ""))
            lines.append(_entry(_CRAWL_FIELDS[name][1], getattr(config, name), unit, source, note))
    left = {f.name for f in fields(config)} - written
    if left:
        raise ValueError(f"config fields with no place in the TOML layout: {sorted(left)}")
    return "\n".join(lines) + "\n"


def write_design(
    path: str | Path,
    base: LatticeWormConfig,
    design: Design,
    full_worm: LatticeWorm | None = None,
    *,
    scores=None,
    header: str = "",
) -> Path:
    """Write ``design`` (muscles of the ``base`` worm) as a config TOML plus its ``[fabrication]``
    parts list (see the module docstring); returns the path."""
    path = Path(path)
    full_worm = full_worm or build_lattice_worm(base)
    cfg = pruned_config(base, design.muscles)
    note = (
        f"pruned design {design.name}: muscles {', '.join(str(i) for i in design.muscles)} of the "
        f"{len(base_pairs(base))}-muscle layout ([fabrication] below lists them with positions)"
    )
    text = config_toml(cfg, header=header or f"warpworm design {design.name}: {design.k} muscles", layout_note=note)
    rows = fabrication_list(full_worm, design.muscles, scores)
    fab = [
        "",
        "# The parts list of this design, for the fabricator (build_lattice_worm reads [muscle] layout, not this).",
        "# Positions are rest positions in metres, axis +z, base at z = 0; junction m*H + i lies on level m.",
        "[fabrication]",
        f"design = {_toml_value(design.name)}",
        f"kind = {_toml_value(design.kind)}",
        f"muscles = {design.k}",
        f"full_worm_muscles = {len(base_pairs(base))}",
        f"full_indices = {_toml_value(design.muscles)}",
    ]
    if design.corner is not None:
        fab.append(f"corner = {design.corner}")
    for row in rows:
        fab += ["", "[[fabrication.muscle]]"] + [f"{k} = {_toml_value(v)}" for k, v in row.items()]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text + "\n".join(fab) + "\n")
    return path


def read_design(path: str | Path) -> tuple[LatticeWormConfig, list[dict]]:
    """A design file's config and its parts list; ValueError if the two disagree."""
    cfg = LatticeWormConfig.from_toml(path)
    with open(path, "rb") as f:
        raw = tomllib.load(f)
    rows = raw.get("fabrication", {}).get("muscle", [])
    pairs = [tuple(p) for p in (cfg.muscle_pairs or cfg.ring_pairs())]
    listed = [(r["junction_a"], r["junction_b"]) for r in rows]
    if listed != pairs:
        raise ValueError(
            f"{path}: the [fabrication] list ({len(listed)} muscles) does not match the layout ({len(pairs)} muscles)"
        )
    return cfg, rows


__all__ = [
    "Design",
    "base_pairs",
    "check_muscles",
    "config_toml",
    "fabrication_list",
    "pruned_config",
    "read_design",
    "write_design",
]
