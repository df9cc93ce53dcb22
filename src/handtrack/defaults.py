"""A run's defaults, which the command line's parser shows.

A module of their own, so that the parser imports nothing else; :mod:`handtrack.run`
checks the values.
"""

__all__ = ["DEFAULT_FOV", "DEFAULT_SMOOTH", "DETECTORS", "MAX_SMOOTH"]

#: The horizontal field of view taken without a camera, degrees (a phone's or a webcam's).
DEFAULT_FOV = 60.0
#: Standard deviation of the temporal smoothing window, frames (:mod:`handtrack.smoothing`);
#: a live stream is not smoothed (no lag).
DEFAULT_SMOOTH = 1.0
#: The largest smoothing taken, frames.
MAX_SMOOTH = 10.0
#: The built-in detector's networks: MediaPipe Hands' ``model_complexity`` 1 and 0.
DETECTORS = ("full", "lite")
