"""The project's own promises: README's commands are what CI runs; docs examples run."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

import isa_data

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    blocks = text.split("```bash\n")[1:3]
    return [b.split("\n```")[0].strip() for b in blocks]


def test_readme_starts_with_the_two_commands():
    run, test = _readme_commands()
    assert "pip install ." in run and "isa-data" in run
    assert 'pip install ".[test]"' in test and "pytest" in test


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    assert _readme_commands()[1] in ci


MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(isa_data.__path__, "isa_data.")
    if not m.name.startswith("isa_data.cli") and m.name != "isa_data.__main__"
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
