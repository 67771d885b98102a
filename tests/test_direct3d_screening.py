"""The direct 3D packer's screening structures (issue 11, item 3): the snapshot of the
finished generations in cell order, its merge, the tiled pre-screen of a pool of
candidates against it, and the pool's settings, each against an independent numpy
answer or the packing it must not change."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from isa_data import ISAParams
from isa_data.generator import _direct3d_kernels as k
from isa_data.generator import direct3d
from isa_data.generator.direct3d import pack_direct3d

HX, HY, H = 3.0, 2.0, 4.0  # a 6 x 4 x 4 mm box


def spheres(rng, n, r_lo=0.01, r_hi=0.8):
    """n random spheres in the box, radii log-uniform (overlaps allowed: the screening
    does not assume a packing)."""
    P = np.empty((n, 4))
    P[:, 0] = rng.uniform(-HX, HX, n)
    P[:, 1] = rng.uniform(-HY, HY, n)
    P[:, 2] = rng.uniform(0.0, H, n)
    P[:, 3] = np.exp(rng.uniform(np.log(r_lo), np.log(r_hi), n))
    return P


def snapshot(P, n, c0, levels):
    offsets, dims, cs = k.level_grids(HX, HY, H, c0, levels)
    return k.build_snapshot(P, n, offsets, dims, cs, HX, HY,
                            np.empty(offsets[-1] + 1, dtype=np.int32),
                            np.empty(n, dtype=np.int32), np.empty((max(P.shape[0], 1), 4)))


def brute_force(P, n, cand, margin, r_max):
    """ok and best of every candidate by the formula every kernel uses, d - R."""
    px = -HX + 2.0 * HX * cand[:, 0]
    py = -HY + 2.0 * HY * cand[:, 1]
    pz = H * cand[:, 2]
    wall = np.minimum(np.minimum(HX - np.abs(px), HY - np.abs(py)), np.minimum(pz, H - pz))
    best = np.minimum(r_max, wall)
    ok = wall >= margin
    for j in range(n):
        dx, dy, dz = P[j, 0] - px, P[j, 1] - py, P[j, 2] - pz
        g = np.sqrt(dx * dx + dy * dy + dz * dz) - P[j, 3]
        ok &= g >= margin
        best = np.minimum(best, g)
    return ok, best


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), n=st.integers(0, 300), c0=st.floats(0.05, 1.0),
       tile=st.floats(0.05, 3.0), cutoff=st.floats(0.0, 0.5), coarse=st.integers(1, 6),
       margin=st.floats(0.0, 0.1), r_max=st.floats(0.05, 5.0))
def test_the_tiled_prescreen_is_the_brute_force(seed, n, c0, tile, cutoff, coarse, margin,
                                                r_max):
    rng = np.random.default_rng(seed)
    P = spheres(rng, n)
    levels = 1 + max(0, math.ceil(math.log2(max(HY / c0, 1.0))))
    snap = snapshot(P, n, c0, levels)
    cand = rng.random((400, 3))
    order = np.empty(400, dtype=np.int64)
    tiles = np.empty(400, dtype=np.int64)
    tx, ty = k.tile_order(cand, HX, HY, H, tile, order, tiles)
    assert sorted(order) == list(range(400)) and np.all(np.diff(tiles) >= 0)
    ok = np.empty(400, dtype=np.bool_)
    best = np.empty(400)
    # Two ranges, as two threads would take them (the cut may split a tile).
    cut = int(rng.integers(0, 401))
    for a, b in ((0, cut), (cut, 400)):
        k.prescreen(order, tiles, a, b, cand, ok, best, snap, margin, HX, HY, H, False, r_max,
                    tile, tx, ty, cutoff, min(coarse, levels))
    ok_ref, best_ref = brute_force(P, n, cand, margin, r_max)
    np.testing.assert_array_equal(ok, ok_ref)
    np.testing.assert_array_equal(best[ok], best_ref[ok_ref])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 400), cuts=st.lists(
    st.floats(0.0, 1.0), min_size=1, max_size=4), c0=st.floats(0.1, 1.0))
def test_merging_in_steps_builds_the_same_snapshot(seed, n, cuts, c0):
    rng = np.random.default_rng(seed)
    P = spheres(rng, n)
    levels = 1 + max(0, math.ceil(math.log2(max(HY / c0, 1.0))))
    whole = snapshot(P, n, c0, levels)
    bounds = sorted({0, n, *(int(f * n) for f in cuts)})
    snap = snapshot(P, bounds[0], c0, levels)
    for lo, hi in itertools.pairwise(bounds):
        k.merge_snapshot(P, lo, hi, snap, HX, HY)
    for a, b in zip(snap, whole, strict=True):
        if a.ndim == 2 and a.shape[1] == 4:  # the rows: only the filled ones
            a, b = a[:n], b[:n]
        np.testing.assert_array_equal(a, b)
    # Each cell's rows are its spheres, in index order.
    start, rows, offsets, dims, cs = whole[:5]
    for c in rng.integers(0, offsets[-1], 50):
        got = rows[start[c]:start[c + 1]]
        L = int(np.searchsorted(offsets, c, side="right") - 1)
        mine = [i for i in range(n) if k._level_for(P[i, 3], cs) == L
                and k._cell_index((None, offsets, dims, cs), L, *P[i, :3], HX, HY) == c]
        np.testing.assert_array_equal(got, P[mine])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(0, 300), lim=st.floats(0.0, 1.0),
       c0=st.floats(0.05, 1.0), margin=st.floats(0.0, 0.1))
def test_a_level_index_search_stops_at_its_limit(seed, n, lim, c0, margin):
    """The level index's searches (screening the seeds of the generations' batches, a block
    at a time, or one by one in a large pore) see the spheres lim <= j of the index, and
    none below: -1 if one comes closer than the margin, else the least d - R, as the
    brute force over those spheres."""
    rng = np.random.default_rng(seed)
    P = spheres(rng, n)
    lim = int(lim * n)
    levels = 1 + max(0, math.ceil(math.log2(max(HY / c0, 1.0))))
    index = k.new_index(HX, HY, H, c0, levels)
    nxt, lev = np.empty(max(n, 1), dtype=np.int32), np.empty(max(n, 1), dtype=np.int64)
    rows = P.copy()
    # Filed in two steps, as generations are; the radii of the spheres below lim only
    # widen the search (their rows are never read).
    half = n // 2
    for a, b in ((0, half), (half, n)):
        k.file_range(P[:, 0].copy(), P[:, 1].copy(), P[:, 2].copy(), P[:, 3].copy(), rows, a, b,
                     index, nxt, lev, HX, HY)
    cand = rng.random((300, 3))
    # The snapshot's minimum the searches start from: small (a few cells, searched by
    # blocks) or large (a large pore: left to the search of each candidate).
    start = np.where(rng.random(300) < 0.7, rng.uniform(margin, 0.3, 300),
                     rng.uniform(margin, 3.0, 300))
    pre_ok = rng.random(300) < 0.6
    buffers = k.block_buffers()
    blocked = {}
    c = 0
    while c < 300:  # blocks of up to _BLOCK candidates that passed, as the batches cut them
        e = c + int(rng.integers(1, 2 * k._BLOCK))
        e = min(e, 300, c + int(np.searchsorted(np.cumsum(pre_ok[c:]), k._BLOCK, "right")))
        K = k._screen_block(cand, c, e, pre_ok, start, rows, index, nxt, lim, HX, HY, H, margin,
                            buffers)
        assert K == pre_ok[c:e].sum()
        blocked.update(zip(np.flatnonzero(pre_ok[c:e]) + c, buffers[1][:K].copy(), strict=True))
        c = e
    for c in range(300):
        px, py, pz = -HX + 2 * HX * cand[c, 0], -HY + 2 * HY * cand[c, 1], H * cand[c, 2]
        d = P[lim:n, :3] - (px, py, pz)
        gaps = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]) - P[lim:n, 3]
        want = -1.0 if np.any(gaps < margin) else min(start[c], gaps.min(initial=np.inf))
        assert k._screen_seed(px, py, pz, rows, index, nxt, lim, HX, HY, margin,
                              start[c]) == want
        if pre_ok[c] and not np.isnan(blocked[c]):  # NaN: left to the search
            assert blocked[c] == want


def test_blocks_leave_only_large_pores_to_the_search():
    """In a level index of many small spheres the candidates of small minima are screened
    in blocks, each against the brute force, and those of a large one are left to the
    search (NaN): both ways are taken."""
    rng = np.random.default_rng(3)
    n = 20000
    P = spheres(rng, n, r_lo=0.01, r_hi=0.05)
    index = k.new_index(HX, HY, H, 0.1, 5)
    nxt, lev = np.empty(n, dtype=np.int32), np.empty(n, dtype=np.int64)
    rows = P.copy()
    k.file_range(*(P[:, j].copy() for j in range(4)), rows, 0, n, index, nxt, lev, HX, HY)
    m = 8 * k._BLOCK
    cand = rng.random((m, 3))
    start = np.full(m, 0.1)
    start[::10] = 2.0  # a large pore: hundreds of cells within reach
    buffers = k.block_buffers()
    v = np.empty(m)
    for c in range(0, m, k._BLOCK):
        assert k._screen_block(cand, c, c + k._BLOCK, np.ones(m, dtype=np.bool_), start, rows,
                               index, nxt, 0, HX, HY, H, 0.01, buffers) == k._BLOCK
        v[c:c + k._BLOCK] = buffers[1][:k._BLOCK]
    assert np.isnan(v[::10]).all() and np.isfinite(np.delete(v, np.s_[::10])).all()
    for c in np.flatnonzero(np.isfinite(v)):
        px, py, pz = -HX + 2 * HX * cand[c, 0], -HY + 2 * HY * cand[c, 1], H * cand[c, 2]
        g = np.sqrt(((P[:, :3] - (px, py, pz)) ** 2).sum(axis=1)) - P[:, 3]
        assert v[c] == (-1.0 if np.any(g < 0.01) else min(0.1, g.min()))
    assert (v == -1.0).any() and ((v > 0.0) & (v < 0.1)).any()


@settings(max_examples=40, deadline=None)
@given(keys=st.lists(st.integers(0, 2**40), max_size=3000), bound_extra=st.integers(1, 5))
def test_the_radix_order_is_a_stable_argsort(keys, bound_extra):
    """The merge's sort of new spheres by cell keeps index order within a cell."""
    keys = np.array(keys, dtype=np.int64)
    bound = (int(keys.max()) if keys.size else 0) + bound_extra
    np.testing.assert_array_equal(k._stable_order(keys, bound),
                                  np.argsort(keys, kind="stable"))


def test_filing_in_steps_links_every_list_newest_first():
    """file_range (two passes: the cells, then the links) leaves in every cell the list of
    its spheres from the newest to the oldest, whatever the steps it was called in."""
    rng = np.random.default_rng(3)
    n = 5000
    P = spheres(rng, n, r_hi=0.3)
    X, Y, Z, R = (P[:, j].copy() for j in range(4))
    index = k.new_index(HX, HY, H, 0.2, 5)
    nxt, lev = np.empty(n, dtype=np.int32), np.empty(n, dtype=np.int64)
    for a, b in itertools.pairwise([0, 1, 7, 1000, 1001, 3500, n]):
        k.file_range(X, Y, Z, R, P.copy(), a, b, index, nxt, lev, HX, HY)
    heads, offsets, _, cs, rmax = index
    cells = np.array([k._cell_index(index, k._level_for(R[i], cs), X[i], Y[i], Z[i], HX, HY)
                      for i in range(n)])
    for c in np.unique(np.concatenate([cells[:50], rng.integers(0, offsets[-1], 50)])):
        walk, p = [], heads[c]
        while p >= 0:
            walk.append(p)
            p = nxt[p]
        assert walk == sorted(np.flatnonzero(cells == c), reverse=True)
    for L in range(cs.size):
        in_level = [R[i] for i in range(n) if k._level_for(R[i], cs) == L]
        assert rmax[L] == max(in_level, default=0.0)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(0, 200), cs=st.floats(0.05, 3.0),
       use_r=st.booleans(), start=st.floats(0.001, 5.0))
def test_a_grid_search_is_the_brute_force(seed, n, cs, use_r, start):
    """The one-level grids' search (a generation's mates: screening its seeds, their
    static limits) stops once the block of cells searched is far enough, and gives the
    brute-force minimum of d - R (or d) over the particles but the one excluded."""
    rng = np.random.default_rng(seed)
    P = spheres(rng, n, r_hi=0.3)
    X, Y, Z = (P[:, j].copy() for j in range(3))
    grid = k.empty_grid(HX, HY, H, cs)
    mnxt = np.empty(max(n, 1), dtype=np.int64)
    for i in range(n):
        k._grid_insert(grid, mnxt, i, X[i], Y[i], Z[i], HX, HY)
    rmax = float(P[:, 3].max(initial=0.0)) if use_r else 0.0
    for q in rng.random((30, 3)):
        px, py, pz = -HX + 2 * HX * q[0], -HY + 2 * HY * q[1], H * q[2]
        exclude = int(rng.integers(-1, n)) if n else -1
        got = k._grid_min_gap(px, py, pz, P, use_r, grid, mnxt, 0, n, exclude, HX, HY, rmax,
                              start, -np.inf)
        d = np.sqrt((X - px) ** 2 + (Y - py) ** 2 + (Z - pz) ** 2) - (P[:, 3] if use_r else 0.0)
        keep = np.arange(n) != exclude
        assert got == pytest.approx(min(start, d[keep].min(initial=np.inf)), rel=1e-12,
                                    abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 150), scale=st.floats(0.01, 2.0),
       slack=st.sampled_from([0.0, 0.01]), ties=st.booleans())
def test_static_limits_and_mate_pairs_are_the_brute_force(seed, n, scale, slack, ties):
    """A generation's static limits (read from a seed's own cell of the mates grid unless
    a mate beyond it could be nearer) are min(F, nearest mate), the seeds found alone
    there have no mate within reach, and its candidate
    contacts (each pair found by its member of the larger limit) are every pair with
    d < s_a + s_b + slack, both ways, with their distances: limits from a fraction of
    the mates' spacing to many times it, equal limits included (the tie rule)."""
    rng = np.random.default_rng(seed)
    P = spheres(rng, n, r_lo=0.01, r_hi=0.02)
    X, Y, Z = (P[:, j].copy() for j in range(3))
    F = scale * rng.uniform(0.1, 1.0, n)
    if ties:
        F = np.round(F / scale, 1) * scale + 1e-3  # many equal limits
    mates, mnxt = k.mates_grid(X, Y, Z, 0, n, HX, HY, H)
    s = np.empty(n)
    alone = np.empty(n, dtype=np.bool_)
    k.static_limits(0, n, s, X, Y, Z, P, F, 0, n, mates, mnxt, HX, HY, slack, alone)
    d = np.sqrt((X[:, None] - X) ** 2 + (Y[:, None] - Y) ** 2 + (Z[:, None] - Z) ** 2)
    np.fill_diagonal(d, np.inf)
    np.testing.assert_array_equal(s, np.minimum(F, d.min(axis=1)))
    # "alone": no mate within 2 s + slack (so no contact to own); most seeds, when the
    # limits are small against the mates' spacing.
    assert not np.any(alone & (d.min(axis=1) <= 2 * s + slack))
    if scale < 0.05 and n > 20:
        assert alone.mean() > 0.5
    offsets, nb, nd = k.mate_pairs(s, alone, slack, X, Y, Z, 0, n, mates, mnxt, HX, HY)
    for a in range(n):
        row = sorted(zip(nb[offsets[a]:offsets[a + 1]].tolist(),
                         nd[offsets[a]:offsets[a + 1]].tolist(), strict=True))
        want = [(b, pytest.approx(d[a, b], rel=1e-12)) for b in range(n)
                if b != a and d[a, b] < s[a] + s[b] + slack]
        assert row == want


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(0, 200), cs=st.floats(0.05, 3.0),
       margin=st.floats(0.001, 0.5))
def test_a_seed_is_clear_of_its_mates_as_by_brute_force(seed, n, cs, margin):
    """The batches' test of a candidate against the seeds of its generation (its own cell
    of their grid first, the whole search when a seed beyond it could be near enough):
    d - r0 >= margin for every seed, candidates drawn near the seeds and anywhere."""
    rng = np.random.default_rng(seed)
    r0 = 0.01
    P = spheres(rng, n, r_lo=r0, r_hi=r0)
    grid = k.empty_grid(HX, HY, H, cs)
    mnxt = np.empty(max(n, 1), dtype=np.int64)
    for i in range(n):
        k._grid_insert(grid, mnxt, i, P[i, 0], P[i, 1], P[i, 2], HX, HY)
    points = [(-HX + 2 * HX * q[0], -HY + 2 * HY * q[1], H * q[2]) for q in rng.random((20, 3))]
    for i in rng.integers(0, max(n, 1), 20 if n else 0):  # near a seed, on either side
        d = rng.normal(size=3)
        d *= (r0 + margin * rng.uniform(0.5, 1.5)) / np.linalg.norm(d)
        points.append(tuple(np.clip(P[i, :3] + d, [-HX, -HY, 0.0], [HX - 1e-9, HY - 1e-9,
                                                                   H - 1e-9])))
    for px, py, pz in points:
        g = np.sqrt((P[:, 0] - px) ** 2 + (P[:, 1] - py) ** 2 + (P[:, 2] - pz) ** 2) - r0
        want = bool(np.all(g >= margin))
        # screen_and_accept's test, as it calls it
        clear = k._grid_min_gap(px, py, pz, P, True, grid, mnxt, 0, n, -1, HX, HY, r0, margin,
                                margin) >= margin
        assert clear == want


def test_a_build_files_every_sphere_in_its_cell_in_index_order():
    """Every cell of a fine grid (hundreds of thousands of cells): the rows are the spheres
    sorted by cell, stably (a numpy argsort), and each cell starts where they say."""
    rng = np.random.default_rng(5)
    n = 20000
    P = spheres(rng, n, r_hi=0.2)
    c0 = 0.05  # 120 x 80 x 80 finest cells
    snap = snapshot(P, n, c0, 1 + math.ceil(math.log2(HY / c0)))
    start, rows, offsets, dims, cs = snap[:5]
    assert offsets[-1] > 500_000
    cells = np.array([k._cell_index((None, offsets, dims, cs), k._level_for(P[i, 3], cs),
                                    *P[i, :3], HX, HY) for i in range(n)])
    order = np.argsort(cells, kind="stable")
    np.testing.assert_array_equal(rows[:n], P[order])
    np.testing.assert_array_equal(start, np.searchsorted(cells[order],
                                                         np.arange(offsets[-1] + 1)))


@pytest.mark.parametrize("settings_", [
    dict(_RECENT=0.01, _RECENT_MAX=0.02, _POOL_MIN=16),  # a new snapshot every few hundred
    dict(_RECENT=3.0, _RECENT_MAX=6.0, _POOL_SPARE=10.0),  # one pool for nearly everything
    dict(_TILE_CELLS=1.0, _CUTOFF_CELLS=0.0, _TILE_LEVEL=1),  # every minimum searched again
    dict(_TILE_CELLS=40.0, _TILE_FILL=1e9, _CUTOFF_CELLS=5.0, _TILE_LEVEL=9),  # huge tiles
    dict(_PIECE=7, _POOL_MIN=64, _AHEAD_MIN=0),  # pools ahead in many pieces, taken by both threads
])
def test_the_pool_never_changes_a_packing(monkeypatch, settings_):
    params = ISAParams(domain="rectangle", width=9, length=9, height=9, target_pvr=0.5)
    before = pack_direct3d(params, 2)
    for name, value in settings_.items():
        monkeypatch.setattr(direct3d, name, value)
    after = pack_direct3d(params, 2, threads=2)
    np.testing.assert_array_equal(after.centres, before.centres)
    np.testing.assert_array_equal(after.r, before.r)
    np.testing.assert_array_equal(after.generation, before.generation)


def count_pools_ahead(monkeypatch):
    made = []
    real = direct3d._Ahead.__init__

    def counted(self, *args):
        made.append(args[1])  # n1
        real(self, *args)

    monkeypatch.setattr(direct3d._Ahead, "__init__", counted)
    return made


def test_three_threads_pre_screen_ahead_in_pieces(monkeypatch):
    params = ISAParams(domain="rectangle", width=9, length=9, height=9, target_pvr=0.5)
    before = pack_direct3d(params, 4)
    made = count_pools_ahead(monkeypatch)
    monkeypatch.setattr(direct3d, "_PIECE", 50)
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 0)  # pools ahead even here
    after = pack_direct3d(params, 4, threads=3)
    assert len(made) > 10  # the pools were pre-screened ahead
    np.testing.assert_array_equal(after.r, before.r)
    np.testing.assert_array_equal(after.centres, before.centres)


def test_small_pools_are_not_pre_screened_ahead(monkeypatch):
    # Each hand-over between threads waits on the GIL: small packings stay on one thread.
    made = count_pools_ahead(monkeypatch)
    params = ISAParams(domain="rectangle", width=9, length=9, height=9, target_pvr=0.5)
    pack_direct3d(params, 4, threads=2)
    assert made == []
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 1000)
    pack_direct3d(params, 4, threads=2)
    assert made  # once pools reach 1,000 candidates


def test_a_failure_ahead_is_raised_and_leaves_no_thread(monkeypatch):
    import threading

    calls = []
    real = k.prescreen

    def failing(*args):
        calls.append(threading.current_thread().name)
        if len(calls) > 3 and threading.current_thread() is not threading.main_thread():
            raise RuntimeError("pre-screen failed")
        return real(*args)

    monkeypatch.setattr(k, "prescreen", failing)
    monkeypatch.setattr(direct3d, "_PIECE", 50)
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 0)  # pools ahead even here
    before = threading.active_count()
    params = ISAParams(domain="rectangle", width=9, length=9, height=9, target_pvr=0.5)
    with pytest.raises(RuntimeError, match="pre-screen failed"):
        pack_direct3d(params, 4, threads=2)
    assert threading.active_count() == before


class EagerExecutor:
    """An executor whose work runs inside submit: the worst case of a thread that starts
    before submit returns."""

    def __init__(self, max_workers):
        pass

    def submit(self, fn, *args):
        from concurrent.futures import Future

        f = Future()
        try:
            f.set_result(fn(*args))
        except BaseException as e:  # handed to the caller, as a thread's would be
            f.set_exception(e)
        return f

    def shutdown(self, wait=True):
        pass


@pytest.mark.parametrize("threads", [2, 3])
def test_work_ahead_may_start_before_it_is_handed_over(monkeypatch, threads):
    # A race seen once on a fresh machine: the work started, and with three threads
    # submitted more, before the pool ahead had all its members.
    params = ISAParams(domain="rectangle", width=9, length=9, height=9, target_pvr=0.5)
    before = pack_direct3d(params, 4)
    monkeypatch.setattr(direct3d, "ThreadPoolExecutor", EagerExecutor)
    monkeypatch.setattr(direct3d, "_AHEAD_MIN", 0)
    monkeypatch.setattr(direct3d, "_PIECE", 50)
    made = count_pools_ahead(monkeypatch)
    after = pack_direct3d(params, 4, threads=threads)
    assert made
    np.testing.assert_array_equal(after.r, before.r)
