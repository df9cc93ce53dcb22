"""Optional numba: its ``njit`` when installed, else a stand-in that leaves functions as Python.

The compiled kernels (:mod:`handtrack.dynamics._kernels`, :mod:`handtrack.render._kernels`)
are written as plain Python loops that numba can compile; each module decides what to
do without numba from :data:`HAVE_NUMBA`.
"""

from __future__ import annotations

__all__ = ["HAVE_NUMBA", "njit"]

try:
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    HAVE_NUMBA = False

    def njit(*args, **kwargs):
        """Stand-in for :func:`numba.njit`: return the function unchanged."""
        if args and callable(args[0]):
            return args[0]
        return lambda f: f
