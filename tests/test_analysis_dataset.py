"""isa_data.analyse on sample Datasets, and the ``isa-data analyse`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

import isa_data
from isa_data import ISAParams, analyse, generate, open_sample, save
from isa_data.analysis.dataset import ANALYSIS_VARIABLES
from isa_data.cli import main
from isa_data.schema import VARIABLES, voxel_dataset


@pytest.fixture(scope="module")
def sample() -> xr.Dataset:
    return generate(ISAParams(diameter=16, height=6, eps=0.4), seed=3)


@pytest.fixture(scope="module")
def analysed(sample) -> xr.Dataset:
    return analyse(sample)


def test_every_result_is_a_registered_labelled_variable(analysed):
    for name in ANALYSIS_VARIABLES:
        assert name in analysed.variables, name
        assert name in VARIABLES, f"{name} is not registered in schema.VARIABLES"
        units, long_name = VARIABLES[name]
        assert analysed[name].attrs["units"] == units
        assert analysed[name].attrs["long_name"] == long_name
    assert analysed["radius"].attrs["units"] == "mm"
    assert analysed["cn"].values.tolist() == list(range(27))
    assert analysed["axis"].values.tolist() == ["x", "y", "z"]
    assert analysed["radial_air_voids"].dims == ("z", "radius")
    assert analysed["void_extent"].dims == ("void_label", "axis")


def test_results_agree_with_the_generator_and_the_array_functions(sample, analysed):
    assert float(analysed.air_voids) == pytest.approx(float(sample.air_voids))
    np.testing.assert_allclose(analysed.air_voids_profile, sample.air_voids_profile)
    assert int(analysed.void_count) == analysed.sizes["void_label"]
    assert float(analysed.void_lambda.max()) == 1.0
    assert 0 < float(analysed.cn_mean) <= 26
    assert float(analysed.cn_histogram.sum()) == pytest.approx(1.0)
    assert float(analysed.matter_distance_histogram.sum()) == pytest.approx(1.0)
    assert float(analysed.specific_surface) > 0
    assert bool(analysed.percolates) == bool(analysed.void_touches_top.values[
        analysed.void_touches_bottom.values].any())
    # the disc's axis is x = y = 0
    assert analysed.radial_air_voids.attrs["axis_x"] == pytest.approx(0.0, abs=1e-9)
    assert analysed.radial_air_voids.attrs["axis_y"] == pytest.approx(0.0, abs=1e-9)


def test_options_are_recorded(sample):
    out = analyse(sample, connectivity=18, radial_bin_mm=1.0, min_void_voxels=3)
    opts = json.loads(out.attrs["analysis_options"])
    assert opts["connectivity"] == 18 and opts["radial_bin_mm"] == 1.0
    assert opts["min_void_voxels"] == 3
    assert out.cn_histogram.attrs["connectivity"] == 18
    assert out.radial_air_voids.attrs["bin_width_mm"] == 1.0
    assert out.void_volume.attrs["min_void_voxels"] == 3
    assert int(out.void_voxels.min()) >= 3


def test_known_cube_void():
    c = np.arange(8) * 0.5
    void = np.zeros((8, 8, 8), bool)
    void[2:6, 2:6, 2:6] = True
    out = analyse(voxel_dataset(void, np.ones_like(void), z=c, y=c - 1.75, x=c - 1.75))
    assert float(out.air_voids) == 64 / 512
    assert out.delta.values.tolist() == [0.75, 0.75, 0.75]
    assert float(out.void_volume[0]) == 64 * 0.125
    assert out.void_extent.values[0].tolist() == [2.0, 2.0, 2.0]
    assert not bool(out.percolates)
    assert float(out.matter_distance_max) == pytest.approx(np.sqrt(3 * 1.0**2))


def test_flipping_z_keeps_every_scalar(sample, analysed):
    flipped = voxel_dataset(
        sample.void.values[::-1].copy(),
        sample.mask.values[::-1].copy(),
        z=sample.z.values,
        y=sample.y.values,
        x=sample.x.values,
    )
    # The same sample upside down: the same seed, so the same bootstrap stream.
    flipped.attrs.update({k: v for k, v in sample.attrs.items() if k.startswith("seed")})
    other = analyse(flipped)
    for name in ANALYSIS_VARIABLES:
        if analysed[name].ndim == 0:
            a, b = analysed[name].values.item(), other[name].values.item()
            assert a == pytest.approx(b, rel=1e-9, nan_ok=True), name


def test_saved_analysis_reads_back_identically(analysed, tmp_path):
    path = save(analysed, tmp_path / "a.nc")
    back = open_sample(path)
    for name in ANALYSIS_VARIABLES:
        np.testing.assert_array_equal(back[name].values, analysed[name].values)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match=r"xarray\.Dataset"):
        analyse(np.zeros((3, 3, 3), bool))
    ds = xr.Dataset({"void": (("z", "y", "x"), np.zeros((2, 2, 2), bool))})
    with pytest.raises(ValueError, match="mask"):
        analyse(ds)


def test_cli_prints_a_summary_and_saves(sample, tmp_path, capsys):
    src = save(sample, tmp_path / "s.nc")
    out = tmp_path / "out.nc"
    assert main(["analyse", str(src), "-o", str(out), "--radial-bin", "1.5"]) == 0
    text = capsys.readouterr().out
    for word in ("air voids", "voids (6-connected)", "Weibull beta", "specific surface", "mm-1"):
        assert word in text
    back = open_sample(out)
    assert json.loads(back.attrs["analysis_options"])["radial_bin_mm"] == 1.5
    assert "surface_area" in back


def test_cli_errors_are_one_line_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "out.nc"
    assert main(["analyse", str(tmp_path / "missing.nc"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no such sample file" in err and "Traceback" not in err
    assert not out.exists()


def test_analyse_is_exported():
    assert isa_data.analyse is analyse and "analyse" in isa_data.__all__


def test_ct_like_stack_anisotropic_and_off_centre():
    # A CT-like stack: anisotropic grid, a core that does not fill the field and is off
    # centre, and one spherical pore of radius 4 mm (10 points across at dz = 0.4).
    dz, dy, dx = 0.4, 0.25, 0.25
    z = np.arange(40) * dz
    y = np.arange(80) * dy
    x = np.arange(96) * dx
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij", sparse=True)
    cy, cx = 10.0, 12.5
    mask = np.broadcast_to((yy - cy) ** 2 + (xx - cx) ** 2 <= 9.5**2, (40, 80, 96)).copy()
    void = ((zz - 8.0) ** 2 + (yy - cy) ** 2 + (xx - cx) ** 2 <= 16.0) & mask
    out = analyse(voxel_dataset(void, mask, z=z, y=y, x=x))
    assert out.radial_air_voids.attrs["axis_y"] == pytest.approx(cy, abs=0.01)
    assert out.radial_air_voids.attrs["axis_x"] == pytest.approx(cx, abs=0.01)
    assert float(out.surface_area) == pytest.approx(4 * np.pi * 16, rel=0.05)
    assert float(out.void_volume[0]) == pytest.approx(4 / 3 * np.pi * 64, rel=0.03)
    assert int(out.void_count) == 1 and not bool(out.void_touches_side[0])
    # the pore sits on the axis: the first annuli are void, the outer ones not
    assert float(out.radial_air_voids_mean[0]) > 0.3
    assert float(out.radial_air_voids_mean[-1]) == 0.0
