"""The controller protocol and the thin shell every kernel-based controller lives in.

Protocol (docs/concepts.md): ``reset()``; ``update(measurement, setpoint) -> u`` (one
sample, time from the config's dt, no clock); ``track(u_applied, manual=False)`` tells the
controller what the actuator really did (saturation, rate limit, manual mode) — the anti-windup
and bumpless-transfer hook; ``signals()`` names the controller's internal signals after the last
update (estimates, surface, selected model …) for the historian and the HMI. NaN/Inf in →
:class:`~gluedose.errors.InvalidSignalError` before any state changes.

Optional: ``preview(values)`` — the setpoints of the coming samples (``values[i]`` is the setpoint
at sample k + 1 + i, same units, on the controller's own sample grid), given before ``update``
of sample k by a caller that knows the future (the dosing line knows the particles weighed on
the belt 20 s before they reach the blender). A controller has it when
:func:`accepts_preview` says so; the others get the setpoint shifted by their tracking delay.
A kernel kind takes it by declaring a preview block in its state
(:attr:`ControllerSpec.preview`): ``x[offset]`` the number of values given (0: none this sample),
``x[offset + 1 + i]`` the values, at most ``capacity``.

Kernel signature
----------------
A kind's compiled update kernel is ``update(p, q, x, y, r) -> u``: ``p`` its float parameters,
``q`` its integer offsets (the positions of the variable-size blocks inside ``p`` and ``x``, fixed
when the kind is built — never floats), ``x`` its state, updated in place.

State convention shared by every kind
-------------------------------------
``x[X_U_APPLIED]`` holds the input *applied* at the previous sample, ``x[X_U_COMPUTED]`` the output
the controller *computed* there, ``x[X_MANUAL]`` for how many samples in a row the output has not
been the controller's (0: its own) and ``x[X_FADE]`` the per-sample fade of the bumpless offset
set at the last transfer. ``update`` writes its new u into the first two; ``track`` overwrites
the applied input and the manual count, with the one kernel :func:`track_applied`.
Observers, internal models and anti-windup read these slots at the start of the next
``update``, so each sample integrates exactly once whether or not ``track`` was called, and the
batch engine needs no per-kind track code.

Bumpless transfer
-----------------
While the manual flag is set, every kind initialises itself at each ``update`` so that its output
equals the tracked input: a kind with an integrator sets the integrator (a PI:
I = u_applied − P − D), a kind without one keeps an output offset that makes up the difference
(:func:`bumpless_offset`) and lets it fade once in auto, over the model's dominant time constant
T_b or over the length of the manual stretch, whichever is shorter (a fault reaction of a few
samples during a transient must not leave an offset that fades for a whole time constant).
The first automatic ``update`` after a stretch of manual (the flag is still set by the last
manual ``track``) therefore returns the manual output, and with ``manual=False`` throughout
(every simulation) nothing changes: the flag and the offset stay 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from math import isfinite
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gluedose._kernel import entry_point, leaf_kernel
from gluedose._validation import finite_signal

X_U_APPLIED = 0  # state slot: applied input of the previous sample
X_U_COMPUTED = 1  # state slot: computed output of the previous sample
X_MANUAL = 2  # state slot: samples in a row the output was not the controller's (0: auto)
X_FADE = 3  # state slot: per-sample fade of the bumpless offset since the last transfer
X_COMMON = 4  # first kind-specific state slot

NO_OFFSETS = np.zeros(0, dtype=np.int64)


@runtime_checkable
class Controller(Protocol):
    """What the engines and the runtime need from a controller (module docstring)."""

    kind: str

    @property
    def parameters(self) -> Mapping[str, Any]:
        """Parameters the controller uses (defaults resolved)."""

    def reset(self) -> None:
        """Forget all history."""

    def update(self, measurement: float, setpoint: float) -> float:
        """Compute u[k] from y[k] and r[k]."""

    def track(self, u_applied: float, manual: bool = False) -> None:
        """Record the input the actuator really applied at this sample."""

    def signals(self) -> dict[str, Any]:
        """Named internal signals after the last update."""


@leaf_kernel
def track_applied(x: np.ndarray, u_applied: float, manual: bool) -> None:
    """Record the applied input and whether it was the controller's (module docstring)."""
    x[X_U_APPLIED] = u_applied
    x[X_MANUAL] = x[X_MANUAL] + 1.0 if manual else 0.0


@leaf_kernel
def bumpless_offset(x: np.ndarray, slot: int, u: float, decay: float) -> float:
    """Output u plus the bumpless offset held in ``x[slot]`` (module docstring).

        manual for n samples:  δ = u_applied − u      (the output equals the tracked input)
                               fade = min(e^(−h/T_b), e^(−1/n))   (T = min(T_b, n·h))
        otherwise:             δ ← fade·δ             (δ = 0 in every simulation)
        return u + δ

    ``decay`` is e^(−h/T_b).
    """
    n = x[X_MANUAL]
    if n != 0.0:
        x[slot] = x[X_U_APPLIED] - u
        x[X_FADE] = min(decay, math.exp(-1.0 / n))
    else:
        x[slot] *= x[X_FADE]
    out: float = u + x[slot]
    return out


def bumpless_decay(time_constant: float, dt: float) -> float:
    """Per-sample decay e^(−h/T_b) of the bumpless offset for a fade time T_b [s]."""
    return math.exp(-dt / time_constant)


UpdateKernel = Callable[[np.ndarray, np.ndarray, np.ndarray, float, float], float]
SignalDecoder = Callable[[np.ndarray], dict[str, Any]]


def _no_signals(state: np.ndarray) -> dict[str, Any]:
    return {}


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """Everything needed to run one kernel controller, in the scalar shell or the batch engine.

    Attributes
    ----------
    kind : str
        Registered kind name.
    update : callable
        Compiled kernel ``update(p, q, x, y, r) -> u`` that advances ``x`` in place.
    params : numpy.ndarray
        Kernel parameter vector ``p`` (float64).
    initial_state : numpy.ndarray
        State after ``reset()``.
    parameters : dict
        What the controller actually uses, in engineering names (reported in metrics.json).
    offsets : numpy.ndarray
        Kernel integer offsets ``q`` (int64): where the variable-size blocks sit in ``p``/``x``.
    signals : callable
        ``signals(state) -> dict`` naming the internal signals of a state snapshot.
    preview : tuple of int or None
        ``(offset, capacity)`` of the kind's preview block in ``x`` (module docstring), or None
        for a kind that does not use a setpoint preview.
    """

    kind: str
    update: UpdateKernel
    params: np.ndarray
    initial_state: np.ndarray
    parameters: Mapping[str, Any] = field(default_factory=dict)
    offsets: np.ndarray = field(default_factory=lambda: NO_OFFSETS)
    signals: SignalDecoder = _no_signals
    preview: tuple[int, int] | None = None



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
        self._q = np.ascontiguousarray(spec.offsets, dtype=np.int64)
        self._x0 = np.ascontiguousarray(spec.initial_state, dtype=np.float64).copy()
        self._x = self._x0.copy()
        self._update = entry_point(spec.update, self._p, self._q, self._x, 0.0, 0.0)
        self._track = entry_point(track_applied, self._x, 0.0, False)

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
        u: float = self._update(self._p, self._q, self._x, y, r)
        return u

    def track(self, u_applied: float, manual: bool = False) -> None:
        """Tell the controller the input that was really applied at this sample.

        Parameters
        ----------
        u_applied : float
            Input the actuator applied [input units].
        manual : bool
            True when that input was not the controller's output (manual, inactive, a fault
            reaction): the controller then initialises itself for a bumpless return to auto.
        """
        try:  # fast path, as update's
            u = float(u_applied)
            ok = isfinite(u)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            u = finite_signal("u_applied", u_applied)
        self._track(self._x, u, manual is True or bool(manual))

    def signals(self) -> dict[str, Any]:
        """Named internal signals of the current state (after the last update)."""
        return self.spec.signals(self._x)

    @property
    def accepts_preview(self) -> bool:
        """Whether this kind uses a setpoint preview (:meth:`preview`)."""
        return self.spec.preview is not None

    def preview(self, values: Any) -> None:
        """The setpoints of the coming samples, before this sample's ``update`` (module doc).

        Raises
        ------
        InvalidSignalError
            If a value is not finite (the state is then unchanged).
        TypeError
            If the kind does not take a preview (check :attr:`accepts_preview`).
        """
        if self.spec.preview is None:
            raise TypeError(f"kind {self.kind!r} does not take a setpoint preview")
        offset, capacity = self.spec.preview
        v = np.asarray(values, dtype=np.float64)[:capacity]
        if not np.all(np.isfinite(v)):
            bad = v[~np.isfinite(v)][0]
            finite_signal("preview", bad)
        self._x[offset] = v.size
        self._x[offset + 1 : offset + 1 + v.size] = v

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


def accepts_preview(controller: Any) -> bool:
    """Whether ``controller`` takes a setpoint preview (the optional part of the protocol)."""
    return bool(getattr(controller, "accepts_preview", False)) and hasattr(controller, "preview")


def slot_signals(**slots: int) -> SignalDecoder:
    """A decoder naming single state slots: ``slot_signals(integral=3)`` → {"integral": x[3]}."""

    def decode(state: np.ndarray) -> dict[str, Any]:
        return {name: float(state[i]) for name, i in slots.items()}

    return decode
