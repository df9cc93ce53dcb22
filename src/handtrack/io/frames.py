"""The frames of a sequence: a folder of images or a video, read with OpenCV.

Frames are 8-bit BGR images, shape (H, W, 3), all of one size (``docs/formats.md``,
"Frames").
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import re
import threading
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from .._stderr import quiet_stderr
from ..errors import InputError

log = logging.getLogger("handtrack.io")

__all__ = ["IMAGE_SUFFIXES", "FrameSource", "open_device", "open_frames", "prefetched"]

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
    cvlog = cv2.utils.logging
    level = cvlog.getLogLevel()
    cvlog.setLogLevel(cvlog.LOG_LEVEL_SILENT)
    try:
        with quiet_stderr():
            yield
    finally:
        cvlog.setLogLevel(level)


#: Reads in a row a video may fail before it counts as ended: a failed read followed by
#: one that decodes is a frame lost to a damaged packet (skipped); more is the end.
MAX_GAP = 8


class FrameSource:
    """The frames of a sequence: a folder of images, a video file, a live stream or images.

    Use :func:`open_frames`, :func:`open_device` or :meth:`from_images`. Iterating yields
    ``(index, image)`` with ``image`` an 8-bit BGR array of shape (H, W, 3). A frame that
    cannot be decoded (a corrupt image in a folder; a video frame OpenCV fails to read
    while later ones decode) is left out, logged, and its index added to ``skipped``; a
    video that ends before the frame count its header gives sets ``ended_early``.

    Attributes
    ----------
    path : Path or str
        The folder or file (a device: its number or address as given).
    kind : {"folder", "video", "device", "images"}
        ``device``: a camera or a stream read once, live (what ``--device`` opens);
        ``images``: an iterable of arrays (the Python API), read once.
    files : list of Path
        The image files of a folder (empty otherwise).
    width, height : int
        Size of the first frame, pixels.
    fps : float or None
        A video's or a camera's frame rate (None for a folder or images).
    skipped : list of int
        Indices of the frames of the last iteration that could not be decoded.
    ended_early : str or None
        Why the last iteration of a video stopped before its header's frame count (a
        truncated or damaged file), or None.
    """

    def __init__(self, path, kind: str, files: list[Path], first: np.ndarray, fps=None, *,
                 stream=None):
        self.path = path
        self.kind = kind
        self.files = files
        self.height, self.width = first.shape[:2]
        self.fps = fps
        self.skipped: list[int] = []
        self.ended_early: str | None = None
        self._first = first
        self._stream = stream  # a device's open capture, or the rest of an image iterable

    @classmethod
    def from_images(cls, images) -> FrameSource:
        """The frames of an iterable of images (H, W, 3) uint8 BGR or (H, W) grey, read once.

        Raises
        ------
        InputError
            No image, or one that is not an 8-bit image.
        """
        it = iter(images)
        first = next(it, None)
        if first is None:
            raise InputError("images", "no image given")
        return cls("images", "images", [], _as_frame(first, "images[0]"), stream=it)

    def __len__(self) -> int:
        """Number of frames (for a video the container's count, which may be approximate)."""
        if self.kind == "folder":
            return len(self.files)
        if self.kind != "video":
            raise TypeError(f"a stream of {self.kind} has no length")
        return max(_header_count(self.path), 1)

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
        self.skipped, self.ended_early = [], None
        if self.kind == "folder":
            for i in range(len(self.files)):
                with _quiet_opencv():
                    image = cv2.imread(str(self.files[i]), cv2.IMREAD_COLOR)
                if image is None:
                    self._skip(i, self.files[i], "cannot be decoded")
                    continue
                yield i, self._check(image, self.files[i])
            return
        if self.kind == "images":
            yield from self._images()
            return
        if self.kind == "device":
            if self._stream is None:
                raise ValueError(f"{self.path}: a live stream is read once")
            cap, self._stream = self._stream, None
            yield 0, self._first
            yield from self._captured(cap, 1)
            return
        with _quiet_opencv():
            cap = cv2.VideoCapture(str(self.path))
        yield from self._captured(cap, 0)

    def _images(self):
        if self._stream is None:
            raise ValueError("images are read once")
        rest, self._stream = self._stream, None
        yield 0, self._first
        for i, image in enumerate(rest, 1):
            yield i, self._check(_as_frame(image, f"images[{i}]"), f"images[{i}]")

    def _skip(self, i: int, source, why: str) -> None:
        log.warning("%s: frame %d %s; skipped (listed in poses.json)", source, i, why)
        self.skipped.append(i)

    def _captured(self, cap, i: int) -> Iterator[tuple[int, np.ndarray]]:
        """The frames of an open capture from index ``i``, a lost frame skipped."""
        try:
            failed: list[int] = []
            while True:
                with _quiet_opencv():
                    ok, image = cap.read()
                if not ok:  # a damaged packet (a later frame decodes) or the end
                    failed.append(i)
                    i += 1  # OpenCV dropped that packet: the next read is the next frame
                    if len(failed) > MAX_GAP:
                        break
                    continue
                for k in failed:
                    self._skip(k, self.path, "cannot be decoded (a damaged packet)")
                failed = []
                yield i, self._check(image, self.path)
                i += 1
            end = failed[0]  # frames read: 0 .. end - 1
            expected = _header_count(self.path) if self.kind == "video" else 0
            if end < expected:
                self.ended_early = (f"{self.path}: the video ends after {end} of the "
                                    f"{expected} frames its header gives (a truncated or "
                                    "damaged file); tracked the frames before the cut")
                log.warning("%s", self.ended_early)
        finally:
            cap.release()


def _header_count(path) -> int:
    """The frame count a video's header gives (0 if none)."""
    with _quiet_opencv():
        cap = cv2.VideoCapture(str(path))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.release()
    return max(n, 0)


def _as_frame(image, source) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise InputError(source, f"must be an 8-bit image (H, W, 3) or (H, W), got "
                                 f"{image.dtype} of shape {image.shape}")
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image


def open_device(device: int | str) -> FrameSource:
    """Open a camera (its number) or a video or stream address as a live stream.

    The frames are read once, as they come (``handtrack track --device``): a video file
    given here plays as a camera would. The first frame is read to learn the size.

    Raises
    ------
    InputError
        The device cannot be opened or gives no frame.
    """
    source = int(device) if isinstance(device, int) or str(device).isdigit() else str(device)
    with _quiet_opencv():
        cap = cv2.VideoCapture(source)
        ok, first = cap.read() if cap.isOpened() else (False, None)
        fps = cap.get(cv2.CAP_PROP_FPS)
    if not ok or first is None:
        cap.release()
        raise InputError(f"device {device}", "cannot open it, or it gives no frame")
    fps = float(fps) if fps and math.isfinite(fps) and 0 < fps <= 1000 else None
    return FrameSource(source, "device", [], first, fps, stream=cap)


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


#: Frames :func:`prefetched` reads ahead: enough to hide a slow decode behind the tracker on
#: a second core, few enough that a live stream lags by at most this many frames.
PREFETCH = 2


class _End:
    """The reader's last item: the error it stopped at, or None at the end."""

    def __init__(self, error: BaseException | None):
        self.error = error


def prefetched(frames: Iterator, *, depth: int = PREFETCH) -> Iterator:
    """The items of ``frames``, read ``depth`` ahead in a background thread.

    OpenCV releases the GIL while it decodes, so with a second core the reading and
    decoding of the next frames run beside the tracking of this one; on one core the order
    of the work is all that changes. An error of the reader is raised here, at the item it
    stopped at; closing this generator (an early stop) ends the reader too.
    """
    items: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def offer(item) -> bool:
        while not stop.is_set():
            try:
                items.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def read():
        try:
            for item in frames:
                if not offer(item):
                    return
        except BaseException as err:  # noqa: BLE001 - handed to the consumer
            offer(_End(err))
            return
        offer(_End(None))

    thread = threading.Thread(target=read, name="handtrack-reader", daemon=True)
    thread.start()
    try:
        while True:
            item = items.get()
            if isinstance(item, _End):
                if item.error is not None:
                    raise item.error
                return
            yield item
    finally:
        stop.set()
        thread.join()
