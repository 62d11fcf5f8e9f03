"""Shared by the historian tests: a fake wall clock, a signal, waiting for the writer."""

from __future__ import annotations

import math
import time

import numpy as np


class FakeClock:
    """Wall time [Unix s] that tests move by hand (retention reads the same clock)."""

    def __init__(self, now: float = 1.7e9) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def signal_rows(n, dt=0.01, seed=0, null_every=0):
    """(k, t, sp, pv, pv_raw, cv, cv_applied, mode, status, late) per period: a plant-like
    record (square-wave setpoint, noisy PV following it, status bits and NULL PV now and then)."""
    rng = np.random.default_rng(seed)
    out = []
    y = 0.0
    for k in range(n):
        t = k * dt
        sp = 10.0 if (t // 20) % 2 == 0 else 0.0
        y += (sp - y) * 0.01
        pv = y + rng.normal(0, 0.01)
        cv = 0.8 * sp + 5 * (sp - y) + rng.normal(0, 0.1)
        bad = null_every and k % null_every == 7
        status = 0x200 if bad else (0x4 if k % 997 == 0 else 0)
        mode = "substitute" if bad else ("manual" if 3000 <= k < 3300 else "auto")
        out.append((k, t, sp, None if bad else pv, math.nan if bad else pv, cv, cv, mode,
                    status, float(rng.random() < 0.01)))
    return out


def feed(h, rows, loop="flow", events=None):
    for k, t, sp, pv, pv_raw, cv, cva, mode, status, late in rows:
        ev = (events or {}).get(k, ())
        h.period(loop, k, t, sp, pv, pv_raw, cv, cva, mode, status, late, ev)


def wait_written(h, timeout=30.0):
    end = time.monotonic() + timeout
    while h.health().backlog and time.monotonic() < end:
        time.sleep(0.005)
    assert h.health().backlog == 0, h.health()
