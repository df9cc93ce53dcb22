"""Pose trajectories ``q(t)`` of the synthetic scenarios (after Lu et al. 2003, Sec. 7).

Pure functions of the frame count (and a seed for ``random``). Every trajectory is
smooth (C1 ramps between key poses, paced like 30 fps video of a natural motion), stays
inside the model's joint limits and is designed so that the fingers do not cross one
another.

Scenarios
---------
rotate-flex
    Fig. 3: the whole hand rotates (about the vertical and the viewing axis), the
    fingers bend toward the thumb one after the other and straighten, and the hand
    rotates back to where it started. Palm toward the camera.
flex-occlude
    Fig. 4: the ring and little fingers flex far away from the camera until the
    little finger is hidden behind the palm, then the hand turns about 90 degrees
    about its long axis (thumb side toward the camera). The back of the hand faces
    the camera: only then can a flexing finger move *away* from it and disappear.
grasp
    A power grasp: the four fingers curl and the thumb opposes, then the hand opens.
count
    From a fist, the index, middle, ring, little finger and thumb extend one after
    another (counting one to five).
random
    Smooth random motion: random key poses every ~25 frames (joint angles in a
    collision-free part of the limits, global rotation within about +-25 degrees,
    translation within a few centimetres) joined by monotone cubic interpolation,
    which never overshoots the key poses and so stays within the limits.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.spatial.transform import Rotation

from ..model import DOF_NAMES, N_DOF, N_GLOBAL, HandModel

__all__ = [
    "DEFAULT_FRAMES",
    "HAND_CENTER_PALM",
    "SCENARIOS",
    "WORKING_DISTANCE",
    "trajectory",
]

#: Default number of frames of each scenario.
DEFAULT_FRAMES = {
    "rotate-flex": 60,
    "flex-occlude": 60,
    "grasp": 70,
    "count": 120,
    "random": 60,
}
SCENARIOS = tuple(DEFAULT_FRAMES)

#: Distance of the hand's centre from the camera, mm.
WORKING_DISTANCE = 400.0
#: The point of the palm frame (mm) placed on the optical axis; rotations turn about it.
HAND_CENTER_PALM = np.array([15.0, 95.0, 0.0])

_PALM_TO_CAMERA = Rotation.from_rotvec([np.pi, 0.0, 0.0])  # fingers up, palm toward camera
_BACK_TO_CAMERA = Rotation.from_rotvec([0.0, 0.0, np.pi])  # fingers up, back toward camera
_IDX = {name: i for i, name in enumerate(DOF_NAMES)}


# ---------------------------------------------------------------------- profiles
def _ramp(s: np.ndarray, a: float, b: float) -> np.ndarray:
    """0 before ``a``, 1 after ``b``, a C1 smoothstep in between."""
    x = np.clip((np.asarray(s, float) - a) / (b - a), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _bump(s: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    """Rise over ``[a, b]``, hold, fall over ``[c, d]``."""
    return _ramp(s, a, b) - _ramp(s, c, d)


def _deg(values) -> np.ndarray:
    return np.deg2rad(np.asarray(values, float))


def _finger_angles(q: np.ndarray, finger: str, weight: np.ndarray, angles_deg) -> None:
    """Add ``weight`` (F,) times ``angles_deg`` (4,) to the four DOF of ``finger``."""
    names = [n for n in DOF_NAMES if n.startswith(finger + "_")]
    q[:, [_IDX[n] for n in names]] += weight[:, None] * _deg(angles_deg)[None, :]


def _global_pose(
    q: np.ndarray,
    base: Rotation,
    motion: Rotation,
    shift: np.ndarray | None = None,
) -> None:
    """Set the 6 global DOF: ``base`` orientation turned by ``motion`` about the hand centre.

    The centre ``HAND_CENTER_PALM`` stays at ``(0, 0, WORKING_DISTANCE) + shift`` in
    the camera frame.
    """
    n = len(q)
    centre = np.array([0.0, 0.0, WORKING_DISTANCE]) + (np.zeros((n, 3)) if shift is None else shift)
    rot = motion * base
    q[:, 3:6] = rot.as_rotvec()
    q[:, :3] = centre - rot.apply(HAND_CENTER_PALM)


# ---------------------------------------------------------------------- scenarios
def _rotate_flex(s: np.ndarray, model: HandModel, rng) -> np.ndarray:
    """Fig. 3: rotate, bend the fingers toward the thumb in turn, rotate back."""
    q = np.zeros((len(s), N_DOF))
    turn = _ramp(s, 0.0, 0.25) - _ramp(s, 0.78, 1.0)
    motion = Rotation.from_rotvec(turn[:, None] * _deg([-12.0, 35.0, -12.0]))
    _global_pose(q, _PALM_TO_CAMERA, motion)
    # Each finger bends (flexion toward the palm, mild abduction toward the thumb for the
    # index, which has room on that side) and straightens, in a wave from index to little.
    bends = {
        "index": [5.0, 28.0, 36.0, 20.0],
        "middle": [0.0, 28.0, 36.0, 20.0],
        "ring": [0.0, 28.0, 36.0, 20.0],
        "little": [0.0, 26.0, 34.0, 18.0],
    }
    for k, (finger, angles) in enumerate(bends.items()):
        a = 0.25 + 0.04 * k
        _finger_angles(q, finger, _bump(s, a, a + 0.2, a + 0.22, a + 0.42), angles)
    # The thumb follows a little (bends toward the palm), so it is not rigid.
    _finger_angles(q, "thumb", _bump(s, 0.30, 0.45, 0.60, 0.75), [5.0, 8.0, 15.0, 20.0])
    return q


def _flex_occlude(s: np.ndarray, model: HandModel, rng) -> np.ndarray:
    """Fig. 4: ring and little flex behind the palm, then a quarter turn."""
    q = np.zeros((len(s), N_DOF))
    turn = _ramp(s, 0.52, 1.0)
    # Thumb side toward the camera: for the back view the thumb is at -x (image left).
    motion = Rotation.from_rotvec(turn[:, None] * _deg([0.0, -85.0, 0.0]))
    _global_pose(q, _BACK_TO_CAMERA, motion)
    flex = _ramp(s, 0.0, 0.48)
    _finger_angles(q, "ring", flex, [0.0, 75.0, 90.0, 45.0])
    _finger_angles(q, "little", flex, [0.0, 85.0, 90.0, 45.0])
    # The middle finger follows its neighbour a little, as a real hand must.
    _finger_angles(q, "middle", flex, [0.0, 15.0, 20.0, 10.0])
    return q


def _grasp(s: np.ndarray, model: HandModel, rng) -> np.ndarray:
    """Close the hand around an imaginary cylinder, then open it."""
    q = np.zeros((len(s), N_DOF))
    motion = Rotation.from_rotvec(_ramp(s, 0.0, 1.0)[:, None] * _deg([0.0, 10.0, 0.0]))
    _global_pose(q, _PALM_TO_CAMERA, motion)
    close = _bump(s, 0.05, 0.45, 0.55, 0.95)
    for finger in ("index", "middle", "ring", "little"):
        _finger_angles(q, finger, close, [0.0, 55.0, 70.0, 35.0])
    _finger_angles(q, "thumb", close, [25.0, 25.0, 20.0, 25.0])
    return q


def _count(s: np.ndarray, model: HandModel, rng) -> np.ndarray:
    """A fist, then one, two, three, four, five fingers."""
    q = np.zeros((len(s), N_DOF))
    _global_pose(q, _PALM_TO_CAMERA, Rotation.identity(len(s)))
    fist = [0.0, 75.0, 90.0, 45.0]
    for k, finger in enumerate(("index", "middle", "ring", "little", "thumb")):
        a = 0.04 + 0.155 * k  # overlapping extensions: the next starts as one is halfway
        bent = [10.0, 20.0, 40.0, 50.0] if finger == "thumb" else fist
        _finger_angles(q, finger, 1.0 - _ramp(s, a, a + 0.3), bent)
    return q


def _random(s: np.ndarray, model: HandModel, rng) -> np.ndarray:
    """Random key poses joined by monotone cubics (never leaving the key poses' range)."""
    n = len(s)
    n_keys = max(2, int(round(n / 25)) + 1)
    t_keys = np.linspace(0.0, 1.0, n_keys)
    keys = np.zeros((n_keys, N_DOF))
    for k in range(n_keys):
        key = keys[k]
        spread = rng.uniform(0.0, 1.0)  # common spread: neighbours never converge
        for finger, abd in (("index", 12.0), ("middle", 3.0), ("ring", 8.0), ("little", 15.0)):
            mcp = rng.uniform(-10.0, 70.0)
            pip = rng.uniform(0.0, 1.0) * max(mcp, 10.0) * 1.2  # PIP follows the MCP
            dip = pip * rng.uniform(0.4, 0.7)
            dofs = [_IDX[f"{finger}_{d}"] for d in ("mcp_abd", "mcp_flex", "pip_flex", "dip_flex")]
            key[dofs] = _deg([spread * abd, mcp, pip, dip])
        key[6:10] = _deg(
            [rng.uniform(0, 30), rng.uniform(-10, 15), rng.uniform(0, 30), rng.uniform(0, 40)]
        )
        key[3:6] = rng.uniform(-1, 1, 3) * _deg([20.0, 25.0, 15.0])  # rotation about the centre
        key[:3] = rng.uniform(-1, 1, 3) * [25.0, 20.0, 30.0]  # shift of the centre, mm
    keys[0, 3:6] *= 0.3  # start near the canonical view, as a user's initial frame would be
    path = PchipInterpolator(t_keys, keys, axis=0)(s)
    q = np.zeros((n, N_DOF))
    q[:, N_GLOBAL:] = path[:, N_GLOBAL:]
    _global_pose(q, _PALM_TO_CAMERA, Rotation.from_rotvec(path[:, 3:6]), shift=path[:, :3])
    return q


_FUNCS = {
    "rotate-flex": _rotate_flex,
    "flex-occlude": _flex_occlude,
    "grasp": _grasp,
    "count": _count,
    "random": _random,
}


def trajectory(
    name: str,
    n_frames: int | None = None,
    model: HandModel | None = None,
    seed: int = 0,
) -> np.ndarray:
    """The poses of one scenario.

    Parameters
    ----------
    name : str
        One of :data:`SCENARIOS`.
    n_frames : int, optional
        Number of frames (>= 1); default :data:`DEFAULT_FRAMES` of the scenario. The
        motion is the same whatever the count: more frames sample it more finely.
    model : HandModel, optional
        Gives the joint limits; default ``HandModel.default()``. A left hand takes the
        same joint angles (the mirror motion).
    seed : int
        Seeds the ``random`` scenario; the others do not depend on it.

    Returns
    -------
    q : ndarray, shape (F, 26)
        Poses (mm, radians) in the camera frame, within ``model.dof_limits``.
    """
    if name not in _FUNCS:
        raise ValueError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")
    n = DEFAULT_FRAMES[name] if n_frames is None else int(n_frames)
    if n < 1:
        raise ValueError(f"n_frames must be >= 1, got {n}")
    model = HandModel.default() if model is None else model
    s = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(1)
    q = _FUNCS[name](s, model, np.random.default_rng(seed))
    if model.handedness == "left":
        # Mirror the global motion through the camera's x = 0 plane so that a left hand
        # performs the mirror image of the right hand's motion: rotation vectors of a
        # reflected motion are (r_x, -r_y, -r_z), translations (-t_x, t_y, t_z).
        q[:, [0, 4, 5]] *= -1.0
    return model.clip(q)
