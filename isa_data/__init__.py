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

from .ct import read_ct
from .io import SampleFileError, open_sample, save
from .params import ISAParams

__all__ = [
    "ISAParams",
    "SampleFileError",
    "__version__",
    "open_sample",
    "read_ct",
    "save",
]
