"""Reading and writing handtrack's files, with validation (``docs/formats.md``).

Every JSON file carries ``"format": "handtrack/<kind>/1"``; readers also accept a
file without that key. Every reader raises :class:`~handtrack.errors.InputError`
naming the file and the problem (the command line turns it into one line on stderr
and exit status 2), never a ``KeyError`` or a traceback.

Files
-----
- ``camera.json`` -> :class:`~handtrack.camera.Camera` (:func:`read_camera`,
  :func:`write_camera`), in :mod:`handtrack.io.inputs`.
- ``init.json`` -> :class:`InitKeypoints` (:func:`read_init`, :func:`write_init`), in
  :mod:`handtrack.io.inputs`.
- ``keypoints.json`` -> :class:`KeypointDetections` (:func:`read_keypoints`,
  :func:`write_keypoints`), in :mod:`handtrack.io.detections`.
- ``poses.json`` / ``groundtruth.json`` -> :class:`PoseSequence` (:func:`read_poses`,
  :func:`write_poses`), in :mod:`handtrack.io.poses`.
- A folder of images or a video -> :class:`FrameSource` (:func:`open_frames`), in
  :mod:`handtrack.io.frames`.

Any handtrack JSON file: :func:`read_json`, :func:`write_json`, :func:`format_tag`.
"""

from ._json import format_tag, read_json, write_json
from .detections import KeypointDetections, read_keypoints, write_keypoints
from .frames import IMAGE_SUFFIXES, FrameSource, open_device, open_frames, prefetched
from .inputs import (
    InitKeypoints,
    camera_from_dict,
    read_camera,
    read_init,
    write_camera,
    write_init,
)
from .poses import PoseSequence, read_poses, write_poses

__all__ = [
    "IMAGE_SUFFIXES",
    "FrameSource",
    "InitKeypoints",
    "KeypointDetections",
    "PoseSequence",
    "camera_from_dict",
    "format_tag",
    "open_device",
    "open_frames",
    "prefetched",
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
