"""The command line: thin click commands over the library.

Each command parses its options, calls the library and turns the library's errors into one
line on stderr and a non-zero exit code. Results go to stdout only where asked (``-``,
``--json``); progress and summaries go to stderr.
"""

from __future__ import annotations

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
