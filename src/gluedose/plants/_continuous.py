"""Exact variable-interval integration of a dead-time plant (the digital twin's physics).

The plant ẋ = A x + B w(t), y = C x, with w(t) = v(t − τ) and v piecewise constant, changing
only at instants the caller announces (:meth:`ContinuousPlant.set_input`). Between two changes
of w the solution is exact (the matrix exponential; Van Loan's augmented matrix, as in
:mod:`gluedose.plants._discrete`):

    x(t + h) = e^{A h} x(t) + ∫_0^h e^{A s} ds B · w,
    expm([[A, B], [0, 0]]·h) = [[e^{Ah}, ∫_0^h e^{As} ds B], [0, 1]]

The dead time is a time-stamped input queue: a change of v at t takes effect on w at t + τ.
Time is counted in integer ticks of ``tick`` seconds (1 µs by default), so instants on a
sample grid stay exactly on it (k·10 ms + 3.73 s is a whole number of ticks). Instants and the
dead time are rounded to the tick.

Two ways to the same matrices. For the interval lengths given as ``grid`` (a sample time and the
parts a fractional dead time cuts it into) Φ and Γ come from ``scipy.linalg.expm`` of the
augmented matrix and are cached, so a run driven on the sample grid reproduces the exact ZOH
plant of :func:`~gluedose.plants.discretise` operation for operation (same Φ, Γ, same order of
the sums). Any other length — a command that arrived at a real-time instant — uses the modal
form, A = V Λ V⁻¹ (precomputed once):

    e^{Ah} = V e^{Λh} V⁻¹,   Γ(h) = V diag((e^{λ_i h} − 1)/λ_i) V⁻¹ B    (h for λ_i = 0)

which costs microseconds where ``expm`` costs a millisecond; it is exact to rounding. A model
whose A is not safely diagonalisable (repeated poles) uses ``expm`` for every length.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.linalg import expm
from scipy.signal import tf2ss

from gluedose._kernel import single_threaded_blas
from gluedose._validation import positive_param
from gluedose.errors import InvalidSignalError
from gluedose.plants._model import LinearModel

_CACHE_MAX = 512


class ContinuousPlant:
    """A :class:`LinearModel` integrated exactly between input changes (module docstring).

    Parameters
    ----------
    model : LinearModel
        The plant, with its dead time.
    tick : float
        Time quantum [s] of instants and of the dead time, > 0.
    grid : sequence of int
        Interval lengths [ticks] computed with ``expm`` as :func:`discretise` does (bit-equal
        to it); others use the modal form.

    Examples
    --------
    >>> from gluedose.plants import LinearModel
    >>> p = ContinuousPlant(LinearModel((1.0,), (1.0, 1.0), dead_time=0.5))
    >>> p.set_input(0.0, 1.0)
    >>> p.advance_to(0.5); round(p.output(), 12)
    0.0
    >>> p.advance_to(1.5); round(p.output(), 6)  # 1 − e^{−1}
    0.632121
    """

    def __init__(self, model: LinearModel, tick: float = 1e-6, grid: tuple[int, ...] = ()
                 ) -> None:
        self.model = model
        self.tick = positive_param("tick", tick)
        a, b, c, _ = tf2ss(np.asarray(model.num), np.asarray(model.den))
        n = a.shape[0]
        self.order = n
        aug = np.zeros((n + 1, n + 1))
        aug[:n, :n] = a
        aug[:n, n] = b[:, 0]
        self._aug = aug
        self._c = [float(v) for v in c[0, :]]
        self._delay = round(model.dead_time / self.tick)
        self._x = [0.0] * n
        self._t = 0  # ticks
        self._w = 0.0  # delayed input now in effect
        self._last_set = 0
        self._queue: deque[tuple[int, float]] = deque()
        self._cache: dict[int, tuple[list[list[float]], list[float]]] = {}
        self._grid = frozenset(int(g) for g in grid if g > 0)
        self._modal: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        lam, vec = np.linalg.eig(a)
        if np.linalg.cond(vec) < 1e8 and len(set(np.round(lam, 12))) == n:
            self._modal = (lam, vec, np.linalg.solve(vec, b[:, 0].astype(complex)))
            self._vinv = np.linalg.inv(vec)

    # -- time -------------------------------------------------------------------------------
    def ticks(self, t: float) -> int:
        """Instant ``t`` [s] in ticks (rounded)."""
        return round(t / self.tick)

    @property
    def time(self) -> float:
        """Current plant time [s]."""
        return self._t * self.tick

    @property
    def time_ticks(self) -> int:
        """Current plant time [ticks]."""
        return self._t

    @property
    def state(self) -> np.ndarray:
        """Copy of the state vector x."""
        return np.array(self._x)

    # -- transition matrices ----------------------------------------------------------------
    def _blocks(self, h: int) -> tuple[list[list[float]], list[float]]:
        got = self._cache.get(h)
        if got is not None:
            return got
        n = self.order
        seconds = h * self.tick if self.tick >= 1 else h / round(1.0 / self.tick)
        if self._modal is not None and h not in self._grid:
            lam, vec, vinv_b = self._modal
            e = np.exp(lam * seconds)
            x = lam * seconds
            small = np.abs(x) < 1e-8
            g = np.where(small, seconds * (1 + x / 2), (e - 1) / np.where(small, 1.0, lam))
            phi_m = ((vec * e) @ self._vinv).real
            gam_v = (vec @ (g * vinv_b)).real
            got = ([[float(phi_m[i, j]) for j in range(n)] for i in range(n)],
                   [float(gam_v[i]) for i in range(n)])
        else:
            with single_threaded_blas():
                m = expm(self._aug * seconds)
            got = ([[float(m[i, j]) for j in range(n)] for i in range(n)],
                   [float(m[i, n]) for i in range(n)])
        if len(self._cache) >= _CACHE_MAX:
            self._cache.clear()
        self._cache[h] = got
        return got

    def _integrate(self, h: int) -> None:
        if h <= 0:
            return
        phi, gam = self._blocks(h)
        x, w, n = self._x, self._w, self.order
        # x(t+h) = e^{Ah} x(t) + Γ(h) w, summed in the order of plant_advance
        new = []
        for i in range(n):
            row = phi[i]
            acc = row[0] * x[0]
            for j in range(1, n):
                acc += row[j] * x[j]
            new.append(acc + gam[i] * w)
        self._x = new

    # -- inputs and integration ------------------------------------------------------------
    def set_input_ticks(self, t: int, v: float, delay: int | None = None) -> None:
        """v changes to ``v`` at tick ``t`` (not earlier than the last change, not in the past).

        ``delay`` [ticks]: this change's dead time, for a plant whose dead time drifts (default
        the model's); a change never overtakes the one queued before it.
        """
        if not np.isfinite(v):
            raise InvalidSignalError(f"plant input must be a finite number, got {v!r}")
        if t < self._last_set or t < self._t:
            raise ValueError(f"input changes must be in time order: {t} after {self._last_set}")
        self._last_set = t
        due = t + (self._delay if delay is None else max(0, int(delay)))
        if self._queue and due < self._queue[-1][0]:
            due = self._queue[-1][0]
        self._queue.append((max(due, self._t), float(v)))

    def set_input(self, t: float, v: float) -> None:
        """v changes to ``v`` at time ``t`` [s] (it reaches the plant at t + τ)."""
        self.set_input_ticks(self.ticks(t), v)

    def advance_to_ticks(self, t: int) -> None:
        """Integrate exactly to tick ``t``, through every delayed input change before it."""
        q = self._queue
        while q and q[0][0] <= t:
            t_change, v = q.popleft()
            self._integrate(t_change - self._t)
            self._t = max(self._t, t_change)
            self._w = v
        self._integrate(t - self._t)
        self._t = max(self._t, t)

    def advance_to(self, t: float) -> None:
        """Integrate exactly to time ``t`` [s]."""
        self.advance_to_ticks(self.ticks(t))

    def output(self) -> float:
        """y = C x now (strictly proper: no feed-through)."""
        y = 0.0
        for ci, xi in zip(self._c, self._x, strict=True):
            y += ci * xi
        return y
