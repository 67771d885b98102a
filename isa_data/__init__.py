"""isa-data: virtual air voids in granular materials with the ISA method.

Generate virtual samples (:func:`generate`), analyse any void field the way CT
studies do (:func:`analyse`), run parameter studies on dask, and compare with
real CT stacks, all as labelled :class:`xarray.Dataset` objects saved to NetCDF4.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("isa-data")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0+unknown"

from .analysis import analyse
from .ct import compare, read_ct
from .generate import generate
from .io import SampleFileError, open_sample, save
from .packing import PackingWarning, pack_plane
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
