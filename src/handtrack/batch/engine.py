"""Where the tasks run: Dask distributed (``handtrack[cluster]``), or this process in turn.

One task a video (:func:`~handtrack.batch.task.run_video`), submitted to a Dask
``Client``: of a ``LocalCluster`` of ``workers`` processes with one thread each, or of an
existing cluster at ``address`` (``tcp://scheduler:8786``). Dask does the scheduling and
the fault handling: a worker process that dies is restarted by its nanny, and the task
it ran is run again on a live worker (up to ``retries`` deaths, then ``KilledWorker``);
a task that raises is resubmitted ``retries`` times. Without Dask the tasks run one
after another in this process. docs/batch.md says why Dask and not Ray.
"""

from __future__ import annotations

import logging
import os
import uuid
from collections.abc import Callable, Sequence

from ..errors import OptionError
from ..threads import ONE_THREAD_ENV
from .task import VideoResult, VideoTask, _now, run_video

__all__ = ["THREAD_ENV", "default_workers", "have_dask", "run_tasks"]

#: The environment of a local worker, set before it starts (Dask's
#: ``distributed.nanny.pre-spawn-environ``). Dask's own default there also sets
#: ``MALLOC_TRIM_THRESHOLD_=65536``, which turns off glibc's adaptive mmap threshold and
#: costs every video CPU time (docs/batch.md), so it is left out.
THREAD_ENV = ONE_THREAD_ENV


def have_dask() -> bool:
    """Whether Dask distributed (the ``cluster`` extra) can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def default_workers() -> int:
    """The usable cores of this machine."""
    if hasattr(os, "sched_getaffinity"):
        return max(len(os.sched_getaffinity(0)), 1)
    return max(os.cpu_count() or 1, 1)


def _failed(task: VideoTask, err: BaseException) -> VideoResult:
    """The row of a task the engine gave up on (its exception, in one line)."""
    text = str(err).strip().splitlines()
    reason = f"{type(err).__name__}: {text[0]}" if text else type(err).__name__
    return VideoResult(task.name, task.input, "failed", reason=reason, finished=_now())


def _in_process(tasks: Sequence[VideoTask], on_result: Callable[[VideoResult], None]) -> None:
    for task in tasks:
        try:
            result = run_video(task)
        except Exception as err:  # a bug or an OS error: recorded, and the others go on
            result = _failed(task, err)
        on_result(result)


def _dask(tasks: Sequence[VideoTask], on_result: Callable[[VideoResult], None], *,
          workers: int, address: str | None, retries: int) -> None:
    import dask
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    with dask.config.set({"distributed.scheduler.allowed-failures": retries,
                          "distributed.nanny.pre-spawn-environ": THREAD_ENV}):
        if address is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   # a free port: Dask's 8787 may be another cluster's
                                   dashboard_address=":0", silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            try:
                client = Client(address)
            except (OSError, ValueError, TypeError) as err:
                text = str(err).strip().splitlines()
                problem = text[0] if text else type(err).__name__
                raise OptionError("cluster", f"no Dask scheduler reached at {address}: "
                                  f"{problem}") from None
    try:
        run = uuid.uuid4().hex[:8]
        futures = {client.submit(run_video, t, key=f"handtrack-{t.name}-{run}", pure=False,
                                 retries=retries): t for t in tasks}
        for future in as_completed(futures):
            task = futures.pop(future)
            try:
                result = future.result()
            except Exception as err:  # KilledWorker, or the task's own error after retries
                result = _failed(task, err)
            future.release()
            on_result(result)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_tasks(tasks: Sequence[VideoTask], on_result: Callable[[VideoResult], None], *,
              workers: int, address: str | None = None, retries: int = 2) -> str:
    """Run every task, calling ``on_result`` in this process as each one ends.

    Parameters
    ----------
    tasks : sequence of VideoTask
    on_result : callable
        ``on_result(VideoResult)``, in the order the tasks end.
    workers : int
        Local worker processes; 0 runs the tasks one after another in this process.
    address : str, optional
        An existing Dask scheduler's address (``workers`` is then the cluster's affair).
    retries : int
        How often a task is run again after its worker died or it raised.

    Returns
    -------
    str
        The engine, as the index records it.

    Raises
    ------
    InputError
        No scheduler answers at ``address``.
    """
    if workers == 0 and address is None:
        _in_process(tasks, on_result)
        return "in this process, one input after another"
    workers = min(workers, len(tasks))  # no idle worker started for a short batch
    _dask(tasks, on_result, workers=workers, address=address, retries=retries)
    where = f"Dask cluster at {address}" if address else f"Dask LocalCluster, {workers} workers"
    return f"{where}, 1 thread each, retries {retries}"
