"""SIMC tuning rules for every model class of the paper's Eqs. (1)–(3) (Skogestad 2003).

References
----------
.. [S03] S. Skogestad, "Simple analytic rules for model reduction and PID controller tuning",
   Journal of Process Control 13 (2003) 291-309. Half rule §3; the SIMC settings of Table 1
   (series-form PID c(s) = Kc·(τI s + 1)/(τI s)·(τD s + 1)); the oscillating second-order
   process in the ideal form (§4, "second-order oscillating process").

Symbols
-------
=========  =====================================================================================
k          static gain of the reduced model; k' = velocity gain of an integrating process
           (k'/s·…), k'' that of a double-integrating one (k''/s²·…)
τ1, τ2     retained time constants [s] (τ2 becomes τD of the series PID)
τ0, ζ      oscillating pair τ0²s² + 2ζτ0 s + 1 (ωn = 1/τ0, 0 < ζ < 1)
θ          effective delay [s]: the dead time plus what the half rule moves into it
τc         desired closed-loop time constant [s]; default τc = θ ("tight control", [S03] §4)
=========  =====================================================================================

The rules, by the class of the controller's model (:meth:`LinearModel.structure`):

=====================  =================================================  =====================
class                  PI                                                  PID
=====================  =================================================  =====================
real lags (FOPTD,      half rule to one lag; Kc = τ1/(k(τc+θ)),            half rule to two lags;
SOPTD, higher order)   τI = min(τ1, 4(τc+θ))          [S03, Table 1]      same Kc, τI; τD = τ2
integrating            half rule with the integrator as τ1 → ∞ (the        τD = τ2 (largest lag);
(k'/s·Π 1/(τ_i s+1))   largest lag goes half into θ); Kc = 1/(k'(τc+θ)),   Kc, τI as PI
                       τI = 4(τc+θ)                   [S03, Table 1]
double integrating     refused: a PI cannot stabilise k''e^(−θs)/s²        Kc = 1/(4k''(τc+θ)²),
(k''/s²)                                                                   τI = τD = 4(τc+θ)
                                                                          [S03, Table 1]
oscillating SOPTD      the ideal-form rule without its D (τI = 2ζτ0,        ideal form: Kc =
(τ0²s²+2ζτ0 s+1,       Kc = 2ζτ0/(k(τc+θ))), τc raised so that the          2ζτ0/(k(τc+θ)),
ζ < 1)                 uncancelled resonance has a gain margin of 2        τI = 2ζτ0,
                       (:func:`oscillating_pi_tau_c`; ours)                τD = τ0/(2ζ)  [S03, §4]
=====================  =================================================  =====================

Notes on the rules:

* The oscillating rule of [S03] is an *ideal* (parallel-ISA) PID, Kc(1 + 1/(τI s) + τD s): its
  numerator τIτD s² + τI s + 1 = τ0²s² + 2ζτ0 s + 1 cancels the complex poles, which a series
  PID (real zeros only) cannot do. ``form`` says which form a tuning is in; the PID kind
  converts either to its parallel gains.
* Real lags next to an oscillating pair are added to θ in full, and further pairs add their
  first moment 2ζτ0 (a lag τ ≈ delay τ, [S03] §3 "simple" approximation): the dominant pair is
  the one kept.
* When the effective delay is zero (no dead time, nothing moved into θ) the default τc = θ = 0
  is meaningless; the default is then τc = the model's dominant time constant (the closed loop
  as fast as the open loop, "λ = T" of λ-tuning); an integrating model without lag or delay has
  no time scale and needs ``tau_c``.
* Smith predictor (:func:`simc_smith_pi`): the PI is designed on the delay-free part G0. When G0
  has no effective delay (FOPTD, pure integrator) the default is τc = the model's dead time τ:
  the nominal response is then e^(−τs)/(τs + 1), the speed pi-simc asks with τc = θ, without
  the delay's phase lag inside the loop, and a dead-time error δτ stays harmless while
  |δτ| < τc (the loop T0 = 1/(τc s + 1) against the multiplicative error e^(−δτ s) − 1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from gluedose.errors import ConfigError
from gluedose.plants import LinearModel, ModelStructure

#: Gain margin that :func:`oscillating_pi_tau_c` keeps against the resonance of an oscillating
#: pair that a PI cannot cancel.
OSCILLATING_PI_GAIN_MARGIN = 2.0


@dataclass(frozen=True, slots=True)
class SimcTuning:
    """A SIMC result: the PID gains plus the reduced model they came from.

    Attributes
    ----------
    kc : float
        Proportional gain.
    tau_i : float
        Integral time [s].
    tau_d : float
        Derivative time [s] (0 for PI).
    gain, tau1, tau2, theta, tau_c : float
        Reduced model k·e^(−θs)/((τ1 s + 1)(τ2 s + 1)) and the closed-loop time constant [s].
        For an integrating process ``gain`` is k' (k'' for a double integrator) and
        ``tau1`` = inf; for an oscillating one τ1 = τ2 = 0 and ``tau0``/``zeta`` are set.
    form : str
        ``"series"`` (Kc(τI s+1)(τD s+1)/(τI s)) or ``"ideal"`` (Kc(1 + 1/(τI s) + τD s)).
    process : str
        Class of the reduced model the rule was applied to (``ModelStructure.model_class``).
    rule : str
        The rule used, in words, with its reference.
    tau0, zeta : float
        The oscillating pair of the ``soptd-complex`` rules (0 otherwise).
    """

    kc: float
    tau_i: float
    tau_d: float
    gain: float
    tau1: float
    tau2: float
    theta: float
    tau_c: float
    form: str = "series"
    process: str = "soptd"
    rule: str = "SIMC [S03, Table 1]"
    tau0: float = 0.0
    zeta: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """Named values for reports."""
        out: dict[str, Any] = {"Kc": self.kc, "tau_i": self.tau_i, "tau_d": self.tau_d}
        if self.process == "soptd-complex":
            out.update(model_gain=self.gain, model_tau0=self.tau0, model_zeta=self.zeta)
        elif self.process in ("integrating", "double-integrating"):
            out.update(model_gain=self.gain, model_tau2=self.tau2)
        else:
            out.update(model_gain=self.gain, model_tau1=self.tau1, model_tau2=self.tau2)
        out.update(
            model_theta=self.theta,
            tau_c=self.tau_c,
            process=self.process,
            pid_form=self.form,
            rule=self.rule,
        )
        return out


def half_rule(model: LinearModel, keep: int) -> tuple[float, tuple[float, ...], float]:
    """Reduce ``model`` to ``keep`` lags plus delay by the half rule [S03, §3].

    Returns
    -------
    gain, lags, theta
        Static gain, retained time constants (largest first) [s], effective delay [s].

    Raises
    ------
    ConfigError
        If the model has zeros or a pole that is not real and stable (the message names the
        model's class).
    """
    if model.num[:-1] and any(c != 0.0 for c in model.num[:-1]):
        raise ConfigError(f"SIMC half rule needs a model without zeros, got num={list(model.num)}")
    taus = list(model.time_constants())
    k = model.dc_gain
    if not 0 < keep <= len(taus):
        lags = tuple(taus)
        return k, lags + (0.0,) * (keep - len(lags)), model.dead_time
    kept, theta = split_lags(taus, keep, model.dead_time)
    return k, tuple(kept), theta


def split_lags(taus: Sequence[float], keep: int, theta: float) -> tuple[list[float], float]:
    """The half rule itself [S03, §3]: keep the ``keep`` largest of ``taus`` (largest first).

    The largest neglected lag goes half into the smallest kept one and half into the delay
    ``theta``, every smaller one in full into the delay. ``keep = 0``: the kept lag is an
    integrator's infinite one, so its half vanishes there. Returns (kept lags, delay) [s].
    """
    kept, rest = list(taus[:keep]), taus[keep:]
    if rest:
        if kept:
            kept[-1] += rest[0] / 2.0
        theta += rest[0] / 2.0 + sum(rest[1:])
    return kept, theta


def _gains(k: float, tau1: float, theta: float, tau_c: float | None) -> tuple[float, float, float]:
    # [S03, Table 1], first/second order:  Kc = τ1/(k(τc + θ)),  τI = min(τ1, 4(τc + θ))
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


def _structure(model: LinearModel, kind: str) -> ModelStructure:
    st = model.structure()
    if st.has_zeros:
        raise ConfigError(
            f"{kind}: SIMC rules need a model without zeros, got num={list(model.num)}"
        )
    if st.unstable:
        raise ConfigError(f"{kind}: SIMC has no rule for {st.describe()}")
    if not st.gain > 0:
        raise ConfigError(f"{kind}: SIMC needs a positive gain, got {st.gain:.4g} for "
                          f"{st.describe()}")
    return st


def dominant_time_constant(st: ModelStructure) -> float:
    """The slowest time constant of the stable part [s]: a lag τ or a pair's envelope τ0/ζ.

    0 when there is none (pure integrators).
    """
    cands = list(st.lags) + [tau0 / zeta for tau0, zeta in st.oscillations]
    return max(cands, default=0.0)


def _default_tau_c(theta: float, st: ModelStructure, kind: str) -> float:
    """τc = θ, or the dominant time constant when the effective delay is zero (module notes)."""
    if theta > 0.0:
        return theta
    t_dom = dominant_time_constant(st)
    if t_dom > 0.0:
        return t_dom
    raise ConfigError(
        f"{kind}: the model is {st.describe()}, with no lag and no dead time there is no time "
        "scale for the closed loop; give tau_c"
    )


def _real_lags(
    model: LinearModel, st: ModelStructure, form: str, tau_c: float | None, kind: str
) -> SimcTuning:
    # [S03, Table 1] first order (PI) / second order (PID, τD = τ2), after the half rule
    keep = 1 if form == "PI" else 2
    k, lags, theta = half_rule(model, keep)
    tau1 = lags[0]
    tau2 = lags[1] if keep == 2 else 0.0
    if tau_c is None and not theta > 0.0:
        tau_c = _default_tau_c(theta, st, kind)
    kc, tau_i, tc = _gains(k, tau1, theta, tau_c)
    reduced = "foptd" if tau2 == 0.0 else "soptd"
    return SimcTuning(kc, tau_i, tau2, k, tau1, tau2, theta, tc, "series", reduced,
                      "SIMC first/second order [S03, Table 1], half rule [S03, §3]")


def _integrating(st: ModelStructure, form: str, tau_c: float | None, kind: str) -> SimcTuning:
    # Integrator = the retained τ1 → ∞ of the half rule [S03, §3]: the largest neglected lag
    # goes half into θ (half into the infinite τ1, where it vanishes), the others in full.
    # PID keeps the largest lag as τ2 (the next one is split between τ2 and θ).
    kept, theta = split_lags(st.lags, 1 if form == "PID" else 0, st.dead_time)
    tau2 = kept[0] if kept else 0.0
    tc = _default_tau_c(theta, st, kind) if tau_c is None else tau_c
    kp = st.gain
    # [S03, Table 1], integrating (with lag):  Kc = 1/(k'(τc + θ)),  τI = 4(τc + θ),  τD = τ2
    kc = 1.0 / (kp * (tc + theta))
    tau_i = 4.0 * (tc + theta)
    return SimcTuning(kc, tau_i, tau2, kp, math.inf, tau2, theta, tc, "series", "integrating",
                      "SIMC integrating process (with lag) [S03, Table 1], half rule [S03, §3]")


def _double_integrating(st: ModelStructure, tau_c: float | None, kind: str) -> SimcTuning:
    theta = st.dead_time
    tc = _default_tau_c(theta, st, kind) if tau_c is None else tau_c
    kpp = st.gain
    # [S03, Table 1], double integrating:  Kc = 1/(4 k''(τc + θ)²),  τI = τD = 4(τc + θ)
    kc = 1.0 / (4.0 * kpp * (tc + theta) ** 2)
    tau_i = 4.0 * (tc + theta)
    return SimcTuning(kc, tau_i, tau_i, kpp, math.inf, 0.0, theta, tc, "series",
                      "double-integrating", "SIMC double integrating process [S03, Table 1]")


def _oscillating_theta(st: ModelStructure) -> tuple[float, float, float]:
    """(τ0, ζ, θ) of the dominant pair, other lags and pairs moved into θ (module notes)."""
    (tau0, zeta), *others = st.oscillations
    theta = st.dead_time + sum(st.lags) + sum(2.0 * z * t for t, z in others)
    return tau0, zeta, theta


def oscillating_pi_tau_c(tau0: float, zeta: float, theta: float) -> float:
    """Smallest τc with which a PI leaves the resonance of τ0²s²+2ζτ0 s+1 a gain margin of 2.

    The PI is the ideal-form rule of [S03] without its D: τI = 2ζτ0, Kc = 2ζτ0/(k(τc+θ)). It
    cancels the pair's first-order part only; the loop is

        L(s) = R(s)·e^(−θs)/((τc + θ)s),   R(s) = (2ζτ0 s + 1)/(τ0²s² + 2ζτ0 s + 1)

    and |R(jω)| peaks at ω̂ = x̂/τ0 with x̂² = (√(1 + 8ζ²) − 1)/(4ζ²) (dR/dω = 0). Asking
    |L(jω̂)| = 1/GM with GM = :data:`OSCILLATING_PI_GAIN_MARGIN` gives

        τc = GM·|R(jω̂)|/ω̂ − θ,

    floored at θ (the SIMC choice, which then already keeps the margin).
    """
    a = 4.0 * zeta * zeta
    x2 = (math.sqrt(1.0 + 2.0 * a) - 1.0) / a
    r_peak = math.sqrt((1.0 + a * x2) / ((1.0 - x2) ** 2 + a * x2))
    w_peak = math.sqrt(x2) / tau0
    return max(theta, OSCILLATING_PI_GAIN_MARGIN * r_peak / w_peak - theta)


def _oscillating(st: ModelStructure, form: str, tau_c: float | None, kind: str) -> SimcTuning:
    tau0, zeta, theta = _oscillating_theta(st)
    k = st.gain
    if form == "PI":
        tc = oscillating_pi_tau_c(tau0, zeta, theta) if tau_c is None else tau_c
        tau_d, rule = 0.0, ("ideal-form rule of the oscillating process [S03, §4] without D, "
                            f"τc for a gain margin {OSCILLATING_PI_GAIN_MARGIN:g} at the resonance")
    else:
        tc = _default_tau_c(theta, st, kind) if tau_c is None else tau_c
        # [S03, §4], oscillating process, ideal form:  τD = τ0/(2ζ)
        tau_d, rule = tau0 / (2.0 * zeta), "SIMC oscillating process, ideal-form PID [S03, §4]"
    if not tc + theta > 0.0:
        raise ConfigError(f"{kind}: tau_c + theta must be > 0, got tau_c = {tc!r}")
    # [S03, §4]:  Kc = 2ζτ0/(k(τc + θ)),  τI = 2ζτ0
    kc = 2.0 * zeta * tau0 / (k * (tc + theta))
    tau_i = 2.0 * zeta * tau0
    return SimcTuning(kc, tau_i, tau_d, k, 0.0, 0.0, theta, tc, "ideal", "soptd-complex", rule,
                      tau0, zeta)


def simc_tuning(
    model: LinearModel, form: str = "PI", tau_c: float | None = None, *, kind: str = "SIMC"
) -> SimcTuning:
    """SIMC PI or PID for ``model``, by its class (rules in the module docstring).

    Parameters
    ----------
    model : LinearModel
        The controller's model, without zeros.
    form : {"PI", "PID"}
        Controller structure.
    tau_c : float, optional
        Closed-loop time constant [s]; default by the rule of the class.
    kind : str
        Who asks (for messages).

    Returns
    -------
    SimcTuning

    Raises
    ------
    ConfigError
        A class the structure cannot serve, in one line naming it: unstable poles, a PI on a
        double integrator, zeros, more than two integrators or an integrator together with an
        oscillating pair.

    Examples
    --------
    >>> t = simc_tuning(LinearModel((0.05,), (10.0, 1.0, 0.0), 3.0), "PID")
    >>> round(t.kc, 3), t.tau_i, t.tau_d
    (3.333, 24.0, 10.0)
    """
    if form not in ("PI", "PID"):
        raise ConfigError(f"SIMC form must be 'PI' or 'PID', got {form!r}")
    st = _structure(model, kind)
    if st.integrators == 0 and not st.oscillations:
        return _real_lags(model, st, form, tau_c, kind)
    if st.integrators == 1 and not st.oscillations:
        return _integrating(st, form, tau_c, kind)
    if st.integrators == 2 and not st.oscillations and not st.lags:
        if form == "PI":
            raise ConfigError(
                f"{kind}: a PI cannot stabilise a double-integrating process ({st.describe()});"
                " use pid-simc"
            )
        return _double_integrating(st, tau_c, kind)
    if st.integrators == 0:
        return _oscillating(st, form, tau_c, kind)
    raise ConfigError(f"{kind}: SIMC has no rule for {st.describe()}")


def simc_pi(model: LinearModel, tau_c: float | None = None) -> SimcTuning:
    """SIMC PI for the model's class (real lags: reduced to first order by the half rule)."""
    return simc_tuning(model, "PI", tau_c, kind="pi-simc")


def simc_pid(model: LinearModel, tau_c: float | None = None) -> SimcTuning:
    """SIMC PID for the model's class (real lags: series PID for two lags, τD = τ2)."""
    return simc_tuning(model, "PID", tau_c, kind="pid-simc")


def effective_delay(model: LinearModel, form: str = "PI", *, kind: str = "SIMC") -> float:
    """θ of the reduction the SIMC rule of ``form`` applies to ``model`` [s]."""
    return simc_tuning(model, form, 1.0, kind=kind).theta


def simc_smith_pi(model: LinearModel, tau_c: float | None = None) -> SimcTuning:
    """SIMC PI for the *delay-free* part, as used inside a Smith predictor.

    Default τc: the effective delay of the delay-free part by the half rule (the lags it
    neglects), or, when that is zero, the model's dead time (module notes).
    """
    free = model.without_delay()
    if tau_c is None and model.dead_time > 0.0 and not effective_delay(free, kind="smith-pi") > 0:
        st = free.structure()
        if st.oscillations and not st.integrators:
            tau0, zeta, theta = _oscillating_theta(st)
            tau_c = max(model.dead_time, oscillating_pi_tau_c(tau0, zeta, theta))
        else:
            tau_c = model.dead_time
    return simc_tuning(free, "PI", tau_c, kind="smith-pi")
