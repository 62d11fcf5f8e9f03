"""Sliding-mode laws of kind ``improved``: time-optimal sliding surfaces within the pump limits.

References
----------
.. [AF66] M. Athans, P. L. Falb, *Optimal Control*, McGraw-Hill 1966, ch. 7: time-optimal
   control of a second-order plant — bang-bang with at most one switch for real poles
   (Feldbaum's n − 1 theorem), the switching curve being the set of states that reach the
   target under the final extreme input; §7.8-7.9 for the oscillating plant, where the curve
   is only monotone for a braking time shorter than half a damped period.
.. [H09] J. Han, "From PID to active disturbance rejection control", IEEE Trans. Industrial
   Electronics 56 (2009) 900-906, §III-A: fhan, the same synthesis for a double integrator
   (the tracking differentiator of the paper); this module generalises it to the model's own
   dynamics (real, complex or integrating poles), to asymmetric input limits and to a pump
   with a rate limit.
.. [S91] J.-J. E. Slotine, W. Li, *Applied Nonlinear Control*, Prentice Hall 1991, §7.1-7.2:
   sliding surface, equivalent control, boundary layer sat(σ/Φ).
.. [WF87] M. L. Workman, R. L. Kosut, G. F. Franklin, "Adaptive proximate time-optimal
   servomechanisms: continuous time case", Proc. American Control Conference 1987: the
   time-optimal curve replaced by a linear segment near the target (the *tail* below).
.. [P62] L. S. Pontryagin, V. G. Boltyanskii, R. V. Gamkrelidze, E. F. Mishchenko, *The
   Mathematical Theory of Optimal Processes*, Interscience 1962, ch. III (Feldbaum's theorem
   on the number of switchings): with the input as a state and its rate bounded, the plant of
   order n with real poles plus that integrator is of order n + 1 with real eigenvalues, so the
   time-optimal rate is bang-bang with at most n switches; amplitude limits add arcs on which
   the input rests on a limit.

Symbols
-------
===========  ==========================================================================
e1, e2       error of the *predicted* output and its rate: e1 = ŷp − r̄, e2 = dŷp/dt
a0, a1, b    phase-variable model ÿ = −a0·y − a1·ẏ + b·(u + d) (second order) or
             ẏ = −a0·y + b·(u + d) (first order); a0 = 0 for an integrating plant
λ1, λ2       roots of s² + a1·s + a0 (real, a complex pair, or one at 0); μi = −λi
β            b/(λ1 − λ2): e = Σ zi·[1, λi], żi = λi·zi + βi·v with β1 = β, β2 = −β
v            input relative to the equilibrium input of the target, v = u + d̂ − a0·r̄/b
V−, V+       the range of v the pump allows at this target: V± = u_lim± + d̂ − a0·r̄/b
R            rate limit of the pump [input units/s] (the plan uses R·(1 − margin))
φ(T)         unit braking curve: the state from which v = 1 held for T seconds ends exactly
             at rest on the target, φ(T) = −∫0^T e^(−As)·B ds = −Σ βi·[1, λi]·K0(μi, T)
K0, K1       K0(μ, L) = ∫0^L e^(μs) ds,  K1(μ, L) = ∫0^L s·e^(μs) ds (complex μ allowed)
g(e1)        the surface: the largest rate at which the error e1 can still be braked to zero
c_t          rate of the linear tail |g| ≤ c_t·|e1| that replaces the cusp of g at e1 = 0
σ            sliding variable σ = e2 − g(e1) (second order), σ = e1 (first order)
k_s          reaching rate, σ̇ = −k_s·σ inside the boundary layer
K, Φ         switching gain [input units] and boundary-layer width Φ = b·K/k_s
===========  ==========================================================================

Modes. Every formula is written once over the two modes in complex arithmetic and the real
part taken: for real poles both terms are real, for a complex pair the second is the conjugate
of the first, and a pole at 0 (integrating plant) has μ = 0, where K0 = L and K1 = L²/2 come from
the series. A repeated pole is separated by ±0.05 % in the builder (the closed form needs
λ1 ≠ λ2; the curve changes by less than that). φ1(T) grows monotonically from 0 (φ1 ≈ b·T²/2)
for real poles and, for a complex pair, up to half a damped period π/ω_d, where the curve is
cut (``T_max``); T(q) is found by a safeguarded Newton iteration.

Rate-limited pump (second order). The input is then a state, v̇ = w, |w| ≤ R, and the
decision is on w. The braking plan from the state (e, v0) is the family, parameter p >= p_min,

    w = −R for p seconds (v from v0 towards V−; it rests on V− once there), then
    w = +R until v = 0  (the final ramp), ending at rest on the target,

whose starting states E(p; v0) = (E1, E2) are, mode by mode, zi = −βi·∫0^T e^(μi s)·v(s) ds
(v piecewise linear: closed form in K0, K1). For fixed v0 they form a curve; the surface is
g(e1; v0) = E2(p*) with E1(p*) = e1, and σ = e2 − g. The law acts on the rate,

    σ̇ = (−a0·e1 − a1·e2 + b·v0) − g'·e2 − (∂g/∂v0)·w = −k_s·σ  ⇒  w = clip(w_eq, −R, R),

so the plan is followed exactly on the surface (w = −R while braking, +R on the final ramp),
far below it w = +R drives the pump to its upper limit, and the clip is the boundary layer.
Near the target the tail takes over with the amplitude law of the ideal pump (its rates are
small there); below |e1| = ``TAIL_ONLY``·|V| the curves are not solved (the tail wins there and
their Newton iterations would lose their derivatives to cancellation). The mirror case (target
below) is the same computation with every sign flipped.

Rate-limited pump (first order). ẏ = −a0·y + b·v with v̇ = w is the second-order plant
(e1, ė1) with poles 0 and −a0 and input w: the ideal-pump surface of this module applies to it
with the limits ±R, and the pump's amplitude limits are the clip.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from gluedose._kernel import kernel, leaf_kernel
from gluedose.controllers._smc_law import sat

NEWTON_ITERATIONS = 60
"""Upper bound on the Newton/bisection steps of the curve solvers (typically 4-10 are used)."""
SERIES_RADIUS = 0.5
"""|μ·L| below which K0, K1 come from their power series (no cancellation near μ = 0)."""
SERIES_TERMS = 18
POLE_SEPARATION = 5e-4
"""Relative separation of a repeated pole (closed form needs λ1 ≠ λ2)."""

# Mode block (7 floats) of a second-order model, at p[m]:
M_L1 = 0  # λ1 (re, im): the slower pole (largest real part)
M_L2 = 2  # λ2 (re, im)
M_BETA = 4  # β = b/(λ1 − λ2) (re, im)
M_TMAX = 6  # longest braking time on which the curve is monotone [s] (inf for real poles)
MODE_SIZE = 7


def mode_block(a0: float, a1: float, b: float, zero_floor: float = 0.0) -> np.ndarray:
    """Mode block (layout ``M_*``) of ÿ = −a0·y − a1·ẏ + b·v.

    A repeated pole is separated by ±``POLE_SEPARATION`` (relative); a double pole at 0 (a pure
    integrator with a rate-limited input) gets the second pole at −``zero_floor``.
    """
    disc = complex(a1 * a1 - 4.0 * a0)
    root = complex(np.sqrt(disc))
    lam1 = (-a1 + root) / 2.0
    lam2 = (-a1 - root) / 2.0
    scale = max(abs(lam1), abs(lam2))
    if abs(lam1 - lam2) <= 2.0 * POLE_SEPARATION * scale or scale == 0.0:
        if scale == 0.0:
            if not zero_floor > 0.0:
                raise ValueError("a double pole at 0 needs zero_floor > 0")
            lam1, lam2 = 0j, complex(-zero_floor)
        else:
            lam = complex(-a1 / 2.0)
            lam1, lam2 = lam * (1.0 - POLE_SEPARATION), lam * (1.0 + POLE_SEPARATION)
    if lam1.imag < 0.0:
        lam1, lam2 = lam2, lam1
    beta = b / (lam1 - lam2)
    t_max = math.pi / abs(lam1.imag) if abs(lam1.imag) > 0.0 else math.inf
    return np.array(
        [lam1.real, lam1.imag, lam2.real, lam2.imag, beta.real, beta.imag, t_max],
        dtype=np.float64,
    )


@kernel
def mode_integrals(mu: complex, length: float) -> tuple[complex, complex]:
    """K0(μ, L) = ∫0^L e^(μs) ds and K1(μ, L) = ∫0^L s·e^(μs) ds."""
    x = mu * length
    if abs(x) < SERIES_RADIUS:
        # K0 = L·Σ xⁿ/(n+1)!,  K1 = L²·Σ xⁿ/(n!·(n+2))
        k0 = 0j
        k1 = 0j
        term = 1.0 + 0j
        for n in range(SERIES_TERMS):
            k0 += term / (n + 1.0)
            k1 += term / (n + 2.0)
            term = term * x / (n + 1.0)
        return length * k0, length * length * k1
    ex = cmath.exp(x)
    # K0 = (e^x − 1)/μ,  K1 = (e^x·(x − 1) + 1)/μ²
    return (ex - 1.0) / mu, (ex * (x - 1.0) + 1.0) / (mu * mu)


@kernel
def unit_braking_state(p: np.ndarray, m: int, t: float) -> tuple[float, float, float, float]:
    """φ1(T), φ2(T) and their derivatives dφ1/dT, dφ2/dT (module docstring)."""
    lam1 = complex(p[m + M_L1], p[m + M_L1 + 1])
    lam2 = complex(p[m + M_L2], p[m + M_L2 + 1])
    beta = complex(p[m + M_BETA], p[m + M_BETA + 1])
    # φ = −Σ βi·[1, λi]·K0(μi, T),  dφ/dT = −Σ βi·[1, λi]·e^(μi T),  β1 = β, β2 = −β
    k01, _ = mode_integrals(-lam1, t)
    k02, _ = mode_integrals(-lam2, t)
    x1 = cmath.exp(-lam1 * t)
    x2 = cmath.exp(-lam2 * t)
    f1 = -(beta * (k01 - k02)).real
    f2 = -(beta * (lam1 * k01 - lam2 * k02)).real
    d1 = -(beta * (x1 - x2)).real
    d2 = -(beta * (lam1 * x1 - lam2 * x2)).real
    return f1, f2, d1, d2


@kernel
def braking_curve(p: np.ndarray, m: int, b: float, q: float) -> tuple[float, float]:
    """Unit braking curve at φ1 = q > 0: return (φ2, dφ2/dφ1) [AF66].

    Solves φ1(T) = q for 0 <= T <= T_max by Newton's method from T0 = √(2q/b) (the small-T
    form), falling back to bisection whenever a step would leave the bracket. Beyond the
    monotone range (q > φ1(T_max), complex poles only) the curve is continued by its tangent.
    """
    t_max = p[m + M_TMAX]
    if math.isfinite(t_max):
        f1m, f2m, d1m, d2m = unit_braking_state(p, m, t_max)
        if q >= f1m:
            return f2m, 0.0 if d1m <= 0.0 else d2m / d1m
    t = math.sqrt(2.0 * q / b)
    lo, hi = 0.0, -1.0  # hi < 0: no upper bracket yet
    if math.isfinite(t_max):
        hi = t_max
        if not t < hi:
            t = 0.5 * hi
    for _ in range(NEWTON_ITERATIONS):
        f1, _f2, d1, _d2 = unit_braking_state(p, m, t)
        if f1 > q:
            hi = t
        else:
            lo = t
        if abs(f1 - q) <= 1e-12 * (1.0 + q):
            break
        nxt = t - (f1 - q) / d1 if d1 > 0.0 else -1.0
        if hi < 0.0:
            if not nxt > lo:
                nxt = 2.0 * t + 1.0
        elif not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        t = nxt
    _f1, f2, d1, d2 = unit_braking_state(p, m, t)
    return f2, d2 / d1


TAIL_ONLY = 1e-20
"""|e1/V| below which the tail is used without solving the curve (module docstring)."""


@kernel
def time_optimal_surface(
    e1: float, v_lo: float, v_hi: float, p: np.ndarray, m: int, b: float, c_t: float
) -> tuple[float, float]:
    """Surface g(e1) and its slope dg/de1 for the input range [v_lo, v_hi] around the target.

    Below the target (e1 < 0) the final arc brakes with V = v_lo < 0, above it with V = v_hi > 0;
    an infinite V (no limit on that side) leaves only the linear tail g = −c_t·e1.
    """
    # [AF66] switching curve through the target under the final input V:
    #   e = V·φ(T), T >= 0   ⇒   g(e1) = V·φ2(T(e1/V)),  dg/de1 = φ2'(T)/φ1'(T)
    # tail [WF87] (replaces the cusp at e1 = 0):  |g| <= c_t·|e1|
    g = -c_t * e1
    slope = -c_t
    v = v_lo if e1 < 0.0 else v_hi
    # |e1/V| <= TAIL_ONLY: the tail wins anyway (|g_to| ~ √|e1| ≫ c_t·|e1|), and the curve's
    # Newton iteration loses dφ1/dT to cancellation (0 below T ≈ 1e-16): a tiny setpoint or
    # measurement must not raise inside the kernel.
    if math.isfinite(v) and abs(e1) > TAIL_ONLY * abs(v):
        f2, s = braking_curve(p, m, b, e1 / v)
        g_to = v * f2
        if abs(g_to) < abs(g):
            g = g_to
            slope = s
    return g, slope


@kernel
def surface_smc_law(
    e1: float,
    e2: float,
    v_lo: float,
    v_hi: float,
    a0: float,
    a1: float,
    b: float,
    p: np.ndarray,
    m: int,
    c_t: float,
    k_s: float,
    k_sw: float,
) -> tuple[float, float]:
    """Boundary-layer sliding-mode law on the time-optimal surface; return (v, σ) [S91].

    ``v`` is the input relative to the target's equilibrium (module docstring), not yet clipped
    to the pump limits; ``k_sw`` = ∞ drops the boundary layer (pure linear reaching law).
    """
    g, slope = time_optimal_surface(e1, v_lo, v_hi, p, m, b, c_t)
    # σ = e2 − g(e1);  ė1 = e2,  ė2 = −a0·e1 − a1·e2 + b·v
    # σ̇ = −a0·e1 − (a1 + g')·e2 + b·v
    # equivalent control (σ̇ = 0):  v_eq = (a0·e1 + (a1 + g')·e2)/b
    # [S91] reaching law with boundary layer Φ = b·K/k_s:  v = v_eq − K·sat(σ/Φ)
    #   (inside the layer σ̇ = −k_s·σ; outside, v is pushed to the pump limit)
    sigma = e2 - g
    v_eq = (a0 * e1 + (a1 + slope) * e2) / b
    return reaching(v_eq, sigma, k_s, b, k_sw), sigma


@kernel
def first_order_law(e1: float, a0: float, b: float, c_t: float, k_sw: float) -> tuple[float, float]:
    """Sliding-mode law of a first-order model ẏ = −a0·y + b·v; return (v, σ) [S91].

    The time-optimal input of a first-order plant is the extreme one until the error is zero,
    so the surface is σ = e1 itself; inside the boundary layer Φ = b·K/c_t the error decays at
    the tail rate c_t.
    """
    # σ = e1;  σ̇ = −a0·e1 + b·v;  v_eq = a0·e1/b;  v = v_eq − K·sat(σ·c_t/(b·K))
    return reaching(a0 * e1 / b, e1, c_t, b, k_sw), e1


@leaf_kernel
def reaching(v_eq: float, sigma: float, rate: float, b: float, k_sw: float) -> float:
    """[S91] reaching law with boundary layer Φ = b·K/rate: v = v_eq − K·sat(σ/Φ).

    Inside the layer σ̇ = −rate·σ; ``k_sw`` = ∞ drops the layer (v = v_eq − rate·σ/b).
    """
    if math.isfinite(k_sw):
        return v_eq - k_sw * sat(sigma * rate / (b * k_sw))
    return v_eq - rate * sigma / b


@kernel
def ramp_plan_state(
    p: np.ndarray, m: int, v0: float, vb: float, r: float, par: float
) -> tuple[float, float, float, float, float, float]:
    """Start state of the rate-limited braking plan of parameter ``par`` (module docstring).

    Target above (the mirror case is the caller's): braking input ``vb`` < 0, v0 >= vb, rate
    r > 0, par >= max(0, v0/r). Returns (E1, E2, dE1/dpar, dE2/dpar, ∂E1/∂v0, ∂E2/∂v0).
    """
    lam1 = complex(p[m + M_L1], p[m + M_L1 + 1])
    lam2 = complex(p[m + M_L2], p[m + M_L2 + 1])
    beta = complex(p[m + M_BETA], p[m + M_BETA + 1])
    p_sat = (v0 - vb) / r
    e1 = 0.0
    e2 = 0.0
    d1 = 0.0
    d2 = 0.0
    s1 = 0.0
    s2 = 0.0
    for i in range(2):
        lam = lam1 if i == 0 else lam2
        coef = beta if i == 0 else -beta
        mu = -lam
        # zi = −βi·Mi,  Mi = ∫0^T e^(μ s)·v(s) ds over the pieces of the plan
        if par <= p_sat:
            # v = v0 − r·s on [0, par];  v = vm + r·(s − par) on [par, T],  vm = v0 − r·par
            vm = v0 - r * par
            tail = -vm / r
            ka0, ka1 = mode_integrals(mu, par)
            kc0, kc1 = mode_integrals(mu, tail)
            ep = cmath.exp(mu * par)
            mm = v0 * ka0 - r * ka1 + ep * (vm * kc0 + r * kc1)
            # dM/dpar = −2r·e^(μ par)·K0(μ, T − par),  ∂M/∂v0 = K0(μ, T)
            dm = -2.0 * r * ep * kc0
            kt0, _ = mode_integrals(mu, par + tail)
            sm = kt0
        else:
            # ramp to vb on [0, p_sat], hold vb on [p_sat, par], ramp back on [par, T]
            tail = -vb / r
            ka0, ka1 = mode_integrals(mu, p_sat)
            kh0, _ = mode_integrals(mu, par - p_sat)
            kc0, kc1 = mode_integrals(mu, tail)
            es = cmath.exp(mu * p_sat)
            ep = cmath.exp(mu * par)
            mm = v0 * ka0 - r * ka1 + es * vb * kh0 + ep * (vb * kc0 + r * kc1)
            # dM/dpar = −r·e^(μ par)·K0(μ, T − par),  ∂M/∂v0 = K0(μ, p_sat)
            dm = -r * ep * kc0
            sm = ka0
        z = -coef * mm
        dz = -coef * dm
        sz = -coef * sm
        e1 += z.real
        e2 += (z * lam).real
        d1 += dz.real
        d2 += (dz * lam).real
        s1 += sz.real
        s2 += (sz * lam).real
    return e1, e2, d1, d2, s1, s2


@kernel
def ramp_plan_horizon(p: np.ndarray, m: int, v0: float, vb: float, r: float) -> float:
    """Largest plan parameter whose plan lasts at most T_max (inf for real poles)."""
    t_max = float(p[m + M_TMAX])
    if not math.isfinite(t_max):
        return math.inf
    p_sat = (v0 - vb) / r
    # T = 2·par − v0/r (par <= p_sat),  T = par − vb/r (par > p_sat)
    par = 0.5 * (t_max + v0 / r)
    if par <= p_sat:
        return max(par, max(0.0, v0 / r))
    return max(t_max + vb / r, max(0.0, v0 / r))


@kernel
def rate_limited_surface(
    e1: float, p: np.ndarray, m: int, b: float, v0: float, vb: float, r: float
) -> tuple[float, float, float]:
    """Surface of the rate-limited pump, target above (e1 < 0): (g, ∂g/∂e1, ∂g/∂v0).

    Solves E1(par; v0) = e1 for the plan parameter (E1 decreases with par): a bracket by
    doubling from the scale of the short plans, |E1| ≈ b·r·par³, then safeguarded Newton.
    Outside the range of the plans (closer than the shortest one, or beyond T_max) the curve is
    continued by its tangent.
    """
    p_min = max(0.0, v0 / r)
    f1, f2, d1, d2, s1, s2 = ramp_plan_state(p, m, v0, vb, r, p_min)
    # on the shortest plan p_min = v0/r (v0 > 0) moves with v0:  dE/dv0 = ∂E/∂v0 + E'/r
    if v0 > 0.0:
        s1 += d1 / r
        s2 += d2 / r
    if e1 >= f1:
        # closer than the shortest plan: its tangent (E' vanishes at p_min; take it just after)
        if not d1 < 0.0:
            _f1, _f2, d1, d2, _s1, _s2 = ramp_plan_state(
                p, m, v0, vb, r, p_min + 1e-6 * (1.0 + p_min)
            )
        slope = d2 / d1 if d1 < 0.0 else 0.0
        return f2 + slope * (e1 - f1), slope, s2 - slope * s1
    p_max = ramp_plan_horizon(p, m, v0, vb, r)
    lo, hi = p_min, -1.0  # hi < 0: no upper bracket yet
    if math.isfinite(p_max):
        g1, g2, h1, h2, t1, t2 = ramp_plan_state(p, m, v0, vb, r, p_max)
        if e1 <= g1:
            slope = h2 / h1 if h1 < 0.0 else 0.0
            return g2 + slope * (e1 - g1), slope, t2 - slope * t1
        hi = p_max
    if hi < 0.0:
        step = math.pow(abs(e1 - f1) / (b * r), 1.0 / 3.0)
        t = p_min + step
        for _ in range(NEWTON_ITERATIONS):
            f1, f2, d1, d2, s1, s2 = ramp_plan_state(p, m, v0, vb, r, t)
            if not f1 > e1:  # reached (NaN from an overflow counts as reached)
                hi = t
                break
            lo = t
            t = p_min + 2.0 * (t - p_min)
        if hi < 0.0:
            return f2, d2 / d1 if d1 < 0.0 else 0.0, s2
    t = 0.5 * (lo + hi)
    for _ in range(NEWTON_ITERATIONS):
        f1, f2, d1, d2, s1, s2 = ramp_plan_state(p, m, v0, vb, r, t)
        if not f1 > e1:
            hi = t
        else:
            lo = t
        if abs(f1 - e1) <= 1e-12 * (1.0 + abs(e1)) or hi - lo <= 1e-12 * (1.0 + hi):
            break
        nxt = t - (f1 - e1) / d1 if d1 < 0.0 else -1.0
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        t = nxt
    slope = d2 / d1 if d1 < 0.0 else 0.0
    # ∂g/∂v0 at fixed e1:  ∂E2/∂v0 − g'·∂E1/∂v0
    return f2, slope, s2 - slope * s1


@kernel
def rate_limited_law(
    e1: float,
    e2: float,
    v0: float,
    v_lo: float,
    v_hi: float,
    a0: float,
    a1: float,
    b: float,
    p: np.ndarray,
    m: int,
    r_plan: float,
    r_max: float,
    h: float,
    c_t: float,
    k_s: float,
    k_sw: float,
) -> tuple[float, float, float]:
    """Sliding-mode law of a second-order model behind a rate-limited pump; (v, σ, mode).

    ``v0`` is the input applied at the previous sample (relative to the target's equilibrium);
    the plan uses the rate ``r_plan``, the law may use up to ``r_max``. Returns the commanded
    input v (relative, not yet clipped), σ and the mode: +1 on the rate-limited surface, 0 on
    the tail (module docstring).
    """
    # mirror so that the target is above: e → −e, v → −v, V± → −V∓
    sgn = 1.0 if e1 < 0.0 else -1.0
    f1 = sgn * e1
    f2 = sgn * e2
    w0 = sgn * v0
    vb = v_lo if sgn > 0.0 else -v_hi
    if not math.isfinite(vb) or not abs(e1) > TAIL_ONLY * abs(vb):
        v, sigma = surface_smc_law(e1, e2, v_lo, v_hi, a0, a1, b, p, m, c_t, k_s, k_sw)
        return v, sigma, 0.0
    w0c = max(w0, vb)
    g, slope, g_v = rate_limited_surface(f1, p, m, b, w0c, vb, r_plan)
    tail = -c_t * f1
    if tail <= g:
        # the tail allows less speed than the plan: linear tail, amplitude law (rates are small)
        v, sigma = surface_smc_law(e1, e2, v_lo, v_hi, a0, a1, b, p, m, c_t, k_s, k_sw)
        return v, sigma, 0.0
    # σ = f2 − g(f1; w0);  σ̇ = (−a0·f1 − a1·f2 + b·w0) − g'·f2 − (∂g/∂v0)·w = −k_s·σ
    sigma = f2 - g
    num = -a0 * f1 - a1 * f2 + b * w0 - slope * f2 + k_s * sigma
    if not g_v < 0.0:
        w = -r_max if sigma > 0.0 else r_max
    elif abs(num) < r_max * -g_v:
        w = num / g_v
    else:
        w = -r_max if num > 0.0 else r_max  # num/g_v beyond the limit, g_v < 0
    return sgn * (w0 + h * w), sgn * sigma, 1.0
