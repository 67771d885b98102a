"""The packing figure (isa_data.study.figures_packing) on tiny studies: synthetic members
with known delta, and real ones sweeping packing = ["stacked", "direct3d"]."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from standin import standin_member, with_anisotropy
from study_helpers import write_study

from isa_data.study import aggregate, load_study, open_study, run_study
from isa_data.study.figures import MissingQuantity, NotApplicable
from isa_data.study.figures_packing import fig_packing

#: Known delta per packing: the stacked members connect more along z.
DELTA = {"stacked": (1.0, 1.0, 1.3), "direct3d": (1.1, 1.1, 1.1)}


def packing_member(params, seed, threads=None):
    ds = standin_member(params, seed, threads)
    rng = np.random.default_rng(seed)
    ds["delta"] = (("axis",), np.array(DELTA[params.packing]) + 0.01 * rng.standard_normal(3))
    return with_anisotropy(ds)


def _study(folder: Path, sweep: str, member_fn=packing_member, fixed: str = "",
           realizations: int = 3):
    path = write_study(folder, f'[study]\nseed = 3\nrealizations = {realizations}\n'
                       'output = "o"\n'
                       f"[fixed]\ndiameter = 12.0\nheight = 4.0\neps = 0.4\n{fixed}"
                       f"[sweep]\n{sweep}\n")
    run_study(path, member_fn=member_fn, progress=False)
    s = load_study(path)
    ds = open_study(s).compute()
    return s, ds, aggregate(ds).compute()


def test_packing_figure_plots_the_aggregates(tmp_path: Path) -> None:
    s, ds, agg = _study(tmp_path, 'packing = ["direct3d", "stacked"]')
    fig = fig_packing(ds, agg, s)
    ax_d, ax_a = fig.axes[:2]
    assert [t.get_text() for t in ax_d.get_xticklabels()] == ["direct3d", "stacked"]
    for k, a in enumerate("xyz"):  # one error-bar series per axis, in the sweep's order
        line = ax_d.containers[k].lines[0]
        want = agg["delta_mean"].sel(axis=a, packing=["direct3d", "stacked"]).values
        np.testing.assert_allclose(line.get_ydata(), want)
        assert ax_d.get_legend_handles_labels()[1][k] == f"delta_{a}"
    # The anisotropy of each member: about 0 for direct3d, about 30 % for stacked.
    points = np.concatenate([ln.get_ydata() for ln in ax_a.lines if len(ln.get_ydata()) == 3])
    assert points.size == 6
    assert np.all(np.abs(points[:3]) < 5) and np.all(np.abs(points[3:] - 30) < 5)
    # Slices: a horizontal and a vertical one per packing.
    assert sum(len(ax.images) for ax in fig.axes) == 4
    assert all(ax.get_xlabel() and ax.get_ylabel() for ax in fig.axes)
    plt.close(fig)


def test_packing_figure_with_a_second_sweep(tmp_path: Path) -> None:
    s, ds, agg = _study(tmp_path, 'packing = ["stacked", "direct3d"]\ntarget_pvr = [0.3, 0.5]')
    fig = fig_packing(ds, agg, s)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert "delta_z (target_pvr = 0.5)" in labels and len(labels) == 6
    plt.close(fig)


def test_packing_figure_applies_only_to_packing_sweeps(tmp_path: Path) -> None:
    s, ds, agg = _study(tmp_path, "target_pvr = [0.3, 0.5]")
    with pytest.raises(NotApplicable, match="does not sweep packing"):
        fig_packing(ds, agg, s)
    (tmp_path / "nodelta").mkdir()
    s, ds, agg = _study(tmp_path / "nodelta", 'packing = ["stacked", "direct3d"]')
    with pytest.raises(MissingQuantity, match="delta"):
        fig_packing(ds.drop_vars(["delta", "delta_anisotropy"]),
                    agg.drop_vars(["delta_mean", "delta_std"]), s)


def test_real_study_sweeps_the_packing(tmp_path: Path) -> None:
    """generate + analyse through the study machinery, both packings."""
    import isa_data
    from isa_data.study.seeds import seed_from_attrs

    # A 3D void ratio of 0.45: lower ones need many more spheres (see direct3d's notes).
    s, ds, agg = _study(tmp_path, 'packing = ["stacked", "direct3d"]', member_fn=None,
                        fixed="target_pvr = 0.45\n", realizations=2)
    assert list(ds["packing"].values) == ["stacked", "direct3d"]
    assert np.all(np.isfinite(ds["delta"].values))
    av = ds["air_voids"].sel(packing="direct3d").values
    assert np.all((av > 0.35) & (av < 0.45))  # wall layer left out: see test_direct3d
    member = s.member((1, 0))
    saved = isa_data.open_sample(s.member_path(member))
    assert not any(str(v).startswith("plane_") for v in saved.variables)
    params = isa_data.ISAParams.from_json(saved.attrs["isa_params"])
    assert params.packing == "direct3d"
    again = isa_data.generate(params, seed_from_attrs(saved.attrs), threads=1)
    np.testing.assert_array_equal(saved["void"].values, again["void"].values)
    fig = fig_packing(ds, agg, s)
    assert sum(len(ax.images) for ax in fig.axes) == 4
    plt.close(fig)


def test_packing_figure_as_an_entry_of_figures(tmp_path: Path, monkeypatch) -> None:
    """Hooked into study.figures.FIGURES, write_figures writes it for a packing sweep
    and, for another sweep, leaves it out with a line saying why."""
    from isa_data.study import figures as F

    # Only this figure (the others are tested in test_figures.py and cost a minute).
    monkeypatch.setattr(F, "FIGURES", {"packing": fig_packing})
    monkeypatch.setattr(F, "TABLES", {})
    s, _, _ = _study(tmp_path, 'packing = ["stacked", "direct3d"]')
    messages: list[str] = []
    written = {p.stem for p in F.write_figures(s, tmp_path / "fig", log=messages.append)}
    assert "packing" in written
    assert not [m for m in messages if "packing" in m]
    (tmp_path / "other").mkdir()
    s, _, _ = _study(tmp_path / "other", "target_pvr = [0.3, 0.5]")
    messages = []
    written = {p.stem for p in F.write_figures(s, tmp_path / "fig2", log=messages.append)}
    assert "packing" not in written
    assert messages == ["not written: packing: does not apply to this study (the study does "
                        "not sweep packing)"]
