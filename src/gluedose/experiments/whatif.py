"""What-if: the current and a proposed controller replayed on a twin of the live plant.

``gluedose whatif HISTORY --controller KIND [--set K=V …]``, before anything is applied:

1. The plant: the last ``minutes`` of the run in HISTORY (applied command ``cv_applied``,
   measured flow ``pv``) through the health estimator (:mod:`gluedose.health`: the run's design
   model with its gain, dominant lag and dead time re-estimated in closed loop).
2. The disturbance, output-equivalent: y_d = pv − Ĝ·cv_applied, everything the identified
   plant does not explain from the recorded command (the input disturbance through the plant,
   the flowmeter noise, the start from where the plant was).
3. The replay: each controller — the current one (the run's kind, the scenario's parameters
   and ``current`` overrides) and the proposed one — designed for the run's period from the
   run's scenario exactly as ``gluedose run`` designs it, in closed loop with the identified
   plant: pv = Ĝ·u + y_d, the recorded setpoint. The first ``warm`` seconds it follows the
   recorded command (bumpless: observers and integrators take up the plant's state), then it is
   in automatic; the measures are over the rest.
4. The measures side by side: IAE of sp − pv, the largest overshoot over the setpoint's edges
   [% of the edge], TV(u); and the same measures of what was recorded (the replay's fidelity).

The loop is the simulations' own sample step (:class:`~gluedose.simulation.LoopStep`) on the
exact ZOH kernels of the identified model; nothing is written to the live loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np

from gluedose.errors import ConfigError
from gluedose.health import HealthConfig, HealthEstimator
from gluedose.identification import simulate_model
from gluedose.metrics import total_variation
from gluedose.plants import LinearModel, discretise, plant_advance, plant_output
from gluedose.simulation import Actuator, LoopStep, Scenario, controller_for


@dataclass(frozen=True, slots=True)
class Measures:
    """IAE, largest overshoot [%] and TV(u) of one loop over the compared span."""

    iae: float
    overshoot_pct: float
    tv_u: float

    def as_dict(self) -> dict[str, float]:
        """JSON-ready."""
        return {"iae": self.iae, "overshoot_pct": self.overshoot_pct, "tv_u": self.tv_u}


@dataclass(frozen=True, slots=True)
class WhatIf:
    """The identified plant and the measures of the recorded, current and proposed loops."""

    model: LinearModel
    gain_rel: float
    span: tuple[float, float]
    period: float
    recorded: Measures
    current: Measures
    proposed: Measures
    current_kind: str
    proposed_kind: str
    proposed_params: dict[str, Any]
    compared_samples: int

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"model": {"num": list(self.model.num), "den": list(self.model.den),
                          "dead_time": self.model.dead_time, "gain_rel": self.gain_rel},
                "span_s": list(self.span), "period_s": self.period,
                "recorded": self.recorded.as_dict(), "current": self.current.as_dict(),
                "proposed": self.proposed.as_dict(), "current_kind": self.current_kind,
                "proposed_kind": self.proposed_kind, "proposed_params": self.proposed_params,
                "compared_samples": self.compared_samples}


def measures(sp: np.ndarray, pv: np.ndarray, ua: np.ndarray, dt: float) -> Measures:
    """IAE, largest overshoot over the setpoint's edges [%] and TV(u)."""
    iae = float(np.sum(np.abs(sp - pv)) * dt)
    span = float(np.ptp(sp)) or 1.0
    edges = np.flatnonzero(np.abs(np.diff(sp)) > 0.25 * span) + 1
    over = 0.0
    bounds = [*edges.tolist(), sp.size]
    for a, b in pairwise(bounds):
        step = float(sp[a] - sp[a - 1])
        level = float(np.median(sp[a:b]))
        beyond = np.sign(step) * (pv[a:b] - level)
        over = max(over, 100.0 * float(beyond.max()) / abs(step))
    return Measures(iae, over, total_variation(ua))


def _replay(sc: Scenario, kind: str | None, params: Mapping[str, Any], model: LinearModel,
            sp: np.ndarray, ua_rec: np.ndarray, y_d: np.ndarray, dt: float,
            warm: int) -> tuple[np.ndarray, np.ndarray, str]:
    """pv and applied u of one controller in closed loop with Ĝ and y_d (module docstring)."""
    ctrl = controller_for(sc, kind, dict(params), dt=dt)
    ctrl.reset()
    plant = discretise(model, dt)
    pp, px = plant.params, plant.initial_state()
    step = LoopStep(ctrl, Actuator.from_scenario(sc, dt), float(ua_rec[0]))
    n = sp.size
    pv = np.empty(n)
    ua = np.empty(n)
    y = plant_output(pp, px)
    for k in range(n):
        ym = y + y_d[k]
        pv[k] = ym
        out = step.manual(ym, sp[k], ua_rec[k]) if k < warm else step.auto(ym, sp[k])
        ua[k] = out.ua
        plant_advance(pp, px, out.ua)
        y = plant_output(pp, px)
    return pv, ua, str(ctrl.kind)


def whatif(reader: Any, run: int, loop: str, sc: Scenario, *, kind: str | None,
           params: Mapping[str, Any], current_kind: str | None = None,
           current: Mapping[str, Any] | None = None, minutes: float = 30.0,
           warm: float | None = None) -> WhatIf:
    """Compare the current and a proposed controller on a twin of the last ``minutes``.

    Raises
    ------
    ConfigError
        Too few samples, gaps, NULL commands, a plant the estimator could not identify, or a
        bad kind or parameter of either controller (one line naming it).
    """
    if not (math.isfinite(minutes) and minutes > 0):
        raise ConfigError(f"--minutes must be a positive number, got {minutes!r}")
    info = next(r for r in reader.runs() if r.run == run and r.loop == loop)
    t_end = info.t_end or 0.0
    t_from = max(0.0, t_end - 60.0 * minutes)
    cols: dict[str, list[np.ndarray]] = {"t": [], "sp": [], "pv": [], "cv_applied": []}
    for chunk in reader.samples(run, loop, t_from, t_end, regular=True):
        for name in cols:
            cols[name].append(chunk.column(name))
    if not cols["t"]:
        raise ConfigError(f"{reader.source}: run {run} has no samples in its last {minutes:g} min")
    t, sp, pv, ua = (np.concatenate(cols[n]) for n in ("t", "sp", "pv", "cv_applied"))
    if t.size < 100:
        raise ConfigError(f"{reader.source}: run {run} has only {t.size} samples in its last "
                          f"{minutes:g} min; a what-if needs a few minutes of history")
    dt = round(float(np.median(np.diff(t))), 6)  # the period, to the µs the twin counts in
    if not np.all(np.isfinite(ua)) or not np.all(np.isfinite(sp)):
        raise ConfigError(f"{reader.source}: run {run}: cv_applied or sp is NULL in the last "
                          f"{minutes:g} min (the applied input is unknown there)")
    ok = np.isfinite(pv)
    if not ok[0]:
        pv[0] = float(pv[ok][0]) if ok.any() else 0.0
    for bad in np.flatnonzero(~ok).tolist():  # a lost read holds the last PV (as the loop did)
        if bad:
            pv[bad] = pv[bad - 1]
    span_s = float(t[-1] - t[0])
    est = HealthEstimator(sc.design_model, dt, HealthConfig(window=max(60.0, span_s / 4),
                                                            warmup=0.0))
    for k in range(t.size):
        est.update(float(ua[k]), float(pv[k]) if ok[k] else None)
    model = est.identified_model()
    if model is None or est.estimate is None or not est.estimate.valid:
        raise ConfigError(f"{reader.source}: run {run}: the plant could not be identified from "
                          f"its last {minutes:g} min (too little excitation, or outside the "
                          "searched range of the design model)")
    y_d = pv - simulate_model(model, ua, dt)
    lag = est.estimate.lag if math.isfinite(est.estimate.lag) else 0.0
    warm_n = round((warm if warm is not None else 3.0 * (lag + model.dead_time)) / dt)
    warm_n = min(max(warm_n, 1), t.size // 2)
    cur = dict(sc.controller.params) if current_kind in (None, sc.controller.kind) else {}
    cur.update(current or {})
    pv_c, ua_c, ck = _replay(sc, current_kind, cur, model, sp, ua, y_d, dt, warm_n)
    pv_p, ua_p, pk = _replay(sc, kind, params, model, sp, ua, y_d, dt, warm_n)
    s = slice(warm_n, None)
    return WhatIf(model=model, gain_rel=est.estimate.gain_rel, span=(float(t[0]), float(t[-1])),
                  period=dt, recorded=measures(sp[s], pv[s], ua[s], dt),
                  current=measures(sp[s], pv_c[s], ua_c[s], dt),
                  proposed=measures(sp[s], pv_p[s], ua_p[s], dt), current_kind=ck,
                  proposed_kind=pk, proposed_params=dict(params),
                  compared_samples=t.size - warm_n)
