"""Direct 3D touch-and-stop packing: geometry, target, reproducibility, the reference,
isotropy of the sampled voids."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import reference_direct3d
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from isa_data import ISAParams, PackingWarning
from isa_data.analysis import directional_connections
from isa_data.generator import direct3d
from isa_data.generator.direct3d import (
    NEAREST_NEIGHBOUR_FACTOR,
    first_seeds_3d,
    pack_direct3d,
    seed_schedule_3d,
    void_ratio,
)
from isa_data.generator.sampling import grid_axes, sample_spheres, section_mask

TOL = 1e-9  # round-off allowed in contact tests, mm


def box(side=8.0, **kw):
    return ISAParams(domain="rectangle", width=side, length=side, height=side, **kw)


def check_packing(p, params):
    """Exact pairwise check: no two spheres overlap, every sphere inside the volume."""
    c, r = p.centres, p.r
    hx, hy = (s / 2.0 for s in params.extent)
    if params.domain == "disc":
        side = hx - np.hypot(c[:, 0], c[:, 1])
    else:
        side = np.minimum(hx - np.abs(c[:, 0]), hy - np.abs(c[:, 1]))
    wall = np.minimum(side, np.minimum(c[:, 2], params.height - c[:, 2]))
    assert (wall - r).min() >= -TOL, "a sphere leaves the volume"
    # Every pair closer than 2 r_max (all that could overlap), each checked exactly.
    i, j = cKDTree(c).query_pairs(2.0 * r.max() + TOL, output_type="ndarray").T
    gap = np.sqrt(((c[i] - c[j]) ** 2).sum(axis=1)) - r[i] - r[j]
    assert gap.size == 0 or gap.min() >= -TOL, "two spheres overlap"
    assert r.min() >= params.r0 and r.max() <= params.r_max + TOL
    assert np.all(np.diff(p.generation) >= 0)
    assert np.all(p.plane == -1)


@pytest.mark.parametrize("growth", ["exact", "stepwise"])
@pytest.mark.parametrize("domain", ["disc", "rectangle"])
def test_packing_geometry_and_target(domain, growth):
    params = ISAParams(domain=domain, diameter=7, width=7, length=6, height=6, growth=growth,
                       dr=0.02, target_pvr=0.55)
    p = pack_direct3d(params, 5)
    check_packing(p, params)
    vr = void_ratio(p, params)
    if growth == "exact":  # the stop is solved exactly between two events
        assert vr == pytest.approx(0.55, abs=1e-9)
    else:  # checked after each sweep: at most one sweep past the target
        assert 0.54 < vr <= 0.55
    assert p.generation.max() >= 2  # several generations were needed


def test_target_void_ratio_overrides_target_pvr():
    params = box(target_pvr=0.3, target_void_ratio=0.6, packing="direct3d")
    assert void_ratio(pack_direct3d(params, 1), params) == pytest.approx(0.6, abs=1e-9)


@pytest.mark.parametrize(
    "kw",
    [
        dict(domain="rectangle", width=6, length=5, height=4, target_pvr=0.55),
        dict(domain="disc", diameter=6, height=5, target_pvr=0.6),
        dict(domain="rectangle", width=5, length=5, height=5, target_pvr=0.7,
             growth="stepwise", dr=0.02),
        dict(domain="rectangle", width=5, length=5, height=5, target_pvr=0.6, r_max=0.5),
    ],
)
def test_identical_to_the_numpy_reference(kw):
    params = ISAParams(**kw)
    c, r, g = reference_direct3d.pack_direct3d(params, 3)
    p = pack_direct3d(params, 3)
    assert len(p) == r.size > 100
    np.testing.assert_array_equal(p.r, r)
    np.testing.assert_array_equal(p.centres, c)
    np.testing.assert_array_equal(p.generation, g)


def test_bit_identical_whatever_the_threads(monkeypatch):
    # Pools pre-screened ahead in small pieces, taken by every thread.
    monkeypatch.setattr(direct3d, "_PIECE", 64)
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 0)  # pools ahead even here
    params = box(8, target_pvr=0.55)
    runs = [pack_direct3d(params, 7, threads=t) for t in (1, 2, 3)]
    for other in runs[1:]:
        for name in ("x", "y", "z", "r", "generation"):
            np.testing.assert_array_equal(getattr(other, name), getattr(runs[0], name))
    seq = pack_direct3d(params, np.random.SeedSequence(7))
    np.testing.assert_array_equal(seq.r, runs[0].r)
    assert not np.array_equal(pack_direct3d(params, 8).r[:50], runs[0].r[:50])


@pytest.mark.parametrize("fine, snap, regrid", [(0.3, 0.3, 0.9), (4.0, 4.0, 0.2),
                                                 (0.3, 4.0, 0.5), (4.0, 0.3, 0.5)])
def test_the_index_never_changes_a_packing(monkeypatch, fine, snap, regrid):
    params = box(9, target_pvr=0.5)
    before = pack_direct3d(params, 2)
    monkeypatch.setattr(direct3d, "_INDEX_CELL", fine)
    monkeypatch.setattr(direct3d, "_SNAP_CELL", snap)
    monkeypatch.setattr(direct3d, "_REGRID", regrid)
    np.testing.assert_array_equal(pack_direct3d(params, 2).r, before.r)


def test_exact_growth_touches_and_stops():
    """Every first-generation sphere stops on contact: with a wall, a mate or r_max."""
    params = box(8, target_pvr=0.7, n_first=40)  # the first generation grows in full
    p = pack_direct3d(params, 4)
    first = p.select(p.generation == 0)
    c, r = first.centres, first.r
    d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(axis=2)) - r[:, None] - r[None]
    np.fill_diagonal(d, np.inf)
    wall = np.minimum(4 - np.abs(c[:, :2]).max(axis=1), np.minimum(c[:, 2], 8 - c[:, 2])) - r
    assert np.all(np.minimum(d.min(axis=1), wall) < 1e-9)


def test_r_max_caps_growth():
    params = box(8, target_pvr=0.7, r_max=0.6)
    p = pack_direct3d(params, 1)
    check_packing(p, params)
    assert p.r.max() == pytest.approx(0.6)


def test_no_room_stops_with_a_warning():
    params = box(3, target_pvr=0.01, r0=0.4, dr=0.3, eps=0.3)
    with pytest.warns(PackingWarning, match="no seed found room"):
        p = pack_direct3d(params, 1)
    check_packing(p, params)
    assert void_ratio(p, params) > 0.01


def test_refuses_bad_input():
    with pytest.raises(ValueError, match="leaves no room in a volume"):
        pack_direct3d(ISAParams(diameter=10, height=0.03, dz=0.01, eps=0.4), 1)
    with pytest.raises(ValueError, match="seed"):
        pack_direct3d(box(), -1)
    with pytest.raises(ValueError, match="threads"):
        pack_direct3d(box(), 1, threads=0)


def test_progress_reports_the_filled_fraction():
    calls = []
    pack_direct3d(box(6, target_pvr=0.6), 1, progress=lambda *a: calls.append(a))
    assert calls and all(stage == "packing" and total == 1000 for stage, _, total in calls)
    assert calls[-1][1] == 1000
    assert [c[1] for c in calls] == sorted(c[1] for c in calls)


def test_seed_numbers_carry_the_2d_spacing_over():
    """The 3D density has the 2D density's Poisson mean nearest-neighbour distance."""
    rng = np.random.default_rng(0)
    n_a = 0.05
    n_v = NEAREST_NEIGHBOUR_FACTOR * n_a**1.5
    assert 1 / (2 * math.sqrt(n_a)) == pytest.approx(
        math.gamma(4 / 3) * (4 * math.pi * n_v / 3) ** (-1 / 3))
    # And by simulation, away from the edges of the boxes.
    pts = rng.random((rng.poisson(n_v * 100.0**3), 3)) * 100.0
    inner = np.all((pts > 15) & (pts < 85), axis=1)
    nn3 = cKDTree(pts).query(pts[inner], k=2)[0][:, 1].mean()
    pts2 = rng.random((rng.poisson(n_a * 500.0**2), 2)) * 500.0
    inner2 = np.all((pts2 > 30) & (pts2 < 470), axis=1)
    nn2 = cKDTree(pts2).query(pts2[inner2], k=2)[0][:, 1].mean()
    assert nn3 == pytest.approx(1 / (2 * math.sqrt(n_a)), rel=0.02)
    assert nn2 == pytest.approx(1 / (2 * math.sqrt(n_a)), rel=0.02)
    params = box(50)
    assert first_seeds_3d(params) == round(n_v * 50**3)
    assert [b for b, _ in seed_schedule_3d(params)] == [0.45, 0.35, 0.0]
    given_ = box(10, n_first=7, schedule=((0.5, 3), (0.0, 5)))
    assert first_seeds_3d(given_) == 7 and seed_schedule_3d(given_) == ((0.5, 3), (0.0, 5))


def test_sampled_voids_are_isotropic():
    """delta_z within 1 % of delta_x and delta_y (three 16 mm cubes pooled; single 50 mm
    cubes: see benchmarks/bench_direct3d.py), and x, y within 1 % of each other."""
    params = box(16, target_pvr=0.45, eps=0.4)
    z, y, x = grid_axes(params)
    mask = np.broadcast_to(section_mask(params, y, x), params.grid_shape)
    pairs = np.zeros(3)
    for seed in (1, 2, 3):
        p = pack_direct3d(params, seed)
        void = ~sample_spheres(z, y, x, p.centres, p.r)
        pairs += directional_connections(void, mask) * void.sum()
    dx, dy, dz = pairs
    assert abs(dz / (0.5 * (dx + dy)) - 1) < 0.01
    assert abs(dx / dy - 1) < 0.01


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    domain=st.sampled_from(["disc", "rectangle"]),
    sides=st.tuples(*(st.floats(2.0, 5.0) for _ in range(3))),
    target=st.floats(0.5, 0.9),
    r_max=st.floats(0.2, 5.0),
    growth=st.sampled_from(["exact", "stepwise"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_any_packing_is_valid(domain, sides, target, r_max, growth, seed):
    params = ISAParams(domain=domain, diameter=sides[0], width=sides[0], length=sides[1],
                       height=sides[2], target_pvr=target, r_max=r_max, growth=growth,
                       dr=0.05, eps=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PackingWarning)
        p = pack_direct3d(params, seed)
    check_packing(p, params)
    # The exact rule stops at the target; the stepwise one after the sweep that crosses
    # it, which grew each sphere of the last generation by dr at most.
    last = p.r[p.generation == p.generation.max()]
    sweep = (4.0 / 3.0 * np.pi * (last**3 - np.maximum(last - params.dr, 0.0) ** 3)).sum()
    overshoot = 1e-9 if growth == "exact" else sweep / direct3d.volume(params) + 1e-9
    assert void_ratio(p, params) >= target - overshoot


# ---------------------------------------------------------------------- through generate()
@pytest.mark.parametrize("domain", ["rectangle", "disc"])
def test_generate_samples_the_direct_packing(domain, tmp_path):
    import isa_data
    from isa_data.generator.particles import Particles
    from isa_data.generator.sampling import sample_particles

    params = ISAParams(domain=domain, diameter=10, width=10, length=8, height=6, eps=0.4,
                       packing="direct3d", target_void_ratio=0.45)
    ds = isa_data.generate(params, seed=4, threads=1)
    parts = pack_direct3d(params, 4)
    np.testing.assert_array_equal(ds.particle_r.values, parts.r)
    np.testing.assert_array_equal(ds.particle_z.values, parts.z)  # from the volume's bottom
    assert not any(str(v).startswith("plane_") for v in ds.variables)
    assert ds.attrs["sampled_window"].startswith("[0, height] of the packed volume")
    matter = sample_particles(ds.z.values, ds.y.values, ds.x.values,
                              Particles.from_variables(ds), threads=1)
    np.testing.assert_array_equal(ds.void.values, ~matter & ds.mask.values)
    # The grid stays eps / 2 inside the walls, where the wall layer is the most void:
    # the sampled air voids lie a little below the volume's void ratio.
    assert 0.35 < float(ds.air_voids) < 0.45
    xr_identical = isa_data.generate(params, seed=4, threads=2)
    assert ds.identical(xr_identical)
    isa_data.save(ds, tmp_path / "d3.nc")
    back = isa_data.open_sample(tmp_path / "d3.nc")
    np.testing.assert_array_equal(back.void.values, ds.void.values)
    analysed = isa_data.analyse(back)
    assert np.all(np.isfinite(analysed.delta.values))


def test_cli_generates_a_direct_sample(tmp_path, capsys):
    import isa_data
    from isa_data.cli import main

    out = tmp_path / "d3.nc"
    args = ["generate", "--domain", "rectangle", "--width", "6", "--length", "6", "--height",
            "6", "--eps", "0.4", "--packing", "direct3d", "--target-void-ratio", "0.5",
            "--seed", "2", "--quiet", "-o", str(out)]
    assert main(args) == 0
    args.remove("--quiet")
    assert main(args) == 0
    assert "none (direct3d)" in capsys.readouterr().out
    params = ISAParams(domain="rectangle", width=6, length=6, height=6, eps=0.4,
                       packing="direct3d", target_void_ratio=0.5)
    np.testing.assert_array_equal(isa_data.open_sample(out).void.values,
                                  isa_data.generate(params, 2).void.values)


# ---------------------------------------------------------------------- pinned samples
def _digest(p):
    import hashlib

    h = hashlib.sha256()
    for name in ("x", "y", "z", "r", "generation"):
        h.update(np.ascontiguousarray(getattr(p, name)).tobytes())
    return h.hexdigest()


# sha256 of (x, y, z, r, generation) of packings pinned when the candidates a batch does
# not reach became the next batch's (issue 11; until then they were dropped, and these
# packings held 27,303 and 5,815 spheres: 22,213 against 22,230 on average over seeds 1
# to 12 of the first): later speed-ups must not change a sphere. The numpy reference
# checks the rule itself (test_identical_to_the_numpy_reference).
PINNED = [
    (dict(domain="rectangle", width=10, length=10, height=10, target_void_ratio=0.45,
          packing="direct3d"), 11, 20195,
     "1e9ec58771cd600b3fa3195e41a976b0e59b0ff9c5793aff76b2af65e35f86a5"),
    (dict(domain="disc", diameter=8, height=7, target_pvr=0.5, growth="stepwise", dr=0.02),
     3, 6998, "0984ca50236e9bd8c1a445f5679c0a95244c3081a38ae42ea9eb072d68a1c1e5"),
]


@pytest.mark.parametrize("kw, seed, n, digest", PINNED)
def test_packings_are_those_of_the_slower_packer(monkeypatch, kw, seed, n, digest):
    monkeypatch.setattr(direct3d, "_PIECE", 64)  # the threads' pieces too
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 0)  # pools ahead even here
    for threads in (1, 2):
        p = pack_direct3d(ISAParams(**kw), seed, threads=threads)
        assert len(p) == n
        assert _digest(p) == digest


def test_the_pools_arrays_never_change_a_packing(monkeypatch):
    """A pool drawn ahead gets the unused candidates of the one before in front, in its
    own reused arrays; where they do not fit the pools are concatenated. This packing
    takes both ways, and packs the spheres of one thread."""
    params = box(9, target_pvr=0.5)
    before = pack_direct3d(params, 2)
    monkeypatch.setattr(direct3d, "_PIECE", 64)
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 0)  # pools ahead even here
    in_place = []  # whether each pool lies in the arrays of the pool drawn ahead
    real = direct3d._Volume._refill

    def refill(self):
        real(self)
        in_place.append(self._pool_arrays is not None)

    monkeypatch.setattr(direct3d._Volume, "_refill", refill)
    after = pack_direct3d(params, 2, threads=2)
    assert _digest(after) == _digest(before)
    assert any(in_place) and not all(in_place), in_place


def test_one_level_index_serves_every_pool(monkeypatch):
    """The level index is filed once, as the generations grow, and each pool's searches
    stop at its snapshot: many small pools ahead (their snapshots move up often) and one
    thread (every pool at the generation seeded) pack the same spheres, and so does a
    level index built anew at every generation (regridded: only the spheres since the
    snapshot in it)."""
    params = box(9, target_pvr=0.5)
    before = pack_direct3d(params, 2)
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 0)
    monkeypatch.setattr(direct3d, "_RECENT", 0.01)
    monkeypatch.setattr(direct3d, "_POOL_MIN", 64)
    assert _digest(pack_direct3d(params, 2, threads=2)) == _digest(before)
    monkeypatch.setattr(direct3d, "_REGRID", 1e9)
    assert _digest(pack_direct3d(params, 2, threads=2)) == _digest(before)


@pytest.mark.parametrize("threads", [1, 2])
def test_the_batches_never_change_a_packing(monkeypatch, odd_batches, threads):
    """Every candidate of the stream is tried once, in order: those a batch does not reach
    go to the next, so batches of any size give the same spheres."""
    params = box(9, target_pvr=0.5)
    before = pack_direct3d(params, 2)
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 0)  # pools ahead even here
    odd_batches(direct3d)
    assert _digest(pack_direct3d(params, 2, threads=threads)) == _digest(before)


# ---------------------------------------------------------------------- work estimate
def test_the_sphere_estimate_follows_measured_packings():
    # Packings not in the fit (other seeds), each within the fit's stated spread.
    for kw, seed in ((dict(width=9, length=9, height=9, target_void_ratio=0.45), 4),
                     (dict(width=12, length=8, height=6, target_void_ratio=0.42), 5)):
        params = ISAParams(domain="rectangle", packing="direct3d", **kw)
        ratio = len(pack_direct3d(params, seed)) / direct3d.estimated_spheres(params)
        assert 0.5 < ratio < 2.0, ratio
    # Proportional to volume and wall area at fixed target; about x3 per 0.05 less.
    cube = box(20, packing="direct3d", target_void_ratio=0.35)
    area = 6 * 20.0**2
    assert direct3d.estimated_spheres(cube) == round(
        direct3d._PER_MM3 * 20.0**3 + direct3d._PER_MM2 * area)
    lower = direct3d.estimated_spheres(cube.replace(target_void_ratio=0.30))
    assert 2.5 < lower / direct3d.estimated_spheres(cube) < 4.0


def test_absurd_packings_are_refused_unless_forced(monkeypatch, capsys, tmp_path):
    from isa_data.cli import main
    from isa_data.params import WorkLimitError

    huge = box(300, packing="direct3d", target_void_ratio=0.3)
    with pytest.raises(WorkLimitError, match=r"about [\d,]+ spheres \(limit 25,000,000; "
                                             r".* pass force=True \(CLI --force\)"):
        pack_direct3d(huge, 1)
    with pytest.raises(WorkLimitError, match="spheres"):
        huge.check_work()
    small = box(6, packing="direct3d", target_void_ratio=0.5, eps=0.4)
    small.check_work()
    # A limit below a small packing's estimate: refused everywhere, unless forced.
    monkeypatch.setattr(direct3d, "MAX_SPHERES", 10)
    with pytest.raises(WorkLimitError, match="limit 10;"):
        pack_direct3d(small, 1)
    with pytest.raises(WorkLimitError):
        small.check_work()
    assert len(pack_direct3d(small, 1, force=True)) > 10
    import isa_data

    with pytest.raises(WorkLimitError):
        isa_data.generate(small, 1)
    assert isa_data.generate(small, 1, force=True).sizes["particle"] > 10
    args = ["generate", "--domain", "rectangle", "--width", "6", "--length", "6", "--height",
            "6", "--eps", "0.4", "--packing", "direct3d", "--target-void-ratio", "0.5",
            "--seed", "2", "--quiet", "-o", str(tmp_path / "d3.nc")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "spheres" in err and "--force" in err
    assert main([*args, "--force"]) == 0
    # Beyond the memory available, also refused.
    monkeypatch.setattr(direct3d, "MAX_SPHERES", 10**12)
    monkeypatch.setattr(direct3d, "_available_memory", lambda: 1000)
    with pytest.raises(WorkLimitError, match=r"GiB, but only 0\.0 GiB is available"):
        pack_direct3d(small, 1)


def test_progress_follows_the_work_not_the_volume():
    calls = []
    params = box(8, target_pvr=0.45)
    p = pack_direct3d(params, 1, progress=lambda *a: calls.append(a[1]))
    gen_end = np.searchsorted(p.generation, np.arange(p.generation.max() + 1), side="right")
    # The generations at which half the matter volume and half the spheres were in.
    vol = np.cumsum(p.volume())[gen_end - 1]
    half_volume = int(np.searchsorted(vol, 0.5 * vol[-1]))
    half_spheres = int(np.searchsorted(gen_end, 0.5 * len(p)))
    assert calls[half_volume] < 100  # half the volume is a few per cent of the work
    assert 200 < calls[half_spheres] < 800  # half the spheres is about half of it
    assert calls[-1] == 1000 and calls == sorted(calls)


def test_the_sphere_estimate_never_exceeds_what_seeds_can_fill():
    params = box(3, target_pvr=0.01, r0=0.4, dr=0.3, eps=0.3, packing="direct3d")
    most = 0.99 * 27 / (4 / 3 * math.pi * 0.4**3)
    assert direct3d.estimated_spheres(params) == round(most)
    params.check_work()


def test_seed_counts_are_checked_against_the_volume_not_a_plane():
    from isa_data import generate
    from isa_data.params import WorkLimitError

    # 60 seeds of radius 0.5 mm: more than fit as circles in the 36 mm^2 cross-section
    # (45), far fewer than fit as spheres in the 216 mm^3 volume (412). The direct 3D
    # packing used to be refused by the 2D rule.
    p = box(6.0, r0=0.3, dr=0.2, n_first=60, target_pvr=0.8, packing="direct3d")
    p.check_work()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PackingWarning)
        assert generate(p, 1, threads=1).sizes["particle"] >= 60
    with pytest.raises(WorkLimitError, match=r"n_first = 2,000 seeds .* at most 412 spheres"):
        p.replace(n_first=2000).check_work()
    p.replace(n_first=2000).check_work(force=True)


def test_ellipsoid_work_is_estimated_as_ellipsoids(monkeypatch):
    from isa_data.params import WorkLimitError

    p = box(20.0, target_pvr=0.45, shape="ellipse", aspect_ratio=2.0)
    spheres = direct3d.estimated_spheres(box(20.0, target_pvr=0.45))
    monkeypatch.setattr(direct3d, "MAX_SPHERES", 2 * spheres)  # above the spheres' count
    direct3d.check_work_3d(box(20.0, target_pvr=0.45))
    with pytest.raises(WorkLimitError, match=f"about {round(3.2 * spheres):,} ellipsoids"):
        direct3d.check_work_3d(p)


def test_the_table_takes_the_packing_arrays_trimmed():
    """The sphere table owns exactly its rows: the state's arrays shrunk in place, or
    copied when something else still refers to them (never a view of the larger array)."""
    params = box(8, target_pvr=0.5)
    table = pack_direct3d(params, 1)
    for a in (table.x, table.y, table.z):
        assert a.base is None and a.size == len(table)
    state = direct3d._Spheres(params, 10, 1, np.random.default_rng(0))
    state.n = 7
    state.x[:7] = np.arange(7.0)
    held = state.x[:3]  # a view: the resize would invalidate it, so the rows are copied
    x = state._trimmed("x")
    assert x.size == 7 and x.base is None and not np.shares_memory(x, held)
    np.testing.assert_array_equal(x, np.arange(7.0))
