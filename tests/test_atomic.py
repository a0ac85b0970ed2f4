"""Atomic outputs: a write that fails is named by its target (not the temporary beside it),
leaves the target as it was and no temporary behind."""

from __future__ import annotations

import errno
import io
import sys

import pytest

from taichitrack import atomic
from taichitrack.errors import OutputError


def test_a_folder_that_cannot_be_written_is_named_by_the_target(tmp_path, monkeypatch):
    def refused(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / ".x.tmp"))

    monkeypatch.setattr(atomic.tempfile, "mkstemp", refused)
    monkeypatch.setattr(atomic.tempfile, "mkdtemp", refused)
    target = tmp_path / "out.csv"
    for make in (lambda: atomic.temp_beside(target), lambda: atomic.temp_beside(target,
                                                                              folder=True)):
        with pytest.raises(OutputError) as e:
            make()
        assert str(e.value) == f"{target}: cannot be written in {tmp_path} (Permission denied)"


def test_a_write_that_fails_is_named_by_the_target_and_keeps_it(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("an older export\n")
    with pytest.raises(OutputError) as e, atomic.atomic_text(target) as fh:
        fh.write("half")
        raise OSError(errno.ENOSPC, "No space left on device")
    assert str(e.value) == f"{target}: could not be written (No space left on device)"
    assert target.read_text() == "an older export\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_an_error_about_another_file_passes_unchanged(tmp_path):
    other = tmp_path / "input.h5"
    with pytest.raises(FileNotFoundError) as e, atomic.atomic_path(tmp_path / "out.csv"):
        open(other)
    assert e.value.filename == str(other)
    assert list(tmp_path.iterdir()) == []


def test_stdout_that_cannot_be_written_is_named(monkeypatch):
    class Full(io.StringIO):
        def flush(self):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sys, "stdout", Full())
    with pytest.raises(OutputError) as e, atomic.atomic_text("-") as fh:
        fh.write("a,b\n")
    assert str(e.value) == "stdout: could not be written (No space left on device)"
