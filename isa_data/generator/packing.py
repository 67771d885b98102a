"""Step 1 of the ISA method: 2D touch-and-stop packing of circles in a plane.

See ``docs/method.md`` section 1. Seeds of each generation are drawn uniformly in
the bounding box of the domain and kept only where a circle of radius r0 + dr fits
inside the domain without overlapping any particle (the first generation follows the
same rule: in an empty plane it is the paper's binomial point process, except that
two seeds closer than 2 r0 + dr are not both kept). Only the newest generation
grows; the plane stops as soon as its planar void ratio reaches the target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from ..params import ISAParams, PackingParams
from . import _packing_kernels as _k
from ._generations import PackingWarning, generation_labels, run_generations

__all__ = ["PackingWarning", "PlaneArrays", "PlaneState", "pack_plane", "pack_plane_arrays"]


def _batch_size(missing: int, pvr: float, acceptance: float) -> float:
    """Candidates to draw in a plane: about what a plane of void ratio ``pvr`` needs
    (the candidates that fall in matter are lost), at least 256."""
    return max(4 * missing / max(pvr, 0.02), 256)


def _stalled(target: float):
    def message(pvr: float, tries: int, generation: int) -> str:
        return (f"packing stopped at planar void ratio {pvr:.4f} before the target "
                f"{target}: no seed found room in {tries} tries (generation {generation}).")
    return message


@dataclass(frozen=True, slots=True)
class PlaneArrays:
    """One packed plane as plain arrays (mm, radians): what every 2D packer returns.

    Each particle of the plane is an ellipse of semi-axes ``a`` >= ``b`` with its major
    axis turned by ``angle`` (counter-clockwise from x), and ``c`` is the vertical
    semi-axis of the ellipsoid it becomes in 3D. A circle has a = b = c = r, angle 0.

    Parameters
    ----------
    x, y : numpy.ndarray
        Centres, mm.
    a, b : numpy.ndarray
        In-plane semi-axes, mm (``a`` along ``angle``).
    angle : numpy.ndarray
        Direction of the ``a`` axis, radians.
    c : numpy.ndarray
        Vertical semi-axis of the 3D particle, mm.
    generation : numpy.ndarray of int32
        Generation of each particle (0 = first).
    pvr : float
        Planar void ratio reached.
    n_generations : int
        Generations seeded.
    reached_target : bool
        Whether the plane reached its target void ratio.

    Examples
    --------
    >>> import numpy as np
    >>> p = PlaneArrays.circles(np.zeros(2), np.ones(2), np.array([1.0, 2.0]),
    ...                         np.zeros(2, np.int32), 0.3, 1, True)
    >>> p.h_max, p.r.tolist(), p.is_circular
    (2.0, [1.0, 2.0], True)
    """

    x: np.ndarray
    y: np.ndarray
    a: np.ndarray
    b: np.ndarray
    angle: np.ndarray
    c: np.ndarray
    generation: np.ndarray
    pvr: float
    n_generations: int
    reached_target: bool

    @classmethod
    def circles(cls, x: np.ndarray, y: np.ndarray, r: np.ndarray, generation: np.ndarray,
                pvr: float, n_generations: int, reached_target: bool) -> PlaneArrays:
        """A plane of circles of radii ``r`` (a = b = c = r, angle 0)."""
        return cls(x, y, r, r, np.zeros(r.size), r, generation, pvr, n_generations,
                   reached_target)

    def __len__(self) -> int:
        return int(self.x.size)

    @property
    def is_circular(self) -> bool:
        """True when every particle is a circle that becomes a sphere (a = b = c)."""
        return bool(np.array_equal(self.a, self.b) and np.array_equal(self.a, self.c))

    @property
    def r(self) -> np.ndarray:
        """Radii of a plane of circles; ValueError if the plane holds ellipses."""
        if not self.is_circular:
            raise ValueError("PlaneArrays.r: the plane holds ellipses; use a, b and c.")
        return self.a

    @property
    def h_max(self) -> float:
        """Largest vertical semi-axis ``c`` of the plane, mm (the stacking step's h_max;
        the largest radius for circles)."""
        return float(self.c.max()) if self.c.size else 0.0


def domain_geometry(params: PackingParams | ISAParams) -> tuple[float, float, bool]:
    sx, sy = params.extent
    return sx / 2.0, sy / 2.0, params.domain == "disc"


def cell_size(params: PackingParams | ISAParams) -> float:
    """About the spacing of the first generation's grown circles, mm; the scale of the
    packing's spatial index."""
    return max(math.sqrt(params.area / (12.0 * params.first_seeds)), 2.0 * (params.r0 + params.dr))


#: The spatial index adapts to the circles as generations add them: the fine grid's
#: cells hold about _OCCUPANCY small circles, circles larger than _LARGE_RADIUS fine
#: cells live in a coarse grid of _LARGE_CELL x cell_size, and the fine grid is
#: rebuilt when its ideal cell has shrunk below _REGRID x its current cell. Measured
#: with benchmarks/bench_generate.py from target PVR 0.45 down to 0.1.
_OCCUPANCY = 1.0
_LARGE_RADIUS = 1.0
_LARGE_CELL = 4.0
_REGRID = 0.7


class PlaneState:
    """The circles of one plane being packed, with their spatial index.

    A thin owner of the arrays the numba kernels work on: it grows them as seeds
    arrive, places seeds and grows a generation. Circles are appended in order, so a
    generation is the index range [lo, n). New seeds go into a fine grid; after its
    generation has grown, a circle larger than ``threshold`` moves to a coarse grid,
    and the fine grid gets finer as the plane fills (see
    :mod:`isa_data.generator._packing_kernels`). The index decides speed only, never a result.
    """

    def __init__(self, params: PackingParams | ISAParams, capacity: int = 1024) -> None:
        self.params = params
        self.hx, self.hy, self.disc = domain_geometry(params)
        self.base = cell_size(params)
        self.min_cell = 2.0 * (params.r0 + params.dr)
        self.large = _k.empty_grid(self.hx, self.hy, _LARGE_CELL * self.base)
        self._set_small_cell(self.base)
        self.x, self.y, self.r = (np.empty(capacity) for _ in range(3))
        self.nxt = np.empty(capacity, dtype=np.int64)
        self.n = 0
        self.n_large = 0
        self.rmax_small = 0.0  # largest radius in the fine grid's finished generations
        self.rmax_large = 0.0  # largest radius in the coarse grid (0: empty)

    def _set_small_cell(self, cs: float) -> None:
        self.small = _k.empty_grid(self.hx, self.hy, cs)
        self.threshold = max(_LARGE_RADIUS * cs, self.params.r0 + self.params.dr)

    def _adapt_index(self, lo: int) -> None:
        """File the grown generation [lo, n): promote its large circles, or rebuild
        both grids when the small circles have become dense."""
        n_small = self.n - self.n_large  # before this generation's promotions
        ideal = max(math.sqrt(_OCCUPANCY * self.params.area / max(n_small, 1)), self.min_cell)
        if ideal < _REGRID * self.small[1]:
            self._set_small_cell(ideal)
            self.large[0].fill(-1)
            self.rmax_small, self.rmax_large = _k.regrid(
                self.x, self.y, self.r, self.n, self.threshold, self.small, self.large,
                self.nxt, self.hx, self.hy)
            self.n_large = int(np.count_nonzero(self.r[:self.n] > self.threshold))
            return
        rs, rl = _k.promote(self.x, self.y, self.r, lo, self.n, self.threshold, self.small,
                            self.large, self.nxt, self.hx, self.hy)
        self.rmax_small = max(self.rmax_small, rs)
        self.rmax_large = max(self.rmax_large, rl)
        self.n_large += int(np.count_nonzero(self.r[lo:self.n] > self.threshold))

    @property
    def r_max(self) -> float:
        """Largest radius of every finished generation, mm."""
        return max(self.rmax_small, self.rmax_large)

    def _reserve(self, extra: int) -> None:
        if self.n + extra > self.x.size:
            cap = max(2 * self.x.size, self.n + extra)
            self.x, self.y, self.r, self.nxt = (
                np.resize(a, cap) for a in (self.x, self.y, self.r, self.nxt))

    def place_seeds(self, cand: np.ndarray, want: int) -> int:
        """Accept up to ``want`` of the candidates (uniforms in [0, 1)^2); return how
        many candidates were used."""
        p = self.params
        self._reserve(want)
        self.n, used = _k.place_seeds(
            self.x, self.y, self.r, self.n, self.small, self.large, self.nxt, cand, want, p.r0,
            p.r0 + p.dr, self.hx, self.hy, self.disc, self.rmax_small, self.rmax_large)
        return used

    def grow(self, lo: int, area: float, area_stop: float) -> tuple[float, bool]:
        """Grow the generation [lo, n) by the parameters' rule; (matter area, reached)."""
        p = self.params
        common = (self.x, self.y, self.r, lo, self.n, self.small, self.large, self.nxt,
                  self.hx, self.hy, self.disc, p.r_max, self.rmax_small, self.rmax_large)
        if p.growth == "exact":
            area, reached = _k.grow_exact(*common, area, area_stop)
        else:
            area, reached = _k.grow_stepwise(*common, p.dr, area, area_stop)
        self._adapt_index(lo)
        return area, reached


def pack_plane_arrays(
    params: PackingParams | ISAParams, rng: np.random.Generator, *, warn: bool = True
) -> PlaneArrays:
    """Pack one plane of circles; the arrays-only core of :func:`pack_plane`.

    Parameters
    ----------
    params : PackingParams or ISAParams
        Domain, seeds, growth rule and target void ratio (``ISAParams.packing_params``;
        a whole ISAParams reads the same fields).
    rng : numpy.random.Generator
        Source of every random number the plane uses.
    warn : bool
        Warn (PackingWarning) if the plane stops short of its target; the stacking
        passes False and warns once for the whole stack.
    """
    plane = PlaneState(params, max(1024, 16 * params.first_seeds))
    done = run_generations(
        plane,
        domain=params.area,
        target=params.target_pvr,
        first=params.first_seeds,
        seeds_for=params.seeds_for,
        seed_measure=math.pi * params.r0**2,
        new_measure=lambda lo, n: (n - lo) * math.pi * params.r0**2,
        draw=lambda k: (rng.random((k, 2)),),
        batch_size=_batch_size,
        stalled=_stalled(params.target_pvr),
        warn=warn,
        stacklevel=3,
    )
    n = plane.n
    gen = generation_labels(done.starts, n)
    r_out = plane.r[:n].copy()
    # Sum the area again from the radii: the running sum only steered the stop.
    pvr = 1.0 - float(np.sum(math.pi * r_out**2)) / params.area
    return PlaneArrays.circles(plane.x[:n].copy(), plane.y[:n].copy(), r_out, gen, pvr,
                               len(done.starts), done.reached)


def pack_plane(params: ISAParams, seed: int | np.random.SeedSequence = 0) -> xr.Dataset:
    """Pack one plane of circles (or ellipses) by touch-and-stop growth.

    Parameters
    ----------
    params : ISAParams
        Domain (disc or rectangle), seed schedule, growth rule, target PVR.
    seed : int or numpy.random.SeedSequence
        Seed of the plane's random stream.

    Returns
    -------
    xarray.Dataset
        Dim ``circle`` with ``x``, ``y``, ``r`` (mm) and ``generation``; for
        ``shape = "ellipse"`` (the ellipse packer), dim ``ellipse`` with ``x``, ``y``,
        ``a``, ``b``, ``angle``, ``c`` and ``generation``. Attrs ``pvr`` (achieved
        planar void ratio), ``n_generations`` and ``reached_target``.

    Warns
    -----
    PackingWarning
        If no new seed finds room before the target is reached; the plane then
        records the void ratio it reached.

    Examples
    --------
    >>> from isa_data import ISAParams, pack_plane
    >>> plane = pack_plane(ISAParams(diameter=20, target_pvr=0.5), seed=3)
    >>> bool(abs(plane.attrs["pvr"] - 0.5) < 1e-6)
    True
    """
    from .stacking import plane_packer  # stacking imports this module

    rng = np.random.default_rng(seed)
    p = plane_packer(params)(params.packing_params, rng)
    mm = {"units": "mm"}
    if params.shape == "circle":
        dim = "circle"
        shape_vars = {"r": (dim, p.r, {**mm, "long_name": "circle radius"})}
    else:
        dim = "ellipse"
        shape_vars = {
            "a": (dim, p.a, {**mm, "long_name": "major semi-axis"}),
            "b": (dim, p.b, {**mm, "long_name": "minor semi-axis"}),
            "angle": (dim, p.angle, {"units": "rad",
                                     "long_name": "direction of a, counter-clockwise from x"}),
            "c": (dim, p.c, {**mm, "long_name": "vertical semi-axis of the 3D particle"}),
        }
    return xr.Dataset(
        {
            "x": (dim, p.x, {**mm, "long_name": f"{dim} centre x"}),
            "y": (dim, p.y, {**mm, "long_name": f"{dim} centre y"}),
            **shape_vars,
            "generation": (dim, p.generation,
                           {"units": "1", "long_name": "generation (0 = first)"}),
        },
        attrs={
            "pvr": p.pvr,
            "target_pvr": params.target_pvr,
            "n_generations": p.n_generations,
            "reached_target": int(p.reached_target),
            "isa_params": params.to_json(),
        },
    )
