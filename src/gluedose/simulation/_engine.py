"""Scalar closed-loop engine: measure → the loop step → plant, one sample a step.

Per sample k (t_k = k·dt):

    y_meas_k = y_k + n_k                       flowmeter noise n (seeded)
    u_k, ua_k = LoopStep.auto(y_meas_k, r_k)   update → bad-output policy → actuator → track
    plant advances with ua_k + d_k             disturbance is input-equivalent, before the delay

Divergence: the run stops at the first sample where the loop step rejects u_k (not finite or
|u_k| > ``U_BOUND`` = 1e12, :mod:`gluedose.simulation._step`) or y_{k+1} is not finite or
exceeds ``Y_BOUND_FACTOR`` = 1e3 times (1 + max |r|); the result keeps the samples before it
and ``diverged_at`` = t_k. (The paper's gains legitimately need |u| ≈ 3e6 on the delay-free
model, hence the large u bound.)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gluedose._kernel import entry_point
from gluedose.controllers import (
    Controller,
    ControllerSpec,
    DesignContext,
    build_spec,
    kind_info,
    make_controller,
)
from gluedose.errors import ConfigError
from gluedose.plants import discretise, plant_advance, plant_output
from gluedose.signals import (
    STREAM_MEASUREMENT_NOISE,
    STREAM_REFERENCE_NOISE,
    disturbance_signal,
    held_noise,
    measurement_noise,
    reference_signal,
    rng_for,
)
from gluedose.simulation._config import check_memory
from gluedose.simulation._result import SimulationResult
from gluedose.simulation._scenario import Scenario
from gluedose.simulation._step import U_BOUND, Actuator, LoopStep

__all__ = ["U_BOUND", "ScenarioSignals", "controller_for", "controller_spec", "design_context",
           "scenario_signals", "simulate"]

PROGRESS_EVERY = 2000
Y_BOUND_FACTOR = 1e3


@dataclass(frozen=True, slots=True)
class ScenarioSignals:
    """The exogenous signals of one run, sampled on t."""

    t: np.ndarray
    r_clean: np.ndarray
    r: np.ndarray
    d: np.ndarray
    noise: np.ndarray

    @property
    def y_bound(self) -> float:
        """|y| beyond which the run counts as diverged."""
        return Y_BOUND_FACTOR * (1.0 + float(np.max(np.abs(self.r_clean))))


def scenario_signals(sc: Scenario) -> ScenarioSignals:
    """Reference, interference, disturbance and flowmeter noise of a scenario (seeded).

    Raises
    ------
    ConfigError
        If the run would not fit in the free memory (:func:`check_memory`), before allocating.
    """
    n = sc.run.steps
    check_memory(n, sc.source)
    t = np.arange(n) * sc.run.dt
    ref = sc.reference
    r_clean = reference_signal(t, ref.shape, ref.low, ref.high, ref.period)
    r = r_clean + held_noise(
        t, ref.noise_std, ref.noise_hold, rng_for(sc.run.seed, STREAM_REFERENCE_NOISE)
    )
    d = disturbance_signal(t, sc.disturbance.sines, sc.disturbance.steps)
    noise = measurement_noise(
        n, sc.measurement_noise_std, rng_for(sc.run.seed, STREAM_MEASUREMENT_NOISE)
    )
    return ScenarioSignals(t, r_clean, r, d, noise)


def design_context(sc: Scenario, dt: float | None = None) -> DesignContext:
    """What a controller of this scenario is designed from (at its dt, or at period ``dt``)."""
    return DesignContext(
        model=sc.design_model,
        dt=sc.run.dt if dt is None else dt,
        u_min=sc.actuator.u_min,
        u_max=sc.actuator.u_max,
        time_scale=sc.time_scale,
        plant_kind=sc.plant_kind,
        rate_max=sc.actuator.rate_max,
    )


def _choice(
    sc: Scenario, kind: str | None, params: Mapping[str, Any] | None
) -> tuple[str, dict[str, Any]]:
    chosen = kind or sc.controller.kind
    if chosen is None:
        raise ConfigError(f"{sc.source}: no controller kind: set [controller].kind or --controller")
    merged: dict[str, Any] = dict(sc.controller.params) if chosen == sc.controller.kind else {}
    merged.update(params or {})
    return chosen, merged


def controller_spec(
    sc: Scenario,
    kind: str | None = None,
    params: Mapping[str, Any] | None = None,
    dt: float | None = None,
) -> ControllerSpec:
    """The kernel spec of the scenario's controller, or of ``kind`` with ``params``.

    The scenario's ``[controller]`` parameters apply when ``kind`` is None or equals the
    scenario's kind; ``params`` override them; ``dt`` designs for another period. Shared by
    the scalar and the batch engine.
    """
    chosen, merged = _choice(sc, kind, params)
    return build_spec(chosen, merged, design_context(sc, dt))


def controller_for(
    sc: Scenario,
    kind: str | None = None,
    params: Mapping[str, Any] | None = None,
    dt: float | None = None,
) -> Controller:
    """A ready controller object of the scenario (see :func:`controller_spec`), any kind."""
    chosen, merged = _choice(sc, kind, params)
    kind_info(chosen)  # unknown kind: the registry's message
    return make_controller(chosen, merged, design_context(sc, dt))


def simulate(
    scenario: Scenario,
    kind: str | None = None,
    params: Mapping[str, Any] | None = None,
    *,
    servo: bool = False,
    controller: Controller | None = None,
    progress: Callable[[int], None] | None = None,
    probe: Callable[[int, Controller, np.ndarray], None] | None = None,
) -> SimulationResult:
    """Run one closed loop of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        What to simulate.
    kind, params : optional
        Controller kind and parameter overrides (default: the scenario's ``[controller]``).
    servo : bool
        Run the clean servo variant (no disturbance, no interference, no flowmeter noise).
    controller : Controller, optional
        A ready controller object to use instead (it is reset first).
    progress : callable, optional
        Called with the number of samples done since the last call, every ``PROGRESS_EVERY``
        samples and at the end (e.g. ``tqdm.update``).
    probe : callable, optional
        ``probe(k, controller, plant_state)`` after the loop step at sample k (read the
        controller's ``signals()`` or ``state``; the plant state is a read-only view).

    Returns
    -------
    SimulationResult
    """
    sc = scenario.without_disturbance_and_noise() if servo else scenario
    ctrl = controller if controller is not None else controller_for(sc, kind, params)
    ctrl.reset()
    sig = scenario_signals(sc)
    plant = discretise(sc.simulated_model, sc.run.dt)
    pp, px = plant.params, plant.initial_state()
    n = sig.t.size
    u_log = np.zeros(n)
    ua_log = np.zeros(n)
    y_log = np.zeros(n)
    actuator = Actuator.from_scenario(sc)
    u_min, u_max = actuator.u_min, actuator.u_max
    step = LoopStep(ctrl, actuator).auto
    # the plant kernels' compiled entry points: no dispatcher type resolution per sample
    advance = entry_point(plant_advance, pp, px, 0.0)
    output = entry_point(plant_output, pp, px)
    y_bound = sig.y_bound
    r, d, noise = sig.r, sig.d, sig.noise
    y = plant_output(pp, px)
    stop = n
    diverged_at: float | None = None
    for k in range(n):
        if progress is not None and k and k % PROGRESS_EVERY == 0:
            progress(PROGRESS_EVERY)
        y_log[k] = y
        u, ua, ok = step(y + noise[k], r[k])
        if not ok:
            stop, diverged_at = k, float(sig.t[k])
            break
        if probe is not None:
            probe(k, ctrl, px)
        u_log[k] = u
        ua_log[k] = ua
        advance(pp, px, ua + d[k])
        y = output(pp, px)
        if not (math.isfinite(y) and abs(y) <= y_bound):
            stop, diverged_at = k + 1, float(sig.t[k])
            break
    if progress is not None:
        progress(n - (max(n - 1, 0) // PROGRESS_EVERY) * PROGRESS_EVERY)
    s = slice(0, stop)
    return SimulationResult(
        t=sig.t[s],
        r=r[s],
        r_clean=sig.r_clean[s],
        y=y_log[s],
        y_meas=y_log[s] + noise[s],
        u=u_log[s],
        u_applied=ua_log[s],
        d=d[s],
        kind=ctrl.kind,
        parameters=dict(ctrl.parameters),
        diverged_at=diverged_at,
        u_min=u_min,
        u_max=u_max,
        dead_time=sc.simulated_model.dead_time,
        scenario_name=sc.name,
        dt=sc.run.dt,
        steps_planned=n,
    )
