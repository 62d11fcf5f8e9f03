"""Swinging door and deadband keep every raw sample within the stated deviation (their
defining guarantee, Bristol 1990 / PI), NULL stays NULL, and 1 s aggregates equal a brute-force
computation over the raw samples."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gluedose.errors import ConfigError
from gluedose.historian import aggregate_seconds, compress, reconstruct


def walk(seed, n, noise, nan_frac=0.0):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(0, 0.05, n)) + rng.normal(0, noise, n)
    x[rng.random(n) < nan_frac] = np.nan
    return x


@given(seed=st.integers(0, 10_000), n=st.integers(1, 600), dev=st.floats(0.0, 0.5),
       nan_frac=st.sampled_from([0.0, 0.02, 0.3]))
def test_swinging_door_reconstruction_is_within_the_deviation_everywhere(seed, n, dev,
                                                                         nan_frac):
    t = np.arange(n, dtype=float) * 0.01
    x = walk(seed, n, 0.02, nan_frac)
    kept = compress(t, x, dev, "swinging-door")
    rec = reconstruct(t[kept], x[kept], t, "swinging-door")
    assert np.array_equal(np.isnan(rec), np.isnan(x))  # NULL exactly where it was NULL
    ok = np.isfinite(x)
    assert np.all(np.abs(rec[ok] - x[ok]) <= dev * (1 + 1e-9) + 1e-12)
    assert kept[0] == 0
    assert np.all(np.diff(kept) > 0)


@given(seed=st.integers(0, 10_000), n=st.integers(1, 400), dev=st.floats(0.0, 0.3))
def test_deadband_hold_is_within_the_deviation(seed, n, dev):
    t = np.arange(n, dtype=float)
    x = np.round(walk(seed, n, 0.0, 0.05), 1)
    kept = compress(t, x, dev, "deadband")
    rec = reconstruct(t[kept], x[kept], t, "deadband")
    assert np.array_equal(np.isnan(rec), np.isnan(x))
    ok = np.isfinite(x)
    assert np.all(np.abs(rec[ok] - x[ok]) <= dev + 1e-12)


def test_deadband_zero_keeps_exactly_the_changes():
    x = np.array([1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 1.0, 1.0])
    kept = compress(np.arange(8.0), x, 0.0, "deadband")
    assert kept.tolist() == [0, 2, 5, 6]


def test_a_line_is_kept_as_its_two_ends_and_a_corner_as_three_points():
    t = np.arange(100.0)
    assert compress(t, 2.0 * t + 1, 1e-9, "swinging-door").tolist() == [0, 99]
    corner = np.where(t < 50, t, 100 - t)
    assert compress(t, corner, 1e-9, "swinging-door").tolist() == [0, 50, 99]


def test_noise_below_the_deviation_compresses_and_a_step_is_kept():
    """5 σ of white noise: the door closes on the step, not on the noise (≥ 100:1 here)."""
    rng = np.random.default_rng(1)
    n = 20_000
    t = np.arange(n) * 0.01
    x = np.where(t < 100, 5.0, 7.0) + rng.normal(0, 0.01, n)
    kept = compress(t, x, 0.05, "swinging-door")
    assert n / kept.size > 100
    near = kept[(t[kept] > 99.9) & (t[kept] < 100.1)]
    assert near.size >= 2  # the step's both sides are archived


def test_bad_method_or_deviation_is_a_config_error():
    with pytest.raises(ConfigError, match="method"):
        compress(np.arange(3.0), np.zeros(3), 0.1, "linear")
    with pytest.raises(ConfigError, match="deviation"):
        compress(np.arange(3.0), np.zeros(3), -1.0, "deadband")


def test_aggregates_equal_brute_force_per_second():
    rng = np.random.default_rng(3)
    n = 1234
    t = np.arange(n) * 0.01
    x = rng.normal(5, 1, n)
    x[rng.random(n) < 0.1] = np.nan
    status = rng.integers(0, 16, n)
    mode = rng.integers(0, 3, n)
    wall = 1e9 + t
    a = aggregate_seconds(t, {"pv": x}, status, mode, wall)
    for j, s in enumerate(a.s.tolist()):
        sel = (t >= s - 1e-9) & (t < s + 1 - 1e-9)
        v = x[sel]
        f = v[np.isfinite(v)]
        assert a.n[j] == sel.sum()
        assert a.stats["pv_mean"][j] == pytest.approx(f.mean(), rel=1e-12)
        assert a.stats["pv_min"][j] == f.min()
        assert a.stats["pv_max"][j] == f.max()
        assert np.array_equal(a.stats["pv_last"][j], v[-1], equal_nan=True)
        assert a.status[j] == np.bitwise_or.reduce(status[sel])
        assert a.mode[j] == mode[sel][-1]
        assert a.wall[j] == wall[sel][0]
