"""A detector's per-frame 2-D keypoints: ``keypoints.json``, an extra cue for the tracker.

Format in ``docs/formats.md``; pixels ``[u, v]`` and the MediaPipe keypoint order as in
``docs/conventions.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._checks import array, frame_list, handedness, increasing, integer
from ._json import format_tag, load, write_json

__all__ = ["KeypointDetections", "read_keypoints", "write_keypoints"]

#: The optional per-frame 3-D fields: key, shape, and how an error describes them.
_EXTRAS = (
    ("world3d", (21, 3), "21 x [x, y, z] (mm) or null"),
    ("depth_rel", (21,), "21 numbers (px) or null"),
)


@dataclass(frozen=True)
class KeypointDetections:
    """Per-frame 2-D keypoints from a detector: the content of a ``keypoints.json``.

    A frame listed without a hand keeps its entry, with nan keypoints (written back as
    ``null``); :meth:`at` gives None for it, as for a frame the file does not list.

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
        The size of the images the keypoints are in, pixels, where the file says.
    world3d : ndarray, shape (F, 21, 3), mm, or None
        A 3-D detector's metric landmarks (MediaPipe's world landmarks: an average hand's
        size, origin near the hand's centre, the camera's axes); nan where a frame has
        none; None where no frame of the file has them.
    depth_rel : ndarray, shape (F, 21), pixels, or None
        A detector's relative landmark depth (MediaPipe's landmark z, scaled like the
        image axes, about zero at the wrist, smaller nearer the camera); nan and None as
        for ``world3d``.
    """

    index: np.ndarray
    keypoints2d: np.ndarray
    score: np.ndarray
    handedness: str | None = None
    image_size: tuple[int, int] | None = None
    world3d: np.ndarray | None = None
    depth_rel: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.index)

    def at(self, index: int) -> np.ndarray | None:
        """Frame ``index``'s keypoints, shape (21, 2), pixels, or None where there are none."""
        i = int(np.searchsorted(self.index, index))
        if i == len(self.index) or self.index[i] != index:
            return None
        kp = self.keypoints2d[i]
        return kp if np.isfinite(kp).all() else None

    def world_at(self, index: int) -> np.ndarray | None:
        """Frame ``index``'s world landmarks, shape (21, 3), mm, or None where there are none."""
        i = int(np.searchsorted(self.index, index))
        if self.world3d is None or i == len(self.index) or self.index[i] != index:
            return None
        w = self.world3d[i]
        return w if np.isfinite(w).all() else None

    def first(self) -> int | None:
        """Index of the first frame with a detection, or None."""
        ok = np.isfinite(self.keypoints2d).all(axis=(1, 2))
        return int(self.index[np.argmax(ok)]) if ok.any() else None

    def to_dict(self) -> dict:
        """The ``keypoints.json`` content (``null`` keypoints where there is no hand)."""
        frames = []
        extras = [(key, getattr(self, key)) for key, _, _ in _EXTRAS]
        for n, (i, kp, sc) in enumerate(
            zip(self.index, self.keypoints2d, self.score, strict=True)
        ):
            ok = np.isfinite(kp).all()
            entry = {
                "index": int(i),
                "keypoints2d": kp.tolist() if ok else None,
                "score": float(sc),
            }
            if self.handedness is not None and ok:
                entry["handedness"] = self.handedness
            for key, extra in extras:
                if extra is not None and ok and np.isfinite(extra[n]).all():
                    entry[key] = extra[n].tolist()
            frames.append(entry)
        out = {"format": format_tag("keypoints"), "frames": frames}
        if self.image_size is not None:
            out["image_size"] = [int(v) for v in self.image_size]
        return out

    @classmethod
    def from_dict(cls, data: dict, source: str | Path | None = None) -> KeypointDetections:
        """Validate a ``keypoints.json`` content; ``source`` is named in errors.

        MediaPipe-style files are accepted as they are: a frame without ``index`` is
        the entry's position, ``null`` is a frame without a hand, other keys are ignored.
        """
        frames = frame_list(data, source)
        index, kps, scores, hands = [], [], [], []
        extras = {key: [] for key, _, _ in _EXTRAS}
        for n, fr in enumerate(frames):
            fr = {} if fr is None else fr
            if not isinstance(fr, dict):
                raise InputError(source, f"frames[{n}] must be an object or null")
            index.append(integer(fr.get("index", n), f"frames[{n}].index", source, minimum=0))
            kp = fr.get("keypoints2d")
            if kp is None:
                kps.append(np.full((21, 2), np.nan))
            else:
                what = "21 x [u, v] or null"
                kps.append(array(kp, (21, 2), f"frames[{n}].keypoints2d", source, what))
            score = fr.get("score", 1.0)
            score = 1.0 if score is None else score
            if (
                isinstance(score, bool)
                or not isinstance(score, (int, float))
                or not 0.0 <= score <= 1.0
            ):
                raise InputError(source, f"frames[{n}].score must be a number in [0, 1]")
            scores.append(float(score))
            if fr.get("handedness") is not None and kp is not None:
                hands.append(handedness(fr["handedness"], source))
            for key, shape, what in _EXTRAS:
                value = fr.get(key) if kp is not None else None
                if value is None:
                    extras[key].append(np.full(shape, np.nan))
                else:
                    extras[key].append(array(value, shape, f"frames[{n}].{key}", source, what))
        index = increasing(index, source)
        hand = max(("right", "left"), key=hands.count) if hands else None
        size = None
        if data.get("image_size") is not None:
            wh = array(data["image_size"], (2,), "image_size", source, "[width, height]")
            size = (
                integer(wh[0], "image_size", source, 1),
                integer(wh[1], "image_size", source, 1),
            )
        world, depth = (
            np.stack(extras[key]) if any(np.isfinite(e).all() for e in extras[key]) else None
            for key, _, _ in _EXTRAS
        )
        return cls(index, np.stack(kps), np.asarray(scores), hand, size, world, depth)


def read_keypoints(path: str | Path) -> KeypointDetections:
    """Read and validate a ``keypoints.json`` (per-frame detections, e.g. MediaPipe's)."""
    return load(path, "keypoints", KeypointDetections.from_dict)


def write_keypoints(path: str | Path, detections: KeypointDetections) -> Path:
    """Write a ``keypoints.json``."""
    return write_json(path, detections.to_dict())
