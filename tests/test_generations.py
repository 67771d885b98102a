"""The generation loop every packer shares (isa_data.generator._generations)."""

from __future__ import annotations

import hashlib
import warnings

import numpy as np
import pytest

from isa_data import ISAParams
from isa_data.generator._generations import PackingWarning, generation_labels, run_generations
from isa_data.generator.ellipses import pack_ellipse_plane_arrays
from isa_data.generator.packing import pack_plane_arrays


class _FakeState:
    """Seeds accepted from a script; each grown generation adds a fixed measure."""

    def __init__(self, accept_per_batch, growth_per_generation):
        self.n = 0
        self.accept = list(accept_per_batch)
        self.growth = growth_per_generation
        self.place_calls = []
        self.grow_calls = []

    def place_seeds(self, cand, want):
        self.place_calls.append((len(cand), want))
        take = min(self.accept.pop(0) if self.accept else 0, want)
        self.n += take
        return len(cand)

    def grow(self, lo, measure, stop):
        self.grow_calls.append((lo, self.n))
        measure += self.growth
        return measure, measure >= stop


def _run(state, **kw):
    args = dict(domain=100.0, target=0.5, first=5, seeds_for=lambda v: 3, seed_measure=1.0,
                new_measure=lambda lo, n: float(n - lo), draw=lambda k: (np.zeros((k, 2)),),
                batch_size=lambda missing, void, acc: 10, stalled=lambda v, t, g: f"stall {g}",
                warn=True, stacklevel=1)
    args.update(kw)
    return run_generations(state, **args)


def test_first_generation_then_schedule_until_target():
    state = _FakeState([5, 3, 3, 3, 3, 3], growth_per_generation=15.0)
    seen = []
    done = _run(state, progress=seen.append)
    # generation g brings its seeds (5, then 3) and 15 of growth: 20, 38, 56 >= 50
    assert done.starts == [0, 5, 8]
    assert done.reached and done.measure == pytest.approx(56.0)
    assert seen == pytest.approx([20, 38, 56])


def test_seeds_are_capped_so_that_they_alone_cannot_cross_the_target():
    state = _FakeState([5, 100], growth_per_generation=42.0)
    _run(state, seeds_for=lambda v: 100, seed_measure=2.0)
    # after generation 0 the matter is 47 of the 50 to reach: floor(3 / 2) = 1 seed
    assert state.place_calls[1][1] == 1


def test_a_stall_warns_once_and_stops_short():
    state = _FakeState([5], growth_per_generation=10.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        done = _run(state)
    assert [str(w.message) for w in caught if w.category is PackingWarning] == ["stall 1"]
    assert not done.reached and done.starts == [0]
    # every try of the stalled generation was spent: 2000 per wanted seed
    assert sum(c for c, _ in state.place_calls[1:]) == 2000 * 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not _run(_FakeState([5], 10.0), warn=False).reached


def test_generation_labels():
    assert generation_labels([0, 2, 5], 7).tolist() == [0, 0, 1, 1, 1, 2, 2]


def _digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


# Printed by the packers of commit 75168cb, before they shared the loop: the loop moved,
# and the planes must not have changed by a bit.
@pytest.mark.parametrize(("growth", "n", "digest", "pvr"), [
    ("exact", 174, "d3139508bdde6637", "0x1.6666666666668p-2"),
    ("stepwise", 174, "e78ee8d8c0b7cd00", "0x1.663497b7414bcp-2"),
])
def test_circle_planes_unchanged(growth, n, digest, pvr):
    p = ISAParams(diameter=20, target_pvr=0.35, growth=growth)
    plane = pack_plane_arrays(p, np.random.default_rng(5))
    assert len(plane.x) == n
    assert _digest(plane.x, plane.y, plane.a, plane.generation) == digest
    assert plane.pvr.hex() == pvr


@pytest.mark.parametrize(("growth", "n", "digest", "pvr"), [
    ("exact", 215, "eae45cc1bf91fdd8", "0x1.999999999999cp-2"),
    ("stepwise", 247, "89d854d3e0907fa0", "0x1.997b00dda9052p-2"),
])
def test_ellipse_planes_unchanged(growth, n, digest, pvr):
    p = ISAParams(diameter=20, target_pvr=0.4, growth=growth, shape="ellipse",
                  aspect_ratio=1.5, aspect_ratio_max=2.5)
    plane = pack_ellipse_plane_arrays(p, np.random.default_rng(5))
    assert len(plane.x) == n
    assert _digest(plane.x, plane.y, plane.a, plane.b, plane.angle, plane.c,
                   plane.generation) == digest
    assert plane.pvr.hex() == pvr
