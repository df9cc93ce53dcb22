"""Checks of the values read from a handtrack file, shared by the readers.

Each returns the checked value or raises :class:`~handtrack.errors.InputError` naming
``source`` (the file) and the problem, so a bad file gives one line on stderr, never a
``KeyError`` or a NumPy error.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

__all__ = ["array", "frame_list", "handedness", "increasing", "integer", "require"]


def require(data: dict, key: str, source) -> object:
    """``data[key]``, or an error naming the missing key."""
    if key not in data:
        raise InputError(source, f"missing {key!r}")
    return data[key]


def array(value, shape: tuple, name: str, source, what: str | None = None) -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (``None`` in shape: any length).

    ``what`` describes the expected value in the error (default ``"N x 3"``-style).
    """
    what = what or " x ".join("N" if s is None else str(s) for s in shape)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(source, f"{name} must be {what} numbers") from None
    ok = arr.ndim == len(shape) and all(
        s is None or a == s for a, s in zip(arr.shape, shape, strict=True)
    )
    if not ok:
        got = "x".join(map(str, arr.shape)) if arr.ndim else "a scalar"
        if arr.ndim >= 1 and shape[0] is not None and arr.shape[0] != shape[0]:
            got = f"{arr.shape[0]} entries"
        raise InputError(source, f"{name} must be {what}, got {got}")
    if not np.all(np.isfinite(arr)):
        raise InputError(source, f"{name} has non-finite values")
    return arr


def integer(value, name: str, source, minimum: int | None = None) -> int:
    """``value`` as an int: a JSON number equal to an integer (not a bool), >= ``minimum``."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or abs(value) > 2**53
        or value != int(value)
    ):
        raise InputError(source, f"{name} must be an integer, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise InputError(source, f"{name} must be >= {minimum}, got {value}")
    return value


def handedness(value, source) -> str:
    """``value`` if it is ``"right"`` or ``"left"``."""
    if value not in ("right", "left"):
        raise InputError(source, f"handedness must be 'right' or 'left', got {value!r}")
    return value


def frame_list(data: dict, source) -> list:
    """The ``"frames"`` entry of a per-frame file: a non-empty list."""
    frames = require(data, "frames", source)
    if not isinstance(frames, list) or not frames:
        raise InputError(source, "frames must be a non-empty list")
    return frames


def increasing(index: list[int], source) -> np.ndarray:
    """Frame indices, shape (F,), int, checked strictly increasing."""
    index = np.asarray(index, int)
    if np.any(np.diff(index) <= 0):
        raise InputError(source, "frame indices must be strictly increasing")
    return index
