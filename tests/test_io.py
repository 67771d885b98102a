"""NetCDF storage: lossless, compressed, chunked by z slabs, atomic; clear refusals."""

from __future__ import annotations

import os
import re

import netCDF4
import numpy as np
import pytest
from damage import flip_in_compressed_chunk

from isa_data import SampleFileError, generate, open_sample, save
from isa_data.io import atomic_path


@pytest.fixture(scope="module")
def sample(small_params):
    return generate(small_params, seed=2)


def test_round_trip_is_lossless(sample, tmp_path):
    path = save(sample, tmp_path / "s.nc")
    back = open_sample(path)
    assert back.identical(sample)
    assert back.void.dtype == bool and back.mask.dtype == bool
    assert back.plane_reached_target.dtype == bool
    np.testing.assert_array_equal(back.x.values, sample.x.values)


def test_compressed_and_chunked_by_z(sample, tmp_path):
    path = save(sample, tmp_path / "s.nc")
    with netCDF4.Dataset(path) as nc:
        void = nc.variables["void"]
        assert void.filters()["zlib"]
        chunks = void.chunking()
        assert chunks[1:] == [sample.sizes["y"], sample.sizes["x"]]
    assert path.stat().st_size < 0.8 * sample.nbytes


def test_lazy_open(sample, tmp_path):
    path = save(sample, tmp_path / "s.nc")
    lazy = open_sample(path, chunks={})
    assert lazy.void.chunks is not None
    assert bool((lazy.void == sample.void).all())
    lazy.close()


def test_write_is_atomic(sample, tmp_path):
    target = tmp_path / "s.nc"
    save(sample, target)
    before = target.read_bytes()
    bad = sample.copy()
    bad.attrs["oops"] = object()
    with pytest.raises(ValueError, match="attribute 'oops'"):
        save(bad, target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["s.nc"]  # no temporary left behind


def test_atomic_path_cleans_up_on_error(tmp_path):
    target = tmp_path / "x.bin"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []


def test_refuses_non_isa_truncated_newer_missing(sample, tmp_path):
    plain = tmp_path / "plain.nc"
    sample.drop_attrs().to_netcdf(plain)
    with pytest.raises(SampleFileError, match="not an isa-data one"):
        open_sample(plain)
    good = save(sample, tmp_path / "good.nc")
    cut = tmp_path / "cut.nc"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(SampleFileError, match="truncated"):
        open_sample(cut)
    save(sample, tmp_path / "new.nc")
    with netCDF4.Dataset(tmp_path / "new.nc", "a") as nc:  # as a future isa-data would
        nc.setncattr("isa_schema_version", 99)
    with pytest.raises(SampleFileError, match="newer than"):
        open_sample(tmp_path / "new.nc")
    (tmp_path / "text.nc").write_text("hello")
    with pytest.raises(SampleFileError, match="cannot be read as NetCDF4"):
        open_sample(tmp_path / "text.nc")
    with pytest.raises(FileNotFoundError, match="no such sample file"):
        open_sample(tmp_path / "missing.nc")


def test_save_refuses_foreign_datasets(sample, tmp_path):
    with pytest.raises(ValueError, match="not an isa-data Dataset"):
        save(sample.drop_attrs(), tmp_path / "x.nc")
    with pytest.raises(ValueError, match="complevel = 0"):
        save(sample, tmp_path / "x.nc", complevel=0)
    assert not (tmp_path / "x.nc").exists()


def test_small_variables_are_stored_plainly(tmp_path, small_params):
    from isa_data import analyse

    ds = analyse(generate(small_params, seed=3))
    path = save(ds, tmp_path / "a.nc")
    with netCDF4.Dataset(path) as nc:
        profile = nc.variables["air_voids_profile"]
        assert profile.chunking() == "contiguous" and not profile.filters()["zlib"]
        assert nc.variables["void"].filters()["zlib"]  # voxel fields always compressed
    assert open_sample(path).identical(ds)


def test_mask_equal_in_every_slice_is_stored_once(sample, tmp_path):
    path = save(sample, tmp_path / "s.nc")
    with netCDF4.Dataset(path) as nc:
        assert nc.variables["mask"].dimensions == ("y", "x")
    back = open_sample(path)
    assert back.identical(sample) and back.mask.dims == ("z", "y", "x")
    assert back.mask.values.flags.writeable
    lazy = open_sample(path, chunks={})
    assert lazy.mask.chunks is not None and bool((lazy.mask == sample.mask).all())
    lazy.close()
    # A mask that changes along z (a tilted core's ROI) is stored whole.
    varying = sample.copy(deep=True)
    varying["mask"][0, 0, 0] = not bool(varying["mask"][0, 0, 0])
    path = save(varying, tmp_path / "v.nc")
    with netCDF4.Dataset(path) as nc:
        assert nc.variables["mask"].dimensions == ("z", "y", "x")
    assert open_sample(path).identical(varying)


def _open_fds_on(path) -> int:
    import os

    fd_dir = "/proc/self/fd"
    return sum(os.path.realpath(os.path.join(fd_dir, f)) == str(path.resolve())
               for f in os.listdir(fd_dir))


@pytest.mark.filterwarnings("ignore:The specified chunks separate the stored chunks")
def test_lazy_open_keeps_chunks_and_closes(sample, tmp_path):
    path = save(sample, tmp_path / "s.nc")
    lazy = open_sample(path, chunks={"z": 4})
    assert lazy.mask.chunks == lazy.void.chunks  # the expanded mask follows the field
    assert lazy.chunks["z"][0] == 4
    assert bool((lazy.mask == sample.mask).all())
    if os.path.isdir("/proc/self/fd"):
        assert _open_fds_on(path) >= 1
        lazy.close()
        assert _open_fds_on(path) == 0
    else:
        lazy.close()


def test_empty_variables_are_saved(sample, tmp_path):
    ds = sample.assign(void_volume=(("void_label",), np.zeros(0), {"units": "mm3"}))
    path = save(ds, tmp_path / "e.nc")
    assert open_sample(path).identical(ds)


def test_version_1_files_still_open(sample, tmp_path):
    """Before version 2 the mask was always stored whole."""
    old = sample.copy()
    old.attrs["isa_schema_version"] = 1
    old.to_netcdf(tmp_path / "v1.nc", engine="netcdf4")
    with netCDF4.Dataset(tmp_path / "v1.nc") as nc:
        assert nc.variables["mask"].dimensions == ("z", "y", "x")
    back = open_sample(tmp_path / "v1.nc")
    assert back.identical(old)
    save(back, tmp_path / "v2.nc")  # rewritten in this version's layout
    assert open_sample(tmp_path / "v2.nc").attrs["isa_schema_version"] == 2


def test_temporaries_are_named_and_owned(tmp_path):
    from isa_data.io import _host_id, is_leftover, owned_temporary, temporary_path

    target = tmp_path / "s.nc"
    tmp = temporary_path(target)
    stem, host, pid = owned_temporary(tmp)
    assert (stem, host, pid) == ("s.nc", _host_id(), os.getpid())
    assert tmp.parent == tmp_path and tmp.name.startswith(".s.nc.isa-data-")
    assert not is_leftover(tmp)  # this process is alive
    dead = tmp.name.replace(f"-{os.getpid()}-", "-999999999-")
    assert is_leftover(tmp_path / dead)
    other_host = dead.replace(f"-{_host_id()}-", "-00000000-" if _host_id() != "00000000"
                              else "-11111111-")
    assert not is_leftover(tmp_path / other_host)  # its owner may live on another machine
    for foreign in (".s.nc.tmp", ".s.nc.0123456789ab.tmp", ".thesis.tex.tmp", "s.nc"):
        assert owned_temporary(tmp_path / foreign) is None


def test_a_long_file_name_gets_a_legal_temporary(sample, tmp_path):
    """A target name near the 255-byte limit: the temporary's name must be legal too."""
    from isa_data.io import clean_leftovers, temporary_path

    target = tmp_path / ("n" * 240 + ".nc")
    save(sample, target)
    assert [p.name for p in tmp_path.iterdir()] == [target.name]
    # Its leftovers are found again by the shortened stem.
    dead = temporary_path(target).name.replace(f"-{os.getpid()}-", "-999999999-")
    (tmp_path / dead).write_bytes(b"")
    assert clean_leftovers(target) == [tmp_path / dead]


def test_completion_stamp_of_in_memory_and_dask_backed_saves(sample, tmp_path):
    """The stamp's checksums are those a reader computes, whether they came from memory
    or (dask-backed variables) from the file itself; the stamp never reaches a Dataset."""
    import json

    from isa_data.io import COMPLETION_STAMP, verify_sample

    first = save(sample, tmp_path / "a.nc")
    lazy = open_sample(first, chunks={})  # dask-backed, in the stored chunks
    assert lazy.void.chunks is not None and COMPLETION_STAMP not in lazy.attrs
    second = save(lazy, tmp_path / "b.nc")
    lazy.close()
    for path in (first, second):
        verify_sample(path)
        back = open_sample(path)  # checks every checksum
        assert back.identical(sample) and COMPLETION_STAMP not in back.attrs
    with netCDF4.Dataset(first) as a, netCDF4.Dataset(second) as b:
        stamps = [json.loads(f.getncattr(COMPLETION_STAMP))["variables"] for f in (a, b)]
        assert [set(st) for st in stamps] == [set(a.variables), set(b.variables)]
    # The same values give the same checksum from memory (first) and from the file
    # (second; a lazy mask is stored whole, so its entry differs by design).
    assert {n: v for n, v in stamps[0].items() if n != "mask"} == {
        n: v for n, v in stamps[1].items() if n != "mask"}


def test_leftovers_of_odd_names_are_found(tmp_path):
    from isa_data.io import clean_leftovers, temporary_path

    for name in ("a b.nc", "line\nbreak.nc", "ünï.nc", ".hidden.nc", "x.isa-data-1.nc"):
        target = tmp_path / name
        dead = temporary_path(target).name.replace(f"-{os.getpid()}-", "-999999999-")
        (tmp_path / dead).write_bytes(b"")
        assert clean_leftovers(target) == [tmp_path / dead], name
    assert list(tmp_path.iterdir()) == []


def _damage_first_void_chunk(sample, path) -> None:
    """Flip 16 bytes in the middle of the void's first compressed chunk."""
    with netCDF4.Dataset(path) as nc:
        step = nc.variables["void"].chunking()[0]
    flip_in_compressed_chunk(path, sample.void.values[:step], 16)


@pytest.mark.filterwarnings("ignore:The specified chunks separate the stored chunks")
@pytest.mark.parametrize("chunks", [{}, {"z": 4}])
def test_lazy_open_checks_the_values_too(sample, tmp_path, chunks):
    """Opened lazily, a file whose values differ from its stamp is refused as it is
    eagerly: changed values (a table, a field) and a compressed chunk that cannot be
    read, each in one line naming the file; the refused file is closed."""
    path = save(sample, tmp_path / "s.nc")
    good = path.read_bytes()
    for name in ("air_voids", "void"):
        path.write_bytes(good)
        with netCDF4.Dataset(path, "a") as nc:
            var = nc.variables[name]
            if name == "void":
                var[3, 0, 0] = not var[3, 0, 0]
            else:
                var[...] = 0.123456789
        with pytest.raises(SampleFileError, match=rf"{path}.*'{name}' differ.*checksum"):
            open_sample(path, chunks=chunks)
        if os.path.isdir("/proc/self/fd"):
            assert _open_fds_on(path) == 0
    path.write_bytes(good)
    _damage_first_void_chunk(sample, path)
    with pytest.raises(SampleFileError, match=rf"{path} is damaged: .*'void' cannot be read"):
        open_sample(path, chunks=chunks)
    path.write_bytes(good)
    lazy = open_sample(path, chunks=chunks)  # the intact file still opens lazily
    assert lazy.void.chunks is not None and bool((lazy.void == sample.void).all())
    lazy.close()


def test_a_damaged_chunk_read_eagerly_is_named_by_its_variable(sample, tmp_path):
    """netCDF-C says only "HDF error": the eager open says which variable cannot be
    read, as the lazy open does (it said "damaged (truncated?)", naming none)."""
    path = save(sample, tmp_path / "s.nc")
    _damage_first_void_chunk(sample, path)
    with pytest.raises(SampleFileError) as info:
        open_sample(path)
    assert str(info.value) == (f"{path} is damaged: the values of 'void' cannot be read "
                               "(NetCDF: HDF error)")
    if os.path.isdir("/proc/self/fd"):
        assert _open_fds_on(path) == 0


def _failing_write(monkeypatch, free_bytes: int, permission: bool = False) -> None:
    """Make netCDF-C fail mid-write as it does on a full disk ("NetCDF: HDF error", or
    with ``permission`` "Permission denied" on the temporary; half a file left), on a
    file system with ``free_bytes`` left."""
    import errno

    import xarray as xr

    def to_netcdf(self, path, *args, **kwargs):
        with open(path, "wb") as fh:
            fh.write(b"\x89HDF\r\n\x1a\n" + bytes(1000))
        if permission:
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        raise RuntimeError("NetCDF: HDF error")

    real = os.statvfs

    def statvfs(path):
        fs = real(path)
        fields = list(fs)
        fields[4] = fields[5] = free_bytes // fs.f_bsize  # f_bfree, f_bavail
        return os.statvfs_result(fields)

    monkeypatch.setattr(xr.Dataset, "to_netcdf", to_netcdf)
    monkeypatch.setattr(os, "statvfs", statvfs)


@pytest.mark.parametrize(("free_bytes", "cause"), [(0, "No space left"),
                                                   (2**30, "could not be written: NetCDF")])
def test_a_failed_write_names_the_target_and_the_cause(sample, tmp_path, monkeypatch,
                                                       free_bytes, cause):
    import errno

    target = tmp_path / "s.nc"
    save(sample, target)
    before = target.read_bytes()
    _failing_write(monkeypatch, free_bytes)
    with pytest.raises(OSError, match=cause) as info:
        save(sample, target)
    assert not isinstance(info.value, RuntimeError)
    assert str(target) in str(info.value) and ".tmp" not in str(info.value)
    assert info.value.errno == (errno.ENOSPC if free_bytes == 0 else None)
    assert target.read_bytes() == before  # the old file is untouched
    assert [p.name for p in tmp_path.iterdir()] == ["s.nc"]  # and no temporary is left


def test_a_write_failing_with_less_room_than_the_dataset_says_the_disk_is_probably_full(
        sample, tmp_path, monkeypatch):
    import errno

    from isa_data import io
    from isa_data.cli._output import os_error_line

    # Room for more than a few chunks (here 1 KiB) but less than the Dataset before
    # compression: netCDF-C's "Permission denied" on the temporary is put down to the disk.
    monkeypatch.setattr(io, "_FULL_BYTES", 1024)
    target = tmp_path / "s.nc"
    _failing_write(monkeypatch, 64 * 1024, permission=True)
    with pytest.raises(OSError) as info:
        save(sample, target)
    exc = info.value
    assert exc.errno == errno.ENOSPC and exc.filename == str(target)
    assert re.search(r"the disk is probably full: [\d.]+ KiB free in .*, less than the "
                     r"[\d.]+ KiB the Dataset takes before compression \(free some space or "
                     r"write elsewhere\); writing failed with PermissionError: Permission "
                     r"denied$", exc.strerror), exc.strerror
    assert ".tmp" not in str(exc) and list(tmp_path.iterdir()) == []
    # The CLI keeps that wording, where a plain full disk gets the hint.
    assert os_error_line(exc) == f"{str(target)!r}: {exc.strerror}"
    plain = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(target))
    assert os_error_line(plain).endswith("the disk is full; free some space or write elsewhere")
    # With more room than the Dataset takes, the writer's error stays what it was.
    _failing_write(monkeypatch, 2**30, permission=True)
    with pytest.raises(OSError) as info:
        save(sample, target)
    assert info.value.errno == errno.EACCES and info.value.filename == str(target)


def test_generate_onto_a_full_disk_is_one_line(small_params, tmp_path, monkeypatch, capsys):
    from isa_data.cli import main

    _failing_write(monkeypatch, 0)
    out = tmp_path / "g.nc"
    p = small_params
    assert main(["generate", "--diameter", str(p.diameter), "--height", str(p.height),
                 "--eps", str(p.eps), "--quiet", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"isa-data generate: error: {str(out)!r}: the disk is full; free some " \
                  "space or write elsewhere\n"
    assert list(tmp_path.iterdir()) == []
