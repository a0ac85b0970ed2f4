"""Numba settings in one place. Every kernel is ``@njit(**JIT)``: compiled, cached, no
object-mode fallback (``njit`` never falls back to Python)."""

from __future__ import annotations

import os

#: GNU OpenMP (Numba's parallel kernels here) spins idle threads for 300,000 rounds before
#: sleeping; beside any other busy process the spinning threads take the CPUs from each
#: other: two trackers side by side on 2 cores ran at 22 frames/s each against 100 alone.
#: With 10,000 they ran at 55 each, alone at 98. Read when OpenMP loads (on the first
#: parallel call), so it is set here, before any kernel runs; the environment overrides it.
SPIN_COUNT = "10000"
os.environ.setdefault("GOMP_SPINCOUNT", SPIN_COUNT)

JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
