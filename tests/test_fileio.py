"""Atomic writes: the old file or the complete new one, never a partial file or a stray temp file."""

import pytest

import companion.fileio as fileio


def test_writes_and_replaces(tmp_path):
    f = tmp_path / "sub" / "a.txt"
    fileio.atomic_write_text(f, "one\n")
    fileio.atomic_write_text(f, "two\n")
    assert f.read_text() == "two\n"
    assert [p.name for p in f.parent.iterdir()] == ["a.txt"]


@pytest.mark.parametrize("where", ["write", "replace"])
def test_failure_leaves_old_file_and_no_temp(tmp_path, monkeypatch, where):
    f = tmp_path / "a.txt"
    f.write_text("old\n")

    def boom(*a, **k):
        raise OSError("disk full")

    if where == "replace":
        monkeypatch.setattr(fileio.os, "replace", boom)
    else:
        monkeypatch.setattr(fileio.os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        fileio.atomic_write_text(f, "new\n")
    assert f.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]
