"""The conditions of a benchmark run: one thread, the machine, the code, memory.

Speed is measured on one core: :func:`single_thread` limits every thread pool the
tracker can reach (OpenBLAS through NumPy/SciPy, OpenCV, numba) to one thread, and sets
``OMP_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS`` / ``MKL_NUM_THREADS`` for any library
loaded later. NumPy's OpenBLAS is already loaded by the time a sub-command runs (and reads
its environment only when it loads), so its thread count is set through its own
``*openblas_set_num_threads*`` entry point (what threadpoolctl does).
"""

from __future__ import annotations

import ctypes
import os
import platform
import resource
import subprocess
import sys
from pathlib import Path

__all__ = ["code_version", "machine_info", "rss_mb", "single_thread"]

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def _loaded_libraries(word: str) -> list[str]:
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    libs = {ln.split()[-1] for ln in lines if word in ln and ".so" in ln}
    return sorted(libs)


def single_thread() -> dict:
    """Limit the tracker's thread pools to one thread; return what was done.

    Returns
    -------
    dict
        ``{"env": {...}, "openblas": [library: threads before -> after], "opencv": n,
        "numba": n}``, recorded in the benchmark's JSON.
    """
    done: dict = {"env": {}}
    for var in _THREAD_VARS:
        os.environ[var] = "1"
        done["env"][var] = "1"
    blas = []
    for path in _loaded_libraries("openblas"):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", ""):
                setter = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                getter = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                if setter is None or getter is None:
                    continue
                before = int(getter())
                setter(ctypes.c_int(1))
                blas.append(f"{Path(path).name}: {before} -> {int(getter())}")
                break
            else:
                continue
            break
    done["openblas"] = blas
    import cv2

    cv2.setNumThreads(1)
    done["opencv"] = int(cv2.getNumThreads())
    try:
        import numba

        numba.set_num_threads(1)
        done["numba"] = int(numba.get_num_threads())
    except (ImportError, ValueError):  # pragma: no cover - numba is a dependency
        done["numba"] = None
    return done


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
                                capture_output=True, text=True, timeout=10, check=True)  # fmt: skip
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=10, check=True,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return info
    info["commit"] = commit.stdout.strip()
    info["modified"] = sorted(ln[3:] for ln in status.stdout.splitlines() if ln.strip())
    return info
