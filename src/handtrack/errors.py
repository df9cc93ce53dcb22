"""The one exception type the command line turns into a one-line error and exit status 2."""

from __future__ import annotations

from pathlib import Path

__all__ = ["InputError"]


class InputError(Exception):
    """Bad input from the user: a missing or malformed file, a bad option value.

    Parameters
    ----------
    source : str or Path or None
        The file (or option) at fault; it starts the message.
    problem : str
        What is wrong, in a few words.
    """

    def __init__(self, source: str | Path | None, problem: str):
        self.source = None if source is None else str(source)
        self.problem = problem
        super().__init__(problem if source is None else f"{source}: {problem}")
