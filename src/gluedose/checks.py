"""Contract checks shipped to users (after Gymnasium's ``check_env``).

``check_controller(factory)`` verifies what the engines and the runtime rely on: reset is
equivalent to a fresh object, output is deterministic, NaN/Inf is rejected before any state
changes, finite input gives finite output, and ``track`` is honoured. ``check_bumpless`` checks
the manual → auto transfer of docs/runtime.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from gluedose.controllers import Controller, KernelController
from gluedose.errors import InvalidSignalError

_PROBE = [(0.0, 1.0), (0.2, 1.0), (0.5, 1.0), (0.9, 1.0), (1.1, 0.5), (0.7, 0.5), (0.6, 0.0)]


class ContractViolation(AssertionError):
    """A controller broke the protocol; the message says which rule."""


def _run(ctrl: KernelController, samples: list[tuple[float, float]]) -> list[float]:
    out = []
    for y, r in samples:
        u = ctrl.update(y, r)
        ctrl.track(u)
        out.append(u)
    return out


def check_controller(
    factory: Callable[[], KernelController], *, uses_applied_input: bool = True
) -> None:
    """Raise :class:`ContractViolation` if a controller breaks the protocol.

    Parameters
    ----------
    factory : callable
        Returns a fresh controller each call.
    uses_applied_input : bool
        Whether ``track`` must influence later outputs (False only for open-loop kinds).
    """
    fresh = _run(factory(), _PROBE)
    if not all(math.isfinite(u) for u in fresh):
        raise ContractViolation(f"non-finite output for finite input: {fresh}")
    if _run(factory(), _PROBE) != fresh:
        raise ContractViolation("two fresh controllers gave different outputs (not deterministic)")
    used = factory()
    _run(used, [(3.0, -2.0), (-1.0, 4.0), (2.5, 2.5)])
    used.reset()
    if _run(used, _PROBE) != fresh:
        raise ContractViolation("reset() is not equivalent to a fresh controller")

    ctrl = factory()
    _run(ctrl, _PROBE[:3])
    before = ctrl.state.copy()
    for bad in (math.nan, math.inf, -math.inf):
        for args in ((bad, 1.0), (0.5, bad)):
            try:
                ctrl.update(*args)
            except InvalidSignalError:
                pass
            else:
                raise ContractViolation(f"update{args} did not raise InvalidSignalError")
            if not np.array_equal(ctrl.state, before, equal_nan=True):
                raise ContractViolation(f"update{args} changed the state before raising")
        try:
            ctrl.track(bad)
        except InvalidSignalError:
            pass
        else:
            raise ContractViolation(f"track({bad}) did not raise InvalidSignalError")
        if not np.array_equal(ctrl.state, before, equal_nan=True):
            raise ContractViolation(f"track({bad}) changed the state before raising")

    if uses_applied_input:
        a, b = factory(), factory()
        for c, shift in ((a, 0.0), (b, 1.0)):
            for y, r in _PROBE[:3]:
                c.track(c.update(y, r) + shift)
        ua = [a.update(y, r) for y, r in _PROBE[3:]]
        ub = [b.update(y, r) for y, r in _PROBE[3:]]
        if ua == ub:
            raise ContractViolation("track(u_applied) had no effect on later outputs")


def check_bumpless(
    factory: Callable[[], Controller],
    u_manual: float,
    setpoint: float,
    span: float,
    *,
    dt: float,
    manual_time: float = 60.0,
) -> float:
    """Raise :class:`ContractViolation` unless manual → auto is bumpless (docs/runtime.md).

    Every sample of a manual stretch of ``manual_time`` seconds calls ``update(pv, sp)`` (output
    discarded) and ``track(u_manual, manual=True)`` with the PV steady at the setpoint; the first
    automatic ``update`` must return ``u_manual`` within 1e-3 of the actuator ``span``.

    Returns
    -------
    float
        The first automatic output.
    """
    ctrl = factory()
    for _ in range(max(1, round(manual_time / dt))):
        ctrl.update(setpoint, setpoint)
        ctrl.track(u_manual, manual=True)
    u = ctrl.update(setpoint, setpoint)
    if not abs(u - u_manual) <= 1e-3 * span:
        raise ContractViolation(
            f"{getattr(ctrl, 'kind', ctrl)!r}: after {manual_time:g} s of manual at {u_manual!r} "
            f"(PV = SP = {setpoint!r}) the first automatic output is {u!r}, a bump of "
            f"{abs(u - u_manual) / span:.3g} of the actuator span (at most 1e-3)"
        )
    return u
