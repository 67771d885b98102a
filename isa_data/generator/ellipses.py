"""Step 1 of the ISA method for ellipses: 2D touch-and-stop packing of ellipses.

The circle packer (:mod:`.packing`, ``docs/method.md`` section 1) with the method's
other particle shape. Everything but the shape is the same: generations of seeds
drawn uniformly in the bounding box and kept in void space (the author's schedule by
planar void ratio), only the newest generation grows, touch-and-stop against the other
particles and the domain edge, and the plane stops as soon as its planar void ratio
reaches the target, even in the middle of a generation; ``growth="exact"`` (contacts as
events, the continuous limit) or ``"stepwise"`` (the paper's sweeps of step ``dr``).

Each seed draws an aspect ratio k (``aspect_ratio``, or uniform in
[``aspect_ratio``, ``aspect_ratio_max``]) and the direction of its major axis
(uniform in [0, pi) when ``orientation`` is None, else normal about ``orientation``
with standard deviation ``orientation_spread``, degrees) and grows self-similarly:
minor semi-axis b = s, major a = k s, starting at s = r0 and advancing s by ``dr`` per
step. A seed is kept where its own ellipse at scale r0 + dr fits in the domain and
overlaps no particle. ``r_max`` caps the major semi-axis. Contacts are exact
(Perram-Wertheim contact function; see :mod:`._ellipse_kernels`).

Random numbers: seed centres come from ``rng`` exactly as in the circle packer, and
the shapes from a second stream derived from the same seed (a fixed spawn key), so
that an aspect ratio of 1 repeats the circle packer's plane (to round-off) and a sweep
of shape parameters with one seed keeps the same candidate centres.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import ISAParams, PackingParams, largest_aspect_ratio
from . import _ellipse_kernels as _ek
from . import _packing_kernels as _k
from ._generations import generation_labels, run_generations
from .packing import (
    _OCCUPANCY,
    _REGRID,
    PlaneArrays,
    _batch_size,
    _stalled,
    cell_size,
    domain_geometry,
)

__all__ = ["EllipsePlaneState", "pack_ellipse_plane_arrays", "third_semi_axis"]

#: Spawn key (appended to the plane's) of the stream the shapes are drawn from.
_SHAPE_STREAM = 0x454C4C  # "ELL"
#: Particles of major semi-axis above this many fine cells go to the cover grid, and the
#: cover grid's cell in fine cells (it is rebuilt with the fine grid when that refines,
#: so that its cells stay in proportion to the particles). A smaller threshold than the
#: circle packer's (1.0) keeps the fine grid's ring searches to one ring around the cell;
#: measured with benchmarks/bench_ellipses.py (0.35-1.0 and 1-3 give within 10 %).
_LARGE_RADIUS = 0.7
_COVER_CELL = 2.0


def third_semi_axis(a: np.ndarray, b: np.ndarray, rule: str) -> np.ndarray:
    """Vertical semi-axis c of the ellipsoid made from an ellipse (a >= b), mm.

    ``"minor"`` (the default of :class:`~isa_data.ISAParams`): c = b. Asphalt
    aggregate is compacted: a grain settles with its longest dimension in the plane
    and its thickness vertical, so no vertical axis should exceed the in-plane ones
    (the order length >= width >= thickness of flat-and-elongated particle
    classifications such as ASTM D4791). c = b adds no flatness the packing did not
    make (a prolate spheroid lying flat, a circle of the packing giving its sphere),
    keeps the ellipse as the ellipsoid's mid-plane section, and keeps the stacking
    step h_max (1 - mu) set by sizes of the plane that touch-and-stop controls.
    ``"major"``: c = a (an oblate spheroid standing on edge, tall planes);
    ``"mean"``: c = sqrt(a b), the ellipsoid of the volume of the sphere on the
    equal-area circle.

    Examples
    --------
    >>> import numpy as np
    >>> third_semi_axis(np.array([2.0]), np.array([0.5]), "mean")
    array([1.])
    """
    if rule == "minor":
        return np.array(b, dtype=np.float64, copy=True)
    if rule == "major":
        return np.array(a, dtype=np.float64, copy=True)
    if rule == "mean":
        return np.sqrt(np.asarray(a) * np.asarray(b))
    raise ValueError(
        f"third_axis = {rule!r} is not known; use one of ('minor', 'major', 'mean')."
    )


def _shape_stream(rng: np.random.Generator) -> np.random.Generator:
    """The generator the seeds' shapes are drawn from, derived without touching ``rng``."""
    seq = getattr(rng.bit_generator, "seed_seq", None)
    if isinstance(seq, np.random.SeedSequence):
        return np.random.default_rng(np.random.SeedSequence(
            seq.entropy, spawn_key=(*seq.spawn_key, _SHAPE_STREAM), pool_size=seq.pool_size))
    # A generator without a seed sequence (built from a raw state): one draw seeds it.
    return np.random.default_rng(rng.integers(0, 2**63))


def draw_shapes(params: PackingParams | ISAParams, rng: np.random.Generator,
                n: int, directions: np.random.Generator | None = None,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Aspect ratios and major-axis directions (cos, sin) of ``n`` candidate seeds.

    The directions come from ``directions`` if given, else from ``rng`` after the aspect
    ratios (the 2D packers' order, a batch at a time)."""
    if params.aspect_ratio_max is None or params.aspect_ratio_max == params.aspect_ratio:
        k = np.full(n, params.aspect_ratio)
    else:
        k = params.aspect_ratio + (params.aspect_ratio_max - params.aspect_ratio) * rng.random(n)
    d = rng if directions is None else directions
    if params.orientation is None:
        theta = math.pi * d.random(n)
    else:
        theta = math.radians(params.orientation) + math.radians(
            params.orientation_spread) * d.standard_normal(n)
    return k, np.cos(theta), np.sin(theta)


class EllipsePlaneState:
    """The ellipses of one plane being packed, with their spatial index.

    The ellipse counterpart of :class:`~isa_data.generator.packing.PlaneState`: a fine
    grid of the small particles filed by centre (the major semi-axis as the bounding
    radius), refined as the plane fills, and a cover grid of the large ones (see
    :mod:`._ellipse_kernels`). The index decides speed only, never a result.
    """

    def __init__(self, params: PackingParams | ISAParams, capacity: int = 1024) -> None:
        self.params = params
        self.hx, self.hy, self.disc = domain_geometry(params)
        self.k_max = largest_aspect_ratio(params)
        self.base = cell_size(params)
        self.min_cell = 2.0 * (params.r0 + params.dr)
        self._set_small_cell(self.base)
        self.x, self.y, self.a, self.b, self.co, self.si, self.k = (
            np.empty(capacity) for _ in range(7))
        self.nxt = np.empty(capacity, dtype=np.int64)
        self.n = 0
        self.n_large = 0
        self.large, self.amax_large = _ek.build_cover(self.x, self.y, self.a, 0, 0.0, self.hx,
                                                      self.hy, _COVER_CELL * self.base)
        self.amax_small = 0.0  # largest major semi-axis in the fine grid's finished generations

    def _set_small_cell(self, cs: float) -> None:
        self.small = _k.empty_grid(self.hx, self.hy, cs)
        self.threshold = max(_LARGE_RADIUS * cs, self.k_max * (self.params.r0 + self.params.dr))

    def _adapt_index(self, lo: int) -> None:
        """File the grown generation [lo, n): its large particles go to the cover grid,
        or both grids are rebuilt when the small particles have become dense (the same
        rule as ``PlaneState._adapt_index``)."""
        n_small = self.n - self.n_large
        ideal = max(math.sqrt(_OCCUPANCY * self.params.area / max(n_small, 1)), self.min_cell)
        if ideal < _REGRID * self.small[1]:
            self._set_small_cell(ideal)
            self.amax_small = _ek.refile_small(self.x, self.y, self.a, self.n, self.threshold,
                                               self.small, self.nxt, self.hx, self.hy)
            self.large, self.amax_large = _ek.build_cover(
                self.x, self.y, self.a, self.n, self.threshold, self.hx, self.hy,
                _COVER_CELL * self.small[1])
        else:
            self.amax_small = max(self.amax_small, _ek.demote(
                self.x, self.y, self.a, lo, self.n, self.threshold, self.small, self.nxt,
                self.hx, self.hy))
            self.large, added = _ek.extend_cover(self.large, self.x, self.y, self.a, lo, self.n,
                                                 self.threshold, self.hx, self.hy)
            self.amax_large = max(self.amax_large, added)
        self.n_large = int(np.count_nonzero(self.a[:self.n] > self.threshold))

    def _reserve(self, extra: int) -> None:
        if self.n + extra > self.x.size:
            cap = max(2 * self.x.size, self.n + extra)
            self.x, self.y, self.a, self.b, self.co, self.si, self.k, self.nxt = (
                np.resize(v, cap) for v in (self.x, self.y, self.a, self.b, self.co, self.si,
                                            self.k, self.nxt))

    def place_seeds(self, cand: np.ndarray, k: np.ndarray, co: np.ndarray, si: np.ndarray,
                    want: int) -> int:
        """Accept up to ``want`` candidates (centres as uniforms in [0, 1)^2, aspect
        ratios, axis directions); return how many candidates were used."""
        p = self.params
        self._reserve(want)
        px = -self.hx + 2.0 * self.hx * cand[:, 0]
        py = -self.hy + 2.0 * self.hy * cand[:, 1]
        self.n, used = _ek.place_seeds(
            self.x, self.y, self.a, self.b, self.co, self.si, self.k, self.n, self.small,
            self.large, self.nxt, px, py, k, co, si, want, p.r0, p.r0 + p.dr, self.hx, self.hy,
            self.disc, max(self.amax_small, self.k_max * p.r0), self.amax_large)
        return used

    def grow(self, lo: int, area: float, area_stop: float) -> tuple[float, bool]:
        """Grow the generation [lo, n) by the parameters' rule; (matter area, reached)."""
        p = self.params
        common = (self.x, self.y, self.a, self.b, self.co, self.si, self.k, lo, self.n,
                  self.small, self.large, self.nxt, self.hx, self.hy, self.disc, p.r_max,
                  self.amax_small, self.amax_large)
        if p.growth == "exact":
            area, reached = _ek.grow_exact(*common, area, area_stop)
        else:
            area, reached = _ek.grow_stepwise(*common, p.dr, area, area_stop)
        self._adapt_index(lo)
        return area, reached


def pack_ellipse_plane_arrays(params: PackingParams | ISAParams,
                              rng: np.random.Generator, *, warn: bool = True) -> PlaneArrays:
    """Pack one plane of ellipses by touch-and-stop growth.

    Parameters
    ----------
    params : PackingParams or ISAParams
        Domain, seeds, growth rule, target void ratio, and the shapes: aspect ratio
        (fixed or a uniform range), orientation (uniform or a preferred direction with
        a normal spread, degrees) and the rule for the third semi-axis.
    rng : numpy.random.Generator
        Source of the plane's random numbers (the shapes use a stream derived from its
        seed sequence, see the module docstring).

    Returns
    -------
    PlaneArrays
        Centres, semi-axes ``a`` >= ``b``, ``angle`` of ``a`` (radians in [0, pi)),
        vertical semi-axis ``c`` (``params.third_axis``), generation, the planar void
        ratio reached (area pi a b per ellipse), the number of generations and
        whether the target was reached.

    Warns
    -----
    PackingWarning
        If no new seed finds room before the target is reached.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data import ISAParams
    >>> params = ISAParams(diameter=20, target_pvr=0.5, shape="ellipse", aspect_ratio=2)
    >>> plane = pack_ellipse_plane_arrays(params, np.random.default_rng(3))
    >>> bool(abs(plane.pvr - 0.5) < 1e-6), bool(np.allclose(plane.a, 2 * plane.b))
    (True, True)
    """
    shapes = _shape_stream(rng)
    plane = EllipsePlaneState(params, max(1024, 16 * params.first_seeds))

    def draw(k: int) -> tuple:
        cand = rng.random((k, 2))
        return (cand, *draw_shapes(params, shapes, k))

    done = run_generations(
        plane,
        domain=params.area,
        target=params.target_pvr,
        first=params.first_seeds,
        seeds_for=params.seeds_for,
        seed_measure=math.pi * plane.k_max * params.r0**2,  # the largest a seed starts with
        new_measure=lambda lo, n: float(np.sum(plane.k[lo:n])) * math.pi * params.r0**2,
        draw=draw,
        batch_size=_batch_size,
        stalled=_stalled(params.target_pvr),
        warn=warn,  # the stacking passes False and warns once for all its planes
        stacklevel=2,
    )
    n = plane.n
    gen = generation_labels(done.starts, n)
    a = plane.a[:n].copy()
    b = plane.b[:n].copy()
    angle = np.mod(np.arctan2(plane.si[:n], plane.co[:n]), math.pi)
    angle[angle >= math.pi] = 0.0  # mod of a tiny negative angle rounds to pi
    pvr = 1.0 - float(np.sum(math.pi * a * b)) / params.area
    return PlaneArrays(plane.x[:n].copy(), plane.y[:n].copy(), a, b, angle,
                       third_semi_axis(a, b, params.third_axis), gen, pvr, len(done.starts),
                       done.reached)
