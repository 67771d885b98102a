"""Helpers of the study tests: tiny study files and member comparison."""

from __future__ import annotations

from pathlib import Path

import xarray as xr

TINY_FIXED = "diameter = 12.0\nheight = 4.0\neps = 0.4\n"


def write_study(folder: Path, body: str, name: str = "s.toml") -> Path:
    path = folder / name
    path.write_text(body)
    return path


def tiny_study_text(output: str = "out", realizations: int = 2) -> str:
    """A real (generate + analyse) tiny study: 2 mu values x ``realizations``."""
    return (
        f'[study]\nseed = 11\nrealizations = {realizations}\noutput = "{output}"\n'
        f"[fixed]\n{TINY_FIXED}target_pvr = 0.4\n[sweep]\nmu = [0.5, 0.8]\n"
    )


def assert_same_member(a: Path, b: Path) -> None:
    from isa_data.io import open_sample

    xr.testing.assert_identical(open_sample(a), open_sample(b))
