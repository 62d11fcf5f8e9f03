"""The controller protocol and the thin shell every kernel-based controller lives in.

Protocol (shared/DESIGN.md §3): ``reset()``; ``update(measurement, setpoint) -> u`` (one sample,
time from the config's dt, no clock); ``track(u_applied)`` tells the controller what the actuator
really did (saturation, rate limit, manual mode) — the anti-windup and bumpless-transfer hook.
NaN/Inf in → :class:`~gluedose.errors.InvalidSignalError` before any state changes.

State convention shared by every kind
-------------------------------------
``x[0]`` holds the input *applied* at the previous sample and ``x[1]`` the output the controller
*computed* there. ``update`` writes its new u into both; ``track`` overwrites ``x[0]`` only, with
the one kernel :func:`track_applied`. Observers, internal models and anti-windup read ``x[0]``
(and ``x[1]``) at the start of the next ``update``, so each sample integrates exactly once
whether or not ``track`` was called, and the batch engine needs no per-kind track code.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from math import isfinite
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gluedose._kernel import kernel
from gluedose._validation import finite_signal

X_U_APPLIED = 0  # state slot: applied input of the previous sample
X_U_COMPUTED = 1  # state slot: computed output of the previous sample
X_COMMON = 2  # first kind-specific state slot


@runtime_checkable
class Controller(Protocol):
    """What the engines and the runtime need from a controller."""

    kind: str

    def reset(self) -> None:
        """Forget all history."""

    def update(self, measurement: float, setpoint: float) -> float:
        """Compute u[k] from y[k] and r[k]."""

    def track(self, u_applied: float) -> None:
        """Record the input the actuator really applied at this sample."""


@kernel
def track_applied(p: np.ndarray, x: np.ndarray, u_applied: float) -> None:
    """Record the applied input of this sample in the shared slot ``x[0]`` (module docstring)."""
    x[0] = u_applied


UpdateKernel = Callable[[np.ndarray, np.ndarray, float, float], float]


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """Everything needed to run one controller, in the scalar shell or the batch engine.

    Attributes
    ----------
    kind : str
        Registered kind name.
    update : callable
        Compiled kernel ``update(p, x, y, r) -> u`` that advances ``x`` in place.
    params : numpy.ndarray
        Kernel parameter vector.
    initial_state : numpy.ndarray
        State after ``reset()``.
    parameters : dict
        What the controller actually uses, in engineering names (reported in metrics.json).
    """

    kind: str
    update: UpdateKernel
    params: np.ndarray
    initial_state: np.ndarray
    parameters: Mapping[str, Any] = field(default_factory=dict)


class KernelController:
    """Thin stateful shell: validates inputs, holds ``x``, calls the kind's compiled kernel.

    Parameters
    ----------
    spec : ControllerSpec
        Kernel, parameters and initial state.
    """

    def __init__(self, spec: ControllerSpec) -> None:
        self.spec = spec
        self.kind = spec.kind
        self._p = np.ascontiguousarray(spec.params, dtype=np.float64)
        self._x0 = np.ascontiguousarray(spec.initial_state, dtype=np.float64).copy()
        self._x = self._x0.copy()
        self._update = spec.update

    def reset(self) -> None:
        """Restore every state variable to its initial value."""
        self._x[:] = self._x0

    def update(self, measurement: float, setpoint: float) -> float:
        """Compute u[k]; raise InvalidSignalError (state unchanged) on a non-finite input."""
        try:  # fast path of the runtime's hot loop; finite_signal words the error
            y, r = float(measurement), float(setpoint)
            ok = isfinite(y) and isfinite(r)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            finite_signal("measurement", measurement)
            finite_signal("setpoint", setpoint)
        return self._update(self._p, self._x, y, r)  # type: ignore[no-any-return]

    def track(self, u_applied: float) -> None:
        """Tell the controller the input that was really applied at this sample."""
        track_applied(self._p, self._x, finite_signal("u_applied", u_applied))

    @property
    def state(self) -> np.ndarray:
        """Read-only snapshot of the kernel state."""
        s = self._x.copy()
        s.flags.writeable = False
        return s

    @property
    def parameters(self) -> Mapping[str, Any]:
        """Parameters the controller uses (defaults resolved)."""
        return self.spec.parameters

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v!r}" for k, v in self.spec.parameters.items())
        return f"{type(self).__name__}(kind={self.kind!r}, {body})"
