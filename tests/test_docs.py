"""Documentation checks: every command and option has help, the README says how to start."""

from __future__ import annotations

import re
from pathlib import Path

import click
import pytest

from taichitrack.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
COMMANDS = sorted(main.commands)


def test_the_group_has_help():
    assert main.help and main.help.strip()


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_has_help(name):
    command = main.commands[name]
    assert command.help and command.help.strip(), f"command {name!r} has no help text"
    assert command.get_short_help_str().strip()


@pytest.mark.parametrize("name", COMMANDS)
def test_every_option_has_help(name):
    for param in main.commands[name].params:
        if isinstance(param, click.Option):
            assert param.help and param.help.strip(), \
                f"option {param.opts[0]} of {name!r} has no help text"


def test_makefile_has_demo_and_test_targets():
    text = (ROOT / "Makefile").read_text()
    for target in ("demo", "test"):
        assert re.search(rf"^{target}:", text, re.MULTILINE), target


def readme() -> str:
    if not README.is_file():
        pytest.skip("README.md is not written yet")
    return README.read_text(encoding="utf-8")


@pytest.mark.parametrize("target", ["make demo", "make test"])
def test_readme_says_how_to_run(target):
    assert target in readme()


@pytest.mark.parametrize("name", COMMANDS)
def test_readme_or_docs_mention_every_command(name):
    texts = [readme()] + [p.read_text(encoding="utf-8") for p in sorted(ROOT.glob("docs/*.md"))]
    assert any(f"taichitrack {name}" in t for t in texts), \
        f"`taichitrack {name}` is documented neither in README.md nor in docs/"
