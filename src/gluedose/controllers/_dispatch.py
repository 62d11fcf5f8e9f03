"""One compiled entry point for every kind's update kernel, for the batch engine.

numba does not cache functions that take other compiled functions as arguments, so the batch
loop cannot receive a kind's kernel as a parameter and still be cached on disk. Instead each
update kernel gets a small integer id here, and :func:`controller_update` branches on it; the
branch is perfectly predicted inside a run, so it costs nothing measurable. This module is the
only place to edit when a new kind's kernel is added (``KERNEL_IDS`` and the ``if`` chain).
"""

from __future__ import annotations

import math

import numpy as np

from gluedose._kernel import kernel
from gluedose.controllers._adrc import adrc_update
from gluedose.controllers._constant import constant_update
from gluedose.controllers._improved import improved_update
from gluedose.controllers._paper_compound import paper_compound_update
from gluedose.controllers._pid import pid_update
from gluedose.controllers._protocol import UpdateKernel
from gluedose.controllers._smc import smc_update
from gluedose.controllers._smith import smith_pi_update
from gluedose.errors import ConfigError

KERNEL_IDS: dict[UpdateKernel, int] = {
    constant_update: 0,
    pid_update: 1,
    smith_pi_update: 2,
    paper_compound_update: 3,
    adrc_update: 4,
    smc_update: 5,
    improved_update: 6,
}


@kernel
def controller_update(kid: int, p: np.ndarray, x: np.ndarray, y: float, r: float) -> float:
    """``update(p, x, y, r)`` of the kernel with id ``kid`` (see ``KERNEL_IDS``)."""
    if kid == 0:
        return constant_update(p, x, y, r)
    if kid == 1:
        return pid_update(p, x, y, r)
    if kid == 2:
        return smith_pi_update(p, x, y, r)
    if kid == 3:
        return paper_compound_update(p, x, y, r)
    if kid == 4:
        return adrc_update(p, x, y, r)
    if kid == 5:
        return smc_update(p, x, y, r)
    if kid == 6:
        return improved_update(p, x, y, r)
    return math.nan


def kernel_id(update: UpdateKernel) -> int:
    """The batch id of a kind's update kernel; ConfigError if it has none yet."""
    try:
        return KERNEL_IDS[update]
    except KeyError:
        raise ConfigError(
            f"controller kernel {getattr(update, '__name__', update)!r} has no batch id; "
            "register it in gluedose.controllers._dispatch"
        ) from None
