"""Generation of ISA virtual samples: packing, stacking and sampling.

Data flow: parameters -> packing (planes of particles) -> stacking (a 3D particle
table) -> sampling (a void/matter voxel field) -> labelled Dataset. Each stage is a
module with one job; numba kernels live beside them, private.

- :mod:`.packing`: 2D touch-and-stop packing of one plane.
- :mod:`.stacking`: planes stacked with overlap factor mu.
- :mod:`.sampling`: the union of particles sampled on the grid.
- :mod:`.generate`: the whole path, parameters and seed -> sample Dataset.
"""

from __future__ import annotations

from .generate import generate
from .packing import PackingWarning, pack_plane

__all__ = ["PackingWarning", "generate", "pack_plane"]
