"""Hostile inputs of issue 12 (items 5, 6, 7, 12, 13, 14): each case once, under a time limit.

Every case here failed before its fix (an endless run, a raw traceback, a silent wrong
answer); the time limits make sure that none of them can come back as a hang.
"""

from __future__ import annotations

import numpy as np
import pytest

from isa_data import ISAParams

# --------------------------------------------------------------------------- item 12


@pytest.mark.timeout(30)
def test_radial_profile_of_a_disc_has_no_annulus_outside_it():
    # 100 mm disc at eps 0.4: 16 grid points lie exactly on r = 50 mm (e.g. (0, 50),
    # (30, 40)); they used to form an annulus of their own centred at 51 mm.
    from isa_data.analysis import radial_air_voids
    from isa_data.generator.sampling import grid_axes, section_mask

    params = ISAParams(diameter=100, height=2, eps=0.4)
    _, y, x = grid_axes(params)
    disc = section_mask(params, y, x)
    on_rim = np.isclose(np.hypot(y[:, None], x[None, :]), 50.0, rtol=0, atol=1e-9) & disc
    assert on_rim.sum() == 16
    mask = disc[None]
    void = np.zeros_like(mask)
    void[0][on_rim] = True  # the rim points are void: an annulus of them would read 100 %
    prof = radial_air_voids(void, mask, (0.4, 0.4, 0.4), bin_width=2.0)
    assert prof.radius.tolist() == [2.0 * k + 1.0 for k in range(25)]
    assert prof.radius.max() < 50.0
    # The rim points are in the last annulus (48 <= r <= 50), with its other points.
    last = prof.sample_points[0, -1]
    r = np.hypot(y[:, None], x[None, :])
    assert last == np.count_nonzero(disc & (r >= 48.0 - 1e-9))
    assert prof.void_points[0, -1] == 16
    assert prof.sample_points.sum() == disc.sum()


@pytest.mark.timeout(30)
def test_radial_profile_keeps_half_open_annuli_inside():
    # Points exactly on an inner edge still start the next annulus (k w <= r < (k+1) w).
    from isa_data.analysis import radial_air_voids

    mask = np.ones((1, 1, 7), bool)
    void = np.zeros_like(mask)
    prof = radial_air_voids(void, mask, (1.0, 1.0, 1.0), bin_width=1.0, centre=(0.0, 0.0))
    # r = 0..6: annuli [0,1) ... [5,6], the point at r = 6 closes the last one.
    assert prof.sample_points[0].tolist() == [1, 1, 1, 1, 1, 2]


# --------------------------------------------------------------------------- item 14


def _vacuous_asserts(source: str) -> list[tuple[int, str]]:
    """Statements of a test module that look like checks but can never fail."""
    import ast

    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Assert):
            if isinstance(node.test, ast.Tuple | ast.List | ast.Set | ast.Dict | ast.JoinedStr):
                found.append((node.lineno, "assert of a literal (always true)"))
            elif isinstance(node.test, ast.Constant) and node.test.value:
                found.append((node.lineno, "assert of a true constant"))
            elif isinstance(node.msg, ast.Compare):
                # `assert a, b == c`: the comparison is only the message.
                found.append((node.lineno, "comparison in the assert's message"))
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Compare):
            found.append((node.lineno, "comparison without assert"))
        elif isinstance(node, ast.FunctionDef) and node.name.startswith("test_"):
            body = ast.unparse(node)
            checks = ("assert", "pytest.raises", "pytest.warns", "pytest.fail", "check_")
            if not any(c in body for c in checks):
                found.append((node.lineno, f"{node.name} checks nothing"))
    return sorted(found)


@pytest.mark.timeout(30)
def test_the_detector_of_vacuous_asserts_finds_each_kind():
    src = (
        "def test_a(ds):\n    assert ds.sizes['z'], ds.sizes['y'] == (1, 2)\n"
        "def test_b(x):\n    assert (x, 1)\n"
        "def test_c(x):\n    x == 3\n"
        "def test_d(x):\n    print(x)\n"
        "def test_e(x):\n    assert x == 3, 'x'\n"
    )
    # test_c (line 5) both compares without assert and checks nothing.
    assert [line for line, _ in _vacuous_asserts(src)] == [2, 4, 5, 6, 7]


@pytest.mark.timeout(60)
def test_no_test_module_holds_an_assert_that_cannot_fail():
    from pathlib import Path

    here = Path(__file__).parent
    bad = [
        f"{path.relative_to(here)}:{line}: {what}"
        for path in sorted(here.rglob("*.py"))
        for line, what in _vacuous_asserts(path.read_text())
    ]
    assert bad == []


# --------------------------------------------------------------------------- item 6

TINY = ["--diameter", "10", "--height", "3", "--eps", "0.5"]


def _cli(capsys, *argv: str) -> tuple[int, str, str]:
    from isa_data.cli import main

    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(err: str, *words: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "error:" in lines[0] and "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.fixture
def no_generation(monkeypatch):
    """Fail the test if a command starts computing: the target must be checked first."""
    import importlib

    gen = importlib.import_module("isa_data.generator.generate")  # the module, not the function

    def refuse(*args, **kwargs):
        raise AssertionError("generate ran before the output target was checked")

    monkeypatch.setattr(gen, "generate", refuse)


@pytest.fixture
def read_only_folder():
    """A folder that refuses new files even to root (sysfs), or a skip."""
    from pathlib import Path

    folder = Path("/sys")
    try:
        (folder / "isa-data-probe").touch()
    except OSError:
        return folder
    (folder / "isa-data-probe").unlink()
    pytest.skip("no read-only folder on this machine (/sys accepts files)")


@pytest.mark.timeout(30)
def test_read_only_output_folder_is_refused_before_computing(capsys, no_generation,
                                                             read_only_folder):
    code, _, err = _cli(capsys, "generate", *TINY, "-o", str(read_only_folder / "s.nc"))
    assert code == 2
    _one_line_error(err, "/sys", "cannot be written in")


@pytest.mark.timeout(30)
def test_a_file_name_too_long_is_refused_before_computing(capsys, tmp_path, no_generation):
    name = "a" * 253 + ".nc"
    code, _, err = _cli(capsys, "generate", *TINY, "-o", str(tmp_path / name))
    assert code == 2
    _one_line_error(err, "256 bytes long", "at most 255", "shorter name")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.timeout(60)
def test_a_250_character_file_name_is_written(capsys, tmp_path):
    # The case: it failed on the temporary file of the atomic save, whose name
    # is longer than the target's (io now shortens it); the check must not refuse it.
    target = tmp_path / ("a" * 247 + ".nc")
    code, _, err = _cli(capsys, "generate", *TINY, "-q", "-o", str(target))
    assert code == 0, err
    assert [p.name for p in tmp_path.iterdir()] == [target.name]


@pytest.mark.timeout(30)
def test_an_output_that_is_a_folder_is_refused_before_computing(capsys, tmp_path,
                                                                no_generation):
    folder = tmp_path / "x.nc"
    folder.mkdir()
    code, _, err = _cli(capsys, "generate", *TINY, "-o", str(folder))
    assert code == 2
    _one_line_error(err, "is a folder")


@pytest.mark.timeout(30)
@pytest.mark.parametrize("command", [
    ["analyse", "in.nc", "-o"], ["mesh", "in.nc", "-o"], ["ct", "import", "in.tif", "-o"],
    ["study", "member", "s.toml", "--index", "0,0", "-o"],
])
def test_every_writing_command_checks_its_target_first(capsys, tmp_path, command):
    folder = tmp_path / "out.stl"
    folder.mkdir()
    # The inputs do not exist: the target's check must come first and say what is wrong.
    (tmp_path / "s.toml").write_text(
        '[study]\nseed = 1\nrealizations = 1\n[fixed]\ndiameter = 10.0\nheight = 3.0\n'
        'eps = 0.5\n')
    argv = [str(tmp_path / a) if a.endswith((".nc", ".tif", ".toml")) else a for a in command]
    code, _, err = _cli(capsys, *argv, str(folder))
    assert code == 2
    _one_line_error(err, "is a folder")


@pytest.mark.timeout(60)
def test_a_full_disk_gives_one_line_naming_the_path(capsys, tmp_path, monkeypatch):
    import errno

    import isa_data.io

    target = tmp_path / "s.nc"

    def full(ds, path, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(isa_data.io, "save", full)
    code, _, err = _cli(capsys, "generate", *TINY, "-q", "-o", str(target))
    assert code == 2
    _one_line_error(err, str(target), "disk is full")


@pytest.mark.timeout(30)
def test_a_missing_input_names_the_path_in_one_line(capsys, tmp_path):
    code, _, err = _cli(capsys, "mesh", str(tmp_path / "nope.nc"), "-o", str(tmp_path / "m.stl"))
    assert code == 2
    _one_line_error(err, "nope.nc")


@pytest.mark.timeout(30)
@pytest.mark.parametrize("option", ["--diameter", "--height", "--eps", "--dz"])
def test_huge_lengths_are_refused_in_one_line(capsys, tmp_path, option):
    code, _, err = _cli(capsys, "generate", option, "1e308", "-o", str(tmp_path / "s.nc"))
    assert code == 2
    _one_line_error(err)


@pytest.mark.timeout(30)
def test_a_vanishing_spacing_is_refused_in_one_line():
    with pytest.raises(ValueError, match="more grid points than can be counted"):
        ISAParams(diameter=100, eps=1e-310)


@pytest.mark.timeout(20)
@pytest.mark.parametrize("address, words", [
    ("foo://127.0.0.1:8786", "scheme 'foo'"),
    ("tcp://127.0.0.1:1", "cannot be reached"),
    ("tcp://127.0.0.1", "host and a port"),
    ("tcp://127.0.0.1:notaport", "host and a port"),
    ("localhost:8786", "not known"),
    ("inproc://nothing", "in-process address"),
    ("inproc://127.0.0.1/1/1", "no scheduler of this process listens there"),
])
def test_a_bad_scheduler_address_fails_at_once_in_one_line(address, words):
    from isa_data.study.scheduler import check_scheduler

    with pytest.raises(ValueError, match=words):
        check_scheduler(address, timeout=2.0)


@pytest.mark.timeout(20)
def test_run_study_checks_the_scheduler_before_anything(tmp_path):
    from isa_data.study import run_study

    path = tmp_path / "s.toml"
    path.write_text('[study]\nseed = 1\nrealizations = 1\noutput = "out"\n'
                    '[fixed]\ndiameter = 10.0\nheight = 3.0\neps = 0.5\n')
    with pytest.raises(ValueError, match="cannot be reached"):
        run_study(path, scheduler="tcp://127.0.0.1:1", progress=False)
    assert not (tmp_path / "out" / "members").exists()


@pytest.mark.timeout(20)
def test_an_inproc_address_is_refused_before_anything_is_written(capsys, tmp_path):
    # Client("inproc://...") waited 60 s and ended in a traceback, after the run had
    # written study.json and members/ into the output folder.
    path = tmp_path / "s.toml"
    path.write_text('[study]\nseed = 1\nrealizations = 1\noutput = "out"\n'
                    '[fixed]\ndiameter = 10.0\nheight = 3.0\neps = 0.5\n')
    code, _, err = _cli(capsys, "study", "run", str(path), "--scheduler", "inproc://nothing",
                        "--no-progress")
    assert code == 2 and "no scheduler of this process listens there" in err
    _one_line_error(err)
    assert not (tmp_path / "out").exists()


@pytest.mark.timeout(120)
def test_an_unreachable_air_voids_level_exits_non_zero(capsys, tmp_path, monkeypatch):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "study"))
    from standin import standin_member

    import isa_data.study.runner as runner

    # The stand-in's air voids are about 0.8 target_pvr - 0.05: 1 % is out of reach.
    monkeypatch.setattr(runner, "default_member_fn", standin_member)
    monkeypatch.setattr(runner, "measure_air_voids",
                        lambda p, s: runner._measure_with(standin_member, p, s))
    path = tmp_path / "s.toml"
    path.write_text('[study]\nseed = 1\nrealizations = 1\noutput = "out"\n'
                    '[fixed]\ndiameter = 10.0\nheight = 3.0\neps = 0.5\n'
                    '[sweep]\nair_voids = [0.01]\n'
                    '[calibration]\nrealizations = 1\nmax_rounds = 2\n')
    code, out, _ = _cli(capsys, "study", "run", str(path), "--scheduler", "synchronous",
                        "--no-progress")
    assert code == 3
    assert "1 members written" in out
    not_reached = [line for line in out.splitlines() if "NOT REACHED" in line]
    assert len(not_reached) == 1 and "air voids 1.0%" in not_reached[0]


# --------------------------------------------------------------------------- item 5


@pytest.mark.timeout(30)
def test_mu_next_to_one_is_refused_with_its_plane_estimate(capsys, tmp_path, no_generation):
    code, _, err = _cli(capsys, "generate", "--mu", "0.999999999999", "-o",
                        str(tmp_path / "s.nc"))
    assert code == 2
    _one_line_error(err, "planes (limit 100,000)", "--force")


@pytest.mark.timeout(60)
def test_a_stack_estimated_too_tall_from_its_first_plane_is_refused():
    from isa_data import generate
    from isa_data.params import MAX_PLANES, WorkLimitError

    # No circle exceeds 20 mm, so at least 50,000 planes: allowed before packing; the
    # first plane's h_max (about 4 mm) shows that the stack needs about 170,000.
    params = ISAParams(diameter=40, height=60, eps=2.0, mu=0.9999)
    assert params.planes_lower_bound() <= MAX_PLANES
    params.check_work()
    with pytest.raises(WorkLimitError, match=r"about [\d,]+ planes .* first 1 planes"):
        generate(params, seed=1, threads=1)


@pytest.mark.timeout(30)
def test_a_target_pvr_where_packing_stalls_is_refused(capsys, tmp_path, no_generation):
    code, _, err = _cli(capsys, "generate", "--target-pvr", "0.01", "-o",
                        str(tmp_path / "s.nc"))
    assert code == 2
    _one_line_error(err, "target_pvr = 0.01", "stalls", "--force")


@pytest.mark.timeout(30)
@pytest.mark.parametrize("schedule", ["0:1e12", "0:1000000000000"])
def test_a_schedule_of_1e12_seeds_is_refused(capsys, tmp_path, no_generation, schedule):
    code, _, err = _cli(capsys, "generate", "--schedule", schedule, "-o",
                        str(tmp_path / "s.nc"))
    assert code == 2
    _one_line_error(err, "1,000,000,000,000 seeds", "cannot all be placed", "--force")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("shape", ["circle", "ellipse"])
def test_planes_that_stop_short_warn_once_for_the_stack(shape):
    import warnings

    from isa_data import PackingWarning, generate

    # Particles of at least 0.8 mm in a 10 mm disc cannot reach PVR 0.01: every plane stops.
    params = ISAParams(diameter=10, height=3, eps=0.5, r0=0.4, dr=0.4, target_pvr=0.01,
                       n_first=5, schedule=((0.0, 10),), shape=shape,
                       aspect_ratio=1.5 if shape == "ellipse" else 1.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = generate(params, seed=2, threads=1, force=True)
    packing = [w for w in caught if issubclass(w.category, PackingWarning)]
    n = ds.sizes["plane"]
    assert n > 1 and not ds.plane_reached_target.values.any()
    assert len(packing) == 1
    assert f"{n} of {n} planes stopped before the target" in str(packing[0].message)


@pytest.mark.timeout(60)
def test_force_runs_what_the_limits_refuse():
    from isa_data import PackingWarning, generate
    from isa_data.params import WorkLimitError

    params = ISAParams(diameter=10, height=3, eps=0.5, r0=0.4, dr=0.4, n_first=100)
    with pytest.raises(WorkLimitError, match="n_first = 100 seeds"):
        generate(params, seed=1, threads=1)
    with pytest.warns(PackingWarning):  # 100 seeds of 0.8 mm do not fit: planes stop short
        ds = generate(params, seed=1, threads=1, force=True)
    assert ds.sizes["particle"] > 0


@pytest.mark.timeout(90)
def test_a_forced_study_generates_its_members_with_force(tmp_path):
    import warnings

    from isa_data.study import load_study, open_study, run_study

    # The same refused parameters as above, as a study: --force must reach the members
    # (they used to be generated without it and fail with the refusal load_study lifted).
    path = tmp_path / "s.toml"
    path.write_text("[study]\nseed = 1\nrealizations = 2\noutput = 'out'\n"
                    "[fixed]\ndiameter = 10.0\nheight = 3.0\neps = 0.5\nr0 = 0.4\n"
                    "dr = 0.4\nn_first = 100\n")
    with pytest.raises(ValueError, match="n_first = 100 seeds"):
        load_study(path)
    study = load_study(path, force=True)
    assert study.force
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the planes stop short, as forced
        report = run_study(study, progress=False)
    assert [r.error for r in report.failed] == []
    assert len(report.results) == 2
    ds = open_study(study)
    assert ds.sizes["realization"] == 2
    assert np.all(np.isfinite(ds["air_voids"].values))


_MUS = [round(0.5 + 0.0001 * i, 4) for i in range(1000)]
_R0S = [round(0.001 + 0.00001 * i, 5) for i in range(1000)]
_HEIGHTS = [3.0 + 0.01 * i for i in range(1000)]


@pytest.mark.timeout(30)
@pytest.mark.parametrize("study, sweep", [
    ("realizations = 1000000000\n", ""),
    ("realizations = 1\n", f"[sweep]\nmu = {_MUS}\nr0 = {_R0S}\nheight = {_HEIGHTS}\n"),
])
def test_a_study_of_a_billion_members_is_refused_at_once(capsys, tmp_path, study, sweep):
    path = tmp_path / "s.toml"
    fixed = "[fixed]\ndiameter = 10.0\neps = 0.5\n" + ("" if sweep else "height = 3.0\n")
    path.write_text(f"[study]\nseed = 1\n{study}output = 'out'\n{fixed}{sweep}")
    code, _, err = _cli(capsys, "study", "status", str(path))
    assert code == 2
    _one_line_error(err, "1,000,000,000 members", "limit of 100,000", "--force")


@pytest.mark.timeout(60)
def test_force_accepts_a_large_study(tmp_path):
    from isa_data.study import load_study
    from isa_data.study.definition import MAX_MEMBERS

    path = tmp_path / "s.toml"
    path.write_text(f"[study]\nseed = 1\nrealizations = {MAX_MEMBERS + 1}\n"
                    "[fixed]\ndiameter = 10.0\nheight = 3.0\neps = 0.5\n")
    with pytest.raises(ValueError, match="limit of 100,000"):
        load_study(path)
    assert load_study(path, force=True).size == MAX_MEMBERS + 1


@pytest.mark.timeout(30)
def test_a_study_sweep_point_of_absurd_work_is_refused_at_load(tmp_path):
    from isa_data.study import load_study

    path = tmp_path / "s.toml"
    path.write_text("[study]\nseed = 1\nrealizations = 1\n[fixed]\ndiameter = 10.0\n"
                    "height = 3.0\neps = 0.5\n[sweep]\nmu = [0.8, 0.999999999999]\n")
    with pytest.raises(ValueError, match=r"mu = 0\.999999999999.*planes"):
        load_study(path)


def _tiny_sample(path):
    from isa_data import save
    from isa_data.schema import voxel_dataset

    c = np.arange(8) * 0.5
    void = np.zeros((8, 8, 8), bool)
    void[2:6, 2:6, 2:6] = True
    return save(voxel_dataset(void, np.ones_like(void), z=c, y=c, x=c), path)


@pytest.mark.timeout(30)
def test_smoothing_100000_times_is_refused_before_reading(capsys, tmp_path):
    sample = _tiny_sample(tmp_path / "s.nc")
    code, _, err = _cli(capsys, "mesh", str(sample), "-o", str(tmp_path / "m.stl"),
                        "--smooth", "100000")
    assert code == 2
    _one_line_error(err, "100,000 Taubin iterations", "limit of 1,000", "--force")
    assert not (tmp_path / "m.stl").exists()


@pytest.mark.timeout(60)
def test_smoothing_reports_progress_and_force_lifts_the_limit(tmp_path):
    from isa_data import open_sample
    from isa_data.mesh import export_mesh

    ds = open_sample(_tiny_sample(tmp_path / "s.nc"))
    calls = []
    export_mesh(ds, tmp_path / "m.stl", smooth=1001, force=True,
                progress=lambda *a: calls.append(a))
    assert calls[-1] == ("smoothing", 1001, 1001)
    assert 50 <= len(calls) <= 102  # about a hundred reports, not one per iteration
    assert [c[1] for c in calls] == sorted(c[1] for c in calls)


@pytest.mark.timeout(60)
def test_a_small_file_declaring_a_huge_field_is_refused_before_loading(tmp_path,
                                                                      monkeypatch):
    import netCDF4

    import isa_data.params
    from isa_data import open_sample
    from isa_data.io import SampleFileError

    # A few KB on disk, 2 x 0.75 GiB declared (chunks never written). The file
    # declared 2000^3 (15 GiB); a 200-slice one keeps the test harmless on old code.
    path = tmp_path / "forged.nc"
    with netCDF4.Dataset(path, "w") as nc:
        for d, n in (("z", 200), ("y", 2000), ("x", 2000)):
            nc.createDimension(d, n)
            nc.createVariable(d, "f8", (d,))[:] = np.arange(n) * 0.1
        for name in ("void", "mask"):
            nc.createVariable(name, "u1", ("z", "y", "x"), zlib=True,
                              chunksizes=(16, 256, 256))
        nc.isa_schema_version = 2
    assert path.stat().st_size < 100_000
    monkeypatch.setattr(isa_data.params, "_available_memory", lambda: 2**30)
    with pytest.raises(SampleFileError, match=r"declares variables of 1\.5 GiB .*200 x 2,000"):
        open_sample(path)
    assert open_sample(path, chunks={"z": 16}).sizes["z"] == 200  # lazily: allowed


# --------------------------------------------------------------------------- item 7


def _grey_stack(tmp_path, bad=None, where=(0, 20, 20)):
    grey = np.full((4, 32, 32), 200, np.float32)
    grey[:, 10:14, 10:14] = 20  # 64 void voxels of 4096
    if bad is not None:
        grey[where] = bad
    path = tmp_path / "grey.npy"
    np.save(path, grey)
    return path


@pytest.mark.timeout(60)
@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan])
@pytest.mark.parametrize("threshold", ["otsu", 100.0])
def test_non_finite_grey_values_are_refused_unless_told(tmp_path, bad, threshold):
    from isa_data import read_ct

    path = _grey_stack(tmp_path, bad)
    with pytest.raises(ValueError, match=r"1 non-finite grey values .* nonfinite="):
        read_ct(path, 0.1, threshold=threshold, roi="whole")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("nonfinite, voids", [("void", 65), ("matter", 64)])
def test_non_finite_grey_values_become_what_they_are_told(tmp_path, nonfinite, voids):
    from isa_data import read_ct

    # Before: one +inf put every other voxel in Otsu's first bin: the stack all void.
    path = _grey_stack(tmp_path, np.inf)
    ds = read_ct(path, 0.1, threshold="otsu", roi="whole", nonfinite=nonfinite)
    assert int(ds.void.sum()) == voids
    assert 20 <= ds.attrs["segmentation_threshold"] < 200
    assert ds.attrs["nonfinite_voxels"] == 1 and ds.attrs["nonfinite_as"] == nonfinite


@pytest.mark.timeout(60)
def test_ct_import_cli_takes_nonfinite(capsys, tmp_path):
    path = _grey_stack(tmp_path, np.nan)
    out = tmp_path / "s.nc"
    code, _, err = _cli(capsys, "ct", "import", str(path), "-o", str(out), "--voxel-size",
                        "0.1", "--threshold", "100", "--roi", "whole")
    assert code == 2
    _one_line_error(err, "non-finite", "--nonfinite")
    code, _, _ = _cli(capsys, "ct", "import", str(path), "-o", str(out), "--voxel-size",
                      "0.1", "--threshold", "100", "--roi", "whole", "--nonfinite", "void")
    assert code == 0 and out.is_file()


def _forged_tiff(tmp_path, samples: int):
    import struct

    import tifffile

    path = tmp_path / f"forged{samples}.tif"
    tifffile.imwrite(path, np.zeros((4, 4), np.uint8), description=None, metadata=None)
    with tifffile.TiffFile(path) as tif:
        offsets = {t.name: t.valueoffset for t in tif.pages[0].tags.values()}
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, offsets["ImageWidth"], 60000)
    struct.pack_into("<I", data, offsets["ImageLength"], 60000)
    struct.pack_into("<H", data, offsets["SamplesPerPixel"], samples)
    path.write_bytes(bytes(data))
    return path


@pytest.mark.timeout(60)
@pytest.mark.parametrize("samples", [1, 3])
def test_a_forged_tiff_header_is_reported_as_such(tmp_path, samples):
    from isa_data import read_ct

    # samples = 3 used to be reported as "a colour (RGB) TIFF"; 1 as a failed read.
    path = _forged_tiff(tmp_path, samples)
    with pytest.raises(ValueError, match=r"declares an image of 60,000 x 60,000.*"
                       r"holds only 16 bytes.*truncated or its header is wrong"):
        read_ct(path, 0.1, threshold="otsu", lazy=False)


def _one_slice_sample(tmp_path, nz=1):
    from isa_data import read_ct, save

    grey = np.full((nz, 32, 32), 200, np.uint8)
    grey[:, 8:24, 14:18] = 10  # a void crossing the slice
    np.save(tmp_path / "g.npy", grey)
    return save(read_ct(tmp_path / "g.npy", 0.1, threshold=100, roi="whole"),
                tmp_path / f"s{nz}.nc")


@pytest.mark.timeout(60)
def test_one_slice_says_z_measures_need_two_slices(tmp_path):
    import warnings

    from isa_data import analyse, open_sample

    ds = open_sample(_one_slice_sample(tmp_path))
    with pytest.warns(UserWarning, match="z measures need two"):
        out = analyse(ds, threads=1)
    assert np.isnan(float(out.delta.sel(axis="z")))
    assert np.isnan(float(out.delta_anisotropy.sel(anisotropy="z_xy")))
    assert np.isfinite(float(out.delta.sel(axis="x")))
    assert "z needs two" in out.percolates.attrs["z_measures"]
    # Two slices: nothing to say, delta z is measured.
    two = open_sample(_one_slice_sample(tmp_path, nz=2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out2 = analyse(two, threads=1)
    assert float(out2.delta.sel(axis="z")) > 0 and "z_measures" not in out2.percolates.attrs


@pytest.mark.timeout(60)
def test_one_slice_summary_shows_no_percolation_verdict(capsys, tmp_path):
    path = _one_slice_sample(tmp_path)
    with pytest.warns(UserWarning, match="z measures need two"):
        code, out, _ = _cli(capsys, "analyse", str(path))
    assert code == 0
    row = next(line for line in out.splitlines() if line.startswith("percolates"))
    assert "n/a" in row and "one slice" in row
    assert "-100.00%" not in out


# --------------------------------------------------------------------------- item 13


class _Log:
    """A stream that is not a terminal (a log file), keeping what was written."""

    def __init__(self):
        self.text = ""

    def write(self, s):
        self.text += s

    def flush(self):
        pass

    def isatty(self):
        return False


@pytest.mark.timeout(30)
def test_a_log_shows_the_end_of_every_stage():
    from isa_data.cli.progress import StageProgress

    log = _Log()
    p = StageProgress(log)
    for call in [("packing", 2, 77), ("packing", 10, 81), ("packing", 81, 81),
                 ("packing", 81, 81), ("sampling", 0, 1), ("sampling", 1, 1)]:
        p(*call)
    lines = [line.split("  (")[0] for line in log.text.splitlines()]
    assert lines == ["packing: 2/77", "packing: 81/81", "sampling: 0/1", "sampling: 1/1"]


@pytest.mark.timeout(60)
def test_packing_progress_starts_with_an_estimate_and_ends_complete(small_params):
    from isa_data import generate

    calls = []
    ds = generate(small_params, seed=1, threads=2, progress=lambda *a: calls.append(a))
    packing = [c for c in calls if c[0] == "packing"]
    n = ds.sizes["plane"]
    assert n > 10
    first, last = packing[0], packing[-1]
    assert first[1] == 2 and first[2] > 2 * first[1]  # not "2/2" for a stack of n planes
    assert last == ("packing", n, n)
    assert calls[-1] == ("sampling", 1, 1)


@pytest.mark.timeout(120)
def test_study_member_does_not_say_calibrating_on_a_cache_hit(capsys, tmp_path, monkeypatch):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "study"))
    from standin import standin_member

    import isa_data.study.runner as runner

    monkeypatch.setattr(runner, "default_member_fn", standin_member)
    monkeypatch.setattr(runner, "measure_air_voids",
                        lambda p, s: runner._measure_with(standin_member, p, s))
    path = tmp_path / "s.toml"
    path.write_text('[study]\nseed = 1\nrealizations = 1\noutput = "out"\n'
                    '[fixed]\ndiameter = 10.0\nheight = 3.0\neps = 0.5\n'
                    '[sweep]\nair_voids = [0.15]\n[calibration]\ntolerance = 0.02\n')
    code, _, err = _cli(capsys, "study", "run", str(path), "--scheduler", "synchronous")
    assert code == 0 and "calibrating target_pvr" in err
    code, _, err = _cli(capsys, "study", "member", str(path), "--index", "0,0", "-o",
                        str(tmp_path / "m.nc"))
    assert code == 0
    assert "calibrating" not in err and "calibration (cached) of target_pvr" in err


@pytest.mark.timeout(60)
def test_the_readme_cn_histogram_plot_keeps_its_labels_inside_the_figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from isa_data import analyse
    from isa_data.schema import voxel_dataset

    c = np.arange(8) * 0.5
    void = np.zeros((8, 8, 8), bool)
    void[2:6, 2:6, 2:6] = True
    ds = analyse(voxel_dataset(void, np.ones_like(void), z=c, y=c, x=c), threads=1)
    fig = plt.figure()  # matplotlib's default size, as in the README
    try:
        ds.cn_histogram.plot()  # the README's line
        ax = fig.axes[0]
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        for label in (ax.xaxis.label, ax.yaxis.label):
            box = label.get_window_extent(renderer)
            assert box.x0 >= 0 and box.y0 >= 0, (label.get_text(), box)
            assert box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1, (label.get_text(), box)
            assert "\n" not in label.get_text()
    finally:
        plt.close(fig)


@pytest.fixture(scope="module")
def standin_study(tmp_path_factory):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "study"))
    from standin import standin_member

    from isa_data.study import aggregate, load_study, open_study, run_study

    path = tmp_path_factory.mktemp("figs") / "s.toml"
    path.write_text('[study]\nseed = 9\nrealizations = 3\noutput = "o"\n'
                    "[fixed]\ndiameter = 12.0\nheight = 4.0\neps = 0.4\n"
                    "[sweep]\ntarget_pvr = [0.2, 0.35, 0.5]\n")
    run_study(path, member_fn=standin_member, progress=False)
    s = load_study(path)
    ds = open_study(s)
    return s, ds.compute(), aggregate(ds).compute()


def _texts(fig):
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out.append(ax.get_title())
        legend = ax.get_legend()
        if legend is not None:
            out.extend(t.get_text() for t in legend.get_texts())
    return "\n".join(out)


@pytest.mark.timeout(120)
def test_fig05_says_how_many_levels_it_shows(standin_study):
    import matplotlib.pyplot as plt

    from isa_data.study import figures as F

    fig = F.fig_cn_histogram(*standin_study[1:], standin_study[0])
    try:
        assert "2 of the 3 levels shown" in _texts(fig)
    finally:
        plt.close(fig)


@pytest.mark.timeout(120)
def test_fig07_names_the_member_by_its_level(standin_study):
    import matplotlib.pyplot as plt

    from isa_data.study import figures as F

    fig = F.fig_void_channels(*standin_study[1:], standin_study[0])
    try:
        text = _texts(fig)
        assert "target_pvr = " in text and "realization 0" in text
        assert "member 1,0" not in text and "member 2,0" not in text
    finally:
        plt.close(fig)


@pytest.mark.timeout(120)
def test_fig13_shows_the_quality_of_its_power_law(standin_study):
    import re

    import matplotlib.pyplot as plt

    from isa_data.study import figures as F

    s, ds, agg = standin_study
    fig = F.fig_matter_distance(ds, agg, s)
    try:
        text = _texts(fig)
        r2 = [float(v) for v in re.findall(r"R² = (-?[\d.]+)", text)]
        assert len(r2) == 2 and all(v <= 1 for v in r2)
        # R^2 of a least-squares line is the squared correlation (log-log, members).
        x = np.log(100 * ds["air_voids"].values.ravel())
        y = np.log(ds["matter_distance_mean"].values.ravel())
        assert r2[0] == pytest.approx(np.corrcoef(x, y)[0, 1] ** 2, abs=6e-4)
        assert len(re.findall(r"level means up to \d+ % off", text)) == 2
    finally:
        plt.close(fig)


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    ("kw", "words"),
    [
        (dict(aspect_ratio=2.0), "aspect_ratio = 2.0 would be ignored"),
        (dict(orientation=30.0, orientation_spread=5.0), "orientation = 30.0"),
        (dict(third_axis="major"), "third_axis = 'major'"),
        (dict(target_void_ratio=0.4), "target_void_ratio = 0.4 would be ignored"),
        (dict(packing="direct3d", stacking_rule="resting"), "no planes to stack"),
    ],
)
def test_a_parameter_the_packing_would_ignore_is_refused(kw, words):
    """--aspect-ratio 2 without --shape ellipse used to give spheres without a word."""
    with pytest.raises(ValueError, match=words):
        ISAParams(**kw)


def test_the_same_fields_are_taken_where_they_apply():
    assert ISAParams(shape="ellipse", aspect_ratio=2.0, orientation=30.0).aspect_ratio == 2.0
    assert ISAParams(packing="direct3d", target_void_ratio=0.4).target_void_ratio == 0.4
