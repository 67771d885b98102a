"""Specification of isa_data.ct.compare: a scan side by side with samples."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from isa_data import open_sample, save
from isa_data.cli import main
from isa_data.ct.compare import compare, comparison_table
from isa_data.schema import voxel_dataset


def cubes(n_cubes: int, side: int, shape=(12, 20, 20), step: float = 0.5):
    """Isolated void cubes of side `side` voxels along a diagonal, all in the mask."""
    void = np.zeros(shape, bool)
    for k in range(n_cubes):
        o = 1 + k * (side + 1)
        void[1:1 + side, o:o + side, o:o + side] = True
    mask = np.ones(shape, bool)
    axes = {n: np.arange(s) * step for n, s in zip("zyx", shape, strict=True)}
    return voxel_dataset(void, mask, **axes, attrs={"isa_kind": "test"})


def test_identical_samples_compare_equal():
    a = cubes(3, 2)
    cmp = compare(a, [a.copy()], names=["scan", "copy"])
    for name in ("air_voids", "void_count", "cn_mean", "specific_surface"):
        assert cmp[name].values[0] == cmp[name].values[1], name
    assert cmp["ks_void_volume_statistic"].values[1] == 0.0
    assert cmp["ks_void_volume_pvalue"].values[1] == 1.0
    assert np.isnan(cmp["ks_void_volume_statistic"].values[0])
    assert cmp.attrs["equal_resolution"] == 1


def test_known_voids_and_their_distance():
    scan, other = cubes(3, 2), cubes(2, 3)
    cmp = compare(scan, [other])
    np.testing.assert_array_equal(cmp["void_count"].values, [3, 2])
    n = scan.void.size
    np.testing.assert_allclose(cmp["air_voids"].values, [3 * 8 / n, 2 * 27 / n])
    # Void volumes 8 and 27 voxels of 0.125 mm3: fully separated distributions.
    assert cmp["ks_void_volume_statistic"].values[1] == 1.0
    expected = stats.ks_2samp([1.0] * 3, [3.375] * 2).pvalue
    np.testing.assert_allclose(cmp["ks_void_volume_pvalue"].values[1], expected)
    # lambda = V / V_max is 1 for every equal-sized void: no distance at all.
    assert cmp["ks_void_lambda_statistic"].values[1] == 0.0
    np.testing.assert_allclose(cmp["delta"].sel(sample="sample 1", axis="x"), 2 / 3)


def test_ensemble_summary_and_table():
    scan = cubes(3, 2)
    samples = [cubes(1, 3), cubes(2, 3), cubes(2, 2)]
    cmp = compare(scan, samples, names=["scan", "a", "b", "c"])
    vals = cmp["air_voids"].values[1:]
    np.testing.assert_allclose(cmp.attrs["ensemble_mean_air_voids"], vals.mean())
    np.testing.assert_allclose(cmp.attrs["ensemble_std_air_voids"], vals.std(ddof=1))
    pooled = [3.375] + [3.375] * 2 + [1.0] * 2  # void volumes (mm3) of a, b and c
    np.testing.assert_allclose(cmp.attrs["pooled_ks_void_volume_statistic"],
                               stats.ks_2samp([1.0] * 3, pooled).statistic)
    text = comparison_table(cmp)
    assert text.splitlines()[0].split()[:5] == ["measure", "scan", "a", "b", "c"]
    assert f"{cmp['air_voids'].values[2]:.4f}" in text and "mean ± sd" in text


def test_figures_and_saving(tmp_path):
    cmp = compare(cubes(3, 2), [cubes(2, 3)], figures=tmp_path / "figs")
    files = json.loads(cmp.attrs["figures"])
    assert sorted(p.split("/")[-1] for p in files) == [
        "cn_histogram.png", "profiles.png", "slices.png", "weibull.png"]
    for f in files:
        with open(f, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert not list((tmp_path / "figs").glob(".*.tmp"))
    back = open_sample(save(cmp, tmp_path / "cmp.nc"))
    assert list(back["sample"].values) == ["scan", "sample 1"]
    np.testing.assert_array_equal(back["air_voids"].values, cmp["air_voids"].values)


def test_analysed_inputs_are_not_analysed_again(monkeypatch):
    import isa_data.analysis as analysis

    done = analysis.analyse(cubes(3, 2))
    calls = []
    real = analysis.analyse
    monkeypatch.setattr(analysis, "analyse", lambda ds, **kw: calls.append(1) or real(ds, **kw))
    compare(done, [cubes(2, 3)])
    assert len(calls) == 1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [(dict(samples=[]), "at least one sample"), (dict(names=["a"]), "1 entries"),
     (dict(names=["a", "a"]), "unique")],
)
def test_bad_arguments(kwargs, message):
    scan = cubes(3, 2)
    kwargs = {"samples": [cubes(2, 3)], **kwargs}
    with pytest.raises(ValueError, match=message):
        compare(scan, **kwargs)


def test_cli_compare(tmp_path, capsys):
    a = save(cubes(3, 2), tmp_path / "scan.nc")
    b = save(cubes(2, 3), tmp_path / "virtual.nc")
    out = tmp_path / "table.nc"
    assert main(["compare", str(a), str(b), "-o", str(out), "--figures",
                 str(tmp_path / "figs")]) == 0
    printed = capsys.readouterr().out
    assert "scan" in printed and "virtual" in printed and "KS distance" in printed
    assert list(open_sample(out)["sample"].values) == ["scan", "virtual"]
    assert (tmp_path / "figs" / "weibull.png").is_file()
    missing = tmp_path / "nope.nc"
    assert main(["compare", str(a), str(missing), "-o", str(tmp_path / "t2.nc")]) == 2
    assert not (tmp_path / "t2.nc").exists()


def test_ketton_goes_through_analyse_and_compare(tmp_path):
    from test_ct import ketton_path

    from isa_data import ISAParams, analyse, generate, read_ct

    # A 128^3 block of the real stack (box ROI and trim), to keep the test quick.
    scan = read_ct(ketton_path(), voxel_size=0.005, roi="box:0,0.64,0,0.64", trim=(64, 64))
    assert scan.void.shape == (128, 128, 128)
    raw = __import__("tifffile").imread(ketton_path())[64:192, :128, :128]
    done = analyse(scan)
    np.testing.assert_allclose(float(done.air_voids), (raw == 0).mean())
    assert int(done.void_count) > 10
    virtual = generate(ISAParams(diameter=8.0, height=2.0, eps=0.1), seed=1, threads=1)
    cmp = compare(done, [virtual], figures=tmp_path / "figs")
    assert list(cmp["sample"].values) == ["ketton.tif", "sample 1"]
    assert cmp.attrs["equal_resolution"] == 0
    assert 0 < cmp["ks_void_volume_statistic"].values[1] <= 1
    assert "matter distances are not comparable" in comparison_table(cmp)


def test_cli_match_air_voids(tmp_path, capsys):
    from isa_data import ISAParams, generate

    params = ISAParams(diameter=8.0, height=2.0, eps=0.1, target_pvr=0.45)
    scan = save(generate(params, seed=7, threads=1), tmp_path / "scan.nc")
    pfile = tmp_path / "params.json"
    pfile.write_text(params.replace(target_pvr=0.3).to_json())
    out = tmp_path / "table.nc"
    assert main(["compare", str(scan), "--match-air-voids", "--ensemble", "3",
                 "--params", str(pfile), "-o", str(out)]) == 0
    assert "calibrated target_pvr" in capsys.readouterr().out
    cmp = open_sample(out)
    assert list(cmp["sample"].values) == ["scan", "matched 1", "matched 2", "matched 3"]
    record = json.loads(cmp.attrs["calibration"])
    assert record["converged"]
    # Fresh seeds scatter around the calibrated value (sd about 0.018 at this size):
    # the mean of three lies within three standard errors plus the tolerance.
    assert abs(cmp.attrs["ensemble_mean_air_voids"] - cmp["air_voids"].values[0]) < 0.04
    assert main(["compare", str(scan), "-o", str(tmp_path / "none.nc")]) == 2
