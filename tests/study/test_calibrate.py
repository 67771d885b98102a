"""Calibration of target_pvr: mechanics on a known curve, and the real generator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from isa_data import ISAParams, generate
from isa_data.study import calibrate
from isa_data.study.calibrate import _curve, calibration_key
from isa_data.study.seeds import calibration_seed

TINY = ISAParams(diameter=12, height=4, eps=0.4)


class Counting:
    """A known, noisy, monotone curve that counts its calls."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, params: ISAParams, seed: np.random.SeedSequence) -> float:
        self.calls += 1
        noise = np.random.default_rng(seed).normal(0, 0.002)
        return 0.5 * params.target_pvr**1.5 + noise


def test_known_curve_is_inverted_within_tolerance_and_cached(tmp_path: Path) -> None:
    f = Counting()
    cache = tmp_path / "cal.json"
    cal = calibrate([0.05, 0.15, 0.3], TINY, realizations=3, tolerance=0.003, measure=f,
                    cache=cache)
    assert cal.converged
    for level, pvr, got in zip(cal.air_voids, cal.target_pvr, cal.achieved, strict=True):
        assert abs(got - level) <= 0.003
        assert pvr == pytest.approx((level / 0.5) ** (2 / 3), abs=0.03)
    # The curve reported is what was measured, probe by probe.
    assert len(cal.curve_pvr) >= 3 and list(cal.curve_pvr) == sorted(cal.curve_pvr)
    assert cal.curve_air_voids[cal.curve_pvr.index(cal.target_pvr[1])] == cal.achieved[1]
    calls = f.calls
    again = calibrate([0.15], TINY, realizations=3, tolerance=0.003, measure=f, cache=cache)
    assert f.calls == calls  # cached: nothing measured again
    assert again.target_pvr == (cal.target_pvr[1],)
    # A new level reuses the measured curve; the cache then holds all four.
    more = calibrate([0.2], TINY, realizations=3, tolerance=0.003, measure=f, cache=cache)
    assert abs(more.achieved[0] - 0.2) <= 0.003
    assert f.calls - calls < calls
    # Another parameter set is another key.
    assert calibration_key(TINY, realizations=3, tolerance=0.003, seed=0) != calibration_key(
        TINY.replace(mu=0.7), realizations=3, tolerance=0.003, seed=0
    )
    assert calibration_key(TINY, realizations=3, tolerance=0.003, seed=0) == calibration_key(
        TINY.replace(target_pvr=0.5), realizations=3, tolerance=0.003, seed=0
    )


def test_unreachable_level_is_reported_not_converged() -> None:
    cal = calibrate(0.9, TINY, measure=lambda p, s: 0.3 * p.target_pvr, max_rounds=3)
    assert not cal.converged
    assert cal.target_pvr[0] == pytest.approx(0.95)  # the best it could do, at the range end
    (text,) = cal.shortfalls()
    assert "above the highest these parameters reach (28.50%)" in text


def test_level_below_the_floor_says_why_and_what_to_change() -> None:
    # The real generator's curve flattens at low PVR (circles too small to reach
    # between planes): a floor at 10.7 % here.
    floor = lambda p, s: max(0.107, 0.5 * p.target_pvr - 0.02)  # noqa: E731
    cal = calibrate([0.09, 0.2], TINY, measure=floor, max_rounds=4)
    assert not cal.converged
    assert cal.achieved[0] == pytest.approx(0.107)
    assert min(cal.curve_pvr) == pytest.approx(0.15)  # it looked down to the range's end
    (text,) = cal.shortfalls()  # 20 % is reached; only 9 % falls short
    assert text.startswith("air voids 9.0%")
    assert "below the lowest air voids measured down to target_pvr 0.15" in text
    assert "(10.70%;" in text
    assert "larger mu" in text


def test_keep_cached_takes_a_record_short_of_tolerance_as_it_is(tmp_path: Path) -> None:
    # A study's members were written with the cached target_pvr: probing that record
    # further (as calibrate does by default) moved it under the members on disk.
    cache = tmp_path / "cal.json"
    f = Counting()
    cal = calibrate([0.05, 0.3], TINY, realizations=1, tolerance=1e-4, max_rounds=1,
                    measure=f, cache=cache)
    assert not cal.converged
    record = cache.read_bytes()
    calls = f.calls
    kept = calibrate([0.3], TINY, realizations=1, tolerance=1e-4, max_rounds=1, measure=f,
                     cache=cache, keep_cached=True)
    assert f.calls == calls and cache.read_bytes() == record  # nothing probed or written
    assert kept.target_pvr == (cal.target_pvr[1],) and not kept.converged
    # A level the record lacks is calibrated; those it has keep their target_pvr.
    more = calibrate([0.15], TINY, realizations=1, tolerance=1e-4, max_rounds=1, measure=f,
                     cache=cache, keep_cached=True, write_cache=False)
    assert f.calls > calls and cache.read_bytes() == record  # write_cache=False
    full = calibrate([0.05, 0.15, 0.3], TINY, realizations=1, tolerance=1e-4, max_rounds=1,
                     measure=f, cache=cache, keep_cached=True)
    assert full.target_pvr[0::2] == cal.target_pvr and full.target_pvr[1] == more.target_pvr[0]
    # By default a record short of tolerance is probed further.
    calls = f.calls
    calibrate([0.3], TINY, realizations=1, tolerance=1e-4, max_rounds=1, measure=f, cache=cache)
    assert f.calls > calls


def test_monotone_fit_pools_violators() -> None:
    x, y = _curve({0.2: [0.1], 0.3: [0.3], 0.4: [0.2], 0.5: [0.5]})
    np.testing.assert_allclose(y, [0.1, 0.25, 0.25, 0.5])
    assert x.tolist() == [0.2, 0.3, 0.4, 0.5]


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.1])
def test_bad_levels(bad: float) -> None:
    with pytest.raises(ValueError, match="out of range"):
        calibrate(bad, TINY, measure=lambda p, s: 0.1)


def test_real_generator_hits_the_target(tmp_path: Path) -> None:
    """Tiny real samples: the mean over realizations at the chosen PVR is within 0.5 pp."""
    level, tol, n = 0.20, 0.005, 4
    cal = calibrate(level, TINY, realizations=n, tolerance=tol, seed=7,
                    cache=tmp_path / "c.json")
    assert cal.converged, cal
    assert abs(cal.achieved[0] - level) <= tol
    # Re-measure independently at the chosen PVR with the calibration's own streams.
    pvr = cal.target_pvr[0]
    key = round(pvr * 10**4)
    values = [
        float(generate(TINY.replace(target_pvr=pvr), calibration_seed(7, key, r)).air_voids)
        for r in range(n)
    ]
    assert np.mean(values) == pytest.approx(cal.achieved[0], abs=1e-12)
    # Fresh samples at that PVR: their mean agrees within the tolerance plus 3 standard
    # errors of a mean of 8 (the sample-to-sample spread of these tiny samples).
    fresh = [float(generate(TINY.replace(target_pvr=pvr), 1000 + r).air_voids) for r in range(8)]
    assert abs(np.mean(fresh) - level) <= tol + 3 * np.std(fresh, ddof=1) / np.sqrt(8)
