"""The paper's numbers beside a study's: the comparison table ``paper_comparison``.

The paper's values (Chiarelli, Dawson & García, Granular Matter 2015: Tables 1-3,
Figs. 4-5 and the claims of the text) live in one data file of the package,
``isa_data/data/paper_granular_matter_2015.toml``, with the tolerances of the comparison
(issue 10's targets, marked there as isa-data's, not the paper's). :func:`paper_comparison`
gives one row per number of that file: the paper's value, ours (mean and standard
deviation over realizations), the difference, the tolerance and whether we are inside.

Matching levels. A paper level (an air void content of Tables 1 and 3) is matched by
the study level whose *measured* air voids (mean over realizations) are nearest, if it
lies within ``tolerances.match_air_voids`` (1 percentage point); otherwise the row says
that the level is not reached and how far the nearest one is. Claims for every sample
(Table 2, the radial rise) are checked at every level of the study; trends over air
voids (specific surfaces) over the levels in order of measured air voids.

Only studies that sweep the air void content (``air_voids`` or ``target_pvr``) are
matched by level, and only studies that share samples across ``eps`` show Fig. 4's
grid independence; other rows then say what the study would need.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from .definition import AIR_VOIDS, Study

__all__ = ["PAPER_FILE", "load_paper_numbers", "paper_comparison"]

#: The data file of the paper's numbers, inside the package.
PAPER_FILE = "paper_granular_matter_2015.toml"

#: Columns of the comparison table, in order.
COLUMNS = ("source", "quantity", "paper_air_voids", "paper", "ours_air_voids", "ours_mean",
           "ours_std", "realizations", "difference", "relative_difference", "tolerance",
           "inside", "note")

_AV_SWEEPS = (AIR_VOIDS, "target_pvr")


def load_paper_numbers(path: str | Path | None = None) -> dict[str, Any]:
    """The paper's numbers and the comparison's tolerances (the package's data file).

    Examples
    --------
    >>> p = load_paper_numbers()
    >>> p["table1"]["cn_mean"][0], p["source"]["doi"]
    (1.62, '10.1007/s10035-015-0585-x')
    """
    if path is None:
        text = resources.files("isa_data").joinpath("data", PAPER_FILE).read_text()
    else:
        text = Path(path).read_text()
    return tomllib.loads(text)


def citation(numbers: dict[str, Any]) -> str:
    """One line naming the paper."""
    s = numbers["source"]
    return f"{s['authors']}: {s['title']}. {s['journal']} ({s['year']}), doi {s['doi']}"


# ---------------------------------------------------------------------- helpers
class _Levels:
    """Study levels (sweep points) with their measured air voids."""

    def __init__(self, ds: xr.Dataset, agg: xr.Dataset, study: Study) -> None:
        from .figures import levels  # figures imports this module

        self.ds, self.agg, self.study = ds, agg, study
        self.all = levels(study)
        self.av = np.array([_scalar(agg, "air_voids_mean", lv.select) for lv in self.all])
        self.matchable = any(n in study.sweep for n in _AV_SWEEPS) and np.isfinite(self.av).any()

    def members(self, name: str, level: Any) -> np.ndarray | None:
        """Finite per-realization values of a scalar quantity at a level (None if absent)."""
        if name not in self.ds:
            return None
        v = np.asarray(self.ds[name].sel(level.select).values, dtype=np.float64).ravel()
        return v[np.isfinite(v)]

    def nearest(self, target: float, within: float) -> tuple[Any | None, str]:
        """The level nearest in measured air voids, or None with the reason."""
        if not self.matchable:
            return None, ("not applicable: the study does not sweep the air void content "
                          "(air_voids or target_pvr)")
        i = int(np.nanargmin(np.abs(self.av - target)))
        gap = abs(self.av[i] - target)
        where = f"{self.all[i].label}, measured {100 * self.av[i]:.1f} %"
        if gap > within:
            return None, (f"level not reached: the nearest ({where}) is "
                          f"{100 * gap:.1f} percentage points away (match within "
                          f"{100 * within:g})")
        return self.all[i], f"matched: {where} (nearest in measured air voids)"

    def ordered(self) -> list[Any]:
        """Levels with measured air voids, lowest first."""
        ok = [i for i in np.argsort(self.av) if np.isfinite(self.av[i])]
        return [self.all[i] for i in ok]


def _scalar(agg: xr.Dataset, name: str, select: dict[str, Any]) -> float:
    if name not in agg:
        return float("nan")
    return float(agg[name].sel(select))


def _stats(values: np.ndarray | None) -> tuple[float, float, int]:
    if values is None or values.size == 0:
        return float("nan"), float("nan"), 0
    std = float(values.std(ddof=1)) if values.size > 1 else float("nan")
    return float(values.mean()), std, int(values.size)


def _row(source: str, quantity: str, paper: Any, *, paper_av: float | None = None,
         ours: np.ndarray | None = None, ours_av: float | None = None,
         tolerance: str = "", inside: str = "", note: str = "") -> dict[str, Any]:
    mean, std, n = _stats(ours)
    numeric = isinstance(paper, int | float) and not isinstance(paper, bool)
    diff = mean - paper if numeric and n else float("nan")
    rel = diff / paper if numeric and n and paper != 0 else float("nan")
    return {"source": source, "quantity": quantity,
            "paper_air_voids": float("nan") if paper_av is None else paper_av,
            "paper": paper, "ours_air_voids": float("nan") if ours_av is None else ours_av,
            "ours_mean": mean, "ours_std": std, "realizations": n, "difference": diff,
            "relative_difference": rel, "tolerance": tolerance, "inside": inside,
            "note": note}


def _yes(ok: bool) -> str:
    return "yes" if ok else "no"


def _missing(name: str) -> str:
    return f"not in the members: {name} (analyse them with this version of isa-data)"


# ---------------------------------------------------------------------- the rows
def _matched_rows(lv: _Levels, source: str, paper_av: float, within: float,
                  items: list[tuple[str, str, float, str, Any]]) -> list[dict[str, Any]]:
    """Rows of one paper level: its air voids, then (quantity, name, paper, tolerance,
    judge) items, judge(mean) -> bool or None (no stated tolerance)."""
    level, why = lv.nearest(paper_av, within)
    rows = []
    if level is None:
        rows.append(_row(source, "air voids", paper_av, paper_av=paper_av,
                         tolerance=f"±{100 * within:g} pp (match)", inside="not reached"
                         if lv.matchable else "not in this study", note=why))
        for quantity, _, paper, tolerance, _ in items:
            rows.append(_row(source, quantity, paper, paper_av=paper_av, tolerance=tolerance,
                             inside="not reached" if lv.matchable else "not in this study",
                             note=why))
        return rows
    av = lv.members("air_voids", level)
    av_mean = _stats(av)[0]
    rows.append(_row(source, "air voids", paper_av, paper_av=paper_av, ours=av, ours_av=av_mean,
                     tolerance=f"±{100 * within:g} pp (match)",
                     # The level was chosen by this very test, so it cannot fail here.
                     inside="n/a (used to match the level)", note=why))
    for quantity, name, paper, tolerance, judge in items:
        values = lv.members(name, level)
        if values is None or values.size == 0:
            rows.append(_row(source, quantity, paper, paper_av=paper_av, ours_av=av_mean,
                             tolerance=tolerance, inside="no data", note=_missing(name)))
            continue
        verdict = judge(float(values.mean())) if judge is not None else None
        rows.append(_row(source, quantity, paper, paper_av=paper_av, ours=values,
                         ours_av=av_mean, tolerance=tolerance,
                         inside="n/a" if verdict is None else _yes(verdict), note=why))
    return rows


def _table1(lv: _Levels, p: dict[str, Any], tol: dict[str, Any]) -> list[dict[str, Any]]:
    t = p["table1"]
    rows = []
    for av, npts, cn in zip(t["air_voids"], t["void_points"], t["cn_mean"], strict=True):
        rows += _matched_rows(lv, "Table 1", av, tol["match_air_voids"], [
            ("N void points", "void_points", npts, f"±{100 * tol['void_points_rel']:g} %",
             lambda m, x=npts: abs(m / x - 1) <= tol["void_points_rel"]),
            ("<C_n>", "cn_mean", cn, f"±{100 * tol['cn_mean_rel']:g} %",
             lambda m, x=cn: abs(m / x - 1) <= tol["cn_mean_rel"]),
        ])
    return rows


def _table3(lv: _Levels, p: dict[str, Any], tol: dict[str, Any]) -> list[dict[str, Any]]:
    t = p["table3"]
    alpha = t["ks_level"]
    ks_range = f"{t['ks_pvalue_min']:g}-{t['ks_pvalue_max']:g}"
    rows = []
    for av, beta, theta in zip(t["air_voids"], t["beta"], t["theta"], strict=True):
        rows += _matched_rows(lv, "Table 3", av, tol["match_air_voids"], [
            ("Weibull beta (ML of lambda, the paper's protocol)", "weibull_beta", beta,
             f"±{tol['beta_abs']:g}", lambda m, x=beta: abs(m - x) <= tol["beta_abs"]),
            ("Weibull theta (ML of lambda)", "weibull_theta", theta, "none stated", None),
        ])
        level, why = lv.nearest(av, tol["match_air_voids"])
        for name, label in (("weibull_ks_pvalue", "KS p-value (parametric bootstrap, valid "
                             "for voxel data)"),
                            ("weibull_ks_pvalue_naive", "KS p-value (NAIVE, the paper's test: "
                             "invalid for tied voxel data)")):
            tolerance = f"every sample accepted at {100 * alpha:g} % (paper: p {ks_range})"
            if level is None:
                rows.append(_row("Table 3", label, ks_range, paper_av=av, tolerance=tolerance,
                                 inside="not reached" if lv.matchable else "not in this study",
                                 note=why))
                continue
            values = lv.members(name, level)
            if values is None or values.size == 0:
                rows.append(_row("Table 3", label, ks_range, paper_av=av, tolerance=tolerance,
                                 inside="no data", note=_missing(name)))
                continue
            accepted = int((values > alpha).sum())
            rows.append(_row("Table 3", label, ks_range, paper_av=av, ours=values,
                             ours_av=_stats(lv.members("air_voids", level))[0],
                             tolerance=tolerance, inside=_yes(accepted == values.size),
                             note=f"{accepted}/{values.size} accepted at {100 * alpha:g} %; "
                                  f"{why}"))
    return rows


def _delta_rel(lv: _Levels, level: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """Per realization: |dx - dy| / mean(dx, dy) and (dz - dxy) / dxy, in %."""
    if "delta_anisotropy" not in lv.ds:
        return None
    d = lv.ds["delta_anisotropy"].sel(level.select)
    x_y, z_xy = (np.ravel(d.sel(anisotropy=a).values).astype(float) for a in ("x_y", "z_xy"))
    ok = np.isfinite(x_y) & np.isfinite(z_xy)
    return 100 * np.abs(x_y[ok]), 100 * z_xy[ok]


def _table2(lv: _Levels, p: dict[str, Any]) -> list[dict[str, Any]]:
    t = p["table2"]
    rows = []
    levels = lv.ordered() if lv.matchable else lv.all
    for level in levels:
        rel = _delta_rel(lv, level)
        av = _stats(lv.members("air_voids", level))[0]
        for k, (quantity, paper) in enumerate((
                ("abs(delta_x - delta_y) / mean (%)", t["delta_x_y_max_pct"]),
                ("(delta_z - delta_xy) / delta_xy (%)", t["delta_z_xy_max_pct"]))):
            tolerance = f"under {paper:g} %" if k == 0 else f"within ±{paper:g} % (paper's largest)"
            if rel is None or rel[k].size == 0:
                rows.append(_row("Table 2", quantity, paper, ours_av=av, tolerance=tolerance,
                                 inside="no data", note=_missing("delta") + f"; {level.label}"))
                continue
            values = rel[k]
            mean = float(values.mean())
            ok = mean < paper if k == 0 else abs(mean) <= paper
            rows.append(_row("Table 2", quantity, paper, ours=values, ours_av=av,
                             tolerance=tolerance, inside=_yes(ok),
                             note=f"{level.label}; largest over realizations "
                                  f"{float(np.abs(values).max()):.3g} %"))
    return rows


def _fig4(lv: _Levels, p: dict[str, Any], tol: dict[str, Any]) -> list[dict[str, Any]]:
    f = p["fig4"]
    study = lv.study
    rows = []
    shared = "eps" in study.same_samples_across and list(study.sweep) == ["eps"]
    need = ("not in this study: needs one stack sampled at several eps (a study sweeping "
            "eps alone with same_samples_across = ['eps'], e.g. studies/grid_spacing.toml)")
    if not shared or "air_voids" not in lv.ds:
        for quantity, paper, tolerance in (
                ("air voids of one stack, mean across eps", f["air_voids_mean"],
                 f"±{100 * tol['match_air_voids']:g} pp (match)"),
                ("air voids of one stack, s.d. across eps", f["air_voids_std"],
                 f"at most {100 * f['air_voids_std']:g} pp")):
            rows.append(_row("Fig. 4", quantity, paper, tolerance=tolerance,
                             inside="not in this study", note=need))
        return rows
    av = lv.ds["air_voids"].transpose("realization", "eps").values.astype(float)
    eps = np.asarray(study.sweep["eps"], dtype=float)
    d = float(study.fixed.get("diameter", study.fixed.get("width", float("nan"))))
    span = f"eps {eps.min():g}-{eps.max():g} mm" + (
        f" ({100 * eps.min() / d:.2g}-{100 * eps.max() / d:.2g} % of D)" if math.isfinite(d)
        else "")
    ok = np.isfinite(av).sum(axis=1) >= 2
    means = np.nanmean(av[ok], axis=1)
    spreads = np.nanstd(av[ok], axis=1, ddof=1)
    m = float(means.mean()) if means.size else float("nan")
    rows.append(_row("Fig. 4", "air voids of one stack, mean across eps", f["air_voids_mean"],
                     ours=means, ours_av=m,
                     tolerance=f"±{100 * tol['match_air_voids']:g} pp (match)",
                     inside=_yes(abs(m - f["air_voids_mean"]) <= tol["match_air_voids"])
                     if means.size else "no data", note=span))
    s = float(spreads.mean()) if spreads.size else float("nan")
    rows.append(_row("Fig. 4", "air voids of one stack, s.d. across eps", f["air_voids_std"],
                     ours=spreads, ours_av=m, tolerance=f"at most {100 * f['air_voids_std']:g} pp",
                     inside=_yes(s <= f["air_voids_std"]) if spreads.size else "no data",
                     note=f"{span}; the s.d. across grids of each stack, then mean and s.d. "
                          "over stacks"))
    return rows


def _bathtub(lv: _Levels, p: dict[str, Any], tol: dict[str, Any]) -> list[dict[str, Any]]:
    """Per level: air voids of the end planes (top and bottom 5 % of the height) minus the
    middle third, in pp, per realization; the window the members were sampled in."""
    from .figures import sampled_window

    window, _ = sampled_window(lv.study)
    least = 100 * tol["rise_min"]
    above = f"above {least:g} pp"
    rows = []
    q = "vertical profile: end planes minus the middle third (pp)"
    for level in lv.ordered() if lv.matchable else lv.all:
        av = _stats(lv.members("air_voids", level))[0]
        if "air_voids_profile" not in lv.ds:
            rows.append(_row("Fig. 4", q, p["fig4"]["profile"], ours_av=av, tolerance=above,
                             inside="no data", note=_missing("air_voids_profile")))
            continue
        prof = lv.ds["air_voids_profile"].sel(level.select).transpose("realization", "z")
        z = prof["z"].values.astype(float)
        rise = []
        for row in prof.values.astype(float):
            ok = np.isfinite(row)
            if ok.sum() < 6:
                continue
            zr, vr = z[ok], row[ok]
            lo, hi = zr.min(), zr.max()
            h = hi - lo
            ends = vr[(zr <= lo + 0.05 * h) | (zr >= hi - 0.05 * h)]
            middle = vr[(zr >= lo + h / 3) & (zr <= hi - h / 3)]
            rise.append(100 * (ends.mean() - middle.mean()))
        values = np.array(rise)
        rows.append(_row("Fig. 4", q, p["fig4"]["profile"], ours=values if values.size else None,
                         ours_av=av, tolerance=above,
                         inside=_yes(float(values.mean()) > least) if values.size else "no data",
                         note=f"{level.label}; sampled window: {window} (the complete window "
                              "cuts the floating end layers: flat by design; window = "
                              "'stack' keeps them)"))
    return rows


def _fig5(lv: _Levels, p: dict[str, Any]) -> list[dict[str, Any]]:
    counts = [lv.members("air_voids", level) for level in lv.all]
    n = np.array([c.size for c in counts if c is not None], dtype=float)
    return [_row("Fig. 5", "realizations per level", p["fig5"]["realizations"],
                 ours=n if n.size else None, tolerance=f"at least {p['fig5']['realizations']}",
                 inside=_yes(bool(n.size) and n.min() >= p["fig5"]["realizations"])
                 if n.size else "no data",
                 note=f"ours: realizations per level, mean and s.d. over the {n.size} "
                      "levels (column realizations: the number of levels)")]


def _trend(lv: _Levels, name: str, sign: int) -> tuple[np.ndarray | None, str, bool | None]:
    levels = lv.ordered()
    means = [(_stats(lv.members("air_voids", lv_))[0], _stats(lv.members(name, lv_))[0])
             for lv_ in levels]
    means = [(a, v) for a, v in means if math.isfinite(a) and math.isfinite(v)]
    if len(means) < 2:
        return None, f"needs two levels with {name}", None
    a, v = np.array(means).T
    slope = np.diff(v) / np.diff(a)
    ok = bool(np.all(sign * np.diff(v) > 0))
    return slope, ("slope between successive levels (per unit air voids); level means: "
                   + ", ".join(f"{100 * x:.1f} %: {y:.4g}" for x, y in means)), ok


def _claims(lv: _Levels, p: dict[str, Any], tol: dict[str, Any]) -> list[dict[str, Any]]:
    c = p["claims"]
    rows: list[dict[str, Any]] = []
    if not lv.matchable:
        for key in ("isolated_at_low", "percolate_at_high", "specific_surface_rises",
                    "surface_per_void_volume_falls", "radial_rises"):
            rows.append(_row("Text", key.replace("_", " "), c[key], inside="not in this study",
                             note="not applicable: the study does not sweep the air void "
                                  "content (air_voids or target_pvr)"))
        return rows
    order = lv.ordered()
    low, high = order[0], order[-1]
    for key, level, bound, ok in (
            ("isolated_at_low", low, f"under {100 * tol['largest_void_share_low_max']:g} %",
             lambda m: m < tol["largest_void_share_low_max"]),
            ("percolate_at_high", high, f"over {100 * tol['largest_void_share_high_min']:g} %",
             lambda m: m > tol["largest_void_share_high_min"])):
        values = lv.members("largest_void_share", level)
        av = _stats(lv.members("air_voids", level))[0]
        which = "lowest" if level is low else "highest"
        q = f"share of void points in the largest void ({which} level)"
        if values is None or values.size == 0:
            rows.append(_row("Text", q, c[key], ours_av=av, tolerance=bound, inside="no data",
                             note=_missing("largest_void_share")))
        else:
            rows.append(_row("Text", q, c[key], ours=values, ours_av=av, tolerance=bound,
                             inside=_yes(ok(float(values.mean()))), note=level.label))
        perc = lv.members("percolates", level)
        q = f"share of realizations percolating ({which} level)"
        if perc is not None and perc.size:
            want_all = level is high
            rows.append(_row("Text", q, c[key], ours=perc, ours_av=av,
                             tolerance="all" if want_all else "none stated",
                             inside=_yes(bool(np.all(perc == 1))) if want_all else "n/a",
                             note=level.label))
    for key, name, sign in (("specific_surface_rises", "specific_surface", 1),
                            ("surface_per_void_volume_falls", "surface_per_void_volume", -1)):
        slope, note, ok = _trend(lv, name, sign)
        rows.append(_row("Text", f"{name} against air voids", c[key], ours=slope,
                         tolerance="level means " + ("rise" if sign > 0 else "fall")
                         + " with air voids", inside="no data" if ok is None else _yes(ok),
                         note=note))
    var = "radial_air_voids_mean_mean"
    least = 100 * tol["rise_min"]
    above = f"above {least:g} pp"
    for level in order:
        av = _stats(lv.members("air_voids", level))[0]
        q = "radial air voids: outermost annulus minus the inner half (pp)"
        if "radial_air_voids_mean" not in lv.ds or var not in lv.agg:
            rows.append(_row("Text", q, c["radial_rises"], ours_av=av, tolerance=above,
                             inside="no data", note=_missing("radial_air_voids_mean")))
            continue
        prof = lv.ds["radial_air_voids_mean"].sel(level.select)
        rdim = next(d for d in prof.dims if d not in lv.study.dims)
        r = prof[rdim].values.astype(float)
        vals = prof.transpose("realization", rdim).values.astype(float)
        has = np.isfinite(vals)
        outer = np.array([row[h][-1] if h.any() else np.nan for row, h in zip(vals, has,
                                                                               strict=True)])
        rmax = np.array([r[h][-1] if h.any() else np.nan for h in has])
        inner = np.array([np.nanmean(np.where(r <= 0.5 * m, row, np.nan)) if np.isfinite(m)
                          else np.nan for row, m in zip(vals, rmax, strict=True)])
        rise = 100 * (outer - inner)
        rise = rise[np.isfinite(rise)]
        rows.append(_row("Text", q, c["radial_rises"], ours=rise if rise.size else None,
                         ours_av=av, tolerance=above,
                         inside=_yes(float(rise.mean()) > least) if rise.size else "no data",
                         note=level.label))
    return rows


def paper_comparison(ds: xr.Dataset, agg: xr.Dataset, study: Study,
                     numbers: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Every number of the paper's data file beside the study's, one row each.

    Parameters
    ----------
    ds, agg : xarray.Dataset
        The opened study (:func:`isa_data.open_study`, computed) and its aggregate.
    study : Study
    numbers : dict, optional
        The paper's numbers (default: :func:`load_paper_numbers`).

    Returns
    -------
    list of dict
        Rows with the keys of :data:`COLUMNS`. ``inside`` is "yes", "no", "n/a" (no
        stated tolerance), "not reached" (no study level within the match window),
        "not in this study" (the design does not measure it) or "no data" (the members
        lack the quantity).
    """
    p = load_paper_numbers() if numbers is None else numbers
    tol = p["tolerances"]
    lv = _Levels(ds, agg, study)
    rows = _table1(lv, p, tol) + _table2(lv, p) + _table3(lv, p, tol) + _fig4(lv, p, tol)
    rows += _bathtub(lv, p, tol)
    rows += _fig5(lv, p) + _claims(lv, p, tol)
    return [{k: r[k] for k in COLUMNS} for r in rows]


def notes(numbers: dict[str, Any] | None = None) -> list[str]:
    """The lines under the table's title: the source and how to read the table."""
    p = load_paper_numbers() if numbers is None else numbers
    w = p["tolerances"]["match_air_voids"]
    return [
        f"Paper: {citation(p)}.",
        f"Levels: a paper level is matched by the study level nearest in measured air "
        f"voids (mean over realizations), if within {100 * w:g} pp (percentage points); "
        "otherwise the row says 'not reached'.",
        "ours_mean, ours_std: mean and standard deviation over the realizations of the "
        "level; difference = ours_mean - paper, relative_difference = difference / paper; "
        "air voids and shares are fractions.",
        "Tolerances are isa-data's targets (issue 10), not the paper's; the naive KS "
        "p-value is the paper's test, invalid for tied voxel data, and shown for comparison.",
    ]

