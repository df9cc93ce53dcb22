"""Temporal smoothing of tracked poses (handtrack.smoothing, track --smooth)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from handtrack.smoothing import LagSmoother, smooth_poses, window_radius


def _trajectory(n=40, seed=0):
    """A smooth motion: translation and joints on sines, the hand turning about a tilted
    axis through more than pi (its rotation vector wraps)."""
    t = np.arange(n, dtype=float)
    q = np.zeros((n, 26))
    q[:, 0:3] = np.c_[20 * np.sin(t / 9), 10 * np.cos(t / 7), 400 + 30 * np.sin(t / 11)]
    axis = np.array([0.3, 0.9, 0.2]) / np.linalg.norm([0.3, 0.9, 0.2])
    q[:, 3:6] = Rotation.from_rotvec(np.outer(2.5 + 0.05 * t, axis)).as_rotvec()
    q[:, 6:] = 0.4 + 0.3 * np.sin(t[:, None] / 8 + np.arange(20) / 3)
    return q


def _angle(a, b):
    return (Rotation.from_rotvec(a) * Rotation.from_rotvec(b).inv()).magnitude()


def test_a_steady_motion_is_kept_to_the_ends_and_noise_is_taken_out():
    """A linear motion passes unchanged (the ends reflect, not repeat); noise shrinks."""
    n = 30
    q = np.zeros((n, 26))
    q[:, 0] = 2.0 * np.arange(n)  # 2 mm a frame
    q[:, 6:] = 0.01 * np.arange(n)[:, None]
    q[:, 3:6] = Rotation.from_rotvec(np.outer(0.02 * np.arange(n), [0, 0, 1])).as_rotvec()
    np.testing.assert_allclose(smooth_poses(q, 1.0), q, atol=1e-9)
    truth = _trajectory()
    rng = np.random.default_rng(1)
    noisy = truth + rng.normal(0, [1.0] * 3 + [0.0] * 3 + [0.02] * 20, truth.shape)
    s = smooth_poses(noisy, 2.0)
    inner = slice(6, -6)
    assert np.abs(s - truth)[inner, :3].mean() < 0.6 * np.abs(noisy - truth)[inner, :3].mean()
    assert np.abs(s - truth)[inner, 6:].mean() < 0.6 * np.abs(noisy - truth)[inner, 6:].mean()
    acc = lambda x: np.abs(np.diff(x[:, :3], 2, axis=0)).mean()  # noqa: E731
    assert acc(s) < 0.3 * acc(noisy)


def test_rotations_are_averaged_as_rotations_across_the_wrap():
    """The turn passes |r| = pi: the smoothed rotation stays on the true one, and each
    rotation vector is the one nearest the tracked frame's."""
    truth = _trajectory()
    assert np.linalg.norm(truth[:, 3:6], axis=1).max() > np.pi - 0.3  # it does wrap
    rng = np.random.default_rng(2)
    noise = Rotation.from_rotvec(rng.normal(0, 0.02, (len(truth), 3)))
    noisy = truth.copy()
    noisy[:, 3:6] = (noise * Rotation.from_rotvec(truth[:, 3:6])).as_rotvec()
    s = smooth_poses(noisy, 2.0)
    err_s = _angle(s[:, 3:6], truth[:, 3:6])
    err_n = _angle(noisy[:, 3:6], truth[:, 3:6])
    assert err_s[6:-6].max() < 0.03 and err_s.mean() < 0.7 * err_n.mean()
    assert np.linalg.norm(s[:, 3:6] - noisy[:, 3:6], axis=1).max() < 0.1


def test_no_window_reaches_across_a_restart():
    q = np.zeros((20, 26))
    q[:, 2] = 400.0
    q[10:, 0] = 50.0  # the hand re-fitted 50 mm to the right at frame 10
    restarts = np.zeros(20, bool)
    restarts[10] = True
    s = smooth_poses(q, 2.0, restarts)
    np.testing.assert_allclose(s, q, atol=1e-9)
    blurred = smooth_poses(q, 2.0)
    assert 5.0 < blurred[9, 0] < 45.0  # without it the jump is smeared


def test_the_stream_gives_the_same_poses_a_few_frames_late():
    q = _trajectory(25) + np.random.default_rng(3).normal(0, 0.5, (25, 26)) * [1] * 26
    restarts = np.zeros(25, bool)
    restarts[[7, 8, 19]] = True  # short segments too
    offline = smooth_poses(q, 1.5, restarts)
    sm = LagSmoother(1.5)
    out, lags = [], []
    for i in range(25):
        ready = sm.push(i, q[i], bool(restarts[i]))
        lags += [i - j for j, _ in ready if not restarts[min(j + 1, 24)]]
        out += ready
    out += sm.flush()
    assert [j for j, _ in out] == list(range(25))
    np.testing.assert_allclose(np.array([qs for _, qs in out]), offline, atol=1e-12)
    assert max(lags) == window_radius(1.5) == 5


def test_the_stream_agrees_with_numpy_over_long_segments():
    """An independent reference for the translation and joints: ``numpy.pad``'s odd
    reflection and a convolution, segment by segment; 300 frames, so the stream drops
    its old frames many times over."""
    rng = np.random.default_rng(4)
    n, sigma = 300, 1.7
    q = np.cumsum(rng.normal(0, 1.0, (n, 26)), axis=0)
    q[:, 3:6] = 0.0
    restarts = np.zeros(n, bool)
    restarts[[90, 91, 200]] = True
    r = window_radius(sigma)
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    w /= w.sum()
    ref = np.empty_like(q)
    for a, b in ((0, 90), (90, 91), (91, 200), (200, n)):
        if b - a == 1:
            ref[a] = q[a]
            continue
        pad = np.pad(q[a:b], ((r, r), (0, 0)), mode="reflect", reflect_type="odd")
        ref[a:b] = np.stack([w @ pad[t:t + 2 * r + 1] for t in range(b - a)])
    got = smooth_poses(q, sigma, restarts)
    lin = np.r_[0:3, 6:26]
    np.testing.assert_allclose(got[:, lin], ref[:, lin], atol=1e-9)


def test_short_segments_keep_a_steady_motion_and_the_limits():
    for n in (2, 3, 5):
        q = np.zeros((n, 26))
        q[:, 0] = 10.0 * np.arange(n)
        q[:, 3:6] = Rotation.from_rotvec(np.outer(0.1 * np.arange(n), [0, 1, 0])).as_rotvec()
        for sigma in (1.0, 3.0):
            np.testing.assert_allclose(smooth_poses(q, sigma), q, atol=1e-9)
    limits = np.tile([-0.3, 1.2], (20, 1))
    q = np.zeros((3, 26))
    q[:, 6:] = [[-0.3], [1.2], [-0.3]]  # at the lower limit, the upper, the lower
    s = smooth_poses(q, 5.0, limits=limits)
    assert s[:, 6:].min() >= -0.3 and s[:, 6:].max() <= 1.2
    assert smooth_poses(q, 5.0)[:, 6:].min() < -0.3  # the reflections overshoot unclipped


def test_zero_is_off_and_negative_is_refused():
    q = _trajectory(10)
    np.testing.assert_array_equal(smooth_poses(q, 0.0), q)
    with pytest.raises(ValueError, match="sigma"):
        LagSmoother(-1.0)
