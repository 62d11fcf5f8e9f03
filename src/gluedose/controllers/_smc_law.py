"""Sliding-mode control law of the paper, Eq. (32)-(33), with an optional boundary layer.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, §3.3, Eq. (32)-(36).
.. [S91] J.-J. E. Slotine, W. Li, *Applied Nonlinear Control*, Prentice Hall 1991, §7.2:
   the boundary layer sat(s/φ) replacing sign(s).

Symbols
-------
===========  ==========================================================================
x̂1..x̂3       observer estimates of y, ẏ, ÿ
yd..y⃛d      reference and its derivatives (TD: v1, v2, its acceleration; y⃛d = 0)
e, ė, ë      tracking errors (sign: see the reading below)
s            sliding variable of Eq. (32), ŝ its estimate from x̂
r̂            the derivative terms of ṡ that the law cancels (Eq. 33)
a(x̂)         the known part of ẋ3 (Eq. 6), coefficients a2, a1, a0
b            input gain of Eq. (6)
f̂            estimate of the total disturbance f (NNSO third output, or 0)
kg           reaching gain: ṡ = −kg·s for the nominal loop [1/s]
k_sw, φ      switching gain [units of ṡ] and boundary-layer half-width [units of s]; k_sw = 0
             is Eq. (33) as printed (a proportional reaching law, no switching term)
===========  ==========================================================================

Reading (docs/paper.md: reading). Eq. (32) defines the error as state minus reference, but
Eq. (33) prints the estimated errors as reference minus estimate and leaves a(x̂) out. Only the
sign of Eq. (32) together with the compensation of a(x̂) makes the nominal loop obey
ṡ = −kg·s (differentiate Eq. 32 along Eq. 6): that is the default (:func:`smc_law`). With the
printed signs ŝ changes sign while the kg·ŝ term does not, which puts the sliding variable's
pole at +kg: ``paper_signs = true`` reproduces Eq. (33) exactly as printed (sign q = −1 on the
errors, no a(x̂)) to show that it diverges.
"""

from __future__ import annotations

import numpy as np

from gluedose._kernel import leaf_kernel

# Parameter block of the law (offsets inside the block):
NS_C1, NS_C2, NS_KG = 0, 1, 2
NS_KSW, NS_PHI = 3, 4  # switching gain, boundary layer (φ = 0: sign)
NS_SIGN = 5  # q = +1 (consistent, e = x̂ − yd) or −1 (printed ê = yd − x̂)
NS_COMP_A = 6  # 1: compensate a(x̂) (consistent), 0: Eq. (33) as printed
NS_A = 7  # a2, a1, a0 (3)
NS_B = 10
NS_SIZE = 11


@leaf_kernel
def sat(x: float) -> float:
    """Saturation to [−1, 1]."""
    return min(1.0, max(-1.0, x))


@leaf_kernel
def smc_law(
    ps: np.ndarray,
    xh: np.ndarray,
    yd: float,
    yd1: float,
    yd2: float,
    yd3: float,
    f_hat: float,
) -> tuple[float, float]:
    """Sliding-mode law Eq. (32)-(33) of [P] (signs: module docstring); return (u, ŝ)."""
    q = ps[NS_SIGN]
    # Eq. (32)-(33), q = +1 (consistent) or −1 (as printed):
    #   e = q(x̂1 − yd),  ė = q(x̂2 − ẏd),  ë = q(x̂3 − ÿd)
    #   ŝ = c1·e + c2·ė + ë,   r̂ = c1·ė + c2·ë − y⃛d
    #   u = (−kg·ŝ − k_sw·sat(ŝ/φ) − r̂ − a(x̂) − f̂)/b     (a(x̂) dropped when printed)
    e0 = q * (xh[0] - yd)
    e1 = q * (xh[1] - yd1)
    e2 = q * (xh[2] - yd2)
    s = ps[NS_C1] * e0 + ps[NS_C2] * e1 + e2
    r_hat = ps[NS_C1] * e1 + ps[NS_C2] * e2 - yd3
    phi = ps[NS_PHI]
    switch = sat(s / phi) if phi > 0.0 else np.sign(s)
    a_x = -(ps[NS_A] * xh[2] + ps[NS_A + 1] * xh[1] + ps[NS_A + 2] * xh[0])
    u = (-ps[NS_KG] * s - ps[NS_KSW] * switch - r_hat - ps[NS_COMP_A] * a_x - f_hat) / ps[NS_B]
    return u, s


def smc_params(
    *,
    c1: float,
    c2: float,
    kg: float,
    a: tuple[float, float, float],
    b: float,
    switching_gain: float = 0.0,
    boundary_layer: float = 0.0,
    paper_signs: bool = False,
) -> np.ndarray:
    """Parameter block of :func:`smc_law` (layout ``NS_*``)."""
    ps = np.zeros(NS_SIZE)
    ps[NS_C1], ps[NS_C2], ps[NS_KG] = c1, c2, kg
    ps[NS_KSW], ps[NS_PHI] = switching_gain, boundary_layer
    ps[NS_SIGN] = -1.0 if paper_signs else 1.0
    ps[NS_COMP_A] = 0.0 if paper_signs else 1.0
    ps[NS_A : NS_A + 3] = a
    ps[NS_B] = b
    return ps
