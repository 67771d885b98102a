"""A virtual core to look at: the sample's matter, or its void channels, rendered to PNG.

No display and no OpenGL: the closed surface of :mod:`isa_data.mesh.surface` is
rasterised with a z-buffer (a private numba kernel) in an orthographic view, shaded
with two lights and a screen-space ambient-occlusion term (pits and voids cut by the
core's surface darken, as on a drilled core), and written with matplotlib's Agg
backend with a scale bar in mm.

* ``phase="matter"``: the core as a lab photograph shows it, voids open on its faces.
* ``phase="void"``: the chosen void channels (by default those that percolate from
  bottom to top, else the largest void) in colour, inside a translucent ghost of the
  core.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import xarray as xr
from numba import njit
from scipy import ndimage

from ..schema import require_voxel_field, spacing
from .select import coarsen as coarsen_sample
from .select import keep_voids, phase_field
from .surface import TriangleMesh, _cross, surface_from_field, taubin_smooth

__all__ = ["core_image", "render_core"]

_MATTER_RGB = np.array([0.42, 0.41, 0.39])  # grey of a sawn asphalt/aggregate face
_VOID_RGB = np.array([0.12, 0.42, 0.85])
_GHOST_RGB = np.array([0.80, 0.80, 0.82])


@njit(nogil=True, cache=True)
def _rasterise(sx, sy, depth, normals, faces, width, height, zbuf, nbuf):  # pragma: no cover
    """Z-buffer fill of screen-space triangles with interpolated vertex normals.

    ``depth`` grows towards the camera; ``zbuf`` starts at -inf. Faces facing away
    from the camera are skipped (the surface is closed, a front face always covers).
    """
    for t in range(faces.shape[0]):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        x0, y0, x1, y1, x2, y2 = sx[a], sy[a], sx[b], sy[b], sx[c], sy[c]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if area == 0.0:
            continue
        xmin = max(int(np.floor(min(x0, x1, x2))), 0)
        xmax = min(int(np.ceil(max(x0, x1, x2))), width - 1)
        ymin = max(int(np.floor(min(y0, y1, y2))), 0)
        ymax = min(int(np.ceil(max(y0, y1, y2))), height - 1)
        inv = 1.0 / area
        for py in range(ymin, ymax + 1):
            fy = py + 0.5
            for px in range(xmin, xmax + 1):
                fx = px + 0.5
                w0 = ((x1 - fx) * (y2 - fy) - (x2 - fx) * (y1 - fy)) * inv
                w1 = ((x2 - fx) * (y0 - fy) - (x0 - fx) * (y2 - fy)) * inv
                w2 = 1.0 - w0 - w1
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                d = w0 * depth[a] + w1 * depth[b] + w2 * depth[c]
                if d > zbuf[py, px]:
                    zbuf[py, px] = d
                    for k in range(3):
                        nbuf[py, px, k] = (
                            w0 * normals[a, k] + w1 * normals[b, k] + w2 * normals[c, k]
                        )


def _vertex_normals(mesh: TriangleMesh) -> np.ndarray:
    v, f = mesh.vertices, mesh.faces
    fn = _cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # area-weighted
    n = v.shape[0]
    idx = f.ravel()
    vn = np.column_stack(
        [np.bincount(idx, weights=np.repeat(fn[:, k], 3), minlength=n) for k in range(3)]
    )
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


class _Camera:
    """Orthographic camera looking at the sample centre from (azimuth, elevation)."""

    def __init__(self, azimuth: float, elevation: float) -> None:
        az, el = np.radians(azimuth), np.radians(elevation)
        self.toward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        self.right = np.array([-np.sin(az), np.cos(az), 0.0])
        self.up = np.cross(self.toward, self.right)

    def frame(self, corners: np.ndarray, width: int, margin: float = 0.06):
        """Screen scale (pixels per mm), offsets and image height fitting the corners."""
        u, w = corners @ self.right, corners @ self.up
        span_u, span_w = np.ptp(u), np.ptp(w)
        scale = width * (1 - 2 * margin) / span_u
        height = int(np.ceil(span_w * scale + 2 * margin * width))
        return scale, u.min() - margin * width / scale, w.max() + margin * width / scale, height

    def project(self, v: np.ndarray, frame):
        scale, u0, w0, _ = frame
        return (v @ self.right - u0) * scale, (w0 - v @ self.up) * scale, v @ self.toward


def _raster(mesh: TriangleMesh, cam: _Camera, frame, width: int):
    _, _, _, height = frame
    sx, sy, depth = cam.project(mesh.vertices, frame)
    zbuf = np.full((height, width), -np.inf)
    nbuf = np.zeros((height, width, 3))
    _rasterise(
        sx, sy, depth, _vertex_normals(mesh), mesh.faces.astype(np.int64), width, height, zbuf, nbuf
    )
    n = nbuf / np.maximum(np.linalg.norm(nbuf, axis=2, keepdims=True), 1e-12)
    return zbuf, n


def _shade(n: np.ndarray, cam: _Camera, rgb: np.ndarray) -> np.ndarray:
    """Two lights (key from upper left, fill from the right) on a matte surface."""
    key = 0.55 * cam.toward + 0.55 * cam.up - 0.6 * cam.right
    fill = 0.8 * cam.toward + 0.2 * cam.up + 0.6 * cam.right
    key, fill = key / np.linalg.norm(key), fill / np.linalg.norm(fill)
    lam = 0.78 * np.clip(n @ key, 0, None) + 0.25 * np.clip(n @ fill, 0, None) + 0.18
    half = key + cam.toward
    half /= np.linalg.norm(half)
    spec = 0.12 * np.clip(n @ half, 0, None) ** 24
    return lam[..., None] * rgb + spec[..., None]


def _occlusion(zbuf: np.ndarray, covered: np.ndarray, px_mm: float) -> np.ndarray:
    """Screen-space ambient occlusion: how far a pixel lies below its neighbourhood (0..1)."""
    z = np.where(covered, zbuf, np.nan)
    filled = np.where(covered, z, np.nanmin(z) if covered.any() else 0.0)
    out = np.zeros_like(filled)
    for radius_mm, weight in ((0.6, 0.5), (1.8, 0.5)):
        r = max(1, round(radius_mm * px_mm))
        local = ndimage.uniform_filter(filled, size=2 * r + 1)
        out += weight * np.clip((local - filled) / (radius_mm * 1.5), 0, 1)
    return np.where(covered, out, 0.0)


def _frame(ds: xr.Dataset, cam: _Camera, width: int):
    """Screen framing of the sample's whole box, so matter and void views of it align."""
    sz, sy, sx = spacing(ds)
    origin = [float(ds[c].values[0]) for c in ("z", "y", "x")]
    ext = [
        (o - s / 2, o + (n - 0.5) * s)
        for o, n, s in zip(origin, ds["void"].shape, (sz, sy, sx), strict=True)
    ]
    corners = np.array([[x, y, z] for z in ext[0] for y in ext[1] for x in ext[2]])
    return cam.frame(corners, width)


def _inset(ds: xr.Dataset, inset_mm: float) -> xr.Dataset:
    """The sample without the points closer than ``inset_mm`` (in xy) to the mask's edge.

    Near a mould or core wall particles cannot pack (the wall effect), so a thin shell
    of void runs all round the sample, connects everything and hides the inside.
    """
    if inset_mm <= 0:
        return ds
    _, sy, sx = spacing(ds)
    mask = np.asarray(ds["mask"].values, bool)
    inner = np.empty_like(mask)
    for k in range(mask.shape[0]):
        dist = ndimage.distance_transform_edt(np.pad(mask[k], 1), sampling=(sy, sx))[1:-1, 1:-1]
        inner[k] = dist > inset_mm
    if not inner.any():
        raise ValueError(f"inset = {inset_mm} mm leaves no point of the sample; choose less.")
    out = ds.copy()
    out["mask"] = (("z", "y", "x"), inner)
    out["void"] = (("z", "y", "x"), np.asarray(ds["void"].values, bool) & inner)
    return out


def _selected_voids(ds: xr.Dataset, voids: str) -> xr.Dataset:
    if voids == "all":
        return ds
    if voids == "percolating":
        kept = keep_voids(ds, "percolating")
        if bool(kept["void"].any()):
            return kept
        voids = "largest:1"  # nothing crosses the sample: show the biggest void instead
    return keep_voids(ds, voids)


def core_image(
    ds: xr.Dataset,
    phase: str = "matter",
    *,
    width: int = 900,
    azimuth: float = -60.0,
    elevation: float = 25.0,
    coarsen: int = 1,
    smooth: int = 4,
    voids: str = "percolating",
    inset: float = 4.0,
) -> np.ndarray:
    """The rendered core as an RGB array (height, width, 3) of floats in [0, 1].

    Same parameters as :func:`render_core`; use it to place the view in your own axes
    (``ax.imshow(core_image(ds))``). White background.
    """
    require_voxel_field(ds)
    if phase not in ("matter", "void"):
        raise ValueError(f"phase = {phase!r} is not known; render 'matter' or 'void'.")
    if not 64 <= int(width) <= 8000:
        raise ValueError(f"width = {width} pixels is out of range; choose 64 to 8000.")
    ds = coarsen_sample(ds, int(coarsen))
    sz, sy, sx = spacing(ds)
    origin = tuple(float(ds[c].values[0]) for c in ("z", "y", "x"))
    cam = _Camera(azimuth, elevation)
    frame = _frame(ds, cam, int(width))
    px_mm, height = frame[0], frame[3]
    image = np.ones((height, int(width), 3))

    def surface(field: np.ndarray, iterations: int = int(smooth)) -> TriangleMesh:
        mesh = surface_from_field(field, spacing_zyx=(sz, sy, sx), origin_zyx=origin)
        return taubin_smooth(mesh, iterations)

    if phase == "matter":
        zbuf, n = _raster(surface(phase_field(ds, "matter")), cam, frame, int(width))
        covered = np.isfinite(zbuf)
        shade = _shade(n, cam, _MATTER_RGB)
        ao = _occlusion(zbuf, covered, px_mm)
        # A faint grain so flat faces read as stone, fixed so renders are reproducible.
        grain = 1 + 0.05 * ndimage.gaussian_filter(
            np.random.default_rng(0).standard_normal(covered.shape), 0.8
        )
        rgb = shade * (1 - 0.75 * ao)[..., None] * grain[..., None]
        image[covered] = rgb[covered]
    else:
        chosen = _selected_voids(_inset(ds, float(inset)), voids)
        void = phase_field(chosen, "void")
        if not void.any():
            raise ValueError("the sample has no void to render.")
        # The ghost is smoothed harder: its staircase would read as stripes through it.
        mask = np.asarray(ds["mask"].values, bool)
        ghost_z, ghost_n = _raster(surface(mask, max(int(smooth), 20)), cam, frame, int(width))
        ghost = np.isfinite(ghost_z)
        zbuf, n = _raster(surface(void), cam, frame, int(width))
        covered = np.isfinite(zbuf)
        voidc = _shade(n, cam, _VOID_RGB) * (1 - 0.5 * _occlusion(zbuf, covered, px_mm))[..., None]
        ghostc = _shade(ghost_n, cam, _GHOST_RGB)
        image[ghost] = 0.35 * ghostc[ghost] + 0.65
        image[covered] = 0.25 * image[covered] + 0.75 * voidc[covered]
        # Outline of the core so the channels are seen inside it.
        edge = ghost & ~ndimage.binary_erosion(ghost, iterations=2)
        image[edge] = 0.35
    return np.clip(image, 0, 1)


def render_core(
    ds: xr.Dataset,
    path: str | os.PathLike[str],
    phase: str = "matter",
    *,
    width: int = 900,
    azimuth: float = -60.0,
    elevation: float = 25.0,
    coarsen: int = 1,
    smooth: int = 4,
    voids: str = "percolating",
    inset: float = 4.0,
    title: str | None = None,
    dpi: int = 150,
) -> Path:
    """Render a virtual core to a PNG file (no display needed).

    Parameters
    ----------
    ds : xarray.Dataset
        A sample (``void`` and ``mask`` on z, y, x in mm), e.g. from ``isa_data.generate``.
    path : path-like
        PNG file to write (atomically).
    phase : {"matter", "void"}
        ``"matter"``: the core as photographed, voids open on its faces.
        ``"void"``: the void channels chosen by ``voids`` inside a ghost of the core.
    width : int
        Image width in pixels (the height follows the view).
    azimuth, elevation : float
        View direction in degrees (azimuth about z from +x, elevation above the xy plane).
    coarsen : int
        Coarsen the grid first (faster renders of very large samples).
    smooth : int
        Taubin iterations on the surface (removes the voxel staircase).
    voids : str
        For ``phase="void"``: ``"percolating"`` (default; falls back to the largest void
        if none crosses the sample), ``"largest:N"`` or ``"all"``.
    inset : float
        For ``phase="void"``: leave out the voids within this distance (mm, in xy) of
        the sample's side wall before choosing. The wall effect makes a thin void
        shell all round a sample that connects everything and hides the inside; 0
        keeps it.
    title : str, optional
        Title above the view.
    dpi : int
        Resolution written into the PNG.

    Returns
    -------
    pathlib.Path
        The PNG written.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> from isa_data.schema import voxel_dataset
    >>> c = np.arange(-10, 11) * 0.5
    >>> yy, xx = np.meshgrid(c, c, indexing="ij")
    >>> mask = np.broadcast_to(yy**2 + xx**2 <= 25, (21, 21, 21)).copy()
    >>> void = mask & (np.abs(yy) < 0.6)[None] & (np.abs(xx) < 0.6)[None]
    >>> ds = voxel_dataset(void, mask, z=c + 5, y=c, x=c)
    >>> p = render_core(ds, os.path.join(tempfile.mkdtemp(), "core.png"), width=200)
    >>> p.stat().st_size > 0
    True
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..io import atomic_path

    rgb = core_image(
        ds,
        phase,
        width=width,
        azimuth=azimuth,
        elevation=elevation,
        coarsen=coarsen,
        smooth=smooth,
        voids=voids,
        inset=inset,
    )
    h, w, _ = rgb.shape
    fig = Figure(figsize=(w / dpi, h / dpi + (0.3 if title else 0.0)), dpi=dpi)
    FigureCanvasAgg(fig)
    top = 1 - (0.3 / (h / dpi + 0.3) if title else 0.0)
    ax = fig.add_axes((0, 0, 1, top))
    ax.imshow(rgb, interpolation="lanczos")
    ax.set_axis_off()
    # Scale bar: a round length near a fifth of the view, drawn at the true scale.
    px_mm = _frame(coarsen_sample(ds, int(coarsen)), _Camera(azimuth, elevation), int(width))[0]
    target = 0.2 * w / px_mm
    bar = max((b for b in (1, 2, 5, 10, 20, 25, 50, 100, 200) if b <= target), default=1)
    x0, y0 = 0.05 * w, 0.95 * h
    ax.plot([x0, x0 + bar * px_mm], [y0, y0], color="0.1", lw=3, solid_capstyle="butt")
    ax.text(
        x0 + bar * px_mm / 2,
        y0 - 0.015 * h,
        f"{bar} mm",
        ha="center",
        va="bottom",
        fontsize=8,
        color="0.1",
    )
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    if title:
        fig.text(0.5, 1 - 0.15 / (h / dpi + 0.3), title, ha="center", va="center", fontsize=9)
    target_path = Path(path)
    with atomic_path(target_path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return target_path
