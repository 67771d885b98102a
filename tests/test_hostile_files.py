"""Hostile files and faults (issue 12, items 1-4 and 8): each case once, under a time limit.

Every case here was a failure found by trying isa-data with damaged, forged or foreign
files and with killed processes: a clear one-line error, no lost file and no leftover is
what each test asks, so that none of them can come back. Cases of the other items of the
issue are in tests/test_hostile_inputs.py.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

from isa_data.io import SampleFileError, open_sample, save
from isa_data.params import ISAParams
from isa_data.schema import voxel_dataset

ROOT = Path(__file__).resolve().parents[1]
#: A parameter record nested far deeper than any parser's stack (issue 12 item 8).
DEEP = 100_000


def _tiny_dataset() -> xr.Dataset:
    """A real isa-data voxel Dataset of 3 x 4 x 5 points (no generator: fast)."""
    rng = np.random.default_rng(0)
    void = rng.random((3, 4, 5)) < 0.3
    mask = np.ones((3, 4, 5), bool)
    ds = voxel_dataset(void, mask, z=np.arange(3.0), y=np.arange(4.0), x=np.arange(5.0),
                       attrs={"isa_params": ISAParams(diameter=12, height=4).to_json()})
    ds["air_voids"] = ((), float(void.mean()))
    return ds


def _cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-W", "ignore", "-m", "isa_data", *args],
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True, text=True, timeout=timeout,
    )


# ---------------------------------------------------------------------- item 8: schema version
@pytest.mark.timeout(30)
@pytest.mark.parametrize(("version", "shown"), [
    ("abc", "'abc'"), ("2", "'2'"), (-1, "= -1"), (0, "= 0"), (1.5, "1.5"), (2.0, "2.0"),
    ([1, 2], "[1, 2]"),
])
def test_forged_schema_version_is_refused_naming_file_and_value(tmp_path, version, shown):
    path = save(_tiny_dataset(), tmp_path / "forged.nc")
    with netCDF4.Dataset(path, "a") as nc:
        nc.setncattr("isa_schema_version", version)
    with pytest.raises(SampleFileError) as info:
        open_sample(path)
    text = str(info.value)
    assert str(path) in text and shown in text, text
    assert "not a schema version" in text and "isa_data.save" in text
    assert "\n" not in text


@pytest.mark.timeout(30)
def test_valid_schema_versions_still_open(tmp_path):
    path = save(_tiny_dataset(), tmp_path / "ok.nc")
    for version in (1, np.int32(2)):
        with netCDF4.Dataset(path, "a") as nc:
            nc.setncattr("isa_schema_version", version)
        assert float(open_sample(path)["air_voids"]) >= 0


# ---------------------------------------------------------------------- item 8: deep records
@pytest.mark.timeout(30)
def test_deeply_nested_parameter_records_give_one_clear_line(tmp_path):
    deep_json = '{"a": ' * DEEP + "1" + "}" * DEEP
    with pytest.raises(ValueError, match="nested too deeply"):
        ISAParams.from_json(deep_json)
    with pytest.raises(ValueError, match="nested too deeply"):
        ISAParams.from_toml("a = " + "[" * DEEP + "]" * DEEP)
    with pytest.raises(ValueError, match="not an object"):
        ISAParams.from_json("[1, 2]")
    params = tmp_path / "deep.json"
    params.write_text(deep_json)
    with pytest.raises(ValueError, match=r"deep\.json: .*nested too deeply"):
        ISAParams.from_file(params)
    # From the shell: exit 2 and one line naming the file, no RecursionError traceback.
    run = _cli("generate", "--params", str(params), "-o", str(tmp_path / "x.nc"))
    assert run.returncode == 2, run.stderr
    assert "deep.json" in run.stderr and "nested too deeply" in run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1


@pytest.mark.timeout(30)
def test_deeply_nested_study_files_give_one_clear_line(tmp_path):
    from isa_data.study import load_study, open_study

    study = tmp_path / "deep.toml"
    study.write_text("[study]\nx = " + "[" * DEEP + "]" * DEEP + "\n")
    with pytest.raises(ValueError, match=r"deep\.toml: nested too deeply"):
        load_study(study)
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "study.json").write_text("[" * DEEP + "]" * DEEP)
    with pytest.raises(ValueError, match=r"study\.json is not a readable study record"):
        open_study(folder)


@pytest.mark.timeout(60)
def test_member_with_a_deeply_nested_parameter_record_is_named(tmp_path):
    from isa_data.study import load_study, open_study, run_study

    definition = tmp_path / "s.toml"
    definition.write_text('[study]\nseed = 1\nrealizations = 1\noutput = "o"\n'
                          "[fixed]\ndiameter = 12.0\nheight = 4.0\neps = 0.4\n")
    study = load_study(definition)
    run_study(study, member_fn=_standin, progress=False, scheduler="synchronous")
    member = study.member_path(study.member((0,)))
    with netCDF4.Dataset(member, "a") as nc:
        nc.setncattr("isa_params", '{"a": ' * DEEP + "1" + "}" * DEEP)
    with pytest.raises(SampleFileError, match=rf"{member.name}: its isa_params attribute"):
        open_study(study)


def _standin(params, seed, threads=None):
    """A member pipeline stand-in: a tiny real voxel Dataset, deterministic in the seed."""
    ds = _tiny_dataset()
    rng = np.random.default_rng(seed)
    ds["air_voids"] = ((), float(rng.random()))
    ds.attrs["isa_params"] = params.to_json()
    return ds
