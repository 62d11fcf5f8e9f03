"""Smith predictor with a PI on the delay-free model (SIMC-tuned), internal model on applied u.

References
----------
.. [Sm57] O. J. M. Smith, "Closer control of loops with dead time", Chem. Eng. Progress 53
   (1957) 217-219.

The PI acts on e = r − (y + ŷ0 − ŷτ), where ŷ0 is the delay-free model output and ŷτ the same
model with its dead time; both models are the exact sampled plant of the controller's model,
driven by the *applied* input (``track``) so saturation cannot desynchronise them from the plant.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gluedose._kernel import kernel
from gluedose.controllers._protocol import X_COMMON, ControllerSpec
from gluedose.controllers._registry import DesignContext, ParamReader, register_kind
from gluedose.controllers._simc import simc_smith_pi
from gluedose.plants import discretise, plant_advance, plant_output

# p: kp, ki, tt, dt, offsets of the two model parameter blocks and state blocks, then the blocks
SM_KP, SM_KI, SM_TT, SM_DT, SM_P0, SM_P0END, SM_PD, SM_PDEND, SM_X0, SM_XD, SM_XDEND = range(11)
X_I, X_STARTED = X_COMMON, X_COMMON + 1


@kernel
def smith_pi_update(p: np.ndarray, x: np.ndarray, y: float, r: float) -> float:
    """One Smith-predictor PI sample [Sm57].

    Equations (ua, uc: applied/computed u of the previous sample):
        models advance with ua;  ŷ0 = G0 ua,  ŷτ = G0 e^(−τs) ua   (exact ZOH models)
        I_k  = I_k + (h/Tt)(ua − uc)
        e_k  = r_k − (y_k + ŷ0_k − ŷτ_k)
        u_k  = kp·e_k + I_k;   I_{k+1} = I_k + ki·h·e_k
    """
    h = p[SM_DT]
    p0 = p[int(p[SM_P0]) : int(p[SM_P0END])]
    pd = p[int(p[SM_PD]) : int(p[SM_PDEND])]
    x0 = x[int(p[SM_X0]) : int(p[SM_XD])]
    xd = x[int(p[SM_XD]) : int(p[SM_XDEND])]
    if x[X_STARTED] == 0.0:
        x[X_STARTED] = 1.0
    else:
        plant_advance(p0, x0, x[0])
        plant_advance(pd, xd, x[0])
        x[X_I] += h / p[SM_TT] * (x[0] - x[1])
    e = r - (y + plant_output(p0, x0) - plant_output(pd, xd))
    u = p[SM_KP] * e + x[X_I]
    x[X_I] += p[SM_KI] * h * e
    x[0] = u
    x[1] = u
    return u


@register_kind("smith-pi", "Smith predictor + SIMC PI on the delay-free model")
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
    header = 11
    p0 = header
    pd = p0 + free.params.size
    pend = pd + delayed.params.size
    x0 = X_STARTED + 1
    xd = x0 + free.state_size
    xend = xd + delayed.state_size
    head = [kc, kc / tau_i, tt, ctx.dt, p0, pd, pd, pend, x0, xd, xend]
    params = np.concatenate([np.array(head, dtype=np.float64), free.params, delayed.params])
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
    return ControllerSpec("smith-pi", smith_pi_update, params, np.zeros(xend), used)
