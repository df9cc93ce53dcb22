"""Reading and writing handtrack's files, with validation (``docs/formats.md``).

Every JSON file carries ``"format": "handtrack/<kind>/1"``; readers also accept a
file without that key. Every reader raises :class:`~handtrack.errors.InputError`
naming the file and the problem (the command line turns it into one line on stderr
and exit status 2), never a ``KeyError`` or a traceback.

Files
-----
- ``camera.json`` -> :class:`~handtrack.camera.Camera` (:func:`read_camera`,
  :func:`write_camera`).
- ``init.json`` -> :class:`InitKeypoints` (:func:`read_init`, :func:`write_init`).
- ``poses.json`` / ``groundtruth.json`` -> :class:`PoseSequence` (:func:`read_poses`,
  :func:`write_poses`).
- A folder of images or a video -> :class:`FrameSource` (:func:`open_frames`).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .camera import Camera
from .errors import InputError
from .kinematics import keypoints3d
from .model import DOF_NAMES, JOINT_NAMES, N_DOF, N_GLOBAL, N_PARTS, HandModel

__all__ = [
    "IMAGE_SUFFIXES",
    "FrameSource",
    "InitKeypoints",
    "KeypointDetections",
    "PoseSequence",
    "camera_from_dict",
    "format_tag",
    "open_frames",
    "read_camera",
    "read_init",
    "read_json",
    "read_keypoints",
    "read_poses",
    "write_camera",
    "write_init",
    "write_json",
    "write_keypoints",
    "write_poses",
]

#: Image files a frame folder may hold (case-insensitive).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
_DIST_LENGTHS = (4, 5, 8, 12, 14)  # the lengths OpenCV accepts


def format_tag(kind: str) -> str:
    """The ``"format"`` value of a file kind, e.g. ``"handtrack/camera/1"``."""
    return f"handtrack/{kind}/1"


# ---------------------------------------------------------------------- JSON basics
def read_json(path: str | Path, kinds: str | tuple[str, ...]) -> dict:
    """Read a handtrack JSON file and check its ``"format"`` tag.

    Parameters
    ----------
    path : str or Path
    kinds : str or tuple of str
        Accepted kinds (``"camera"``, ``"init"``, ...). A file without a ``"format"``
        key is accepted; one with another kind or version is not.

    Returns
    -------
    data : dict
        The top-level object.
    """
    path = Path(path)
    kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
    if not path.exists():
        raise InputError(path, "no such file")
    if path.is_dir():
        raise InputError(path, "is a folder, expected a JSON file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, f"cannot read ({err.__class__.__name__})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(
            path, f"not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})"
        ) from None
    if not isinstance(data, dict):
        raise InputError(path, "expected a JSON object at the top level")
    tag = data.get("format")
    if tag is not None:
        wanted = [format_tag(k) for k in kinds]
        if tag not in wanted:
            raise InputError(path, f"format is {tag!r}, expected {' or '.join(map(repr, wanted))}")
    return data


def write_json(path: str | Path, data: dict) -> Path:
    """Write ``data`` as indented JSON, atomically (a temporary file, then a rename).

    Floats are written with ``repr`` precision, so reading gives back the same numbers.
    """
    path = Path(path)
    text = _dumps(data) + "\n"  # before touching the disk: a bad value changes nothing
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise InputError(path, f"cannot write: {err.strerror or err}") from None
    return path


def _is_scalar(x) -> bool:
    return x is None or isinstance(x, (bool, int, float, str))


def _dumps(obj, level: int = 0) -> str:
    """JSON with objects indented and numeric vectors on one line (matrices: a row a line)."""
    pad, inner = " " * level, " " * (level + 1)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{inner}{json.dumps(str(k))}: {_dumps(v, level + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, (list, tuple)):
        if all(_is_scalar(x) for x in obj):
            return json.dumps(list(obj), allow_nan=False)
        rows = all(isinstance(x, (list, tuple)) and all(map(_is_scalar, x)) for x in obj)
        if rows and len(obj) <= 3:  # small matrices (K, R) on one line
            return "[" + ", ".join(json.dumps(list(x), allow_nan=False) for x in obj) + "]"
        return "[\n" + ",\n".join(inner + _dumps(x, level + 1) for x in obj) + "\n" + pad + "]"
    return json.dumps(obj, allow_nan=False)


def _require(data: dict, key: str, source) -> object:
    if key not in data:
        raise InputError(source, f"missing {key!r}")
    return data[key]


def _array(value, shape: tuple, name: str, source, what: str | None = None) -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (``None`` in shape: any length)."""
    what = what or " x ".join("N" if s is None else str(s) for s in shape)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(source, f"{name} must be {what} numbers") from None
    ok = arr.ndim == len(shape) and all(
        s is None or a == s for a, s in zip(arr.shape, shape, strict=True)
    )
    if not ok:
        got = "x".join(map(str, arr.shape)) if arr.ndim else "a scalar"
        if arr.ndim >= 1 and shape[0] is not None and arr.shape[0] != shape[0]:
            got = f"{arr.shape[0]} entries"
        raise InputError(source, f"{name} must be {what}, got {got}")
    if not np.all(np.isfinite(arr)):
        raise InputError(source, f"{name} has non-finite values")
    return arr


def _int(value, name: str, source, minimum: int | None = None) -> int:
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value) or abs(value) > 2**53 or value != int(value)):
        raise InputError(source, f"{name} must be an integer, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise InputError(source, f"{name} must be >= {minimum}, got {value}")
    return value


def _handedness(value, source) -> str:
    if value not in ("right", "left"):
        raise InputError(source, f"handedness must be 'right' or 'left', got {value!r}")
    return value


# ---------------------------------------------------------------------- camera.json
def camera_from_dict(data: dict, source: str | Path | None = None) -> Camera:
    """Validate the content of a ``camera.json`` and build the camera.

    Parameters
    ----------
    data : dict
        ``width``, ``height``, ``K`` (3x3), optional ``dist`` (k1 k2 p1 p2 k3; 4, 5, 8,
        12 or 14 numbers), optional ``R`` (3x3 rotation) and ``t`` (3,) mm, world to
        camera.
    source : str or Path, optional
        Named in errors.
    """
    width = _int(_require(data, "width", source), "width", source, minimum=1)
    height = _int(_require(data, "height", source), "height", source, minimum=1)
    K = _array(_require(data, "K", source), (3, 3), "K", source, "a 3x3 matrix")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise InputError(source, "K must have positive focal lengths K[0][0], K[1][1]")
    if not np.allclose(K[1:, 0], 0) or not np.allclose(K[2], [0, 0, 1]):
        raise InputError(source, "K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    dist = np.zeros(5)
    if data.get("dist") is not None:
        dist = _array(data["dist"], (None,), "dist", source, "a list of k1 k2 p1 p2 [k3]")
        if len(dist) not in _DIST_LENGTHS:
            raise InputError(source, f"dist must have 4, 5, 8, 12 or 14 numbers, got {len(dist)}")
    R = np.eye(3)
    if data.get("R") is not None:
        R = _array(data["R"], (3, 3), "R", source, "a 3x3 rotation matrix")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise InputError(source, "R is not a rotation matrix (R R^T = I, det R = +1)")
    t = np.zeros(3)
    if data.get("t") is not None:
        t = _array(data["t"], (3,), "t", source, "3 numbers (mm)")
    return Camera(width, height, K, dist, R, t)


def read_camera(path: str | Path) -> Camera:
    """Read and validate a ``camera.json``."""
    return camera_from_dict(read_json(path, "camera"), path)


def write_camera(path: str | Path, camera: Camera) -> Path:
    """Write a ``camera.json`` (``Camera.to_dict``)."""
    return write_json(path, camera.to_dict())


# ---------------------------------------------------------------------- init.json
@dataclass(frozen=True)
class InitKeypoints:
    """The content of an ``init.json``: the user's clicks on one frame.

    Attributes
    ----------
    keypoints2d : ndarray, shape (21, 2), pixels
        The 21 keypoints (MediaPipe order) as ``[u, v]``.
    handedness : {"right", "left"}
    frame : int
        Index of the frame the clicks were made on.
    """

    keypoints2d: np.ndarray
    handedness: str = "right"
    frame: int = 0

    def to_dict(self) -> dict:
        """The ``init.json`` content."""
        return {
            "format": format_tag("init"),
            "handedness": self.handedness,
            "frame": int(self.frame),
            "keypoints2d": np.asarray(self.keypoints2d, float).tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict, source: str | Path | None = None) -> InitKeypoints:
        """Validate an ``init.json`` content."""
        handedness = _handedness(_require(data, "handedness", source), source)
        kp = _array(
            _require(data, "keypoints2d", source), (21, 2), "keypoints2d", source, "21 x [u, v]"
        )
        frame = _int(data.get("frame", 0), "frame", source, minimum=0)
        return cls(kp, handedness, frame)


def read_init(path: str | Path) -> InitKeypoints:
    """Read and validate an ``init.json``."""
    return InitKeypoints.from_dict(read_json(path, "init"), path)


def write_init(path: str | Path, init: InitKeypoints) -> Path:
    """Write an ``init.json``."""
    return write_json(path, init.to_dict())


# ---------------------------------------------------------------------- keypoints.json
@dataclass(frozen=True)
class KeypointDetections:
    """Per-frame 2-D keypoints from a detector: the content of a ``keypoints.json``.

    Attributes
    ----------
    index : ndarray, shape (F,), int
        Frame index of each entry, strictly increasing.
    keypoints2d : ndarray, shape (F, 21, 2), pixels
        The 21 keypoints (MediaPipe order); nan where the detector found no hand.
    score : ndarray, shape (F,)
        The detector's confidence in [0, 1] (1 where the file gives none).
    handedness : {"right", "left"} or None
        The hand's own (anatomical) side, the most frequent of the frames' labels; None
        where the file gives none.
    image_size : tuple (width, height) or None
        The size of the images the keypoints are in, where the file says.
    """

    index: np.ndarray
    keypoints2d: np.ndarray
    score: np.ndarray
    handedness: str | None = None
    image_size: tuple[int, int] | None = None

    def __len__(self) -> int:
        return len(self.index)

    def at(self, index: int) -> np.ndarray | None:
        """Frame ``index``'s keypoints (21, 2), or None where there are none."""
        i = int(np.searchsorted(self.index, index))
        if i == len(self.index) or self.index[i] != index:
            return None
        kp = self.keypoints2d[i]
        return kp if np.isfinite(kp).all() else None

    def first(self) -> int | None:
        """Index of the first frame with a detection, or None."""
        ok = np.isfinite(self.keypoints2d).all(axis=(1, 2))
        return int(self.index[np.argmax(ok)]) if ok.any() else None

    def to_dict(self) -> dict:
        """The ``keypoints.json`` content."""
        frames = []
        for i, kp, sc in zip(self.index, self.keypoints2d, self.score, strict=True):
            ok = np.isfinite(kp).all()
            entry = {"index": int(i), "keypoints2d": kp.tolist() if ok else None,
                     "score": float(sc)}  # fmt: skip
            if self.handedness is not None and ok:
                entry["handedness"] = self.handedness
            frames.append(entry)
        out = {"format": format_tag("keypoints"), "frames": frames}
        if self.image_size is not None:
            out["image_size"] = [int(v) for v in self.image_size]
        return out

    @classmethod
    def from_dict(cls, data: dict, source: str | Path | None = None) -> KeypointDetections:
        """Validate a ``keypoints.json`` content (also MediaPipe-style files without ``index``)."""
        frames = _require(data, "frames", source)
        if not isinstance(frames, list) or not frames:
            raise InputError(source, "frames must be a non-empty list")
        index, kps, scores, hands = [], [], [], []
        for n, fr in enumerate(frames):
            fr = {} if fr is None else fr  # a frame without a hand
            if not isinstance(fr, dict):
                raise InputError(source, f"frames[{n}] must be an object or null")
            index.append(_int(fr.get("index", n), f"frames[{n}].index", source, minimum=0))
            kp = fr.get("keypoints2d")
            kps.append(np.full((21, 2), np.nan) if kp is None else _array(
                kp, (21, 2), f"frames[{n}].keypoints2d", source, "21 x [u, v] or null"))
            score = fr.get("score", 1.0)
            score = 1.0 if score is None else score
            if isinstance(score, bool) or not isinstance(score, (int, float)) \
                    or not 0.0 <= score <= 1.0:
                raise InputError(source, f"frames[{n}].score must be a number in [0, 1]")
            scores.append(float(score))
            if fr.get("handedness") is not None and kp is not None:
                hands.append(_handedness(fr["handedness"], source))
        index = np.asarray(index, int)
        if np.any(np.diff(index) <= 0):
            raise InputError(source, "frame indices must be strictly increasing")
        hand = max(("right", "left"), key=hands.count) if hands else None
        size = None
        if data.get("image_size") is not None:
            wh = _array(data["image_size"], (2,), "image_size", source, "[width, height]")
            size = (_int(wh[0], "image_size", source, 1), _int(wh[1], "image_size", source, 1))
        return cls(index, np.stack(kps), np.asarray(scores), hand, size)


def read_keypoints(path: str | Path) -> KeypointDetections:
    """Read and validate a ``keypoints.json`` (per-frame detections, e.g. MediaPipe's)."""
    return KeypointDetections.from_dict(read_json(path, "keypoints"), path)


def write_keypoints(path: str | Path, detections: KeypointDetections) -> Path:
    """Write a ``keypoints.json``."""
    return write_json(path, detections.to_dict())


# ---------------------------------------------------------------------- poses.json
@dataclass(frozen=True)
class PoseSequence:
    """Poses of a sequence: the content of ``poses.json`` and ``groundtruth.json``.

    Attributes
    ----------
    index : ndarray, shape (F,), int
        Frame index of each pose, strictly increasing.
    q : ndarray, shape (F, 26)
        Pose of each frame (mm, radians; docs/conventions.md), in the world frame of
        the camera's extrinsics (by default the camera frame).
    joints3d : ndarray, shape (F, 21, 3), mm, camera frame
        The 21 keypoints.
    joints2d : ndarray, shape (F, 21, 2), pixels
        Their image positions (with the camera's lens distortion, if any).
    handedness : {"right", "left"}
    shape : ndarray, shape (16, 3)
        Per-part scale of (width, length, thickness) the poses were computed with.
    dof_limits : ndarray, shape (26, 2), radians
        Joint limits of the model; ``-inf, inf`` for the 6 global DOF (``null`` in the file).
    kind : {"poses", "groundtruth"}
        The file kind written by :func:`write_poses`.
    """

    index: np.ndarray
    q: np.ndarray
    joints3d: np.ndarray
    joints2d: np.ndarray
    handedness: str
    shape: np.ndarray
    dof_limits: np.ndarray
    kind: str = "poses"
    dof_names: tuple[str, ...] = field(default=DOF_NAMES)
    joint_names: tuple[str, ...] = field(default=JOINT_NAMES)

    def __len__(self) -> int:
        return len(self.index)

    @classmethod
    def from_poses(
        cls,
        model: HandModel,
        camera: Camera,
        q: np.ndarray,
        shape: np.ndarray | None = None,
        index: np.ndarray | None = None,
        kind: str = "poses",
    ) -> PoseSequence:
        """Compute the keypoints of poses ``q`` and bundle them.

        Parameters
        ----------
        model : HandModel
        camera : Camera
        q : ndarray, shape (F, 26)
        shape : ndarray, shape (16, 3), optional
            Default all ones.
        index : ndarray, shape (F,), int, optional
            Default ``0 .. F-1``.
        kind : {"poses", "groundtruth"}
        """
        q = np.atleast_2d(np.asarray(q, float))
        shape = np.ones((N_PARTS, 3)) if shape is None else np.asarray(shape, float)
        index = np.arange(len(q)) if index is None else np.asarray(index, int)
        j3 = np.stack([camera.world_to_camera(keypoints3d(model, qi, shape)) for qi in q])
        j2 = np.stack([camera.project_camera(x, distort=True) for x in j3])
        return cls(index, q, j3, j2, model.handedness, shape, model.limits_full, kind)

    def to_dict(self) -> dict:
        """The ``poses.json`` / ``groundtruth.json`` content."""
        limits = [None if not np.all(np.isfinite(lim)) else lim.tolist() for lim in self.dof_limits]
        return {
            "format": format_tag(self.kind),
            "joint_names": list(self.joint_names),
            "model": {
                "dof_names": list(self.dof_names),
                "dof_limits": limits,
                "handedness": self.handedness,
                "shape": np.asarray(self.shape, float).tolist(),
            },
            "frames": [
                {
                    "index": int(i),
                    "q": q.tolist(),
                    "joints3d": j3.tolist(),
                    "joints2d": j2.tolist(),
                }
                for i, q, j3, j2 in zip(
                    self.index, self.q, self.joints3d, self.joints2d, strict=True
                )
            ],
        }

    @classmethod
    def from_dict(cls, data: dict, source: str | Path | None = None) -> PoseSequence:
        """Validate a ``poses.json`` / ``groundtruth.json`` content."""
        kind = "poses"
        tag = data.get("format")
        if tag == format_tag("groundtruth"):
            kind = "groundtruth"
        names = _require(data, "joint_names", source)
        if not isinstance(names, list) or names != list(JOINT_NAMES):
            raise InputError(source, "joint_names must be the 21 MediaPipe keypoint names in order")
        model = _require(data, "model", source)
        if not isinstance(model, dict):
            raise InputError(source, "model must be an object")
        dof_names = _require(model, "dof_names", source)
        if not isinstance(dof_names, list) or list(dof_names) != list(DOF_NAMES):
            raise InputError(source, "model.dof_names must be the 26 DOF names in order")
        raw_limits = _require(model, "dof_limits", source)
        if not isinstance(raw_limits, list) or len(raw_limits) != N_DOF:
            raise InputError(source, "model.dof_limits must be 26 x [lo, hi] (null for global DOF)")
        limits = np.tile([-np.inf, np.inf], (N_DOF, 1))
        for d, lim in enumerate(raw_limits):
            if lim is None and d < N_GLOBAL:
                continue
            arr = _array(lim, (2,), f"model.dof_limits[{d}]", source, "[lo, hi]")
            if arr[0] > arr[1]:
                raise InputError(source, f"model.dof_limits[{d}] has lo > hi")
            limits[d] = arr
        handedness = _handedness(_require(model, "handedness", source), source)
        shape = _array(
            _require(model, "shape", source), (N_PARTS, 3), "model.shape", source, "16 x 3"
        )
        if np.any(shape <= 0):
            raise InputError(source, "model.shape must be positive scale factors")
        frames = _require(data, "frames", source)
        if not isinstance(frames, list) or not frames:
            raise InputError(source, "frames must be a non-empty list")
        index, qs, j3s, j2s = [], [], [], []
        for n, fr in enumerate(frames):
            where = f"frames[{n}]"
            if not isinstance(fr, dict):
                raise InputError(source, f"{where} must be an object")
            index.append(_int(_require(fr, "index", source), f"{where}.index", source, 0))
            qs.append(_array(_require(fr, "q", source), (N_DOF,), f"{where}.q", source, "26"))
            j3s.append(
                _array(
                    _require(fr, "joints3d", source),
                    (21, 3),
                    f"{where}.joints3d",
                    source,
                    "21 x [x, y, z]",
                )
            )
            j2s.append(
                _array(
                    _require(fr, "joints2d", source),
                    (21, 2),
                    f"{where}.joints2d",
                    source,
                    "21 x [u, v]",
                )
            )
        index = np.array(index, int)
        if np.any(np.diff(index) <= 0):
            raise InputError(source, "frame indices must be strictly increasing")
        return cls(
            index, np.stack(qs), np.stack(j3s), np.stack(j2s), handedness, shape, limits, kind
        )


def read_poses(path: str | Path) -> PoseSequence:
    """Read and validate a ``poses.json`` or ``groundtruth.json``."""
    return PoseSequence.from_dict(read_json(path, ("poses", "groundtruth")), path)


def write_poses(path: str | Path, poses: PoseSequence) -> Path:
    """Write a ``poses.json`` or ``groundtruth.json`` (by ``poses.kind``)."""
    return write_json(path, poses.to_dict())


# ---------------------------------------------------------------------- frames
def _natural_key(path: Path):
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", path.name.lower())]


@contextlib.contextmanager
def _quiet_opencv():
    """Silence OpenCV's and FFmpeg's own stderr logging; our errors say what went wrong.

    FFmpeg writes to the C-level stderr and reads its log level only once, so file
    descriptor 2 is pointed at ``os.devnull`` for the duration (Python's ``sys.stderr``
    is flushed first and restored after).
    """
    logging = cv2.utils.logging
    level = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
        logging.setLogLevel(level)


class FrameSource:
    """The frames of a sequence: a folder of images (sorted by name) or a video file.

    Use :func:`open_frames`. Iterating yields ``(index, image)`` with ``image`` an
    8-bit BGR array of shape (H, W, 3).

    Attributes
    ----------
    path : Path
    kind : {"folder", "video"}
    files : list of Path
        The image files of a folder (empty for a video).
    width, height : int
        Size of the first frame, pixels.
    fps : float or None
        A video's frame rate (None for a folder).
    """

    def __init__(self, path: Path, kind: str, files: list[Path], first: np.ndarray, fps=None):
        self.path = path
        self.kind = kind
        self.files = files
        self.height, self.width = first.shape[:2]
        self.fps = fps
        self._first = first

    def __len__(self) -> int:
        """Number of frames (for a video the container's count, which may be approximate)."""
        if self.kind == "folder":
            return len(self.files)
        with _quiet_opencv():
            cap = cv2.VideoCapture(str(self.path))
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            cap.release()
        return max(n, 1)

    def _check(self, image, source) -> np.ndarray:
        if image is None:
            raise InputError(source, "cannot read image")
        if image.shape[:2] != (self.height, self.width):
            h, w = image.shape[:2]
            raise InputError(
                source, f"frame is {w}x{h}, the first frame is {self.width}x{self.height}"
            )
        return image

    def read(self, i: int) -> np.ndarray:
        """Frame ``i`` of a folder (BGR, uint8)."""
        if self.kind != "folder":
            raise ValueError("random access is only for folders; iterate over a video")
        with _quiet_opencv():
            return self._check(cv2.imread(str(self.files[i]), cv2.IMREAD_COLOR), self.files[i])

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        if self.kind == "folder":
            for i in range(len(self.files)):
                yield i, self.read(i)
            return
        with _quiet_opencv():
            cap = cv2.VideoCapture(str(self.path))
        try:
            i = 0
            while True:
                with _quiet_opencv():
                    ok, image = cap.read()
                if not ok:
                    break
                yield i, self._check(image, self.path)
                i += 1
        finally:
            cap.release()


def open_frames(path: str | Path) -> FrameSource:
    """Open a folder of images or a video and read its first frame.

    Parameters
    ----------
    path : str or Path
        A folder of ``.png``/``.jpg``/... images (sorted by name, numbers compared as
        numbers) or a video file OpenCV can read.

    Raises
    ------
    InputError
        The path is missing, the folder holds no images, or the first image or the
        video cannot be read.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such file or folder")
    if path.is_dir():
        files = sorted(
            (p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()),
            key=_natural_key,
        )
        if not files:
            raise InputError(path, f"no image frames ({', '.join(IMAGE_SUFFIXES)}) in this folder")
        with _quiet_opencv():
            first = cv2.imread(str(files[0]), cv2.IMREAD_COLOR)
        if first is None:
            raise InputError(files[0], "cannot read image")
        return FrameSource(path, "folder", files, first)
    with _quiet_opencv():
        cap = cv2.VideoCapture(str(path))
        try:
            if not cap.isOpened():
                raise InputError(path, "cannot open as a video (unreadable or unknown format)")
            ok, first = cap.read()
            fps = cap.get(cv2.CAP_PROP_FPS)
        finally:
            cap.release()
    if not ok or first is None:
        raise InputError(path, "video has no readable frames")
    fps = float(fps) if fps and math.isfinite(fps) and fps > 0 else None
    return FrameSource(path, "video", [], first, fps)
