"""Stacking: heights k_{i+1} = k_i + h_max_i (1 - mu), a complete window, independent planes."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from isa_data import ISAParams
from isa_data.generator import stacking
from isa_data.generator.packing import PlaneArrays, pack_plane_arrays
from isa_data.generator.stacking import as_seed_sequence, build_stack, plane_seed


@pytest.fixture(scope="module")
def params():
    return ISAParams(diameter=12, height=5, eps=0.4, mu=0.6)


def test_heights_follow_the_overlap_rule(params):
    stack = build_stack(params, 3)
    h = stack.heights
    hmax = np.array([p.h_max for p in stack.planes])
    assert h[0] == 0.0
    np.testing.assert_allclose(np.diff(h), hmax[:-1] * (1 - params.mu), rtol=0, atol=1e-12)


def test_window_is_complete_and_minimal(params):
    stack = build_stack(params, 3)
    rmax = stack.r_max
    assert rmax == max(p.h_max for p in stack.planes)
    # Planes reach from the window bottom - R to its top + R ...
    assert stack.heights[-1] >= params.height + 2 * rmax
    # ... and one plane fewer would not.
    shorter = stack.planes[:-1]
    r_short = max(p.h_max for p in shorter)
    assert stack.heights[-2] < params.height + 2 * r_short


def test_planes_are_independent_streams(params):
    seq = as_seed_sequence(9)
    stack = build_stack(params, seq)
    for k in (0, 3):
        alone = pack_plane_arrays(params, np.random.default_rng(plane_seed(seq, k)))
        np.testing.assert_array_equal(alone.r, stack.planes[k].r)
    assert not np.array_equal(stack.planes[0].x[:5], stack.planes[1].x[:5])


def test_thread_count_does_not_change_the_stack(params):
    a = build_stack(params, 4, threads=1)
    b = build_stack(params, 4, threads=2)
    c = build_stack(params, 4, threads=3)
    for s in (b, c):
        assert len(s.planes) == len(a.planes)
        np.testing.assert_array_equal(s.heights, a.heights)
        for p, q in zip(a.planes, s.planes, strict=True):
            np.testing.assert_array_equal(p.x, q.x)
            np.testing.assert_array_equal(p.r, q.r)


def test_mu_zero_stacks_planes_a_full_radius_apart():
    p = ISAParams(diameter=12, height=5, eps=0.4, mu=0.0)
    s = build_stack(p, 1)
    np.testing.assert_allclose(np.diff(s.heights), [q.h_max for q in s.planes[:-1]])


def test_bad_seed_is_refused(params):
    with pytest.raises(ValueError, match="seed = -1 is not valid"):
        build_stack(params, -1)
    with pytest.raises(ValueError, match="seed = 'a'"):
        build_stack(params, "a")  # type: ignore[arg-type]


def test_particles_table_is_every_plane_in_order(params):
    stack = build_stack(params, 3)
    parts = stack.particles()
    counts = [len(p) for p in stack.planes]
    assert len(parts) == sum(counts)
    assert parts.is_spherical
    np.testing.assert_array_equal(parts.plane, np.repeat(np.arange(len(counts)), counts))
    np.testing.assert_array_equal(parts.r, np.concatenate([p.r for p in stack.planes]))
    np.testing.assert_array_equal(parts.x, np.concatenate([p.x for p in stack.planes]))
    np.testing.assert_array_equal(parts.generation,
                                  np.concatenate([p.generation for p in stack.planes]))
    # z is measured from the window bottom, which lies r_max above the first plane.
    np.testing.assert_array_equal(parts.z, np.repeat(stack.heights - stack.r_max, counts))
    np.testing.assert_array_equal(stack.particles(bottom=0.0).z,
                                  np.repeat(stack.heights, counts))


def _ellipse_plane(params, rng, *, warn=True):
    """A stand-in 2D packer of ellipses: c differs from the in-plane axes."""
    n = 5
    a = rng.uniform(0.5, 1.0, n)
    return PlaneArrays(x=rng.uniform(-2, 2, n), y=rng.uniform(-2, 2, n), a=a, b=a / 2,
                       angle=rng.uniform(0, np.pi, n), c=rng.uniform(0.2, 0.4, n),
                       generation=np.zeros(n, np.int32), pvr=0.5, n_generations=1,
                       reached_target=True)


def test_stacking_uses_the_largest_vertical_semi_axis(params, monkeypatch):
    monkeypatch.setattr(stacking, "plane_packer", lambda p: _ellipse_plane)
    stack = build_stack(params, 2)
    c_max = np.array([p.c.max() for p in stack.planes])
    np.testing.assert_allclose(np.diff(stack.heights), c_max[:-1] * (1 - params.mu))
    assert stack.r_max == c_max.max()
    assert stack.heights[-1] >= params.height + 2 * stack.r_max
    parts = stack.particles()
    assert not parts.is_spherical
    np.testing.assert_array_equal(parts.c, np.concatenate([p.c for p in stack.planes]))
    np.testing.assert_array_equal(parts.angle, np.concatenate([p.angle for p in stack.planes]))


def test_plane_arrays_of_circles():
    r = np.array([0.5, 1.5])
    p = PlaneArrays.circles(np.zeros(2), np.zeros(2), r, np.zeros(2, np.int32), 0.3, 1, True)
    assert p.is_circular and p.h_max == 1.5 and len(p) == 2
    np.testing.assert_array_equal(p.r, r)
    np.testing.assert_array_equal(p.angle, 0.0)
    ell = _ellipse_plane(None, np.random.default_rng(0))
    assert not ell.is_circular and ell.h_max == ell.c.max()
    with pytest.raises(ValueError, match="holds ellipses"):
        _ = ell.r


def test_ellipse_shape_without_its_packer_is_refused_clearly():
    params = ISAParams(shape="ellipse", aspect_ratio=2)
    if importlib.util.find_spec("isa_data.generator.ellipses") is None:
        with pytest.raises(ValueError, match="needs the ellipse packer"):
            stacking.plane_packer(params)
    else:
        from isa_data.generator.ellipses import pack_ellipse_plane_arrays

        assert stacking.plane_packer(params) is pack_ellipse_plane_arrays


def test_resting_spheres_lie_on_their_planes_and_the_window_is_complete():
    from isa_data.generator.generate import generate

    p = ISAParams(diameter=12, height=5, eps=0.4, mu=0.6, stacking_rule="resting")
    stack = build_stack(p, 3)
    centred = build_stack(p.replace(stacking_rule="centred"), 3)
    # The rule moves particles, not planes: same planes, same heights.
    np.testing.assert_array_equal(stack.heights, centred.heights)
    parts = stack.particles()
    plane_z = stack.heights[parts.plane] - stack.window_bottom
    np.testing.assert_allclose(parts.z - parts.c, plane_z, rtol=0, atol=1e-12)
    # No plane below the first (k < 0) could reach the window: resting spheres of a
    # plane at k end at k + 2 r <= k + 2 R < 2 R, the window's bottom ...
    assert stack.window_bottom == 2 * stack.r_max
    lo, hi = stack.window(p.stacking_params)
    assert (lo, hi) == (2 * stack.r_max, 2 * stack.r_max + p.height)
    # ... and the top of the window lies below the last plane, so planes above it
    # (whose spheres start at their k) could not reach it either.
    assert stack.heights[-1] >= hi
    # The stack window holds every particle whole, from the first plane up.
    lo_s, hi_s = stack.window(p.replace(window="stack").stacking_params)
    assert lo_s == 0.0 and hi_s == pytest.approx(float(np.max(parts.z + parts.c)) + lo)
    ds = generate(p, 3, threads=1)
    assert "2 r_max" in ds.attrs["sampled_window"]
    again = generate(p, 3, threads=2)
    np.testing.assert_array_equal(ds["void"].values, again["void"].values)
    assert not np.array_equal(ds["void"].values, generate(p.replace(
        stacking_rule="centred"), 3, threads=1)["void"].values)
    whole = generate(p.replace(window="stack"), 3, threads=1)
    assert whole.sizes["z"] > ds.sizes["z"]


def test_stacking_rule_is_validated_and_defaults_to_centred():
    assert ISAParams().stacking_rule == "centred"
    assert ISAParams.field_names()[-1] == "stacking_rule"
    assert ISAParams(stacking_rule="resting").stacking_params.stacking_rule == "resting"
    with pytest.raises(ValueError, match="stacking_rule = 'floating' is not known"):
        ISAParams(stacking_rule="floating")  # type: ignore[arg-type]
