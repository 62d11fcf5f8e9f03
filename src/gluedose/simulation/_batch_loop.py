"""The batch loop, and the template of its per-kind copies.

:func:`closed_loop` runs one scenario in the sample order of the scalar engine's
:class:`~gluedose.simulation._step.LoopStep` (update → output step → track → plant), and
:func:`closed_loop_rows` every row of a chunk. ``update`` is one kind's update kernel: the
batch engine compiles this very source once per registered kernel
(:func:`gluedose.simulation._batch.loop_for`), with the import marked ``BOUND PER KERNEL``
rebound to that kernel (as written here it is pid_update, so this module is itself a valid
loop). One kernel per compiled loop instead of a branch over all of them: pi-simc 1.0e7 →
1.6e7 steps/s on one core, the first compile 19 s → 1.4 s. ``kid`` is carried for the chunk's
argument tuple only. This file stays the one implementation of the loop.
"""

from __future__ import annotations

import math

import numpy as np

from gluedose._kernel import kernel
from gluedose.controllers import track_applied
from gluedose.controllers.kinds.pid import pid_update as update  # BOUND PER KERNEL
from gluedose.plants import plant_advance, plant_output
from gluedose.simulation._step import output_step


@kernel
def closed_loop(
    kid: int,
    p: np.ndarray,
    q: np.ndarray,
    x: np.ndarray,
    pp: np.ndarray,
    xp: np.ndarray,
    r: np.ndarray,
    d: np.ndarray,
    noise: np.ndarray,
    u_min: float,
    u_max: float,
    du_max: float,
    y_bound: float,
    y_out: np.ndarray,
    u_out: np.ndarray,
    ua_out: np.ndarray,
) -> tuple[int, int]:
    """One closed loop (the sample order of the scalar engine's LoopStep.auto).

    Returns ``(samples, status)``: status 0 ran to the end, 1 u failed at sample ``samples``,
    2 y failed after sample ``samples − 1`` (the bounds of the scalar engine).
    """
    n = r.size
    y = plant_output(pp, xp)
    ua = 0.0
    for k in range(n):
        y_out[k] = y
        u = update(p, q, x, y + noise[k], r[k])
        ua, ok = output_step(u, ua, u_min, u_max, du_max)
        track_applied(x, ua, not ok)
        if not ok:
            return k, 1
        u_out[k] = u
        ua_out[k] = ua
        plant_advance(pp, xp, ua + d[k])
        y = plant_output(pp, xp)
        if not (math.isfinite(y) and abs(y) <= y_bound):
            return k + 1, 2
    return n, 0


@kernel
def closed_loop_rows(
    kid: int,
    p: np.ndarray,
    q: np.ndarray,
    x: np.ndarray,
    pp: np.ndarray,
    xp: np.ndarray,
    r: np.ndarray,
    d: np.ndarray,
    noise: np.ndarray,
    lim: np.ndarray,
    y_out: np.ndarray,
    u_out: np.ndarray,
    ua_out: np.ndarray,
    stop: np.ndarray,
    status: np.ndarray,
) -> None:
    """:func:`closed_loop` for every row; ``lim`` rows are (u_min, u_max, du_max, y_bound)."""
    for i in range(p.shape[0]):
        s, dv = closed_loop(
            kid, p[i], q[i], x[i], pp[i], xp[i], r[i], d[i], noise[i],
            lim[i, 0], lim[i, 1], lim[i, 2], lim[i, 3], y_out[i], u_out[i], ua_out[i],
        )  # fmt: skip
        stop[i] = s
        status[i] = dv
