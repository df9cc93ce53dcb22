"""The per-frame sinks' background thread (handtrack.sinks.ThreadedSink)."""

import threading

import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.model import HandModel
from handtrack.sinks import OverlaySink, ThreadedSink, threaded
from handtrack.tracking import FrameResult


class Recorder:
    """A sink that keeps what it is given, fails on request, and notes its thread."""

    reads = ("index", "q", "residual_px")

    def __init__(self, fail_at=None, fail_close=False):
        self.fail_at, self.fail_close = fail_at, fail_close
        self.written, self.threads = [], set()
        self.closed = None

    def write(self, image, result):
        self.threads.add(threading.current_thread().name)
        if result.index == self.fail_at:
            raise ValueError(f"cannot write frame {result.index}")
        self.written.append((image, result))

    def close(self, ok):
        self.threads.add(threading.current_thread().name)
        self.closed = ok
        if self.fail_close:
            raise OSError("disk full")


def frames(n):
    """``n`` (image, FrameResult) pairs, each image filled with its index."""
    rng = np.random.default_rng(0)
    return [(np.full((4, 6, 3), k, np.uint8),
             FrameResult(k, rng.normal(size=26), np.zeros((21, 3)), np.zeros((21, 2)),
                         np.ones((16, 3)), residual_px={"edges": float(k)}))
            for k in range(n)]


def test_frames_are_written_in_order_as_copies_in_the_thread():
    inner = Recorder()
    sink = ThreadedSink(inner, queue_size=2, name="test-sink")
    given = frames(12)
    q0 = [r.q.copy() for _, r in given]
    for image, r in given:
        sink.write(image, r)
        image[:] = 255  # the caller reuses its buffers: the sink keeps what it was given
        r.q[:] = 0.0
        r.residual_px["edges"] = -1.0
    sink.close(ok=True)
    assert [r.index for _, r in inner.written] == list(range(12))
    for k, (image, r) in enumerate(inner.written):
        assert (image == k).all()
        np.testing.assert_array_equal(r.q, q0[k])
        assert r.residual_px == {"edges": float(k)}
        assert not hasattr(r, "joints3d")  # only the fields the sink reads are handed over
    assert inner.closed is True
    assert inner.threads == {"test-sink"}  # write and close ran off the calling thread
    assert sink.frames == 12 and sink.busy_ms > 0


def test_an_error_in_the_thread_is_raised_at_a_later_write():
    """With a queue of one, the third write after the failing frame sees the error."""
    inner = Recorder(fail_at=2)
    sink = ThreadedSink(inner, queue_size=1)
    with pytest.raises(ValueError, match="cannot write frame 2"):
        for image, r in frames(6):  # frames 3.. are drained unwritten: no write blocks
            sink.write(image, r)
    sink.close(ok=False)  # what a run does on an error: no second raise
    assert [r.index for _, r in inner.written] == [0, 1]
    assert inner.closed is False


def test_an_error_in_the_thread_is_raised_at_close_and_the_sink_dropped():
    inner = Recorder(fail_at=4)
    sink = ThreadedSink(inner)
    for image, r in frames(5):  # the last frame fails: no later write to raise it
        sink.write(image, r)
    with pytest.raises(ValueError, match="cannot write frame 4"):
        sink.close(ok=True)
    assert inner.closed is False  # closed with ok=False all the same
    assert len(inner.written) == 4


def test_an_error_closing_the_sink_is_raised_at_close():
    inner = Recorder(fail_close=True)
    sink = ThreadedSink(inner)
    for image, r in frames(2):
        sink.write(image, r)
    with pytest.raises(OSError, match="disk full"):
        sink.close(ok=True)


def test_close_not_ok_writes_what_is_queued_then_drops():
    inner = Recorder()
    sink = ThreadedSink(inner, queue_size=8)
    for image, r in frames(5):
        sink.write(image, r)
    sink.close(ok=False)
    assert [r.index for _, r in inner.written] == list(range(5))
    assert inner.closed is False
    sink.close(ok=False)  # a second close does nothing
    with pytest.raises(RuntimeError, match="closed"):
        sink.write(*frames(1)[0])


def test_a_sink_must_name_what_it_reads():
    class Reads:
        def write(self, image, result): ...
        def close(self, ok): ...
    with pytest.raises(AttributeError, match="reads"):
        ThreadedSink(Reads())
    with pytest.raises(ValueError, match="queue_size"):
        ThreadedSink(Recorder(), queue_size=0)


def test_threaded_makes_the_sink_on_the_calling_thread_and_wraps_it():
    made = {}

    def factory(model, camera, *, fps):
        made.update(model=model, camera=camera, fps=fps, thread=threading.current_thread())
        return Recorder()

    sink = threaded(factory, name="test-wrapped")("model", "camera", fps=25.0)
    assert isinstance(sink, ThreadedSink) and isinstance(sink.sink, Recorder)
    assert made == {"model": "model", "camera": "camera", "fps": 25.0,
                    "thread": threading.current_thread()}
    sink.write(*frames(1)[0])
    sink.close(ok=True)
    assert sink.sink.threads == {"test-wrapped"}


@pytest.mark.parametrize("ok", [True, False])
def test_the_overlay_is_a_threaded_sink_renamed_only_when_ok(tmp_path, ok):
    model = HandModel.default("right")
    cam = Camera(64, 48, np.array([[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]]))
    sink = OverlaySink(tmp_path / "o.mp4", model, cam, fps=10.0)
    q = model.rest_pose(translation=(0, 0, 400))
    for k in range(3):
        sink.write(np.zeros((48, 64, 3), np.uint8),
                   FrameResult(k, q, np.zeros((21, 3)), np.zeros((21, 2)), np.ones((16, 3))))
    sink.close(ok=ok)
    assert isinstance(sink, ThreadedSink) and sink.frames == 3
    assert [p.name for p in tmp_path.iterdir()] == (["o.mp4"] if ok else [])
