"""The command line: thin click commands over the library.

Each command parses its options, calls the library and turns the library's errors into one
line on stderr and a non-zero exit code. Results go to stdout only where asked (``-``,
``--json``); progress and summaries go to stderr.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
import threading

import click

from .. import __version__
from . import calibrate, capture, sessions, tracking, visualise


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="taichitrack")
def main():
    """Track 3-D Tai-Chi posture from one webcam and nine body-worn accelerometers."""


for _command in (sessions.simulate, sessions.import_, tracking.track, tracking.export,
                 tracking.evaluate, tracking.info, capture.record, capture.repair,
                 calibrate.calibrate, visualise.render, visualise.plot, visualise.report):
    main.add_command(_command)


def run() -> None:
    """The ``taichitrack`` console command: :func:`main`, then out without the interpreter's
    teardown.

    By the time ``main`` ends, every command has closed its files, stopped its threads and
    its helper process and removed its temporary files. What is left is Python's teardown,
    which with Numba's kernels loaded takes 0.15 s (0.4 s after a cold start's compiling:
    LLVM freeing its code). So the exit handlers run (``atexit``), the streams are flushed
    and the process ends with main's exit code (``os._exit``). Where a thread that is not a
    daemon is still running, or this Python has no ``atexit._run_exitfuncs``, it exits as
    usual. Tests and library callers use ``main``, which never ends the process this way.
    """
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code
    if code is None:
        code = 0
    elif not isinstance(code, int):  # SystemExit("message"): Python prints it, exit 1
        if sys.stderr is not None:
            print(code, file=sys.stderr)
        code = 1
    others = [t for t in threading.enumerate()
              if t is not threading.current_thread() and not t.daemon and t.is_alive()]
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)
    if others or run_exit_handlers is None:
        sys.exit(code)
    run_exit_handlers()
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:  # None: started with the stream closed
                stream.flush()
        except (BrokenPipeError, ValueError):  # a reader that went away, a closed stream
            pass
        except OSError as exc:  # what was written did not arrive (a full disk): say so
            with contextlib.suppress(OSError, ValueError, AttributeError):
                sys.stderr.write(f"taichitrack: error: output lost: {exc.strerror or exc}\n")
                sys.stderr.flush()
            code = code or 120  # as Python's own exit does
    os._exit(code)
