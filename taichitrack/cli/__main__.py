"""``python -m taichitrack.cli``."""

from . import run

if __name__ == "__main__":  # pragma: no cover
    run()
