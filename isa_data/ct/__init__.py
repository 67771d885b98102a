"""Real CT stacks in: read, segment into void, mask the sample, in the sample schema.

:func:`read_ct` is the entry point; :class:`Disc` and :class:`Box` describe a region
of interest in mm. The modules split the work by concern: :mod:`.readers` (file
formats, lazy slabs, voxel size from metadata), :mod:`.segment` (binary, Otsu or
given threshold), :mod:`.roi` (core detection, disc, box, field) and
:mod:`.importer` (assembly into an isa-data Dataset with provenance) and
:mod:`.compare` (a scan side by side with samples: table, KS distances, figures).
"""

from __future__ import annotations

from .compare import compare, comparison_figures, comparison_table
from .importer import read_ct
from .roi import Box, Disc

__all__ = ["Box", "Disc", "compare", "comparison_figures", "comparison_table", "read_ct"]
