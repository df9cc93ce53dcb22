"""handtrack: model-based 3D hand tracking from one calibrated camera.

An implementation of Lu, Metaxas, Samaras and Oliensis, "Using Multiple Cues for
Hand Tracking and Model Refinement", CVPR 2003. Conventions (units mm and radians, the
camera frame, the 21 keypoints, the 26 pose DOF): ``docs/conventions.md``; files:
``docs/formats.md``.

Tracking
--------
track(source, camera=None, **options) -> PoseSequence
    A whole video, a folder of frames or a list of images; the options are those of
    ``handtrack track`` (``detector="full"``, ``init=None``, ``smooth=1.0``, ``fov=60``,
    ``hand_length=None``, ``max_frames=None``, ``config=None``, ...).
follow(source, camera=None, **options) -> iterator of FrameResult
    A live loop: each frame's result as it is tracked (``source=0``: camera 0).
PoseSequence
    The poses of a sequence (``poses.json``): ``q`` (F, 26), ``joints3d`` (F, 21, 3) mm
    in the camera frame, ``joints2d`` (F, 21, 2) px, ``confidence``, ``lost``, ``shape``;
    ``read_poses`` / ``write_poses`` in :mod:`handtrack.io`.
FrameResult
    One frame: ``index``, ``q``, ``joints3d``, ``joints2d``, ``confidence``, ``lost``.

The parts
---------
Tracker, TrackerConfig
    The tracker, frame by frame (``initialise`` on clicks, then ``step(image)``), and its
    settings (``TrackerConfig()``: landmark fusion; ``TrackerConfig.for_strategy("image")``:
    the paper's image cues).
Detector
    The built-in hand detector (MediaPipe Hands' palm and landmark networks on LiteRT).
Camera
    Intrinsics, distortion and pose (``Camera.from_fov``, ``handtrack.io.read_camera``).
HandModel
    The kinematic tree (``HandModel.default("right")``); ``keypoints3d``,
    ``forward_kinematics`` and the Jacobians are functions of it.

Modules: :mod:`handtrack.io` (files), :mod:`handtrack.pipeline` (a sequence with its
outputs), :mod:`handtrack.sinks` (per-frame outputs), :mod:`handtrack.overlay`,
:mod:`handtrack.synth` (synthetic sequences with ground truth), :mod:`handtrack.metrics`.
"""

from importlib.metadata import PackageNotFoundError, version

from .api import follow, track
from .camera import Camera
from .detect import Detector
from .io import PoseSequence
from .kinematics import forward_kinematics, keypoints3d, point_jacobian, shape_jacobian
from .model import DOF_NAMES, JOINT_NAMES, HandModel, default_shape
from .tracking import FrameResult, Tracker, TrackerConfig

try:
    __version__ = version("handtrack")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

__all__ = [
    "DOF_NAMES",
    "JOINT_NAMES",
    "Camera",
    "Detector",
    "FrameResult",
    "HandModel",
    "PoseSequence",
    "Tracker",
    "TrackerConfig",
    "__version__",
    "default_shape",
    "follow",
    "forward_kinematics",
    "keypoints3d",
    "point_jacobian",
    "shape_jacobian",
    "track",
]
