"""The exceptions the command line turns into a one-line error and exit status 2."""

from __future__ import annotations

from pathlib import Path

__all__ = ["InputError", "OptionError", "OutputExists"]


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


class OptionError(InputError, ValueError):
    """An option's value out of range, or options that cannot go together.

    Parameters
    ----------
    option : str
        The keyword of :func:`handtrack.run.plan` (``"fov"``, ``"max_frames"``); the
        command line names its flag instead (``--fov``, ``--max-frames``).
    problem : str
    """

    def __init__(self, option: str, problem: str):
        self.option = option
        super().__init__(option, problem)


class OutputExists(InputError):
    """An output of an earlier run is in the way (``force`` overwrites it)."""

    def __init__(self, path: str | Path, problem: str = "exists"):
        super().__init__(path, problem)
