"""Simulation of a production shift: belts, two flow loops and the mixing station together.

Time grid
---------
The flow loops run at ``[run].dt`` (default 0.1 s); the mixing station at ``[run].station_dt``
(default 1 s), a whole multiple. Per station step [t, t + Δ): the flow loops run their Δ/dt
samples drawing from the cases as they were at t (a pump cannot take more than the case holds),
then the station reads its sensors at t, advances its sequencers and moves its hardware over the
step, removing what the pumps drew. Before t = 0 the line runs ``warm_up`` seconds at the initial
feed (loops only, unscored) so that the shift starts in production, not from a cold pump.

One flow-loop sample k (per layer)::

    Q_sp  = m̂_dry(t_k + T_lead) · R(t_k + T_lead)/100 / s_case     setpoint with preview [kg/s]
    Q     = Q_pump(15 + y_k), limited to what the case holds         delivered glue [kg/s]
    Q_m   = Q + n_k                                                  flowmeter [kg/s]
    u_k, u_a = LoopBlock.step((Q_m − Q_op)/scale, (Q_sp − Q_op)/scale)  loop units, u_a in [−15, 35]
    y_{k+1} = plant(u_a)                                             Eq. (4), exact dead time

m̂_dry is the weigher's prediction of the dry flow reaching the blender (see
:mod:`gluedose.line._dosing`), s_case the resin solids fraction of the glue in the case (the
station books what each batch put in; the case is well mixed) and R the recipe resin ratio in
force at the blender. The program (:mod:`gluedose.line._program`) runs against the plant
(:mod:`gluedose.line._plant`) exactly as ``gluedose run`` runs it against the line's twin: each
layer's loop is the runtime's :class:`~gluedose.blocks.LoopBlock` (modes, PV validation, fault
reactions), around the sample step of every engine
(:class:`~gluedose.simulation.LoopStep`): should a controller return NaN/Inf or a diverged value,
the pump is held at the last good command, the event is logged and counted
(``controller_nonfinite_samples``): the shift is still scored, it does not stop with an error.

Scoring (per layer, over the shift 0 ≤ t < duration)
----------------------------------------------------
``resin_ratio_error_pct`` = (∫ Q·s_case dt / ∫ R/100 · m_dry dt − 1) · 100: resin solids applied
against the recipe for the particles that really arrived (true flows, not the sensors), signed,
relative (1 % of a 7.5 % ratio is 0.075 points). ``resin_ratio_mad_pct``: the same two streams
through the blender (first order, ``residence_time``), ∫|resin − target| dt / ∫ target dt · 100 —
the share of resin that went to the wrong particles; this is what the preview improves, since
timing errors cancel in the shift totals. ``resin_ratio_p95_pct``: 95th percentile over time of
the board's instantaneous relative ratio deviation.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import lfilter
from tqdm import tqdm

from gluedose.controllers import Controller, make_controller
from gluedose.line._dosing import BeltSignals, mean_tracking_delay
from gluedose.line._plant import LineClock, LinePlant, draw_signals, line_clock
from gluedose.line._program import LineProgram, ratio_schedule
from gluedose.line._recipe import RAW_MATERIALS
from gluedose.line._scenario import LineScenario
from gluedose.line._station import Alarm

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class LayerMetrics:
    """Scores of one layer over the shift (module docstring).

    Attributes
    ----------
    resin_ratio_error_pct : float
        Applied resin solids against the recipe, signed, relative [%].
    resin_ratio_mad_pct : float
        Mass-weighted mean absolute ratio deviation at the blender outlet [%].
    resin_ratio_p95_pct : float
        95th percentile of the instantaneous relative ratio deviation [%].
    resin_ratio_applied_pct, resin_ratio_target_pct : float
        Shift averages, resin solids on dry particles [%].
    glue_used_kg, glue_ideal_kg : float
        Glue delivered, and what the recipe called for [kg].
    resin_solids_applied_kg, resin_solids_target_kg, dry_particles_kg : float
        Shift totals [kg].
    """

    resin_ratio_error_pct: float
    resin_ratio_mad_pct: float
    resin_ratio_p95_pct: float
    resin_ratio_applied_pct: float
    resin_ratio_target_pct: float
    glue_used_kg: float
    glue_ideal_kg: float
    resin_solids_applied_kg: float
    resin_solids_target_kg: float
    dry_particles_kg: float

    def as_dict(self) -> dict[str, float]:
        """Fields by name."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True, slots=True, eq=False)
class LayerRun:
    """Signals and scores of one layer in one run (flow arrays over the shift, at dt).

    Attributes
    ----------
    name : str
        Layer.
    t : numpy.ndarray
        Flow-loop sample times [s].
    weigher_dry, arrival_dry : numpy.ndarray
        Measured dry flow at the weigher and true dry flow at the blender [kg/s].
    setpoint, flow, flow_meas, ideal_flow : numpy.ndarray
        Glue setpoint, delivered glue, flowmeter reading, and the glue the arriving particles
        need [kg/s].
    u : numpy.ndarray
        Applied pump frequency deviation [Hz].
    resin_fraction : numpy.ndarray
        Resin solids fraction of the glue in the case [-].
    ratio_target : numpy.ndarray
        Recipe resin ratio in force at the blender [%].
    station_t, case_level, step : numpy.ndarray
        Station-step times [s], case content [kg] and sequencer step (``Step`` values).
    batches_completed, batches_aborted : int
        Sequencer counters.
    case_dry_s : float
        Time the case was empty [s].
    controller_nonfinite_samples : int
        Samples where the controller returned NaN/Inf and the pump command was held.
    metrics : LayerMetrics
        Scores.
    floor : LayerMetrics
        Scores of a perfect loop: delivered flow = the requirement computed from the weigher's
        own estimate of what arrives now (:meth:`~gluedose.line.BeltSignals.predicted_arrival_dry`
        at lead 0); what remains is the weigher's error, not the loop's.
    """

    name: str
    t: np.ndarray
    weigher_dry: np.ndarray
    arrival_dry: np.ndarray
    setpoint: np.ndarray
    flow: np.ndarray
    flow_meas: np.ndarray
    ideal_flow: np.ndarray
    u: np.ndarray
    resin_fraction: np.ndarray
    ratio_target: np.ndarray
    station_t: np.ndarray
    case_level: np.ndarray
    step: np.ndarray
    batches_completed: int
    batches_aborted: int
    case_dry_s: float
    controller_nonfinite_samples: int
    metrics: LayerMetrics
    floor: LayerMetrics



@dataclass(frozen=True, slots=True, eq=False)
class LineRun:
    """One simulated shift at one preview lead.

    Attributes
    ----------
    lead : float
        Preview lead used [s].
    layers : dict of str to LayerRun
        Per layer.
    alarms : tuple of Alarm
        In time order.
    station_t : numpy.ndarray
        Station-step times [s].
    tanks : numpy.ndarray
        Tank contents [kg], shape (steps, 5).
    raw_used_kg, waste_kg, refilled_kg : dict of str to float
        Per raw material, over the shift.
    """

    lead: float
    layers: dict[str, LayerRun]
    alarms: tuple[Alarm, ...]
    station_t: np.ndarray
    tanks: np.ndarray
    raw_used_kg: dict[str, float]
    waste_kg: dict[str, float]
    refilled_kg: dict[str, float]


@dataclass(frozen=True, slots=True, eq=False)
class LineResult:
    """A shift with preview and, for comparison, the same shift without.

    Attributes
    ----------
    scenario : LineScenario
        What was run.
    lead : float
        Preview lead [s].
    lead_rule : str
        How it was chosen.
    mean_tracking_delay : float or None
        The loop's mean setpoint-to-flow delay [s] (None if it did not settle).
    preview : LineRun
        The run with preview.
    no_preview : LineRun or None
        The same shift (same noise and events) with lead 0.
    controller_parameters : mapping
        What the flow-loop controller used.
    runtime_s : float
        Wall-clock time of the simulation [s].
    """

    scenario: LineScenario
    lead: float
    lead_rule: str
    mean_tracking_delay: float | None
    preview: LineRun
    no_preview: LineRun | None
    controller_parameters: Mapping[str, Any] = field(default_factory=dict)
    runtime_s: float = 0.0


def resin_metrics(
    dt: float,
    flow: np.ndarray,
    resin_fraction: np.ndarray,
    ratio_pct: np.ndarray,
    dry: np.ndarray,
    residence_time: float,
    start: int,
) -> tuple[LayerMetrics, np.ndarray, np.ndarray]:
    """Score one layer (module docstring).

    Parameters
    ----------
    dt : float
        Sample time [s].
    flow, resin_fraction, ratio_pct, dry : numpy.ndarray
        Delivered glue [kg/s], its resin solids fraction [-], recipe ratio at the blender [%] and
        true dry particle flow at the blender [kg/s]; from the start of the warm-up.
    residence_time : float
        Blender residence time [s] (0: no mixing).
    start : int
        Index of the first scored sample (t = 0).

    Returns
    -------
    metrics, resin_out, target_out
        Scores, and the resin and target streams leaving the blender over the shift [kg/s].
    """
    resin = flow * resin_fraction
    target = ratio_pct / 100.0 * dry
    if residence_time > 0:
        # Blender as a first-order mixer, exact ZOH: x_{k+1} = a x_k + (1 − a) u_k.
        a = math.exp(-dt / residence_time)
        zr = [a * resin[0]]
        zt = [a * target[0]]
        resin_out = lfilter([1.0 - a], [1.0, -a], resin, zi=zr)[0]
        target_out = lfilter([1.0 - a], [1.0, -a], target, zi=zt)[0]
    else:
        resin_out, target_out = resin, target
    sl = slice(start, None)
    applied = float(np.sum(resin[sl]) * dt)
    wanted = float(np.sum(target[sl]) * dt)
    dry_total = float(np.sum(dry[sl]) * dt)
    ro, to = resin_out[sl], target_out[sl]
    with np.errstate(divide="ignore", invalid="ignore"):
        dev = np.where(to > 0, np.abs(ro - to) / to, np.nan)
    p95 = float(np.nanpercentile(dev, 95)) * 100.0 if np.any(np.isfinite(dev)) else math.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        ideal = np.where(resin_fraction[sl] > 0, target[sl] / resin_fraction[sl], 0.0)
    m = LayerMetrics(
        resin_ratio_error_pct=(applied / wanted - 1.0) * 100.0 if wanted > 0 else math.nan,
        resin_ratio_mad_pct=float(np.sum(np.abs(ro - to)) / np.sum(to)) * 100.0
        if np.sum(to) > 0
        else math.nan,
        resin_ratio_p95_pct=p95,
        resin_ratio_applied_pct=applied / dry_total * 100.0 if dry_total > 0 else math.nan,
        resin_ratio_target_pct=wanted / dry_total * 100.0 if dry_total > 0 else math.nan,
        glue_used_kg=float(np.sum(flow[sl]) * dt),
        glue_ideal_kg=float(np.sum(ideal) * dt),
        resin_solids_applied_kg=applied,
        resin_solids_target_kg=wanted,
        dry_particles_kg=dry_total,
    )
    return m, np.asarray(ro), np.asarray(to)


def run_line(
    sc: LineScenario,
    plant: LinePlant,
    program: LineProgram,
    *,
    progress: bool = False,
    label: str = "line",
) -> None:
    """Drive ``program`` against the in-process ``plant`` over the whole time line."""
    clock = plant.clock
    step = sc.run.station_step
    bar = tqdm(
        total=clock.n_ticks * step, unit="s", desc=label, file=sys.stderr,
        disable=not progress, mininterval=0.5, leave=False,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} s line time "
        "[{elapsed}<{remaining}]",
    )
    start = clock.belt_lead + clock.n_warm
    try:
        program.start(plant)
        for g in range(clock.belt_lead + clock.n_warm + clock.n_ticks * clock.sub):
            program.cycle(plant, g)
            plant.advance()
            if g >= start and (g - start) % clock.sub == clock.sub - 1:
                bar.update(step)
    finally:
        bar.close()


def line_run(sc: LineScenario, plant: LinePlant, program: LineProgram, lead: float
             ) -> LineRun:
    """Score a finished run of ``program`` on ``plant`` (module docstring)."""
    run = sc.run
    clock = plant.clock
    names = [ly.name for ly in sc.layers]
    start = clock.n_warm
    end = clock.n_warm + clock.n_ticks * clock.sub
    t_shift = (np.arange(start, end) - clock.n_warm) * run.dt
    st_t = np.arange(clock.n_ticks) * run.station_step
    layers = {}
    for n in names:
        d = program.layers[n]
        belt = plant.belts[n]
        sl = slice(clock.belt_lead - clock.belt_start[n],
                   clock.belt_lead - clock.belt_start[n] + clock.n_warm + clock.n_shift)
        arrival = belt.arrival_dry[sl]
        ratio_true = ratio_schedule(d.changes, d.t)
        flow, rsf = plant.flow[n], d.rsf
        metrics, _, _ = resin_metrics(
            run.dt, flow[:end], rsf[:end], ratio_true[:end], arrival[:end],
            sc.blender_residence_time, start,
        )
        estimate_now = belt.predicted_arrival_dry(0.0)[sl]
        perfect = estimate_now[:end] * ratio_true[:end] / 100.0 / rsf[:end]
        floor, _, _ = resin_metrics(
            run.dt, perfect, rsf[:end], ratio_true[:end], arrival[:end],
            sc.blender_residence_time, start,
        )
        c = names.index(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            ideal = ratio_true[start:end] / 100.0 * arrival[start:end] / rsf[start:end]
        state = program.station.states[c]
        layers[n] = LayerRun(
            name=n,
            t=t_shift,
            weigher_dry=belt.weigher_dry[sl][start:end],
            arrival_dry=arrival[start:end],
            setpoint=d.setpoint[start:end],
            flow=flow[start:end],
            flow_meas=plant.flow_meas[n][start:end],
            ideal_flow=ideal,
            u=d.u[start:end],
            resin_fraction=rsf[start:end],
            ratio_target=ratio_true[start:end],
            station_t=st_t,
            case_level=plant.levels[n],
            step=program.steps[n],
            batches_completed=state.batches_completed,
            batches_aborted=state.batches_aborted,
            case_dry_s=plant.case_dry_s[n],
            controller_nonfinite_samples=d.block.bad_outputs,
            metrics=metrics,
            floor=floor,
        )
    phys = plant.station.physics
    return LineRun(
        lead=lead,
        layers=layers,
        alarms=tuple(sorted(program.station.alarms, key=lambda a: a.time)),
        station_t=st_t,
        tanks=plant.tanks,
        raw_used_kg={m: float(v) for m, v in zip(RAW_MATERIALS, phys.drawn_from_tanks,
                                                 strict=True)},
        waste_kg={m: float(v) for m, v in zip(RAW_MATERIALS, phys.waste, strict=True)},
        refilled_kg={m: float(v) for m, v in zip(RAW_MATERIALS, plant.station.refilled_kg,
                                                 strict=True)},
    )


def _run(
    sc: LineScenario,
    signals: tuple[LineClock, dict[str, BeltSignals], dict[str, np.ndarray]],
    lead: float,
    *,
    progress: bool,
    label: str,
    controllers: Callable[[str], Controller] | None = None,
) -> LineRun:
    clock, belts, noise = signals
    plant = LinePlant(sc, clock, belts, noise)
    program = LineProgram(sc, lead, clock, controllers)
    run_line(sc, plant, program, progress=progress, label=label)
    return line_run(sc, plant, program, lead)


def choose_lead(sc: LineScenario) -> tuple[float, str, float | None]:
    """Preview lead [s] for ``sc``, how it was chosen, and the loop's mean tracking delay [s]."""
    # measured on the model the controller is designed from (the plant may differ from it)
    delay, settled = mean_tracking_delay(
        sc.controller_kind, sc.controller.params, sc.controller.model or sc.loop_model, sc.run.dt,
        time_scale=sc.time_scale,
    )
    mean = delay if settled else None
    if sc.lead is not None:
        lead, rule = sc.lead, "given in [preview].lead"
    elif settled and delay >= sc.loop_model.dead_time:
        lead, rule = delay, "auto: mean setpoint-to-flow delay of the closed loop (step response)"
    elif settled:
        # An overshooting loop can have a first moment below its dead time; no glue arrives
        # earlier than the dead time, so that is the floor.
        lead, rule = sc.loop_model.dead_time, "auto: loop dead time (mean delay was shorter)"
    else:
        log.warning(
            "the %s loop did not settle on a unit step; preview lead set to the dead time %.2f s",
            sc.controller.kind, sc.loop_model.dead_time,
        )
        lead, rule = sc.loop_model.dead_time, "auto: loop dead time (closed loop did not settle)"
    for ly in sc.layers:
        shortest = ly.belt.transport_distance / ly.belt.max_speed
        if lead > shortest:
            log.warning(
                "%s: preview lead %.1f s exceeds the shortest transport delay %.1f s; the "
                "setpoint can look ahead only as far as the particles already weighed",
                ly.name, lead, shortest,
            )
    return lead, rule, mean


def simulate_line(
    sc: LineScenario,
    *,
    compare: bool = True,
    progress: bool = False,
    controllers: Callable[[str], Controller] | None = None,
) -> LineResult:
    """Simulate the shift of ``sc`` with preview and, if ``compare``, without.

    Parameters
    ----------
    sc : LineScenario
        The shift.
    compare : bool
        Also run the same shift (same noise, same events) with lead 0.
    progress : bool
        Show a progress bar on stderr.
    controllers : callable, optional
        ``controllers(layer)`` returns a fresh controller object for that layer's loop (any
        object of the controller protocol) instead of the scenario's kind; give the preview
        lead in the scenario then (the automatic lead is measured on the scenario's kind).

    Returns
    -------
    LineResult
    """
    t0 = time.perf_counter()
    lead, rule, mean = choose_lead(sc)
    log.info("preview lead %.2f s (%s)", lead, rule)
    clock = line_clock(sc)
    prep = (clock, *draw_signals(sc, clock))
    with_preview = _run(sc, prep, lead, progress=progress, label="line (preview)",
                        controllers=controllers)
    without = (
        _run(sc, prep, 0.0, progress=progress, label="line (no preview)",
             controllers=controllers)
        if compare else None
    )
    params = make_controller(
        sc.controller_kind, sc.controller.params, sc.design_context()
    ).parameters
    return LineResult(
        scenario=sc,
        lead=lead,
        lead_rule=rule,
        mean_tracking_delay=mean,
        preview=with_preview,
        no_preview=without,
        controller_parameters=dict(params),
        runtime_s=time.perf_counter() - t0,
    )
