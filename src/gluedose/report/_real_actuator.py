"""Report section and figure of the real-pump study (:mod:`gluedose.experiments.real_actuator`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import matplotlib
from matplotlib.figure import Figure

from gluedose.report._html import esc, figure, num, png_bytes
from gluedose.report._provenance import badge

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # after the backend, as in _plots

KEY = "real_actuator"
BASELINES = ("pi-simc", "pid-simc", "smith-pi")


def _rate_label(rate: float | None) -> str:
    return "ideal" if rate is None else f"{rate:g}/s"


def real_actuator_figure(doc: Mapping[str, Any]) -> Figure:
    """IAE of ``improved`` over the best baseline, and its TV(u) over pi-simc's, against the
    pump's rate limit, one line per flowmeter noise level, with the issue's targets."""
    cases = list(doc["cases"].values())
    rates: list[float | None] = []
    for c in cases:
        if c["rate_max"] not in rates:
            rates.append(c["rate_max"])
    sigmas = sorted({c["sigma"] for c in cases})
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    x = range(len(rates))
    for sigma in sigmas:
        by_rate = {c["rate_max"]: c for c in cases if c["sigma"] == sigma}
        ax1.plot(x, [by_rate[r]["iae_ratio"] for r in rates], marker="o", label=f"σ = {sigma:g}")
        ax2.plot(x, [by_rate[r]["tv_ratio"] for r in rates], marker="o", label=f"σ = {sigma:g}")
    targets = doc["targets"]
    ax1.axhline(targets["iae_ratio_max"], color="k", ls=":", lw=1, label="target")
    ax2.axhline(targets["tv_ratio_max"], color="k", ls=":", lw=1, label="target")
    for ax, label in ((ax1, "IAE improved / best baseline"), (ax2, "TV(u) improved / pi-simc")):
        ax.set_xticks(list(x), [_rate_label(r) for r in rates])
        ax.set_xlabel("pump rate limit")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"improved on a real pump ({doc['scenario']}: flowmeter noise σ, VFD ramp)")
    fig.tight_layout()
    return fig


def real_actuator_section(doc: Mapping[str, Any], figures: Mapping[str, bytes]) -> str:
    """HTML of the section; every number read from ``doc[KEY]`` (metrics.json).

    The figure is ``figures[KEY]`` when the caller rendered it, else rendered here from the
    same document.
    """
    if KEY not in doc:
        return ""
    sec = doc[KEY]
    out = [f"<h3>A real pump: flowmeter noise and a VFD ramp limit{badge(doc, KEY)}</h3>"]
    out.append(
        f"<p>{esc(sec['scenario'])} with the flowmeter noise σ and the pump's rate limit R "
        "changed (a VFD ramps 0-50 Hz in 5-10 s: 5-10 units/s). Targets: IAE of "
        f"<code>improved</code> ≤ {num(doc, f'{KEY}.targets.iae_ratio_max', '.2f')} × the best "
        f"baseline, servo overshoot ≤ {num(doc, f'{KEY}.targets.overshoot_pct_max', '.0f', '%')}"
        f", verdict stable, TV(u) ≤ {num(doc, f'{KEY}.targets.tv_ratio_max', '.1f')} × "
        f"pi-simc's. {num(doc, f'{KEY}.cases_passed', 'd')} of "
        f"{num(doc, f'{KEY}.cases_total', 'd')} cases meet all four; worst IAE ratio "
        f"{num(doc, f'{KEY}.worst_iae_ratio', '.3f')}, worst TV ratio "
        f"{num(doc, f'{KEY}.worst_tv_ratio', '.2f')}, largest servo overshoot "
        f"{num(doc, f'{KEY}.max_overshoot_pct', '.2f', '%')}."
        + (" <b>Fast mode</b>: a reduced grid of shortened runs." if sec.get("duration") else "")
        + "</p>"
    )
    png = figures[KEY] if KEY in figures else png_bytes(real_actuator_figure(sec))
    out.append(figure(png, "IAE and TV(u) ratios of improved against the pump's rate limit, per "
                           "flowmeter noise level."))
    head = ("<tr><th>σ</th><th>rate limit</th>"
            + "".join(f"<th>{esc(b)}</th>" for b in BASELINES)
            + "<th>improved</th><th>× best</th><th>overshoot %</th><th>TV / pi-simc</th>"
            "<th>verdict</th></tr>")
    rows = []
    for key, c in sec["cases"].items():
        p = f"{KEY}.cases.{key}"
        cells = [num(doc, f"{p}.sigma", "g"),
                 esc(_rate_label(c["rate_max"])),
                 *(num(doc, f"{p}.controllers.{b}.iae", ".1f") for b in BASELINES),
                 num(doc, f"{p}.controllers.improved.iae", ".1f"),
                 num(doc, f"{p}.iae_ratio", ".3f"),
                 num(doc, f"{p}.controllers.improved.overshoot_pct", ".2f"),
                 num(doc, f"{p}.tv_ratio", ".2f"),
                 num(doc, f"{p}.controllers.improved.verdict", "")]
        rows.append("<tr>" + "".join(f"<td>{v}</td>" for v in cells) + "</tr>")
    out.append(f"<table>{head}{''.join(rows)}</table>")
    rob = sec.get("robustness")
    if rob:
        r = f"{KEY}.robustness"
        out.append(
            f"<p>Robustness at σ = {num(doc, f'{r}.sigma', 'g')} with a "
            f"{num(doc, f'{r}.rate_max', 'g', 'units/s')} ramp (dead time ±30 %, gain ±20 %, "
            f"time constants ±20 %): {num(doc, f'{r}.failures', 'd')} of "
            f"{num(doc, f'{r}.plants', 'd')} plants fail; worst servo overshoot "
            f"{num(doc, f'{r}.max_overshoot_pct', '.2f', '%')}, worst IAE "
            f"{num(doc, f'{r}.worst_iae', '.1f')}.</p>"
        )
    return "".join(out)
