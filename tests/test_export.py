"""``handtrack export`` and ``track --export``: BVH read back by an independent reader (bvhio,
Blender), the CSV and JSON tables read back by pandas, and their bad input."""

import dataclasses
import json
import shutil
import subprocess

import bvhio
import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from handtrack.camera import Camera
from handtrack.export import CAMERA_TO_BVH, bvh_motion, table_columns, write_bvh
from handtrack.io import PoseSequence, read_poses
from handtrack.model import DOF_NAMES, JOINT_NAMES, N_GLOBAL, HandModel

TOL_MM = 0.1  # the bar: the BVH's forward kinematics within 0.1 mm of joints3d


def bvh_joints(path, n_frames):
    """Every frame's 21 joint positions by bvhio's own forward kinematics, (F, 21, 3) mm."""
    root = bvhio.readAsHierarchy(str(path))
    joints = {j.Name: j for j, _, _ in root.layout()}
    out = []
    for n in range(n_frames):
        root.loadPose(n)
        out.append([list(joints[name].PositionWorld) for name in JOINT_NAMES])
    return np.array(out)


def random_poses(handedness="right", n=5, camera=None, seed=0):
    """Poses within the limits at a random shape, as ``PoseSequence.from_poses`` makes them."""
    rng = np.random.default_rng(seed)
    model = HandModel.default(handedness)
    q = np.stack([model.rest_pose(rotvec=(np.pi, 0, 0)) for _ in range(n)])
    q[:, 3:6] += rng.normal(0, 0.4, (n, 3))
    lo, hi = model.dof_limits.T
    q[:, N_GLOBAL:] = lo + rng.uniform(0, 1, (n, 20)) * (hi - lo)
    shape = rng.uniform(0.85, 1.15, (16, 3))
    camera = camera or Camera.from_fov(640, 480, 60)
    return PoseSequence.from_poses(model, camera, q, shape)


# ---------------------------------------------------------------------- BVH
def test_bvh_reproduces_the_tracked_joints_on_every_frame(tracked_run):
    """bvhio's forward kinematics of poses.bvh gives poses.json's joints3d on every frame,
    the frames tracked while the shape was refined included (those joints move their bones:
    position channels)."""
    poses = read_poses(tracked_run / "poses.json")
    assert poses.fps == 30.0  # a folder of images: handtrack track's default rate
    bvh = bvhio.readAsBvh(str(tracked_run / "poses.bvh"))
    assert bvh.FrameCount == len(poses) and bvh.FrameTime == pytest.approx(1 / 30)
    names = [j.Name for j, _, _ in bvh.Root.layout()]
    assert sorted(names) == sorted(JOINT_NAMES) and names[0] == "wrist"
    x = bvh_joints(tracked_run / "poses.bvh", len(poses))
    err = np.abs(x - poses.joints3d @ CAMERA_TO_BVH.T).max(axis=(1, 2))
    assert err.max() < TOL_MM, err
    layout = {j.Name: j for j, _, _ in bvh.Root.layout()}
    # the refinement moved the palm's length: the finger bases carry positions, the
    # phalanges (whose lengths are not refined) rotations only
    assert "Xposition" in layout["index_mcp"].Channels
    assert layout["index_pip"].Channels == ["Zrotation", "Yrotation", "Xrotation"]
    assert layout["index_tip"].Channels == [] and layout["index_tip"].Children == []
    # the OFFSETs are the refined shape's bones: the last frame's
    np.testing.assert_allclose(np.array(layout["index_pip"].Offset),
                               bvh_motion(poses).positions[-1, 6], atol=1e-4)


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_bvh_of_one_shape_is_rotations_only_and_exact(tmp_path, handedness):
    poses = random_poses(handedness)
    path = write_bvh(tmp_path / "p.bvh", poses, fps=24)
    bvh = bvhio.readAsBvh(str(path))
    assert bvh.FrameTime == pytest.approx(1 / 24)
    moving = [j.Name for j, _, _ in bvh.Root.layout() if "Xposition" in j.Channels]
    assert moving == ["wrist"]  # constant bones: only the root moves
    x = bvh_joints(path, len(poses))
    assert np.abs(x - poses.joints3d @ CAMERA_TO_BVH.T).max() < TOL_MM


def test_bvh_rest_pose_is_the_flat_hand_and_channels_are_the_joint_angles():
    """At rest (every channel zero) the skeleton is the flat hand of the poses' shape; a
    hinge's rotation is its joint angle about its axis."""
    poses = random_poses()
    m = bvh_motion(poses)
    model = HandModel.default()
    from handtrack.kinematics import keypoints3d

    rest = keypoints3d(model, np.zeros(26), poses.shape)
    x = np.zeros((21, 3))
    for k in range(1, 21):  # parents come before their children
        x[k] = x[m.parents[k]] + m.offsets[k]
    np.testing.assert_allclose(x, rest - rest[0], atol=1e-9)
    pip = DOF_NAMES.index("index_pip_flex")
    angle = Rotation.from_matrix(m.rotations[:, JOINT_NAMES.index("index_pip")]).magnitude()
    np.testing.assert_allclose(angle, np.abs(poses.q[:, pip]), atol=1e-9)


def test_bvh_turns_a_posed_camera_into_the_camera_frame(tmp_path):
    """With camera extrinsics the poses' world is not the camera frame: the camera's R
    turns the rotations, and the BVH still gives joints3d (camera frame)."""
    cam = Camera.from_fov(640, 480, 60)
    cam = dataclasses.replace(cam, R=Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix(),
                              t=np.array([10.0, -20.0, 30.0]))
    poses = random_poses(camera=cam)
    path = write_bvh(tmp_path / "p.bvh", poses, camera_rotation=cam.R)
    assert np.abs(bvh_joints(path, len(poses)) - poses.joints3d @ CAMERA_TO_BVH.T).max() < TOL_MM
    m = bvh_motion(poses, camera_rotation=cam.R)
    assert not m.moving[1:].any()


def test_bvh_keeps_the_video_time_over_missing_frames():
    poses = random_poses(n=4)
    gappy = dataclasses.replace(poses, index=np.array([2, 3, 5, 6]))
    m = bvh_motion(gappy, fps=10)
    assert len(m) == 5 and m.first_frame == 2 and m.frame_time == pytest.approx(0.1)
    np.testing.assert_array_equal(m.rotations[2], m.rotations[1])  # frame 4 holds frame 3
    np.testing.assert_array_equal(m.rotations[3], bvh_motion(poses).rotations[2])


_BLENDER_SCRIPT = r"""
import builtins, sys
import bpy
import io_anim_bvh.import_bvh as importer
# Debian's Blender 3.4 opens the file with mode 'rU', which Python 3.11 removed
importer.open = lambda f, mode="r", *a, **k: builtins.open(f, mode.replace("U", ""), *a, **k)
path, frame, bone = sys.argv[sys.argv.index("--") + 1:]
bpy.ops.import_anim.bvh(filepath=path, global_scale=1.0, use_fps_scale=False,
                        update_scene_fps=True, rotate_mode="NATIVE")
arm = bpy.context.selected_objects[0]
scene = bpy.context.scene
scene.frame_set(scene.frame_start + int(frame))
print("FPS", scene.render.fps / scene.render.fps_base)
print("HEAD", *(arm.matrix_world @ arm.pose.bones[bone].head))
"""


@pytest.mark.skipif(shutil.which("blender") is None,
                    reason="Blender is not installed (apt-get install blender)")
def test_blender_imports_the_bvh_with_the_fingertip_where_it_was(tracked_run, tmp_path):
    """Blender's own BVH importer (background mode) puts the index fingertip of the last
    frame where poses.json has it, in Blender's Z-up axes: (x, -z, y) of the BVH's."""
    poses = read_poses(tracked_run / "poses.json")
    script = tmp_path / "read_tip.py"
    script.write_text(_BLENDER_SCRIPT)
    frame = len(poses) - 1
    done = subprocess.run(["blender", "-b", "--factory-startup", "-noaudio", "--python", script,
                           "--", tracked_run / "poses.bvh", str(frame), "index_tip"],
                          capture_output=True, text=True, timeout=120)
    lines = {ln.split()[0]: ln.split()[1:] for ln in done.stdout.splitlines()
             if ln.startswith(("HEAD", "FPS"))}
    assert "HEAD" in lines, done.stdout + done.stderr
    tip = np.array(lines["HEAD"], float)
    x, y, z = poses.joints3d[frame, JOINT_NAMES.index("index_tip")] @ CAMERA_TO_BVH.T
    np.testing.assert_allclose(tip, [x, -z, y], atol=TOL_MM)
    assert float(lines["FPS"][0]) == pytest.approx(30.0)


# ---------------------------------------------------------------------- CSV and JSON
def test_csv_loads_with_pandas_in_one_call(tracked_run):
    poses = read_poses(tracked_run / "poses.json")
    table = pd.read_csv(tracked_run / "poses.csv")
    assert list(table.columns) == table_columns(poses)
    assert len(table.columns) == 4 + 63 + 42 + 20 and len(table) == len(poses)
    assert table["lost"].dtype == bool and table["frame"].dtype.kind == "i"
    np.testing.assert_array_equal(table["frame"], poses.index)
    np.testing.assert_allclose(table["time_s"], poses.index / 30.0)
    assert table["confidence"].isna().all()  # no detector ran: no confidence
    tip = table[["index_tip_x_mm", "index_tip_y_mm", "index_tip_z_mm"]].to_numpy()
    np.testing.assert_allclose(tip, poses.joints3d[:, 8], rtol=1e-12)
    np.testing.assert_allclose(table[["little_tip_u_px", "little_tip_v_px"]],
                               poses.joints2d[:, 20], rtol=1e-12)
    np.testing.assert_allclose(table["middle_pip_flex_deg"],
                               np.rad2deg(poses.q[:, DOF_NAMES.index("middle_pip_flex")]))


def test_json_is_the_same_table(tracked_run):
    """poses.table.json: the CSV's rows as objects, keyed by the CSV's columns."""
    rows = json.loads((tracked_run / "poses.table.json").read_text())
    table = pd.read_csv(tracked_run / "poses.csv")
    assert isinstance(rows, list) and len(rows) == len(table)
    assert list(rows[0]) == list(table.columns) and rows[0]["confidence"] is None
    back = pd.read_json(tracked_run / "poses.table.json", orient="records")
    numbers = table.columns.drop(["confidence", "lost"])
    np.testing.assert_allclose(back[numbers].to_numpy(), table[numbers].to_numpy(), rtol=1e-12,
                               atol=1e-12)
    assert read_poses(tracked_run / "poses.json").kind == "poses"  # not replaced by the table


def test_export_writes_each_format_beside_the_poses(tracked_run, tmp_path, cli, capsys):
    """The command writes what track --export wrote, byte for byte."""
    poses_path = shutil.copy(tracked_run / "poses.json", tmp_path / "poses.json")
    for name, fmt in (("poses.bvh", "bvh"), ("poses.csv", "csv"), ("poses.table.json", "json")):
        assert cli(["export", poses_path, "--format", fmt]) == 0
        assert f"wrote {tmp_path / name}" in capsys.readouterr().out
        assert (tmp_path / name).read_bytes() == (tracked_run / name).read_bytes()
    out = tmp_path / "other.csv"
    assert cli(["export", poses_path, "--format", "csv", "--out", out, "--fps", "10"]) == 0
    np.testing.assert_allclose(pd.read_csv(out)["time_s"], read_poses(poses_path).index / 10)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "other.csv", "poses.bvh", "poses.csv", "poses.json", "poses.table.json"]  # no temp


def test_export_bad_input_is_one_line_and_overwrites_nothing(tracked_run, tmp_path, cli):
    poses_path = shutil.copy(tracked_run / "poses.json", tmp_path / "poses.json")
    out = tmp_path / "o.bvh"
    out.write_text("keep")
    cli.one_line_error(["export", poses_path, "--format", "bvh", "--out", out], out, "--force")
    assert out.read_text() == "keep"
    cli.one_line_error(["export", tmp_path / "none.json", "--format", "csv"], "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "handtrack/poses/1", "frames": []}')
    cli.one_line_error(["export", bad, "--format", "csv", "--out", tmp_path / "b.csv"], "bad.json")
    cli.one_line_error(["export", poses_path, "--format", "fbx"], "--format", "fbx")
    cli.one_line_error(["export", poses_path, "--format", "csv", "--fps", "0"], "--fps")
    cli.one_line_error(["export", poses_path, "--format", "csv", "--out", poses_path],
                       "poses file itself")
    assert not (tmp_path / "b.csv").exists() and not (tmp_path / "poses.csv").exists()
    assert read_poses(poses_path).kind == "poses"


def test_track_export_refuses_to_overwrite_an_export_before_tracking(tracked_run, tmp_path,
                                                                   cli):
    """An earlier poses.bvh without --force: refused at once (nothing is tracked)."""
    (tmp_path / "poses.bvh").write_text("keep")
    cli.one_line_error(["track", tracked_run / "no-such-input", "--out", tmp_path,
                        "--export", "csv,bvh"], tmp_path / "poses.bvh", "--force")
    assert (tmp_path / "poses.bvh").read_text() == "keep"
    cli.one_line_error(["track", tracked_run / "x", "--export", "bvh,obj"], "--export", "obj")
