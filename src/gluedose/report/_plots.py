"""Time-series figures of closed-loop runs (matplotlib, Agg backend; never ``plt.show()``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from gluedose.simulation._result import SimulationResult


def plot_result(result: SimulationResult, title: str | None = None) -> Figure:
    """Three stacked axes: r/r_clean/y, u and applied u with limits, disturbance d."""
    fig, (ax_y, ax_u, ax_d) = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    ax_y.plot(result.t, result.r, lw=0.6, color="0.6", label="r (with interference)")
    ax_y.plot(result.t, result.r_clean, lw=1.0, color="k", ls="--", label="r clean")
    ax_y.plot(result.t, result.y, lw=1.2, color="C0", label="y")
    ax_y.set_ylabel("glue flow")
    ax_y.legend(loc="upper right", fontsize=8)
    ax_u.plot(result.t, result.u, lw=0.8, color="C1", label="u (computed)")
    ax_u.plot(result.t, result.u_applied, lw=1.0, color="C3", label="u applied")
    for lim in (result.u_min, result.u_max):
        if abs(lim) < float("inf"):
            ax_u.axhline(lim, color="0.4", lw=0.6, ls=":")
    ax_u.set_ylabel("pump command")
    ax_u.legend(loc="upper right", fontsize=8)
    ax_d.plot(result.t, result.d, lw=1.0, color="C2")
    ax_d.set_ylabel("disturbance d")
    ax_d.set_xlabel("t [s]")
    status = f"diverged at t = {result.diverged_at:g} s" if result.diverged else ""
    fig.suptitle(title or f"{result.scenario_name}: {result.kind} {status}".strip())
    fig.tight_layout()
    return fig


def plot_comparison(
    results: Sequence[SimulationResult], title: str, *, u_ylim: tuple[float, float] | None = None
) -> Figure:
    """Output and applied input of several controllers on one scenario."""
    fig, (ax_y, ax_u) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    if results:
        first = results[0]
        ax_y.plot(first.t, first.r_clean, color="k", ls="--", lw=1.0, label="r clean")
    for i, res in enumerate(results):
        label = res.kind + (f" (diverged at {res.diverged_at:g} s)" if res.diverged else "")
        ax_y.plot(res.t, res.y, lw=1.0, color=f"C{i}", label=label)
        ax_u.plot(res.t, res.u_applied, lw=0.7, color=f"C{i}", label=res.kind)
    ax_y.set_ylabel("glue flow y")
    ax_y.legend(loc="upper right", fontsize=8)
    ax_u.set_ylabel("applied pump command")
    if u_ylim is not None:
        ax_u.set_ylim(*u_ylim)
    ax_u.set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig: Figure, path: Path) -> None:
    """Write ``fig`` as PNG and release it."""
    fig.savefig(path, dpi=110)
    plt.close(fig)
