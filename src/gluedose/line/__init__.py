"""The dosing line around the flow loop: belt weighers, ratio setpoints, mixing station.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, section 2, Figs. 1–3.

Modules: :mod:`~gluedose.line._dosing` (belt weigher, setpoint formula, preview, pump and
flowmeter), :mod:`~gluedose.line._recipe` (raw materials, glue recipes),
:mod:`~gluedose.line._station` (barrels, valves, cases, batch sequencer, alarms),
:mod:`~gluedose.line._scenario` (TOML schema and loader), :mod:`~gluedose.line._simulate`
(the shift), :mod:`~gluedose.line._output` (line.json and plots),
:mod:`~gluedose.line._plant` (the line's physics sample by sample: what the twin serves),
:mod:`~gluedose.line._program` (the line's control program: what ``gluedose run`` runs),
:mod:`~gluedose.line._alarms` (the station's ISA-18.2 alarms).
"""

from gluedose.line._alarms import StationAlarms
from gluedose.line._dosing import (
    MAX_HZ,
    OPERATING_HZ,
    U_MAX,
    U_MIN,
    BeltChange,
    BeltConfig,
    BeltSignals,
    PumpCurve,
    WeigherRecord,
    belt_mass_flow,
    belt_signals,
    dry_mass_flow,
    glue_flow_setpoint,
    mean_tracking_delay,
)
from gluedose.line._output import line_summary
from gluedose.line._plant import BeltReading, LineClock, LinePlant, line_clock
from gluedose.line._program import LayerDosing, LineIO, LineProgram, layer_loop_config
from gluedose.line._recipe import (
    MATERIAL_DEFAULTS,
    RAW_MATERIALS,
    GlueRecipe,
    RawMaterial,
    default_material,
    default_materials,
)
from gluedose.line._scenario import (
    BUILTIN_LINE_SCENARIOS,
    LayerConfig,
    LineScenario,
    RecipeChange,
    load_line_scenario,
    parse_line_scenario,
    parse_recipe,
)
from gluedose.line._simulate import (
    LayerMetrics,
    LayerRun,
    LineResult,
    LineRun,
    resin_metrics,
    simulate_line,
)
from gluedose.line._station import (
    FAULT_KINDS,
    LAYERS,
    Alarm,
    CaseCommands,
    CaseConfig,
    CaseSensors,
    Fault,
    MixingStation,
    Refill,
    SequencerConfig,
    SequencerState,
    StationConfig,
    StationHardware,
    StationProgram,
    Step,
    physics_step,
    read_sensors,
    sequencer_step,
)

__all__ = [
    "BUILTIN_LINE_SCENARIOS",
    "FAULT_KINDS",
    "LAYERS",
    "MATERIAL_DEFAULTS",
    "MAX_HZ",
    "OPERATING_HZ",
    "RAW_MATERIALS",
    "U_MAX",
    "U_MIN",
    "Alarm",
    "BeltChange",
    "BeltConfig",
    "BeltReading",
    "BeltSignals",
    "CaseCommands",
    "CaseConfig",
    "CaseSensors",
    "Fault",
    "GlueRecipe",
    "LayerConfig",
    "LayerDosing",
    "LayerMetrics",
    "LayerRun",
    "LineClock",
    "LineIO",
    "LinePlant",
    "LineProgram",
    "LineResult",
    "LineRun",
    "LineScenario",
    "MixingStation",
    "PumpCurve",
    "RawMaterial",
    "RecipeChange",
    "Refill",
    "SequencerConfig",
    "SequencerState",
    "StationAlarms",
    "StationConfig",
    "StationHardware",
    "StationProgram",
    "Step",
    "WeigherRecord",
    "belt_mass_flow",
    "belt_signals",
    "default_material",
    "default_materials",
    "dry_mass_flow",
    "glue_flow_setpoint",
    "layer_loop_config",
    "line_clock",
    "line_summary",
    "load_line_scenario",
    "mean_tracking_delay",
    "parse_line_scenario",
    "parse_recipe",
    "physics_step",
    "read_sensors",
    "resin_metrics",
    "sequencer_step",
    "simulate_line",
]
