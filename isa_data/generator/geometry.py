"""Continuous (grid-free) geometry of a particle table in a sample window.

The voxel analysis sees a sample through its grid; here the same sample is measured
from its particles, with no grid, so that every voxel measure has a limit to converge
to (``docs/method.md`` section 4; issue 10 item 4):

* :func:`void_fraction`: the void volume fraction of the window. Along a vertical line
  the matter is an exact union of intervals (one per particle the line pierces), so
  only the two horizontal dimensions need quadrature: lines on a lattice of spacing
  ``line_spacing``, shifted at random in each cell of a cell list, two independent
  shifts per cell. Each cell's estimate is unbiased, and the spread of its two
  replicates gives the standard error (one degree of freedom per cell, thousands of
  cells). Spheres and ellipsoids.
* :func:`void_surface_area`: the area of particle surface covered by no other particle
  and inside the window (the void-matter interface; the window's own boundary is not
  void surface, as in the voxel analysis). By Archimedes' theorem a sphere's area is
  uniform in height (dA = r dphi dz), and at a height z the exposed part of the
  latitude circle is an exact union of arcs (each overlapping sphere, and the outside
  of the cross-section, covers one arc). Height is integrated by a midpoint rule with
  a random shift, two replicates per sphere: unbiased, with a standard error from the
  replicates. Ellipsoids have no such parametrisation: their surface is the image of
  a Fibonacci lattice on the unit sphere, turned by a random rotation per replicate and
  weighted by the area element, with every point tested against its neighbours.
* :func:`continuous_geometry`: both, with the specific surface per window volume and
  per void volume.

The window is the cross-section (disc or rectangle, centred on the axis) times
[0, height], with particle heights measured from the window bottom as in a sample
Dataset. Cell lists keep the work local; results do not depend on the thread count,
and the same ``seed`` gives bit-identical values.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._threads import resolve_threads, run_slabs
from .particles import Particles

__all__ = [
    "ContinuousGeometry",
    "SurfaceArea",
    "VoidFraction",
    "Window",
    "continuous_geometry",
    "void_fraction",
    "void_surface_area",
]

_DISC, _RECTANGLE = 0, 1


@dataclass(frozen=True, slots=True)
class Window:
    """A sample window: a disc or rectangle cross-section, centred on the axis, x [0, height].

    Examples
    --------
    >>> w = Window.disc(diameter=10.0, height=4.0)
    >>> round(w.volume, 3)
    314.159
    """

    kind: Literal["disc", "rectangle"]
    height: float
    diameter: float | None = None
    width: float | None = None
    length: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("disc", "rectangle"):
            raise ValueError(
                f"Window: kind = {self.kind!r} is not known; use 'disc' or 'rectangle'."
            )
        sizes = {"height": self.height}
        if self.kind == "disc":
            sizes["diameter"] = self.diameter
        else:
            sizes |= {"width": self.width, "length": self.length}
        for name, value in sizes.items():
            if value is None or not np.isfinite(value) or value <= 0:
                raise ValueError(f"Window: {name} = {value!r} must be a positive length in mm.")

    @classmethod
    def disc(cls, diameter: float, height: float) -> Window:
        """A core of ``diameter`` x ``height`` mm."""
        return cls("disc", float(height), diameter=float(diameter))

    @classmethod
    def rectangle(cls, width: float, length: float, height: float) -> Window:
        """A box of ``width`` (x) x ``length`` (y) x ``height`` mm."""
        return cls("rectangle", float(height), width=float(width), length=float(length))

    @classmethod
    def from_params(cls, params: Any) -> Window:
        """The window an :class:`~isa_data.ISAParams` samples."""
        if params.domain == "disc":
            return cls.disc(params.diameter, params.height)
        return cls.rectangle(params.width, params.length, params.height)

    @classmethod
    def from_attrs(cls, attrs: Mapping[str, Any]) -> Window:
        """The window of a sample Dataset, from its ``isa_params`` attribute.

        The complete window is the cross-section x [0, height]; a sample of
        ``window = "stack"`` (ends of the stack kept) is read from ``sampled_window``.
        """
        text = attrs.get("isa_params")
        if text is None:
            raise ValueError(
                "the sample has no 'isa_params' attribute, so its window is not known; "
                "pass window=Window.disc(...) or Window.rectangle(...)."
            )
        data = json.loads(text)
        height = data.get("height", 60.0)
        if data.get("window", "complete") == "stack":
            # The whole stack, ends included: [lo, hi] of the stack, z from lo.
            text = attrs.get("sampled_window", "")
            found = re.search(r"\[([-+0-9.eE]+), ([-+0-9.eE]+)\] mm", text)
            if found is None:
                raise ValueError(
                    "the sample's window is the whole stack but its 'sampled_window' "
                    "attribute does not give it; pass window=Window.disc(...) or "
                    "Window.rectangle(...)."
                )
            height = float(found.group(2)) - float(found.group(1))
        if data.get("domain", "disc") == "disc":
            return cls.disc(data.get("diameter", 100.0), height)
        return cls.rectangle(data["width"], data["length"], height)

    @property
    def area(self) -> float:
        """Cross-section area, mm^2."""
        if self.kind == "disc":
            return math.pi * self.diameter**2 / 4.0  # type: ignore[operator]
        return self.width * self.length  # type: ignore[operator]

    @property
    def volume(self) -> float:
        """Window volume, mm^3."""
        return self.area * self.height

    @property
    def half_sides(self) -> tuple[float, float]:
        """(hx, hy): the disc radius twice, or the rectangle's half sides, mm."""
        if self.kind == "disc":
            return (self.diameter / 2.0, self.diameter / 2.0)  # type: ignore[operator]
        return (self.width / 2.0, self.length / 2.0)  # type: ignore[operator]

    @property
    def code(self) -> int:
        return _DISC if self.kind == "disc" else _RECTANGLE

    def to_attrs(self) -> dict[str, Any]:
        """The window as plain attributes (for a Dataset)."""
        out: dict[str, Any] = {"window_kind": self.kind, "window_height_mm": self.height}
        if self.kind == "disc":
            out["window_diameter_mm"] = self.diameter
        else:
            out |= {"window_width_mm": self.width, "window_length_mm": self.length}
        return out


@dataclass(frozen=True, slots=True)
class VoidFraction:
    """Void volume fraction of a window, with its standard error.

    Attributes
    ----------
    value, standard_error : float
        Void fraction (1) and its standard error.
    void_volume, void_volume_se : float
        Void volume and its standard error, mm^3.
    window_volume : float
        Window volume, mm^3 (exact).
    lines : int
        Vertical lines integrated (both replicates).
    """

    value: float
    standard_error: float
    void_volume: float
    void_volume_se: float
    window_volume: float
    lines: int


@dataclass(frozen=True, slots=True)
class SurfaceArea:
    """Void surface area of a window, mm^2, with its standard error."""

    area: float
    standard_error: float


@dataclass(frozen=True, slots=True)
class ContinuousGeometry:
    """The continuous measures of a window, each with its standard error (``*_se``)."""

    air_voids: float
    air_voids_se: float
    surface_area: float
    surface_area_se: float
    specific_surface: float
    specific_surface_se: float
    surface_per_void_volume: float
    surface_per_void_volume_se: float
    window_volume: float
    void_volume: float
    options: dict[str, Any]


# ---------------------------------------------------------------------- helpers
def _check_inputs(particles: Any, window: Any) -> None:
    if not isinstance(particles, Particles):
        raise ValueError(
            f"particles must be an isa_data.generator.particles.Particles table; got "
            f"{type(particles).__name__} (use Particles.from_variables(ds))."
        )
    if not isinstance(window, Window):
        raise ValueError(f"window must be a Window; got {type(window).__name__}.")


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} = {value!r} must be a positive length in mm.")
    return value


def _in_window(p: Particles, window: Window) -> Particles:
    """The particles whose bounding box meets the window (the others change nothing)."""
    rb = p.bounding_radius
    hx, hy = window.half_sides
    keep = (p.z + rb >= 0.0) & (p.z - rb <= window.height)
    keep &= (np.abs(p.x) - rb <= hx) & (np.abs(p.y) - rb <= hy)
    return p.select(keep)


def _rng(seed: int, stream: int) -> np.random.Generator:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed = {seed!r} must be a whole number >= 0.")
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(stream,)))


# ---------------------------------------------------------------------- void fraction
def void_fraction(
    particles: Particles,
    window: Window,
    *,
    line_spacing: float = 0.2,
    cell_size: float = 0.6,
    seed: int = 0,
    threads: int | None = None,
) -> VoidFraction:
    """Void volume fraction of the window: exact along vertical lines, lattice across.

    Parameters
    ----------
    particles : Particles
        Spheres or ellipsoids (z from the window bottom, mm).
    window : Window
        The sampled window.
    line_spacing : float
        Lattice spacing of the lines of each replicate, mm (default 0.2).
    cell_size : float
        Side of the cells of the cell list, mm (rounded to a whole number of line
        spacings; default 0.6).
    seed : int
        Seed of the random lattice shifts (same seed: bit-identical value).
    threads : int, optional
        Worker threads (default: all CPUs); the result does not depend on it.

    Returns
    -------
    VoidFraction

    Examples
    --------
    >>> import numpy as np
    >>> w = Window.rectangle(4.0, 4.0, 4.0)
    >>> p = Particles.spheres(np.zeros(1), np.zeros(1), np.full(1, 2.0), np.ones(1))
    >>> f = void_fraction(p, w)
    >>> abs(f.value - (1 - 4 / 3 * np.pi / 64)) < 5 * f.standard_error + 1e-12
    True
    """
    from . import _geometry_kernels as _k

    _check_inputs(particles, window)
    g = _positive("line_spacing", line_spacing)
    per_cell = max(1, int(round(_positive("cell_size", cell_size) / g)))
    cs = per_cell * g
    threads = resolve_threads(threads)
    p = _in_window(particles, window)
    hx, hy = window.half_sides
    x0, y0 = -hx, -hy
    ncx, ncy = int(math.ceil(2 * hx / cs)), int(math.ceil(2 * hy / cs))
    rb = p.bounding_radius
    start, items = _k.cell_lists_2d(p.x, p.y, rb, x0, y0, cs, ncx, ncy)
    ncell = ncx * ncy
    shifts = _rng(seed, 0).random((ncell, 2, 2))
    cos, sin = np.cos(p.angle), np.sin(p.angle)
    spherical = p.is_spherical
    out_len = np.zeros((ncell, 2))
    out_lines = np.zeros((ncell, 2), np.int64)

    def work(lo: int, hi: int) -> None:
        _k.line_void_sums(
            lo, hi, start, items, p.x, p.y, p.z, p.a, p.b, p.c, cos, sin, shifts, g,
            per_cell, x0, y0, cs, ncx, window.height, window.code, hx, hy, spherical,
            out_len, out_lines,
        )

    run_slabs(work, ncell, threads)
    cell_void = out_len * (g * g)  # mm^3 per cell and replicate
    void_volume = float(cell_void.sum() / 2.0)
    var = float(np.sum((cell_void[:, 0] - cell_void[:, 1]) ** 2) / 4.0)
    se = math.sqrt(var)
    wv = window.volume
    return VoidFraction(void_volume / wv, se / wv, void_volume, se, wv, int(out_lines.sum()))


# ---------------------------------------------------------------------- surface
def _sphere_neighbours(p: Particles, threads: int, cell_size: float | None):
    """CSR lists of overlapping spheres (i's list: nbr[start[i]:start[i + 1]]); for
    ellipsoids, of overlapping bounding spheres (a superset of the overlapping ones)."""
    from . import _geometry_kernels as _k

    tie = p.is_spherical
    r = p.bounding_radius
    if cell_size is None:
        # Cells about the size of the typical large sphere: small ones touch few cells,
        # large ones do not sweep a crowd of small cells.
        cell_size = float(np.clip(2.0 * np.percentile(r, 90), 0.25, 8.0)) if r.size else 1.0
    cs = float(cell_size)
    lo = np.array([(p.x - r).min(), (p.y - r).min(), (p.z - r).min()])
    hi = np.array([(p.x + r).max(), (p.y + r).max(), (p.z + r).max()])
    nc = np.maximum(np.ceil((hi - lo) / cs).astype(np.int64), 1)
    start, items = _k.cell_lists_3d(p.x, p.y, p.z, r, lo, cs, nc)
    n = len(p)
    counts = np.zeros(n, np.int64)
    run_slabs(
        lambda a, b: _k.neighbour_counts(
            a, b, start, items, p.x, p.y, p.z, r, lo, cs, nc, counts, tie),
        n, threads,
    )
    nb_start = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=nb_start[1:])
    nbr = np.empty(int(nb_start[-1]), np.int32)
    run_slabs(
        lambda a, b: _k.neighbour_fill(
            a, b, start, items, p.x, p.y, p.z, r, lo, cs, nc, nb_start, nbr, tie
        ),
        n, threads,
    )
    return nb_start, nbr


def void_surface_area(
    particles: Particles,
    window: Window,
    *,
    step: float = 0.2,
    min_points: int = 2,
    seed: int = 0,
    threads: int | None = None,
) -> SurfaceArea:
    """Area of particle surface inside the window that no other particle covers, mm^2.

    Spheres: exact arcs at each height (Archimedes), heights by a shifted midpoint rule.
    Ellipsoids: the image of a Fibonacci lattice on the unit sphere, turned at random,
    weighted by the area element abc |(s0/a, s1/b, s2/c)| (about ``(area / step^2)``
    points, at least 16, rounded up to 16 * 2^L, two replicates).

    Parameters
    ----------
    particles : Particles
        Spheres or ellipsoids (z from the window bottom, mm).
    window : Window
        The sampled window; its boundary is not void surface.
    step : float
        Height step of the quadrature of each replicate, mm (default 0.2); each sphere
        gets at least ``min_points`` heights per replicate. For ellipsoids, the spacing
        of the surface points.
    min_points : int
        Fewest heights per sphere and replicate (default 2).
    seed : int
        Seed of the random quadrature shifts.
    threads : int, optional
        Worker threads (default: all CPUs); the result does not depend on it.

    Returns
    -------
    SurfaceArea

    Examples
    --------
    >>> import numpy as np
    >>> p = Particles.spheres(np.zeros(1), np.zeros(1), np.full(1, 2.0), np.ones(1))
    >>> s = void_surface_area(p, Window.disc(10.0, 4.0))
    >>> round(s.area, 6) == round(4 * np.pi, 6), s.standard_error
    (True, 0.0)
    """
    from . import _geometry_kernels as _k

    _check_inputs(particles, window)
    step = _positive("step", step)
    if isinstance(min_points, bool) or not isinstance(min_points, int) or min_points < 1:
        raise ValueError(f"min_points = {min_points!r} must be a whole number >= 1.")
    threads = resolve_threads(threads)
    p = _in_window(particles, window)
    n = len(p)
    if n == 0:
        return SurfaceArea(0.0, 0.0)
    nb_start, nbr = _sphere_neighbours(p, threads, None)
    out = np.zeros((n, 2))
    hx, hy = window.half_sides
    if not p.is_spherical:
        _ellipsoid_areas(p, window, nb_start, nbr, step, seed, threads, out)
        area = float(out.sum() / 2.0)
        se = math.sqrt(float(np.sum((out[:, 0] - out[:, 1]) ** 2) / 4.0))
        return SurfaceArea(area, se)
    shifts = _rng(seed, 1).random((n, 2))
    run_slabs(
        lambda a, b: _k.exposed_areas(
            a, b, nb_start, nbr, p.x, p.y, p.z, p.a, shifts, step, min_points,
            window.height, window.code, hx, hy, out,
        ),
        n, threads,
    )
    area = float(out.sum() / 2.0)
    se = math.sqrt(float(np.sum((out[:, 0] - out[:, 1]) ** 2) / 4.0))
    return SurfaceArea(area, se)


_FIB_MIN, _FIB_LEVELS = 16, 9  # lattices of 16, 32, ..., 4096 points


def _fibonacci_lattices() -> tuple[np.ndarray, np.ndarray]:
    """Fibonacci lattices of 16 * 2^L points on the unit sphere, stacked, with offsets."""
    golden = math.pi * (3.0 - math.sqrt(5.0))
    rows, start = [], [0]
    for level in range(_FIB_LEVELS):
        m = _FIB_MIN << level
        k = np.arange(m)
        z = 1.0 - (2.0 * k + 1.0) / m
        rho = np.sqrt(1.0 - z * z)
        rows.append(np.column_stack([rho * np.cos(golden * k), rho * np.sin(golden * k), z]))
        start.append(start[-1] + m)
    return np.ascontiguousarray(np.vstack(rows)), np.asarray(start, np.int64)


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 2, 3, 3) rotations uniform on SO(3) (unit quaternions from Gaussians)."""
    q = rng.normal(size=(n, 2, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = (q[..., i] for i in range(4))
    r = np.empty((n, 2, 3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def _ellipsoid_areas(p, window, nb_start, nbr, step, seed, threads, out) -> None:
    """Exposed ellipsoid areas by randomly turned Fibonacci lattices (see the kernel)."""
    from . import _geometry_kernels as _k

    a, b, c = p.a, p.b, p.c
    e = 1.6  # Knud Thomsen's approximation of the area: enough to choose point counts
    approx = 4 * math.pi * (((a * b) ** e + (a * c) ** e + (b * c) ** e) / 3) ** (1 / e)
    want = approx / (step * step)
    level = np.clip(np.ceil(np.log2(np.maximum(want, 1.0) / _FIB_MIN)), 0, _FIB_LEVELS - 1)
    fib, fib_start = _fibonacci_lattices()
    rot = _random_rotations(_rng(seed, 2), len(p))
    hx, hy = window.half_sides
    cos, sin = np.cos(p.angle), np.sin(p.angle)
    run_slabs(
        lambda lo, hi: _k.exposed_ellipsoid_areas(
            lo, hi, nb_start, nbr, p.x, p.y, p.z, a, b, c, cos, sin, rot,
            level.astype(np.int64), fib, fib_start, window.height, window.code, hx, hy, out,
        ),
        len(p), threads,
    )


# ---------------------------------------------------------------------- together
def continuous_geometry(
    particles: Particles,
    window: Window,
    *,
    line_spacing: float = 0.2,
    surface_step: float = 0.2,
    seed: int = 0,
    threads: int | None = None,
) -> ContinuousGeometry:
    """Void fraction, void surface area and both specific surfaces of a window.

    Parameters
    ----------
    particles : Particles
        Spheres or ellipsoids.
    window : Window
        The sampled window.
    line_spacing, surface_step : float
        Quadrature spacings of :func:`void_fraction` and :func:`void_surface_area`, mm.
    seed : int
        Seed of the random shifts of both.
    threads : int, optional
        Worker threads.

    Returns
    -------
    ContinuousGeometry
        Standard errors of the ratios are propagated to first order (the two estimates
        use independent random streams).

    Examples
    --------
    >>> import numpy as np
    >>> p = Particles.spheres(np.zeros(1), np.zeros(1), np.full(1, 2.0), np.ones(1))
    >>> g = continuous_geometry(p, Window.rectangle(4.0, 4.0, 4.0))
    >>> round(g.specific_surface, 4)    # 4 pi / 64
    0.1963
    """
    vf = void_fraction(particles, window, line_spacing=line_spacing, seed=seed, threads=threads)
    sa = void_surface_area(particles, window, step=surface_step, seed=seed, threads=threads)
    wv = vf.window_volume
    vv, vv_se = vf.void_volume, vf.void_volume_se
    if vv > 0:
        spv = sa.area / vv
        spv_se = math.sqrt((sa.standard_error / vv) ** 2 + (sa.area * vv_se / vv**2) ** 2)
    else:
        spv, spv_se = math.nan, math.nan
    options = {
        "method": "vertical lines exact, shifted lattice across (void); Archimedes latitude "
        "arcs exact, shifted midpoint rule in height (surface); two replicates per cell "
        "or sphere for the standard error",
        "line_spacing_mm": float(line_spacing),
        "surface_step_mm": float(surface_step),
        "seed": int(seed),
        **window.to_attrs(),
    }
    return ContinuousGeometry(
        air_voids=vf.value,
        air_voids_se=vf.standard_error,
        surface_area=sa.area,
        surface_area_se=sa.standard_error,
        specific_surface=sa.area / wv,
        specific_surface_se=sa.standard_error / wv,
        surface_per_void_volume=spv,
        surface_per_void_volume_se=spv_se,
        window_volume=wv,
        void_volume=vv,
        options=options,
    )
