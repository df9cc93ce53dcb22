"""The conditions of a benchmark run: one thread, the machine, the code, memory.

Speed is measured on one core: :func:`single_thread` limits, for the duration of a
``with`` block, every thread pool the tracker can reach (OpenBLAS through NumPy/SciPy,
OpenCV) to one thread, and sets ``OMP_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS`` /
``MKL_NUM_THREADS`` for any library loaded meanwhile. NumPy's OpenBLAS is already
loaded by the time a sub-command runs (and reads its environment only when it loads), so
its thread count is set through its own ``*openblas_set_num_threads*`` entry point (what
threadpoolctl does).
"""

from __future__ import annotations

import ctypes
import os
import platform
import resource
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..threads import ONE_THREAD_ENV

__all__ = ["code_version", "machine_info", "rss_mb", "single_thread", "time_ms"]

#: What a running process can still limit through the environment (numba's pool, which
#: never starts, is left alone: see :func:`single_thread`).
_THREAD_VARS = tuple(v for v in ONE_THREAD_ENV if v != "NUMBA_NUM_THREADS")


def _loaded_libraries(word: str) -> list[str]:
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    libs = {ln.split()[-1] for ln in lines if word in ln and ".so" in ln}
    return sorted(libs)


def _openblas_threads() -> list[tuple[str, object, object]]:
    """``(library name, setter, getter)`` of every OpenBLAS loaded in this process."""
    found = []
    for path in _loaded_libraries("openblas"):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", ""):
                setter = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                getter = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                if setter is not None and getter is not None:
                    found.append((Path(path).name, setter, getter))
                    break
            else:
                continue
            break
    return found


@contextmanager
def single_thread() -> Iterator[dict]:
    """Limit the tracker's thread pools to one thread while the block runs.

    Every setting is put back on exit: OpenBLAS sums in a different order on another
    thread count, so a process that ran a benchmark would otherwise track (in the last
    digits, and on a chaotic clip in frames lost) unlike a fresh one.

    Yields
    ------
    dict
        ``{"env": {...}, "openblas": [library: threads before -> after], "opencv": n}``,
        recorded in the benchmark's JSON.

    numba is left alone: none of the tracker's kernels is parallel, so its thread pool
    never starts, and starting it (as ``numba.set_num_threads`` does) loads its TBB
    layer, which can hang the interpreter at exit.
    """
    import cv2

    env = {var: os.environ.get(var) for var in _THREAD_VARS}
    done: dict = {"env": {}}
    undo: list = []
    try:
        for var in _THREAD_VARS:
            os.environ[var] = "1"
            done["env"][var] = "1"
        blas = []
        for name, setter, getter in _openblas_threads():
            before = int(getter())
            setter(ctypes.c_int(1))
            undo.append(lambda setter=setter, before=before: setter(ctypes.c_int(before)))
            blas.append(f"{name}: {before} -> {int(getter())}")
        done["openblas"] = blas
        cv_before = cv2.getNumThreads()
        undo.append(lambda: cv2.setNumThreads(cv_before))
        cv2.setNumThreads(1)
        done["opencv"] = int(cv2.getNumThreads())
        yield done
    finally:
        for step in reversed(undo):
            step()
        for var, value in env.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def rss_mb() -> tuple[float, float]:
    """Current and peak resident memory of this process, MB.

    The current figure is read from ``/proc/self/statm`` (NaN where absent); the peak is
    ``getrusage``'s ``ru_maxrss``.
    """
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KB on Linux
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        current = pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        current = float("nan")
    return current, peak


def machine_info() -> dict:
    """The machine: CPU model, core count, RAM, OS, Python and library versions."""
    import cv2
    import numpy as np
    import scipy

    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    ram_gb = float("nan")
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                ram_gb = int(line.split()[1]) / 2**20
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "ram_gb": round(ram_gb, 1),
        "os": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "opencv": cv2.__version__,
    }


def code_version(where: str | Path | None = None) -> dict:
    """The git commit of the source tree and whether its tracked files differ from it."""
    from .. import __version__

    root = Path(where) if where is not None else Path(__file__).resolve().parents[3]
    info = {"handtrack": __version__, "commit": None, "modified": None}
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=10, check=True)
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=10, check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return info
    info["commit"] = commit.stdout.strip()
    info["modified"] = sorted(ln[3:] for ln in status.stdout.splitlines() if ln.strip())
    return info


def time_ms(fn, repeat: int, warmup: int = 3) -> tuple[float, float]:
    """Median and minimum wall time of ``fn()`` over ``repeat`` calls, ms (after a warm-up)."""
    import time

    import numpy as np

    for _ in range(warmup):
        fn()
    t = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        t[i] = time.perf_counter() - t0
    return 1e3 * float(np.median(t)), 1e3 * float(t.min())
