"""Kind ``improved``: the layout of its parameters ``p``, offsets ``q`` and state ``x``.

The kernels (:mod:`gluedose.controllers._improved_kernel`,
:mod:`gluedose.controllers._improved_preview`) and the design
(:func:`gluedose.controllers.kinds.improved.build_improved`) share these named offsets;
:func:`improved_signals` decodes a state snapshot by them.

State layout (``controller.signals()`` names it; :func:`improved_signals` decodes a snapshot)
---------------------------------------------------------------------------------------------
The protocol's slots (applied and computed u of the previous sample, manual flag), then, by
name (module constants ``X_*``): ``X_STARTED``; ``X_ACTIVE`` index of the unit in use
(``parameters["nn_units"]`` lists its factors); ``X_RBAR`` TD output r̄; ``X_DIR``, ``X_STEP``
sign and size of the last setpoint step; ``X_GATE`` learning gate; ``X_TRANSITION``; ``X_YP``,
``X_VP`` predicted output and rate one dead time ahead; ``X_SIGMA`` sliding variable;
``X_ULAW`` law output before the clip; ``X_DHAT`` total disturbance of the active unit [input
units]; ``X_SWITCHES`` number of unit changes; ``X_BUMP`` the bumpless offset; ``X_NVAR`` σ̂²;
``X_NFLOOR`` N̂; ``X_MODE`` which surface acted (rate-limited or ideal/tail); ``X_PREVIEWED``
whether the law tracked a preview; ``X_TARGET``, ``X_TARGET_RATE`` what it drove ŷp and
dŷp/dt to; ``X_WSTAR`` the input it acted around (r̄/k or u_ff); ``X_HIST_HEAD``,
``X_PLAN_FILLED`` the plan ring's slot of now and how many future samples it holds. The
preview block (``ControllerSpec.preview``: the count, then the values) is at ``x[q[Q_PV]]``
and the plan ring (H past samples, now, and the capacity ahead) at ``x[q[Q_HIST]]``. Unit j's
observer block (ζ1, ζ2, d̂, J, residual, filtered residual, dḋ) is at
``x[q[unit_index(j) + Q_XS]]`` (layouts ``Q_*`` and ``S_*`` of
:mod:`gluedose.controllers._improved_bank`); integer offsets are in ``q`` (``Q_*``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gluedose.controllers._improved_bank import (
    Q_XS,
    QH_N,
    S_J,
    U_FACTORS,
    unit_index,
    unit_offset,
)
from gluedose.controllers._protocol import X_COMMON

# ---- parameter vector p: header ------------------------------------------------------------
P_DT = 0  # sample time h [s]
P_ULO_PLAN, P_UHI_PLAN = 1, 2  # limits the surface is designed for (pump limits − plan margin)
P_ULO, P_UHI = 3, 4  # limits the output is clipped to (pump limits − clip margin)
P_V_EPS = 5  # smallest |V±| the surface is given [input units]
P_K_SW = 6  # switching gain K of the boundary layer [input units] (inf: linear reaching)
P_C_T = 7  # surface tail rate c_t [1/s]
P_K_S = 8  # reaching rate k_s [1/s]
P_SP_THRESHOLD = 9  # setpoint filter: step threshold [output units]
P_SP_ALPHA = 10  # setpoint filter: 1 − exp(−h/T_f)
P_TOLERANCE = 11  # bank: consistency tolerance ρ (relative)
P_FLOOR = 12  # bank: consistency floor, as a fraction of the last setpoint step (squared)
P_HYST = 13  # bank: selection hysteresis, as a fraction of the last setpoint step
P_GATE = 14  # bank: learning-gate rate, as a fraction of |Δr|/τ1
P_TAU1 = 15  # dominant time constant τ1 of the nominal model [s]
P_ADAPT = 16  # 1: the network selects the unit; 0: the nominal unit always (NN off)
P_REF_O = 17  # O = [C; CA] of the reference model (2×2)
P_REF_KINV = 21  # input per unit output at rest of the reference model
P_SP_RELATIVE = 22  # setpoint filter: threshold as a fraction of the largest setpoint excursion
P_BUMP_DECAY = 23  # e^(−h/T_b) of the bumpless offset
P_ORDER = 24  # order n of the model (1 or 2)
P_RATE = 25  # rate limit R of the pump [input units/s] (inf: none)
P_RATE_PLAN = 26  # rate the plan uses, R·(1 − plan margin)
P_NOISE = 27  # measurement noise σ given [output units]; < 0: estimated online
P_NOISE_LAMBDA = 28  # forgetting per sample of the noise estimate
P_NOISE_Z = 29  # z of the selection's noise band z²·(1 − λ)·σ̂²
P_RES_FILTER = 30  # residual filter T_r over h (the filter's full time constant in samples)
P_PV_SIGMA = 31  # preview: σ_s of the Gaussian smoother of the previewed setpoint [s]
P_PV_WIDTH = 32  # preview: half-width W of the smoother's window [s]
P_PV_BETA = 33  # preview: weight β = 1 − e^(−h/T_p) of a new forecast in the plan
P_SIZE = 34

# ---- integer offsets q --------------------------------------------------------------------
Q_REF, Q_REF_END = 0, 1  # parameter slice of the reference model (gate)
Q_XREF, Q_XREF_END = 2, 3  # state slice of the reference model
Q_BANK = 4  # offset of the bank's float block in p
Q_QBANK = 5  # offset of the bank's integer block in q
Q_PV = 6  # offset of the preview block in x: x[Q_PV] = n given, then the values
Q_HIST = 7  # offset of the plan ring in x (setpoint plan from H − 1 samples ago to N ahead)
Q_HIST_N = 8  # length of the plan ring, H + N + 1 [samples]
Q_HIST_PAST = 9  # H: samples of the past the ring keeps (this one included)
Q_SIZE = 10

# ---- state vector x ------------------------------------------------------------------------
# x[X_U_APPLIED], x[X_U_COMPUTED], x[X_MANUAL]: the protocol's slots
X_STARTED = X_COMMON  # 0 until the first update
X_ACTIVE = X_COMMON + 1  # index of the unit the law uses at this sample
X_RBAR = X_COMMON + 2  # TD output r̄ (filtered setpoint) [output units]
X_DIR = X_COMMON + 3  # sign of the last setpoint step (+1 up, −1 down, 0 none yet)
X_STEP = X_COMMON + 4  # size |Δr̄| of the last setpoint step [output units]
X_GATE = X_COMMON + 5  # learning gate in [0, 1]
X_TRANSITION = X_COMMON + 6  # 1 from a setpoint step until its response has passed
X_OPENED = X_COMMON + 7  # 1 once the gate has opened in the current transition
X_YP = X_COMMON + 8  # predicted output ŷp one dead time ahead (active unit) [output units]
X_VP = X_COMMON + 9  # predicted rate dŷp/dt [output units/s]
X_SIGMA = X_COMMON + 10  # sliding variable σ
X_ULAW = X_COMMON + 11  # law output before the clip [input units]
X_DHAT = X_COMMON + 12  # total disturbance d̂ of the active unit [input units]
X_WREF = X_COMMON + 13  # input of the reference model at this sample
X_SWITCHES = X_COMMON + 14  # number of unit changes so far
X_R0 = X_COMMON + 15  # r̄ at the first sample (the reference model sees r̄ − r̄0)
X_EXCURSION = X_COMMON + 16  # largest |r̄ − r̄0| so far [output units]
X_BUMP = X_COMMON + 17  # bumpless output offset [input units]
X_NVAR = X_COMMON + 18  # noise variance σ̂² (estimated or given) [output units²]
X_NCOUNT = X_COMMON + 19  # second differences seen by the estimate
X_RES1, X_RES2 = X_COMMON + 20, X_COMMON + 21  # last two residuals of the nominal unit
X_NFLOOR = X_COMMON + 22  # noise floor N̂ of the scores (gated like them) [output units²]
X_MODE = X_COMMON + 23  # law: 0 tail / ideal-pump surface, 1 rate-limited surface
X_YREF = X_COMMON + 24  # previous output of the reference model (first-order gate)
X_HIST_HEAD = X_COMMON + 25  # slot of this sample's time in the plan ring
X_PREVIEWED = X_COMMON + 26  # 1 if this sample's law tracked a previewed setpoint
X_TARGET = X_COMMON + 27  # target of the law at the prediction time (r̄, or y_d(t + θ)) [output]
X_TARGET_RATE = X_COMMON + 28  # its rate (0 without a preview) [output units/s]
X_WSTAR = X_COMMON + 29  # input the law acts around: r̄/k, or the model inverse u_ff [input]
X_PLAN_FILLED = X_COMMON + 30  # future samples the plan ring holds a forecast for
X_HEAD = X_COMMON + 31  # first slot of the reference model's state


def improved_signals(p: np.ndarray, q: np.ndarray, state: np.ndarray) -> dict[str, Any]:
    """Decode a state snapshot of an ``improved`` controller into named internal signals.

    ``controller.signals()`` calls this; the controller's ``spec.params`` and
    ``spec.offsets`` are ``p`` and ``q``.

    Parameters
    ----------
    p, q : numpy.ndarray
        The controller's parameters and integer offsets.
    state : numpy.ndarray
        A snapshot (``KernelController.state``) taken after an ``update``.

    Returns
    -------
    dict
        ``r_bar`` (TD output), ``y_pred`` and ``ydot_pred`` (prediction one dead time ahead),
        ``sigma``, ``u_law`` (before the clip), ``d_hat`` (active unit), ``gate``,
        ``transition``, ``active`` (unit index), ``active_factors`` (g, c, t), ``switches``,
        ``scores`` (J of every unit), ``noise_std`` (σ̂), ``noise_floor`` (N̂ of the scores),
        ``law`` (``"rate-limited"`` or ``"ideal"``: which surface acted), ``bumpless_offset``,
        ``previewed`` (whether the law tracked a previewed setpoint), ``target`` and
        ``target_rate`` (what the law drives ŷp and dŷp/dt to: r̄ and 0, or the smoothed plan
        one dead time ahead), ``u_ff`` (the input the law acts around: r̄/k, or the model
        inverse of the plan), ``plan_horizon`` (future samples the plan holds).
    """
    base, qb = int(q[Q_BANK]), int(q[Q_QBANK])
    nu = int(q[qb + QH_N])
    a = int(state[X_ACTIVE])
    scores = []
    for j in range(nu):
        scores.append(float(state[int(q[int(unit_index(qb, j)) + Q_XS]) + S_J]))
    off = int(unit_offset(base, a))
    return {
        "r_bar": float(state[X_RBAR]),
        "y_pred": float(state[X_YP]),
        "ydot_pred": float(state[X_VP]),
        "sigma": float(state[X_SIGMA]),
        "u_law": float(state[X_ULAW]),
        "d_hat": float(state[X_DHAT]),
        "gate": float(state[X_GATE]),
        "transition": bool(state[X_TRANSITION]),
        "active": a,
        "active_factors": tuple(float(v) for v in p[off + U_FACTORS : off + U_FACTORS + 3]),
        "switches": int(state[X_SWITCHES]),
        "scores": scores,
        "noise_std": math.sqrt(max(float(state[X_NVAR]), 0.0)),
        "noise_floor": float(state[X_NFLOOR]),
        "law": "rate-limited" if state[X_MODE] != 0.0 else "ideal",
        "bumpless_offset": float(state[X_BUMP]),
        "previewed": bool(state[X_PREVIEWED]),
        "target": float(state[X_TARGET]),
        "target_rate": float(state[X_TARGET_RATE]),
        "u_ff": float(state[X_WSTAR]),
        "plan_horizon": int(state[X_PLAN_FILLED]),
    }
