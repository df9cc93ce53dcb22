"""Optional numba: its ``njit`` when installed, else a stand-in that leaves functions as Python.

The compiled kernels (:mod:`handtrack.dynamics._kernels`, :mod:`handtrack.render._kernels`,
:mod:`handtrack._fk_kernel`) are written as plain Python loops that numba can compile;
each module decides what to do without numba from :data:`HAVE_NUMBA`.

They are compiled with ``cache=True``: once per machine, into numba's cache (beside the
source, else the user's cache directory, or ``$NUMBA_CACHE_DIR``); later processes load
them from it. Where numba can write none of these (a read-only install and a read-only
home), :func:`njit` compiles them without a cache, in every process, and says so once.
"""

from __future__ import annotations

import logging

__all__ = ["HAVE_NUMBA", "njit"]

log = logging.getLogger("handtrack")

try:
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    HAVE_NUMBA = False

_said_uncached = False


def _uncached(err: RuntimeError) -> None:
    """Say once that the kernels compile in every process, and what to do about it."""
    global _said_uncached
    if not _said_uncached:
        _said_uncached = True
        log.warning("numba cannot cache the compiled kernels (%s): they compile in every "
                    "run, several seconds; set NUMBA_CACHE_DIR to a writable directory", err)


def njit(*args, **kwargs):
    """:func:`numba.njit`, with ``cache=True`` cached where numba can write, else not.

    Without numba, a stand-in that returns the function unchanged.
    """
    if args and callable(args[0]):
        return njit(**kwargs)(args[0])
    if not HAVE_NUMBA:  # pragma: no cover - exercised only where numba is missing
        return lambda f: f
    if not kwargs.get("cache"):
        return numba.njit(*args, **kwargs)

    def decorate(func):
        try:
            return numba.njit(*args, **kwargs)(func)
        except RuntimeError as err:  # numba's "cannot cache function ...: no locator"
            if "cannot cache" not in str(err):
                raise
            _uncached(err)
            return numba.njit(*args, **{**kwargs, "cache": False})(func)

    return decorate
