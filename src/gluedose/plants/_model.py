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
            If a pole is complex, zero or unstable (SIMC-type rules need real lags).
        """
        taus = []
        for p in self.poles:
            if abs(p.imag) > 1e-9 * max(1.0, abs(p.real)) or not p.real < 0:
                raise ConfigError(
                    f"the model needs real stable poles for this rule, got pole {p!r}"
                )
            taus.append(float(-1.0 / p.real))
        return tuple(sorted(taus, reverse=True))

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
