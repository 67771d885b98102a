"""The continuous measures of a generated sample as labelled variables (no grid).

The numbers come from :mod:`isa_data.generator.geometry` (the particle layer); this
module only turns them into a Dataset with units, so that they sit next to the voxel
measures of :func:`isa_data.analyse` under their own names:

======================================  =====  ======================================
name                                    units  meaning
======================================  =====  ======================================
``continuous_air_voids`` (+ ``_se``)    1      void volume / window volume
``continuous_surface_area`` (+ ``_se``) mm2    sphere surface covered by no sphere
``continuous_specific_surface``         mm-1   surface area / window volume
``continuous_surface_per_void_volume``  mm-1   surface area / void volume
======================================  =====  ======================================

Each has a ``standard_error`` attribute (and the air voids and area an ``*_se``
variable too), the method and its options.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["CONTINUOUS_VARIABLES", "continuous_measures", "has_particles"]

#: Every name :func:`continuous_measures` returns.
CONTINUOUS_VARIABLES: tuple[str, ...] = (
    "continuous_air_voids",
    "continuous_air_voids_se",
    "continuous_surface_area",
    "continuous_surface_area_se",
    "continuous_specific_surface",
    "continuous_surface_per_void_volume",
)


def has_particles(ds: Any) -> bool:
    """True if a Dataset carries a particle table (``particle_x/y/z``) and its window."""
    names = getattr(ds, "variables", {})
    return (
        all(f"particle_{c}" in names for c in ("x", "y", "z"))
        and "isa_params" in getattr(ds, "attrs", {})
    )


def continuous_measures(
    source: Any,
    window: Any = None,
    *,
    line_spacing: float = 0.2,
    surface_step: float = 0.2,
    seed: int = 0,
    threads: int | None = None,
):
    """Grid-free air voids and void surface of a sample, from its particles.

    Parameters
    ----------
    source : xarray.Dataset or Particles
        A generated sample with its particle table (the window is read from its
        ``isa_params``), or a particle table (then ``window`` is required).
    window : Window, optional
        The sample window (:class:`isa_data.generator.geometry.Window`); default: the
        Dataset's.
    line_spacing, surface_step : float
        Quadrature spacings, mm (see :func:`~isa_data.generator.geometry.void_fraction`
        and :func:`~isa_data.generator.geometry.void_surface_area`).
    seed : int
        Seed of the quadrature shifts (same seed: bit-identical values).
    threads : int, optional
        Worker threads.

    Returns
    -------
    xarray.Dataset
        The scalars of :data:`CONTINUOUS_VARIABLES` with CF ``units`` and
        ``long_name``, a ``standard_error`` attribute, and the method options.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.generator.geometry import Window
    >>> from isa_data.generator.particles import Particles
    >>> p = Particles.spheres(np.zeros(1), np.zeros(1), np.full(1, 2.0), np.ones(1))
    >>> out = continuous_measures(p, Window.rectangle(4.0, 4.0, 4.0))
    >>> round(float(out.continuous_surface_area), 4), out.continuous_surface_area.units
    (12.5664, 'mm2')
    """
    import xarray as xr

    from .. import schema
    from ..generator.geometry import Window, continuous_geometry
    from ..generator.particles import Particles

    if isinstance(source, Particles):
        if window is None:
            raise ValueError(
                "continuous_measures: a particle table needs window=Window.disc(...) or "
                "Window.rectangle(...)."
            )
        particles = source
    elif isinstance(source, xr.Dataset):
        particles = Particles.from_variables(source)
        window = Window.from_attrs(source.attrs) if window is None else window
    else:
        raise ValueError(
            f"continuous_measures takes a sample Dataset or a Particles table; got "
            f"{type(source).__name__}."
        )
    g = continuous_geometry(
        particles, window, line_spacing=line_spacing, surface_step=surface_step, seed=seed,
        threads=threads,
    )
    common = {"method": g.options["method"], "seed": int(seed), **window.to_attrs()}
    vol = {"line_spacing_mm": float(line_spacing)}
    surf = {"surface_step_mm": float(surface_step)}
    out = xr.Dataset(
        {
            "continuous_air_voids": (
                (), g.air_voids, {**common, **vol, "standard_error": g.air_voids_se},
            ),
            "continuous_air_voids_se": ((), g.air_voids_se, common),
            "continuous_surface_area": (
                (), g.surface_area,
                {**common, **surf, "standard_error": g.surface_area_se},
            ),
            "continuous_surface_area_se": ((), g.surface_area_se, common),
            "continuous_specific_surface": (
                (), g.specific_surface,
                {**common, **surf, "standard_error": g.specific_surface_se,
                 "window_volume_mm3": g.window_volume},
            ),
            "continuous_surface_per_void_volume": (
                (), g.surface_per_void_volume,
                {**common, **vol, **surf, "standard_error": g.surface_per_void_volume_se,
                 "void_volume_mm3": g.void_volume},
            ),
        }
    )
    for name in CONTINUOUS_VARIABLES:
        out[name].attrs = {k: (float(v) if isinstance(v, np.floating) else v)
                           for k, v in out[name].attrs.items()}
    return schema.annotate(out)
