"""Step 2 of the ISA method: stack independently packed planes into a 3D particle set.

See ``ISA-METHOD.md`` section 2. Plane i+1 lies at k_{i+1} = k_i + h_max_i (1 - mu),
with h_max_i the largest radius of plane i, and every circle becomes a sphere of the
same centre and radius.

The sampled window. The first and last layers of a stack hold spheres floating
below or above the solid. With R the largest radius of the whole stack, a point at
height z can only be covered by spheres of planes within R of it; so the stack is
complete at z once planes exist from z - R to z + R. isa-data stacks planes from
k_0 = 0 until k_last >= height + 2 R and samples the window [R, R + height] of the
stack, which is complete everywhere. Heights in the Dataset are measured from the
bottom of that window.

Where a plane's spheres lie (``ISAParams.stacking_rule``). ``"centred"``: every sphere
is centred on its plane's height k_i (the method file's reading). ``"resting"``: every
sphere rests on the level k_i, its centre at k_i + r. Resting spheres of a plane reach
from k_i to k_i + 2 R, so a point at z is covered only by planes from z - 2 R to z: the
same stack (top plane at least height + 2 R above the first) is then complete over the
window [2 R, 2 R + height], which is the one sampled.

Random streams. Plane k is packed with the stream of
``SeedSequence(entropy, spawn_key=spawn_key + (k,))`` of the sample's seed sequence,
so every plane is independent of every other and of how many threads pack them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..params import ISAParams
from .packing import PlaneArrays, pack_plane_arrays

__all__ = ["Stack", "as_seed_sequence", "build_stack", "particle_heights", "plane_seed"]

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


@dataclass(frozen=True, slots=True)
class Stack:
    """Packed planes and where they lie (heights from the bottom of the stack, mm)."""

    planes: list[PlaneArrays]
    heights: np.ndarray
    r_max: float
    rule: str = "centred"

    @property
    def window_bottom(self) -> float:
        """Height of the bottom of the sampled window in stack coordinates, mm."""
        return 2.0 * self.r_max if self.rule == "resting" else self.r_max


def particle_heights(plane_heights: np.ndarray, vertical: list[np.ndarray],
                     rule: str = "centred") -> np.ndarray:
    """Height of every particle's centre, planes in order (stack coordinates, mm).

    Parameters
    ----------
    plane_heights : ndarray, shape (n_planes,)
        k_i of each plane.
    vertical : list of ndarray
        Vertical semi-axes of each plane's particles (the radii of spheres).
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


def _complete(planes: list[PlaneArrays], params: ISAParams) -> int | None:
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


def build_stack(
    params: ISAParams,
    seed: int | np.random.SeedSequence,
    *,
    threads: int = 1,
    progress: Progress | None = None,
) -> Stack:
    """Pack and stack planes until the sampled window is complete.

    Planes are packed in batches on ``threads`` threads (the packing kernels release
    the GIL); the result is the shortest complete prefix, the same for any thread count.
    """
    seq = as_seed_sequence(seed)
    planes: list[PlaneArrays] = []

    def pack(k: int) -> PlaneArrays:
        return pack_plane_arrays(params, np.random.default_rng(plane_seed(seq, k)))

    pool = ThreadPoolExecutor(max_workers=threads) if threads > 1 else None
    try:
        estimate = 0
        while (n_done := _complete(planes, params)) is None:
            if planes:
                mean_h = float(np.mean([p.h_max for p in planes]))
                rmax = max(p.h_max for p in planes)
                step = max(mean_h * (1.0 - params.mu), 1e-9)
                estimate = math.ceil((params.height + 2.0 * rmax) / step) + 1
            batch = max(threads, min(max(estimate - len(planes), 1), 4 * threads))
            if not planes:
                batch = threads
            ks = range(len(planes), len(planes) + batch)
            new = list(pool.map(pack, ks)) if pool else [pack(k) for k in ks]
            planes.extend(new)
            if progress is not None:
                progress("packing", len(planes), max(estimate, len(planes)))
    finally:
        if pool is not None:
            pool.shutdown()
    planes = planes[:n_done]
    return Stack(planes, _heights(planes, params.mu), max(p.h_max for p in planes),
                 params.stacking_rule)
