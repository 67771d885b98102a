"""Damage to files on disk, for the tests that check it is found."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np


def flip_in_compressed_chunk(path: Path, values: np.ndarray, nbytes: int) -> None:
    """Flip ``nbytes`` bytes in the middle of the compressed chunk holding ``values`` (a
    whole chunk), found by compressing it as HDF5's deflate filter does: zlib at the
    default level 4, no shuffle for a byte-wide field."""
    blob = zlib.compress(np.ascontiguousarray(values).view(np.uint8), 4)
    data = bytearray(path.read_bytes())
    pos = data.find(blob)
    assert pos > 0, "the chunk is not where the test expects it"
    for k in range(pos + len(blob) // 2, pos + len(blob) // 2 + nbytes):
        data[k] ^= 1
    path.write_bytes(bytes(data))
