"""Closed-loop simulation: scenarios, the scalar engine and its result object."""

from gluedose.simulation._engine import (
    ScenarioSignals,
    controller_for,
    design_context,
    scenario_signals,
    simulate,
)
from gluedose.simulation._result import SimulationResult
from gluedose.simulation._scenario import (
    Scenario,
    builtin_names,
    load_scenario,
    parse_scenario,
)

__all__ = [
    "Scenario",
    "ScenarioSignals",
    "SimulationResult",
    "builtin_names",
    "controller_for",
    "design_context",
    "load_scenario",
    "parse_scenario",
    "scenario_signals",
    "simulate",
]
