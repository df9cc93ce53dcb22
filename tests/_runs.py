"""The tests' way into a run: the library's one path, :func:`plan` then :func:`execute`."""

from handtrack.pipeline import execute
from handtrack.run import plan


def track_frames(frames, camera, init, config=None, *, sinks=(), progress=None, **options):
    """Plan and execute a run of ``frames`` from ``init`` (:func:`handtrack.run.plan`'s options)."""
    return execute(plan(frames, camera, init=init, config=config, **options), sinks=sinks,
                   progress=progress)
