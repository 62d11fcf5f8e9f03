"""Smith predictor with a PI on the delay-free model (SIMC-tuned), internal model on applied u.

References
----------
.. [Sm57] O. J. M. Smith, "Closer control of loops with dead time", Chem. Eng. Progress 53
   (1957) 217-219.

The PI acts on e = r − (y + ŷ0 − ŷτ), where ŷ0 is the delay-free model output and ŷτ the same
model with its dead time; both models are the exact sampled plant of the controller's model,
driven by the *applied* input (``track``) so saturation cannot desynchronise them from the plant.
Bumpless: with the manual flag the integral tracks, I = u_applied − kp·e (as in
:mod:`gluedose.controllers.kinds.pid`).

Design from every model class: the PI is the SIMC PI of the delay-free part G0 for its class
(:func:`~gluedose.controllers._simc.simc_smith_pi`). When G0 has no effective delay (a FOPTD or
a pure integrator: nothing for τc = θ to take) the default is τc = the model's dead time τ, so
the nominal response is e^(−τs)/(τs + 1) — the rule and its reason are in
:mod:`gluedose.controllers._simc`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gluedose._kernel import kernel
from gluedose.controllers._pi import pi_back_calculation, pi_output
from gluedose.controllers._protocol import (
    X_COMMON,
    X_U_APPLIED,
    ControllerSpec,
    SignalDecoder,
)
from gluedose.controllers._registry import DesignContext, ParamReader, register_kind
from gluedose.controllers._simc import simc_smith_pi
from gluedose.plants import discretise, plant_advance, plant_output

# p: kp, ki, tt, dt, then the two model parameter blocks (positions in q)
SM_KP, SM_KI, SM_TT, SM_DT = range(4)
SM_HEADER = 4
# q: where the delay-free (0) and delayed (d) model blocks sit in p and x
Q_P0, Q_PD, Q_PEND, Q_X0, Q_XD, Q_XEND = range(6)
X_I, X_STARTED = X_COMMON, X_COMMON + 1


@kernel
def smith_pi_update(p: np.ndarray, q: np.ndarray, x: np.ndarray, y: float, r: float) -> float:
    """One Smith-predictor PI sample [Sm57].

    Equations (ua, uc: applied/computed u of the previous sample):
        models advance with ua;  ŷ0 = G0 ua,  ŷτ = G0 e^(−τs) ua   (exact ZOH models)
        I_k  = I_k + (h/Tt)(ua − uc)            (auto)
        e_k  = r_k − (y_k + ŷ0_k − ŷτ_k)
        I_k  = ua − kp·e_k                      (manual flag: tracking, u_k = ua)
        u_k  = kp·e_k + I_k;   I_{k+1} = I_k + ki·h·e_k
    """
    h = p[SM_DT]
    p0 = p[q[Q_P0] : q[Q_PD]]
    pd = p[q[Q_PD] : q[Q_PEND]]
    x0 = x[q[Q_X0] : q[Q_XD]]
    xd = x[q[Q_XD] : q[Q_XEND]]
    if x[X_STARTED] == 0.0:
        x[X_STARTED] = 1.0
    else:
        plant_advance(p0, x0, x[X_U_APPLIED])
        plant_advance(pd, xd, x[X_U_APPLIED])
        pi_back_calculation(x, X_I, h, p[SM_TT])
    e = r - (y + plant_output(p0, x0) - plant_output(pd, xd))
    return pi_output(x, X_I, p[SM_KP], p[SM_KI], h, e)


@register_kind(
    "smith-pi", "Smith predictor + SIMC PI on the delay-free model", update=smith_pi_update
)
def build_smith_pi(params: Mapping[str, Any], ctx: DesignContext) -> ControllerSpec:
    """Smith predictor; ``tau_c``, ``kc``, ``tau_i``, ``tt`` override the SIMC rule."""
    rd = ParamReader("smith-pi", params)
    tc = rd.raw("tau_c", None)
    tuning = simc_smith_pi(ctx.model, None if tc is None else rd.positive("tau_c", 1.0))
    kc = rd.positive("kc", tuning.kc)
    tau_i = rd.positive("tau_i", tuning.tau_i)
    tt = rd.positive("tt", tau_i)
    rd.done()
    free = discretise(ctx.model.without_delay(), ctx.dt)
    delayed = discretise(ctx.model, ctx.dt)
    p0 = SM_HEADER
    pd = p0 + free.params.size
    pend = pd + delayed.params.size
    x0 = X_STARTED + 1
    xd = x0 + free.state_size
    xend = xd + delayed.state_size
    head = [kc, kc / tau_i, tt, ctx.dt]
    pvec = np.concatenate([np.array(head, dtype=np.float64), free.params, delayed.params])
    offsets = np.array([p0, pd, pend, x0, xd, xend], dtype=np.int64)
    used = {
        **tuning.as_dict(),
        "Kc": kc,
        "tau_i": tau_i,
        "tt": tt,
        "internal_model": {
            "num": list(ctx.model.num),
            "den": list(ctx.model.den),
            "dead_time": ctx.model.dead_time,
        },
    }
    return ControllerSpec(
        "smith-pi", smith_pi_update, pvec, np.zeros(xend), used, offsets,
        signals=_signals(pvec, offsets),
    )


def _signals(params: np.ndarray, q: np.ndarray) -> SignalDecoder:
    p0, pd = params[q[Q_P0] : q[Q_PD]], params[q[Q_PD] : q[Q_PEND]]

    def decode(x: np.ndarray) -> dict[str, Any]:
        y0 = float(plant_output(p0, x[q[Q_X0] : q[Q_XD]]))
        yd = float(plant_output(pd, x[q[Q_XD] : q[Q_XEND]]))
        return {"integral": float(x[X_I]), "model_output": y0, "model_output_delayed": yd,
                "prediction_correction": y0 - yd}

    return decode
