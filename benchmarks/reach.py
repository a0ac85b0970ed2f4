"""What a benchmark task runs of the benchmark's own code: the functions and classes of the
``benchmarks`` package it reaches, and the constants they read, for the runner hash
(common.runner_hash). The package's own code (taichitrack/) is the tracking hash's.

A function reaches the globals its code loads (its nested functions' and lambdas' too),
the attributes it reads of a module of the package it holds (``robustness.arm_on_torso``,
``benchmarks.accuracy.METRICS``), what it imports inside itself (``from .accuracy import
CONFIGS``, ``import benchmarks.accuracy as acc``), its default argument values and what
its closure holds; a decorator's wrapper (``functools.wraps``, ``lru_cache``,
``contextmanager``), what it wraps; a class, what its methods, static and class methods
and properties do, its decorators, bases, metaclass and class-body statements (a
dataclass field's default); a ``functools.partial``, its function and arguments; a bound
method, its function and its object's class. Followed are only objects written in the
package; the rest (the standard library, NumPy, taichitrack) is not this code.

Each function and class counts by its code (its syntax tree in its module's file, without
docstrings or layout, as the tracking hash counts the package's: a docstring edit does not
discard hours of kept runs), a constant by its value. Not seen: names looked up at run
time (``getattr(module, name)``, ``globals()[name]``); the tasks do not. A constant that
is neither plain data nor named by the tasks' key, and a class without source (a
``namedtuple(...)``), raise UnhashedConstant: nothing a task reads is silently left out.
"""

from __future__ import annotations

import ast
import dis
import functools
import importlib
import importlib.util
import os
import sys
import types

#: the package whose code is followed
PACKAGE = "benchmarks"
_PLAIN = (str, int, float, bool, type(None))
_GLOBAL_LOADS = {"LOAD_GLOBAL", "LOAD_NAME"}
_ATTR_LOADS = {"LOAD_ATTR", "LOAD_METHOD"}
_DEFS = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)


class UnhashedConstant(TypeError):
    """A task reads something the runner hash cannot count."""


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


def _within(name, package: str) -> bool:
    return isinstance(name, str) and (name == package or name.startswith(package + "."))


def _module_of(fn) -> types.ModuleType | None:
    """The module whose file holds the function's code (not the one ``functools.wraps``
    names), or None (made from a string: a dataclass's ``__init__``)."""
    module = sys.modules.get(fn.__globals__.get("__name__", ""))
    if module is None or fn.__code__.co_filename != getattr(module, "__file__", None):
        return None
    return module


def _ours(obj, package: str) -> bool:
    """Whether ``obj`` (a module, function or class) is written in ``package``."""
    if isinstance(obj, types.ModuleType):
        return _within(obj.__name__, package)
    if isinstance(obj, types.FunctionType):
        module = _module_of(obj)
        return module is not None and _within(module.__name__, package)
    return _within(getattr(obj, "__module__", None), package)


@functools.cache
def _parsed(path: str, mtime: float) -> ast.Module:
    """A module file's syntax tree (read again when the file changes: ``mtime``)."""
    with open(path, "rb") as fh:
        return ast.parse(fh.read(), filename=path)


def _module_tree(module: types.ModuleType) -> ast.Module:
    return _parsed(module.__file__, os.stat(module.__file__).st_mtime)


def _node(obj) -> ast.AST:
    """The syntax tree of a function (its own code: a decorator's wrapper's, not what it
    wraps; several lambdas on its line together) or a class, from its module's file."""
    if isinstance(obj, type):
        module = sys.modules.get(obj.__module__)
        found = None
        if module is not None and getattr(module, "__file__", None):
            found = _class_def(_module_tree(module), obj.__name__)
        if found is None:
            raise UnhashedConstant(f"{obj.__module__}.{obj.__qualname__} is a class the "
                                   "runner hash finds no source of (a namedtuple(...)?)")
        return found
    line = obj.__code__.co_firstlineno
    nodes = [n for n in ast.walk(_module_tree(_module_of(obj)))
             if isinstance(n, _DEFS) and _first_line(n) == line and
             (isinstance(n, ast.Lambda) or n.name == obj.__code__.co_name)]
    if not nodes:
        raise UnhashedConstant(f"{obj.__module__}.{obj.__qualname__}: no source found")
    return nodes[0] if len(nodes) == 1 else ast.Module(body=[ast.Expr(n) for n in nodes],
                                                       type_ignores=[])


def _first_line(node) -> int:
    decorators = getattr(node, "decorator_list", [])
    return min([node.lineno] + [d.lineno for d in decorators])


def _class_def(tree, name):
    """The first ClassDef of that name in ``tree`` (as inspect.getsource finds it)."""
    return next((n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == name),
                None)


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
    """{bound name: object} of the import statements in ``tree`` that import from
    ``package`` (relative ones resolved against the package ``here``); a name that cannot
    be imported (an optional import) is left out."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                module = importlib.util.resolve_name("." * node.level + module, here)
            if not _within(module, package):
                continue
            for a in node.names:
                try:
                    mod = _import(module)
                    # a submodule not imported yet: Python imports it
                    value = (getattr(mod, a.name) if hasattr(mod, a.name) else
                             _import(f"{module}.{a.name}"))
                except ImportError:
                    continue
                out[a.asname or a.name] = value
        elif isinstance(node, ast.Import):
            for a in node.names:
                if _within(a.name, package):
                    try:
                        mod = _import(a.name)
                    except ImportError:
                        continue
                    top = a.name.split(".")[0]
                    out[a.asname or top] = mod if a.asname else _import(top)
    return out


def _outer_names(node) -> set:
    """The names a definition reads outside its function bodies: its decorators', a
    class's bases, metaclass and class-body statements (a dataclass field's default)."""
    nodes = list(getattr(node, "decorator_list", []))
    if isinstance(node, ast.ClassDef):
        nodes += node.bases + [k.value for k in node.keywords] + \
            [n for n in node.body if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    names = set()
    for n in nodes:
        for sub in ast.walk(n):
            if isinstance(sub, ast.Name):
                names.add(sub.id)
            elif isinstance(sub, ast.Attribute):
                names.add(sub.attr)
    return names


class _Walk:
    """One :func:`reached` walk: ``out`` the texts found, ``todo`` the functions and
    classes still to read."""

    def __init__(self, entries, named_by_key, package):
        self.out: dict[str, str] = {}
        self.todo = list(entries)
        self.seen: set[int] = set()
        self.named_by_key, self.package = set(named_by_key), package

    def put(self, qual: str, text: str) -> None:
        """Keep ``text`` under ``qual``, or ``qual#2``, ``#3``... when another one is
        there (two wrappers of one decorator, one alias in two functions)."""
        name, n = qual, 2
        while self.out.get(name, text) != text:
            name, n = f"{qual}#{n}", n + 1
        self.out[name] = text

    def run(self) -> dict[str, str]:
        while self.todo:
            obj = self.todo.pop()
            if id(obj) not in self.seen:
                self.seen.add(id(obj))
                self.read(obj)
        return dict(sorted(self.out.items()))

    def read(self, obj) -> None:
        qual = f"{obj.__module__}.{obj.__qualname__}"
        if not isinstance(obj, type) and not _ours(obj, self.package):
            # a wrapper written elsewhere (contextlib's, functools'): what it holds
            held = [getattr(obj, "__wrapped__", None)] + _cells(obj)
            for k, value in enumerate(v for v in held if callable(v)):  # its data is not ours
                self.follow(f"{qual}.<wrapped {k}>", value)
            return
        node = _node(obj)
        self.put(qual, ast.dump(without_docstrings(node)))
        outer = _outer_names(node)
        scope = vars(sys.modules[obj.__module__]) if isinstance(obj, type) else obj.__globals__
        for name in sorted(outer):
            if name in scope and not name.startswith("__"):
                self.value(f"{obj.__module__}.{name}", scope[name], outer, set())
        if isinstance(obj, type):
            self.members(obj)
        else:
            self.function(obj, node)

    def members(self, cls) -> None:
        """A class's members written in the package, and its bases in it."""
        for base in cls.__mro__[1:]:
            if _ours(base, self.package):
                self.todo.append(base)
        for name, member in sorted(vars(cls).items()):
            if isinstance(member, (staticmethod, classmethod)):
                member = member.__func__
            if isinstance(member, property):
                parts = [f for f in (member.fget, member.fset, member.fdel) if f]
            elif isinstance(member, functools.cached_property):
                parts = [member.func]
            elif isinstance(member, functools.partialmethod):
                parts = [member.func, (member.args, member.keywords)]
            else:
                parts = [member] if callable(member) else []
            for k, part in enumerate(parts):
                self.follow(f"{cls.__module__}.{cls.__qualname__}.{name}.<{k}>", part)

    def function(self, fn, node) -> None:
        here = fn.__globals__.get("__package__") or self.package
        glob, attrs = _loads(fn)
        found = {n: fn.__globals__[n] for n in sorted(glob) if n in fn.__globals__}
        found.update(_imports(node, here, self.package))
        qual = f"{fn.__module__}.{fn.__qualname__}"
        module = fn.__globals__.get("__name__", fn.__module__)
        for name, value in sorted(found.items()):
            if not name.startswith("__"):
                self.value(f"{qual}:{name}", value, attrs, set(), alias=f"{module}.{name}")
        for k, value in enumerate(fn.__defaults__ or ()):
            self.follow(f"{qual}.<default {k}>", value)
        for name, value in sorted((fn.__kwdefaults__ or {}).items()):
            self.follow(f"{qual}.<default {name}>", value)
        for k, value in enumerate(_cells(fn)):
            self.follow(f"{qual}.<closure {k}>", value)

    def value(self, qual, value, attrs, visited, alias=None) -> None:
        """A name a function loads: a module of ours by the attributes read of it (and of
        its submodules; each module once), anything else as itself (alias: the name as a
        global of the module that reads it, for named_by_key)."""
        if not isinstance(value, types.ModuleType):
            self.follow(qual, value, alias)
        elif _ours(value, self.package) and value.__name__ not in visited:
            visited.add(value.__name__)
            for attr in sorted(attrs & set(vars(value))):
                if not attr.startswith("__"):
                    self.value(f"{value.__name__}.{attr}", getattr(value, attr), attrs,
                               visited)

    def follow(self, qual, value, alias=None) -> None:
        """Queue the functions and classes of the package in ``value`` and keep its data
        (qual: where it was read; alias: another name of it for named_by_key)."""
        if isinstance(value, types.ModuleType):
            return
        if isinstance(value, types.MethodType):
            self.follow(qual + ".<self>", type(value.__self__))
            value = value.__func__
        if isinstance(value, (staticmethod, classmethod)):
            value = value.__func__
        if isinstance(value, functools.partial):
            self.follow(qual + ".<func>", value.func)
            self.follow(qual + ".<args>", (value.args, value.keywords))
            return
        if isinstance(value, (types.FunctionType, type)):
            # written here, or a wrapper that names a module of ours (``read`` tells them)
            if _ours(value, self.package) or _within(value.__module__, self.package):
                self.todo.append(value)
            return
        if callable(value):
            if hasattr(value, "__wrapped__"):  # lru_cache's, singledispatch's
                self.follow(qual + ".<wrapped>", value.__wrapped__)
                for k, impl in enumerate(getattr(value, "registry", {}).values()):
                    self.follow(f"{qual}.<registered {k}>", impl)
            elif _ours(type(value), self.package):
                raise UnhashedConstant(f"{qual} is a callable object of the benchmark's "
                                       f"own ({type(value)}) that the runner hash cannot "
                                       "follow")
            return
        text = self.data(value, set())
        if text is not None:
            self.put(qual, text)
        elif not {qual, alias} & self.named_by_key:
            raise UnhashedConstant(f"{qual} is read by a benchmark task but is neither plain "
                                   f"data nor named by the task's cache key: {type(value)}")

    def data(self, value, visited) -> str | None:
        """A stable text of plain data: numbers, strings, None and tuples, lists, sets
        and dicts of them, exactly those types (a subclass's repr may hold an address; a
        set is sorted: its order changes with the string hash's seed); functions and
        classes of ours in them queued and named. None for anything else."""
        if type(value) in _PLAIN:
            return repr(value)
        if isinstance(value, (types.FunctionType, type)) and _ours(value, self.package):
            self.todo.append(value)
            return f"<{value.__module__}.{value.__qualname__}>"
        if id(value) in visited:
            return None
        visited = visited | {id(value)}
        if type(value) in (tuple, list, set, frozenset):
            parts = [self.data(v, visited) for v in value]
            if None in parts:
                return None
            if type(value) in (set, frozenset):
                parts = sorted(parts)
            return f"{type(value).__name__}({', '.join(parts)})"
        if type(value) is dict:
            parts = [(self.data(k, visited), self.data(v, visited)) for k, v in value.items()]
            if any(None in p for p in parts):
                return None
            return "{" + ", ".join(f"{k}: {v}" for k, v in parts) + "}"
        return None


def _cells(fn) -> list:
    """What the function's closure holds (its empty cells left out)."""
    out = []
    for cell in fn.__closure__ or ():
        try:
            out.append(cell.cell_contents)
        except ValueError:
            pass
    return out


def reached(entries, named_by_key=(), package: str = PACKAGE) -> dict[str, str]:
    """{qualified name: code or repr}, sorted by name, of the functions, classes and
    constants of ``package`` that the functions ``entries`` reach (see the module's
    docstring), the entries included. A constant is named where it was read
    (``module.function:name``).

    named_by_key: qualified names (``module.NAME``, as defined) of constants that are not
    plain data, which the tasks' cache keys say instead (cache.KEPT's extra: an ablation
    component's settings); any other such constant raises UnhashedConstant."""
    return _Walk(entries, named_by_key, package).run()
