"""``gluedose steptest``: a bounded open-loop step of the pump through the runtime, then a model.

The commissioning test of a plant's own pump (issue 12, item 3): the loop runs in *manual* the
whole time, through the very runtime of ``gluedose run`` (scheduler, loop block, I/O, historian),
so the test is recorded, watched and made safe like any run:

1. the pump is held at the start value U0 for ``settle`` seconds (the plant comes to rest);
2. the manual value steps to U0 + ΔU, which must lie within the actuator limits (a bounded step:
   anything else is refused before the run starts);
3. the step is held until the end of the test (``duration``);
4. if the PV leaves its limits [pv_min, pv_max] of the loop configuration at any time, the test
   aborts: the manual value returns to U0 at once and the run ends ``settle`` seconds later
   (the safe output of this run is U0, so every way out of it — the end, Ctrl-C, an error —
   leaves the pump where the test found it);
5. :func:`gluedose.identification.identify` fits the model classes to the historian's samples of
   the test (``cv_applied`` as u, ``pv`` as y) and writes ``model.json``, ``model.toml``
   (a ``[controller.model]`` table) and ``fit.png`` beside ``history.sqlite``.

The program is an operator: it posts its commands to the run's command inbox, as the OPC UA
server and the HMI will; it reads the PV the loop block validated.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any

from gluedose.blocks._loop import Commands
from gluedose.blocks._status import Status
from gluedose.errors import ConfigError
from gluedose.runtime._config import RunSettings
from gluedose.runtime._runner import CommandInbox, LoopRun, run_async

log = logging.getLogger(__name__)

DEFAULT_DURATION = 600.0
DEFAULT_SETTLE_FRACTION = 0.1


@dataclass(frozen=True, slots=True)
class StepPlan:
    """What the step test does (module docstring).

    Attributes
    ----------
    u0 : float
        Start value of the pump command [input units].
    du : float
        Size of the step [input units]; u0 + du within the actuator limits.
    settle : float
        Time at U0 before the step, and after an abort [s].
    duration : float
        Length of the whole test [s].
    """

    u0: float
    du: float
    settle: float
    duration: float

    @property
    def u1(self) -> float:
        """The stepped value u0 + du."""
        return self.u0 + self.du


def plan_step(s: RunSettings, du: float, *, u0: float = 0.0, settle: float | None = None
              ) -> StepPlan:
    """Check the step against the actuator and the run; ConfigError naming the flag otherwise."""
    act = s.scenario.actuator
    for name, v in (("--step", du), ("--start", u0)):
        if not math.isfinite(v):
            raise ConfigError(f"{name} must be a finite number, got {v!r}")
    if du == 0.0:
        raise ConfigError("--step must not be 0 (no excitation, nothing to identify)")
    if not act.u_min <= u0 <= act.u_max:
        raise ConfigError(f"--start {u0:g} is outside the actuator limits [{act.u_min:g}, "
                          f"{act.u_max:g}]")
    if not act.u_min <= u0 + du <= act.u_max:
        raise ConfigError(f"--step {du:g} from {u0:g} leaves the actuator limits "
                          f"[{act.u_min:g}, {act.u_max:g}]: a step test stays inside them")
    if s.cycles is None:
        raise ConfigError("--duration must be > 0 for a step test (it ends by itself)")
    duration = s.cycles * s.period
    settle_s = DEFAULT_SETTLE_FRACTION * duration if settle is None else settle
    if not 0.0 <= settle_s < 0.5 * duration:
        raise ConfigError(f"--settle must be >= 0 and shorter than half the test "
                          f"({0.5 * duration:g} s), got {settle_s:g}")
    return StepPlan(u0, du, settle_s, duration)


class StepProgram(CommandInbox):
    """The step test as an operator posting commands, one take() per period."""

    def __init__(self, plan: StepPlan, period: float, stop: asyncio.Event) -> None:
        super().__init__()
        self.plan = plan
        self.period = period
        self.stop = stop
        self.k = -1
        self.k_step = round(plan.settle / period)
        self.loop: LoopRun | None = None
        self.aborted_at: float | None = None
        self.abort_reason = ""
        self._stop_at: int | None = None

    def attach(self, loop: LoopRun) -> None:
        """The run is ready: keep its loop to watch the PV."""
        self.loop = loop

    def _pv_left_limits(self) -> str | None:
        loop = self.loop
        if loop is None or not loop.log.status:
            return None
        if loop.log.status[-1] & Status.PV_LIMIT:
            cfg = loop.settings.loop
            return (f"the PV left its limits [{cfg.pv_min:g}, {cfg.pv_max:g}] at "
                    f"t = {self.k * self.period:g} s")
        return None

    def take(self, loop: str) -> Commands | None:
        """This period's command: manual at U0, the step, or the abort (module docstring)."""
        self.k += 1
        pending = super().take(loop)  # a person's command (HMI) still goes through
        if self._stop_at is not None and self.k >= self._stop_at:
            self.stop.set()
        if self.aborted_at is None:
            reason = self._pv_left_limits()
            if reason is not None:
                self.aborted_at = self.k * self.period
                self.abort_reason = reason
                self._stop_at = self.k + max(1, round(self.plan.settle / self.period))
                log.warning("step test aborted: %s; pump back to %g", reason, self.plan.u0)
                return Commands(mode="manual", manual_value=self.plan.u0, source="steptest")
        if self.k == 0:
            return Commands(mode="manual", manual_value=self.plan.u0, source="steptest")
        if self.k == self.k_step and self.aborted_at is None:
            return Commands(mode="manual", manual_value=self.plan.u1, source="steptest")
        return pending


def run_steptest(
    s: RunSettings, plan: StepPlan, model: str = "auto", *, with_disturbance: bool = False
) -> dict[str, Any]:
    """Run the step test of ``plan`` on the plant of ``s``, then identify; return a report.

    The loop starts and stays in manual, its safe output is U0 (the test leaves the pump where
    it found it). On the twin the scenario's plant and flowmeter noise are played, but not its
    load-disturbance profile (a benchmark's sines and a mid-test step of half the test's size
    are not what a commissioning engineer steps into) unless ``with_disturbance``. Returns
    ``plan``, ``aborted_at``/``abort_reason``, ``summary`` (the run's summary.json), ``model``
    (the identification's model.json, or None after an abort or when the data cannot be
    identified, with ``identify_error``).
    """
    from gluedose.identification import identify_data, read_historian, select_window

    loop_cfg = dataclasses.replace(s.loop, initial_mode="manual", u_safe=plan.u0)
    settings = dataclasses.replace(s, loop=loop_cfg)
    if s.plant == "twin" and not with_disturbance:
        settings = dataclasses.replace(settings, scenario=s.scenario.override("disturbance", {}))

    async def main() -> tuple[dict[str, Any], StepProgram]:
        stop = asyncio.Event()
        program = StepProgram(plan, settings.period, stop)
        summary = await run_async(settings, stop, inbox=program, on_ready=program.attach)
        return summary, program

    summary, program = asyncio.run(main())
    report: dict[str, Any] = {
        "plan": dataclasses.asdict(plan),
        "aborted_at": program.aborted_at,
        "abort_reason": program.abort_reason or None,
        "summary": summary,
        "model": None,
        "identify_error": None,
    }
    if program.aborted_at is not None:
        report["identify_error"] = "the test was aborted: no model identified"
        return report
    data = read_historian(summary["history"], settings.loop.name)
    data = select_window(data, 0.0, None)
    try:
        result = identify_data(data, model)
    except ConfigError as exc:
        report["identify_error"] = str(exc)
        return report
    report["result"] = result
    report["model"] = result.as_dict()
    return report
