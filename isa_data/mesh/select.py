"""Choosing what to mesh: the phase, a region of interest, a coarser grid, some voids.

Every function takes a sample Dataset (bool ``void`` and ``mask`` on z, y, x in mm)
and returns a new one of the same kind, so that the steps chain in any order and
every mesher downstream sees an ordinary sample. The CLI applies them in the order
crop -> coarsen -> keep, so that the voids kept are those the mesh really has (a
channel that percolates on the fine grid may be cut by coarsening).

Phases: ``"void"`` is ``void & mask``; ``"matter"`` is ``mask & ~void``. Points
outside the mask (the air around a core) belong to neither phase.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr

from ..schema import require_voxel_field, voxel_dataset

__all__ = ["PHASES", "coarsen", "crop", "keep_voids", "parse_keep", "phase_field", "void_labels"]

#: The phases a mesh can be made of.
PHASES: tuple[str, ...] = ("void", "matter")


def phase_field(ds: xr.Dataset, phase: str) -> np.ndarray:
    """The boolean field of one phase, shape (nz, ny, nx).

    Parameters
    ----------
    ds : xarray.Dataset
        A sample (``void`` and ``mask`` on z, y, x).
    phase : {"void", "matter"}
        ``"void"`` is void inside the sample, ``"matter"`` is sample that is not void.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.schema import voxel_dataset
    >>> v = np.zeros((2, 2, 2), bool); v[0, 0, 0] = True
    >>> ds = voxel_dataset(v, np.ones_like(v), z=[0., 1.], y=[0., 1.], x=[0., 1.])
    >>> int(phase_field(ds, "matter").sum())
    7
    """
    require_voxel_field(ds)
    void = np.asarray(ds["void"].values, dtype=bool)
    mask = np.asarray(ds["mask"].values, dtype=bool)
    if phase == "void":
        return void & mask
    if phase == "matter":
        return mask & ~void
    raise ValueError(f"phase = {phase!r} is not known; choose one of {', '.join(PHASES)}.")


def _rebuild(ds: xr.Dataset, void: np.ndarray, mask: np.ndarray, z, y, x) -> xr.Dataset:
    attrs = {k: v for k, v in ds.attrs.items() if k not in ("Conventions", "isa_schema_version")}
    return voxel_dataset(void, mask, z=np.asarray(z), y=np.asarray(y), x=np.asarray(x), attrs=attrs)


def crop(
    ds: xr.Dataset,
    *,
    box: Sequence[float] | None = None,
    cylinder: Sequence[float] | None = None,
) -> xr.Dataset:
    """Cut a region of interest out of a sample, in mm.

    Parameters
    ----------
    ds : xarray.Dataset
        A sample.
    box : (z0, z1, y0, y1, x0, x1), optional
        Keep the grid points with ``z0 <= z <= z1`` and so on (closed ranges, mm).
    cylinder : (cx, cy, r) or (cx, cy, r, z0, z1), optional
        Keep the points with ``(x - cx)**2 + (y - cy)**2 <= r**2`` (and
        ``z0 <= z <= z1``): points of the bounding box outside the circle leave the
        mask, so they belong to neither phase, as around a drilled core.

    Returns
    -------
    xarray.Dataset
        The cropped sample (the grid shrinks to the region's bounding box).

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.schema import voxel_dataset
    >>> c = np.arange(5.0)
    >>> ds = voxel_dataset(np.zeros((5, 5, 5), bool), np.ones((5, 5, 5), bool), z=c, y=c, x=c)
    >>> crop(ds, box=(1, 3, 0, 4, 0, 1)).void.shape
    (3, 5, 2)
    """
    require_voxel_field(ds)
    if (box is None) == (cylinder is None):
        raise ValueError(
            "give exactly one of box=(z0, z1, y0, y1, x0, x1) or cylinder=(cx, cy, r[, z0, z1])."
        )
    z = np.asarray(ds["z"].values, float)
    y = np.asarray(ds["y"].values, float)
    x = np.asarray(ds["x"].values, float)
    void = np.asarray(ds["void"].values, bool)
    mask = np.asarray(ds["mask"].values, bool)
    if box is not None:
        vals = [float(v) for v in box]
        if len(vals) != 6:
            raise ValueError(f"box needs 6 numbers z0, z1, y0, y1, x0, x1 in mm; got {len(vals)}.")
        ranges = [(vals[0], vals[1]), (vals[2], vals[3]), (vals[4], vals[5])]
        disc = None
    else:
        vals = [float(v) for v in cylinder]  # type: ignore[union-attr]
        if len(vals) not in (3, 5):
            raise ValueError(
                f"cylinder needs cx, cy, r or cx, cy, r, z0, z1 in mm; got {len(vals)} numbers."
            )
        cx, cy, r = vals[:3]
        if not r > 0:
            raise ValueError(f"cylinder radius must be positive; got {r} mm.")
        zr = (vals[3], vals[4]) if len(vals) == 5 else (-np.inf, np.inf)
        ranges = [zr, (cy - r, cy + r), (cx - r, cx + r)]
        disc = (cx, cy, r)
    sel = []
    for name, c, (lo, hi) in zip("zyx", (z, y, x), ranges, strict=True):
        if not lo <= hi:
            raise ValueError(f"crop range of {name} is empty: {lo} > {hi} mm.")
        idx = np.flatnonzero((c >= lo) & (c <= hi))
        if idx.size == 0:
            raise ValueError(
                f"the crop keeps no grid point along {name}: [{lo}, {hi}] mm misses the sample's "
                f"{name} range [{c[0]:.6g}, {c[-1]:.6g}] mm."
            )
        sel.append(slice(idx[0], idx[-1] + 1))
    void = void[tuple(sel)]
    mask = mask[tuple(sel)].copy()
    z, y, x = z[sel[0]], y[sel[1]], x[sel[2]]
    if disc is not None:
        cx, cy, r = disc
        inside = (x[None, :] - cx) ** 2 + (y[:, None] - cy) ** 2 <= r * r
        mask &= inside[None, :, :]
    if not mask.any():
        raise ValueError("the crop region holds no point of the sample (the mask is empty there).")
    return _rebuild(ds, void & mask, mask, z, y, x)


def coarsen(ds: xr.Dataset, factor: int, *, rule: str = "majority") -> xr.Dataset:
    """Merge blocks of ``factor**3`` grid points into one (a coarser grid for a lighter mesh).

    Parameters
    ----------
    ds : xarray.Dataset
        A sample.
    factor : int
        Block edge in grid points (1 returns the sample unchanged). Trailing points that
        do not fill a whole block are dropped.
    rule : {"majority", "any"}
        How the coarse point's phase is decided. A coarse point is in the sample if at
        least half of its block is. ``"majority"``: it is void if more than half of the
        block's sample points are void (ties go to matter), which keeps the void content
        nearly unchanged. ``"any"``: it is void if any point of the block is void, which
        keeps every void and every void connection (void content grows).

    Returns
    -------
    xarray.Dataset
        The coarse sample; each coordinate is the mean of its block's coordinates, so
        the spacing is ``factor`` times the old one.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.schema import voxel_dataset
    >>> v = np.zeros((4, 4, 4), bool); v[:2, :2, :2] = True; v[3, 3, 3] = True
    >>> c = np.arange(4.0)
    >>> ds = voxel_dataset(v, np.ones_like(v), z=c, y=c, x=c)
    >>> int(coarsen(ds, 2).void.sum()), int(coarsen(ds, 2, rule="any").void.sum())
    (1, 2)
    """
    require_voxel_field(ds)
    if isinstance(factor, bool) or not isinstance(factor, int | np.integer) or factor < 1:
        raise ValueError(f"coarsen factor must be a positive integer; got {factor!r}.")
    if rule not in ("majority", "any"):
        raise ValueError(f"coarsen rule = {rule!r} is not known; choose 'majority' or 'any'.")
    if factor == 1:
        return ds
    void = np.asarray(ds["void"].values, bool)
    mask = np.asarray(ds["mask"].values, bool)
    shape = tuple(n // factor for n in void.shape)
    if min(shape) == 0:
        raise ValueError(
            f"coarsen factor {factor} is larger than the grid {void.shape}; "
            "choose a smaller factor."
        )
    f = int(factor)

    def blocks(a: np.ndarray) -> np.ndarray:
        a = a[: shape[0] * f, : shape[1] * f, : shape[2] * f]
        return a.reshape(shape[0], f, shape[1], f, shape[2], f)

    n = f**3
    mask_count = blocks(mask).sum(axis=(1, 3, 5), dtype=np.int32)
    void_count = blocks(void & mask).sum(axis=(1, 3, 5), dtype=np.int32)
    cmask = 2 * mask_count >= n
    if rule == "majority":
        cvoid = 2 * void_count > mask_count
    else:
        cvoid = void_count > 0
    coords = []
    for name, m in zip("zyx", shape, strict=True):
        c = np.asarray(ds[name].values, float)[: m * f]
        coords.append(c.reshape(m, f).mean(axis=1))
    return _rebuild(ds, cvoid & cmask, cmask, *coords)


def void_labels(void: np.ndarray) -> tuple[np.ndarray, int]:
    """Label the voids by 6-connectivity (two points are connected only through a face).

    Returns the label field (int32, 0 = not void, 1..n) and the number n of voids: the
    labelling of :func:`isa_data.analysis.label_voids`, whole field as sample.
    """
    from ..analysis.voids import label_voids  # numba and cc3d: only when labelling

    void = np.asarray(void, dtype=bool)
    labels, n = label_voids(void, np.broadcast_to(np.ones((1, *void.shape[1:]), bool),
                                                  void.shape))
    return labels.astype(np.int32, copy=False), n


def parse_keep(keep: str | tuple[str, int]) -> tuple[str, int]:
    """Read a keep option: ``"percolating"``, ``"largest:N"`` or ``("largest", N)``."""
    if isinstance(keep, tuple):
        mode, n = keep
    else:
        text = str(keep).strip()
        mode, _, rest = text.partition(":")
        if mode == "percolating" and not rest:
            return ("percolating", 0)
        if mode != "largest":
            raise ValueError(
                f"keep = {keep!r} is not known; use 'percolating' or 'largest:N' (N >= 1)."
            )
        try:
            n = int(rest)
        except ValueError:
            raise ValueError(
                f"keep = {keep!r}: N in 'largest:N' must be an integer >= 1."
            ) from None
    if mode == "percolating":
        return ("percolating", 0)
    if mode != "largest" or isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(
            f"keep = {keep!r} is not valid; use 'percolating' or 'largest:N' (N >= 1)."
        )
    return ("largest", int(n))


def keep_voids(ds: xr.Dataset, keep: str | tuple[str, int]) -> xr.Dataset:
    """Keep only some voids (6-connected); the others become matter.

    Parameters
    ----------
    ds : xarray.Dataset
        A sample.
    keep : "percolating" or "largest:N" or ("largest", N)
        ``"percolating"`` keeps the voids that percolate
        (:func:`isa_data.analysis.voids.percolating`: a point in both the lowest and the
        highest z plane holding sample points): the channels through which a fluid
        can cross the sample. ``"largest:N"`` keeps the N voids with most points (ties broken by
        label order).

    Returns
    -------
    xarray.Dataset
        The sample with the other voids filled with matter; the mask is unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.schema import voxel_dataset
    >>> v = np.zeros((3, 3, 3), bool); v[:, 0, 0] = True; v[1, 2, 2] = True
    >>> c = np.arange(3.0)
    >>> ds = voxel_dataset(v, np.ones_like(v), z=c, y=c, x=c)
    >>> int(keep_voids(ds, "percolating").void.sum())
    3
    """
    from ..analysis.voids import label_voids, percolating  # numba and cc3d: only here

    require_voxel_field(ds)
    mode, n = parse_keep(keep)
    mask = np.asarray(ds["mask"].values, bool)
    void = np.asarray(ds["void"].values, bool) & mask
    labels, count = label_voids(void, mask)
    if mode == "percolating":
        chosen = percolating(labels, mask)
    else:
        sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:]
        order = np.argsort(-sizes, kind="stable")
        chosen = order[:n] + 1
    kept = np.zeros(count + 1, bool)
    kept[chosen] = True
    new_void = kept[labels]
    return _rebuild(ds, new_void, mask, ds["z"].values, ds["y"].values, ds["x"].values)
