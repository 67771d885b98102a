"""Specification of isa_data.generator.geometry: grid-free void fraction and void surface.

Truth: closed forms (one sphere, a lens of two spheres, spheres cut by the window),
an independent brute-force Monte Carlo in plain numpy, invariants (seeds, threads,
ellipsoid volume) and the convergence of the voxel measures of isa_data.analysis.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import isa_data
from isa_data.analysis import continuous_measures
from isa_data.generator.geometry import (
    Window,
    continuous_geometry,
    void_fraction,
    void_surface_area,
)
from isa_data.generator.particles import Particles

BOX = Window.rectangle(6.0, 6.0, 6.0)


def spheres(rows):
    a = np.asarray(rows, dtype=float).reshape(-1, 4)
    return Particles.spheres(a[:, 0], a[:, 1], a[:, 2], a[:, 3])


def cap_area(r, h):
    return 2 * math.pi * r * h


def cap_volume(r, h):
    return math.pi * h * h * (3 * r - h) / 3


def lens(r1, r2, d):
    """Caps of two overlapping spheres at distance d: (cap heights h1, h2)."""
    d1 = (d * d + r1 * r1 - r2 * r2) / (2 * d)
    return r1 - d1, r2 - (d - d1)


def close(value, truth, se, rel=0.0):
    """Within 5 standard errors (plus a relative slack for deterministic quadrature)."""
    return abs(value - truth) <= 5 * se + rel * abs(truth) + 1e-9


# ----------------------------------------------------------------------- closed forms
def test_one_sphere_inside_the_window():
    p = spheres([0.3, -0.2, 3.0, 1.2])
    s = void_surface_area(p, BOX)
    assert s.area == pytest.approx(4 * math.pi * 1.2**2, rel=1e-12)  # exact: no neighbour
    assert s.standard_error == 0.0
    f = void_fraction(p, BOX, line_spacing=0.05)
    truth = 1 - 4 / 3 * math.pi * 1.2**3 / BOX.volume
    assert close(f.value, truth, f.standard_error)
    assert 0 < f.standard_error < 2e-3
    assert f.window_volume == pytest.approx(216.0)


def test_two_overlapping_spheres_lens():
    # An oblique axis, so that the latitude arcs are not aligned with anything.
    r1, r2 = 1.3, 0.9
    c1 = np.array([-0.4, -0.3, 2.8])
    axis = np.array([0.6, 0.48, 0.64])
    d = 1.5
    c2 = c1 + d * axis / np.linalg.norm(axis)
    p = spheres([[*c1, r1], [*c2, r2]])
    h1, h2 = lens(r1, r2, d)
    area = 4 * math.pi * (r1**2 + r2**2) - cap_area(r1, h1) - cap_area(r2, h2)
    union = 4 / 3 * math.pi * (r1**3 + r2**3) - cap_volume(r1, h1) - cap_volume(r2, h2)
    s = void_surface_area(p, BOX, step=0.02)
    assert close(s.area, area, s.standard_error)
    assert s.standard_error < 1e-3 * area
    f = void_fraction(p, BOX, line_spacing=0.05)
    assert close(f.void_volume, BOX.volume - union, f.void_volume_se)


def test_sphere_inside_another_has_no_surface():
    p = spheres([[0, 0, 3, 1.5], [0.2, 0.1, 3.1, 0.5]])
    s = void_surface_area(p, BOX)
    assert s.area == pytest.approx(4 * math.pi * 1.5**2)


def test_identical_spheres_count_once():
    p = spheres([[0, 0, 3, 1.0], [0, 0, 3, 1.0]])
    assert void_surface_area(p, BOX).area == pytest.approx(4 * math.pi)


def test_sphere_cut_by_window_top_and_bottom():
    r = 1.0
    top = spheres([0.0, 0.0, 6.0 - 0.3, r])  # 0.7 above the top
    s = void_surface_area(top, BOX)
    assert s.area == pytest.approx(cap_area(r, 2 * r - 0.7), rel=1e-12)  # zone 2 pi r h
    f = void_fraction(top, BOX, line_spacing=0.05)
    inside = 4 / 3 * math.pi - cap_volume(r, 0.7)
    assert close(f.void_volume, BOX.volume - inside, f.void_volume_se)
    bottom = spheres([0.0, 0.0, -0.5, r])
    assert void_surface_area(bottom, BOX).area == pytest.approx(cap_area(r, 0.5), rel=1e-12)


def test_sphere_cut_by_rectangle_side():
    # Archimedes holds about any axis: the zone inside x <= 3 is 2 pi r * 1.4.
    p = spheres([3.0 - 0.4, 0.5, 3.0, 1.0])
    s = void_surface_area(p, BOX, step=0.01)
    assert close(s.area, cap_area(1.0, 1.4), s.standard_error, rel=2e-3)


def test_particles_outside_the_window_change_nothing():
    inside = [0, 0, 3, 1.0]
    far = [[10, 0, 3, 1.0], [0, 0, -5, 1.0], [0, 0, 12, 2.0]]
    a = void_surface_area(spheres([inside]), BOX)
    b = void_surface_area(spheres([inside, *far]), BOX)
    assert a.area == b.area


@settings(max_examples=25, deadline=None)
@given(
    r1=st.floats(0.3, 1.5), r2=st.floats(0.3, 1.5), t=st.floats(0.05, 0.95),
    theta=st.floats(0, math.pi), phi=st.floats(0, 2 * math.pi),
)
def test_lens_area_any_pair(r1, r2, t, theta, phi):
    # centre distance strictly between |r1 - r2| and r1 + r2: a proper lens
    d = abs(r1 - r2) + t * (r1 + r2 - abs(r1 - r2))
    st_ = math.sin(theta)
    u = np.array([st_ * math.cos(phi), st_ * math.sin(phi), math.cos(theta)])
    c1 = np.array([0.0, 0.0, 3.0]) - 0.5 * d * u
    c2 = c1 + d * u
    h1, h2 = lens(r1, r2, d)
    truth = 4 * math.pi * (r1**2 + r2**2) - cap_area(r1, h1) - cap_area(r2, h2)
    step = 0.02
    s = void_surface_area(spheres([[*c1, r1], [*c2, r2]]), BOX, step=step)
    # Two replicates give one degree of freedom per sphere: for a near-vertical axis
    # theta(z) is a step and both may agree by chance. The midpoint rule's own bound
    # holds anyway: each sphere's theta has one jump at most, worth 2 pi r h.
    bound = 2 * math.pi * (r1 + r2) * step
    assert abs(s.area - truth) <= max(5 * s.standard_error, bound)


# ----------------------------------------------------------------------- reference
def brute_force(p: Particles, window: Window, n: int, seed: int):
    """Plain numpy Monte Carlo: uniform points in the window and on every sphere."""
    rng = np.random.default_rng(seed)
    hx, hy = window.half_sides
    c, r = p.centres, p.a

    def inside_window(q):
        ok = (q[:, 2] >= 0) & (q[:, 2] <= window.height)
        if window.kind == "disc":
            return ok & (q[:, 0] ** 2 + q[:, 1] ** 2 <= hx * hx)
        return ok & (np.abs(q[:, 0]) <= hx) & (np.abs(q[:, 1]) <= hy)

    def covered(q, skip=-1):
        d2 = ((q[:, None, :] - c[None, :, :]) ** 2).sum(-1)
        d2[:, skip] = np.inf if skip >= 0 else d2[:, skip]
        return (d2 <= r[None, :] ** 2).any(axis=1)

    q = rng.uniform([-hx, -hy, 0], [hx, hy, window.height], (n, 3))
    q = q[inside_window(q)]
    void = ~covered(q)
    frac = void.mean()
    frac_se = math.sqrt(frac * (1 - frac) / q.shape[0])
    area, var = 0.0, 0.0
    for i in range(len(p)):
        u = rng.normal(size=(n // len(p), 3))
        s = c[i] + r[i] * u / np.linalg.norm(u, axis=1)[:, None]
        keep = inside_window(s) & ~covered(s, skip=i)
        a = 4 * math.pi * r[i] ** 2
        area += a * keep.mean()
        var += a * a * keep.mean() * (1 - keep.mean()) / s.shape[0]
    return frac, frac_se, area, math.sqrt(var)


@pytest.mark.parametrize("window", [Window.disc(5.0, 3.0), Window.rectangle(4.0, 5.0, 3.0)])
def test_against_brute_force_on_random_spheres(window):
    rng = np.random.default_rng(3)
    n = 14
    rows = np.column_stack([
        rng.uniform(-2.6, 2.6, n), rng.uniform(-2.6, 2.6, n), rng.uniform(-0.5, 3.5, n),
        rng.uniform(0.3, 1.1, n),
    ])
    p = spheres(rows)
    frac, frac_se, area, area_se = brute_force(p, window, 120_000, seed=7)
    g = continuous_geometry(p, window, line_spacing=0.05, surface_step=0.02)
    assert abs(g.air_voids - frac) <= 5 * math.hypot(frac_se, g.air_voids_se)
    assert abs(g.surface_area - area) <= 5 * math.hypot(area_se, g.surface_area_se)
    assert g.specific_surface == pytest.approx(g.surface_area / window.volume)
    assert g.surface_per_void_volume == pytest.approx(g.surface_area / g.void_volume)


# ----------------------------------------------------------------------- invariants
def test_seed_and_threads_give_identical_values(small_params):
    ds = isa_data.generate(small_params, seed=2)
    p, w = Particles.from_variables(ds), Window.from_attrs(ds.attrs)
    a = continuous_geometry(p, w, seed=5, threads=1)
    b = continuous_geometry(p, w, seed=5, threads=2)
    c = continuous_geometry(p, w, seed=6, threads=2)
    assert (a.air_voids, a.surface_area) == (b.air_voids, b.surface_area)
    assert (a.air_voids, a.surface_area) != (c.air_voids, c.surface_area)
    # different seeds agree within their stated errors
    assert abs(a.air_voids - c.air_voids) <= 5 * math.hypot(a.air_voids_se, c.air_voids_se)
    assert abs(a.surface_area - c.surface_area) <= 5 * math.hypot(
        a.surface_area_se, c.surface_area_se)


def ellipsoids(rows):
    a = np.asarray(rows, dtype=float).reshape(-1, 7)
    none = np.full(a.shape[0], -1)
    return Particles(x=a[:, 0], y=a[:, 1], z=a[:, 2], a=a[:, 3], b=a[:, 4], c=a[:, 5],
                     angle=a[:, 6], plane=none, generation=none)


def test_one_ellipsoid_volume_and_area():
    from scipy.special import elliprg

    a, b, c = 1.4, 0.8, 0.6
    p = ellipsoids([0.2, -0.1, 3.0, a, b, c, 0.7])
    f = void_fraction(p, BOX, line_spacing=0.05)
    assert close(f.void_volume, BOX.volume - 4 / 3 * math.pi * a * b * c, f.void_volume_se)
    s = void_surface_area(p, BOX)
    exact = 4 * math.pi * a * b * c * elliprg(a**-2, b**-2, c**-2)  # Carlson's R_G
    assert close(s.area, exact, s.standard_error, rel=1e-4)
    # a sphere given as an ellipsoid table row (a = b = c) measures as a sphere
    sph = ellipsoids([[0.2, -0.1, 3.0, 1.0, 1.0, 1.0, 0.0], [0, 0, 3.0, a, b, c, 0.3]])
    assert not sph.is_spherical
    assert void_surface_area(sph.select([0]), BOX).area == pytest.approx(4 * math.pi)


def brute_force_ellipsoids(p: Particles, window: Window, n: int, seed: int):
    """Plain numpy: area-weighted random points on each ellipsoid, tested against all."""
    rng = np.random.default_rng(seed)
    hx, hy = window.half_sides
    ct, st = np.cos(p.angle), np.sin(p.angle)

    def inside(q, j):
        d = q - p.centres[j]
        u = (d[:, 0] * ct[j] + d[:, 1] * st[j]) / p.a[j]
        v = (-d[:, 0] * st[j] + d[:, 1] * ct[j]) / p.b[j]
        return u * u + v * v + (d[:, 2] / p.c[j]) ** 2 <= 1

    area, var = 0.0, 0.0
    for i in range(len(p)):
        s = rng.normal(size=(n, 3))
        s /= np.linalg.norm(s, axis=1)[:, None]
        e = s * [p.a[i], p.b[i], p.c[i]]
        q = p.centres[i] + np.column_stack(
            [e[:, 0] * ct[i] - e[:, 1] * st[i], e[:, 0] * st[i] + e[:, 1] * ct[i], e[:, 2]])
        ok = (q[:, 2] >= 0) & (q[:, 2] <= window.height)
        ok &= (np.abs(q[:, 0]) <= hx) & (np.abs(q[:, 1]) <= hy)
        for j in range(len(p)):
            if j != i:
                ok &= ~inside(q, j)
        w = 4 * math.pi * p.a[i] * p.b[i] * p.c[i] * np.sqrt(
            ((s / [p.a[i], p.b[i], p.c[i]]) ** 2).sum(1))
        g = w * ok
        area += g.mean()
        var += g.var() / n
    return area, math.sqrt(var)


def test_ellipsoids_against_brute_force():
    rng = np.random.default_rng(11)
    n = 10
    rows = np.column_stack([
        rng.uniform(-2.5, 2.5, n), rng.uniform(-2.5, 2.5, n), rng.uniform(-0.3, 6.3, n),
        rng.uniform(0.8, 1.3, n), rng.uniform(0.4, 0.8, n), rng.uniform(0.3, 0.9, n),
        rng.uniform(0, math.pi, n),
    ])
    p = ellipsoids(rows)
    ref, ref_se = brute_force_ellipsoids(p, BOX, 40_000, seed=2)
    s = void_surface_area(p, BOX, step=0.05)
    assert abs(s.area - ref) <= 5 * math.hypot(ref_se, s.standard_error)
    g = continuous_measures(p, BOX)  # the labelled layer takes ellipsoids too
    assert float(g.continuous_surface_area) > 0


def test_bad_input_is_named():
    p = spheres([0, 0, 3, 1.0])
    with pytest.raises(ValueError, match="line_spacing"):
        void_fraction(p, BOX, line_spacing=0)
    with pytest.raises(ValueError, match="seed"):
        void_fraction(p, BOX, seed=-1)
    with pytest.raises(ValueError, match="Particles"):
        void_fraction(np.zeros((1, 4)), BOX)
    with pytest.raises(ValueError, match="diameter"):
        Window.disc(-1.0, 3.0)
    with pytest.raises(ValueError, match="window="):
        continuous_measures(p)


def test_window_from_the_dataset(small_params):
    ds = isa_data.generate(small_params, seed=1)
    w = Window.from_attrs(ds.attrs)
    assert (w.kind, w.diameter, w.height) == ("disc", 16.0, 6.0)
    with pytest.raises(ValueError, match="isa_params"):
        Window.from_attrs({})
    # the whole stack, ends included: the window is [0, hi - lo] and holds every particle
    ds = isa_data.generate(small_params.replace(window="stack"), seed=1)
    w = Window.from_attrs(ds.attrs)
    p = Particles.from_variables(ds)
    assert w.height == pytest.approx(float((p.z + p.c).max()))
    assert float((p.z - p.c).min()) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="sampled_window"):
        Window.from_attrs({"isa_params": ds.attrs["isa_params"]})


# ----------------------------------------------------------------------- labelled layer
def test_continuous_measures_dataset(small_params):
    ds = isa_data.generate(small_params, seed=1)
    out = continuous_measures(ds)
    units = {
        "continuous_air_voids": "1", "continuous_surface_area": "mm2",
        "continuous_specific_surface": "mm-1", "continuous_surface_per_void_volume": "mm-1",
    }
    for name, unit in units.items():
        assert out[name].attrs["units"] == unit
        assert out[name].attrs["standard_error"] >= 0
        assert out[name].attrs["long_name"]
    assert float(out.continuous_air_voids_se) == out.continuous_air_voids.attrs["standard_error"]
    assert float(out.continuous_specific_surface) == pytest.approx(
        float(out.continuous_surface_area) / (math.pi * 64 * 6))


def test_analyse_adds_them_when_particles_are_there(small_params):
    import json

    ds = isa_data.generate(small_params, seed=1)
    assert "continuous_air_voids" not in isa_data.analyse(ds)  # off by default (cost)
    out = isa_data.analyse(ds, continuous=True)
    opts = json.loads(out.attrs["analysis_options"])
    assert opts["continuous"] and opts["continuous_added"]
    assert 0 < float(out.continuous_air_voids) < 1
    off = isa_data.analyse(ds, continuous=False)
    assert "continuous_air_voids" not in off
    assert json.loads(off.attrs["analysis_options"])["continuous_added"] is False
    # a sample without particles (a study file or a CT scan) is analysed as before
    bare = ds.drop_vars([v for v in ds.variables if str(v).startswith("particle_")])
    with pytest.warns(UserWarning, match="no particle table"):  # said, not silent
        plain = isa_data.analyse(bare, continuous=True)
    assert "continuous_air_voids" not in plain
    assert json.loads(plain.attrs["analysis_options"])["continuous_added"] is False
    # analysing an analysed sample replaces, not duplicates
    again = isa_data.analyse(out, continuous=True)
    assert float(again.continuous_air_voids) == float(out.continuous_air_voids)
    with pytest.raises(ValueError, match="continuous"):
        isa_data.analyse(ds, continuous="yes")


# ----------------------------------------------------------------------- convergence
def test_voxel_measures_approach_the_continuous_values():
    """Same stack at eps 0.4 and 0.2 (the stack does not depend on eps): the voxel
    air voids and Crofton surface move towards the grid-free values as eps falls."""
    base = isa_data.ISAParams(diameter=20, height=8, eps=0.4)
    coarse = isa_data.analyse(isa_data.generate(base, seed=1), continuous=True)
    fine = isa_data.analyse(isa_data.generate(base.replace(eps=0.2), seed=1), continuous=True)
    cs = float(coarse.continuous_specific_surface)
    assert float(fine.continuous_specific_surface) == cs  # the same particles
    err = [abs(float(d.specific_surface) - cs) for d in (coarse, fine)]
    assert err[1] < err[0]
    assert float(fine.specific_surface) < cs  # the grid misses thin voids: from below
    av = float(coarse.continuous_air_voids)
    av_err = [abs(float(d.air_voids) - av) for d in (coarse, fine)]
    assert av_err[1] < av_err[0]


def test_cli_analyse_continuous(tmp_path, small_params, capsys):
    from isa_data import io
    from isa_data.cli import main

    path = io.save(isa_data.generate(small_params, seed=1), tmp_path / "s.nc")
    assert main(["analyse", str(path)]) == 0
    assert "from the particles" not in capsys.readouterr().out
    assert main(["analyse", str(path), "--continuous"]) == 0
    assert "specific surface from the particles" in capsys.readouterr().out
