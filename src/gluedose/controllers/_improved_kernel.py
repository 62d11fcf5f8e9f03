"""Kind ``improved``: one sample (:func:`improved_update`) and its TD and noise kernels.

The structure, the rules and the design are in :mod:`gluedose.controllers.kinds.improved`; the
layout of ``p``, ``q`` and ``x`` in :mod:`gluedose.controllers._improved_layout`.
"""

from __future__ import annotations

import math

import numpy as np

from gluedose._kernel import kernel
from gluedose.controllers._improved_bank import (
    Q_XS,
    QH_NOMINAL,
    S_RES,
    U_A0,
    U_A1,
    U_B,
    U_KINV,
    U_MODES,
    U_THETA,
    bank_observe,
    bank_predict,
    bank_select,
    unit_disturbance,
    unit_index,
    unit_offset,
)
from gluedose.controllers._improved_layout import (
    P_ADAPT,
    P_BUMP_DECAY,
    P_C_T,
    P_DT,
    P_FLOOR,
    P_GATE,
    P_HYST,
    P_K_S,
    P_K_SW,
    P_NOISE,
    P_NOISE_LAMBDA,
    P_NOISE_Z,
    P_ORDER,
    P_RATE,
    P_RATE_PLAN,
    P_REF_KINV,
    P_REF_O,
    P_RES_FILTER,
    P_SP_ALPHA,
    P_SP_RELATIVE,
    P_SP_THRESHOLD,
    P_TAU1,
    P_TOLERANCE,
    P_UHI,
    P_UHI_PLAN,
    P_ULO,
    P_ULO_PLAN,
    P_V_EPS,
    Q_BANK,
    Q_PV,
    Q_QBANK,
    Q_REF,
    Q_REF_END,
    Q_XREF,
    Q_XREF_END,
    X_ACTIVE,
    X_BUMP,
    X_DHAT,
    X_DIR,
    X_EXCURSION,
    X_GATE,
    X_MODE,
    X_NCOUNT,
    X_NFLOOR,
    X_NVAR,
    X_OPENED,
    X_PREVIEWED,
    X_R0,
    X_RBAR,
    X_RES1,
    X_RES2,
    X_SIGMA,
    X_STARTED,
    X_STEP,
    X_SWITCHES,
    X_TARGET,
    X_TARGET_RATE,
    X_TRANSITION,
    X_ULAW,
    X_VP,
    X_WREF,
    X_WSTAR,
    X_YP,
    X_YREF,
)
from gluedose.controllers._improved_preview import plan_update, preview_target
from gluedose.controllers._improved_surface import (
    first_order_law,
    rate_limited_law,
    surface_smc_law,
)
from gluedose.controllers._protocol import X_U_APPLIED, X_U_COMPUTED, bumpless_offset
from gluedose.plants import plant_advance, plant_output


@kernel
def setpoint_filter(
    rbar: float, r: float, threshold: float, alpha: float
) -> tuple[float, float]:
    """TD step: filtered setpoint r̄ and the setpoint step taken now (0 if none).

    A change larger than ``threshold`` is a setpoint step and passes at once (the transition
    is arranged by the sliding surface); smaller ones are interference and are low-passed:
    r̄ ← r̄ + α·(r − r̄), α = 1 − exp(−h/T_f), the exact sampled first-order filter.
    """
    if abs(r - rbar) > threshold:
        return r, r - rbar
    return rbar + alpha * (r - rbar), 0.0


@kernel
def noise_update(p: np.ndarray, x: np.ndarray, res: float) -> None:
    """Update the noise variance σ̂² from the nominal unit's a-priori residual r_k.

    White noise of variance σ² gives second differences Δ²r = r_k − 2r_{k−1} + r_{k−2} of
    variance 6σ² while the slow part of r (model mismatch, disturbance) contributes ≈ r̈·h²:
        σ̂² ← σ̂² + w·(Δ²r²/6 − σ̂²),   w = max(1/N, 1 − λ_n)
    (a running mean over the first samples, then forgetting with memory T_n). A given noise
    level (``P_NOISE`` >= 0) is used as is.
    """
    if p[P_NOISE] >= 0.0:
        x[X_NVAR] = p[P_NOISE] * p[P_NOISE]
        return
    n = x[X_NCOUNT]
    if n >= 0.0:
        d2 = res - 2.0 * x[X_RES1] + x[X_RES2]
        w = max(1.0 / (n + 1.0), 1.0 - p[P_NOISE_LAMBDA])
        x[X_NVAR] += w * (d2 * d2 / 6.0 - x[X_NVAR])
    x[X_NCOUNT] = n + 1.0
    x[X_RES2] = x[X_RES1]
    x[X_RES1] = res


@kernel
def _learning_gate(
    p: np.ndarray, q: np.ndarray, x: np.ndarray, y: float, start: bool, previewing: bool
) -> float:
    """The learning gate in [0, 1] from the reference model's rate (1 while previewing).

    The first sample sets the initial state instead (gate 0).
    """
    qb = q[Q_QBANK]
    pr = p[q[Q_REF] : q[Q_REF_END]]
    xr = x[q[Q_XREF] : q[Q_XREF_END]]
    gate = 0.0
    if start:
        x[X_STARTED] = 1.0
        x[X_RBAR] = y
        x[X_R0] = y
        x[X_ACTIVE] = q[qb + QH_NOMINAL]
        x[X_NCOUNT] = -2.0  # two residuals before the first second difference
    else:
        plant_advance(pr, xr, x[X_WREF])
        step = x[X_STEP]
        y_ref = plant_output(pr, xr)
        if step > 0.0:
            # gate = clip(|v_ref|/v_g − 1, 0, 1),  v_g = rate·|Δr|/τ1
            if p[P_ORDER] == 2.0:
                v_ref = p[P_REF_O + 2] * xr[0] + p[P_REF_O + 3] * xr[1]
            else:
                v_ref = (y_ref - x[X_YREF]) / p[P_DT]
            gate = min(1.0, max(0.0, abs(v_ref) * p[P_TAU1] / (p[P_GATE] * step) - 1.0))
        x[X_YREF] = y_ref
    if previewing and not start:
        gate = 1.0  # while previewing the network learns continuously (kind docstring, item 8)
    x[X_GATE] = gate
    return gate


@kernel
def _setpoint(
    p: np.ndarray, q: np.ndarray, x: np.ndarray, r: float, gate: float, start: bool,
    previewing: bool,
) -> float:
    """The plan and the TD take r_k; a setpoint step opens a transition. Returns r̄."""
    # TD: setpoint filter; a step opens a transition. A previewed setpoint passes unfiltered:
    # the law tracks the smoothed preview instead (preview_target), and nothing is a step.
    plan_update(p, q, x, r, start)
    if previewing:
        rbar, jump = r, 0.0
        x[X_TRANSITION] = 0.0  # a transition open before the preview began ends with it
    else:
        threshold = max(p[P_SP_THRESHOLD], p[P_SP_RELATIVE] * x[X_EXCURSION])
        rbar, jump = setpoint_filter(x[X_RBAR], r, threshold, p[P_SP_ALPHA])
    x[X_EXCURSION] = max(x[X_EXCURSION], abs(rbar - x[X_R0]))
    if jump != 0.0:
        x[X_DIR] = 1.0 if jump > 0.0 else -1.0
        x[X_STEP] = abs(jump)
        x[X_TRANSITION] = 1.0
        x[X_OPENED] = 0.0
    elif x[X_TRANSITION] != 0.0:
        if gate > 0.0:
            x[X_OPENED] = 1.0
        elif x[X_OPENED] != 0.0:
            x[X_TRANSITION] = 0.0
    x[X_RBAR] = rbar
    x[X_WREF] = (rbar - x[X_R0]) * p[P_REF_KINV]
    return rbar


@kernel
def _select_unit(p: np.ndarray, q: np.ndarray, x: np.ndarray, rbar: float) -> tuple[int, int]:
    """The unit the law acts for now, and the one it acted for before (the network's choice)."""
    base = q[Q_BANK]
    qb = q[Q_QBANK]
    # NN: which candidate plant the law acts for
    a = int(x[X_ACTIVE])
    a_before = a
    if p[P_ADAPT] != 0.0:
        step = x[X_STEP]
        # noise band z²·(1 − λ)·σ̂² (log-likelihood ratio of a z-sigma event, bank docstring)
        band = p[P_NOISE_Z] * p[P_NOISE_Z] * (1.0 - p[base]) * x[X_NVAR]
        chosen = bank_select(
            p,
            q,
            x,
            base,
            qb,
            a,
            x[X_TRANSITION] != 0.0,
            x[X_DIR],
            rbar,
            p[P_TOLERANCE],
            (p[P_FLOOR] * step) ** 2,
            p[P_HYST] * step,
            band,
            x[X_NFLOOR],
        )
        if chosen != a:
            x[X_SWITCHES] += 1.0
            a = chosen
            x[X_ACTIVE] = a
    return a, a_before


@kernel
def _law_target(
    p: np.ndarray, q: np.ndarray, x: np.ndarray, o: int, a: int, a_before: int, rbar: float,
    previewing: bool,
) -> tuple[float, float, float, float]:
    """(w*, target, its rate, rate of u_ff) of the law for unit ``a`` (parameters at ``o``).

    The target (and its rate) is what the law drives the unit's prediction to; w* the input it
    acts around: r̄/k, or with a preview the model inverse u_ff of the smoothed plan.
    """
    if previewing:
        # model inverse of the smoothed preview one dead time θ_a ahead (plus h/2: the held
        # input acts as a continuous one half a sample later), on the selected unit:
        #   u_ff = (ÿd + a1·ẏd + a0·yd)/b   (first order: (ẏd + a0·yd)/b, a1 = 0)
        # and the law's target at the prediction time θ_a: yd(θ_a), ẏd(θ_a)
        h = p[P_DT]
        yd, vd, ad = preview_target(p, q, x, p[o + U_THETA] + 0.5 * h)
        if p[P_ORDER] == 2.0:
            w_star = (ad + p[o + U_A1] * vd + p[o + U_A0] * yd) / p[o + U_B]
        else:
            w_star = (vd + p[o + U_A0] * yd) / p[o + U_B]
        target = yd - 0.5 * h * vd
        rate = vd - 0.5 * h * ad
        # rate of u_ff (behind a rate limit the pump's rate is the law's plus this one)
        same = x[X_PREVIEWED] != 0.0 and a == a_before
        w_rate = (w_star - x[X_WSTAR]) / h if same else 0.0
        x[q[Q_PV]] = 0.0  # consumed: a sample without a new preview has none
    else:
        w_star = rbar * p[o + U_KINV]
        target = rbar
        rate = 0.0
        w_rate = 0.0
    return w_star, target, rate, w_rate


@kernel
def _smc_law(
    p: np.ndarray, x: np.ndarray, o: int, e1: float, e2: float, d_hat: float, w_star: float,
    w_rate: float, previewing: bool,
) -> tuple[float, float, float]:
    """(v, σ, mode): the sliding-mode law of the model's order for the errors (e1, e2)."""
    # SMC on the time-optimal surface, in the input relative to the target's equilibrium
    # (with a preview: relative to the feedforward u_ff, the error dynamics are the same):
    #   w* = r̄/k or u_ff,  V± = u_plan± + d̂ − w*,  v0 = u_{k−1} + d̂ − w*,  u = w* + v − d̂
    eps = p[P_V_EPS]
    v_lo = min(p[P_ULO_PLAN] + d_hat - w_star, -eps)
    v_hi = max(p[P_UHI_PLAN] + d_hat - w_star, eps)
    v0 = x[X_U_APPLIED] + d_hat - w_star
    m = o + U_MODES
    mode = 0.0
    if p[P_ORDER] == 2.0:
        if math.isfinite(p[P_RATE]):
            v, sigma, mode = rate_limited_law(
                e1, e2, v0, v_lo, v_hi, p[o + U_A0], p[o + U_A1], p[o + U_B], p, m,
                p[P_RATE_PLAN], p[P_RATE], p[P_DT], p[P_C_T], p[P_K_S], p[P_K_SW],
            )
            if previewing and mode != 0.0:
                # the law's rate is that of v = u + d̂ − u_ff: the pump's is it plus u̇_ff
                w_pump = (v - v0) / p[P_DT] + w_rate
                v = v0 + p[P_DT] * min(p[P_RATE], max(-p[P_RATE], w_pump))
        else:
            v, sigma = surface_smc_law(
                e1, e2, v_lo, v_hi, p[o + U_A0], p[o + U_A1], p[o + U_B], p, m,
                p[P_C_T], p[P_K_S], p[P_K_SW],
            )
    elif math.isfinite(p[P_RATE]):
        # first order behind a rate limit: the surface of (e1, ė1), input w = v̇ in ±R
        #   ė1 = −a0·e1 + b·v0 (with a preview too: v0 is relative to u_ff)
        e2 = -p[o + U_A0] * e1 + p[o + U_B] * v0
        if previewing:
            # the model's ẏp − ṙ_target with u_ff and the target taken h/2 apart (above)
            e2 += 0.5 * p[P_DT] * w_rate * p[o + U_B]
        w, sigma = surface_smc_law(
            e1, e2, -p[P_RATE_PLAN], p[P_RATE_PLAN], 0.0, p[o + U_A0], p[o + U_B], p, m,
            p[P_C_T], p[P_K_S], p[P_RATE],
        )
        # the pump's rate is the law's (that of v) plus the feedforward's, u̇_ff
        v = v0 + p[P_DT] * min(p[P_RATE], max(-p[P_RATE], w + w_rate if previewing else w))
        mode = 1.0
    else:
        v, sigma = first_order_law(e1, p[o + U_A0], p[o + U_B], p[P_C_T], p[P_K_SW])
    return v, sigma, mode


@kernel
def improved_update(p: np.ndarray, q: np.ndarray, x: np.ndarray, y: float, r: float) -> float:
    """One sample of kind ``improved`` (:mod:`gluedose.controllers.kinds.improved`); return u_k.

    Order: the learning gate from the reference model (1 while previewing); every unit of the
    bank advances with the applied u_{k−1} and y_k; the noise estimate and the noise floor of
    the scores; the plan takes r_k and the preview, and the TD filters r_k (not when
    previewing); the network selects a unit; its prediction one dead time ahead enters the
    sliding-mode law (ideal pump, or rate-limited pump, for the model's order) around r̄/k, or
    around the model inverse of the smoothed plan with its target one dead time ahead; u_k is
    clipped to the limits and the bumpless offset added
    (:func:`~gluedose.controllers._protocol.bumpless_offset`).
    """
    base = q[Q_BANK]
    qb = q[Q_QBANK]
    start = x[X_STARTED] == 0.0
    previewing = x[q[Q_PV]] > 0.0
    gate = _learning_gate(p, q, x, y, start, previewing)
    # residual filter as slow as the noise needs: time constant T_r·s, s = σ̂²/(σ̂² + floor)
    #   α_r = 1/(1 + (T_r/h)·s)   (s = 0: the raw residual)
    nvar = x[X_NVAR]
    floor = (p[P_FLOOR] * x[X_STEP]) ** 2
    share = nvar / (nvar + floor) if nvar > 0.0 else 0.0
    alpha_r = 1.0 / (1.0 + p[P_RES_FILTER] * share)
    bank_observe(p, q, x, base, qb, y, x[X_U_APPLIED], gate, alpha_r, start, previewing)
    if not start:
        nominal = q[qb + QH_NOMINAL]
        noise_update(p, x, x[q[unit_index(qb, nominal) + Q_XS] + S_RES])
        # noise floor of the scores, forgotten like them: N̂ ← λ·N̂ + (1 − λ)·κ_f·σ̂², with
        # κ_f = α_r/(2 − α_r) the variance of white noise through the residual filter
        lam = 1.0 - gate * (1.0 - p[base])
        kappa = alpha_r / (2.0 - alpha_r)
        x[X_NFLOOR] = lam * x[X_NFLOOR] + (1.0 - lam) * kappa * x[X_NVAR]

    rbar = _setpoint(p, q, x, r, gate, start, previewing)
    a, a_before = _select_unit(p, q, x, rbar)
    o = unit_offset(base, a)
    yp, vp = bank_predict(p, q, x, base, qb, a)
    d_hat = unit_disturbance(p, q, x, base, qb, a)
    w_star, target, rate, w_rate = _law_target(p, q, x, o, a, a_before, rbar, previewing)
    e1 = yp - target
    e2 = vp - rate
    v, sigma, mode = _smc_law(p, x, o, e1, e2, d_hat, w_star, w_rate, previewing)
    u_law = w_star + v - d_hat
    u = bumpless_offset(x, X_BUMP, min(p[P_UHI], max(p[P_ULO], u_law)), p[P_BUMP_DECAY])
    x[X_YP] = yp
    x[X_VP] = vp
    x[X_SIGMA] = sigma
    x[X_ULAW] = u_law
    x[X_DHAT] = d_hat
    x[X_MODE] = mode
    x[X_PREVIEWED] = 1.0 if previewing else 0.0
    x[X_TARGET] = target
    x[X_TARGET_RATE] = rate
    x[X_WSTAR] = w_star
    x[X_U_APPLIED] = u
    x[X_U_COMPUTED] = u
    return u
