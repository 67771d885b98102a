"""Parameters of an ISA virtual sample: one immutable, validated, serialisable object.

All lengths are in millimetres. Defaults are those of the ISA papers (see
``docs/method.md``); seed counts default to the author's numbers for a 100 x 100 mm
square, scaled by the area of the domain so that seed *density* is the same.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple

__all__ = [
    "AUTHOR_SCHEDULE",
    "DomainParams",
    "ISAParams",
    "PackingParams",
    "ParamParts",
    "SamplingParams",
    "StackingParams",
    "WorkLimitError",
]

#: The author's generation schedule for a 100 x 100 mm plane: (PVR lower bound, seeds).
#: A new generation gets the seeds of the first row whose bound the current PVR exceeds.
AUTHOR_SCHEDULE: tuple[tuple[float, int], ...] = ((0.45, 200), (0.35, 400), (0.0, 600))
#: The author's first generation: 500 seeds in 100 x 100 mm.
AUTHOR_FIRST_DENSITY = 500 / 10_000.0  # seeds per mm^2
AUTHOR_AREA = 10_000.0  # mm^2

_DOMAINS = ("disc", "rectangle")
_GROWTH = ("exact", "stepwise")
_SHAPES = ("circle", "ellipse")
_THIRD_AXES = ("minor", "major", "mean")
_PACKINGS = ("stacked", "direct3d")
_WINDOWS = ("complete", "stack")
_STACKING_RULES = ("centred", "resting")
#: Smallest number of grid points across the sample that still resolves anything.
_MIN_POINTS_ACROSS = 8
#: Largest length any parameter may have, mm (1 km): far beyond any lab sample, and
#: small enough that areas, volumes and grid counts stay finite numbers.
MAX_LENGTH_MM = 1e6

# Work one sample may ask for before it is refused unless forced (``force=True``,
# CLI ``--force``). The default 100 x 60 mm core stacks about 85 planes of about 4,600
# circles; a tall 1 m column at mu = 0.8 about 1,300 planes.
#: Planes of one stack.
MAX_PLANES = 100_000
#: Particles of one stack (about 64 bytes each in memory: 50 million is 3 GiB).
MAX_PARTICLES = 50_000_000
#: Lowest target PVR a plane is asked for unless forced. Touch-and-stop packing stalls
#: above it: with r0 = dr = 0.01 mm, planes of 20 and 50 mm stopped at PVR 0.069 and
#: 0.061 when no new seed found room, after 700 to 1,000 generations and 4 s and 200 s
#: of packing a plane (each plane then warns; a 100 mm core takes hours).
PVR_FLOOR = 0.07


def largest_aspect_ratio(params: ISAParams | PackingParams) -> float:
    """The largest aspect ratio a particle of these parameters can draw (``aspect_ratio``,
    or ``aspect_ratio_max`` when the ratios are drawn from a range)."""
    return params.aspect_ratio if params.aspect_ratio_max is None else params.aspect_ratio_max


class WorkLimitError(ValueError):
    """Parameters that ask for absurd work (an estimate above a limit); pass force=True."""


def _grid_count(length: float, spacing: float) -> int:
    """Points strictly inside (0, length) on a lattice of ``spacing``: ceil(L/s) - 1.

    For L/s an integer this is the paper's ``D / eps - 1``; the tolerance keeps
    100 / 0.4 from becoming 250.00000000000003.
    """
    ratio = length / spacing
    if not ratio < 2.0**62:  # also NaN and inf: a spacing of 1e-310 mm
        raise ValueError(
            f"ISAParams: a length of {length:g} mm at a spacing of {spacing:g} mm gives more "
            "grid points than can be counted; use a larger spacing."
        )
    return max(math.ceil(ratio - 1e-9) - 1, 0)


# ---------------------------------------------------------------------- derived values
# One definition of each derived value, shared by ISAParams and the views of it that
# need the value (a view carries the same field names as ISAParams).
class _Section:
    """The cross-section of a sample: ``extent`` and ``area``."""

    __slots__ = ()

    @property
    def extent(self) -> tuple[float, float]:
        """Sides of the bounding box of the cross-section, (x, y) in mm."""
        if self.domain == "disc":
            return (self.diameter, self.diameter)
        return (float(self.width), float(self.length))  # type: ignore[arg-type]

    @property
    def area(self) -> float:
        """Area of the cross-section, mm^2."""
        if self.domain == "disc":
            return math.pi * self.diameter**2 / 4.0
        return float(self.width) * float(self.length)  # type: ignore[arg-type]


class _Seeds:
    """The seed schedule of the packing."""

    __slots__ = ()

    @property
    def first_seeds(self) -> int:
        """Seeds of the first generation (``n_first`` or the author's density x area)."""
        if self.n_first is not None:
            return self.n_first
        return max(1, round(AUTHOR_FIRST_DENSITY * self.area))

    @property
    def seed_schedule(self) -> tuple[tuple[float, int], ...]:
        """Seeds of later generations (``schedule`` or the author's, scaled by area)."""
        if self.schedule is not None:
            return self.schedule
        scale = self.area / AUTHOR_AREA
        return tuple((bound, max(1, round(n * scale))) for bound, n in AUTHOR_SCHEDULE)

    def seeds_for(self, pvr: float) -> int:
        """Seeds of a new generation when the plane's void ratio is ``pvr``."""
        for bound, n in self.seed_schedule:
            if pvr > bound:
                return n
        return self.seed_schedule[-1][1]


class _Grid:
    """The sampling grid of the complete window."""

    __slots__ = ()

    @property
    def dz_mm(self) -> float:
        """Vertical spacing of the sampling planes, mm (``dz`` or ``eps``)."""
        return self.eps if self.dz is None else self.dz

    @property
    def grid_shape(self) -> tuple[int, int, int]:
        """Shape (nz, ny, nx) of the sampling grid: ``side / spacing - 1`` points each way."""
        sx, sy = self.extent
        return (
            _grid_count(self.height, self.dz_mm),
            _grid_count(sy, self.eps),
            _grid_count(sx, self.eps),
        )

    @property
    def n_voxels(self) -> int:
        """Number of grid points of the sample's bounding box."""
        nz, ny, nx = self.grid_shape
        return nz * ny * nx


@dataclass(frozen=True, slots=True)
class ISAParams(_Section, _Seeds, _Grid):
    """Parameters of one ISA virtual sample (lengths in mm).

    Parameters
    ----------
    domain : {"disc", "rectangle"}
        Cross-section of the sample: a disc of ``diameter`` (a lab core) or a
        ``width`` x ``length`` rectangle.
    diameter : float
        Disc diameter, mm (default 100, a lab core).
    width, length : float, optional
        Rectangle sides along x and y, mm. Required for ``domain="rectangle"``.
    height : float
        Height of the sampled window, mm (default 60).
    n_first : int, optional
        Seeds of the first generation. Default: the author's 500 per 100 x 100 mm,
        scaled by area.
    schedule : tuple of (float, int), optional
        Seeds of each later generation as rows ``(pvr_lower_bound, seeds)`` in
        decreasing bound order: a generation gets the seeds of the first row whose
        bound the current planar void ratio exceeds. Default: the author's
        ``((0.45, 200), (0.35, 400), (0.0, 600))`` scaled by area.
    r0, dr : float
        Initial radius and growth step of every particle, mm (default 0.01 each).
    r_max : float
        Largest radius a particle may reach, mm (default 70: no cap in practice).
    growth : {"exact", "stepwise"}
        ``"exact"``: the continuous limit dr -> 0, contacts solved as events
        (fast, default). ``"stepwise"``: the paper's sequential sweeps with fixed
        ``dr``.
    target_pvr : float
        Planar void ratio at which packing of a plane stops, in (0, 1) (default 0.30).
    mu : float
        Overlap factor of stacked planes, in [0, 1) (default 0.8, asphalt).
    eps : float
        Horizontal grid spacing of the sampling, mm (default 0.4).
    dz : float, optional
        Vertical spacing of sampling planes, mm (default ``eps``).
    shape : {"circle", "ellipse"}
        Particle shape of the packing: circles (spheres in 3D, default) or ellipses
        (ellipsoids in 3D).
    aspect_ratio : float
        Ratio of the major to the minor semi-axis of every ellipse, >= 1 (default 1).
    aspect_ratio_max : float, optional
        If given, each ellipse draws its aspect ratio uniformly in
        [``aspect_ratio``, ``aspect_ratio_max``]; else every ellipse has ``aspect_ratio``.
    orientation : float, optional
        Preferred direction of the major axes, degrees from the x axis; default
        ``None``: uniform in-plane orientation.
    orientation_spread : float
        Standard deviation of the direction about ``orientation``, degrees (default 0).
    third_axis : {"minor", "major", "mean"}
        Vertical semi-axis of the ellipsoid made from an ellipse: its minor
        in-plane semi-axis (default), its major one, or their geometric mean.
    packing : {"stacked", "direct3d"}
        ``"stacked"``: the ISA method, 2D planes stacked with overlap ``mu`` (default).
        ``"direct3d"``: touch-and-stop growth in the sample volume itself.
    target_void_ratio : float, optional
        Void ratio of the volume at which a ``direct3d`` packing stops, in (0, 1);
        default ``target_pvr``.
    window : {"complete", "stack"}
        Sampled window of a stacked sample. ``"complete"`` (default): the window of
        ``height`` where the stack is complete, [R, R + height] above the first plane
        with R the largest vertical semi-axis. ``"stack"``: the whole stack from its
        lowest particle bottom to its highest particle top, floating first and last
        layers included, so that the vertical profile shows the ends (the paper's
        bathtub); see :mod:`isa_data.generator.stacking`.
    stacking_rule : {"centred", "resting"}
        Where a plane's spheres lie relative to its height k_i (planes are stacked at
        k_{i+1} = k_i + h_max_i (1 - mu) either way). ``"centred"`` (default, the
        method file's reading): every sphere is centred on k_i. ``"resting"``: every
        sphere rests on the level k_i (centre at k_i + r, same x, y and radius), as
        particles laid on a surface; it takes the z excess of the directional
        connections in the interior of dense samples from about 10-35 % to about 0
        (README, section on the paper's configuration), and the sampled window starts
        2 R above the first plane instead of R.

    Examples
    --------
    >>> p = ISAParams(diameter=50, height=20, eps=0.5)
    >>> p.grid_shape
    (39, 99, 99)
    >>> ISAParams.from_json(p.to_json()) == p
    True
    >>> ISAParams(mu=1.2)
    Traceback (most recent call last):
    ...
    ValueError: ISAParams: mu = 1.2 is out of range; allowed 0 <= mu < 1.
    """

    domain: Literal["disc", "rectangle"] = "disc"
    diameter: float = 100.0
    width: float | None = None
    length: float | None = None
    height: float = 60.0
    n_first: int | None = None
    schedule: tuple[tuple[float, int], ...] | None = None
    r0: float = 0.01
    dr: float = 0.01
    r_max: float = 70.0
    growth: Literal["exact", "stepwise"] = "exact"
    target_pvr: float = 0.30
    mu: float = 0.8
    eps: float = 0.4
    dz: float | None = None
    shape: Literal["circle", "ellipse"] = "circle"
    aspect_ratio: float = 1.0
    aspect_ratio_max: float | None = None
    orientation: float | None = None
    orientation_spread: float = 0.0
    third_axis: Literal["minor", "major", "mean"] = "minor"
    packing: Literal["stacked", "direct3d"] = "stacked"
    target_void_ratio: float | None = None
    window: Literal["complete", "stack"] = "complete"
    stacking_rule: Literal["centred", "resting"] = "centred"

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.domain not in _DOMAINS:
            raise ValueError(
                f"ISAParams: domain = {self.domain!r} is not known; use one of {_DOMAINS}."
            )
        if self.growth not in _GROWTH:
            raise ValueError(
                f"ISAParams: growth = {self.growth!r} is not known; use one of {_GROWTH}."
            )
        for name, allowed in (("shape", _SHAPES), ("third_axis", _THIRD_AXES),
                              ("packing", _PACKINGS), ("window", _WINDOWS),
                              ("stacking_rule", _STACKING_RULES)):
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"ISAParams: {name} = {getattr(self, name)!r} is not known; "
                    f"use one of {allowed}."
                )
        for name in ("diameter", "height", "r0", "dr", "r_max", "target_pvr", "mu", "eps",
                     "aspect_ratio", "orientation_spread"):
            set_(self, name, _as_float(name, getattr(self, name)))
        for name in ("width", "length", "dz", "aspect_ratio_max", "orientation",
                     "target_void_ratio"):
            value = getattr(self, name)
            if value is not None:
                set_(self, name, _as_float(name, value))
        for name in ("diameter", "height", "r0", "dr", "r_max", "eps"):
            _positive(name, getattr(self, name))
        for name in ("width", "length", "dz"):
            if getattr(self, name) is not None:
                _positive(name, getattr(self, name))
        for name in ("diameter", "height", "r0", "dr", "eps", "width", "length", "dz"):
            _not_huge(name, getattr(self, name))
        if self.domain == "rectangle" and (self.width is None or self.length is None):
            raise ValueError(
                "ISAParams: domain = 'rectangle' needs both width and length (mm); "
                f"got width = {self.width}, length = {self.length}."
            )
        if not 0.0 <= self.mu < 1.0:
            raise ValueError(f"ISAParams: mu = {self.mu} is out of range; allowed 0 <= mu < 1.")
        if not 0.0 < self.target_pvr < 1.0:
            raise ValueError(
                f"ISAParams: target_pvr = {self.target_pvr} is out of range; "
                "allowed 0 < target_pvr < 1."
            )
        if self.aspect_ratio < 1.0:
            raise ValueError(
                f"ISAParams: aspect_ratio = {self.aspect_ratio} is out of range; allowed "
                "aspect_ratio >= 1 (major over minor semi-axis)."
            )
        if self.aspect_ratio_max is not None and self.aspect_ratio_max < self.aspect_ratio:
            raise ValueError(
                f"ISAParams: aspect_ratio_max = {self.aspect_ratio_max} is below aspect_ratio "
                f"= {self.aspect_ratio}; allowed aspect_ratio <= aspect_ratio_max."
            )
        if self.orientation_spread < 0.0:
            raise ValueError(
                f"ISAParams: orientation_spread = {self.orientation_spread} is out of range; "
                "allowed orientation_spread >= 0 (degrees)."
            )
        self._refuse_ignored_fields()
        if self.window == "stack" and self.packing != "stacked":
            raise ValueError(
                f"ISAParams: window = 'stack' keeps the ends of a stack of planes, but "
                f"packing = {self.packing!r} has none; use window = 'complete'."
            )
        if self.target_void_ratio is not None and not 0.0 < self.target_void_ratio < 1.0:
            raise ValueError(
                f"ISAParams: target_void_ratio = {self.target_void_ratio} is out of range; "
                "allowed 0 < target_void_ratio < 1."
            )
        if self.r0 > self.r_max:
            raise ValueError(
                f"ISAParams: r0 = {self.r0} mm is larger than r_max = {self.r_max} mm; "
                "allowed r0 <= r_max."
            )
        k_max = largest_aspect_ratio(self)
        if self.shape == "ellipse" and k_max * (self.r0 + self.dr) > self.r_max:
            # r_max caps the major semi-axis a = k b, and a seed's b starts at r0: the
            # growth rules could not both keep a <= r_max and b >= r0 (the exact rule
            # shrank such seeds, the stepwise rule overshot r_max).
            raise ValueError(
                f"ISAParams: r_max = {self.r_max} mm caps the major semi-axis, but a seed of "
                f"aspect ratio {k_max} grows from a = {k_max * (self.r0 + self.dr):g} mm "
                f"(aspect ratio x (r0 + dr)); allowed r_max >= {k_max * (self.r0 + self.dr):g}"
                " mm, or a smaller aspect ratio."
            )
        if self.n_first is not None:
            set_(self, "n_first", _as_count("n_first", self.n_first))
        if self.schedule is not None:
            set_(self, "schedule", _as_schedule(self.schedule))
        smallest = min(self.extent)
        if 2.0 * (self.r0 + self.dr) >= smallest:
            raise ValueError(
                f"ISAParams: r0 + dr = {self.r0 + self.dr} mm leaves no room in a domain "
                f"{smallest} mm across; allowed r0 + dr < {smallest / 2} mm."
            )
        across = min(_grid_count(s, self.eps) for s in self.extent)
        if across < _MIN_POINTS_ACROSS:
            raise ValueError(
                f"ISAParams: eps = {self.eps} mm is too coarse for a sample {smallest} mm "
                f"across ({across} grid points); allowed eps <= "
                f"{smallest / (_MIN_POINTS_ACROSS + 1):.4g} mm."
            )
        if _grid_count(self.height, self.dz_mm) < 1:
            raise ValueError(
                f"ISAParams: dz = {self.dz_mm} mm leaves no sampling plane in a height of "
                f"{self.height} mm; allowed dz < {self.height} mm."
            )

    def _refuse_ignored_fields(self) -> None:
        """A field the chosen packing would not read is an error, never silently ignored
        (``--aspect-ratio 2`` without ``--shape ellipse`` would otherwise give spheres)."""
        ignored = []
        if self.shape == "circle":
            defaults = {"aspect_ratio": 1.0, "aspect_ratio_max": None, "orientation": None,
                        "orientation_spread": 0.0, "third_axis": "minor"}
            ignored += [f"{k} = {getattr(self, k)!r}" for k, v in defaults.items()
                        if getattr(self, k) != v]
            why = "they shape ellipses; add shape = 'ellipse' (aspect_ratio = 1 gives circles)"
        if self.packing == "stacked" and self.target_void_ratio is not None:
            ignored.append(f"target_void_ratio = {self.target_void_ratio!r}")
            why = ("target_void_ratio stops a direct3d packing; a stacked one stops at "
                   "target_pvr")
        if self.packing == "direct3d" and self.stacking_rule != "centred":
            ignored.append(f"stacking_rule = {self.stacking_rule!r}")
            why = "a direct3d packing has no planes to stack"
        if ignored:
            raise ValueError(
                f"ISAParams: {', '.join(ignored)} would be ignored with shape = "
                f"{self.shape!r}, packing = {self.packing!r}: {why}."
            )

    # ------------------------------------------------------------------ derived values
    # extent, area (_Section), first_seeds, seed_schedule, seeds_for (_Seeds), dz_mm,
    # grid_shape, n_voxels (_Grid): shared with the views below.
    @property
    def parts(self) -> ParamParts:
        """The parameters split by the part of the generator that reads them.

        Examples
        --------
        >>> p = ISAParams(diameter=50, mu=0.5)
        >>> p.parts.stacking.mu, p.parts.packing.area == p.area
        (0.5, True)
        """
        return ParamParts(self.domain_params, self.packing_params, self.stacking_params,
                          self.sampling_params)

    @property
    def domain_params(self) -> DomainParams:
        """The sample's cross-section and window height."""
        return _view(DomainParams, self)

    @property
    def packing_params(self) -> PackingParams:
        """What a packer reads: domain, seeds, growth, shapes and the target."""
        return _view(PackingParams, self)

    @property
    def stacking_params(self) -> StackingParams:
        """What stacking planes reads: overlap, window height and window choice."""
        return _view(StackingParams, self)

    @property
    def sampling_params(self) -> SamplingParams:
        """What the sampler reads: domain, grid spacings and window."""
        return _view(SamplingParams, self)

    def planes_lower_bound(self) -> int:
        """Fewest planes a stack of these parameters can have.

        No circle is larger than ``r_max`` or half the domain's smaller side, so planes
        lie at least ``h (1 - mu)`` apart for that largest h, and the stack must rise
        to ``height + 2 h`` (see :mod:`isa_data.generator.stacking`).
        """
        h = min(self.r_max, min(self.extent) / 2.0)
        return max(1, math.ceil((self.height + 2.0 * h) / (h * (1.0 - self.mu))))

    def check_work(self, *, force: bool = False) -> None:
        """Raise WorkLimitError if these parameters ask for absurd work before any is done.

        Refused (unless ``force``): more seeds per generation than circles of radius
        ``r0 + dr`` fit in the domain, more than :data:`MAX_PLANES` planes or
        :data:`MAX_PARTICLES` particles for certain (lower bounds), or a target PVR below
        :data:`PVR_FLOOR`, where the packing of circles stalls (the last three for the
        stacked packing). The stacking checks its estimate again once the first planes
        are packed. A direct 3D packing is refused when it is expected to hold too many
        spheres (:func:`isa_data.generator.direct3d.check_work_3d`).

        Examples
        --------
        >>> ISAParams(mu=0.999999999999).check_work()  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        isa_data.params.WorkLimitError: ISAParams: mu = 0.999999999999 stacks at least ...
        >>> ISAParams().check_work()  # the default core: about 85 planes
        """
        if force:
            return
        if self.packing == "direct3d":  # its own work: seeds and spheres in the volume
            from .generator.direct3d import check_work_3d

            check_work_3d(self)
            return
        # A generation's seeds are disjoint circles of radius r0 + dr in the domain: more
        # than fit can never all be placed, and the packing tries 2,000 candidates per
        # missing seed before it gives up (for 1e12 seeds, for ever).
        fit = int(self.area / (math.pi * (self.r0 + self.dr) ** 2))
        for what, n in (("n_first", self.first_seeds),
                        *(("schedule seeds", n) for _, n in self.seed_schedule)):
            if n > fit:
                raise WorkLimitError(
                    f"ISAParams: {what} = {n:,} seeds per generation cannot all be placed: at "
                    f"most {fit:,} circles of radius r0 + dr = {self.r0 + self.dr:g} mm fit in "
                    f"the domain ({self.area:.6g} mm^2); give fewer seeds, or pass force=True "
                    "(CLI --force) to run anyway."
                )
        planes = self.planes_lower_bound()
        if planes > MAX_PLANES:
            raise WorkLimitError(
                f"ISAParams: mu = {self.mu} stacks at least {planes:,} planes (limit "
                f"{MAX_PLANES:,}): planes lie h_max (1 - mu) apart; use a smaller mu, or pass "
                "force=True (CLI --force) to run anyway."
            )
        particles = planes * self.first_seeds
        if particles > MAX_PARTICLES:
            raise WorkLimitError(
                f"ISAParams: {self.first_seeds:,} first seeds on each of at least {planes:,} "
                f"planes make at least {particles:,} particles (limit {MAX_PARTICLES:,}); "
                "give fewer seeds or a smaller sample, or pass force=True (CLI --force)."
            )
        if self.target_pvr < PVR_FLOOR and self.shape == "circle":  # measured for circles
            raise WorkLimitError(
                f"ISAParams: target_pvr = {self.target_pvr} is below {PVR_FLOOR}, where "
                "touch-and-stop packing stalls (no seed finds room; measured PVR 0.06-0.07 "
                "with r0 = 0.01 mm): each plane would pack for minutes and stop short of "
                "the target. Use target_pvr >= 0.07 (a larger mu lowers the air voids), or "
                "pass force=True (CLI --force) to run anyway."
            )

    def estimated_bytes(self) -> int:
        """Memory a sample needs while it is generated (voxel field and particles), bytes."""
        # 1 byte per voxel for the void field, one more for the matter scratch field;
        # particles: about 12 circles per first-generation seed per plane, 8 numbers each.
        nz = self.grid_shape[0]
        planes = max(nz * self.dz_mm / 1.0, 1.0, self.planes_lower_bound())
        particles = 12 * self.first_seeds * planes * 1.5
        return int(2 * self.n_voxels + particles * 8 * 8)

    def check_fits_memory(self, available: int | None = None) -> None:
        """Raise ValueError if a sample of these parameters would not fit in memory.

        Parameters
        ----------
        available : int, optional
            Bytes that may be used; default: the machine's available memory.
        """
        if available is None:
            available = _available_memory()
        need = self.estimated_bytes()
        if need > available and 2 * self.n_voxels < need / 2:
            raise ValueError(
                f"ISAParams: the particles of at least {self.planes_lower_bound():,} planes "
                f"(mu = {self.mu}) need about {need / 2**30:.1f} GiB, but only "
                f"{available / 2**30:.1f} GiB is available; use a smaller mu or sample."
            )
        if need > available:
            raise ValueError(
                f"ISAParams: eps = {self.eps} mm (dz = {self.dz_mm} mm) needs a grid of "
                f"{self.grid_shape[0]} x {self.grid_shape[1]} x {self.grid_shape[2]} points, "
                f"about {need / 2**30:.1f} GiB, but only {available / 2**30:.1f} GiB is "
                "available; use a larger eps or dz, or a smaller sample."
            )

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """Plain dict of every field (``None`` for defaults resolved at run time)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "schedule" and value is not None:
                value = [[bound, n] for bound, n in value]
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ISAParams:
        """Build from a mapping; unknown keys raise ValueError naming them."""
        known = cls.field_names()
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(
                f"ISAParams: unknown parameter(s) {', '.join(map(repr, unknown))}; "
                f"known: {', '.join(known)}."
            )
        return cls(**dict(data))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the parameters, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes: Any) -> ISAParams:
        """A copy with some parameters changed (validated again)."""
        return self.from_dict({**self.to_dict(), **changes})

    def to_json(self) -> str:
        """JSON text; floats are written with ``repr`` so they round-trip exactly."""
        return json.dumps(self.to_dict(), sort_keys=False)

    @classmethod
    def from_json(cls, text: str) -> ISAParams:
        """Parse the output of :meth:`to_json`."""
        try:
            data = json.loads(text)
        except RecursionError:
            # A record nested thousands deep (forged or damaged) exhausts the parser's stack.
            raise ValueError(
                "ISAParams: the JSON record is nested too deeply to be parameters (a flat "
                "object of name: value is expected); write it with ISAParams.to_json."
            ) from None
        if not isinstance(data, dict):
            raise ValueError(
                f"ISAParams: the JSON record is a {type(data).__name__}, not an object of "
                "name: value; write it with ISAParams.to_json."
            )
        return cls.from_dict(data)

    def to_toml(self) -> str:
        """TOML text (keys left at ``None`` are omitted: TOML has no null)."""
        lines = []
        for key, value in self.to_dict().items():
            if value is not None:
                lines.append(f"{key} = {_toml_value(value)}")
        return "\n".join(lines) + "\n"

    @classmethod
    def from_toml(cls, text: str) -> ISAParams:
        """Parse TOML text holding parameters at top level."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"ISAParams: the TOML text is not valid: {exc}") from None
        except RecursionError:
            raise ValueError(
                "ISAParams: the TOML text is nested too deeply to be parameters (flat "
                "name = value lines are expected)."
            ) from None
        return cls.from_dict(data)

    @classmethod
    def from_file(cls, path: str | Path) -> ISAParams:
        """Read parameters from a ``.toml`` or ``.json`` file."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ValueError(f"cannot read parameter file {str(path)!r}: {exc.strerror}") from None
        try:
            if path.suffix.lower() == ".json":
                try:
                    return cls.from_json(text)
                except json.JSONDecodeError as exc:
                    raise ValueError(f"not valid JSON: {exc}") from None
            return cls.from_toml(text)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------- views by part
# Frozen views of an ISAParams, one per part of the generator. Each carries the fields
# of ISAParams that its part reads, under the same names, so a function written for a
# view also takes a whole ISAParams. Views are made by ISAParams (validated there).
@dataclass(frozen=True, slots=True)
class DomainParams(_Section):
    """The sample's cross-section and window height (mm); see :class:`ISAParams`."""

    domain: str
    diameter: float
    width: float | None
    length: float | None
    height: float


@dataclass(frozen=True, slots=True)
class PackingParams(_Section, _Seeds):
    """What a packer reads (mm); see :class:`ISAParams`.

    The domain comes with it (a 2D packer fills the cross-section, a direct 3D packer
    the volume of ``height``).
    """

    domain: str
    diameter: float
    width: float | None
    length: float | None
    height: float
    n_first: int | None
    schedule: tuple[tuple[float, int], ...] | None
    r0: float
    dr: float
    r_max: float
    growth: str
    target_pvr: float
    shape: str
    aspect_ratio: float
    aspect_ratio_max: float | None
    orientation: float | None
    orientation_spread: float
    third_axis: str
    packing: str
    target_void_ratio: float | None


@dataclass(frozen=True, slots=True)
class StackingParams:
    """What stacking planes reads: overlap, window height (mm), window choice and where
    a plane's particles lie on it (``stacking_rule``)."""

    mu: float
    height: float
    window: str
    stacking_rule: str = "centred"


@dataclass(frozen=True, slots=True)
class SamplingParams(_Section, _Grid):
    """What the sampler reads: cross-section, height, grid spacings (mm) and window."""

    domain: str
    diameter: float
    width: float | None
    length: float | None
    height: float
    eps: float
    dz: float | None
    window: str


class ParamParts(NamedTuple):
    """An ISAParams split by part: ``domain, packing, stacking, sampling``."""

    domain: DomainParams
    packing: PackingParams
    stacking: StackingParams
    sampling: SamplingParams


def _view(cls: type, params: ISAParams) -> Any:
    return cls(**{f.name: getattr(params, f.name) for f in dataclasses.fields(cls)})


# ---------------------------------------------------------------------- helpers
def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:
            import numpy as np

            if isinstance(value, np.floating | np.integer) and not isinstance(value, np.bool_):
                value = float(value)
            else:
                raise TypeError
        except TypeError:
            raise ValueError(
                f"ISAParams: {name} = {value!r} is not a number; give a length in mm "
                "or a ratio as a plain number."
            ) from None
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"ISAParams: {name} = {value} is not finite; give a finite number.")
    return value


def _positive(name: str, value: float) -> None:
    if value <= 0:
        raise ValueError(f"ISAParams: {name} = {value} is out of range; allowed {name} > 0.")


def _not_huge(name: str, value: float | None) -> None:
    # r_max is a cap, not a size: a cap beyond the sample is harmless, but a length of
    # 1e308 mm overflows the area (1e308 ** 2) and the grid counts.
    if value is not None and value > MAX_LENGTH_MM:
        raise ValueError(
            f"ISAParams: {name} = {value:g} mm is out of range; allowed {name} <= "
            f"{MAX_LENGTH_MM:g} mm (1 km)."
        )


def _as_count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ValueError(f"ISAParams: {name} = {value!r} is not a whole number of seeds.")
    if value < 1:
        raise ValueError(f"ISAParams: {name} = {value} is out of range; allowed {name} >= 1.")
    return int(value)


def _as_schedule(rows: Any) -> tuple[tuple[float, int], ...]:
    try:
        out = tuple(
            (_as_float("schedule bound", b), _as_count("schedule seeds", n)) for b, n in rows
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"ISAParams: schedule = {rows!r} is not valid ({exc}); give rows "
            "[pvr_lower_bound, seeds], e.g. [[0.45, 200], [0.35, 400], [0.0, 600]]."
        ) from None
    bounds = [b for b, _ in out]
    if not out or bounds != sorted(bounds, reverse=True) or not all(0 <= b < 1 for b in bounds):
        raise ValueError(
            f"ISAParams: schedule = {rows!r} is not valid; give at least one row, bounds in "
            "[0, 1) in decreasing order, e.g. [[0.45, 200], [0.35, 400], [0.0, 600]]."
        )
    return out


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def _available_memory() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import os

    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
