"""The TI1K reader, on the real data beside the project (skipped when absent)."""

import numpy as np
import pytest

from handtrack.datasets import find_ti1k, ti1k_clips

ROOT = find_ti1k()
pytestmark = pytest.mark.skipif(ROOT is None, reason="../shared/data/ti1k is not present")


def test_all_twelve_clips_load_with_consistent_labels():
    clips = ti1k_clips(ROOT)
    assert len(clips) == 12
    for c in clips:
        assert c.labels_px.shape == (50, 2, 2) and c.mediapipe.shape == (50, 21, 2)
        assert c.handedness in ("right", "left")
        assert np.isfinite(c.init_keypoints).all()
        # labelled tips lie inside the labelled hand box (a few px of slack)
        lo, hi = c.bbox_px[:, None, :2] - 5, c.bbox_px[:, None, 2:] + 5
        assert ((c.labels_px >= lo) & (c.labels_px <= hi)).all(axis=-1).mean() > 0.95
        assert abs(c.camera.fx - 554.3) < 0.1


def test_mediapipe_index_tip_is_near_the_label():
    """The reference landmarks agree with the labels to tens of pixels (sanity of units)."""
    for c in ti1k_clips(ROOT):
        ok = np.isfinite(c.mediapipe[:, 8, 0])
        err = np.linalg.norm(c.mediapipe[ok, 8] - c.labels_px[ok, 1], axis=-1)
        assert np.median(err) < 30, c.name
