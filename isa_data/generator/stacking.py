"""Step 2 of the ISA method: stack independently packed planes into a 3D particle set.

See ``docs/method.md`` section 2. Plane i+1 lies at k_{i+1} = k_i + h_max_i (1 - mu),
with h_max_i the largest vertical semi-axis of plane i (its largest radius for
circles), and every circle becomes a sphere of the same centre and radius, every
ellipse an ellipsoid of the same centre and in-plane axes and the plane's stated
vertical semi-axis ``c``. The result is one :class:`~isa_data.generator.particles.Particles`
table (:meth:`Stack.particles`).

The sampled window. The first and last layers of a stack hold particles floating
below or above the solid. With R the largest vertical semi-axis of the whole stack, a
point at height z can only be covered by particles of planes within R of it; so the
stack is complete at z once planes exist from z - R to z + R. isa-data stacks planes
from k_0 = 0 until k_last >= height + 2 R, and samples (``window``):

- ``"complete"`` (default): the window [R, R + height], complete everywhere, the
  window for measurements;
- ``"stack"``: the whole stack, from the lowest particle bottom to the highest
  particle top (min of k_i - h_max_i to max of k_i + h_max_i), with the floating
  layers at both ends, so that a vertical profile shows how the air voids rise
  towards the ends (the paper's bathtub, its Fig. 4).

Why the particles' extent and not the first and last planes: the floating layers
the paper discards are the particles of the outer planes, and every particle of the
stack lies whole inside this window, so it is the stack the method built before its
ends are cut, and its profile shows the whole passage from no matter to the complete
material. A window from the first to the last plane would cut the floating layers
through their middle, at heights that mean nothing in the method (the outer planes'
centres), and show only part of the rise.

The same planes make both windows, and the stack window's grid extends the complete
window's lattice of z, so its slices at the complete window's heights sample the
same points. Heights in the Dataset are measured from the bottom of the sampled
window (the lowest particle bottom for ``"stack"``).

Where a plane's particles lie (``ISAParams.stacking_rule``). ``"centred"``: every
particle is centred on its plane's height k_i (the method file's reading). ``"resting"``:
every particle rests on the level k_i, its centre at k_i + c (c: its vertical
semi-axis, the radius of a sphere). Resting particles of a plane reach from k_i to
k_i + 2 c, so a point at z is covered only by planes from z - 2 R to z: the same stack
(top plane at least height + 2 R above the first) is then complete over [2 R, 2 R +
height], the complete window of this rule; the stack window runs from the first plane
(the lowest particle bottom) to the highest particle top.

Random streams. Plane k is packed with the stream of
``SeedSequence(entropy, spawn_key=spawn_key + (k,))`` of the sample's seed sequence,
so every plane is independent of every other and of how many threads pack them.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..params import (
    MAX_PARTICLES,
    MAX_PLANES,
    ISAParams,
    PackingParams,
    StackingParams,
    WorkLimitError,
)
from .packing import PackingWarning, PlaneArrays, pack_plane_arrays
from .particles import Particles

__all__ = ["Stack", "as_seed_sequence", "build_stack", "particle_heights", "plane_packer",
           "plane_seed"]

Progress = Callable[[str, int, int], None]


def as_seed_sequence(seed: int | np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed as a SeedSequence (an int becomes ``SeedSequence(seed)``)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or int(seed) < 0:
        raise ValueError(
            f"seed = {seed!r} is not valid; give a whole number >= 0 or a "
            "numpy.random.SeedSequence."
        )
    return np.random.SeedSequence(int(seed))


def plane_seed(seq: np.random.SeedSequence, k: int) -> np.random.SeedSequence:
    """Seed sequence of plane ``k`` of the sample with seed sequence ``seq``."""
    return np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, k),
                                  pool_size=seq.pool_size)


def plane_packer(
    params: PackingParams | ISAParams,
) -> Callable[..., PlaneArrays]:
    """The 2D packer of ``params.shape``: circles here, ellipses in
    :mod:`isa_data.generator.ellipses` (imported only when asked for). Every packer is
    called as ``packer(packing_params, rng, warn=...)``."""
    if params.shape == "circle":
        return pack_plane_arrays
    try:
        from .ellipses import pack_ellipse_plane_arrays
    except ImportError:
        raise ValueError(
            f"ISAParams: shape = {params.shape!r} needs the ellipse packer "
            "(isa_data.generator.ellipses), which this version does not have; use "
            "shape = 'circle'."
        ) from None
    return pack_ellipse_plane_arrays


@dataclass(frozen=True, slots=True)
class Stack:
    """Packed planes and where they lie (heights from the bottom of the stack, mm).

    ``r_max`` is the largest vertical semi-axis of every plane (the largest radius
    for circles): the margin that makes the window [r_max, r_max + height] complete.
    """

    planes: list[PlaneArrays]
    heights: np.ndarray
    r_max: float
    #: ``ISAParams.stacking_rule``: particles centred on their plane or resting on it.
    rule: str = "centred"

    @property
    def window_bottom(self) -> float:
        """Height of the bottom of the complete window in stack coordinates, mm
        (``r_max``; ``2 r_max`` for particles resting on their planes)."""
        return 2.0 * self.r_max if self.rule == "resting" else self.r_max

    def window(self, params: StackingParams) -> tuple[float, float]:
        """(bottom, top) of the sampled window in stack coordinates, mm.

        ``[r_max, r_max + height]`` for ``window = "complete"``; for ``"stack"``, the
        lowest particle bottom and the highest particle top.
        """
        if params.window == "stack":
            c_max = np.array([p.h_max for p in self.planes])
            if self.rule == "resting":
                return float(np.min(self.heights)), float(np.max(self.heights + 2.0 * c_max))
            return (float(np.min(self.heights - c_max)), float(np.max(self.heights + c_max)))
        return self.window_bottom, self.window_bottom + params.height

    def particles(self, bottom: float | None = None) -> Particles:
        """Every particle of the stack as one table, z measured from ``bottom``.

        Parameters
        ----------
        bottom : float, optional
            Height in stack coordinates that becomes z = 0, mm; default
            :attr:`window_bottom`.

        Returns
        -------
        Particles
            Planes in order, each plane's particles in packing order; ``plane`` is
            the plane's index in the stack.
        """
        bottom = self.window_bottom if bottom is None else bottom
        counts = [len(p) for p in self.planes]

        def cat(name: str) -> np.ndarray:
            return np.concatenate([getattr(p, name) for p in self.planes])

        z = particle_heights(self.heights, [p.c for p in self.planes], self.rule) - bottom
        plane = np.repeat(np.arange(len(counts), dtype=np.int32), counts)
        if all(p.a is p.b and p.a is p.c for p in self.planes):  # circles: one radius array
            r = cat("a")
            return Particles.spheres(cat("x"), cat("y"), z, r, plane=plane,
                                     generation=cat("generation"))
        return Particles(x=cat("x"), y=cat("y"), z=z, a=cat("a"), b=cat("b"), c=cat("c"),
                         angle=cat("angle"), plane=plane, generation=cat("generation"))


def particle_heights(plane_heights: np.ndarray, vertical: list[np.ndarray],
                     rule: str = "centred") -> np.ndarray:
    """Height of every particle's centre, planes in order (stack coordinates, mm).

    Parameters
    ----------
    plane_heights : ndarray, shape (n_planes,)
        k_i of each plane.
    vertical : list of ndarray
        Vertical semi-axes c of each plane's particles (the radii of spheres).
    rule : {"centred", "resting"}
        ``"centred"``: centres on k_i; ``"resting"``: lowest points on k_i.

    Examples
    --------
    >>> import numpy as np
    >>> particle_heights(np.array([0.0, 1.0]), [np.array([0.5]), np.array([2.0, 0.1])],
    ...                  "resting").tolist()
    [0.5, 3.0, 1.1]
    """
    if rule not in ("centred", "resting"):
        raise ValueError(f"stacking rule {rule!r} is not known; use 'centred' or 'resting'.")
    counts = [v.size for v in vertical]
    z = np.repeat(np.asarray(plane_heights, dtype=np.float64), counts)
    if rule == "resting" and z.size:
        z = z + np.concatenate(vertical)
    return z


def _heights(planes: list[PlaneArrays], mu: float) -> np.ndarray:
    h = np.zeros(len(planes))
    for i in range(1, len(planes)):
        h[i] = h[i - 1] + planes[i - 1].h_max * (1.0 - mu)
    return h


def _complete(planes: list[PlaneArrays], params: StackingParams) -> int | None:
    """Number of planes of the shortest prefix that covers the window, or None."""
    top = 0.0
    rmax = 0.0
    for i, plane in enumerate(planes):
        if i > 0:
            top += planes[i - 1].h_max * (1.0 - params.mu)
        rmax = max(rmax, plane.h_max)
        if top >= params.height + 2.0 * rmax:
            return i + 1
    return None


def estimate_planes(planes: list[PlaneArrays], params: StackingParams) -> int:
    """Planes the whole stack will need, from the planes packed so far (at least one)."""
    mean_h = float(np.mean([p.h_max for p in planes]))
    rmax = max(p.h_max for p in planes)
    step = max(mean_h * (1.0 - params.mu), 1e-300)
    return max(math.ceil((params.height + 2.0 * rmax) / step) + 1, len(planes))


def _check_estimate(planes: list[PlaneArrays], estimate: int) -> None:
    """Refuse a stack whose planes or particles, estimated from its first planes, are absurd."""
    per_plane = float(np.mean([len(p) for p in planes]))
    particles = per_plane * estimate
    if estimate > MAX_PLANES or particles > MAX_PARTICLES:
        raise WorkLimitError(
            f"the stack would need about {estimate:,} planes of about {per_plane:,.0f} "
            f"particles ({particles:,.0f} particles; limits {MAX_PLANES:,} planes, "
            f"{MAX_PARTICLES:,} particles), estimated from its first {len(planes)} planes; "
            "use a smaller mu, height or sample, or pass force=True (CLI --force)."
        )


def _warn_short_planes(planes: list[PlaneArrays], params: ISAParams) -> None:
    """One warning for the whole stack, not one per plane, if planes stopped short."""
    short = [p.pvr for p in planes if not p.reached_target]
    if short:
        warnings.warn(
            f"{len(short)} of {len(planes)} planes stopped before the target planar void "
            f"ratio {params.target_pvr} (no new seed found room); they reached "
            f"{min(short):.4f} to {max(short):.4f}.",
            PackingWarning,
            stacklevel=3,
        )


def build_stack(
    params: ISAParams,
    seed: int | np.random.SeedSequence,
    *,
    threads: int = 1,
    progress: Progress | None = None,
    force: bool = False,
) -> Stack:
    """Pack and stack planes until the sampled window is complete.

    Planes are packed in batches on ``threads`` threads (the packing kernels release
    the GIL); the result is the shortest complete prefix, the same for any thread count.
    Each plane's packer (:func:`plane_packer`) gets ``params.packing_params``; the
    stacking reads ``params.stacking_params``. After each batch the planes and
    particles of the whole stack are estimated from the planes so far; above the limits
    of :mod:`isa_data.params` the stack is refused (WorkLimitError) unless ``force``.
    Planes that stop short of the target PVR give one PackingWarning for the stack.
    """
    params.check_work(force=force)
    seq = as_seed_sequence(seed)
    planes: list[PlaneArrays] = []
    packing, stacking = params.packing_params, params.stacking_params
    packer = plane_packer(packing)

    def pack(k: int) -> PlaneArrays:
        rng = np.random.default_rng(plane_seed(seq, k))
        # One warning for the stack (_warn_short_planes), not one per plane.
        return packer(packing, rng, warn=False)

    pool = ThreadPoolExecutor(max_workers=threads) if threads > 1 else None
    try:
        estimate = 0
        while (n_done := _complete(planes, stacking)) is None:
            batch = max(threads, min(max(estimate - len(planes), 1), 4 * threads))
            if not planes:
                batch = threads
            ks = range(len(planes), len(planes) + batch)
            new = list(pool.map(pack, ks)) if pool else [pack(k) for k in ks]
            planes.extend(new)
            estimate = estimate_planes(planes, stacking)
            if not force:
                _check_estimate(planes, estimate)
            if progress is not None:
                progress("packing", len(planes), estimate)
    finally:
        if pool is not None:
            pool.shutdown()
    planes = planes[:n_done]
    if progress is not None:
        progress("packing", len(planes), len(planes))
    _warn_short_planes(planes, params)
    return Stack(planes, _heights(planes, stacking.mu), max(p.h_max for p in planes),
                 stacking.stacking_rule)
