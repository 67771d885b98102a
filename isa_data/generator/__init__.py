"""Generation of ISA virtual samples: packing, stacking and sampling.

Data flow: parameters -> packing (planes of particles, or the volume directly) ->
one particle table -> sampling (a void/matter voxel field) -> labelled Dataset. Each
stage is a module with one job; numba kernels live beside them, private.

- :mod:`.particles`: the particle table every packer returns and every consumer takes.
- :mod:`.packing`: 2D touch-and-stop packing of one plane of circles (``PlaneArrays``).
- :mod:`.stacking`: planes stacked with overlap factor mu into a particle table, and
  the sampled windows.
- :mod:`.sampling`: the union of the particle table sampled on the grid.
- :mod:`.generate`: the whole path, parameters and seed -> sample Dataset.
"""

from __future__ import annotations

from .generate import generate
from .packing import PackingWarning, pack_plane

__all__ = ["PackingWarning", "generate", "pack_plane"]
