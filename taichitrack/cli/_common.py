"""What every command shares: library errors as one line and an exit code, JSON values."""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys

import click

from ..errors import TaichitrackError


def _fail(message: str, code: int):
    """One line on stderr, then exit with ``code``."""
    _error_line(message)
    sys.exit(code)


def _error_line(message: str) -> None:
    """``taichitrack: error: <message>`` on stderr, on one line."""
    click.echo(f"taichitrack: error: {' '.join(str(message).split())}", err=True)


def _friendly(fn):
    """Turn library errors into ``taichitrack: error: <file>: <problem>`` and an exit code.

    Exit codes: 1 other errors (out of memory too), 2 bad input (InputError, bad values),
    3 outputs that cannot be written (OutputError, OSError), 130 interrupted. Click's own
    usage errors (exit 2) pass through unchanged.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except BrokenPipeError:
            # the reader went away (``| head``): stop quietly, and keep Python's final flush
            # of stdout from printing a second BrokenPipeError
            with contextlib.suppress(OSError, ValueError, AttributeError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(0)
        except (TaichitrackError, ValueError, OSError) as exc:
            _fail(*_problem(exc))
        except MemoryError as exc:  # NumPy's says how much it asked for
            _fail(f"out of memory{f': {exc}' if str(exc) else ''}", 1)
        except KeyboardInterrupt:
            click.echo("taichitrack: interrupted; nothing was written", err=True)
            sys.exit(130)

    return wrapper


def _problem(exc: TaichitrackError | ValueError | OSError) -> tuple[str, int]:
    """The error line's text and the exit code (see ``_friendly``) of a library error, a
    bad value or a failed read or write."""
    if isinstance(exc, TaichitrackError):
        return str(exc), exc.exit_code
    if isinstance(exc, ValueError):
        return str(exc), 2
    where = exc.filename2 or exc.filename
    return (f"{where}: {exc.strerror or exc}" if where else str(exc)), 3


def distinct_sessions(paths) -> None:
    """Click's usage error when one session file is named twice (as a path or through
    another path to the same file)."""
    seen = {}
    for p in paths:
        key = os.path.realpath(p)
        if key in seen:
            raise click.UsageError(f"{p} is named twice (as {seen[key]})"
                                   if seen[key] != p else f"{p} is named twice")
        seen[key] = p


def each_session(paths, work, verb: str, headers: bool = False) -> None:
    """``work(path)`` for each session file of ``paths`` in turn. One file: its errors are
    left to ``_friendly``. Several: a file that fails gets its one error line and the
    others go on (what it would have written is not written); then, if any failed, one
    line says which, ``verb`` naming what was done to the others ("tracked 2 of 3 session
    files; not tracked: a.h5"), and the command exits with the first failure's code.
    ``headers``: a line "[k/N] path" on stderr before each file's work."""
    if len(paths) == 1:
        work(paths[0])
        return
    failed = []
    for k, path in enumerate(paths, 1):
        if headers:
            click.echo(f"[{k}/{len(paths)}] {path}", err=True)
        try:
            work(path)
        except BrokenPipeError:
            raise
        except KeyboardInterrupt:
            done = {0: "none before it was", 1: "the one before it was"}.get(
                k - 1, f"the {k - 1} before it were")
            click.echo(f"taichitrack: interrupted at {path}: nothing was written to it or to "
                       f"the files after it; {done} {verb}", err=True)
            sys.exit(130)
        except (TaichitrackError, ValueError, OSError) as exc:
            message, code = _problem(exc)
            _error_line(message)
            failed.append((path, code))
    if failed:
        names = ", ".join(str(p) for p, _ in failed)
        click.echo(f"taichitrack: {verb} {len(paths) - len(failed)} of {len(paths)} session "
                   f"files; not {verb}: {names}", err=True)
        sys.exit(failed[0][1])



@contextlib.contextmanager
def _signals_interrupt():
    """SIGTERM and SIGHUP raise KeyboardInterrupt while inside, as Ctrl-C does, so that a
    killed command removes its temporary outputs (and _friendly reports it)."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    saved = {}
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None:
            with contextlib.suppress(ValueError, OSError):  # not the main thread
                saved[sig] = signal.signal(sig, interrupt)
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def no_stdout(output, what: str, suffix: str) -> None:
    """Click's usage error for ``-o -`` where ``what`` cannot go to stdout (a file it
    makes by name: a session file, a calibration file); ``suffix``: the file's."""
    if str(output) == "-":
        raise click.UsageError(f"{what} cannot go to stdout; give -o FILE{suffix}")


def _refuse_inputs(output, *inputs) -> None:
    """OutputError when ``output`` is one of the ``inputs`` (recorded data is never
    overwritten)."""
    from ..errors import OutputError

    if not output or output == "-" or not os.path.exists(output):
        return
    for path in inputs:
        if path and os.path.exists(path) and os.path.samefile(output, path):
            raise OutputError(output, "is one of the inputs; refusing to overwrite it")


def _jsonable(v):
    try:
        import numpy as np

        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, np.ndarray):
            return v.tolist()
    except ImportError:  # pragma: no cover
        pass
    return v if isinstance(v, (str, int, float, bool, type(None), list, dict)) else str(v)
