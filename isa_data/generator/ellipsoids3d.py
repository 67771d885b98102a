"""Ellipsoids in the direct 3D touch-and-stop packing.

The particle state :func:`isa_data.generator.direct3d.pack_direct3d` drives when
``shape = "ellipse"``; the generation loop (seeds in void space by the schedule of void
ratio, growth, the stop at the target 3D void ratio) is the sphere packing's, unchanged.

Shapes. Each seed draws, as the 2D ellipse packer's seeds do
(:mod:`isa_data.generator.ellipses`), an aspect ratio k (``aspect_ratio``, or uniform
in [``aspect_ratio``, ``aspect_ratio_max``]) and the direction of its major axis in the
horizontal plane (uniform in [0, pi) when ``orientation`` is None, else normal about
``orientation`` with ``orientation_spread``, degrees). It grows self-similarly at scale
s: horizontal semi-axes a = k s along that direction and b = s across it, vertical
semi-axis c from ``third_axis`` (``"minor"``: c = b, the default; ``"major"``: c = a;
``"mean"``: c = sqrt(a b)), from s = r0. ``r_max`` caps the largest semi-axis, a.
A seed is kept where its own ellipsoid at scale r0 + dr lies inside the volume and
overlaps no particle. Contacts are exact (Perram-Wertheim, see
:mod:`._ellipsoid3d_kernels`) in both growth rules; the walls bound the ellipsoid's
support along each face normal, and the cylinder side its horizontal shadow, the
mid-plane ellipse.

Not isotropic. The particle table (:class:`~isa_data.generator.particles.Particles`)
holds ellipsoids with the c axis vertical, turned only about z by ``angle``. With
aspect ratio above 1 every particle is elongated in the horizontal plane and, with the
default c = b, flattened vertically: a direct packing of such particles is
transversely isotropic about z at best (horizontal orientations uniform), not
isotropic, and delta_z differs from delta_x and delta_y in general. An isotropic
direct packing of ellipsoids needs a random 3D orientation of each particle, i.e. a
tilt of the c axis in the table, the sampler, the geometry and the meshes; that is
out of scope here. The kernels take shape matrices in general 3x3 form, so a tilt
would change the shape of a particle (``unit_shape``) and the cylinder-side limit
(which uses the vertical c axis), not the contact solvers.

Random numbers: candidate centres come from the packing's stream exactly as for
spheres, each tried once in order (those a batch does not reach go to the next); the
aspect ratios and the directions each from a stream of its own, derived from the same
seed (children of the 2D packer's shape stream), one value a candidate, so that how
the batches are cut never changes a packing. An aspect ratio of 1 therefore repeats the
sphere packing (two spheres take the sphere packer's closed-form contacts).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..params import ISAParams, largest_aspect_ratio
from .particles import Particles

__all__ = ["EllipsoidVolume"]


class EllipsoidVolume:
    """The ellipsoids of one volume being packed, with their spatial index.

    The ellipsoid counterpart of the sphere packer's state (``direct3d._Volume``),
    driven through the same members by the same loop: ``n``, ``seed_volume``,
    ``place_seeds``, ``seeds_volume``, ``grow`` and ``table``. Particles are filed in
    the sphere packer's level index by their bounding sphere (the largest semi-axis);
    the index decides speed only, never a result.
    """

    def __init__(self, params: ISAParams, first: int, threads: int,
                 pool: ThreadPoolExecutor | None, rng: np.random.Generator) -> None:
        from . import _direct3d_kernels as dk
        from . import _ellipsoid3d_kernels as k
        from .direct3d import volume
        from .ellipses import _shape_stream

        self.k, self.dk = k, dk
        self.params = params
        self.threads = threads
        self.pool = pool
        self.rng = rng
        # The shapes' streams (see draw), derived without touching the centres' stream.
        self._aspects, self._directions = _shape_stream(rng).spawn(2)
        self._left = (np.empty((0, 3)), np.empty(0), np.empty(0), np.empty(0))
        sx, sy = params.extent
        self.hx, self.hy, self.h = sx / 2.0, sy / 2.0, params.height
        self.disc = params.domain == "disc"
        self.volume = volume(params)
        self.k_max = largest_aspect_ratio(params)
        kc_max = float(self._third(np.array([self.k_max]))[0])
        #: Largest volume a seed starts with (the loop never lets seeds alone cross the
        #: target).
        self.seed_volume = 4.0 / 3.0 * math.pi * self.k_max * kc_max * params.r0**3
        self._build_index(first)
        capacity = max(1024, 16 * first)
        self.x, self.y, self.z, self.s, self.a, self.kk, self.kc, self.co, self.si = (
            np.empty(capacity) for _ in range(9))
        self.rows = np.empty((capacity, 4))  # (x, y, z, a) of each particle, for the queries
        self.nxt = np.empty(capacity, dtype=np.int64)
        self.lev = np.empty(capacity, dtype=np.int64)
        self.n = 0

    def _third(self, k: np.ndarray) -> np.ndarray:
        """Unit-scale vertical semi-axes of seeds of aspect ratios k (b = 1)."""
        from .ellipses import third_semi_axis

        return third_semi_axis(k, np.ones_like(k), self.params.third_axis)

    # ------------------------------------------------------------------ the index
    def _ideal_cell(self, n: int) -> float:
        from .direct3d import _FINE_CELL, _MAX_CELLS

        p = self.params
        return max(_FINE_CELL * (self.volume / max(n, 1)) ** (1.0 / 3.0),
                   2.0 * self.k_max * (p.r0 + p.dr), (self.volume / _MAX_CELLS) ** (1.0 / 3.0))

    def _build_index(self, n_expected: int) -> None:
        c0 = self._ideal_cell(n_expected)
        largest = min(self.params.r_max, max(self.hx, self.hy, self.h / 2.0))
        n_levels = 1 + max(0, math.ceil(math.log2(max(2.0 * largest / c0, 1.0))))
        from . import _direct3d_kernels as dk

        self.index = dk.new_index(self.hx, self.hy, self.h, c0, n_levels)

    def _map(self, func: Callable[[int, int], None], n: int) -> None:
        from .direct3d import map_on_pool

        map_on_pool(self.pool, self.threads, func, n)

    def _reserve(self, extra: int) -> None:
        from .direct3d import grown

        if self.n + extra > self.x.size:
            (self.x, self.y, self.z, self.s, self.a, self.kk, self.kc, self.co, self.si,
             self.nxt, self.lev, self.rows) = grown(
                (self.x, self.y, self.z, self.s, self.a, self.kk, self.kc, self.co, self.si,
                 self.nxt, self.lev, self.rows), self.n, max(2 * self.x.size, self.n + extra))

    def _arrays(self) -> tuple:
        return (self.x, self.y, self.z, self.s, self.a, self.kk, self.kc, self.co, self.si)

    # ------------------------------------------------------------------ the loop's members
    def draw(self, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The next ``count`` candidates: centres (uniforms in [0, 1)^3) and shapes (aspect
        ratio, major-axis cos and sin), those the last batch did not reach first.

        Centres come from the packing's stream, aspect ratios and directions each from a
        stream of its own, one value a candidate: every candidate is tried once, in
        order, with the same shape however the batches are cut."""
        from .ellipses import draw_shapes

        left = self._left
        fresh = max(count - left[0].shape[0], 0)
        drawn = (self.rng.random((fresh, 3)),
                 *draw_shapes(self.params, self._aspects, fresh, self._directions))
        if left[0].shape[0] == 0:
            return drawn
        return tuple(np.concatenate([a, b]) for a, b in zip(left, drawn, strict=True))

    def place_seeds(self, cand: np.ndarray, ck: np.ndarray, cco: np.ndarray, csi: np.ndarray,
                    want: int) -> int:
        """Accept up to ``want`` of the candidates (centres as uniforms in [0, 1)^3, and
        their shapes); return how many were used (those after stay for the next batch)."""
        k, p = self.k, self.params
        self._reserve(want)
        ckc = self._third(ck)
        margin = p.r0 + p.dr
        ok = np.empty(cand.shape[0], dtype=np.bool_)
        arrays, n = self._arrays(), self.n
        self._map(lambda lo, hi: k.screen_candidates(
            cand, ck, ckc, cco, csi, lo, hi, ok, *arrays, n, self.index, self.nxt, margin,
            self.hx, self.hy, self.h, self.disc), cand.shape[0])
        self.n, used = k.accept_seeds(cand, ck, ckc, cco, csi, ok, *arrays, self.rows, n,
                                      self.index, self.nxt, self.lev, want, p.r0, margin,
                                      self.hx, self.hy, self.h)
        self._left = (cand[used:], ck[used:], cco[used:], csi[used:])
        return used

    def seeds_volume(self, lo: int) -> float:
        """Volume of the seeds [lo, n) (scale r0)."""
        return float(np.sum(self.kk[lo:self.n] * self.kc[lo:self.n])) * (
            4.0 / 3.0 * math.pi * self.params.r0**3)

    def grow(self, lo: int, vol: float, vol_stop: float) -> tuple[float, bool]:
        """Grow the generation [lo, n) by the parameters' rule; (matter volume, reached)."""
        k, dk, p = self.k, self.dk, self.params
        hi = self.n
        arrays = self._arrays()
        mates, mnxt = dk.mates_grid(self.x, self.y, self.z, lo, hi, self.hx, self.hy, self.h)
        s_lim = np.empty(hi - lo)
        self._map(lambda a, b: k.static_limits(
            a, b, s_lim, *arrays, self.rows, lo, hi, self.index, self.nxt, mates, mnxt,
            self.hx, self.hy, self.h, self.disc, p.r_max), hi - lo)
        slack = 0.0 if p.growth == "exact" else p.dr
        offsets, nb, nv, hr, rev = k.mate_pairs(self.x, self.y, self.z, self.kk, self.kc, self.co,
                                                self.si, lo, hi, s_lim, slack, mates, mnxt,
                                                self.hx, self.hy)
        grown = (self.s, self.a, self.kk, self.kc, self.co, self.si, lo, hi, s_lim, offsets, nb,
                 nv, hr)
        if p.growth == "exact":
            vol, reached = k.grow_exact(*grown, rev, vol, vol_stop)
        else:
            vol, reached = k.grow_stepwise(*grown, p.dr, vol, vol_stop)
        from .direct3d import _REGRID

        if self._ideal_cell(self.n) < _REGRID * self.index[3][0]:
            self._build_index(self.n)
            dk.file_range(self.x, self.y, self.z, self.a, self.rows, 0, self.n, self.index,
                          self.nxt, self.lev, self.hx, self.hy)
        else:
            dk.refile(self.x, self.y, self.z, self.a, self.rows, lo, self.n, self.index,
                      self.nxt, self.lev, self.hx, self.hy)
        return vol, reached

    def table(self, generation: np.ndarray) -> Particles:
        """The packed ellipsoids (``plane`` = -1)."""
        n = self.n
        s = self.s[:n].copy()
        angle = np.mod(np.arctan2(self.si[:n], self.co[:n]), math.pi)
        angle[angle >= math.pi] = 0.0  # mod of a tiny negative angle rounds to pi
        return Particles(x=self.x[:n].copy(), y=self.y[:n].copy(), z=self.z[:n].copy(),
                         a=self.kk[:n] * s, b=s, c=self.kc[:n] * s, angle=angle,
                         plane=np.full(n, -1, dtype=np.int32), generation=generation)
