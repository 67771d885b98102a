"""Write and print the grid-dependence table and figure of a run grid study.

Until ``isa-data study figures`` calls :mod:`isa_data.study.figures_grid` itself, this
writes ``table_grid_dependence.md/.csv`` and ``grid_dependence.png`` into the study's
``figures`` folder and prints the table.

Usage::

    PYTHONPATH=. python benchmarks/grid_dependence.py studies/grid_spacing.toml
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from isa_data.study import load_study  # noqa: E402
from isa_data.study.figures import _write_table  # noqa: E402
from isa_data.study.figures_grid import fig_grid_dependence, table_grid_dependence  # noqa: E402


def main() -> int:
    study = load_study(sys.argv[1])
    out = study.output / "figures"
    out.mkdir(parents=True, exist_ok=True)
    rows = table_grid_dependence(None, None, study)
    _write_table(rows, out / "table_grid_dependence",
                 "Every measure at each grid step (same stacks)")
    fig_grid_dependence(None, None, study).savefig(out / "grid_dependence.png", dpi=120)
    print((out / "table_grid_dependence.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
