"""The frames of a sequence: a folder of images or a video, read with OpenCV.

Frames are 8-bit BGR images, shape (H, W, 3), all of one size (``docs/formats.md``,
"Frames").
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from .._stderr import quiet_stderr
from ..errors import InputError

__all__ = ["IMAGE_SUFFIXES", "FrameSource", "open_frames"]

#: Image files a frame folder may hold (case-insensitive).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def _natural_key(path: Path):
    """Sort key of a file name with its runs of digits compared as numbers (f2 < f10)."""
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", path.name.lower())]


@contextlib.contextmanager
def _quiet_opencv():
    """Silence OpenCV's and FFmpeg's own stderr logging; our errors say what went wrong.

    FFmpeg writes to the C-level stderr and reads its log level only once.
    """
    logging = cv2.utils.logging
    level = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    try:
        with quiet_stderr():
            yield
    finally:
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
