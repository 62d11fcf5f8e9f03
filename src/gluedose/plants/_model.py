"""Linear plant models G(s) = num(s)/den(s) · e^(−τs).

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, Eq. (4)-(6).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gluedose._validation import finite_param, nonnegative_param
from gluedose.errors import ConfigError

#: Eq. (4) of [P]: G(s) = 0.01578/(s² + 0.276 s + 0.01578) · e^(−3.73 s).
PAPER_NUM: tuple[float, ...] = (0.01578,)
PAPER_DEN: tuple[float, ...] = (1.0, 0.276, 0.01578)
PAPER_DEAD_TIME = 3.73

#: Eq. (6) of [P] as printed (rounded): a(x) = −0.544 x3 − 0.09 x2 − 0.004 x1, b = 0.004.
#: Listed as [a2, a1, a0] of s³ + a2 s² + a1 s + a0.
PAPER_PRINTED_A: tuple[float, float, float] = (0.544, 0.09, 0.004)
PAPER_PRINTED_B = 0.004


def _coefficients(name: str, values: object) -> tuple[float, ...]:
    if not isinstance(values, list | tuple | np.ndarray) or len(values) == 0:
        raise ConfigError(f"{name} must be a non-empty list of numbers, got {values!r}")
    return tuple(finite_param(f"{name}[{i}]", v) for i, v in enumerate(values))


@dataclass(frozen=True, slots=True)
class LinearModel:
    """A strictly proper rational transfer function with a dead time.

    Parameters
    ----------
    num, den : sequence of float
        Numerator and denominator coefficients in descending powers of s.
    dead_time : float
        Pure delay τ [s], >= 0.
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    dead_time: float = 0.0
    _trimmed: tuple[tuple[float, ...], tuple[float, ...]] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        num = _coefficients("num", self.num)
        den = _coefficients("den", self.den)
        nonnegative_param("dead_time", self.dead_time)
        while len(num) > 1 and num[0] == 0.0:
            num = num[1:]
        while len(den) > 1 and den[0] == 0.0:
            den = den[1:]
        if den[0] == 0.0:
            raise ConfigError(f"den must have a non-zero coefficient, got {list(self.den)!r}")
        if len(num) >= len(den):
            raise ConfigError(
                f"the plant must be strictly proper (deg num < deg den), got num={list(num)!r}, "
                f"den={list(den)!r}"
            )
        if all(c == 0.0 for c in num):
            raise ConfigError(f"num must not be all zero, got {list(self.num)!r}")
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)
        object.__setattr__(self, "dead_time", float(self.dead_time))
        object.__setattr__(self, "_trimmed", (num, den))

    @property
    def order(self) -> int:
        """Order n of the denominator."""
        return len(self.den) - 1

    @property
    def dc_gain(self) -> float:
        """Static gain G(0)."""
        if self.den[-1] == 0.0:
            return float("inf")
        return float(self.num[-1] / self.den[-1])

    @property
    def poles(self) -> np.ndarray:
        """Roots of the denominator."""
        return np.roots(self.den)

    def time_constants(self) -> tuple[float, ...]:
        """Time constants −1/p [s] of the real stable poles, largest first.

        Raises
        ------
        ConfigError
            If a pole is complex, zero or unstable (rules that need real lags); the message
            names the model's class (:meth:`structure`) and the pole.
        """
        taus = []
        for p in self.poles:
            if not is_real_pole(complex(p)) or not p.real < 0:
                raise ConfigError(
                    f"this rule needs real stable poles; the model is {self.structure().describe()}"
                )
            taus.append(float(-1.0 / p.real))
        return tuple(sorted(taus, reverse=True))

    @property
    def dominant_time(self) -> float:
        """1/|p| of the slowest non-zero pole [s]; the dead time (at least 1 s) if there is none.

        The pace of the process: the fade time of a bumpless transfer
        (:attr:`~gluedose.controllers.DesignContext.bumpless_time`), τ1 of kind ``improved``.
        """
        mags = [abs(complex(p)) for p in self.poles if abs(complex(p)) > 1e-12]
        return 1.0 / min(mags) if mags else max(self.dead_time, 1.0)

    def structure(self) -> ModelStructure:
        """The model factored into gain, integrators, real lags and oscillating pairs.

        See :class:`ModelStructure`; the class names are those of docs/design.md (model classes).
        """
        return model_structure(self)

    @property
    def companion(self) -> tuple[float, ...]:
        """Monic denominator coefficients [a_{n−1}, …, a_0] of sⁿ + a_{n−1}sⁿ⁻¹ + … + a_0."""
        return tuple(c / self.den[0] for c in self.den[1:])

    @property
    def b(self) -> float:
        """High-frequency gain b of Eq. (1)/(6): num's constant term over den's leading one.

        Defined for models without zeros (num of degree 0), as in [P]; otherwise the ratio of the
        leading coefficients, the gain of the highest derivative.
        """
        return self.num[0] / self.den[0]

    def without_delay(self) -> LinearModel:
        """The delay-free part G0(s)."""
        return LinearModel(self.num, self.den, 0.0)

    def with_first_order_delay(self) -> LinearModel:
        """Eq. (5) of [P]: e^(−τs) replaced by 1/(τs + 1); the dead time becomes zero."""
        if self.dead_time == 0.0:
            return self
        den = tuple(float(c) for c in np.polymul(self.den, [self.dead_time, 1.0]))
        return LinearModel(self.num, den, 0.0)


#: Size of an imaginary part, relative to max(1, |p|), below which a pole counts as real:
#: np.roots spreads a repeated real root by ≈ eps^(1/m) (≈ √eps for a double one, ≈ 6e-6 for
#: a triple one).
REAL_POLE_TOLERANCE = 1e-4


def is_real_pole(p: complex) -> bool:
    """Whether ``p`` counts as a real pole (:data:`REAL_POLE_TOLERANCE`); the one rule of every
    model class."""
    return abs(p.imag) <= REAL_POLE_TOLERANCE * max(1.0, abs(p))


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _fmt_pole(p: complex) -> str:
    if p.imag == 0.0:
        return _fmt(p.real)
    return f"{_fmt(p.real)} ± {_fmt(abs(p.imag))}j"


@dataclass(frozen=True, slots=True)
class ModelStructure:
    """A model factored as the paper's Eqs. (1)–(3) write their classes.

    G(s) = num(s) / (s^m · Π(τ_i s + 1) · Π(τ0_j² s² + 2 ζ_j τ0_j s + 1) · c) · e^(−θs): the
    ``m`` integrators, the real lags τ_i, the oscillating pairs (τ0_j = 1/ωn_j, 0 < ζ_j < 1),
    and ``gain`` = num(0)/c, the static gain k for m = 0, the velocity gain k' of an
    integrating process (m = 1), k'' for m = 2.

    Attributes
    ----------
    gain : float
        k, k' or k'' as above (num's constant term over the constant of the non-integrating
        denominator part).
    integrators : int
        Poles at s = 0 (trailing zero coefficients of den).
    lags : tuple of float
        Time constants τ_i = −1/p of the real stable poles [s], largest first.
    oscillations : tuple of (float, float)
        (τ0, ζ) of each stable complex pair, largest τ0 first.
    unstable : tuple of complex
        Poles with a positive real part (or on the imaginary axis, other than s = 0).
    dead_time : float
        θ [s].
    has_zeros : bool
        Whether num has a non-constant term.
    """

    gain: float
    integrators: int
    lags: tuple[float, ...]
    oscillations: tuple[tuple[float, float], ...]
    unstable: tuple[complex, ...]
    dead_time: float
    has_zeros: bool

    @property
    def order(self) -> int:
        """Order of the denominator."""
        return self.integrators + len(self.lags) + 2 * len(self.oscillations) + len(
            self.unstable
        )

    @property
    def model_class(self) -> str:
        """Class name: ``foptd``, ``soptd``, ``soptd-complex``, ``integrating``,
        ``double-integrating``, ``higher-order`` or ``unstable``.

        ``integrating`` is k'/(s·Π(τ_i s + 1))·e^(−θs) with any number of real lags (Eq. (3) of
        the paper: a0 = 0); ``soptd`` has two real lags, ``soptd-complex`` one oscillating pair.
        """
        if self.unstable:
            return "unstable"
        lags, pairs, m = len(self.lags), len(self.oscillations), self.integrators
        if m == 0 and pairs == 0:
            return {1: "foptd", 2: "soptd"}.get(lags, "higher-order")
        if m == 0 and pairs == 1 and lags == 0:
            return "soptd-complex"
        if m == 1 and pairs == 0:
            return "integrating"
        if m == 2 and pairs == 0 and lags == 0:
            return "double-integrating"
        return "higher-order"

    def describe(self) -> str:
        """One line naming the class and its dynamics, for messages."""
        th = f"dead time {_fmt(self.dead_time)} s"
        lags = ", ".join(f"{_fmt(t)} s" for t in self.lags)
        if self.unstable:
            poles = ", ".join(f"s = {_fmt_pole(p)}" for p in self.unstable)
            return f"an unstable process (pole {poles})"
        parts = []
        if self.integrators:
            parts.append({1: "integrating", 2: "double integrating"}.get(
                self.integrators, f"{self.integrators}-fold integrating"))
        if self.lags:
            parts.append(f"lag{'s' if len(self.lags) > 1 else ''} {lags}")
        for tau0, zeta in self.oscillations:
            parts.append(f"complex poles ζ = {_fmt(zeta)}, ωn = {_fmt(1.0 / tau0)} rad/s")
        names = {
            "foptd": "first order plus dead time (FOPTD)",
            "soptd": "second order plus dead time with real poles (SOPTD)",
            "soptd-complex": "second order plus dead time with complex poles (oscillating SOPTD)",
            "integrating": "integrating plus dead time",
            "double-integrating": "double integrating plus dead time",
            "higher-order": f"order {self.order}",
        }
        return f"{names[self.model_class]}: {', '.join(parts)}, {th}"


def model_structure(model: LinearModel) -> ModelStructure:
    """Factor ``model`` into a :class:`ModelStructure` (poles from np.roots)."""
    den = list(model.den)
    m = 0
    while len(den) > 1 and den[-1] == 0.0:
        den.pop()
        m += 1
    lags: list[float] = []
    pairs: list[tuple[float, float]] = []
    unstable: list[complex] = []
    roots = np.roots(den) if len(den) > 1 else np.zeros(0, dtype=complex)
    seen_conjugate: list[complex] = []
    for p in (complex(r) for r in roots):
        if is_real_pole(p):
            p = complex(p.real, 0.0)
        if p.imag < 0.0:
            seen_conjugate.append(p)
            continue
        if not p.real < 0.0:
            unstable.append(p)
        elif p.imag == 0.0:
            lags.append(-1.0 / p.real)
        else:
            wn = abs(p)
            pairs.append((1.0 / wn, -p.real / wn))
    for p in seen_conjugate:
        if not p.real < 0.0:
            unstable.append(p)
    gain = model.num[-1] / den[-1]
    return ModelStructure(
        gain=float(gain),
        integrators=m,
        lags=tuple(sorted(lags, reverse=True)),
        oscillations=tuple(sorted(pairs, reverse=True)),
        unstable=tuple(unstable),
        dead_time=model.dead_time,
        has_zeros=len(model.num) > 1,
    )


def paper_plant() -> LinearModel:
    """Eq. (4) of [P], the true plant with its exact dead time."""
    return LinearModel(PAPER_NUM, PAPER_DEN, PAPER_DEAD_TIME)


def total_disturbance(
    x: np.ndarray,
    v: np.ndarray,
    true_a: tuple[float, ...],
    true_b: float,
    model_a: tuple[float, ...],
    model_b: float,
    u: np.ndarray,
) -> np.ndarray:
    """The total disturbance f of Eq. (6) of [P] that a controller with a model (a, b) faces.

    Eq. (6): ẋ3 = a(x) + b·u + f, a(x) = −a2 x3 − a1 x2 − a0 x1. The true third-order plant
    moves as ẋ3 = −ā·x + b̄·v with v = u_applied + d (input-equivalent disturbance), so

        f = (−ā·x + b̄·v) − (−a·x + b·u)

    Parameters
    ----------
    x : numpy.ndarray
        Phase variables [x1, x2, x3] = [y, ẏ, ÿ] per sample (rows), e.g. from
        :func:`~gluedose.plants.phase_variables`.
    v : numpy.ndarray
        Plant input u_applied + d per sample.
    true_a, true_b : the plant's monic coefficients [a2, a1, a0] and gain b̄.
    model_a, model_b : the controller's a(·) and b (the printed 0.544, 0.09, 0.004 and 0.004).
    u : numpy.ndarray
        The applied input u the controller believes drives the plant.
    """
    xs = np.asarray(x)[:, ::-1]  # [x3, x2, x1] against [a2, a1, a0]
    true_rate = -xs @ np.asarray(true_a) + true_b * np.asarray(v)
    model_rate = -xs @ np.asarray(model_a) + model_b * np.asarray(u)
    return np.asarray(true_rate - model_rate)
