"""The paper comparison table: the machinery, on synthetic study datasets of known values.

These tests check that every number of the paper's data file gets its row, that levels
are matched by nearest measured air voids (or said not reached), and that differences
and verdicts follow from the values; not that isa-data's numbers hit the paper's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from study_helpers import write_study

from isa_data.study import aggregate, load_study
from isa_data.study.paper import COLUMNS, load_paper_numbers, paper_comparison

P = load_paper_numbers()
LEVELS = [0.09, 0.15, 0.45]  # requested; measured below
MEASURED = [0.092, 0.153, 0.452]  # the paper's levels 1, 3 and 5; 11.2 and 22.2 % not reached
R = 3


def synthetic(tmp_path: Path):
    """A study of 3 levels x 3 realizations with chosen values (no member run)."""
    s = load_study(write_study(tmp_path, '[study]\nseed = 1\nrealizations = 3\noutput = "o"\n'
                               "[fixed]\ndiameter = 100.0\nheight = 60.0\n"
                               f"[sweep]\nair_voids = {LEVELS}\n"))
    dims = ("air_voids_target", "realization")
    spread = np.array([-1.0, 0.0, 1.0])  # realizations: mean m, s.d. 1 * step

    def per_level(means, step):
        return (dims, np.array(means)[:, None] + step * spread[None, :])

    t1 = P["table1"]
    ds = xr.Dataset(
        {
            "air_voids": per_level(MEASURED, 0.001),
            # <C_n>: +10 % of Table 1 at 9.2 % (inside 15 %), +20 % at 15.3 % (outside)
            "cn_mean": per_level([1.1 * 1.62, 1.2 * 2.47, 5.82], 0.01),
            "void_points": per_level([1.3 * 33865, 53282, 0.9 * 124941], 100.0),
            "weibull_beta": per_level([0.6186 + 0.05, 0.6437 - 0.1, 0.7614], 0.001),
            "weibull_theta": per_level([0.07, 0.08, 0.08], 0.0),
            "weibull_ks_pvalue": per_level([0.5, 0.04, 0.3], 0.01),  # level 2: 0.03..0.05
            "weibull_ks_pvalue_naive": per_level([1e-9, 1e-9, 1e-9], 0.0),
            "largest_void_share": per_level([0.10, 0.5, 0.95], 0.01),
            "percolates": per_level([0.0, 1.0, 1.0], 0.0),
            "specific_surface": per_level([0.2, 0.3, 0.5], 0.001),
            "surface_per_void_volume": per_level([2.0, 1.8, 1.0], 0.001),
        },
        coords={"air_voids_target": LEVELS, "realization": np.arange(R)},
    )
    delta = np.ones((3, R, 3))
    delta[..., 0] = 1.001  # x: +0.1 % against y ~ +0.09995 % of their mean
    delta[..., 2] = 1.2    # z: +19.9 % against the mean of x and y
    ds["delta"] = (("air_voids_target", "realization", "axis"), delta)
    xy = 0.5 * (delta[..., 0] + delta[..., 1])
    ds["delta_anisotropy"] = (("air_voids_target", "realization", "anisotropy"),
                              np.stack([(delta[..., 0] - delta[..., 1]) / xy,
                                        (delta[..., 2] - xy) / xy], axis=-1))
    ds = ds.assign_coords(anisotropy=["x_y", "z_xy"])
    radial = np.tile(np.array([0.10, 0.10, 0.11, 0.12, 0.16]), (3, R, 1))
    ds["radial_air_voids_mean"] = (("air_voids_target", "realization", "radius"), radial)
    ds = ds.assign_coords(axis=["x", "y", "z"], radius=[1.0, 2.0, 3.0, 4.0, 5.0])
    # Vertical profiles over 40 planes: a bathtub (ends 30 %, middle 10 %) at the lowest
    # level, flat at the next, none at the highest.
    z = np.arange(40) * 0.5
    tub = np.where((z <= 0.05 * z[-1]) | (z >= 0.95 * z[-1]), 0.30, 0.10)
    prof = np.stack([np.tile(tub, (R, 1)), np.full((R, 40), 0.15), np.full((R, 40), np.nan)])
    ds["air_voids_profile"] = (("air_voids_target", "realization", "z"), prof)
    ds = ds.assign_coords(z=z)
    assert t1["air_voids"][0] == 0.092
    return s, ds, aggregate(ds).compute()


def rows_of(rows, source, quantity, paper_av=None):
    out = [r for r in rows if r["source"] == source and r["quantity"] == quantity
           and (paper_av is None or r["paper_air_voids"] == paper_av)]
    return out


def test_every_number_of_the_data_file_has_a_row(tmp_path: Path) -> None:
    rows = paper_comparison(*_args(tmp_path))
    assert all(tuple(r) == COLUMNS for r in rows)
    for av in P["table1"]["air_voids"]:
        for q in ("air voids", "N void points", "<C_n>"):
            assert len(rows_of(rows, "Table 1", q, av)) == 1, (q, av)
    for av in P["table3"]["air_voids"]:
        assert len(rows_of(rows, "Table 3", "Weibull theta (ML of lambda)", av)) == 1
        assert len([r for r in rows if r["source"] == "Table 3" and r["paper_air_voids"] == av
                    and "NAIVE" in r["quantity"]]) == 1
    assert {r["source"] for r in rows} == {"Table 1", "Table 2", "Table 3", "Fig. 4", "Fig. 5",
                                           "Text"}
    texts = {r["paper"] for r in rows if r["source"] == "Text"}
    assert set(P["claims"].values()) <= texts


def _args(tmp_path: Path):
    s, ds, agg = synthetic(tmp_path)
    return ds, agg, s


def test_levels_matched_by_nearest_measured_air_voids(tmp_path: Path) -> None:
    rows = paper_comparison(*_args(tmp_path))
    (cn,) = rows_of(rows, "Table 1", "<C_n>", 0.092)
    assert cn["ours_mean"] == pytest.approx(1.1 * 1.62)
    assert cn["ours_std"] == pytest.approx(0.01)
    assert cn["realizations"] == 3
    assert cn["ours_air_voids"] == pytest.approx(0.092)
    assert cn["difference"] == pytest.approx(0.1 * 1.62)
    assert cn["relative_difference"] == pytest.approx(0.1)
    assert cn["inside"] == "yes" and "nearest in measured air voids" in cn["note"]
    (av,) = rows_of(rows, "Table 1", "air voids", 0.092)  # the matching test itself
    assert av["inside"] == "n/a (used to match the level)"
    (cn3,) = rows_of(rows, "Table 1", "<C_n>", 0.153)
    assert cn3["relative_difference"] == pytest.approx(0.2) and cn3["inside"] == "no"
    (n1,) = rows_of(rows, "Table 1", "N void points", 0.092)
    assert n1["inside"] == "no" and n1["relative_difference"] == pytest.approx(0.3)
    (n5,) = rows_of(rows, "Table 1", "N void points", 0.452)
    assert n5["inside"] == "yes"
    for av in (0.112, 0.222):  # 2 and 7 pp from the nearest level: not reached
        for r in [r for r in rows if r["paper_air_voids"] == av]:
            assert r["inside"] == "not reached" and "level not reached" in r["note"]
            assert np.isnan(r["ours_mean"])


def test_weibull_and_ks_rows(tmp_path: Path) -> None:
    rows = paper_comparison(*_args(tmp_path))
    beta = "Weibull beta (ML of lambda, the paper's protocol)"
    assert rows_of(rows, "Table 3", beta, 0.092)[0]["inside"] == "yes"   # +0.05
    assert rows_of(rows, "Table 3", beta, 0.153)[0]["inside"] == "no"    # -0.10
    assert rows_of(rows, "Table 3", beta, 0.092)[0]["difference"] == pytest.approx(0.05)
    assert rows_of(rows, "Table 3", "Weibull theta (ML of lambda)", 0.092)[0]["inside"] == "n/a"
    ks = [r for r in rows if r["source"] == "Table 3" and r["quantity"].startswith("KS p-value (p")]
    by_av = {r["paper_air_voids"]: r for r in ks}
    assert by_av[0.092]["inside"] == "yes" and "3/3 accepted" in by_av[0.092]["note"]
    assert by_av[0.153]["inside"] == "no" and "0/3 accepted" in by_av[0.153]["note"]
    assert by_av[0.092]["paper"] == "0.14-0.63"
    naive = [r for r in rows if "NAIVE" in r["quantity"] and r["paper_air_voids"] == 0.092]
    assert naive[0]["inside"] == "no" and "invalid for tied voxel data" in naive[0]["quantity"]


def test_table2_and_claims(tmp_path: Path) -> None:
    rows = paper_comparison(*_args(tmp_path))
    xy = rows_of(rows, "Table 2", "abs(delta_x - delta_y) / mean (%)")
    assert len(xy) == 3  # every level
    assert xy[0]["ours_mean"] == pytest.approx(100 * 0.001 / 1.0005)
    assert all(r["inside"] == "yes" for r in xy)
    z = rows_of(rows, "Table 2", "(delta_z - delta_xy) / delta_xy (%)")
    assert z[0]["ours_mean"] == pytest.approx(100 * (1.2 - 1.0005) / 1.0005)
    assert all(r["inside"] == "no" for r in z)
    low = rows_of(rows, "Text", "share of void points in the largest void (lowest level)")[0]
    high = rows_of(rows, "Text", "share of void points in the largest void (highest level)")[0]
    assert (low["ours_mean"], low["inside"]) == (pytest.approx(0.10), "yes")
    assert (high["ours_mean"], high["inside"]) == (pytest.approx(0.95), "yes")
    perc = rows_of(rows, "Text", "share of realizations percolating (highest level)")[0]
    assert perc["inside"] == "yes"
    sv = rows_of(rows, "Text", "specific_surface against air voids")[0]
    assert sv["inside"] == "yes"
    assert sv["ours_mean"] == pytest.approx(np.mean([0.1 / 0.061, 0.2 / 0.299]))
    assert rows_of(rows, "Text", "surface_per_void_volume against air voids")[0]["inside"] == "yes"
    radial = rows_of(rows, "Text", "radial air voids: outermost annulus minus the inner half (pp)")
    assert len(radial) == 3 and radial[0]["ours_mean"] == pytest.approx(100 * (0.16 - 0.10))
    assert radial[0]["inside"] == "yes"
    fig4 = [r for r in rows if r["source"] == "Fig. 4" and "across eps" in r["quantity"]]
    assert len(fig4) == 2 and all(r["inside"] == "not in this study" for r in fig4)
    tub = rows_of(rows, "Fig. 4", "vertical profile: end planes minus the middle third (pp)")
    assert [r["inside"] for r in tub] == ["yes", "no", "no data"]
    assert tub[0]["ours_mean"] == pytest.approx(100 * (0.30 - 0.10))
    assert tub[0]["paper"] == P["fig4"]["profile"]
    (fig5,) = [r for r in rows if r["source"] == "Fig. 5"]
    assert fig5["ours_mean"] == 3 and fig5["inside"] == "no"  # 3 < the paper's 15


def test_a_reversed_trend_and_a_missing_quantity_are_said(tmp_path: Path) -> None:
    s, ds, _ = synthetic(tmp_path)
    ds["specific_surface"] = ds["specific_surface"][::-1].assign_coords(
        air_voids_target=ds["air_voids_target"])
    ds = ds.drop_vars("void_points")
    rows = paper_comparison(ds, aggregate(ds).compute(), s)
    assert rows_of(rows, "Text", "specific_surface against air voids")[0]["inside"] == "no"
    (n1,) = rows_of(rows, "Table 1", "N void points", 0.092)
    assert n1["inside"] == "no data" and "void_points" in n1["note"]


def test_fig4_from_a_study_sharing_stacks_across_eps(tmp_path: Path) -> None:
    s = load_study(write_study(tmp_path, '[study]\nseed = 1\nrealizations = 3\noutput = "o"\n'
                               'same_samples_across = ["eps"]\n'
                               "[fixed]\ndiameter = 100.0\nheight = 60.0\ntarget_pvr = 0.3\n"
                               "[sweep]\neps = [0.4, 0.8, 1.2]\n"))
    av = np.array([[0.085, 0.086, 0.087], [0.090, 0.091, 0.089], [0.088, 0.0885, 0.0875]])
    ds = xr.Dataset({"air_voids": (("eps", "realization"), av.T)},
                    coords={"eps": [0.4, 0.8, 1.2], "realization": np.arange(3)})
    rows = paper_comparison(ds, aggregate(ds).compute(), s)
    mean, sd = [r for r in rows if r["source"] == "Fig. 4" and "across eps" in r["quantity"]]
    assert mean["ours_mean"] == pytest.approx(av.mean(axis=1).mean())
    assert mean["inside"] == "yes"
    assert sd["ours_mean"] == pytest.approx(av.std(axis=1, ddof=1).mean())
    assert sd["inside"] == "yes" and "0.4-1.2 % of D" in sd["note"]
    # No air void sweep: the level rows say so instead of matching eps levels.
    t1 = [r for r in rows if r["source"] == "Table 1"]
    assert t1 and all(r["inside"] == "not in this study" for r in t1)


def test_weibull_table_shows_the_valid_and_the_naive_test(tmp_path: Path) -> None:
    from isa_data.study import figures as F

    ds, agg, s = _args(tmp_path)
    rows = F.table_weibull(ds, agg, s)
    assert [r["ks_accepted_5pct"] for r in rows] == ["3/3", "0/3", "3/3"]
    assert [r["naive_ks_accepted_5pct"] for r in rows] == ["0/3"] * 3
    assert rows[0]["weibull_beta"] == pytest.approx(0.6686)
