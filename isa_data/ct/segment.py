"""Segment grey values into void: binary stacks, a global Otsu threshold, or a given one.

Rules (documented for users in :func:`isa_data.ct.read_ct`):

- ``void_value=v``: the stack must be binary (at most two distinct values) and ``v``
  one of them; voxels equal to ``v`` are void.
- Nothing given: the stack is taken as binary only where that is unambiguous: exactly
  two values and they are {0, 255} or {0, 65535}, the two conventions of exported
  segmented images; the void is then the value on ``void_side`` (dark: 0). Stacks of
  {0, 1} or bool are *not* guessed, because two conventions clash there (image
  convention: dark 0 is pore; PoreSpy convention: True/1 is pore), so the user is asked.
- ``threshold="otsu"``: Otsu's threshold t of the histogram of the whole stack (or of
  the given region of interest); exact integer histograms for 8- and 16-bit data, 1024
  bins between min and max otherwise.
- ``threshold=t``: a given grey value.
- With a threshold, ``void_side="dark"`` makes void the voxels with value <= t;
  ``"bright"`` the voxels with value > t (Otsu's "foreground" convention).
- Non-finite grey values (NaN, +inf, -inf) have no side of a threshold: one +inf
  stretches Otsu's histogram so that every other voxel lands in its first bin (the
  whole stack void), and NaN <= t is false (NaN silently matter). Float stacks are
  scanned for them whatever the method, and refused unless ``nonfinite`` says what
  they are ("void" or "matter"); they are then left out of the histogram.

Both passes over the data work slab by slab in threads, so a lazy stack never has to
be in memory at once; the histogram and the comparison run in nogil kernels.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

__all__ = ["Segmentation", "ValueStats", "apply_segmentation", "plan_segmentation", "value_stats"]

_FLOAT_BINS = 1024
#: Binary conventions detected without being told: sorted pairs of values.
_DETECTED_BINARY = ((0, 255), (0, 65535))


_NONFINITE = ("void", "matter")


@dataclass(frozen=True)
class Segmentation:
    """How grey values became void, as recorded in the Dataset's attributes."""

    method: str  # "binary", "binary (detected)", "otsu" or "threshold"
    void_side: str
    threshold: float | None = None
    void_value: Any = None
    nonfinite: str | None = None  # what NaN and inf voxels are: "void", "matter"
    nonfinite_voxels: int = 0

    def attrs(self) -> dict[str, Any]:
        out: dict[str, Any] = {"segmentation": self.method}
        if self.nonfinite_voxels:
            out["nonfinite_voxels"] = int(self.nonfinite_voxels)
            out["nonfinite_as"] = str(self.nonfinite)
        if self.threshold is not None:
            out["segmentation_threshold"] = float(self.threshold)
            out["void_side"] = self.void_side
            rule = "<=" if self.void_side == "dark" else ">"
            out["segmentation_rule"] = f"void where grey value {rule} {self.threshold:g}"
        if self.void_value is not None:
            v = self.void_value
            out["void_value"] = int(v) if isinstance(v, bool | np.bool_) else float(v)
            out["segmentation_rule"] = f"void where grey value == {out['void_value']:g}"
        return out


@dataclass
class ValueStats:
    """What one pass over the grey values learned."""

    dtype: np.dtype
    values: np.ndarray | None  # distinct values if there are at most two, else None
    counts: np.ndarray  # histogram counts
    centres: np.ndarray  # histogram bin centres
    upper_edges: np.ndarray  # value at or below which a bin's voxels lie
    vmin: float
    vmax: float
    nonfinite: int = 0  # NaN and inf voxels inside the region (left out of the rest)


# --------------------------------------------------------------------------- kernels


@njit(nogil=True, cache=True)
def _hist_int(a, region, offset, out):  # pragma: no cover - compiled
    nz, ny, nx = a.shape
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if region[j, i]:
                    out[np.int64(a[k, j, i]) + offset] += 1


@njit(nogil=True, cache=True)
def _minmax_distinct(a, region, out_minmax, distinct):  # pragma: no cover - compiled
    """Min, max, count of non-finite values and up to three distinct finite values;
    returns the number of distinct values found (<= 3). Non-finite values are skipped."""
    nz, ny, nx = a.shape
    nd = 0
    lo = np.inf
    hi = -np.inf
    nan = 0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if not region[j, i]:
                    continue
                v = np.float64(a[k, j, i])
                if not np.isfinite(v):
                    nan += 1
                    continue
                lo = min(lo, v)
                hi = max(hi, v)
                if nd < 3:
                    seen = False
                    for m in range(nd):
                        if distinct[m] == v:
                            seen = True
                    if not seen:
                        distinct[nd] = v
                        nd += 1
    out_minmax[0] = lo
    out_minmax[1] = hi
    out_minmax[2] = nan
    return nd


@njit(nogil=True, cache=True)
def _nonfinite(a, region):  # pragma: no cover - compiled
    """Number of NaN and inf values inside the 2-d ``region`` (one read of the slab)."""
    nz, ny, nx = a.shape
    n = 0
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if region[j, i] and not np.isfinite(a[k, j, i]):
                    n += 1
    return n


@njit(nogil=True, cache=True)
def _hist_float(a, region, lo, width, out):  # pragma: no cover - compiled
    nz, ny, nx = a.shape
    nb = out.shape[0]
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                if region[j, i]:
                    v = np.float64(a[k, j, i])
                    if not np.isfinite(v):
                        continue
                    b = int((v - lo) / width)
                    out[min(max(b, 0), nb - 1)] += 1


# --------------------------------------------------------------------------- slabs


def slab_length(data: Any) -> int:
    """Slices per slab: about 32 MiB of grey values, at least one slice."""
    from .readers import SLAB_BYTES

    per = int(np.prod(data.shape[1:])) * np.dtype(data.dtype).itemsize
    return int(max(1, SLAB_BYTES // max(per, 1)))


def _slabs(nz: int, step: int) -> Iterator[tuple[int, int]]:
    for z0 in range(0, nz, step):
        yield z0, min(z0 + step, nz)


def read_slab(data: Any, z0: int, z1: int) -> np.ndarray:
    """Grey values of slices z0:z1 as numpy (computing a dask slab in this thread)."""
    part = data[z0:z1]
    if hasattr(part, "compute"):
        part = part.compute(scheduler="synchronous")
    part = np.asarray(part)
    if part.dtype == np.bool_:
        part = part.view(np.uint8)
    return part


def _workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


def _map_slabs(data: Any, fn: Callable[[int, int, np.ndarray], Any]) -> list[Any]:
    step = slab_length(data)
    jobs = list(_slabs(data.shape[0], step))

    def run(job: tuple[int, int]) -> Any:
        z0, z1 = job
        return fn(z0, z1, read_slab(data, z0, z1))

    if len(jobs) == 1 or _workers() == 1:
        return [run(j) for j in jobs]
    with ThreadPoolExecutor(_workers()) as pool:
        return list(pool.map(run, jobs))


# --------------------------------------------------------------------------- passes


def _refuse_nonfinite(count: int, nonfinite: str | None) -> None:
    if count and nonfinite is None:
        raise ValueError(
            f"the stack holds {count:,} non-finite grey values (NaN or inf) inside the "
            "region, which no threshold can place; say what they are with "
            "nonfinite='void' or 'matter' (CLI --nonfinite), or replace them first."
        )


def value_stats(data: Any, region: np.ndarray, *, nonfinite: str | None = None) -> ValueStats:
    """One pass (two for non-8/16-bit data) over the values inside a 2-d ``region``.

    Non-finite values of float data are counted and left out of the statistics; they
    are refused (ValueError) unless ``nonfinite`` says what they are.
    """
    dtype = np.dtype(data.dtype)
    region = np.ascontiguousarray(region, dtype=np.bool_)
    if dtype == np.bool_ or (dtype.kind in "iu" and dtype.itemsize <= 2):
        if dtype == np.bool_:
            lo, n = 0, 2
        else:
            info = np.iinfo(dtype)
            lo, n = int(info.min), int(info.max) - int(info.min) + 1

        def hist(_z0: int, _z1: int, slab: np.ndarray) -> np.ndarray:
            out = np.zeros(n, dtype=np.int64)
            _hist_int(np.ascontiguousarray(slab), region, -lo, out)
            return out

        counts = np.sum(_map_slabs(data, hist), axis=0)
        nonzero = np.flatnonzero(counts)
        if nonzero.size == 0:
            raise ValueError("the region of interest holds no voxel; check roi and trim.")
        first, last = int(nonzero[0]), int(nonzero[-1])
        counts = counts[first:last + 1]
        centres = np.arange(first, last + 1, dtype=np.float64) + lo
        values = centres[counts > 0] if np.count_nonzero(counts) <= 2 else None
        return ValueStats(dtype, values, counts, centres, centres, centres[0], centres[-1])

    def scan(_z0: int, _z1: int, slab: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        mm = np.zeros(3)
        distinct = np.zeros(3)
        nd = _minmax_distinct(np.ascontiguousarray(slab), region, mm, distinct)
        return mm, distinct[:nd], nd

    parts = _map_slabs(data, scan)
    n_bad = int(sum(p[0][2] for p in parts))
    _refuse_nonfinite(n_bad, nonfinite)
    vmin = min(float(p[0][0]) for p in parts)
    vmax = max(float(p[0][1]) for p in parts)
    if not math.isfinite(vmin):
        what = "only non-finite values" if n_bad else "no voxel"
        raise ValueError(f"the region of interest holds {what}; check roi and trim.")
    distinct = np.unique(np.concatenate([p[1] for p in parts]))
    values = distinct if distinct.size <= 2 else None
    width = (vmax - vmin) / _FLOAT_BINS if vmax > vmin else 1.0

    def fhist(_z0: int, _z1: int, slab: np.ndarray) -> np.ndarray:
        out = np.zeros(_FLOAT_BINS, dtype=np.int64)
        _hist_float(np.ascontiguousarray(slab), region, vmin, width, out)
        return out

    counts = np.sum(_map_slabs(data, fhist), axis=0)
    edges = vmin + width * np.arange(_FLOAT_BINS + 1)
    edges[-1] = vmax
    centres = 0.5 * (edges[:-1] + edges[1:])
    return ValueStats(dtype, values, counts, centres, edges[1:], vmin, vmax, n_bad)


def count_nonfinite(data: Any, region: np.ndarray) -> int:
    """NaN and inf voxels inside ``region`` (0 for integer and bool data); one pass."""
    if np.dtype(data.dtype).kind != "f":
        return 0
    region = np.ascontiguousarray(region, dtype=np.bool_)

    def scan(_z0: int, _z1: int, slab: np.ndarray) -> int:
        return int(_nonfinite(np.ascontiguousarray(slab), region))

    return int(sum(_map_slabs(data, scan)))


def _otsu(stats: ValueStats) -> float:
    from skimage.filters import threshold_otsu

    keep = stats.counts > 0
    if np.count_nonzero(keep) < 2:
        raise ValueError(
            f"the stack has one grey value only ({stats.vmin:g}) inside the region of "
            "interest, so no threshold can separate void from matter."
        )
    centre = float(threshold_otsu(hist=(stats.counts[keep], stats.centres[keep])))
    idx = int(np.flatnonzero(stats.centres == centre)[0])
    # Otsu puts a bin's voxels at or below its centre on the dark side; for binned float
    # data, the bin's upper edge keeps all of that bin's voxels on the same side.
    return float(stats.upper_edges[idx])


def plan_segmentation(
    data: Any,
    region: np.ndarray,
    *,
    void_value: Any = None,
    threshold: Any = None,
    void_side: str = "dark",
    nonfinite: str | None = None,
) -> Segmentation:
    """Decide how to segment (reading the data once if needed) without segmenting yet.

    Float data are always scanned for NaN and inf: refused unless ``nonfinite``
    ("void" or "matter") says what they are.
    """
    if void_side not in ("dark", "bright"):
        raise ValueError(f"void_side = {void_side!r} is not allowed; use 'dark' or 'bright'.")
    if nonfinite is not None and nonfinite not in _NONFINITE:
        raise ValueError(
            f"nonfinite = {nonfinite!r} is not allowed; use 'void' or 'matter' (what NaN "
            "and inf voxels are)."
        )
    seg = _plan(data, region, void_value, threshold, void_side, nonfinite)
    bad = seg.nonfinite_voxels
    if seg.method == "threshold":  # no statistics were taken: scan for them now
        bad = count_nonfinite(data, region)
        _refuse_nonfinite(bad, nonfinite)
    return dataclasses.replace(seg, nonfinite=nonfinite, nonfinite_voxels=bad)


def _plan(data: Any, region: np.ndarray, void_value: Any, threshold: Any, void_side: str,
          nonfinite: str | None) -> Segmentation:
    if void_value is not None and threshold is not None:
        raise ValueError(
            "give either void_value (binary stacks) or threshold (grey stacks), not both."
        )
    if threshold is not None and not (isinstance(threshold, str) and threshold == "otsu"):
        try:
            t = float(threshold)
        except (TypeError, ValueError):
            raise ValueError(
                f"threshold = {threshold!r} is not allowed; use 'otsu' or a grey value."
            ) from None
        if not math.isfinite(t):
            raise ValueError(f"threshold = {threshold!r} must be a finite grey value.")
        return Segmentation("threshold", void_side, threshold=t)
    stats = value_stats(data, region, nonfinite=nonfinite)
    bad = stats.nonfinite
    if threshold == "otsu":
        return Segmentation("otsu", void_side, threshold=_otsu(stats), nonfinite_voxels=bad)
    shown = "many" if stats.values is None else ", ".join(f"{v:g}" for v in stats.values)
    if void_value is not None:
        if stats.values is None:
            raise ValueError(
                f"void_value = {void_value!r} says the stack is binary, but it holds more than "
                f"two grey values ({stats.vmin:g} to {stats.vmax:g}); segment it with "
                "threshold='otsu' or a grey value instead."
            )
        if float(void_value) not in {float(v) for v in stats.values}:
            raise ValueError(
                f"void_value = {void_value!r} occurs nowhere in the stack (its values: "
                f"{shown}); pass one of them."
            )
        return Segmentation("binary", void_side, void_value=void_value, nonfinite_voxels=bad)
    if stats.values is not None and stats.values.size == 2:
        pair = (float(stats.values[0]), float(stats.values[1]))
        if pair in _DETECTED_BINARY and stats.dtype.kind in "iu":
            v = pair[0] if void_side == "dark" else pair[1]
            return Segmentation("binary (detected)", void_side, void_value=int(v),
                                nonfinite_voxels=bad)
    raise ValueError(
        f"cannot tell how to segment this stack (grey values: {shown}, {stats.vmin:g} to "
        f"{stats.vmax:g}): pass void_value=... for a binary stack (which value is void), or "
        "threshold='otsu' or a grey value for a grey stack (CLI: --void-value / --threshold). "
        "Binary stacks are recognised alone only for the values {0, 255} and {0, 65535}."
    )


def _native_threshold(dtype: np.dtype, t: float) -> Any:
    """The threshold in the data's own type, so that comparing needs no float cast.

    For integers, value <= t is value <= floor(t) (and value > t is value > floor(t)),
    exactly; comparing uint8 with uint8 is about 20 times faster than with a float.
    Returns True/False when every value lies at or below / above t.
    """
    if dtype.kind not in "iu":
        return t
    info = np.iinfo(dtype)
    f = math.floor(t)
    if f < info.min:
        return False
    if f >= info.max:
        return True
    return dtype.type(f)


def apply_segmentation(data: Any, seg: Segmentation, region: np.ndarray) -> np.ndarray:
    """The void field (bool numpy array of ``data``'s shape), false outside ``region``."""
    void = np.empty(data.shape, dtype=np.bool_)
    region = np.asarray(region, dtype=np.bool_)

    def fill(z0: int, z1: int, slab: np.ndarray) -> None:
        out = void[z0:z1]
        if seg.void_value is not None:
            v = seg.void_value
            np.equal(slab, int(v) if isinstance(v, bool | np.bool_) else v, out=out)
        else:
            t = _native_threshold(slab.dtype, float(seg.threshold))
            if isinstance(t, bool):  # threshold outside the dtype's range
                out[...] = t if seg.void_side == "dark" else not t
            elif seg.void_side == "dark":
                np.less_equal(slab, t, out=out)
            else:
                np.greater(slab, t, out=out)
        if seg.nonfinite_voxels and slab.dtype.kind == "f":
            out[~np.isfinite(slab)] = seg.nonfinite == "void"
        out &= region

    _map_slabs(data, fill)
    return void
