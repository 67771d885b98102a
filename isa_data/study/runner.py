"""Running a study: the missing members, on dask, each written atomically to its own file.

Layout of a study's output folder::

    study.json                  the definition the folder belongs to (checked on every run)
    calibration.json            cached target_pvr calibrations (see calibrate.py)
    members/m-0-2_r07.nc        one NetCDF per member, named by sweep position + realization
    members/m-0-2_r07.failed.json  the error of a member that failed (removed once it succeeds)

A member file exists only once complete (written to a hidden temporary file, stamped as
complete last, and renamed; a member counts as done only if its file opens and carries
that stamp, so a truncated or empty file is reported as corrupt and regenerated),
so a run killed at any moment leaves complete members and, at worst, hidden temporaries
named ``.<file>.isa-data-<host>-<pid>-<random>.tmp``, which the next run deletes; it
deletes nothing else. A folder holding files that are not a study's is refused unless
``allow_foreign_files`` is given. Because every member's random stream depends
only on the root seed and its index, the next run computes the remaining members exactly
as an uninterrupted run would have. One run at a time may use a folder (a lock file
enforces it).

Schedulers: ``"threads"`` (default) and ``"processes"`` run on this machine with
``workers`` workers; ``"synchronous"`` runs one member after another in this process
(debugging); ``"tcp://HOST:PORT"`` submits to an existing dask.distributed scheduler.
Inside workers the generator runs with ``threads=1`` so that workers x threads does not
exceed the cores.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import json
import os
import re
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..io import (
    SampleFileError,
    _host_id,
    _process_alive,
    atomic_path,
    is_leftover,
    open_sample,
    owned_temporary,
    save,
    verify_sample,
)
from ..params import ISAParams
from .calibrate import Calibration, calibrate, is_cached, measure_air_voids
from .definition import AIR_VOIDS, Member, Study, load_study
from .scheduler import check_scheduler
from .seeds import member_seed, seed_attrs

__all__ = [
    "MemberResult",
    "RunReport",
    "StudyStatus",
    "compute_member",
    "default_member_fn",
    "member_params",
    "run_study",
    "study_member_fn",
    "study_status",
    "write_member",
]

#: ``member_fn(params, seed, threads) -> Dataset``: one member's sample, analysed.
MemberFn = Callable[[ISAParams, np.random.SeedSequence, int | None], xr.Dataset]

_LOCAL_SCHEDULERS = ("threads", "processes", "synchronous")
#: zlib level of member files: level 4 spent about 0.9 s a member on the default grid
#: (a third of the member's compute) for files only about 25 % smaller than level 1.
MEMBER_COMPLEVEL = 1


# ---------------------------------------------------------------------- the member pipeline
def default_member_fn(
    params: ISAParams,
    seed: np.random.SeedSequence,
    threads: int | None = None,
    *,
    analysis: Mapping[str, Any] | None = None,
    force: bool = False,
) -> xr.Dataset:
    """Generate one sample and analyse it (with the study's ``[analysis]`` options):
    the product's member pipeline. ``force`` lifts the generator's work limits."""
    from ..analysis import analyse
    from ..generator.generate import generate

    return analyse(generate(params, seed, threads=threads, force=force), threads=threads,
                   **dict(analysis or {}))


def study_member_fn(study: Study) -> MemberFn:
    """The default member pipeline with the study's analysis options and its ``force``
    (picklable)."""
    options: dict[str, Any] = {}
    if study.analysis:
        options["analysis"] = dict(study.analysis)
    if study.force:
        options["force"] = True
    return functools.partial(default_member_fn, **options) if options else default_member_fn


def _is_particle_variable(name: str, var: xr.Variable) -> bool:
    return name.startswith(("particle_", "plane_")) or any(
        d in ("particle", "plane") for d in var.dims
    )


def _trim(ds: xr.Dataset, *, keep_particles: bool, keep_voxels: bool) -> xr.Dataset:
    drop = []
    if not keep_particles:
        drop += [n for n, v in ds.variables.items() if _is_particle_variable(str(n), v)]
    if not keep_voxels:
        drop += [n for n in ("void", "mask") if n in ds.variables]
    ds = ds.drop_vars(drop)
    # Dimension coordinates left without any variable (e.g. particle) go too.
    used = {d for v in ds.data_vars.values() for d in v.dims}
    orphans = [c for c in ds.coords if c in ds.dims and c not in used and c not in ("z", "y", "x")]
    return ds.drop_vars(orphans)


@dataclass(frozen=True)
class MemberTask:
    """Everything a worker needs for one member (picklable)."""

    name: str
    index: tuple[int, ...]
    params_json: str
    root_seed: int
    seed_key: tuple[int, ...]
    path: str
    failure_path: str
    attrs: dict[str, Any]
    keep_particles: bool
    keep_voxels: bool
    threads: int | None
    member_fn: MemberFn = default_member_fn


@dataclass(frozen=True)
class MemberResult:
    """Outcome of one member: error text if it failed; seconds in the member function."""

    name: str
    index: tuple[int, ...]
    error: str | None
    compute_seconds: float
    total_seconds: float
    #: Whether the failure record (``.failed.json``) of a failed member was written.
    recorded: bool = True

    @property
    def ok(self) -> bool:
        return self.error is None


def _member_dataset(task: MemberTask) -> tuple[xr.Dataset, float]:
    """The member pipeline, the one copy of it: the member's Dataset exactly as the study
    stores it, and the seconds spent in the member function (generation + analysis)."""
    params = ISAParams.from_json(task.params_json)
    seed = member_seed(task.root_seed, task.seed_key)
    t0 = time.perf_counter()
    ds = task.member_fn(params, seed, task.threads)
    compute = time.perf_counter() - t0
    ds = _trim(ds, keep_particles=task.keep_particles, keep_voxels=task.keep_voxels)
    ds.attrs.update(task.attrs)
    ds.attrs.update(seed_attrs(seed))
    return ds, compute


def compute_member(task: MemberTask) -> xr.Dataset:
    """The member's Dataset exactly as the study stores it (no file written)."""
    return _member_dataset(task)[0]


def write_member(task: MemberTask, path: str | os.PathLike[str] | None = None) -> float:
    """Compute the member and write it (atomically) to ``path``, default its place in
    the study; ``study run`` and ``study member`` both go through here, so that a member
    regenerated alone is the file the run wrote. Returns the seconds spent in the member
    function."""
    ds, compute = _member_dataset(task)
    target = task.path if path is None else path
    save(ds, target, complevel=MEMBER_COMPLEVEL)  # its OSError says why (a full disk too)
    return compute


def run_member_task(task: MemberTask) -> MemberResult:
    """Compute, analyse and write one member; any error is recorded, never raised."""
    start = time.perf_counter()
    try:
        compute = write_member(task)
    except Exception as exc:  # one member's failure must not stop the others
        message = f"{type(exc).__name__}: {exc}"
        record = {
            "member": task.name,
            "index": list(task.index),
            "error": message,
            "traceback": traceback.format_exc(),
        }
        try:
            with atomic_path(task.failure_path) as tmp:
                tmp.write_text(json.dumps(record, indent=1))
            recorded = True
        except OSError:  # a full disk takes the record too: the run's report says so
            recorded = False
        return MemberResult(task.name, task.index, message, 0.0, time.perf_counter() - start,
                            recorded)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(task.failure_path)
    return MemberResult(task.name, task.index, None, compute, time.perf_counter() - start)


# ---------------------------------------------------------------------- parameters
def _measure_with(member_fn: MemberFn, params: ISAParams, seed: np.random.SeedSequence) -> float:
    from .calibrate import _air_voids_of

    return _air_voids_of(member_fn(params, seed, 1))


def member_params(
    study: Study,
    members: Sequence[Member] | None = None,
    *,
    member_fn: MemberFn | None = None,
    map_fn: Callable[..., list[Any]] | None = None,
    log: Callable[[str], None] | None = None,
    write_cache: bool = True,
) -> tuple[dict[tuple[int, ...], ISAParams], list[Calibration]]:
    """ISAParams of each member, calibrating ``air_voids`` into ``target_pvr`` if asked.

    Calibrations are cached in the study's ``calibration.json``, so this is cheap once
    done. A cached calibration is used as it is, even one that did not reach every
    level: members already written used it, and one of a level regenerated later (after
    a kill, or by ``study member``) must get the same ``target_pvr``. Each calibration
    covers every level of the study, whichever ``members`` are asked for, so that it does
    not depend on which members a run still had to do. ``write_cache=False`` reads the
    cache only (``study member``: it does not hold the study's lock).
    """
    members = list(study.members()) if members is None else list(members)
    if member_fn is None or member_fn is default_member_fn:
        measure: Callable[..., float] = measure_air_voids
        if study.force:
            measure = functools.partial(measure_air_voids, force=True)
    else:
        measure = functools.partial(_measure_with, member_fn)
    def uncalibrated(base: Mapping[str, Any]) -> str:
        return ISAParams.from_dict({k: v for k, v in base.items() if k != AIR_VOIDS}).to_json()

    # Every level of each parameter set, from the whole study (one member per point).
    all_levels: dict[str, set[float]] = {}
    if study.calibrated:
        for m in study.members():
            if m.realization == 0:
                base = study.base_params(m)
                all_levels.setdefault(uncalibrated(base), set()).add(float(base[AIR_VOIDS]))
    groups: dict[str, list[Member]] = {}
    out: dict[tuple[int, ...], ISAParams] = {}
    for m in members:
        base = study.base_params(m)
        if AIR_VOIDS in base:
            groups.setdefault(uncalibrated(base), []).append(m)
        else:
            out[m.index] = ISAParams.from_dict(base)
    calibrations = []
    for params_json, group in groups.items():
        params = ISAParams.from_json(params_json)
        levels = sorted(all_levels[params_json])
        cached = is_cached(levels, params, realizations=study.calibration.realizations,
                           tolerance=study.calibration.tolerance, seed=study.seed,
                           cache=study.calibration_path, keep_cached=True)
        if log is not None:
            verb = "calibration (cached) of" if cached else "calibrating"
            unsaved = "" if cached or write_cache else (
                " (not saved: 'isa-data study run' saves the study's calibration)")
            log(f"{verb} target_pvr for air voids {', '.join(f'{a:.1%}' for a in levels)}"
                f"{unsaved}")
        cal = calibrate(
            levels,
            params,
            realizations=study.calibration.realizations,
            tolerance=study.calibration.tolerance,
            max_rounds=study.calibration.max_rounds,
            seed=study.seed,
            cache=study.calibration_path,
            measure=measure,
            map_fn=map_fn,
            keep_cached=True,
            write_cache=write_cache,
        )
        if not cal.converged and log is not None:
            for text in cal.shortfalls():
                log(f"warning: calibration not within tolerance for {text}")
            if cached:
                log(f"warning: the calibration in {study.calibration_path} did not reach "
                    "every level and is used as it is, so that the members of a level share "
                    "one target_pvr; to calibrate again, delete it and the members written "
                    "with it, or raise [calibration] max_rounds or realizations and run "
                    "into a new output folder")
        calibrations.append(cal)
        for m in group:
            out[m.index] = params.replace(target_pvr=cal.target_for(study.requested_air_voids(m)))
    return out, calibrations


def member_task(
    study: Study,
    member: Member,
    params: ISAParams,
    *,
    member_fn: MemberFn | None = None,
    threads: int | None = 1,
) -> MemberTask:
    """The task that computes and writes ``member`` with ``params``."""
    attrs: dict[str, Any] = {
        "study_name": study.name,
        "study_member": member.name,
        "study_index": np.asarray(member.index, dtype=np.int64),
        "study_dims": json.dumps(list(study.dims)),
        "study_values": json.dumps(dict(member.values)),
        "study_root_seed": int(study.seed),
    }
    requested = study.requested_air_voids(member)
    if requested is not None:
        attrs["study_air_voids_requested"] = float(requested)
    return MemberTask(
        name=member.name,
        index=member.index,
        params_json=params.to_json(),
        root_seed=study.seed,
        seed_key=study.seed_key(member),
        path=str(study.member_path(member)),
        failure_path=str(study.failure_path(member)),
        attrs=attrs,
        keep_particles=study.keep_particles,
        keep_voxels=study.keep_voxels,
        threads=threads,
        member_fn=member_fn or study_member_fn(study),
    )


# ---------------------------------------------------------------------- status
@dataclass
class StudyStatus:
    """Which members of a study are done, missing, failed (with their errors) or corrupt
    (a member file that is not complete: truncated, empty, without its completion stamp;
    with what is wrong). ``study run`` regenerates the corrupt ones."""

    study: Study
    done: list[Member] = field(default_factory=list)
    missing: list[Member] = field(default_factory=list)
    failed: list[tuple[Member, str]] = field(default_factory=list)
    corrupt: list[tuple[Member, str]] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return not self.missing and not self.failed and not self.corrupt

    def summary(self) -> str:
        s = self.study
        corrupt = f", {len(self.corrupt)} corrupt" if self.corrupt else ""
        lines = [
            f"study {s.name!r}: {len(self.done)} done, {len(self.missing)} missing, "
            f"{len(self.failed)} failed{corrupt} of {s.size} members "
            f"({' x '.join(f'{d} {n}' for d, n in zip(s.dims, s.shape, strict=True))})",
            f"output: {s.output}",
        ]
        for m, err in self.failed:
            lines.append(f"  failed {m.name} (index {','.join(map(str, m.index))}): {err}")
        for m, err in self.corrupt:
            lines.append(f"  corrupt {m.name} (index {','.join(map(str, m.index))}): {err}; "
                         "'isa-data study run' regenerates it")
        if s.calibration_path.is_file():
            try:
                records = json.loads(s.calibration_path.read_text()).values()
            except (OSError, ValueError):
                records = []
            for rec in records:
                pairs = ", ".join(
                    f"{100 * a:.1f} % -> target_pvr {p:.4f} (measured {100 * m:.2f} %)"
                    for a, p, m in zip(rec["air_voids"], rec["target_pvr"], rec["achieved"],
                                       strict=True)
                )
                flag = "" if rec.get("converged") else " NOT within tolerance"
                lines.append(f"  calibration{flag}: {pairs}")
        if self.missing:
            shown = ", ".join(m.name for m in self.missing[:8])
            more = f" and {len(self.missing) - 8} more" if len(self.missing) > 8 else ""
            lines.append(f"  missing: {shown}{more}")
        return "\n".join(lines)


_NO_FILE = "no file"


def member_problem(study: Study, member: Member, *, values: bool = False) -> str | None:
    """None if the member's file is complete; else what is wrong with it (one line), or
    ``"no file"``. With ``values`` the whole file is read and every variable compared
    with its checksum (about 0.1 s a default member, against a few ms)."""
    path = study.member_path(member)
    if not path.exists():
        return _NO_FILE
    try:
        verify_sample(path)
        if values:
            open_sample(path).close()
    except (SampleFileError, OSError) as exc:
        return str(exc)
    return None


def study_status(study: Study | str | Path, *, verify_values: bool = False) -> StudyStatus:
    """Done, missing, failed and corrupt members of a study (from its output folder).

    A member is done only if its file is complete (:func:`isa_data.io.verify_sample`:
    it opens and carries the completion stamp written last, with every variable it
    lists); a member file that is not is corrupt, with the reason. With ``verify_values``,
    every member file is also read in full and compared with its checksums (finds
    values damaged behind the file's back, which the metadata cannot show).

    Raises ValueError, as ``study run`` does, if the output folder was written by a
    different definition: its members are not this study's, done or not.
    """
    if not isinstance(study, Study):
        study = load_study(study)
    _refuse_other_definition(study)
    status = StudyStatus(study)
    for m in study.members():
        problem = member_problem(study, m, values=verify_values)
        if problem is None:
            status.done.append(m)
        elif problem != _NO_FILE:
            status.corrupt.append((m, problem))
        elif study.failure_path(m).is_file():
            try:
                err = json.loads(study.failure_path(m).read_text())["error"]
            except (OSError, ValueError, KeyError):
                err = "failed (unreadable error record)"
            status.failed.append((m, err))
        else:
            status.missing.append(m)
    return status


# ---------------------------------------------------------------------- running
@dataclass
class RunReport:
    """What one :func:`run_study` call did."""

    study: Study
    results: list[MemberResult]
    skipped: int
    wall_seconds: float
    workers: int
    calibrations: list[Calibration]

    @property
    def failed(self) -> list[MemberResult]:
        return [r for r in self.results if not r.ok]

    @property
    def compute_seconds(self) -> float:
        """Seconds spent inside the member function (generation + analysis), summed."""
        return sum(r.compute_seconds for r in self.results)


def _definition_record(study: Study) -> dict[str, Any]:
    return {
        "name": study.name,
        "fixed": dict(study.fixed),
        "sweep": {k: list(v) for k, v in study.sweep.items()},
        "realizations": study.realizations,
        "seed": study.seed,
        "keep_particles": study.keep_particles,
        "keep_voxels": study.keep_voxels,
        "same_samples_across": list(study.same_samples_across),
        "calibration": {
            "realizations": study.calibration.realizations,
            "tolerance": study.calibration.tolerance,
            "max_rounds": study.calibration.max_rounds,
        },
        # Only when given: archives of studies without [analysis] stay valid.
        **({"analysis": dict(study.analysis)} if study.analysis else {}),
    }


def _read_definition(path: Path) -> dict[str, Any]:
    """A folder's study.json, or a one-line ValueError naming it (damaged, forged, nested
    too deeply for the JSON parser)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError) as exc:
        reason = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
        raise ValueError(
            f"{path} is not a readable study record ({reason}); it is written by "
            "'isa-data study run': delete it (or the whole folder) and run the study again."
        ) from None
    if not isinstance(data, dict):
        raise ValueError(
            f"{path} is not a study record (a JSON {type(data).__name__}, not an object); "
            "delete it (or the whole folder) and run the study again."
        )
    return data


def _check_definition(study: Study) -> None:
    """Refuse to mix members of different definitions in one folder; record this one."""
    _refuse_other_definition(study)
    with atomic_path(study.output / "study.json") as tmp:
        tmp.write_text(json.dumps(_definition_record(study), indent=1))


def _refuse_other_definition(study: Study) -> None:
    """Raise ValueError (one line) if the folder's study.json records another definition
    (more realizations of the same design are the same study). Writes nothing."""
    path = study.output / "study.json"
    record = _definition_record(study)
    if path.is_file():
        old = _read_definition(path)
        if old != record:
            diff = sorted(k for k in set(old) | set(record) if old.get(k) != record.get(k))
            if set(diff) <= {"realizations"} and record["realizations"] > old["realizations"]:
                pass  # more realizations of the same design: the old members stay valid
            else:
                raise ValueError(
                    f"{study.output} holds members of a different definition of study "
                    f"{old.get('name')!r} (changed: {', '.join(diff)}); use another output "
                    "folder or delete that one."
                )


_LOCK = ".lock"


@contextlib.contextmanager
def _locked(study: Study) -> Iterator[None]:
    study.output.mkdir(parents=True, exist_ok=True)
    with open(study.output / _LOCK, "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(
                f"another run is using {study.output}; wait for it to finish."
            ) from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


#: File names of a study's output folder and of its members folder (see the layout above;
#: ``figures`` is where ``study figures`` writes by default).
_STUDY_FILES = ("study.json", "calibration.json")
_STUDY_DIRS = ("members", "figures")
_MEMBER_FILE = re.compile(r"^m-[0-9]+(?:-[0-9]+)*_r[0-9]+(?:\.nc|\.failed\.json)$")
#: Temporaries isa-data wrote before they were named ``.isa-data-<host>-<pid>-...``:
#: ``.<a study file>.<12 hex digits>.tmp``, recognised (and cleaned) in a study's folders.
_LEGACY_TMP = re.compile(r"^\.(?P<stem>.+)\.[0-9a-f]{12}\.tmp$")


def _temporary_of(name: str, owns: Callable[[str], bool]) -> bool:
    """Whether ``name`` is a temporary isa-data writes for a file ``owns`` accepts."""
    owner = owned_temporary(name)
    if owner is not None:
        return owns(owner[0])
    legacy = _LEGACY_TMP.match(name)
    return legacy is not None and owns(legacy["stem"])


def _is_output_file(name: str) -> bool:
    return name == _LOCK or name in _STUDY_FILES or _temporary_of(name, _STUDY_FILES.__contains__)


def _is_members_file(name: str) -> bool:
    def is_member(stem: str) -> bool:
        return _MEMBER_FILE.match(stem) is not None

    return is_member(name) or _temporary_of(name, is_member)


def _foreign_files(study: Study) -> list[Path]:
    """Files of the output folder that no study run, calibration or figures wrote."""
    out: list[Path] = []
    if not study.output.is_dir():
        return out
    for entry in sorted(study.output.iterdir()):
        if entry.name in _STUDY_DIRS and entry.is_dir():
            if entry.name == "members":
                out += [f for f in sorted(entry.iterdir()) if not _is_members_file(f.name)
                        or not f.is_file()]
        elif not (_is_output_file(entry.name) and entry.is_file()):
            out.append(entry)
    return out


def _check_foreign_files(study: Study) -> None:
    """Refuse an output folder shared with files that are not the study's: a run writes
    and deletes files there, and must not do so beside somebody's work by surprise."""
    foreign = _foreign_files(study)
    if foreign:
        names = ", ".join(str(f.relative_to(study.output)) for f in foreign[:5])
        more = f" and {len(foreign) - 5} more" if len(foreign) > 5 else ""
        raise ValueError(
            f"output folder {study.output} holds files that study {study.name!r} did not "
            f"write ({names}{more}); choose an empty or new folder ([study] output or --output), "
            "or pass --allow-foreign-files (allow_foreign_files=True) to run beside them "
            "(they are left untouched)."
        )


def _clean_leftovers(study: Study) -> list[Path]:
    """Delete the temporary files a killed run left (complete files are never temporary).

    Only temporaries named as isa-data names them, of the study's own files: those of a
    dead process of this machine, of another machine (a distributed worker of a run that
    is over: this run holds the folder's lock), or named in the old way. A temporary of
    a live local process, and any other file, stays.
    """
    removed = []
    for folder, owns in ((study.output, _is_output_file), (study.members_dir, _is_members_file)):
        if not folder.is_dir():
            continue
        for tmp in folder.glob(".*.tmp"):
            owner = owned_temporary(tmp)
            if owns(tmp.name) and (owner is None or owner[1] != _host_id()
                                   or is_leftover(tmp)):
                with contextlib.suppress(OSError):
                    tmp.unlink()
                    removed.append(tmp)
    return removed


class _Progress:
    """Progress on stderr for members finishing in any order: a bar redrawn in place on
    a terminal; in a log file (no terminal) one line at every tenth of the run instead
    of a carriage-return redraw per member."""

    def __init__(self, total: int, enabled: bool, label: str = "members",
                 stream: Any = None) -> None:
        self.total, self.enabled, self.label = total, enabled, label
        self.stream = stream if stream is not None else sys.stderr
        self.done = self.failed = 0
        self.start = time.perf_counter()
        isatty = getattr(self.stream, "isatty", None)
        self.terminal = bool(isatty and isatty())
        self._next_line = 0

    def update(self, result: MemberResult) -> None:
        self.done += 1
        self.failed += not result.ok
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        fail = f", {self.failed} failed" if self.failed else ""
        counts = f"{self.done}/{self.total} {self.label}{fail} | {elapsed:5.1f} s"
        if self.terminal:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            end = "" if self.done < self.total else "\n"
            print(f"\r[{'#' * filled}{' ' * (width - filled)}] {counts}", end=end,
                  file=self.stream, flush=True)
        elif self.done >= self._next_line or self.done == self.total:
            print(counts, file=self.stream, flush=True)
            self._next_line = self.done + -(-self.total // 10)  # about ten lines a run


# ---------------------------------------------------------------------- worker processes
#: Seconds between two looks of a worker's watchdog at the process that started it.
_WATCH_SECONDS = 0.5
_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def _die_with_parent(parent_pid: int) -> None:
    """Initializer of the ``processes`` scheduler's workers: end with the study run.

    A run killed with SIGKILL cannot stop its workers, which went on computing (about
    300 MB each) and writing into the study for minutes. On Linux the kernel kills the
    worker when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``); everywhere, a
    daemon thread checks every half second that the run still exists and ends the
    worker at once if not (the portable fallback, and the guard when the worker was
    started by a fork server rather than by the run itself).
    """
    started_by = os.getppid()
    if started_by == parent_pid and sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if not _parent_alive(parent_pid, started_by):  # died before prctl took effect
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid, started_by), daemon=True,
                     name="isa-data-parent-watchdog").start()


def _parent_alive(parent_pid: int, started_by: int) -> bool:
    # Re-parented: whoever started us is gone. Else the run itself must be there (and
    # not a zombie: a fork server, not the run, may have started us).
    return os.getppid() == started_by and _process_alive(parent_pid)


def _watch_parent(parent_pid: int, started_by: int) -> None:
    while _parent_alive(parent_pid, started_by):
        time.sleep(_WATCH_SECONDS)
    os._exit(1)  # no clean-up to do: member files are atomic, and the run is gone


def _make_executor(scheduler: str | Any, workers: int) -> tuple[Callable[..., Any], Any]:
    """(map over (fn, args) with per-result callback, cleanup) for a scheduler."""
    if isinstance(scheduler, str) and scheduler in _LOCAL_SCHEDULERS:
        import dask

        def run(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]], on_result: Any) -> list:
            # Local dask schedulers return all results at the end; a callback keeps the
            # progress bar live as each member finishes.
            from dask.callbacks import Callback

            keys: dict[str, int] = {}
            tasks = []
            for i, a in enumerate(args):
                # Independent tasks run in descending key order on dask's local
                # schedulers: number the keys down so that they run in the order given
                # (longest first). tests/study/test_runner.py checks that they do.
                key = f"isa-member-{len(args) - 1 - i:07d}-{os.getpid()}"
                keys[key] = i
                tasks.append(dask.delayed(fn, pure=False)(*a, dask_key_name=key))

            class _OnFinish(Callback):
                def _posttask(self, key: Any, result: Any, dsk: Any, state: Any, id: Any) -> None:
                    if key in keys and on_result is not None:
                        on_result(result)

            # Worker processes end with this process, even if it is killed (SIGKILL).
            extra = ({"initializer": functools.partial(_die_with_parent, os.getpid())}
                     if scheduler == "processes" else {})
            with _OnFinish():
                return list(
                    dask.compute(
                        *tasks, scheduler=scheduler, num_workers=workers, optimize_graph=False,
                        # The process pool would otherwise hand out tasks six at a time:
                        # a worker idles while another still has five members queued.
                        chunksize=1, **extra,
                    )
                )

        return run, None
    address = scheduler
    from dask.distributed import Client, as_completed

    client = address if isinstance(address, Client) else Client(address, set_as_default=False)

    def run_dist(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]], on_result: Any) -> list:
        # Higher priority runs first: keep the order given (longest first).
        futures = [client.submit(fn, *a, pure=False, priority=len(args) - i)
                   for i, a in enumerate(args)]
        position = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(futures)
        for fut in as_completed(futures, loop=client.loop):
            res = fut.result()
            out[position[fut.key]] = res
            if on_result is not None:
                on_result(res)
        return out

    cleanup = None if isinstance(address, Client) else client
    return run_dist, cleanup


def _cost_order(params: ISAParams) -> tuple[float, float, int]:
    """Sort key, most expensive member first: a lower target PVR packs many more circles
    per plane; a taller sample or a larger mu stacks more planes (spacing h_max (1 - mu));
    a larger grid samples more points."""
    return (params.target_pvr, -params.height / max(1.0 - params.mu, 1e-6), -params.n_voxels)


def run_study(
    study: Study | str | Path,
    *,
    scheduler: str | Any = "threads",
    workers: int | None = None,
    member_fn: MemberFn | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
    allow_foreign_files: bool = False,
    verify_values: bool = False,
) -> RunReport:
    """Run the members of a study that are not done yet.

    Parameters
    ----------
    study : Study or path-like
        A study, or its definition file.
    scheduler : str or distributed.Client
        ``"threads"`` (default), ``"processes"``, ``"synchronous"``, an address
        ``"tcp://HOST:PORT"`` of a running dask.distributed scheduler, or a Client.
    workers : int, optional
        Parallel members for local schedulers (default: the number of cores).
    member_fn : callable, optional
        ``member_fn(params, seed, threads) -> Dataset``, the member pipeline; default
        :func:`default_member_fn` (generate, then analyse). Tests pass stand-ins here.
    progress : bool
        Show a progress bar on stderr.
    log : callable, optional
        Receives one-line messages (calibration, failures). Default: member failures on
        stderr always (``progress`` or not: a run that hid them said only how many
        failed), the other messages on stderr if ``progress``.
    allow_foreign_files : bool
        Run although the output folder holds files that are not the study's (by default
        refused: a run writes there and removes its own temporary files). Those files
        are left untouched either way.
    verify_values : bool
        Read every member file already there in full and regenerate those whose values
        differ from their checksums (by default only the metadata and the completion
        stamp are checked, a few ms a member).

    Returns
    -------
    RunReport
        Results of the members run now (failed ones carry their error), members skipped
        as already done, wall time.
    """
    if not isinstance(study, Study):
        study = load_study(study)
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"workers = {workers}; allowed >= 1.")
    def to_stderr(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    failure_log = log or to_stderr
    if log is None:
        log = to_stderr if progress else (lambda msg: None)
    if isinstance(scheduler, str) and scheduler not in _LOCAL_SCHEDULERS and "://" not in scheduler:
        raise ValueError(
            f"scheduler {scheduler!r} is not known; use threads, processes, synchronous "
            "or the address of a dask.distributed scheduler (tcp://HOST:PORT)."
        )
    check_scheduler(scheduler)  # before the lock: a bad address fails in seconds, in one line
    start = time.perf_counter()
    if not allow_foreign_files:
        _check_foreign_files(study)  # before the lock file: a refused folder stays as it was
    with _locked(study):
        _check_definition(study)
        _clean_leftovers(study)
        study.members_dir.mkdir(parents=True, exist_ok=True)
        todo = []
        for m in study.members():
            problem = member_problem(study, m, values=verify_values)
            if problem is not None:
                todo.append(m)
                if problem != _NO_FILE:
                    log(f"member {m.name}: {problem}; regenerating it")
        skipped = study.size - len(todo)
        execute, cleanup = _make_executor(scheduler, workers)
        try:
            def calib_map(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
                return execute(fn, args, None)

            params, calibrations = member_params(
                study, todo, member_fn=member_fn, map_fn=calib_map, log=log
            )
            # Longest first, so that no worker idles at the end behind a slow member.
            # Order does not change any result: members are independent.
            todo.sort(key=lambda m: _cost_order(params[m.index]))
            tasks = [member_task(study, m, params[m.index], member_fn=member_fn) for m in todo]
            bar = _Progress(len(tasks), progress)
            results = execute(run_member_task, [(t,) for t in tasks], bar.update) if tasks else []
        finally:
            if cleanup is not None:
                cleanup.close()
    report = RunReport(
        study, results, skipped, time.perf_counter() - start, workers, calibrations
    )
    for r in report.failed:
        unrecorded = "" if r.recorded else (
            "; its failure record could not be written either, so 'study status' lists it "
            "as missing")
        failure_log(f"member {r.name} (index {','.join(map(str, r.index))}) failed: "
                    f"{r.error}{unrecorded}")
    return report
