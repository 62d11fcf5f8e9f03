"""The Findings at the top of the reproduce report: one item per section, every number read
from ``doc["findings"]`` or the section's own part of metrics.json (:func:`num`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gluedose.report._html import esc, num
from gluedose.report._provenance import badge

F = "findings"


def _paper_items(doc: Mapping[str, Any]) -> list[str]:
    """The paper's controller: on its model, on the true plant, its NN, its step size."""
    true_div = doc[F]["true_plant_diverged_at"]
    return [
        f"<li>On its own delay-free model the paper's controller is "
        f"{esc(doc[F]['paper_verdict'])} and tracks the TD output to "
        f"{num(doc, f'{F}.paper_tracking_error', '.3g')} after the first second, but it needs "
        f"a peak pump command of |u| = {num(doc, f'{F}.paper_peak_u', '.3g')}, "
        f"{num(doc, f'{F}.paper_peak_u_over_pump_span', '.3g')} times the pump's whole "
        f"{num(doc, f'{F}.pump_span_hz', '.0f', 'Hz')} span.</li>",
        f"<li>With the true {num(doc, f'{F}.true_plant_dead_time', '.3g', 's')} dead time "
        f"instead of its first-order approximation, the same controller's verdict is "
        f"<b>{num(doc, f'{F}.true_plant_verdict', '')}</b>"
        + (f" at t = {num(doc, f'{F}.true_plant_diverged_at', '.3g', 's')}" if true_div else "")
        + ".</li>",
        f"<li>The neural network is inert with the paper's numbers: max |f̂| = "
        f"{num(doc, f'{F}.nn1_max_abs_fhat', '.2g')}, explaining "
        f"{num(doc, f'{F}.nn1_explained_pct', '.2f', '%')} of the true total disturbance's "
        f"variance; with our normalised adaptive law (NN4) it explains "
        f"{num(doc, f'{F}.nn4_explained_pct', '.1f', '%')}.</li>",
        f"<li>The paper's gains need a small forward-Euler step: at "
        f"{num(doc, 'step_size.euler_1ms.dt', 'g', 's')} the loop is "
        f"{num(doc, 'step_size.euler_1ms.verdict', '')}, at "
        f"{num(doc, 'step_size.euler_2ms.dt', 'g', 's')} "
        f"<b>{num(doc, f'{F}.euler_2ms_verdict', '')}</b>. The printed signs of Eq. (33) "
        f"diverge at t = {num(doc, f'{F}.paper_signs_diverged_at', '.3g', 's')}.</li>",
    ]


def _plant_items(doc: Mapping[str, Any]) -> list[str]:
    """The plant-scale benchmark: the paper's controller, the baselines, improved."""
    items = [
        f"<li>On the plant-scale benchmark (pump limits) the paper's controller's verdict is "
        f"<b>{num(doc, f'{F}.plant_scale_paper_compound_verdict', '')}</b>, with IAE "
        f"{num(doc, f'{F}.plant_scale_paper_compound_iae', '.1f')} and the pump on a limit "
        f"{num(doc, f'{F}.plant_scale_paper_compound_saturation', '.1%')} of the time; the "
        f"best baseline is {num(doc, f'{F}.plant_scale_best_baseline', '')} with IAE "
        f"{num(doc, f'{F}.plant_scale_best_baseline_iae', '.1f')} (traditional ADRC "
        f"{num(doc, f'{F}.plant_scale_adrc_iae', '.1f')}; dead-time lower bound "
        f"{num(doc, f'{F}.plant_scale_lower_bound', '.1f')}).</li>"
    ]
    if "plant_scale_improved_iae" in doc[F]:
        items.append(
            f"<li>Our <code>improved</code> controller (the paper's structure made delay-aware) "
            f"reaches IAE {num(doc, f'{F}.plant_scale_improved_iae', '.1f')} on plant-scale, "
            f"{num(doc, f'{F}.plant_scale_improved_ratio', '.3f')} × the best baseline, with "
            f"{num(doc, f'{F}.plant_scale_improved_overshoot', '.2f', '%')} servo overshoot; on "
            f"plant-scale-noise {num(doc, f'{F}.plant_scale_noise_improved_ratio', '.3f')} × "
            f"the best baseline.</li>"
        )
    return items


def box_text(varies: Mapping[str, Any]) -> str:
    """The robustness box as ranges of factors (``varies`` of a robustness summary)."""
    names = {"plant.dead_time_scale": "dead time", "plant.gain_scale": "gain",
             "plant.tau1_scale": "τ1", "plant.tau2_scale": "τ2"}
    return ", ".join(f"{esc(names.get(k, k))} ×[{lo:g}, {hi:g}]" for k, (lo, hi) in varies.items())


def _robustness_items(doc: Mapping[str, Any]) -> list[str]:
    items = []
    for kind, rep in doc.get("robustness", {}).items():
        key = kind.replace("-", "_")
        items.append(
            f"<li>Robustness of <code>{esc(kind)}</code> ({box_text(rep['varies'])}): "
            f"{num(doc, f'{F}.robustness_{key}_failures', 'd')} of "
            f"{num(doc, f'{F}.robustness_{key}_samples', 'd')} plants fail the pass criteria; "
            f"worst IAE {num(doc, f'{F}.robustness_{key}_worst_iae', '.1f')}, worst servo "
            f"overshoot {num(doc, f'{F}.robustness_{key}_max_overshoot', '.2f', '%')}."
            f"{badge(doc, 'robustness')}</li>"
        )
    return items


def _line_item(doc: Mapping[str, Any]) -> list[str]:
    if "line" not in doc[F]:
        return []
    base = f"{F}.line.layers"
    parts = []
    for layer, row in doc[F]["line"]["layers"].items():
        p = f"{base}.{layer}"
        text = (f"{esc(layer)}: least with {num(doc, f'{p}.best_kind', '')} "
                f"({num(doc, f'{p}.best_mad_pct', '.3f', '%')}; a perfect loop "
                f"{num(doc, f'{p}.floor_mad_pct', '.3f', '%')})")
        if "improved_mad_pct" in row:
            text += f", <code>improved</code> {num(doc, f'{p}.improved_mad_pct', '.3f', '%')}"
        if "improved_worst_varied_mad_pct" in row:
            text += (f" (worst over the pump variations "
                     f"{num(doc, f'{p}.improved_worst_varied_mad_pct', '.3f', '%')})")
        parts.append(text)
    return [f"<li>On the line's dosing shift ({num(doc, f'{F}.line.kinds', 'd')} controller "
            f"kinds), resin to the wrong particles (MAD at the blender): " + "; ".join(parts)
            + f".{badge(doc, 'line')}</li>"]


def _competitor_item(doc: Mapping[str, Any]) -> list[str]:
    if "competitors" not in doc[F]:
        return []
    kinds = [k for k in (*doc["competitors"]["kinds"], *doc["competitors"].get("variants", {}))
             if k != "improved"]
    parts = []
    for label, what in (("nominal", "nominal plant"), ("worst", "worst case over the box")):
        base = f"{F}.competitors.{label}"
        rows = doc[F]["competitors"][label]["scenarios"]
        losses = [
            f"{esc(name)} to {num(doc, f'{base}.scenarios.{name}.best', '')} "
            f"(IAE {num(doc, f'{base}.scenarios.{name}.improved_iae', '.1f')} against "
            f"{num(doc, f'{base}.scenarios.{name}.best_iae', '.1f')}, "
            f"× {num(doc, f'{base}.scenarios.{name}.ratio', '.3f')})"
            for name, r in rows.items() if r["outcome"] == "loses"]
        wins = [esc(name) for name, r in rows.items() if r["outcome"] == "wins"]
        parts.append(
            f"{what}: <code>improved</code> wins on {num(doc, f'{base}.wins', 'd')} of "
            f"{num(doc, f'{base}.compared', 'd')} scenarios"
            + (f" ({', '.join(wins)})" if wins else "")
            + (f" and loses on {'; '.join(losses)}" if losses else ""))
    return [f"<li>Against the strongest competitors ({esc(', '.join(kinds))}): "
            + "; ".join(parts) + f".{badge(doc, 'competitors')}</li>"]


def _real_pump_item(doc: Mapping[str, Any]) -> list[str]:
    if "real_actuator" not in doc:
        return []
    r = "real_actuator"
    text = (f"<li>On a real pump (flowmeter noise and a VFD ramp limit, "
            f"{esc(doc[r]['scenario'])}): <code>improved</code> meets all four targets in "
            f"{num(doc, f'{r}.cases_passed', 'd')} of {num(doc, f'{r}.cases_total', 'd')} "
            f"cases; worst IAE ratio to the best baseline "
            f"{num(doc, f'{r}.worst_iae_ratio', '.3f')} (target ≤ "
            f"{num(doc, f'{r}.targets.iae_ratio_max', '.2f')}), worst TV(u) ratio to pi-simc "
            f"{num(doc, f'{r}.worst_tv_ratio', '.2f')} (target ≤ "
            f"{num(doc, f'{r}.targets.tv_ratio_max', '.1f')}), largest servo overshoot "
            f"{num(doc, f'{r}.max_overshoot_pct', '.2f', '%')}")
    if doc[r].get("robustness"):
        text += (f"; with the plant varied {num(doc, f'{r}.robustness.failures', 'd')} of "
                 f"{num(doc, f'{r}.robustness.plants', 'd')} plants fail")
    return [text + f".{badge(doc, 'real_actuator')}</li>"]


def findings_section(doc: Mapping[str, Any]) -> str:
    """``<h2>Findings</h2>`` and its list: every section of the report, summarised."""
    items = [*_paper_items(doc), *_plant_items(doc), *_robustness_items(doc), *_line_item(doc),
             *_competitor_item(doc), *_real_pump_item(doc)]
    return "<h2>Findings</h2><ul>" + "".join(items) + "</ul>"
