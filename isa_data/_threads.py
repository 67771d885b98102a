"""Thread helpers: run nogil kernels on disjoint slabs, deterministic whatever the count."""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")


def default_threads() -> int:
    """Threads to use by default: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def resolve_threads(threads: int | None) -> int:
    """``threads`` validated, or the default when None."""
    if threads is None:
        return default_threads()
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads = {threads!r} is not valid; give a whole number >= 1.")
    return threads


def slabs(n: int, parts: int) -> list[tuple[int, int]]:
    """Split range(n) into at most ``parts`` contiguous (lo, hi) pieces of near-equal size."""
    parts = max(1, min(parts, n))
    edges = [round(i * n / parts) for i in range(parts + 1)]
    return [(edges[i], edges[i + 1]) for i in range(parts) if edges[i + 1] > edges[i]]


def map_slabs(
    func: Callable[[int, int], T], n: int, threads: int, parts: int | None = None
) -> list[T]:
    """``[func(lo, hi) for each slab]`` of range(n), computed on ``threads`` threads.

    The slabs are ``slabs(n, parts)`` (default: one per thread) and the results come
    back in slab order, so a caller that combines them in order gets the same answer
    for any thread count whenever ``parts`` does not depend on it.
    """
    pieces = slabs(n, threads if parts is None else parts)
    if threads == 1 or len(pieces) == 1:
        return [func(lo, hi) for lo, hi in pieces]
    with ThreadPoolExecutor(max_workers=min(threads, len(pieces))) as pool:
        return list(pool.map(lambda piece: func(*piece), pieces))


def run_slabs(func: Callable[[int, int], None], n: int, threads: int, per_thread: int = 4) -> None:
    """Call ``func(lo, hi)`` over slabs of range(n) on ``threads`` threads.

    More slabs than threads (``per_thread`` each) balance uneven work.
    """
    map_slabs(func, n, threads, threads * per_thread if threads > 1 else 1)
