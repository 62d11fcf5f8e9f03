"""``improved`` against the strongest competitors: pid-2dof, fsp-pi and mpc (issue 13).

The honest table: the benchmark (main run + clean servo run, :func:`evaluate`) and the
robustness study (:func:`~gluedose.experiments.robustness.robustness`: dead time ±30 %, gain
±20 %, time constants ±20 %, random plants plus the 8 corners, the controller keeps the nominal
model) of every kind in :data:`KINDS` on every scenario in :data:`SCENARIOS`. A kind that cannot
design from a scenario's model class is listed with its one-line reason, never dropped.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from gluedose.errors import ConfigError
from gluedose.experiments.benchmark import evaluate
from gluedose.experiments.floor import floor
from gluedose.experiments.robustness import robustness
from gluedose.simulation import Scenario, controller_for, load_scenario

KINDS = ("improved", "pid-2dof", "fsp-pi", "mpc")
REFERENCE_KINDS = ("pid-simc", "smith-pi")
"""Baselines shown beside them for scale (the targets are stated relative to these)."""
SCENARIOS = ("plant-scale", "plant-scale-noise", "foptd", "soptd-complex", "integrating")

#: Competitors tuned for the worst case instead of the nominal plant (label → kind, parameters),
#: from ``gluedose tune plant-scale --controller pid-2dof --constraint overshoot_pct<=10
#: --robust --budget 300 --seed 0 --workers 1`` (worst IAE over the nominal plant and the 8
#: corners, every one stable with at most 10 % overshoot: the robustness pass criterion).
ROBUST_VARIANTS: dict[str, tuple[str, dict[str, float]]] = {
    "pid-2dof-robust": ("pid-2dof", {
        "kc_scale": 0.5893832812986376,
        "ti_scale": 0.8842728147496396,
        "td_scale": 1.6774995289784251,
        "b": 0.9102029175309362,
        "c": 0.8899597195409574,
        "tr_scale": 0.16656043124307812,
    }),
}
#: The mpc tuned to the constraints ``improved`` is held to, servo overshoot ≤ 1 % and TV(u) ≤
#: 1.5 × pi-simc's (250.5 on plant-scale → 375.7): ``gluedose tune plant-scale --controller mpc
#: --constraint overshoot_pct<=1 --constraint tv_u<=375.7 --space move_weight=0.05:50:log --space
#: reference_time=0.3:10:log --space disturbance_weight=1e-4:0.1:log --budget 60 --seed 1
#: --workers 2`` (IAE 583.4, TV(u) 354.5, overshoot 0 %; 25 of the 60 candidates feasible; a
#: first run over move_weight 1e-4…1 with budget 45 reached 603.3 at its upper edge).
MPC_CONSTRAINED: dict[str, float] = {
    "move_weight": 0.8453710906044661,
    "reference_time": 3.428678848998052,
    "disturbance_weight": 0.021764439475986257,
}
#: Competitors tuned to meet the constraints ``improved`` is held to (label → kind, parameters);
#: the parameters apply unchanged on every scenario, as pid-2dof-robust's do.
CONSTRAINED_VARIANTS: dict[str, tuple[str, dict[str, float]]] = {
    "mpc-constrained": ("mpc", MPC_CONSTRAINED),
}
VARIANTS = {**ROBUST_VARIANTS, **CONSTRAINED_VARIANTS}
"""Every tuned variant of the table."""
ROBUSTNESS_SAMPLES = 200
MPC_ROBUSTNESS_SAMPLES = 16
"""The mpc runs in the scalar engine (≈ 6 s a 400 s run): 16 random plants + the 8 corners."""


def _shorten(sc: Scenario) -> Scenario:
    """The fast-mode scenario: the first two levels and one disturbance step in the second."""
    half = sc.time_scale
    sc = sc.override("run.duration", 2.0 * half)
    steps = [{"time": 1.5 * half, "size": 5.0}] if sc.disturbance.steps else []
    return sc.override("disturbance.steps", steps)


def competitors_study(
    *,
    fast: bool = False,
    samples: int = ROBUSTNESS_SAMPLES,
    mpc_samples: int = MPC_ROBUSTNESS_SAMPLES,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
    floors: bool = True,
) -> dict[str, Any]:
    """Benchmark and robustness of :data:`KINDS` (and :data:`REFERENCE_KINDS`) per scenario.

    Parameters
    ----------
    fast : bool
        Benchmarks on plant-scale only, shortened to two levels; the other scenarios only
        check which kinds design from them; robustness on plant-scale with 1 random plant +
        the corners for the batch kinds and none for mpc (the test suite's mode).
    samples, mpc_samples : int
        Random plants of the robustness study (batch kinds / mpc).
    workers : int, optional
        Threads of the robustness sweeps.
    progress : callable, optional
        Called with a short description before each run.
    floors : bool
        The IAE floor of each scenario that is run (:func:`~gluedose.experiments.floor.floor`)
        and every row's IAE as a ratio to it (``iae_to_floor`` in its metrics).

    Returns
    -------
    dict
        ``{"kinds", "reference_kinds", "variants", "fast", "scenarios": {name: {"benchmark":
        {kind: metrics | {"refused": reason}}, "robustness": {kind: summary | {"refused":
        reason} | {"skipped": why}}, "floor": {"iae_floor", "iae_floor_servo"} | None}},
        "verdicts"}``.
    """
    say = progress or (lambda _m: None)
    out: dict[str, Any] = {"kinds": list(KINDS), "reference_kinds": list(REFERENCE_KINDS),
                           "variants": {k: {"kind": v[0], "parameters": v[1]}
                                        for k, v in VARIANTS.items()},
                           "fast": fast, "scenarios": {}}
    for name in SCENARIOS:
        sc = load_scenario(name)
        run_it = not fast or name == "plant-scale"
        if fast and run_it:
            sc = _shorten(sc)
        bench: dict[str, Any] = {}
        rob: dict[str, Any] = {}
        entries: list[tuple[str, str, dict[str, float]]] = [
            (k, k, {}) for k in (*KINDS, *REFERENCE_KINDS)]
        entries += [(label, k, p) for label, (k, p) in VARIANTS.items()]
        for label, kind, params in entries:
            sck = sc.override("controller", {"kind": kind, **params}) if params else sc
            try:
                controller_for(sck, kind)
            except ConfigError as exc:
                reason = " ".join(str(exc).split())
                bench[label] = {"refused": reason}
                if label not in REFERENCE_KINDS:
                    rob[label] = {"refused": reason}
                continue
            if not run_it:
                bench[label] = {"skipped": "fast mode: design checked only"}
                continue
            say(f"competitors: {label} on {name}")
            bench[label] = evaluate(sck, kind).metrics
            if label in REFERENCE_KINDS:
                continue
            n = (0 if kind == "mpc" else 1) if fast else (
                mpc_samples if kind == "mpc" else samples)
            if n == 0:
                rob[label] = {"skipped": "fast mode: the mpc runs in the scalar engine"}
                continue
            say(f"competitors: robustness of {label} on {name}")
            try:
                rep = robustness(sck, kind, n, workers=workers)
            except ConfigError as exc:  # the box scales time constants the model lacks
                rob[label] = {"refused": "robustness box: " + " ".join(str(exc).split())}
                continue
            rob[label] = {k: v for k, v in rep.items() if k != "rows"}
            rob[label]["worst_overshoot_pct"] = rep["max_overshoot_pct"]
        out["scenarios"][name] = {"benchmark": bench, "robustness": rob,
                                  "floor": _floor(sc, bench, say) if run_it and floors else None}
    out["verdicts"] = verdicts(out)
    return out


def _floor(sc: Scenario, bench: dict[str, Any], say: Callable[[str], None]) -> dict[str, float]:
    """The scenario's IAE floors; each benchmark row gets ``iae_to_floor`` = IAE / floor."""
    say(f"competitors: the IAE floor of {sc.name}")
    doc = floor(sc)
    for entry in bench.values():
        iae = _iae(entry)
        if iae is not None:
            entry["iae_to_floor"] = iae / doc["iae_floor"]
    return {"iae_floor": doc["iae_floor"], "iae_floor_servo": doc["iae_floor_servo"]}


def _iae(entry: dict[str, Any] | None, key: str = "iae") -> float | None:
    if not entry or "refused" in entry or "skipped" in entry:
        return None
    v = entry.get(key)
    return float(v) if isinstance(v, int | float) and v == v else None


def verdicts(study: dict[str, Any]) -> dict[str, Any]:
    """Per scenario: ``improved`` against the best competitor, nominal and worst case.

    ``ratio_nominal`` = IAE(improved) / min IAE(competitors) on the scenario (≤ 1: improved
    wins), ``ratio_worst`` the same with each kind's worst IAE over the robustness box; None
    where improved or every competitor refuses (or was not run). ``improved_to_floor`` =
    IAE(improved) / the scenario's IAE floor (None without a floor).
    """
    out: dict[str, Any] = {}
    comps = [k for k in (*study["kinds"], *study.get("variants", {})) if k != "improved"]
    for name, entry in study["scenarios"].items():
        bench, rob = entry["benchmark"], entry["robustness"]
        row: dict[str, Any] = {}
        for label, table, key in (("nominal", bench, "iae"), ("worst", rob, "worst_iae")):
            mine = _iae(table.get("improved"), key)
            theirs = {k: _iae(table.get(k), key) for k in comps}
            ran = {k: v for k, v in theirs.items() if v is not None}
            best = min(ran, key=lambda k: ran[k]) if ran else None
            row[f"improved_{label}"] = mine
            row[f"best_{label}"] = best
            row[f"best_{label}_iae"] = ran[best] if best else None
            row[f"ratio_{label}"] = mine / ran[best] if best and mine is not None else None
        fl = entry.get("floor")
        mine = row["improved_nominal"]
        row["improved_to_floor"] = mine / fl["iae_floor"] if fl and mine is not None else None
        out[name] = row
    return out


def markdown_table(study: dict[str, Any]) -> str:
    """The benchmark half of the study as Markdown: per scenario, a row a kind with its IAE
    and the IAE as a ratio to the scenario's floor."""
    lines: list[str] = []
    labels = (*study["kinds"], *study.get("variants", {}), *study["reference_kinds"])
    for name, entry in study["scenarios"].items():
        fl = entry.get("floor")
        head = f"### {name}"
        if fl:
            head += (f" (IAE floor {fl['iae_floor']:.1f}, servo floor "
                     f"{fl['iae_floor_servo']:.1f})")
        lines += [head, "", "| kind | IAE | IAE / floor | overshoot % | TV(u) | verdict |",
                  "|---|---|---|---|---|---|"]
        for label in labels:
            b = entry["benchmark"].get(label, {})
            if "refused" in b or "skipped" in b:
                lines.append(f"| {label} | {b.get('refused') or b.get('skipped')} |||||")
                continue
            ratio = b.get("iae_to_floor")
            lines.append(
                f"| {label} | {b['iae']:.1f} | {'—' if ratio is None else f'{ratio:.3f}'} | "
                f"{b['overshoot_pct']:.2f} | {b['tv_u']:.1f} | {b['verdict']} |")
        lines.append("")
    return "\n".join(lines)
