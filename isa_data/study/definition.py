"""Study definitions: a TOML file naming fixed parameters, swept parameters and realizations.

A study is the ISA flow mapped over a parameter grid. Its definition file reads::

    [study]
    name = "demo"            # optional, default: the file's stem
    realizations = 4         # samples per sweep point (default 15)
    seed = 20150101          # root seed of every member's random stream
    output = "../runs/demo"  # folder of the archive, relative to this file
    keep_particles = false   # store the particle and plane tables in member files
    keep_voxels = true       # store the void/mask voxel field in member files
    same_samples_across = [] # swept names whose members share one random stream

    [fixed]                  # any ISAParams field
    diameter = 50.0
    eps = 0.5

    [sweep]                  # lists of values; any ISAParams field, or air_voids
    air_voids = [0.09, 0.20, 0.35]

    [calibration]            # only used when air_voids is swept or fixed
    realizations = 3         # samples per probe of the target_pvr -> air voids curve
    tolerance = 0.005        # allowed |mean air voids - requested| (fraction, 0.005 = 0.5 pp)
    max_rounds = 8

    [analysis]               # options of isa_data.analyse for every member (default: none)
    connectivity = 6         # neighbourhood of C_n: 6, 18 or 26
    min_void_voxels = 1      # smallest void in the per-void table and the Weibull fit
    radial_bin_mm = 2.0
    distance_bin_mm = 0.5

``air_voids`` (the 3D air void content, a fraction) may be swept or fixed instead of
``target_pvr``: the study then calibrates ``target_pvr`` per parameter set (see
:mod:`isa_data.study.calibrate`). Members are the cartesian product of the sweep lists
(in file order) times the realizations; a member's *index* is its position in each
sweep list followed by its realization number.

Every mistake raises ``ValueError`` naming the file, the key and the reason.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..params import ISAParams, WorkLimitError

__all__ = ["AIR_VOIDS", "Member", "Study", "load_study"]

#: The sweepable quantity that is not an ISAParams field: requested 3D air void content.
AIR_VOIDS = "air_voids"
#: Name of the sweep dimension of ``air_voids`` in opened studies; the analysed
#: (measured) ``air_voids`` keeps its own name as a data variable.
AIR_VOIDS_DIM = "air_voids_target"

_STUDY_KEYS = {
    "name": str,
    "realizations": int,
    "seed": int,
    "output": str,
    "keep_particles": bool,
    "keep_voxels": bool,
    "same_samples_across": list,
}
_CALIBRATION_KEYS = {"realizations": int, "tolerance": float, "max_rounds": int}
#: Options of :func:`isa_data.analyse` a study may set (passed to it as keywords).
ANALYSIS_KEYS = {"connectivity": int, "min_void_voxels": int, "radial_bin_mm": float,
                 "distance_bin_mm": float, "weibull_min_voxels": int, "weibull_test": str,
                 "weibull_resamples": int, "weibull_seed": int, "continuous": bool}
_TABLES = ("study", "fixed", "sweep", "calibration", "analysis")
DEFAULT_REALIZATIONS = 15
#: Members a study may have unless forced: the paper's study has 60, a large one
#: thousands; 10^9 would make even ``study status`` (one file check each) run for hours.
MAX_MEMBERS = 100_000


@dataclass(frozen=True)
class CalibrationSettings:
    """How ``air_voids`` is turned into ``target_pvr`` (see :func:`isa_data.calibrate`)."""

    realizations: int = 3
    tolerance: float = 0.005
    max_rounds: int = 8


@dataclass(frozen=True)
class Member:
    """One sample of a study: its index, its sweep values and its file name."""

    index: tuple[int, ...]  # sweep positions, then the realization
    values: Mapping[str, Any]  # swept name -> value at this sweep point

    @property
    def point(self) -> tuple[int, ...]:
        """Sweep positions without the realization."""
        return self.index[:-1]

    @property
    def realization(self) -> int:
        return self.index[-1]

    @property
    def name(self) -> str:
        """File stem, e.g. ``m-0-2_r07``: sweep positions, then the realization."""
        point = "-".join(str(i) for i in self.point) or "0"
        return f"m-{point}_r{self.realization:02d}"


@dataclass(frozen=True)
class Study:
    """A validated study definition (build it with :func:`load_study`)."""

    name: str
    source: Path | None
    fixed: Mapping[str, Any]
    sweep: Mapping[str, tuple[Any, ...]]
    realizations: int
    seed: int
    output: Path
    keep_particles: bool = False
    keep_voxels: bool = True
    calibration: CalibrationSettings = field(default_factory=CalibrationSettings)
    same_samples_across: tuple[str, ...] = ()
    #: Keyword options of :func:`isa_data.analyse` for every member (``[analysis]``).
    analysis: Mapping[str, Any] = field(default_factory=dict)
    #: Loaded with ``force=True``: the work limits were lifted for the definition, and
    #: its members and calibration are generated with ``force`` too.
    force: bool = False

    # ------------------------------------------------------------------ layout
    @property
    def dims(self) -> tuple[str, ...]:
        """Dimensions of the opened study: one per swept name, then ``realization``."""
        return (*(sweep_dim(n) for n in self.sweep), "realization")

    @property
    def shape(self) -> tuple[int, ...]:
        return (*(len(v) for v in self.sweep.values()), self.realizations)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def calibrated(self) -> bool:
        """Whether members need a calibration (``air_voids`` given instead of ``target_pvr``)."""
        return AIR_VOIDS in self.sweep or AIR_VOIDS in self.fixed

    @property
    def members_dir(self) -> Path:
        return self.output / "members"

    @property
    def calibration_path(self) -> Path:
        return self.output / "calibration.json"

    def members(self) -> Iterator[Member]:
        """Every member, realizations innermost."""
        names = list(self.sweep)
        for index in itertools.product(*(range(n) for n in self.shape)):
            values = {n: self.sweep[n][i] for n, i in zip(names, index[:-1], strict=True)}
            yield Member(tuple(index), values)

    def member(self, index: tuple[int, ...]) -> Member:
        """The member at ``index`` (sweep positions then realization), validated."""
        index = tuple(int(i) for i in index)
        if len(index) != len(self.shape):
            raise ValueError(
                f"study {self.name!r}: an index needs {len(self.shape)} numbers "
                f"({', '.join(self.dims)}); got {len(index)}: {index}."
            )
        for i, n, d in zip(index, self.shape, self.dims, strict=True):
            if not 0 <= i < n:
                raise ValueError(
                    f"study {self.name!r}: index {i} of {d!r} is out of range; "
                    f"allowed 0 to {n - 1}."
                )
        names = list(self.sweep)
        return Member(index, {n: self.sweep[n][i] for n, i in zip(names, index[:-1], strict=True)})

    def seed_key(self, member: Member) -> tuple[int, ...]:
        """Spawn key of a member's stream: its index, 0 along ``same_samples_across``."""
        names = list(self.sweep)
        point = tuple(
            0 if n in self.same_samples_across else i
            for n, i in zip(names, member.point, strict=True)
        )
        return (*point, member.realization)

    def member_path(self, member: Member) -> Path:
        return self.members_dir / f"{member.name}.nc"

    def failure_path(self, member: Member) -> Path:
        return self.members_dir / f"{member.name}.failed.json"

    # ------------------------------------------------------------------ parameters
    def base_params(self, member: Member) -> dict[str, Any]:
        """ISAParams fields of a member, with ``air_voids`` still unresolved if requested."""
        return {**self.fixed, **member.values}

    def requested_air_voids(self, member: Member) -> float | None:
        return self.base_params(member).get(AIR_VOIDS)


def sweep_dim(name: str) -> str:
    """Dimension name of a swept quantity (``air_voids`` -> ``air_voids_target``)."""
    return AIR_VOIDS_DIM if name == AIR_VOIDS else name


def load_study(
    path: str | Path, *, output: str | Path | None = None, force: bool = False
) -> Study:
    """Read and validate a study definition file.

    Parameters
    ----------
    path : path-like
        The TOML file.
    output : path-like, optional
        Override of the output folder (default: ``[study] output`` relative to the
        file, or ``runs/<name>`` beside it).
    force : bool
        Accept more than :data:`MAX_MEMBERS` members, and sweep points whose estimated
        work is above the limits of :meth:`ISAParams.check_work`.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    ValueError
        If the file is not valid TOML or a key is unknown, of the wrong type, out of
        range or contradicts another; the message names the file and the key. A
        WorkLimitError (a ValueError) if the study is too large (see ``force``).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "s.toml").write_text('[study]\\nseed = 1\\nrealizations = 2\\n'
    ...     '[fixed]\\ndiameter = 12.0\\nheight = 4.0\\neps = 0.4\\n[sweep]\\nmu = [0.5, 0.8]\\n')
    >>> s = load_study(d / "s.toml")
    >>> s.dims, s.shape
    (('mu', 'realization'), (2, 2))
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such study file: {str(path)!r}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ValueError(
            f"{path}: nested too deeply to be a study definition (tables [study], [fixed], "
            "[sweep] of name = value lines are expected)."
        ) from None
    return study_from_dict(data, source=path, output=output, force=force)


def study_from_dict(
    data: Mapping[str, Any],
    *,
    source: Path | None = None,
    output: str | Path | None = None,
    force: bool = False,
) -> Study:
    """Validate a parsed definition (the TOML tables as a dict); see :func:`load_study`."""
    where = str(source) if source is not None else "study definition"

    def fail(key: str, reason: str) -> ValueError:
        return ValueError(f"{where}: {key}: {reason}")

    unknown = sorted(set(data) - set(_TABLES))
    if unknown:
        raise fail(unknown[0], f"unknown table; allowed tables: {', '.join(_TABLES)}.")
    tables = {}
    for t in _TABLES:
        value = data.get(t, {})
        if not isinstance(value, Mapping):
            raise fail(f"[{t}]", f"must be a table, got {type(value).__name__}.")
        tables[t] = dict(value)

    study = tables["study"]
    _check_keys(study, _STUDY_KEYS, "study", fail)
    if "seed" not in study:
        raise fail("[study] seed", "missing; give a whole number >= 0 (the root seed).")
    seed = study["seed"]
    if seed < 0:
        raise fail("[study] seed", f"{seed} is out of range; allowed seed >= 0.")
    realizations = study.get("realizations", DEFAULT_REALIZATIONS)
    if realizations < 1:
        raise fail("[study] realizations", f"{realizations} is out of range; allowed >= 1.")
    name = study.get("name") or (source.stem if source is not None else "study")
    base = source.parent if source is not None else Path.cwd()
    if output is not None:
        out = Path(output).resolve()
    elif "output" in study:
        out = (base / study["output"]).resolve()
    else:
        out = (base / "runs" / name).resolve()

    calib = tables["calibration"]
    _check_keys(calib, _CALIBRATION_KEYS, "calibration", fail)
    settings = CalibrationSettings(
        realizations=calib.get("realizations", CalibrationSettings.realizations),
        tolerance=float(calib.get("tolerance", CalibrationSettings.tolerance)),
        max_rounds=calib.get("max_rounds", CalibrationSettings.max_rounds),
    )
    if settings.realizations < 1:
        raise fail("[calibration] realizations", "out of range; allowed >= 1.")
    if not 0 < settings.tolerance < 0.5:
        raise fail("[calibration] tolerance", "out of range; allowed 0 < tolerance < 0.5.")
    if settings.max_rounds < 1:
        raise fail("[calibration] max_rounds", "out of range; allowed >= 1.")

    analysis = _analysis_options(tables["analysis"], fail)

    known = (*ISAParams.field_names(), AIR_VOIDS)
    fixed = tables["fixed"]
    for key in fixed:
        if key not in known:
            raise fail(f"[fixed] {key}", f"unknown parameter; known: {', '.join(known)}.")
    sweep: dict[str, tuple[Any, ...]] = {}
    for key, values in tables["sweep"].items():
        if key not in known:
            raise fail(f"[sweep] {key}", f"unknown parameter; known: {', '.join(known)}.")
        if key in fixed:
            raise fail(f"[sweep] {key}", "is also in [fixed]; give it in one table only.")
        if not isinstance(values, list) or not values:
            raise fail(f"[sweep] {key}", "must be a non-empty list of values, e.g. [0.5, 0.8].")
        repeat = _repeated_value(values)
        if repeat is not None:
            raise fail(
                f"[sweep] {key}",
                f"has repeated values {values}: {repeat[1]!r} repeats {repeat[0]!r}; give "
                "each value once.",
            )
        if key == "schedule":
            raise fail("[sweep] schedule", "cannot be swept; fix it in [fixed].")
        sweep[key] = tuple(values)
    given = set(fixed) | set(sweep)
    if AIR_VOIDS in given and "target_pvr" in given:
        raise fail(
            AIR_VOIDS,
            "given together with target_pvr; give one: air_voids is calibrated into target_pvr.",
        )
    for key, values in [(k, (v,)) for k, v in fixed.items()] + list(sweep.items()):
        if key == AIR_VOIDS:
            for v in values:
                if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < 1:
                    raise fail(
                        f"{'[sweep]' if key in sweep else '[fixed]'} air_voids",
                        f"{v!r} is out of range; give a fraction 0 < air_voids < 1 "
                        "(0.09 for 9 %).",
                    )

    shared = study.get("same_samples_across", [])
    for n in shared:
        # Checked first: a list or table here is unhashable, and `in sweep` would raise.
        if not isinstance(n, str):
            raise fail(
                "[study] same_samples_across",
                f"{n!r} is a {type(n).__name__}; give swept names as strings, "
                'e.g. same_samples_across = ["eps"].',
            )
        if n not in sweep:
            raise fail(
                "[study] same_samples_across",
                f"{n!r} is not a swept name; swept: {', '.join(sweep) or 'none'}.",
            )
        if n in (AIR_VOIDS, "target_pvr"):
            raise fail(
                "[study] same_samples_across",
                f"{n!r} changes the packing itself, so its members cannot be the same samples.",
            )

    # Counted before anything iterates over the members (validation, status, runs).
    points = math.prod(len(v) for v in sweep.values())
    if points * realizations > MAX_MEMBERS and not force:
        shape = " x ".join([*(str(len(v)) for v in sweep.values()), str(realizations)])
        raise WorkLimitError(
            f"{where}: the study has {points * realizations:,} members ({shape} "
            f"realizations), above the limit of {MAX_MEMBERS:,}; sweep fewer values or "
            "realizations, or pass force=True (CLI --force) to accept it."
        )
    # Every sweep point must give valid ISAParams (air_voids replaced by a valid PVR),
    # whose work is not absurd.
    for combo in itertools.product(*sweep.values()):
        values = dict(zip(sweep, combo, strict=True))
        params = {**fixed, **values}
        params.pop(AIR_VOIDS, None)
        try:
            ISAParams.from_dict(params).check_work(force=force)
        except ValueError as exc:
            point = ", ".join(f"{k} = {v!r}" for k, v in values.items()) or "[fixed]"
            raise fail(f"parameters at {point}", str(exc)) from None
    return Study(
        name=name,
        source=source,
        fixed=fixed,
        sweep=sweep,
        realizations=realizations,
        seed=seed,
        output=out,
        keep_particles=study.get("keep_particles", False),
        keep_voxels=study.get("keep_voxels", True),
        calibration=settings,
        same_samples_across=tuple(shared),
        analysis=analysis,
        force=force,
    )


def _repeated_value(values: list[Any]) -> tuple[Any, Any] | None:
    """The first value of ``values`` equal to an earlier one, with that one; else None.

    Numbers compare by value, so that 8 and 8.0 (one height, though TOML reads one as
    an integer) are a repeat: two sweep points of the same parameters would get two
    random streams and collide on one coordinate of the opened study. Booleans and
    other values compare by ``repr`` (True is not 1; lists and tables are unhashable).
    """
    seen: dict[Any, Any] = {}
    for v in values:
        number = isinstance(v, int | float) and not isinstance(v, bool)
        key = ("number", v) if number else ("other", repr(v))
        if key in seen:
            return seen[key], v
        seen[key] = v
    return None


def _analysis_options(table: Mapping[str, Any], fail: Any) -> dict[str, Any]:
    """The ``[analysis]`` table, validated: known keys, right types, values in range."""
    _check_keys(table, ANALYSIS_KEYS, "analysis", fail)
    out = {k: (float(v) if ANALYSIS_KEYS[k] is float else v) for k, v in table.items()}
    if "connectivity" in out and out["connectivity"] not in (6, 18, 26):
        raise fail("[analysis] connectivity",
                   f"{out['connectivity']} is not a lattice connectivity; use 6, 18 or 26.")
    if out.get("min_void_voxels", 1) < 1:
        raise fail("[analysis] min_void_voxels",
                   f"{out['min_void_voxels']} is out of range; allowed >= 1.")
    for key in ("radial_bin_mm", "distance_bin_mm"):
        if key in out and not (math.isfinite(out[key]) and out[key] > 0):
            raise fail(f"[analysis] {key}", f"{out[key]} is out of range; allowed > 0 (mm).")
    if out.get("weibull_seed", 0) < 0:
        raise fail("[analysis] weibull_seed",
                   f"{out['weibull_seed']} is out of range; allowed >= 0.")
    # The Weibull options are checked by the analysis itself, so that a study refuses at
    # once what would make every member fail.
    from ..analysis.dataset import _weibull_options

    try:
        _weibull_options(out.get("min_void_voxels", 1), out.get("weibull_min_voxels"),
                         out.get("weibull_test", "bootstrap"), out.get("weibull_resamples", 199))
    except ValueError as exc:
        key = str(exc).split(" ", 1)[0]
        raise fail(f"[analysis] {key}", str(exc)) from None
    return out


def _check_keys(table: Mapping[str, Any], spec: Mapping[str, type], name: str, fail: Any) -> None:
    for key, value in table.items():
        if key not in spec:
            raise fail(f"[{name}] {key}", f"unknown key; allowed: {', '.join(spec)}.")
        want = spec[key]
        ok = isinstance(value, want) and not (want is not bool and isinstance(value, bool))
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            ok = True
        if not ok:
            raise fail(
                f"[{name}] {key}", f"{value!r} is a {type(value).__name__}; give a {want.__name__}."
            )
