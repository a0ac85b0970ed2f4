"""Numba settings in one place. Every kernel is ``@njit(**JIT)``, ``@eager(...)`` or (a small
one that only other kernels call) ``@njit(**INLINE)``: compiled, cached, no object-mode
fallback (``njit`` never falls back to Python).

What a kernel's code asks of Numba is compiled on a cold start, in every process that
compiles a kernel, so the kernels on the tracker's path keep to what costs nothing extra:

- they make no arrays and return none (a number at most): they write into outputs and
  scratch their callers make (an array made in a kernel compiles NumPy's allocation for
  each kind of array, and returning arrays compiles their boxing: 0.1-0.2 s a kernel);
- they write Python's ``min(a, b)`` and ``max(a, b)`` out as ``b if b < a else a`` and
  ``b if b > a else a`` (the builtins' own rule, NaN included; more arguments fold left
  to right, or in the tree the old nested calls made) and ``int()`` of a float as
  ``np.int64()``: Numba compiles the builtins as a function of their own for each arity
  and type (0.025 s each).
"""

from __future__ import annotations

import os

from numba import njit
from numba import types as _t

#: no_cfunc_wrapper: no C-callable wrapper (``kernel.cfunc``, for ctypes and cffi), which
#: nothing here uses: 0.4-1.2 s less compile work on a cold start (of 12)
JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy",
       "no_cfunc_wrapper": True}

#: for the small kernels that only other kernels call, at one or a few places: Numba
#: inlines them into each caller (in its own IR, before typing) instead of compiling each
#: as a function of its own, which each caller's compile then optimises and translates
#: again with its own code (a kernel compiles with every kernel it calls linked in): 0.1 to
#: 0.3 s of a cold start saved per kernel. Not for large ones called at several places
#: (each copy costs its whole compile again), nor for those Python calls too (a standalone
#: copy compiles as well); tests may call them from Python
INLINE = {**JIT, "inline": "always"}

#: Array types of any layout (contiguous or strided), for the signatures of the kernels that
#: other kernels call with slices and Python calls with whole arrays: declared with these,
#: such a kernel compiles once (at import, or loads from the cache), where the layouts and
#: literal arguments of its callers would each compile it again (a second or more of a
#: cold start each). F: float64 (1-4 dims).
F1, F2, F3, F4 = (_t.Array(_t.float64, d, "A") for d in (1, 2, 3, 4))
#: C-contiguous arrays, for the arguments every caller passes whole or as leading slices
#: (the span scorer's, but for its shapes: 1.5-4.5 % faster on a batch of 500 whole bodies
#: than with any layout, and 0.05 s less to compile). C: float64 (1, 2 dims), B1: bool, I4/I8:
#: int32/int64.
C1, C2 = (_t.Array(_t.float64, d, "C") for d in (1, 2))
B1 = _t.Array(_t.boolean, 1, "C")
I4_2 = _t.Array(_t.int32, 2, "C")
I8_1, I8_2 = _t.Array(_t.int64, 1, "C"), _t.Array(_t.int64, 2, "C")
#: U8: uint64 (the span scorer's cells, as bit rows)
U8_2, U8_3 = _t.Array(_t.uint64, 2, "C"), _t.Array(_t.uint64, 3, "C")
f8, i8, b1 = _t.float64, _t.int64, _t.boolean

#: set to "1" in the environment of the cold-start helper (filter.warmup): there kernels
#: declared with ``eager`` compile when first called, like the others
LAZY_ENV = "TAICHITRACK_LAZY_KERNELS"


def eager(*signatures):
    """``njit(**JIT)`` compiled for these signatures (tuples of argument types) when the
    module is imported, or loaded from the cache then, and for no others (a call of other
    types converts to them). In the cold-start helper (LAZY_ENV) it compiles when first
    called or ``declared`` instead: the helper compiles only what the tracker needs last,
    and a kernel it does not call would be compiled at import by both processes at once."""
    if os.environ.get(LAZY_ENV) != "1":
        return njit(list(signatures), **JIT)

    def lazy(fn):
        kernel = njit(**JIT)(fn)
        kernel.declared_signatures = signatures  # for ``declared``
        return kernel

    return lazy


def declared(*kernels) -> None:
    """In the cold-start helper: compile these ``eager`` kernels for their declared
    signatures (or load them from the cache) and for no others, as the tracker has them,
    before the kernels that call them compile (else those would compile them for their own
    argument types: code the tracker never loads). Elsewhere nothing to do."""
    for kernel in kernels:
        for sig in getattr(kernel, "declared_signatures", ()):
            kernel.compile(sig)
        if hasattr(kernel, "declared_signatures"):
            kernel.disable_compile()
