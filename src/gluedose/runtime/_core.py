"""The core loop step the runtime builds on, re-exported for the runtime.

The runtime never re-implements the sample step: every period goes through the core's
:class:`~gluedose.simulation.LoopStep` (update → bad-output policy → actuator → track), the one
the scalar engine uses. The batch engine does not use ``LoopStep``: its compiled loop calls the
same pieces (``output_step``, ``track_applied``, the plant kernels) in ``LoopStep``'s order
(:mod:`gluedose.simulation._batch`). The loop block only chooses which of ``LoopStep``'s calls
runs (``auto``, ``manual``, ``hold``) and with which output.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gluedose.simulation import Actuator, LoopStep, Scenario, StepOutput, controller_for

__all__ = ["Actuator", "LoopStep", "StepOutput", "runtime_controller"]


def runtime_controller(
    sc: Scenario, kind: str | None, params: Mapping[str, Any] | None, period: float
) -> Any:
    """The controller of ``sc`` (kind, parameter overrides) designed for the runtime period."""
    return controller_for(sc, kind, params, dt=period)
