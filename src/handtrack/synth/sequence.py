"""A synthetic sequence with ground truth: configuration, generation, writing.

:func:`synthesize` builds a :class:`SyntheticSequence` (poses, true shape, camera,
ground truth, the simulated user clicks); its frames are rendered on demand by
:meth:`SyntheticSequence.frame`. :func:`write_sequence` writes the folder layout of
``docs/formats.md``::

    OUT/frames/000000.png ...   8-bit BGR frames
    OUT/camera.json             the camera (world = camera frame)
    OUT/init.json               frame 0's 21 keypoints + click noise
    OUT/groundtruth.json        q, joints3d, joints2d of every frame, the true shape

Everything is deterministic for a seed: independent random streams
(``np.random.default_rng([seed, stream])``) feed the true shape, the skin texture, the
background, the clicks, the ``random`` scenario and (per frame) the sensor noise.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..camera import Camera
from ..errors import InputError, OptionError, OutputExists
from ..io import InitKeypoints, PoseSequence, write_camera, write_init, write_poses
from ..io._atomic import atomic_path
from ..kinematics import forward_kinematics
from ..model import HandModel
from ..render import Light, render
from .images import (
    BACKGROUNDS,
    LIGHTS,
    SkinTexture,
    compose,
    finish,
    make_background,
    make_skin_texture,
)
from .scenarios import SCENARIOS, trajectory
from .truehand import true_hand_primitives, true_shape

__all__ = ["SynthConfig", "SyntheticSequence", "synthesize", "write_sequence"]

_STREAM = {"shape": 1, "texture": 2, "background": 3, "init": 4, "scenario": 5, "noise": 6}
MAX_FRAMES = 100_000
MAX_SIDE = 8192


@dataclass(frozen=True)
class SynthConfig:
    """Options of ``handtrack synth`` (defaults are the command's).

    Attributes
    ----------
    scenario : str
        One of :data:`handtrack.synth.scenarios.SCENARIOS`.
    seed : int
        >= 0.
    frames : int or None
        Frame count of the motion; None for the scenario's default.
    hold : int
        Frames after the motion that hold its last pose (>= 0): time for the tracker to
        settle, say to pick up a finger that reappeared at the end (Sec. 3.1).
    width, height : int
        Image size, px; the camera is ``Camera.from_fov(width, height, 60)`` unless
        ``focal`` is given.
    focal : float or None
        Focal length, px (square pixels, principal point at the image centre); None: a
        60 degree horizontal field of view. A fixed focal length keeps the hand's size in
        pixels across image sizes (a larger sensor behind the same lens).
    light : {"top", "side"}
    shape_error : float
        Fraction in [0, 0.5] by which every part of the true hand differs from the
        default model (:func:`handtrack.synth.truehand.true_shape`).
    init_noise : float
        Standard deviation of the simulated clicks in ``init.json``, px per coordinate.
    noise : float
        Sensor noise, grey levels.
    background : {"plain", "texture", "clutter"}
    handedness : {"right", "left"}
    """

    scenario: str = "rotate-flex"
    seed: int = 0
    frames: int | None = None
    hold: int = 0
    width: int = 640
    height: int = 480
    light: str = "top"
    shape_error: float = 0.1
    init_noise: float = 3.0
    noise: float = 2.0
    background: str = "plain"
    handedness: str = "right"
    focal: float | None = None

    def validate(self) -> SynthConfig:
        """Check every field; raise :class:`~handtrack.errors.OptionError` naming the bad one."""
        checks = [
            ("scenario", self.scenario in SCENARIOS, f"must be one of {', '.join(SCENARIOS)}"),
            ("seed", self.seed >= 0, "must be >= 0"),
            ("frames", self.frames is None or 1 <= self.frames <= MAX_FRAMES,
             f"must be between 1 and {MAX_FRAMES}"),
            ("hold", 0 <= self.hold <= MAX_FRAMES, f"must be between 0 and {MAX_FRAMES}"),
            ("size", 16 <= self.width <= MAX_SIDE and 16 <= self.height <= MAX_SIDE,
             f"width and height must be between 16 and {MAX_SIDE} px"),
            ("light", self.light in LIGHTS, f"must be one of {', '.join(LIGHTS)}"),
            ("shape_error", 0.0 <= self.shape_error <= 0.5, "must be in [0, 0.5]"),
            ("init_noise", 0.0 <= self.init_noise <= 100.0, "must be in [0, 100] px"),
            ("noise", 0.0 <= self.noise <= 100.0, "must be in [0, 100] grey levels"),
            ("background", self.background in BACKGROUNDS,
             f"must be one of {', '.join(BACKGROUNDS)}"),
            ("handedness", self.handedness in ("right", "left"), "must be right or left"),
            ("focal", self.focal is None or 1.0 <= self.focal <= 100.0 * MAX_SIDE,
             f"must be between 1 and {100 * MAX_SIDE} px"),
        ]
        for option, ok, problem in checks:
            if not ok:
                value = getattr(self, option, None)
                shown = f" (got {value!r})" if value is not None else ""
                raise OptionError(option, problem + shown)
        return self


@dataclass(frozen=True)
class SyntheticSequence:
    """A generated sequence; frames are rendered on demand.

    Attributes
    ----------
    config : SynthConfig
    model : HandModel
        The kinematic tree shared by the true hand and the tracker.
    camera : Camera
    true_shape : ndarray, shape (16, 3)
        Per-part scales of the true hand.
    q : ndarray, shape (F, 26)
        True poses.
    groundtruth : PoseSequence
        ``kind="groundtruth"``; joints at the true shape.
    init : InitKeypoints
        Frame 0's 2D keypoints plus click noise.
    texture : SkinTexture
    background : ndarray, shape (H, W, 3), float32 BGR
    light : Light
    """

    config: SynthConfig
    model: HandModel
    camera: Camera
    true_shape: np.ndarray
    q: np.ndarray
    groundtruth: PoseSequence
    init: InitKeypoints
    texture: SkinTexture
    background: np.ndarray
    light: Light

    def __len__(self) -> int:
        return len(self.q)

    def render(self, i: int):
        """The :class:`~handtrack.render.RenderResult` of the true hand in frame ``i``."""
        frames = forward_kinematics(self.model, self.q[i], self.true_shape)
        return render(true_hand_primitives(self.model, frames), self.camera)

    def frame(self, i: int) -> np.ndarray:
        """Frame ``i``, shape (H, W, 3), uint8 BGR (deterministic for the seed)."""
        image = compose(self.render(i), self.texture, self.light, self.background)
        rng = np.random.default_rng([self.config.seed, _STREAM["noise"], i])
        return finish(image, rng, self.config.noise)

    def frames(self) -> Iterator[np.ndarray]:
        """All frames in order."""
        for i in range(len(self)):
            yield self.frame(i)


def synthesize(config: SynthConfig) -> SyntheticSequence:
    """Build a synthetic sequence (no image is rendered yet).

    Parameters
    ----------
    config : SynthConfig
        Validated here.
    """
    config.validate()

    def rng(stream: str) -> np.random.Generator:
        return np.random.default_rng([config.seed, _STREAM[stream]])

    model = HandModel.default(config.handedness)
    camera = Camera.from_fov(config.width, config.height, 60.0)
    if config.focal is not None:
        K = camera.K.copy()
        K[0, 0] = K[1, 1] = config.focal
        camera = Camera(config.width, config.height, K)
    shape = true_shape(rng("shape"), config.shape_error)
    seed = int(rng("scenario").integers(2**31))
    q = trajectory(config.scenario, config.frames, model, seed=seed)
    q = np.concatenate([q, np.repeat(q[-1:], config.hold, axis=0)])
    gt = PoseSequence.from_poses(model, camera, q, shape, kind="groundtruth")
    clicks = gt.joints2d[0] + rng("init").normal(0.0, config.init_noise, (21, 2))
    init = InitKeypoints(clicks, config.handedness, 0)
    texture = make_skin_texture(rng("texture"))
    background = make_background(config.background, config.width, config.height, rng("background"))
    return SyntheticSequence(
        config, model, camera, shape, q, gt, init, texture, background, LIGHTS[config.light]
    )


def _check_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    if out.exists() and any(out.iterdir()) and not force:
        raise OutputExists(out, "exists and is not empty")


def write_sequence(
    seq: SyntheticSequence,
    out: str | Path,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write a sequence to ``out`` (layout in the module docstring).

    Everything is written to a temporary folder beside ``out`` first and moved in at
    the end, so an error leaves ``out`` as it was.

    Parameters
    ----------
    seq : SyntheticSequence
    out : str or Path
        Folder; must be missing or empty unless ``force``.
    force : bool
        Replace an existing sequence in ``out`` (its ``frames/`` folder and the three
        JSON files; other files are left alone).
    progress : callable, optional
        Called as ``progress(done, total)`` after each frame.

    Returns
    -------
    out : Path
    """
    out = Path(out)
    _check_out(out, force)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out, merge=True) as tmp:  # an existing out keeps its other files
        (tmp / "frames").mkdir(parents=True)
        for i, image in enumerate(seq.frames()):
            path = tmp / "frames" / f"{i:06d}.png"
            if not cv2.imwrite(str(path), image):
                raise InputError(path, "cannot write image")
            if progress is not None:
                progress(i + 1, len(seq))
        write_camera(tmp / "camera.json", seq.camera)
        write_init(tmp / "init.json", seq.init)
        write_poses(tmp / "groundtruth.json", seq.groundtruth)
    return out
