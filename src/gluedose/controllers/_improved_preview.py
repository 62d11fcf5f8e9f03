"""Kind ``improved``: the setpoint preview (item 8 of :mod:`gluedose.controllers.kinds.improved`).

The plan of the coming setpoints (:func:`plan_update`: the forgotten mean of the forecasts of
each instant, in a ring of past and future samples) and its Gaussian smoother with the first two
derivatives (:func:`preview_target`), what the law tracks while a setpoint is previewed.
"""

from __future__ import annotations

import math

import numpy as np

from gluedose._kernel import kernel
from gluedose.controllers._improved_layout import (
    P_DT,
    P_PV_BETA,
    P_PV_SIGMA,
    P_PV_WIDTH,
    Q_HIST,
    Q_HIST_N,
    Q_HIST_PAST,
    Q_PV,
    X_HIST_HEAD,
    X_PLAN_FILLED,
)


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
