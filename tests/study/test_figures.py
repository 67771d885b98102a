"""Figures and tables of a study: every one made, labelled, with realizations' spread."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from standin import standin_member
from study_helpers import write_study

from isa_data.cli import main
from isa_data.study import aggregate, load_study, open_study, run_study
from isa_data.study import figures as F
from isa_data.study.paper import COLUMNS, paper_comparison

TEXT = (
    '[study]\nseed = 9\nrealizations = 3\noutput = "o"\n'
    "[fixed]\ndiameter = 12.0\nheight = 4.0\neps = 0.4\n"
    "[sweep]\ntarget_pvr = [0.2, 0.35, 0.5]\n"
)


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory):
    path = write_study(tmp_path_factory.mktemp("fig"), TEXT)
    run_study(path, member_fn=standin_member, progress=False)
    s = load_study(path)
    ds = open_study(s)
    return s, ds.compute(), aggregate(ds).compute()


#: Figures drawn only for some studies (a calibration, a swept shape or packing).
CONDITIONAL = {"calibration", "shapes_aspect_ratio", "grid_dependence", "packing_comparison"}


@pytest.mark.parametrize("name", [n for n in F.FIGURES if n not in CONDITIONAL])
def test_each_figure_has_labelled_axes_and_legend(study, name: str) -> None:
    s, ds, agg = study
    fig = F.FIGURES[name](ds, agg, s)
    try:
        axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
        assert axes
        for ax in axes:
            if not ax.get_xlabel():  # colorbars
                continue
            assert ax.get_ylabel()
            assert "(" in ax.get_xlabel() or "ln" in ax.get_xlabel()  # units or log axis
        if name not in ("fig02_slices",):
            assert any(ax.get_legend() is not None for ax in axes), "no legend"
    finally:
        plt.close(fig)


def test_profile_band_comes_from_realizations(study) -> None:
    s, ds, agg = study
    fig = F.fig_vertical_profile(ds, agg, s)
    ax = fig.axes[0]
    assert len(ax.lines) == 3 and len(ax.collections) == 3  # a line and a band per level
    plt.close(fig)


def test_write_figures_and_tables(study, tmp_path: Path) -> None:
    s, _, agg = study
    messages: list[str] = []
    written = F.write_figures(s, tmp_path, log=messages.append)
    names = {p.name for p in written}
    for n in F.FIGURES:
        if n not in CONDITIONAL:
            assert f"{n}.png" in names
    assert any("calibration" in m for m in messages)  # reported, not silently skipped
    for p in written:
        assert p.stat().st_size > (10_000 if p.suffix == ".png" else 100)
        if p.suffix == ".png":
            assert p.read_bytes()[:4] == b"\x89PNG"
    for t in ("table_cn_mean", "table_delta", "table_weibull"):
        assert f"{t}.csv" in names and f"{t}.md" in names
    rows = list(csv.DictReader(open(tmp_path / "table_delta.csv")))
    assert len(rows) == 3
    dx, dy = float(rows[0]["delta_x"]), float(rows[0]["delta_y"])
    assert float(rows[0]["rel_diff_x_y_pct"]) == pytest.approx(200 * (dx - dy) / (dx + dy))
    cn = list(csv.DictReader(open(tmp_path / "table_cn_mean.csv")))
    assert float(cn[1]["cn_mean"]) == pytest.approx(float(agg["cn_mean_mean"][1]))
    assert "| target_pvr |" in (tmp_path / "table_weibull.md").read_text()
    # The paper comparison, with its source and matching rule above the table.
    assert {"paper_comparison.md", "paper_comparison.csv"} <= names
    md = (tmp_path / "paper_comparison.md").read_text()
    assert "10.1007/s10035-015-0585-x" in md and "nearest in measured air voids" in md
    rows = list(csv.DictReader(open(tmp_path / "paper_comparison.csv")))
    assert tuple(rows[0]) == COLUMNS
    assert len(rows) == len(paper_comparison(*study[1:], s))
    assert {r["inside"] for r in rows} <= {"yes", "no", "n/a", "not reached",
                                           "not in this study", "no data",
                                           "n/a (used to match the level)"}


def test_cli_figures(study, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s, _, _ = study
    assert main(["study", "figures", str(s.source), "-o", str(tmp_path / "f")]) == 0
    assert "fig04_vertical_profile.png" in capsys.readouterr().out


def test_sweep_anisotropy_plots_the_aggregates(study) -> None:
    s, ds, agg = study
    fig = F.fig_sweep_anisotropy(ds, agg, s)
    try:
        av_ax, delta_ax, rel_ax = fig.axes
        assert av_ax.get_xlabel() == "target_pvr (dimensionless)"
        line = av_ax.lines[0]
        np.testing.assert_allclose(line.get_xdata(), [0.2, 0.35, 0.5])
        np.testing.assert_allclose(line.get_ydata(), 100 * agg["air_voids_mean"].values)
        (z,) = [c for c in delta_ax.containers if c.get_label() == "delta_z"]
        np.testing.assert_allclose(z.lines[0].get_ydata(),
                                   agg["delta_mean"].sel(axis="z").values)
        d = ds["delta"]
        xy = (d.sel(axis="x") + d.sel(axis="y")) / 2
        want = (100 * (d.sel(axis="z") - xy) / xy).mean("realization")
        np.testing.assert_allclose(rel_ax.containers[0].lines[0].get_ydata(), want.values)
    finally:
        plt.close(fig)


def test_members_without_delta_anisotropy_are_reported_not_fatal(study) -> None:
    # A custom member pipeline may write delta alone: the anisotropy figure then says
    # what is missing (MissingQuantity, which write_figures reports) instead of a KeyError.
    s, ds, agg = study
    with pytest.raises(F.MissingQuantity, match="delta_anisotropy"):
        F.fig_sweep_anisotropy(ds.drop_vars("delta_anisotropy"), agg, s)


def test_same_samples_table_spreads_across_the_shared_sweep(tmp_path: Path) -> None:
    text = ('[study]\nseed = 4\nrealizations = 3\noutput = "o"\nsame_samples_across = ["eps"]\n'
            "[fixed]\ndiameter = 12.0\nheight = 4.0\ntarget_pvr = 0.4\n"
            "[sweep]\neps = [0.4, 0.6]\n")
    path = write_study(tmp_path, text)
    run_study(path, member_fn=standin_member, progress=False)
    s = load_study(path)
    ds = open_study(s).compute()
    rows = F.table_same_samples(ds, aggregate(ds).compute(), s)
    assert [r["realization"] for r in rows] == [0, 1, 2, "mean", "s.d. over realizations"]
    av = ds["air_voids"].transpose("realization", "eps").values
    for r in range(3):
        assert rows[r]["air_voids_eps_0.4"] == av[r, 0]
        assert rows[r]["std_across"] == pytest.approx(np.std(av[r], ddof=1))
    assert rows[3]["mean_across"] == pytest.approx(av.mean())
    with pytest.raises(F.NotApplicable, match="same_samples_across is empty"):
        F.table_same_samples(*study_of(tmp_path / "plain"))


def study_of(folder: Path):
    folder.mkdir()
    path = write_study(folder, TEXT)
    run_study(path, member_fn=standin_member, progress=False)
    s = load_study(path)
    ds = open_study(s).compute()
    return ds, aggregate(ds).compute(), s


def test_sweep_anisotropy_sorts_the_values_and_skips_words(tmp_path: Path) -> None:
    text = TEXT.replace("[0.2, 0.35, 0.5]", "[0.5, 0.2, 0.35]")
    path = write_study(tmp_path, text)
    run_study(path, member_fn=standin_member, progress=False)
    s = load_study(path)
    ds = open_study(s).compute()
    agg = aggregate(ds).compute()
    fig = F.fig_sweep_anisotropy(ds, agg, s)
    line = fig.axes[0].containers[0].lines[0]
    np.testing.assert_allclose(line.get_xdata(), [0.2, 0.35, 0.5])
    np.testing.assert_allclose(line.get_ydata(),
                               100 * agg["air_voids_mean"].sel(target_pvr=[0.2, 0.35, 0.5]))
    plt.close(fig)
    words = tmp_path / "words"
    words.mkdir()
    path = write_study(words, TEXT.replace("target_pvr = [0.2, 0.35, 0.5]",
                                           'growth = ["exact", "stepwise"]'))
    run_study(path, member_fn=standin_member, progress=False)
    s = load_study(path)
    ds = open_study(s).compute()
    with pytest.raises(F.NotApplicable, match="not numeric"):
        F.fig_sweep_anisotropy(ds, aggregate(ds).compute(), s)
    assert F.write_figures(s, words / "fig", log=lambda m: None)  # the others are written


def _lambda_range(ds, s, level):
    v = ds["void_lambda"].sel(level.select).isel(realization=0).values
    v = v[np.isfinite(v) & (v > 0)]
    return v.min(), v.max()


def test_weibull_fits_are_drawn_only_over_the_range_of_the_data(study) -> None:
    s, ds, agg = study
    lv = F._weibull_levels(ds, agg, s)
    fig8 = F.fig_weibull_probability(ds, agg, s)
    fig9 = F.fig_weibull_cdf(ds, agg, s)
    try:
        fits = [line for line in fig8.axes[0].lines if line.get_linestyle() == "-"]
        assert len(fits) == len(lv)
        for line, level in zip(fits, lv, strict=True):
            lo, hi = _lambda_range(ds, s, level)
            x = line.get_xdata()
            assert x.min() == pytest.approx(np.log(lo)) and x.max() == pytest.approx(np.log(hi))
        # Fig 9: per level a step (the data) and a fitted curve with its band.
        curves = fig9.axes[0].lines[1::2]
        assert len(curves) == len(lv)
        for line, level in zip(curves, lv, strict=True):
            lo, hi = _lambda_range(ds, s, level)
            x = line.get_xdata()
            assert x.min() == pytest.approx(lo) and x.max() == pytest.approx(hi)
        assert "range of the data" in fig9.axes[0].get_title()
    finally:
        plt.close(fig8)
        plt.close(fig9)


def _stack_window_member(params, seed, threads=None):
    ds = standin_member(params, seed, threads)
    ds.attrs["sampled_window"] = ("stack: [lowest particle bottom, highest particle top] = "
                                  "[-4.35, 34.9] mm of the stack; z from its bottom")
    return ds


def test_vertical_profile_says_which_window_it_shows(study, tmp_path: Path) -> None:
    s, ds, agg = study
    assert F.sampled_window(s)[0] == "complete"  # members without the attribute
    fig = F.fig_vertical_profile(ds, agg, s)
    assert "complete window" in fig.axes[0].get_title()
    plt.close(fig)
    path = write_study(tmp_path, TEXT.replace("[fixed]\n", '[fixed]\nwindow = "stack"\n'))
    run_study(path, member_fn=_stack_window_member, progress=False)
    s2 = load_study(path)
    name, text = F.sampled_window(s2)
    assert name == "stack" and text.startswith("stack: [lowest particle bottom")
    assert "34.9" not in text and "of the stack" in text  # one member's extent left out
    d2 = open_study(s2).compute()
    fig = F.fig_vertical_profile(d2, aggregate(d2).compute(), s2)
    try:
        assert "whole stack" in fig.axes[0].get_title()
        assert "lowest particle bottom" in fig.axes[0].get_legend().get_title().get_text()
    finally:
        plt.close(fig)


def test_profiles_on_offset_grids_are_averaged_over_realizations() -> None:
    # Two realizations on z grids offset by half a step (as whole-stack windows are):
    # the union of heights holds each value once; the level's curve must be the mean of
    # the two interpolated profiles, not a zigzag between them.
    z = np.arange(0.0, 10.0, 1.0)
    a = xr.DataArray(0.1 + 0.01 * z, dims="z", coords={"z": z})
    b = xr.DataArray(0.3 + 0.01 * (z + 0.5), dims="z", coords={"z": z + 0.5})
    prof = xr.concat([a, b], "realization", join="outer").expand_dims(target_pvr=[0.2])
    ds = xr.Dataset({"air_voids_profile": prof.assign_coords(realization=[0, 1])})
    agg = aggregate(ds)
    level = F.Level((0,), {"target_pvr": 0.2}, "x")
    zz, mean, std = F._level_profile(ds, agg, level)
    inside = (zz >= 0.5) & (zz <= 9.0)
    np.testing.assert_allclose(mean[inside], 0.2 + 0.01 * zz[inside])  # (0.1 + 0.3) / 2 + ...
    np.testing.assert_allclose(std[inside], np.std([0.1, 0.3], ddof=1))
    # On one shared grid the aggregate itself is drawn.
    one = xr.Dataset({"air_voids_profile": xr.concat([a, a + 0.2], "realization")
                      .expand_dims(target_pvr=[0.2]).assign_coords(realization=[0, 1])})
    zz, mean, _ = F._level_profile(one, aggregate(one), level)
    np.testing.assert_allclose(mean, 0.2 + 0.01 * z)


def test_cn_histogram_follows_the_members_neighbourhood(study) -> None:
    s, ds, agg = study
    six = ds.copy()
    six["cn_histogram"] = ds["cn_histogram"].copy()
    six["cn_histogram"].attrs["connectivity"] = 6
    for data, nbrs in ((ds, 26), (six, 6)):
        fig = F.fig_cn_histogram(data, agg, s)
        ax = fig.axes[0]
        assert ax.get_xlabel().endswith(f"of {nbrs})")
        bars = ax.patches
        levels_shown = len(ax.get_legend().get_texts())
        assert len(bars) == levels_shown * (nbrs + 1)
        plt.close(fig)
