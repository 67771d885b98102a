"""Ellipsoids in the direct 3D packing: exact contacts against brute force, the packing's
invariants (no overlap, inside the volume, target), the sphere case, shapes as stated,
reproducibility, and the way through generate()."""

from __future__ import annotations

import math
import warnings

import ellipsoid_reference as ref
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from isa_data import ISAParams, PackingWarning
from isa_data.generator import _ellipsoid3d_kernels as ek
from isa_data.generator import direct3d
from isa_data.generator.direct3d import pack_direct3d, void_ratio

TOUCH = 1e-7  # |min form - 1| of two ellipsoids said to touch (dense surface samples)

ELL = dict(shape="ellipse", aspect_ratio=1.5, aspect_ratio_max=3.0)


def box(side=5.0, **kw):
    return ISAParams(domain="rectangle", width=side, length=side, height=side, **kw)


def _unit(k, kc, t):
    return ek.unit_shape(k, kc, math.cos(t), math.sin(t))


# ---------------------------------------------------------------------- contact geometry
def test_contact_of_spheres_is_the_sum_of_radii():
    for ra, rb, d in ((1.0, 2.0, 4.0), (0.3, 0.3, 0.6), (5.0, 0.01, 7.5)):
        r = np.array([0.36, 0.48, 0.8]) * d
        f = ek.pw_max(*r, tuple(ra * ra * v for v in _unit(1.0, 1.0, 0.3)),
                      tuple(rb * rb * v for v in _unit(1.0, 1.0, 0.0)))
        assert f == pytest.approx((d / (ra + rb)) ** 2, rel=1e-13)
        assert ek.contact_growing(*r, _unit(1, 1, 0), _unit(1, 1, 1)) == pytest.approx(d / 2)
        # growing against a fixed sphere of radius rb: touch at d - rb
        fixed = tuple(rb * rb * v for v in _unit(1.0, 1.0, 0.0))
        assert ek.contact_fixed(*r, _unit(1, 1, 0), fixed) == pytest.approx(d - rb, rel=1e-12)


def test_contact_of_aligned_ellipsoids_along_each_axis():
    """Axes on the line of centres add up: a1 + a2 along x, b1 + b2 along y, c1 + c2
    along z (the c axis from the third-axis rules)."""
    m = _unit(3.0, 2.0, 0.0)  # semi-axes 3, 1, 2
    n = _unit(2.0, 1.5, 0.0)  # semi-axes 2, 1, 1.5
    for r, total in (((10.0, 0, 0), 5.0), ((0, 10.0, 0), 2.0), ((0, 0, 10.0), 3.5)):
        assert ek.pw_max(*r, m, n) == pytest.approx((10.0 / total) ** 2, rel=1e-12)
        assert ek.contact_growing(*r, m, n) == pytest.approx(10.0 / total, rel=1e-12)


ellipsoid = st.tuples(
    st.floats(0.05, 2.0),  # scale (smallest semi-axis)
    st.floats(1.0, 5.0),  # aspect ratio
    st.sampled_from(["minor", "major", "mean"]),  # third axis
    st.floats(0.0, math.pi),  # angle
)
offset = st.tuples(st.floats(0.2, 6.0), st.floats(0.0, 2.0 * math.pi), st.floats(-1.0, 1.0))


def _kc(k, rule):
    return {"minor": 1.0, "major": k, "mean": math.sqrt(k)}[rule]


def _vec(r):
    d, phi, cz = r
    sz = math.sqrt(1.0 - cz * cz)
    return d * sz * math.cos(phi), d * sz * math.sin(phi), d * cz


def _body(x, s, k, rule, t):
    return (*x, k * s, s, _kc(k, rule) * s, t)


@settings(max_examples=40, deadline=None)
@given(e1=ellipsoid, e2=ellipsoid, r=offset)
def test_overlap_test_matches_brute_force(e1, e2, r):
    """pw_max < 1 exactly when the dense surface samples say the ellipsoids overlap."""
    (s1, k1, c1, t1), (s2, k2, c2, t2) = e1, e2
    rv = _vec(r)
    f = ek.pw_max(*rv, tuple(s1 * s1 * v for v in _unit(k1, _kc(k1, c1), t1)),
                  tuple(s2 * s2 * v for v in _unit(k2, _kc(k2, c2), t2)))
    sep = ref.separation(_body((0, 0, 0), s1, k1, c1, t1), _body(rv, s2, k2, c2, t2))[0]
    if f < 1.0 - 1e-6:
        assert sep < 0.0
    elif f > 1.0 + 1e-6:
        assert sep > 0.0


@settings(max_examples=40, deadline=None)
@given(e1=ellipsoid, e2=ellipsoid, r=offset)
# Found by hypothesis: a contact next to the pole of the reference's parameters.
@example(e1=(1.0, 1.0, "minor", 0.0), e2=(1.0, 1.0, "minor", 0.0), r=(1.0, 1.0, 0.99999))
def test_contact_of_two_growing_ellipsoids_is_a_touch(e1, e2, r):
    """At s* = sqrt(max F at unit scale) both just touch; a little less (more) and
    they are apart (overlap), by the brute force."""
    (_, k1, c1, t1), (_, k2, c2, t2) = e1, e2
    rv = _vec(r)
    s = ek.contact_growing(*rv, _unit(k1, _kc(k1, c1), t1), _unit(k2, _kc(k2, c2), t2))
    assert abs(ref.separation(_body((0, 0, 0), s, k1, c1, t1), _body(rv, s, k2, c2, t2))[0]) < TOUCH
    for factor, sign in ((0.999, 1.0), (1.001, -1.0)):
        sep = ref.separation(_body((0, 0, 0), s * factor, k1, c1, t1),
                             _body(rv, s * factor, k2, c2, t2))[0]
        assert sign * sep > 0.0


@settings(max_examples=40, deadline=None)
@given(e1=ellipsoid, e2=ellipsoid, r=offset)
def test_contact_with_a_fixed_ellipsoid_is_a_touch(e1, e2, r):
    """A growing ellipsoid stops exactly where it touches a fixed one (the cubic in
    s^2 of 3D, solved by Newton on the scale factor)."""
    (_, k1, c1, t1), (s2, k2, c2, t2) = e1, e2
    rv = _vec(r)
    fixed = _body(rv, s2, k2, c2, t2)
    shape = tuple(s2 * s2 * v for v in _unit(k2, _kc(k2, c2), t2))
    m = _unit(k1, _kc(k1, c1), t1)
    if ref.form(0.0, 0.0, 0.0, fixed) <= 1.0:
        assert ek.contact_fixed(*rv, m, shape) <= 1e-12
        return
    assume(ref.form(0.0, 0.0, 0.0, fixed) > 1.01)  # a centre on the surface: contact at 0
    s = ek.contact_fixed(*rv, m, shape)
    assert abs(ref.separation(_body((0, 0, 0), s, k1, c1, t1), fixed)[0]) < TOUCH
    for factor, sign in ((0.999, 1.0), (1.001, -1.0)):
        sep = ref.separation(_body((0, 0, 0), s * factor, k1, c1, t1), fixed)[0]
        assert sign * sep > 0.0
    # never past the contact: max F >= 1 there, to the round-off of F itself
    assert ek.pw_max(*rv, tuple(s * s * v for v in m), shape) >= 1.0 - 1e-12


@settings(max_examples=40, deadline=None)
@given(k=st.floats(1.0, 5.0), rule=st.sampled_from(["minor", "major", "mean"]),
       t=st.floats(0.0, math.pi), u=st.tuples(*(st.floats(0.02, 0.98) for _ in range(3))),
       disc=st.booleans())
@example(k=2.0, rule="minor", t=1.4390024003535596e-68, u=(0.5, 0.25, 0.5), disc=True)
def test_wall_limit_reaches_a_wall(k, rule, t, u, disc):
    """The largest ellipsoid at a point touches a wall (box face, cylinder side, top or
    bottom) and crosses none, by the extreme points of the dense surface samples."""
    hx, hy, h = 5.0, 3.0, 4.0
    p = (hx * (2 * u[0] - 1), hy * (2 * u[1] - 1), h * u[2])
    assume(not disc or math.hypot(p[0], p[1]) < 0.98 * hx)
    s = ek.wall_limit(*p, k, _kc(k, rule), math.cos(t), math.sin(t), hx, hy, h, disc)
    gap = ref.wall_gap(_body(p, s, k, rule, t), hx, hy, h, disc)[0]
    assert abs(gap) < 1e-9


# ---------------------------------------------------------------------- packed volumes
def check_packing(p, params, dense=None):
    """No two ellipsoids overlap (every pair whose bounding spheres meet, by the dense
    surface samples), every one inside the volume, shapes as stated."""
    hx, hy = (s / 2.0 for s in params.extent)
    body = (p.x, p.y, p.z, p.a, p.b, p.c, p.angle)
    # Those whose bounding sphere reaches a wall, by the dense surface samples.
    disc = params.domain == "disc"
    side = hx - np.hypot(p.x, p.y) if disc else np.minimum(hx - abs(p.x), hy - abs(p.y))
    near = np.flatnonzero(np.minimum(side, np.minimum(p.z, params.height - p.z)) < p.a)
    if near.size:
        gap = ref.wall_gap(tuple(v[near] for v in body), hx, hy, params.height, disc)
        assert gap.min() > -1e-9, "an ellipsoid leaves the volume"
    i, j = cKDTree(p.centres).query_pairs(2.0 * p.a.max(), output_type="ndarray").T
    r = p.centres[j] - p.centres[i]
    d = np.sqrt((r**2).sum(axis=1))
    u = (r / d[:, None]).T
    # Apart for sure when a plane across the centre line separates them (supports);
    # the others by the dense surface samples.
    close = (ref.support(tuple(v[i] for v in body), *u)
             + ref.support(tuple(v[j] for v in body), *u)) >= d
    i, j = i[close], j[close]
    if i.size:
        sep = ref.separation(tuple(v[i] for v in body), tuple(v[j] for v in body))
        assert sep.min() > -TOUCH, "two ellipsoids overlap"
    k = p.a / p.b
    lo = params.aspect_ratio
    hi = params.aspect_ratio if params.aspect_ratio_max is None else params.aspect_ratio_max
    assert np.all((k >= lo * (1 - 1e-12)) & (k <= hi * (1 + 1e-12)))
    want_c = {"minor": p.b, "major": p.a, "mean": np.sqrt(p.a * p.b)}[params.third_axis]
    np.testing.assert_allclose(p.c, want_c, rtol=1e-12)
    assert p.b.min() >= params.r0 * (1 - 1e-12)
    assert p.a.max() <= params.r_max * (1 + 1e-12)
    assert np.all((p.angle >= 0.0) & (p.angle < math.pi))
    assert np.all(np.diff(p.generation) >= 0) and np.all(p.plane == -1)
    return i.size


@pytest.mark.parametrize("growth, domain", [("exact", "rectangle"), ("exact", "disc"),
                                            ("stepwise", "rectangle"), ("stepwise", "disc")])
def test_packing_geometry_and_target(growth, domain):
    params = ISAParams(domain=domain, diameter=4, width=4, length=3.5, height=3.5,
                       growth=growth, dr=0.02, target_pvr=0.75, n_first=30, schedule=((0.0, 20),),
                       third_axis="mean" if domain == "disc" else "minor", **ELL)
    p = pack_direct3d(params, 5)
    assert check_packing(p, params) > 20  # the pair check did see close pairs
    vr = void_ratio(p, params)
    if growth == "exact":  # the stop is solved exactly between two events
        assert vr == pytest.approx(0.75, abs=1e-9)
    else:  # checked after each sweep: at most one sweep past the target
        assert 0.73 < vr <= 0.75
    assert p.generation.max() >= 2  # several generations were needed


def test_no_grid_point_in_two_ellipsoids():
    """The dense independent sampler: no point of a 0.02 mm grid lies in two ellipsoids."""
    params = box(3.0, target_pvr=0.6, n_first=20, schedule=((0.0, 15),), eps=0.25, orientation=30.0,
                 orientation_spread=20.0, third_axis="major", **ELL)
    p = pack_direct3d(params, 3)
    twice, covered = ref.multiply_covered(p, 0.02)
    assert covered > 0.3 * 27.0 / 0.02**3  # the sampler does see the matter
    assert twice == 0


def test_exact_growth_touches_and_stops():
    """Every ellipsoid of the first generation stops on contact: at its final scale it
    touches a wall, a mate that stopped before it, or a mate that grew on past it
    (taken at its scale), and overlaps none of them (brute-force geometry)."""
    params = box(5.0, target_pvr=0.8, n_first=25, **ELL)  # the first generation grows out
    p = pack_direct3d(params, 4)
    first = np.flatnonzero(p.generation == 0)
    assert first.size == 25
    gap = ref.wall_gap((p.x, p.y, p.z, p.a, p.b, p.c, p.angle), 2.5, 2.5, 5.0, False)
    worst = 0.0
    for i in first:
        others = first[first != i]
        s = p.b[i]
        ob = np.where(p.b[others] > s, s, p.b[others])
        kk, kc = p.a[others] / p.b[others], p.c[others] / p.b[others]
        seps = ref.separation((p.x[i], p.y[i], p.z[i], p.a[i], p.b[i], p.c[i], p.angle[i]),
                              (p.x[others], p.y[others], p.z[others], kk * ob, ob, kc * ob,
                               p.angle[others]))
        m = min(gap[i], seps.min())
        assert m > -TOUCH
        worst = max(worst, m)
    assert worst < TOUCH


@pytest.mark.parametrize("growth, domain", [("exact", "rectangle"), ("exact", "disc"),
                                            ("stepwise", "rectangle")])
def test_aspect_one_repeats_the_sphere_packing(growth, domain):
    """Same candidate centres, the sphere packer's contacts: aspect 1 gives its table."""
    params = ISAParams(domain=domain, diameter=7, width=7, length=6, height=6, growth=growth,
                       dr=0.02, target_pvr=0.5)
    s = pack_direct3d(params, 7)
    e = pack_direct3d(params.replace(shape="ellipse", orientation=10.0), 7)
    assert len(e) == len(s) > 500
    for name in ("x", "y", "z", "generation"):
        np.testing.assert_array_equal(getattr(e, name), getattr(s, name))
    np.testing.assert_array_equal(e.a, s.r)
    assert e.is_spherical


def test_nearly_spherical_ellipsoids_take_the_general_path():
    """Aspect 1 + 1e-9 takes the Perram-Wertheim path everywhere (no sphere shortcut):
    the spheres' packing, radii within 1e-6 mm, as long as the seeds agree (a seed
    within round-off of a tie may fall the other way and the streams part)."""
    params = box(6.0, target_pvr=0.6, n_first=60, schedule=((0.0, 30),))
    s = pack_direct3d(params, 2)
    e = pack_direct3d(params.replace(shape="ellipse", aspect_ratio=1.0 + 1e-9), 2)
    n = min(len(s), len(e))
    same = np.flatnonzero(e.x[:n] != s.x[:n])
    n = same[0] if same.size else n
    assert n > 150
    np.testing.assert_allclose(e.b[:n], s.r[:n], rtol=0, atol=1e-6)
    assert void_ratio(e, params) == pytest.approx(0.6, abs=1e-9)


def test_bit_identical_whatever_the_threads(monkeypatch):
    monkeypatch.setattr(direct3d, "_MIN_PARALLEL", 1)  # every kernel on threads
    params = box(4.0, target_pvr=0.65, **ELL)
    runs = [pack_direct3d(params, 7, threads=t) for t in (1, 2, 3)]
    for other in runs[1:]:
        for name in ("x", "y", "z", "a", "b", "c", "angle", "generation"):
            np.testing.assert_array_equal(getattr(other, name), getattr(runs[0], name))
    np.testing.assert_array_equal(pack_direct3d(params, np.random.SeedSequence(7)).a, runs[0].a)
    assert not np.array_equal(pack_direct3d(params, 8).a[:20], runs[0].a[:20])


def test_the_batches_never_change_a_packing(odd_batches):
    """Candidates a batch does not reach go to the next with their shapes, and each shape
    stream gives one value a candidate: batches of any size give the same ellipsoids."""
    params = box(4.0, target_pvr=0.65, orientation=20.0, orientation_spread=15.0, **ELL)
    before = pack_direct3d(params, 3)
    odd_batches(direct3d)
    after = pack_direct3d(params, 3)
    for name in ("x", "y", "z", "a", "b", "c", "angle", "generation"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name))


@pytest.mark.parametrize("fine, regrid", [(0.3, 0.9), (4.0, 0.2)])
def test_the_index_never_changes_a_packing(monkeypatch, fine, regrid):
    params = box(3.5, target_pvr=0.65, **ELL)
    before = pack_direct3d(params, 2)
    monkeypatch.setattr(direct3d, "_FINE_CELL", fine)
    monkeypatch.setattr(direct3d, "_REGRID", regrid)
    np.testing.assert_array_equal(pack_direct3d(params, 2).a, before.a)


def test_shapes_and_orientations_as_requested():
    params = box(8.0, target_pvr=0.75, shape="ellipse", aspect_ratio=2.0, orientation=30.0,
                 orientation_spread=10.0, n_first=300, schedule=((0.0, 200),))
    p = pack_direct3d(params, 4)
    np.testing.assert_allclose(p.a / p.b, 2.0, rtol=1e-12)
    np.testing.assert_array_equal(p.c, p.b)  # third_axis "minor"
    z = np.mean(np.exp(2j * p.angle))
    assert len(p) > 300
    assert math.degrees(np.angle(z) / 2.0) % 180.0 == pytest.approx(30.0, abs=1.5)
    assert math.degrees(math.sqrt(-math.log(abs(z)) / 2.0)) == pytest.approx(10.0, rel=0.15)
    u = pack_direct3d(params.replace(orientation=None, orientation_spread=0.0,
                                     aspect_ratio=1.5, aspect_ratio_max=3.5), 4)
    k = u.a / u.b
    assert 1.5 <= k.min() < 1.7 and 3.3 < k.max() <= 3.5
    assert abs(np.mean(np.exp(2j * u.angle))) < 4.0 / math.sqrt(len(u))


def test_r_max_caps_the_largest_semi_axis():
    params = box(4.0, target_pvr=0.8, r_max=0.5, n_first=40, third_axis="major", **ELL)
    p = pack_direct3d(params, 1)
    assert p.a.max() == pytest.approx(0.5)
    check_packing(p, params)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match=r"aspect ratio 40\.0 at scale r0 \+ dr"):
        pack_direct3d(box(2.0, eps=0.2, shape="ellipse", aspect_ratio=40.0, r0=0.02, dr=0.01), 1)
    with pytest.raises(ValueError, match="seed"):
        pack_direct3d(box(shape="ellipse", aspect_ratio=2.0), -1)
    with pytest.raises(ValueError, match=r"aspect_ratio = 0\.5 is out of range"):
        box(shape="ellipse", aspect_ratio=0.5, packing="direct3d")


def test_no_room_stops_with_a_warning():
    params = box(3.0, target_pvr=0.01, r0=0.3, dr=0.2, eps=0.3, shape="ellipse",
                 aspect_ratio=1.2)
    with pytest.warns(PackingWarning, match="no seed found room"):
        p = pack_direct3d(params, 1)
    check_packing(p, params)
    assert void_ratio(p, params) > 0.01


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    domain=st.sampled_from(["disc", "rectangle"]),
    sides=st.tuples(*(st.floats(2.0, 3.5) for _ in range(3))),
    target=st.floats(0.6, 0.9),
    k=st.floats(1.0, 3.0),
    rule=st.sampled_from(["minor", "major", "mean"]),
    growth=st.sampled_from(["exact", "stepwise"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_any_packing_is_valid(domain, sides, target, k, rule, growth, seed):
    params = ISAParams(domain=domain, diameter=sides[0], width=sides[0], length=sides[1],
                       height=sides[2], target_pvr=target, growth=growth, dr=0.05, eps=0.2,
                       n_first=15, schedule=((0.0, 10),), shape="ellipse", aspect_ratio=k,
                       third_axis=rule)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PackingWarning)
        p = pack_direct3d(params, seed)
    check_packing(p, params)


# ---------------------------------------------------------------------- through generate()
def test_generate_an_ellipsoid_direct_sample(tmp_path):
    """End to end: generate, the sampler against the table point by point, save, open,
    analyse, and the same file from the CLI."""
    import isa_data
    from isa_data.cli import main

    params = ISAParams(domain="disc", diameter=5, height=4, eps=0.25, packing="direct3d",
                       target_void_ratio=0.55, shape="ellipse", aspect_ratio=2.0)
    ds = isa_data.generate(params, seed=4, threads=1)
    assert ds.identical(isa_data.generate(params, seed=4, threads=2))
    parts = pack_direct3d(params, 4)
    np.testing.assert_array_equal(ds.particle_a.values, parts.a)
    np.testing.assert_array_equal(ds.particle_z.values, parts.z)
    x, y, z, a, b, c, t = (ds[f"particle_{n}"].values for n in ("x", "y", "z", "a", "b", "c",
                                                                  "angle"))
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(400):
        iz, iy, ix = (int(rng.integers(n)) for n in ds.void.shape)
        if not ds.mask.values[iz, iy, ix]:
            continue
        f = ref.form(float(ds.x[ix]), float(ds.y[iy]), float(ds.z[iz]), (x, y, z, a, b, c, t))
        if np.min(np.abs(f - 1.0)) < 1e-9:
            continue
        assert bool(ds.void.values[iz, iy, ix]) == bool(np.all(f > 1.0))
        checked += 1
    assert checked > 200
    assert 0.4 < float(ds.air_voids) < 0.7
    isa_data.save(ds, tmp_path / "e3.nc")
    back = isa_data.open_sample(tmp_path / "e3.nc")
    np.testing.assert_array_equal(back.particle_c.values, c)
    assert np.all(np.isfinite(isa_data.analyse(back).delta.values))
    out = tmp_path / "cli.nc"
    assert main(["generate", "--domain", "disc", "--diameter", "5", "--height", "4", "--eps",
                 "0.25", "--packing", "direct3d", "--target-void-ratio", "0.55", "--shape",
                 "ellipse", "--aspect-ratio", "2", "--seed", "4", "--quiet", "-o",
                 str(out)]) == 0
    np.testing.assert_array_equal(isa_data.open_sample(out).void.values, ds.void.values)


# ---------------------------------------------------------------------- the bookkeeping
def _brute_force_exact(state, lo, r0):
    """Continuous touch-and-stop of generation [lo, n) event by event, every particle
    against every other, on the kernels' contact functions (tested above against the
    dense reference): it checks the packer's bookkeeping (static limits, mate lists,
    the lazy event heap, the index), not the geometry again."""
    n = state.n
    x, y, z = state.x[:n], state.y[:n], state.z[:n]
    k, kc, co, si, s = state.kk[:n], state.kc[:n], state.co[:n], state.si[:n], state.s[:n]
    p = state.params
    unit = [ek.unit_shape(k[i], kc[i], co[i], si[i]) for i in range(n)]
    new = range(lo, n)
    static = {}
    for i in new:
        v = min(p.r_max / k[i], ek.wall_limit(x[i], y[i], z[i], k[i], kc[i], co[i], si[i],
                                              state.hx, state.hy, state.h, state.disc))
        for j in range(lo):
            v = min(v, ek.contact_fixed(x[j] - x[i], y[j] - y[i], z[j] - z[i], unit[i],
                                        tuple(s[j] ** 2 * m for m in unit[j])))
        static[i] = v
    scale = {i: r0 for i in new}
    growing = set(new)
    while growing:
        best, who = np.inf, -1
        for i in sorted(growing):
            c = static[i]
            for j in new:
                if j == i:
                    continue
                r = (x[j] - x[i], y[j] - y[i], z[j] - z[i])
                if j in growing:
                    c = min(c, ek.contact_growing(*r, unit[i], unit[j]))
                else:
                    c = min(c, ek.contact_fixed(*r, unit[i],
                                                tuple(scale[j] ** 2 * m for m in unit[j])))
            if c < best:
                best, who = c, i
        scale[who] = best
        growing.discard(who)
    return np.array([scale[i] for i in new])


@pytest.mark.parametrize("domain, seed", [("rectangle", 0), ("disc", 1), ("rectangle", 2)])
def test_exact_kernel_matches_brute_force_events(domain, seed):
    state, lo = _two_generations(domain, seed, "exact")
    want = _brute_force_exact(state, lo, state.params.r0)
    state.grow(lo, 0.0, np.inf)
    assert want.max() > 10 * state.params.r0 and np.unique(want).size > 20  # real events
    np.testing.assert_allclose(state.s[lo:state.n], want, rtol=0, atol=1e-12)


def _literal_sweeps(state, lo, r0, dr):
    """The paper's sequential sweeps, literally: every step checked against every other
    particle (Perram-Wertheim at the new scale) and the walls."""
    n = state.n
    x, y, z = state.x[:n], state.y[:n], state.z[:n]
    k, kc, co, si = state.kk[:n], state.kc[:n], state.co[:n], state.si[:n]
    s = state.s[:n].copy()
    p = state.params
    unit = [ek.unit_shape(k[i], kc[i], co[i], si[i]) for i in range(n)]
    growing = set(range(lo, n))
    while growing:
        for i in range(lo, n):
            if i not in growing:
                continue
            nr = s[i] + dr
            ok = k[i] * nr <= p.r_max and nr <= ek.wall_limit(
                x[i], y[i], z[i], k[i], kc[i], co[i], si[i], state.hx, state.hy, state.h,
                state.disc)
            me = tuple(nr * nr * m for m in unit[i])
            for j in range(n):
                if not ok:
                    break
                if j != i:
                    ok = ek.pw_max(x[j] - x[i], y[j] - y[i], z[j] - z[i], me,
                                   tuple(s[j] ** 2 * m for m in unit[j])) >= 1.0
            if ok:
                s[i] = nr
            else:
                growing.discard(i)
    return s[lo:]


def _two_generations(domain, seed, growth):
    from isa_data.generator.ellipsoids3d import EllipsoidVolume

    params = ISAParams(domain=domain, diameter=5, width=5, length=4, height=4, growth=growth,
                       dr=0.02, third_axis="mean", **ELL)
    rng = np.random.default_rng(seed)
    state = EllipsoidVolume(params, 20, 1, None, rng)
    state.place_seeds(*state.draw(4000), want=20)
    state.grow(0, 0.0, np.inf)
    lo = state.n
    state.place_seeds(*state.draw(4000), want=25)
    assert lo == 20 and state.n == 45
    return state, lo


@pytest.mark.parametrize("seed", range(2))
def test_stepwise_kernel_matches_literal_sweeps(seed):
    state, lo = _two_generations("rectangle", seed, "stepwise")
    want = _literal_sweeps(state, lo, state.params.r0, state.params.dr)
    state.grow(lo, 0.0, np.inf)
    assert want.max() > 5 * state.params.dr  # they did grow
    np.testing.assert_array_equal(state.s[lo:state.n], want)
