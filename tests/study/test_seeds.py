"""Member streams: SeedSequence(root, spawn_key = sweep position + realization)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from study_helpers import TINY_FIXED, write_study

from isa_data.study import load_study
from isa_data.study.seeds import (
    CALIBRATION_BRANCH,
    calibration_seed,
    member_seed,
    seed_attrs,
    seed_from_attrs,
)


def test_member_seed_is_the_spawn_key_of_the_index() -> None:
    s = member_seed(42, (1, 2, 3))
    assert s.entropy == 42 and s.spawn_key == (1, 2, 3)
    # The same stream as spawning children by hand, level by level... by definition of
    # numpy's spawn keys: child k of SeedSequence(42) has spawn_key (k,).
    assert member_seed(42, (4,)).generate_state(4).tolist() == (
        np.random.SeedSequence(42).spawn(5)[4].generate_state(4).tolist()
    )


def test_streams_differ_between_members_and_from_calibration() -> None:
    states = {
        tuple(member_seed(1, idx).generate_state(2).tolist())
        for idx in [(0, 0), (0, 1), (1, 0), (1, 1)]
    }
    assert len(states) == 4
    c = calibration_seed(1, 3000, 0)
    assert c.spawn_key[0] == CALIBRATION_BRANCH
    assert tuple(c.generate_state(2).tolist()) not in states


def test_seed_attrs_round_trip() -> None:
    s = member_seed(2**70 + 3, (5, 0, 9))
    back = seed_from_attrs(seed_attrs(s))
    assert back.entropy == s.entropy and back.spawn_key == s.spawn_key


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_bad_root_seed(bad: object) -> None:
    with pytest.raises(ValueError, match="root seed"):
        member_seed(bad, (0,))  # type: ignore[arg-type]


def test_same_samples_across_shares_streams(tmp_path: Path) -> None:
    s = load_study(write_study(
        tmp_path,
        "[study]\nseed = 1\nrealizations = 2\nsame_samples_across = [\"eps\"]\n"
        "[fixed]\ndiameter = 12.0\nheight = 4.0\n[sweep]\neps = [0.4, 0.5]\nmu = [0.5, 0.8]\n",
    ))
    keys = {m.index: s.seed_key(m) for m in s.members()}
    assert keys[(0, 1, 1)] == keys[(1, 1, 1)] == (0, 1, 1)
    assert keys[(0, 0, 1)] != keys[(0, 1, 1)]
    plain = load_study(write_study(tmp_path, f"[study]\nseed = 1\n[fixed]\n{TINY_FIXED}", "p.toml"))
    assert all(plain.seed_key(m) == m.index for m in plain.members())
