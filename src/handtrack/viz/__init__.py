"""Views of a track beyond the overlay video: :mod:`handtrack.viz.rerun`, a rerun recording.

Importing this package does not import rerun-sdk (the ``rerun`` extra); making a
recorder does.
"""

from .rerun import RerunRecorder, record_track

__all__ = ["RerunRecorder", "record_track"]
