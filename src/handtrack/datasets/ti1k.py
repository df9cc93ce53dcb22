"""The TI1K real egocentric hand videos (Alam & Rahman, VRIH 2020; MIT licence).

The project never ships them: they are read from ``../shared/data/ti1k`` beside the
project (or ``$HANDTRACK_TI1K``). Each clip is a 640x480, 10 fps, 50-frame phone video with
the data set's own labels (hand box, thumb tip, index tip, normalised to [0, 1]; the ground
truth) and MediaPipe Hands 0.10.21 landmarks (a reference from another system, not ground
truth; frame 0's landmarks stand in for a user's clicks).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera import Camera
from ..errors import InputError
from ..io import KeypointDetections, read_keypoints

__all__ = ["KINDS", "Ti1kClip", "find_ti1k", "load_clip", "ti1k_clips"]

KINDS = ("rotation", "scale", "translation")


def find_ti1k(root: str | Path | None = None) -> Path | None:
    """Locate the data set: ``root``, ``$HANDTRACK_TI1K``, or ``../shared/data/ti1k``.

    The last is looked up beside the current directory and beside the source tree.
    Returns None when it is absent (callers skip with a reason).
    """
    candidates = [root, os.environ.get("HANDTRACK_TI1K")]
    here = Path(__file__).resolve()
    candidates += [Path.cwd() / ".." / "shared" / "data" / "ti1k"]
    candidates += [p / ".." / "shared" / "data" / "ti1k" for p in here.parents[:5]]
    for c in candidates:
        if c and (Path(c) / "rotation").is_dir():
            return Path(c).resolve()
    return None


@dataclass(frozen=True)
class Ti1kClip:
    """One TI1K clip.

    Attributes
    ----------
    name : str
        ``"{kind}/{n}"``.
    video : Path
    width, height : int
    labels_px : ndarray, shape (T, 2, 2), pixels
        Ground-truth thumb tip and index tip ``(u, v)`` per frame.
    bbox_px : ndarray, shape (T, 4), pixels
        Ground-truth hand box ``(u_min, v_min, u_max, v_max)``.
    mediapipe : ndarray, shape (T, 21, 2), pixels
        MediaPipe's landmarks; NaN where it found no hand.
    handedness : {"right", "left"}
        Anatomical handedness (from MediaPipe, swapped for the unmirrored video).
    first_frame : int
        First frame with MediaPipe landmarks: the initialisation frame.
    """

    name: str
    video: Path
    width: int
    height: int
    labels_px: np.ndarray
    bbox_px: np.ndarray
    mediapipe: np.ndarray
    handedness: str
    first_frame: int

    @property
    def camera(self) -> Camera:
        """The intrinsics the data set's README suggests: 60 degrees horizontal FOV."""
        return Camera.from_fov(self.width, self.height, 60.0)

    def detections(self) -> KeypointDetections:
        """MediaPipe's landmarks of every frame as per-frame detections (a tracker cue)."""
        T = len(self.mediapipe)
        return KeypointDetections(np.arange(T), self.mediapipe, np.ones(T), self.handedness,
                                  (self.width, self.height))

    def mediapipe3d(self) -> KeypointDetections:
        """MediaPipe 0.10.21's 2D and world landmarks of every frame (``N.mediapipe3d.json``).

        The reference the built-in detector is measured against; ``world3d`` is in mm.
        """
        return read_keypoints(self.video.with_suffix(".mediapipe3d.json"))

    @property
    def init_keypoints(self) -> np.ndarray:
        """MediaPipe's landmarks of the first frame that has any, shape (21, 2)."""
        return self.mediapipe[self.first_frame]


def _read_labels(path: Path, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    rows = []
    for line_no, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        try:
            vals = [float(v) for v in parts[1:9]]
        except ValueError:
            raise InputError(path, f"line {line_no}: not a number") from None
        if len(vals) != 8:
            raise InputError(path, f"line {line_no}: expected 8 numbers after the frame name")
        rows.append(vals)
    a = np.asarray(rows).reshape(-1, 4, 2) * [width, height]
    return a[:, 2:4], a[:, 0:2].reshape(-1, 4)


def load_clip(root: str | Path, kind: str, n: int) -> Ti1kClip:
    """Read clip ``kind``/``n`` (kind in :data:`KINDS`, n in 1..4)."""
    root = Path(root)
    video = root / kind / f"{n}.mp4"
    mp_path = root / kind / f"{n}.mediapipe.json"
    if not video.is_file():
        raise InputError(video, "no such video")
    try:
        mp = json.loads(mp_path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise InputError(mp_path, f"cannot read: {err}") from None
    width, height = (int(v) for v in mp["image_size"])
    landmarks, hands = [], []
    for f in mp["frames"]:
        kp = None if f is None else f.get("keypoints2d")
        landmarks.append(np.full((21, 2), np.nan) if kp is None else np.asarray(kp, float))
        if kp is not None:
            hands.append(f.get("handedness"))
    landmarks = np.stack(landmarks)
    have = np.flatnonzero(np.isfinite(landmarks[:, 0, 0]))
    if len(have) == 0:
        raise InputError(mp_path, "no frame has landmarks")
    labels, bbox = _read_labels(root / kind / f"{kind}_{n}.txt", width, height)
    handed = max(set(hands), key=hands.count)
    return Ti1kClip(
        name=f"{kind}/{n}", video=video, width=width, height=height, labels_px=labels,
        bbox_px=bbox, mediapipe=landmarks, handedness=handed, first_frame=int(have[0]),
    )


def ti1k_clips(root: str | Path | None = None) -> list[Ti1kClip]:
    """All 12 clips, or an empty list when the data set is absent."""
    found = find_ti1k(root)
    if found is None:
        return []
    return [load_clip(found, k, n) for k in KINDS for n in range(1, 5)]
