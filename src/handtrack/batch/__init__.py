"""Many videos: ``handtrack batch``, one task a video, on Dask or in this process.

* :mod:`~handtrack.batch.inputs`: videos, folders of frames, globs and list files as
  named inputs, with the files beside each (``VIDEO.init.json``, ...).
* :mod:`~handtrack.batch.task`: one video, ``handtrack track``'s ``run(args)`` into a
  partial folder swapped in whole after its completion marker.
* :mod:`~handtrack.batch.engine`: Dask distributed's ``LocalCluster`` or an existing
  cluster (the ``cluster`` extra), else this process, one input after another.
* :mod:`~handtrack.batch.index`: ``DIR/index.csv`` and ``DIR/index.json``.
* :mod:`~handtrack.batch.run`: the whole batch, resumable.

``docs/batch.md`` describes the command and why it runs on Dask.
"""

from .engine import default_workers, have_dask, run_tasks
from .index import COLUMNS, write_index
from .inputs import SIDECARS, BatchInput, expand_inputs
from .run import BatchSummary, options_hash, run_batch
from .task import MARKER, PARTIAL, VideoResult, VideoTask, read_marker, run_video

__all__ = [
    "COLUMNS",
    "MARKER",
    "PARTIAL",
    "SIDECARS",
    "BatchInput",
    "BatchSummary",
    "VideoResult",
    "VideoTask",
    "default_workers",
    "expand_inputs",
    "have_dask",
    "options_hash",
    "read_marker",
    "run_batch",
    "run_tasks",
    "run_video",
    "write_index",
]
