"""Controllers: the protocol, the kind registry, the industrial baselines and the paper's laws.

Layout: ``_protocol.py`` (protocol, kernel shell), ``_registry.py`` (the one registration point),
``dispatch.py`` (batch ids of the registered kernels: one compiled loop per kernel), the equation
kernels the kinds compose (``_td.py``, ``_eso.py``, ``_nnso.py``, ``_smc_law.py``, ``_simc.py``,
``_improved_bank.py``, ``_improved_surface.py``) and :mod:`gluedose.controllers.kinds`, one module
per kind.
"""

from gluedose.controllers._protocol import (
    X_COMMON,
    X_FADE,
    X_MANUAL,
    X_U_APPLIED,
    X_U_COMPUTED,
    Controller,
    ControllerSpec,
    KernelController,
    accepts_preview,
    track_applied,
)
from gluedose.controllers._registry import (
    DesignContext,
    KindInfo,
    ParamReader,
    build_spec,
    controller_kinds,
    kind_info,
    make_controller,
    register_kind,
)
from gluedose.controllers._simc import SimcTuning, half_rule, simc_pi, simc_pid, simc_smith_pi
from gluedose.controllers._td import td_defaults, td_trajectory

__all__ = [
    "X_COMMON",
    "X_FADE",
    "X_MANUAL",
    "X_U_APPLIED",
    "X_U_COMPUTED",
    "Controller",
    "ControllerSpec",
    "DesignContext",
    "KernelController",
    "KindInfo",
    "ParamReader",
    "SimcTuning",
    "accepts_preview",
    "build_spec",
    "controller_kinds",
    "half_rule",
    "kind_info",
    "make_controller",
    "register_kind",
    "simc_pi",
    "simc_pid",
    "simc_smith_pi",
    "td_defaults",
    "td_trajectory",
    "track_applied",
]
