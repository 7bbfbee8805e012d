"""Recording round trips (Rerun .rrd read back with rerun's reader, USD .usdc with pxr) and bad input."""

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
    nodes = np.concatenate([np.arange(traj.worm.model.rods[r].nodes.start, traj.worm.model.rods[r].nodes.stop)
                            for r in traj.worm.helix_rods])
    for f in (0, 7, traj.frame_count - 1):
        np.testing.assert_allclose(np.array(attr.Get(f)), traj.positions[f, 1][nodes], atol=1e-7)
    muscles = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/worm_0/muscles"))
    colors = UsdGeom.PrimvarsAPI(muscles).GetPrimvar("displayColor")
    assert colors.GetInterpolation() == UsdGeom.Tokens.uniform and len(colors.Get(3)) == 42
    assert len(muscles.GetExtentAttr().GetTimeSamples()) == traj.frame_count


def test_record_cli_writes_both(tmp_path, capsys):
    from warpworm.cli import main

    assert main(["record", "--activation", "level:3", "--rrd", str(tmp_path / "a.rrd"), "--usd",
                 str(tmp_path / "a.usdc"), "--stride", "175", "--no-progress"]) == 0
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
