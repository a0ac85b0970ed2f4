"""Running the command line in tests: click's CliRunner with stdout and stderr apart, and
the check that bad input gave exactly one clean error line."""

from __future__ import annotations

from click.testing import CliRunner

from taichitrack.cli import main


def _runner() -> CliRunner:
    try:  # click < 8.2 mixes stderr into the output unless told not to
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2: result.stdout and result.stderr are separate
        return CliRunner()


RUNNER = _runner()


def invoke(*args, input=None):
    """Run the CLI in-process; an exception other than SystemExit fails the test."""
    return RUNNER.invoke(main, [str(a) for a in args], input=input, catch_exceptions=False)


def ok(*args, stdout_empty: bool = False):
    """Run the CLI; it must succeed (and, with ``stdout_empty``, print nothing on stdout:
    summaries go to stderr)."""
    result = invoke(*args)
    assert result.exit_code == 0, result.stderr
    if stdout_empty:
        assert result.stdout == "", result.stdout
    return result


def error_line(result, *needles, code=None) -> str:
    """One clean error line on stderr naming ``needles``, nothing on stdout; returns it."""
    out, err = result.stdout, result.stderr
    assert "Traceback" not in out + err
    assert result.exit_code != 0, (out, err)
    if code is not None:
        assert result.exit_code == code, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("taichitrack: error: "), err
    for needle in needles:
        assert str(needle) in lines[0], (needle, lines[0])
    assert out == ""
    return lines[0]


def usage_error(result, *needles) -> None:
    """Click's usage error: exit code 2, ``Error: ...`` naming the problem, no traceback."""
    assert result.exit_code == 2, result.stderr
    assert "Traceback" not in result.stdout + result.stderr
    assert "Error:" in result.stderr
    for needle in needles:
        assert needle in result.stderr, (needle, result.stderr)


def simulated(path, seconds, seed: int, motion: str = "hands-on-hips"):
    """A session simulated by the CLI at ``path`` (returned)."""
    ok("simulate", "--motion", motion, "--seconds", seconds, "--seed", seed, "-o", path,
       "--quiet")
    return path


def tracked_copy(src, path, particles, seed: int):
    """A copy of session ``src`` at ``path`` (returned), tracked by the CLI."""
    import shutil

    shutil.copy(src, path)
    ok("track", path, "--particles", particles, "--seed", seed, "--quiet")
    return path
