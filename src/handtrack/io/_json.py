"""Reading and writing any handtrack JSON file: the ``"format"`` tag, errors, layout.

Errors are :class:`~handtrack.errors.InputError` naming the file and the problem.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

from ..errors import InputError
from ._atomic import write_atomically

__all__ = ["format_tag", "load", "read_json", "write_json"]

_T = TypeVar("_T")


def format_tag(kind: str) -> str:
    """The ``"format"`` value of a file kind, e.g. ``"handtrack/camera/1"``."""
    return f"handtrack/{kind}/1"


def read_json(path: str | Path, kinds: str | tuple[str, ...]) -> dict:
    """Read a handtrack JSON file and check its ``"format"`` tag.

    Parameters
    ----------
    path : str or Path
    kinds : str or tuple of str
        Accepted kinds (``"camera"``, ``"init"``, ...). A file without a ``"format"``
        key is accepted; one with another kind or version is not.

    Returns
    -------
    data : dict
        The top-level object.
    """
    path = Path(path)
    kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
    if not path.exists():
        raise InputError(path, "no such file")
    if path.is_dir():
        raise InputError(path, "is a folder, expected a JSON file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, f"cannot read ({err.__class__.__name__})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(
            path, f"not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})"
        ) from None
    if not isinstance(data, dict):
        raise InputError(path, "expected a JSON object at the top level")
    tag = data.get("format")
    if tag is not None:
        wanted = [format_tag(k) for k in kinds]
        if tag not in wanted:
            raise InputError(path, f"format is {tag!r}, expected {' or '.join(map(repr, wanted))}")
    return data


def write_json(path: str | Path, data: dict) -> Path:
    """Write ``data`` as indented JSON, atomically (a temporary file, then a rename).

    Floats are written with ``repr`` precision, so reading gives back the same numbers.
    A value JSON cannot hold (nan) leaves an existing file as it was. A list may be given
    as an iterator (say, of a long run's frames), written an item at a time.
    """

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            # written a piece at a time: a long run's poses.json never stands whole in
            # memory (10,000 frames built as one string held about 200 MB at once)
            f.writelines(_pieces(data))
            f.write("\n")

    return write_atomically(path, write)


def load(path: str | Path, kinds: str | tuple[str, ...], from_dict: Callable[..., _T]) -> _T:
    """Read the file ``path`` of one of ``kinds`` and validate it with ``from_dict(data, path)``.

    The one body of every ``read_<kind>`` function.
    """
    return from_dict(read_json(path, kinds), path)


def _is_scalar(x) -> bool:
    return x is None or isinstance(x, (bool, int, float, str))


def _pieces(obj, level: int = 0) -> Iterator[str]:
    """The text of :func:`_dumps` in pieces.

    Objects and lists of objects (or an iterator, taken as a list) an item at a time,
    everything smaller whole.
    """
    pad, inner = " " * level, " " * (level + 1)
    if isinstance(obj, dict) and obj:
        yield "{\n"
        for n, (k, v) in enumerate(obj.items()):
            yield ",\n" + inner if n else inner
            yield f"{json.dumps(str(k))}: "
            yield from _pieces(v, level + 1)
        yield "\n" + pad + "}"
    elif isinstance(obj, Iterator) or (isinstance(obj, (list, tuple)) and _nested(obj)):
        items = iter(obj)
        first = next(items, _END)
        if first is _END:
            yield "[]"
            return
        yield "[\n" + inner
        yield from _pieces(first, level + 1)
        for x in items:
            yield ",\n" + inner
            yield from _pieces(x, level + 1)
        yield "\n" + pad + "]"
    else:
        yield _dumps(obj, level)


_END = object()


def _nested(obj) -> bool:
    """A list that :func:`_dumps` writes an item a line (not a vector or a small matrix)."""
    if not obj or all(_is_scalar(x) for x in obj):
        return False
    rows = all(isinstance(x, (list, tuple)) and all(map(_is_scalar, x)) for x in obj)
    return not (rows and len(obj) <= 3)


def _dumps(obj, level: int = 0) -> str:
    """JSON with objects indented and numeric vectors on one line (matrices: a row a line)."""
    pad, inner = " " * level, " " * (level + 1)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{inner}{json.dumps(str(k))}: {_dumps(v, level + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, (list, tuple)):
        if all(_is_scalar(x) for x in obj):
            return json.dumps(list(obj), allow_nan=False)
        rows = all(isinstance(x, (list, tuple)) and all(map(_is_scalar, x)) for x in obj)
        if rows and len(obj) <= 3:  # small matrices (K, R) on one line
            return "[" + ", ".join(json.dumps(list(x), allow_nan=False) for x in obj) + "]"
        return "[\n" + ",\n".join(inner + _dumps(x, level + 1) for x in obj) + "\n" + pad + "]"
    return json.dumps(obj, allow_nan=False)
