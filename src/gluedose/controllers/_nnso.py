"""Neural-network state observer (NNSO) of the paper, Eq. (9)-(25).

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, §3.2, Eq. (9)-(25).
.. [IS96] P. A. Ioannou, J. Sun, *Robust Adaptive Control*, Prentice Hall 1996, §4.3.5:
   the normalised gradient law (used by the ``"normalised"`` option, not by [P]).
.. [FPW98] G. F. Franklin, J. D. Powell, M. Workman, *Digital Control of Dynamic Systems*,
   3rd ed., §8.2.2: the current estimator.

Symbols (the reading of docs/paper.md)
----------------------------------------
===========  ==========================================================================
x̂ = xh       state estimate [x1, x2, x3] = [y, ẏ, ÿ] of the Eq. (6) model (n = 3)
A, B, C      companion matrix of a(x) (coefficients a2, a1, a0), B = [0, 0, b]ᵀ, C = [1, 0, 0]
L            observer gain of Eq. (11) from β and ε, computed in :func:`nnso_design`
σ            the s = 9 Gaussian activations of Eq. (13), centres c_j·[1, 1, 1], width ρ
Ŵ = W        output weights, Ŵ ∈ R^{9×3} (stored row-major, W[j, i] at 3j + i)
w            network output Ŵᵀσ(x̂) ∈ R³ (Eq. 15); its third entry is f̂
ỹ            output error y − C·x̂ (Eq. 20); the innovation of the discrete observers
g            sensitivity (C(A − LC)⁻¹)ᵀ of Eq. (24)-(25) (discrete counterpart: see below)
η, κ         learning rate and leakage gain of Eq. (22)/(25)
δ            regressor-energy floor of the normalised law
h            sample time [s]
===========  ==========================================================================

Adaptive law. Eq. (25) is read dimensionally, with Ŵᵀ ∈ R^{3×9} (:func:`nn_weight_update`):
it is then the gradient descent on J = ½ỹ² (Eq. 21), because a constant error of the network
output gives the steady-state output error gᵀ·(that error). With the paper's ε = 0.001,
g ≈ −ε³·[a1, a2, 1], so the leakage balance bounds |f̂| by (η/κ)|g3|·‖σ‖² ≈ 4.5e−9: the NN
is inert (in a paper-scale run |f̂| stays near 1e−13). Two options change that (not in [P]):

* ``law = "normalised"`` [IS96]: the same Eq. (25) with η divided by ‖g‖² and by the regressor
  energy δ + σᵀσ, and κ divided by ‖g‖ (:func:`nnso_design`, :func:`nn_adapt`). f̂ then moves
  towards f at the rate η [1/s] whatever ε and ρ are.
* ``inject = "third"``: only the third network output enters Eq. (17) (the disturbance is
  matched: it enters ẋ3 only, Eq. 6). Implemented by zeroing g1, g2, so the first two columns
  of Ŵ stay zero. With all three outputs injected (Eq. 17 as printed) the equilibrium of the
  gradient is the minimum-norm injection, whose third entry is only f/(1 + (g1² + g2²)/g3²)
  ≈ 0.77·f; and the normalised law with all three injected diverges within 0.1 s at
  ε = 0.001, because w1, w2 reach ỹ through x̂1, x̂2 within one sample, about 10⁶ times more
  strongly than the steady-state sensitivity g the law is normalised by.

The normalised law needs an observer that is exact for its model: it turns ỹ/g3 into
disturbance units, so with ε = 0.001 any O(h) discretisation error of the Euler form (whose
estimate leads the plant by one sample, x̂ ≈ x(t_k + h)) shows up as |f̂| of hundreds. With
``method = "current"`` and the exact model coefficients it follows a constant input
disturbance.

Discretisations (``method``):

* ``"euler"`` (:func:`nnso_euler_step`): forward Euler of Eq. (17) from t_{k−1} to t_k with the
  applied u_{k−1}, the network output at x̂_{k−1} and the innovation at the newest sample y_k
  (Han's discrete ESO form, see :mod:`gluedose.controllers._eso`); the weights take one Euler
  step of Eq. (25) with the same ỹ and σ.
* ``"current"`` [FPW98] (:func:`nnso_current_step`): predict with the exact ZOH model of
  (A, [B I]), correct with y_k. The correction gain M maps the continuous observer poles λ of
  A − LC exactly to e^{λh} (Ackermann's formula), and the adaptive law uses the discrete
  counterpart of g, the steady-state innovation per unit of injection, which tends to the
  continuous g as h → 0 (both in :func:`nnso_design`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm

from gluedose._kernel import leaf_kernel, with_single_threaded_blas
from gluedose.errors import ConfigError

N_NEURONS = 9
N_STATES = 3

# Parameter block q of one NNSO (offsets inside the block):
NQ_H = 0  # sample time h [s]
NQ_A = 1  # a2, a1, a0 (3)
NQ_B = 4  # b
NQ_L = 5  # L1, L2, L3 (3)
NQ_G = 8  # g (3): sensitivity used by the adaptive law (masked for inject = "third")
NQ_C = 11  # the 9 scalar centres c_j
NQ_RHO = 20  # width ρ
NQ_ETA = 21  # η (already divided by ‖g‖² for the normalised law)
NQ_KAPPA = 22  # κ (already divided by ‖g‖ for the normalised law)
NQ_NORM = 23  # 1.0: divide η by (δ + σᵀσ) at every sample (normalised law), else 0.0
NQ_DELTA = 24  # δ, regressor-energy floor of the normalised law
NQ_METHOD = 25  # 0.0 forward Euler, 1.0 current estimator
NQ_PHI = 26  # Φ (3×3 row-major)
NQ_GU = 35  # Γu (3)
NQ_GW = 38  # Γw (3×3 row-major)
NQ_M = 47  # current-estimator gain M (3)
NQ_SIZE = 50

# State block z of one NNSO (offsets inside the block):
NZ_XH = 0  # x̂ (3)
NZ_W = 3  # Ŵ (27), W[j, i] at NZ_W + 3j + i
NZ_SIGMA = 30  # σ(x̂) (9) at the current x̂
NZ_OUT = 39  # w = Ŵᵀσ(x̂) (3)
NZ_FHAT = NZ_OUT + 2  # f̂, the third network output
NZ_YT = 42  # ỹ of the last step
NZ_SIZE = 43

METHODS = {"euler": 0.0, "current": 1.0}
LAWS = ("paper", "normalised")
INJECT = ("all", "third")


@leaf_kernel
def rbf_activations(xh: np.ndarray, centres: np.ndarray, rho: float, sigma: np.ndarray) -> None:
    """Gaussian activations of the RBF hidden layer, Eq. (13) of [P], written into ``sigma``."""
    # Eq. (13), centres c_j·[1, 1, 1]:  σ_j = exp(−‖x̂ − c_j·[1,1,1]‖² / (2ρ²))
    for j in range(centres.shape[0]):
        d2 = 0.0
        for i in range(xh.shape[0]):
            dx = xh[i] - centres[j]
            d2 += dx * dx
        sigma[j] = math.exp(-d2 / (2.0 * rho * rho))


@leaf_kernel
def rbf_output(w_hat: np.ndarray, sigma: np.ndarray, out: np.ndarray) -> None:
    """Network output Ŵᵀσ(x̂), Eq. (14)-(15) of [P], written into ``out`` (f̂ = out[2])."""
    # Eq. (15):  out_i = Σ_j Ŵ[j, i]·σ_j
    n = out.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(sigma.shape[0]):
            acc += w_hat[n * j + i] * sigma[j]
        out[i] = acc


@leaf_kernel
def nn_weight_update(
    w_hat: np.ndarray,
    g: np.ndarray,
    sigma: np.ndarray,
    y_tilde: float,
    eta: float,
    kappa: float,
    h: float,
) -> None:
    """One forward-Euler step of the adaptive law Eq. (21)-(25) of [P], in place."""
    n = g.shape[0]
    # Eq. (25) (module docstring):  Ŵᵀ' = −η·g·ỹ·σᵀ − κ|ỹ|·Ŵᵀ,  i.e. for neuron j, output i:
    #   Ŵ[j, i] += h·(−η·g_i·ỹ·σ_j − κ|ỹ|·Ŵ[j, i])
    leak = kappa * abs(y_tilde)
    for j in range(sigma.shape[0]):
        for i in range(n):
            k = n * j + i
            w_hat[k] += h * (-eta * g[i] * y_tilde * sigma[j] - leak * w_hat[k])


@leaf_kernel
def nn_adapt(q: np.ndarray, z: np.ndarray, y_tilde: float) -> None:
    """Adapt Ŵ with ỹ and the activations of the previous estimate (Eq. 25, law of ``q``)."""
    sigma = z[NZ_SIGMA : NZ_SIGMA + N_NEURONS]
    eta = q[NQ_ETA]
    if q[NQ_NORM] != 0.0:
        # normalised law [IS96]: η_k = η / (δ + σᵀσ)   (η already divided by ‖g‖²)
        energy = 0.0
        for j in range(N_NEURONS):
            energy += sigma[j] * sigma[j]
        eta = eta / (q[NQ_DELTA] + energy)
    nn_weight_update(
        z[NZ_W : NZ_W + 3 * N_NEURONS],
        q[NQ_G : NQ_G + N_STATES],
        sigma,
        y_tilde,
        eta,
        q[NQ_KAPPA],
        q[NQ_H],
    )


@leaf_kernel
def nn_evaluate(q: np.ndarray, z: np.ndarray) -> None:
    """Evaluate σ(x̂) and w = Ŵᵀσ(x̂) at the current estimate (Eq. 13-15)."""
    sigma = z[NZ_SIGMA : NZ_SIGMA + N_NEURONS]
    rbf_activations(z[NZ_XH : NZ_XH + N_STATES], q[NQ_C : NQ_C + N_NEURONS], q[NQ_RHO], sigma)
    rbf_output(z[NZ_W : NZ_W + 3 * N_NEURONS], sigma, z[NZ_OUT : NZ_OUT + N_STATES])


@leaf_kernel
def nnso_start(q: np.ndarray, z: np.ndarray, y: float) -> None:
    """Initialise the NNSO at the first sample: x̂ = [y, 0, 0], Ŵ = 0, σ and w evaluated."""
    z[:] = 0.0
    z[NZ_XH] = y
    nn_evaluate(q, z)


@leaf_kernel
def nnso_euler_step(q: np.ndarray, z: np.ndarray, y: float, u: float) -> float:
    """Observer Eq. (17) of [P] and law Eq. (25), one forward-Euler step; return ỹ."""
    xh = z[NZ_XH : NZ_XH + N_STATES]
    w = z[NZ_OUT : NZ_OUT + N_STATES]
    h = q[NQ_H]
    # Eq. (17):  x̂' = A·x̂ + B·u + Ŵᵀσ(x̂) + L(y − C·x̂),   ỹ = y_k − x̂1 (Eq. 20)
    #   x̂1' = x̂2 + w1 + L1·ỹ
    #   x̂2' = x̂3 + w2 + L2·ỹ
    #   x̂3' = −(a2·x̂3 + a1·x̂2 + a0·x̂1) + b·u + w3 + L3·ỹ
    y_tilde: float = y - xh[0]
    d0 = xh[1] + w[0] + q[NQ_L] * y_tilde
    d1 = xh[2] + w[1] + q[NQ_L + 1] * y_tilde
    ax = -(q[NQ_A] * xh[2] + q[NQ_A + 1] * xh[1] + q[NQ_A + 2] * xh[0])
    d2 = ax + q[NQ_B] * u + w[2] + q[NQ_L + 2] * y_tilde
    xh[0] += h * d0
    xh[1] += h * d1
    xh[2] += h * d2
    nn_adapt(q, z, y_tilde)
    nn_evaluate(q, z)
    z[NZ_YT] = y_tilde
    return y_tilde


@leaf_kernel
def nnso_current_step(q: np.ndarray, z: np.ndarray, y: float, u: float) -> float:
    """Observer Eq. (17) of [P] as a digital current estimator [FPW98]; return ỹ."""
    xh = z[NZ_XH : NZ_XH + N_STATES]
    w = z[NZ_OUT : NZ_OUT + N_STATES]
    # predict (exact ZOH of Eq. 17 without the output injection):
    #   x̂⁻ = Φ·x̂ + Γu·u_{k−1} + Γw·w
    # correct with the newest sample:
    #   ỹ = y_k − C·x̂⁻,   x̂ = x̂⁻ + M·ỹ
    x0, x1, x2 = xh[0], xh[1], xh[2]
    w0, w1, w2 = w[0], w[1], w[2]
    for i in range(N_STATES):
        r = N_STATES * i
        xh[i] = (
            q[NQ_PHI + r] * x0
            + q[NQ_PHI + r + 1] * x1
            + q[NQ_PHI + r + 2] * x2
            + q[NQ_GU + i] * u
            + q[NQ_GW + r] * w0
            + q[NQ_GW + r + 1] * w1
            + q[NQ_GW + r + 2] * w2
        )
    y_tilde: float = y - xh[0]
    for i in range(N_STATES):
        xh[i] += q[NQ_M + i] * y_tilde
    nn_adapt(q, z, y_tilde)
    nn_evaluate(q, z)
    z[NZ_YT] = y_tilde
    return y_tilde


@leaf_kernel
def nnso_step(q: np.ndarray, z: np.ndarray, y: float, u: float) -> float:
    """Advance the NNSO by one sample with the method of ``q``; return ỹ."""
    if q[NQ_METHOD] == 1.0:
        return nnso_current_step(q, z, y, u)
    return nnso_euler_step(q, z, y, u)


@dataclass(frozen=True, slots=True)
class NnsoDesign:
    """Build-time result of :func:`nnso_design`.

    Attributes
    ----------
    params : numpy.ndarray
        The kernel parameter block q (layout ``NQ_*``).
    report : dict
        Engineering values for the ``parameters`` of a spec (gains, poles, g, M).
    """

    params: np.ndarray
    report: dict[str, Any]


def _ackermann_current(phi: np.ndarray, c: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Gain M with eig((I − M·C)·Φ) = ``poles``: Ackermann for the pair (Φ, C·Φ)."""
    n = phi.shape[0]
    cp = c @ phi
    rows = [cp]
    for _ in range(n - 1):
        rows.append(rows[-1] @ phi)
    obs = np.vstack(rows)
    coeffs = np.real(np.poly(poles))
    alpha = np.zeros_like(phi)
    power = np.eye(n)
    for k in range(n, -1, -1):  # α(Φ) = Φⁿ + c1·Φⁿ⁻¹ + … + cn·I
        alpha += coeffs[k] * power
        power = power @ phi
    unit = np.zeros(n)
    unit[-1] = 1.0
    return np.asarray(alpha @ np.linalg.solve(obs, unit))


@with_single_threaded_blas
def nnso_design(
    *,
    a: tuple[float, float, float],
    b: float,
    beta: tuple[float, float, float],
    eps: float,
    centres: tuple[float, ...],
    rho: float,
    eta: float,
    kappa: float,
    h: float,
    method: str = "euler",
    law: str = "paper",
    inject: str = "all",
    delta: float = 1e-3,
) -> NnsoDesign:
    """Parameter block of an NNSO for the model ẋ3 = a(x) + b·u + f (Eq. 6).

    Parameters
    ----------
    a : tuple of float
        (a2, a1, a0) of a(x) = −(a2·x3 + a1·x2 + a0·x1).
    b : float
        Input gain.
    beta : tuple of float
        β of L_i = β_i/ε^i.
    eps : float
        ε > 0 [s].
    centres : tuple of float
        The nine scalar centres c_j (centre vectors c_j·[1, 1, 1]).
    rho : float
        Gaussian width ρ > 0.
    eta, kappa : float
        Learning rate and leakage of Eq. (25) (rates [1/s] for the normalised law).
    h : float
        Sample time [s].
    method : {"euler", "current"}
        Discretisation (module docstring).
    law : {"paper", "normalised"}
        Eq. (25) as printed, or its normalised form.
    inject : {"all", "third"}
        Network outputs entering Eq. (17).
    delta : float
        Regressor-energy floor of the normalised law.

    Returns
    -------
    NnsoDesign
    """
    if len(centres) != N_NEURONS:
        raise ConfigError(f"the NNSO needs {N_NEURONS} centres, got {len(centres)}")
    a2, a1, a0 = a
    amat = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-a0, -a1, -a2]])
    bvec = np.array([0.0, 0.0, b])
    cvec = np.array([[1.0, 0.0, 0.0]])
    gain_l = np.array([beta[i] / eps ** (i + 1) for i in range(N_STATES)])  # L_i = β_i/ε^i
    a_lc = amat - np.outer(gain_l, cvec)
    lam = np.linalg.eigvals(a_lc)
    if not np.all(lam.real < 0):
        raise ConfigError(f"A − LC is not Hurwitz for beta={list(beta)}, eps={eps}: poles {lam}")
    # ZOH matrices from one exponential of [[A, [B I]], [0, 0]] (Van Loan):
    #   Φ = e^{Ah},  Γu = ∫₀ʰ e^{As} ds·B,  Γw = ∫₀ʰ e^{As} ds
    aug = np.zeros((2 * N_STATES + 1, 2 * N_STATES + 1))
    aug[:N_STATES, :N_STATES] = amat
    aug[:N_STATES, N_STATES] = bvec
    aug[:N_STATES, N_STATES + 1 :] = np.eye(N_STATES)
    ex = expm(aug * h)
    phi = ex[:N_STATES, :N_STATES]
    gamma_u = ex[:N_STATES, N_STATES]
    gamma_w = ex[:N_STATES, N_STATES + 1 :]
    gain_m = _ackermann_current(phi, cvec, np.exp(lam * h))
    # sensitivity of the steady-state output error to a constant injection w (Eq. 24-25):
    #   continuous (Euler):  gᵀ = C(A − LC)⁻¹
    #   current estimator:   gᵀ = −C(I − Φ(I − MC))⁻¹Γw   (→ C(A − LC)⁻¹ as h → 0)
    if method == "current":
        closed = phi @ (np.eye(N_STATES) - np.outer(gain_m, cvec))
        g = -(cvec @ np.linalg.solve(np.eye(N_STATES) - closed, gamma_w)).ravel()
    else:
        g = (cvec @ np.linalg.inv(a_lc)).ravel()
    g_used = g.copy()
    if inject == "third":
        g_used[:2] = 0.0
    norm2 = float(g_used @ g_used)
    eta_k, kappa_k = eta, kappa
    # normalised law [IS96], constant part:  η → η/‖g‖²,  κ → κ/‖g‖  (δ + σᵀσ in nn_adapt)
    if law == "normalised":
        eta_k = eta / norm2
        kappa_k = kappa / math.sqrt(norm2)
    q = np.zeros(NQ_SIZE)
    q[NQ_H] = h
    q[NQ_A : NQ_A + 3] = (a2, a1, a0)
    q[NQ_B] = b
    q[NQ_L : NQ_L + 3] = gain_l
    q[NQ_G : NQ_G + 3] = g_used
    q[NQ_C : NQ_C + N_NEURONS] = centres
    q[NQ_RHO] = rho
    q[NQ_ETA] = eta_k
    q[NQ_KAPPA] = kappa_k
    q[NQ_NORM] = 1.0 if law == "normalised" else 0.0
    q[NQ_DELTA] = delta
    q[NQ_METHOD] = METHODS[method]
    q[NQ_PHI : NQ_PHI + 9] = phi.ravel()
    q[NQ_GU : NQ_GU + 3] = gamma_u
    q[NQ_GW : NQ_GW + 9] = gamma_w.ravel()
    q[NQ_M : NQ_M + 3] = gain_m
    report: dict[str, Any] = {
        "observer_gain_L": gain_l.tolist(),
        "observer_poles": [[float(p.real), float(p.imag)] for p in lam],
        "adaptive_law_g": g_used.tolist(),
    }
    if method == "current":
        report["current_estimator_M"] = gain_m.tolist()
    return NnsoDesign(q, report)
