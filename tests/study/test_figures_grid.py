"""Every measure against grid spacing: the same stacks on every grid, figure and table."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from study_helpers import write_study

from isa_data.io import open_sample
from isa_data.study import load_study, run_study
from isa_data.study.figures import NotApplicable
from isa_data.study.figures_grid import (
    fig_grid_dependence,
    grid_dependence,
    grid_measures,
    member_measures,
    table_grid_dependence,
)

GRID_STUDY = (
    '[study]\nseed = 3\nrealizations = 2\noutput = "o"\nsame_samples_across = ["eps"]\n'
    "[fixed]\ndiameter = 12.0\nheight = 4.0\ntarget_pvr = 0.4\n[sweep]\neps = [0.6, 0.4]\n"
)


def reference_cn_mean(void: np.ndarray, mask: np.ndarray, connectivity: int) -> float:
    """<C_n> by plain numpy shifts (neighbours outside the field or mask are not void)."""
    v = void & mask
    padded = np.pad(v, 1)
    cn = np.zeros(v.shape, int)
    for d in itertools.product((-1, 0, 1), repeat=3):
        if 0 < sum(map(abs, d)) <= {6: 1, 18: 2, 26: 3}[connectivity]:
            cn += padded[tuple(slice(1 + k, 1 + k + n) for k, n in zip(d, v.shape, strict=True))]
    return float(cn[v].mean())


@pytest.fixture(scope="module")
def grid_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = write_study(tmp_path_factory.mktemp("grid"), GRID_STUDY)
    report = run_study(path, workers=2, progress=False)
    assert not report.failed, report.failed
    return path


def test_grid_dependence_separates_grid_effect_from_stack_spread() -> None:
    rng = np.random.default_rng(0)
    stacks = rng.normal(10.0, 1.0, 40)
    flat = grid_dependence(np.vstack([stacks, stacks + rng.normal(0, 0.01, 40)]))
    assert flat["independent"] is True and flat["within"] < 0.05 < flat["between"]
    trend = grid_dependence(np.vstack([stacks, 2.0 * stacks, 3.0 * stacks]))
    assert trend["independent"] is False
    assert trend["change"] == pytest.approx(2.0)  # 3x the mean at the coarsest grid
    np.testing.assert_allclose(trend["mean"], np.array([1, 2, 3]) * stacks.mean())
    # A missing member (NaN) is left out, not propagated.
    v = np.vstack([stacks, stacks]).copy()
    v[1, 0] = np.nan
    assert np.isfinite(grid_dependence(v)["mean"]).all()
    assert grid_dependence(np.full((2, 1), 1.0))["independent"] is None  # one stack


def test_member_measures_takes_continuous_values_and_missing_as_nan() -> None:
    ds = xr.Dataset({"air_voids": 0.2, "continuous_air_voids": 0.21,
                     "continuous_profile": ("z", [0.1, 0.2])})
    m = member_measures(ds)
    assert m["air_voids"] == 0.2 and m["continuous_air_voids"] == 0.21
    assert "continuous_profile" not in m  # scalars only
    assert np.isnan(m["cn_mean_6"]) and np.isnan(m["delta_z"])


def test_grid_measures_are_those_of_the_members(grid_study: Path) -> None:
    s = load_study(grid_study)
    gm = grid_measures(s)
    assert gm["air_voids"].dims == ("eps", "realization") and gm.sizes["realization"] == 2
    for m in s.members():
        member = open_sample(s.member_path(m))
        i, r = m.index
        at = gm.isel(eps=i, realization=r)
        assert float(at["air_voids"]) == float(member["air_voids"])
        assert float(at["cn_mean_26"]) == float(member["cn_mean"])  # the member's own
        void, mask = member["void"].values, member["mask"].values
        assert float(at["cn_mean_26"]) == pytest.approx(reference_cn_mean(void, mask, 26))
        for c in (6, 18):  # counted again from the voxels
            ref = reference_cn_mean(void, mask, c)
            assert float(at[f"cn_mean_{c}"]) == pytest.approx(ref, rel=1e-12)
        sizes = member["void_voxels"].values
        void_points = int(member["void"].values.sum())
        assert float(at["largest_void_share"]) == pytest.approx(sizes.max() / void_points)
        assert float(at["delta_z"]) == float(member["delta"].sel(axis="z"))
    # The same stack on both grids: air voids close, not equal (two grids).
    av = gm["air_voids"].values
    assert np.all(np.abs(av[0] - av[1]) < 0.05) and not np.array_equal(av[0], av[1])


def test_table_and_figure(grid_study: Path) -> None:
    s = load_study(grid_study)
    rows = table_grid_dependence(None, None, s)
    names = [r["measure"] for r in rows]
    for key in ("air_voids", "cn_mean_6", "cn_mean_18", "cn_mean_26", "delta_x", "delta_z",
                "void_count", "largest_void_share", "percolates", "weibull_beta",
                "specific_surface", "matter_distance_mean"):
        assert key in names, key
    row = rows[names.index("air_voids")]
    # Finest grid first whatever the sweep order ([0.6, 0.4] in the file).
    assert list(row)[2:4] == ["eps_0.4", "eps_0.4_sd"]
    gm = grid_measures(s)
    assert row["eps_0.4"] == pytest.approx(float(gm["air_voids"].sel(eps=0.4).mean()))
    assert row["grid_independent"] in ("yes", "no")
    fig = fig_grid_dependence(None, None, s)
    assert len([a for a in fig.axes if a.get_visible()]) == len(rows)


def test_not_applicable_without_shared_grid(tmp_path: Path) -> None:
    path = write_study(tmp_path, GRID_STUDY.replace('same_samples_across = ["eps"]\n', ""))
    with pytest.raises(NotApplicable):
        table_grid_dependence(None, None, load_study(path))
