"""Shared test fixtures."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # tests/reference.py

from isa_data import ISAParams

#: The project root's sibling folder with the shared test data (../shared).
SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"shared test data not found at {SHARED} (expected ../shared beside the repo)")
    return SHARED


@pytest.fixture(scope="session")
def small_params() -> ISAParams:
    """A sample small enough for unit tests (about 0.1 s)."""
    return ISAParams(diameter=16, height=6, eps=0.4)


@pytest.fixture
def odd_batches(monkeypatch):
    """``odd_batches(module)``: the module's ``run_generations`` draws batches of 1 to
    5,000 candidates at random, unrelated to the seeds still wanted."""
    import numpy as np

    def install(module) -> None:
        real = module.run_generations
        sizes = np.random.default_rng(0)

        def run(*args, **kw):
            kw["batch_size"] = lambda missing, vr, accept: int(sizes.integers(1, 5000))
            return real(*args, **kw)

        monkeypatch.setattr(module, "run_generations", run)

    return install
