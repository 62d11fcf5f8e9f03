"""Tracking differentiators: Eq. (7) linear discrete TD, Eq. (8) sign TD, Han's fhan TD.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, §3.1, Eq. (7)-(8).
.. [H09] J. Han, "From PID to active disturbance rejection control", IEEE Trans. Industrial
   Electronics 56 (2009) 900-906, §III-A: the discrete time-optimal TD and the function fhan.

Symbols
-------
===========  ==========================================================================
yd           input signal of the TD (the setpoint) [y units]
v1, v2       TD states: the transient profile of yd and its derivative ([P] calls them x1, x2)
acc          acceleration the TD applies over [t_k, t_{k+1}); used as ÿd by the controllers
r            speed factor: Eq. (7) bandwidth [rad/s]; Eq. (8) and fhan acceleration bound
             [y units/s²]
h            integration step = sample time [s]
h0           fhan filter factor [s], h0 >= h (fhan's linear zone has time constant h0)
===========  ==========================================================================

Every step kernel works on a state slice ``v = [v1, v2]`` in place and returns ``acc``, the
acceleration it applied over the step. The controllers use y⃛d = 0 (docs/paper.md: reading).

Discretisation of Eq. (8) (:func:`td_sign_step`): forward Euler, the sign law evaluated at
t_k and held over the step. Near the target the switching curve is crossed every sample, so
the Euler sign TD chatters (|v2| a few r·h, |v1 − yd| a few r·h²): the reason [H09] replaced it
by fhan, the exact discrete time-optimal synthesis, which reaches the target without
chattering.
"""

from __future__ import annotations

import math

import numpy as np

from gluedose._kernel import leaf_kernel
from gluedose.controllers._registry import DesignContext, ParamReader
from gluedose.errors import ConfigError

#: Codes of the TD kinds in parameter vectors.
TD_FHAN, TD_LINEAR, TD_SIGN = 0.0, 1.0, 2.0
TD_CODES = {"fhan": TD_FHAN, "linear": TD_LINEAR, "sign": TD_SIGN}


@leaf_kernel
def td_linear_step(v: np.ndarray, yd: float, r: float, h: float) -> float:
    """Advance the linear discrete TD of Eq. (7) of [P] by one step; return acc."""
    # Eq. (7):  x1(k+1) = x1(k) + h·x2(k)
    #           x2(k+1) = x2(k) + h·{−r²[x1(k) − yd(k)] − 2r·x2(k)}
    acc: float = -r * r * (v[0] - yd) - 2.0 * r * v[1]
    v[0] += h * v[1]
    v[1] += h * acc
    return acc


@leaf_kernel
def td_sign_step(v: np.ndarray, yd: float, r: float, h: float) -> float:
    """Advance the sign TD of Eq. (8) of [P] by one forward-Euler step; return acc."""
    # Eq. (8):  ẋ1 = x2,   ẋ2 = −r·sign(x1 − yd + x2|x2|/(2r));   forward Euler over h
    acc: float = -r * np.sign(v[0] - yd + v[1] * abs(v[1]) / (2.0 * r))
    v[0] += h * v[1]
    v[1] += h * acc
    return acc


@leaf_kernel
def fhan(x1: float, x2: float, r: float, h0: float) -> float:
    """Han's discrete time-optimal control synthesis function fhan [H09, §III-A]."""
    # [H09]:  d = r·h0²,  a0 = h0·x2,  y = x1 + a0,  a1 = √(d(d + 8|y|))
    #         a2 = a0 + sign(y)(a1 − d)/2,   fsg(x, d) = (sign(x + d) − sign(x − d))/2
    #         a  = (a0 + y)·fsg(y, d) + a2·(1 − fsg(y, d))
    #         fhan = −r(a/d)·fsg(a, d) − r·sign(a)·(1 − fsg(a, d))
    d = r * h0 * h0
    a0 = h0 * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + np.sign(y) * (a1 - d) / 2.0
    fsg_y = (np.sign(y + d) - np.sign(y - d)) / 2.0
    a = (a0 + y) * fsg_y + a2 * (1.0 - fsg_y)
    fsg_a = (np.sign(a + d) - np.sign(a - d)) / 2.0
    return float(-r * (a / d) * fsg_a - r * np.sign(a) * (1.0 - fsg_a))


@leaf_kernel
def td_fhan_step(v: np.ndarray, yd: float, r: float, h0: float, h: float) -> float:
    """Advance Han's discrete TD by one step [H09, §III-A]; return acc = fh."""
    # [H09]:  fh = fhan(v1(k) − yd(k), v2(k), r, h0)
    #         v1(k+1) = v1(k) + h·v2(k),   v2(k+1) = v2(k) + h·fh
    acc = fhan(v[0] - yd, v[1], r, h0)
    v[0] += h * v[1]
    v[1] += h * acc
    return acc


@leaf_kernel
def td_step(code: float, v: np.ndarray, yd: float, r: float, h0: float, h: float) -> float:
    """Advance the TD selected by ``code`` (TD_FHAN, TD_LINEAR, TD_SIGN); return acc."""
    if code == TD_LINEAR:
        return td_linear_step(v, yd, r, h)
    if code == TD_SIGN:
        return td_sign_step(v, yd, r, h)
    return td_fhan_step(v, yd, r, h0, h)


def td_defaults(time_scale: float, dt: float) -> tuple[float, float]:
    """Default fhan speed factor r [y/s²] and filter factor h0 [s] for a scenario time scale.

    Rule (ours; [P] gives no TD parameters): a step of 10 output units — the amplitude of the
    paper's square wave — is completed in T/2, where T = ``time_scale`` is the duration of one
    reference level. The time-optimal profile needs 2√(Δ/r) for a step Δ, so r = 160/T².
    The filter factor h0 = max(h, T/200) (10 ms at the paper's scale of T = 2 s) smooths the
    setpoint interference without slowing the transition.
    """
    t = float(time_scale)
    return 160.0 / (t * t), max(float(dt), t / 200.0)


def td_trajectory(
    method: str,
    yd: np.ndarray,
    h: float,
    r: float,
    h0: float | None = None,
    v0: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run a TD over a sampled input (e.g. to reproduce Fig. 4 of [P]).

    Parameters
    ----------
    method : {"fhan", "linear", "sign"}
        Which TD.
    yd : array_like
        Input samples yd_k [y units].
    h : float
        Sample time [s].
    r : float
        Speed factor (see the module symbol table).
    h0 : float, optional
        fhan filter factor [s]; defaults to ``h``.
    v0 : tuple of float
        Initial (v1, v2).

    Returns
    -------
    v1, v2, acc : numpy.ndarray
        The TD state at every sample t_k (before the step that consumes yd_k) and the
        acceleration applied over [t_k, t_{k+1}).
    """
    if method not in TD_CODES:
        raise ConfigError(f"TD method must be one of {sorted(TD_CODES)}, got {method!r}")
    code = TD_CODES[method]
    samples = np.asarray(yd, dtype=np.float64)
    v = np.array(v0, dtype=np.float64)
    out = np.empty((3, samples.size))
    filt = float(h) if h0 is None else float(h0)
    for k, target in enumerate(samples):
        out[0, k] = v[0]
        out[1, k] = v[1]
        out[2, k] = td_step(code, v, float(target), float(r), filt, float(h))
    return out[0], out[1], out[2]


def read_td(
    rd: ParamReader, ctx: DesignContext, r_fhan: float | None = None
) -> tuple[str, float, float]:
    """Read ``td``, ``td_r``, ``td_h0``; defaults from :func:`td_defaults` or ``r_fhan``.

    ``r_fhan`` replaces the default speed factor of the fhan and sign TDs (a kind's own rule).
    """
    td = rd.choice("td", "fhan", tuple(TD_CODES))
    r_default, h0_default = td_defaults(ctx.time_scale, ctx.dt)
    if r_fhan is not None:
        r_default = r_fhan
    if td == "linear":  # Eq. (7): r is a bandwidth; critically damped, 2 % settling 5.8/r ≈ T/2
        r_default = 12.0 / ctx.time_scale
    td_r = rd.positive("td_r", r_default)
    td_h0 = rd.positive("td_h0", h0_default)
    if td_h0 < ctx.dt:
        raise ConfigError(f"[controller].td_h0 must be >= dt = {ctx.dt}, got {td_h0!r}")
    return td, td_r, td_h0
