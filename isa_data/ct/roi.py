"""Region of interest of a CT stack: a detected core, a given disc or box, or the field.

Positions in a ROI spec are in mm in the *field frame* of the image: column i has its
centre at x = (i + 0.5) dx from the image's left edge, row j at y = (j + 0.5) dy from
its first row. A voxel belongs to a disc or box when its centre does.

Automatic core detection (``roi="auto"``) works on the segmented stack: a column
(y, x) is *empty* when fewer than 5 % of its slices hold matter there. Air around a
core gives empty columns connected to the field's border, while even a very porous
material (45 % voids) fills about half of each column's slices. If such a border
covers at least 0.5 % of the field, the sample is the largest remaining region with
its holes filled; when that region is a disc (intersection over union with the disc
of equal area and centroid >= 0.9), the disc is used, shrunk by ``margin`` voxels so
that the partial-volume rim of the core (blurred air and matter) stays out; otherwise
the region itself, eroded by ``margin``. Without such a border (a stack cut from inside
the material, like a cube), the whole field is the sample and the attributes say so.
Leading and trailing slices with under 5 % matter inside the ROI (air above or below
a core) are dropped in auto mode as well.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

__all__ = ["Box", "Disc", "detect_core", "parse_roi", "region_mask"]

#: A column holding matter in fewer than this fraction of its slices is empty (air).
EMPTY_COLUMN = 0.05
#: Minimum share of the field the air border must cover to call the stack a core.
MIN_BORDER = 0.005
#: Minimum intersection over union with a disc to model the core as a disc.
DISC_IOU = 0.9


@dataclass(frozen=True)
class Disc:
    """A disc ROI: centre (x, y) and radius in mm in the field frame."""

    centre: tuple[float, float]
    radius: float


@dataclass(frozen=True)
class Box:
    """A box ROI: x and y ranges (low, high) in mm in the field frame, inclusive."""

    x: tuple[float, float]
    y: tuple[float, float]


Roi = str | Disc | Box


def _floats(text: str, n: int, what: str) -> list[float]:
    parts = [p for p in re.split(r"[,\s]+", text.strip()) if p]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"a {what} needs {n} numbers in mm; got {text!r}.")
    return vals


def parse_roi(spec: Any) -> Roi:
    """Normalise a ROI spec.

    Accepted: "auto", "whole", :class:`Disc`, :class:`Box`, the strings
    "disc:X,Y,R" and "box:X0,X1,Y0,Y1", or tuples ("disc", X, Y, R) and
    ("box", X0, X1, Y0, Y1), all in mm in the field frame.
    """
    if isinstance(spec, Disc | Box):
        roi: Roi = spec
    elif isinstance(spec, str) and spec in ("auto", "whole"):
        return spec
    elif isinstance(spec, str) and spec.startswith("disc:"):
        x, y, r = _floats(spec[5:], 3, "disc (X,Y,R)")
        roi = Disc((x, y), r)
    elif isinstance(spec, str) and spec.startswith("box:"):
        x0, x1, y0, y1 = _floats(spec[4:], 4, "box (X0,X1,Y0,Y1)")
        roi = Box((x0, x1), (y0, y1))
    elif isinstance(spec, tuple | list) and spec and spec[0] == "disc" and len(spec) == 4:
        roi = Disc((float(spec[1]), float(spec[2])), float(spec[3]))
    elif isinstance(spec, tuple | list) and spec and spec[0] == "box" and len(spec) == 5:
        roi = Box((float(spec[1]), float(spec[2])), (float(spec[3]), float(spec[4])))
    else:
        raise ValueError(
            f"roi = {spec!r} is not allowed; use 'auto', 'whole', 'disc:X,Y,R' or "
            "'box:X0,X1,Y0,Y1' (mm, from the image's left edge and first row)."
        )
    if isinstance(roi, Disc) and not roi.radius > 0:
        raise ValueError(f"the disc radius must be positive; got {roi.radius} mm.")
    if isinstance(roi, Box) and not (roi.x[1] > roi.x[0] and roi.y[1] > roi.y[0]):
        raise ValueError(f"the box needs X0 < X1 and Y0 < Y1; got x={roi.x}, y={roi.y}.")
    return roi


def field_positions(n: int, d: float) -> np.ndarray:
    """Centres of n pixels of size d (mm) from the field's edge."""
    return (np.arange(n, dtype=np.float64) + 0.5) * d


def region_mask(roi: Disc | Box, ny: int, nx: int, dy: float, dx: float) -> np.ndarray:
    """The 2-d (ny, nx) indicator of a disc or box ROI."""
    y = field_positions(ny, dy)[:, None]
    x = field_positions(nx, dx)[None, :]
    if isinstance(roi, Disc):
        cx, cy = roi.centre
        return (x - cx) ** 2 + (y - cy) ** 2 <= roi.radius**2
    return (x >= roi.x[0]) & (x <= roi.x[1]) & (y >= roi.y[0]) & (y <= roi.y[1])


def roi_centre(roi: Disc | Box) -> tuple[float, float]:
    """(x, y) in mm of the ROI's axis: a disc's centre, a box's middle."""
    if isinstance(roi, Disc):
        return roi.centre
    return (0.5 * (roi.x[0] + roi.x[1]), 0.5 * (roi.y[0] + roi.y[1]))


def bounding_box(region: np.ndarray) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1), half-open, of the true pixels of a non-empty 2-d region."""
    rows = np.flatnonzero(region.any(axis=1))
    cols = np.flatnonzero(region.any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def matter_columns(void: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """Fraction of slices holding matter, per column (y, x), counted slab by slab."""
    nz = void.shape[0]
    counts = np.zeros(void.shape[1:], dtype=np.int64)
    step = max(1, 2**24 // max(1, void[0].size))
    for z0 in range(0, nz, step):
        counts += void[z0:z0 + step].shape[0] - np.count_nonzero(void[z0:z0 + step], axis=0)
    return counts / max(nz, 1)


def detect_core(
    void: np.ndarray, dy: float, dx: float, margin: int = 2
) -> tuple[Disc | None, np.ndarray | None, dict[str, Any]]:
    """Find a core surrounded by air in a segmented stack (see the module notes).

    Returns
    -------
    disc : Disc or None
        The fitted disc (field frame, mm) when the core is a disc.
    region : numpy.ndarray of bool or None
        The 2-d sample indicator; None when no core was found (use the whole field).
    info : dict
        Attributes describing what was found.
    """
    frac = matter_columns(void)
    empty = frac < EMPTY_COLUMN
    labels, _ = ndimage.label(empty)
    border_labels = np.unique(
        np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    )
    border_labels = border_labels[border_labels > 0]
    outside = np.isin(labels, border_labels)
    share = float(outside.mean())
    if share < MIN_BORDER:
        return None, None, {
            "roi": "whole",
            "roi_detection": (
                "auto: no air around a core found (under "
                f"{MIN_BORDER:.1%} of the field is empty columns at the border), so the whole "
                "field is the sample"
            ),
        }
    inside, n = ndimage.label(~outside)
    if n == 0:
        raise ValueError(
            "automatic core detection found only air (no column holds matter in 5 % of the "
            "slices); check the segmentation (void_side, threshold) or pass roi='whole'."
        )
    sizes = np.bincount(inside.ravel())[1:]
    core = ndimage.binary_fill_holes(inside == (int(np.argmax(sizes)) + 1))
    jj, ii = np.nonzero(core)
    cy = (jj.mean() + 0.5) * dy
    cx = (ii.mean() + 0.5) * dx
    radius = math.sqrt(core.sum() * dx * dy / math.pi)
    fit = region_mask(Disc((cx, cy), radius), *core.shape, dy, dx)
    iou = float((fit & core).sum() / max((fit | core).sum(), 1))
    info: dict[str, Any] = {"roi_border_share": share, "roi_disc_iou": iou, "roi_margin": margin}
    if iou >= DISC_IOU:
        disc = Disc((float(cx), float(cy)), radius - margin * max(dx, dy))
        if disc.radius <= 0:
            raise ValueError("the detected core is smaller than the ROI margin; lower roi_margin.")
        region = region_mask(disc, *core.shape, dy, dx)
        info.update(roi="auto disc", roi_detection=(
            f"auto: core detected, disc fitted to the matter's extent (IoU {iou:.3f}), "
            f"shrunk by {margin} voxels"))
        return disc, region, info
    region = ndimage.binary_erosion(core, iterations=margin) if margin > 0 else core
    info.update(roi="auto region", roi_detection=(
        f"auto: core detected but not a disc (IoU {iou:.3f}); the matter's extent, eroded by "
        f"{margin} voxels, is the sample"))
    return None, region, info


def end_slices_without_matter(void: np.ndarray, region: np.ndarray) -> tuple[int, int]:
    """Numbers of leading and trailing slices with under 5 % matter inside ``region``."""
    n_region = int(region.sum())
    nz = void.shape[0]
    frac = np.empty(nz)
    for k in range(nz):
        frac[k] = 1.0 - np.count_nonzero(void[k] & region) / max(n_region, 1)
    full = np.flatnonzero(frac >= EMPTY_COLUMN)
    if full.size == 0:
        return nz, 0
    return int(full[0]), int(nz - 1 - full[-1])
