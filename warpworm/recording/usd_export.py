"""Write a :class:`~warpworm.recording.rollout.Trajectory` to a USD stage (``.usdc``), headless.

Stage: z-up, metres (``metersPerUnit = 1``), one time code per frame with ``timeCodesPerSecond =
1 / frame_dt`` (so time codes play back in simulated seconds), ``customLayerData["warpworm"]``
naming the run, seed, corner(s), dt and frame spacing, and the display ``layout``,
``radius_scale`` and per-worm ``offsets_m``. Prims (``w`` = worm index in the env):

- ``/World/worm_<w>``: an ``Xform`` whose one ``xformOp:translate`` is the worm's display offset
  (``layout="grid"``: side by side; ``"overlay"``: zero), also kept as the custom attribute
  ``warpworm:offset`` [m]. Every point below it is physical (simulator coordinates); the offset
  only moves the worm, and its targets, where it is drawn;
- ``/World/worm_<w>/structure``: ``BasisCurves`` (linear), one curve per helix, time-sampled
  ``points`` and ``extent``, ``widths`` = the drawn diameter (``radius_scale`` x the true one),
  ``primvars:radius`` = the true radius [m] (constant), purple ``displayColor``;
- ``/World/worm_<w>/muscles``: ``BasisCurves``, one curve per muscle, time-sampled ``points``,
  ``extent`` and per-curve ``displayColor`` (uniform primvar; white at A = 0 to red at A = 1),
  ``primvars:ceiling`` (lambda [Pa], per curve, time-sampled), ``primvars:capacity`` (f, per
  curve, time-sampled; only where the env had fatigue on), drawn ``widths`` and the true
  ``primvars:radius`` as for the structure;
- ``/World/worm_<w>/junctions``: ``Points`` (markers a little thicker than the drawn rods);
  ``/World/worm_<w>/target_<e>``: a ``Sphere`` of the success radius at episode e's target,
  visible during that episode;
- ``/World/ground_plane`` (where the worm's model has a ground plane): a one-quad ``Mesh`` in the
  plane, covering every drawn worm and target plus a margin, with ``/World/ground_plane_grid``
  (:func:`define_plane`).

Any other model's rods (:class:`~warpworm.recording.model_rollout.ModelTrajectory`) go to
:func:`write_model_usd`, which describes its stage.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..rundir.files import atomic_output
from .model_rollout import ModelTrajectory, model_radius_scale
from .plane import PLANE_LINE_RGB, PLANE_RGBA, PlaneInfo, plane_grid_lines, plane_quad, up_direction
from .rerun_export import ROD_RGB, STRUCTURE_RGB, activation_colors
from .rollout import DEFAULT_RADIUS_SCALE, Trajectory, drawn_radii, layout_offsets, radius_scales


def _extent(points: np.ndarray, pad: float):
    from pxr import Gf, Vt

    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    return Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))])


def write_usd(
    traj: Trajectory,
    path: str | Path,
    *,
    layout: str = "grid",
    spacing: float | None = None,
    radius_scale=None,
) -> Path:
    """Write ``traj`` to ``path`` (.usdc); returns the path. Written to a temporary file first.
    ``layout``, ``spacing``, ``radius_scale``: as for
    :func:`~warpworm.recording.rerun_export.write_rrd`. A
    :class:`~warpworm.recording.model_rollout.ModelTrajectory` goes to :func:`write_model_usd`.
    Where the trajectory has a ground plane it is the prim ``/World/ground_plane`` (see
    :func:`define_plane`)."""
    if isinstance(traj, ModelTrajectory):
        return write_model_usd(
            traj, path, layout=layout, spacing=spacing, radius_scale=1.0 if radius_scale is None else radius_scale
        )
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    radius_scale = DEFAULT_RADIUS_SCALE if radius_scale is None else radius_scale
    path = Path(path)
    worm = traj.worm
    F = traj.frame_count
    offsets = layout_offsets(len(traj.worms), worm.config.diameter, layout, spacing)
    drawn = drawn_radii(worm.config, radius_scale)
    with atomic_output(path) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(1.0 / traj.frame_dt)
        stage.SetFramesPerSecond(1.0 / traj.frame_dt)
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(F - 1)
        meta = {k: (json.dumps(v) if not isinstance(v, (str, int, float)) else v) for k, v in traj.metadata.items()}
        meta.update(
            frame_dt_s=float(traj.frame_dt),
            frames=int(F),
            worms=json.dumps([int(w) for w in traj.worms]),
            layout=layout,
            radius_scale=json.dumps(radius_scales(radius_scale)),
            offsets_m=json.dumps({str(int(w)): [float(v) for v in o] for w, o in zip(traj.worms, offsets)}),
        )
        plane = traj.plane
        if plane is not None:
            meta["plane"] = json.dumps(plane.as_dict())
        stage.SetMetadata("customLayerData", {"warpworm": meta})
        stage.SetMetadata("comment", "warpworm rollout: " + ", ".join(f"{k}={v}" for k, v in meta.items()))
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        if plane is not None:
            define_plane(stage, plane, traj.drawn_points(offsets), pad=max(drawn.values()))
        helix_counts = [worm.model.rods[r].elements + 1 for r in worm.helix_rods]
        muscle_counts = [worm.model.rods[m.rod].elements + 1 for m in worm.muscles]
        helix_nodes = np.concatenate(
            [np.arange(worm.model.rods[r].nodes.start, worm.model.rods[r].nodes.stop) for r in worm.helix_rods]
        )
        muscle_nodes = np.concatenate(
            [np.arange(worm.model.rods[m.rod].nodes.start, worm.model.rods[m.rod].nodes.stop) for m in worm.muscles]
        )
        true_s, true_m = worm.config.structure_radius, worm.config.muscle_radius
        r_s, r_m, r_j = drawn["structure"], drawn["muscle"], drawn["junction"]
        ends = np.r_[np.nonzero(traj.episode[1:] != traj.episode[:-1])[0], F - 1]
        starts = np.r_[0, ends[:-1] + 1]
        for k, w in enumerate(traj.worms):
            base = f"/World/worm_{w}"
            xform = UsdGeom.Xform.Define(stage, base)
            offset = Gf.Vec3d(*map(float, offsets[k]))
            xform.AddTranslateOp().Set(offset)
            xform.GetPrim().CreateAttribute("warpworm:offset", Sdf.ValueTypeNames.Double3, custom=True).Set(offset)
            struct = UsdGeom.BasisCurves.Define(stage, f"{base}/structure")
            struct.CreateTypeAttr(UsdGeom.Tokens.linear)
            struct.CreateCurveVertexCountsAttr(Vt.IntArray(helix_counts))
            struct.CreateWidthsAttr(Vt.FloatArray([2 * r_s] * len(helix_nodes)))
            struct.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
            UsdGeom.PrimvarsAPI(struct).CreatePrimvar("radius", Sdf.ValueTypeNames.Float, UsdGeom.Tokens.constant).Set(
                float(true_s)
            )
            struct.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*(c / 255.0 for c in STRUCTURE_RGB))]))
            musc = UsdGeom.BasisCurves.Define(stage, f"{base}/muscles")
            musc.CreateTypeAttr(UsdGeom.Tokens.linear)
            musc.CreateCurveVertexCountsAttr(Vt.IntArray(muscle_counts))
            musc.CreateWidthsAttr(Vt.FloatArray([2 * r_m] * len(muscle_nodes)))
            musc.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
            UsdGeom.PrimvarsAPI(musc).CreatePrimvar("radius", Sdf.ValueTypeNames.Float, UsdGeom.Tokens.constant).Set(
                float(true_m)
            )
            colors = UsdGeom.PrimvarsAPI(musc).CreatePrimvar(
                "displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.uniform
            )
            ceiling = UsdGeom.PrimvarsAPI(musc).CreatePrimvar(
                "ceiling", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.uniform
            )
            capacity = None
            if traj.capacity.size:
                capacity = UsdGeom.PrimvarsAPI(musc).CreatePrimvar(
                    "capacity", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.uniform
                )
            junc = UsdGeom.Points.Define(stage, f"{base}/junctions")
            junc.CreateWidthsAttr(Vt.FloatArray([2 * r_j] * len(worm.junctions)))
            s_pts, m_pts, j_pts = struct.CreatePointsAttr(), musc.CreatePointsAttr(), junc.CreatePointsAttr()
            s_ext, m_ext, j_ext = struct.CreateExtentAttr(), musc.CreateExtentAttr(), junc.CreateExtentAttr()
            for f in range(F):
                x = traj.positions[f, k]
                sp, mp = x[helix_nodes], x[muscle_nodes]
                jp = worm.junction_points(x)
                s_pts.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(sp, np.float32)), f)
                m_pts.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(mp, np.float32)), f)
                j_pts.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(jp, np.float32)), f)
                s_ext.Set(_extent(sp, r_s), f)
                m_ext.Set(_extent(mp, r_m), f)
                j_ext.Set(_extent(jp, r_j), f)
                rgb = activation_colors(traj.activation[f, k]).astype(np.float32) / 255.0
                colors.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(rgb)), f)
                ceiling.Set(Vt.FloatArray([float(v) for v in traj.ceiling[f, k]]), f)
                if capacity is not None:
                    capacity.Set(Vt.FloatArray([float(v) for v in traj.capacity[f, k]]), f)
            for e, (s0, s1) in enumerate(zip(starts, ends)):
                sphere = UsdGeom.Sphere.Define(stage, f"{base}/target_{e}")
                sphere.CreateRadiusAttr(1e-3)
                sphere.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-1e-3), Gf.Vec3f(1e-3)]))
                sphere.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(44 / 255, 160 / 255, 44 / 255)]))
                sphere.AddTranslateOp().Set(Gf.Vec3d(*map(float, traj.targets[e, k])))
                vis = sphere.CreateVisibilityAttr()
                vis.Set(UsdGeom.Tokens.invisible, 0) if s0 > 0 else vis.Set(UsdGeom.Tokens.inherited, 0)
                vis.Set(UsdGeom.Tokens.inherited, int(s0))
                if s1 < F - 1:
                    vis.Set(UsdGeom.Tokens.invisible, int(s1) + 1)
        stage.GetRootLayer().Save()
        del stage
    return path


def _rgb(c) -> "object":
    from pxr import Gf

    return Gf.Vec3f(*(float(v) / 255.0 for v in c[:3]))


def define_plane(stage, plane: PlaneInfo, points, *, pad: float = 0.0, path: str = "/World/ground_plane"):
    """Add ``plane`` to ``stage`` at ``path``: a one-quad ``Mesh`` (no subdivision, double sided,
    grey ``displayColor``, ``displayOpacity`` 0.43, one uniform normal = the plane's) covering
    ``points`` projected onto the plane plus a margin
    (:func:`~warpworm.recording.plane.plane_quad`), its points in the plane and in stage
    coordinates; the custom attributes ``warpworm:origin`` and ``warpworm:normal`` (double3) hold
    the plane itself. Its outline and grid lines are the ``BasisCurves`` ``<path>_grid``. Returns
    the mesh."""
    from pxr import Gf, Sdf, UsdGeom, Vt

    quad = plane_quad(plane, points, pad=pad)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(quad, np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateNormalsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, plane.normal))]))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.uniform)
    mesh.CreateDoubleSidedAttr(True)
    mesh.CreateExtentAttr(_extent(quad, 0.0))
    mesh.CreateDisplayColorAttr(Vt.Vec3fArray([_rgb(PLANE_RGBA)]))
    mesh.CreateDisplayOpacityAttr(Vt.FloatArray([PLANE_RGBA[3] / 255.0]))
    prim = mesh.GetPrim()
    prim.CreateAttribute("warpworm:origin", Sdf.ValueTypeNames.Double3, custom=True).Set(Gf.Vec3d(*plane.origin))
    prim.CreateAttribute("warpworm:normal", Sdf.ValueTypeNames.Double3, custom=True).Set(Gf.Vec3d(*plane.normal))
    lines = plane_grid_lines(plane, quad)
    pts = np.concatenate(lines)
    span = float(np.max(np.ptp(quad, axis=0)))
    grid = UsdGeom.BasisCurves.Define(stage, f"{path}_grid")
    grid.CreateTypeAttr(UsdGeom.Tokens.linear)
    grid.CreateCurveVertexCountsAttr(Vt.IntArray([len(ln) for ln in lines]))
    grid.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts, np.float32)))
    grid.CreateWidthsAttr(Vt.FloatArray([2e-3 * span]))
    grid.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    grid.CreateExtentAttr(_extent(pts, 1e-3 * span))
    grid.CreateDisplayColorAttr(Vt.Vec3fArray([_rgb(PLANE_LINE_RGB)]))
    return mesh


def write_model_usd(
    traj: ModelTrajectory,
    path: str | Path,
    *,
    layout: str = "grid",
    spacing: float | None = None,
    radius_scale=1.0,
) -> Path:
    """Write a model's trajectory (:func:`~warpworm.recording.model_rollout.trajectory_of_model`)
    to ``path`` (.usdc); returns the path. Written to a temporary file first.

    Stage: metres, y-up where the plane's normal is closest to y, else z-up (USD knows no
    other), ``timeCodesPerSecond = 1 / frame_dt`` with frame f at time code ``step[f] /
    frame_stride``, ``customLayerData["warpworm"]`` holding the metadata, the plane and the
    display choices. Prims (``w`` = world index in the model):

    - ``/World/ground_plane`` (where the model has one): :func:`define_plane`, covering every
      drawn world over the whole recording plus a margin, with ``/World/ground_plane_grid``;
    - ``/World/world_<w>``: an ``Xform`` translated by the world's display offset (as for
      :func:`~warpworm.recording.rerun_export.write_model_rrd`), also the custom attribute
      ``warpworm:offset`` [m];
    - ``/World/world_<w>/rods``: ``BasisCurves`` (linear), one curve per rod, time-sampled
      ``points``, ``extent`` and per-vertex ``widths`` (``radius_scale`` x twice the current
      radius) and ``primvars:radius`` (the current radius [m], per vertex), orange
      ``displayColor``.
    """
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    path = Path(path)
    scale = model_radius_scale(radius_scale)
    F = traj.frame_count
    offsets = traj.layout_offsets(layout, spacing)
    up = up_direction(traj.plane)
    codes = traj.time_codes
    counts = [r.elements + 1 for r in traj.model.rods]
    nodes = np.concatenate([np.arange(r.nodes.start, r.nodes.stop) for r in traj.model.rods])
    pad = scale * float(np.nanmax(traj.radii, initial=0.0))
    with atomic_output(path) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if abs(up[1]) == 1.0 else UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(1.0 / traj.frame_dt)
        stage.SetFramesPerSecond(1.0 / traj.frame_dt)
        stage.SetStartTimeCode(float(codes[0]))
        stage.SetEndTimeCode(float(codes[-1]))
        meta = {k: (json.dumps(v) if not isinstance(v, (str, int, float)) else v) for k, v in traj.metadata.items()}
        meta.update(
            frame_dt_s=float(traj.frame_dt),
            frames=int(F),
            worlds=json.dumps([int(w) for w in traj.worlds]),
            layout=layout,
            radius_scale=float(scale),
            offsets_m=json.dumps({str(int(w)): [float(v) for v in o] for w, o in zip(traj.worlds, offsets)}),
        )
        if traj.plane is not None:
            meta["plane"] = json.dumps(traj.plane.as_dict())
        stage.SetMetadata("customLayerData", {"warpworm": meta})
        stage.SetMetadata("comment", "warpworm model rollout: " + ", ".join(f"{k}={v}" for k, v in meta.items()))
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        if traj.plane is not None:
            define_plane(stage, traj.plane, traj.drawn_points(offsets), pad=pad)
        for k, w in enumerate(traj.worlds):
            base = f"/World/world_{w}"
            xform = UsdGeom.Xform.Define(stage, base)
            offset = Gf.Vec3d(*map(float, offsets[k]))
            xform.AddTranslateOp().Set(offset)
            xform.GetPrim().CreateAttribute("warpworm:offset", Sdf.ValueTypeNames.Double3, custom=True).Set(offset)
            rods = UsdGeom.BasisCurves.Define(stage, f"{base}/rods")
            rods.CreateTypeAttr(UsdGeom.Tokens.linear)
            rods.CreateCurveVertexCountsAttr(Vt.IntArray(counts))
            rods.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
            rods.CreateDisplayColorAttr(Vt.Vec3fArray([_rgb(ROD_RGB)]))
            radius = UsdGeom.PrimvarsAPI(rods).CreatePrimvar(
                "radius", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex
            )
            pts, ext, widths = rods.CreatePointsAttr(), rods.CreateExtentAttr(), rods.CreateWidthsAttr()
            for f in range(F):
                t = float(codes[f])
                x = traj.positions[f, k][nodes]
                r = traj.node_radii(f, k)[nodes]
                pts.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(x, np.float32)), t)
                ext.Set(_extent(x, scale * float(r.max())), t)
                widths.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(2.0 * scale * r, np.float32)), t)
                radius.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(r, np.float32)), t)
        stage.GetRootLayer().Save()
        del stage
    return path


def validate_usd(path: str | Path) -> list[str]:
    """Messages of USD's validation framework (all registered validators) for the stage at ``path``;
    empty when the stage is clean."""
    from pxr import Usd, UsdValidation

    stage = Usd.Stage.Open(str(path))
    registry = UsdValidation.ValidationRegistry()
    validators = registry.GetOrLoadAllValidators()
    ctx = UsdValidation.ValidationContext(validators)
    errors = ctx.Validate(stage)
    return [
        f"{e.GetName()}: {e.GetMessage()}" for e in errors if e.GetType() in (UsdValidation.ValidationErrorType.Error,)
    ]
