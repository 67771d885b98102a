"""open_study combines members lazily on the sweep dims; aggregate matches numpy."""

from __future__ import annotations

from pathlib import Path

import dask.array as da
import numpy as np
import pytest
import xarray as xr
from standin import standin_member
from study_helpers import write_study

from isa_data.io import open_sample
from isa_data.study import aggregate, load_study, open_study, run_study

TEXT = (
    '[study]\nseed = 4\nrealizations = 3\noutput = "o"\n'
    "[fixed]\ndiameter = 12.0\nheight = 4.0\ntarget_pvr = 0.45\n"
    "[sweep]\nmu = [0.5, 0.8]\neps = [0.4, 0.5]\n"
)


@pytest.fixture
def done_study(tmp_path: Path) -> Path:
    path = write_study(tmp_path, TEXT)
    run_study(path, member_fn=standin_member, progress=False)
    return path


def test_open_study_dims_coords_and_laziness(done_study: Path) -> None:
    ds = open_study(done_study)
    assert list(ds.dims)[:3] == ["mu", "eps", "realization"]
    assert ds["mu"].values.tolist() == [0.5, 0.8] and ds["eps"].values.tolist() == [0.4, 0.5]
    assert ds["air_voids_profile"].dims[:3] == ("mu", "eps", "realization")
    assert isinstance(ds["air_voids_profile"].data, da.Array)  # lazy
    assert isinstance(ds["cn_histogram"].data, da.Array)
    assert "void" not in ds and "mask" not in ds  # voxel grids differ with eps: dropped
    assert ds.attrs["members_done"] == 12
    # Values are exactly the members' (member m-1-0_r02: mu = 0.8, eps = 0.4, r = 2).
    s = load_study(done_study)
    member = open_sample(s.member_path(s.member((1, 0, 2))))
    got = ds["air_voids_profile"].sel(mu=0.8, eps=0.4, realization=2).dropna("z")
    np.testing.assert_array_equal(got.values, member["air_voids_profile"].values)
    assert float(ds["air_voids"].sel(mu=0.8, eps=0.4, realization=2)) == float(member.air_voids)
    # z of eps 0.4 and 0.5 differ: aligned on the union, NaN where a member has no plane.
    assert ds.sizes["z"] > member.sizes["z"]
    # Ragged per-void tables padded with NaN.
    lam = ds["void_lambda"].sel(mu=0.8, eps=0.4, realization=2).values
    n = member.sizes["void_label"]
    np.testing.assert_array_equal(lam[:n], member["void_lambda"].values)
    assert np.isnan(lam[n:]).all()
    assert ds["void_label"].values.tolist() == list(range(ds.sizes["void_label"]))
    assert "void_volume" not in ds  # only void_lambda of the per-void tables is kept
    assert ds["percolates"].dtype == np.float64


def test_a_point_whose_members_have_different_parameters_is_refused(
    done_study: Path,
) -> None:
    # open_study labelled each point with the target_pvr of the member read last, so
    # members of two calibrations of one level were averaged unnoticed.
    from isa_data import ISAParams
    from isa_data.io import save

    s = load_study(done_study)
    path = s.member_path(s.member((1, 0, 2)))
    member = open_sample(path)
    params = ISAParams.from_json(member.attrs["isa_params"]).replace(target_pvr=0.5)
    member.attrs["isa_params"] = params.to_json()
    save(member, path)
    with pytest.raises(ValueError, match=r"different parameters \(target_pvr 0\.45 in "
                       r"m-1-0_r00 but 0\.5 in m-1-0_r02\)"):
        open_study(done_study)


def test_missing_members_are_nan_and_output_folder_opens(done_study: Path) -> None:
    s = load_study(done_study)
    s.member_path(s.member((0, 1, 1))).unlink()
    ds = open_study(s.output)  # the output folder works as well as the TOML file
    assert ds.attrs["members_done"] == 11
    assert np.isnan(float(ds["air_voids"].sel(mu=0.5, eps=0.5, realization=1)))
    agg = aggregate(ds).compute()
    assert int(agg["air_voids_count"].sel(mu=0.5, eps=0.5)) == 2
    assert int(agg["air_voids_count"].sel(mu=0.8, eps=0.5)) == 3


def test_a_study_without_sweep_opens_on_realizations(tmp_path: Path) -> None:
    # No [sweep]: the members differ by realization alone (this used to fail to unstack).
    path = write_study(tmp_path, '[study]\nseed = 4\nrealizations = 3\noutput = "o"\n'
                       "[fixed]\ndiameter = 12.0\nheight = 4.0\ntarget_pvr = 0.45\n")
    run_study(path, member_fn=standin_member, progress=False)
    s = load_study(path)
    s.member_path(s.member((1,))).unlink()
    ds = open_study(path)
    assert ds["air_voids"].dims == ("realization",)
    assert ds["realization"].values.tolist() == [0, 1, 2]
    assert ds.attrs["members_done"] == 2
    for r in (0, 2):
        member = open_sample(s.member_path(s.member((r,))))
        assert float(ds["air_voids"].sel(realization=r)) == float(member.air_voids)
    assert np.isnan(float(ds["air_voids"].sel(realization=1)))


def test_open_study_without_members(tmp_path: Path) -> None:
    path = write_study(tmp_path, TEXT)
    with pytest.raises(FileNotFoundError, match="no completed member"):
        open_study(path)


def test_aggregate_matches_numpy_on_known_values() -> None:
    rng = np.random.default_rng(0)
    scalar = rng.random((3, 5))
    scalar[1, 2] = np.nan
    profile = rng.random((3, 5, 4))
    hist = rng.integers(0, 10, (3, 5, 27))
    ds = xr.Dataset(
        {
            "s": (("level", "realization"), scalar, {"units": "mm"}),
            "p": (("level", "realization", "z"), profile),
            "h": (("level", "realization", "cn"), hist),
            "flag": (("level", "realization"), scalar > 0.5),
            "const": (("level",), np.ones(3)),
        }
    ).chunk({"realization": 2})
    agg = aggregate(ds)
    assert isinstance(agg["s_mean"].data, da.Array)  # lazy in, lazy out
    agg = agg.compute()
    np.testing.assert_allclose(agg["s_mean"], np.nanmean(scalar, axis=1))
    np.testing.assert_allclose(agg["s_std"], np.nanstd(scalar, axis=1, ddof=1))
    np.testing.assert_array_equal(agg["s_count"], [5, 4, 5])
    np.testing.assert_allclose(agg["p_mean"], profile.mean(axis=1))
    np.testing.assert_allclose(agg["p_std"], profile.std(axis=1, ddof=1))
    np.testing.assert_allclose(agg["h_mean"], hist.mean(axis=1))
    np.testing.assert_allclose(agg["h_std"], hist.std(axis=1, ddof=1))
    assert agg["s_mean"].attrs["units"] == "mm"
    assert "const_mean" not in agg  # no realization dim: nothing to aggregate
    assert set(agg["flag_mean"].values.tolist()) <= {0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 0.25, 0.5,
                                                      0.75}
    one = aggregate(ds.isel(realization=[0]))
    assert np.isnan(one["s_std"].values).all()  # one realization: no spread
    with pytest.raises(ValueError, match="no 'member' dimension"):
        aggregate(ds, dim="member")
