"""Scalar closed-loop engine: measure → controller.update → limit → plant, one sample a step.

Per sample k (t_k = k·dt):

    y_meas_k = y_k + n_k                       flowmeter noise n (seeded)
    u_k      = controller.update(y_meas_k, r_k)
    ua_k     = actuator_limit(u_k, ua_{k−1})   output and rate limits; controller.track(ua_k)
    plant advances with ua_k + d_k             disturbance is input-equivalent, before the delay

Divergence: the run stops at the first sample where u_k or y_{k+1} is not finite, |u_k| exceeds
``U_BOUND`` = 1e12 or |y_{k+1}| exceeds ``Y_BOUND_FACTOR`` = 1e3 times (1 + max |r|); the result
keeps the samples before it and ``diverged_at`` = t_k. (The paper's gains legitimately need
|u| ≈ 3e6 on the delay-free model, hence the large u bound.)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gluedose.controllers import ControllerSpec, DesignContext, KernelController, build_spec
from gluedose.errors import ConfigError
from gluedose.plants import actuator_limit, discretise, plant_advance, plant_output
from gluedose.signals import (
    disturbance_signal,
    held_noise,
    measurement_noise,
    reference_signal,
    rng_for,
)
from gluedose.signals._signals import STREAM_MEASUREMENT_NOISE, STREAM_REFERENCE_NOISE
from gluedose.simulation._result import SimulationResult
from gluedose.simulation._scenario import Scenario

U_BOUND = 1e12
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
    """Reference, interference, disturbance and flowmeter noise of a scenario (seeded)."""
    n = sc.run.steps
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


def design_context(sc: Scenario) -> DesignContext:
    """What a controller of this scenario is designed from."""
    return DesignContext(
        model=sc.design_model,
        dt=sc.run.dt,
        u_min=sc.actuator.u_min,
        u_max=sc.actuator.u_max,
        time_scale=sc.time_scale,
        plant_kind=sc.plant_kind,
    )


def controller_spec(
    sc: Scenario, kind: str | None = None, params: Mapping[str, Any] | None = None
) -> ControllerSpec:
    """The spec of the scenario's controller, or of ``kind`` with ``params``.

    The scenario's ``[controller]`` parameters apply when ``kind`` is None or equals the
    scenario's kind; ``params`` override them. Shared by the scalar and the batch engine.
    """
    chosen = kind or sc.controller.kind
    if chosen is None:
        raise ConfigError(f"{sc.source}: no controller kind: set [controller].kind or --controller")
    merged: dict[str, Any] = dict(sc.controller.params) if chosen == sc.controller.kind else {}
    merged.update(params or {})
    return build_spec(chosen, merged, design_context(sc))


def controller_for(
    sc: Scenario, kind: str | None = None, params: Mapping[str, Any] | None = None
) -> KernelController:
    """A ready controller object of the scenario (see :func:`controller_spec`)."""
    return KernelController(controller_spec(sc, kind, params))


def simulate(
    scenario: Scenario,
    kind: str | None = None,
    params: Mapping[str, Any] | None = None,
    *,
    servo: bool = False,
    controller: KernelController | None = None,
    progress: Callable[[int], None] | None = None,
    probe: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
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
    controller : KernelController, optional
        A ready controller object to use instead (it is reset first).
    progress : callable, optional
        Called with the number of samples done since the last call, every ``PROGRESS_EVERY``
        samples and at the end (e.g. ``tqdm.update``).
    probe : callable, optional
        ``probe(k, controller_state, plant_state)`` after the controller's update at sample k
        (read-only views, for recording internal signals such as observer estimates).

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
    u_min, u_max = sc.actuator.u_min, sc.actuator.u_max
    du_max = math.inf if sc.actuator.rate_max is None else sc.actuator.rate_max * sc.run.dt
    y_bound = sig.y_bound
    r, d, noise = sig.r, sig.d, sig.noise
    update, track = ctrl.update, ctrl.track
    y = plant_output(pp, px)
    ua = 0.0
    stop = n
    diverged_at: float | None = None
    for k in range(n):
        if progress is not None and k and k % PROGRESS_EVERY == 0:
            progress(PROGRESS_EVERY)
        y_log[k] = y
        u = update(y + noise[k], r[k])
        if not (math.isfinite(u) and abs(u) <= U_BOUND):
            stop, diverged_at = k, float(sig.t[k])
            break
        ua = actuator_limit(u, ua, u_min, u_max, du_max)
        track(ua)
        if probe is not None:
            probe(k, ctrl.state, px)
        u_log[k] = u
        ua_log[k] = ua
        plant_advance(pp, px, ua + d[k])
        y = plant_output(pp, px)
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
