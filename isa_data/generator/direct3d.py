"""A direct 3D touch-and-stop packing: spheres (or ellipsoids) grown in the sample
volume itself.

The ISA papers suggest, and do not build, the 3D counterpart of their 2D packing
(``docs/method.md`` sections 1 and 2): spheres grown by touch-and-stop in the volume,
which gives an isotropic material where the stacked planes give a cross-anisotropic
one. This module is that packing, with the 2D packer's model carried over rule by rule
(:mod:`isa_data.generator.packing`):

- The volume is the sample itself: a cylinder of ``diameter`` x ``height`` for
  ``domain = "disc"``, a ``width`` x ``length`` x ``height`` box for ``"rectangle"``;
  x, y from the axis, z from the bottom of the volume. Spheres stop at its walls, so
  the sample has the wall layer of a real core on every face and no floating layers.
- Every generation is seeded in void space: candidates uniform in the bounding box,
  kept where a sphere of radius r0 + dr fits inside the volume and overlaps nothing
  (including the seeds kept before it in the same generation). Only the newest
  generation grows.
- Growth ``"exact"`` is the continuous limit dr -> 0: all growing spheres of a
  generation share one radius, contacts (wall, r_max, an earlier sphere, a mate) are
  events in radius order. ``"stepwise"`` is the paper's rule: sequential sweeps of
  step dr, a sphere seeing the radii its predecessors reached in the same sweep.
- The packing stops as soon as its void ratio VR = 1 - (sum 4/3 pi r^3) / V reaches
  the target (``target_void_ratio``, default ``target_pvr``), even in the middle of a
  generation (the exact rule solves for the common radius at which it is reached).

Seed numbers in 3D. The author's schedule is given per 100 x 100 mm plane: 500 first
seeds (0.05 mm^-2), then 200 / 400 / 600 (0.02 / 0.04 / 0.06 mm^-2) while the planar
void ratio is above 0.45 / 0.35 / below. Two things carry over to a volume:

- The *void ratio bounds* stay as they are. By Delesse's principle the area fraction
  of a random plane section of an isotropic structure equals its volume fraction, so
  a volume at void ratio p is, plane by plane, at the filling stage of a 2D packing at
  PVR p.
- The *densities* are converted so that the seeds have the same mean distance to
  their nearest neighbour as in the plane: that distance sets how far the first
  seeds grow (each one until it meets its nearest mate or a sphere grown before), so
  particles of the direct packing come out the size of the stacked ones and the two
  packings compare at equal particle size. For Poisson points the mean
  nearest-neighbour distance is 1 / (2 sqrt(n_A)) in a plane and
  Gamma(4/3) (4 pi n_V / 3)^(-1/3) in space; equal distances give
  n_V = (6 Gamma(4/3)^3 / pi) n_A^(3/2) = 1.360 n_A^(3/2), i.e. 0.0152 / 0.0038 /
  0.0109 / 0.0200 seeds per mm^3 (1,901 first seeds in a 50 mm cube, then 481 /
  1,360 / 2,498). ``n_first`` and ``schedule``, when given, are seed counts for the
  whole volume and are used as they are.

Cost. In 3D touch-and-stop fills space much less well than in a plane: the first
generation fills about 15 % of a cube (34 % of the author's plane), and later
generations land in ever finer pores, each adding little volume. The number of spheres
rises steeply as the target falls, about x3 per 0.05 of void ratio: 5.91 million in a 50
mm cube at void ratio 0.35, 1.1 x 10^5 in a 40 mm cube at 0.50 (seed 1). Up to a 50 mm
cube it grows with the wall area more than with the volume (the void-rich wall layers
fill with small spheres: 1.13 million in a 25 mm cube at 0.35, 1.73 million in a 30 mm
one); :func:`estimated_spheres` is the fit (to packings made before the rule of the
batches below, which changes each packing and not the statistics), and packings expected
beyond :data:`MAX_SPHERES` or the memory available are refused unless forced
(:func:`check_work_3d`). Coarser seeds barely change the count, given its spread from
seed to seed (a 20 mm cube to 0.45: 50,714 spheres at the default densities, 41,917 at
half of them). A sphere costs 1.7 to 3.1 us of CPU time as this machine's speed drifts
(a 50 mm cube to 0.35, 5.91 million spheres: 10.3 to 18.5 s of CPU time on one thread;
5.8 to 15.1 s wall and 10.7 to 28.2 s of CPU time on two cores, where the second draws
and pre-screens the next pool of candidates while the first runs the generations,
numpy's arrays without huge pages (isa_data._pages; 12.7 to 14.8 s with them,
alternating, two rounds ago); the code before the kernels' numpy error model, 6.9 to
12.4 s in the same spells, slower in 12 of 13 alternating pairs, by 2 to 21 %, median
8 %; 8.9 to 13.2 s before the batches searched the level index a block at a
time and the growth settled most seeds from their own cell (alternating: 7.7 to 8.1
against 8.9 to 9.0 s for the first; the same spheres), 10.9 to 12.9 s before one level
index served every pool, 13.5 to 14.3 s wall alternating with the packer before the
batches kept their unused candidates and the other changes of that round, 16 to 21 s
before the pre-screen gathered its candidates in tile order, 30 to 34 s before the
pools, 80 s before one index search served both screening and static limits), most of
it in screening: 3.4 candidate seeds are tried per sphere placed and about 1.0 pass the
pre-screen; see :mod:`isa_data.generator._direct3d_kernels`.

Walls. Spheres stop at the walls, so a void-rich layer lines every wall and its voids
run along it. In a cube the six faces are alike and the sampled voids are isotropic
(delta_z within 0.15 % of delta_x and delta_y on a 50 mm cube at void ratio 0.35). In
a cylinder the side wall outweighs the caps (twice their area when the diameter equals
the height), and over the whole sample delta_z comes out a few per cent above
delta_x and delta_y (2.6 % for a 24 mm cylinder); its interior is isotropic.

Ellipsoids. With ``shape = "ellipse"`` the same loop drives an ellipsoid state
(:mod:`isa_data.generator.ellipsoids3d`) instead of the spheres': each seed draws an
aspect ratio and a horizontal orientation as 2D ellipses do, grows self-similarly
(a = k s, b = s, c by ``third_axis``) and stops at exact Perram-Wertheim contacts
(:mod:`isa_data.generator._ellipsoid3d_kernels`) in both growth rules. The c axis is
vertical (the particle table has no tilt), so such a packing is not isotropic in
general: with aspect ratio 2 and c = b, a 10 mm cube at void ratio 0.5 has delta_z
5.5 % below the mean of delta_x and delta_y (benchmarks/bench_ellipsoids3d.py --side 10
--target 0.5; 4.9 % before the batches kept their unused candidates). An
aspect ratio of 1 gives the sphere packing bit for bit.

Random stream. The packing draws every number from ``numpy.random.default_rng`` of the
seed's ``SeedSequence``, in one order that does not depend on ``threads``: the threads
only screen candidate seeds against the spheres already placed and compute per-sphere
limits, each writing its own rows, so the packing is bit-identical for any thread count.
Candidates are tried one by one in the stream's order, each once, in the generation
seeding when it comes up: a batch stops at the last seed it needs and the candidates
after it are the next batch's, so that how the loop cuts its batches decides speed only
(until then each batch dropped them: a 6 mm cube, with about 4 seeds a generation, drew
and pre-screened 15.8 million candidates to try 0.94 million, and took 5.4 s on one
thread; now 1.9 s). Spheres draw their candidates ahead, a pool at a time (a prefix of
the same stream: ``rng.random((a, 3))`` then ``rng.random((b, 3))`` gives the rows of
``rng.random((a + b, 3))``), and with two threads or more the next pool is pre-screened
on the other threads while the generations run on the caller's.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from .._pages import without_huge_pages
from .._threads import resolve_threads, slabs
from ..params import (
    AUTHOR_AREA,
    AUTHOR_FIRST_DENSITY,
    AUTHOR_SCHEDULE,
    ISAParams,
    WorkLimitError,
    _available_memory,
    largest_aspect_ratio,
)
from ._generations import generation_labels, run_generations
from .particles import Particles

__all__ = [
    "MAX_SPHERES",
    "NEAREST_NEIGHBOUR_FACTOR",
    "check_work_3d",
    "estimated_spheres",
    "first_seeds_3d",
    "pack_direct3d",
    "seed_schedule_3d",
    "target_void_ratio",
    "void_ratio",
    "volume",
]

Progress = Callable[[str, int, int], None]

#: n_V = NEAREST_NEIGHBOUR_FACTOR * n_A^(3/2): the 3D seed density whose Poisson mean
#: nearest-neighbour distance equals that of the 2D density n_A (see the module text).
NEAREST_NEIGHBOUR_FACTOR = 6.0 * math.gamma(4.0 / 3.0) ** 3 / math.pi

#: The level grids (see :mod:`isa_data.generator._direct3d_kernels`): the finest cells
#: are _SNAP_CELL (the snapshot's), _INDEX_CELL (the level index's of the spheres since)
#: or _FINE_CELL (the ellipsoids' one index) x the mean spacing of the spheres they hold,
#: never below 2 (r0 + dr) nor so small that the finest level would have more than
#: _MAX_CELLS cells; levels double up to the largest radius possible in the volume. A
#: grid is built anew when its ideal finest cell has shrunk below _REGRID x the current
#: one. Measured with one level index for all spheres (a 25 mm cube to 0.35, one thread,
#: CPU time): 0.6 / 0.8 / 1.2 took 7.3 / 7.8 / 8.5 s (at 1.2 a passing candidate read 40
#: spheres of the finest level). With the snapshot and the pools, on a 50 mm cube to 0.35
#: on two threads (the same session, load 1.0 to 1.5): (snapshot, index) 0.6, 0.6 took
#: 20.8 s wall, 36.2 s CPU; 1.0, 1.0 18.1 s, 32.0 s; 1.0, 0.8 18.6 s; 1.2, 1.0 18.8 s;
#: 0.8, 1.0 19.9 s; 1.0, 1.2 19.6 s. Since the level index is filed once for every pool
#: (searched from the pool's snapshot up), finer index cells pay: its searches took 5.5
#: to 5.9 s of the generations' thread at 0.7 and 0.85 against 5.9 to 6.1 s at 1.0 (three
#: rounds alternating 0.6 / 0.7 / 0.85 / 1.0; 0.6 6.1 s, filing 1.2 against 1.0 s), and
#: snapshots 0.8 / 1.0 / 1.2 with index 0.8 within the noise. Tiles and their cutoff
#: scale with the snapshot's cell. 2^25 cells of int32 are 128 MiB.
_FINE_CELL = 0.6
_SNAP_CELL = 1.0
_INDEX_CELL = 0.8
_MAX_CELLS = 1 << 25
_REGRID = 0.8
#: ... and the snapshot below _SNAP_REGRID x: a snapshot built anew scatters every row
#: (where a merge streams them), and the generations' thread waits for it at a
#: hand-over; three rounds alternating: 0.6 built for 0.53 to 0.55 s against 0.85 to
#: 0.91 s at 0.8 (7 builds instead of 13), the pre-screen as fast (5.97 to 5.99 s
#: against 5.91 to 6.05 s), 10.16 to 10.28 s wall against 10.18 to 10.58 s.
_SNAP_REGRID = 0.6
#: The pool of candidates screened ahead (see :class:`_Volume`): it holds about enough
#: for _RECENT x n1 spheres more than its snapshot's n1 (at the acceptance rate of the
#: last pool), never fewer than _POOL_MIN candidates, and is renewed once more than
#: _RECENT_MAX x n1 spheres are placed since n1 (a pool drawn too large for the rate).
#: Smaller pools keep the level index small (its searches are the generations' thread's
#: largest part) at the cost of more snapshots: a 50 mm cube to 0.35, two threads, five
#: alternating pairs: 0.07 took 10.7 to 11.6 s against 11.6 to 12.7 s at 0.15 (0.05 no
#: better); one thread 18.0 s either way. (Before the batches kept their unused
#: candidates, the pre-screen had no time to spare for more snapshots, and 0.15 was best.)
_RECENT = 0.07
_RECENT_MAX = 0.3
_POOL_MIN = 4096
#: ... and holds candidates for at most _POOL_SPARE x the spheres still expected.
_POOL_SPARE = 1.3
#: Pre-screening tile by tile (_direct3d_kernels.prescreen): tiles that hold about
#: _TILE_FILL of the pool's candidates, of one to _TILE_CELLS finest cells of the
#: snapshot, whose spheres of level _TILE_LEVEL and up within _CUTOFF_CELLS finest cells
#: are read once a tile. Measured on a 50 mm cube at void ratio 0.36 (4.7 M spheres,
#: 1.6 M candidates, one thread, before prescreen gathered its candidates): 0.42 us a
#: candidate, against 0.58 us searching every level for each candidate in Morton order
#: (the candidates' minima: 95 % below 0.10 mm; finest cells 0.23 mm). Tiles of 8 cells
#: put 274 candidates in one in the middle of that packing and 20 in its last pools;
#: 75 a tile pre-screened pools of its snapshots at 0.43, 1.6, 3.9 and 5.9 million
#: spheres in 0.91 to 0.95 x the time (45 and 110: 0.93 to 0.98 x; min of 8 alternating
#: runs in one process).
_TILE_CELLS = 16.0
_TILE_FILL = 75.0
_TILE_LEVEL = 2
_CUTOFF_CELLS = 0.66
#: Candidates in a piece of a pool pre-screened ahead (the threads take pieces in turn),
#: and the fewest for which a pool is pre-screened ahead at all: each hand-over between
#: the threads costs up to the interpreter's switch interval (5 ms) waiting for the GIL,
#: so that pools ahead of any size once made an 8 mm cube 4 times slower on two threads
#: than on one. Two threads, cubes to 0.35 (seed 1, alternating runs): 2^15 took 1.65 /
#: 1.07 / 2.42 and 2.21 s for 6 / 8 / 25 mm, 2^17 2.09 / 1.15 / 3.16 and 2.58 s, 2^13
#: 1.75 / 1.00 / 2.54 and 2.29 s; the 50 mm cube within the noise.
_PIECE = 16384
_AHEAD_MIN = 1 << 15
#: A pool pre-screened ahead is drawn into arrays with room in front for _HEAD_ROOM of its
#: size (and _POOL_MIN more): the unused candidates of the pool before it are copied there
#: at the hand-over, so that the two are one pool without a copy of the whole, and the
#: arrays of a pool are reused for the one after the next (fresh arrays cost page faults:
#: concatenating the pools took 0.76 s of the generations' thread on a 50 mm cube).
_HEAD_ROOM = 0.25
#: Work items per thread-parallel kernel call below which one thread does it all (the
#: ellipsoids' batches).
_MIN_PARALLEL = 2048

# The work of a packing: its number of spheres, fitted (least squares in log N, each
# packing weighted by its side, as large volumes are those refused) to 51 packings at
# the default seeds, r0 and dr: cubes of 8 to 50 mm and cylinders of 8 to 20 mm, void
# ratios 0.30 to 0.50, N = (_PER_MM3 V + _PER_MM2 S) exp(_B1 d + _B2 d^2), d = 0.35 -
# target, S the wall area. The wall layers hold most spheres up to a 50 mm cube (the
# area term is 5 / 6 of it there); about x3 per 0.05 of void ratio less. Measured
# packings lie within 0.61 to 1.8 times the fit (a 50 mm cube to 0.35: 6.04 million,
# 1.24 times; 20 mm cubes to 0.35: 0.48 to 0.76 million with seeds 1 to 3), packed
# before the batches kept their unused candidates (the same statistics: a 10 mm cube to
# 0.45, seeds 1 to 12, 22,213 spheres on average then and 22,230 since; the 50 mm cube
# of seed 1 holds 5.91 million since, 1.21 times the fit).
_PER_MM3 = 6.5
_PER_MM2 = 272.0
_B1 = 23.6
_B2 = 8.1
#: Packings of more spheres are refused unless forced: 25 million is about 7 GiB while
#: it packs (_BYTES_PER_SPHERE) and minutes of CPU time (about 3.5 us a sphere).
MAX_SPHERES = 25_000_000
#: Memory of one sphere while the volume is packed: its arrays (up to twice filled, as
#: they double; the table returned takes four of them) and its row in the snapshot,
#: bytes; and the level grids at most. (A 50 mm cube, 5.91 M spheres, two threads: 1.03
#: to 1.08 GiB peak RSS for the whole run with two pools alive, 0.20 GiB of it before
#: the packing; 1.22 GiB with a second pair of index links filed ahead and the table
#: copied, which took 44 bytes more a sphere here; 6.04 M and 1.30 GiB before the
#: smaller pools; 0.96 GiB before the snapshot.)
_BYTES_PER_SPHERE = 258
#: Ellipsoids (``shape = "ellipse"``), outside the fit of :func:`estimated_spheres`: a
#: 20 mm cube to void ratio 0.45 at aspect ratio 2 (seed 1) held 139,684 of them,
#: 3.2 x the 44,049 spheres of the same cube, at 46 us of CPU time and 236 bytes
#: each (benchmarks/bench_ellipsoids3d.py; peak RSS above a warm-up packing); since
#: the batches keep their unused candidates, 133,360 in 5.97 s, 2.6 x the 50,714
#: spheres of seed 1 then (the counts of one seed spread widely): the larger ratio is
#: kept, the limit errs on the lenient side.
_ELLIPSOIDS_PER_SPHERE = 3.2
_CPU_SECONDS = {"circle": 3.5e-6, "ellipse": 46e-6}
_INDEX_BYTES = 2 * 4 * (_MAX_CELLS * 8 // 7)  # the snapshot's and the level index's


def volume(params: ISAParams) -> float:
    """Volume of the sample (cylinder or box), mm^3."""
    return params.area * params.height


def target_void_ratio(params: ISAParams) -> float:
    """The 3D void ratio at which the packing stops (``target_void_ratio`` or ``target_pvr``)."""
    return params.target_pvr if params.target_void_ratio is None else params.target_void_ratio


def _seeds_in_volume(density_2d: float, params: ISAParams) -> int:
    return max(1, round(NEAREST_NEIGHBOUR_FACTOR * density_2d**1.5 * volume(params)))


def first_seeds_3d(params: ISAParams) -> int:
    """Seeds of the first generation in the volume (``n_first``, or the author's density
    carried over to 3D: see the module text).

    Examples
    --------
    >>> from isa_data import ISAParams
    >>> first_seeds_3d(ISAParams(domain="rectangle", width=50, length=50, height=50))
    1901
    """
    if params.n_first is not None:
        return params.n_first
    return _seeds_in_volume(AUTHOR_FIRST_DENSITY, params)


def seed_schedule_3d(params: ISAParams) -> tuple[tuple[float, int], ...]:
    """Rows (void ratio lower bound, seeds) of later generations in the volume.

    ``schedule`` if given, else the author's rows with the same bounds and the
    densities carried over to 3D (see the module text).

    Examples
    --------
    >>> from isa_data import ISAParams
    >>> seed_schedule_3d(ISAParams(domain="rectangle", width=50, length=50, height=50))
    ((0.45, 481), (0.35, 1360), (0.0, 2498))
    """
    if params.schedule is not None:
        return params.schedule
    return tuple((bound, _seeds_in_volume(n / AUTHOR_AREA, params))
                 for bound, n in AUTHOR_SCHEDULE)


def _wall_area(params: ISAParams) -> float:
    sx, sy = params.extent
    if params.domain == "disc":
        return 2.0 * params.area + math.pi * sx * params.height
    return 2.0 * params.area + 2.0 * (sx + sy) * params.height


def _work_share(vr: float) -> float:
    """exp(_B1 d + _B2 d^2), d = 0.35 - vr: spheres of a packing to void ratio vr,
    relative to one of the same volume to 0.35."""
    d = 0.35 - vr
    return math.exp(_B1 * d + _B2 * d * d)


def estimated_spheres(params: ISAParams) -> int:
    """The number of spheres a direct 3D packing of these parameters is expected to hold.

    A fit to packings at the default seed numbers, ``r0`` and ``dr`` (cubes of 8 to
    50 mm, cylinders of 8 to 20 mm, void ratios 0.30 to 0.50): a term proportional to
    the volume, one to its wall area, and a factor of about 3 per 0.05 of void ratio
    less (see the module text), and never more than the matter volume holds spheres of
    radius ``r0``. Measured packings lie within 0.61 to 1.8 times it (the number of
    spheres of one seed is itself a random quantity); other seed numbers, ``r0`` or
    ``dr`` are not in the fit. Ellipsoids (``shape = "ellipse"``) are not in it either:
    the one case measured, a 20 mm cube to void ratio 0.45 at aspect ratio 2, held 3.2
    times the spheres' count, each particle about 13 times slower (46 against 3.5 us of
    CPU time; ``benchmarks/bench_ellipsoids3d.py``), so for them the estimate and the limit of
    :func:`check_work_3d` are lenient.

    Examples
    --------
    >>> from isa_data import ISAParams
    >>> p = ISAParams(domain="rectangle", width=50, length=50, height=50,
    ...               packing="direct3d", target_void_ratio=0.35)
    >>> 3_000_000 < estimated_spheres(p) < 9_000_000  # 5,910,631 with seed 1
    True
    """
    target = target_void_ratio(params)
    fit = (_PER_MM3 * volume(params) + _PER_MM2 * _wall_area(params)) * _work_share(target)
    # No sphere is smaller than a seed: never more than the matter holds of those.
    most = (1.0 - target) * volume(params) / (4.0 / 3.0 * math.pi * params.r0**3)
    return max(1, round(min(fit, most)))


def check_work_3d(params: ISAParams, *, force: bool = False) -> None:
    """Raise WorkLimitError if a direct 3D packing of these parameters is absurd work.

    Refused (unless ``force``): more seeds per generation than spheres of radius
    ``r0 + dr`` fit in the volume (they could never all be placed), more than
    :data:`MAX_SPHERES` particles expected (:func:`estimated_spheres`; for ellipsoids
    3.2 times it, the one case measured), or more memory than the machine has
    available for them. ``ISAParams.check_work`` (hence ``generate`` and ``isa-data
    generate``) calls it for ``packing = "direct3d"``.

    Examples
    --------
    >>> from isa_data import ISAParams
    >>> check_work_3d(ISAParams(domain="rectangle", width=200, length=200, height=200,
    ...                         packing="direct3d", target_void_ratio=0.3))
    Traceback (most recent call last):
    ...
    isa_data.params.WorkLimitError: ISAParams: a direct 3D packing of 8e+06 mm^3 ...
    """
    if force:
        return
    # The seeds of one generation are disjoint spheres of radius r0 + dr in the volume.
    fit = int(volume(params) / (4.0 / 3.0 * math.pi * (params.r0 + params.dr) ** 3))
    for what, count in (("n_first", first_seeds_3d(params)),
                        *(("schedule seeds", c) for _, c in seed_schedule_3d(params))):
        if count > fit:
            raise WorkLimitError(
                f"ISAParams: {what} = {count:,} seeds per generation cannot all be placed: "
                f"at most {fit:,} spheres of radius r0 + dr = {params.r0 + params.dr:g} mm "
                f"fit in the volume ({volume(params):.6g} mm^3); give fewer seeds, or pass "
                "force=True (CLI --force) to run anyway."
            )
    n = estimated_spheres(params)
    kind = "spheres"
    if params.shape == "ellipse":
        n, kind = round(_ELLIPSOIDS_PER_SPHERE * n), "ellipsoids"
    need = n * _BYTES_PER_SPHERE + _INDEX_BYTES
    what = (f"ISAParams: a direct 3D packing of {volume(params):.6g} mm^3 to void ratio "
            f"{target_void_ratio(params)} is expected to hold about {n:,} {kind}")
    if n > MAX_SPHERES:
        raise WorkLimitError(
            f"{what} (limit {MAX_SPHERES:,}; about {need / 2**30:.1f} GiB and "
            f"{n * _CPU_SECONDS[params.shape] / 60:.0f} min of CPU time); pack a smaller "
            "volume or a higher target void ratio, or pass force=True (CLI --force) to "
            "run anyway."
        )
    available = _available_memory()
    if need > available:
        raise WorkLimitError(
            f"{what}, about {need / 2**30:.1f} GiB, but only {available / 2**30:.1f} GiB "
            "is available; pack a smaller volume or a higher target void ratio, or pass "
            "force=True (CLI --force) to run anyway."
        )


def _seeds_for(schedule: tuple[tuple[float, int], ...], vr: float) -> int:
    for bound, n in schedule:
        if vr > bound:
            return n
    return schedule[-1][1]


def void_ratio(particles: Particles, params: ISAParams) -> float:
    """Void ratio of the volume from the particles' volumes: 1 - sum(V_i) / V.

    Exact for a direct 3D packing, whose particles do not overlap and lie inside.
    """
    return 1.0 - float(np.sum(particles.volume())) / volume(params)


def _check(params: ISAParams) -> None:
    if not isinstance(params, ISAParams):
        raise ValueError(f"params must be an ISAParams, got {type(params).__name__}.")
    if 2.0 * (params.r0 + params.dr) >= params.height:
        raise ValueError(
            f"ISAParams: r0 + dr = {params.r0 + params.dr} mm leaves no room in a volume "
            f"{params.height} mm high; allowed r0 + dr < {params.height / 2} mm."
        )
    if params.shape == "ellipse":
        k = largest_aspect_ratio(params)
        room = min(*params.extent, params.height)
        if 2.0 * k * (params.r0 + params.dr) >= room:
            raise ValueError(
                f"ISAParams: a seed of aspect ratio {k} at scale r0 + dr = "
                f"{params.r0 + params.dr} mm is {2.0 * k * (params.r0 + params.dr)} mm long, "
                f"which the volume's smallest side ({room} mm) cannot be sure to hold; use a "
                "smaller aspect_ratio (aspect_ratio_max) or r0 + dr."
            )


def map_on_pool(pool: ThreadPoolExecutor | None, threads: int,
                func: Callable[[int, int], None], n: int) -> None:
    """func(lo, hi) over range(n), on the pool's threads when there is enough work.

    Each call must write only its own rows, so that the result does not depend on the
    cut; the pool lives as long as the packing (thousands of generations would
    otherwise start thousands of pools).
    """
    if pool is None or n < _MIN_PARALLEL:
        func(0, n)
        return
    list(pool.map(lambda piece: func(*piece), slabs(n, 4 * threads)))


def grown(arrays: tuple[np.ndarray, ...], n: int, cap: int) -> tuple[np.ndarray, ...]:
    """The arrays with room for ``cap`` rows, their first ``n`` rows copied (only what is
    filled: ``np.resize`` would tile the data into the new room)."""
    out = []
    for a in arrays:
        b = np.empty((cap, *a.shape[1:]), dtype=a.dtype)
        b[:n] = a[:n]
        out.append(b)
    return tuple(out)


class _Volume:
    """The spheres of one volume being packed, with the structures that screen seeds.

    A thin owner of the arrays the numba kernels work on, as the 2D packer's
    PlaneState: spheres are appended in order, so a generation is the index range
    [lo, n). Screening works in two parts (see the pool in
    :mod:`isa_data.generator._direct3d_kernels`): a snapshot of the spheres below n1, in
    cell order, against which a pool of candidates drawn ahead from the random stream is
    pre-screened, and a level index of the finished spheres, against which each batch
    is screened from n1 up (:func:`_direct3d_kernels.screen_and_accept`). The pool,
    the snapshot and the index decide speed only, never a result: the candidates are
    the random stream's, in its order.
    """

    def __init__(self, params: ISAParams, first: int, threads: int,
                 rng: np.random.Generator,
                 expected: int = 0) -> None:
        from . import _direct3d_kernels as k

        self.k = k
        self.params = params
        self.threads = threads
        self.rng = rng
        self.first = first
        sx, sy = params.extent
        self.hx, self.hy, self.h = sx / 2.0, sy / 2.0, params.height
        self.disc = params.domain == "disc"
        self.volume = volume(params)
        self.base = (self.volume / first) ** (1.0 / 3.0)
        # Room for the spheres expected, and some: each doubling copies every array.
        capacity = max(1024, 16 * first, min(expected + expected // 4, MAX_SPHERES))
        # f: each sphere's static limit but for its mates (screen_and_accept).
        self.x, self.y, self.z, self.r, self.f = (np.empty(capacity) for _ in range(5))
        self.rows = np.empty((capacity, 4))  # (x, y, z, r) of each sphere, for the queries
        self.nxt = np.empty(capacity, dtype=np.int32)
        self.lev = np.empty(capacity, dtype=np.int64)
        self.n = 0
        self.gen_lo = 0  # first sphere of the generation being seeded
        # The grid of that generation's seeds (screen_and_accept), made at its first batch.
        self._mates_lo = -1
        self._mates: tuple | None = None
        self._mnxt = np.empty(0, dtype=np.int64)
        self._block = k.block_buffers()  # the batches' work arrays
        self.matter = 0.0  # volume of the spheres below gen_lo
        # The snapshot of the spheres below n1 (buffers reused from one to the next), the
        # level index of those since, and the pool of candidates pre-screened.
        self.n1 = 0
        self._lag = 0  # spheres below gen_lo and above n1 when the pool came into use
        # With more than one thread, the next pool is pre-screened on the others while
        # this thread runs the generations (whose kernels then run on it alone).
        self.bg = ThreadPoolExecutor(max_workers=threads - 1) if threads > 1 else None
        self.ahead: _Ahead | None = None
        self.snap = None  # (start, rows, offsets, dims, cs, rmax): _direct3d_kernels
        self._snap_n = 0
        self.index = self._new_index(first)
        self.cand = np.empty((0, 3))
        self.pre_ok = np.empty(0, dtype=np.bool_)
        self.pre_best = np.empty(0)
        # The (cand, ok, best) arrays the pool in use lies in, if they may be reused, and a
        # free set for the next pool ahead.
        self._pool_arrays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._spare: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.cursor = 0
        self._used = self._placed = 0  # candidates used and seeds placed since the pool

    def _ideal_cell(self, n: int, snapshot: bool = False) -> float:
        p = self.params
        fine = _SNAP_CELL if snapshot else _INDEX_CELL
        return max(fine * (self.volume / max(n, 1)) ** (1.0 / 3.0),
                   2.0 * (p.r0 + p.dr), (self.volume / _MAX_CELLS) ** (1.0 / 3.0))

    def _levels(self, n_expected: int, snapshot: bool = False) -> tuple[float, int]:
        """(finest cell, levels) of an index (or snapshot) sized for ``n_expected`` spheres."""
        c0 = self._ideal_cell(n_expected, snapshot)
        largest = min(self.params.r_max, self.hx, self.hy, self.h / 2.0)
        return c0, 1 + max(0, math.ceil(math.log2(max(largest / c0, 1.0))))

    def _new_index(self, n_expected: int) -> tuple:
        return self.k.new_index(self.hx, self.hy, self.h, *self._levels(n_expected))

    def _map(self, func: Callable[[int, int], None], n: int) -> None:
        # The generations' kernels run on this thread: the others pre-screen ahead.
        func(0, n)

    def _reserve(self, extra: int) -> None:
        if self.n + extra > self.x.size:
            self.x, self.y, self.z, self.r, self.f, self.nxt, self.lev, self.rows = grown(
                (self.x, self.y, self.z, self.r, self.f, self.nxt, self.lev, self.rows),
                self.n, max(2 * self.x.size, self.n + extra))

    # ------------------------------------------------------------------ the pool
    def draw(self, count: int) -> tuple[int, int]:
        """Up to ``count`` of the random stream's next candidates, as (offset, count) in
        the pool, which is refilled (and pre-screened again) when it is used up or when
        the spheres since its snapshot have grown too many. A batch ends at the end of
        the pool, and the candidates a batch does not reach stay for the next one
        (:meth:`place_seeds`): every candidate is tried once, in the stream's order, so
        that how the batches are cut decides speed only."""
        stale = self.gen_lo - self.n1 - self._lag > _RECENT_MAX * max(self.n1, self.first)
        if self.cursor == self.cand.shape[0] or stale:
            self._refill()
        return self.cursor, min(count, self.cand.shape[0] - self.cursor)

    def _pool_size(self, n1: int) -> int:
        """Candidates for about _RECENT x n1 more spheres at the last pool's rate, and near
        the target no more than the spheres still expected (by the fit's growth with the
        void ratio, estimated_spheres, from the count so far)."""
        per_seed = self._used / self._placed if self._placed else 1.5
        spheres = _RECENT * max(n1, self.first)
        if n1:
            vr = 1.0 - self.matter / self.volume
            target = target_void_ratio(self.params)
            spheres = min(spheres, _POOL_SPARE * n1 * (_work_share(target) / _work_share(vr) - 1.0))
        return max(_POOL_MIN, math.ceil(spheres * per_seed))

    def _refill(self) -> None:
        """A pool of the random stream's next candidates pre-screened against the snapshot
        of the spheres below n1 (the level index is searched from n1 up).

        On one thread the snapshot is brought up to the generation being seeded and the
        pool drawn and pre-screened now. On more, that is the pool pre-screened ahead,
        while the last one was used, against the snapshot of the generation seeded then;
        the unused candidates of the last pool are pre-screened again against that
        snapshot, and the next pool is started."""
        k = self.k
        ahead, self.ahead = self.ahead, None
        left = self.cand[self.cursor:]
        if ahead is None:
            n1 = self.gen_lo
            self._snapshot(n1, self.rows)
            fresh = self.rng.random((max(self._pool_size(n1) - left.shape[0], 0), 3))
            parts = [left, fresh]
            used_arrays = self._pool_arrays
            self._set_pool(parts, [self._prescreened(c, self._map) for c in parts])
            self._spare = self._spare or used_arrays
        else:
            ahead.finish()
            n1 = ahead.n1  # the snapshot is at ahead.n1 now
            used_arrays = self._pool_arrays
            if left.shape[0] <= ahead.head:
                # The unused candidates go in front of the pool ahead, in its arrays.
                c, o, b = ahead.arrays
                lo, end = ahead.head - left.shape[0], ahead.head + ahead.cand.shape[0]
                c[lo:ahead.head] = left
                self._prescreened(c[lo:ahead.head], self._map, o[lo:ahead.head],
                                  b[lo:ahead.head])
                self.cand, self.pre_ok, self.pre_best = c[lo:end], o[lo:end], b[lo:end]
                self._pool_arrays = ahead.arrays
                self._spare = used_arrays
            else:
                self._set_pool([left, ahead.cand],
                               [self._prescreened(left, self._map), (ahead.ok, ahead.best)])
                self._spare = ahead.arrays
        self.n1 = n1
        self._lag = self.gen_lo - n1
        # The level index holds every finished generation since n1 already (the seeds of
        # the one being seeded are in its mates grid), filed as each was grown: its
        # searches stop at n1 (screen_and_accept), so a pool's spheres stay in it for the
        # next. They reach as far as the largest radius of a level requires: that of the
        # spheres since n1 (the older ones are larger, and unread).
        k.level_maxima(self.r, n1, self.gen_lo, self.index[3], self.index[4])
        size = self._pool_size(self.gen_lo)
        if self.bg is not None and size >= _AHEAD_MIN:
            # The next pool, against the snapshot of this generation.
            self.ahead = _Ahead(self, self.gen_lo, size)
        self.cursor = self._used = self._placed = 0

    def _set_pool(self, parts: list[np.ndarray], pre: list[tuple[np.ndarray, np.ndarray]]) -> None:
        self.cand = np.concatenate(parts)
        self.pre_ok = np.concatenate([o for o, _ in pre])
        self.pre_best = np.concatenate([b for _, b in pre])
        self._pool_arrays = None

    def _arrays_for_pool(self, size: int) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], int]:
        """Arrays (cand, ok, best) for a pool of ``size`` candidates drawn ahead, and the
        room in front of it (see _HEAD_ROOM): the spare set if it is large enough."""
        head = int(_HEAD_ROOM * size) + _POOL_MIN
        spare, self._spare = self._spare, None
        if spare is None or spare[0].shape[0] < head + size:
            cap = (head + size) * 5 // 4  # pools grow as the packing goes on
            spare = (np.empty((cap, 3)), np.empty(cap, dtype=np.bool_), np.empty(cap))
        return spare, head

    def _prescreened(self, cand: np.ndarray, run: Callable, ok: np.ndarray | None = None,
                     best: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(ok, best) of candidates against the snapshot, tile by tile: the coarse levels
        are read once a tile, and neighbours in that order read neighbouring cells and
        rows of the finer ones. ``run(func, m)`` calls func(lo, hi) over range(m); ``ok``
        and ``best``, if given, are written in place."""
        k, p = self.k, self.params
        snap = self.snap
        m = cand.shape[0]
        ok = np.empty(m, dtype=np.bool_) if ok is None else ok
        best = np.empty(m) if best is None else best
        if m == 0:
            return ok, best
        c0 = snap[4][0]
        # About _TILE_FILL candidates a tile, in tiles of one to _TILE_CELLS finest cells.
        tile = min(max((_TILE_FILL * self.volume / m) ** (1.0 / 3.0), c0), _TILE_CELLS * c0)
        order = np.empty(m, dtype=np.int32)
        tiles = np.empty(m, dtype=np.int32)
        tx, ty = k.tile_order(cand, self.hx, self.hy, self.h, tile, order, tiles)
        margin = p.r0 + p.dr
        cutoff = _CUTOFF_CELLS * c0
        coarse = min(_TILE_LEVEL, snap[4].size)
        run(lambda a, b: k.prescreen(order, tiles, a, b, cand, ok, best, snap, margin, self.hx,
                                     self.hy, self.h, self.disc, p.r_max, tile, tx, ty, cutoff,
                                     coarse), m)
        return ok, best

    def close(self) -> None:
        """Stop the pool being pre-screened ahead, if any (the packing is done)."""
        if self.ahead is not None:
            self.ahead.cancel()
            self.ahead = None
        if self.bg is not None:
            self.bg.shutdown()

    def _snapshot(self, n1: int, rows: np.ndarray) -> None:
        """The snapshot of the spheres below n1: the last one with the spheres since
        merged in, or built anew on a finer grid once the ideal finest cell has shrunk
        below _SNAP_REGRID x its own."""
        k = self.k
        snap = self.snap
        if snap is not None and n1 == self._snap_n:
            return
        if snap is not None and self._ideal_cell(n1, snapshot=True) >= _SNAP_REGRID * snap[4][0]:
            if snap[1].shape[0] < n1:  # room for the rows to come, as the arrays grow
                room = np.empty((2 * n1, 4))
                room[:self._snap_n] = snap[1][:self._snap_n]
                snap = self.snap = (snap[0], room, *snap[2:])
            k.merge_snapshot(rows, self._snap_n, n1, snap, self.hx, self.hy)
        else:
            offsets, dims, cs = k.level_grids(self.hx, self.hy, self.h,
                                              *self._levels(n1, snapshot=True))
            self.snap = k.build_snapshot(rows, n1, offsets, dims, cs, self.hx, self.hy,
                                         np.empty(int(offsets[-1]) + 1, dtype=np.int32),
                                         np.empty(n1, dtype=np.int32),
                                         # room for every sphere the arrays hold (the
                                         # estimate): merges then never move the rows
                                         # to a larger array (pages untouched cost nothing)
                                         np.empty((max(2 * n1, self.x.size, 16), 4)))
        self._snap_n = n1

    def place_seeds(self, off: int, count: int, want: int) -> int:
        """Accept up to ``want`` of the pool's candidates [off, off + count) as seeds of
        the generation starting at sphere ``gen_lo``; return how many candidates were
        used (the 2D rule: in order, each against everything)."""
        k, p = self.k, self.params
        self._reserve(want)
        margin = p.r0 + p.dr
        x, y, z, r, rows, start = self.x, self.y, self.z, self.r, self.rows, self.n
        if self._mates_lo != self.gen_lo:  # the generation's first batch: want is all of it
            self._mates = k.empty_grid(self.hx, self.hy, self.h, self.base)
            self._mnxt = np.empty(max(want, 1), dtype=np.int64)
            self._mates_lo = self.gen_lo
        # Screened (against the finished generations, and the generation's own seeds in
        # the mates grid) and accepted in one pass, in candidate order, until ``want`` are
        # in: the candidates after the last one needed are never searched.
        self.n, used = k.screen_and_accept(
            self.cand, off, off + count, self.pre_ok, self.pre_best, x, y, z, r, rows, self.f,
            start, self.n, self.gen_lo, self.n1, self.index, self.nxt, self._mates,
            self._mnxt, want, p.r0, margin, self.hx, self.hy, self.h, self._block)
        self.cursor = off + used  # the candidates not reached stay for the next batch
        self._used += used
        self._placed += self.n - start
        return used

    # ------------------------------------------------------------------ growth
    def grow(self, lo: int, vol: float, vol_stop: float) -> tuple[float, bool]:
        """Grow the generation [lo, n) by the parameters' rule; (matter volume, reached)."""
        k, p = self.k, self.params
        vol, reached = k.grow_generation(self.x, self.y, self.z, self.r, self.rows, self.f, lo,
                                         self.n, p.growth == "exact", p.dr, self.hx, self.hy,
                                         self.h, vol, vol_stop)
        if self._ideal_cell(self.n - self.n1) < _REGRID * self.index[3][0]:
            self.index = self._new_index(self.n - self.n1)
            k.file_range(self.x, self.y, self.z, self.r, self.rows, self.n1, self.n,
                         self.index, self.nxt, self.lev, self.hx, self.hy)
        else:  # the grown generation joins the finished ones, at its final radii
            k.file_range(self.x, self.y, self.z, self.r, self.rows, lo, self.n, self.index,
                         self.nxt, self.lev, self.hx, self.hy)
        self.gen_lo = self.n  # the next generation starts after this one
        self.matter = vol
        return vol, reached


class _Ahead:
    """The next pool, pre-screened in the background while the generations go on: the
    snapshot brought up to ``n1``, then the candidates pre-screened against it in pieces,
    which the generations' thread joins in taking once it needs the pool."""

    def __init__(self, vol: _Volume, n1: int, size: int) -> None:
        self.arrays, self.head = vol._arrays_for_pool(size)
        c, o, b = self.arrays
        self.n1 = n1
        self.cand = c[self.head:self.head + size]  # drawn by _start
        self.ok, self.best = o[self.head:self.head + size], b[self.head:self.head + size]
        self._vol = vol
        self._lock = threading.Lock()
        self._pieces: list[tuple[int, int]] = []
        self._next = 0
        self._cancelled = False
        self._ready = threading.Event()  # the pieces are set (or the work failed)
        # Every member first: the work may start (and submit more) before submit returns.
        self._futures: list[Future] = []
        # The rows below n1 are final: the array is read as it is now, even if the
        # generations' thread moves the rows to a larger one meanwhile.
        self._futures.append(vol.bg.submit(self._start, vol.rows))

    def _start(self, rows: np.ndarray) -> None:
        try:
            # The stream's next candidates: the generations' thread draws nothing more
            # until it has waited for this pool (finish), so the stream keeps its order.
            self._vol.rng.random(out=self.cand)
            self._vol._snapshot(self.n1, rows)
            self._vol._prescreened(self.cand, self._share, self.ok, self.best)
        finally:
            self._ready.set()

    def _share(self, func: Callable[[int, int], None], m: int) -> None:
        with self._lock:
            self._func = func
            self._pieces = slabs(m, max(1, m // _PIECE))
            if self._cancelled:
                self._next = len(self._pieces)
        for _ in range(self._vol.threads - 2):  # the other background threads join in
            self._futures.append(self._vol.bg.submit(self._take))
        self._ready.set()
        self._take()

    def _take(self) -> None:
        while True:
            with self._lock:
                if self._next >= len(self._pieces):
                    return
                a, b = self._pieces[self._next]
                self._next += 1
            self._func(a, b)

    def finish(self) -> None:
        """Take pieces until none is left, then wait for the others' (re-raising)."""
        self._ready.wait()
        self._take()
        for f in list(self._futures):
            f.result()

    def cancel(self) -> None:
        """Take no more pieces; wait for those being worked on."""
        with self._lock:
            self._cancelled = True
            self._next = len(self._pieces)
        for f in list(self._futures):
            f.result()


def pack_direct3d(
    params: ISAParams,
    seed: int | np.random.SeedSequence,
    *,
    threads: int = 1,
    progress: Progress | None = None,
    force: bool = False,
) -> Particles:
    """Pack spheres (or ellipsoids) by touch-and-stop growth in the sample volume itself.

    ``shape = "ellipse"`` grows ellipsoids with the vertical c axis of the particle
    table (see :mod:`isa_data.generator.ellipsoids3d`: shapes drawn as for 2D ellipses,
    exact contacts; not isotropic in general); the generation loop is the same.

    Parameters
    ----------
    params : ISAParams
        Volume (``domain``: a cylinder of ``diameter`` or a ``width`` x ``length`` box,
        ``height`` high), ``r0``, ``dr``, ``r_max``, ``growth``, seed numbers
        (``n_first``, ``schedule``: counts for the whole volume; default the author's
        densities carried over to 3D, see :mod:`isa_data.generator.direct3d`) and the
        target 3D void ratio (``target_void_ratio``, default ``target_pvr``); with
        ``shape = "ellipse"`` also ``aspect_ratio`` (``aspect_ratio_max``),
        ``orientation``, ``orientation_spread`` and ``third_axis``.
    seed : int or numpy.random.SeedSequence
        Seed of the packing's random stream.
    threads : int
        Threads (default 1). For spheres, the generations run on the caller's thread and
        the others pre-screen the next pool of candidate seeds; for ellipsoids, all of
        them screen seeds and compute limits. The result does not depend on it.
    progress : callable, optional
        Called as ``progress("packing", done, 1000)`` after each generation, ``done``
        the per mille of the work done: the spheres expected at the void ratio reached
        over those expected at the target (:func:`estimated_spheres`), which the time
        follows (the matter volume does not: the last few per cent of it take most of
        the spheres).
    force : bool
        Pack even if the work is absurd (:func:`check_work_3d`).

    Returns
    -------
    Particles
        Spheres, or ellipsoids (``a`` = k ``b`` horizontal along ``angle``, ``c``
        vertical), with ``plane`` = -1 and ``generation`` from 0; x, y from the axis
        of the volume, z from its bottom, mm.

    Raises
    ------
    ValueError
        If the volume leaves no room for a seed (of the largest aspect ratio, for
        ellipsoids).
    WorkLimitError
        If the packing is expected to hold too many particles (:func:`check_work_3d`),
        unless ``force``.

    Warns
    -----
    PackingWarning
        If no new seed finds room before the target is reached; the packing then
        stops at the void ratio it reached.

    Examples
    --------
    >>> from isa_data import ISAParams
    >>> p = ISAParams(domain="rectangle", width=8, length=8, height=8, target_pvr=0.5)
    >>> spheres = pack_direct3d(p, seed=1)
    >>> bool(abs(void_ratio(spheres, p) - 0.5) < 1e-9)
    True
    >>> flat = pack_direct3d(p.replace(shape="ellipse", aspect_ratio=2.0), seed=1)
    >>> bool(abs(void_ratio(flat, p) - 0.5) < 1e-9), bool(abs(flat.a / flat.b - 2).max() < 1e-12)
    (True, True)
    """
    from .stacking import as_seed_sequence

    _check(params)
    check_work_3d(params, force=force)
    threads = resolve_threads(threads)
    rng = np.random.default_rng(as_seed_sequence(seed))
    first = first_seeds_3d(params)
    target = target_void_ratio(params)
    schedule = seed_schedule_3d(params)
    vol_domain = volume(params)
    work_target = _work_share(target)

    def report(measure: float) -> None:
        # The work follows the spheres expected at the void ratio reached, not the volume.
        if progress is not None:
            share = _work_share(1.0 - measure / vol_domain) / work_target
            progress("packing", min(round(1000 * share), 999), 1000)

    # Ellipsoids screen each batch on a pool of threads; spheres pre-screen pools of
    # candidates on threads of their own (_Volume).
    pool = (ThreadPoolExecutor(max_workers=threads)
            if threads > 1 and params.shape == "ellipse" else None)
    pack = None
    # Hundreds of large arrays come and go: faulting them in as huge pages cost more
    # than it saved (isa_data._pages).
    with without_huge_pages():
        try:
            if params.shape == "ellipse":
                from .ellipsoids3d import EllipsoidVolume

                pack = EllipsoidVolume(params, first, threads, pool, rng)
            else:
                pack = _Spheres(params, first, threads, rng, estimated_spheres(params))
            done = run_generations(
                pack,
                domain=vol_domain,
                target=target,
                first=first,
                seeds_for=lambda vr: _seeds_for(schedule, vr),
                seed_measure=pack.seed_volume,
                new_measure=lambda lo, n: pack.seeds_volume(lo),
                # Spheres draw from a pool of candidates screened ahead (_Volume.draw); both
                # states keep the candidates a batch did not reach for the next.
                draw=pack.draw,
                # The batches decide speed only: about as many as the last acceptance rate
                # says are needed, a quarter more (the ellipsoids screen a whole batch).
                batch_size=lambda missing, vr, accept: max(1.25 * missing / max(accept, 1e-3), 16),
                stalled=lambda vr, tries, g: (
                    f"direct 3D packing stopped at void ratio {vr:.4f} before the target "
                    f"{target}: no seed found room in {tries} tries (generation {g})."),
                warn=True,
                stacklevel=2,
                progress=report,
            )
            if progress is not None:  # done: at the target, or as close as seeds could get
                progress("packing", 1000, 1000)
        finally:
            if isinstance(pack, _Spheres):
                pack.close()
            if pool is not None:
                pool.shutdown()
        return pack.table(generation_labels(done.starts, pack.n))


class _Spheres(_Volume):
    """The sphere state with the members the generation loop and the ellipsoids' state
    share beside ``draw``, ``place_seeds`` and ``grow``."""

    @property
    def seed_volume(self) -> float:
        """Volume of one seed, 4/3 pi r0^3."""
        return 4.0 / 3.0 * math.pi * self.params.r0**3

    def seeds_volume(self, lo: int) -> float:
        """Volume of the seeds [lo, n)."""
        return (self.n - lo) * self.seed_volume

    def table(self, generation: np.ndarray) -> Particles:
        """The packed spheres; the state's coordinate arrays become the table's (call once,
        at the end)."""
        return Particles.spheres(*(self._trimmed(name) for name in "xyzr"),
                                 generation=generation)

    def _trimmed(self, name: str) -> np.ndarray:
        """The first n rows of the array ``name``, its room beyond given back in place (a
        large block shrinks without a copy: copying the 5.9 million coordinates of a 50
        mm cube took 0.13 to 0.19 s an array, most of it faulting in fresh pages), or a
        copy if anything else refers to the array."""
        a, n = getattr(self, name), self.n
        setattr(self, name, None)  # the state's reference would block the resize
        try:
            a.resize(n, refcheck=True)
        except ValueError:
            return a[:n].copy()
        return a
