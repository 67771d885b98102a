"""Hostile files and faults (issue 12, items 1-4 and 8): each case once, under a time limit.

Every case here was a failure found by trying isa-data with damaged, forged or foreign
files and with killed processes: a clear one-line error, no lost file and no leftover is
what each test asks, so that none of them can come back. Cases of the other items of the
issue are in tests/test_hostile_inputs.py.
"""

from __future__ import annotations

import re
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


# ---------------------------------------------------------------------- item 4: standalone save
_KILLED_SAVE = """
import sys, time
import numpy as np, xarray as xr
from isa_data.io import save
from isa_data.schema import voxel_dataset
real = xr.Dataset.to_netcdf
def stalled(self, *args, **kwargs):  # the file is written, the rename not yet done
    real(self, *args, **kwargs)
    print("written", flush=True)
    time.sleep(120)
xr.Dataset.to_netcdf = stalled
ones = np.ones((2, 3, 3), bool)
save(voxel_dataset(ones, ones, z=np.arange(2.), y=np.arange(3.), x=np.arange(3.)), sys.argv[1])
"""


@pytest.mark.timeout(60)
def test_save_killed_mid_write_leaves_no_temporary_after_the_next_save(tmp_path):
    import os
    import signal

    target = tmp_path / "s.nc"
    save(_tiny_dataset(), target)
    before = target.read_bytes()
    foreign = [tmp_path / ".s.nc.tmp", tmp_path / ".thesis.tex.tmp"]
    for f in foreign:
        f.write_text("not isa-data's")
    child = subprocess.Popen([sys.executable, "-c", _KILLED_SAVE, str(target)],
                             env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "written", child.stderr.read()
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    left = sorted(tmp_path.glob(".s.nc.isa-data-*.tmp"))
    assert len(left) == 1 and target.read_bytes() == before  # the fault, and no damage
    # A temporary of a process still running (this one) is somebody's write in progress.
    from isa_data.io import temporary_path

    live = temporary_path(target)
    live.write_bytes(b"being written")
    save(_tiny_dataset(), target)
    assert not left[0].exists(), "the killed save's leftover survived the next save"
    assert live.exists() and all(f.read_text() == "not isa-data's" for f in foreign)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [target.name, live.name, *(f.name for f in foreign)])
    open_sample(target)


@pytest.mark.timeout(30)
@pytest.mark.parametrize("mode", [0o600, 0o664, 0o640])
def test_overwriting_a_file_keeps_its_mode(tmp_path, mode):
    import os
    import stat

    target = save(_tiny_dataset(), tmp_path / "private.nc")
    os.chmod(target, mode)
    save(_tiny_dataset(), target)
    assert stat.S_IMODE(target.stat().st_mode) == mode


# ---------------------------------------------------------------------- item 1: foreign files
def _one_member_study(tmp_path: Path, output: str = "o", realizations: int = 2) -> Path:
    definition = tmp_path / "s.toml"
    definition.write_text(f'[study]\nseed = 1\nrealizations = {realizations}\n'
                          f'output = "{output}"\n'
                          "[fixed]\ndiameter = 12.0\nheight = 4.0\neps = 0.4\n")
    return definition


@pytest.mark.timeout(60)
def test_study_run_refuses_a_folder_with_foreign_files_and_never_deletes_them(tmp_path):
    import os

    from isa_data.io import temporary_path
    from isa_data.study import load_study, run_study

    study = load_study(_one_member_study(tmp_path))
    out = study.output
    out.mkdir()
    thesis = {out / ".thesis.tex.tmp": "chapter 1", out / "thesis.tex": "chapter 1",
              out / "members" / ".m-0_r00.nc.tmp": "mine"}
    (out / "members").mkdir()
    for f, text in thesis.items():
        f.write_text(text)
    with pytest.raises(ValueError) as info:
        run_study(study, member_fn=_standin, progress=False, scheduler="synchronous")
    text = str(info.value)
    assert "\n" not in text and str(out) in text and "--allow-foreign-files" in text
    assert ".thesis.tex.tmp" in text and "members/.m-0_r00.nc.tmp" in text
    assert sorted(p.name for p in out.iterdir()) == [".thesis.tex.tmp", "members", "thesis.tex"]
    # Asked to, it runs beside them; it removes the leftovers of a killed run (named by
    # isa-data, of the study's files: a dead process's, an old-style one) and nothing else.
    member = study.member_path(study.member((0,)))
    dead = temporary_path(member).name.replace(f"-{os.getpid()}-", "-999999999-")
    leftovers = [study.members_dir / dead, study.members_dir / ".m-0_r01.nc.0123456789ab.tmp",
                 out / temporary_path(out / "study.json").name.replace(
                     f"-{os.getpid()}-", "-999999999-")]
    for f in leftovers:
        f.write_bytes(b"half a file")
    report = run_study(study, member_fn=_standin, progress=False, scheduler="synchronous",
                       allow_foreign_files=True)
    assert len(report.results) == 2 and not report.failed
    assert not any(f.exists() for f in leftovers)
    assert all(f.read_text() == t for f, t in thesis.items())
    # A folder holding only what runs and figures write is the study's own: no refusal.
    for f in thesis:
        f.unlink()
    (out / "figures").mkdir()
    (out / "figures" / "fig01.png").write_bytes(b"png")
    assert run_study(study, member_fn=_standin, progress=False).skipped == 2


@pytest.mark.timeout(120)
def test_study_run_cli_refuses_foreign_files_unless_asked(tmp_path):
    definition = _one_member_study(tmp_path, output=".", realizations=1)  # beside its TOML
    run = _cli("study", "run", str(definition), "--no-progress")
    assert run.returncode == 2 and "s.toml" in run.stderr and "--allow-foreign-files" in run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]
    run = _cli("study", "run", str(definition), "--no-progress", "--allow-foreign-files",
               timeout=110)
    assert run.returncode == 0, run.stderr
    assert "1 members written" in run.stdout and (tmp_path / "s.toml").is_file()


# ---------------------------------------------------------------------- item 2: corrupt members
def _damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "zero-byte":
        path.write_bytes(b"")
    elif how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "unstamped":  # complete NetCDF, but never finished by save (or older)
        with netCDF4.Dataset(path, "a") as nc:
            nc.delncattr("isa_complete")
    elif how == "flipped":  # one value changed behind the file's back
        with netCDF4.Dataset(path, "a") as nc:
            nc.variables["air_voids"][...] = 0.123456789


@pytest.mark.timeout(90)
@pytest.mark.parametrize("how", ["zero-byte", "truncated", "unstamped", "flipped"])
def test_a_corrupt_member_is_not_done_and_is_named(tmp_path, how, capfd):
    from isa_data.cli import main
    from isa_data.study import load_study, open_member, open_study, run_study, study_status

    definition = _one_member_study(tmp_path)
    study = load_study(definition)
    run_study(study, member_fn=_standin, progress=False, scheduler="synchronous")
    bad = study.member_path(study.member((1,)))
    good = bad.read_bytes()
    _damage(bad, how)
    status = study_status(study)
    if how == "flipped":  # metadata intact: only reading the values can tell
        assert len(status.done) == 2
        status = study_status(study, verify_values=True)
        assert [m.name for m in status.done] == ["m-0_r00"]
        assert [(m.name, "checksum" in err) for m, err in status.corrupt] == [("m-0_r01", True)]
        assert main(["study", "status", str(definition), "--verify-values"]) == 0
        assert "1 corrupt" in capfd.readouterr().out
    else:
        assert [m.name for m in status.done] == ["m-0_r00"]
        assert [(m.name, str(bad) in err) for m, err in status.corrupt] == [("m-0_r01", True)]
        assert not status.complete and "1 corrupt" in status.summary()
        assert "corrupt m-0_r01" in status.summary() and "regenerates it" in status.summary()
    # open_study, and study figures through it: one line naming the file, no HDF traceback.
    with pytest.raises(SampleFileError) as info:
        open_study(study)
    text = str(info.value)
    assert str(bad) in text and "study run" in text and "\n" not in text
    with pytest.raises(SampleFileError, match=re.escape(str(bad))):
        open_member(study, (1,))  # for the figures of one member, as well
    assert main(["study", "figures", str(definition)]) == 2
    err = capfd.readouterr().err
    assert str(bad) in err and "Traceback" not in err and "HDF5-DIAG" not in err
    # study run regenerates it, bit-identical to what the run wrote first (a member whose
    # values alone are damaged when asked to read them).
    report = run_study(study, member_fn=_standin, progress=False, scheduler="synchronous",
                       log=(messages := []).append, verify_values=how == "flipped")
    assert [r.name for r in report.results] == ["m-0_r01"] and report.skipped == 1
    assert any("m-0_r01" in m and "regenerating" in m for m in messages)
    assert study_status(study).complete
    xr.testing.assert_identical(open_sample(bad), _open_bytes(tmp_path, good))


def _open_bytes(folder: Path, data: bytes):
    copy = folder / "copy.nc"
    copy.write_bytes(data)
    return open_sample(copy)


@pytest.mark.timeout(30)
@pytest.mark.parametrize("how", ["zero-byte", "truncated", "unstamped", "flipped"])
def test_verify_and_open_sample_on_damaged_files(tmp_path, how):
    from isa_data.io import verify_sample

    path = save(_tiny_dataset(), tmp_path / "s.nc")
    verify_sample(path)
    _damage(path, how)
    if how == "flipped":
        verify_sample(path)  # metadata only: the values are checked when read
    else:
        with pytest.raises(SampleFileError, match=re.escape(str(path))):
            verify_sample(path)
    if how == "unstamped":
        open_sample(path)  # files of older isa-data open: nothing to check them against
    else:
        with pytest.raises(SampleFileError, match=r"empty|truncated|checksum") as info:
            open_sample(path)
        assert "\n" not in str(info.value)


# ---------------------------------------------------------------------- item 3: orphan workers
def sleeping_member(params, seed, threads=None):
    """A member that announces its worker process (a file named by its pid), then works
    for two minutes: far longer than the test waits for the worker to go."""
    import os
    import time

    Path(os.environ["ISA_TEST_PID_DIR"], str(os.getpid())).touch()
    time.sleep(120)
    return _standin(params, seed, threads)


_KILLED_RUN = """
import sys
sys.path.insert(0, sys.argv[2])
from test_hostile_files import sleeping_member
from isa_data.study import load_study, run_study
run_study(load_study(sys.argv[1]), scheduler="processes", workers=2,
          member_fn=sleeping_member, progress=False)
"""


@pytest.mark.timeout(120)
@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL and process ids are POSIX")
def test_workers_die_with_a_killed_study_run(tmp_path):
    import os
    import signal
    import time

    from isa_data.io import _process_alive

    definition = _one_member_study(tmp_path)
    pids = tmp_path / "pids"
    pids.mkdir()
    run = subprocess.Popen(
        [sys.executable, "-c", _KILLED_RUN, str(definition), str(Path(__file__).parent)],
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "ISA_TEST_PID_DIR": str(pids)},
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 90
        while len(workers) < 2:
            assert run.poll() is None, run.communicate()
            assert time.monotonic() < deadline, "the workers did not start in 90 s"
            time.sleep(0.05)
            workers = [int(p.name) for p in pids.iterdir()]
        assert all(_process_alive(pid) for pid in workers)
        os.kill(run.pid, signal.SIGKILL)
        run.wait()
        # Their members have 2 minutes to go: gone within seconds means they died with
        # the run (the bound is generous for a loaded machine, not a measure of speed).
        deadline = time.monotonic() + 15
        while any(_process_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        alive = [pid for pid in workers if _process_alive(pid)]
        assert not alive, f"worker processes {alive} outlived the killed run"
    finally:
        if run.poll() is None:
            run.kill()
        for pid in workers:  # a failing run must not leave them behind either
            if _process_alive(pid):
                os.kill(pid, signal.SIGKILL)


_ORPHAN = """
import subprocess, sys, time
# The run stand-in starts a worker that guards itself as a study worker does, but with
# the portable watchdog only (as on a system without prctl), then waits for ever.
worker = subprocess.Popen([sys.executable, "-c", '''
import os, sys, time
from isa_data.study import runner
sys.platform = "darwin"  # no prctl: the watchdog thread alone must end this process
runner._die_with_parent(os.getppid())
print(os.getpid(), flush=True)
time.sleep(120)
'''], stdout=subprocess.PIPE, text=True)
print(worker.stdout.readline().strip(), flush=True)
time.sleep(120)
"""


@pytest.mark.timeout(60)
@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL and process ids are POSIX")
def test_the_portable_watchdog_alone_ends_an_orphaned_worker(tmp_path):
    import os
    import signal
    import time

    from isa_data.io import _process_alive

    run = subprocess.Popen([sys.executable, "-c", _ORPHAN],
                           env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
                           stdout=subprocess.PIPE, text=True)
    worker = None
    try:
        worker = int(run.stdout.readline())
        assert _process_alive(worker)
        time.sleep(1.5)  # the watchdog leaves a live run's worker alone
        assert _process_alive(worker)
        os.kill(run.pid, signal.SIGKILL)
        run.wait()
        deadline = time.monotonic() + 15  # generous: the watchdog looks every 0.5 s
        while _process_alive(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _process_alive(worker), "the watchdog did not end the orphaned worker"
    finally:
        if run.poll() is None:
            run.kill()
        if worker is not None and _process_alive(worker):
            os.kill(worker, signal.SIGKILL)
