"""The whole ISA generation path: parameters and seed -> labelled sample Dataset."""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import xarray as xr

from .._threads import resolve_threads
from .._version import __version__
from ..params import ISAParams
from ..schema import annotate, voxel_dataset
from .sampling import grid_axes, sample_spheres, section_mask
from .stacking import Stack, as_seed_sequence, build_stack, particle_heights

__all__ = ["generate", "seed_attrs", "stack_particles"]

Progress = Callable[[str, int, int], None]


def stack_particles(stack: Stack) -> dict[str, np.ndarray]:
    """Every sphere of a stack as flat arrays; z measured from the window bottom (mm)."""
    counts = [p.r.size for p in stack.planes]
    z = particle_heights(stack.heights, [p.r for p in stack.planes], stack.rule)
    return {
        "x": np.concatenate([p.x for p in stack.planes]),
        "y": np.concatenate([p.y for p in stack.planes]),
        "z": z - stack.window_bottom,
        "r": np.concatenate([p.r for p in stack.planes]),
        "plane": np.repeat(np.arange(len(counts), dtype=np.int32), counts),
        "generation": np.concatenate([p.generation for p in stack.planes]),
    }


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


def generate(
    params: ISAParams | None = None,
    seed: int | np.random.SeedSequence = 0,
    *,
    threads: int | None = None,
    progress: Progress | None = None,
) -> xr.Dataset:
    """Generate one ISA virtual sample.

    Packs planes (:func:`isa_data.pack_plane`), stacks them with overlap ``mu``
    (:mod:`isa_data.generator.stacking`) and samples the union of spheres on the grid of
    spacing ``eps`` (``dz`` between slices).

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

    Returns
    -------
    xarray.Dataset
        ``void`` and ``mask`` (bool, dims z, y, x, coordinates in mm), the particle
        table (dim ``particle``), per-plane records (dim ``plane``), ``air_voids`` and
        ``air_voids_profile`` (dim z); global attrs with the parameters (JSON), the
        seed, the package and schema versions.

    Raises
    ------
    ValueError
        If the grid would not fit in the available memory, or the seed is invalid.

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
    if params.shape != "circle" or params.packing != "stacked":
        raise ValueError(
            f"ISAParams: shape = {params.shape!r}, packing = {params.packing!r} is not "
            "generated yet; use shape = 'circle' and packing = 'stacked'."
        )
    params.check_fits_memory()
    threads = resolve_threads(threads)
    stack = build_stack(params, seed, threads=threads, progress=progress)
    parts = stack_particles(stack)

    z, y, x = grid_axes(params)
    inside = (parts["z"] + parts["r"] >= 0.0) & (parts["z"] - parts["r"] <= params.height)
    centres = np.column_stack([parts["x"][inside], parts["y"][inside], parts["z"][inside]])
    if progress is not None:
        progress("sampling", 0, 1)
    field = sample_spheres(z, y, x, centres, parts["r"][inside], threads=threads)
    mask2d = section_mask(params, y, x)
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
        "sampled_window": (
            "[2 r_max, 2 r_max + height] of the stack (spheres resting on their planes); "
            "z from its bottom" if stack.rule == "resting"
            else "[r_max, r_max + height] of the stack; z from its bottom"),
    }
    ds = voxel_dataset(field, mask, z=z, y=y, x=x, attrs=attrs, trusted=True)
    per_slice = mask2d.sum()
    ds["air_voids"] = ((), float(field.sum()) / float(per_slice * z.size))
    ds["air_voids_profile"] = ("z", field.sum(axis=(1, 2)) / float(per_slice))
    for name, values in parts.items():
        ds[f"particle_{name}"] = ("particle", values)
    planes = stack.planes
    ds["plane_height"] = ("plane", stack.heights - stack.window_bottom)
    ds["plane_h_max"] = ("plane", np.array([p.h_max for p in planes]))
    ds["plane_pvr"] = ("plane", np.array([p.pvr for p in planes]))
    ds["plane_circle_count"] = ("plane", np.array([p.r.size for p in planes], dtype=np.int32))
    ds["plane_generations"] = ("plane", np.array([p.n_generations for p in planes], dtype=np.int32))
    ds["plane_reached_target"] = ("plane", np.array([p.reached_target for p in planes]))
    return annotate(ds)
