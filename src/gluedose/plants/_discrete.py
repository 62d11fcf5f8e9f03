"""Exact zero-order-hold discretisation with a fractional dead time, and the plant kernels.

A piecewise-constant input v_k held over [kh, (k+1)h) reaches the plant τ = D·h + θ later
(D = ⌊τ/h⌋, 0 ≤ θ < h). Over one sample the delayed input is v_{k−D−1} on [kh, kh+θ) and v_{k−D}
on [kh+θ, (k+1)h), so the exact sampled plant is (modified z-transform; Åström & Wittenmark,
*Computer-Controlled Systems*, 3rd ed., §2.3 "Systems with time delay"):

    x_{k+1} = Φ x_k + Γ0 v_{k−D} + Γ1 v_{k−D−1},     y_k = C x_k
    Φ  = e^{Ah},   Γ0 = ∫_0^{h−θ} e^{As} ds B,   Γ1 = e^{A(h−θ)} ∫_0^{θ} e^{As} ds B

The integrals come from one matrix exponential of the augmented matrix [[A, B], [0, 0]]
(scipy.linalg.expm, Van Loan's method). Inputs before t = 0 are zero (plant at rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.signal import tf2ss

from gluedose._kernel import leaf_kernel, single_threaded_blas
from gluedose._validation import positive_param
from gluedose.plants._model import LinearModel

# Parameter layout of a discrete plant, p:
#   p[0] = n (states), p[1] = D (whole samples of delay), p[2] = buffer length D + 2,
#   then Φ (n·n, row-major), Γ0 (n), Γ1 (n), C (n).
# State layout, x:
#   x[0:n] plant states, x[n] ring-buffer head, x[n+1 : n+1+D+2] past inputs v.
P_N, P_D, P_NBUF, P_HEADER = 0, 1, 2, 3


@leaf_kernel
def plant_output(p: np.ndarray, x: np.ndarray) -> float:
    """Sampled output y_k = C x_k of the exact ZOH plant (strictly proper, no feed-through)."""
    n = int(p[P_N])
    c0 = P_HEADER + n * n + 2 * n
    y = 0.0
    for i in range(n):
        y += p[c0 + i] * x[i]
    return y


@leaf_kernel
def plant_advance(p: np.ndarray, x: np.ndarray, v: float) -> None:
    """Advance one sample: x_{k+1} = Φ x_k + Γ0 v_{k−D} + Γ1 v_{k−D−1} (module docstring)."""
    n = int(p[P_N])
    d = int(p[P_D])
    nbuf = int(p[P_NBUF])
    head = int(x[n]) + 1
    if head == nbuf:  # ring indices by comparison: an integer modulo costs more than the rest
        head = 0
    x[n + 1 + head] = v  # v_k
    ia = head - d  # v_{k-D}; 0 <= d < nbuf - 1
    if ia < 0:
        ia += nbuf
    ib = ia - 1  # v_{k-D-1}
    if ib < 0:
        ib += nbuf
    va = x[n + 1 + ia]
    vb = x[n + 1 + ib]
    x[n] = head
    phi0 = P_HEADER
    g0 = phi0 + n * n
    g1 = g0 + n
    # x_{k+1} = Φ x_k + Γ0 v_{k−D} + Γ1 v_{k−D−1}
    # (orders up to 3 read the old state into scalars: no allocation in the hot loop)
    if n == 1:
        x[0] = p[phi0] * x[0] + p[g0] * va + p[g1] * vb
    elif n == 2:
        a0, a1 = x[0], x[1]
        x[0] = p[phi0] * a0 + p[phi0 + 1] * a1 + p[g0] * va + p[g1] * vb
        x[1] = p[phi0 + 2] * a0 + p[phi0 + 3] * a1 + p[g0 + 1] * va + p[g1 + 1] * vb
    elif n == 3:
        a0, a1, a2 = x[0], x[1], x[2]
        for i in range(3):
            r = phi0 + 3 * i
            x[i] = (p[r] * a0 + p[r + 1] * a1 + p[r + 2] * a2
                    + p[g0 + i] * va + p[g1 + i] * vb)
    else:
        old = x[:n].copy()
        for i in range(n):
            acc = p[g0 + i] * va + p[g1 + i] * vb
            for j in range(n):
                acc += p[phi0 + i * n + j] * old[j]
            x[i] = acc


@leaf_kernel
def plant_hold(p: np.ndarray, x: np.ndarray, v: float, x_unit: np.ndarray) -> None:
    """Put the plant at rest under the input v held forever.

    x = x_unit·v, where x_unit is the steady state per unit input, (I − Φ)⁻¹(Γ0 + Γ1), and
    every past input of the delay buffer is v (the output then stays at G(0)·v).
    """
    n = int(p[P_N])
    for i in range(n):
        x[i] = x_unit[i] * v
    for i in range(int(p[P_NBUF])):
        x[n + 1 + i] = v


def phase_variables(plant: DiscretePlant, x: np.ndarray) -> np.ndarray:
    """Output and its derivatives [y, ẏ, …, y⁽ⁿ⁻¹⁾] at a sample, from the plant state.

    For a model without zeros, y⁽ⁱ⁾ = C Aⁱ x (C Aⁱ⁻¹ B = 0 for i < n), which are the states
    x1, x2, x3 of Eq. (6) of the paper for the third-order model. Works on a batch of states
    (rows) too.
    """
    a, _, c, _ = tf2ss(np.asarray(plant.model.num), np.asarray(plant.model.den))
    n = a.shape[0]
    rows = [c[0]]
    for _ in range(n - 1):
        rows.append(rows[-1] @ a)
    out: np.ndarray = np.asarray(x)[..., :n] @ np.array(rows).T
    return out


@dataclass(frozen=True, slots=True)
class DiscretePlant:
    """The exact sampled form of a :class:`LinearModel` at step ``dt``.

    Attributes
    ----------
    params : numpy.ndarray
        Kernel parameter vector (layout in the module source).
    state_size : int
        Length of the kernel state vector.
    delay_samples : int
        D = ⌊τ/h⌋.
    delay_fraction : float
        θ = τ − D·h [s], 0 ≤ θ < h.
    """

    model: LinearModel
    dt: float
    params: np.ndarray
    state_size: int
    delay_samples: int
    delay_fraction: float

    def initial_state(self) -> np.ndarray:
        """State of the plant at rest (x = 0, no past input)."""
        return np.zeros(self.state_size)

    def zoh_blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Φ, Γ0, Γ1, C) of the sampled plant, read from its kernel parameter vector."""
        n = int(self.params[P_N])
        o = P_HEADER
        phi = self.params[o : o + n * n].reshape(n, n)
        g0 = self.params[o + n * n : o + n * n + n]
        g1 = self.params[o + n * n + n : o + n * n + 2 * n]
        c = self.params[o + n * n + 2 * n : o + n * n + 3 * n]
        return phi, g0, g1, c


def discretise(model: LinearModel, dt: float) -> DiscretePlant:
    """Exact ZOH discretisation of ``model`` with its (possibly fractional) dead time.

    Parameters
    ----------
    model : LinearModel
        Continuous plant.
    dt : float
        Sample time h [s], > 0.

    Returns
    -------
    DiscretePlant
    """
    h = positive_param("dt", dt)
    a, b, c, _ = tf2ss(np.asarray(model.num), np.asarray(model.den))
    n = a.shape[0]
    # Whole samples and fraction; a delay within 1e-9 h of a whole number is taken as whole so
    # that 3.73 s at 10 ms gives D = 373, θ = 0 despite binary rounding.
    ratio = model.dead_time / h
    d = math.floor(ratio + 1e-9)
    theta = max(0.0, (ratio - d) * h)
    if theta < 1e-9 * h:
        theta = 0.0
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = a
    aug[:n, n] = b[:, 0]

    def phi_gamma(t: float) -> tuple[np.ndarray, np.ndarray]:
        e = expm(aug * t)
        return e[:n, :n], e[:n, n]

    with single_threaded_blas():
        phi, _ = phi_gamma(h)
        phi_a, gamma0 = phi_gamma(h - theta)
        _, gth = phi_gamma(theta)
    gamma1 = phi_a @ gth
    nbuf = d + 2
    params = np.concatenate(
        [[float(n), float(d), float(nbuf)], phi.ravel(), gamma0, gamma1, c[0, :]]
    ).astype(np.float64)
    return DiscretePlant(
        model=model,
        dt=h,
        params=params,
        state_size=n + 1 + nbuf,
        delay_samples=d,
        delay_fraction=theta,
    )
