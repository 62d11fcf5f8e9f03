"""Kind ``adrc``: traditional ADRC, fhan TD + linear or fal ESO + fal NLSEF.

References
----------
.. [H09] J. Han, "From PID to active disturbance rejection control", IEEE Trans. Industrial
   Electronics 56 (2009) 900-906: TD, ESO, nonlinear state-error feedback with fal.
.. [G03] Z. Gao, "Scaling and bandwidth-parameterization based controller tuning", Proc. American
   Control Conference (2003) 4989-4996: gains from a controller and an observer bandwidth.
.. [TF16] W. Tan, C. Fu, "Linear active disturbance-rejection control: analysis and tuning via
   IMC", IEEE Trans. Industrial Electronics 63 (2016) 2350-2359: the linear ADRC as an
   equivalent two-degree-of-freedom feedback controller.
.. [AH06] K. J. Åström, T. Hägglund, *Advanced PID Control*, ISA 2006: the maximum sensitivity
   Ms as the robustness measure, and MIGO design (maximise the integral gain subject to a
   bound on Ms).

Symbols
-------
===========  ==========================================================================
n            order of the ADRC (1..3): the plant is treated as y⁽ⁿ⁾ = f + b0·u
v1..vn       TD outputs: v1 = yd, v2 = ẏd, v3 = ÿd (the fhan acceleration)
z1..z(n+1)   ESO estimates of y … y⁽ⁿ⁻¹⁾ and of the total disturbance f
e_i          state errors, reference minus estimate
k_i          NLSEF gains; :func:`nlsef_gains` puts the closed-loop poles at −ω_c [G03]
α_i, δ_c     NLSEF fal exponents and linear zone [y units]
u0, u        NLSEF output and the control after disturbance compensation (:func:`adrc_update`)
ω_c, ω_o     controller and observer bandwidths [rad/s]
===========  ==========================================================================

Defaults derived from the controller's model and the scenario (reported in ``parameters``).
Let T = ``ctx.time_scale`` (duration of one reference level) and τ the dead time of the
controller's model when the scenario simulates it (plant kind ``"transfer-function"``; τ = 0 for
``"paper-approx"``, whose plant has the lag of Eq. (5) instead):

* τ = 0: design model = the Eq. (5) approximation ``ctx.model.with_first_order_delay()``,
  ω_c = 16/T (the loop settles within a fraction of a level), ω_o = 4·ω_c (Gao's 3–5× rule).
* τ > 0: design model = the delay-free part ``ctx.model.without_delay()``, the dead time being
  left to the ESO as part of f; ω_c = min(16/T, 0.75/τ), ω_o = 2·ω_c (a faster observer
  only chases the delayed response: on plant-scale ω_o = 3·ω_c already gives a limit cycle).
* order n = the design model's order (at most 3); b0 = k/(τ1…τn) of the design model reduced
  to n real lags by the half rule (Skogestad 2003), which for n equal to the model order is
  the exact high-frequency gain num/den[0].
* ω_o is capped at 0.1/h for the forward-Euler ESO.
* TD: fhan with r = 2.5·ω_c²·Y/10 (a step of Y output units takes 2√(Y/r) = 4/ω_c, the speed
  of the loop itself) and h0 of :func:`gluedose.controllers._td.td_defaults`. Y is the output
  scale of the model: 10·|k| for a static gain k (the output change of 10 pump units, the
  paper's step of 10 on Eq. (4), k = 1), 10 for an integrating model (no static gain).
* NLSEF α = (0.75,), (0.75, 1.25), (0.75, 1.0, 1.25) for n = 1, 2, 3 (Han's 0 < α1 < 1 < αn),
  δ_c = Y/10: below a tenth of the output scale the NLSEF is exactly the bandwidth design.
* ESO: linear; ``eso = "fal"`` uses Han's exponents 1, 1/2, 1/4, 1/8 with δ_o = 0.01·Y.

Design from every model class (docs/design.md). The rule above is the rule for dead-time
models whose delay-free part is second order with real poles (plant-scale: its results are
pinned) or integrating (the ``integrating`` scenario settles with it, 15 % overshoot), and
higher orders. For the two classes where it fails, measured on their built-in scenarios, the
linear core is designed on the model with its dead time instead (:func:`migo_design`):

* FOPTD (n = 1): the rule gives ω_c = 0.1, ω_o = 0.2 on ``foptd``, a loop with a maximum
  sensitivity Ms = 5.2 — a limit cycle;
* SOPTD with complex poles (n = 2): on ``soptd-complex`` a closed-loop mode at s = −0.023
  (a 43 s tail: not settled within a level).

For these, the linear ADRC (ESO + state feedback, α = 1) is an LTI feedback controller C(s)
([TF16]); b0 = f·b (f ≥ 1: the ADRC believes the plant more responsive than it is, which
lowers the loop gain at high frequency where the dead time acts, while the ESO still removes
the slow dynamics) and ω_c (ω_o = 2ω_c as above) maximise the integral gain
k_i = lim_{s→0} s·C(s) subject to a stable closed loop and Ms ≤ :data:`MIGO_MS` on the model
with its exact dead time — the M-constrained integral gain optimisation (MIGO) of [AH06],
applied to the ADRC's two parameters. The NLSEF is then linear (α = 1): the design is
that of the linear core, and fal's lower gain on large errors would undo it.

Keys: ``order``, ``b0``, ``omega_c``, ``omega_o``, ``eso`` ("linear" | "fal"), ``delta_o``,
``alpha``, ``delta``, ``td``, ``td_r``, ``td_h0``.

State layout (offsets into a controller's ``state``): ``X_V`` TD state (v1, v2) after this
sample's step; ``X_YD`` … ``X_YD + 2`` the reference (v1, v2, ÿd) used at this sample;
``X_Z`` … ``X_Z + n`` the ESO estimate, ``X_Z + n`` being the total disturbance f̂;
``X_E`` … the errors e_i; ``X_BUMP`` the bumpless offset (faded over the model's slowest time
constant, :attr:`~gluedose.controllers.DesignContext.bumpless_time`). ``signals()`` names them.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gluedose._kernel import kernel, single_threaded_blas
from gluedose._validation import positive_param
from gluedose.controllers._eso import FAL_ESO_ALPHA, eso_gains, eso_step, fal
from gluedose.controllers._protocol import (
    X_COMMON,
    X_U_APPLIED,
    X_U_COMPUTED,
    ControllerSpec,
    bumpless_decay,
    bumpless_offset,
)
from gluedose.controllers._registry import DesignContext, ParamReader, register_kind
from gluedose.controllers._simc import half_rule
from gluedose.controllers._td import TD_CODES, read_td, td_step
from gluedose.errors import ConfigError
from gluedose.plants import LinearModel

MAX_ORDER = 3
NLSEF_ALPHA = {1: (0.75,), 2: (0.75, 1.25), 3: (0.75, 1.0, 1.25)}

# p layout (slot AD_N is unused: the order is the integer q[Q_N])
AD_H, AD_N, AD_B0, AD_TD_CODE, AD_TD_R, AD_TD_H0, AD_DELTA_O, AD_DELTA_C = range(8)
AD_BETA = 8  # β1 … β(n+1) (4 slots)
AD_ALPHA_O = AD_BETA + MAX_ORDER + 1  # ESO exponents (4 slots)
AD_K = AD_ALPHA_O + MAX_ORDER + 1  # k1 … kn (3 slots)
AD_ALPHA_C = AD_K + MAX_ORDER  # NLSEF exponents (3 slots)
AD_BUMP_DECAY = AD_ALPHA_C + MAX_ORDER  # e^(−h/T_b) of the bumpless offset
AD_SIZE = AD_BUMP_DECAY + 1
# q layout
Q_N = 0  # order n

# x layout: [u_applied, u_computed] + started, TD (v1, v2), reference used (3), ESO z (4), e (3)
X_STARTED = X_COMMON
X_V = X_STARTED + 1
X_YD = X_V + 2  # v1, v2, ÿd used at this sample
X_Z = X_YD + 3  # z1 … z(n+1); z(n+1) is the disturbance estimate
X_E = X_Z + MAX_ORDER + 1  # e1 … en used at this sample
X_BUMP = X_E + MAX_ORDER  # bumpless output offset
AD_STATE_SIZE = X_BUMP + 1


@kernel
def fal_nlsef(e: np.ndarray, k: np.ndarray, alpha: np.ndarray, delta: float) -> float:
    """Nonlinear state-error feedback u0 = Σ k_i·fal(e_i, α_i, δ) [H09]."""
    # [H09]:  u0 = Σ_i k_i·fal(e_i, α_i, δ_c),   e_i = v_i − z_i
    u0 = 0.0
    for i in range(e.shape[0]):
        u0 += k[i] * fal(e[i], alpha[i], delta)
    return u0


@kernel
def adrc_update(p: np.ndarray, q: np.ndarray, x: np.ndarray, y: float, r: float) -> float:
    """One sample of the traditional ADRC [H09] (module docstring for the symbols).

    Order: the ESO moves to t_k with the applied u_{k−1} and y_k; the TD yields (v1, v2, ÿd) at
    t_k; the NLSEF and the disturbance compensation give u_k, plus the bumpless offset
    (:func:`~gluedose.controllers._protocol.bumpless_offset`). First sample: z = [y, 0, …],
    v = [y, 0].
    """
    n = q[Q_N]
    h = p[AD_H]
    z = x[X_Z : X_Z + n + 1]
    v = x[X_V : X_V + 2]
    if x[X_STARTED] == 0.0:
        z[:] = 0.0
        z[0] = y
        v[0] = y
        v[1] = 0.0
        x[X_STARTED] = 1.0
    else:
        eso_step(
            z,
            y,
            x[X_U_APPLIED],
            p[AD_B0],
            p[AD_BETA : AD_BETA + n + 1],
            p[AD_ALPHA_O : AD_ALPHA_O + n + 1],
            p[AD_DELTA_O],
            h,
        )
    ref = x[X_YD : X_YD + 3]
    ref[0] = v[0]
    ref[1] = v[1]
    ref[2] = td_step(p[AD_TD_CODE], v, r, p[AD_TD_R], p[AD_TD_H0], h)
    # [H09]:  e_i = v_i − z_i (i = 1 … n),  u0 = NLSEF(e),  u = (u0 − z_{n+1})/b0
    e = x[X_E : X_E + n]
    for i in range(n):
        e[i] = ref[i] - z[i]
    u0 = fal_nlsef(e, p[AD_K : AD_K + n], p[AD_ALPHA_C : AD_ALPHA_C + n], p[AD_DELTA_C])
    u = bumpless_offset(x, X_BUMP, (u0 - z[n]) / p[AD_B0], p[AD_BUMP_DECAY])
    x[X_U_APPLIED] = u
    x[X_U_COMPUTED] = u
    return u


def nlsef_gains(omega_c: float, n: int) -> np.ndarray:
    """NLSEF gains k_1 … k_n placing the n closed-loop poles at −ω_c [G03]."""
    # (s + ω_c)ⁿ = sⁿ + k_n sⁿ⁻¹ + … + k_1:  k_i = C(n, i−1)·ω_c^(n−i+1)
    return np.array(
        [math.comb(n, i - 1) * omega_c ** (n - i + 1) for i in range(1, n + 1)], dtype=np.float64
    )


def bandwidth_rule(ctx: DesignContext) -> tuple[float, float, dict[str, Any]]:
    """Default ω_c [rad/s] and the dead time τ [s] it respects (rule: module docstring).

    Returns
    -------
    omega_c, tau, info
        The bandwidth, τ (0 when the scenario simulates no dead time), a description.
    """
    t = positive_param("time_scale", ctx.time_scale)
    tau = ctx.model.dead_time if ctx.plant_kind == "transfer-function" else 0.0
    omega = 16.0 / t
    if tau > 0.0:
        omega = min(omega, 0.75 / tau)
    return omega, tau, {"rule": "omega_c = min(16/T, 0.75/tau)", "T": t, "tau": tau}


def td_speed_rule(omega_c: float) -> float:
    """Default fhan speed factor r [y/s²] for a loop of bandwidth ω_c (module docstring)."""
    return 2.5 * omega_c * omega_c


def output_scale(model: LinearModel) -> float:
    """Y/10 of the module docstring: |k| for a static gain k, 1 for an integrating model."""
    k = model.dc_gain
    return abs(k) if math.isfinite(k) and k != 0.0 else 1.0


#: Bound on the maximum sensitivity of the MIGO design ([AH06]: 1.4 robust … 2 aggressive;
#: SIMC's τc = θ gives ≈ 1.6–1.7 on FOPTD plants).
MIGO_MS = 1.7
#: Range of the b0 factor f searched by :func:`migo_design` (geometric grid).
MIGO_B0_FACTORS = tuple(float(f) for f in np.geomspace(1.0, 16.0, 13))
#: Classes of the controller's model designed by MIGO (module docstring).
MIGO_CLASSES = ("foptd", "soptd-complex")
PADE_ORDER = 6
OBSERVER_RATIO = 2.0


def _pade(theta: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of the (N, N) Padé approximant of e^(−θs), descending powers of s."""
    # e^(−θs) ≈ Σ c_k (−θs)^k / Σ c_k (θs)^k,   c_k = (2N − k)! N! / ((2N)! k! (N − k)!)
    n = order
    c = [math.factorial(2 * n - k) * math.factorial(n)
         / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k))
         for k in range(n + 1)]
    num = np.array([c[k] * (-theta) ** k for k in range(n, -1, -1)])
    den = np.array([c[k] * theta**k for k in range(n, -1, -1)])
    return num, den


def _companion(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical (A, B, C) of the strictly proper num/den."""
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    q = den.size - 1
    a = den[1:] / den[0]
    nn = np.zeros(q)
    nz = np.trim_zeros(np.asarray(num, dtype=float), "f") / den[0]
    nn[q - nz.size:] = nz
    amat = np.zeros((q, q))
    amat[:-1, 1:] = np.eye(q - 1)
    amat[-1, :] = -a[::-1]
    bvec = np.zeros(q)
    bvec[-1] = 1.0
    return amat, bvec, nn[::-1]


def linear_core(n: int, b0: float, omega_c: float, omega_o: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_c, β, F/b0) of the linear ADRC as a feedback controller u = −C(s)·y [TF16].

    Linear ESO z' = A z + B b0 u + β (y − z1), control u = (k·(v − z_{1..n}) − z_{n+1})/b0 with
    the reference terms dropped: z' = (A − β e1ᵀ − B Fᵀ) z + β y, u = −(F/b0)ᵀ z, F = [k, 1].
    """
    m = n + 1
    a = np.zeros((m, m))
    a[np.arange(m - 1), np.arange(1, m)] = 1.0
    bvec = np.zeros(m)
    bvec[n - 1] = 1.0
    e1 = np.zeros(m)
    e1[0] = 1.0
    beta = eso_gains(omega_o, n)
    f = np.concatenate([nlsef_gains(omega_c, n), [1.0]])
    return a - np.outer(beta, e1) - np.outer(bvec, f), beta, f / b0


def _loop_check(model: LinearModel, n: int, b0: float, omega_c: float, omega_o: float,
                w: np.ndarray) -> tuple[bool, float, float]:
    """(stable, Ms, k_i) of the linear ADRC on ``model`` with its exact dead time."""
    ac, beta, g = linear_core(n, b0, omega_c, omega_o)
    m = n + 1
    # stability: closed loop with the plant and a Padé approximant of its dead time
    pn, pd = _pade(model.dead_time, PADE_ORDER)
    ap, bp, cp = _companion(np.polymul(model.num, pn), np.polymul(model.den, pd))
    q = ap.shape[0]
    acl = np.zeros((q + m, q + m))
    acl[:q, :q] = ap
    acl[:q, q:] = -np.outer(bp, g)
    acl[q:, :q] = np.outer(beta, cp)
    acl[q:, q:] = ac
    if not np.max(np.linalg.eigvals(acl).real) < 0.0:
        return False, math.inf, 0.0
    # C(s) = gᵀ(sI − A_c)⁻¹β = Σ_i r_i/(s − λ_i) (A_c = V Λ V⁻¹, r = (Vᵀg) ∘ (V⁻¹β))
    lam, vec = np.linalg.eig(ac)
    res = (vec.T @ g) * np.linalg.solve(vec, beta)
    s = 1j * w
    c = (res[None, :] / (s[:, None] - lam[None, :])).sum(axis=1)
    plant = (np.polyval(model.num, s) / np.polyval(model.den, s)
             * np.exp(-model.dead_time * s))
    ms = float(np.max(np.abs(1.0 / (1.0 + c * plant))))
    # k_i = lim s·C(s) = Σ r_i over the eigenvalues at s = 0 (the ESO's integrator)
    i0 = int(np.argmin(np.abs(lam)))
    ki = float(res[i0].real) if abs(lam[i0]) <= 1e-6 * float(np.max(np.abs(lam))) else 0.0
    return True, ms, ki


@dataclass(frozen=True, slots=True)
class MigoDesign:
    """Result of :func:`migo_design`: b0 = factor·b, ω_c, ω_o, and what the loop achieves."""

    b0: float
    factor: float
    omega_c: float
    omega_o: float
    ms: float
    ki: float


def migo_design(model: LinearModel, n: int, b: float, dt: float) -> MigoDesign:
    """MIGO design of the linear ADRC core on ``model`` with its dead time (module docstring).

    For each b0 factor f of :data:`MIGO_B0_FACTORS`, ω_c is raised (ω_o = 2ω_c, capped at
    0.1/h) along a geometric grid up to the first value whose closed loop is unstable or has
    Ms > :data:`MIGO_MS`, then bisected to that boundary; the (f, ω_c) with the largest
    integral gain k_i wins.

    Parameters
    ----------
    model : LinearModel
        The controller's model, with its dead time (> 0).
    n : int
        ADRC order.
    b : float
        The model's b0 (:func:`model_b0`).
    dt : float
        Control period [s] (the observer cap).
    """
    with single_threaded_blas():  # many tiny eig/solve calls
        return _migo_cached(model.num, model.den, model.dead_time, n, b, dt)


@functools.lru_cache(maxsize=64)
def _migo_cached(num: tuple[float, ...], den: tuple[float, ...], dead_time: float, n: int,
                 b: float, dt: float) -> MigoDesign:
    model = LinearModel(num, den, dead_time)
    theta = max(dead_time, dt)
    w = np.geomspace(1e-3, 1e2, 600) / theta
    cap = 0.1 / dt
    best: MigoDesign | None = None
    for f in MIGO_B0_FACTORS:
        b0 = f * b

        def ok(omega: float, b0: float = b0) -> tuple[bool, float, float]:
            stable, ms, ki = _loop_check(model, n, b0, omega, min(OBSERVER_RATIO * omega, cap),
                                         w)
            return stable and ms <= MIGO_MS, ms, ki

        grid = np.geomspace(1e-3 / theta, min(10.0 / theta, cap), 25)
        if not ok(float(grid[0]))[0]:
            continue
        lo, hi = float(grid[0]), float(grid[-1])
        for wc in grid[1:]:
            if not ok(float(wc))[0]:
                hi = float(wc)
                break
            lo = float(wc)
        for _ in range(16):
            mid = math.sqrt(lo * hi)
            if ok(mid)[0]:
                lo = mid
            else:
                hi = mid
        _, ms, ki = ok(lo)
        if best is None or ki > best.ki:
            best = MigoDesign(b0, f, lo, min(OBSERVER_RATIO * lo, cap), ms, ki)
    if best is None:
        raise ConfigError(f"adrc: no stable ADRC with Ms <= {MIGO_MS} for the model "
                          f"{model.structure().describe()}; give b0, omega_c, omega_o")
    return best


def model_b0(model: LinearModel, n: int) -> float:
    """Default b0 of an order-n ADRC for ``model`` (half-rule reduction, module docstring)."""
    if n == model.order and len(model.num) == 1:
        return model.b
    try:
        k, lags, _ = half_rule(model, n)
    except ConfigError as exc:
        raise ConfigError(
            f"cannot derive b0 for an order-{n} ADRC from this model ({exc}); give b0"
        ) from None
    if any(tau <= 0.0 for tau in lags):
        raise ConfigError(f"cannot derive b0 for an order-{n} ADRC from lags {lags}; give b0")
    return float(k / np.prod(lags))


@register_kind(
    "adrc", "traditional ADRC: fhan TD + linear/fal ESO + fal NLSEF", update=adrc_update
)
def build_adrc(params: Mapping[str, Any], ctx: DesignContext) -> ControllerSpec:
    """Build ``adrc`` (module docstring for the keys and the default rule)."""
    rd = ParamReader("adrc", params)
    omega_rule, tau, rule = bandwidth_rule(ctx)
    if tau > 0.0:
        design_model, ratio = ctx.model.without_delay(), 2.0
    else:
        design_model, ratio = ctx.model.with_first_order_delay(), 4.0
    order_default = min(design_model.order, MAX_ORDER)
    n_raw = rd.number("order", float(order_default))
    if n_raw not in (1.0, 2.0, 3.0):
        raise ConfigError(f"[controller].order (kind 'adrc') must be 1, 2 or 3, got {n_raw!r}")
    n = int(n_raw)
    scale = output_scale(ctx.model)
    alpha_default = NLSEF_ALPHA[n]
    b0 = rd.raw("b0", None)
    migo: MigoDesign | None = None
    if (tau > 0.0 and n == design_model.order and b0 is None
            and ctx.model.structure().model_class in MIGO_CLASSES):
        migo = migo_design(ctx.model, n, model_b0(design_model, n), ctx.dt)
        omega_rule, alpha_default = migo.omega_c, (1.0,) * n
        rule = {"rule": f"MIGO: max k_i subject to Ms <= {MIGO_MS} (b0 = f·b, omega_o = "
                f"{OBSERVER_RATIO:g}·omega_c)", "b0_model": model_b0(design_model, n),
                "b0_factor": migo.factor, "ms": migo.ms, "k_i": migo.ki, "tau": tau}
        b0 = migo.b0
    else:
        b0 = model_b0(design_model, n) if b0 is None else rd.number("b0", 1.0)
    if b0 == 0.0:
        raise ConfigError("[controller].b0 (kind 'adrc') must not be zero")
    omega_c = rd.positive("omega_c", omega_rule)
    omega_o = rd.positive("omega_o", min(ratio * omega_c, 0.1 / ctx.dt))
    eso = rd.choice("eso", "linear", ("linear", "fal"))
    alpha_o = (1.0,) * (n + 1) if eso == "linear" else FAL_ESO_ALPHA[: n + 1]
    delta_o = rd.positive("delta_o", 0.1 * scale)
    alpha_c = rd.vector("alpha", alpha_default, n)
    for i, a in enumerate(alpha_c):
        positive_param(f"[controller].alpha[{i}]", a)
    delta_c = rd.positive("delta", scale)
    td, td_r, td_h0 = read_td(rd, ctx, td_speed_rule(omega_c) * scale)
    rd.done()

    beta = eso_gains(omega_o, n)
    k = nlsef_gains(omega_c, n)
    p = np.zeros(AD_SIZE)
    p[AD_H], p[AD_B0] = ctx.dt, b0
    p[AD_TD_CODE], p[AD_TD_R], p[AD_TD_H0] = TD_CODES[td], td_r, td_h0
    p[AD_DELTA_O], p[AD_DELTA_C] = delta_o, delta_c
    p[AD_BETA : AD_BETA + n + 1] = beta
    p[AD_ALPHA_O : AD_ALPHA_O + n + 1] = alpha_o
    p[AD_K : AD_K + n] = k
    p[AD_ALPHA_C : AD_ALPHA_C + n] = alpha_c
    p[AD_BUMP_DECAY] = bumpless_decay(ctx.bumpless_time, ctx.dt)
    used: dict[str, Any] = {
        "order": n,
        "b0": b0,
        "omega_c": omega_c,
        "omega_o": omega_o,
        "bandwidth_rule": rule,
        "output_scale": 10.0 * scale,
        "eso": eso,
        "eso_gains": beta.tolist(),
        "eso_alpha": list(alpha_o),
        "delta_o": delta_o,
        "nlsef_gains": k.tolist(),
        "alpha": list(alpha_c),
        "delta": delta_c,
        "td": td,
        "td_r": td_r,
        "td_h0": td_h0,
        "design_model": {
            "num": list(design_model.num),
            "den": list(design_model.den),
            "dead_time": design_model.dead_time,
        },
        "bumpless_fade_time": ctx.bumpless_time,
        "dt": ctx.dt,
    }
    return ControllerSpec(
        "adrc", adrc_update, p, np.zeros(AD_STATE_SIZE), used, np.array([n], dtype=np.int64),
        signals=_signals(n),
    )


def _signals(n: int) -> Any:
    def decode(x: np.ndarray) -> dict[str, Any]:
        out = {"yd": float(x[X_YD]), "yd_dot": float(x[X_YD + 1]), "yd_ddot": float(x[X_YD + 2])}
        for i in range(n):
            out[f"z{i + 1}"] = float(x[X_Z + i])
        out["f_hat"] = float(x[X_Z + n])
        out["bumpless_offset"] = float(x[X_BUMP])
        return out

    return decode
