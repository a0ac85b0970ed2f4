"""The library's own exceptions.

Commands turn each of them into one line on stderr and a non-zero exit code.
"""

from __future__ import annotations


class TaichitrackError(Exception):
    """Base class of every error taichitrack raises on purpose."""

    exit_code = 1


class _FileError(TaichitrackError):
    """An error about one file: ``"<path>: <problem>"``."""

    def __init__(self, path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self):  # picklable: raised in a worker process, re-raised in the parent
        return type(self), (self.path, self.problem)


class InputError(_FileError):
    """A file given to taichitrack is missing, unreadable or malformed.

    The message always names the file and the problem: ``"<path>: <problem>"``.
    """

    exit_code = 2


class OutputError(_FileError):
    """An output cannot be written (exists and must not be overwritten, bad folder...)."""

    exit_code = 3
