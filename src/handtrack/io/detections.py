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
    """

    index: np.ndarray
    keypoints2d: np.ndarray
    score: np.ndarray
    handedness: str | None = None
    image_size: tuple[int, int] | None = None

    def __len__(self) -> int:
        return len(self.index)

    def at(self, index: int) -> np.ndarray | None:
        """Frame ``index``'s keypoints, shape (21, 2), pixels, or None where there are none."""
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
        """The ``keypoints.json`` content (``null`` keypoints where there is no hand)."""
        frames = []
        for i, kp, sc in zip(self.index, self.keypoints2d, self.score, strict=True):
            ok = np.isfinite(kp).all()
            entry = {
                "index": int(i),
                "keypoints2d": kp.tolist() if ok else None,
                "score": float(sc),
            }
            if self.handedness is not None and ok:
                entry["handedness"] = self.handedness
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
        index = increasing(index, source)
        hand = max(("right", "left"), key=hands.count) if hands else None
        size = None
        if data.get("image_size") is not None:
            wh = array(data["image_size"], (2,), "image_size", source, "[width, height]")
            size = (
                integer(wh[0], "image_size", source, 1),
                integer(wh[1], "image_size", source, 1),
            )
        return cls(index, np.stack(kps), np.asarray(scores), hand, size)


def read_keypoints(path: str | Path) -> KeypointDetections:
    """Read and validate a ``keypoints.json`` (per-frame detections, e.g. MediaPipe's)."""
    return load(path, "keypoints", KeypointDetections.from_dict)


def write_keypoints(path: str | Path, detections: KeypointDetections) -> Path:
    """Write a ``keypoints.json``."""
    return write_json(path, detections.to_dict())
