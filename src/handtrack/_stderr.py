"""Silencing the C-level stderr of libraries that log there (FFmpeg, LiteRT)."""

from __future__ import annotations

import contextlib
import os
import sys

__all__ = ["quiet_stderr"]


@contextlib.contextmanager
def quiet_stderr():
    """Point file descriptor 2 at ``os.devnull`` for the duration.

    C libraries write to the process's stderr directly, past Python's ``sys.stderr``
    (flushed first, restored after): our own errors say what went wrong.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
