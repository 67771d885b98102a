"""ISAParams: defaults, validation with clear messages, lossless round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from isa_data import ISAParams
from isa_data.params import AUTHOR_SCHEDULE


def test_defaults_are_the_papers():
    p = ISAParams()
    assert (p.domain, p.diameter, p.height) == ("disc", 100.0, 60.0)
    assert (p.r0, p.dr, p.r_max, p.growth) == (0.01, 0.01, 70.0, "exact")
    assert (p.target_pvr, p.mu, p.eps, p.dz_mm) == (0.30, 0.8, 0.4, 0.4)
    assert p.grid_shape == (149, 249, 249)  # D / eps - 1 across, H / dz - 1 up


def test_seed_counts_scale_with_area():
    square = ISAParams(domain="rectangle", width=100, length=100)
    assert square.first_seeds == 500
    assert square.seed_schedule == AUTHOR_SCHEDULE
    disc = ISAParams(diameter=100)
    assert disc.first_seeds == round(500 * math.pi / 4)
    assert disc.seed_schedule == ((0.45, 157), (0.35, 314), (0.0, 471))
    assert square.seeds_for(0.5) == 200
    assert square.seeds_for(0.40) == 400
    assert square.seeds_for(0.31) == 600


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"diameter": 0}, "diameter = 0.0 is out of range"),
        ({"height": -1}, "height = -1.0"),
        ({"mu": 1.0}, "allowed 0 <= mu < 1"),
        ({"mu": -0.1}, "mu = -0.1"),
        ({"target_pvr": 0}, "allowed 0 < target_pvr < 1"),
        ({"target_pvr": 1.0}, "target_pvr = 1.0"),
        ({"r0": 2.0, "r_max": 1.0}, "r0 = 2.0 mm is larger than r_max = 1.0 mm"),
        ({"eps": 30.0}, "eps = 30.0 mm is too coarse"),
        ({"dz": 60.0}, "dz = 60.0 mm leaves no sampling plane"),
        ({"domain": "hexagon"}, "domain = 'hexagon' is not known"),
        ({"growth": "fast"}, "growth = 'fast'"),
        ({"domain": "rectangle"}, "needs both width and length"),
        ({"n_first": 0}, "n_first = 0"),
        ({"eps": "a"}, "eps = 'a' is not a number"),
        ({"mu": True}, "mu = True is not a number"),
        ({"schedule": [[0.3, 10], [0.5, 10]]}, "decreasing order"),
        ({"eps": math.nan}, "not finite"),
    ],
)
def test_bad_values_name_parameter_value_and_range(changes, words):
    with pytest.raises(ValueError, match="ISAParams") as info:
        ISAParams(**changes)
    assert words in str(info.value)


def test_unknown_key_is_named():
    with pytest.raises(ValueError, match=r"unknown parameter.*'diamter'"):
        ISAParams.from_dict({"diamter": 50})


def test_memory_estimate_names_the_bytes():
    p = ISAParams(eps=0.05)
    with pytest.raises(ValueError, match=r"eps = 0.05 mm .* GiB, but only 1.0 GiB"):
        p.check_fits_memory(available=2**30)
    ISAParams().check_fits_memory(available=2**34)  # the default sample fits in 16 GiB


def test_immutable():
    with pytest.raises(AttributeError):
        ISAParams().mu = 0.5  # type: ignore[misc]


def test_replace_validates():
    assert ISAParams().replace(mu=0.5).mu == 0.5
    with pytest.raises(ValueError, match="mu"):
        ISAParams().replace(mu=2)


lengths = st.floats(10, 200, allow_nan=False)
params_strategy = st.builds(
    ISAParams,
    domain=st.sampled_from(["disc"]),
    diameter=lengths,
    height=st.floats(5, 100),
    n_first=st.none() | st.integers(1, 5000),
    schedule=st.none() | st.just(((0.5, 7), (0.0, 11))),
    r0=st.floats(0.001, 0.1),
    target_pvr=st.floats(0.05, 0.95),
    mu=st.floats(0, 0.99),
    eps=st.floats(0.2, 1.0),
    dz=st.none() | st.floats(0.2, 1.0),
    growth=st.sampled_from(["exact", "stepwise"]),
) | st.builds(ISAParams, domain=st.just("rectangle"), width=lengths, length=lengths)


@given(params_strategy)
def test_round_trips_are_lossless(p):
    assert ISAParams.from_dict(p.to_dict()) == p
    assert ISAParams.from_json(p.to_json()) == p
    assert ISAParams.from_toml(p.to_toml()) == p


def test_from_file(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("diameter = 50\nmu = 0.7\nschedule = [[0.4, 100], [0.0, 300]]\n")
    p = ISAParams.from_file(f)
    assert (p.diameter, p.mu, p.schedule) == (50.0, 0.7, ((0.4, 100), (0.0, 300)))
    (tmp_path / "bad.toml").write_text("diameter = = 3")
    with pytest.raises(ValueError, match="not valid"):
        ISAParams.from_file(tmp_path / "bad.toml")
    with pytest.raises(ValueError, match="cannot read parameter file"):
        ISAParams.from_file(tmp_path / "missing.toml")


# ---------------------------------------------------------------------- views by part
def test_fields_keep_their_names_and_order():
    """ISAParams stays the flat view: its fields as before, new ones appended."""
    before = ("domain", "diameter", "width", "length", "height", "n_first", "schedule", "r0",
              "dr", "r_max", "growth", "target_pvr", "mu", "eps", "dz", "shape",
              "aspect_ratio", "aspect_ratio_max", "orientation", "orientation_spread",
              "third_axis", "packing", "target_void_ratio")
    assert ISAParams.field_names()[:len(before)] == before
    assert "window" in ISAParams.field_names()


@pytest.mark.parametrize("p", [
    ISAParams(diameter=50, mu=0.5, dz=0.2, n_first=40, window="stack"),
    ISAParams(domain="rectangle", width=30, length=20, eps=0.5, schedule=[[0.2, 5]],
              shape="ellipse", aspect_ratio=2, orientation=30, packing="stacked"),
])
def test_views_carry_their_fields_and_derived_values(p):
    import dataclasses

    from isa_data.params import DomainParams, PackingParams, SamplingParams, StackingParams

    parts = p.parts
    assert (parts.domain, parts.packing, parts.stacking, parts.sampling) == (
        p.domain_params, p.packing_params, p.stacking_params, p.sampling_params)
    seen = set()
    for view, cls in zip(parts, (DomainParams, PackingParams, StackingParams, SamplingParams),
                         strict=True):
        assert type(view) is cls
        for f in dataclasses.fields(view):
            assert getattr(view, f.name) == getattr(p, f.name)
            seen.add(f.name)
        with pytest.raises(dataclasses.FrozenInstanceError):
            view.height = 1.0
    assert seen == set(ISAParams.field_names())  # every parameter has a part that reads it
    for view in (parts.domain, parts.packing, parts.sampling):
        assert view.extent == p.extent and view.area == p.area
    assert parts.packing.first_seeds == p.first_seeds
    assert parts.packing.seed_schedule == p.seed_schedule
    assert parts.packing.seeds_for(0.4) == p.seeds_for(0.4)
    assert parts.sampling.grid_shape == p.grid_shape and parts.sampling.dz_mm == p.dz_mm


def test_the_packing_view_packs_the_same_plane():
    from isa_data.generator.packing import pack_plane_arrays

    p = ISAParams(diameter=15, target_pvr=0.4)
    a = pack_plane_arrays(p, np.random.default_rng(2))
    b = pack_plane_arrays(p.packing_params, np.random.default_rng(2))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.r, b.r)


def test_window_in_files():
    assert ISAParams.from_toml('window = "stack"\n').window == "stack"
    assert ISAParams.from_toml("diameter = 50.0\n").window == "complete"  # old files
    p = ISAParams(window="stack")
    assert ISAParams.from_json(p.to_json()) == p == ISAParams.from_toml(p.to_toml())


@pytest.mark.parametrize("packing", ["stacked", "direct3d"])
def test_r_max_below_an_ellipse_seed_is_refused(packing):
    # r_max caps the major semi-axis a = k b and a seed's b starts at r0 + dr: with
    # r_max below k (r0 + dr) the growth rules broke one bound or the other.
    kw = dict(domain="rectangle", width=3, length=3, height=3, eps=0.2, shape="ellipse", r0=0.02,
              dr=0.01, packing=packing)
    with pytest.raises(ValueError, match=r"r_max = 0\.05 mm caps .* allowed r_max >= 0\.09"):
        ISAParams(aspect_ratio=3.0, r_max=0.05, **kw)
    with pytest.raises(ValueError, match=r"aspect ratio 4\.0 grows from a = 0\.12 mm"):
        ISAParams(aspect_ratio=1.5, aspect_ratio_max=4.0, r_max=0.1, **kw)
    assert ISAParams(aspect_ratio=3.0, r_max=0.09, **kw).r_max == 0.09
