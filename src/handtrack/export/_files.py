"""What every exporter shares: the optional libraries and the atomic write."""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from pathlib import Path

from ..errors import InputError

#: The frame rate taken when neither the poses nor the caller give one, fps.
DEFAULT_FPS = 30.0
#: The extra that installs the exporters' libraries (pyproject.toml).
EXTRA = "pip install 'handtrack[export]'"


def require(module: str):
    """Import an optional library of the ``export`` extra, or say how to install it.

    Raises
    ------
    InputError
        ``module`` is not installed (one line: the command line's exit status 2).
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(module, f"is not installed: {EXTRA}") from None


def write_atomically(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    A failure leaves ``path`` as it was (an earlier file is replaced only by a complete
    new one) and no temporary file behind.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, path)
    except OSError as err:
        raise InputError(path, f"cannot write: {err.strerror or err}") from None
    finally:
        tmp.unlink(missing_ok=True)
    return path
