"""Hostile inputs of issue 12 (items 5, 6, 7, 12, 13, 14): each case once, under a time limit.

Every case here failed before its fix (an endless run, a raw traceback, a silent wrong
answer); the time limits make sure that none of them can come back as a hang.
"""

from __future__ import annotations

import numpy as np
import pytest

from isa_data import ISAParams

# --------------------------------------------------------------------------- item 12


@pytest.mark.timeout(30)
def test_radial_profile_of_a_disc_has_no_annulus_outside_it():
    # 100 mm disc at eps 0.4: 16 grid points lie exactly on r = 50 mm (e.g. (0, 50),
    # (30, 40)); they used to form an annulus of their own centred at 51 mm.
    from isa_data.analysis import radial_air_voids
    from isa_data.generator.sampling import grid_axes, section_mask

    params = ISAParams(diameter=100, height=2, eps=0.4)
    _, y, x = grid_axes(params)
    disc = section_mask(params, y, x)
    on_rim = np.isclose(np.hypot(y[:, None], x[None, :]), 50.0, rtol=0, atol=1e-9) & disc
    assert on_rim.sum() == 16
    mask = disc[None]
    void = np.zeros_like(mask)
    void[0][on_rim] = True  # the rim points are void: an annulus of them would read 100 %
    prof = radial_air_voids(void, mask, (0.4, 0.4, 0.4), bin_width=2.0)
    assert prof.radius.tolist() == [2.0 * k + 1.0 for k in range(25)]
    assert prof.radius.max() < 50.0
    # The rim points are in the last annulus (48 <= r <= 50), with its other points.
    last = prof.sample_points[0, -1]
    r = np.hypot(y[:, None], x[None, :])
    assert last == np.count_nonzero(disc & (r >= 48.0 - 1e-9))
    assert prof.void_points[0, -1] == 16
    assert prof.sample_points.sum() == disc.sum()


@pytest.mark.timeout(30)
def test_radial_profile_keeps_half_open_annuli_inside():
    # Points exactly on an inner edge still start the next annulus (k w <= r < (k+1) w).
    from isa_data.analysis import radial_air_voids

    mask = np.ones((1, 1, 7), bool)
    void = np.zeros_like(mask)
    prof = radial_air_voids(void, mask, (1.0, 1.0, 1.0), bin_width=1.0, centre=(0.0, 0.0))
    # r = 0..6: annuli [0,1) ... [5,6], the point at r = 6 closes the last one.
    assert prof.sample_points[0].tolist() == [1, 1, 1, 1, 1, 2]


# --------------------------------------------------------------------------- item 14


def _vacuous_asserts(source: str) -> list[tuple[int, str]]:
    """Statements of a test module that look like checks but can never fail."""
    import ast

    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Assert):
            if isinstance(node.test, ast.Tuple | ast.List | ast.Set | ast.Dict | ast.JoinedStr):
                found.append((node.lineno, "assert of a literal (always true)"))
            elif isinstance(node.test, ast.Constant) and node.test.value:
                found.append((node.lineno, "assert of a true constant"))
            elif isinstance(node.msg, ast.Compare):
                # `assert a, b == c`: the comparison is only the message.
                found.append((node.lineno, "comparison in the assert's message"))
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Compare):
            found.append((node.lineno, "comparison without assert"))
        elif isinstance(node, ast.FunctionDef) and node.name.startswith("test_"):
            body = ast.unparse(node)
            checks = ("assert", "pytest.raises", "pytest.warns", "pytest.fail", "check_")
            if not any(c in body for c in checks):
                found.append((node.lineno, f"{node.name} checks nothing"))
    return sorted(found)


@pytest.mark.timeout(30)
def test_the_detector_of_vacuous_asserts_finds_each_kind():
    src = (
        "def test_a(ds):\n    assert ds.sizes['z'], ds.sizes['y'] == (1, 2)\n"
        "def test_b(x):\n    assert (x, 1)\n"
        "def test_c(x):\n    x == 3\n"
        "def test_d(x):\n    print(x)\n"
        "def test_e(x):\n    assert x == 3, 'x'\n"
    )
    # test_c (line 5) both compares without assert and checks nothing.
    assert [line for line, _ in _vacuous_asserts(src)] == [2, 4, 5, 6, 7]


@pytest.mark.timeout(60)
def test_no_test_module_holds_an_assert_that_cannot_fail():
    from pathlib import Path

    here = Path(__file__).parent
    bad = [
        f"{path.relative_to(here)}:{line}: {what}"
        for path in sorted(here.rglob("*.py"))
        for line, what in _vacuous_asserts(path.read_text())
    ]
    assert bad == []
