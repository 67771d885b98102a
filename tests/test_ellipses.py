"""2D touch-and-stop packing of ellipses: exact contacts, the packing's invariants,
the circle case, shapes and orientations as requested, reproducibility."""

from __future__ import annotations

import math
import warnings

import ellipse_reference as ref
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from isa_data import ISAParams, PackingWarning
from isa_data.generator import _ellipse_kernels as ek
from isa_data.generator.ellipses import (
    EllipsePlaneState,
    draw_shapes,
    pack_ellipse_plane_arrays,
    third_semi_axis,
)
from isa_data.generator.packing import domain_geometry, pack_plane_arrays

TOUCH = 1e-6  # |min form - 1| of two ellipses said to touch (dense boundary samples)


def _shape(a, b, t):
    return ek.shape_matrix(a, b, math.cos(t), math.sin(t))


# ---------------------------------------------------------------------- contact geometry
def test_contact_of_circles_is_the_sum_of_radii():
    for ra, rb, d in ((1.0, 2.0, 4.0), (0.3, 0.3, 0.6), (5.0, 0.01, 7.5)):
        f = ek.pw_max(d, 0.0, ra * ra, 0.0, ra * ra, rb * rb, 0.0, rb * rb)
        assert f == pytest.approx((d / (ra + rb)) ** 2, rel=1e-13)
        # growing together from unit circles: touch at d / 2
        assert ek.contact_growing(0.0, d, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0) == pytest.approx(d / 2)
        # growing against a fixed circle of radius rb: touch at d - rb
        assert ek.contact_fixed(0.6 * d, 0.8 * d, 1.0, 0.0, 1.0, rb * rb, 0.0,
                                rb * rb) == pytest.approx(d - rb, rel=1e-12)


def test_contact_of_aligned_ellipses_along_an_axis():
    """Major axes on the line of centres: they touch when a1 + a2 = d."""
    f = ek.pw_max(10.0, 0.0, *_shape(3.0, 1.0, 0.0), *_shape(2.0, 0.5, 0.0))
    assert f == pytest.approx((10.0 / 5.0) ** 2, rel=1e-12)
    # major across the line of centres: minor axes add up
    f = ek.pw_max(0.0, 10.0, *_shape(3.0, 1.0, 0.0), *_shape(2.0, 0.5, 0.0))
    assert f == pytest.approx((10.0 / 1.5) ** 2, rel=1e-12)


ellipse = st.tuples(
    st.floats(0.05, 3.0),  # minor semi-axis
    st.floats(1.0, 6.0),  # aspect ratio
    st.floats(0.0, math.pi),  # angle
)
offset = st.tuples(st.floats(0.2, 6.0), st.floats(0.0, 2.0 * math.pi))


@settings(max_examples=80, deadline=None)
@given(e1=ellipse, e2=ellipse, r=offset, scale=st.floats(0.3, 3.0))
def test_overlap_test_matches_brute_force(e1, e2, r, scale):
    """pw_max < 1 exactly when the dense boundary samples say the ellipses overlap."""
    (b1, k1, t1), (b2, k2, t2) = e1, e2
    rx, ry = r[0] * math.cos(r[1]), r[0] * math.sin(r[1])
    b1 *= scale
    f = ek.pw_max(rx, ry, *_shape(k1 * b1, b1, t1), *_shape(k2 * b2, b2, t2))
    sep = ref.separation((0.0, 0.0, k1 * b1, b1, t1), (rx, ry, k2 * b2, b2, t2))[0]
    if f < 1.0 - 1e-6:
        assert sep < 0.0
    elif f > 1.0 + 1e-6:
        assert sep > 0.0


@settings(max_examples=80, deadline=None)
@given(e1=ellipse, e2=ellipse, r=offset)
def test_contact_of_two_growing_ellipses_is_a_touch(e1, e2, r):
    """At s* = sqrt(max F at unit scale) both ellipses (b = s, a = k s) just touch."""
    (_, k1, t1), (_, k2, t2) = e1, e2
    rx, ry = r[0] * math.cos(r[1]), r[0] * math.sin(r[1])
    s = ek.contact_growing(rx, ry, *_shape(k1, 1.0, t1), *_shape(k2, 1.0, t2))
    sep = ref.separation((0.0, 0.0, k1 * s, s, t1), (rx, ry, k2 * s, s, t2))[0]
    assert abs(sep) < TOUCH
    for factor, sign in ((0.999, 1.0), (1.001, -1.0)):
        sep = ref.separation((0.0, 0.0, k1 * s * factor, s * factor, t1),
                             (rx, ry, k2 * s * factor, s * factor, t2))[0]
        assert sign * sep > 0.0


@settings(max_examples=80, deadline=None)
@given(e1=ellipse, e2=ellipse, r=offset)
def test_contact_with_a_fixed_ellipse_is_a_touch(e1, e2, r):
    """A growing ellipse (unit shape M) stops exactly where it touches a fixed one."""
    (_, k1, t1), (b2, k2, t2) = e1, e2
    rx, ry = r[0] * math.cos(r[1]), r[0] * math.sin(r[1])
    fixed = (rx, ry, k2 * b2, b2, t2)
    if ref.form(0.0, 0.0, *fixed) <= 1.0:
        # A centre inside (or, to round-off, on) the fixed ellipse has no room to grow.
        s_touch = ek.contact_fixed(rx, ry, *_shape(k1, 1.0, t1), *_shape(k2 * b2, b2, t2))
        assert 0.0 <= s_touch <= 1e-12
        return
    assume(ref.form(0.0, 0.0, *fixed) > 1.01)  # a centre on the boundary: contact at 0
    s = ek.contact_fixed(rx, ry, *_shape(k1, 1.0, t1), *_shape(k2 * b2, b2, t2))
    assert abs(ref.separation((0.0, 0.0, k1 * s, s, t1), fixed)[0]) < TOUCH
    for factor, sign in ((0.999, 1.0), (1.001, -1.0)):
        sep = ref.separation((0.0, 0.0, k1 * s * factor, s * factor, t1), fixed)[0]
        assert sign * sep > 0.0


@settings(max_examples=80, deadline=None)
@given(k=st.floats(1.0, 6.0), t=st.floats(0.0, math.pi), rho=st.floats(0.0, 0.98),
       phi=st.floats(0.0, 2.0 * math.pi), radius=st.floats(0.5, 50.0))
def test_disc_limit_reaches_the_edge(k, t, rho, phi, radius):
    """The largest ellipse inside a disc has its farthest point on the circle."""
    px, py = rho * radius * math.cos(phi), rho * radius * math.sin(phi)
    s = ek.domain_limit(px, py, k, math.cos(t), math.sin(t), radius, radius, True)
    far = ref.farthest((px, py, k * s, s, t))[0]
    assert far <= radius * (1.0 + 1e-12)
    assert far == pytest.approx(radius, rel=1e-9)


@settings(max_examples=100, deadline=None)
@given(k=st.floats(1.0, 6.0), t=st.floats(0.0, math.pi), u=st.floats(-0.95, 0.95),
       v=st.floats(-0.95, 0.95))
def test_rectangle_limit_reaches_the_edge(k, t, u, v):
    hx, hy = 20.0, 12.0
    px, py = u * hx, v * hy
    s = ek.domain_limit(px, py, k, math.cos(t), math.sin(t), hx, hy, False)
    gap = ref.domain_gap((px, py, k * s, s, t), hx, hy, False)[0]
    assert abs(gap) < 1e-9 * hx


def test_disc_limit_on_the_minor_axis():
    """Centre on the minor axis: the farthest point can leave the axis (q1 = 0)."""
    for py in (0.0, 1.0, 3.0, 8.0):
        s = ek.domain_limit(0.0, py, 3.0, 1.0, 0.0, 10.0, 10.0, True)
        assert ref.farthest((0.0, py, 3.0 * s, s, 0.0))[0] == pytest.approx(10.0, rel=1e-9)


@pytest.mark.parametrize("off", [1e-300, 1e-68, 1e-30, 1e-12, 1e-7])
def test_disc_limit_next_to_the_minor_axis(off):
    """A centre a hair off the minor axis has (nearly) the room it has on it: the root of
    the multiplier then lies orders of magnitude below the bracket's upper end (found by
    hypothesis at 1e-68, where a quarter of the room was given)."""
    t = math.asin(off)
    s = ek.domain_limit(0.0, -1.5, 2.0, math.cos(t), math.sin(t), 5.0, 5.0, True)
    far = ref.farthest((0.0, -1.5, 2.0 * s, s, t))[0]
    assert far <= 5.0 * (1.0 + 1e-12)
    assert far == pytest.approx(5.0, rel=1e-9)


# ---------------------------------------------------------------------- packed planes
def _ellipses(p, idx=None):
    sel = slice(None) if idx is None else idx
    return (p.x[sel], p.y[sel], p.a[sel], p.b[sel], p.angle[sel])


def _close_pairs(p):
    d = np.hypot(p.x[:, None] - p.x[None, :], p.y[:, None] - p.y[None, :])
    close = np.triu(d < p.a[:, None] + p.a[None, :], 1)
    return np.nonzero(close)


def check_plane(p, params):
    """No two ellipses overlap, all lie inside the domain, shapes as stated."""
    hx, hy, disc = domain_geometry(params)
    i, j = _close_pairs(p)
    sep = ref.separation(_ellipses(p, i), _ellipses(p, j)) if i.size else np.ones(1)
    assert sep.min() > -TOUCH, "two ellipses overlap"
    assert ref.domain_gap(_ellipses(p), hx, hy, disc).min() > -1e-9, "an ellipse leaves the domain"
    k = p.a / p.b
    lo = params.aspect_ratio
    hi = params.aspect_ratio if params.aspect_ratio_max is None else params.aspect_ratio_max
    assert np.all((k >= lo * (1 - 1e-12)) & (k <= hi * (1 + 1e-12)))
    assert p.b.min() >= params.r0 * (1 - 1e-12)
    assert p.a.max() <= params.r_max * (1 + 1e-12)
    assert np.all((p.angle >= 0.0) & (p.angle < math.pi))
    assert np.all(np.diff(p.generation) >= 0)
    assert p.pvr == pytest.approx(1.0 - np.sum(np.pi * p.a * p.b) / params.area, abs=1e-12)


SHAPES = dict(shape="ellipse", aspect_ratio=1.5, aspect_ratio_max=3.0)


@pytest.mark.parametrize("growth", ["exact", "stepwise"])
@pytest.mark.parametrize("domain", ["disc", "rectangle"])
def test_plane_geometry_and_target(domain, growth):
    params = ISAParams(domain=domain, diameter=14, width=14, length=10, growth=growth,
                       target_pvr=0.4, dr=0.02, **SHAPES)
    p = pack_ellipse_plane_arrays(params, np.random.default_rng(5))
    check_plane(p, params)
    assert p.reached_target
    if growth == "exact":
        assert p.pvr == pytest.approx(params.target_pvr, abs=1e-9)
    else:  # checked after each sweep: at most one sweep past the target
        assert params.target_pvr - 0.01 < p.pvr <= params.target_pvr


def test_no_grid_point_in_two_ellipses():
    """The dense independent sampler: no point of a 0.01 mm grid lies in two ellipses."""
    params = ISAParams(diameter=10, target_pvr=0.35, orientation=40.0, orientation_spread=20.0,
                       **SHAPES)
    p = pack_ellipse_plane_arrays(params, np.random.default_rng(8))
    twice, covered = ref.multiply_covered(p, 0.01)
    assert covered > 0.6 * (math.pi * 25 / 0.01**2)  # the sampler does see the matter
    assert twice == 0


def test_exact_growth_touches_and_stops():
    """The touch-and-stop invariant, checked with independent geometry: every ellipse
    of a finished generation, at its final scale s, touches the edge, an earlier
    ellipse or a mate that stopped before it, or a mate that grew on past s (taken at
    scale s), and overlaps none of them."""
    params = ISAParams(diameter=10, target_pvr=0.4, n_first=50, schedule=((0.5, 25), (0.0, 30)),
                       **SHAPES)
    p = pack_ellipse_plane_arrays(params, np.random.default_rng(2))
    hx, hy, disc = domain_geometry(params)
    gap = ref.domain_gap(_ellipses(p), hx, hy, disc)
    finished = np.flatnonzero(p.generation < p.generation.max())
    assert finished.size > 50
    worst_touch = 0.0
    for i in finished:
        others = np.flatnonzero((np.arange(p.x.size) != i) & (p.generation <= p.generation[i]))
        d = np.hypot(p.x[others] - p.x[i], p.y[others] - p.y[i])
        others = others[d < p.a[others] + p.a[i] + 1e-9]
        s = p.b[i]
        # a mate of the same generation that stopped later was, at time s, of scale s
        later = (p.generation[others] == p.generation[i]) & (p.b[others] > s)
        ob = np.where(later, s, p.b[others])
        oa = ob * p.a[others] / p.b[others]
        seps = [gap[i]]
        if others.size:
            seps.extend(ref.separation(
                (p.x[i], p.y[i], p.a[i], p.b[i], p.angle[i]),
                (p.x[others], p.y[others], oa, ob, p.angle[others])))
        seps = np.asarray(seps)
        assert seps.min() > -TOUCH
        worst_touch = max(worst_touch, seps.min())
    assert worst_touch < TOUCH


def _generation_setup(rng, n_fixed, n_new, disc):
    """A plane with a grown first generation of ellipses and new seeds placed by the
    real kernel. Returns the plane, the fixed ellipses, the seeds and the first seed."""
    params = ISAParams(domain="disc" if disc else "rectangle", diameter=12, width=12,
                       length=9, n_first=n_fixed, shape="ellipse", aspect_ratio=1.5,
                       aspect_ratio_max=3.0)
    plane = EllipsePlaneState(params)

    def seeds(want):
        cand = rng.random((5000, 2))
        plane.place_seeds(cand, *draw_shapes(params, rng, 5000), want)
        # one angle for both sides: the kernel's (cos, sin) are those of the angle
        t = np.arctan2(plane.si[:plane.n], plane.co[:plane.n])
        plane.co[:plane.n], plane.si[:plane.n] = np.cos(t), np.sin(t)
        return t

    seeds(n_fixed)
    plane.grow(0, float(np.sum(np.pi * plane.k[:plane.n] * 1e-4)), np.inf)
    lo = plane.n
    t = seeds(n_new)
    fixed = (*(v[:lo].copy() for v in (plane.x, plane.y, plane.a, plane.b)), t[:lo])
    new = (plane.x[lo:plane.n].copy(), plane.y[lo:plane.n].copy(), plane.k[lo:plane.n].copy(),
           t[lo:])
    assert lo == n_fixed and plane.n - lo == n_new
    return plane, fixed, new, lo


@pytest.mark.parametrize("disc", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_exact_kernel_matches_brute_force_events(seed, disc):
    plane, fixed, new, lo = _generation_setup(np.random.default_rng(seed), 20, 25, disc)
    want = ref.grow_exact(fixed, new, 0.01, plane.hx, plane.hy, plane.disc, 70.0)
    plane.grow(lo, 0.0, np.inf)
    np.testing.assert_allclose(plane.b[lo:plane.n], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plane.a[lo:plane.n], new[2] * want, rtol=1e-14)


@pytest.mark.parametrize("seed", range(3))
def test_stepwise_kernel_matches_literal_sweeps(seed):
    plane, fixed, new, lo = _generation_setup(np.random.default_rng(seed), 15, 20, True)
    want = ref.grow_stepwise(fixed, new, 0.01, 0.01, plane.hx, plane.hy, plane.disc, 70.0)
    plane.params = plane.params.replace(growth="stepwise")
    plane.grow(lo, 0.0, np.inf)
    np.testing.assert_array_equal(plane.b[lo:plane.n], want)


@pytest.mark.parametrize("growth", ["exact", "stepwise"])
@pytest.mark.parametrize("domain", ["disc", "rectangle"])
def test_aspect_one_repeats_the_circle_packer(domain, growth):
    """Same candidate centres, same contacts: aspect 1 gives the circle plane."""
    params = ISAParams(domain=domain, diameter=30, width=30, length=20, target_pvr=0.3,
                       growth=growth)
    c = pack_plane_arrays(params, np.random.default_rng(7))
    e = pack_ellipse_plane_arrays(params.replace(shape="ellipse"), np.random.default_rng(7))
    assert e.a.size == c.r.size
    np.testing.assert_array_equal(e.x, c.x)
    np.testing.assert_array_equal(e.y, c.y)
    np.testing.assert_allclose(e.a, c.r, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(e.a, e.b)
    np.testing.assert_array_equal(e.generation, c.generation)
    assert e.pvr == pytest.approx(c.pvr, abs=1e-12)


def test_nearly_circular_ellipses_have_the_circle_statistics():
    """Aspect 1.0001 takes the general ellipse path everywhere (no circle shortcut):
    its radius quantiles (10/50/90 %) and counts match the circle packer's within 2 %."""
    params = ISAParams(diameter=40, target_pvr=0.3)
    qc, qe, nc, ne = [], [], [], []
    for s in range(3):
        c = pack_plane_arrays(params, np.random.default_rng(s))
        e = pack_ellipse_plane_arrays(params.replace(shape="ellipse", aspect_ratio=1.0001),
                                      np.random.default_rng(s))
        qc.append(np.quantile(c.r, [0.1, 0.5, 0.9]))
        qe.append(np.quantile(np.sqrt(e.a * e.b), [0.1, 0.5, 0.9]))
        nc.append(c.r.size)
        ne.append(e.a.size)
    np.testing.assert_allclose(np.mean(qe, axis=0), np.mean(qc, axis=0), rtol=0.02)
    assert np.mean(ne) == pytest.approx(np.mean(nc), rel=0.02)


def test_same_seed_same_plane():
    params = ISAParams(diameter=15, target_pvr=0.4, **SHAPES)
    a = pack_ellipse_plane_arrays(params, np.random.default_rng(11))
    b = pack_ellipse_plane_arrays(params, np.random.default_rng(11))
    c = pack_ellipse_plane_arrays(params, np.random.default_rng(12))
    for name in ("x", "y", "a", "b", "angle", "c", "generation"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.x, c.x)
    # the shapes' stream derives from the seed sequence: it does not move the centres'
    seq = np.random.SeedSequence(11)
    d = pack_ellipse_plane_arrays(params, np.random.default_rng(seq))
    np.testing.assert_array_equal(d.a, a.a)


def test_orientation_as_requested():
    """Axial data: mean direction and spread from the doubled angles."""
    params = ISAParams(diameter=20, target_pvr=0.4, shape="ellipse", aspect_ratio=2.0,
                       orientation=30.0, orientation_spread=10.0, n_first=300,
                       schedule=((0.5, 200), (0.0, 300)))
    p = pack_ellipse_plane_arrays(params, np.random.default_rng(4))
    z = np.mean(np.exp(2j * p.angle))
    mean = math.degrees(np.angle(z) / 2.0) % 180.0
    spread = math.degrees(math.sqrt(-math.log(abs(z)) / 2.0))  # wrapped normal
    assert p.angle.size > 500
    assert mean == pytest.approx(30.0, abs=1.5)
    assert spread == pytest.approx(10.0, rel=0.1)
    uniform = pack_ellipse_plane_arrays(params.replace(orientation=None),
                                        np.random.default_rng(4))
    z = np.mean(np.exp(2j * uniform.angle))
    assert abs(z) < 4.0 / math.sqrt(uniform.angle.size)  # no preferred direction
    counts, _ = np.histogram(uniform.angle, bins=6, range=(0.0, math.pi))
    assert counts.min() > 0.8 * counts.mean()


def test_aspect_ratios_fixed_or_uniform():
    params = ISAParams(diameter=15, target_pvr=0.4, shape="ellipse", aspect_ratio=2.5)
    p = pack_ellipse_plane_arrays(params, np.random.default_rng(1))
    np.testing.assert_allclose(p.a / p.b, 2.5, rtol=1e-12)
    p = pack_ellipse_plane_arrays(params.replace(aspect_ratio=1.5, aspect_ratio_max=3.5),
                                  np.random.default_rng(1))
    k = p.a / p.b
    assert 1.5 <= k.min() < 1.7 and 3.3 < k.max() <= 3.5
    assert np.mean(k) == pytest.approx(2.5, abs=0.1)


@pytest.mark.parametrize("rule", ["minor", "major", "mean"])
def test_third_axis(rule):
    params = ISAParams(diameter=10, target_pvr=0.5, shape="ellipse", aspect_ratio=2.0,
                       third_axis=rule)
    p = pack_ellipse_plane_arrays(params, np.random.default_rng(0))
    want = {"minor": p.b, "major": p.a, "mean": np.sqrt(p.a * p.b)}[rule]
    np.testing.assert_allclose(p.c, want, rtol=1e-15)
    assert p.h_max == pytest.approx(want.max())
    with pytest.raises(ValueError, match="third_axis = 'tall'"):
        third_semi_axis(p.a, p.b, "tall")


def test_r_max_caps_the_major_semi_axis():
    params = ISAParams(diameter=20, r_max=0.6, target_pvr=0.6, shape="ellipse",
                       aspect_ratio=2.0)
    p = pack_ellipse_plane_arrays(params, np.random.default_rng(0))
    assert p.a.max() == pytest.approx(0.6)
    check_plane(p, params)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    domain=st.sampled_from(["disc", "rectangle"]),
    size=st.floats(4, 12),
    n_first=st.integers(1, 40),
    target=st.floats(0.35, 0.9),
    k=st.floats(1.0, 4.0),
    k_extra=st.floats(0.0, 2.0),
    orientation=st.one_of(st.none(), st.floats(0.0, 180.0)),
    growth=st.sampled_from(["exact", "stepwise"]),
    seed=st.integers(0, 2**32),
)
def test_any_plane_is_a_valid_packing(domain, size, n_first, target, k, k_extra, orientation,
                                      growth, seed):
    params = ISAParams(domain=domain, diameter=size, width=size, length=0.7 * size,
                       n_first=n_first, schedule=((0.5, 15), (0.0, 30)), target_pvr=target,
                       growth=growth, dr=0.02, eps=size / 20, shape="ellipse", aspect_ratio=k,
                       aspect_ratio_max=k + k_extra, orientation=orientation,
                       orientation_spread=15.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PackingWarning)
        p = pack_ellipse_plane_arrays(params, np.random.default_rng(seed))
    check_plane(p, params)
    if p.reached_target and growth == "exact":  # exact, or short by less than one seed
        assert target - 1e-9 <= p.pvr <= target + math.pi * (k + k_extra) * params.r0**2 / (
            params.area) + 1e-12


def test_growth_rules_agree_statistically():
    """Stepwise growth converges to the exact rule as dr -> 0: minor semi-axis
    quantiles (10/50/90 %, 4 seeds) at the same dr (which also sets the seeding margin
    r0 + dr). At dr = 0.01 mm the sweeps stop each ellipse up to a step short of
    contact (11-18 % low here, sizes are only 2-20 steps); at 0.002 mm within 5 %."""
    params = ISAParams(diameter=25, target_pvr=0.35, shape="ellipse", aspect_ratio=2.0,
                       n_first=400, schedule=((0.45, 160), (0.35, 320), (0.0, 480)))

    def quantiles(p):
        return np.mean([np.quantile(pack_ellipse_plane_arrays(p, np.random.default_rng(s)).b,
                                    [0.1, 0.5, 0.9]) for s in range(4)], axis=0)

    gap = {}
    for dr in (0.01, 0.002):
        exact = quantiles(params.replace(dr=dr))
        gap[dr] = np.abs(quantiles(params.replace(growth="stepwise", dr=dr)) / exact - 1)
    assert np.all(gap[0.002] < 0.05), gap
    assert np.all(gap[0.002] < gap[0.01]), gap


def test_generate_an_ellipsoid_sample():
    """End to end: ellipse planes become ellipsoids (c = b by default) that the
    sampler fills exactly: grid points checked against the particle table directly."""
    import isa_data

    params = ISAParams(shape="ellipse", aspect_ratio=2, diameter=16, height=5, eps=0.5)
    ds = isa_data.generate(params, seed=1, threads=1)
    assert ds.identical(isa_data.generate(params, seed=1, threads=2))  # whatever the threads
    a, b, c = (ds[f"particle_{n}"].values for n in ("a", "b", "c"))
    np.testing.assert_allclose(a / b, 2.0, rtol=1e-12)
    np.testing.assert_array_equal(c, b)
    assert 0.0 < float(ds.air_voids) < 1.0
    x, y, z = (ds[f"particle_{n}"].values for n in ("x", "y", "z"))
    t = ds.particle_angle.values
    rng = np.random.default_rng(0)
    pts = [tuple(int(rng.integers(n)) for n in ds.void.shape) for _ in range(400)]
    checked = 0
    for iz, iy, ix in pts:
        if not ds.mask.values[iz, iy, ix]:
            continue
        pz, py, px = float(ds.z[iz]), float(ds.y[iy]), float(ds.x[ix])
        f = ref.form(px, py, x, y, a, b, t) + ((pz - z) / c) ** 2
        if np.min(np.abs(f - 1.0)) < 1e-9:
            continue  # on a surface: either answer is round-off
        assert bool(ds.void.values[iz, iy, ix]) == bool(np.all(f > 1.0))
        checked += 1
    assert checked > 200
