"""Write a file or a folder under a temporary name beside it, then rename it into place.

A reader of the target never sees half of it: an error or an interrupt leaves the target
as it was (an earlier file is replaced only by a complete new one) and no temporary behind.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

from ..errors import InputError

__all__ = ["atomic_path", "write_atomically"]


class atomic_path:  # noqa: N801 - a context manager, named as contextlib's are
    """A temporary path beside ``path`` that becomes ``path`` on success.

    ``with atomic_path(path) as tmp:`` gives the temporary to write (a file, or a folder
    the body makes); leaving the block without an error renames it to ``path``, with an
    error removes it. A writer that spans several calls (a video written frame by frame)
    keeps the object and calls :meth:`commit` or :meth:`discard` itself.

    Parameters
    ----------
    path : str or Path
        The file or folder to write.
    suffix : str, optional
        The temporary's extension, for writers that choose the format by it (OpenCV's
        video writer): ``.{stem}.tmp{pid}{suffix}``; default ``.{name}.tmp{pid}``.
    merge : bool
        For a folder: move the temporary's entries into an existing ``path``, each
        replacing the entry of the same name, and keep ``path``'s other entries; default
        replace ``path`` whole.

    Example
    -------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     target = Path(folder) / "notes.txt"
    ...     with atomic_path(target) as tmp:
    ...         _ = tmp.write_text("complete")
    ...         print(tmp.name, target.exists())
    ...     print(target.read_text(), tmp.exists())
    .notes.txt.tmp... False
    complete False
    """

    def __init__(self, path: str | Path, *, suffix: str | None = None, merge: bool = False):
        self.path = Path(path)
        stem, ext = (self.path.name, "") if suffix is None else (self.path.stem, suffix)
        self.tmp = self.path.with_name(f".{stem}.tmp{os.getpid()}{ext}")
        self.merge = merge
        _remove(self.tmp)  # one an earlier process of the same id left

    def commit(self) -> Path:
        """Rename the temporary to ``path`` (a file is synced to disk first); return ``path``."""
        if not self.tmp.is_dir():
            with open(self.tmp, "rb") as f:
                os.fsync(f.fileno())  # on disk before the rename: a crash leaves old or new
            os.replace(self.tmp, self.path)
        elif self.merge and self.path.is_dir():
            for entry in sorted(self.tmp.iterdir()):
                _replace(entry, self.path / entry.name)
            self.tmp.rmdir()
        else:
            _replace(self.tmp, self.path)
        return self.path

    def discard(self) -> None:
        """Remove the temporary (nothing once it is committed)."""
        _remove(self.tmp)

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                self.commit()
        finally:
            self.discard()


def write_atomically(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    The parent folder is made if missing. A failure leaves ``path`` as it was and no
    temporary file behind; an ``OSError`` becomes an :class:`~handtrack.errors.InputError`
    naming ``path``.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            write(tmp)
    except OSError as err:
        raise InputError(path, f"cannot write: {err.strerror or err}") from None
    return path


def _replace(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst``; a folder ``dst`` is removed first."""
    if src.is_dir() and dst.is_dir() and not dst.is_symlink():
        shutil.rmtree(dst)
    os.replace(src, dst)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)
