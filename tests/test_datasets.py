"""isa_data.datasets: the sample data shipped inside the package."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import tifffile

import isa_data
from isa_data import datasets


def test_ketton_is_shipped_and_reads_as_a_sample():
    scan = isa_data.datasets.ketton()
    assert dict(scan.sizes) == {"z": 128, "y": 128, "x": 128}
    raw = tifffile.imread(datasets.ketton_path())
    assert raw.shape == (128, 128, 128) and set(np.unique(raw)) == {0, 255}
    np.testing.assert_array_equal(scan.void.values, raw == 0)  # 0 = pore
    assert bool(scan.mask.all())
    np.testing.assert_allclose(np.diff(scan.x.values), datasets.KETTON_VOXEL_SIZE)
    assert scan.x.attrs["units"] == "mm"


def test_ketton_voxel_size_is_the_callers():
    scan = datasets.ketton(voxel_size=0.01)
    np.testing.assert_allclose(np.diff(scan.z.values), 0.01)


def test_ketton_crop_is_the_corner_of_the_shared_stack(shared_dir):
    full = tifffile.imread(shared_dir / "data" / "ketton" / "ketton.tif")
    np.testing.assert_array_equal(tifffile.imread(datasets.ketton_path()), full[:128, :128, :128])


def test_a_damaged_data_file_is_refused(tmp_path, monkeypatch):
    bad = tmp_path / "isa_data" / "data"
    bad.mkdir(parents=True)
    shutil.copy(datasets.ketton_path(), bad / "ketton_crop.tif")
    with open(bad / "ketton_crop.tif", "r+b") as fh:
        fh.seek(-1, 2)
        fh.write(b"\x01")
    monkeypatch.setattr(datasets.resources, "files", lambda _pkg: tmp_path / "isa_data")
    with pytest.raises(ValueError, match="damaged"):
        datasets.ketton_path()
    (bad / "ketton_crop.tif").unlink()
    with pytest.raises(FileNotFoundError, match="reinstall"):
        datasets.ketton_path()
