"""The rerun recording (handtrack.viz.rerun), read back with rerun's dataframe API."""

import sys

import cv2
import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.errors import InputError
from handtrack.io import read_camera, read_poses
from handtrack.model import HandModel
from handtrack.sinks import ThreadedSink
from handtrack.tracking import Tracker
from handtrack.viz.rerun import INSTALL_HINT, RerunRecorder, record_track

rr = pytest.importorskip("rerun", reason="rerun-sdk (the rerun extra) is not installed")
pytest.importorskip("datafusion", reason="the read-back needs rerun-sdk[catalog]")

FPS = 25.0
N = 5


def read_back(path):
    """``(per-frame table, static table)`` of a recording, pandas, by the 'frame' index."""
    store = rr.chunk.RrdReader(path).stream().collect()
    return store.reader(index="frame").to_pandas(), store.reader(index=None).to_pandas(), store


def cell(table, column, frame):
    """One cell as a float array (rerun stores a batch per row: a list of instances)."""
    row = table.loc[table["frame"] == frame, column].iloc[0]
    return np.array([np.asarray(v, float) for v in row])


@pytest.fixture(scope="module")
def scene():
    """A camera with skew and an off-centre principal point, a hand and five poses."""
    K = np.array([[300.0, 0.5, 150.0], [0.0, 310.0, 130.0], [0.0, 0.0, 1.0]])
    cam = Camera(320, 240, K)
    model = HandModel.default("left")
    shape = np.ones((16, 3))
    shape[:, 2] = 0.8  # thinner parts: the sections' ellipses differ from a circle
    tracker = Tracker(model, cam, shape=shape)
    rng = np.random.default_rng(0)
    results = []
    for k in range(N):
        q = model.rest_pose(translation=(10.0 * k, 20, 420), rotvec=(np.pi, 0.1 * k, 0))
        lo, hi = model.dof_limits.T
        q[6:] = lo + (hi - lo) * rng.uniform(0.2, 0.5, 20)
        results.append(tracker.result(10 + k, q, residual_px={"edges": 1.0 + k, "flow": 0.5},
                                      confidence=0.8 - 0.1 * k, lost=k == 3))
    images = [np.full((240, 320, 3), (40 + 20 * k, 90, 160), np.uint8) for k in range(N)]
    return model, cam, results, images


@pytest.fixture(scope="module")
def recording(scene, tmp_path_factory):
    model, cam, results, images = scene
    path = tmp_path_factory.mktemp("rrd") / "track.rrd"
    with RerunRecorder(path, model, cam, fps=FPS) as out:
        for image, r in zip(images, results, strict=True):
            out.write(image, r)
    return path, *read_back(path)


def test_entity_paths_frames_and_a_joint(scene, recording):
    model, cam, results, _ = scene
    path, table, static, _ = recording
    entities = {c.split(":")[0] for c in table.columns if c.startswith("/")}
    parts = {f"/hand/parts/{name}" for name in model.part_names}
    assert {"/camera/image", "/camera/image/wireframe", "/camera/image/bones",
            "/camera/image/keypoints", "/hand/joints", "/hand/bones", "/metrics/confidence",
            "/metrics/lost", "/metrics/residual/edges", "/metrics/residual/flow",
            "/joint_angles_deg/thumb", "/joint_angles_deg/little"} | parts <= entities
    assert list(table["frame"]) == [r.index for r in results]
    seconds = table["video_time"].dt.total_seconds().to_numpy()
    np.testing.assert_allclose(seconds, [r.index / FPS for r in results], atol=1e-6)
    for r in (results[0], results[-1]):
        xyz = cell(table, "/hand/joints:Points3D:positions", r.index)
        np.testing.assert_allclose(xyz, r.joints3d, atol=1e-3)  # mm, stored as float32
    assert not list(path.parent.glob(".*tmp*"))  # the temporary file was renamed


def test_parts_are_the_models_solids_in_the_camera_frame(scene, recording):
    """The palm frame sits at the wrist; each rounded tip ends at its fingertip keypoint."""
    model, _, results, _ = scene
    _, table, _, _ = recording
    r = results[2]
    t = cell(table, "/hand/parts/palm:Transform3D:translation", r.index)[0]
    np.testing.assert_allclose(t, r.joints3d[0], atol=1e-3)
    for finger, tip in (("thumb", 4), ("index", 8), ("little", 20)):
        e = f"/hand/parts/{finger}_distal"
        t = cell(table, f"{e}:Transform3D:translation", r.index)[0]
        M = cell(table, f"{e}:Transform3D:mat3x3", r.index)[0].reshape(3, 3, order="F")
        length = cell(table, f"{e}:Capsules3D:lengths", r.index)[0]
        radius = cell(table, f"{e}:Capsules3D:radii", r.index)[0]
        # the capsule runs along the part's +y; its far sphere ends a radius further on
        np.testing.assert_allclose(t + M @ [0.0, length + radius, 0.0], r.joints3d[tip],
                                   atol=1e-2)
        # the part's z is squashed to the section's thickness over width
        w, _, th = model.part_dims[model.part_names.index(f"{finger}_distal")] * [1, 1, 0.8]
        assert np.linalg.norm(M[:, 2]) == pytest.approx(th / w, rel=1e-5)
        assert radius == pytest.approx(w / 2, rel=1e-5)


def test_scalars_are_the_frame_results(scene, recording):
    model, _, results, _ = scene
    _, table, _, _ = recording
    for r in results:
        assert cell(table, "/metrics/confidence:Scalars:scalars", r.index)[0] == pytest.approx(
            r.confidence)
        assert cell(table, "/metrics/lost:Scalars:scalars", r.index)[0] == float(r.lost)
        assert cell(table, "/metrics/residual/edges:Scalars:scalars", r.index)[0] == (
            r.residual_px["edges"])
        index = cell(table, "/joint_angles_deg/index:Scalars:scalars", r.index)
        np.testing.assert_allclose(index, np.rad2deg(r.q[10:14]))  # index_mcp_abd..dip_flex


def test_series_are_named_after_the_dofs(recording):
    _, _, static, _ = recording
    names = static["/joint_angles_deg/thumb:SeriesLines:names"].iloc[0]
    assert list(names) == ["thumb_cmc_abd", "thumb_cmc_flex", "thumb_mcp_flex", "thumb_ip_flex"]


def test_the_pinhole_maps_the_3d_joints_onto_the_2d_keypoints(scene, recording):
    """The pinhole is the camera's; 2D is shifted half a pixel, rerun's pixel centres."""
    _, cam, results, _ = scene
    _, table, static, _ = recording
    K = np.asarray(static["/camera/image:Pinhole:image_from_camera"].iloc[0][0], float)
    K = K.reshape(3, 3, order="F")  # column-major, as rerun stores a Mat3x3
    np.testing.assert_allclose(K[:2, 2], cam.K[:2, 2] + 0.5)
    assert K[0, 1] == pytest.approx(cam.K[0, 1])
    r = results[1]
    uv = cell(table, "/camera/image/keypoints:Points2D:positions", r.index)
    np.testing.assert_allclose(uv, r.joints2d + 0.5, atol=1e-3)
    xyz = cell(table, "/hand/joints:Points3D:positions", r.index)
    h = xyz @ K.T
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], uv, atol=1e-2)  # px


def test_video_frames_are_stored_as_jpeg_and_decode(scene, recording):
    _, _, _, images = scene
    _, table, _, _ = recording
    blob = table["/camera/image:EncodedImage:blob"].iloc[2][0]
    image = cv2.imdecode(np.asarray(blob, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == images[2].shape
    assert np.abs(image.astype(int) - images[2]).mean() < 2  # grey levels: JPEG of a flat frame


def test_two_recorders_keep_their_own_frames(scene, tmp_path):
    model, cam, results, images = scene
    a = RerunRecorder(tmp_path / "a.rrd", model, cam, fps=FPS, jpeg_quality=None)
    b = RerunRecorder(tmp_path / "b.rrd", model, cam, fps=FPS)
    for k, r in enumerate(results):
        (a if k % 2 == 0 else b).write(images[k], r)
    a.close()
    b.close()
    ta, _, _ = read_back(tmp_path / "a.rrd")
    tb, _, _ = read_back(tmp_path / "b.rrd")
    assert list(ta["frame"]) == [r.index for r in results[0::2]]
    assert list(tb["frame"]) == [r.index for r in results[1::2]]
    assert "/camera/image:Image:buffer" in ta.columns  # jpeg_quality=None: raw pixels


def test_a_recorder_in_a_thread_records_what_it_does_inline(scene, recording, tmp_path):
    """What ``handtrack track --rerun`` runs: the recorder behind a ThreadedSink."""
    model, cam, results, images = scene
    _, inline, inline_static, _ = recording
    path = tmp_path / "threaded.rrd"
    sink = ThreadedSink(RerunRecorder(path, model, cam, fps=FPS), name="test-rerun")
    for image, r in zip(images, results, strict=True):
        sink.write(image, r)
    sink.close(ok=True)
    table, static, store = read_back(path)
    assert list(table["frame"]) == [r.index for r in results]
    assert set(table.columns) == set(inline.columns)
    assert set(static.columns) == set(inline_static.columns)
    for r in results:
        for column in ("/hand/joints:Points3D:positions",
                       "/camera/image/keypoints:Points2D:positions",
                       "/hand/parts/palm:Transform3D:translation",
                       "/joint_angles_deg/thumb:Scalars:scalars"):
            np.testing.assert_array_equal(cell(table, column, r.index),
                                          cell(inline, column, r.index))
    props = store.reader(index=None, contents="/__properties/**").to_pandas()
    assert props["property:handtrack:complete"].iloc[0][0]
    assert props["property:handtrack:frames"].iloc[0][0] == N


def test_an_interrupted_run_keeps_its_frames_marked_incomplete(scene, tmp_path):
    model, cam, results, images = scene
    path = tmp_path / "cut.rrd"
    out = RerunRecorder(path, model, cam, fps=FPS)
    for k in range(3):
        out.write(images[k], results[k])
        assert not path.exists()  # nothing at the target while recording
    out.close(ok=False)
    table, _, store = read_back(path)
    assert list(table["frame"]) == [r.index for r in results[:3]]
    props = store.reader(index=None, contents="/__properties/**").to_pandas()
    assert not props["property:handtrack:complete"].iloc[0][0]
    assert props["property:handtrack:frames"].iloc[0][0] == 3
    assert [p.name for p in tmp_path.iterdir()] == ["cut.rrd"]


def test_a_recorder_closed_before_any_frame_leaves_no_file(scene, tmp_path):
    model, cam, _, _ = scene
    RerunRecorder(tmp_path / "none.rrd", model, cam, fps=FPS).close(ok=False)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="no frames"):
        RerunRecorder(tmp_path / "none.rrd", model, cam, fps=FPS).close(ok=True)
    assert list(tmp_path.iterdir()) == []


def test_without_rerun_sdk_the_error_names_the_extra(scene, tmp_path, monkeypatch):
    model, cam, _, _ = scene
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    with pytest.raises(InputError, match="rerun extra") as err:
        RerunRecorder(tmp_path / "x.rrd", model, cam, fps=FPS)
    assert INSTALL_HINT in str(err.value) and "\n" not in str(err.value)


def test_a_lost_frame_draws_the_model_grey(scene, recording):
    _, _, results, _ = scene
    _, table, _, _ = recording
    column = "/hand/parts/index_proximal:Cylinders3D:colors"
    lost = {r.index for r in results if r.lost}
    colours = {r.index: int(table.loc[table["frame"] == r.index, column].iloc[0][0])
               for r in results}
    assert len(lost) == 1 and len(set(colours.values())) == 2
    assert all((colours[i] == colours[min(lost)]) == (i in lost) for i in colours)


def test_record_track_puts_each_result_over_the_frame_of_its_index(scene, tmp_path):
    model, cam, results, _ = scene
    # frames 8..16 (results are 10..14), frame 12 missing: its result has no picture
    frames = [(i, np.full((240, 320, 3), 10 * i, np.uint8)) for i in range(8, 17) if i != 12]
    record_track(tmp_path / "run.rrd", results, iter(frames), model, cam, fps=FPS)
    table, _, _ = read_back(tmp_path / "run.rrd")
    assert list(table["frame"]) == [r.index for r in results]
    for r in results:
        blob = table.loc[table["frame"] == r.index, "/camera/image:EncodedImage:blob"].iloc[0]
        if r.index == 12:
            assert blob is None
            continue
        image = cv2.imdecode(np.asarray(blob[0], np.uint8), cv2.IMREAD_GRAYSCALE)
        assert abs(float(image.mean()) - 10 * r.index) < 2


def test_a_recorder_needs_somewhere_to_record(scene):
    model, cam, _, _ = scene
    with pytest.raises(ValueError, match="nothing to record to"):
        RerunRecorder(None, model, cam, fps=FPS)


# --------------------------------------------------------------- handtrack track --rerun
@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    """``handtrack track --rerun`` on three frames of a small synthetic sequence."""
    from handtrack.cli import main

    root = tmp_path_factory.mktemp("track_rerun")
    seq = root / "seq"
    assert main(["synth", "rotate-flex", str(seq), "--frames", "3", "--size", "160x120",
                 "--shape-error", "0", "--init-noise", "0", "--light", "top", "--quiet"]) == 0
    rrd = root / "view" / "track.rrd"

    def argv(out, rerun):
        return ["track", seq / "frames", "--init", seq / "init.json", "--camera",
                seq / "camera.json", "--strategy", "image", "--refine-frames", "0",
                "--out", out, "--rerun", rerun, "--quiet"]

    assert main([str(a) for a in argv(root / "out", rrd)]) == 0
    return seq, root, rrd, argv


def test_track_records_what_it_wrote_to_poses_json(tracked):
    """The recorder over a run's results and the frames, as the command runs it."""
    seq, root, rrd, _ = tracked
    poses = read_poses(root / "out" / "poses.json")
    table, static, _ = read_back(rrd)
    assert list(table["frame"]) == list(poses.index)
    assert table["/camera/image:EncodedImage:blob"].notna().all()  # every frame's picture
    last = int(poses.index[-1])
    np.testing.assert_allclose(cell(table, "/hand/joints:Points3D:positions", last),
                               poses.joints3d[-1], atol=1e-3)
    cam = read_camera(seq / "camera.json")
    resolution = static["/camera/image:Pinhole:resolution"].iloc[0][0]
    assert list(resolution) == [cam.width, cam.height]


def test_track_refuses_to_overwrite_a_recording(tracked, cli, tmp_path):
    _, _, rrd, argv = tracked
    cli.one_line_error(argv(tmp_path / "out", rrd), rrd, "--force")


def test_track_without_rerun_sdk_is_a_one_line_error(tracked, cli, monkeypatch, tmp_path):
    _, _, _, argv = tracked
    monkeypatch.setitem(sys.modules, "rerun", None)
    out = tmp_path / "new.rrd"
    cli.one_line_error(argv(tmp_path / "out", out), INSTALL_HINT)
    assert not out.exists()
