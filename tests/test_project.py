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


def _top_level_names() -> set[str]:
    """Names isa_data/__init__.py defines (its API), not its submodules."""
    subs = {m.name for m in pkgutil.iter_modules(isa_data.__path__)}
    return set(isa_data.__all__) - subs


@pytest.mark.parametrize("path", sorted((ROOT / "isa_data").glob("*/**/*.py")),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_upward_import_of_the_package_top_level(path):
    """Subpackages import what they need from its module, never from isa_data itself."""
    import ast

    depth = len(path.relative_to(ROOT / "isa_data").parts) - 1  # 1: isa_data/sub/x.py
    api = _top_level_names()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            assert all(a.name != "isa_data" for a in node.names), f"{path}:{node.lineno}"
        elif isinstance(node, ast.ImportFrom):
            top = (node.level == 0 and node.module == "isa_data") or (
                node.level == depth + 1 and node.module is None)
            if top:
                bad = {a.name for a in node.names} & api
                assert not bad, f"{path}:{node.lineno} imports {bad} from the package top level"


#: Modules whose import costs tenths of a second each; start-up must not need them.
HEAVY = ("xarray", "numba", "scipy", "matplotlib", "dask", "distributed", "netCDF4", "skimage")


@pytest.mark.parametrize(
    "code",
    [
        "import isa_data",
        "import isa_data.cli as c; c.build_parser()",
        "import isa_data.cli as c, contextlib, io\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "    c.main(['--help'])",
        "import isa_data; isa_data.ISAParams(eps=0.5)",
    ],
    ids=["import", "parser", "help", "params"],
)
def test_start_up_loads_no_heavy_module(code):
    import subprocess
    import sys

    probe = f"{code}\nimport sys\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == "", f"start-up imported {out.stdout.strip()}"


def test_lazy_top_level_names_resolve_to_their_modules():
    from isa_data import analysis, generator, io, params, study

    assert isa_data.generate is generator.generate
    assert isa_data.analyse is analysis.analyse
    assert isa_data.open_sample is io.open_sample
    assert isa_data.ISAParams is params.ISAParams
    assert isa_data.open_study is study.open_study
    assert set(isa_data.__all__) <= set(dir(isa_data))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        isa_data.nope  # noqa: B018
