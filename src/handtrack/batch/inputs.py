"""The inputs of a batch: videos, folders of frames, globs and list files, each with a name.

An input item is expanded here, once, in the order given:

* a text file (``.txt`` or ``.list``): one input a line, relative to the file's folder,
  ``#`` starting a comment; a line may itself be a glob (list files do not nest);
* a glob (``*``, ``?``, ``[``) that names no file as written: its matches, sorted;
* a sequence folder (no images in it, a ``frames/`` folder of images inside, as
  ``handtrack synth`` writes): that ``frames/``, the name the folder's;
* anything else: a video file or a folder of images, taken as it is (a missing or
  unreadable one fails in its own task, and the others go on).

Each input is tracked with the files found beside it (:data:`SIDECARS`,
:func:`sidecars`), and written to ``DIR/<name>/`` (:func:`unique_names`).
"""

from __future__ import annotations

import glob
import hashlib
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError
from ..io import IMAGE_SUFFIXES

__all__ = ["LIST_SUFFIXES", "SIDECARS", "BatchInput", "expand_inputs", "file_digest",
           "sidecars", "unique_names"]

#: Suffixes of a file that lists inputs, one a line.
LIST_SUFFIXES = (".txt", ".list")
#: The per-input files a batch takes from beside each input, by ``handtrack track``
#: option: ``VIDEO.<kind>.json`` beside a video (``clip.mp4`` -> ``clip.init.json``),
#: and for a folder of frames ``<kind>.json`` inside it or, in a sequence folder, beside
#: ``frames/``.
SIDECARS = ("init", "camera", "keypoints")

_GLOB = re.compile(r"[*?\[]")


@dataclass(frozen=True)
class BatchInput:
    """One input of a batch.

    Attributes
    ----------
    name : str
        The output folder's name, ``DIR/<name>/``, unique within the batch.
    path : Path
        The video file or the folder of frames, as given (absolute).
    files : dict
        ``{"init": Path, "camera": Path, "keypoints": Path}``: the sidecars found, each
        given to ``handtrack track`` as its option of that name.
    base : str
        The name before disambiguation (the video's stem, the folder's name).
    """

    name: str
    path: Path
    files: dict = field(default_factory=dict)
    base: str = ""


def _has_images(folder: Path) -> bool:
    return any(p.suffix.lower() in IMAGE_SUFFIXES and p.is_file() for p in folder.iterdir())


def sidecars(path: Path, *, home: Path | None = None) -> dict:
    """The per-input files beside a video or a folder of frames (:data:`SIDECARS`).

    Parameters
    ----------
    path : Path
        The video or the folder of frames.
    home : Path, optional
        The sequence folder that holds ``path`` as its ``frames/``: its ``<kind>.json``
        are looked for too (``handtrack synth``'s layout).

    Returns
    -------
    dict
        ``kind -> Path`` of those that exist; ``VIDEO.<kind>.json`` comes first, then
        ``<kind>.json`` in the folder, then in ``home``.
    """
    found = {}
    for kind in SIDECARS:
        places = [path.with_name(f"{path.stem if path.is_file() else path.name}.{kind}.json")]
        if path.is_dir():
            places.append(path / f"{kind}.json")
        if home is not None:
            places.append(home / f"{kind}.json")
        for place in places:
            if place.is_file():
                found[kind] = place
                break
    return found


def _list_file(path: Path) -> list[str]:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        problem = f"cannot read the list of inputs ({err.__class__.__name__})"
        raise InputError(path, problem) from None
    out = []
    for line in lines:
        line = line.split("#", 1)[0].strip()
        if line:
            out.append(line if Path(line).is_absolute() else str(path.parent / line))
    return out


def _expand_one(item: str, *, in_list: bool) -> list[str]:
    """An input item as paths: a glob's matches, a list file's lines, or itself."""
    path = Path(item)
    if path.is_file() and path.suffix.lower() in LIST_SUFFIXES:
        if in_list:
            raise InputError(path, "a list of inputs cannot list another list")
        return [p for line in _list_file(path) for p in _expand_one(line, in_list=True)]
    if not path.exists() and _GLOB.search(item):
        matches = sorted(glob.glob(item))
        if not matches:
            raise InputError(item, "no file or folder matches this pattern")
        return matches
    return [item]


def _sanitise(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "input"


def unique_names(paths: list[Path], bases: list[str]) -> list[str]:
    """Output folder names, one a path: the base, or with its parent folders where bases clash.

    Inputs of one base name take their parent folders' names in front, one at a time, until
    they differ (``rotation/1.mp4``, ``scale/1.mp4`` -> ``rotation_1``, ``scale_1``); what
    still clashes gets ``_2``, ``_3``, ... in the order given. The result depends only on
    the paths and their order.
    """
    names = [_sanitise(b) for b in bases]
    for depth in range(1, 64):
        groups: dict[str, list[int]] = {}
        for i, n in enumerate(names):
            groups.setdefault(n.lower(), []).append(i)
        clash = [ix for ix in groups.values() if len(ix) > 1]
        if not clash:
            return names
        for ix in clash:
            for i in ix:
                parents = paths[i].parent.parts[-depth:] if depth <= len(paths[i].parts) else ()
                names[i] = _sanitise("_".join([*parents, bases[i]]))
        if all(depth >= len(paths[i].parent.parts) for ix in clash for i in ix):
            break
    seen: dict[str, int] = {}
    out = []
    for n in names:
        k = seen[n.lower()] = seen.get(n.lower(), 0) + 1
        out.append(n if k == 1 else f"{n}_{k}")
    return out


def expand_inputs(items: list[str]) -> list[BatchInput]:
    """The batch's inputs from the command line's items, in order, each path once.

    A path given twice (``a/../a/x.mp4`` and ``a/x.mp4`` alike) is one input; a symbolic
    link is an input of its own, named after the link.

    Raises
    ------
    InputError
        A list file that cannot be read or lists a list; a glob that matches nothing.
    """
    paths: list[Path] = []
    homes: list[Path | None] = []
    bases: list[str] = []
    seen = set()
    for item in items:
        for p in _expand_one(str(item), in_list=False):
            path = Path(os.path.abspath(p))  # symlinks kept: a link is an input of its own
            home = None
            if path.is_dir() and (path / "frames").is_dir() and not _has_images(path):
                home, path = path, path / "frames"
            key = str(path)
            if key in seen:
                continue
            seen.add(key)
            paths.append(path)
            homes.append(home)
            bases.append(home.name if home is not None
                         else (path.stem if path.suffix and not path.is_dir() else path.name))
    where = [h if h is not None else p for p, h in zip(paths, homes, strict=True)]
    names = unique_names(where, bases)
    return [BatchInput(n, p, sidecars(p, home=h), b)
            for n, p, h, b in zip(names, paths, homes, bases, strict=True)]


def file_digest(path: Path) -> str:
    """SHA-256 of a (small) file's bytes, hex; for the options hash of a sidecar."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
