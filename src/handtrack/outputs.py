"""What a run writes, and where: checked before any frame is read."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .errors import InputError, OptionError, OutputExists

__all__ = ["EXPORTS", "Outputs"]

#: The export formats and the file each writes beside ``poses.json``.
EXPORTS = {"bvh": ".bvh", "csv": ".csv", "json": ".table.json"}


@dataclass(frozen=True)
class Outputs:
    """What a run writes, and where.

    Attributes
    ----------
    folder : Path or None
        ``poses.json`` and the rest go here; None: nothing is written (the poses are
        returned).
    overlay : bool
        ``overlay.mp4``, the wireframe over the video, drawn in its own thread.
    png : bool
        Also the overlay's frames as PNGs in ``overlay/``.
    export : tuple of str
        Formats of :data:`EXPORTS` written beside ``poses.json``.
    rerun : Path or None
        A rerun recording (the ``rerun`` extra).
    jsonl : bool
        One JSON line a frame on stdout.
    force : bool
        Overwrite the outputs of an earlier run.
    """

    folder: Path | None = None
    overlay: bool = True
    png: bool = False
    export: tuple = ()
    rerun: Path | None = None
    jsonl: bool = False
    force: bool = False

    @property
    def files(self) -> tuple[str, ...]:
        """The names written into ``folder``, ``poses.json`` first."""
        if self.folder is None:
            return ()
        exports = tuple(f"poses{EXPORTS[f]}" for f in self.export)
        return ("poses.json", "run.json") + exports + \
            (("overlay.mp4",) if self.overlay else ()) + \
            (("overlay",) if self.png and self.overlay else ())

    def check(self, inputs: Path | None = None) -> None:
        """Refuse what cannot be written, before any frame is read.

        Parameters
        ----------
        inputs : Path, optional
            The folder of input images, which must not hold the outputs.

        Raises
        ------
        OptionError, InputError, OutputExists
        """
        bad = [f for f in self.export if f not in EXPORTS]
        if bad:
            raise OptionError("export", f"{','.join(bad)}: give formats of {','.join(EXPORTS)}")
        if self.png and not self.overlay:
            raise OptionError("png", "writes the overlay's frames; it needs the overlay")
        if self.rerun is not None:
            from .viz.rerun import require_rerun

            try:
                require_rerun(None)
            except InputError as err:
                raise OptionError("rerun", err.problem) from None
            if Path(self.rerun).exists() and not self.force:
                raise OutputExists(self.rerun)
        if self.folder is not None:
            self._check_folder(Path(self.folder), inputs)

    def _check_folder(self, out: Path, inputs: Path | None) -> None:
        if out.exists() and not out.is_dir():
            raise InputError(out, "exists and is not a folder")
        if inputs is not None and inputs.is_dir():
            inside = inputs.resolve()
            if out.resolve() == inside or inside in out.resolve().parents:
                raise OptionError("out", f"{out} is inside the input folder {inputs}; "
                                  "give a folder outside it")
        for name in self.files:
            target = out / name
            if target.exists() and not self.force:
                raise OutputExists(target)
            if name != "overlay" and target.is_dir():
                raise InputError(target, "is a folder, not a file to overwrite")
