"""The pump's health from the loop itself: gain, dominant lag and dead time, with their CIs.

A pure, synchronous object (no clock, no I/O): the runtime hands it, every period, the input
the pump was given (``u``, the applied command) and the flow measured (``y``); it returns an
estimate with confidence intervals and the conditions of the health alarms.

Model
-----
The loop's plant is taken as the commissioning (design) model with three parameters free::

    G(s) = K · H(f·s) / s^m · e^{−θ s}

where ``H/s^m`` is the design model without its dead time (``m`` integrators), ``K`` the gain
relative to the design's, ``f`` the scale of every non-integrating time constant (the dominant
lag is ``f`` times the design's) and ``θ`` the dead time. The design model is ``K = f = 1``,
``θ = θ_design``.

Estimator (closed loop, output error over a bank, O(1) per sample)
-------------------------------------------------------------------
1. Decimation: ``u`` and ``y`` are averaged over blocks of ``M`` periods (T = M·period, about
   0.1 s by default), which cuts the flowmeter noise by √M.
2. Bank: for every lag scale ``f_i`` of a grid the block input is filtered through the ZOH
   discretisation of ``H(f_i s)/s^m`` (the model's noise-free output ``z_i``); the dead-time
   candidates ``θ_j`` (every T over the span) are that output read ``θ_j/T`` blocks back from a
   ring. Output error: the measured flow never enters a regressor, so the flowmeter noise does
   not bias the estimate even in closed loop (the dead time decouples the noise from ``u``).
3. A band-pass ``L`` (Butterworth, 2nd-order high-pass at 6/τ_dominant, 2nd-order low-pass at
   five times that) on both the measured and the modelled output removes what the pump does
   not explain: the slow input disturbance the controller fights (which a plain fit would
   read as a lower gain) and the noise above the plant's bandwidth.
4. For each cell (i, j), exponentially weighted sums with forgetting λ = e^{−T/window}::

       Sxx ← λ Sxx + x²,  Sxy ← λ Sxy + x·Ly,  Syy ← λ Syy + (Ly)²,   x = L z_i(k − θ_j/T)
       K_ij = Sxy / Sxx,  J_ij = Syy − Sxy·K_ij          (the residual of the best K)

   The cell of least J wins; θ and ln f are refined by a quadratic through its 3×3
   neighbourhood (cross term included: K, f and θ trade off along a ridge).
5. Confidence: σ² = J/W (W = Σ weights), var(K) = σ² Σw²x²/(Σwx²)², inflated by the ratio
   of a batch-means estimate of the score's variance (the residual is coloured by L and by the
   disturbance) to the white one; cov(θ, ln f) = 2σ²·(W₂/W)·H⁻¹ from the Hessian H of J,
   with the same inflation; K's interval includes what θ and f's uncertainty moves it by. The
   reported interval is ``z`` standard errors (two-sided at ``confidence``).

Alarms (a one-sided test at ``confidence``: the estimate beyond the limit by z₁·σ, z₁ = 1.645
at 0.95): ``health:gain`` when the gain is beyond ``±gain_limit`` (relative to the design),
``health:dead_time`` when the dead time is beyond ``θ_design + dead_time_limit``,
``health:lag`` when the lag is beyond ``±lag_limit`` (relative); never before the window
filled (``warmup``). The runtime gives them to the loop block's ISA-18.2 alarms with
``on_delay``, so a condition that flickers makes one alarm.

Robustness: the samples are weighted by Huber's rule on the best cell's residual against its
robust scale (a step of the disturbance is something the pump did not do), and the design's
lag is kept for the gain and the dead time unless the lag's interval misses it by more than
3 % (the lag estimate then carries a disturbance's bias that the gain would inherit twice).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np
from scipy.signal import butter, cont2discrete, tf2ss

from gluedose.errors import ConfigError, InvalidSignalError
from gluedose.plants import LinearModel

#: Parameters a health alarm names (the word after ``health:``).
PARAMETERS = ("gain", "lag", "dead_time")
_F_SPAN = 1.6  # lag scales searched: 1/1.6 … 1.6 of the design's (1 in the middle)
_F_CELLS = 21
_THETA_BELOW = 1.5  # [s] dead times searched below the design's
_BATCH_S = 20.0  # [s] batch of the batch-means variance (longer than the residual's memory)
_EVAL_S = 1.0  # [s] estimate and alarm conditions refreshed this often
_HP = 6.0  # high-pass corner × the dominant lag
_HUBER = 1.5  # residuals beyond this many robust scales are down-weighted
_SCALE_S = 60.0  # [s] memory of the robust scale
_LAG_MARGIN = 0.03  # the design's lag is kept unless the estimate's CI misses it by this
_LP = 5.0  # low-pass corner / the high-pass corner


@dataclass(frozen=True, slots=True, kw_only=True)
class HealthConfig:
    """Settings of the health estimator (the ``[health]`` table of a runtime CONFIG).

    Parameters
    ----------
    enabled : bool
        Estimate and alarm (default on).
    gain_limit : float
        Alarm when the gain leaves ±this, relative to the design model's (default 0.10).
    dead_time_limit : float
        Alarm when the dead time exceeds the design's by this [s] (default 1.0).
    lag_limit : float
        Alarm when the dominant lag leaves ±this, relative (default 0.5).
    window : float
        Memory of the estimate [s]: the time constant of its forgetting (default 300).
    decimation : int or None
        Periods averaged into one estimator sample (default: about 0.1 s of periods).
    confidence : float
        Level of the confidence intervals, in (0.5, 1) (default 0.95).
    on_delay, off_delay : float
        ISA-18.2 delays of the health alarms [s] (default 30 and 60).
    warmup : float or None
        No alarm before this much plant time [s] (default two windows).
    report : float
        Plant time between two ``health`` events in the historian [s] (default 60).
    dead_time_span : float or None
        Dead times searched above the design's [s] (default 2·dead_time_limit + 0.5).
    """

    enabled: bool = True
    gain_limit: float = 0.10
    dead_time_limit: float = 1.0
    lag_limit: float = 0.5
    window: float = 300.0
    decimation: int | None = None
    confidence: float = 0.95
    on_delay: float = 30.0
    off_delay: float = 60.0
    warmup: float | None = None
    report: float = 60.0
    dead_time_span: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"enabled must be true or false, got {self.enabled!r}")
        for name in ("gain_limit", "dead_time_limit", "lag_limit", "window", "report"):
            _positive(name, getattr(self, name))
        for name in ("on_delay", "off_delay"):
            _nonnegative(name, getattr(self, name))
        for name in ("warmup", "dead_time_span"):
            if getattr(self, name) is not None:
                _nonnegative(name, getattr(self, name))
        if not self.gain_limit < 1.0:
            raise ConfigError(f"gain_limit must be < 1 (relative), got {self.gain_limit!r}")
        c = self.confidence
        if isinstance(c, bool) or not isinstance(c, int | float) or not 0.5 < c < 1.0:
            raise ConfigError(f"confidence must be a number in (0.5, 1), got {c!r}")
        d = self.decimation
        if d is not None and (isinstance(d, bool) or not isinstance(d, int) or d < 1):
            raise ConfigError(f"decimation must be an integer >= 1 (periods), got {d!r}")


def _positive(name: str, v: object) -> None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a positive number, got {v!r}")


def _nonnegative(name: str, v: object) -> None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v >= 0):
        raise ConfigError(f"{name} must be a number >= 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class HealthEstimate:
    """The loop's plant as the health estimator sees it now.

    Attributes
    ----------
    t : float
        Plant time of the estimate [s] (the loop's k·period).
    gain, gain_ci : float
        Static gain (the design's units; relative to the design for an integrating plant)
        and the half-width of its confidence interval.
    gain_rel : float
        Gain relative to the design's, minus 1 (−0.1: 10 % lower).
    lag, lag_ci : float
        Dominant lag [s] (nan for a plant without one) and its half-width.
    dead_time, dead_time_ci : float
        Dead time [s] and its half-width.
    fit : float
        Share of the band-passed flow the model explains, 1 − J/Σ(Ly)².
    valid : bool
        The window is full and the best cell is inside the searched grid.
    lag_kept : bool
        The data allow the design's lag (its interval covers it): gain and dead time come
        from the fit with the lag held at the design's (``model=design-lag`` in the text).
    """

    t: float
    gain: float
    gain_ci: float
    gain_rel: float
    lag: float
    lag_ci: float
    dead_time: float
    dead_time_ci: float
    fit: float
    valid: bool
    lag_kept: bool = False

    @property
    def text(self) -> str:
        """The ``health`` event's text (parsed by ``gluedose health``)."""
        return (f"gain={self.gain:.5g} ±{self.gain_ci:.3g} rel={100 * self.gain_rel:+.2f}% "
                f"lag={self.lag:.4g} ±{self.lag_ci:.3g} s "
                f"dead_time={self.dead_time:.4f} ±{self.dead_time_ci:.3g} s "
                f"fit={self.fit:.3f}{' model=design-lag' if self.lag_kept else ''}"
                f"{'' if self.valid else ' (not yet valid)'}")


def _scaled(model: LinearModel, f: float) -> tuple[np.ndarray, np.ndarray]:
    """num, den of H(f·s)/s^m (module docstring), without the dead time."""
    den = np.trim_zeros(np.asarray(model.den, dtype=float), "f")
    m = len(den) - len(np.trim_zeros(den, "b"))  # integrators: trailing zeros of den
    h_den = den[: len(den) - m]
    num = np.trim_zeros(np.asarray(model.num, dtype=float), "f")
    # H(f s): the coefficient of s^p gets f^p
    h_den = h_den * f ** np.arange(len(h_den) - 1, -1, -1)
    num = num * f ** np.arange(len(num) - 1, -1, -1)
    return num, np.concatenate([h_den, np.zeros(m)])


def _dominant_lag(model: LinearModel) -> float:
    """The slowest non-integrating time constant of the model [s] (nan: none)."""
    poles = np.roots(np.trim_zeros(np.asarray(model.den, dtype=float), "f"))
    rates = [abs(p.real) for p in poles if abs(p) > 1e-12 and abs(p.real) > 1e-12]
    return 1.0 / min(rates) if rates else math.nan


@dataclass(frozen=True, slots=True)
class _Fit:
    """The refined optimum of the bank around one cell."""

    p: int
    q: int
    k: float
    k_cell: float
    j: float
    theta: float
    f: float
    var_k: float
    var_t: float
    var_lf: float
    interior: bool


def _refine(h: HealthEstimator, j: np.ndarray, k: np.ndarray, p: int, q: int,
            with_f: bool) -> _Fit:
    """Refine the bank's best cell (p, q) by a quadratic over its 3×3 (or 1×3) stencil.

    With d the offset in cells along θ (and ln f)::

        J(d) ≈ J0 + gᵀd + ½ dᵀHd   →   d* = −H⁻¹g,   cov(d*) = 2σ²·(W₂/W)·infl·H⁻¹

    K is read off the same quadratic of the K grid at d*, and its variance adds what the
    uncertainty of d* moves it by: var(K) = var(K | d) + ∇Kᵀ cov(d*) ∇K.
    """
    nf, nt = j.shape
    sxx = float(h._sxx[p, q])
    sigma2 = float(j[p, q]) / h._w
    var_naive = sigma2 * float(h._s2xx[p, q]) / sxx**2
    var_hac = h._v / sxx**2
    infl = max(1.0, var_hac / var_naive) if var_naive > 0 and h._v > 0 else 1.0
    qi = min(max(q, 1), nt - 2)
    pi = min(max(p, 1), nf - 2) if with_f else p
    axes = [(0, 1), (1, 0)] if with_f else [(0, 1)]  # unit steps (dp, dq): θ, then ln f
    n = len(axes)

    def at(grid: np.ndarray, a: tuple[int, int], sign: int = 1) -> float:
        return float(grid[pi + sign * a[0], qi + sign * a[1]])

    def stencil(grid: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        g0 = at(grid, (0, 0))
        gr = np.array([(at(grid, a) - at(grid, a, -1)) / 2 for a in axes])
        hh = np.empty((n, n))
        for i, a in enumerate(axes):
            hh[i, i] = at(grid, a) - 2 * g0 + at(grid, a, -1)
            for m in range(i):
                b = axes[m]
                pp, pm = (a[0] + b[0], a[1] + b[1]), (a[0] - b[0], a[1] - b[1])
                hh[i, m] = hh[m, i] = (at(grid, pp) - at(grid, pm) - at(grid, pm, -1)
                                       + at(grid, pp, -1)) / 4
        return gr, hh, g0

    gj, hj, _ = stencil(j)
    interior = 0 < q < nt - 1 and (not with_f or 0 < p < nf - 1)
    cov = np.full((n, n), math.inf)
    d = np.zeros(n)
    if interior and np.all(np.linalg.eigvalsh(hj) > 0):
        hinv = np.linalg.inv(hj)
        d = np.clip(-hinv @ gj, -1.0, 1.0)
        cov = 2.0 * sigma2 * (h._w2 / h._w) * infl * hinv
    else:
        interior = False
    gk, hk, k0 = stencil(k)
    kk = k0 + float(gk @ d) + 0.5 * float(d @ hk @ d)
    grad = gk + hk @ d
    var_k = var_naive * infl + float(grad @ cov @ grad) if interior else math.inf
    lf_step = math.log(float(h.f[1] / h.f[0])) if len(h.f) > 1 else 0.0
    f = float(h.f[pi]) * math.exp(float(d[1]) * lf_step) if with_f else float(h.f[pi])
    return _Fit(p=p, q=q, k=kk, k_cell=float(k[p, q]), j=float(j[p, q]),
                theta=float(h.theta[qi]) + float(d[0]) * h.ts, f=f, var_k=var_k,
                var_t=float(cov[0, 0]) * h.ts**2,
                var_lf=float(cov[1, 1]) * lf_step**2 if with_f else 0.0, interior=interior)


class _SOS:
    """A second-order-sections filter stepped one sample at a time over an array of signals."""

    def __init__(self, sos: np.ndarray, shape: tuple[int, ...]) -> None:
        self.sos = [tuple(float(v) for v in s) for s in sos]
        self.z = np.zeros((len(self.sos), 2, *shape))

    def step(self, x: np.ndarray) -> np.ndarray:
        # transposed direct form II per section:
        #   y = b0 x + z0,  z0 ← b1 x − a1 y + z1,  z1 ← b2 x − a2 y
        z = self.z
        for i, (b0, b1, b2, _, a1, a2) in enumerate(self.sos):
            y = b0 * x + z[i, 0]
            z[i, 0] = b1 * x - a1 * y + z[i, 1]
            z[i, 1] = b2 * x - a2 * y
            x = y
        return x


class HealthEstimator:
    """Closed-loop estimates of the pump's gain, lag and dead time (module docstring).

    Parameters
    ----------
    model : LinearModel
        The commissioning (design) model the drift is measured against.
    period : float
        The loop's period [s], > 0.
    config : HealthConfig, optional
        Limits, window, decimation, confidence.

    Examples
    --------
    >>> from gluedose.plants import LinearModel
    >>> h = HealthEstimator(LinearModel((1.0,), (10.0, 1.0), dead_time=2.0), 0.1)
    >>> h.update(0.0, 0.0) is None  # an estimate comes once a second
    True
    """

    def __init__(self, model: LinearModel, period: float, config: HealthConfig | None = None
                 ) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ConfigError(f"period must be a positive number [s], got {period!r}")
        cfg = config or HealthConfig()
        self.config = cfg
        self.model = model
        self.period = float(period)
        self.m = cfg.decimation or max(1, round(0.1 / period))
        ts = self.m * self.period
        self.ts = ts
        g0 = model.dc_gain
        self.gain_ref = g0 if math.isfinite(g0) and g0 != 0 else 1.0
        self.lag_ref = _dominant_lag(model)
        self.theta_ref = model.dead_time
        # lag scales (log-spaced) and dead-time cells (every ts)
        if math.isfinite(self.lag_ref):
            self.f = np.exp(np.linspace(-math.log(_F_SPAN), math.log(_F_SPAN), _F_CELLS))
        else:
            self.f = np.ones(1)
        span = cfg.dead_time_span if cfg.dead_time_span is not None else \
            2.0 * cfg.dead_time_limit + 0.5
        lo = max(0, math.floor((self.theta_ref - _THETA_BELOW) / ts))
        hi = max(lo + 3, math.ceil((self.theta_ref + span) / ts))
        self.lags = np.arange(lo, hi + 1)
        self.theta = self.lags * ts
        # the bank: ZOH discretisations of H(f s)/s^m with the design's gain removed
        mats = []
        for f in self.f:
            num, den = _scaled(model, float(f))
            a, b, c, d = tf2ss(num / self.gain_ref, den)
            ad, bd, cd, dd, _ = cont2discrete((a, b, c, d), ts, method="zoh")
            mats.append((ad, bd[:, 0], cd[0], float(dd[0, 0])))
        self._a = np.stack([x[0] for x in mats])
        self._b = np.stack([x[1] for x in mats])
        self._c = np.stack([x[2] for x in mats])
        self._d = np.array([x[3] for x in mats])
        nf = len(self.f)
        self._x = np.zeros((nf, self._a.shape[1]))
        self._z_prev = np.zeros(nf)
        # the band-pass
        tau = self.lag_ref if math.isfinite(self.lag_ref) else max(self.theta_ref, 20 * ts)
        w_hi = _HP / tau
        w_lo = min(_LP * w_hi, 0.3 * math.pi / ts)
        fs = 1.0 / ts
        sos = np.vstack([butter(2, w_hi / (2 * math.pi), "highpass", fs=fs, output="sos"),
                         butter(2, w_lo / (2 * math.pi), "lowpass", fs=fs, output="sos")])
        self._ly = _SOS(sos, ())
        self._lz = _SOS(sos, (nf,))
        self._settle = math.ceil(4.0 / (w_hi * ts))  # samples the filters need after a gap
        self._ring = np.zeros((int(self.lags[-1]) + 1, nf))
        self._pos = 0
        self.lam = math.exp(-ts / cfg.window)
        cells = (nf, len(self.lags))
        self._sxx = np.zeros(cells)
        self._sxy = np.zeros(cells)
        self._s2xx = np.zeros(cells)
        self._syy = 0.0
        self._w = 0.0
        self._w2 = 0.0
        self._batch = max(1, round(_BATCH_S / ts))
        self._g = 0.0
        self._gn = 0
        self._v = 0.0
        self._scale = 0.0  # robust scale of the residual (mean |e|, forgetting over 60 s)
        self._scale_lam = math.exp(-ts / _SCALE_S)
        self._best = (nf // 2, int(np.searchsorted(self.lags, round(self.theta_ref / ts))))
        self._kbest = 1.0
        self._eval = max(1, round(_EVAL_S / ts))
        self._z = NormalDist().inv_cdf(0.5 + cfg.confidence / 2.0)  # two-sided interval
        self._one_sided = NormalDist().inv_cdf(cfg.confidence) / self._z  # the alarm's test
        self.warmup = cfg.warmup if cfg.warmup is not None else 2.0 * cfg.window
        # block accumulation
        self._su = 0.0
        self._sy = 0.0
        self._n = 0
        self._bad = False
        self._gap = self._settle + len(self._ring)  # the filters and the ring start empty
        self._blocks = 0
        self._k = 0
        self._y_hold = 0.0
        self.estimate: HealthEstimate | None = None
        self.conditions: dict[str, bool] = dict.fromkeys(PARAMETERS, False)

    # -- per sample -------------------------------------------------------------------------
    def update(self, u: float, y: float | None) -> HealthEstimate | None:
        """Feed one period: the applied input ``u`` and the measured output ``y``.

        ``y`` None or NaN (a failed or rejected read) and a non-finite ``u`` (a write that did
        not arrive) make the block they fall in unusable; the estimate rides through. Returns
        the new estimate when one was made (about once a second), else None.
        """
        self._k += 1
        if y is None or not math.isfinite(y):
            self._bad = True
            y = self._y_hold
        else:
            self._y_hold = y
        if not math.isfinite(u):
            self._bad = True
            u = 0.0 if self._n == 0 else self._su / self._n
        self._su += u
        self._sy += y
        self._n += 1
        if self._n < self.m:
            return None
        ub, yb = self._su / self._n, self._sy / self._n
        bad = self._bad
        self._su = self._sy = 0.0
        self._n = 0
        self._bad = False
        self._block(ub, yb, bad)
        self._blocks += 1
        if self._blocks % self._eval == 0:
            return self._estimate()
        return None

    def _block(self, ub: float, yb: float, bad: bool) -> None:
        # the bank's models, one ZOH step; the block mean of the output ~ the mean of its ends
        x = np.einsum("fij,fj->fi", self._a, self._x) + self._b * ub
        z_new = np.einsum("fi,fi->f", self._c, x) + self._d * ub
        zb = 0.5 * (self._z_prev + z_new)
        self._x, self._z_prev = x, z_new
        lz = self._lz.step(zb)
        ly = float(self._ly.step(np.asarray(yb)))
        ring = self._ring
        n = len(ring)
        self._pos = (self._pos + 1) % n
        ring[self._pos] = lz
        if bad:
            self._gap = max(self._gap, self._settle)
            return
        xs = ring[(self._pos - self.lags) % n].T  # (f, θ): L z_f read θ/ts blocks back
        # the best cell's residual against its robust scale s (mean |e| over _SCALE_S,
        # winsorised): a residual beyond _HUBER·s — something the pump did not do, a step of
        # the disturbance, a bump — counts as _HUBER·s/|e| of a sample (Huber)
        p, q = self._best
        xb = float(xs[p, q])
        e = ly - self._kbest * xb
        scale = self._scale
        self._scale = abs(e) if scale == 0 else \
            self._scale_lam * scale + (1 - self._scale_lam) * min(abs(e), _HUBER * scale)
        if self._gap > 0:
            self._gap -= 1
            return
        w = 1.0
        if scale > 0 and abs(e) > _HUBER * scale:
            w = _HUBER * scale / abs(e)
        lam = self.lam
        wx = w * xs
        self._sxx *= lam
        self._sxx += wx * xs
        self._sxy *= lam
        self._sxy += wx * ly
        self._s2xx *= lam * lam
        self._s2xx += wx * wx
        self._syy = lam * self._syy + w * ly * ly
        self._w = lam * self._w + w
        self._w2 = lam * lam * self._w2 + w * w
        # the best cell's weighted score w·x·e, summed per batch (batch-means variance)
        self._g += w * xb * e
        self._gn += 1
        if self._gn == self._batch:
            self._v = lam ** (2 * self._batch) * self._v + self._g * self._g
            self._g = 0.0
            self._gn = 0

    # -- the estimate -----------------------------------------------------------------------
    def _estimate(self) -> HealthEstimate | None:
        sxx, sxy = self._sxx, self._sxy
        if self._w <= 0 or not np.all(sxx > 0):
            return None
        k = sxy / sxx
        j = np.maximum(self._syy - sxy * k, 0.0)
        nf = j.shape[0]
        pb, qb = np.unravel_index(int(np.argmin(j)), j.shape)
        free = _refine(self, j, k, int(pb), int(qb), nf > 2)
        # the design's lag (f = 1, the middle row) kept when the data allow it: the gain and
        # the dead time then come from the fit with one parameter fewer (far less variance)
        p0 = nf // 2
        fixed = _refine(self, j, k, p0, int(np.argmin(j[p0])), False)
        f_hat, var_lf = free.f, free.var_lf
        lag_kept = nf < 3 or (free.interior and
                              abs(math.log(f_hat)) <= self._z * math.sqrt(var_lf) +
                              _LAG_MARGIN)
        use = fixed if lag_kept else free
        self._best = (use.p, use.q)
        self._kbest = use.k_cell
        zq = self._z
        t = self._k * self.period
        syy = self._syy
        valid = use.interior and free.interior and t >= self.warmup and \
            math.isfinite(use.var_k)
        lag = f_hat * self.lag_ref
        est = HealthEstimate(
            t=t, gain=use.k * self.gain_ref,
            gain_ci=zq * math.sqrt(use.var_k) * abs(self.gain_ref), gain_rel=use.k - 1.0,
            lag=lag, lag_ci=zq * math.sqrt(var_lf) * lag,
            dead_time=use.theta - 0.5 * self.period,  # y is read at the start of its period
            dead_time_ci=zq * math.sqrt(use.var_t),
            fit=1.0 - use.j / syy if syy > 0 else 0.0, valid=valid, lag_kept=lag_kept)
        self.estimate = est
        self.conditions = self._conditions(est)
        return est

    def _conditions(self, e: HealthEstimate) -> dict[str, bool]:
        """Whether each parameter is beyond its limit (one-sided test at ``confidence``).

        Raised when the estimate is beyond the limit by ``z₁·σ`` (z₁ the one-sided quantile
        of the level, 1.645 at 0.95): "the drift is past the limit" with that confidence.
        Cleared only when it is back inside by as much (a deadband of twice the test's
        margin: a drift that sits at its limit makes one alarm, not one per wobble). An
        estimate that is not valid (no excitation) holds the conditions as they were.
        """
        cfg, was = self.config, self.conditions
        if not e.valid:
            return dict(was)
        one = self._one_sided

        def beyond(value: float, ci: float, lo: float, hi: float, active: bool) -> bool:
            if active:
                return not (lo + ci < value < hi - ci)
            return value + ci < lo or value - ci > hi

        out = {
            "gain": beyond(e.gain_rel, one * e.gain_ci / abs(self.gain_ref), -cfg.gain_limit,
                           cfg.gain_limit, was["gain"]),
            "dead_time": beyond(e.dead_time, one * e.dead_time_ci, -math.inf,
                                self.theta_ref + cfg.dead_time_limit, was["dead_time"]),
            "lag": False,
        }
        if math.isfinite(self.lag_ref):
            out["lag"] = beyond(e.lag / self.lag_ref - 1.0, one * e.lag_ci / self.lag_ref,
                                -cfg.lag_limit, cfg.lag_limit, was["lag"])
        return out

    def identified_model(self) -> LinearModel | None:
        """The plant as estimated now: K·H(f·s)/s^m·e^{−θ s} (None before an estimate)."""
        e = self.estimate
        if e is None:
            return None
        f = e.lag / self.lag_ref if math.isfinite(self.lag_ref) else 1.0
        num, den = _scaled(self.model, f)
        k = e.gain / self.gain_ref  # relative to the design
        return LinearModel(tuple(float(v) for v in num * k), tuple(float(v) for v in den),
                           dead_time=max(0.0, e.dead_time))

    def message(self, parameter: str) -> str:
        """What the alarm of ``parameter`` says about the latest estimate."""
        e, cfg = self.estimate, self.config
        if e is None:
            return f"pump {parameter} drifted past its limit"
        if parameter == "gain":
            return (f"pump gain {e.gain:.4g} ±{e.gain_ci:.2g} ({100 * e.gain_rel:+.1f} % of the "
                    f"design's {self.gain_ref:.4g}; limit ±{100 * cfg.gain_limit:g} %)")
        if parameter == "dead_time":
            return (f"dead time {e.dead_time:.2f} ±{e.dead_time_ci:.2f} s (design "
                    f"{self.theta_ref:.2f} s; limit +{cfg.dead_time_limit:g} s)")
        if parameter == "lag":
            return (f"dominant lag {e.lag:.3g} ±{e.lag_ci:.2g} s (design {self.lag_ref:.3g} s; "
                    f"limit ±{100 * cfg.lag_limit:g} %)")
        raise InvalidSignalError(f"unknown health parameter {parameter!r}")
