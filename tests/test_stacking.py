"""Stacking: heights k_{i+1} = k_i + h_max_i (1 - mu), a complete window, independent planes."""

from __future__ import annotations

import numpy as np
import pytest

from isa_data import ISAParams
from isa_data.generator.packing import pack_plane_arrays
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


def test_resting_spheres_lie_on_their_planes_and_the_window_is_complete():
    from isa_data.generator.generate import generate, stack_particles

    p = ISAParams(diameter=12, height=5, eps=0.4, mu=0.6, stacking_rule="resting")
    stack = build_stack(p, 3)
    centred = build_stack(p.replace(stacking_rule="centred"), 3)
    # The rule moves spheres, not planes: same planes, same heights.
    np.testing.assert_array_equal(stack.heights, centred.heights)
    parts = stack_particles(stack)
    plane_z = stack.heights[parts["plane"]] - stack.window_bottom
    np.testing.assert_allclose(parts["z"] - parts["r"], plane_z, rtol=0, atol=1e-12)
    # No plane below the first (k < 0) could reach the window: resting spheres of a
    # plane at k end at k + 2 r <= k + 2 R < 2 R, the window's bottom ...
    assert stack.window_bottom == 2 * stack.r_max
    # ... and the top of the window lies below the last plane, so planes above it
    # (whose spheres start at their k) could not reach it either.
    assert stack.heights[-1] >= stack.window_bottom + p.height
    ds = generate(p, 3, threads=1)
    assert "2 r_max" in ds.attrs["sampled_window"]
    again = generate(p, 3, threads=2)
    np.testing.assert_array_equal(ds["void"].values, again["void"].values)
    assert not np.array_equal(ds["void"].values, generate(p.replace(
        stacking_rule="centred"), 3, threads=1)["void"].values)


def test_stacking_rule_is_validated_and_defaults_to_centred():
    assert ISAParams().stacking_rule == "centred"
    assert ISAParams.field_names()[-1] == "stacking_rule"
    with pytest.raises(ValueError, match="stacking_rule = 'floating' is not known"):
        ISAParams(stacking_rule="floating")  # type: ignore[arg-type]
