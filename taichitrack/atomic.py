"""Atomic output files: write to a temporary sibling, then rename over the target."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path

from .errors import OutputError


@contextlib.contextmanager
def atomic_path(target, overwrite: bool = True):
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    On any exception the temporary file is removed and ``target`` is left untouched.
    With ``overwrite=False`` an existing ``target`` raises :class:`OutputError`.
    """
    target = Path(target)
    if not overwrite and target.exists():
        raise OutputError(target, "already exists; refusing to overwrite it")
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(target, f"folder {folder} does not exist")
    tmp = str(temp_beside(target))
    try:
        yield Path(tmp)
        if not overwrite and target.exists():
            raise OutputError(target, "appeared while writing; refusing to overwrite it")
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs follow the umask
        os.replace(tmp, target)
    except OSError as exc:
        if exc.filename not in (None, tmp):
            raise  # about another file
        # the temporary's write, or its rename (a full disk, a folder made read-only):
        # named by the target, which is left as it was
        raise OutputError(target, f"could not be written ({exc.strerror or exc})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def temp_beside(target, suffix: str = ".tmp", folder: bool = False) -> Path:
    """A new, empty temporary file (a folder with ``folder``) beside ``target``, hidden,
    named after it; OutputError naming ``target`` when its folder cannot be written to."""
    target = Path(target)
    where = target.parent if str(target.parent) else Path(".")
    prefix = f".{target.name}."
    try:
        if folder:
            return Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=where))
        fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=where)
    except OSError as exc:
        raise OutputError(target, f"cannot be written in {where} "
                                  f"({exc.strerror or exc})") from None
    os.close(fd)
    return Path(tmp)


@contextlib.contextmanager
def atomic_text(target):
    """Open ``target`` for text writing atomically; ``"-"`` writes to stdout."""
    if str(target) == "-":
        try:
            yield sys.stdout
            sys.stdout.flush()
        except BrokenPipeError:
            raise  # the reader went away: the command stops quietly
        except OSError as exc:
            if exc.filename is not None:
                raise  # about another file
            raise OutputError("stdout", f"could not be written ({exc.strerror or exc})") \
                from None
        return
    with atomic_path(target) as tmp, open(tmp, "w", newline="") as fh:
        yield fh


def sync_folder(folder) -> None:
    """fsync a folder, so that a file just created or renamed in it survives a power cut
    (a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
