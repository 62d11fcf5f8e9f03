"""Scenario files (TOML; docs/design.md): parsing, validation, built-in scenarios.

Tables and keys::

    name, description                       strings
    [run]          dt > 0 [s], duration > 0 [s], seed (integer >= 0)
    [plant]        model = "transfer-function" | "paper-approx"; num, den; dead_time >= 0 [s]
    [actuator]     u_min < u_max (may be ±inf); rate_max > 0 [units/s], optional
    [reference]    shape = "square" | "step"; low, high; period > 0 [s] (square);
                   noise_std >= 0; noise_hold > 0 [s]
    [disturbance]  sines = [{amplitude, omega [rad/s], phase [rad]}], steps = [{time [s], size}]
    [measurement]  noise_std >= 0
    [controller]   kind = "<registered kind>", any parameters of that kind
    [controller.model]  num, den, dead_time: the model the controller is designed from
                        (defaults to the plant's num/den/dead_time)

``paper-approx`` simulates Eq. (5) of the paper: the dead time replaced by 1/(τs + 1).
Unknown tables or keys, wrong types, NaN, dt <= 0, dead_time < 0, u_min >= u_max are
:class:`~gluedose.errors.ConfigError` naming the file, the key and the value.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gluedose._tables import TableReader
from gluedose.errors import ConfigError
from gluedose.plants import PAPER_DEAD_TIME, PAPER_DEN, PAPER_NUM, LinearModel
from gluedose.simulation._config import (
    ControllerConfig,
    RunConfig,
    builtin_names,
    check_memory,
    read_controller,
    read_document,
    read_model,
    read_run,
)

__all__ = ["ActuatorConfig", "ControllerConfig", "DisturbanceConfig", "ReferenceConfig",
           "RunConfig", "Scenario", "builtin_names", "load_scenario", "parse_scenario"]

PLANT_MODELS = ("transfer-function", "paper-approx")
REFERENCE_SHAPES = ("square", "step")



@dataclass(frozen=True, slots=True)
class ActuatorConfig:
    """Pump command limits and optional rate limit."""

    u_min: float = -math.inf
    u_max: float = math.inf
    rate_max: float | None = None


@dataclass(frozen=True, slots=True)
class ReferenceConfig:
    """Desired glue flow: wave form and held random interference."""

    shape: str = "step"
    low: float = 0.0
    high: float = 1.0
    period: float = 100.0
    noise_std: float = 0.0
    noise_hold: float = 1.0


@dataclass(frozen=True, slots=True)
class DisturbanceConfig:
    """Input-equivalent disturbance: sines (amplitude, omega, phase) and steps (time, size)."""

    sines: tuple[tuple[float, float, float], ...] = ()
    steps: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True, slots=True, eq=False)
class Scenario:
    """A validated scenario; ``raw`` keeps the document so overrides can be re-validated."""

    name: str
    description: str
    run: RunConfig
    plant_kind: str
    plant_model: LinearModel
    actuator: ActuatorConfig
    reference: ReferenceConfig
    disturbance: DisturbanceConfig
    measurement_noise_std: float
    controller: ControllerConfig
    source: str
    raw: dict[str, Any]

    @property
    def simulated_model(self) -> LinearModel:
        """The model the simulation integrates (Eq. (5) lag in place of the delay if approx)."""
        if self.plant_kind == "paper-approx":
            return self.plant_model.with_first_order_delay()
        return self.plant_model

    @property
    def design_model(self) -> LinearModel:
        """The model the controller is designed from."""
        return self.controller.model or self.plant_model

    @property
    def time_scale(self) -> float:
        """Half a reference period (square), else the duration [s]."""
        if self.reference.shape == "square":
            return self.reference.period / 2.0
        return self.run.duration

    def override(self, key: str, value: Any) -> Scenario:
        """Return a copy with the dotted ``key`` (e.g. ``"plant.model"``) set, re-validated."""
        doc = copy.deepcopy(self.raw)
        parts = key.split(".")
        node = doc
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {key!r}: {part!r} is not a table")
        node[parts[-1]] = value
        return parse_scenario(doc, source=f"{self.source} (override {key}={value!r})")

    def without_disturbance_and_noise(self) -> Scenario:
        """The clean servo variant: no disturbance, no interference, no flowmeter noise."""
        doc = copy.deepcopy(self.raw)
        doc.pop("disturbance", None)
        doc.setdefault("reference", {})["noise_std"] = 0.0
        doc.setdefault("measurement", {})["noise_std"] = 0.0
        return parse_scenario(doc, source=f"{self.source} (servo)")


_TABLES = ("run", "plant", "actuator", "reference", "disturbance", "measurement", "controller")
_TOP_KEYS = ("name", "description")


def parse_scenario(doc: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate a parsed TOML document and build a :class:`Scenario`."""
    top = TableReader(doc, source)
    name = top.string("name")
    description = top.string("description", "")

    run = read_run(top, RunConfig())
    check_memory(run.steps, source)  # refused up front, before anything is built or written


    plant_r = top.table("plant")
    plant_kind = plant_r.choice("model", "transfer-function", PLANT_MODELS)
    plant_model = read_model(plant_r, LinearModel(PAPER_NUM, PAPER_DEN, PAPER_DEAD_TIME))
    plant_r.done(("dead_time", "den", "model", "num"))

    act_r = top.table("actuator")
    u_min = act_r.number("u_min", -math.inf, allow_inf=True)
    u_max = act_r.number("u_max", math.inf, allow_inf=True)
    if not u_min < u_max:
        raise ConfigError(f"{act_r.name('u_min')} ({u_min!r}) must be less than u_max ({u_max!r})")
    rate_max = act_r.positive("rate_max")
    act_r.done(("rate_max", "u_max", "u_min"))
    actuator = ActuatorConfig(u_min, u_max, rate_max)

    ref_r = top.table("reference")
    shape = ref_r.choice("shape", "step", REFERENCE_SHAPES)
    if shape == "square":
        ref_r.required("period")
    reference = ReferenceConfig(
        shape=shape,
        low=ref_r.number("low", 0.0),
        high=ref_r.number("high", 1.0),
        period=ref_r.positive("period", 100.0),
        noise_std=ref_r.nonnegative("noise_std", 0.0),
        noise_hold=ref_r.positive("noise_hold", run.dt),
    )
    ref_r.done(("high", "low", "noise_hold", "noise_std", "period", "shape"))

    dist_r = top.table("disturbance")
    sines = dist_r.records("sines", ("amplitude", "omega", "phase"), optional=("phase",))
    steps = dist_r.records("steps", ("time", "size"))
    dist_r.done(("sines", "steps"))
    disturbance = DisturbanceConfig(
        tuple((a, w, p) for a, w, p in sines), tuple((t, s) for t, s in steps)
    )

    meas_r = top.table("measurement")
    noise = meas_r.nonnegative("noise_std", 0.0)
    meas_r.done(("noise_std",))

    controller = read_controller(top, plant_model)
    top.done(_TOP_KEYS + _TABLES)

    return Scenario(
        name=name if name is not None else Path(source).stem,
        description=description or "",
        run=run,
        plant_kind=plant_kind,
        plant_model=plant_model,
        actuator=actuator,
        reference=reference,
        disturbance=disturbance,
        measurement_noise_std=noise,
        controller=controller,
        source=source,
        raw=copy.deepcopy(doc),
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name or a TOML file by path.

    Raises
    ------
    ConfigError
        For a missing file, broken TOML or any invalid value (message names file and key).
    """
    doc, source = read_document(name_or_path, "flow")
    return parse_scenario(doc, source)
