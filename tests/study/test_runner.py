"""Running studies: every scheduler writes the same members; resume, failures, status."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from standin import failing_member, recording_member, standin_member
from study_helpers import TINY_FIXED, assert_same_member, tiny_study_text, write_study

from isa_data import ISAParams
from isa_data.cli import main
from isa_data.io import open_sample
from isa_data.study import load_study, run_study, study_status
from isa_data.study.seeds import seed_from_attrs

ROOT = Path(__file__).resolve().parents[2]


def _members(study_file: Path, output: Path | None = None) -> dict[str, Path]:
    s = load_study(study_file, output=output)
    return {m.name: s.member_path(m) for m in s.members()}


def test_threads_processes_and_distributed_write_identical_members(tmp_path: Path) -> None:
    """The real pipeline (generate + analyse) on three schedulers: bit-identical files."""
    from dask.distributed import LocalCluster

    path = write_study(tmp_path, tiny_study_text())
    outs = {k: tmp_path / k for k in ("threads", "processes", "distributed")}
    r = run_study(load_study(path, output=outs["threads"]), workers=2, progress=False)
    assert len(r.results) == 4 and not r.failed, r.failed
    r = run_study(load_study(path, output=outs["processes"]), scheduler="processes",
                  workers=2, progress=False)
    assert not r.failed, r.failed
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster:
        r = run_study(load_study(path, output=outs["distributed"]),
                      scheduler=cluster.scheduler_address, progress=False)
    assert len(r.results) == 4 and not r.failed, r.failed
    ref = _members(path, outs["threads"])
    for key in ("processes", "distributed"):
        for name, file in _members(path, outs[key]).items():
            assert_same_member(ref[name], file)
    # Members differ from one another (the streams are really per member).
    a, b = (open_sample(ref[n]) for n in ("m-0_r00", "m-0_r01"))
    assert not np.array_equal(a["void"].values, b["void"].values)
    # The member records its stream and index.
    attrs = a.attrs
    seed = seed_from_attrs(attrs)
    assert seed.entropy == 11 and seed.spawn_key == (0, 0)
    assert list(attrs["study_index"]) == [0, 0]
    assert "particle_x" not in a and "plane_pvr" not in a  # keep_particles = false
    assert "void" in a  # keep_voxels = true


def test_member_command_regenerates_bit_identical(
    tmp_path: Path, tiny_study: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from isa_data.study import runner

    # study run and study member go through one member pipeline (issue 11: there were two
    # copies): every member either command makes passes through runner._member_dataset.
    seen: list[str] = []
    pipeline = runner._member_dataset

    def spy(task: runner.MemberTask):
        seen.append(task.name)
        return pipeline(task)

    monkeypatch.setattr(runner, "_member_dataset", spy)
    run_study(tiny_study, progress=False, workers=1)
    assert sorted(seen) == sorted(_members(tiny_study))
    out = tmp_path / "again.nc"
    # The run used 1 thread per worker, as the member command does by default.
    assert main(["study", "member", str(tiny_study), "--index", "1,1", "-o", str(out)]) == 0
    assert seen[4:] == ["m-1_r01"]
    assert_same_member(_members(tiny_study)["m-1_r01"], out)
    assert main(["study", "member", str(tiny_study), "--index", "1,5", "-o", str(out)]) == 2
    assert main(["study", "member", str(tiny_study), "--index", "x", "-o", str(out)]) == 2


def test_a_calibration_short_of_tolerance_is_kept_on_resume_and_by_member(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from isa_data.study import runner

    # Every resume and every 'study member' re-probed a calibration that had not
    # converged: members regenerated after a kill got another target_pvr than their
    # realizations on disk, and 'study member' rewrote calibration.json without the lock.
    text = ('[study]\nseed = 5\nrealizations = 2\noutput = "out"\n'
            f"[fixed]\n{TINY_FIXED}mu = 0.8\n[sweep]\nair_voids = [0.18, 0.40]\n"
            "[calibration]\nrealizations = 1\ntolerance = 0.001\nmax_rounds = 1\n")
    path = write_study(tmp_path, text)
    report = run_study(path, member_fn=standin_member, progress=False)
    assert not report.calibrations[0].converged
    record = (tmp_path / "out" / "calibration.json").read_bytes()
    members = _members(path)
    uninterrupted = tmp_path / "uninterrupted.nc"
    uninterrupted.write_bytes(members["m-0_r01"].read_bytes())
    for _ in range(2):  # lost in a kill, run again
        members["m-0_r01"].unlink()
        again = run_study(path, member_fn=standin_member, progress=False)
        assert len(again.results) == 1 and not again.calibrations[0].converged
        assert (tmp_path / "out" / "calibration.json").read_bytes() == record
        assert_same_member(uninterrupted, members["m-0_r01"])
    monkeypatch.setattr(runner, "default_member_fn", standin_member)
    monkeypatch.setattr(runner, "measure_air_voids",
                        lambda p, s: runner._measure_with(standin_member, p, s))
    out = tmp_path / "member.nc"
    assert main(["study", "member", str(path), "--index", "0,1", "-o", str(out)]) == 0
    assert_same_member(uninterrupted, out)
    assert (tmp_path / "out" / "calibration.json").read_bytes() == record
    err = capsys.readouterr().err
    assert "calibration (cached)" in err and "is used as it is" in err


def test_rerun_skips_complete_members(tmp_path: Path) -> None:
    path = write_study(tmp_path, tiny_study_text())
    first = run_study(path, member_fn=standin_member, progress=False)
    assert len(first.results) == 4 and first.skipped == 0
    stamp = {n: p.stat().st_mtime_ns for n, p in _members(path).items()}
    again = run_study(path, member_fn=standin_member, progress=False)
    assert again.results == [] and again.skipped == 4
    assert stamp == {n: p.stat().st_mtime_ns for n, p in _members(path).items()}
    st = study_status(path)
    assert st.complete and len(st.done) == 4


def test_failing_member_is_reported_and_the_others_go_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_study(tmp_path, tiny_study_text())
    report = run_study(path, member_fn=failing_member, progress=False, workers=2)
    assert len(report.failed) == 2  # mu = 0.8 fails, mu = 0.5 is written
    assert all("deliberate failure" in r.error for r in report.failed)
    st = study_status(path)
    assert len(st.done) == 2 and len(st.failed) == 2 and not st.missing
    assert all(m.index[0] == 1 for m, _ in st.failed)
    assert "RuntimeError: deliberate failure" in st.summary()
    record = json.loads(load_study(path).failure_path(st.failed[0][0]).read_text())
    assert "Traceback" in record["traceback"]
    assert main(["study", "status", str(path)]) == 0
    assert "2 failed" in capsys.readouterr().out
    # A later run with a working pipeline completes them and clears the records.
    report = run_study(path, member_fn=standin_member, progress=False)
    assert len(report.results) == 2 and not report.failed
    st = study_status(path)
    assert st.complete and not list(load_study(path).members_dir.glob("*.failed.json"))


def test_member_files_that_cannot_be_written_say_why_without_progress(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import contextlib
    import errno

    import xarray as xr

    from isa_data.study import runner

    # On a full disk netCDF reports 'Permission denied' on the temporary file, the
    # failure records cannot be written either, and --no-progress hid every cause.
    # The write goes through io.save, which judges the disk (statvfs) as for any file.
    def denied(self, path, *args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    real_atomic_path = runner.atomic_path

    @contextlib.contextmanager
    def no_room_for_records(path):
        if str(path).endswith(".failed.json"):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        with real_atomic_path(path) as tmp:
            yield tmp

    real_statvfs = os.statvfs

    def with_free(free: int):
        def statvfs(p):
            fs = real_statvfs(p)
            fields = list(fs)
            fields[4] = fields[5] = free // fs.f_frsize  # f_bfree, f_bavail
            return os.statvfs_result(fields)
        return statvfs

    path = write_study(tmp_path, tiny_study_text())
    monkeypatch.setattr(xr.Dataset, "to_netcdf", denied)
    monkeypatch.setattr(runner, "atomic_path", no_room_for_records)
    monkeypatch.setattr(os, "statvfs", with_free(0))
    report = run_study(path, member_fn=standin_member, progress=False, scheduler="synchronous")
    assert len(report.failed) == 4
    lines = [line for line in capsys.readouterr().err.splitlines() if "failed:" in line]
    assert len(lines) == 4, lines
    for line in lines:
        assert "OSError: [Errno 28] No space left on device: '" in line
        assert ".nc'" in line and ".tmp" not in line  # the member file, not the temporary
        assert "its failure record could not be written either" in line
        assert "'study status' lists it as missing" in line
    # With room on the disk the writer's error is left as it is, naming the member file.
    monkeypatch.setattr(os, "statvfs", with_free(2**40))
    monkeypatch.setattr(runner, "atomic_path", real_atomic_path)
    report = run_study(path, member_fn=standin_member, progress=False, scheduler="synchronous")
    assert report.failed[0].error.startswith("PermissionError: [Errno 13] Permission denied: '")
    err = capsys.readouterr().err
    assert err.count("failed:") == 4 and "No space left" not in err
    assert len(study_status(path).failed) == 4


def test_changed_definition_in_the_same_folder_is_refused(tmp_path: Path) -> None:
    path = write_study(tmp_path, tiny_study_text())
    run_study(path, member_fn=standin_member, progress=False)
    path.write_text(tiny_study_text().replace("seed = 11", "seed = 12"))
    with pytest.raises(ValueError, match=r"different definition.*seed"):
        run_study(path, member_fn=standin_member, progress=False)


def test_status_of_a_changed_definition_is_refused_as_run_refuses_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # status counted the old members as done for the new definition.
    path = write_study(tmp_path, tiny_study_text())
    run_study(path, member_fn=standin_member, progress=False)
    path.write_text(tiny_study_text().replace("seed = 11", "seed = 12"))
    with pytest.raises(ValueError, match=r"different definition.*seed"):
        study_status(path)
    assert main(["study", "status", str(path)]) == 2
    assert "changed: seed" in capsys.readouterr().err
    # More realizations of the same design: the old members stay valid, as in a run.
    path.write_text(tiny_study_text(realizations=3))
    status = study_status(path)
    assert len(status.done) == 4 and len(status.missing) == 2
    assert json.loads((tmp_path / "out" / "study.json").read_text())["realizations"] == 2


def test_unknown_scheduler(tmp_path: Path) -> None:
    path = write_study(tmp_path, tiny_study_text())
    with pytest.raises(ValueError, match="scheduler 'gpu'"):
        run_study(path, scheduler="gpu", progress=False)


def _cli(*args: str) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-W", "ignore", "-m", "isa_data", "study", *args],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )


def test_resume_after_sigkill_matches_an_uninterrupted_run(tmp_path: Path) -> None:
    """Kill a real CLI run after its first member file, rerun, compare with a clean run."""
    text = (
        '[study]\nseed = 3\nrealizations = 6\noutput = "killed"\n'
        "[fixed]\ndiameter = 30.0\nheight = 10.0\neps = 0.4\ntarget_pvr = 0.4\n"
        "[sweep]\nmu = [0.6, 0.8]\n"
    )
    path = write_study(tmp_path, text)
    study = load_study(path)
    proc = _cli("run", str(path), "--workers", "1", "--no-progress")
    deadline = time.monotonic() + 120
    while not list(study.members_dir.glob("m-*.nc")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no member appeared in 120 s"
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = list(study.members_dir.glob("m-*.nc"))
    assert 0 < len(done) < study.size, "the kill came too late to test a resume"
    for f in done:  # every visible member file is complete
        open_sample(f)
    rerun = _cli("run", str(path), "--workers", "1", "--no-progress")
    out, err = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, err.decode()
    assert f"{len(done)} already done" in out.decode()
    assert not list(study.members_dir.glob(".*.tmp"))
    clean = _cli("run", str(path), "--workers", "1", "--no-progress",
                 "--output", str(tmp_path / "clean"))
    assert clean.communicate(timeout=300)[0] and clean.returncode == 0
    resumed, fresh = _members(path), _members(path, tmp_path / "clean")
    for name in resumed:
        assert_same_member(resumed[name], fresh[name])


def test_cli_run_and_status(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_study(
        tmp_path,
        f'[study]\nseed = 2\nrealizations = 2\noutput = "o"\n[fixed]\n{TINY_FIXED}'
        "target_pvr = 0.4\n",
    )
    assert main(["study", "status", str(path)]) == 0
    assert "0 done, 2 missing" in capsys.readouterr().out
    assert main(["study", "run", str(path), "--no-progress", "--scheduler", "synchronous"]) == 0
    assert "2 members written" in capsys.readouterr().out
    assert main(["study", "status", str(path)]) == 0
    assert "2 done, 0 missing, 0 failed" in capsys.readouterr().out


def test_same_samples_across_eps_are_one_stack_on_several_grids(tmp_path: Path) -> None:
    path = write_study(
        tmp_path,
        '[study]\nseed = 8\nrealizations = 2\noutput = "o"\nkeep_particles = true\n'
        'same_samples_across = ["eps"]\n'
        "[fixed]\ndiameter = 12.0\nheight = 4.0\ntarget_pvr = 0.4\n[sweep]\neps = [0.4, 0.5]\n",
    )
    assert not run_study(path, progress=False, workers=1).failed
    m = {n: open_sample(p) for n, p in _members(path).items()}
    np.testing.assert_array_equal(m["m-0_r01"]["particle_r"], m["m-1_r01"]["particle_r"])
    assert m["m-0_r01"].sizes["x"] != m["m-1_r01"].sizes["x"]  # two grids
    assert not np.array_equal(m["m-0_r00"]["particle_r"][:50], m["m-0_r01"]["particle_r"][:50])


@pytest.mark.parametrize("scheduler", ["threads", "distributed"])
def test_members_run_longest_first(tmp_path: Path, scheduler: str) -> None:
    """Low target PVR packs more circles: those members start first, so that no worker
    idles behind a slow member at the end."""
    log = tmp_path / "started.txt"
    recording = functools.partial(recording_member, str(log))

    body = (f'[study]\nseed = 3\nrealizations = 2\noutput = "out"\n[fixed]\n{TINY_FIXED}'
            "[sweep]\ntarget_pvr = [0.6, 0.3, 0.45]\nmu = [0.5, 0.8]\n")
    study = load_study(write_study(tmp_path, body))
    if scheduler == "threads":
        report = run_study(study, workers=1, member_fn=recording, progress=False)
    else:
        from dask.distributed import LocalCluster

        with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                          dashboard_address=None) as cluster:
            report = run_study(study, scheduler=cluster.scheduler_address,
                               member_fn=recording, progress=False)
    started = [tuple(float(v) for v in line.split()) for line in log.read_text().splitlines()]
    assert not report.failed and len(started) == 12
    # lowest PVR first; at one PVR, the larger mu (more planes) first
    assert started == sorted(started, key=lambda pm: (pm[0], -pm[1]))


def test_progress_redraws_on_a_terminal_and_writes_lines_to_a_log() -> None:
    import io

    from isa_data.study.runner import MemberResult, _Progress

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    ok = MemberResult("m", (0,), None, 1.0, 1.0)
    bad = MemberResult("m", (1,), "RuntimeError: x", 1.0, 1.0)
    term, log = Terminal(), io.StringIO()
    for stream in (term, log):
        bar = _Progress(25, True, stream=stream)
        for i in range(25):
            bar.update(bad if i == 3 else ok)
    assert term.getvalue().count("\r") == 25 and term.getvalue().endswith("\n")
    assert "25/25 members, 1 failed" in term.getvalue()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue()
    assert [ln.split()[0] for ln in lines] == ["1/25", "4/25", "7/25", "10/25", "13/25",
                                               "16/25", "19/25", "22/25", "25/25"]
    assert lines[-1].startswith("25/25 members, 1 failed")


def test_analysis_options_reach_every_member_and_the_record(tmp_path: Path) -> None:
    """[analysis] options go to analyse in each worker (the pipeline pickles, for
    process and distributed workers), to the member command, and into study.json
    (changing them is a new definition)."""
    import pickle

    from isa_data.study.runner import member_task

    body = tiny_study_text(realizations=1) + "[analysis]\nconnectivity = 6\nmin_void_voxels = 2\n"
    path = write_study(tmp_path, body)
    r = run_study(path, workers=1, progress=False)
    assert not r.failed, r.failed
    s = load_study(path)
    m0 = s.member((0, 0))
    task = pickle.loads(pickle.dumps(member_task(s, m0, ISAParams.from_dict(s.base_params(m0)))))
    assert task.member_fn.keywords == {"analysis": {"connectivity": 6, "min_void_voxels": 2}}
    for m in s.members():
        ds = open_sample(s.member_path(m))
        options = json.loads(ds.attrs["analysis_options"])
        assert options["connectivity"] == 6 and options["min_void_voxels"] == 2
        assert ds["cn_histogram"].values[7:].sum() == 0  # no C_n above 6
        assert (ds["void_voxels"].values >= 2).all()
    out = tmp_path / "again.nc"
    assert main(["study", "member", str(path), "--index", "1,0", "-o", str(out)]) == 0
    assert_same_member(s.member_path(s.member((1, 0))), out)
    record = json.loads((s.output / "study.json").read_text())
    assert record["analysis"] == {"connectivity": 6, "min_void_voxels": 2}
    from isa_data.study.archive import resolve_study

    assert dict(resolve_study(s.output).analysis) == record["analysis"]  # from its folder
    write_study(tmp_path, tiny_study_text(realizations=1) + "[analysis]\nconnectivity = 18\n")
    with pytest.raises(ValueError, match="changed: analysis"):
        run_study(path, workers=1, progress=False)


def test_study_without_analysis_table_keeps_its_record(tmp_path: Path) -> None:
    """Archives made before [analysis] existed stay valid: no key when none is given."""
    path = write_study(tmp_path, tiny_study_text())
    run_study(path, member_fn=standin_member, progress=False)
    record = json.loads((load_study(path).output / "study.json").read_text())
    assert "analysis" not in record


def test_continuous_option_puts_grid_free_values_in_every_member(tmp_path: Path) -> None:
    """[analysis] continuous = true: each member carries the particles' own air voids
    and surface, although the particle table itself is not kept in the file."""
    body = (tiny_study_text(realizations=1)
            + '[analysis]\ncontinuous = true\nweibull_test = "none"\n')
    path = write_study(tmp_path, body)
    r = run_study(path, workers=1, progress=False)
    assert not r.failed, r.failed
    s = load_study(path)
    for m in s.members():
        ds = open_sample(s.member_path(m))
        assert "particle_x" not in ds
        cav = float(ds["continuous_air_voids"])
        assert 0.0 < cav < 1.0 and abs(cav - float(ds["air_voids"])) < 0.05
        assert float(ds["continuous_surface_area"]) > 0.0
        assert np.isnan(float(ds["weibull_ks_pvalue"]))  # the test was switched off
