"""isa-data: virtual air voids in granular materials with the ISA method.

Generate virtual samples (:func:`generate`), analyse any void field the way CT
studies do (:func:`analyse`), run parameter studies on dask, and compare with
real CT stacks, all as labelled :class:`xarray.Dataset` objects saved to NetCDF4.
"""

from __future__ import annotations

from ._version import __version__
from .analysis import analyse
from .ct import compare, read_ct
from .generator import PackingWarning, generate, pack_plane
from .io import SampleFileError, open_sample, save
from .params import ISAParams
from .study import aggregate, calibrate, load_study, open_study, run_study

__all__ = [
    "ISAParams",
    "PackingWarning",
    "SampleFileError",
    "__version__",
    "aggregate",
    "analyse",
    "calibrate",
    "compare",
    "generate",
    "load_study",
    "open_sample",
    "open_study",
    "pack_plane",
    "read_ct",
    "run_study",
    "save",
]
