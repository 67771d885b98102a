"""Study definition files: valid ones load, every mistake names its key and reason."""

from __future__ import annotations

from pathlib import Path

import pytest
from study_helpers import TINY_FIXED, write_study

from isa_data.cli import main
from isa_data.study import load_study

GOOD = (
    '[study]\nseed = 5\nrealizations = 3\noutput = "o"\n'
    f"[fixed]\n{TINY_FIXED}\n[sweep]\nmu = [0.5, 0.8]\nair_voids = [0.1, 0.2, 0.3]\n"
)


def test_valid_definition_layout(tmp_path: Path) -> None:
    s = load_study(write_study(tmp_path, GOOD))
    assert s.dims == ("mu", "air_voids_target", "realization")
    assert s.shape == (2, 3, 3)
    assert s.size == 18
    assert s.output == (tmp_path / "o").resolve()  # relative to the TOML file
    members = list(s.members())
    assert len(members) == 18 and members[0].index == (0, 0, 0) and members[-1].index == (1, 2, 2)
    assert members[5].values == {"mu": 0.5, "air_voids": 0.2}
    assert s.member((1, 2, 0)).name == "m-1-2_r00"
    assert s.calibrated and not s.keep_particles and s.keep_voxels


def test_defaults(tmp_path: Path) -> None:
    s = load_study(write_study(tmp_path, f"[study]\nseed = 1\n[fixed]\n{TINY_FIXED}"))
    assert s.realizations == 15 and s.shape == (15,)
    assert s.output == (tmp_path / "runs" / "s").resolve()


@pytest.mark.parametrize(
    ("text", "key", "reason"),
    [
        ("[study]\nseed = 1\n[fixd]\n", "fixd", "unknown table"),
        ("[study]\nseed = 1\nrealisations = 3\n", "[study] realisations", "unknown key"),
        ("[study]\nrealizations = 3\n", "[study] seed", "missing"),
        ("[study]\nseed = -1\n", "[study] seed", "out of range"),
        ("[study]\nseed = 1\nrealizations = 0\n", "[study] realizations", "out of range"),
        ('[study]\nseed = "x"\n', "[study] seed", "give a int"),
        ("[study]\nseed = 1\n[fixed]\nmuu = 0.5\n", "[fixed] muu", "unknown parameter"),
        ("[study]\nseed = 1\n[sweep]\nmu = 0.5\n", "[sweep] mu", "non-empty list"),
        ("[study]\nseed = 1\n[sweep]\nmu = []\n", "[sweep] mu", "non-empty list"),
        ("[study]\nseed = 1\n[sweep]\nmu = [0.5, 0.5]\n", "[sweep] mu", "repeated"),
        # 8 and 8.0 are one height: two sweep points of the same parameters.
        ("[study]\nseed = 1\n[sweep]\nheight = [8, 4.0, 8.0]\n", "[sweep] height",
         "8.0 repeats 8"),
        ("[study]\nseed = 1\n[fixed]\nmu = 0.5\n[sweep]\nmu = [0.6]\n", "[sweep] mu",
         "also in [fixed]"),
        ("[study]\nseed = 1\n[fixed]\ntarget_pvr = 0.3\n[sweep]\nair_voids = [0.1]\n",
         "air_voids", "together with target_pvr"),
        ("[study]\nseed = 1\n[sweep]\nair_voids = [0.1, 9]\n", "[sweep] air_voids",
         "out of range"),
        ("[study]\nseed = 1\n[sweep]\nmu = [0.5, 1.2]\n", "parameters at mu = 1.2",
         "mu = 1.2 is out of range"),
        ("[study]\nseed = 1\n[calibration]\ntolerance = 0.0\n", "[calibration] tolerance",
         "out of range"),
        ("[study]\nseed = 1\nsame_samples_across = [\"eps\"]\n",
         "[study] same_samples_across", "not a swept name"),
        ("[study]\nseed = 1\nsame_samples_across = [[\"eps\"]]\n",
         "[study] same_samples_across", "['eps'] is a list; give swept names as strings"),
        ("[study]\nseed = 1\nsame_samples_across = [{a = 1}]\n",
         "[study] same_samples_across", "is a dict; give swept names as strings"),
        ("[study\nseed = 1\n", "not valid TOML", ""),
        ("[study]\nseed = 1\n[analysis]\nconectivity = 6\n", "[analysis] conectivity",
         "unknown key"),
        ("[study]\nseed = 1\n[analysis]\nconnectivity = 8\n", "[analysis] connectivity",
         "use 6, 18 or 26"),
        ('[study]\nseed = 1\n[analysis]\nconnectivity = "6"\n', "[analysis] connectivity",
         "give a int"),
        ("[study]\nseed = 1\n[analysis]\nmin_void_voxels = 0\n", "[analysis] min_void_voxels",
         "out of range"),
        ("[study]\nseed = 1\n[analysis]\nradial_bin_mm = -1.0\n", "[analysis] radial_bin_mm",
         "out of range"),
        ('[study]\nseed = 1\n[analysis]\nweibull_test = "ks"\n', "[analysis] weibull_test",
         "must be 'bootstrap' or 'none'"),
        ("[study]\nseed = 1\n[analysis]\nweibull_resamples = 0\n",
         "[analysis] weibull_resamples", "whole number >= 1"),
        ("[study]\nseed = 1\n[analysis]\nmin_void_voxels = 3\nweibull_min_voxels = 2\n",
         "[analysis] weibull_min_voxels", ">= min_void_voxels (3)"),
        ("[study]\nseed = 1\n[analysis]\ncontinuous = 1\n", "[analysis] continuous",
         "give a bool"),
    ],
)
def test_invalid_definitions_name_key_and_reason(
    tmp_path: Path, text: str, key: str, reason: str
) -> None:
    path = write_study(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_study(path)
    message = str(info.value)
    assert str(path) in message and key in message and reason in message


def test_analysis_table_is_read_and_defaults_to_none(tmp_path: Path) -> None:
    s = load_study(write_study(tmp_path, f"[study]\nseed = 1\n[fixed]\n{TINY_FIXED}"))
    assert dict(s.analysis) == {}
    s = load_study(write_study(
        tmp_path, f"[study]\nseed = 1\n[fixed]\n{TINY_FIXED}[analysis]\nconnectivity = 6\n"
        "min_void_voxels = 2\ndistance_bin_mm = 1\n"))
    assert dict(s.analysis) == {"connectivity": 6, "min_void_voxels": 2, "distance_bin_mm": 1.0}
    assert isinstance(s.analysis["distance_bin_mm"], float)
    s = load_study(write_study(
        tmp_path, f"[study]\nseed = 1\n[fixed]\n{TINY_FIXED}[analysis]\ncontinuous = true\n"
        'weibull_test = "none"\nweibull_seed = 3\n'))
    assert dict(s.analysis) == {"continuous": True, "weibull_test": "none", "weibull_seed": 3}


def test_cli_invalid_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_study(tmp_path, "[study]\nseed = 1\n[sweep]\nmu = [0.5, 1.2]\n")
    assert main(["study", "status", str(path)]) == 2
    err = capsys.readouterr().err
    assert "mu = 1.2" in err and "Traceback" not in err
    assert main(["study", "status", str(tmp_path / "none.toml")]) == 2


def test_shipped_studies_are_valid() -> None:
    root = Path(__file__).parents[2] / "studies"
    names = {p.stem: load_study(p) for p in root.glob("*.toml")}
    assert set(names) >= {"demo", "paper", "grid_spacing", "mu"}
    paper = names["paper"]
    assert paper.realizations == 15 and paper.shape == (4, 15)
    assert paper.fixed["diameter"] == 100 and paper.fixed["mu"] == 0.8
    assert paper.fixed["eps"] == paper.fixed["dz"] == 1.0
    assert dict(paper.analysis) == {"connectivity": 6, "min_void_voxels": 1}
    # Its levels are Table 1's (Chiarelli, Dawson & Garcia, Granular Matter 2015) ...
    table1 = {0.092: 33_865, 0.112: 40_516, 0.153: 53_282, 0.222: 72_937, 0.452: 124_941}
    assert set(paper.sweep["air_voids"]) <= set(table1)
    # ... and its grid holds as many sample points as Table 1's N void points / air voids
    # say the paper analysed (2.76 to 3.68 x 10^5).
    from isa_data.generator.sampling import grid_axes, section_mask
    from isa_data.params import ISAParams

    fixed = {k: v for k, v in paper.fixed.items() if k != "air_voids"}
    p = ISAParams.from_dict(fixed)
    z, y, x = grid_axes(p)
    points = z.size * int(section_mask(p, y, x).sum())
    implied = [n / a for a, n in table1.items()]
    assert min(implied) <= points <= max(implied)
    grid = names["grid_spacing"]
    assert grid.same_samples_across == ("eps",) and grid.keep_voxels
    eps = names["grid_spacing"].sweep["eps"]
    assert min(eps) == pytest.approx(0.004 * 100) and max(eps) == pytest.approx(0.013 * 100)
    assert len(names["mu"].sweep["mu"]) >= 3
