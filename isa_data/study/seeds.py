"""Random streams of study members: one numpy SeedSequence per position in the sweep.

A member's stream is ``SeedSequence(root_seed, spawn_key=index)`` where ``index`` is its
position in each sweep list followed by its realization. It depends on nothing else, so
any member regenerates alone, on any worker, in any order, bit-identical. Calibration
probes draw from a separate branch (spawn keys starting with :data:`CALIBRATION_BRANCH`,
a number no sweep position reaches) so that they never reuse a member's stream.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["CALIBRATION_BRANCH", "calibration_seed", "member_seed", "seed_attrs", "seed_from_attrs"]

#: First spawn-key entry of calibration streams (sweep positions are far smaller).
CALIBRATION_BRANCH = 2**31 - 1


def member_seed(root_seed: int, index: Sequence[int]) -> np.random.SeedSequence:
    """The random stream of the member at ``index`` (sweep positions, then realization).

    Examples
    --------
    >>> s = member_seed(7, (1, 0, 3))
    >>> s.entropy, s.spawn_key
    (7, (1, 0, 3))
    >>> member_seed(7, (1, 0, 3)).generate_state(2).tolist() == s.generate_state(2).tolist()
    True
    """
    if isinstance(root_seed, bool) or int(root_seed) != root_seed or root_seed < 0:
        raise ValueError(f"root seed {root_seed!r} must be a whole number >= 0.")
    key = tuple(int(i) for i in index)
    if any(i < 0 for i in key):
        raise ValueError(f"spawn key {key} must hold numbers >= 0.")
    return np.random.SeedSequence(int(root_seed), spawn_key=key)


def calibration_seed(root_seed: int, probe: int, realization: int) -> np.random.SeedSequence:
    """Stream of calibration probe ``probe`` (a running number), realization ``realization``."""
    return member_seed(root_seed, (CALIBRATION_BRANCH, probe, realization))


def seed_attrs(seed: np.random.SeedSequence) -> dict[str, Any]:
    """NetCDF attributes recording a stream: entropy and spawn key."""
    return {
        "study_seed_entropy": str(seed.entropy),  # may exceed 64 bits in general
        "study_seed_spawn_key": np.asarray(seed.spawn_key, dtype=np.int64),
    }


def seed_from_attrs(attrs: Mapping[str, Any]) -> np.random.SeedSequence:
    """Rebuild the stream recorded by :func:`seed_attrs`."""
    try:
        entropy = int(attrs["study_seed_entropy"])
        key = np.atleast_1d(np.asarray(attrs["study_seed_spawn_key"])).tolist()
    except KeyError as exc:
        raise ValueError(f"these attributes record no study seed (missing {exc}).") from None
    return np.random.SeedSequence(entropy, spawn_key=tuple(int(k) for k in key))
