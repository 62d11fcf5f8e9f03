"""Kind ``improved``: the paper's TD + NN observer + SMC, made to work on the real dead-time plant.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, §3.
.. [H09] J. Han, "From PID to active disturbance rejection control", IEEE Trans. Industrial
   Electronics 56 (2009) 900-906.
.. [ZG14] S. Zhao, Z. Gao, "Modified active disturbance rejection control for time-delay
   systems", ISA Transactions 53 (2014) 882-888.
.. [NC07] J. E. Normey-Rico, E. F. Camacho, *Control of Dead-time Processes*, Springer 2007.
.. [M65] D. T. Magill, "Optimal adaptive estimation of sampled stochastic processes", IEEE
   Trans. Automatic Control 10 (1965) 434-439.
.. [NB97] K. S. Narendra, J. Balakrishnan, "Adaptive control using multiple models", IEEE Trans.
   Automatic Control 42 (1997) 171-187.
.. [AF66] M. Athans, P. L. Falb, *Optimal Control*, McGraw-Hill 1966, ch. 6-7.
.. [P62] L. S. Pontryagin et al., *The Mathematical Theory of Optimal Processes*, 1962, ch. III.
.. [S91] J.-J. E. Slotine, W. Li, *Applied Nonlinear Control*, Prentice Hall 1991, §7.1-7.2.
.. [S03] S. Skogestad, "Simple analytic rules for model reduction and PID controller tuning",
   J. Process Control 13 (2003) 291-309 (the half rule).
.. [AH06] K. J. Åström, T. Hägglund, *Advanced PID Control*, ISA 2006, §3.5 and ch. 5
   (setpoint weighting/filtering, conditional integration, bumpless transfer).
.. [SR08] H. Sira-Ramírez et al., generalised PI observers: an extended state of higher order
   (here a ramp) for disturbances that drift (the ``disturbance_model = "ramp"`` option).

Structure (one sample; kernels in brackets)
-------------------------------------------
::

    r ──TD──► r̄ ──────────────────────────────┐   (no preview: target r̄, w* = r̄/k)
              (setpoint_filter)                │
    r, preview ──► plan: forecast mean per instant (plan_update) ──► Gaussian smoother at
              θ_a + h/2 (preview_target) ──► yd, ẏd, ÿd ──► target yd(t + θ_a),
              w* = u_ff = model inverse of unit a (with a preview, item 8)
                                               ▼
    y ──► NN observer: 75 candidate-plant ESOs fed u(t − θ_j)  ──► ŷp, dŷp/dt, d̂ of the
          (bank_observe, bank_select, bank_predict)                selected unit, one dead
          noise level σ̂ from the residuals (noise_update)          time ahead
                                               ▼
          SMC on the time-optimal surface within the pump limits    ──► u ──► clip ──► pump
          (surface_smc_law; rate_limited_law behind a VFD ramp;
           first_order_law for a first-order model)

The paper's three parts are kept and each is changed where the true plant (Eq. 4 with an exact
3.73 s dead time, pump limits, a VFD ramp, a noisy flowmeter and setpoint) requires it. The
reasoning and the measurements behind every rule (results by issue, the searches done, the
limits) are in the documentation, page docs/controllers/improved.md.

1. **Model**: the controller's model with its dead time in phase variables, ÿ = −a0·y − a1·ẏ +
   b·(u(t − θ) + d) or ẏ = −a0·y + b·(u(t − θ) + d), for every model class; a higher order with
   real poles is reduced by the half rule [S03]; zeros, an unstable pole, two integrators or a
   higher order with complex poles are refused in one line (:func:`reduced_model`).
2. **Observer**: fed the *applied* input delayed by its dead time, exactly [ZG14], with an
   integrating input disturbance d̂; the law acts on the prediction one dead time ahead (a Smith
   predictor whose correction is the observer state [NC07]).
3. **NN**: 75 candidate-plant observers (gain × 0.8/1/1.2, lags × 0.8 … 1.2 and dead time × 0.7
   … 1.3 in 5 steps); the Gaussian activation exp(−N·J_j/2s²) of a unit's forgotten residual
   energy is the multiple-model likelihood [M65]; learning gated to setpoint transitions;
   selection [NB97]: least J_j outside transitions, during one the consistent unit predicting
   the largest excursion (the cautious choice). :mod:`gluedose.controllers._improved_bank`.
4. **SMC**: the time-optimal switching curve of the selected model under the extreme pump input
   [AF66, H09] with a linear tail |ẏ| <= c_t·|e|, reaching law v = v_eq − K·sat(σ/Φ) [S91]; the
   usable range moves with d̂; a first-order model uses σ = e.
   :mod:`gluedose.controllers._improved_surface`.
5. **TD**: a setpoint filter: changes above the step threshold pass at once, smaller ones are
   low-passed with τ1 [AH06 ch. 5].
6. **Actuator**: planned within the pump range less the plan margin, clipped inside the clip
   margin; behind a rate limit R the input is a state and the surface is that of the
   rate-limited plant [P62], planned with (1 − plan margin)·R, the law acting on the rate.
7. **Noise**: σ̂ estimated online from the second differences of the nominal unit's residual (or
   ``measurement_noise``); it enters the selection as a floor N̂ off min J, a band
   z²·(1 − λ)·σ̂² and a residual filter scaled by σ̂²/(σ̂² + floor).
8. **Preview**: with the coming setpoints handed in before ``update`` (the protocol's preview
   block) the TD is bypassed; the plan keeps the forgotten mean of the forecasts per instant
   (:func:`plan_update`), a Gaussian smoother gives yd, ẏd, ÿd (:func:`preview_target`), the
   model inverse of the selected unit with its dead time is the feedforward u_ff, the law of
   items 4-6 acts around it, the estimator poles are at −ω_p and the network learns
   continuously. Without a preview none of this runs (bit-identical to the design without it).

Tuning rules (defaults; one set for every scenario)
---------------------------------------------------
The defaults follow the rules of the controller's model, the pump limits, its rate limit and dt
that :func:`build_improved` reports in ``parameters["rules"]`` (the one source; the docs render
them with their plant-scale values) and its constants below (``BANDWIDTH_TIMES_DEAD_TIME`` …).
Besides those: the switching gain K = u_max − u_min, the residual filter T_r = 0.1/ω at full
noise, the preview capacity 1.3·θ + h/2 + 4·σ_s ahead.
Without pump limits the surface reduces to its linear tail, K to a linear reaching law, the
margins vanish and the step threshold becomes 5 % of the largest setpoint excursion so far.

Parameters (``[controller]`` keys)
----------------------------------
bandwidth, observer_bandwidth, tail_rate, reaching_rate
    ω, ω_o, c_t, k_s [rad/s] (defaults: the rules above).
plan_margin, clip_margin
    Fractions of the pump range, 0 <= clip_margin <= plan_margin < 0.5 (the plan margin also
    applies to the rate limit).
rate_max
    The pump's rate limit [input units/s] the law plans with (default: the scenario's
    ``[actuator] rate_max``; none: the ideal-pump surface).
setpoint_threshold, setpoint_filter_time
    TD: step threshold [output units], filter time constant [s].
nn
    ``false``: the nominal unit only (the network off).
nn_span, nn_points
    Half-widths (gain, lags, dead time) of the candidate box and odd numbers of points.
nn_memory, nn_tolerance, nn_noise_z
    T_J [s], ρ and z of the noise band.
measurement_noise
    σ of the flowmeter [output units] (default: estimated online).
residual_filter_time
    T_r [s] of the residual filter at full noise (0: the raw residual always).
disturbance_model
    ``"constant"`` (default) or ``"ramp"``: every observer estimates the disturbance and its
    rate, and the law meets the disturbance predicted over the dead time, d̂ + θ·dḋ
    (plant-scale 516.2 instead of 527.8, but twice the noise TV(u): 2012 instead of 977 on
    plant-scale-noise, IAE 516.9).
preview_smoothing, preview_memory
    σ_s [s] of the Gaussian smoother of a previewed setpoint, and T_p [s] of the plan's
    forecast mean (0: the newest forecast only).
preview_observer_bandwidth
    ω_p [rad/s]: the estimator poles while a setpoint is previewed.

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
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.signal import tf2ss

from gluedose._kernel import kernel
from gluedose.controllers._improved_bank import (
    Q_XS,
    QH_N,
    QH_NOMINAL,
    S_J,
    S_RES,
    U_A0,
    U_A1,
    U_B,
    U_FACTORS,
    U_KINV,
    U_MODES,
    U_THETA,
    bank_design,
    bank_grid,
    bank_observe,
    bank_predict,
    bank_select,
    phase_coefficients,
    unit_disturbance,
    unit_index,
    unit_offset,
)
from gluedose.controllers._improved_surface import (
    first_order_law,
    rate_limited_law,
    surface_smc_law,
)
from gluedose.controllers._protocol import (
    X_COMMON,
    X_U_APPLIED,
    X_U_COMPUTED,
    ControllerSpec,
    bumpless_decay,
    bumpless_offset,
)
from gluedose.controllers._registry import DesignContext, ParamReader, register_kind
from gluedose.controllers._simc import split_lags
from gluedose.errors import ConfigError
from gluedose.plants import LinearModel, discretise, is_real_pole, plant_advance, plant_output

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
def plan_update(p: np.ndarray, q: np.ndarray, x: np.ndarray, r: float, start: bool) -> None:
    """Advance the plan ring one sample and merge this sample's setpoint and preview into it.

    The ring holds the setpoint plan at the times k − H + 1 … k + N (slot of time k + i at
    ``(head + i) mod (H + N + 1)``); ``x[X_PLAN_FILLED]`` future slots hold a plan. Each preview
    is a new forecast of instants already forecast before, so a slot keeps the exponentially
    forgotten mean of what the forecasts said about its instant, P ← P + β·(f − P),
    β = 1 − e^(−h/T_p); an instant seen for the first time takes the forecast as it is. This
    sample's setpoint is the forecast of now. Without a preview the plan is just the setpoint
    (nothing is averaged, and the future is forgotten).
    """
    ring, size = q[Q_HIST], q[Q_HIST_N]
    pv = q[Q_PV]
    if start:
        for i in range(size):
            x[ring + i] = r
        x[X_HIST_HEAD] = 0.0
        x[X_PLAN_FILLED] = 0.0
    head = int(x[X_HIST_HEAD])
    if not start:
        head += 1
        if head >= size:
            head = 0
        x[X_HIST_HEAD] = float(head)
    n = min(int(x[pv]), size - q[Q_HIST_PAST] - 1)
    filled = int(x[X_PLAN_FILLED]) - (0 if start else 1)
    beta = p[P_PV_BETA]
    if n == 0 or filled < 0:
        x[ring + head] = r
    else:
        x[ring + head] += beta * (r - x[ring + head])
    if n == 0:
        x[X_PLAN_FILLED] = 0.0
        return
    for i in range(1, n + 1):
        j = head + i
        if j >= size:
            j -= size
        if i <= filled:
            x[ring + j] += beta * (x[pv + i] - x[ring + j])
        else:
            x[ring + j] = x[pv + i]
    x[X_PLAN_FILLED] = float(max(filled, n))


@kernel
def preview_target(
    p: np.ndarray, q: np.ndarray, x: np.ndarray, tc: float
) -> tuple[float, float, float]:
    """Smoothed setpoint plan and its first two derivatives at ``tc`` seconds ahead.

    The plan (:func:`plan_update`) at τ_i = i·h (i <= 0: the past and now, i > 0: the
    forecast future, held at its last planned value beyond) is smoothed with a Gaussian of
    standard deviation σ_s over |τ_i − tc| <= W. The derivatives are the Gaussian-weighted
    least-squares fit of a parabola c0 + c1·s + c2·s²/2 (s = τ − tc) — on a symmetric window
    exactly the Gaussian's derivative kernels, s·k and (s² − σ²)·k, so they are those of the
    smoothed signal, and exact for a parabola on any window:

        k_i = exp(−s_i²/2σ²),  M_j = Σ k_i s_i^j,  B_j = Σ k_i s_i^j r_i
        r_s = B0/M0;   [M0 M1 M2/2; M1 M2 M3/2; M2/2 M3/2 M4/4]·[c0; c1; c2] = [B0; B1; B2/2]
        ṙ_s = c1,  r̈_s = c2
    """
    h = p[P_DT]
    sigma = p[P_PV_SIGMA]
    width = p[P_PV_WIDTH]
    ring, size = q[Q_HIST], q[Q_HIST_N]
    past = q[Q_HIST_PAST]
    head = int(x[X_HIST_HEAD])
    filled = int(x[X_PLAN_FILLED])
    i_lo = max(math.ceil((tc - width) / h), 1 - past)
    i_hi = math.floor((tc + width) / h)
    inv = 0.5 / (sigma * sigma)
    m0 = m1 = m2 = m3 = m4 = b0 = b1 = b2 = 0.0
    for i in range(i_lo, i_hi + 1):
        j = head + min(i, filled)
        if j < 0:
            j += size
        elif j >= size:
            j -= size
        v = x[ring + j]
        s = i * h - tc
        s2 = s * s
        k = math.exp(-s2 * inv)
        m0 += k
        m1 += k * s
        m2 += k * s2
        m3 += k * s2 * s
        m4 += k * s2 * s2
        b0 += k * v
        b1 += k * s * v
        b2 += k * s2 * v
    # Cramer's rule on the symmetric 3×3 system (second and third unknowns)
    a11, a12, a13 = m0, m1, 0.5 * m2
    a22, a23, a33 = m2, 0.5 * m3, 0.25 * m4
    r1, r2, r3 = b0, b1, 0.5 * b2
    det = (a11 * (a22 * a33 - a23 * a23) - a12 * (a12 * a33 - a23 * a13)
           + a13 * (a12 * a23 - a22 * a13))
    c1 = (a11 * (r2 * a33 - a23 * r3) - r1 * (a12 * a33 - a23 * a13)
          + a13 * (a12 * r3 - r2 * a13)) / det
    c2 = (a11 * (a22 * r3 - r2 * a23) - a12 * (a12 * r3 - r2 * a13)
          + r1 * (a12 * a23 - a22 * a13)) / det
    return b0 / m0, c1, c2


@kernel
def improved_update(p: np.ndarray, q: np.ndarray, x: np.ndarray, y: float, r: float) -> float:
    """One sample of kind ``improved`` (module docstring); return u_k.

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
    pr = p[q[Q_REF] : q[Q_REF_END]]
    xr = x[q[Q_XREF] : q[Q_XREF_END]]
    start = x[X_STARTED] == 0.0
    previewing = x[q[Q_PV]] > 0.0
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
        gate = 1.0  # while previewing the network learns continuously (module docstring)
    x[X_GATE] = gate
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
    o = unit_offset(base, a)
    yp, vp = bank_predict(p, q, x, base, qb, a)
    d_hat = unit_disturbance(p, q, x, base, qb, a)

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
    e1 = yp - target
    e2 = vp - rate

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


# ---- defaults (tuning rules, module docstring) -----------------------------------------------
BANDWIDTH_TIMES_DEAD_TIME = 2.0
OBSERVER_PER_BANDWIDTH = 1.0
TAIL_PER_BANDWIDTH = 2.0
REACHING_PER_BANDWIDTH = 1.0
MIN_DEAD_TIME_SAMPLES = 20
PLAN_MARGIN = 0.03
CLIP_MARGIN = 0.01
SETPOINT_THRESHOLD = 0.01
SETPOINT_THRESHOLD_UNBOUNDED = 0.05
NN_SPAN = (0.2, 0.2, 0.3)
NN_POINTS = (3, 5, 5)
NN_TOLERANCE = 2.0
NN_FLOOR = 5e-4
NN_HYSTERESIS = 5e-3
NN_GATE = 0.05
NN_NOISE_Z = 2.0
RESIDUAL_FILTER_PER_BANDWIDTH = 0.1
PREVIEW_SMOOTHING_PER_BANDWIDTH = 1.0
PREVIEW_OBSERVER_PER_BANDWIDTH = 0.5
PREVIEW_WINDOW_SIGMAS = 4.0
PREVIEW_MEMORY_PER_SMOOTHING = 0.5
ZERO_FLOOR_PER_BANDWIDTH = 1e-3
DISTURBANCE_MODEL = "constant"

CLASS_FIRST_ORDER = "first order + dead time"
CLASS_REAL = "second order + dead time, real poles"
CLASS_COMPLEX = "second order + dead time, complex poles"
CLASS_INTEGRATING = "integrating + dead time"
#: The model's class (:attr:`~gluedose.plants.ModelStructure.model_class`) → its name here.
_CLASSES = {"foptd": CLASS_FIRST_ORDER, "soptd": CLASS_REAL, "soptd-complex": CLASS_COMPLEX,
            "integrating": CLASS_INTEGRATING}


def _poly(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def _pole(pole: complex) -> str:
    re = pole.real + 0.0  # no "-0"
    if abs(pole.imag) <= 1e-12 * max(1.0, abs(re)):
        return f"{re:.6g}"
    return f"{re:.6g}{pole.imag:+.6g}j"


def reduced_model(model: LinearModel) -> tuple[LinearModel, str]:
    """The model the controller is designed from, of order <= 2, and its class.

    Orders 1 and 2 are used as given (first order; second order with real, complex or one zero
    pole). A higher order with real stable poles (an integrator allowed) is reduced to two
    poles by the half rule [S03]. Anything else is refused with one line naming the class.
    """
    name = "kind 'improved'"
    num = np.trim_zeros(np.asarray(model.num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(model.den, dtype=float), "f")
    if num.size != 1:
        raise ConfigError(
            f"{name} needs a model without zeros (a constant numerator), got num={_poly(num)}"
        )
    if den.size < 2:
        raise ConfigError(f"{name} needs a model with at least one pole, got den={_poly(den)}")
    poles = np.roots(den)
    is_zero = np.abs(poles) <= 1e-12 * max(1.0, float(np.max(np.abs(poles))))
    zero = [complex(p) for p in poles[is_zero]]
    if len(zero) > 1:
        raise ConfigError(
            f"{name} cannot serve a model with {len(zero)} poles at 0 (only the class "
            "integrating + dead time with one integrator), got den=" + _poly(den)
        )
    unstable = [complex(p) for p in poles[~is_zero] if p.real >= 0.0]
    if unstable:
        raise ConfigError(
            f"{name} cannot serve an unstable or undamped model (pole "
            f"{_pole(unstable[0])}), got den={_poly(den)}"
        )
    lead = float(den[0])
    gain_sign = float(num[0]) / lead
    if not gain_sign > 0.0 or (den[-1] != 0.0 and not float(num[0]) / float(den[-1]) > 0.0):
        raise ConfigError(f"{name} needs a positive gain, got num={_poly(num)}, den={_poly(den)}")
    complex_poles = not all(is_real_pole(complex(p)) for p in poles)
    if den.size <= 3:
        reduced = LinearModel((float(num[0]),), tuple(float(v) for v in den), model.dead_time)
    elif complex_poles:
        raise ConfigError(
            f"{name} cannot reduce a model of order {den.size - 1} with complex poles (class: "
            "higher-order oscillating) to the second-order model it plans with; give "
            "[controller.model] as a second-order model"
        )
    else:
        # real poles (their real parts: a repeated root comes back from np.roots spread);
        # half rule [S03]: the largest neglected lag split between the smallest kept one and
        # the dead time, every smaller one added to the dead time
        taus = sorted((-1.0 / float(p.real) for p in poles[~is_zero]), reverse=True)
        kept, theta = split_lags(taus, 1 if zero else 2, model.dead_time)
        # static gain, or the velocity gain of the integrating model: num/(lead·Π|p|)
        k = float(num[0]) / (lead * float(np.prod(np.abs(poles[~is_zero].real))))
        if zero:
            reduced = LinearModel((k,), (kept[0], 1.0, 0.0), theta)
        else:
            reduced = LinearModel((k,), (kept[0] * kept[1], kept[0] + kept[1], 1.0), theta)
    return reduced, _CLASSES[reduced.structure().model_class]


def _reference_model(model: LinearModel, tau1: float, delay: float) -> LinearModel:
    """The gate's reference: the nominal model at dead time ``delay``, an integrator replaced by
    the lag τ1 (so that its step response settles; only its timing is used)."""
    den = [float(v) for v in model.den]
    if den[-1] == 0.0:
        den = list(np.polymul(den[:-1], [tau1, 1.0]))
    return LinearModel(tuple(model.num), tuple(den), delay)


def _limits(ctx: DesignContext, margin: float) -> tuple[float, float]:
    span = ctx.u_max - ctx.u_min
    if not math.isfinite(span):
        return ctx.u_min, ctx.u_max
    return ctx.u_min + margin * span, ctx.u_max - margin * span


@register_kind(
    "improved",
    "time-optimal sliding surface within the pump limits (and its rate limit) + candidate-plant "
    "NN observer with delayed input and prediction + setpoint TD",
    update=improved_update,
)
def build_improved(params: Mapping[str, Any], ctx: DesignContext) -> ControllerSpec:
    """Spec of kind ``improved``; every default follows a rule of the module docstring."""
    rd = ParamReader("improved", params)
    model, model_class = reduced_model(ctx.model)
    theta = model.dead_time
    tau1 = model.dominant_time
    h = ctx.dt
    theta_eff = max(theta, MIN_DEAD_TIME_SAMPLES * h)
    omega = rd.positive("bandwidth", BANDWIDTH_TIMES_DEAD_TIME / theta_eff)
    omega_o = rd.positive("observer_bandwidth", OBSERVER_PER_BANDWIDTH * omega)
    omega_p = rd.positive("preview_observer_bandwidth", PREVIEW_OBSERVER_PER_BANDWIDTH * omega)
    c_t = rd.positive("tail_rate", TAIL_PER_BANDWIDTH * omega)
    k_s = rd.positive("reaching_rate", REACHING_PER_BANDWIDTH * omega)
    plan_margin = rd.number("plan_margin", PLAN_MARGIN)
    clip_margin = rd.number("clip_margin", CLIP_MARGIN)
    if not 0.0 <= clip_margin <= plan_margin < 0.5:
        raise ConfigError(
            "[controller] (kind 'improved') needs 0 <= clip_margin <= plan_margin < 0.5, got "
            f"clip_margin={clip_margin!r}, plan_margin={plan_margin!r}"
        )
    n, a0, a1, b = phase_coefficients(model)
    kinv = a0 / b
    span = ctx.u_max - ctx.u_min
    bounded = math.isfinite(span)
    # output range of the pump: k·span, or for an integrating model kv·span·τ1 (kv = b/a1 or b)
    kv = b / a1 if n == 2 else b
    out_span = span / kinv if kinv > 0.0 else kv * span * tau1
    threshold = rd.number(
        "setpoint_threshold", SETPOINT_THRESHOLD * out_span if bounded else 0.0
    )
    if not threshold >= 0.0:
        raise ConfigError(f"[controller].setpoint_threshold must be >= 0, got {threshold!r}")
    t_f = rd.positive("setpoint_filter_time", tau1)
    adapt = rd.boolean("nn", True)
    nn_span = rd.vector("nn_span", NN_SPAN, 3)
    points = rd.vector("nn_points", tuple(float(n) for n in NN_POINTS), 3)
    memory = rd.positive("nn_memory", tau1)
    tolerance = rd.number("nn_tolerance", NN_TOLERANCE)
    if not tolerance >= 0.0:
        raise ConfigError(f"[controller].nn_tolerance must be >= 0, got {tolerance!r}")
    noise_z = rd.number("nn_noise_z", NN_NOISE_Z)
    if not noise_z >= 0.0:
        raise ConfigError(f"[controller].nn_noise_z must be >= 0, got {noise_z!r}")
    t_r = rd.number("residual_filter_time", RESIDUAL_FILTER_PER_BANDWIDTH / omega)
    if not t_r >= 0.0:
        raise ConfigError(f"[controller].residual_filter_time must be >= 0, got {t_r!r}")
    disturbance_model = rd.choice("disturbance_model", DISTURBANCE_MODEL, ("constant", "ramp"))
    noise_given = "measurement_noise" in params
    noise = rd.number("measurement_noise", -1.0)
    if noise_given and not noise >= 0.0:
        raise ConfigError(f"[controller].measurement_noise must be >= 0, got {noise!r}")
    rate: float | None = ctx.rate_max
    if "rate_max" in params or rate is not None:
        rate = rd.positive("rate_max", math.inf if rate is None else rate)
    pv_sigma = rd.positive("preview_smoothing", PREVIEW_SMOOTHING_PER_BANDWIDTH / omega)
    pv_memory = rd.number("preview_memory", PREVIEW_MEMORY_PER_SMOOTHING * pv_sigma)
    if not pv_memory >= 0.0:
        raise ConfigError(f"[controller].preview_memory must be >= 0, got {pv_memory!r}")
    rd.done()
    if any(v != int(v) for v in points):
        raise ConfigError(f"[controller].nn_points must be whole numbers, got {list(points)}")
    npts = [int(v) for v in points]
    if theta == 0.0:
        npts[2] = 1  # no dead time: every delay factor gives the same unit
    factors = bank_grid((nn_span[0], nn_span[1], nn_span[2]), (npts[0], npts[1], npts[2]))
    if not adapt:
        factors = [(1.0, 1.0, 1.0)]

    ulo_plan, uhi_plan = _limits(ctx, plan_margin)
    ulo, uhi = _limits(ctx, clip_margin)
    # reference model (the learning gate): nominal lags, the shortest candidate dead time
    t_min = min(f[2] for f in factors)
    ref_model = _reference_model(model, tau1, theta * t_min)
    ref = discretise(ref_model, h)
    a_ss, _, c_ss, _ = tf2ss(np.asarray(ref_model.num), np.asarray(ref_model.den))
    ref_o = np.zeros((2, 2))
    ref_o[0, : a_ss.shape[0]] = c_ss[0]
    ref_o[1, : a_ss.shape[0]] = (c_ss @ a_ss)[0]

    x_ref = X_HEAD
    x_bank = x_ref + ref.state_size
    p_ref = P_SIZE
    p_bank = p_ref + ref.params.size
    bank = bank_design(
        model=model,
        dt=h,
        omega_o=omega_o,
        omega_p=omega_p,
        memory=memory,
        zero_floor=ZERO_FLOOR_PER_BANDWIDTH * omega,
        ramp=disturbance_model == "ramp",
        factors=factors,
        p_base=p_bank,
        x_base=x_bank,
    )
    head = np.zeros(P_SIZE)
    head[P_DT] = h
    head[[P_ULO_PLAN, P_UHI_PLAN, P_ULO, P_UHI]] = ulo_plan, uhi_plan, ulo, uhi
    head[P_V_EPS] = 1e-3 * span if bounded else 1e-6
    head[P_K_SW] = span if bounded else math.inf
    head[[P_C_T, P_K_S]] = c_t, k_s
    head[P_SP_THRESHOLD] = threshold
    if not bounded and "setpoint_threshold" not in params:
        head[P_SP_RELATIVE] = SETPOINT_THRESHOLD_UNBOUNDED
    head[P_SP_ALPHA] = -math.expm1(-h / t_f)
    head[[P_TOLERANCE, P_FLOOR, P_HYST, P_GATE]] = tolerance, NN_FLOOR, NN_HYSTERESIS, NN_GATE
    head[P_TAU1] = tau1
    head[P_ADAPT] = 1.0 if adapt else 0.0
    head[P_REF_O : P_REF_O + 4] = ref_o.ravel()
    head[P_REF_KINV] = 1.0 / ref_model.dc_gain
    head[P_BUMP_DECAY] = bumpless_decay(ctx.bumpless_time, h)
    head[P_ORDER] = float(n)
    head[P_RATE] = math.inf if rate is None else rate
    head[P_RATE_PLAN] = math.inf if rate is None else rate * (1.0 - plan_margin)
    head[P_NOISE] = noise if noise_given else -1.0
    head[P_NOISE_LAMBDA] = math.exp(-h / memory)
    head[P_NOISE_Z] = noise_z
    head[P_RES_FILTER] = t_r / h
    # preview: the smoother's window reaches W = 4σ_s around the longest candidate dead time
    # ahead, and W − (shortest dead time) into the past
    width = PREVIEW_WINDOW_SIGMAS * pv_sigma
    head[P_PV_SIGMA] = pv_sigma
    head[P_PV_WIDTH] = width
    theta_max = theta * max(f[2] for f in factors)
    capacity = math.ceil((theta_max + 0.5 * h + width) / h) + 1
    past = max(1, math.ceil((width - theta * t_min) / h) + 1)
    n_hist = past + capacity + 1
    head[P_PV_BETA] = -math.expm1(-h / pv_memory) if pv_memory > 0.0 else 1.0
    x_pv = x_bank + bank.state_size
    x_hist = x_pv + 1 + capacity
    pvec = np.concatenate([head, ref.params, bank.params])
    qhead = np.zeros(Q_SIZE, dtype=np.int64)
    qhead[[Q_REF, Q_REF_END, Q_XREF, Q_XREF_END]] = p_ref, p_bank, x_ref, x_bank
    qhead[Q_BANK] = p_bank
    qhead[Q_QBANK] = Q_SIZE
    qhead[[Q_PV, Q_HIST, Q_HIST_N, Q_HIST_PAST]] = x_pv, x_hist, n_hist, past
    qvec = np.concatenate([qhead, bank.offsets])
    used: dict[str, Any] = {
        "model_class": model_class,
        "reduced_model": {
            "num": list(model.num), "den": list(model.den), "dead_time": theta,
            "order": n, "dominant_time": tau1,
        },
        "bandwidth": omega,
        "observer_bandwidth": omega_o,
        "preview_observer_bandwidth": omega_p,
        "tail_rate": c_t,
        "reaching_rate": k_s,
        "rate_max": rate,
        "rate_plan": None if rate is None else rate * (1.0 - plan_margin),
        "rules": {
            "bandwidth": "2/θ (θ >= 20·dt)",
            "observer_bandwidth": "1·bandwidth",
            "preview_observer_bandwidth": "0.5·bandwidth (while a setpoint is previewed)",
            "tail_rate": "2·bandwidth",
            "reaching_rate": "1·bandwidth",
            "plan/clip margins": "3 % / 1 % of the pump range; the plan uses (1 − 3 %) of the "
            "rate limit",
            "setpoint_threshold": "1 % of the output range k·(u_max − u_min); without pump limits "
            "5 % of the largest setpoint excursion so far",
            "setpoint_filter_time": "τ1 (1/|p| of the slowest non-zero pole)",
            "nn_units": "gain ±20 % (3), lags ±20 % (5), dead time ±30 % (5) around the model",
            "nn_memory": "τ1",
            "nn_consistency": "J_j − min J <= nn_tolerance·(min J − N̂)₊ + (5e-4·|Δr|)² "
            "+ z²·(1 − λ)·σ̂²",
            "nn_hysteresis": "5e-3·|Δr|",
            "nn_gate": "|dy_ref/dt| > 0.05·|Δr|/τ1 (nominal lags, dead time 0.7·θ)",
            "measurement_noise": "estimated online from the second differences of the nominal "
            "unit's residual (memory τ1), unless given",
            "preview_smoothing": "1/bandwidth (σ of the Gaussian smoother of a previewed setpoint)",
            "preview_memory": "preview_smoothing/2 (forgetting time of the plan's forecast mean)",
            "preview_window": "4·preview_smoothing either side",
        },
        "plan_margin": plan_margin,
        "clip_margin": clip_margin,
        "plan_limits": [ulo_plan, uhi_plan],
        "output_limits": [ulo, uhi],
        "switching_gain": head[P_K_SW],
        "setpoint_threshold": threshold,
        "setpoint_filter_time": t_f,
        "nn": adapt,
        "nn_span": list(nn_span),
        "nn_points": npts,
        "nn_memory": memory,
        "nn_tolerance": tolerance,
        "nn_noise_z": noise_z,
        "disturbance_model": disturbance_model,
        "residual_filter_time": t_r,
        "measurement_noise": noise if noise_given else "estimated",
        "nn_units": [list(f) for f in bank.factors],
        "bumpless_fade_time": ctx.bumpless_time,
        "preview_smoothing": pv_sigma,
        "preview_memory": pv_memory,
        "preview_window": width,
        "preview_capacity": capacity,
        **{f"nn_{key}": value for key, value in bank.report.items()},
    }
    size = x_hist + n_hist
    return ControllerSpec(
        "improved", improved_update, pvec, np.zeros(size), used, qvec,
        signals=lambda state: improved_signals(pvec, qvec, state),
        preview=(x_pv, capacity),
    )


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
