"""What a benchmark task runs of the benchmark's own code: the functions and classes of the
``benchmarks`` package it reaches, and the plain constants they read, for the runner hash
(common.runner_hash). The package's own code (taichitrack/) is the tracking hash's.

A function reaches the names its code reads (``co_names``, its nested functions' and
lambdas' too) that are globals of its module, attributes of a ``benchmarks`` module it
holds, or imported inside it (``from .accuracy import CONFIGS``); a class reaches what its
methods do. Followed are only objects defined in the ``benchmarks`` package; the rest
(the standard library, NumPy, taichitrack) is not this code.
"""

from __future__ import annotations

import dis
import importlib
import importlib.util
import inspect
import sys
import types

#: the package whose code is followed
PACKAGE = "benchmarks"
#: plain data: a constant of these types (nested) is hashed by its repr
_PLAIN = (str, int, float, bool, type(None))


class UnhashedConstant(TypeError):
    """A task reads a constant that is neither plain data nor one its key names."""


def _within(name, package: str) -> bool:
    return isinstance(name, str) and (name == package or name.startswith(package + "."))


def _ours(obj, package: str) -> bool:
    """Whether ``obj`` (a module, function or class) is defined in ``package``."""
    if isinstance(obj, types.ModuleType):
        return _within(obj.__name__, package)
    return _within(getattr(obj, "__module__", None), package)


def _plain(v) -> bool:
    if isinstance(v, _PLAIN):
        return True
    if isinstance(v, (tuple, list, frozenset)):
        return all(_plain(x) for x in v)
    if isinstance(v, dict):
        return all(_plain(k) and _plain(x) for k, x in v.items())
    return False


def _codes(code: types.CodeType):
    yield code
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _codes(c)


def _imported(code: types.CodeType, here: str, package: str) -> dict:
    """{name: object} of the ``from M import name`` statements in ``code`` (M resolved
    against the package ``here`` when relative) that import from ``package``."""
    out, module = {}, None
    ins = list(dis.get_instructions(code))
    for k, i in enumerate(ins):
        if i.opname == "IMPORT_NAME":  # after LOAD_CONST level, LOAD_CONST fromlist
            level = ins[k - 2].argval if k >= 2 and ins[k - 2].opname == "LOAD_CONST" else 0
            module = (importlib.util.resolve_name("." * level + (i.argval or ""), here)
                      if level else i.argval)
        elif i.opname == "IMPORT_FROM" and _within(module, package):
            mod = importlib.import_module(module)
            if hasattr(mod, i.argval):
                out[i.argval] = getattr(mod, i.argval)
    return out


def reached(entries, named_by_key=(), package: str = PACKAGE) -> dict[str, str]:
    """{qualified name: source or repr}, sorted by name, of the functions, classes and
    plain constants of ``package`` that the functions ``entries`` reach (see the module's
    docstring), the entries included.

    named_by_key: qualified names of constants that are not plain data, which the tasks'
    cache keys say instead (cache.KEPT's extra: an ablation component's settings); any
    other such constant raises UnhashedConstant, so that nothing a task reads is
    silently left out of the hash."""
    out: dict[str, str] = {}
    todo = list(entries)
    while todo:
        obj = inspect.unwrap(todo.pop())
        qual = f"{obj.__module__}.{obj.__qualname__}"
        if qual in out:
            continue
        out[qual] = inspect.getsource(obj)
        if isinstance(obj, type):
            funcs = [f for f in vars(obj).values() if isinstance(f, types.FunctionType)]
            scope = vars(sys.modules[obj.__module__])
        else:
            funcs, scope = [obj], obj.__globals__
        for fn in funcs:
            codes = list(_codes(fn.__code__))
            names = set().union(*(c.co_names for c in codes))
            found = {n: scope[n] for n in names if n in scope}
            for c in codes:
                found.update(_imported(c, scope.get("__package__") or package, package))
            for name, value in found.items():
                if not isinstance(value, types.ModuleType):
                    _follow(f"{obj.__module__}.{name}", value, todo, out, named_by_key, package)
                elif _ours(value, package):  # a module of ours: the attributes read of it
                    for attr in sorted(names & set(vars(value))):
                        _follow(f"{value.__name__}.{attr}", getattr(value, attr), todo, out,
                                named_by_key, package)
    return dict(sorted(out.items()))


def _follow(qual, value, todo, out, named_by_key, package) -> None:
    """Queue a function or class of ``package``, or hash a plain constant (qual: its
    qualified name)."""
    if isinstance(value, types.ModuleType):
        return
    if callable(value):
        if _ours(inspect.unwrap(value), package) and \
                isinstance(inspect.unwrap(value), (types.FunctionType, type)):
            todo.append(value)
        return
    if _plain(value):
        out[qual] = repr(value)
    elif qual not in named_by_key:
        raise UnhashedConstant(f"{qual} is read by a benchmark task but is neither plain "
                               f"data nor named by the task's cache key: {type(value)}")
