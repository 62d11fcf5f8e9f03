"""Plant models: continuous transfer functions with dead time and their exact sampled form."""

from gluedose.plants._actuator import actuator_limit
from gluedose.plants._continuous import ContinuousPlant
from gluedose.plants._discrete import (
    DiscretePlant,
    discretise,
    phase_variables,
    plant_advance,
    plant_hold,
    plant_output,
)
from gluedose.plants._model import (
    PAPER_DEAD_TIME,
    PAPER_DEN,
    PAPER_NUM,
    PAPER_PRINTED_A,
    PAPER_PRINTED_B,
    LinearModel,
    ModelStructure,
    is_real_pole,
    model_structure,
    paper_plant,
    total_disturbance,
)
from gluedose.plants._plant import Plant

__all__ = [
    "PAPER_DEAD_TIME",
    "PAPER_DEN",
    "PAPER_NUM",
    "PAPER_PRINTED_A",
    "PAPER_PRINTED_B",
    "ContinuousPlant",
    "DiscretePlant",
    "LinearModel",
    "ModelStructure",
    "Plant",
    "actuator_limit",
    "discretise",
    "is_real_pole",
    "model_structure",
    "paper_plant",
    "phase_variables",
    "plant_advance",
    "plant_hold",
    "plant_output",
    "total_disturbance",
]
