"""Private helpers for VTK XML files with raw appended binary data (.vti, .vtu).

Layout (VTK file format, "appended raw"): after ``<AppendedData encoding="raw">`` and
an underscore, each array is a UInt64 header then its bytes. Uncompressed, the header
is the byte count. With ``compressor="vtkZLibDataCompressor"`` the header is
``[n_blocks, block_size, last_block_size, compressed_size_1, ..., compressed_size_n]``
followed by the zlib blocks. Blocks are compressed at zlib level 1 on a thread pool
(zlib releases the GIL), which is what makes compressed output fast.
"""

from __future__ import annotations

import os
import zlib
from concurrent.futures import ThreadPoolExecutor

import numpy as np

BLOCK = 1 << 20  # uncompressed bytes per zlib block
COMPRESSOR = "vtkZLibDataCompressor"

VTK_TYPES = {
    np.dtype("uint8"): "UInt8",
    np.dtype("int32"): "Int32",
    np.dtype("int64"): "Int64",
    np.dtype("float32"): "Float32",
    np.dtype("float64"): "Float64",
}
NUMPY_TYPES = {v: k for k, v in VTK_TYPES.items()}


def vtk_type(arr: np.ndarray) -> str:
    return VTK_TYPES[arr.dtype.newbyteorder("=")]


def encode(
    arrays: list[np.ndarray], compress: bool, level: int = 1
) -> tuple[list[int], list[bytes]]:
    """Appended-data pieces of ``arrays``: their offsets and the byte strings to write."""
    raws = [np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<")).tobytes() for a in arrays]
    offsets: list[int] = []
    pieces: list[bytes] = []
    pos = 0
    if not compress:
        for raw in raws:
            offsets.append(pos)
            pieces += [np.uint64(len(raw)).tobytes(), raw]
            pos += 8 + len(raw)
        return offsets, pieces
    jobs = []
    for raw in raws:
        view = memoryview(raw)
        jobs.append([view[i : i + BLOCK] for i in range(0, len(raw), BLOCK)] or [view[:0]])
    with ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
        done = [list(pool.map(lambda b: zlib.compress(b, level), blocks)) for blocks in jobs]
    for raw, blocks in zip(raws, done, strict=True):
        last = len(raw) - (len(blocks) - 1) * BLOCK
        header = np.array([len(blocks), BLOCK, last, *(len(b) for b in blocks)], dtype="<u8")
        offsets.append(pos)
        pieces.append(header.tobytes())
        pieces += blocks
        pos += header.nbytes + sum(len(b) for b in blocks)
    return offsets, pieces


def decode(raw: bytes, start: int, dtype: np.dtype, compressed: bool) -> np.ndarray:
    """One appended array beginning at byte ``start`` of the file."""
    dtype = np.dtype(dtype).newbyteorder("<")
    if not compressed:
        n = int(np.frombuffer(raw, "<u8", count=1, offset=start)[0])
        return np.frombuffer(raw, dtype, count=n // dtype.itemsize, offset=start + 8)
    n_blocks = int(np.frombuffer(raw, "<u8", count=1, offset=start)[0])
    header = np.frombuffer(raw, "<u8", count=3 + n_blocks, offset=start)
    pos = start + 8 * (3 + n_blocks)
    out = []
    for size in header[3:]:
        out.append(zlib.decompress(raw[pos : pos + int(size)]))
        pos += int(size)
    return np.frombuffer(b"".join(out), dtype)
