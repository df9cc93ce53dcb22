"""What every exporter shares: the optional libraries and the default frame rate."""

from __future__ import annotations

import importlib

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
