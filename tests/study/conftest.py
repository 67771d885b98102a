"""Fixtures of the study tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # study_helpers, standin

from study_helpers import tiny_study_text, write_study


@pytest.fixture
def tiny_study(tmp_path: Path) -> Path:
    """A real (generate + analyse) tiny study file: 2 mu values x 2 realizations."""
    return write_study(tmp_path, tiny_study_text())
