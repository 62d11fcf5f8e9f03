"""The sample step of every loop: update → bad-output policy → actuator → track.

Written once and used by the scalar engine, the batch engine (:func:`output_step` inside its
compiled loop), the dosing line and the runtime's loop block. Per sample k::

    u_k  = controller.update(y_k, r_k)
    ok   = u_k finite and |u_k| <= U_BOUND                 bad-output policy
    ua_k = actuator(u_k if ok else ua_{k−1}, ua_{k−1})     absolute and rate limits
    controller.track(ua_k, manual = not ok)

A bad output (a diverged design) never reaches the pump: the applied input is held at its last
value and the controller is told that the output was not its own. The simulations stop a run
there (``diverged``); the line and the runtime keep the pump held and count it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

from gluedose._kernel import entry_point, leaf_kernel
from gluedose._validation import finite_param, positive_param
from gluedose.controllers import Controller
from gluedose.errors import ConfigError
from gluedose.plants import actuator_limit

if TYPE_CHECKING:
    from gluedose.simulation._scenario import Scenario

U_BOUND = 1e12
"""|u| beyond which a controller output counts as diverged (the paper's gains need ≈ 3e6)."""


@leaf_kernel
def output_step(
    u: float, ua_prev: float, u_min: float, u_max: float, du_max: float
) -> tuple[float, bool]:
    """Applied input of this sample and whether the controller's output was usable.

        ok = isfinite(u) and |u| <= U_BOUND
        ua = actuator_limit(u if ok else ua_prev, ua_prev, u_min, u_max, du_max)
    """
    ok = math.isfinite(u) and abs(u) <= U_BOUND
    return actuator_limit(u if ok else ua_prev, ua_prev, u_min, u_max, du_max), ok


@dataclass(frozen=True, slots=True)
class Actuator:
    """The pump as the loop sees it: absolute limits and an optional rate limit.

    Parameters
    ----------
    u_min, u_max : float
        Command limits [input units] (may be ±inf), u_min < u_max.
    rate_max : float or None
        Largest |du/dt| [input units/s]; None for none.
    dt : float
        Sample time [s] (the rate limit is applied per sample as rate_max·dt).
    """

    u_min: float = -math.inf
    u_max: float = math.inf
    rate_max: float | None = None
    dt: float = 1.0

    def __post_init__(self) -> None:
        for name in ("u_min", "u_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v):
                raise ConfigError(f"actuator {name} must be a number, got {v!r}")
        if not self.u_min < self.u_max:
            raise ConfigError(f"actuator u_min ({self.u_min!r}) must be less than u_max "
                              f"({self.u_max!r})")
        if self.rate_max is not None:
            positive_param("actuator rate_max", self.rate_max)
        positive_param("actuator dt", self.dt)

    @property
    def du_max(self) -> float:
        """Largest change per sample [input units] (inf without a rate limit)."""
        return math.inf if self.rate_max is None else self.rate_max * self.dt

    def limit(self, u: float, u_prev: float) -> float:
        """The input the pump applies for a command u after u_prev (the one actuator kernel)."""
        return float(actuator_limit(float(u), float(u_prev), self.u_min, self.u_max,
                                    self.du_max))

    @classmethod
    def from_scenario(cls, sc: Scenario, dt: float | None = None) -> Actuator:
        """The actuator of a scenario at its sample time (or at ``dt``)."""
        a = sc.actuator
        return cls(a.u_min, a.u_max, a.rate_max, sc.run.dt if dt is None else dt)


class StepOutput(NamedTuple):
    """One sample's outputs: computed u, applied ua, and whether u was usable."""

    u: float
    ua: float
    ok: bool


_new_output = tuple.__new__  # a StepOutput without NamedTuple's keyword handling (≈ 0.2 µs)


class LoopStep:
    """The sample step (module docstring) around one controller and one actuator.

    Parameters
    ----------
    controller : Controller
        Any object of the controller protocol.
    actuator : Actuator
        Limits the applied input.
    u_applied : float
        Input applied before the first sample (the pump's operating point, 0 in a simulation).
    """

    __slots__ = ("_du", "_hi", "_lo", "_out", "_track", "_update", "actuator", "controller",
                 "u_applied")

    def __init__(self, controller: Controller, actuator: Actuator, u_applied: float = 0.0) -> None:
        self.controller = controller
        self.actuator = actuator
        self.u_applied = finite_param("u_applied", u_applied)
        self._update = controller.update
        self._track = controller.track
        self._lo, self._hi, self._du = actuator.u_min, actuator.u_max, actuator.du_max
        # the compiled entry point: no dispatcher type resolution in the per-sample call
        self._out = entry_point(output_step, 0.0, 0.0, 0.0, 0.0, 0.0)

    def auto(self, y: float, r: float, preview: Any = None) -> StepOutput:
        """Automatic sample: the controller's output, through the policy and the actuator.

        ``preview``: the setpoints of the coming samples, handed to a controller that takes
        them (:func:`~gluedose.controllers.accepts_preview`) before its update.
        """
        if preview is not None:
            self.controller.preview(preview)  # type: ignore[attr-defined]
        u = self._update(y, r)
        ua, ok = self._out(u, self.u_applied, self._lo, self._hi, self._du)
        self._track(ua, not ok)
        self.u_applied = ua
        return _new_output(StepOutput, (u, ua, ok))

    def auto_readback(self, y: float, r: float, readback: float) -> StepOutput:
        """Automatic sample whose actuator does not follow its command (a stuck pump).

        As :meth:`auto`, but the controller tracks ``readback`` — what the actuator really
        does — instead of the command (external reset feedback: the integrator follows the
        pump instead of winding up against it). The command still goes through the limits.
        """
        u = self._update(y, r)
        ua, ok = self._out(u, self.u_applied, self._lo, self._hi, self._du)
        self._track(min(max(readback, self._lo), self._hi), not ok)
        self.u_applied = ua
        return _new_output(StepOutput, (u, ua, ok))

    def manual(self, y: float, r: float, u_out: float) -> StepOutput:
        """A sample whose output is not the controller's: it still sees y and r, then tracks.

        The controller's own output is computed (observers and filters keep following the
        plant) and returned as ``u``, but ``u_out`` goes to the actuator.
        """
        u = self._update(y, r)
        ua = self.actuator.limit(u_out, self.u_applied)
        self._track(ua, True)
        self.u_applied = ua
        return _new_output(StepOutput, (u, ua, True))

    def hold(self, u_out: float) -> StepOutput:
        """A sample without a usable measurement: the controller is not called at all."""
        ua = self.actuator.limit(u_out, self.u_applied)
        self.u_applied = ua
        return _new_output(StepOutput, (math.nan, ua, False))
