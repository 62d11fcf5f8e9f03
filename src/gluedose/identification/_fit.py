"""Least-squares identification of a model class on the exact sampled model.

References
----------
.. [GP73] G. H. Golub, V. Pereyra, "The differentiation of pseudo-inverses and nonlinear least
   squares problems whose variables separate", SIAM J. Numer. Anal. 10 (1973) 413-432
   (variable projection).
.. [L99] L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice Hall 1999:
   output-error models §4.2, the asymptotic covariance of a prediction-error estimate
   (σ²(JᵀJ)⁻¹) §9.3, residual analysis §16.6.
.. [LB78] G. M. Ljung, G. E. P. Box, "On a measure of lack of fit in time series models",
   Biometrika 65 (1978) 297-303.
.. [S78] G. Schwarz, "Estimating the dimension of a model", Annals of Statistics 6 (1978)
   461-464 (BIC).

Model (output error, [L99]): at the samples k = 0 … N−1,

    ŷ_k = c + d·(t_k − t_0) + k·g_k(φ),   g = G1(s; φ)·e^(−θs) [u − u0]   (d: integrating only)

simulated by the plants' exact zero-order-hold kernels with the fractional dead time
(:func:`gluedose.plants.discretise`, ``plant_advance``, ``plant_output``) — the very model the
simulations run — from rest at the operating point: u0 = u at the first sample (the record must
start at rest there), c = the output there, fitted. For an integrating process "at rest" is not
a steady state unless u0 balances the load; a constant input offset applied forever adds
exactly a ramp to the output of k'/(s(τs+1)), hence the drift d, and the balancing input is
u0 − d/k'.

Fit: k, c, d enter linearly and are solved by least squares for every φ (variable projection
[GP73]); φ (time constants or ζ, ωn, and θ) is found by bounded trust-region least squares
(``scipy.optimize.least_squares``, method ``trf``) from several starts spread over the
response's apparent time scale, the best polished with tight tolerances.

Uncertainty: the Jacobian J of ŷ with respect to every parameter at the estimate (central
differences for φ), σ² = RSS/(N − p), covariance σ²(JᵀJ)⁻¹, and the 95 % interval
±t_{0.975, N−p}·√diag ([L99] §9.3: valid for white measurement noise and the right class — the
whiteness test says whether the residuals are white). A parameter that ends on its bound gets
no interval (``ci95`` null, listed in ``at_bound``).

Class selection (``auto``): the Bayesian information criterion BIC = N ln(RSS/N) + p ln N
[S78] (AIC = N ln(RSS/N) + 2p is reported too). BIC is consistent — with 10⁴–10⁵ samples AIC
keeps choosing a class with a spare parameter whenever the noise is not exactly white.

Residual whiteness: the Ljung–Box statistic Q = N(N+2)·Σ_{l=1}^{m} ρ_l²/(N − l) over
m = :data:`WHITENESS_LAGS` lags [LB78], against χ²(m); ``white`` is p ≥ 0.05.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize, stats

from gluedose._kernel import kernel, single_threaded_blas
from gluedose.errors import ConfigError
from gluedose.identification._classes import MODEL_CLASSES, ModelClass
from gluedose.identification._data import IdentData, check_record
from gluedose.plants import LinearModel, discretise, plant_advance, plant_output

#: Lags of the Ljung–Box whiteness test.
WHITENESS_LAGS = 20
Projection = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]

#: Rows of the multi-start phase (every stride-th sample; the polish uses all).
COARSE_ROWS = 6000
#: ``--model`` choices.
MODEL_CHOICES = (*MODEL_CLASSES, "auto")


@kernel
def zoh_response(p: np.ndarray, x: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """Output of the exact sampled plant ``p`` from state ``x`` under the inputs v_k.

    out_k = C x_k, then x_{k+1} = Φ x_k + Γ0 v_{k−D} + Γ1 v_{k−D−1} (the plant kernels).
    """
    for k in range(v.shape[0]):
        out[k] = plant_output(p, x)
        plant_advance(p, x, v[k])


def unit_response(cls: ModelClass, phi: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """g = G1(s; φ)·e^(−θs)[v] sampled at ``dt``, from rest (inputs before t_0 are 0)."""
    plant = discretise(cls.unit_model(phi), dt)
    out = np.empty(v.size)
    zoh_response(plant.params, plant.initial_state(), v, out)
    return out


@dataclass(frozen=True, slots=True)
class Whiteness:
    """Ljung–Box test of the residuals."""

    test: str
    lags: int
    q: float
    p_value: float
    white: bool
    max_abs_autocorrelation: float

    def as_dict(self) -> dict[str, Any]:
        """Plain values for model.json."""
        return {"test": self.test, "lags": self.lags, "q": self.q, "p_value": self.p_value,
                "white": self.white, "max_abs_autocorrelation": self.max_abs_autocorrelation}


def ljung_box(residuals: np.ndarray, lags: int = WHITENESS_LAGS) -> Whiteness:
    """Ljung–Box test of whiteness [LB78] (module docstring)."""
    e = np.asarray(residuals, dtype=float) - float(np.mean(residuals))
    n = e.size
    m = int(min(lags, n // 4))
    nfft = 1 << math.ceil(math.log2(2 * n))
    spec = np.fft.rfft(e, nfft)
    acov = np.fft.irfft(spec * np.conj(spec), nfft)[: m + 1]
    if not acov[0] > 0.0:
        return Whiteness("ljung-box", m, 0.0, 1.0, True, 0.0)
    rho = acov[1:] / acov[0]
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, m + 1))))
    p = float(stats.chi2.sf(q, m))
    return Whiteness("ljung-box", m, q, p, p >= 0.05, float(np.max(np.abs(rho))))


@dataclass(frozen=True, slots=True, eq=False)
class ClassFit:
    """The fit of one model class.

    Attributes
    ----------
    model_class : str
        Class name.
    model : LinearModel
        The identified G(s)·e^(−θs) (deviation model, from u − u0 to y − y0).
    parameters : dict
        Every parameter by name (class table of :mod:`gluedose.identification._classes`,
        plus ``offset`` = y0 and, integrating, ``drift`` [y/s]).
    std : dict
        Standard deviation of each parameter (NaN when on a bound).
    ci95 : dict
        95 % interval [lo, hi] of each parameter (None when on a bound).
    at_bound : tuple of str
        Parameters that ended on their search bound.
    rss, rmse : float
        Residual sum of squares and its root mean square (over the valid samples).
    samples, n_parameters : int
        N and p.
    aic, bic : float
        Information criteria (module docstring).
    whiteness : Whiteness
        Residual test.
    y_fit : numpy.ndarray
        Model output at every sample.
    nfev : int
        Model simulations used.
    """

    model_class: str
    model: LinearModel
    parameters: dict[str, float]
    std: dict[str, float]
    ci95: dict[str, tuple[float, float] | None]
    at_bound: tuple[str, ...]
    rss: float
    rmse: float
    samples: int
    n_parameters: int
    aic: float
    bic: float
    whiteness: Whiteness
    y_fit: np.ndarray
    nfev: int

    def summary(self) -> dict[str, Any]:
        """Class, criteria and rmse, for the candidates table."""
        return {"class": self.model_class, "rmse": self.rmse, "bic": self.bic, "aic": self.aic,
                "n_parameters": self.n_parameters, "white": self.whiteness.white}


@dataclass(frozen=True, slots=True, eq=False)
class IdentificationResult:
    """What :func:`identify` found: the chosen fit, every candidate and the data.

    Attributes
    ----------
    best : ClassFit
        The chosen (or requested) class.
    candidates : dict of ClassFit
        Every class fitted (one unless ``auto``).
    criterion : str
        How ``best`` was chosen (``"requested"`` or ``"BIC"``).
    t, u, y, valid : numpy.ndarray
        The data used.
    dt, u0 : float
        Sample time [s] and the operating-point input.
    source : str
        Where the data came from.
    notes : tuple of str
        What was done to the data (dropped rows).
    """

    best: ClassFit
    candidates: dict[str, ClassFit]
    criterion: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    valid: np.ndarray
    dt: float
    u0: float
    source: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def model_class(self) -> str:
        """Class of the chosen model."""
        return self.best.model_class

    @property
    def model(self) -> LinearModel:
        """The identified model."""
        return self.best.model

    @property
    def parameters(self) -> dict[str, float]:
        """Parameters of the chosen model."""
        return self.best.parameters

    @property
    def ci95(self) -> dict[str, tuple[float, float] | None]:
        """95 % intervals of the chosen model."""
        return self.best.ci95

    @property
    def y0(self) -> float:
        """The output at the operating point (the fitted offset)."""
        return self.best.parameters["offset"]

    def as_dict(self) -> dict[str, Any]:
        """The content of model.json."""
        b = self.best
        op: dict[str, Any] = {"u0": self.u0, "y0": self.y0}
        if "drift" in b.parameters:
            op["drift"] = b.parameters["drift"]
            gain = b.parameters["gain"]
            op["u_balance"] = self.u0 - b.parameters["drift"] / gain if gain else None
        return {
            "class": b.model_class,
            "num": list(b.model.num),
            "den": list(b.model.den),
            "dead_time": b.model.dead_time,
            "parameters": dict(b.parameters),
            "ci95": {k: (None if v is None else list(v)) for k, v in b.ci95.items()},
            "std": dict(b.std),
            "at_bound": list(b.at_bound),
            "operating_point": op,
            "fit": {"rmse": b.rmse, "rss": b.rss, "samples": b.samples,
                    "n_parameters": b.n_parameters, "aic": b.aic, "bic": b.bic},
            "residual_whiteness": b.whiteness.as_dict(),
            "selection": {"criterion": self.criterion,
                          "candidates": [c.summary() for c in self.candidates.values()]},
            "data": {"source": self.source, "samples": int(self.t.size), "dt": self.dt,
                     "t_start": float(self.t[0]), "t_end": float(self.t[-1]),
                     "valid_samples": int(self.valid.sum()), "notes": list(self.notes)},
        }

    def toml(self) -> str:
        """A ``[controller.model]`` table ready to paste into a scenario file."""
        b = self.best
        m = b.model
        shown = ", ".join(f"{k} = {v:.6g}" for k, v in b.parameters.items())

        def arr(xs: Sequence[float]) -> str:
            return "[" + ", ".join(repr(float(x)) for x in xs) + "]"

        return (
            f"# identified by gluedose identify from {self.source or 'data'}\n"
            f"# class {b.model_class}: {shown}\n"
            f"# fit rmse {b.rmse:.4g}, residuals {'white' if b.whiteness.white else 'not white'}"
            f" (Ljung-Box p = {b.whiteness.p_value:.3g}); operating point u0 = {self.u0:.6g}, "
            f"y0 = {self.y0:.6g}\n"
            "[controller.model]\n"
            f"num = {arr(m.num)}\n"
            f"den = {arr(m.den)}\n"
            f"dead_time = {float(m.dead_time)!r}\n"
        )


def _time_scale(t: np.ndarray, v: np.ndarray, y: np.ndarray, valid: np.ndarray,
                integrating: bool) -> float:
    """Apparent lag + delay of the response [s], for the starting points (rough)."""
    span = float(t[-1] - t[0])
    dt = float(t[1] - t[0])
    moved = np.flatnonzero(np.abs(v) > 1e-9 * max(1.0, float(np.max(np.abs(v)))))
    k0 = int(moved[0]) if moved.size else 0
    ys = y[valid]
    ts = t[valid]
    y_start = float(np.mean(ys[ts <= t[k0]])) if np.any(ts <= t[k0]) else float(ys[0])
    tail = ts >= t[0] + 0.7 * span
    fallback = span / 10.0
    v_end = float(np.mean(v[t >= t[0] + 0.9 * span]))
    if abs(v_end) < 0.2 * float(np.max(np.abs(v))) or not np.any(tail):
        return fallback
    if integrating:
        # line through the last 30 %: y ≈ y_start + k'·v_end·(t − t_s − T)
        slope, icpt = np.polyfit(ts[tail], ys[tail], 1)
        if not abs(slope) > 0.0:
            return fallback
        t_cross = (y_start - icpt) / slope
        est = t_cross - t[k0]
    else:
        # area method: ∫(y_end − y)dt over the step = (y_end − y_start)·T_ar
        y_end = float(np.mean(ys[ts >= t[0] + 0.9 * span]))
        dy = y_end - y_start
        if not abs(dy) > 0.0:
            return fallback
        after = ts >= t[k0]
        est = float(np.sum(y_end - ys[after]) * dt / dy)
    if not math.isfinite(est):
        return fallback
    return float(min(max(est, 5.0 * dt), 0.5 * span))


def fit_class(
    cls: ModelClass,
    t: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    valid: np.ndarray,
    dt: float,
) -> ClassFit:
    """Fit one class to the record (module docstring); the record is already validated."""
    u0 = float(u[0])
    v = u - u0
    tt = t - t[0]
    span = float(tt[-1])
    cols_extra = [np.ones(t.size)]
    if cls.integrating:
        cols_extra.append(tt / span)  # scaled drift column: d = β/span
    extra = np.column_stack(cols_extra)
    nfev = 0
    all_valid = bool(valid.all())
    full_rows: np.ndarray | slice = slice(None) if all_valid else np.flatnonzero(valid)
    # multi-start phase on every stride-th valid sample (the model is still simulated at every
    # sample), polish on all of them
    n_valid = int(valid.sum())
    stride = max(1, n_valid // COARSE_ROWS)
    coarse_rows = np.flatnonzero(valid)[::stride]

    def projector(rows: np.ndarray | slice) -> Projection:
        e = extra[rows]
        yr = y[rows]
        ete, ety = e.T @ e, e.T @ yr

        def project(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            # variable projection: β = argmin ‖[g E]β − y‖ by its normal equations
            nonlocal nfev
            nfev += 1
            g = unit_response(cls, phi, v, dt)
            gr = g[rows]
            q = e.shape[1]
            ata = np.empty((q + 1, q + 1))
            ata[0, 0] = gr @ gr
            ata[0, 1:] = ata[1:, 0] = gr @ e
            ata[1:, 1:] = ete
            aty = np.concatenate([[gr @ yr], ety])
            try:
                beta = np.linalg.solve(ata, aty)
            except np.linalg.LinAlgError:
                beta = np.linalg.lstsq(np.column_stack([gr, e]), yr, rcond=None)[0]
            return gr * beta[0] + e @ beta[1:] - yr, beta, g

        return project

    coarse = projector(coarse_rows)
    project = projector(full_rows)

    def coarse_residual(phi: np.ndarray) -> np.ndarray:
        return coarse(phi)[0]

    def residual(phi: np.ndarray) -> np.ndarray:
        return project(phi)[0]

    lo, hi = cls.bounds(dt, span)
    scale = _time_scale(t, v, y, valid, cls.integrating)
    best: Any = None
    for x0 in cls.starts(scale):
        x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
        sol = optimize.least_squares(coarse_residual, x0, bounds=(lo, hi),
                                     method="trf", x_scale="jac", xtol=1e-8, ftol=1e-8,
                                     gtol=1e-8, max_nfev=40 * x0.size)
        if best is None or sol.cost < best.cost:
            best = sol
    sol = optimize.least_squares(residual, best.x, bounds=(lo, hi),
                                 method="trf", x_scale="jac", xtol=1e-15, ftol=1e-15,
                                 gtol=1e-15, max_nfev=40 * best.x.size)
    phi = np.asarray(sol.x, dtype=float)
    r, beta, g = project(phi)
    yv = y[valid]
    gain = float(beta[0])
    lin = [float(beta[1])] + ([float(beta[2]) / span] if cls.integrating else [])

    # Jacobian of ŷ = c + d·tt + k·g(φ) in (k, φ, c[, d]): central differences for φ
    jcols = [g[valid]]
    for j in range(phi.size):
        step = 1e-6 * max(abs(phi[j]), 1e-3 * (hi[j] - lo[j]))
        if phi[j] - step < lo[j] or phi[j] + step > hi[j]:
            step = min(step, max(phi[j] - lo[j], hi[j] - phi[j]) / 2.0)
        up = np.minimum(phi + step * np.eye(phi.size)[j], hi)
        dn = np.maximum(phi - step * np.eye(phi.size)[j], lo)
        d = (unit_response(cls, up, v, dt) - unit_response(cls, dn, v, dt)) / (up[j] - dn[j])
        nfev += 2
        jcols.append(gain * d[valid])
    jcols.append(np.ones(int(valid.sum())))
    if cls.integrating:
        jcols.append(tt[valid])
    jac = np.column_stack(jcols)
    n, p = int(yv.size), jac.shape[1]
    rss = float(r @ r)
    sigma2 = rss / max(n - p, 1)
    try:
        cov = sigma2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.nan)
    values = np.array([gain, *phi, *lin])
    names = list(cls.parameter_names)
    # canonical order (soptd: τ1 ≥ τ2) for values and covariance
    canon = cls.canonical(phi)
    if not np.array_equal(canon, phi):
        perm = np.arange(p)
        perm[1], perm[2] = 2, 1
        values, cov = values[perm], cov[np.ix_(perm, perm)]
        phi = canon
    on_bound = set()
    tol = 1e-6
    for j, nm in enumerate(cls.nonlinear_names):
        width = hi[j] - lo[j]
        if (phi[j] - lo[j] <= tol * width and lo[j] > 0.0) or hi[j] - phi[j] <= tol * width:
            on_bound.add(nm)
    tq = float(stats.t.ppf(0.975, max(n - p, 1)))
    std: dict[str, float] = {}
    ci: dict[str, tuple[float, float] | None] = {}
    for j, nm in enumerate(names):
        s = float(math.sqrt(cov[j, j])) if cov[j, j] >= 0.0 else math.nan
        if nm in on_bound or not math.isfinite(s):
            std[nm], ci[nm] = math.nan, None
        else:
            std[nm] = s
            ci[nm] = (float(values[j] - tq * s), float(values[j] + tq * s))
    params = {nm: float(val) for nm, val in zip(names, values, strict=True)}
    model = cls.model(gain, phi)
    y_fit = np.column_stack([g, extra]) @ beta
    rmse = math.sqrt(rss / n)
    log_l = n * math.log(max(rss / n, 1e-300))
    return ClassFit(
        model_class=cls.name, model=model, parameters=params, std=std, ci95=ci,
        at_bound=tuple(nm for nm in names if nm in on_bound), rss=rss, rmse=rmse, samples=n,
        n_parameters=p, aic=log_l + 2 * p, bic=log_l + p * math.log(n),
        whiteness=ljung_box(r), y_fit=y_fit, nfev=nfev,
    )


def identify(
    t: Any,
    u: Any,
    y: Any,
    model: str = "auto",
    *,
    valid: Any = None,
    source: str = "",
    notes: Sequence[str] = (),
) -> IdentificationResult:
    """Identify a model class from a sampled record (the library entry point).

    Parameters
    ----------
    t : array_like
        Sample times [s], regular and strictly increasing.
    u : array_like
        Input u_k held over [t_k, t_{k+1}) (e.g. ``cv_applied`` of the historian).
    y : array_like
        Measured output y_k (e.g. ``pv``); NaN allowed where ``valid`` is False.
    model : {"foptd", "soptd", "soptd-complex", "integrating", "auto"}
        The class to fit, or ``auto`` (every class, chosen by BIC).
    valid : array_like of bool, optional
        Samples whose measurement enters the fit (default: all).
    source, notes : optional
        Carried into the result for reports.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ConfigError
        An unknown class, or a record that is too short, not finite, not regular or without
        excitation (one line saying what).

    Examples
    --------
    >>> import numpy as np
    >>> from gluedose.plants import LinearModel
    >>> t = np.arange(3000) * 0.1
    >>> u = np.where(t >= 10.0, 1.0, 0.0)
    >>> y = simulate_model(LinearModel((2.0,), (15.0, 1.0), 4.25), u, 0.1)
    >>> res = identify(t, u, y, "foptd")
    >>> [round(res.parameters[k], 6) for k in ("gain", "tau", "dead_time")]
    [2.0, 15.0, 4.25]
    """
    if model not in MODEL_CHOICES:
        raise ConfigError(f"--model must be one of {list(MODEL_CHOICES)}, got {model!r}")
    ta = np.asarray(t, dtype=np.float64).ravel()
    ua = np.asarray(u, dtype=np.float64).ravel()
    ya = np.asarray(y, dtype=np.float64).ravel()
    vmask = None if valid is None else np.asarray(valid, dtype=bool).ravel()
    ok, dt = check_record(ta, ua, ya, source or "data", vmask)
    names = list(MODEL_CLASSES) if model == "auto" else [model]
    with single_threaded_blas():  # 60k-row dot products: thread hand-off costs more than it saves
        fits = {nm: fit_class(MODEL_CLASSES[nm], ta, ua, ya, ok, dt) for nm in names}
    if model == "auto":
        best = min(fits.values(), key=lambda f: f.bic)
        criterion = "BIC"
    else:
        best = fits[model]
        criterion = "requested"
    return IdentificationResult(best, fits, criterion, ta, ua, ya, ok, dt, float(ua[0]),
                                source, tuple(notes))


def identify_data(data: IdentData, model: str = "auto") -> IdentificationResult:
    """:func:`identify` on a loaded record (:func:`gluedose.identification.load_data`)."""
    return identify(data.t, data.u, data.y, model, valid=data.valid, source=data.source,
                    notes=data.notes)


def simulate_model(model: LinearModel, u: Any, dt: float, u0: float = 0.0,
                   y0: float = 0.0) -> np.ndarray:
    """y_k = y0 + G[u − u0] at the samples, from rest (the fit's model, for tests and data).

    Parameters
    ----------
    model : LinearModel
        G(s)·e^(−θs).
    u : array_like
        Input held over each sample.
    dt : float
        Sample time [s].
    u0, y0 : float
        Operating point.
    """
    plant = discretise(model, dt)
    v = np.asarray(u, dtype=np.float64) - u0
    out = np.empty(v.size)
    zoh_response(plant.params, plant.initial_state(), v, out)
    return out + y0

