"""The labelled layer: run every analysis on a sample Dataset and add the results.

Names, units and long names come from :data:`isa_data.schema.VARIABLES`; the options
an analysis ran with are stored in the attributes of its results and, all together,
in the Dataset attribute ``analysis_options`` (JSON).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import xarray as xr

from .. import schema
from .coordination import coordination, delta_anisotropy, directional_connections
from .distance import matter_distance
from .lattice import lattice_counts
from .porosity import air_voids, air_voids_profile, radial_air_voids
from .surface import surface_from_counts
from .voids import voids
from .weibull import fit_weibull, weibull_gof

__all__ = ["ANALYSIS_VARIABLES", "analyse"]

#: Every name :func:`analyse` adds (data variables and new coordinates).
ANALYSIS_VARIABLES: tuple[str, ...] = (
    "air_voids",
    "air_voids_profile",
    "radius",
    "radial_air_voids",
    "radial_air_voids_mean",
    "cn",
    "cn_histogram",
    "cn_mean",
    "axis",
    "delta",
    "anisotropy",
    "delta_anisotropy",
    "void_label",
    "void_voxels",
    "void_volume",
    "void_lambda",
    "void_extent",
    "void_touches_top",
    "void_touches_bottom",
    "void_touches_side",
    "void_count",
    "void_points",
    "largest_void_share",
    "weibull_beta",
    "weibull_theta",
    "weibull_ks_statistic",
    "weibull_ks_pvalue",
    "weibull_ks_statistic_naive",
    "weibull_ks_pvalue_naive",
    "weibull_discrete_beta",
    "weibull_discrete_theta",
    "percolates",
    "effective_air_voids",
    "effective_air_voids_profile",
    "surface_area",
    "specific_surface",
    "surface_per_void_volume",
    "matter_distance",
    "matter_distance_mean",
    "matter_distance_max",
    "matter_distance_histogram",
)


def analyse(
    ds: xr.Dataset,
    *,
    connectivity: int = 26,
    radial_bin_mm: float = 2.0,
    distance_bin_mm: float | None = None,
    min_void_voxels: int = 1,
    weibull_min_voxels: int | None = None,
    weibull_test: str = "bootstrap",
    weibull_resamples: int = 199,
    weibull_seed: int | None = None,
    continuous: bool = False,
    threads: int | None = None,
) -> xr.Dataset:
    """Analyse a sample's void structure; return the Dataset with every result added.

    Parameters
    ----------
    ds : xarray.Dataset
        An isa-data sample: boolean ``void`` and ``mask`` on (z, y, x), evenly spaced
        coordinates in mm (generated, or a CT import).
    connectivity : {26, 18, 6}
        Neighbourhood of the coordination numbers (default 26, the paper's). Voids are
        always 6-connected, as in the paper.
    radial_bin_mm : float
        Annulus width of the radial profile, mm (default 2).
    distance_bin_mm : float, optional
        Bin width of the matter-distance histogram, mm (default: the largest grid step).
    min_void_voxels : int
        Voids with fewer points are left out of the per-void table and the Weibull fit
        (default 1: keep all, as the paper).
    weibull_min_voxels : int, optional
        Smallest void (grid points) entering the Weibull fits and the test (default:
        ``min_void_voxels``, so every void of the table, as the paper). Larger values
        leave out the smallest voids, whose sizes depend most on how the grid met
        them; the test's law is then truncated there (see
        :func:`isa_data.analysis.weibull_gof`). Must be >= ``min_void_voxels``.
    weibull_test : {"bootstrap", "none"}
        The valid goodness-of-fit test of ``weibull_ks_pvalue``: a parametric bootstrap
        of the KS distance to the fitted discretised Weibull law, the fit redone on
        every resample (default); "none" leaves it NaN (the paper's naive KS,
        ``weibull_ks_pvalue_naive``, is always computed).
    weibull_resamples : int
        Bootstrap resamples (default 199; about 1 ms each).
    weibull_seed : int, optional
        Seed of the bootstrap's random stream: one seed, one p-value. Default: drawn
        from the sample's own seed (``seed_entropy``, ``seed_spawn_key``), so that the
        members of a study run independent tests; 0 for a sample without one (a CT scan).
    continuous : bool
        Also add the grid-free measures from the particle table when the Dataset
        carries one (:func:`isa_data.analysis.continuous.continuous_measures`:
        ``continuous_air_voids``, ``continuous_surface_area``, ...). Default False:
        on the default sample they cost about 1.7 s (1.9 s of CPU), about 3 times the
        whole voxel analysis (0.5 s). Recorded in ``analysis_options``.
    threads : int, optional
        Worker threads (default: all usable CPUs).

    Returns
    -------
    xarray.Dataset
        A shallow copy of ``ds`` with the variables of :data:`ANALYSIS_VARIABLES`
        (values already present under these names, e.g. the generator's ``air_voids``,
        are replaced by the measured ones). The radial profile is taken about the
        centroid of the mask (x = y = 0 for a generated disc); its position is in the
        attributes ``axis_y`` and ``axis_x`` (mm) of ``radial_air_voids``.

    Notes
    -----
    Decisions shared by every measure, so that virtual samples and CT stacks are
    measured alike:

    * Only points inside the mask belong to the sample; void outside it is ignored.
    * Neighbours outside the field or outside the mask count as non-void (coordination
      numbers, delta) and are not matter either (surface, matter distance).
    * The surface is the void-matter interface inside the mask: the outer boundary of
      the sample is not void surface. The window volume is the mask volume (sample
      points times voxel volume). Method: Crofton intersection counting over 49
      lattice directions (:mod:`isa_data.analysis.surface`).
    * Voids are 6-connected. "Top" and "bottom" are the highest and lowest planes
      holding sample points; a void touches the side if it reaches the lateral
      boundary of the mask (for a disc, its mantle) or of the field.
    * The per-void dimension is called ``void_label`` (its coordinate holds the
      labels), because ``void`` already names the voxel field.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.schema import voxel_dataset
    >>> c = np.arange(8) * 0.5
    >>> void = np.zeros((8, 8, 8), bool); void[2:6, 2:6, 2:6] = True
    >>> out = analyse(voxel_dataset(void, np.ones_like(void), z=c, y=c, x=c))
    >>> float(out.air_voids), int(out.void_count), float(out.delta.sel(axis="z"))
    (0.125, 1, 0.75)
    """
    schema.require_voxel_field(ds)
    weib_min, test = _weibull_options(min_void_voxels, weibull_min_voxels, weibull_test,
                                      weibull_resamples)
    spacing = schema.spacing(ds)
    void = np.ascontiguousarray(ds["void"].values)
    # Not made contiguous: a z-broadcast mask (generator, CT import) stays one plane.
    mask = np.asarray(ds["mask"].values)
    if void.dtype != bool or mask.dtype != bool:
        raise ValueError(
            f"'void' and 'mask' must be boolean; got {void.dtype} and {mask.dtype}. "
            "Open samples with isa_data.open_sample, which restores them."
        )

    counts = lattice_counts(void, mask, connectivity=connectivity, threads=threads)
    # Labelled slab by slab: no label field of the whole sample is ever held.
    table = voids(void, mask, spacing, min_voxels=min_void_voxels, threads=threads)
    radial = radial_air_voids(void, mask, spacing, bin_width=radial_bin_mm, threads=threads)
    dist = matter_distance(void, mask, spacing, bin_width=distance_bin_mm, threads=threads)

    coord = coordination(void, mask, connectivity=connectivity, counts=counts)
    delta = directional_connections(void, mask, counts=counts)
    # One slice has no z neighbours: delta z would read 0 and the z anisotropy -100 %,
    # and every void would touch "bottom" and "top" (the same slice) and percolate.
    z_slices = int(np.count_nonzero(counts.mask_per_z))
    z_note = {}
    if z_slices < 2:
        delta = np.array(delta, dtype=np.float64)
        delta[2] = np.nan
        z_note = {"z_measures": f"undefined: {z_slices} slice holds sample points, z needs two"}
        warnings.warn(
            f"the sample has {z_slices} slice holding sample points; z measures need two: "
            "delta z and the z anisotropy are NaN, and percolates and the effective air "
            "voids (bottom to top) say nothing along z.",
            UserWarning,
            stacklevel=2,
        )
    surf = surface_from_counts(counts, spacing)
    fitted = table.voxels >= weib_min
    # lambda stays V / V_max of the whole table: the largest void always enters the fit.
    weib = fit_weibull(table.lam[fitted])
    weibull_seed = _weibull_seed(ds, weibull_seed)
    gof = weibull_gof(table.voxels[fitted], min_voxels=weib_min,
                      resamples=weibull_resamples, seed=weibull_seed) if test else None
    nan = float("nan")
    void_points = int(counts.void_per_z.sum())

    y0, x0 = float(ds["y"].values[0]), float(ds["x"].values[0])
    axis_y = y0 + radial.centre[0] * spacing[1]
    axis_x = x0 + radial.centre[1] * spacing[2]
    options = {
        "connectivity": int(connectivity),
        "void_connectivity": 6,
        "radial_bin_mm": float(radial_bin_mm),
        "distance_bin_mm": float(dist.bin_width),
        "min_void_voxels": int(min_void_voxels),
        "surface_method": "Crofton intersection counting, 49 lattice directions",
        "weibull_min_voxels": int(weib_min),
        "weibull_fit": "maximum likelihood of lambda = V / V_max (continuous law: the "
                       "paper's protocol) for weibull_beta/theta; of the rounded, truncated "
                       "Weibull law of V in voxels for weibull_discrete_beta/theta",
        "weibull_test": (
            "parametric bootstrap of the KS distance to the fitted rounded Weibull law of "
            "the void sizes in voxels (V = round(v), conditioned on V >= "
            "weibull_min_voxels), fit redone on each resample" if test else "none"),
        "weibull_resamples": int(weibull_resamples) if test else 0,
        "weibull_seed": int(weibull_seed),
    }
    void_attrs = {"connectivity": 6, "min_void_voxels": int(min_void_voxels)}
    fit_attrs = {**void_attrs, "weibull_min_voxels": int(weib_min),
                 "voids_fitted": int(fitted.sum())}
    test_attrs = {**fit_attrs, "resamples": int(weibull_resamples) if test else 0,
                  "seed": int(weibull_seed)}
    edges = dist.bin_edges
    new = xr.Dataset(
        {
            "air_voids": ((), air_voids(void, mask, counts=counts)),
            "air_voids_profile": (("z",), air_voids_profile(void, mask, counts=counts)),
            "radial_air_voids": (
                ("z", "radius"),
                radial.per_plane,
                {"bin_width_mm": radial.bin_width, "axis_y": axis_y, "axis_x": axis_x},
            ),
            "radial_air_voids_mean": (
                ("radius",),
                radial.mean,
                {"bin_width_mm": radial.bin_width, "axis_y": axis_y, "axis_x": axis_x},
            ),
            "cn_histogram": (("cn",), coord.histogram, {"connectivity": int(connectivity)}),
            "cn_mean": ((), coord.mean, {"connectivity": int(connectivity)}),
            "delta": (("axis",), delta, z_note),
            "delta_anisotropy": (("anisotropy",), delta_anisotropy(delta), z_note),
            "void_voxels": (("void_label",), table.voxels, void_attrs),
            "void_volume": (("void_label",), table.volume, void_attrs),
            "void_lambda": (("void_label",), table.lam, void_attrs),
            "void_extent": (("void_label", "axis"), table.extent, void_attrs),
            "void_touches_top": (("void_label",), table.touches_top, void_attrs),
            "void_touches_bottom": (("void_label",), table.touches_bottom, void_attrs),
            "void_touches_side": (("void_label",), table.touches_side, void_attrs),
            "void_count": ((), table.count, {**void_attrs, "count_all_sizes": table.total_count}),
            "void_points": ((), void_points),
            "largest_void_share": ((), _largest_share(table.voxels, void_points)),
            "weibull_beta": ((), weib.beta, fit_attrs),
            "weibull_theta": ((), weib.theta, fit_attrs),
            "weibull_ks_statistic": ((), gof.statistic if gof else nan, test_attrs),
            "weibull_ks_pvalue": ((), gof.pvalue if gof else nan, test_attrs),
            "weibull_ks_statistic_naive": ((), weib.ks_statistic, fit_attrs),
            "weibull_ks_pvalue_naive": ((), weib.ks_pvalue, fit_attrs),
            "weibull_discrete_beta": ((), gof.beta if gof else nan, test_attrs),
            "weibull_discrete_theta": ((), gof.theta if gof else nan, test_attrs),
            "percolates": ((), table.percolates, {"connectivity": 6, **z_note}),
            "effective_air_voids": (
                (), table.effective_air_voids, {"connectivity": 6, **z_note}),
            "effective_air_voids_profile": (
                ("z",),
                table.effective_profile,
                {"connectivity": 6, **z_note},
            ),
            "surface_area": ((), surf.area, {"method": options["surface_method"]}),
            "specific_surface": (
                (),
                surf.specific_surface,
                {"window_volume_mm3": surf.window_volume},
            ),
            "surface_per_void_volume": (
                (),
                surf.surface_per_void_volume,
                {"void_volume_mm3": surf.void_volume},
            ),
            "matter_distance_mean": ((), dist.mean),
            "matter_distance_max": ((), dist.max),
            "matter_distance_histogram": (
                ("matter_distance",),
                dist.histogram,
                {"bin_width_mm": dist.bin_width},
            ),
        },
        coords={
            "radius": ("radius", radial.radius),
            "cn": ("cn", np.arange(27)),
            "axis": ("axis", np.array(["x", "y", "z"])),
            "anisotropy": ("anisotropy", np.array(["x_y", "z_xy"])),
            "void_label": ("void_label", table.label),
            "matter_distance": ("matter_distance", 0.5 * (edges[:-1] + edges[1:])),
        },
    )
    out = ds.copy(deep=False)
    out = out.drop_vars([v for v in ANALYSIS_VARIABLES if v in out.variables])
    out = out.assign_coords(new.coords).assign(new.data_vars)
    out = _add_continuous(out, ds, continuous, options, threads)
    out.attrs = dict(ds.attrs)
    out.attrs["analysis_options"] = json.dumps(options)
    for name in ANALYSIS_VARIABLES:
        out[name].attrs.pop("units", None)
        out[name].attrs.pop("long_name", None)
    return schema.annotate(out)


def _add_continuous(out: xr.Dataset, ds: xr.Dataset, continuous: bool, options: dict,
                    threads: int | None) -> xr.Dataset:
    """The grid-free measures from the particles, when asked for and available."""
    from .continuous import CONTINUOUS_VARIABLES, continuous_measures, has_particles

    if not isinstance(continuous, bool):
        raise ValueError(f"continuous = {continuous!r} must be True or False.")
    out = out.drop_vars([v for v in CONTINUOUS_VARIABLES if v in out.variables])
    added = continuous and has_particles(ds)
    if continuous and not added:
        warnings.warn(
            "continuous = True, but the sample has no particle table (a CT scan, or a file "
            "saved without particles): the grid-free values are not computed.",
            UserWarning,
            stacklevel=3,
        )
    options["continuous"] = bool(continuous)
    options["continuous_added"] = bool(added)
    if added:
        extra = continuous_measures(ds, threads=threads)
        options["continuous_method"] = extra["continuous_air_voids"].attrs["method"]
        out = out.assign(extra.data_vars)
    return out


def _weibull_seed(ds: xr.Dataset, seed: int | None) -> int:
    """The bootstrap's seed: the one given, else one drawn from the sample's own seed."""
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"weibull_seed must be a whole number >= 0; got {seed!r}.")
        return int(seed)
    entropy = ds.attrs.get("seed_entropy")
    if entropy is None:
        return 0
    key = tuple(json.loads(ds.attrs.get("seed_spawn_key", "[]")))
    # A child stream of the sample's seed that nothing else draws from.
    seq = np.random.SeedSequence(int(entropy), spawn_key=(*key, 0x5EED))
    return int(seq.generate_state(1, np.uint32)[0])


def _weibull_options(min_void_voxels: int, weibull_min_voxels: int | None, test: str,
                     resamples: int) -> tuple[int, bool]:
    """The smallest void entering the Weibull fits, and whether to run the test."""
    m = min_void_voxels if weibull_min_voxels is None else weibull_min_voxels
    if int(m) != m or m < max(1, min_void_voxels):
        raise ValueError(
            f"weibull_min_voxels must be a whole number >= min_void_voxels "
            f"({min_void_voxels}); got {weibull_min_voxels!r}."
        )
    if test not in ("bootstrap", "none"):
        raise ValueError(f"weibull_test must be 'bootstrap' or 'none'; got {test!r}.")
    if int(resamples) != resamples or resamples < 1:
        raise ValueError(f"weibull_resamples must be a whole number >= 1; got {resamples!r}.")
    return int(m), test == "bootstrap"


def _largest_share(voxels: np.ndarray, void_points: int) -> float:
    """Share of all void points held by the largest 6-connected void (NaN without void)."""
    return float(voxels.max() / void_points) if voxels.size and void_points else float("nan")
