"""Status bits of a loop (shared/DESIGN.md §6, after Siemens PID_Compact's error word).

``status`` is the OR of the bits below for one period: the conditions *of that period*. The
bits that appeared since the last acknowledgement are kept separately
(:attr:`gluedose.runtime.LoopBlock.latched`), as PID_Compact keeps its error word until the
operator acknowledges it.
"""

from __future__ import annotations

from enum import IntFlag


class Status(IntFlag):
    """One bit per condition; values are the DESIGN.md §6 contract."""

    PV_LIMIT = 0x0001  #: PV outside [pv_min, pv_max]
    PV_FROZEN = 0x0002  #: PV unchanged for ``frozen_samples`` while the output moved
    PV_SPIKE = 0x0004  #: PV changed faster than ``pv_rate_max``
    IO_READ = 0x0008  #: the read failed or timed out (link lost, slow server)
    IO_WRITE = 0x0010  #: the write failed or timed out
    CV_READBACK = 0x0020  #: the actuator does not follow its command (pump stuck)
    PV_NAN = 0x0200  #: PV NaN or Inf
    OVERRUN = 0x0800  #: the cycle started later than its deadline + one period
    SP_INVALID = 0x1000  #: setpoint NaN/Inf or outside [sp_min, sp_max]


#: Contract names of the bits (summary.json ``status_samples`` keys, event texts).
BIT_NAMES: dict[Status, str] = {
    Status.PV_LIMIT: "pv_limit",
    Status.PV_FROZEN: "pv_frozen",
    Status.PV_SPIKE: "pv_spike",
    Status.IO_READ: "io_read",
    Status.IO_WRITE: "io_write",
    Status.CV_READBACK: "cv_readback",
    Status.PV_NAN: "pv_nan",
    Status.OVERRUN: "overrun",
    Status.SP_INVALID: "sp_invalid",
}

#: Bits that make the PV unusable: the controller never sees such a sample.
PV_BAD = Status.PV_LIMIT | Status.PV_FROZEN | Status.PV_SPIKE | Status.IO_READ | Status.PV_NAN


def bit_names(status: int) -> list[str]:
    """Names of the bits set in ``status``, in bit order.

    Examples
    --------
    >>> bit_names(0x0208)
    ['io_read', 'pv_nan']
    """
    return [name for bit, name in BIT_NAMES.items() if status & bit]
