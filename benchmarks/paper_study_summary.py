"""Per level of a run paper study: the paper's Table 1-3 numbers, ours against theirs.

Reads the members of a study whose sweep is ``air_voids`` (studies/paper.toml or
studies/paper_resting.toml, once run) and prints, per level, the mean +- s.d. over
realizations of: air voids, N void points, <C_n> (the members' connectivity),
Weibull beta and theta with the naive KS acceptance, void count, the largest void's
share of the void, the share of single-point voids, percolation, the relative
differences of delta (x - y and z - xy, %), and, with ``--inner R``, the same z excess,
air voids and percolation inside the radius R (mm) about the axis, i.e. without the
void ring the packing leaves along the mantle. Then ours against Table 1 and Table 3
(Chiarelli, Dawson & Garcia, Granular Matter 2015) where the level is one of theirs.

Usage::

    PYTHONPATH=. python benchmarks/paper_study_summary.py studies/paper.toml --inner 45
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from isa_data.analysis.coordination import directional_connections  # noqa: E402
from isa_data.analysis.voids import voids  # noqa: E402
from isa_data.io import open_sample  # noqa: E402
from isa_data.study import load_study  # noqa: E402

#: Table 1 (N void points, <C_n>) and Table 3 (beta, theta) by air void level.
PAPER = {0.092: (33865, 1.62, 0.6186, 0.0669), 0.112: (40516, 1.91, 0.6501, 0.0708),
         0.153: (53282, 2.47, 0.6437, 0.0778), 0.222: (72937, 3.37, 0.6889, 0.0592),
         0.452: (124941, 5.82, 0.7614, 0.0776)}


def member_row(ds, inner: float) -> dict[str, float]:
    sizes = ds["void_voxels"].values
    d = ds["delta"].values
    dxy = 0.5 * (d[0] + d[1])
    row = {
        "air_voids": float(ds["air_voids"]), "n_void": float(ds["void"].values.sum()),
        "cn": float(ds["cn_mean"]), "beta": float(ds["weibull_beta"]),
        "theta": float(ds["weibull_theta"]), "ks_p": float(ds["weibull_ks_pvalue"]),
        "voids": float(ds["void_count"]), "largest": float(sizes.max() / sizes.sum()),
        "single": float((sizes == 1).mean()), "percolates": float(ds["percolates"]),
        "x_y_pct": 100 * (d[0] - d[1]) / dxy, "z_xy_pct": 100 * (d[2] - dxy) / dxy,
    }
    if inner > 0:
        x, y = ds["x"].values, ds["y"].values
        void = ds["void"].values
        mask = np.broadcast_to((x[None, :] ** 2 + y[:, None] ** 2) <= inner**2, void.shape)
        v = void & mask
        di = directional_connections(v, mask)
        dxyi = 0.5 * (di[0] + di[1])
        spacing = tuple(float(np.diff(ds[a].values[:2])[0]) for a in ("z", "y", "x"))
        row["inner_air_voids"] = float(v.sum() / mask.sum())
        row["inner_z_xy_pct"] = 100 * (di[2] - dxyi) / dxyi
        row["inner_percolates"] = float(voids(v, mask, spacing, threads=1).percolates)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("study", type=Path)
    ap.add_argument("--inner", type=float, default=0.0, help="inner radius (mm); 0: skip")
    args = ap.parse_args()
    study = load_study(args.study)
    rows: dict[float, list[dict[str, float]]] = {}
    for m in study.members():
        if study.member_path(m).is_file():
            ds = open_sample(study.member_path(m))
            rows.setdefault(float(m.values["air_voids"]), []).append(member_row(ds, args.inner))
    for level, rs in sorted(rows.items()):
        keys = list(rs[0])
        vals = {k: np.array([r[k] for r in rs]) for k in keys}
        print(f"level {100 * level:.1f} % ({len(rs)} realizations)")
        print("   " + " | ".join(f"{k} {vals[k].mean():.4g} ± {vals[k].std(ddof=1):.2g}"
                                 for k in keys))
        if level in PAPER:
            n, cn, b, t = PAPER[level]
            print(f"   paper: N {n}, <C_n> {cn}, beta {b}, theta {t} | ours / paper - 1: "
                  f"N {vals['n_void'].mean() / n - 1:+.1%}, <C_n> {vals['cn'].mean() / cn - 1:+.1%}"
                  f" | beta ours - paper {vals['beta'].mean() - b:+.3f} | naive KS accepted at "
                  f"5 %: {(vals['ks_p'] > 0.05).sum()}/{len(rs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
