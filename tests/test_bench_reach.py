"""The runner hash covers what a kept benchmark task runs of the benchmark's own code
(benchmarks/reach.py): a helper it calls, however it reaches it, changes the hash, and the
reports' code does not."""

from __future__ import annotations

import importlib
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import common, reach  # noqa: E402

PKG = "fakebench"

MODULES = {
    "__init__": "",
    "metrics": """
        from dataclasses import dataclass

        METRICS = ("mpjpe_mm", "angle_deg")
        LABELS = {"mpjpe_mm": "MPJPE"}  # the report's, not read by a task


        @dataclass
        class Row:
            name: str

            def scaled(self, k):
                return k * SCALE


        SCALE = 1000.0
        DEFAULT_NONE = None
        COMPONENTS = {"a": Row("a")}


        def report(rows):
            return [LABELS[m] for m in METRICS]
        """,
    "helpers": """
        def measure(x):
            return _inner(x) + 1


        def _inner(x):
            return x * 2
        """,
    "extra": """
        import functools


        def deco(fn):
            @functools.wraps(fn)
            def wrapper(*args):
                return fn(*args) + OFFSET
            return wrapper


        OFFSET = 1
        TAGS = frozenset({"a", "b", "c", "d"})


        def scale(x, by):
            return x * by


        DOUBLE = functools.partial(scale, by=2)


        class Tool:
            @staticmethod
            def run(x):
                return helper(x)


        def helper(x):
            return x - 3


        @deco
        def decorated(x, k=OFFSET):
            '''A decorated task.'''
            import fakebench.helpers as h

            return DOUBLE(h.measure(x)) + Tool.run(k) + len(TAGS)
        """,
    "more": """
        import contextlib
        import functools

        DEFAULT = None
        OPS = {
            "sq": lambda x: x * x,
        }


        @functools.lru_cache(maxsize=None)
        def cached(x):
            return x + 10


        class Box:
            @contextlib.contextmanager
            def opened(self):
                yield cached(1)


        def task(x):
            import fakebench.helpers
            from .metrics import DEFAULT_NONE  # noqa
            try:
                from .missing import nothing
            except ImportError:
                nothing = None
            with Box().opened() as v:
                return OPS["sq"](x) + v + fakebench.helpers.measure(x)
        """,
    "tasks": """
        import numpy as np

        from . import helpers
        from .metrics import METRICS


        def task(path):
            from .metrics import Row

            out = {m: float(np.mean(helpers.measure(1))) for m in METRICS}
            out["row"] = Row(path).scaled(2)
            return out


        def uses_components(key):
            from .metrics import COMPONENTS

            return COMPONENTS[key]
        """,
}


@pytest.fixture()
def fake(tmp_path, monkeypatch):
    """A package ``fakebench`` in tmp_path; returns (write(module, text), load(module))."""
    (tmp_path / PKG).mkdir()
    monkeypatch.syspath_prepend(str(tmp_path))

    def write(name, text):
        (tmp_path / PKG / f"{name}.py").write_text(textwrap.dedent(text))

    def load(name):
        for m in [m for m in sys.modules if m == PKG or m.startswith(PKG + ".")]:
            del sys.modules[m]
        importlib.invalidate_caches()
        return importlib.import_module(f"{PKG}.{name}")

    for name, text in MODULES.items():
        write(name, text)
    yield write, load
    for m in [m for m in sys.modules if m == PKG or m.startswith(PKG + ".")]:
        del sys.modules[m]


def _reached(load):
    return reach.reached([load("tasks").task], package=PKG)


def test_a_task_reaches_its_helpers_however_it_names_them(fake):
    _, load = fake
    got = _reached(load)
    # a module's attribute (helpers.measure), that helper's own helper, a constant imported
    # at the top (METRICS), a class imported inside the task, its method and a constant
    # the method reads (each constant named where it is read)
    assert set(got) == {f"{PKG}.tasks.task", f"{PKG}.helpers.measure", f"{PKG}.helpers._inner",
                        f"{PKG}.tasks.task:METRICS", f"{PKG}.metrics.Row",
                        f"{PKG}.metrics.Row.scaled", f"{PKG}.metrics.Row.scaled:SCALE"}
    assert got[f"{PKG}.tasks.task:METRICS"] == "tuple('mpjpe_mm', 'angle_deg')"
    assert "Constant(value=2)" in got[f"{PKG}.helpers._inner"]


@pytest.mark.parametrize("module, old, new, changes", [
    ("helpers", "return x * 2", "return x * 3", True),     # a helper's helper
    ("metrics", "SCALE = 1000.0", "SCALE = 1.0", True),    # a constant a method reads
    ("metrics", '("mpjpe_mm", "angle_deg")', '("mpjpe_mm",)', True),
    ("metrics", "return [LABELS[m]", "return [LABELS.get(m)", False),  # the report's code
    ("metrics", '"MPJPE"', '"mean error"', False),          # the report's constant
])
def test_what_the_task_runs_changes_what_is_reached_and_nothing_else_does(
        fake, module, old, new, changes):
    write, load = fake
    before = _reached(load)
    write(module, textwrap.dedent(MODULES[module]).replace(old, new))
    after = _reached(load)
    assert (after != before) is changes


@pytest.mark.parametrize("old, new, changes", [
    ("+ OFFSET", "- OFFSET", True),                 # the decorator's wrapper
    ("OFFSET = 1", "OFFSET = 2", True),             # a default argument's value
    ("return x * by", "return x ** by", True),      # a partial's function
    ("by=2)", "by=3)", True),                       # a partial's argument
    ("return x - 3", "return x - 4", True),         # what a static method calls
    ("'''A decorated task.'''", "'''Another text.'''", False),  # a docstring
    ("def helper(x):", "def helper(x):  # a comment", False),
])
def test_decorators_defaults_partials_and_methods_are_followed(fake, old, new, changes):
    write, load = fake
    before = reach.reached([load("extra").decorated], package=PKG)
    assert f"{PKG}.helpers._inner" in before  # imported inside as a dotted name
    write("extra", textwrap.dedent(MODULES["extra"]).replace(old, new))
    after = reach.reached([load("extra").decorated], package=PKG)
    assert (after != before) is changes


@pytest.mark.parametrize("old, new", [
    ("return x + 10", "return x + 11"),     # an lru_cache helper a method's wrapper calls
    ("x * x", "x * x * x"),                 # a lambda in a dict literal
    ("return x * 2", "return x * 4"),       # reached through a dotted import, no alias
])
def test_caches_context_managers_lambdas_and_plain_imports_are_followed(fake, old, new):
    write, load = fake
    before = reach.reached([load("more").task], package=PKG)
    module = "helpers" if "x * 2" in old else "more"
    write(module, textwrap.dedent(MODULES[module]).replace(old, new))
    assert reach.reached([load("more").task], package=PKG) != before


def test_a_set_counts_by_its_members_not_their_order(fake):
    _, load = fake
    got = reach.reached([load("extra").decorated], package=PKG)
    assert got[f"{PKG}.extra.decorated:TAGS"] == "frozenset('a', 'b', 'c', 'd')"


def test_a_constant_neither_plain_nor_in_the_key_is_refused(fake):
    _, load = fake
    fn = load("tasks").uses_components
    with pytest.raises(reach.UnhashedConstant, match="COMPONENTS"):
        reach.reached([fn], package=PKG)
    got = reach.reached([fn], named_by_key=(f"{PKG}.tasks.COMPONENTS",), package=PKG)
    assert set(got) == {f"{PKG}.tasks.uses_components"}


def test_the_runner_hash_covers_the_helpers_the_benchmarks_tasks_call():
    code = common.runner_code()
    for name in ("benchmarks.accuracy.track_task", "benchmarks.ablation.ablation_task",
                 "benchmarks.robustness.track_variant", "benchmarks.robustness.arm_on_torso",
                 "benchmarks.accuracy.one_thread_in_workers",
                 "benchmarks.accuracy.track_task:METRICS",
                 "benchmarks.accuracy.track_task:CONFIGS"):
        assert name in code, name
    # the reports' code is not in it
    assert not any(n.split(".")[-1] in ("render", "summarize", "section") for n in code)
