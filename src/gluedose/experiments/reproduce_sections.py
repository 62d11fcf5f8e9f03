"""The long studies of ``gluedose reproduce``, each a section computed on its own.

Each section is a function of ``fast`` alone returning plain JSON (``doc``: its part of
metrics.json, ``data``: the arguments of its figures), so a section can run in a worker
process, be stored in the repository (:mod:`gluedose.experiments.reproduce_store`) and be
cached by the hash of the code it imports. This module is part of every section's hash: a
changed sample count here invalidates the stored results as a changed kernel does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gluedose._io import jsonable

LINE_KINDS = ("smith-pi", "pi-simc", "adrc", "improved", "pid-simc")
LINE_KINDS_FAST = ("smith-pi", "improved")
LINE_ROBUST_KINDS = ("improved", "smith-pi")
LINE_ROBUST_SAMPLES = 4  # random pump plants, plus the 8 corners
ROBUSTNESS_KINDS = ("smith-pi", "improved")
ROBUSTNESS_SAMPLES, ROBUSTNESS_SAMPLES_FAST = 200, 8


@dataclass(frozen=True)
class Section:
    """One long study: its key, what the progress line calls it, and how to compute it.

    ``modules`` are the study's entry modules: the stored result is current while the sources
    of every gluedose module they import (and this module) are unchanged.
    """

    key: str
    title: str
    modules: tuple[str, ...]
    compute: Callable[[bool, Callable[[str], None]], dict[str, Any]]


def robustness_section(fast: bool, say: Callable[[str], None]) -> dict[str, Any]:
    """Monte Carlo of the plant-scale plant around the model, per kind of ROBUSTNESS_KINDS."""
    from gluedose.controllers import controller_kinds
    from gluedose.experiments.robustness import robustness
    from gluedose.simulation import load_scenario

    doc: dict[str, Any] = {}
    data: dict[str, Any] = {}
    samples = ROBUSTNESS_SAMPLES_FAST if fast else ROBUSTNESS_SAMPLES
    for kind in [k for k in ROBUSTNESS_KINDS if k in controller_kinds()]:
        say(f"{kind}: {samples} random plants + 8 corners")
        rep = robustness(load_scenario("plant-scale"), kind, samples)
        doc[kind] = {k: v for k, v in rep.items() if k != "rows"}
        data[f"robustness_{kind}"] = [rep]
    return {"doc": {"robustness": doc}, "data": data}


def line_section(fast: bool, say: Callable[[str], None]) -> dict[str, Any]:
    """The one-hour dosing shift per controller kind, and (full mode) with the pumps varied."""
    from gluedose.experiments.line_benchmark import line_benchmark, line_pump_robustness
    from gluedose.line import load_line_scenario

    line_sc = load_line_scenario("line-shift")
    bench = line_benchmark(line_sc, LINE_KINDS_FAST if fast else LINE_KINDS,
                           progress=lambda kind: say(f"the shift with {kind}"))
    rob = None if fast else line_pump_robustness(
        line_sc, LINE_ROBUST_KINDS, LINE_ROBUST_SAMPLES,
        progress=lambda what: say(f"pumps varied: {what}"))
    doc = {
        "kinds": {k: {**v["layers"], "lead_s": v["lead_s"], "alarms": v["alarms"]}
                  for k, v in bench["kinds"].items()},
        "floor": bench["floor"],
        "pump_variations": {} if rob is None else {k: v["summary"]
                                                   for k, v in rob["kinds"].items()},
        "pump_variation_samples": 0 if rob is None else rob["samples"],
    }
    figure = {k: v for k, v in bench.items() if k != "results"}
    return {"doc": {"line": doc}, "data": {"line_comparison": [figure, rob]}}


def competitors_section(fast: bool, say: Callable[[str], None]) -> dict[str, Any]:
    """``improved`` against pid-2dof, fsp-pi and mpc on every scenario of the study."""
    from gluedose.experiments.competitors import competitors_study

    return {"doc": {"competitors": competitors_study(fast=fast, progress=say)}, "data": {}}


def real_actuator_section(fast: bool, say: Callable[[str], None]) -> dict[str, Any]:
    """``improved`` on a real pump: flowmeter noise and a VFD ramp limit."""
    from gluedose.experiments import real_actuator as ra

    if fast:
        doc = ra.real_actuator(sigmas=ra.FAST_SIGMAS, rates=ra.FAST_RATES,
                               samples=ra.FAST_SAMPLES, duration=ra.FAST_DURATION, progress=say)
    else:
        doc = ra.real_actuator(progress=say)
    return {"doc": {"real_actuator": doc}, "data": {"real_actuator": [doc]}}


SECTIONS: dict[str, Section] = {s.key: s for s in (
    Section("competitors", "against the strongest competitors: pid-2dof, fsp-pi, mpc",
            ("gluedose.experiments.competitors",), competitors_section),
    Section("real_actuator", "a real pump: flowmeter noise and a VFD ramp limit",
            ("gluedose.experiments.real_actuator",), real_actuator_section),
    Section("robustness", "robustness: Monte Carlo of the plant around the model",
            ("gluedose.experiments.robustness", "gluedose.controllers"), robustness_section),
    Section("line", "on the line: the dosing shift per controller kind",
            ("gluedose.experiments.line_benchmark", "gluedose.line"), line_section),
)}


def compute_section(
    key: str, fast: bool, say: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Section ``key`` computed, as plain JSON values (non-finite floats as None).

    ``say`` is told what the study is doing (its own progress messages).
    """
    result: dict[str, Any] = jsonable(SECTIONS[key].compute(fast, say or (lambda _m: None)))
    return result
