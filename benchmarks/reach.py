"""What a benchmark task runs of the benchmark's own code: the functions and classes of the
``benchmarks`` package it reaches, and the constants they read, for the runner hash
(common.runner_hash). The package's own code (taichitrack/) is the tracking hash's.

A function reaches the globals its code loads (its nested functions' and lambdas' too),
the attributes it reads of a module of the package it holds (``robustness.arm_on_torso``,
``benchmarks.accuracy.METRICS``), what it imports inside itself (``from .accuracy import
CONFIGS``, ``import benchmarks.accuracy as acc``), its default argument values and what
its closure holds (a decorator's wrapped function); a class, what its methods, static and
class methods and properties do, and its bases in the package; a ``functools.partial``,
its function and arguments. Followed are only objects defined in the package; the rest
(the standard library, NumPy, taichitrack) is not this code.

Each function and class counts by its code without docstrings or layout (as the tracking
hash counts the package's: a docstring edit does not discard hours of kept runs), a
constant by its value. Not seen: names looked up at run time (``getattr(module, name)``,
``globals()[name]``): the tasks do not.
"""

from __future__ import annotations

import ast
import dis
import functools
import importlib
import importlib.util
import inspect
import sys
import textwrap
import types

#: the package whose code is followed
PACKAGE = "benchmarks"
_PLAIN = (str, int, float, bool, type(None))
_GLOBAL_LOADS = {"LOAD_GLOBAL", "LOAD_NAME"}
_ATTR_LOADS = {"LOAD_ATTR", "LOAD_METHOD"}


class UnhashedConstant(TypeError):
    """A task reads a constant that is neither plain data nor one its key names."""


def without_docstrings(tree: ast.AST) -> ast.AST:
    """``tree`` with the docstrings of its module, classes and functions taken out (in
    place; an emptied body gets ``pass``)."""
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef,
                             ast.AsyncFunctionDef)) and body and \
                isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) and \
                isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return tree


def _plain(v) -> bool:
    """Plain data whose repr is stable: numbers, strings, None and tuples, lists and
    dicts of them (not sets: their order changes with the string hash's seed)."""
    if isinstance(v, _PLAIN):
        return True
    if isinstance(v, (tuple, list)):
        return all(_plain(x) for x in v)
    if isinstance(v, dict):
        return all(_plain(k) and _plain(x) for k, x in v.items())
    return False


def _within(name, package: str) -> bool:
    return isinstance(name, str) and (name == package or name.startswith(package + "."))


def _ours(obj, package: str) -> bool:
    """Whether ``obj`` (a module, function or class) is defined in ``package``."""
    if isinstance(obj, types.ModuleType):
        return _within(obj.__name__, package)
    return _within(getattr(obj, "__module__", None), package)


def _codes(code: types.CodeType):
    yield code
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _codes(c)


def _loads(fn) -> tuple[set, set]:
    """(globals, attributes) the code of ``fn`` (and of the functions in it) loads."""
    glob, attrs = set(), set()
    for code in _codes(fn.__code__):
        for ins in dis.get_instructions(code):
            if ins.opname in _GLOBAL_LOADS:
                glob.add(ins.argval)
            elif ins.opname in _ATTR_LOADS:
                attrs.add(ins.argval)
    return glob, attrs


def _import(name: str):
    return sys.modules.get(name) or importlib.import_module(name)


def _imports(tree: ast.AST, here: str, package: str) -> dict:
    """{bound name: object} of the import statements in ``tree`` (a function's source)
    that import from ``package``, relative ones resolved against the package ``here``."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                module = importlib.util.resolve_name("." * node.level + module, here)
            if not _within(module, package):
                continue
            mod = _import(module)
            for a in node.names:
                value = getattr(mod, a.name, None)
                if value is None:  # a submodule not imported yet: Python imports it
                    value = _import(f"{module}.{a.name}")
                out[a.asname or a.name] = value
        elif isinstance(node, ast.Import):
            for a in node.names:
                if _within(a.name, package):
                    mod = _import(a.name)
                    out[a.asname] = mod if a.asname else _import(a.name.split(".")[0])
    return out


def _tree(obj) -> ast.Module:
    """The syntax tree of a function's own source (a decorator's wrapper's, not the
    function it wraps) or a class's, decorators included."""
    src = inspect.getsource(obj if isinstance(obj, type) else obj.__code__)
    return ast.parse(textwrap.dedent(src))


def _outer_names(tree: ast.Module) -> set:
    """The names the definition in ``tree`` reads outside its function bodies: its
    decorators', a class's bases and class-body statements (a dataclass field's default)."""
    top = tree.body[0]
    nodes = list(getattr(top, "decorator_list", []))
    if isinstance(top, ast.ClassDef):
        nodes += top.bases + [n for n in top.body
                              if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    names = set()
    for node in nodes:
        for sub in ast.walk(node):
            if isinstance(sub, ast.Name):
                names.add(sub.id)
            elif isinstance(sub, ast.Attribute):
                names.add(sub.attr)
    return names


def _written_here(fn) -> bool:
    """Whether the function's code is in its module's file: not one that a decorator
    (``functools.wraps`` copies the module and name) or a dataclass (``__init__``, made
    from a string) put there."""
    module = sys.modules.get(fn.__module__)
    return fn.__code__.co_filename == getattr(module, "__file__", None)


def _functions(obj, package: str) -> list:
    """The plain functions written in the package whose code ``obj`` (a function or
    class) runs."""
    if not isinstance(obj, type):
        return [obj] if _written_here(obj) else []
    out = []
    for cls in obj.__mro__:
        if cls is not obj and not _ours(cls, package):
            continue
        for member in vars(cls).values():
            if isinstance(member, (staticmethod, classmethod)):
                member = member.__func__
            if isinstance(member, property):
                out += [f for f in (member.fget, member.fset, member.fdel) if f]
            elif isinstance(member, types.FunctionType):
                out.append(member)
    return [f for f in out if _written_here(f)]


def reached(entries, named_by_key=(), package: str = PACKAGE) -> dict[str, str]:
    """{qualified name: code or repr}, sorted by name, of the functions, classes and
    constants of ``package`` that the functions ``entries`` reach (see the module's
    docstring), the entries included.

    named_by_key: qualified names of constants that are not plain data, which the tasks'
    cache keys say instead (cache.KEPT's extra: an ablation component's settings); any
    other such constant raises UnhashedConstant, so that nothing a task reads is
    silently left out of the hash."""
    out: dict[str, str] = {}
    seen: set[int] = set()
    todo = list(entries)
    follow = functools.partial(_follow, todo=todo, out=out, named_by_key=named_by_key,
                               package=package)
    while todo:
        obj = todo.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if not isinstance(obj, type) and not _written_here(obj):
            # a wrapper from elsewhere (contextlib's, a dataclass's): what it wraps
            for value in [getattr(obj, "__wrapped__", None)] + _cells(obj):
                follow(f"{obj.__module__}.{obj.__qualname__}.<wrapped>", value)
            continue
        qual = f"{obj.__module__}.{obj.__qualname__}"
        tree = _tree(obj)
        text, n = ast.dump(without_docstrings(tree)), 2
        while out.get(qual, text) != text:  # decorated functions share a wrapper's name
            qual, n = f"{obj.__module__}.{obj.__qualname__}#{n}", n + 1
        out[qual] = text
        outer = _outer_names(tree)
        module_scope = vars(sys.modules[obj.__module__])
        for name in sorted(outer):
            if name in module_scope and not name.startswith("__"):
                _value(f"{obj.__module__}.{name}", module_scope[name], outer, follow, package)
        for fn in _functions(obj, package):
            scope = fn.__globals__
            here = scope.get("__package__") or package
            glob, attrs = _loads(fn)
            found = {n: scope[n] for n in sorted(glob) if n in scope}
            found.update(_imports(_tree(fn), here, package))
            for name, value in sorted(found.items()):
                if not name.startswith("__"):
                    _value(f"{fn.__module__}.{name}", value, attrs, follow, package)
            for k, value in enumerate(fn.__defaults__ or ()):
                follow(f"{fn.__module__}.{fn.__qualname__}.<default {k}>", value)
            for name, value in sorted((fn.__kwdefaults__ or {}).items()):
                follow(f"{fn.__module__}.{fn.__qualname__}.<default {name}>", value)
            for k, value in enumerate(_cells(fn)):
                follow(f"{fn.__module__}.{fn.__qualname__}.<closure {k}>", value)
    return dict(sorted(out.items()))


def _cells(fn) -> list:
    """What the function's closure holds (its empty cells left out)."""
    out = []
    for cell in fn.__closure__ or ():
        try:
            out.append(cell.cell_contents)
        except ValueError:
            pass
    return out


def _value(qual, value, attrs, follow, package) -> None:
    """A name a function loads: a module of ours by the attributes read of it (and of its
    submodules), anything else as itself."""
    if not isinstance(value, types.ModuleType):
        follow(qual, value)
    elif _ours(value, package):
        for attr in sorted(attrs & set(vars(value))):
            _value(f"{value.__name__}.{attr}", getattr(value, attr), attrs, follow, package)


def _follow(qual, value, todo, out, named_by_key, package) -> None:
    """Queue the functions and classes of ``package`` in ``value`` and hash its data
    (qual: its qualified name)."""
    if isinstance(value, types.ModuleType):
        return
    if isinstance(value, (staticmethod, classmethod, types.MethodType)):
        value = value.__func__
    if isinstance(value, functools.partial):
        _follow(qual + ".func", value.func, todo, out, named_by_key, package)
        _follow(qual + ".args", (value.args, value.keywords), todo, out, named_by_key,
                package)
        return
    if isinstance(value, (types.FunctionType, type)):
        if _ours(value, package):
            todo.append(value)
        return
    if callable(value):
        if _ours(type(value), package):
            raise UnhashedConstant(f"{qual} is a callable object of the benchmark's own "
                                   f"({type(value)}) that the runner hash cannot follow")
        return
    text = _data(value, todo, package)
    if text is not None:
        out[qual] = text
    elif qual not in named_by_key:
        raise UnhashedConstant(f"{qual} is read by a benchmark task but is neither plain "
                               f"data nor named by the task's cache key: {type(value)}")


def _data(value, todo, package) -> str | None:
    """A stable text of plain data (sets sorted; functions of ours queued and named), or
    None for anything else."""
    if _plain(value):
        return repr(value)
    if isinstance(value, (types.FunctionType, type)) and _ours(value, package):
        todo.append(value)
        return f"<{value.__module__}.{value.__qualname__}>"
    if isinstance(value, (tuple, list)):
        parts = [_data(v, todo, package) for v in value]
        return None if None in parts else f"{type(value).__name__}({', '.join(parts)})"
    if isinstance(value, (set, frozenset)):
        parts = [_data(v, todo, package) for v in value]
        return None if None in parts else f"{type(value).__name__}({', '.join(sorted(parts))})"
    if isinstance(value, dict):
        parts = [(_data(k, todo, package), _data(v, todo, package)) for k, v in value.items()]
        if any(None in p for p in parts):
            return None
        return "{" + ", ".join(f"{k}: {v}" for k, v in parts) + "}"
    return None
