"""Recording any model (the continuum snake on its ground plane, a clamped rod without one) to
Rerun and USD: the frames are the solver's state, and the plane is drawn where the model has it."""

import dataclasses
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import warpworm
from warpworm.recording import PlaneInfo, plane_of, trajectory_of_model
from warpworm.recording.model_rollout import model_radius_scale
from warpworm.recording.plane import plane_frame, plane_grid_lines, plane_quad, rotation_from_z, up_direction
from warpworm.recording.rerun_export import read_rrd_entities, write_rrd
from warpworm.recording.usd_export import validate_usd, write_usd

STEPS, STRIDE = 150, 20  # frames at 0, 20, ..., 140 and the last step, 150


@pytest.fixture(scope="module")
def snake():
    model = warpworm.build_continuum_snake(2, device="cpu", dtype="float64")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "dt = .* leaves less than a 2x margin", UserWarning)
        solver = warpworm.RodSolver(model, dt=warpworm.snake.SnakeSettings().step_dt)
    state, control = model.state(), model.control()
    traj = trajectory_of_model(model, solver, state, control, STEPS, STRIDE, metadata=dict(case="snake"))
    return model, solver, state, traj


@pytest.fixture(scope="module")
def rod():
    """A clamped rod sagging under gravity: a model without a ground plane."""
    b = warpworm.RodAssemblyBuilder()
    r = b.add_rod(warpworm.straight_rod_nodes(length=0.2, elements=10), radius=5e-3, density=1e3, youngs_modulus=1e6)
    b.clamp_end(r)
    b.set_gravity([0.0, 0.0, -9.81])
    model = b.finalize(num_worlds=1, dtype="float64", device="cpu")
    solver = warpworm.RodSolver(model, dt=2e-5)
    return model, trajectory_of_model(model, solver, model.state(), model.control(), 25, 10)


def _rerun_cli() -> str:
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else shutil.which("rerun")


def _column(batches, name):
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def test_snake_trajectory_is_the_solver_state(snake):
    model, solver, state, traj = snake
    r = warpworm.snake.SnakeSettings().base_radius
    assert traj.frame_count == 9 and traj.positions.shape == (9, 2, 51, 3) and traj.radii.shape == (9, 2, 50)
    np.testing.assert_array_equal(traj.step, [0, 20, 40, 60, 80, 100, 120, 140, 150])
    np.testing.assert_allclose(traj.time, traj.step * solver.dt)
    np.testing.assert_allclose(traj.time_codes[-1], 7.5)
    np.testing.assert_allclose(traj.time[-1], state.times()[0])
    np.testing.assert_array_equal(traj.positions[-1], state.positions().astype(np.float32))
    np.testing.assert_array_equal(traj.positions[0, 0], model.host.x_rest.astype(np.float32))
    assert not traj.unstable.any() and traj.worlds == [0, 1]
    np.testing.assert_allclose(traj.radii, r, rtol=1e-3)  # the rod barely stretches in 15 ms
    np.testing.assert_allclose(traj.rod_radii(0, 0), [r], rtol=1e-6)
    np.testing.assert_allclose(traj.node_radii(3, 1), r, rtol=1e-3)
    assert traj.plane is not None
    np.testing.assert_allclose(traj.plane.origin, [0.0, -r, 0.0])
    np.testing.assert_allclose(traj.plane.normal, [0.0, 1.0, 0.0])
    assert traj.metadata["case"] == "snake" and traj.metadata["rods"] == ["rod0"]
    off = traj.layout_offsets()  # side by side, in the plane
    np.testing.assert_allclose(off @ traj.plane.normal, 0.0)
    assert np.linalg.norm(off[1] - off[0]) > 0.35  # more than the snake's length apart
    np.testing.assert_array_equal(traj.layout_offsets("overlay"), 0.0)


def test_snake_usd_has_the_plane(snake, tmp_path):
    from pxr import Usd, UsdGeom

    _, _, _, traj = snake
    r = warpworm.snake.SnakeSettings().base_radius
    for layout in ("grid", "overlay"):
        path = write_usd(traj, tmp_path / f"snake_{layout}.usdc", layout=layout)
        assert validate_usd(path) == []
        stage = Usd.Stage.Open(str(path))
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y  # the plane's normal is y
        assert stage.GetTimeCodesPerSecond() == pytest.approx(1.0 / traj.frame_dt)
        assert stage.GetEndTimeCode() == pytest.approx(7.5)
        prim = stage.GetPrimAtPath("/World/ground_plane")
        assert prim.IsValid() and prim.IsA(UsdGeom.Mesh)
        mesh = UsdGeom.Mesh(prim)
        quad = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
        assert quad.shape == (4, 3) and list(mesh.GetFaceVertexCountsAttr().Get()) == [4]
        np.testing.assert_allclose(quad[:, 1], -r, atol=1e-9)  # in the plane y = -r
        np.testing.assert_allclose(np.array(mesh.GetNormalsAttr().Get()), [[0.0, 1.0, 0.0]])
        e = quad[[1, 3]] - quad[0]  # counter-clockwise seen from +y
        assert np.cross(e[0], e[1]) @ [0, 1, 0] > 0
        np.testing.assert_allclose(np.array(prim.GetAttribute("warpworm:origin").Get()), [0.0, -r, 0.0])
        np.testing.assert_allclose(np.array(prim.GetAttribute("warpworm:normal").Get()), [0.0, 1.0, 0.0])
        assert mesh.GetDoubleSidedAttr().Get() and mesh.GetDisplayOpacityAttr().Get()[0] < 1.0
        assert stage.GetPrimAtPath("/World/ground_plane_grid").IsA(UsdGeom.BasisCurves)
        # the quad covers every world's rod over the whole recording, where it is drawn, with room to spare
        drawn = []
        for k, w in enumerate(traj.worlds):
            curves = UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/World/world_{w}/rods"))
            assert list(curves.GetCurveVertexCountsAttr().Get()) == [51]
            assert len(curves.GetPointsAttr().GetTimeSamples()) == traj.frame_count
            for code in curves.GetPointsAttr().GetTimeSamples():
                x = np.array(curves.GetPointsAttr().Get(code), dtype=np.float64)
                move = np.array(curves.ComputeLocalToWorldTransform(code))[3, :3]
                drawn.append(x + move)
            f = traj.frame_count - 1
            np.testing.assert_allclose(np.array(curves.GetPointsAttr().Get(7.5)), traj.positions[f, k], atol=1e-7)
            widths = np.array(curves.GetWidthsAttr().Get(7.5))
            np.testing.assert_allclose(widths, 2 * r, rtol=1e-3)
        drawn = np.concatenate(drawn)
        for axis in (0, 2):
            lo, hi = drawn[:, axis].min(), drawn[:, axis].max()
            assert quad[:, axis].min() < lo - 0.05 and quad[:, axis].max() > hi + 0.05, (layout, axis)
        meta = stage.GetMetadata("customLayerData")["warpworm"]
        assert meta["layout"] == layout and '"normal": [0.0, 1.0, 0.0]' in meta["plane"]


def test_snake_rrd_has_the_plane(snake, tmp_path):
    _, _, _, traj = snake
    r = warpworm.snake.SnakeSettings().base_radius
    path = write_rrd(traj, tmp_path / "snake.rrd")
    assert path.stat().st_size > 0
    ents = read_rrd_entities(path)
    for name in ("/world/ground_plane", "/world/ground_plane/grid", "/world/world0/rods", "/world/world1/rods"):
        assert name in ents, sorted(ents)
    quad = np.array(_column(ents["/world/ground_plane"], "Mesh3D:vertex_positions")[0], dtype=np.float64)
    assert quad.shape == (4, 3)
    np.testing.assert_allclose(quad[:, 1], -r, atol=1e-9)
    np.testing.assert_allclose(
        np.array(_column(ents["/world/ground_plane"], "Mesh3D:vertex_normals")[0]), [[0, 1, 0]] * 4
    )
    assert (_column(ents["/world/ground_plane"], "Mesh3D:albedo_factor")[0][0] & 0xFF) < 255  # alpha
    grid = _column(ents["/world/ground_plane/grid"], "LineStrips3D:strips")[0]
    np.testing.assert_allclose(np.concatenate([np.asarray(s) for s in grid])[:, 1], -r, atol=1e-9)
    off = traj.layout_offsets()
    for k, w in enumerate(traj.worlds):
        moved = _column(ents[f"/world/world{w}"], "Transform3D:translation")[0][0]
        np.testing.assert_allclose(moved, off[k], atol=1e-7)
        strips = _column(ents[f"/world/world{w}/rods"], "LineStrips3D:strips")
        assert len(strips) == traj.frame_count
        np.testing.assert_allclose(np.asarray(strips[-1][0]), traj.positions[-1, k], atol=1e-7)
        radii = np.concatenate(_column(ents[f"/world/world{w}/rods"], "LineStrips3D:radii"))
        np.testing.assert_allclose(radii, r, rtol=1e-3)
        for axis in (0, 2):  # the quad covers the drawn rod
            x = traj.positions[:, k, :, axis] + off[k, axis]
            assert quad[:, axis].min() < x.min() and quad[:, axis].max() > x.max()
    verify = subprocess.run([_rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr[-1000:]


def test_model_without_plane_draws_none(snake, rod, tmp_path):
    from pxr import Usd, UsdGeom

    model, traj = rod
    assert model.plane is None and plane_of(model) is None and traj.plane is None
    np.testing.assert_array_equal(traj.step, [0, 10, 20, 25])
    assert traj.positions[-1, 0, -1, 2] < traj.positions[0, 0, -1, 2]  # the tip sags
    flat = dataclasses.replace(snake[3], plane=None)  # the snake's frames, the plane left out
    for name, t in (("rod", traj), ("snake", flat)):
        stage = Usd.Stage.Open(str(write_usd(t, tmp_path / f"{name}.usdc")))
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
        assert not stage.GetPrimAtPath("/World/ground_plane").IsValid()
        assert not stage.GetPrimAtPath("/World/ground_plane_grid").IsValid()
        assert stage.GetPrimAtPath("/World/world_0/rods").IsValid()
        assert "plane" not in stage.GetMetadata("customLayerData")["warpworm"]
        ents = read_rrd_entities(write_rrd(t, tmp_path / f"{name}.rrd"))
        assert "/world/world0/rods" in ents and not any("ground_plane" in e for e in ents)


def test_plane_frame_and_quad():
    for n in ([0, 1, 0], [0, 0, -1], [1, 2, 3], [-1e-3, 1, 0]):
        u, v, m = plane_frame(n)
        frame = np.stack([u, v, m])
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(np.cross(u, v), m, atol=1e-12)
        np.testing.assert_allclose(m, np.asarray(n) / np.linalg.norm(n))
        plane = PlaneInfo(origin=[0.1, -0.2, 0.3], normal=n)
        pts = np.random.default_rng(0).normal(size=(50, 3))
        quad = plane_quad(plane, pts, pad=0.01)
        np.testing.assert_allclose((quad - plane.origin) @ plane.normal, 0.0, atol=1e-12)  # in the plane
        a, b = (pts - plane.origin) @ u, (pts - plane.origin) @ v
        qa, qb = (quad - plane.origin) @ u, (quad - plane.origin) @ v
        assert qa.min() < a.min() and qa.max() > a.max() and qb.min() < b.min() and qb.max() > b.max()
        for line in plane_grid_lines(plane, quad):
            np.testing.assert_allclose((line - plane.origin) @ plane.normal, 0.0, atol=1e-12)
    np.testing.assert_allclose(plane_frame([0, 1, 0])[0], [1, 0, 0])
    assert up_direction(PlaneInfo([0, 0, 0], [0.2, -1, 0.1])).tolist() == [0, -1, 0]
    assert up_direction(None).tolist() == [0, 0, 1]
    for up in ([0, 1, 0], [0, 0, -1], [1, 0, 0]):
        np.testing.assert_allclose(rotation_from_z(up) @ [0, 0, 1], up, atol=1e-12)
    with pytest.raises(ValueError, match="zero vector"):
        PlaneInfo([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="three finite"):
        PlaneInfo([0, 0], [0, 0, 1])


def test_bad_input_is_refused(snake, rod):
    model, solver, state, _ = snake
    for kw, needle in (
        (dict(steps=-1), "steps"),
        (dict(steps=10, frame_stride=0), "frame_stride"),
        (dict(steps=10, worlds=[2]), "worlds"),
        (dict(steps=1.5), "steps"),
    ):
        kw = dict(dict(frame_stride=5), **kw)
        with pytest.raises(ValueError, match=needle):
            trajectory_of_model(model, solver, state, model.control(), **kw)
    with pytest.raises(ValueError, match="solver"):
        trajectory_of_model(rod[0], solver, state, model.control(), 10)
    assert model_radius_scale("0.5") == 0.5 and model_radius_scale((2, 2)) == 2.0
    with pytest.raises(ValueError, match="one factor"):
        model_radius_scale((0.3, 0.8))
