"""Write a :class:`~warpworm.recording.rollout.Trajectory` to a Rerun recording (``.rrd``), headless.

Entities (``w`` = worm index in the env), all sent in columnar form (one ``send_columns`` per
entity and quantity) on two timelines, ``sim_time`` (simulated seconds since the recording began)
and ``episode``:

- ``world/worm<w>``: a static ``Transform3D`` whose translation is the worm's display offset
  (``layout="grid"``: side by side; ``"overlay"``: zero). Everything below it is logged in
  physical coordinates and drawn moved with its worm, target and trail included;
- ``world/worm<w>/structure``: the 12 helices as line strips (purple), drawn at ``radius_scale``
  x their true radius;
- ``world/worm<w>/muscles``: the muscles as line strips, drawn at their factor of the true
  radius, coloured from white (A = 0) to red (A = 1); each strip's label gives the muscle, A and
  its ceiling lambda;
- ``world/worm<w>/junctions`` (markers a little thicker than the drawn rods), ``.../terminus``
  (points), ``.../trail`` (the terminus' path in the current episode, 3 UI points wide whatever
  the zoom), ``.../target`` (a sphere of the success radius, green);
- ``world/ground_plane`` (where the worm's model has a ground plane): the plane, static, a
  semi-transparent grey quad covering every drawn worm and target plus a margin, with
  ``world/ground_plane/grid``, its outline and grid lines (:func:`log_plane`); drawn in physical
  coordinates, so a display offset off the plane moves a worm off it;
- ``plots/worm<w>/distance_mm``, ``.../reward`` (at each episode's end), ``.../activation``,
  ``.../lambda`` and ``.../strain`` (42 series each), and ``.../capacity`` (f, 42 series) where
  the env had fatigue on.

Any other model's rods (:class:`~warpworm.recording.model_rollout.ModelTrajectory`) go to
:func:`write_model_rrd`, which lists its entities.

The worm's file opens with a default blueprint: the 3D view, its eye framing every worm and
target box of the layout, beside the distance, reward and muscle plots.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..rundir.files import atomic_output
from .model_rollout import ModelTrajectory, model_radius_scale
from .plane import (
    PLANE_LINE_RGB,
    PLANE_RGBA,
    PlaneInfo,
    plane_grid_lines,
    plane_quad,
    rotation_from_z,
    up_direction,
)
from .rollout import DEFAULT_RADIUS_SCALE, Trajectory, drawn_radii, layout_offsets, radius_scales

STRUCTURE_RGB = (123, 63, 160)
JUNCTION_RGB = (20, 20, 20)
TARGET_RGB = (44, 160, 44)
TRAIL_RGB = (30, 110, 220)
ROD_RGB = (226, 118, 28)
"""Colour of a model's rods (:func:`write_model_rrd`)."""
PLANE_LINE_RADIUS = -0.75
"""Half-width of the plane's outline and grid lines in UI points."""
TRAIL_RADIUS = -1.5
"""Trail half-width in UI points (negative radius), so the millimetre-sized path shows at any zoom."""
EYE_DIRECTION = (0.433, -0.75, 0.5)
"""From the scene's centre towards the eye: 30 degrees above the grid plane, from the front (-y)
and 30 degrees to the right, so the rows of worms do not hide each other."""
FOV_Y_DEG = 55.0
"""Rerun's default vertical field of view of the 3D eye (the eye is placed so the layout fits it)."""


def activation_colors(a: np.ndarray) -> np.ndarray:
    """RGB uint8 for activations in [0, 1]: white (0) to red (1)."""
    a = np.clip(np.asarray(a, dtype=np.float64), 0, 1)[..., None]
    white, red = np.array([235.0, 235.0, 235.0]), np.array([214.0, 39.0, 40.0])
    return ((1 - a) * white + a * red).astype(np.uint8)


def eye_for(
    lo,
    hi,
    *,
    direction=EYE_DIRECTION,
    fov_y_deg: float = FOV_Y_DEG,
    margin: float = 1.15,
    eye_up=(0.0, 0.0, 1.0),
) -> dict:
    """Eye ``position``, ``look_target`` and ``eye_up`` [m] that frame the box ``lo``..``hi``: the
    eye looks at the box's centre along ``-direction``, far enough back that the box's bounding
    sphere (times ``margin``) fits the vertical field of view ``fov_y_deg`` (of a view at
    least as wide as it is tall); ``eye_up`` is the view's up."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    centre, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    distance = margin * max(radius, 1e-3) / np.sin(0.5 * np.radians(fov_y_deg))
    return dict(
        position=tuple(centre + distance * d), look_target=tuple(centre), eye_up=tuple(float(v) for v in eye_up)
    )


def blueprint(worms: list[int], eye: dict | None = None, capacity: bool = False):
    """The default blueprint: the 3D view of ``/world`` (its eye from :func:`eye_for` where
    given) beside the distance, reward and (first worm's) muscle plots, with the capacity plot
    where the recording has one (``capacity``)."""
    import rerun.blueprint as rrb

    controls = None if eye is None else rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, **eye)
    whole = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    shared = dict(axis_x=rrb.TimeAxis(view_range=whole))  # every plot spans the whole timeline
    muscles = dict(shared, plot_legend=rrb.PlotLegend(visible=False))  # 42 series: names show on hover
    w0 = worms[0]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="lattice worms", eye_controls=controls),
            rrb.Vertical(
                rrb.TimeSeriesView(
                    origin="/plots",
                    contents=[f"/plots/worm{w}/distance_mm" for w in worms],
                    name="terminus - target [mm]",
                    **shared,
                ),
                rrb.TimeSeriesView(
                    origin="/plots", contents=[f"/plots/worm{w}/reward" for w in worms], name="reward", **shared
                ),
                rrb.TimeSeriesView(origin=f"/plots/worm{w0}/activation", name=f"worm {w0}: activation", **muscles),
                rrb.TimeSeriesView(origin=f"/plots/worm{w0}/lambda", name=f"worm {w0}: lambda [Pa]", **muscles),
                *(
                    [rrb.TimeSeriesView(origin=f"/plots/worm{w0}/capacity", name=f"worm {w0}: capacity f", **muscles)]
                    if capacity
                    else []
                ),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def write_rrd(
    traj: Trajectory,
    path: str | Path,
    *,
    application_id: str = "warpworm",
    layout: str = "grid",
    spacing: float | None = None,
    radius_scale=None,
) -> Path:
    """Write ``traj`` to ``path`` (.rrd); returns the path. Written to a temporary file first.

    ``layout``, ``spacing`` [m]: where each worm is drawn (see
    :func:`~warpworm.recording.rollout.layout_offsets`); ``radius_scale``: drawn / true radius of
    the helices and muscles, one number or a pair (see
    :func:`~warpworm.recording.rollout.drawn_radii`; 1 = true radii; default
    :data:`~warpworm.recording.rollout.DEFAULT_RADIUS_SCALE`). A
    :class:`~warpworm.recording.model_rollout.ModelTrajectory` goes to :func:`write_model_rrd`
    (its ``radius_scale`` one number, default 1). Where the trajectory has a ground plane it is
    drawn as ``world/ground_plane`` (see :func:`log_plane`)."""
    if isinstance(traj, ModelTrajectory):
        return write_model_rrd(
            traj,
            path,
            application_id=application_id,
            layout=layout,
            spacing=spacing,
            radius_scale=1.0 if radius_scale is None else radius_scale,
        )
    import rerun as rr

    radius_scale = DEFAULT_RADIUS_SCALE if radius_scale is None else radius_scale
    path = Path(path)
    worm = traj.worm
    F = traj.frame_count
    offsets = layout_offsets(len(traj.worms), worm.config.diameter, layout, spacing)
    radii = drawn_radii(worm.config, radius_scale)
    times = rr.TimeColumn("sim_time", duration=traj.time)
    episodes = rr.TimeColumn("episode", sequence=traj.episode)
    idx = [times, episodes]
    n_struct, n_musc = len(worm.helix_rods), worm.muscle_count
    r_struct, r_musc = radii["structure"], radii["muscle"]
    ends = np.nonzero(np.r_[traj.episode[1:] != traj.episode[:-1], True])[0]  # last frame of each episode
    eye = eye_for(*traj.display_bounds(offsets, pad=max(r_struct, r_musc, radii["junction"])))
    info = dict(
        traj.metadata,
        layout=layout,
        radius_scale=radius_scales(radius_scale),
        offsets_m={int(w): [round(float(v), 6) for v in o] for w, o in zip(traj.worms, offsets)},
    )
    plane = traj.plane
    if plane is not None:
        info["plane"] = plane.as_dict()
    with atomic_output(path) as tmp:
        rec = rr.RecordingStream(application_id)
        rec.save(
            str(tmp), default_blueprint=blueprint([int(w) for w in traj.worms], eye, capacity=bool(traj.capacity.size))
        )
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("info", rr.TextDocument("\n".join(f"{k}: {v}" for k, v in info.items())), static=True)
        if plane is not None:
            log_plane(rec, plane, traj.drawn_points(offsets), pad=max(r_struct, r_musc, radii["junction"]))
        for k, w in enumerate(traj.worms):
            base = f"world/worm{w}"
            rec.log(base, rr.Transform3D(translation=offsets[k]), static=True)
            strips = [s for f in range(F) for s in traj.structure_strips(f, k)]
            rec.send_columns(
                f"{base}/structure",
                indexes=idx,
                columns=rr.LineStrips3D.columns(
                    strips=strips,
                    radii=np.full(len(strips), r_struct, np.float32),
                    colors=np.tile(np.array(STRUCTURE_RGB, np.uint8), (len(strips), 1)),
                ).partition([n_struct] * F),
            )
            mstrips = [s for f in range(F) for s in traj.muscle_strips(f, k)]
            labels = [
                f"muscle {i}: A={traj.activation[f, k, i]:.2f} lambda={traj.ceiling[f, k, i]:.0f} Pa"
                for f in range(F)
                for i in range(n_musc)
            ]
            rec.send_columns(
                f"{base}/muscles",
                indexes=idx,
                columns=rr.LineStrips3D.columns(
                    strips=mstrips,
                    radii=np.full(len(mstrips), r_musc, np.float32),
                    colors=activation_colors(traj.activation[:, k].reshape(-1)),
                    labels=labels,
                ).partition([n_musc] * F),
            )
            jp = np.concatenate([traj.junction_points(f, k) for f in range(F)])
            nj = len(worm.junctions)
            rec.send_columns(
                f"{base}/junctions",
                indexes=idx,
                columns=rr.Points3D.columns(
                    positions=jp,
                    radii=np.full(len(jp), radii["junction"], np.float32),
                    colors=np.tile(np.array(JUNCTION_RGB, np.uint8), (len(jp), 1)),
                ).partition([nj] * F),
            )
            rec.send_columns(
                f"{base}/terminus",
                indexes=idx,
                columns=rr.Points3D.columns(positions=traj.terminus[:, k], radii=np.full(F, 1.2e-3, np.float32)),
            )
            trails, start = [], 0
            for f in range(F):
                if f and traj.episode[f] != traj.episode[f - 1]:
                    start = f
                trails.append(
                    traj.terminus[max(start, f - 199) : f + 1, k] if f > start else traj.terminus[f : f + 1, k]
                )
            rec.send_columns(
                f"{base}/trail",
                indexes=idx,
                columns=rr.LineStrips3D.columns(
                    strips=trails,
                    radii=np.full(F, TRAIL_RADIUS, np.float32),
                    colors=np.tile(np.array(TRAIL_RGB, np.uint8), (F, 1)),
                ),
            )
            first = np.r_[0, ends[:-1] + 1]
            ep_idx = [
                rr.TimeColumn("sim_time", duration=traj.time[first]),
                rr.TimeColumn("episode", sequence=traj.episode[first]),
            ]
            rec.send_columns(
                f"{base}/target",
                indexes=ep_idx,
                columns=rr.Points3D.columns(
                    positions=traj.targets[:, k],
                    radii=np.full(len(first), 1e-3, np.float32),
                    colors=np.tile(np.array(TARGET_RGB, np.uint8), (len(first), 1)),
                ),
            )
            plots = f"plots/worm{w}"
            rec.log(f"{plots}/distance_mm", rr.SeriesLines(names=f"worm {w}"), static=True)
            rec.send_columns(
                f"{plots}/distance_mm", indexes=idx, columns=rr.Scalars.columns(scalars=1e3 * traj.distance[:, k])
            )
            end_idx = [
                rr.TimeColumn("sim_time", duration=traj.time[ends]),
                rr.TimeColumn("episode", sequence=traj.episode[ends]),
            ]
            rewards = np.array([np.nan if r is None else r for r in traj.rewards[:, k]], dtype=np.float64)
            rec.log(
                f"{plots}/reward", rr.SeriesPoints(names=f"worm {w}", markers="circle", marker_sizes=4.0), static=True
            )  # one value per episode: markers, not a line
            rec.send_columns(f"{plots}/reward", indexes=end_idx, columns=rr.Scalars.columns(scalars=rewards))
            series = [
                ("activation", traj.activation[:, k]),
                ("lambda", traj.ceiling[:, k]),
                ("strain", traj.strain[:, k]),
            ]
            if traj.capacity.size:
                series.append(("capacity", traj.capacity[:, k]))
            muscle_names = [f"muscle {i}" for i in range(n_musc)]
            for name, values in series:
                rec.log(f"{plots}/{name}", rr.SeriesLines(names=muscle_names), static=True)
                rec.send_columns(
                    f"{plots}/{name}",
                    indexes=idx,
                    columns=rr.Scalars.columns(scalars=values.astype(np.float64).reshape(-1)).partition([n_musc] * F),
                )
        rec.flush()
        rec.disconnect()
    return path


def log_plane(rec, plane: PlaneInfo, points, *, pad: float = 0.0, entity: str = "world/ground_plane") -> np.ndarray:
    """Log ``plane`` once, static, as ``entity``: a semi-transparent grey ``Mesh3D`` quad (two
    triangles, both faces drawn) covering ``points`` projected onto it plus a margin
    (:func:`~warpworm.recording.plane.plane_quad`), and ``entity/grid``, its outline and grid
    lines (``LineStrips3D``). Returns the quad's corners ``(4, 3)``."""
    import rerun as rr

    quad = plane_quad(plane, points, pad=pad)
    rec.log(
        entity,
        rr.Mesh3D(
            vertex_positions=quad.astype(np.float32),
            triangle_indices=np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
            vertex_normals=np.tile(plane.normal.astype(np.float32), (4, 1)),
            albedo_factor=PLANE_RGBA,
            face_rendering="DoubleSided",
        ),
        static=True,
    )
    lines = plane_grid_lines(plane, quad)
    rec.log(
        f"{entity}/grid",
        rr.LineStrips3D(
            [ln.astype(np.float32) for ln in lines],
            radii=np.full(len(lines), PLANE_LINE_RADIUS, np.float32),
            colors=np.tile(np.array(PLANE_LINE_RGB, np.uint8), (len(lines), 1)),
        ),
        static=True,
    )
    return quad


def model_blueprint(eye: dict | None = None):
    """The default blueprint of a model's recording: the 3D view of ``/world``."""
    import rerun.blueprint as rrb

    controls = None if eye is None else rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, **eye)
    return rrb.Blueprint(rrb.Spatial3DView(origin="/world", name="rods", eye_controls=controls), collapse_panels=True)


_VIEW_UP = {
    (0, 1): "RIGHT_HAND_X_UP",
    (0, -1): "RIGHT_HAND_X_DOWN",
    (1, 1): "RIGHT_HAND_Y_UP",
    (1, -1): "RIGHT_HAND_Y_DOWN",
    (2, 1): "RIGHT_HAND_Z_UP",
    (2, -1): "RIGHT_HAND_Z_DOWN",
}


def write_model_rrd(
    traj: ModelTrajectory,
    path: str | Path,
    *,
    application_id: str = "warpworm",
    layout: str = "grid",
    spacing: float | None = None,
    radius_scale=1.0,
) -> Path:
    """Write a model's trajectory (:func:`~warpworm.recording.model_rollout.trajectory_of_model`)
    to ``path`` (.rrd); returns the path. Written to a temporary file first.

    Entities (``w`` = world index in the model), on the timelines ``sim_time`` and ``step``:

    - ``world``: right-handed view coordinates whose up is the lab axis closest to the plane's
      normal (z without a plane);
    - ``world/ground_plane`` (where the model has one): the plane, static (:func:`log_plane`),
      covering every drawn world over the whole recording plus a margin;
    - ``world/world<w>``: a static ``Transform3D``, the world's display offset (``layout="grid"``:
      side by side along the plane, ``spacing`` [m] apart; ``"overlay"``: zero,
      :meth:`~warpworm.recording.model_rollout.ModelTrajectory.layout_offsets`);
    - ``world/world<w>/rods``: one line strip per rod (orange), its radius the rod's mean
      current radius times ``radius_scale`` (one number; 1 = true radii).
    """
    import rerun as rr

    path = Path(path)
    scale = model_radius_scale(radius_scale)
    F = traj.frame_count
    offsets = traj.layout_offsets(layout, spacing)
    up = up_direction(traj.plane)
    axis = int(np.argmax(np.abs(up)))
    idx = [rr.TimeColumn("sim_time", duration=traj.time), rr.TimeColumn("step", sequence=traj.step)]
    n_rods = len(traj.model.rods)
    pad = scale * float(np.nanmax(traj.radii, initial=0.0))
    lo, hi = traj.display_bounds(offsets, pad=pad)
    eye = eye_for(lo, hi, direction=rotation_from_z(up) @ np.asarray(EYE_DIRECTION), eye_up=up)
    info = dict(
        traj.metadata,
        worlds=[int(w) for w in traj.worlds],
        layout=layout,
        radius_scale=scale,
        offsets_m={int(w): [round(float(v), 6) for v in o] for w, o in zip(traj.worlds, offsets)},
    )
    if traj.plane is not None:
        info["plane"] = traj.plane.as_dict()
    with atomic_output(path) as tmp:
        rec = rr.RecordingStream(application_id)
        rec.save(str(tmp), default_blueprint=model_blueprint(eye))
        rec.log("world", getattr(rr.ViewCoordinates, _VIEW_UP[(axis, int(up[axis]))]), static=True)
        rec.log("info", rr.TextDocument("\n".join(f"{k}: {v}" for k, v in info.items())), static=True)
        if traj.plane is not None:
            log_plane(rec, traj.plane, traj.drawn_points(offsets), pad=pad)
        for k, w in enumerate(traj.worlds):
            base = f"world/world{w}"
            rec.log(base, rr.Transform3D(translation=offsets[k]), static=True)
            strips = [s for f in range(F) for s in traj.rod_strips(f, k)]
            radii = np.concatenate([scale * traj.rod_radii(f, k) for f in range(F)]).astype(np.float32)
            rec.send_columns(
                f"{base}/rods",
                indexes=idx,
                columns=rr.LineStrips3D.columns(
                    strips=strips,
                    radii=radii,
                    colors=np.tile(np.array(ROD_RGB, np.uint8), (len(strips), 1)),
                ).partition([n_rods] * F),
            )
        rec.flush()
        rec.disconnect()
    return path


def read_rrd_entities(path: str | Path) -> dict[str, list]:
    """Read an .rrd back with Rerun's own reader: entity path -> list of its chunks' Arrow batches."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(str(path)).store().stream():
        out.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch())
    return out
