"""Analyse any void field the way CT studies do (section 4 of the ISA method).

Plain functions on arrays: a boolean ``void`` field, a boolean sample ``mask`` and the
grid ``spacing`` (dz, dy, dx) in mm (anisotropic allowed). Nothing assumes the field
came from the ISA generator, so CT stacks go through the same code.
:func:`analyse` runs them all on a sample Dataset and adds the results as labelled
variables with units.

Conventions shared by all measures: only points inside the mask belong to the sample;
neighbours outside the field or outside the mask count as non-void; the outer boundary
of the sample is not void surface; the window volume is the mask volume.
"""

from .coordination import Coordination, coordination, delta_anisotropy, directional_connections
from .dataset import analyse
from .distance import MatterDistance, matter_distance
from .lattice import LatticeCounts, lattice_counts
from .porosity import RadialProfile, air_voids, air_voids_profile, mask_centroid, radial_air_voids
from .surface import Surface, crofton_weights, face_count_area, surface_area
from .voids import Voids, label_voids, void_table, voids
from .weibull import WeibullFit, WeibullTest, fit_weibull, weibull_gof

__all__ = [
    "Coordination",
    "LatticeCounts",
    "MatterDistance",
    "RadialProfile",
    "Surface",
    "Voids",
    "WeibullFit",
    "WeibullTest",
    "air_voids",
    "air_voids_profile",
    "analyse",
    "coordination",
    "crofton_weights",
    "delta_anisotropy",
    "directional_connections",
    "face_count_area",
    "fit_weibull",
    "label_voids",
    "lattice_counts",
    "mask_centroid",
    "matter_distance",
    "radial_air_voids",
    "surface_area",
    "void_table",
    "voids",
    "weibull_gof",
]
