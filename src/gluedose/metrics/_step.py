"""Reference edges, step-response measures and the run verdict.

The clean reference is piecewise constant (square waves and steps, the scenario schema). An *edge*
is a sample where it changes value; the plant starts at rest, y(0) = y0 (0 by default), so a
reference that starts away from y0 has an edge at index 0 as well. A *level* is the run of samples
from one edge (or from index 0) up to the next edge (or the end of the data).

References
----------
.. [FPE] G. F. Franklin, J. D. Powell, A. Emami-Naeini, "Feedback Control of Dynamic Systems",
   Pearson: overshoot and 2 % settling time of a step response.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, Literal

import numpy as np

from gluedose._validation import finite_signal, nonnegative_param, positive_param
from gluedose.errors import ConfigError
from gluedose.metrics._checks import sampling, signal

Verdict = Literal["stable", "diverged", "limit-cycle", "not-settled"]

STABLE_REL_TOL = 0.05
"""Late error allowed for a ``stable`` verdict, as a fraction of the largest reference step."""

LIMIT_CYCLE_MIN_SIGN_CHANGES = 3
"""Sign changes of the late error that, with a large enough swing, make a ``limit-cycle``."""


@dataclass(frozen=True, slots=True)
class Edge:
    """A change of the clean reference at sample `index`, from `before` to `after`."""

    index: int
    before: float
    after: float

    @property
    def size(self) -> float:
        """Signed step ``after − before`` [output units]."""
        return self.after - self.before


@dataclass(frozen=True, slots=True)
class EdgeResponse:
    """Step-response measures of one edge.

    Attributes
    ----------
    edge : Edge
        The reference edge.
    time : float
        Time of the edge [s].
    overshoot_pct : float
        Overshoot beyond `edge.after` in the direction of the step [% of the step size].
    settling_time : float
        Time from the edge until the output stays in the band for the rest of the level [s];
        NaN means "never settled" (still outside the band at the level's last sample).
    """

    edge: Edge
    time: float
    overshoot_pct: float
    settling_time: float


@dataclass(frozen=True, slots=True)
class StepMetrics:
    """Worst-edge step-response measures plus the per-edge list.

    Attributes
    ----------
    overshoot_pct : float
        Largest overshoot over the edges [%]; NaN if there is no edge.
    settling_time : float
        Longest settling time over the edges [s]; NaN if any edge never settled or there is no edge.
    edges : tuple of EdgeResponse
        One entry per edge, in time order.
    """

    overshoot_pct: float
    settling_time: float
    edges: tuple[EdgeResponse, ...]


def reference_edges(r_clean: Any, y0: float = 0.0) -> list[Edge]:
    """Find the samples where the clean reference changes value.

    Values are compared exactly: a clean reference is piecewise constant by construction.

    Parameters
    ----------
    r_clean : array_like
        Clean reference [output units].
    y0 : float, optional
        Output at rest before the run [output units]; an edge at index 0 is reported when
        ``r_clean[0] != y0``.

    Returns
    -------
    list of Edge
        Sample index, value before and value after of each change, in time order.

    Raises
    ------
    InvalidSignalError
        If `r_clean` is empty or holds a non-finite value, or `y0` is not finite.

    Examples
    --------
    >>> reference_edges([10.0, 10.0, 0.0])
    [Edge(index=0, before=0.0, after=10.0), Edge(index=2, before=10.0, after=0.0)]
    """
    r = signal("r_clean", r_clean)
    start = finite_signal("y0", y0)
    prev = np.concatenate(([start], r[:-1]))
    return [Edge(int(k), float(prev[k]), float(r[k])) for k in np.flatnonzero(r != prev)]


def iae_lower_bound(r_clean: Any, dead_time: float, y0: float = 0.0, *,
                    dt: float | None = None) -> float:
    """Dead-time lower bound Σ|Δr|·τ on the IAE of a causal controller.

    A controller that cannot see the reference ahead leaves the output at the old level for one
    dead time τ after each edge, so the error is at least |Δr| for τ seconds. With `dt` given,
    an edge closer than τ to the end of the data counts only for the time that is left,
    min(τ, (n − index)·dt), which keeps the sum a bound on the IAE of the samples at hand (a run
    stopped early); without it every edge counts for the full τ.

    Parameters
    ----------
    r_clean : array_like
        Clean reference [output units].
    dead_time : float
        Plant dead time τ [s], ≥ 0.
    y0 : float, optional
        Output at rest before the run [output units].
    dt : float, optional
        Sample time [s], > 0, to clip edges near the end of the data.

    Returns
    -------
    float
        Lower bound on the IAE [output units · s].

    Raises
    ------
    InvalidSignalError
        If `r_clean` or `y0` is not finite.
    ConfigError
        If `dead_time` is negative or not finite, or `dt` is not positive.

    Examples
    --------
    >>> iae_lower_bound([10.0, 10.0, 0.0, 0.0], 2.0)
    40.0
    >>> iae_lower_bound([10.0, 10.0, 0.0, 0.0], 2.0, dt=0.5)
    30.0
    """
    tau = nonnegative_param("dead_time", dead_time)
    r = signal("r_clean", r_clean)
    edges = reference_edges(r, y0)
    if dt is None:
        return float(sum(abs(e.size) for e in edges) * tau)
    step = positive_param("dt", dt)
    return float(sum(abs(e.size) * min(tau, (r.size - e.index) * step) for e in edges))


def _levels(edges: list[Edge], n: int) -> list[tuple[int, int]]:
    """Sample ranges ``[start, stop)`` between edges, covering ``0..n``."""
    bounds = sorted({0, n, *(e.index for e in edges)})
    return list(pairwise(bounds))


def _late_start(start: int, stop: int, fraction: float) -> int:
    """First sample of the last `fraction` of a level (at least its final sample)."""
    return stop - max(1, round(fraction * (stop - start)))


def _fraction(fraction: float) -> float:
    f = float(fraction)
    if not 0.0 < f <= 1.0:  # also False for NaN
        raise ConfigError(f"fraction must be in (0, 1], got {fraction!r}")
    return f


def servo_step_metrics(t: Any, r_clean: Any, y: Any, band: float = 0.02, *,
                       y0: float = 0.0) -> StepMetrics:
    """Overshoot and settling time of every reference edge [FPE].

    For an edge from `before` to `after` (step Δ = after − before), over its level:

        overshoot_pct = 100 · max(0, max_k (y_k − after)·sign(Δ)) / |Δ|
        settling_time = t_j − t_edge, j the first sample after the last one with
                        |y_k − after| > band·|Δ|  (0 if there is none)

    The settling time is NaN ("never settled") when the output is still outside the band at the
    level's last sample. Measured on the sample grid, so it is exact to within one dt.

    Parameters
    ----------
    t : array_like
        Sample times [s], uniform and strictly increasing.
    r_clean : array_like
        Clean reference [output units], same length as `t`.
    y : array_like
        Plant output [output units], same length as `t`.
    band : float, optional
        Settling band as a fraction of |Δ|, > 0 (0.02 is the 2 % band).
    y0 : float, optional
        Output at rest before the run [output units].

    Returns
    -------
    StepMetrics
        Worst overshoot (max over edges), worst settling time (max over edges, NaN if any edge
        never settled) and the per-edge list. Both worst values are NaN when there is no edge.

    Raises
    ------
    InvalidSignalError
        If `t` is not uniform and increasing, lengths differ, or a value is not finite.
    ConfigError
        If `band` is not a positive finite number.

    Examples
    --------
    >>> m = servo_step_metrics([0.0, 1.0, 2.0, 3.0], [1.0] * 4, [0.0, 1.2, 1.0, 1.0])
    >>> round(m.overshoot_pct, 9), m.settling_time
    (20.0, 2.0)
    """
    ts, _ = sampling(t)
    r = signal("r_clean", r_clean, ts.size)
    yy = signal("y", y, ts.size)
    if not (math.isfinite(band) and band > 0):
        raise ConfigError(f"band must be a positive finite number, got {band!r}")
    edges = reference_edges(r, y0)
    if not edges:
        return StepMetrics(math.nan, math.nan, ())
    responses = []
    stops = [e.index for e in edges[1:]] + [ts.size]
    for edge, stop in zip(edges, stops, strict=True):
        start = edge.index
        step = abs(edge.size)
        dev = yy[start:stop] - edge.after
        overshoot = 100.0 * max(0.0, float(np.max(dev * np.sign(edge.size)))) / step
        outside = np.flatnonzero(np.abs(dev) > band * step)
        if outside.size == 0:
            settling = 0.0
        elif outside[-1] == stop - start - 1:
            settling = math.nan
        else:
            settling = float(ts[start + outside[-1] + 1] - ts[start])
        responses.append(EdgeResponse(edge, float(ts[start]), overshoot, settling))
    settle = [e.settling_time for e in responses]
    return StepMetrics(
        overshoot_pct=max(e.overshoot_pct for e in responses),
        settling_time=math.nan if any(math.isnan(s) for s in settle) else max(settle),
        edges=tuple(responses),
    )


def late_error(t: Any, r_clean: Any, y: Any, fraction: float = 0.3) -> float:
    """Largest |r_clean − y| over the last `fraction` of every level.

    The late window of a level of L samples is its last round(fraction·L) samples (at least one).
    A level cut short by the end of the data is judged on what it has.

    Parameters
    ----------
    t : array_like
        Sample times [s], uniform and strictly increasing (checked, not otherwise used).
    r_clean : array_like
        Clean reference [output units], same length as `t`.
    y : array_like
        Plant output [output units], same length as `t`.
    fraction : float, optional
        Late part of each level, in (0, 1].

    Returns
    -------
    float
        Late error [output units], max over levels.

    Raises
    ------
    InvalidSignalError
        If `t` is not uniform and increasing, lengths differ, or a value is not finite.
    ConfigError
        If `fraction` is not in (0, 1].

    Examples
    --------
    >>> late_error([0.0, 1.0, 2.0, 3.0], [1.0, 1.0, 0.0, 0.0], [0.0, 0.5, 0.5, 0.0], fraction=0.5)
    0.5
    """
    ts, _ = sampling(t)
    r = signal("r_clean", r_clean, ts.size)
    yy = signal("y", y, ts.size)
    f = _fraction(fraction)
    err = np.abs(r - yy)
    return max(
        float(np.max(err[_late_start(a, b, f):b]))
        for a, b in _levels(reference_edges(r), ts.size)
    )


def level_end_error_pct(t: Any, r_clean: Any, y: Any, y0: float = 0.0) -> float:
    """Largest error at the end of a level, in percent of the step that started it.

    For each level entered by an edge of size Δ, 100·|r_clean − y|/|Δ| at the level's last
    sample; the maximum over levels. "Settled by the end of each level within 2.5 %" is
    ``level_end_error_pct(...) <= 2.5``. NaN when the reference has no edge.

    Examples
    --------
    >>> level_end_error_pct([0.0, 1.0, 2.0, 3.0], [1.0, 1.0, 0.0, 0.0], [0.5, 0.99, 0.5, 0.02])
    2.0
    """
    ts, _ = sampling(t)
    r = signal("r_clean", r_clean, ts.size)
    yy = signal("y", y, ts.size)
    edges = reference_edges(r, y0)
    if not edges:
        return math.nan
    size_at = {e.index: abs(e.size) for e in edges}
    worst = 0.0
    for start, stop in _levels(edges, ts.size):
        if start in size_at:  # a level entered by an edge (not a leading r(0) = y0 level)
            worst = max(worst, 100.0 * float(abs(r[stop - 1] - yy[stop - 1])) / size_at[start])
    return worst


def classify(t: Any, r_clean: Any, y: Any, *, diverged_at: float | None = None,
             y0: float = 0.0, fraction: float = 0.3) -> Verdict:
    """Verdict on a run: ``stable``, ``diverged``, ``limit-cycle`` or ``not-settled``.

    The rule, applied in this order, with tol = 5 % of the largest reference step
    (0.05 · max |Δr| over the edges; 0.05 output units if the reference never moves):

    1. ``diverged`` if the run was stopped early (`diverged_at` is not None);
    2. ``stable`` if the late error (:func:`late_error`) is ≤ tol;
    3. ``limit-cycle`` if, in the second half of the final level, the error y − r_clean changes
       sign at least 3 times (exact zeros skipped) and its peak-to-peak exceeds 2·tol: a sustained
       oscillation such as a relay cycle on the pump limits (half a level rather than the late
       window, so that a cycle slower than the late window is still seen);
    4. ``not-settled`` otherwise (slow drift, offset, or a slow oscillation).

    The final level is the last one of the data; the run was not stopped early, so it ran for the
    time the scenario planned.

    Parameters
    ----------
    t : array_like
        Sample times [s], uniform and strictly increasing.
    r_clean : array_like
        Clean reference [output units], same length as `t`.
    y : array_like
        Plant output [output units], same length as `t`.
    diverged_at : float or None, optional
        Time [s] the run was stopped as diverged; the signals are not inspected when set.
    y0 : float, optional
        Output at rest before the run [output units].
    fraction : float, optional
        Late part of each level, in (0, 1].

    Returns
    -------
    str
        One of ``"stable"``, ``"diverged"``, ``"limit-cycle"``, ``"not-settled"``.

    Raises
    ------
    InvalidSignalError
        If `t` is not uniform and increasing, lengths differ, or a value is not finite.
    ConfigError
        If `fraction` is not in (0, 1].

    Examples
    --------
    >>> classify([0.0, 1.0, 2.0, 3.0], [1.0] * 4, [0.0, 0.7, 0.99, 1.0])
    'stable'
    """
    if diverged_at is not None:
        return "diverged"
    ts, _ = sampling(t)
    r = signal("r_clean", r_clean, ts.size)
    yy = signal("y", y, ts.size)
    edges = reference_edges(r, y0)
    tol = STABLE_REL_TOL * max((abs(e.size) for e in edges), default=1.0)
    if late_error(ts, r, yy, fraction) <= tol:
        return "stable"
    start, stop = _levels(edges, ts.size)[-1]
    err = (yy - r)[_late_start(start, stop, 0.5):stop]
    signs = np.sign(err)
    signs = signs[signs != 0]
    changes = int(np.count_nonzero(signs[1:] != signs[:-1]))
    if changes >= LIMIT_CYCLE_MIN_SIGN_CHANGES and float(np.ptp(err)) > 2.0 * tol:
        return "limit-cycle"
    return "not-settled"
