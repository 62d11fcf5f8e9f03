"""Pump actuator: output limits and an optional rate limit, applied before the plant."""

from __future__ import annotations

from gluedose._kernel import leaf_kernel


@leaf_kernel
def actuator_limit(u: float, u_prev: float, u_min: float, u_max: float, du_max: float) -> float:
    """Input the pump really applies.

        u_a = clip(clip(u, u_prev − Δ, u_prev + Δ), u_min, u_max),   Δ = rate_max·dt

    ``du_max`` = Δ per sample (``inf`` for no rate limit); ``u_prev`` is the previously applied
    input (the pump starts at 0, the operating point).
    """
    if u > u_prev + du_max:
        u = u_prev + du_max
    elif u < u_prev - du_max:
        u = u_prev - du_max
    if u > u_max:
        u = u_max
    elif u < u_min:
        u = u_min
    return u
