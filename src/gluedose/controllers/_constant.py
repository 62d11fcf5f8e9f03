"""Open loop: u = value, whatever the measurement."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gluedose._kernel import kernel
from gluedose.controllers._protocol import X_COMMON, ControllerSpec
from gluedose.controllers._registry import DesignContext, ParamReader, register_kind


@kernel
def constant_update(p: np.ndarray, x: np.ndarray, y: float, r: float) -> float:
    """Open loop: u_k = p[0]."""
    x[0] = p[0]
    x[1] = p[0]
    return p[0]


@register_kind("constant", "open loop, u = value")
def build_constant(params: Mapping[str, Any], ctx: DesignContext) -> ControllerSpec:
    """Constant output ``value`` (default 0)."""
    rd = ParamReader("constant", params)
    value = rd.number("value", 0.0)
    rd.done()
    return ControllerSpec(
        "constant", constant_update, np.array([value]), np.zeros(X_COMMON), {"value": value}
    )
