"""The generation loop that every touch-and-stop packer runs (private).

The ISA packing (``docs/method.md`` section 1) is one loop whatever the particles and
the dimension: seed a generation in void space (the first with ``first`` seeds, later
ones by the schedule of the void ratio reached), grow it, and stop as soon as the void
ratio reaches the target, or when no new seed finds room. The 2D circle and ellipse
packers and the direct 3D packer differ only in their state (the particles and their
index, which place seeds and grow a generation) and in how candidates are drawn; they
give those to :func:`run_generations`, so that the stop rules, the seed cap near the
target and the stall warning are written once.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["Generations", "PackingWarning", "SeedState", "generation_labels", "run_generations"]

#: Candidate centres tried per wanted seed before a generation gives up.
TRIES_PER_SEED = 2000


class PackingWarning(UserWarning):
    """A packing stopped before reaching its target void ratio."""


class SeedState(Protocol):
    """What the loop needs of a packer's state: its particle count, seeding and growth."""

    n: int

    def place_seeds(self, *candidates: object, want: int) -> int:
        """Accept up to ``want`` of the candidates; return how many were used."""

    def grow(self, lo: int, measure: float, measure_stop: float) -> tuple[float, bool]:
        """Grow the generation [lo, n); return (matter measure, target reached)."""


@dataclass(frozen=True, slots=True)
class Generations:
    """The outcome of :func:`run_generations`.

    ``starts`` holds the first particle index of each generation, ``measure`` the matter
    area or volume the loop reached (the running sum that steered the stop) and
    ``reached`` whether the target void ratio was reached.
    """

    starts: list[int]
    measure: float
    reached: bool


def run_generations(
    state: SeedState,
    *,
    domain: float,
    target: float,
    first: int,
    seeds_for: Callable[[float], int],
    seed_measure: float,
    new_measure: Callable[[int, int], float],
    draw: Callable[[int], tuple],
    batch_size: Callable[[int, float, float], float],
    stalled: Callable[[float, int, int], str],
    warn: bool,
    stacklevel: int,
    progress: Callable[[float], None] | None = None,
) -> Generations:
    """Seed and grow generations until the void ratio reaches ``target``.

    Parameters
    ----------
    state : SeedState
        The particles being packed; ``state.place_seeds(*draw(k), want=m)`` and
        ``state.grow(lo, measure, stop)`` do the work.
    domain : float
        Area (2D) or volume (3D) of the domain.
    target : float
        Void ratio at which everything stops.
    first : int
        Seeds of the first generation.
    seeds_for : callable
        Seeds of a later generation, from the void ratio reached.
    seed_measure : float
        The largest area or volume a seed starts with: a generation never gets more
        seeds than would alone cross the target.
    new_measure : callable
        ``new_measure(lo, n)``: the matter the seeds ``lo..n`` bring in when placed.
    draw : callable
        ``draw(k)``: the arguments of ``state.place_seeds`` for ``k`` new candidates,
        drawn from the packer's random stream.
    batch_size : callable
        ``batch_size(missing, void_ratio, acceptance)``: how many candidates to draw
        when ``missing`` seeds are still wanted and the last batch accepted the
        fraction ``acceptance`` of the candidates it used (1 before the first batch).
        The loop caps it by the tries left.
    stalled : callable
        ``stalled(void_ratio, tries, generation)``: the warning text when a
        generation finds no room for any seed.
    warn : bool
        Whether to warn (``PackingWarning``) on a stall; the loop stops either way.
    stacklevel : int
        ``stacklevel`` of the warning, counted from the caller of this function.
    progress : callable, optional
        Called with the matter area or volume reached after each generation.

    Returns
    -------
    Generations
        The generations' first indices, the matter reached and whether the target was.
    """
    stop = (1.0 - target) * domain
    starts: list[int] = []
    measure = 0.0
    accept = 1.0
    while True:
        void = 1.0 - measure / domain
        if void <= target:
            return Generations(starts, measure, True)
        want = first if not starts else seeds_for(void)
        # Seeds start with a finite size: never let them alone cross the target.
        want = min(want, math.floor((stop - measure) / seed_measure))
        if want <= 0:  # within one seed of the target: as close as it gets
            return Generations(starts, measure, True)
        start = state.n
        tries = 0
        max_tries = TRIES_PER_SEED * want
        while state.n - start < want and tries < max_tries:
            missing = want - (state.n - start)
            batch = int(min(batch_size(missing, void, accept), max_tries - tries))
            before = state.n
            used = state.place_seeds(*draw(batch), want=missing)
            tries += used
            accept = max((state.n - before) / used, 1e-3)
        if state.n == start:
            if warn:
                warnings.warn(stalled(void, tries, len(starts)), PackingWarning,
                              stacklevel=stacklevel + 1)
            return Generations(starts, measure, False)
        starts.append(start)
        measure += new_measure(start, state.n)
        measure, reached = state.grow(start, measure, stop)
        if progress is not None:
            progress(measure)
        if reached:
            return Generations(starts, measure, True)


def generation_labels(starts: list[int], n: int) -> np.ndarray:
    """The generation of each of ``n`` particles from the generations' first indices."""
    gen = np.zeros(n, dtype=np.int32)
    bounds = [*starts, n]
    for g in range(len(starts)):  # one slice each: gen[start:] = g would be quadratic
        gen[bounds[g]:bounds[g + 1]] = g
    return gen
