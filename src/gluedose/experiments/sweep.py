"""Parameter sweeps on the batch engine: random (seeded) or grid, locally or on a Dask cluster.

Variation keys (``--vary KEY=LO:HI``):

* any numeric scenario key in dotted form: ``plant.dead_time``, ``actuator.u_max``,
  ``measurement.noise_std``, ``run.seed`` (rounded to an integer), ...;
* ``controller.NAME``: a parameter of the controller kind (``controller.kc``);
* plant scale factors relative to the scenario's plant: ``plant.gain_scale`` (multiplies the
  static gain), ``plant.dead_time_scale``, ``plant.tau_scale`` (every time constant),
  ``plant.tau1_scale``/``plant.tau2_scale`` (the largest / second time constant alone).

Whenever a plant key is varied the controller keeps designing from the scenario's *nominal*
model (``[controller.model]`` is pinned to it), so the sweep measures robustness to a plant that
differs from the model, not a re-tuned controller.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gluedose.errors import ConfigError
from gluedose.metrics import METRIC_KEYS, compute_metrics, level_end_error_pct
from gluedose.plants import LinearModel
from gluedose.simulation import BatchCase, Scenario, controller_for, parse_scenario, run_pair

SCALE_KEYS = (
    "plant.gain_scale",
    "plant.dead_time_scale",
    "plant.tau_scale",
    "plant.tau1_scale",
    "plant.tau2_scale",
)
ROW_METRICS = tuple(k for k in METRIC_KEYS if k != "parameters")


@dataclass(frozen=True, slots=True)
class Vary:
    """One varied key and its range [lo, hi]."""

    key: str
    lo: float
    hi: float


def parse_vary(text: str) -> Vary:
    """Parse ``KEY=LO:HI``; ConfigError naming the flag on any mistake."""
    key, sep, rng = text.partition("=")
    lo_s, sep2, hi_s = rng.partition(":")
    if not sep or not sep2 or not key.strip():
        raise ConfigError(f"--vary {text!r}: expected KEY=LO:HI, e.g. plant.dead_time=2.6:4.8")
    try:
        lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        raise ConfigError(f"--vary {text!r}: LO and HI must be numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ConfigError(f"--vary {text!r}: need finite LO <= HI, got {lo!r}:{hi!r}")
    key = key.strip()
    if "." not in key:
        raise ConfigError(f"--vary {text!r}: KEY must be dotted, e.g. plant.dead_time")
    return Vary(key, lo, hi)


def sample_points(
    varies: Sequence[Vary], samples: int, seed: int = 0, grid: bool = False
) -> list[dict[str, float]]:
    """Sample points: ``samples`` uniform random draws, or a grid of ``samples`` levels per key."""
    if not samples >= 1:
        raise ConfigError(f"--samples must be >= 1, got {samples!r}")
    if not varies:
        return [{} for _ in range(samples)]
    if grid:
        axes = [np.linspace(v.lo, v.hi, samples) for v in varies]
        return [
            {v.key: float(x) for v, x in zip(varies, combo, strict=True)}
            for combo in itertools.product(*axes)
        ]
    rng = np.random.default_rng(seed)
    draws = rng.uniform(size=(samples, len(varies)))
    return [
        {v.key: float(v.lo + (v.hi - v.lo) * u) for v, u in zip(varies, row, strict=True)}
        for row in draws
    ]


def _scaled_model(model: LinearModel, point: dict[str, float]) -> LinearModel:
    gain = point.get("plant.gain_scale", 1.0)
    tau_all = point.get("plant.tau_scale", 1.0)
    num, den = model.num, model.den
    if any(k in point for k in ("plant.tau_scale", "plant.tau1_scale", "plant.tau2_scale")):
        taus = list(model.time_constants())
        taus = [t * tau_all for t in taus]
        for i, key in enumerate(("plant.tau1_scale", "plant.tau2_scale")):
            if key in point:
                if i >= len(taus):
                    raise ConfigError(f"--vary {key}: the plant has only {len(taus)} lag(s)")
                taus[i] *= point[key]
        # den(s) = den(0)·Π(τ_i s + 1): same static gain, scaled lags
        poly = np.array([den[-1]])
        for t in taus:
            poly = np.polymul(poly, [t, 1.0])
        den = tuple(float(c) for c in poly)
    if gain != 1.0:
        num = tuple(c * gain for c in num)
    dead_time = model.dead_time * point.get("plant.dead_time_scale", 1.0)
    return LinearModel(num, den, dead_time)


def apply_point(sc: Scenario, point: dict[str, float]) -> tuple[Scenario, dict[str, Any]]:
    """The scenario and controller parameters of one sample point.

    Every scenario key of the point is set in one copy of the scenario document, which is
    validated once (the same checks as :meth:`Scenario.override`, one parse instead of one per
    key).
    """
    params: dict[str, Any] = {}
    doc = copy.deepcopy(sc.raw)
    changed: list[str] = []

    def put(key: str, value: Any) -> None:
        node = doc
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {key!r}: {part!r} is not a table")
        node[parts[-1]] = value
        changed.append(f"{key}={value!r}")

    plant_varied = any(k.startswith("plant.") for k in point)
    if plant_varied and sc.controller.model is None:
        nominal = sc.plant_model
        put("controller.model",
            {"num": list(nominal.num), "den": list(nominal.den), "dead_time": nominal.dead_time})
    for key, value in point.items():
        if key in SCALE_KEYS:
            continue
        if key.startswith("controller."):
            params[key.split(".", 1)[1]] = value
        elif key == "run.seed":
            put(key, round(value))
        else:
            put(key, value)
    if any(k in point for k in SCALE_KEYS):
        plant = sc.plant_model
        if any(k.startswith("plant.") and k not in SCALE_KEYS for k in point):
            plant = parse_scenario(doc, sc.source).plant_model  # scale the overridden plant
        m = _scaled_model(plant, point)
        put("plant.num", list(m.num))
        put("plant.den", list(m.den))
        put("plant.dead_time", m.dead_time)
    if not changed:
        return sc, params
    return parse_scenario(doc, source=f"{sc.source} (override {', '.join(changed)})"), params


@dataclass(frozen=True, slots=True)
class SweepTask:
    """A picklable chunk of sample points (sent to threads or Dask workers)."""

    doc: dict[str, Any]
    source: str
    kind: str
    points: tuple[dict[str, float], ...]
    first_index: int


def run_task(task: SweepTask) -> list[dict[str, Any]]:
    """Main and servo runs of every point of a task, as sweep rows (parameters + metrics)."""
    base = parse_scenario(task.doc, task.source)
    cases = []
    for point in task.points:
        sc, params = apply_point(base, point)
        cases.append(BatchCase(sc, task.kind, params))
    mains, servos = run_pair(cases)
    rows = []
    for i, (point, main, servo) in enumerate(zip(task.points, mains, servos, strict=True)):
        m = compute_metrics(main, servo)
        end = (
            math.nan if servo.diverged else level_end_error_pct(servo.t, servo.r_clean, servo.y)
        )
        rows.append(
            {
                "sample": task.first_index + i,
                **point,
                **{k: m[k] for k in ROW_METRICS},
                "servo_end_error_pct": end,
            }
        )
    return rows


def make_tasks(
    sc: Scenario, kind: str, points: Sequence[dict[str, float]], chunk: int = 8
) -> list[SweepTask]:
    """Split the points into tasks; validates the first point before anything runs."""
    if points:
        first_sc, first_params = apply_point(sc, points[0])
        controller_for(first_sc, kind, first_params)
    return [
        SweepTask(sc.raw, sc.source, kind, tuple(points[i : i + chunk]), i)
        for i in range(0, len(points), chunk)
    ]


CONNECT_TIMEOUT = "10s"


def connect_scheduler(address: str) -> Any:
    """A Dask client of the scheduler at ``address``; ConfigError naming it if unreachable."""
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the environment
        from gluedose.errors import MissingDependency

        raise MissingDependency("pip install 'gluedose[dask]'") from exc
    try:
        client_cls: Any = Client  # distributed is only partly typed
        return client_cls(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"--scheduler {address!r}: cannot connect: {exc}") from None


def run_tasks(
    tasks: Sequence[SweepTask],
    *,
    workers: int | None = None,
    scheduler: str | Any | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run tasks on a local thread pool (all cores) or on a Dask cluster.

    ``scheduler`` is an address (connected and closed here) or a connected client
    (:func:`connect_scheduler`, left open for the caller).
    """
    rows: list[dict[str, Any]] = []
    if scheduler is None:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
            for res in pool.map(run_task, tasks):
                rows.extend(res)
                if progress is not None:
                    progress(len(res))
    else:
        from distributed import as_completed

        own = isinstance(scheduler, str)
        client: Any = connect_scheduler(scheduler) if isinstance(scheduler, str) else scheduler
        completed: Any = as_completed
        try:
            futures = client.map(run_task, tasks, pure=False)
            for fut in completed(futures):
                res = fut.result()
                rows.extend(res)
                if progress is not None:
                    progress(len(res))
        finally:
            if own:
                client.close()
    rows.sort(key=lambda r: r["sample"])
    return rows


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Distribution of each numeric metric (min, median, p90, max) and verdict counts."""
    out: dict[str, Any] = {"samples": len(rows), "verdicts": {}}
    for row in rows:
        out["verdicts"][row["verdict"]] = out["verdicts"].get(row["verdict"], 0) + 1
    for key in ("iae", "overshoot_pct", "settling_time", "tv_u", "saturation_fraction",
                "late_error", "peak_abs_u"):
        vals = np.array([r[key] for r in rows if r[key] is not None], dtype=float)
        vals = vals[np.isfinite(vals)]
        if vals.size:
            out[key] = {
                "min": float(vals.min()),
                "median": float(np.median(vals)),
                "p90": float(np.percentile(vals, 90)),
                "max": float(vals.max()),
                "finite": int(vals.size),
            }
        else:
            out[key] = None
    return out
