"""Numba settings in one place. Every kernel is ``@njit(**JIT)``: compiled, cached, no
object-mode fallback (``njit`` never falls back to Python)."""

from __future__ import annotations

JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
