"""Shared plumbing of the analyses: input checks and threads over z slabs.

Every analysis takes the same three things: a boolean ``void`` field, a boolean
``mask`` of the sample (true where a grid point belongs to the sample) and the grid
``spacing`` (dz, dy, dx) in mm, which may differ per axis. Nothing here assumes the
field came from the ISA generator, so CT stacks go through the same code.

Kernels are numba functions compiled with ``nogil=True``; parallelism is plain Python
threads, each running one kernel call on a contiguous slab of z planes (never numba
``parallel=True``, whose threading layer aborts when called from several threads).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np
from numba import njit

from .._threads import map_slabs
from .._threads import resolve_threads as n_threads

T = TypeVar("T")


def check_field(
    void: np.ndarray, mask: np.ndarray, spacing: Sequence[float] | None = None
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """Validate a void field, its mask and spacing; return them as kernels want them.

    Returns ``void`` and ``mask`` as uint8 views and the spacing as floats. A mask that
    is constant along z as a broadcast view (stride 0 along z, as the generator and
    the CT importer make it) comes back as its one plane, shape ``(1, ny, nx)``: the
    kernels read plane ``z * zs`` with ``zs = 0`` for such a prism (see
    :func:`mask_plane_step`), so the mask is never materialised to the field's size.
    """
    void = np.asarray(void)
    mask = np.asarray(mask)
    if void.dtype != bool or mask.dtype != bool:
        raise ValueError(
            f"void and mask must be boolean arrays; got {void.dtype} and {mask.dtype}. "
            "Threshold a grey-value stack first (e.g. void = image < level)."
        )
    if void.ndim != 3 or void.shape != mask.shape:
        raise ValueError(
            f"void and mask must be 3-d arrays (z, y, x) of one shape; "
            f"got {void.shape} and {mask.shape}."
        )
    if spacing is None:
        spacing = (1.0, 1.0, 1.0)
    sp = tuple(float(s) for s in spacing)
    if len(sp) != 3 or not all(np.isfinite(s) and s > 0 for s in sp):
        raise ValueError(
            f"spacing must be three positive grid steps (dz, dy, dx) in mm; got {spacing!r}."
        )
    same = void is mask
    m = _mask_planes(mask)
    v = m if same and m.shape[0] != void.shape[0] else np.ascontiguousarray(void).view(np.uint8)
    return v, m, (sp[0], sp[1], sp[2])


def _mask_planes(mask: np.ndarray) -> np.ndarray:
    """The mask as a contiguous uint8 array: its one plane if it is a z-broadcast view."""
    if mask.shape[0] > 1 and mask.strides[0] == 0:
        return np.ascontiguousarray(mask[:1]).view(np.uint8)
    return np.ascontiguousarray(mask).view(np.uint8)


@njit(nogil=True, cache=True, inline="always")
def mask_plane_step(mask):  # pragma: no cover - compiled
    """In kernels: 1 if ``mask`` has all planes, 0 if it is one plane for all z."""
    return 0 if mask.shape[0] == 1 else 1


def over_slabs(fn: Callable[[int, int], T], nz: int, threads: int | None) -> list[T]:
    """Run ``fn(z0, z1)`` on one slab per thread; results in slab order."""
    return map_slabs(fn, nz, n_threads(threads))


@njit(nogil=True, cache=True)
def _void_outside_mask(void, mask):  # pragma: no cover - compiled
    nz, ny, nx = void.shape
    zs = mask_plane_step(mask)
    for z in range(nz):
        for y in range(ny):
            for x in range(nx):
                if void[z, y, x] and not mask[z * zs, y, x]:
                    return True
    return False


def void_in_mask(void: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``void & mask`` as bool, copying only if some void point lies outside the mask.

    ``void`` and ``mask`` as returned by :func:`check_field` (the mask may be one plane).
    """
    if _void_outside_mask(void, mask):
        return void.view(bool) & mask.view(bool)
    return void.view(bool)
