"""The aspect-ratio figure of a study (synthetic members: the stand-in pipeline)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from standin import standin_member
from study_helpers import write_study

from isa_data.study import aggregate, load_study, open_study, run_study
from isa_data.study import figures as F
from isa_data.study.figures_shapes import fig_aspect_ratio

TEXT = (
    '[study]\nseed = 5\nrealizations = 3\noutput = "o"\n'
    '[fixed]\ndiameter = 12.0\nheight = 4.0\neps = 0.4\nshape = "ellipse"\n'
    "[sweep]\naspect_ratio = [3.0, 1.0, 2.0]\n"
)


def _study(folder: Path, text: str = TEXT):
    path = write_study(folder, text)
    run_study(path, member_fn=standin_member, progress=False)
    s = load_study(path)
    ds = open_study(s).compute()
    return s, ds, aggregate(ds).compute()


def test_slices_and_delta_against_aspect_ratio(tmp_path: Path) -> None:
    s, ds, agg = _study(tmp_path)
    fig = fig_aspect_ratio(ds, agg, s)
    try:
        slices, ax_d, ax_a = fig.axes[:3], fig.axes[3], fig.axes[4]
        assert len(fig.axes) == 5
        # slices in increasing aspect ratio, each the middle slice of realization 0
        assert [a.get_title().splitlines()[0] for a in slices] == [
            "aspect ratio 1", "aspect ratio 2", "aspect ratio 3"]
        for ax in fig.axes:
            assert "(" in ax.get_xlabel() and ax.get_ylabel()
        # delta per axis: the aggregates, in increasing aspect ratio
        for k, a in enumerate("xyz"):
            line = ax_d.containers[k].lines[0]
            assert ax_d.containers[k].get_label() == f"delta_{a}"
            np.testing.assert_allclose(
                line.get_ydata(), agg["delta_mean"].sel(axis=a, aspect_ratio=[1.0, 2.0, 3.0]))
        d = ds["delta"].sel(aspect_ratio=[1.0, 2.0, 3.0])
        xy = (d.sel(axis="x") + d.sel(axis="y")) / 2
        want = (100 * (d.sel(axis="z") - xy) / xy).mean("realization")
        line = ax_a.containers[0].lines[0]
        np.testing.assert_allclose(line.get_xdata(), [1.0, 2.0, 3.0])
        np.testing.assert_allclose(line.get_ydata(), want.values)
        assert ax_d.get_legend() is not None and ax_a.get_legend() is not None
    finally:
        plt.close(fig)


def test_other_sweeps_take_their_first_value(tmp_path: Path) -> None:
    s, ds, agg = _study(tmp_path, TEXT + "mu = [0.7, 0.8]\n")
    fig = fig_aspect_ratio(ds, agg, s)
    try:
        assert "mu = 0.7" in fig._suptitle.get_text()
        line = fig.axes[3].containers[2].lines[0]
        np.testing.assert_allclose(line.get_ydata(), agg["delta_mean"].sel(
            axis="z", mu=0.7, aspect_ratio=[1.0, 2.0, 3.0]))
    finally:
        plt.close(fig)


def test_not_applicable_without_an_aspect_ratio_sweep(tmp_path: Path) -> None:
    s, ds, agg = _study(tmp_path, TEXT.replace("aspect_ratio = [3.0, 1.0, 2.0]", "mu = [0.7, 0.8]"))
    with pytest.raises(F.NotApplicable, match="does not sweep aspect_ratio"):
        fig_aspect_ratio(ds, agg, s)


def test_missing_voxels(tmp_path: Path) -> None:
    s, ds, agg = _study(tmp_path)
    for pos in range(3):  # realization 0 of every sweep point
        s.member_path(s.member((pos, 0))).unlink()
    with pytest.raises(F.MissingQuantity, match="keep_voxels"):
        fig_aspect_ratio(ds, agg, s)


def test_write_figures_once_registered(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Registered in figures.FIGURES (the integrator's one-line hook), the figure is
    written for an aspect-ratio sweep and silently left out for any other study."""
    # Only this figure (and no table), so that the test does not draw all the others.
    monkeypatch.setattr(F, "FIGURES", {"shapes_aspect_ratio": fig_aspect_ratio})
    monkeypatch.setattr(F, "TABLES", {})
    (tmp_path / "a").mkdir()
    s, _, _ = _study(tmp_path / "a")
    logged: list[str] = []
    written = F.write_figures(s, tmp_path / "a" / "fig", log=logged.append)
    assert tmp_path / "a" / "fig" / "shapes_aspect_ratio.png" in written
    assert not any("shapes_aspect_ratio" in m for m in logged)
    (tmp_path / "b").mkdir()
    s, _, _ = _study(tmp_path / "b", TEXT.replace("aspect_ratio = [3.0, 1.0, 2.0]",
                                                  "mu = [0.7, 0.8]"))
    logged.clear()
    written = F.write_figures(s, tmp_path / "b" / "fig", log=logged.append)
    assert written == [] and not (tmp_path / "b" / "fig" / "shapes_aspect_ratio.png").exists()
    assert not any("shapes_aspect_ratio" in m for m in logged)
