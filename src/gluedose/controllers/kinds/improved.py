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

State layout
------------
The parameter, offset and state layout (``P_*``, ``Q_*``, ``X_*``) and :func:`improved_signals`,
which decodes a snapshot (``controller.signals()``), are in
:mod:`gluedose.controllers._improved_layout`; the sample kernel :func:`improved_update` in
:mod:`gluedose.controllers._improved_kernel`, the preview's in
:mod:`gluedose.controllers._improved_preview`, the bank's and the surface's in
:mod:`gluedose.controllers._improved_bank` and :mod:`gluedose.controllers._improved_surface`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import tf2ss

from gluedose.controllers._improved_bank import (
    bank_design,
    bank_grid,
    phase_coefficients,
)
from gluedose.controllers._improved_kernel import improved_update, noise_update, setpoint_filter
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
    P_PV_BETA,
    P_PV_SIGMA,
    P_PV_WIDTH,
    P_RATE,
    P_RATE_PLAN,
    P_REF_KINV,
    P_REF_O,
    P_RES_FILTER,
    P_SIZE,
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
    Q_HIST,
    Q_HIST_N,
    Q_HIST_PAST,
    Q_PV,
    Q_QBANK,
    Q_REF,
    Q_REF_END,
    Q_SIZE,
    Q_XREF,
    Q_XREF_END,
    X_HEAD,
    X_HIST_HEAD,
    X_NCOUNT,
    X_NVAR,
    X_PLAN_FILLED,
    improved_signals,
)
from gluedose.controllers._improved_preview import plan_update, preview_target
from gluedose.controllers._protocol import ControllerSpec, bumpless_decay
from gluedose.controllers._registry import DesignContext, ParamReader, register_kind
from gluedose.controllers._simc import split_lags
from gluedose.errors import ConfigError
from gluedose.plants import DiscretePlant, LinearModel, discretise, is_real_pole

#: The kind's own names and those its tests and documentation import from here (the kernels
#: and layout live in the private modules named in the module docstring).
__all__ = [
    "P_NOISE",
    "Q_HIST",
    "Q_HIST_N",
    "X_HIST_HEAD",
    "X_NCOUNT",
    "X_NVAR",
    "X_PLAN_FILLED",
    "build_improved",
    "improved_signals",
    "improved_update",
    "noise_update",
    "plan_update",
    "preview_target",
    "reduced_model",
    "setpoint_filter",
]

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


#: The rule of every default, as ``parameters["rules"]`` reports it (the docs render them).
RULES: dict[str, str] = {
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
}


@dataclass(frozen=True, slots=True)
class _Settings:
    """The ``[controller]`` parameters of kind ``improved``, every default resolved."""

    omega: float
    omega_o: float
    omega_p: float
    c_t: float
    k_s: float
    plan_margin: float
    clip_margin: float
    threshold: float
    t_f: float
    adapt: bool
    nn_span: tuple[float, ...]
    npts: list[int]
    memory: float
    tolerance: float
    noise_z: float
    t_r: float
    disturbance_model: str
    noise_given: bool
    noise: float
    rate: float | None
    pv_sigma: float
    pv_memory: float


def _settings(params: Mapping[str, Any], ctx: DesignContext, model: LinearModel,
              out_span: float) -> _Settings:
    """Read ``params`` with the defaults of the rules (module docstring); ConfigError if bad.

    ``out_span``: the output range the pump spans (the setpoint threshold's scale).
    """
    rd = ParamReader("improved", params)
    tau1 = model.dominant_time
    theta_eff = max(model.dead_time, MIN_DEAD_TIME_SAMPLES * ctx.dt)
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
    bounded = math.isfinite(ctx.u_max - ctx.u_min)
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
    if model.dead_time == 0.0:
        npts[2] = 1  # no dead time: every delay factor gives the same unit
    return _Settings(omega, omega_o, omega_p, c_t, k_s, plan_margin, clip_margin, threshold,
                     t_f, adapt, nn_span, npts, memory, tolerance, noise_z, t_r,
                     disturbance_model, noise_given, noise, rate, pv_sigma, pv_memory)


def _header(s: _Settings, ctx: DesignContext, relative_threshold: bool, tau1: float,
            order: int, ref_model: LinearModel, ref_o: np.ndarray, width: float) -> np.ndarray:
    """The parameter vector's header ``P_*`` (:mod:`gluedose.controllers._improved_layout`)."""
    h = ctx.dt
    span = ctx.u_max - ctx.u_min
    bounded = math.isfinite(span)
    ulo_plan, uhi_plan = _limits(ctx, s.plan_margin)
    ulo, uhi = _limits(ctx, s.clip_margin)
    head = np.zeros(P_SIZE)
    head[P_DT] = h
    head[[P_ULO_PLAN, P_UHI_PLAN, P_ULO, P_UHI]] = ulo_plan, uhi_plan, ulo, uhi
    head[P_V_EPS] = 1e-3 * span if bounded else 1e-6
    head[P_K_SW] = span if bounded else math.inf
    head[[P_C_T, P_K_S]] = s.c_t, s.k_s
    head[P_SP_THRESHOLD] = s.threshold
    if relative_threshold:
        head[P_SP_RELATIVE] = SETPOINT_THRESHOLD_UNBOUNDED
    head[P_SP_ALPHA] = -math.expm1(-h / s.t_f)
    head[[P_TOLERANCE, P_FLOOR, P_HYST, P_GATE]] = s.tolerance, NN_FLOOR, NN_HYSTERESIS, NN_GATE
    head[P_TAU1] = tau1
    head[P_ADAPT] = 1.0 if s.adapt else 0.0
    head[P_REF_O : P_REF_O + 4] = ref_o.ravel()
    head[P_REF_KINV] = 1.0 / ref_model.dc_gain
    head[P_BUMP_DECAY] = bumpless_decay(ctx.bumpless_time, h)
    head[P_ORDER] = float(order)
    head[P_RATE] = math.inf if s.rate is None else s.rate
    head[P_RATE_PLAN] = math.inf if s.rate is None else s.rate * (1.0 - s.plan_margin)
    head[P_NOISE] = s.noise if s.noise_given else -1.0
    head[P_NOISE_LAMBDA] = math.exp(-h / s.memory)
    head[P_NOISE_Z] = s.noise_z
    head[P_RES_FILTER] = s.t_r / h
    head[P_PV_SIGMA] = s.pv_sigma
    head[P_PV_WIDTH] = width
    head[P_PV_BETA] = -math.expm1(-h / s.pv_memory) if s.pv_memory > 0.0 else 1.0
    return head


def _gate_reference(model: LinearModel, tau1: float, t_min: float,
                    h: float) -> tuple[LinearModel, DiscretePlant, np.ndarray]:
    """The learning gate's reference model, discretised, and its O = [C; CA] (2×2, padded).

    Nominal lags and the shortest candidate dead time (factor ``t_min``).
    """
    ref_model = _reference_model(model, tau1, model.dead_time * t_min)
    ref = discretise(ref_model, h)
    a_ss, _, c_ss, _ = tf2ss(np.asarray(ref_model.num), np.asarray(ref_model.den))
    ref_o = np.zeros((2, 2))
    ref_o[0, : a_ss.shape[0]] = c_ss[0]
    ref_o[1, : a_ss.shape[0]] = (c_ss @ a_ss)[0]
    return ref_model, ref, ref_o


@register_kind(
    "improved",
    "time-optimal sliding surface within the pump limits (and its rate limit) + candidate-plant "
    "NN observer with delayed input and prediction + setpoint TD",
    update=improved_update,
)
def build_improved(params: Mapping[str, Any], ctx: DesignContext) -> ControllerSpec:
    """Spec of kind ``improved``; every default follows a rule of the module docstring."""
    model, model_class = reduced_model(ctx.model)
    theta = model.dead_time
    tau1 = model.dominant_time
    h = ctx.dt
    n, a0, a1, b = phase_coefficients(model)
    kinv = a0 / b
    span = ctx.u_max - ctx.u_min
    # output range of the pump: k·span, or for an integrating model kv·span·τ1 (kv = b/a1 or b)
    kv = b / a1 if n == 2 else b
    out_span = span / kinv if kinv > 0.0 else kv * span * tau1
    s = _settings(params, ctx, model, out_span)
    npts = s.npts
    factors = bank_grid((s.nn_span[0], s.nn_span[1], s.nn_span[2]), (npts[0], npts[1], npts[2]))
    if not s.adapt:
        factors = [(1.0, 1.0, 1.0)]
    t_min = min(f[2] for f in factors)
    ref_model, ref, ref_o = _gate_reference(model, tau1, t_min, h)

    x_ref = X_HEAD
    x_bank = x_ref + ref.state_size
    p_ref = P_SIZE
    p_bank = p_ref + ref.params.size
    bank = bank_design(
        model=model,
        dt=h,
        omega_o=s.omega_o,
        omega_p=s.omega_p,
        memory=s.memory,
        zero_floor=ZERO_FLOOR_PER_BANDWIDTH * s.omega,
        ramp=s.disturbance_model == "ramp",
        factors=factors,
        p_base=p_bank,
        x_base=x_bank,
    )
    # preview: the smoother's window reaches W = 4σ_s around the longest candidate dead time
    # ahead, and W − (shortest dead time) into the past
    width = PREVIEW_WINDOW_SIGMAS * s.pv_sigma
    relative = not math.isfinite(span) and "setpoint_threshold" not in params
    head = _header(s, ctx, relative, tau1, n, ref_model, ref_o, width)
    theta_max = theta * max(f[2] for f in factors)
    capacity = math.ceil((theta_max + 0.5 * h + width) / h) + 1
    past = max(1, math.ceil((width - theta * t_min) / h) + 1)
    n_hist = past + capacity + 1
    x_pv = x_bank + bank.state_size
    x_hist = x_pv + 1 + capacity
    pvec = np.concatenate([head, ref.params, bank.params])
    qhead = np.zeros(Q_SIZE, dtype=np.int64)
    qhead[[Q_REF, Q_REF_END, Q_XREF, Q_XREF_END]] = p_ref, p_bank, x_ref, x_bank
    qhead[Q_BANK] = p_bank
    qhead[Q_QBANK] = Q_SIZE
    qhead[[Q_PV, Q_HIST, Q_HIST_N, Q_HIST_PAST]] = x_pv, x_hist, n_hist, past
    qvec = np.concatenate([qhead, bank.offsets])
    rate = s.rate
    used: dict[str, Any] = {
        "model_class": model_class,
        "reduced_model": {
            "num": list(model.num), "den": list(model.den), "dead_time": theta,
            "order": n, "dominant_time": tau1,
        },
        "bandwidth": s.omega,
        "observer_bandwidth": s.omega_o,
        "preview_observer_bandwidth": s.omega_p,
        "tail_rate": s.c_t,
        "reaching_rate": s.k_s,
        "rate_max": rate,
        "rate_plan": None if rate is None else rate * (1.0 - s.plan_margin),
        "rules": dict(RULES),
        "plan_margin": s.plan_margin,
        "clip_margin": s.clip_margin,
        "plan_limits": list(_limits(ctx, s.plan_margin)),
        "output_limits": list(_limits(ctx, s.clip_margin)),
        "switching_gain": head[P_K_SW],
        "setpoint_threshold": s.threshold,
        "setpoint_filter_time": s.t_f,
        "nn": s.adapt,
        "nn_span": list(s.nn_span),
        "nn_points": npts,
        "nn_memory": s.memory,
        "nn_tolerance": s.tolerance,
        "nn_noise_z": s.noise_z,
        "disturbance_model": s.disturbance_model,
        "residual_filter_time": s.t_r,
        "measurement_noise": s.noise if s.noise_given else "estimated",
        "nn_units": [list(f) for f in bank.factors],
        "bumpless_fade_time": ctx.bumpless_time,
        "preview_smoothing": s.pv_sigma,
        "preview_memory": s.pv_memory,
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
