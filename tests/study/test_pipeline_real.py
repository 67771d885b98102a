"""The product path end to end on tiny real samples: calibrate, generate, analyse, figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from study_helpers import write_study

from isa_data.io import open_sample
from isa_data.study import aggregate, load_study, open_study, run_study
from isa_data.study.figures import FIGURES, TABLES, write_figures

ANALYSED = ("cn_histogram", "cn_mean", "delta", "void_lambda", "weibull_beta",
            "specific_surface", "matter_distance_mean", "radial_air_voids_mean")


def test_real_study_end_to_end(tmp_path: Path) -> None:
    path = write_study(
        tmp_path,
        '[study]\nseed = 21\nrealizations = 2\noutput = "o"\n'
        "[fixed]\ndiameter = 12.0\nheight = 4.0\neps = 0.4\n"
        "[sweep]\nair_voids = [0.15, 0.25]\n"
        "[calibration]\nrealizations = 3\ntolerance = 0.005\n",
    )
    report = run_study(path, progress=False, workers=2)
    assert not report.failed, report.failed
    s = load_study(path)
    member = open_sample(s.member_path(s.member((1, 0))))
    for name in ANALYSED:
        assert name in member, name
    # The calibrated PVR is recorded and the levels' mean air voids are near the request
    # (4 samples of a 12 mm core: within 3 standard errors plus the tolerance).
    ds = open_study(path)
    agg = aggregate(ds).compute()
    assert np.all(np.isfinite(ds["target_pvr"].values))
    for level in (0.15, 0.25):
        m = float(agg["air_voids_mean"].sel(air_voids_target=level))
        sd = float(agg["air_voids_std"].sel(air_voids_target=level))
        assert abs(m - level) <= 0.005 + 3 * sd / np.sqrt(2) + 1e-9
    messages: list[str] = []
    written = {p.stem for p in write_figures(s, tmp_path / "fig", log=messages.append)}
    # Drawn only when their quantity is swept or samples are shared across a grid step.
    conditional = {"shapes_aspect_ratio", "grid_dependence", "packing_comparison",
                   "table_same_samples", "table_grid_dependence"}
    assert set(FIGURES) - conditional <= written, messages
    assert set(TABLES) - conditional <= written, messages
    skipped = {m.split(":")[1].strip() for m in messages}
    assert skipped <= conditional, messages
    assert set(FIGURES) | set(TABLES) - {"table_same_samples"} <= written | skipped  # reported
