"""The control loop's scheduling priority: a PLC's cyclic task runs above everything else.

Where the process may (root, or CAP_SYS_NICE, or an RLIMIT_RTPRIO), the runtime's control
thread raises its priority before the first cycle, as a PLC's cyclic task runs at a high
priority: ``fifo`` — real-time ``SCHED_FIFO`` at :data:`FIFO_PRIORITY` (it preempts every
normal process; the loop sleeps most of each period and the kernel's real-time throttling keeps
5 % for the rest), falling back to ``nice`` — a nice value of :data:`NICE` (a larger share of
the CPU under Linux's fair scheduler) — falling back to ``normal``. Only the calling thread
changes (Linux schedules threads); threads started before it (the historian's writer) keep the
normal priority. What was obtained is said at start and in summary.json (``priority``).
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)

FIFO_PRIORITY = 10
NICE = -10


def raise_priority(policy: str) -> str:
    """Raise the calling thread's priority by ``policy`` (fifo|nice|normal); say what it got."""
    if policy == "fifo":
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
            return f"SCHED_FIFO {FIFO_PRIORITY}"
        except (PermissionError, OSError, AttributeError) as exc:
            log.info("SCHED_FIFO not permitted (%s): trying nice", exc)
    if policy in ("fifo", "nice"):
        try:
            os.setpriority(os.PRIO_PROCESS, 0, NICE)
            return f"nice {NICE}"
        except (PermissionError, OSError, AttributeError) as exc:
            log.info("nice %d not permitted (%s): normal priority", NICE, exc)
    return "normal"


def normal_priority() -> None:
    """Back to the normal policy and nice 0 (best effort; after the loop stopped)."""
    try:
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.setpriority(os.PRIO_PROCESS, 0, 0)
    except (PermissionError, OSError, AttributeError) as exc:
        log.debug("priority not restored: %s", exc)
