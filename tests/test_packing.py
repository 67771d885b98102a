"""2D touch-and-stop packing: geometry, the two growth rules, the author's figures."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import reference
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from isa_data import ISAParams, PackingWarning, pack_plane
from isa_data.generator.packing import PlaneState, domain_geometry, pack_plane_arrays

AUTHOR = ISAParams(
    domain="rectangle", width=100, length=100, n_first=500, r0=0.01, dr=0.01, target_pvr=0.30
)
TOL = 1e-9  # round-off allowed in contact tests, mm


def gaps(p, params):
    """Per circle: distance to the domain edge and smallest gap to another circle."""
    hx, hy, disc = domain_geometry(params)
    edge = (
        np.array(
            [reference.boundary_gap(x, y, hx, hy, disc) for x, y in zip(p.x, p.y, strict=True)]
        )
        - p.r
    )
    d = np.hypot(p.x[:, None] - p.x[None, :], p.y[:, None] - p.y[None, :])
    between = d - p.r[:, None] - p.r[None, :]
    np.fill_diagonal(between, np.inf)
    return edge, between.min(axis=1)


def check_plane(p, params):
    edge, between = gaps(p, params)
    assert edge.min() >= -TOL, "a circle leaves the domain"
    assert between.min() >= -TOL, "two circles overlap"
    assert p.r.max() <= params.r_max + TOL
    assert p.r.min() >= params.r0
    assert np.all(np.diff(p.generation) >= 0)


@pytest.mark.parametrize("growth", ["exact", "stepwise"])
@pytest.mark.parametrize("domain", ["disc", "rectangle"])
def test_plane_geometry_and_target(domain, growth):
    params = ISAParams(
        domain=domain, diameter=30, width=30, length=20, growth=growth, target_pvr=0.35
    )
    p = pack_plane_arrays(params, np.random.default_rng(5))
    check_plane(p, params)
    assert p.reached_target
    if growth == "exact":  # the stop is solved exactly between two events
        assert p.pvr == pytest.approx(params.target_pvr, abs=1e-9)
    else:  # checked after each sweep: at most one sweep past the target
        assert params.target_pvr - 0.01 < p.pvr <= params.target_pvr


def test_exact_growth_touches_and_stops():
    """Every particle of a finished generation touches an edge or another particle."""
    params = ISAParams(diameter=20, target_pvr=0.4)
    p = pack_plane_arrays(params, np.random.default_rng(2))
    edge, between = gaps(p, params)
    finished = p.generation < p.generation.max()
    contact = np.minimum(edge, between)[finished]
    assert np.abs(contact).max() < 1e-9


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    domain=st.sampled_from(["disc", "rectangle"]),
    size=st.floats(4, 25),
    aspect=st.floats(0.5, 2),
    n_first=st.integers(1, 60),
    target=st.floats(0.3, 0.9),
    r_max=st.floats(0.5, 5),
    growth=st.sampled_from(["exact", "stepwise"]),
    seed=st.integers(0, 2**32),
)
def test_any_plane_is_a_valid_packing(domain, size, aspect, n_first, target, r_max, growth, seed):
    params = ISAParams(
        domain=domain,
        diameter=size,
        width=size,
        length=size * aspect,
        n_first=n_first,
        schedule=((0.5, 20), (0.0, 40)),
        target_pvr=target,
        r_max=r_max,
        growth=growth,
        dr=0.02,
        eps=size / 20,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PackingWarning)
        p = pack_plane_arrays(params, np.random.default_rng(seed))
    check_plane(p, params)
    assert p.pvr >= target - 0.05 or not p.reached_target
    if p.reached_target and growth == "exact":  # exact, or short by less than one seed
        assert target - 1e-9 <= p.pvr <= target + math.pi * params.r0**2 / params.area


def _generation_setup(rng, n_fixed, n_new, disc):
    """A plane with a grown first generation and new seeds placed by the real kernel.

    Returns the plane, the fixed circles (copies) and the index of the first new seed.
    """
    params = ISAParams(domain="disc" if disc else "rectangle", diameter=12, width=12,
                       length=9, n_first=n_fixed)
    plane = PlaneState(params)
    plane.place_seeds(rng.random((5000, 2)), n_fixed)
    plane.grow(0, plane.n * math.pi * 1e-4, np.inf)
    lo = plane.n
    plane.place_seeds(rng.random((5000, 2)), n_new)
    fixed = (plane.x[:lo].copy(), plane.y[:lo].copy(), plane.r[:lo].copy())
    return plane, fixed, lo


@pytest.mark.parametrize("disc", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_exact_kernel_matches_brute_force_events(seed, disc):
    plane, fixed, lo = _generation_setup(np.random.default_rng(seed), 25, 30, disc)
    want = reference.grow_exact(*fixed, plane.x[lo:plane.n], plane.y[lo:plane.n], 0.01,
                                plane.hx, plane.hy, plane.disc, 70.0)
    plane.grow(lo, 0.0, np.inf)
    np.testing.assert_allclose(plane.r[lo:plane.n], want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_stepwise_kernel_matches_literal_sweeps(seed):
    plane, fixed, lo = _generation_setup(np.random.default_rng(seed), 20, 25, True)
    want = reference.grow_stepwise(*fixed, plane.x[lo:plane.n], plane.y[lo:plane.n], 0.01,
                                   0.01, plane.hx, plane.hy, plane.disc, 70.0)
    plane.params = plane.params.replace(growth="stepwise")
    plane.grow(lo, 0.0, np.inf)
    np.testing.assert_array_equal(plane.r[lo:plane.n], want)


def test_r_max_caps_growth():
    params = ISAParams(diameter=20, r_max=0.5, target_pvr=0.6)
    p = pack_plane_arrays(params, np.random.default_rng(0))
    assert p.r.max() == pytest.approx(0.5)
    check_plane(p, params)


def _mean_quantiles(params, seeds):
    qs = [
        np.quantile(pack_plane_arrays(params, np.random.default_rng(s)).r, [0.1, 0.5, 0.9])
        for s in seeds
    ]
    return np.mean(qs, axis=0)


def test_growth_rules_agree_statistically():
    """Exact (dr -> 0) and stepwise growth give the same radius quantiles (10/50/90 %).

    Stepwise growth stops each particle up to one step dr short of contact, an O(dr)
    error: at the author's dr = 0.01 mm it lowers the quantiles of radii that are only
    5 to 25 steps long by 4 to 15 %. At dr = 0.002 mm the rules agree within 5 %, and
    the gap shrinks as dr does, as it must if "exact" is the limit of the sweeps.
    """
    seeds = range(300, 310)
    gap = {}
    for dr in (0.01, 0.002):
        exact = _mean_quantiles(AUTHOR.replace(dr=dr), seeds)
        stepwise = _mean_quantiles(AUTHOR.replace(dr=dr, growth="stepwise"), seeds)
        gap[dr] = np.abs(exact / stepwise - 1)
    assert np.all(gap[0.002] < 0.05), gap
    assert np.all(gap[0.002] < gap[0.01]), gap


def test_author_configuration_matches_the_papers():
    """100 x 100 mm, N0 = 500, r0 = dr = 0.01 mm, target 30 % (docs/method.md, section 1)."""
    counts, medians, p90s, largest = [], [], [], []
    for s in range(6):
        p = pack_plane_arrays(AUTHOR, np.random.default_rng(s))
        counts.append(p.r.size)
        medians.append(np.median(p.r))
        p90s.append(np.quantile(p.r, 0.9))
        largest.append(p.r.max())
        assert p.pvr == pytest.approx(0.30, abs=1e-9)
    # The paper's "about 5,900 to 6,100": generations come in blocks of 200-600 seeds.
    assert 5500 <= np.mean(counts) <= 6500
    assert np.mean(medians) == pytest.approx(0.24, rel=0.08)
    assert np.mean(p90s) == pytest.approx(0.9, rel=0.08)
    assert 3.5 <= np.mean(largest) <= 6.0


def test_pack_plane_dataset_and_reproducibility():
    params = ISAParams(diameter=20)
    a = pack_plane(params, seed=11)
    b = pack_plane(params, seed=11)
    c = pack_plane(params, seed=12)
    assert a.identical(b)
    assert not np.array_equal(a.x.values, c.x.values)
    assert a.sizes["circle"] == a.r.size
    assert set(a.data_vars) == {"x", "y", "r", "generation"}
    assert a.r.attrs["units"] == "mm"
    assert a.attrs["pvr"] == pytest.approx(0.3, abs=1e-9)
    assert a.attrs["n_generations"] == int(a.generation.max()) + 1


def test_no_room_stops_with_warning():
    """A target below what seeds can reach terminates, warns and records the PVR."""
    params = ISAParams(
        diameter=10, r0=0.4, dr=0.4, target_pvr=0.01, n_first=5, schedule=((0.0, 50),)
    )
    with pytest.warns(PackingWarning, match="packing stopped at planar void ratio"):
        ds = pack_plane(params, seed=0)
    assert ds.attrs["reached_target"] == 0
    assert ds.attrs["pvr"] > 0.01


@pytest.mark.parametrize("growth", ["exact", "stepwise"])
@pytest.mark.parametrize("domain", ["disc", "rectangle"])
def test_adaptive_index_never_changes_a_plane(monkeypatch, growth, domain):
    """The two-grid index with regridding is a speed-up only: the same plane, bit for
    bit, as one fixed grid holding every circle."""
    from isa_data.generator import packing

    params = ISAParams(domain=domain, diameter=30, width=30, length=20, target_pvr=0.12,
                       growth=growth)
    seen = []
    adapt = packing.PlaneState._adapt_index

    def spy(self, lo):
        adapt(self, lo)
        seen.append((self.small[1], self.n_large))

    monkeypatch.setattr(packing.PlaneState, "_adapt_index", spy)
    fast = pack_plane_arrays(params, np.random.default_rng(5))
    # the run exercised both regridding and the coarse grid
    assert min(cs for cs, _ in seen) < 0.5 * packing.cell_size(params)
    assert max(n for _, n in seen) > 0
    monkeypatch.setattr(packing, "_LARGE_RADIUS", math.inf)  # nothing leaves the fine grid
    monkeypatch.setattr(packing, "_REGRID", 0.0)  # which never changes
    seen.clear()
    single = pack_plane_arrays(params, np.random.default_rng(5))
    assert {cs for cs, _ in seen} == {packing.cell_size(params)}
    assert max(n for _, n in seen) == 0
    for name in ("x", "y", "r", "generation"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(single, name))
    assert fast.pvr == single.pvr


def test_pack_plane_of_ellipses_writes_their_axes(monkeypatch):
    """pack_plane takes the ellipse packer of stacking.plane_packer (a stand-in here)."""
    from isa_data.generator import stacking
    from isa_data.generator.packing import PlaneArrays

    def fake(params, rng, *, warn=True):
        n = 4
        a = rng.uniform(1, 2, n)
        return PlaneArrays(x=np.zeros(n), y=np.zeros(n), a=a, b=a / 2, angle=np.ones(n),
                           c=a / 2, generation=np.zeros(n, np.int32), pvr=0.4,
                           n_generations=1, reached_target=True)

    monkeypatch.setattr(stacking, "plane_packer", lambda p: fake)
    ds = pack_plane(ISAParams(diameter=10, shape="ellipse", aspect_ratio=2), seed=1)
    assert ds.sizes == {"ellipse": 4} and "r" not in ds
    np.testing.assert_array_equal(ds.b.values, ds.a.values / 2)
    assert ds.angle.attrs["units"] == "rad" and ds.attrs["pvr"] == 0.4
