"""The PI sample the Smith-type kinds share: back-calculation, bumpless tracking, output.

References
----------
.. [AH06] K. J. Åström, T. Hägglund, *Advanced PID Control*, ISA 2006, §3.5 (back-calculation
   with tracking time Tt) and §3.6 (bumpless transfer by tracking).
"""

from __future__ import annotations

import numpy as np

from gluedose._kernel import leaf_kernel
from gluedose.controllers._protocol import X_MANUAL, X_U_APPLIED, X_U_COMPUTED


@leaf_kernel
def pi_back_calculation(x: np.ndarray, i_slot: int, h: float, tt: float) -> None:
    """I ← I + (h/Tt)·(ua − uc) in auto (the previous sample's applied and computed u) [AH06]."""
    if x[X_MANUAL] == 0.0:
        x[i_slot] += h / tt * (x[X_U_APPLIED] - x[X_U_COMPUTED])


@leaf_kernel
def pi_output(x: np.ndarray, i_slot: int, kp: float, ki: float, h: float, e: float) -> float:
    """u = kp·e + I (I tracking ua while not in auto), then I ← I + ki·h·e [AH06].

        manual count > 0:  I = ua − kp·e        (bumpless: u = ua)
        u = kp·e + I;   I ← I + ki·h·e;   x[ua] = x[uc] = u
    """
    if x[X_MANUAL] != 0.0:
        x[i_slot] = x[X_U_APPLIED] - kp * e
    u: float = kp * e + x[i_slot]
    x[i_slot] += ki * h * e
    x[X_U_APPLIED] = u
    x[X_U_COMPUTED] = u
    return u
