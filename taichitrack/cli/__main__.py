"""``python -m taichitrack.cli``."""

from . import main

if __name__ == "__main__":  # pragma: no cover
    main()
