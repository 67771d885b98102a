"""isa-data: virtual air voids in granular materials with the ISA method.

Generate virtual samples (:func:`generate`), analyse any void field the way CT
studies do (:func:`analyse`), run parameter studies on dask, and compare with
real CT stacks, all as labelled :class:`xarray.Dataset` objects saved to NetCDF4.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._kernel_cache import renew_quietly
from ._lazy import attach
from ._version import __version__

# Before any kernel can be loaded from numba's cache: renew the caches if a kernel
# source has changed since they were written (numba checks only each kernel's own file).
renew_quietly()

#: Public name -> module that defines it. The package imports these on first use
#: (PEP 562), so that ``import isa_data`` and ``isa-data --help`` need neither
#: xarray, numba nor scipy until a function that uses them is called.
_LAZY: dict[str, str] = {
    "ISAParams": "params",
    "PackingWarning": "generator.packing",
    "SampleFileError": "_errors",
    "aggregate": "study",
    "analyse": "analysis",
    "calibrate": "study",
    "compare": "ct",
    "datasets": "datasets",
    "generate": "generator.generate",
    "load_study": "study",
    "open_sample": "io",
    "open_study": "study",
    "pack_plane": "generator.packing",
    "read_ct": "ct",
    "run_study": "study",
    "save": "io",
    # subpackages and modules, reachable as attributes as after an eager import
    **{m: m for m in ("analysis", "cli", "ct", "generator", "io", "mesh", "params",
                      "schema", "study")},
}

if TYPE_CHECKING:  # static tools see the eager imports
    from . import datasets
    from ._errors import SampleFileError
    from .analysis import analyse
    from .ct import compare, read_ct
    from .generator.generate import generate
    from .generator.packing import PackingWarning, pack_plane
    from .io import open_sample, save
    from .params import ISAParams
    from .study import aggregate, calibrate, load_study, open_study, run_study


__getattr__, __dir__ = attach(__name__, globals(), _LAZY)

__all__ = [
    "ISAParams",
    "PackingWarning",
    "SampleFileError",
    "__version__",
    "aggregate",
    "analyse",
    "calibrate",
    "compare",
    "datasets",
    "generate",
    "load_study",
    "open_sample",
    "open_study",
    "pack_plane",
    "read_ct",
    "run_study",
    "save",
]
