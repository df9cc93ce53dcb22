"""The articulated hand model of Lu et al. (2003), Sec. 2, as data.

The tree is a palm (link 0, a box) and five chains of four links: a zero-length,
zero-mass dummy link after the 2-DOF base joint, then three phalanges (elliptic
cylinders). Link ``i`` is the child of joint ``i - 1``; every link frame sits at the
joint that starts it (Sec. 2: "each link has a local coordinate frame fixed to its
starting end"). Frames, units and orders are in ``docs/conventions.md``.

Everything here is fixed data; kinematics lives in :mod:`handtrack.kinematics`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "DOF_NAMES",
    "FINGER_NAMES",
    "JOINT_NAMES",
    "N_DOF",
    "N_GLOBAL",
    "N_JOINTS",
    "N_LINKS",
    "N_PARTS",
    "THUMB_PARTS",
    "HandModel",
    "default_shape",
]

FINGER_NAMES = ("thumb", "index", "middle", "ring", "little")

#: The 21 keypoints, MediaPipe order.
JOINT_NAMES = (
    "wrist",
    "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "little_mcp", "little_pip", "little_dip", "little_tip",
)

N_GLOBAL = 6
N_JOINTS = 20
N_DOF = N_GLOBAL + N_JOINTS
N_LINKS = 21
#: Parts with geometry (and shape parameters): the palm and 15 phalanges.
N_PARTS = 16
#: Part ids of the thumb's phalanges: part 0 is the palm, finger ``f`` has parts ``1 + 3 f`` on.
THUMB_PARTS = (1, 2, 3)

GLOBAL_DOF_NAMES = ("global_tx", "global_ty", "global_tz", "global_rx", "global_ry", "global_rz")
_JOINT_DOF = {
    "thumb": ("cmc_abd", "cmc_flex", "mcp_flex", "ip_flex"),
    **{f: ("mcp_abd", "mcp_flex", "pip_flex", "dip_flex") for f in FINGER_NAMES[1:]},
}
#: The 26 pose DOF in order (docs/conventions.md).
DOF_NAMES = GLOBAL_DOF_NAMES + tuple(f"{f}_{j}" for f in FINGER_NAMES for j in _JOINT_DOF[f])


def default_shape() -> np.ndarray:
    """Return the default shape: no scaling of any part.

    Returns
    -------
    shape : ndarray, shape (16, 3)
        Scale factors of (width, length, thickness), i.e. local (x, y, z), per part.
    """
    return np.ones((N_PARTS, 3))


def _tree() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kinematic tree: ``joint_parent_link``, ``link_parent``, ``link_part``, ``part_link``.

    Finger ``f`` has joints ``4 f .. 4 f + 3`` and child links ``4 f + 1 .. 4 f + 4``:
    the dummy link after the base joint, then its three phalanges (parts ``1 + 3 f ..``).
    """
    joint_parent = np.zeros(N_JOINTS, int)
    link_parent = np.full(N_LINKS, -1, int)
    link_part = np.full(N_LINKS, -1, int)
    part_link = np.zeros(N_PARTS, int)
    link_part[0] = 0
    for f in range(len(FINGER_NAMES)):
        j0 = 4 * f
        for k in range(4):
            j = j0 + k
            joint_parent[j] = 0 if k == 0 else j  # link j is the child of joint j-1
            link_parent[j + 1] = joint_parent[j]
        for k in range(3):  # phalanges on links j0+2 .. j0+4
            link_part[j0 + 2 + k] = 1 + 3 * f + k
            part_link[1 + 3 * f + k] = j0 + 2 + k
    return joint_parent, link_parent, link_part, part_link


def _chain_geometry(palm: dict, fingers: list, joint_parent: np.ndarray, link_part: np.ndarray):
    """Part dimensions, joint offsets, fixed rotations, axes and limits from the data.

    Returns ``part_dims`` (16, 3) mm, ``joint_offset`` (20, 3) in units of the parent
    part's dimensions, ``joint_rotation`` (20, 3, 3), ``joint_axis`` (20, 3) and
    ``dof_limits`` (20, 2) radians, as the :class:`HandModel` attributes of those names.
    """
    part_dims = np.zeros((N_PARTS, 3))
    offset = np.zeros((N_JOINTS, 3))
    rot = np.tile(np.eye(3), (N_JOINTS, 1, 1))
    axis = np.zeros((N_JOINTS, 3))
    limits = np.zeros((N_JOINTS, 2))
    part_dims[0] = [palm["width"], palm["length"], palm["thickness"]]
    flex_axis = np.array([1.0, 0.0, 0.0])  # flexion moves local +y toward +z (palmar)
    for f, fd in enumerate(fingers):
        j0 = 4 * f  # joints j0..j0+3, child links j0+1..j0+4
        for k in range(4):
            limits[j0 + k] = np.deg2rad(fd["limits_deg"][k])
        offset[j0] = fd["base"]
        zxy = fd["base_rotation_zxy_deg"]
        rot[j0] = Rotation.from_euler("ZXY", zxy, degrees=True).as_matrix()
        axis[j0] = fd["abduction_axis"]
        axis[j0 + 1 : j0 + 4] = flex_axis
        for k in range(3):  # phalanges on links j0+2 .. j0+4
            part_dims[1 + 3 * f + k] = [fd["widths"][k], fd["lengths"][k], fd["thicknesses"][k]]
            if k < 2:  # the next joint sits at the end of this phalanx
                offset[j0 + 2 + k] = [0.0, fd["lengths"][k], 0.0]
    # The offsets stored are in units of the parent part's dimensions so that
    # a shape change rescales them (the tips of phalanges stay at their ends).
    for j in range(N_JOINTS):
        parent_part = link_part[joint_parent[j]]
        if parent_part >= 0:
            offset[j] = offset[j] / part_dims[parent_part]
    return part_dims, offset, rot, axis, limits


def _keypoints(palm: dict, part_dims: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link and unit-local position of each keypoint: the wrist; each finger's joints, tip."""
    kp_link = np.zeros(21, int)
    kp_local = np.zeros((21, 3))
    kp_local[0] = np.asarray(palm["wrist"], float) / part_dims[0]
    for f in range(len(FINGER_NAMES)):
        j0 = 4 * f
        for k in range(3):  # base joint, then the two inner joints: link origins
            kp_link[1 + 4 * f + k] = j0 + 2 + k
        kp_link[4 + 4 * f] = j0 + 4  # the tip: the far end of the distal phalanx
        kp_local[4 + 4 * f] = [0.0, 1.0, 0.0]
    return kp_link, kp_local


def _mirrored(offset: np.ndarray, rot: np.ndarray, axis: np.ndarray, kp_local: np.ndarray):
    """The right hand's chain data as the left hand's (docs/conventions.md).

    Conjugates the chain by the reflection S = diag(-1, 1, 1): offsets S p, fixed
    rotations S R S, axes -S a (an axial vector). Parts are symmetric in x, so their
    local geometry is unchanged.
    """
    s = np.diag([-1.0, 1.0, 1.0])
    return offset @ s.T, s @ rot @ s, -(axis @ s.T), kp_local @ s.T


@dataclass(frozen=True)
class HandModel:
    """The kinematic tree and the default geometry of one hand.

    Attributes
    ----------
    handedness : {"right", "left"}
    joint_parent_link : ndarray, shape (20,), int
        Parent link of joint ``j``; its child link is ``j + 1``.
    link_parent : ndarray, shape (21,), int
        Parent link of each link (-1 for the palm).
    link_part : ndarray, shape (21,), int
        Part index of each link (-1 for the five dummy links).
    part_link : ndarray, shape (16,), int
        Link carrying each part.
    part_dims : ndarray, shape (16, 3), mm
        Default (width, length, thickness) of each part: full extents along local
        (x, y, z). Phalanges are elliptic cylinders along local +y from 0 to length;
        the palm is a box x in [-w/2, w/2], y in [0, l], z in [-t/2, t/2].
    joint_offset : ndarray, shape (20, 3), mm
        Joint origin in the parent link's frame at the default shape. It scales
        component-wise with the parent part's shape (dummy parents: zero offset).
    joint_rotation : ndarray, shape (20, 3, 3)
        Fixed rotation from the parent link frame to the joint frame at zero angle.
    joint_axis : ndarray, shape (20, 3)
        Unit rotation axis in the joint frame (also in the child link frame).
    dof_limits : ndarray, shape (20, 2), radians
        Lower and upper limit of each revolute joint (the joint limits of Sec. 5).
    keypoint_link : ndarray, shape (21,), int
        Link carrying each keypoint.
    keypoint_local : ndarray, shape (21, 3)
        Keypoint position in its link frame, in units of the part's dimensions
        (multiply by ``part_dims * shape`` of the part for millimetres).
    density : float, g/cm^3
        Tissue density, from which the dynamics (Sec. 5) take each part's mass and inertia.
    rounded_tips : bool
        Draw each distal phalanx with a rounded end that reaches the fingertip (a capsule,
        :func:`handtrack.render.model_primitives`) instead of the paper's flat-ended
        cylinder. Only the rendered solid changes: kinematics, keypoints, shape factors
        and the dynamics' inertias are those of the cylinder.
    """

    handedness: str
    joint_parent_link: np.ndarray
    link_parent: np.ndarray
    link_part: np.ndarray
    part_link: np.ndarray
    part_dims: np.ndarray
    joint_offset: np.ndarray
    joint_rotation: np.ndarray
    joint_axis: np.ndarray
    dof_limits: np.ndarray
    keypoint_link: np.ndarray
    keypoint_local: np.ndarray
    density: float
    dof_names: tuple[str, ...] = field(default=())
    part_names: tuple[str, ...] = field(default=())
    sources: dict = field(default_factory=dict)
    rounded_tips: bool = True

    # ------------------------------------------------------------------ constructors
    @classmethod
    def default(cls, handedness: str = "right") -> HandModel:
        """Build the average adult male hand of the shipped data file.

        Parameters
        ----------
        handedness : {"right", "left"}
            A left hand is the mirror image of the right one in its palm frame
            (x -> -x); joint angles keep their anatomical meaning.
        """
        text = resources.files("handtrack").joinpath("data/hand_default.json").read_text()
        return cls.from_dict(json.loads(text), handedness)

    @classmethod
    def from_dict(cls, data: dict, handedness: str = "right") -> HandModel:
        """Build a model from the hand-model data format (see ``docs/formats.md``)."""
        if handedness not in ("right", "left"):
            raise ValueError(f"handedness must be 'right' or 'left', not {handedness!r}")
        palm = data["palm"]
        fingers = data["fingers"]
        if [f["name"] for f in fingers] != list(FINGER_NAMES):
            raise ValueError(f"fingers must be {FINGER_NAMES} in this order")
        joint_parent, link_parent, link_part, part_link = _tree()
        part_dims, offset, rot, axis, limits = _chain_geometry(palm, fingers, joint_parent,
                                                               link_part)
        kp_link, kp_local = _keypoints(palm, part_dims)
        if handedness == "left":
            offset, rot, axis, kp_local = _mirrored(offset, rot, axis, kp_local)
        return cls(
            handedness=handedness,
            joint_parent_link=joint_parent,
            link_parent=link_parent,
            link_part=link_part,
            part_link=part_link,
            part_dims=part_dims,
            joint_offset=offset,
            joint_rotation=rot,
            joint_axis=axis,
            dof_limits=limits,
            keypoint_link=kp_link,
            keypoint_local=kp_local,
            density=float(data.get("density_g_per_cm3", 1.1)),
            dof_names=GLOBAL_DOF_NAMES + tuple(
                f"{fd['name']}_{n}" for fd in fingers for n in fd["joints"]),
            part_names=("palm",) + tuple(
                f"{fd['name']}_{n}" for fd in fingers for n in fd["segments"]),
            sources=dict(data.get("sources", {})),
        )

    # ------------------------------------------------------------------ derived data
    @property
    def limits_full(self) -> np.ndarray:
        """Limits of all 26 DOF, shape (26, 2); the global DOF are (-inf, inf)."""
        out = np.full((N_DOF, 2), [-np.inf, np.inf])
        out[N_GLOBAL:] = self.dof_limits
        return out

    @property
    def ancestors(self) -> np.ndarray:
        """Boolean (21 links, 20 joints): joint ``j`` moves link ``l``."""
        anc = np.zeros((N_LINKS, N_JOINTS), bool)
        for link in range(1, N_LINKS):
            cur = link
            while cur > 0:
                anc[link, cur - 1] = True
                cur = self.link_parent[cur]
        return anc

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Clip the 20 joint angles of ``q`` (shape (..., 26)) to their limits."""
        q = np.array(q, float, copy=True)
        q[..., N_GLOBAL:] = np.clip(q[..., N_GLOBAL:], self.dof_limits[:, 0], self.dof_limits[:, 1])
        return q

    def rest_pose(self, translation=(0.0, 0.0, 400.0), rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
        """A pose with every joint angle zero (clipped into its limits).

        Parameters
        ----------
        translation : array_like, shape (3,), mm
            Palm-frame origin (the wrist) in the camera frame.
        rotvec : array_like, shape (3,), radians
            Global rotation as a rotation vector.
        """
        q = np.zeros(N_DOF)
        q[:3] = translation
        q[3:6] = rotvec
        return self.clip(q)
