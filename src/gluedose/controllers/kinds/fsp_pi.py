"""Kind ``fsp-pi``: the filtered Smith predictor of Normey-Rico & Camacho with a PI.

References
----------
.. [NC07] J. E. Normey-Rico, E. F. Camacho, *Control of Dead-time Processes*, Springer 2007,
   ch. 5 (the filtered Smith predictor, FSP): §5.3 structure and tuning for stable plants.
.. [NBC97] J. E. Normey-Rico, C. Bordons, E. F. Camacho, "Improving the robustness of
   dead-time compensating PI controllers", Control Engineering Practice 5 (1997) 801-810.
.. [S03] S. Skogestad, J. Process Control 13 (2003) 291-309 (half rule, SIMC).

Structure [NC07 §5.3] (G = G0·e^(−Ls) the controller's model, all parts driven by the
*applied* input so saturation cannot desynchronise them from the plant)::

    ŷp = G0·u + F_r·(y − G0·e^(−Ls)·u)          prediction of y one dead time ahead
    u  = C·(r_f − ŷp),  C = Kc(1 + 1/(T_i s))    primary PI, back-calculation anti-windup
    F_r(s) = (1 + β s)/(1 + T_f s)²              robustness / disturbance filter, F_r(0) = 1
    r_f: first-order setpoint filter T_r (0: none)

Tuning rules (from the model; all reported in ``parameters``):

* Primary PI on the delay-free part G0 reduced to first order by the half rule [S03]
  (gain K, lag T, effective delay θ0): T_i = T (the PI zero cancels the lag [NC07 §5.3]),
  Kc = T/(K·T_0) for the nominal set-point response e^(−Ls)/(1 + T_0 s); T_0 = 2·θ0 (SIMC's
  τc + θ0 with τc = θ0, so the primary PI is exactly smith-pi's and the comparison isolates the
  filter), at least L/2 (a delay-free G0 has θ0 = 0). ``t0_scale`` multiplies T_0.
* Filter time T_f = L/2 by default (``tf_scale`` multiplies it): the low-pass of the
  prediction error that buys robustness to delay and gain errors [NC07 §5.3, NBC97].
* β cancels the slowest model pole p1 = −1/τ1 in the disturbance response: the prediction
  error loop 1 − F_r(s)·e^(−Ls) must vanish at s = p1 [NC07 §5.3]:

      F_r(−1/τ1) = e^(−L/τ1)  ⇔  β = τ1·[1 − (1 − T_f/τ1)²·e^(−L/τ1)]

  so a load disturbance is rejected at the closed-loop pace, not with the open-loop lag τ1.

The filter is the exact ZOH-sampled F_r (the plant kernels of :mod:`gluedose.plants`); being
strictly proper, it sees the prediction error up to the previous sample (one sample, 10 ms at
plant scale, against T_f ≈ 1.9 s).

Bumpless: as in :mod:`~gluedose.controllers.kinds.pid` — with the manual flag the integral
tracks (I = u_a − Kc·e) and the setpoint filter follows the prediction (r_f = ŷp).

Models it cannot design from: those without a real stable dominant pole (complex poles:
``soptd-complex``; integrating: ``integrating``), which this filter rule needs; the builder
raises one line naming the class.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from gluedose._kernel import kernel
from gluedose.controllers._pi import pi_back_calculation, pi_output
from gluedose.controllers._protocol import (
    X_COMMON,
    X_MANUAL,
    X_U_APPLIED,
    ControllerSpec,
    SignalDecoder,
)
from gluedose.controllers._registry import DesignContext, ParamReader, register_kind
from gluedose.controllers._simc import half_rule
from gluedose.errors import ConfigError
from gluedose.plants import LinearModel, discretise, plant_advance, plant_hold, plant_output

# p: kc, ki, tt, dt, tr, then three model blocks (positions in q)
FS_KC, FS_KI, FS_TT, FS_DT, FS_TR = range(5)
FS_HEADER = 5
# q: delay-free model (0), delayed model (d), filter (f) blocks in p and x; the filter's
# steady state per unit input (u) in p
Q_P0, Q_PD, Q_PF, Q_PU, Q_PEND, Q_X0, Q_XD, Q_XF, Q_XEND = range(9)
X_I, X_STARTED, X_RF, X_EP = X_COMMON, X_COMMON + 1, X_COMMON + 2, X_COMMON + 3
FS_SLOTS = X_COMMON + 4


@kernel
def fsp_pi_update(p: np.ndarray, q: np.ndarray, x: np.ndarray, y: float, r: float) -> float:
    """One sample of the filtered Smith predictor with PI [NC07 §5.3].

    Equations (ua, uc: applied/computed u of the previous sample, ep the prediction error)::

        models advance with ua;  filter advances with ep_{k−1}
        ep_k = y_k − ŷτ_k;   ŷp_k = ŷ0_k + F_r-output_k
        I_k  = I_k + (h/Tt)(ua − uc)                     (auto)
        r_f  = ŷp_k (first sample, manual)  else  r_f + h/(T_r + h)(r_k − r_f)
        e_k  = r_f − ŷp_k;  I_k = ua − Kc·e_k (manual);  u_k = Kc·e_k + I_k
        I_{k+1} = I_k + ki·h·e_k
    """
    h = p[FS_DT]
    p0 = p[q[Q_P0] : q[Q_PD]]
    pd = p[q[Q_PD] : q[Q_PF]]
    pf = p[q[Q_PF] : q[Q_PU]]
    xu = p[q[Q_PU] : q[Q_PEND]]
    x0 = x[q[Q_X0] : q[Q_XD]]
    xd = x[q[Q_XD] : q[Q_XF]]
    xf = x[q[Q_XF] : q[Q_XEND]]
    manual = x[X_MANUAL] != 0.0
    first = x[X_STARTED] == 0.0
    if not first:
        plant_advance(p0, x0, x[X_U_APPLIED])
        plant_advance(pd, xd, x[X_U_APPLIED])
        plant_advance(pf, xf, x[X_EP])
        pi_back_calculation(x, X_I, h, p[FS_TT])
    ep = y - plant_output(pd, xd)
    if first:
        plant_hold(pf, xf, ep, xu)  # the filter starts in steady state at the first error
        x[X_STARTED] = 1.0
    yp = plant_output(p0, x0) + plant_output(pf, xf)
    x[X_EP] = ep
    if first or manual:
        x[X_RF] = yp
    else:
        x[X_RF] += h / (p[FS_TR] + h) * (r - x[X_RF])
    e = x[X_RF] - yp
    return pi_output(x, X_I, p[FS_KC], p[FS_KI], h, e)


def fsp_tuning(
    model: LinearModel, t0_scale: float = 1.0, tf_scale: float = 1.0
) -> dict[str, float]:
    """The rules of the module docstring: K, T, θ0, T_0, Kc, T_i, T_f, β (and τ1, L)."""
    L = model.dead_time
    try:
        taus = model.time_constants()
    except ConfigError:
        poles = model.poles
        what = ("an integrating pole (model class of Eq. 3)" if np.any(np.abs(poles) < 1e-12)
                else "complex poles (oscillating link, model class of Eq. 2)"
                if np.any(np.abs(poles.imag) > 0) else "an unstable pole")
        raise ConfigError(
            f"kind 'fsp-pi' cannot design from a model with {what}: its filter rule cancels "
            f"the slowest real stable pole (den={list(model.den)})"
        ) from None
    k, (t_lag,), theta0 = half_rule(model.without_delay(), 1)
    if not k > 0:
        raise ConfigError(f"kind 'fsp-pi' needs a positive static gain, got {k!r}")
    t0 = t0_scale * max(2.0 * theta0, L / 2.0)
    if not t0 > 0:
        raise ConfigError("kind 'fsp-pi' needs a dead time or a second lag (T_0 would be 0); "
                          "give t0 explicitly")
    tau1 = taus[0]
    tf = tf_scale * L / 2.0
    return {"K": k, "T": t_lag, "theta0": theta0, "L": L, "tau1": tau1, "T0": t0,
            "Kc": t_lag / (k * t0), "Ti": t_lag, "Tf": tf, "beta": filter_beta(tau1, L, tf)}


def filter_beta(tau1: float, dead_time: float, tf: float) -> float:
    """β of F_r = (1 + βs)/(1 + T_f s)² that cancels the pole −1/τ1 [NC07 §5.3]."""
    # β = τ1·[1 − (1 − T_f/τ1)²·e^(−L/τ1)]   (F_r(−1/τ1) = e^(−L/τ1))
    return tau1 * (1.0 - (1.0 - tf / tau1) ** 2 * math.exp(-dead_time / tau1))


@register_kind(
    "fsp-pi",
    "filtered Smith predictor (Normey-Rico & Camacho) with a PI on the delay-free model",
    update=fsp_pi_update,
)
def build_fsp_pi(params: Mapping[str, Any], ctx: DesignContext) -> ControllerSpec:
    """FSP-PI; ``t0_scale``, ``tf_scale`` scale the rules, ``kc``, ``tau_i``, ``tf``,
    ``beta``, ``setpoint_filter_time``/``tr_scale`` (×τ1), ``tt`` replace them."""
    rd = ParamReader("fsp-pi", params)
    rules = fsp_tuning(ctx.model, rd.positive("t0_scale", 1.0), rd.positive("tf_scale", 1.0))
    kc = rd.positive("kc", rules["Kc"])
    tau_i = rd.positive("tau_i", rules["Ti"])
    tf = rd.number("tf", rules["Tf"])
    if not tf >= 0.0:
        raise ConfigError(f"[controller].tf (kind 'fsp-pi') must be >= 0, got {tf!r}")
    beta = rd.number("beta", filter_beta(rules["tau1"], rules["L"], tf))
    tr = rd.number("setpoint_filter_time", rd.number("tr_scale", 0.0) * rules["tau1"])
    if not tr >= 0.0:
        raise ConfigError(
            f"[controller].setpoint_filter_time (kind 'fsp-pi') must be >= 0, got {tr!r}")
    tt = rd.positive("tt", tau_i)
    rd.done()
    free = discretise(ctx.model.without_delay(), ctx.dt)
    delayed = discretise(ctx.model, ctx.dt)
    if tf > 0.0:
        filt = discretise(LinearModel((beta, 1.0), (tf * tf, 2.0 * tf, 1.0), 0.0), ctx.dt)
    else:  # F_r = 1: a very fast first-order filter stands in (one sample of lag)
        filt = discretise(LinearModel((1.0,), (ctx.dt * 1e-3, 1.0), 0.0), ctx.dt)
    p0 = FS_HEADER
    pd = p0 + free.params.size
    pf = pd + delayed.params.size
    phi, g0, g1, _ = filt.zoh_blocks()
    x_unit = np.linalg.solve(np.eye(phi.shape[0]) - phi, g0 + g1)
    pu = pf + filt.params.size
    pend = pu + x_unit.size
    x0 = FS_SLOTS
    xd = x0 + free.state_size
    xf = xd + delayed.state_size
    xend = xf + filt.state_size
    head = np.array([kc, kc / tau_i, tt, ctx.dt, tr], dtype=np.float64)
    params_v = np.concatenate([head, free.params, delayed.params, filt.params, x_unit])
    offsets = np.array([p0, pd, pf, pu, pend, x0, xd, xf, xend], dtype=np.int64)
    used = {
        "rules": rules,
        "Kc": kc,
        "tau_i": tau_i,
        "tf": tf,
        "beta": beta,
        "setpoint_filter_time": tr,
        "tt": tt,
        "filter": f"F_r(s) = ({beta:.4g} s + 1)/({tf:.4g} s + 1)^2",
        "internal_model": {"num": list(ctx.model.num), "den": list(ctx.model.den),
                           "dead_time": ctx.model.dead_time},
    }
    return ControllerSpec("fsp-pi", fsp_pi_update, params_v, np.zeros(xend), used, offsets,
                          signals=_signals(params_v, offsets))


def _signals(params: np.ndarray, q: np.ndarray) -> SignalDecoder:
    p0, pd, pf = (params[q[Q_P0] : q[Q_PD]], params[q[Q_PD] : q[Q_PF]],
                  params[q[Q_PF] : q[Q_PU]])

    def decode(x: np.ndarray) -> dict[str, Any]:
        y0 = float(plant_output(p0, x[q[Q_X0] : q[Q_XD]]))
        yd = float(plant_output(pd, x[q[Q_XD] : q[Q_XF]]))
        yf = float(plant_output(pf, x[q[Q_XF] : q[Q_XEND]]))
        return {"integral": float(x[X_I]), "model_output": y0, "model_output_delayed": yd,
                "prediction_error_filtered": yf, "prediction": y0 + yf,
                "setpoint_filtered": float(x[X_RF])}

    return decode
