"""The palm detector: MediaPipe's SSD palm network, its anchors, decoding and suppression.

After MediaPipe's ``palm_detection_cpu.pbtxt``: the whole image, letterboxed into the
192 x 192 input (black border), 2016 anchors on a 24 x 24 and a 12 x 12 grid, each
regressing a box and 7 palm keypoints, scores through a clipped sigmoid, weighted
non-maximum suppression; then ``palm_detection_detection_to_roi.pbtxt``: the hand's crop
from the best palm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._runtime import Network, run
from .rect import Rect, crop, crop_to_image, normalize_radians, pad_to_aspect, transform_rect

__all__ = [
    "PalmDetection",
    "decode_palms",
    "detect_palms",
    "palm_rect",
    "ssd_anchors",
    "weighted_nms",
]

#: The 7 keypoints of a palm detection, in the network's order.
PALM_KEYPOINTS = (
    "wrist_center", "index_mcp", "middle_mcp", "ring_mcp", "pinky_mcp", "thumb_cmc", "thumb_mcp"
)  # fmt: skip


@dataclass(frozen=True)
class PalmDetection:
    """One palm found by the detector, in pixels of the image it was run on.

    Attributes
    ----------
    box : ndarray, shape (4,), pixels
        ``[u_min, v_min, u_max, v_max]`` of the palm (not of the whole hand).
    keypoints : ndarray, shape (7, 2), pixels
        :data:`PALM_KEYPOINTS`: wrist centre, index/middle/ring/little MCP, thumb CMC and MCP.
    score : float
        The detector's confidence in [0, 1].
    """

    box: np.ndarray
    keypoints: np.ndarray
    score: float


def ssd_anchors(
    *, input_size: int = 192, strides: tuple[int, ...] = (8, 16, 16, 16), offset: float = 0.5
) -> np.ndarray:
    """Anchor centres of MediaPipe's palm detector (``SsdAnchorsCalculator``, fixed size).

    Each layer has two anchors per cell (aspect ratio 1 and the interpolated scale); layers
    of one stride share a grid, so strides 8, 16, 16, 16 give 2 anchors on each cell of a
    24 x 24 grid and 6 on each of a 12 x 12 grid: 2016 in all. With a fixed anchor size
    every anchor is 1 x 1, so only the centres are returned.

    Returns
    -------
    ndarray, shape (N, 2)
        ``(x, y)`` centres, normalised to the input (0 to 1), row by row.
    """
    out = []
    layer = 0
    while layer < len(strides):
        last = layer
        while last < len(strides) and strides[last] == strides[layer]:
            last += 1
        size = math.ceil(input_size / strides[layer])
        ys, xs = np.mgrid[0:size, 0:size]
        cells = np.stack([xs.ravel(), ys.ravel()], axis=1)
        out.append(np.repeat((cells + offset) / size, 2 * (last - layer), axis=0))
        layer = last
    return np.concatenate(out)


def decode_palms(
    raw_boxes: np.ndarray,
    raw_scores: np.ndarray,
    anchors: np.ndarray,
    *,
    input_size: int = 192,
    min_score: float = 0.5,
    clip: float = 100.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The network's raw outputs as boxes, keypoints and scores (``TensorsToDetections``).

    Parameters
    ----------
    raw_boxes : ndarray, shape (N, 18)
        Per anchor: box centre offset ``(dx, dy)``, size ``(w, h)`` and the 7 keypoints'
        offsets, all in input pixels (x before y).
    raw_scores : ndarray, shape (N,) or (N, 1)
        Logits.
    anchors : ndarray, shape (N, 2)
        :func:`ssd_anchors`.
    input_size : int
        The input's side, pixels (the x/y/w/h scales).
    min_score : float
        Detections scoring less are dropped (MediaPipe's ``min_detection_confidence``).
    clip : float
        Logits are clipped to [-clip, clip] before the sigmoid.

    Returns
    -------
    boxes : ndarray, shape (M, 4)
        ``[x_min, y_min, x_max, y_max]``, normalised to the input.
    keypoints : ndarray, shape (M, 7, 2), normalised to the input
    scores : ndarray, shape (M,)
    """
    scores = 1.0 / (1.0 + np.exp(-np.clip(np.ravel(raw_scores), -clip, clip)))
    keep = scores >= min_score
    raw, anc = raw_boxes[keep] / input_size, anchors[keep]
    centre = raw[:, 0:2] + anc
    half = raw[:, 2:4] / 2.0
    boxes = np.hstack([centre - half, centre + half])
    keypoints = raw[:, 4:].reshape(-1, 7, 2) + anc[:, None, :]
    return boxes, keypoints, scores[keep]


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Intersection over union of one box, shape (4,), with each of ``boxes``, shape (M, 4)."""
    lo = np.maximum(box[:2], boxes[:, :2])
    hi = np.minimum(box[2:], boxes[:, 2:])
    inter = np.prod(np.clip(hi - lo, 0.0, None), axis=1)
    area = np.prod(box[2:] - box[:2])
    union = area + np.prod(boxes[:, 2:] - boxes[:, :2], axis=1) - inter
    return np.where((inter > 0) & (union > 0), inter / np.where(union > 0, union, 1.0), 0.0)


def weighted_nms(
    boxes: np.ndarray, keypoints: np.ndarray, scores: np.ndarray, *, threshold: float = 0.3
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """MediaPipe's weighted non-maximum suppression (``NonMaxSuppressionCalculator``).

    The best-scoring box and every box overlapping it by IoU > ``threshold`` form a
    cluster; the cluster's box corners and keypoints are averaged, weighted by score,
    and it keeps its best score. Repeat on what is left.

    Parameters
    ----------
    boxes : ndarray, shape (M, 4), ``[x_min, y_min, x_max, y_max]``
    keypoints : ndarray, shape (M, K, 2)
    scores : ndarray, shape (M,)
    threshold : float
        The IoU above which two boxes are one detection.

    Returns
    -------
    list of (box, keypoints, score)
        Best first; box shape (4,), keypoints shape (K, 2).
    """
    order = np.argsort(-scores, kind="stable")
    out = []
    while order.size:
        top = order[0]
        members = order[_iou(boxes[top], boxes[order]) > threshold]
        w = scores[members]
        box = (boxes[members] * w[:, None]).sum(0) / w.sum()
        kps = (keypoints[members] * w[:, None, None]).sum(0) / w.sum()
        out.append((box, kps, float(scores[top])))
        rest = order[_iou(boxes[top], boxes[order]) <= threshold]
        if rest.size == order.size:  # nothing clustered, as MediaPipe stops
            break
        order = rest
    return out


def detect_palms(
    network: Network, image_rgb: np.ndarray, *, min_score: float = 0.5, nms_threshold: float = 0.3
) -> list[PalmDetection]:
    """Run the palm detector on a whole image.

    Parameters
    ----------
    network : Network
        A palm detection network (``palm_detection_full`` or ``_lite``).
    image_rgb : ndarray, shape (H, W, 3), uint8, RGB
    min_score : float
        Minimum detection confidence.
    nms_threshold : float
        IoU above which detections are merged.

    Returns
    -------
    list of PalmDetection
        Best first, in pixels of the image.
    """
    h, w = image_rgb.shape[:2]
    size = network.input_size
    # the whole image, letterboxed: the rect grown to the input's (square) aspect
    frame = pad_to_aspect(Rect((w / 2.0, h / 2.0), (float(w), float(h))), *size)
    raw_boxes, raw_scores = run(network, crop(image_rgb, frame, *size, border="zero"))
    boxes, kps, scores = decode_palms(
        raw_boxes[0], raw_scores[0], _anchors(size[0]), input_size=size[0], min_score=min_score
    )
    out = []
    for box, kp, score in weighted_nms(boxes, kps, scores, threshold=nms_threshold):
        corners = crop_to_image(box.reshape(2, 2) * size, frame, *size)
        out.append(PalmDetection(corners.ravel(), crop_to_image(kp * size, frame, *size), score))
    return out


_ANCHORS: dict[int, np.ndarray] = {}


def _anchors(input_size: int) -> np.ndarray:
    """The anchors of an input size, computed once."""
    if input_size not in _ANCHORS:
        _ANCHORS[input_size] = ssd_anchors(input_size=input_size)
    return _ANCHORS[input_size]


def palm_rect(palm: PalmDetection, *, scale: float = 2.6, shift_y: float = -0.5) -> Rect:
    """The hand's crop from a palm (``PalmDetectionDetectionToRoi``).

    The palm box, turned so that the line from the wrist centre (keypoint 0) to the middle
    finger's MCP (keypoint 2) points up, moved toward the fingers by half its height,
    squared with its longer side and grown 2.6 times to hold the whole hand.

    Parameters
    ----------
    palm : PalmDetection
    scale : float
        Growth of the squared box.
    shift_y : float
        Shift along the rect's y axis, in box heights (negative: toward the fingers).
    """
    u0, v0, u1, v1 = palm.box
    (x0, y0), (x1, y1) = palm.keypoints[0], palm.keypoints[2]
    rotation = normalize_radians(math.pi / 2.0 - math.atan2(-(y1 - y0), x1 - x0))
    box = Rect(((u0 + u1) / 2.0, (v0 + v1) / 2.0), (u1 - u0, v1 - v0), rotation)
    return transform_rect(box, scale=scale, shift_y=shift_y, square_long=True)
