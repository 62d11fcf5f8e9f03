"""Controllers: the protocol, the kind registry, the industrial baselines and the paper's laws.

Every kind is a compiled update kernel plus a thin :class:`KernelController` shell.
"""

from gluedose.controllers._protocol import (
    Controller,
    ControllerSpec,
    KernelController,
    track_applied,
)
from gluedose.controllers._registry import (
    DesignContext,
    build_spec,
    controller_kinds,
    make_controller,
    register_kind,
)
from gluedose.controllers._simc import SimcTuning, simc_pi, simc_pid, simc_smith_pi

__all__ = [
    "Controller",
    "ControllerSpec",
    "DesignContext",
    "KernelController",
    "SimcTuning",
    "build_spec",
    "controller_kinds",
    "make_controller",
    "register_kind",
    "simc_pi",
    "simc_pid",
    "simc_smith_pi",
    "track_applied",
]

from gluedose.controllers import _load_all  # noqa: F401  (registers the built-in kinds)
