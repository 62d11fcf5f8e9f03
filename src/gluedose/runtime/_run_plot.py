"""plot.png of a run, drawn from the historian (bounded: the run is read bucket by bucket).

SQLite aggregates the samples into at most :data:`BUCKETS` buckets of whole periods (min, mean
and max of each signal; the modes and fault bits seen in the bucket), so a run of a month is
drawn from a few thousand rows and nothing of it is held in memory. Shaded: the windows the loop
was not automatic (manual, inactive, substitute), the windows with a PV fault, with an I/O
fault, and those where the pump did not follow its command (``cv_readback``).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import numpy as np

from gluedose.blocks import Status
from gluedose.blocks._status import PV_BAD

BUCKETS = 2000

_SQL = """
SELECT min(t), max(t), avg(sp), min(pv), avg(pv), max(pv), min(cv_applied), avg(cv_applied),
       max(cv_applied), avg(cv),
       max(mode = 'manual'), max(mode = 'inactive'), max(mode = 'substitute'),
       max((status & ?) != 0), max((status & ?) != 0), max((status & ?) != 0)
FROM samples WHERE run = ? AND loop = ? GROUP BY k / ? ORDER BY k / ?
"""


def bucketed(db_path: Path, run: int, loop: str, periods: int) -> dict[str, np.ndarray]:
    """The run's samples aggregated into at most :data:`BUCKETS` buckets (module docstring)."""
    size = max(1, -(-periods // BUCKETS))
    io_bits = int(Status.IO_READ | Status.IO_WRITE)
    pv_bits = int(PV_BAD & ~Status.IO_READ)
    db = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=5.0)
    try:
        rows = db.execute(_SQL, (pv_bits, io_bits, int(Status.CV_READBACK), run, loop, size,
                                 size)).fetchall()
    finally:
        db.close()
    cols = ("t0", "t1", "sp", "pv_min", "pv", "pv_max", "ua_min", "ua", "ua_max", "cv",
            "manual", "inactive", "substitute", "pv_fault", "io_fault", "readback")
    arr = np.array([[np.nan if v is None else float(v) for v in r] for r in rows], dtype=float)
    if arr.size == 0:
        arr = np.empty((0, len(cols)))
    return {c: arr[:, i] for i, c in enumerate(cols)}


def _shade(ax: Any, t0: np.ndarray, t1: np.ndarray, mask: np.ndarray, color: str,
           label: str) -> None:
    """Shade the runs of True in ``mask`` (bucket start to bucket end)."""
    first = True
    i, n = 0, mask.size
    while i < n:
        if mask[i] > 0:
            j = i
            while j + 1 < n and mask[j + 1] > 0:
                j += 1
            ax.axvspan(t0[i], t1[j], color=color, alpha=0.25, lw=0,
                       label=label if first else None)
            first = False
            i = j + 1
        else:
            i += 1


def plot_run(db_path: Path, run: int, loop: str, periods: int, title: str, path: Path,
             u_limits: tuple[float, float]) -> bool:
    """Write plot.png of a run from its historian; False if it has fewer than two samples."""
    from gluedose.report._plots import plt, save

    b = bucketed(db_path, run, loop, periods)
    if b["t0"].size < 2:
        return False
    t = 0.5 * (b["t0"] + b["t1"])
    fig, (ax_y, ax_u) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    ax_y.fill_between(t, b["pv_min"], b["pv_max"], color="C0", alpha=0.3, lw=0,
                      label="PV (min–max)")
    ax_y.plot(t, b["pv"], color="C0", lw=0.9, label="PV")
    ax_y.plot(t, b["sp"], color="k", ls="--", lw=0.9, label="SP")
    ax_u.fill_between(t, b["ua_min"], b["ua_max"], color="C3", alpha=0.3, lw=0)
    ax_u.plot(t, b["ua"], color="C3", lw=0.9, label="CV applied")
    ax_u.plot(t, b["cv"], color="C1", lw=0.6, label="CV (mode's)")
    for lim in u_limits:
        if np.isfinite(lim):
            ax_u.axhline(lim, color="0.4", lw=0.6, ls=":")
    for ax in (ax_y, ax_u):
        _shade(ax, b["t0"], b["t1"], b["substitute"], "tab:orange", "substitute")
        _shade(ax, b["t0"], b["t1"], b["manual"], "tab:blue", "manual")
        _shade(ax, b["t0"], b["t1"], b["inactive"], "0.5", "inactive")
    _shade(ax_y, b["t0"], b["t1"], b["pv_fault"], "tab:red", "PV fault")
    _shade(ax_y, b["t0"], b["t1"], b["io_fault"], "tab:purple", "I/O fault")
    _shade(ax_u, b["t0"], b["t1"], b["readback"], "tab:brown", "pump not following")
    ax_y.set_ylabel("glue flow")
    ax_u.set_ylabel("pump command")
    ax_u.set_xlabel("t [s]")
    ax_y.legend(loc="upper right", fontsize=7, ncol=3)
    ax_u.legend(loc="upper right", fontsize=7, ncol=3)
    fig.suptitle(title)
    fig.tight_layout()
    save(fig, path)
    return True
