"""The atomic write (:mod:`handtrack.io._atomic`): the target is old or new, never half."""

import os

import pytest

from handtrack.errors import InputError
from handtrack.io._atomic import atomic_path, write_atomically


def _tree(folder):
    return {p.relative_to(folder).as_posix(): p.read_text() for p in folder.rglob("*")
            if p.is_file()}


def test_a_file_is_renamed_into_place_on_success(tmp_path):
    target = tmp_path / "poses.json"
    target.write_text("old")
    with atomic_path(target) as tmp:
        assert tmp == tmp_path / f".poses.json.tmp{os.getpid()}"
        tmp.write_text("new")
        assert target.read_text() == "old"  # untouched until the block ends
    assert target.read_text() == "new"
    assert os.listdir(tmp_path) == ["poses.json"]


def test_an_error_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "poses.json"
    target.write_text("old")
    with pytest.raises(ValueError, match="nan"), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise ValueError("nan")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["poses.json"]


def test_the_suffix_keeps_the_extension_a_writer_goes_by(tmp_path):
    out = atomic_path(tmp_path / "overlay.mp4", suffix=".mp4")
    assert out.tmp.name == f".overlay.tmp{os.getpid()}.mp4"
    out.tmp.write_bytes(b"video")
    assert out.commit() == tmp_path / "overlay.mp4"
    out.discard()  # nothing left to remove
    assert os.listdir(tmp_path) == ["overlay.mp4"]


def test_a_folder_replaces_the_old_folder_whole(tmp_path):
    target = tmp_path / "png"
    target.mkdir()
    (target / "000099.png").write_text("an earlier, longer run")
    with atomic_path(target) as tmp:
        tmp.mkdir()
        (tmp / "000000.png").write_text("new")
    assert _tree(target) == {"000000.png": "new"}
    assert os.listdir(tmp_path) == ["png"]


def test_a_merged_folder_keeps_the_entries_it_does_not_write(tmp_path):
    target = tmp_path / "seq"
    (target / "frames").mkdir(parents=True)
    (target / "frames" / "000009.png").write_text("old frame")
    (target / "camera.json").write_text("old camera")
    (target / "notes.txt").write_text("the user's")
    with atomic_path(target, merge=True) as tmp:
        (tmp / "frames").mkdir(parents=True)
        (tmp / "frames" / "000000.png").write_text("new frame")
        (tmp / "camera.json").write_text("new camera")
    assert _tree(target) == {"frames/000000.png": "new frame", "camera.json": "new camera",
                             "notes.txt": "the user's"}
    assert os.listdir(tmp_path) == ["seq"]


def test_a_merged_folder_that_is_missing_is_the_temporary_renamed(tmp_path):
    with atomic_path(tmp_path / "seq", merge=True) as tmp:
        (tmp / "frames").mkdir(parents=True)
    assert (tmp_path / "seq" / "frames").is_dir() and os.listdir(tmp_path) == ["seq"]


def test_a_failed_folder_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "seq", merge=True) as tmp:
        (tmp / "frames").mkdir(parents=True)
        raise RuntimeError
    assert os.listdir(tmp_path) == []


def test_write_atomically_names_the_file_it_cannot_write(tmp_path):
    (tmp_path / "a_file").write_text("")
    with pytest.raises(InputError, match="a_file/x.csv: cannot write"):
        write_atomically(tmp_path / "a_file" / "x.csv", lambda tmp: tmp.write_text("x"))
    path = write_atomically(tmp_path / "new" / "x.csv", lambda tmp: tmp.write_text("x"))
    assert path.read_text() == "x"
