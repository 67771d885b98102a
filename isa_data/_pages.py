"""Keep numpy from asking for transparent huge pages while a large packing runs (private).

numpy advises the kernel to back every large array with 2 MB huge pages (``madvise``,
on Linux). A direct 3D packing allocates, fills and frees hundreds of large arrays (the
pools of candidates, the snapshots, their scratch), and the first touch of a huge page
zeroes all of it, a fault of tens of microseconds on this project's 2-core virtual
machine: a 50 mm cube spent 2.2 to 3.3 s of kernel time in them (``ru_stime``), 0.6 to
0.7 s without, and took 10.2 to 11.7 s against 12.6 to 13.9 s of wall time, alternating
(the same spheres). :func:`without_huge_pages` turns the advice off for as long as any
caller is inside it (threads may nest and overlap) and then restores what it was; other
code running meanwhile allocates without the advice too, which changes only its speed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["without_huge_pages"]

_lock = threading.Lock()
_depth = 0
_before = True


def _switch() -> Callable[[bool], bool] | None:
    """numpy's ``_set_madvise_hugepage`` (returns the previous setting), if it has one."""
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:
        try:
            from numpy.core.multiarray import _set_madvise_hugepage
        except ImportError:
            return None
    return _set_madvise_hugepage


@contextmanager
def without_huge_pages() -> Iterator[None]:
    """Allocate numpy arrays without the huge-page advice inside this block.

    Examples
    --------
    >>> with without_huge_pages():
    ...     pass
    """
    global _depth, _before
    switch = _switch()
    if switch is None:
        yield
        return
    with _lock:
        if _depth == 0:
            _before = switch(False)
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                switch(_before)
