"""The NN-augmented observer of kind ``improved``: a network of candidate-model observers.

References
----------
.. [M65] D. T. Magill, "Optimal adaptive estimation of sampled stochastic processes", IEEE
   Trans. Automatic Control 10 (1965) 434-439: a bank of observers, one per candidate model,
   weighted by the Gaussian likelihood of their residuals (multiple-model adaptive estimation).
.. [Sp90] D. F. Specht, "Probabilistic neural networks", Neural Networks 3 (1990) 109-118: the
   same computation read as a Gaussian radial-basis network used as a classifier.
.. [NB97] K. S. Narendra, J. Balakrishnan, "Adaptive control using multiple models", IEEE Trans.
   Automatic Control 42 (1997) 171-187: switching to the model of least forgotten residual
   energy J_j, with hysteresis.
.. [ZG14] S. Zhao, Z. Gao, "Modified active disturbance rejection control for time-delay
   systems", ISA Transactions 53 (2014) 882-888: the extended state observer fed with the
   *delayed* applied input u(t − τ).
.. [NC07] J. E. Normey-Rico, E. F. Camacho, *Control of Dead-time Processes*, Springer 2007,
   ch. 5-7: the predictor x(t + τ) = x0(t) + e^(Aτ)·(x(t) − xτ(t)) + ∫ disturbance, i.e. a
   Smith predictor whose correction is an observer state.
.. [FPW98] G. F. Franklin, J. D. Powell, M. Workman, *Digital Control of Dynamic Systems*,
   3rd ed., §8.2.2: the current estimator (gain by Ackermann's formula).

What the network is
-------------------
The paper's NNSO adds an RBF network f̂ = Ŵᵀσ(x̂) to a state observer so that the observer can
represent what its linear model misses. On the real plant what the model misses is the plant
itself — a dead time, a gain and lags that are each uncertain by 20-30 % — and the controller
must know which plant it drives within about three seconds of the first response (the LP
study in the docstring of :mod:`gluedose.controllers.kinds.improved`). A gradient law on weights of
a state-space RBF cannot separate a delay error from a gain error in that time; a network whose
hidden units are *candidate plants* can. Unit j is a complete delayed-input observer [ZG14] of
the candidate G_j(s) = k·g_j·e^(−θ·t_j·s)/((τ1·c_j·s + 1)(τ2·c_j·s + 1)) on a grid
(g_j, c_j, t_j) that spans the uncertainty box. Its activation is the Gaussian of its
residual energy, σ_j = exp(−N·J_j/(2s²)), the likelihood of [M65]; normalised over j it is the
posterior of the candidate, which is [Sp90]'s reading of the same formula as an RBF network.
The observer's output — state, total disturbance and prediction — is that of the unit the
selector picks (:func:`bank_select`); the selection rule works on the J_j directly (the
Gaussian is monotone in J_j, so no exponential is ever evaluated).

Learning is gated to setpoint transitions: J_j is updated (forgetting time T_J) only while the
setpoint's response passes through the plant, where the excitation is known and dominates;
between transitions the J_j are frozen, so a load disturbance — which every candidate explains
equally well through its own disturbance state — can neither teach nor confuse the network.

Model classes. A unit is the candidate plant b_j/(s² + a1_j·s + a0_j)·e^(−θ_j s) (second order:
real lags, a complex pair, or a pole at 0) or b_j/(s + a0_j)·e^(−θ_j s) (first order, a0_j = 0
for a pure integrator). The lag factor c_j scales every time constant of the non-integrating
part, den(s) = s^m·D(s) → s^m·D(c_j·s)/c_j^m·… (same static gain, or the same velocity gain of an
integrating plant; ωn/c_j for a complex pair, the same ζ); the gain factor scales b. A first-
order unit is stored in the same two-state blocks with the second state identically zero
(Φ, Γ, C, M padded with zeros), so one kernel serves both orders.

Noise. The score is the forgotten energy of the *filtered* residual r_f (first order, time
constant T_r; T_r = 0 is the raw residual): the model mismatch a wrong unit shows is slow (the
loop's bandwidth), the flowmeter noise is white, so the filter keeps the one and removes most
of the other from every J_j (the same noise enters every unit, so it mostly cancels between
them; what it adds to min J would otherwise widen the relative consistency band). The noise
level itself (σ̂, estimated by the controller) sets two terms of the selection:

* the noise floor N̂ (the part of every J_j the noise explains) is taken off min J before the
  relative tolerance is applied;
* an absolute band z²·(1 − λ)·σ̂² is added: the log-likelihood ratio Σ(r_j² − r_min²)/(2σ̂²) of
  a unit against the best one, whose noise part has standard deviation √2 per √(Σ m²/σ̂²), is
  below z²/2 for the true unit with the probability of a z-sigma event [M65].

Unit j (all in the tf2ss coordinates of :func:`gluedose.plants.discretise`):

    models advance with the applied u:  x0_j (delay-free), xτ_j (with dead time θ_j)
    ESO on the residual output, disturbance d_j in input units [ZG14]:
      ζ⁻ = Φ_j·ζ + Γ_j·d̂,   r_j = y − C·xτ_j − C·ζ⁻   (a-priori residual)
      [ζ; d̂] = [ζ⁻; d̂] + M_j·r_j                      (current estimator [FPW98]; while the
                                                      setpoint is previewed the gain Mp_j of
                                                      poles at e^(−ω_p·h), ``U_MP``)
    filter:     r_f ← r_f + α_r·(r_j − r_f),  α_r = 1 − exp(−h/T_r)
    score:      J_j ← λ·J_j + (1 − λ)·r_f²,  λ = exp(−gate·h/T_J)
    prediction: x_p = x0_j + Φτ_j·ζ + Γτ_j·d̂,  [ŷp, dŷp/dt] = O_j·x_p   [NC07]

with Φτ_j, Γτ_j the one-step ZOH matrices of the delay-free model at step θ_j and O_j = [C; CA]
the map to the phase variables (y, ẏ). With the ramp disturbance model (option) the extended
state is (d̂, dḋ): ζ⁻ = Φ·ζ + Γ·d̂ + Γr·dḋ, d̂⁻ = d̂ + h·dḋ, the prediction adds Γτr·dḋ
(Γr = ∫0^h e^(A(h−s))·B·s ds, Γτr the same over θ_j), n + 2 estimator poles at e^(−ω_o·h), and
the law meets the disturbance of now, d̂ + θ_j·dḋ (:func:`unit_disturbance`); with the constant
model dḋ and its gain are 0 and every added term is an exact 0.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm
from scipy.signal import tf2ss

from gluedose._kernel import kernel, single_threaded_blas
from gluedose.controllers._improved_surface import MODE_SIZE, mode_block
from gluedose.controllers._nnso import _ackermann_current
from gluedose.errors import ConfigError
from gluedose.plants import (
    LinearModel,
    discretise,
    plant_advance,
    plant_hold,
    plant_output,
)

# Bank float header (at p[base]):
BH_LAMBDA = 0  # score forgetting per sample at gate 1, λ = exp(−h/T_J)
BH_DT = 1  # sample time h [s]
BH_SIZE = 2

# Bank integer header (at q[qbase]):
QH_N = 0  # number of units
QH_NOMINAL = 1  # index of the unit of the nominal model (g = c = t = 1)
QH_SIZE = 2

# Integer block of unit j, at q[qbase + QH_SIZE + j·UQ]: where its arrays sit in p and x
Q_PF, Q_PD, Q_PDE = 0, 1, 2  # plant-kernel parameter slices: free [PF, PD), delayed [PD, PDE)
Q_XF, Q_XD, Q_XE = 3, 4, 5  # state slices: free model [XF, XD), delayed model [XD, XE)
Q_XS = 6  # start of the unit's observer state block
UQ = 7

# Float block of unit j, at p[base + BH_SIZE + j·UB]:
U_KINV, U_A0, U_A1, U_B = 0, 1, 2, 3  # 1/k = a0/b (0: integrating), phase-variable a0, a1, b
U_ORDER = 4  # 1 or 2
U_MODES = 5  # mode block of the surface (:func:`._improved_surface.mode_block`, 7 floats):
#              the model's for second order, (e1, ė1) with poles 0, −a0 for first order
U_PHI = U_MODES + MODE_SIZE  # Φ (2×2, row-major), one sample, delay-free model
U_GAM = U_PHI + 4  # Γ (2), the same
U_PHIT = U_GAM + 2  # Φτ (2×2): delay-free model over one dead time θ_j
U_GAMT = U_PHIT + 4  # Γτ (2)
U_M = U_GAMT + 2  # current-estimator gain M (4): ζ1, ζ2, d̂, dḋ (the last 0: constant model)
U_O = U_M + 4  # O = [C; CA] (2×2): tf2ss state → (y, ẏ)
U_C = U_O + 4  # C (2)
U_FACTORS = U_C + 2  # g_j, c_j, t_j (reported; not used by the kernels)
U_XHOLD = U_FACTORS + 3  # (I − Φ)⁻¹Γ (2): model state at rest per unit input (0: integrating)
U_XNULL = U_XHOLD + 2  # state at rest with unit output and no input (integrating), else 0
U_GAMR = U_XNULL + 2  # Γr (2) = ∫0^h e^(A(h−s))·B·s ds: response to a unit-slope ramp input
U_GAMTR = U_GAMR + 2  # Γτr (2): the same over one dead time θ_j
U_THETA = U_GAMTR + 2  # dead time θ_j [s]
U_MP = U_THETA + 1  # current-estimator gain while previewing (4; poles at −ω_p, module docstring)
UB = U_MP + 4

# Observer state block of unit j, at x[q[unit + Q_XS]]:
S_ZETA = 0  # ζ (2): residual state (the plant state minus the delayed model's)
S_D = 2  # d̂: total disturbance in input units
S_J = 3  # score J_j (forgotten residual energy) [output units²]
S_RES = 4  # a-priori residual r_j of the last sample [output units]
S_RF = 5  # filtered residual r_f [output units]
S_DD = 6  # rate dḋ of the total disturbance (ramp model; 0 for the constant model) [1/s]
SB = 7

N_STATES = 2


@dataclass(frozen=True, slots=True)
class BankDesign:
    """Build-time result of :func:`bank_design`.

    Attributes
    ----------
    params : numpy.ndarray
        Float header, unit blocks and the plant-kernel vectors (from ``p_base`` in the
        controller's parameter vector).
    offsets : numpy.ndarray
        Integer header and unit blocks (placed in the controller's offsets ``q`` by the caller);
        the positions inside are absolute in the controller's ``p`` and ``x``.
    state_size : int
        Number of state slots the bank uses, starting at ``x_base``.
    factors : list of tuple
        (g_j, c_j, t_j) of every unit.
    nominal : int
        Index of the nominal unit.
    report : dict
        Engineering values for the spec's ``parameters``.
    """

    params: np.ndarray
    offsets: np.ndarray
    state_size: int
    factors: list[tuple[float, float, float]]
    nominal: int
    report: dict[str, Any]


def bank_grid(
    span: tuple[float, float, float], points: tuple[int, int, int]
) -> list[tuple[float, float, float]]:
    """Grid of (gain, lag, delay) factors: ``points[i]`` values evenly in 1 ± ``span[i]``."""
    axes = []
    for s, n in zip(span, points, strict=True):
        if n < 1 or (n > 1 and not 0.0 <= s < 1.0):
            raise ConfigError(f"bank axis needs points >= 1 and 0 <= span < 1, got {n}, {s}")
        if n % 2 == 0:
            raise ConfigError(f"bank axis needs an odd number of points (nominal inside), got {n}")
        axes.append(np.linspace(1.0 - s, 1.0 + s, n) if n > 1 else np.array([1.0]))
    return [(float(g), float(c), float(t)) for g, c, t in itertools.product(*axes)]


def scaled_model(model: LinearModel, g: float, c: float, t: float) -> LinearModel:
    """Candidate (g, c, t) around ``model``: gain × g, time constants × c, dead time × t.

    ``model`` has a constant numerator and a denominator s^m·D(s) with D(0) ≠ 0 (m = 0 or 1);
    the candidate is g·num/(s^m·D(c·s)), which keeps the static gain (or the velocity gain of
    an integrating model) and the damping of a complex pair.
    """
    den = np.array(model.den, dtype=float)
    m = 0
    while m < den.size - 1 and den[-1 - m] == 0.0:
        m += 1
    core = den[: den.size - m]
    powers = c ** np.arange(core.size - 1, -1, -1, dtype=float)
    scaled = np.concatenate([core * powers, np.zeros(m)])
    return LinearModel(tuple(g * v for v in model.num), tuple(float(v) for v in scaled),
                       model.dead_time * t)


def phase_coefficients(model: LinearModel) -> tuple[int, float, float, float]:
    """(n, a0, a1, b) of ``model`` in phase variables: ÿ + a1·ẏ + a0·y = b·u (n = 2) or
    ẏ + a0·y = b·u (n = 1, a1 = 0)."""
    den = [float(v) for v in model.den]
    while den and den[0] == 0.0:
        den.pop(0)
    lead = den[0]
    b = float(model.num[-1]) / lead
    if len(den) == 3:
        return 2, den[2] / lead, den[1] / lead, b
    if len(den) == 2:
        return 1, den[1] / lead, 0.0, b
    raise ConfigError(f"the bank needs a model of order 1 or 2, got den={list(model.den)}")


def bank_design(
    *,
    model: LinearModel,
    dt: float,
    omega_o: float,
    omega_p: float,
    memory: float,
    zero_floor: float,
    ramp: bool,
    factors: list[tuple[float, float, float]],
    p_base: int,
    x_base: int,
) -> BankDesign:
    """Design every unit of the bank around the reduced model (order 1 or 2, dead time θ).

    Parameters
    ----------
    model : LinearModel
        Nominal model: constant numerator, denominator of degree 1 or 2 (real, complex or one
        zero pole), dead time θ.
    dt : float
        Sample time h [s].
    omega_o : float
        Observer bandwidth [rad/s]: every unit's n + 1 estimator poles at e^(−ω_o·h).
    omega_p : float
        Observer bandwidth while the setpoint is previewed [rad/s] (the gain ``U_MP``).
    memory : float
        Score forgetting time T_J [s].
    ramp : bool
        Disturbance model of every observer: a ramp (d̂, dḋ; disturbance predicted over the
        dead time) instead of a constant (d̂).
    zero_floor : float
        |pole| given to the second pole of a first-order *integrating* unit's (e1, ė1) surface
        (:func:`._improved_surface.mode_block`) [rad/s].
    factors : list of (g, c, t)
        Gain, lag and delay factors of the units (see :func:`bank_grid`); must contain (1, 1, 1).
    p_base, x_base : int
        Where the bank's parameter block and state block start in the controller's vectors.

    Returns
    -------
    BankDesign
    """
    try:
        nominal = factors.index((1.0, 1.0, 1.0))
    except ValueError:
        raise ConfigError("the bank must contain the nominal model (1, 1, 1)") from None
    nu = len(factors)
    head = np.array([math.exp(-dt / memory), dt], dtype=np.float64)
    blocks = np.zeros((nu, UB))
    iblocks = np.zeros((nu, UQ), dtype=np.int64)
    arrays: list[np.ndarray] = []
    poff = p_base + BH_SIZE + nu * UB
    xoff = x_base + nu * SB  # observer blocks first, then the model states
    for j, (g, c, t) in enumerate(factors):
        unit = scaled_model(model, g, c, t)
        n, a0, a1, b = phase_coefficients(unit)
        th = unit.dead_time
        free = discretise(unit.without_delay(), dt)
        delayed = discretise(unit, dt)
        horizon = discretise(unit.without_delay(), th) if th > 0.0 else None
        phi_n, gam_n, _, c_n = free.zoh_blocks()
        if horizon is None:
            phit_n, gamt_n = np.eye(n), np.zeros(n)
        else:
            phit_n, gamt_n, _, _ = horizon.zoh_blocks()
        a_ss, b_ss, c_ss, _ = tf2ss(np.asarray(unit.num), np.asarray(unit.den))
        gamr_n = _ramp_response(a_ss, b_ss[:, 0], dt)
        gamtr_n = _ramp_response(a_ss, b_ss[:, 0], th) if th > 0.0 else np.zeros(n)
        ne = n + (2 if ramp else 1)  # ζ, d̂ (, dḋ)
        aug = np.zeros((ne, ne))
        aug[:n, :n] = phi_n
        aug[:n, n] = gam_n
        aug[n, n] = 1.0
        if ramp:
            # d̂⁺ = d̂ + h·dḋ,  ζ⁺ = Φζ + Γd̂ + Γr·dḋ
            aug[:n, n + 1] = gamr_n
            aug[n, n + 1] = dt
            aug[n + 1, n + 1] = 1.0
        c_aug = np.append(c_n, np.zeros(ne - n))[None, :]
        m_n = _ackermann_current(aug, c_aug, np.full(ne, math.exp(-omega_o * dt)))
        m_p = _ackermann_current(aug, c_aug, np.full(ne, math.exp(-omega_p * dt)))
        # two-state blocks; a first-order unit's second state is identically zero
        phi, gam, cvec = np.zeros((2, 2)), np.zeros(2), np.zeros(2)
        phit, gamt, obs = np.zeros((2, 2)), np.zeros(2), np.zeros((2, 2))
        gain_m = np.zeros(4)
        phi[:n, :n], gam[:n], cvec[:n] = phi_n, gam_n, c_n
        phit[:n, :n], gamt[:n] = phit_n, gamt_n
        obs[0, :n], obs[1, :n] = c_ss[0], (c_ss @ a_ss)[0]
        gain_m[:n], gain_m[2] = m_n[:n], m_n[n]
        gain_p = np.zeros(4)
        gain_p[:n], gain_p[2] = m_p[:n], m_p[n]
        gamr, gamtr = np.zeros(2), np.zeros(2)
        if ramp:
            gain_m[3] = m_n[n + 1]
            gain_p[3] = m_p[n + 1]
            gamr[:n], gamtr[:n] = gamr_n, gamtr_n
        integrating = a0 == 0.0
        x_hold, x_null = np.zeros(2), np.zeros(2)
        if integrating:
            # state at rest with unit output and no input: A·x = 0, C·x = 1
            sol, *_ = np.linalg.lstsq(np.vstack([a_ss, c_ss]), np.append(np.zeros(n), 1.0),
                                      rcond=None)
            x_null[:n] = sol
        else:
            x_hold[:n] = np.linalg.solve(np.eye(n) - phi_n, gam_n)
        if n == 2:
            modes = mode_block(a0, a1, b)
        else:
            modes = mode_block(0.0, a0, b, zero_floor)
        blk = blocks[j]
        blk[[U_KINV, U_A0, U_A1, U_B, U_ORDER]] = a0 / b, a0, a1, b, float(n)
        blk[U_MODES : U_MODES + MODE_SIZE] = modes
        blk[U_PHI : U_PHI + 4] = phi.ravel()
        blk[U_GAM : U_GAM + 2] = gam
        blk[U_PHIT : U_PHIT + 4] = phit.ravel()
        blk[U_GAMT : U_GAMT + 2] = gamt
        blk[U_M : U_M + 4] = gain_m
        blk[U_MP : U_MP + 4] = gain_p
        blk[U_GAMR : U_GAMR + 2] = gamr
        blk[U_GAMTR : U_GAMTR + 2] = gamtr
        blk[U_THETA] = th
        blk[U_O : U_O + 4] = obs.ravel()
        blk[U_C : U_C + 2] = cvec
        blk[U_FACTORS : U_FACTORS + 3] = g, c, t
        blk[U_XHOLD : U_XHOLD + 2] = x_hold
        blk[U_XNULL : U_XNULL + 2] = x_null
        ib = iblocks[j]
        ib[Q_PF] = poff
        poff += free.params.size
        ib[Q_PD] = poff
        poff += delayed.params.size
        ib[Q_PDE] = poff
        arrays += [free.params, delayed.params]
        ib[Q_XF] = xoff
        xoff += free.state_size
        ib[Q_XD] = xoff
        xoff += delayed.state_size
        ib[Q_XE] = xoff
        ib[Q_XS] = x_base + j * SB
    params = np.concatenate([head, blocks.ravel(), *arrays])
    offsets = np.concatenate([np.array([nu, nominal], dtype=np.int64), iblocks.ravel()])
    report = {
        "unit_count": nu,
        "observer_poles_rad_s": -omega_o,
        "score_memory_s": memory,
        "disturbance_model": "ramp" if ramp else "constant",
        "nominal_estimator_gain_M": blocks[nominal, U_M : U_M + (4 if ramp else 3)].tolist(),
    }
    return BankDesign(params, offsets, xoff - x_base, list(factors), nominal, report)


def _ramp_response(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    """∫0^t e^(A(t−s))·B·s ds (Van Loan: exp of [[A, B, 0], [0, 0, 1], [0, 0, 0]]·t)."""
    n = a.shape[0]
    big = np.zeros((n + 2, n + 2))
    big[:n, :n] = a
    big[:n, n] = b
    big[n, n + 1] = 1.0
    with single_threaded_blas():
        e = expm(big * t)
    return np.asarray(e[:n, n + 1])


@kernel
def unit_offset(base: int, j: int) -> int:
    """Offset of unit j's float block in p (``base``: the bank's float block)."""
    return base + BH_SIZE + j * UB


@kernel
def unit_index(qbase: int, j: int) -> int:
    """Offset of unit j's integer block in q (``qbase``: the bank's integer block)."""
    return qbase + QH_SIZE + j * UQ


@kernel
def bank_observe(
    p: np.ndarray,
    q: np.ndarray,
    x: np.ndarray,
    base: int,
    qbase: int,
    y: float,
    u_applied: float,
    gate: float,
    alpha_r: float,
    start: bool,
    previewing: bool,
) -> None:
    """Advance every unit to this sample with the previous applied input and measurement y.

    ``previewing`` selects the estimator gain of a previewed setpoint (``U_MP``).

    ``start`` initialises instead, bumpless from any steady operating point: the models at
    rest under the applied input u0 = ``u_applied`` held forever (0 in a simulation; the
    runtime tracks the manual output before it switches to automatic), the rest of the output
    explained as a constant disturbance, d̂ = y/k_j − u0 with ζ = x_hold·d̂ + x_null·y, and
    J_j = 0. An integrating unit has no rest under a held input: the delayed model at 0 with u0
    in its pipe, the delay-free one ahead of it by that pipe (Γτ·u0), d̂ = −u0 and
    ζ = x_null·y — the model's ramp and the disturbance's cancel.
    """
    nu = q[qbase + QH_N]
    lam = 1.0 - gate * (1.0 - p[base + BH_LAMBDA])
    for j in range(nu):
        o = unit_offset(base, j)
        i = unit_index(qbase, j)
        s = q[i + Q_XS]
        pf = p[q[i + Q_PF] : q[i + Q_PD]]
        pd = p[q[i + Q_PD] : q[i + Q_PDE]]
        xf = x[q[i + Q_XF] : q[i + Q_XD]]
        xd = x[q[i + Q_XD] : q[i + Q_XE]]
        if start:
            x_unit = p[o + U_XHOLD : o + U_XHOLD + N_STATES]
            plant_hold(pf, xf, u_applied, x_unit)
            plant_hold(pd, xd, u_applied, x_unit)
            if p[o + U_KINV] == 0.0:
                # integrating: the delay-free model is the delayed one plus the input in the
                # pipe, one dead time of u0:  xf = xd + Γτ·u0  (xd = 0)
                for i in range(int(p[o + U_ORDER])):
                    xf[i] += p[o + U_GAMT + i] * u_applied
            dh = y * p[o + U_KINV] - u_applied
            x[s + S_ZETA] = x_unit[0] * dh + p[o + U_XNULL] * y
            x[s + S_ZETA + 1] = x_unit[1] * dh + p[o + U_XNULL + 1] * y
            x[s + S_D] = dh
            x[s + S_J] = 0.0
            x[s + S_RES] = 0.0
            x[s + S_RF] = 0.0
            x[s + S_DD] = 0.0
            continue
        plant_advance(pf, xf, u_applied)
        plant_advance(pd, xd, u_applied)
        z1, z2, dh = x[s + S_ZETA], x[s + S_ZETA + 1], x[s + S_D]
        dd = x[s + S_DD]
        # ζ⁻ = Φ·ζ + Γ·d̂ + Γr·dḋ,  d̂⁻ = d̂ + h·dḋ   (dḋ = 0 and M4 = 0: constant model)
        n1 = p[o + U_PHI] * z1 + p[o + U_PHI + 1] * z2 + p[o + U_GAM] * dh + p[o + U_GAMR] * dd
        n2 = (p[o + U_PHI + 2] * z1 + p[o + U_PHI + 3] * z2 + p[o + U_GAM + 1] * dh
              + p[o + U_GAMR + 1] * dd)
        # r = y − C·xτ − C·ζ⁻;   [ζ; d̂; dḋ] = [ζ⁻; d̂⁻; dḋ] + M·r
        res = y - plant_output(pd, xd) - (p[o + U_C] * n1 + p[o + U_C + 1] * n2)
        g = o + (U_MP if previewing else U_M)
        x[s + S_ZETA] = n1 + p[g] * res
        x[s + S_ZETA + 1] = n2 + p[g + 1] * res
        x[s + S_D] = dh + p[base + BH_DT] * dd + p[g + 2] * res
        x[s + S_DD] = dd + p[g + 3] * res
        # r_f ← r_f + α_r·(r − r_f);   J ← λ·J + (1 − λ)·r_f²
        if alpha_r >= 1.0:
            rf = res
        else:
            rf = x[s + S_RF] + alpha_r * (res - x[s + S_RF])
        x[s + S_RF] = rf
        x[s + S_J] = lam * x[s + S_J] + (1.0 - lam) * rf * rf
        x[s + S_RES] = res


@kernel
def bank_predict(
    p: np.ndarray, q: np.ndarray, x: np.ndarray, base: int, qbase: int, j: int
) -> tuple[float, float]:
    """Predicted output and rate one dead time ahead by unit j: (ŷp, dŷp/dt) [NC07]."""
    o = unit_offset(base, j)
    i = unit_index(qbase, j)
    s = q[i + Q_XS]
    xf = x[q[i + Q_XF] : q[i + Q_XD]]
    z1, z2, dh, dd = x[s + S_ZETA], x[s + S_ZETA + 1], x[s + S_D], x[s + S_DD]
    # x_p = x0 + Φτ·ζ + Γτ·d̂ + Γτr·dḋ;   [ŷp, dŷp/dt] = O·x_p
    p1 = (xf[0] + p[o + U_PHIT] * z1 + p[o + U_PHIT + 1] * z2 + p[o + U_GAMT] * dh
          + p[o + U_GAMTR] * dd)
    p2 = (xf[1] + p[o + U_PHIT + 2] * z1 + p[o + U_PHIT + 3] * z2 + p[o + U_GAMT + 1] * dh
          + p[o + U_GAMTR + 1] * dd)
    return (
        p[o + U_O] * p1 + p[o + U_O + 1] * p2,
        p[o + U_O + 2] * p1 + p[o + U_O + 3] * p2,
    )


@kernel
def unit_disturbance(
    p: np.ndarray, q: np.ndarray, x: np.ndarray, base: int, qbase: int, j: int
) -> float:
    """Disturbance unit j expects at the plant input now: d̂ + θ_j·dḋ (d̂ for a constant model).

    d̂ is the disturbance that entered one dead time ago (the output shows it only then); the
    input computed now meets the disturbance of now.
    """
    s = q[unit_index(qbase, j) + Q_XS]
    return float(x[s + S_D] + p[unit_offset(base, j) + U_THETA] * x[s + S_DD])


@kernel
def unit_score(q: np.ndarray, x: np.ndarray, qbase: int, j: int) -> float:
    """Score J_j of unit j."""
    return float(x[q[unit_index(qbase, j) + Q_XS] + S_J])


@kernel
def bank_select(
    p: np.ndarray,
    q: np.ndarray,
    x: np.ndarray,
    base: int,
    qbase: int,
    active: int,
    transition: bool,
    direction: float,
    target: float,
    tolerance: float,
    floor: float,
    hysteresis: float,
    band: float,
    noise_floor: float,
) -> int:
    """Index of the unit whose model the controller uses at this sample.

    Outside a setpoint transition: the unit of least score J_j [NB97] (the J_j are frozen
    then, so this changes at most once, when a transition ends), keeping the active unit while
    it is within the noise ``band`` of the least. During a transition: among the units
    *consistent* with the data,

        J_j <= min J + tolerance·max(min J − noise_floor, 0) + floor + band,

    the one that predicts the largest excursion in the direction of the setpoint change,
    direction·(ŷp_j − target) — the cautious choice: the plan then brakes for the most
    aggressive plant the data cannot yet rule out, so too much effort (overshoot) is never
    the consequence of not knowing the plant. The active unit is kept while it is consistent
    and within ``hysteresis`` [output units] of the most aggressive. Without noise
    (band = noise_floor = 0) the test is J_j <= (1 + tolerance)·min J + floor.
    """
    nu = q[qbase + QH_N]
    j_min = unit_score(q, x, qbase, 0)
    best = 0
    for j in range(1, nu):
        sj = unit_score(q, x, qbase, j)
        if sj < j_min:
            j_min = sj
            best = j
    if not transition:
        if unit_score(q, x, qbase, active) <= j_min + band:
            return active
        return best
    # J_j − min J <= ρ·(min J − N̂)₊ + floor + band
    limit = j_min + tolerance * max(j_min - noise_floor, 0.0) + floor + band
    best = -1
    risk_best = -math.inf
    for j in range(nu):
        if unit_score(q, x, qbase, j) <= limit:
            yp, _ = bank_predict(p, q, x, base, qbase, j)
            risk = direction * (yp - target)
            if risk > risk_best:
                risk_best = risk
                best = j
    if unit_score(q, x, qbase, active) <= limit:
        ya, _ = bank_predict(p, q, x, base, qbase, active)
        if direction * (ya - target) >= risk_best - hysteresis:
            return active
    return best
