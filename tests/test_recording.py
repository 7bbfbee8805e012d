"""Recording round trips (Rerun .rrd read back with rerun's reader, USD .usdc with pxr) and bad input."""

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warpworm.recording.record import record, rollout_for
from warpworm.recording.rerun_export import read_rrd_entities, write_rrd
from warpworm.recording.usd_export import validate_usd, write_usd
from warpworm.task import WormReachVectorEnv

KW = dict(corner=6, worms=2, episodes=2, frame_stride=25, episode_duration=0.05)


@pytest.fixture(scope="module")
def traj():
    return rollout_for(activation="side", **KW)


def _rerun_cli() -> str:
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else shutil.which("rerun")


def test_trajectory_frames_are_the_simulator_state(traj):
    # 2 episodes x (rest frame + 250 / 25 frames)
    assert traj.frame_count == 22 and traj.positions.shape == (22, 2, 618, 3)
    env = WormReachVectorEnv(2, targets=6, adaptive=False, episode_duration=0.05)
    env.reset()
    seen = []  # the state at the end of the action, in one 250-substep launch (step() then autoresets)
    env.step_recorded(traj.activation[-1], 250, lambda e, t: seen.append(e.state.positions().copy()))
    np.testing.assert_allclose(traj.positions[10], seen[-1], atol=2e-7)  # end of episode 0
    np.testing.assert_array_equal(env.state.positions(), traj.positions[0])  # autoreset: back at rest
    np.testing.assert_array_equal(traj.positions[11], traj.positions[0])  # episode 1 starts at rest again


def test_rrd_round_trip(traj, tmp_path):
    path = write_rrd(traj, tmp_path / "roll.rrd")
    ents = read_rrd_entities(path)
    for w in (0, 1):
        for name in ("structure", "muscles", "junctions", "terminus", "trail", "target"):
            assert f"/world/worm{w}/{name}" in ents
        for name in ("distance_mm", "reward", "activation", "lambda", "strain"):
            assert f"/plots/worm{w}/{name}" in ents
    batches = ents["/world/worm1/structure"]
    rows = sum(b.num_rows for b in batches)
    assert rows == traj.frame_count
    b = batches[0]
    strips = b.column("LineStrips3D:strips").to_pylist()
    times = b.column("sim_time").to_pylist()
    assert len(strips[0]) == 12 and all(len(s) == 41 for s in strips[0])  # 12 helices x 41 nodes
    for f in (0, 7, len(strips) - 1):
        got = np.concatenate([np.asarray(s) for s in strips[f]])
        want = np.concatenate(traj.structure_strips(f, 1))
        np.testing.assert_allclose(got, want, atol=1e-7)
        assert abs(times[f].total_seconds() if hasattr(times[f], "total_seconds") else times[f] * 1e-9) >= 0
    muscles = ents["/world/worm0/muscles"][0].column("LineStrips3D:strips").to_pylist()
    assert len(muscles[3]) == 42 and all(len(s) == 3 for s in muscles[3])

    def static(entity, column):  # the value of a static (no timeline) component
        return next(b.column(column).to_pylist()[0] for b in ents[entity] if column in b.schema.names)

    assert static("/plots/worm1/distance_mm", "SeriesLines:names") == ["worm 1"]
    assert static("/plots/worm1/reward", "SeriesPoints:names") == ["worm 1"]  # one value an episode: markers
    assert static("/plots/worm0/lambda", "SeriesLines:names") == [f"muscle {i}" for i in range(42)]
    verify = subprocess.run([_rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr[-1000:]


def test_usd_round_trip(traj, tmp_path):
    from pxr import Usd, UsdGeom

    path = write_usd(traj, tmp_path / "roll.usdc")
    assert validate_usd(path) == []
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == pytest.approx(1.0 / traj.frame_dt)
    meta = stage.GetMetadata("customLayerData")["warpworm"]
    assert meta["corner"] == 6 and meta["seed"] == 0 and meta["run"] == "activation:side"
    for w in (0, 1):
        for name in ("structure", "muscles", "junctions", "target_0", "target_1"):
            assert stage.GetPrimAtPath(f"/World/worm_{w}/{name}").IsValid()
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/worm_1/structure"))
    attr = curves.GetPointsAttr()
    assert len(attr.GetTimeSamples()) == traj.frame_count
    assert list(curves.GetCurveVertexCountsAttr().Get()) == [41] * 12
    nodes = np.concatenate(
        [
            np.arange(traj.worm.model.rods[r].nodes.start, traj.worm.model.rods[r].nodes.stop)
            for r in traj.worm.helix_rods
        ]
    )
    for f in (0, 7, traj.frame_count - 1):
        np.testing.assert_allclose(np.array(attr.Get(f)), traj.positions[f, 1][nodes], atol=1e-7)
    muscles = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/worm_0/muscles"))
    colors = UsdGeom.PrimvarsAPI(muscles).GetPrimvar("displayColor")
    assert colors.GetInterpolation() == UsdGeom.Tokens.uniform and len(colors.Get(3)) == 42
    assert len(muscles.GetExtentAttr().GetTimeSamples()) == traj.frame_count


def test_record_cli_writes_both(tmp_path, capsys):
    from warpworm.cli import main

    assert (
        main(
            [
                "record",
                "--activation",
                "level:3",
                "--rrd",
                str(tmp_path / "a.rrd"),
                "--usd",
                str(tmp_path / "a.usdc"),
                "--stride",
                "175",
                "--no-progress",
            ]
        )
        == 0
    )
    assert (tmp_path / "a.rrd").stat().st_size > 0 and (tmp_path / "a.usdc").stat().st_size > 0
    assert "frames" in capsys.readouterr().out


def test_bad_input_is_refused_and_leaves_no_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="run"):
        record(run=tmp_path / "no_such_run", rrd=tmp_path / "x.rrd")
    short = tmp_path / "short.npy"
    np.save(short, np.ones(41))
    with pytest.raises(ValueError, match="expected"):
        record(activation=str(short), rrd=tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="does not exist"):
        record(activation="all", rrd=tmp_path / "missing_dir" / "x.rrd")
    ro = tmp_path / "readonly"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not os.access(ro, os.W_OK):  # (root may write anyway)
            with pytest.raises(ValueError, match="not writable"):
                record(activation="all", usd=ro / "x.usdc")
    finally:
        ro.chmod(0o700)
    with pytest.raises(ValueError, match="ending"):
        record(activation="all", rrd=tmp_path / "x.txt")
    assert not any(p.suffix in (".rrd", ".usdc") for p in tmp_path.rglob("*"))


def test_failed_write_leaves_no_half_file(traj, tmp_path, monkeypatch):
    import warpworm.recording.usd_export as ux

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(ux, "_extent", boom)
    with pytest.raises(RuntimeError):
        write_usd(traj, tmp_path / "half.usdc")
    assert list(tmp_path.iterdir()) == []


# --- display: layout of several worms, drawn radii, default camera ------------------------------

from warpworm.recording.rerun_export import FOV_Y_DEG  # noqa: E402
from warpworm.recording.rollout import drawn_radii, layout_offsets, radius_scales  # noqa: E402


def _column(batches, name):
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def test_layout_offsets_grid_and_overlay():
    d = 0.075
    np.testing.assert_array_equal(layout_offsets(4, d, "overlay"), np.zeros((4, 3)))
    np.testing.assert_array_equal(layout_offsets(1, d), np.zeros((1, 3)))  # one worm stays where it is
    for n, spacing in ((2, None), (4, None), (5, 0.3), (9, None)):
        off = layout_offsets(n, d, "grid", spacing)
        step = 1.5 * d if spacing is None else spacing
        gaps = np.linalg.norm(off[:, None] - off[None], axis=-1)[np.triu_indices(n, 1)]
        assert gaps.min() == pytest.approx(step) and np.all(off[:, 2] == 0)
        np.testing.assert_allclose(off[:, 0].min() + off[:, 0].max(), 0, atol=1e-12)  # centred in x
        assert len(np.unique(off[:, 0].round(9))) == int(np.ceil(np.sqrt(n)))  # ceil(sqrt(n)) columns
    with pytest.raises(ValueError, match="--layout"):
        layout_offsets(2, d, "stack")
    with pytest.raises(ValueError, match="only --layout grid"):
        layout_offsets(2, d, "overlay", spacing=0.2)
    for bad in (0.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="--spacing"):
            layout_offsets(2, d, "grid", spacing=bad)


def test_grid_worms_do_not_overlap(traj):
    """Footprints (over every frame, at the rods' true radius) of up to 9 recorded worms, laid out
    as a grid, are disjoint; overlaid they are the same."""
    r = traj.worm.config.structure_radius
    lo = traj.positions.min(axis=(0, 2))[:, :2] - r  # (W, 2) per recorded worm
    hi = traj.positions.max(axis=(0, 2))[:, :2] + r
    for n in range(2, 10):
        off = layout_offsets(n, traj.worm.config.diameter)[:, :2]
        box_lo, box_hi = lo[np.arange(n) % 2] + off, hi[np.arange(n) % 2] + off
        for i in range(n):
            for j in range(i + 1, n):
                apart = np.any((box_hi[i] < box_lo[j]) | (box_hi[j] < box_lo[i]))
                assert apart, (n, i, j)
    off = layout_offsets(2, traj.worm.config.diameter, "overlay")[:, :2]
    assert np.all(lo[0] + off[0] < hi[1] + off[1]) and np.all(lo[1] + off[1] < hi[0] + off[0])


def test_radius_scales_and_drawn_radii():
    assert radius_scales(0.3) == (0.3, 0.3) and radius_scales("0.3") == (0.3, 0.3)
    assert radius_scales("0.3,0.8") == (0.3, 0.8) and radius_scales((1, 1)) == (1.0, 1.0)
    for bad in ("0", "-1", "a", "0.3,0.8,1", "nan", 0, (0.3, 0.0), True):
        with pytest.raises(ValueError, match="--radius-scale"):
            radius_scales(bad)
    from warpworm.worm import LatticeWormConfig

    cfg = LatticeWormConfig.from_toml()
    r = drawn_radii(cfg)  # the defaults: helices thin, muscles thicker than them, junctions thicker still
    assert r["structure"] == pytest.approx(0.3 * cfg.structure_radius)
    assert r["muscle"] == pytest.approx(0.8 * cfg.muscle_radius)
    assert r["structure"] < r["muscle"] < r["junction"]
    true = drawn_radii(cfg, 1)
    assert (true["structure"], true["muscle"]) == (cfg.structure_radius, cfg.muscle_radius)


def test_rrd_layout_radii_and_camera(traj, tmp_path):
    from rerun.chunk import RrdReader

    worm = traj.worm
    off = layout_offsets(2, worm.config.diameter)
    path = write_rrd(traj, tmp_path / "grid.rrd")  # defaults: grid, radius scale 0.3,0.8
    ents = read_rrd_entities(path)
    for k, w in enumerate(traj.worms):
        # each worm's entities sit under its own transform, moved by its offset; the data stay physical
        np.testing.assert_allclose(_column(ents[f"/world/worm{w}"], "Transform3D:translation")[0][0], off[k], atol=1e-7)
        target = np.array(_column(ents[f"/world/worm{w}/target"], "Points3D:positions"))
        np.testing.assert_allclose(target[:, 0], traj.targets[:, k], atol=1e-7)
        trail = _column(ents[f"/world/worm{w}/trail"], "LineStrips3D:strips")
        np.testing.assert_allclose(np.asarray(trail[-1][0])[-1], traj.terminus[-1, k], atol=1e-7)
        shown = traj.targets[:, k] + off[k]  # where the viewer draws the target: beside its own worm
        assert np.all(np.abs(shown[:, :2] - off[k, :2]) < 0.01)
    assert np.linalg.norm(off[0] - off[1]) == pytest.approx(1.5 * worm.config.diameter)
    radii = {
        n: np.concatenate(_column(ents[f"/world/worm0/{n}"], f"{a}:radii"))
        for n, a in (("structure", "LineStrips3D"), ("muscles", "LineStrips3D"), ("junctions", "Points3D"))
    }
    np.testing.assert_allclose(radii["structure"], 0.3 * worm.config.structure_radius, rtol=1e-6)
    np.testing.assert_allclose(radii["muscles"], 0.8 * worm.config.muscle_radius, rtol=1e-6)
    assert radii["junctions"].min() > radii["muscles"].max() > radii["structure"].max()
    # the default blueprint's eye sees the whole layout (every corner of its bounding box) in the view
    reader = RrdReader(str(path))
    eye = {}
    for chunk in reader.store(store=reader.blueprints()[0]).stream():
        rb = chunk.to_record_batch()
        for name in ("position", "look_target", "eye_up"):
            if f"EyeControls3D:{name}" in rb.schema.names:
                eye[name] = np.asarray(rb.column(f"EyeControls3D:{name}").to_pylist()[0][0])
    assert set(eye) == {"position", "look_target", "eye_up"}
    lo, hi = traj.display_bounds(off)
    assert np.all(lo <= eye["look_target"]) and np.all(eye["look_target"] <= hi)
    assert lo[0] < -0.05 and hi[0] > 0.05  # the box spans both worms
    axis = (eye["look_target"] - eye["position"]) / np.linalg.norm(eye["look_target"] - eye["position"])
    for corner in np.array(np.meshgrid(*zip(lo, hi))).reshape(3, -1).T:
        ray = (corner - eye["position"]) / np.linalg.norm(corner - eye["position"])
        assert np.degrees(np.arccos(np.clip(ray @ axis, -1, 1))) < 0.5 * FOV_Y_DEG
    # overlay and true radii: today's drawing
    ents = read_rrd_entities(write_rrd(traj, tmp_path / "overlay.rrd", layout="overlay", radius_scale=1))
    for w in traj.worms:
        np.testing.assert_array_equal(_column(ents[f"/world/worm{w}"], "Transform3D:translation")[0][0], 0)
    np.testing.assert_allclose(
        np.concatenate(_column(ents["/world/worm1/structure"], "LineStrips3D:radii")),
        worm.config.structure_radius,
        rtol=1e-6,
    )
    np.testing.assert_allclose(
        np.concatenate(_column(ents["/world/worm1/muscles"], "LineStrips3D:radii")),
        worm.config.muscle_radius,
        rtol=1e-6,
    )


def test_usd_layout_offsets_and_true_radii(traj, tmp_path):
    import json

    from pxr import Usd, UsdGeom

    worm = traj.worm
    off = layout_offsets(2, worm.config.diameter, spacing=0.2)
    path = write_usd(traj, tmp_path / "grid.usdc", spacing=0.2, radius_scale=(0.25, 0.9))
    assert validate_usd(path) == []
    stage = Usd.Stage.Open(str(path))
    meta = stage.GetMetadata("customLayerData")["warpworm"]
    assert meta["layout"] == "grid" and json.loads(meta["radius_scale"]) == [0.25, 0.9]
    nodes = np.concatenate(
        [np.arange(worm.model.rods[r].nodes.start, worm.model.rods[r].nodes.stop) for r in worm.helix_rods]
    )
    for k, w in enumerate(traj.worms):
        np.testing.assert_allclose(json.loads(meta["offsets_m"])[str(w)], off[k])
        prim = stage.GetPrimAtPath(f"/World/worm_{w}")
        ops = UsdGeom.Xformable(prim).GetOrderedXformOps()
        assert [op.GetOpType() for op in ops] == [UsdGeom.XformOp.TypeTranslate]
        np.testing.assert_allclose(np.array(ops[0].Get()), off[k])
        attr = prim.GetAttribute("warpworm:offset")
        assert attr.IsCustom() and np.allclose(np.array(attr.Get()), off[k])
        # points stay physical; the worm (and its target) is drawn moved by the offset
        curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/World/worm_{w}/structure"))
        np.testing.assert_allclose(np.array(curves.GetPointsAttr().Get(5)), traj.positions[5, k][nodes], atol=1e-7)
        to_world = np.array(curves.ComputeLocalToWorldTransform(5))  # row-vector convention: translation in row 3
        np.testing.assert_allclose(to_world[3, :3], off[k])
        target = UsdGeom.Sphere(stage.GetPrimAtPath(f"/World/worm_{w}/target_1"))
        at = np.array(target.ComputeLocalToWorldTransform(Usd.TimeCode.Default()))[3, :3]
        np.testing.assert_allclose(at, traj.targets[1, k] + off[k], atol=1e-7)
    for name, scale, true in (
        ("structure", 0.25, worm.config.structure_radius),
        ("muscles", 0.9, worm.config.muscle_radius),
    ):
        curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/World/worm_1/{name}"))
        np.testing.assert_allclose(np.array(curves.GetWidthsAttr().Get()), 2 * scale * true, rtol=1e-6)
        radius = UsdGeom.PrimvarsAPI(curves).GetPrimvar("radius")
        assert radius.GetInterpolation() == UsdGeom.Tokens.constant
        assert radius.Get() == pytest.approx(true)
    stage = Usd.Stage.Open(str(write_usd(traj, tmp_path / "overlay.usdc", layout="overlay", radius_scale=1)))
    ops = UsdGeom.Xformable(stage.GetPrimAtPath("/World/worm_1")).GetOrderedXformOps()
    np.testing.assert_array_equal(np.array(ops[0].Get()), 0)
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/worm_1/structure"))
    np.testing.assert_allclose(np.array(curves.GetWidthsAttr().Get()), 2 * worm.config.structure_radius, rtol=1e-6)


def test_record_cli_display_options(tmp_path, capsys):
    from warpworm.cli import main

    with pytest.raises(SystemExit) as ok:
        main(["record", "--help"])
    assert ok.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default grid)" in text and "1.5 x the lattice diameter" in text and "(default 0.3,0.8" in text
    for args, needle in (
        (["--layout", "overlay", "--spacing", "0.2"], "--spacing"),
        (["--spacing", "-1"], "--spacing"),
        (["--radius-scale", "0"], "--radius-scale"),
        (["--radius-scale", "thin"], "--radius-scale"),
        (["--layout", "stack"], "--layout"),
    ):
        with pytest.raises(SystemExit) as err:
            main(["record", "--activation", "all", "--rrd", str(tmp_path / "x.rrd"), *args])
        assert err.value.code == 2
        line = capsys.readouterr().err.strip()
        assert line.startswith("warpworm record: error:") and needle in line and "\n" not in line, line
    assert (
        main(
            [
                "record",
                "--activation",
                "side",
                "--worms",
                "2",
                "--usd",
                str(tmp_path / "s.usdc"),
                "--stride",
                "175",
                "--spacing",
                "0.25",
                "--radius-scale",
                "0.5",
                "--no-progress",
            ]
        )
        == 0
    )
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(tmp_path / "s.usdc"))
    xs = [
        np.array(UsdGeom.Xformable(stage.GetPrimAtPath(f"/World/worm_{w}")).GetOrderedXformOps()[0].Get())
        for w in (0, 1)
    ]
    assert np.linalg.norm(xs[1] - xs[0]) == pytest.approx(0.25)
    widths = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/worm_0/muscles")).GetWidthsAttr().Get()
    assert widths[0] == pytest.approx(0.5 * 2 * 0.005)
    assert not list(tmp_path.glob("x.rrd"))


def test_worm_ground_plane_is_drawn_only_where_the_model_has_one(traj, tmp_path):
    from pxr import Usd, UsdGeom

    from warpworm.recording import PlaneInfo

    assert traj.plane is None  # the reaching worm has no ground plane: nothing drawn for one
    stage = Usd.Stage.Open(str(write_usd(traj, tmp_path / "none.usdc")))
    assert not stage.GetPrimAtPath("/World/ground_plane").IsValid()
    assert not any("ground_plane" in e for e in read_rrd_entities(write_rrd(traj, tmp_path / "none.rrd")))
    floor = float(traj.positions[..., 2].min()) - 0.01
    flat = dataclasses.replace(traj, plane=PlaneInfo(origin=[0.0, 0.0, floor], normal=[0.0, 0.0, 2.0]))
    off = layout_offsets(2, traj.worm.config.diameter)
    shown = traj.positions.astype(np.float64) + off[None, :, None, :]  # every node where it is drawn
    path = write_usd(flat, tmp_path / "plane.usdc")
    assert validate_usd(path) == []
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/ground_plane"))
    quad = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
    np.testing.assert_allclose(quad[:, 2], floor, atol=1e-6)
    np.testing.assert_allclose(np.array(mesh.GetNormalsAttr().Get()), [[0.0, 0.0, 1.0]])
    ents = read_rrd_entities(write_rrd(flat, tmp_path / "plane.rrd"))
    drawn = np.array(_column(ents["/world/ground_plane"], "Mesh3D:vertex_positions")[0], dtype=np.float64)
    for q in (quad, drawn):
        for axis in (0, 1):
            assert q[:, axis].min() < shown[..., axis].min() and q[:, axis].max() > shown[..., axis].max()
    np.testing.assert_allclose(drawn, quad, atol=1e-6)
    assert "/world/ground_plane/grid" in ents and "/world/worm1/structure" in ents
