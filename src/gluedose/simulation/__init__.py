"""Closed-loop simulation: scenarios, the scalar engine and its result object."""

from gluedose._tables import TableReader
from gluedose.simulation._batch import BatchCase, run_chunk, run_pair, simulate_batch
from gluedose.simulation._config import (
    ControllerConfig,
    RunConfig,
    builtin_names,
    builtin_scenarios,
    check_memory,
    read_controller,
    read_document,
    read_model,
    read_run,
)
from gluedose.simulation._engine import (
    ScenarioSignals,
    controller_for,
    controller_spec,
    design_context,
    scenario_signals,
    simulate,
)
from gluedose.simulation._result import SimulationResult
from gluedose.simulation._scenario import (
    ActuatorConfig,
    DisturbanceConfig,
    ReferenceConfig,
    Scenario,
    load_scenario,
    parse_scenario,
)
from gluedose.simulation._step import U_BOUND, Actuator, LoopStep, StepOutput, output_step

__all__ = [
    "U_BOUND",
    "Actuator",
    "ActuatorConfig",
    "BatchCase",
    "ControllerConfig",
    "DisturbanceConfig",
    "LoopStep",
    "ReferenceConfig",
    "RunConfig",
    "Scenario",
    "ScenarioSignals",
    "SimulationResult",
    "StepOutput",
    "TableReader",
    "builtin_names",
    "builtin_scenarios",
    "check_memory",
    "controller_for",
    "controller_spec",
    "design_context",
    "load_scenario",
    "output_step",
    "parse_scenario",
    "read_controller",
    "read_document",
    "read_model",
    "read_run",
    "run_chunk",
    "run_pair",
    "scenario_signals",
    "simulate",
    "simulate_batch",
]
