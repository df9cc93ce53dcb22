"""handtrack: model-based 3D hand tracking from one calibrated camera.

An implementation of Lu, Metaxas, Samaras and Oliensis, "Using Multiple Cues for
Hand Tracking and Model Refinement", CVPR 2003. Conventions: ``docs/conventions.md``.
"""

from importlib.metadata import PackageNotFoundError, version

from .camera import Camera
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
    "FrameResult",
    "HandModel",
    "Tracker",
    "TrackerConfig",
    "__version__",
    "default_shape",
    "forward_kinematics",
    "keypoints3d",
    "point_jacobian",
    "shape_jacobian",
]
