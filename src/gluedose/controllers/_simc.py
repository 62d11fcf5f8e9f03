"""SIMC tuning rules with the half rule (Skogestad 2003), computed from the controller's model.

References
----------
.. [S03] S. Skogestad, "Simple analytic rules for model reduction and PID controller tuning",
   Journal of Process Control 13 (2003) 291-309. Half rule §3; PI rule Eq. (18)-(19) (here
   written Kc = τ1/(k(τc + θ)), τI = min(τ1, 4(τc + θ))); series PID for SOPDT Eq. (27)-(28),
   τD = τ2.

Half rule: the largest neglected time constant is split evenly between the effective delay θ
and the smallest retained time constant; every smaller one is added to θ. The default tuning
parameter is τc = θ (the "tight but robust" choice of [S03]).
"""

from __future__ import annotations

from dataclasses import dataclass

from gluedose.errors import ConfigError
from gluedose.plants import LinearModel


@dataclass(frozen=True, slots=True)
class SimcTuning:
    """A SIMC result: series-form gains plus the reduced model they came from.

    Attributes
    ----------
    kc : float
        Proportional gain.
    tau_i : float
        Integral time [s].
    tau_d : float
        Derivative time [s] (series form; 0 for PI).
    gain, tau1, tau2, theta, tau_c : float
        Reduced model k·e^(−θs)/((τ1 s + 1)(τ2 s + 1)) and the closed-loop time constant [s].
    """

    kc: float
    tau_i: float
    tau_d: float
    gain: float
    tau1: float
    tau2: float
    theta: float
    tau_c: float

    def as_dict(self) -> dict[str, float]:
        """Named values for reports."""
        return {
            "Kc": self.kc,
            "tau_i": self.tau_i,
            "tau_d": self.tau_d,
            "model_gain": self.gain,
            "model_tau1": self.tau1,
            "model_tau2": self.tau2,
            "model_theta": self.theta,
            "tau_c": self.tau_c,
        }


def half_rule(model: LinearModel, keep: int) -> tuple[float, tuple[float, ...], float]:
    """Reduce ``model`` to ``keep`` lags plus delay by the half rule [S03, §3].

    Returns
    -------
    gain, lags, theta
        Static gain, retained time constants (largest first) [s], effective delay [s].
    """
    if model.num[:-1] and any(c != 0.0 for c in model.num[:-1]):
        raise ConfigError(f"SIMC half rule needs a model without zeros, got num={list(model.num)}")
    taus = list(model.time_constants())
    k = model.dc_gain
    if not 0 < keep <= len(taus):
        lags = tuple(taus)
        return k, lags + (0.0,) * (keep - len(lags)), model.dead_time
    kept = taus[:keep]
    theta = model.dead_time
    rest = taus[keep:]
    if rest:
        kept[-1] += rest[0] / 2.0
        theta += rest[0] / 2.0 + sum(rest[1:])
    return k, tuple(kept), theta


def _gains(k: float, tau1: float, theta: float, tau_c: float | None) -> tuple[float, float, float]:
    tc = theta if tau_c is None else tau_c
    if not tc + theta > 0:
        raise ConfigError(
            "SIMC with tau_c = theta needs an effective delay > 0; give tau_c explicitly"
        )
    if not k > 0:
        raise ConfigError(f"SIMC needs a positive static gain, got {k!r}")
    kc = tau1 / (k * (tc + theta))
    tau_i = min(tau1, 4.0 * (tc + theta))
    return kc, tau_i, tc


def simc_pi(model: LinearModel, tau_c: float | None = None) -> SimcTuning:
    """SIMC PI for the model reduced to first order plus delay (half rule)."""
    k, (tau1,), theta = half_rule(model, 1)
    kc, tau_i, tc = _gains(k, tau1, theta, tau_c)
    return SimcTuning(kc, tau_i, 0.0, k, tau1, 0.0, theta, tc)


def simc_pid(model: LinearModel, tau_c: float | None = None) -> SimcTuning:
    """SIMC series PID for the model reduced to second order plus delay (τD = τ2)."""
    k, (tau1, tau2), theta = half_rule(model, 2)
    kc, tau_i, tc = _gains(k, tau1, theta, tau_c)
    return SimcTuning(kc, tau_i, tau2, k, tau1, tau2, theta, tc)


def simc_smith_pi(model: LinearModel, tau_c: float | None = None) -> SimcTuning:
    """SIMC PI for the *delay-free* part, as used inside a Smith predictor."""
    return simc_pi(model.without_delay(), tau_c)
