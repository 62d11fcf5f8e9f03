"""Reference, interference and disturbance signals, sampled on a time grid.

All generators are vectorised numpy functions of the sample times, so the scalar engine, the
batch engine and the report read the very same arrays. Random streams are derived from the
scenario seed with one independent stream per purpose (numpy SeedSequence spawn keys), so
adding noise to one signal never shifts another.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Spawn keys of the independent random streams of a scenario.
STREAM_REFERENCE_NOISE = 0
STREAM_MEASUREMENT_NOISE = 1


def rng_for(seed: int, stream: int) -> np.random.Generator:
    """Independent generator number ``stream`` of scenario ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream,)))


def reference_signal(
    t: np.ndarray, shape: str, low: float, high: float, period: float
) -> np.ndarray:
    """Clean reference: a square wave starting *high* at t = 0, or a step to ``high`` at t = 0.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    shape : {"square", "step"}
        Wave form.
    low, high : float
        Levels [flow units].
    period : float
        Square-wave period [s] (high for the first half of each period).
    """
    if shape == "step":
        return np.full(t.shape, float(high))
    phase = np.mod(t, period)
    # a sample exactly at a half period belongs to the low half (edges at k·period/2)
    return np.where(phase < period / 2.0 - 1e-9 * period, float(high), float(low))


def held_noise(t: np.ndarray, std: float, hold: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian interference of standard deviation ``std``, each value held ``hold`` seconds."""
    if std == 0.0 or t.size == 0:
        return np.zeros(t.shape)
    idx = np.floor(t / hold + 1e-9).astype(np.int64)
    values = rng.standard_normal(int(idx[-1]) + 1) * std
    held: np.ndarray = values[idx]
    return held


def measurement_noise(n: int, std: float, rng: np.random.Generator) -> np.ndarray:
    """White flowmeter noise, one independent sample per control period."""
    if std == 0.0:
        return np.zeros(n)
    return rng.standard_normal(n) * std


def disturbance_signal(
    t: np.ndarray,
    sines: Sequence[tuple[float, float, float]],
    steps: Sequence[tuple[float, float]],
) -> np.ndarray:
    """Input-equivalent disturbance d(t) = Σ A·sin(ω t + φ) + Σ size·1(t ≥ time) [pump units].

    Parameters
    ----------
    sines : sequence of (amplitude, omega [rad/s], phase [rad])
    steps : sequence of (time [s], size)
    """
    d = np.zeros(t.shape)
    for amplitude, omega, phase in sines:
        d += amplitude * np.sin(omega * t + phase)
    for time, size in steps:
        d += np.where(t >= time - 1e-9, size, 0.0)
    return d
