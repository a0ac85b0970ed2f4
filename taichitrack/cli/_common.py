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
    click.echo(f"taichitrack: error: {' '.join(str(message).split())}", err=True)
    sys.exit(code)


def _friendly(fn):
    """Turn library errors into ``taichitrack: error: <file>: <problem>`` and an exit code.

    Exit codes: 1 other errors, 2 bad input (InputError, bad values), 3 outputs that cannot
    be written (OutputError, OSError), 130 interrupted. Click's own usage errors (exit 2)
    pass through unchanged.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except TaichitrackError as exc:
            _fail(str(exc), exc.exit_code)
        except ValueError as exc:
            _fail(str(exc), 2)
        except BrokenPipeError:
            # the reader went away (``| head``): stop quietly, and keep Python's final flush
            # of stdout from printing a second BrokenPipeError
            with contextlib.suppress(OSError, ValueError, AttributeError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(0)
        except OSError as exc:
            where = exc.filename2 or exc.filename
            _fail(f"{where}: {exc.strerror or exc}" if where else str(exc), 3)
        except KeyboardInterrupt:
            click.echo("taichitrack: interrupted; nothing was written", err=True)
            sys.exit(130)

    return wrapper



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
