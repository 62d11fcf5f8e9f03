"""Figures and the report section "against the strongest competitors" (issue 13)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

import gluedose.report._plots  # noqa: F401 - selects the Agg backend before pyplot
from gluedose.report._html import esc, num
from gluedose.report._provenance import badge

if TYPE_CHECKING:
    from gluedose.experiments.tune import TuneResult


def plot_convergence(result: TuneResult) -> Figure:
    """Objective of every candidate (feasible / infeasible) and the best feasible so far."""
    from gluedose.experiments.tune import best_so_far

    fig, ax = plt.subplots(figsize=(8, 4.5))
    trials = result.trials
    feas = [(t.index + 1, t.objective) for t in trials if t.feasible and t.objective is not None]
    infeas = [(t.index + 1, t.objective) for t in trials
              if not t.feasible and t.objective is not None]
    for pts, colour, alpha, label in ((feas, "C0", 1.0, "feasible"),
                                      (infeas, "C3", 0.4, "infeasible")):
        if pts:
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=8, color=colour,
                       alpha=alpha, label=label)
    idx, best = best_so_far(trials)
    if np.isfinite(best).any():
        ax.step(idx, best, where="post", color="k", lw=1.5, label="best feasible so far")
        lo = float(np.nanmin(best))
        vals = [v for _, v in feas] or [lo]
        ax.set_ylim(lo * 0.97, max(lo * 1.8, float(np.percentile(vals, 75))))
    ax.set_xlabel("candidate")
    ax.set_ylabel(result.objective + (" (worst of 9 plants)" if result.robust else ""))
    cons = ", ".join(str(c) for c in result.constraints) or "none"
    ax.set_title(f"tune {result.kind} on {result.scenario}: constraints {cons}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


_BENCH_COLUMNS = (
    ("iae", "IAE", ".1f"),
    ("iae_to_floor", "IAE / floor", ".3f"),
    ("overshoot_pct", "overshoot %", ".2f"),
    ("tv_u", "TV(u)", ".3g"),
    ("saturation_fraction", "on limit", ".3f"),
    ("verdict", "verdict", ""),
)
_ROB_COLUMNS = (
    ("worst_iae", "worst IAE (box)", ".1f"),
    ("failures", "failing plants", "d"),
    ("worst_overshoot_pct", "worst overshoot %", ".2f"),
)


def _row(doc: Mapping[str, Any], name: str, kind: str) -> str:
    base = f"competitors.scenarios.{name}"
    b = doc["competitors"]["scenarios"][name]["benchmark"].get(kind, {})
    r = doc["competitors"]["scenarios"][name]["robustness"].get(kind)
    span = len(_BENCH_COLUMNS) + len(_ROB_COLUMNS)
    if "refused" in b:
        return (f"<tr><td>{esc(kind)}</td><td colspan='{span}' style='text-align:left'>"
                f"refuses: {esc(b['refused'])}</td></tr>")
    if "skipped" in b:
        return (f"<tr><td>{esc(kind)}</td><td colspan='{span}' style='text-align:left'>"
                f"designs from it; {esc(b['skipped'])}</td></tr>")
    # a column a stored study predates (the floor ratio) shows "—" instead of failing
    cells = [num(doc, f"{base}.benchmark.{kind}.{k}", f) if k in b else "—"
             for k, _, f in _BENCH_COLUMNS]
    if r is None:
        cells += ["(baseline: not studied)"] + [""] * (len(_ROB_COLUMNS) - 1)
    elif "skipped" in r or "refused" in r:
        cells += [esc(r.get("skipped") or r.get("refused"))] + [""] * (len(_ROB_COLUMNS) - 1)
    else:
        cells += [num(doc, f"{base}.robustness.{kind}.{k}", f) for k, _, f in _ROB_COLUMNS]
    return f"<tr><td>{esc(kind)}</td>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"


def _verdict_line(doc: Mapping[str, Any], name: str) -> str:
    v = doc["competitors"]["verdicts"][name]
    key = f"competitors.verdicts.{name}"
    parts = []
    for label, what in (("nominal", "nominal"), ("worst", "worst case over the box")):
        ratio = v[f"ratio_{label}"]
        if ratio is None:
            mine = v[f"improved_{label}"]
            why = "improved does not run here" if mine is None else "no competitor ran"
            parts.append(f"{what}: no comparison ({why})")
            continue
        word = "wins" if ratio <= 1.0 else "loses"
        parts.append(
            f"{what}: improved <b>{word}</b>, IAE {num(doc, f'{key}.improved_{label}', '.1f')} "
            f"= {num(doc, f'{key}.ratio_{label}', '.3f')} × the best competitor "
            f"({num(doc, f'{key}.best_{label}', '')}, "
            f"{num(doc, f'{key}.best_{label}_iae', '.1f')})"
        )
    return f"<li><b>{esc(name)}</b> — " + "; ".join(parts) + ".</li>"


def competitors_section(doc: Mapping[str, Any]) -> list[str]:
    """The report section "against the strongest competitors" (every number from ``doc``)."""
    c = doc["competitors"]
    body = [f"<h2>Against the strongest competitors{badge(doc, 'competitors')}</h2>"]
    body.append(
        "<p>What a good control engineer would choose instead of SIMC rules: "
        "<code>pid-2dof</code>, a PID with setpoint weights and a setpoint filter whose "
        "defaults come out of <code>gluedose tune plant-scale --controller pid-2dof "
        "--constraint overshoot_pct&lt;=1</code> (differential evolution on the batch engine); "
        "<code>fsp-pi</code>, the filtered Smith predictor of Normey-Rico &amp; Camacho tuned by "
        "their rules; <code>mpc</code>, a constrained linear MPC on the exact dead-time model "
        "(Kalman filter with an integrating input disturbance, pump limits as constraints, "
        "OSQP, a move every 0.25 s). Benchmark: main run plus clean servo run. Robustness: the "
        "plant around the model (dead time ±30 %, gain ±20 %, time constants ±20 %), random "
        "plants plus the 8 corners, the controller keeping the nominal model; the worst IAE is "
        "over all of them. A kind that cannot design from a model class says why."
        + (" <b>Fast mode</b>: only plant-scale is run (two levels), robustness on 1 random "
           "plant + the corners, none for mpc." if c.get("fast") else "")
        + "</p>"
    )
    body.append("<h3>Where improved wins and where it loses</h3><ul>")
    for name in c["scenarios"]:
        body.append(_verdict_line(doc, name))
    body.append("</ul>")
    head = ("<tr><th>kind</th>" + "".join(f"<th>{esc(h)}</th>" for _, h, _ in _BENCH_COLUMNS)
            + "".join(f"<th>{esc(h)}</th>" for _, h, _ in _ROB_COLUMNS) + "</tr>")
    for name in c["scenarios"]:
        body.append(f"<h3>{esc(name)}</h3>")
        rows = [_row(doc, name, k)
                for k in (*c["kinds"], *c.get("variants", {}), *c["reference_kinds"])]
        body.append(f"<table>{head}{''.join(rows)}</table>")
    body.append(
        "<p>Reading it. <i>Nominal</i>: the pump limits set the floor (LP bound ≈ 479 on "
        "plant-scale); a controller comes close by planning the transition within them. The "
        "MPC re-plans it every move on the exact dead-time model and may sit on a pump limit, "
        "<code>improved</code> plans it with its time-optimal surface inside a 3 % plan / 1 % "
        "clip margin of the pump range — where the MPC is ahead nominally, that margin and "
        "the MPC's finer use of the limits are the difference, paid for with a TV(u) several "
        "times larger (it follows the setpoint interference, σ = 0.1 every 0.4 s, "
        "unfiltered). <i>Worst case over the box</i>: the MPC, the FSP and the PIDs keep "
        "trusting the nominal model, so a dead time +30 % with a larger gain drives them to "
        "overshoot or a limit cycle; <code>improved</code> identifies the plant among its 75 "
        "candidates and brakes for the most aggressive one it cannot rule out. "
        "<code>pid-2dof-robust</code> is the 2-DOF PID tuned by <code>gluedose tune "
        "--robust</code> for the worst case of the corners (at most 10 % overshoot). "
        "<i>Model classes</i>: rows marked refuses name the rule that cannot be applied; "
        "the robustness box scales two real time constants, so it is not defined for the "
        "first-order, oscillating and integrating scenarios.</p>"
    )
    return body
