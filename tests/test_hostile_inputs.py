"""Hostile inputs of issue 12 (items 5, 6, 7, 12, 13, 14): each case once, under a time limit.

Every case here failed before its fix (an endless run, a raw traceback, a silent wrong
answer); the time limits make sure that none of them can come back as a hang.
"""

from __future__ import annotations

import numpy as np
import pytest

from isa_data import ISAParams

# --------------------------------------------------------------------------- item 12


@pytest.mark.timeout(30)
def test_radial_profile_of_a_disc_has_no_annulus_outside_it():
    # 100 mm disc at eps 0.4: 16 grid points lie exactly on r = 50 mm (e.g. (0, 50),
    # (30, 40)); they used to form an annulus of their own centred at 51 mm.
    from isa_data.analysis import radial_air_voids
    from isa_data.generator.sampling import grid_axes, section_mask

    params = ISAParams(diameter=100, height=2, eps=0.4)
    _, y, x = grid_axes(params)
    disc = section_mask(params, y, x)
    on_rim = np.isclose(np.hypot(y[:, None], x[None, :]), 50.0, rtol=0, atol=1e-9) & disc
    assert on_rim.sum() == 16
    mask = disc[None]
    void = np.zeros_like(mask)
    void[0][on_rim] = True  # the rim points are void: an annulus of them would read 100 %
    prof = radial_air_voids(void, mask, (0.4, 0.4, 0.4), bin_width=2.0)
    assert prof.radius.tolist() == [2.0 * k + 1.0 for k in range(25)]
    assert prof.radius.max() < 50.0
    # The rim points are in the last annulus (48 <= r <= 50), with its other points.
    last = prof.sample_points[0, -1]
    r = np.hypot(y[:, None], x[None, :])
    assert last == np.count_nonzero(disc & (r >= 48.0 - 1e-9))
    assert prof.void_points[0, -1] == 16
    assert prof.sample_points.sum() == disc.sum()


@pytest.mark.timeout(30)
def test_radial_profile_keeps_half_open_annuli_inside():
    # Points exactly on an inner edge still start the next annulus (k w <= r < (k+1) w).
    from isa_data.analysis import radial_air_voids

    mask = np.ones((1, 1, 7), bool)
    void = np.zeros_like(mask)
    prof = radial_air_voids(void, mask, (1.0, 1.0, 1.0), bin_width=1.0, centre=(0.0, 0.0))
    # r = 0..6: annuli [0,1) ... [5,6], the point at r = 6 closes the last one.
    assert prof.sample_points[0].tolist() == [1, 1, 1, 1, 1, 2]
