"""Sample data shipped with isa-data, as scikit-image and PoreSpy ship theirs.

- :func:`ketton_path` / :func:`ketton`: a 128^3 crop of a segmented micro-CT stack of
  Ketton limestone (MIT licence; source and licence in ``isa_data/data/KETTON.md``).
"""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["KETTON_VOXEL_SIZE", "ketton", "ketton_path"]

#: Nominal voxel size of the Ketton crop, mm. The file stores none; this value is the one
#: isa-data's examples use, not a calibration: pass your own to :func:`ketton`.
KETTON_VOXEL_SIZE = 0.003
_KETTON_FILE = "ketton_crop.tif"
_KETTON_SHA256 = "2cbdfff60086c01fb0a2b115c1f7d61ccef2c5090630b3d15a08e7b6e73e03d5"


def ketton_path() -> Path:
    """Path of the shipped Ketton crop (ImageJ TIFF, 128^3 uint8, 0 = pore, 255 = grain).

    Raises
    ------
    FileNotFoundError
        If the installation lacks the file, or ValueError if its bytes are not the
        shipped ones (a damaged installation: reinstall isa-data).

    Examples
    --------
    >>> from isa_data.datasets import ketton_path
    >>> ketton_path().name
    'ketton_crop.tif'
    """
    path = Path(str(resources.files("isa_data") / "data" / _KETTON_FILE))
    if not path.is_file():
        raise FileNotFoundError(
            f"the sample data file {str(path)!r} is missing from this installation of "
            "isa-data; reinstall it (pip install --force-reinstall isa-data)."
        )
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != _KETTON_SHA256:
        raise ValueError(
            f"the sample data file {str(path)!r} is damaged (sha256 {digest[:12]}..., "
            f"expected {_KETTON_SHA256[:12]}...); reinstall isa-data."
        )
    return path


def ketton(voxel_size: float = KETTON_VOXEL_SIZE) -> xr.Dataset:
    """The Ketton crop as an isa-data sample (the schema of a virtual sample).

    Parameters
    ----------
    voxel_size : float
        Voxel size in mm (default :data:`KETTON_VOXEL_SIZE`, a nominal 0.003 mm; the
        file stores none).

    Returns
    -------
    xarray.Dataset
        ``void`` and ``mask`` on z, y, x (mm), 128 points each way; the whole field is
        the sample (no region of interest is cut out).

    Examples
    --------
    >>> from isa_data.datasets import ketton
    >>> scan = ketton()
    >>> dict(scan.sizes)
    {'z': 128, 'y': 128, 'x': 128}
    >>> round(float(scan.void.sum() / scan.mask.sum()), 4)
    0.1094
    """
    from .ct import read_ct

    return read_ct(ketton_path(), voxel_size=voxel_size, void_value=0, roi="whole")
