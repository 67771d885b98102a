"""The whole ISA generation path: parameters and seed -> labelled sample Dataset.

Whatever packer made them (stacked planes or a direct 3D packing), the particles
arrive as one :class:`~isa_data.generator.particles.Particles` table with z measured
from the bottom of the sampled window; the sampler and the Dataset's ``particle_*``
variables take that table.
"""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import xarray as xr

from .._threads import resolve_threads
from .._version import __version__
from ..params import ISAParams
from ..schema import annotate, voxel_dataset
from .particles import Particles
from .sampling import grid_axes, sample_particles, section_mask, window_z
from .stacking import Stack, as_seed_sequence, build_stack

__all__ = ["generate", "seed_attrs"]

Progress = Callable[[str, int, int], None]
Seed = int | np.random.SeedSequence


def seed_attrs(seed: int | np.random.SeedSequence) -> dict[str, str | int]:
    """Attributes that identify the random stream of a sample exactly."""
    seq = as_seed_sequence(seed)
    out: dict[str, str | int] = {
        "seed_entropy": str(seq.entropy),
        "seed_spawn_key": json.dumps(list(seq.spawn_key)),
    }
    if not isinstance(seed, np.random.SeedSequence):
        out["seed"] = int(seed)
    return out


@dataclass(frozen=True, slots=True)
class _Packed:
    """The particles of a sample and the window they are sampled in.

    ``particles`` has z from the window bottom; ``z`` is the grid's z axis in the same
    coordinates; ``stack`` is None for a packing without planes.
    """

    particles: Particles
    z: np.ndarray
    window_text: str
    stack: Stack | None = None
    bottom: float = 0.0


#: The complete window's attribute, unchanged since the first schema.
_COMPLETE_TEXT = "[r_max, r_max + height] of the stack; z from its bottom"
#: The complete window of particles resting on their planes (stacking_rule).
_RESTING_TEXT = ("[2 r_max, 2 r_max + height] of the stack (particles resting on their "
                 "planes); z from its bottom")


def _stacked(params: ISAParams, seed: Seed, threads: int, progress: Progress | None, *,
             force: bool = False) -> _Packed:
    stack = build_stack(params, seed, threads=threads, progress=progress, force=force)
    lo, hi = stack.window(params.stacking_params)
    if params.window == "complete":
        text = _COMPLETE_TEXT if stack.rule == "centred" else _RESTING_TEXT
        return _Packed(stack.particles(bottom=lo), grid_axes(params.sampling_params)[0],
                       text, stack, lo)
    z = window_z(params.sampling_params, shift=stack.window_bottom - lo, length=hi - lo)
    text = (f"stack: [lowest particle bottom, highest particle top] = [{lo!r}, {hi!r}] mm "
            "of the stack, floating first and last layers included; z from its bottom")
    return _Packed(stack.particles(bottom=lo), z, text, stack, lo)


def _direct3d(params: ISAParams, seed: Seed, threads: int, progress: Progress | None, *,
              force: bool = False) -> _Packed:
    if importlib.util.find_spec(f"{__package__}.direct3d") is None:
        raise ValueError(
            "ISAParams: packing = 'direct3d' needs the direct 3D packer "
            "(isa_data.generator.direct3d), which this version does not have; use "
            "packing = 'stacked'."
        )
    from .direct3d import pack_direct3d

    parts = pack_direct3d(params, seed, threads=threads, progress=progress, force=force)
    return _Packed(parts, grid_axes(params.sampling_params)[0],
                   "[0, height] of the packed volume; z from its bottom")


#: The packers generate() knows, by ``params.packing``.
_PACKERS = {"stacked": _stacked, "direct3d": _direct3d}


def generate(
    params: ISAParams | None = None,
    seed: int | np.random.SeedSequence = 0,
    *,
    threads: int | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> xr.Dataset:
    """Generate one ISA virtual sample.

    Packs the particles (``packing = "stacked"``: planes packed by
    :func:`isa_data.pack_plane` and stacked with overlap ``mu``, see
    :mod:`isa_data.generator.stacking`; ``"direct3d"``: grown in the volume itself)
    and samples their union on the grid of spacing ``eps`` (``dz`` between slices) in
    the sampled window (``params.window``).

    Parameters
    ----------
    params : ISAParams, optional
        Sample parameters; default ``ISAParams()`` (a 100 mm core, 60 mm high).
    seed : int or numpy.random.SeedSequence
        Seed of the sample. The same parameters and seed give a bit-identical
        Dataset whatever the number of threads.
    threads : int, optional
        Threads for packing and sampling (default: all CPUs).
    progress : callable, optional
        Called as ``progress(stage, done, total)`` during long work.
    force : bool
        Run even if the work estimated from the parameters (planes, particles, a
        target PVR where packing stalls) is above the limits of :mod:`isa_data.params`.

    Returns
    -------
    xarray.Dataset
        ``void`` and ``mask`` (bool, dims z, y, x, coordinates in mm), the particle
        table (dim ``particle``), per-plane records (dim ``plane``, stacked samples
        only), ``air_voids`` and ``air_voids_profile`` (dim z); global attrs with the
        parameters (JSON), the seed, the sampled window, the package and schema
        versions.

    Raises
    ------
    ValueError
        If the grid would not fit in the available memory, the seed is invalid, or
        the shape or packing asked for has no packer in this version.
    WorkLimitError
        If the estimated work is absurd (see ``force``); a ValueError.

    Examples
    --------
    >>> from isa_data import ISAParams, generate
    >>> ds = generate(ISAParams(diameter=10, height=4, eps=0.5), seed=1)
    >>> ds.void.dims
    ('z', 'y', 'x')
    >>> bool(0 < ds.air_voids < 1)
    True
    """
    params = ISAParams() if params is None else params
    if not isinstance(params, ISAParams):
        raise ValueError(f"params must be an ISAParams, got {type(params).__name__}.")
    params.check_work(force=force)
    params.check_fits_memory()
    threads = resolve_threads(threads)
    packed = _PACKERS[params.packing](params, seed, threads, progress, force=force)
    z = packed.z
    if params.window != "complete":
        params.replace(height=float(z[-1] - z[0]) + params.dz_mm).check_fits_memory()
    _, y, x = grid_axes(params.sampling_params)
    parts = packed.particles
    # Only particles that reach the window can cover a grid point.
    inside = (parts.z + parts.c >= z[0]) & (parts.z - parts.c <= z[-1])
    if progress is not None:
        progress("sampling", 0, 1)
    field = sample_particles(z, y, x, parts.select(inside), threads=threads)
    mask2d = section_mask(params.sampling_params, y, x)
    np.logical_not(field, out=field)  # matter -> void, in place: one field in memory
    field &= mask2d
    mask = np.broadcast_to(mask2d, field.shape)
    if progress is not None:
        progress("sampling", 1, 1)

    attrs = {
        "title": "ISA virtual sample",
        "isa_kind": "virtual",
        "source": "isa-data ISA generator (Chiarelli, Dawson & Garcia 2015)",
        "isa_params": params.to_json(),
        **seed_attrs(seed),
        "isa_data_version": __version__,
        "history": f"isa-data {__version__}: isa_data.generate",
        "sampled_window": packed.window_text,
    }
    ds = voxel_dataset(field, mask, z=z, y=y, x=x, attrs=attrs, trusted=True)
    per_slice = mask2d.sum()
    ds["air_voids"] = ((), float(field.sum()) / float(per_slice * z.size))
    ds["air_voids_profile"] = ("z", field.sum(axis=(1, 2)) / float(per_slice))
    for name, values in parts.to_variables().items():
        ds[f"particle_{name}"] = ("particle", values)
    if packed.stack is not None:
        _plane_records(ds, packed.stack, packed.bottom)
    return annotate(ds)


def _plane_records(ds: xr.Dataset, stack: Stack, bottom: float) -> None:
    """The ``plane_*`` variables of a stacked sample, in place."""
    planes = stack.planes
    ds["plane_height"] = ("plane", stack.heights - bottom)
    ds["plane_h_max"] = ("plane", np.array([p.h_max for p in planes]))
    if not all(p.is_circular for p in planes):
        ds["plane_h_max"].attrs["long_name"] = "largest vertical semi-axis in the plane"
    ds["plane_pvr"] = ("plane", np.array([p.pvr for p in planes]))
    ds["plane_circle_count"] = ("plane", np.array([len(p) for p in planes], dtype=np.int32))
    ds["plane_generations"] = ("plane", np.array([p.n_generations for p in planes], dtype=np.int32))
    ds["plane_reached_target"] = ("plane", np.array([p.reached_target for p in planes]))
