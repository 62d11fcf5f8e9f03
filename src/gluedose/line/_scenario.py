"""Line scenarios: the TOML schema of ``gluedose line``, its loader and validation.

A line scenario describes one production shift of the dosing line: the two board layers (each a
weigher belt, a glue recipe, a pump, a flowmeter and a glue mixing case), the raw materials, the
batch sequencer, the flow-loop controller and what happens during the shift (feed changes, recipe
changes, tank refills, equipment faults). Every table and key is optional unless marked
*required*; defaults keep a scenario short. Units are in brackets.

Schema
------
Top level: ``name`` (str), ``description`` (str).

``[run]``
    ``duration`` shift length [s] (3600) · ``dt`` flow-loop step [s] (0.1) · ``station_dt``
    mixing-station step [s], a whole multiple of ``dt`` (1.0) · ``warm_up`` time the line runs
    at the initial feed before the shift starts, not scored [s] (300) · ``seed`` (int, 0).
``[loop]``
    The flow-loop plant in normalised units (u: pump frequency deviation from 15 Hz [Hz];
    y: Hz-equivalent flow units): ``num``, ``den``, ``dead_time`` [s] (Eq. (4) of the paper:
    [0.01578], [1, 0.276, 0.01578], 3.73) · ``time_scale`` characteristic time handed to
    controller designs that need one [s] (80).
``[controller]``
    ``kind`` any registered controller kind ("pi-simc"); every other key is a parameter of that
    kind, checked by it.
``[preview]``
    ``lead`` how early the flow loop gets the setpoint for the particles arriving at the blender:
    ``"auto"`` (the loop's mean setpoint-to-flow delay, dead time + closed-loop lag, from a step
    response of the chosen controller), or a number of seconds >= 0 (0 = no preview).
``[blender]``
    ``residence_time`` of the blender, a first-order mixer used to score the resin content the
    board receives [s] (4).
``[station]``
    Batch sequencer timing: ``agitate_time`` [s] (180), ``timeout_factor`` (1.5),
    ``timeout_margin`` [s] (10), ``valve_check_time`` [s] (3), ``retry_delay`` [s] (120),
    ``barrel_empty_level`` [kg] (0.5).
``[materials.<name>]``
    ``<name>`` ∈ adhesive, curing_agent, waterproof_agent, curing_buffer_agent, water. Keys:
    ``resin_solids_pct`` [%] (adhesive 65, others 0), ``tank_capacity``, ``tank_initial``,
    ``tank_low``, ``tank_empty`` [kg], ``fill_rate`` throttle-valve flow [kg/s],
    ``barrel_capacity`` [kg], ``drain_time`` full barrel by gravity [s]
    (defaults: :data:`gluedose.line.MATERIAL_DEFAULTS`).
``[layers.<layer>]`` (*required*, ``<layer>`` ∈ surface, core; at least one)
    ``resin_ratio_pct`` (*required*) resin solids on dry particles [%] · ``glue`` (*required*)
    table ``{material = share_pct}`` of the mixed glue, shares >= 0 summing to 100 %.
    ``[layers.<layer>.belt]``: ``load`` [kg/m] (*required*), ``speed`` [m/s] (*required*),
    ``transport_distance`` weigher to blender [m] (*required*), ``moisture_pct`` dry basis [%]
    (3), ``load_noise_std`` [kg/m] (0.15), ``speed_noise_std`` [m/s] (0.002),
    ``variation_pct`` true feed fluctuation [%] (3), ``variation_time`` [s] (20), ``changes`` list
    of ``{time [s], load [kg/m], speed [m/s], ramp [s] (30)}``.
    ``[layers.<layer>.pump]``: ``rated_flow`` at 50 Hz [kg/s] for a linear pump, *or*
    ``frequency_hz`` (0 … 50) and ``flow_kg_s`` lists for a measured characteristic.
    ``[layers.<layer>.flowmeter]``: ``noise_std`` [kg/s] (0.003).
    ``[layers.<layer>.case]``: ``capacity``, ``low_low``, ``low``, ``high`` (*required*),
    ``initial`` (= high) [kg]; 0 ≤ low_low < low < high ≤ capacity; a batch is high − low.
``[[recipe_changes]]``
    ``time`` [s], ``layer``, and ``resin_ratio_pct`` (applies to the particles reaching the
    blender from ``time`` on; the dosing knows the plan, so the preview sees it early) and/or
    ``glue`` (applies to batches started from ``time`` on).
``[[refills]]``
    ``time`` [s], ``material``, ``mass`` [kg]: an operator refills a tank.
``[[faults]]``
    ``kind`` ∈ level-detector-stuck, valve-stuck-open, ball-valve-stuck-closed (a barrel's:
    ``layer``, ``material``), agitator-stuck, flowmeter-frozen, belt-scale-drift (a layer's:
    ``layer``; the drift's ``value`` [% of the reading per minute]), tank-empty (a tank's:
    ``material``); ``start`` [s] (0), ``end`` [s] (never).

Unknown tables or keys, wrong types, NaN or infinite numbers, negative recipe shares, shares not
summing to 100 %, unknown raw materials and impossible levels raise
:class:`~gluedose.errors.ConfigError` with a one-line message naming the file, the key and the
value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

from gluedose._validation import nonnegative_param, positive_param
from gluedose.controllers import DesignContext, make_controller
from gluedose.errors import ConfigError
from gluedose.line._dosing import U_MAX, U_MIN, BeltChange, BeltConfig, PumpCurve
from gluedose.line._physics import BARREL_FAULTS, LAYER_FAULTS, TANK_FAULTS
from gluedose.line._recipe import (
    MATERIAL_DEFAULTS,
    RAW_MATERIALS,
    GlueRecipe,
    RawMaterial,
    check_materials,
    default_material,
    material_index,
)
from gluedose.line._station import LAYERS, CaseConfig, Fault, Refill, StationConfig
from gluedose.plants import PAPER_DEAD_TIME, PAPER_DEN, PAPER_NUM, LinearModel
from gluedose.simulation import (
    ControllerConfig,
    RunConfig,
    TableReader,
    builtin_names,
    check_memory,
    read_controller,
    read_document,
    read_model,
    read_run,
)

T = TypeVar("T")

#: Built-in line scenarios (files ``gluedose/scenarios/<name>.toml`` with a ``[layers]`` table).
BUILTIN_LINE_SCENARIOS: tuple[str, ...] = builtin_names("line")

#: Defaults of a line scenario's ``[run]`` (the shared :class:`~gluedose.simulation.RunConfig`).
LINE_RUN_DEFAULTS = RunConfig(dt=0.1, duration=3600.0, seed=0, station_dt=1.0, warm_up=300.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class LayerConfig:
    """One board layer: recipe, belt weigher, pump, flowmeter and glue mixing case.

    Parameters
    ----------
    name : str
        "surface" or "core".
    resin_ratio_pct : float
        Resin solids on dry particles at the start of the shift [%], > 0.
    glue : GlueRecipe
        Mixed-glue recipe at the start of the shift.
    belt : BeltConfig
        Weigher belt.
    pump : PumpCurve
        Pump characteristic.
    flowmeter_noise_std : float
        Flowmeter noise, white, per sample [kg/s], >= 0.
    case : CaseConfig
        Glue mixing case levels.
    """

    name: str
    resin_ratio_pct: float
    glue: GlueRecipe
    belt: BeltConfig
    pump: PumpCurve
    flowmeter_noise_std: float = 0.003
    case: CaseConfig

    def __post_init__(self) -> None:
        if self.name not in LAYERS:
            raise ConfigError(f"layer must be one of {list(LAYERS)}, got {self.name!r}")
        r = positive_param("resin_ratio_pct", self.resin_ratio_pct)
        if not r < 100.0:
            raise ConfigError(f"resin_ratio_pct must be below 100, got {self.resin_ratio_pct!r}")
        object.__setattr__(self, "resin_ratio_pct", r)
        object.__setattr__(
            self, "flowmeter_noise_std",
            nonnegative_param("flowmeter_noise_std", self.flowmeter_noise_std),
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class RecipeChange:
    """A planned recipe change of one layer.

    Parameters
    ----------
    time : float
        When [s], >= 0.
    layer : str
        Layer.
    resin_ratio_pct : float, optional
        New resin ratio [%] for the particles reaching the blender from ``time`` on.
    glue : GlueRecipe, optional
        New glue recipe for the batches started from ``time`` on.
    """

    time: float
    layer: str
    resin_ratio_pct: float | None = None
    glue: GlueRecipe | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "time", nonnegative_param("time", self.time))
        if self.layer not in LAYERS:
            raise ConfigError(f"layer must be one of {list(LAYERS)}, got {self.layer!r}")
        if self.resin_ratio_pct is not None:
            r = positive_param("resin_ratio_pct", self.resin_ratio_pct)
            if not r < 100.0:
                raise ConfigError(f"resin_ratio_pct must be below 100, got {r!r}")
            object.__setattr__(self, "resin_ratio_pct", r)
        if self.resin_ratio_pct is None and self.glue is None:
            raise ConfigError(
                f"a recipe change at time {self.time!r} must set resin_ratio_pct or glue"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class LineScenario:
    """A production shift of the dosing line (schema in the module docstring).

    Parameters
    ----------
    name, description : str
        Identification.
    run : RunConfig
        Time grid and seed.
    loop_model : LinearModel
        Flow-loop plant in normalised units (Eq. (4) by default).
    time_scale : float
        Characteristic time for controller designs [s], > 0.
    controller : ControllerConfig
        Flow-loop controller (both layers).
    lead : float or None
        Preview lead [s]; None means "auto" (the loop's mean tracking delay).
    blender_residence_time : float
        Residence time of the blender, first order [s], >= 0.
    station : StationConfig
        Batch sequencer timing.
    materials : tuple of RawMaterial
        The five raw materials in canonical order.
    layers : tuple of LayerConfig
        One or two layers, distinct names.
    recipe_changes, refills, faults : tuple
        Events of the shift.
    source : str
        Where the scenario came from (file path or ``<python>``).

    Raises
    ------
    ConfigError
        On any inconsistency (events for unknown layers, events after the shift, a glue without
        resin solids, a batch that does not fit a barrel, an unknown controller kind or
        parameter).
    """

    name: str = "line"
    description: str = ""
    run: RunConfig = field(default_factory=lambda: LINE_RUN_DEFAULTS)
    loop_model: LinearModel = field(
        default_factory=lambda: LinearModel(PAPER_NUM, PAPER_DEN, PAPER_DEAD_TIME)
    )
    time_scale: float = 80.0
    loop_rate_max: float | None = None
    controller: ControllerConfig = field(default_factory=lambda: ControllerConfig("pi-simc"))
    lead: float | None = None
    blender_residence_time: float = 4.0
    station: StationConfig = field(default_factory=StationConfig)
    materials: tuple[RawMaterial, ...] = field(
        default_factory=lambda: tuple(default_material(n) for n in RAW_MATERIALS)
    )
    layers: tuple[LayerConfig, ...]
    recipe_changes: tuple[RecipeChange, ...] = ()
    refills: tuple[Refill, ...] = ()
    faults: tuple[Fault, ...] = ()
    source: str = "<python>"

    def __post_init__(self) -> None:
        object.__setattr__(self, "materials", check_materials(self.materials))
        object.__setattr__(self, "time_scale", positive_param("time_scale", self.time_scale))
        object.__setattr__(
            self, "blender_residence_time",
            nonnegative_param("blender_residence_time", self.blender_residence_time),
        )
        if self.lead is not None:
            object.__setattr__(self, "lead", nonnegative_param("[preview].lead", self.lead))
        layers = tuple(self.layers)
        names = [ly.name for ly in layers]
        if not layers or len(set(names)) != len(names):
            raise ConfigError(f"[layers] needs one or two distinct layers, got {names}")
        object.__setattr__(self, "layers", layers)
        for group in ("recipe_changes", "refills", "faults"):
            object.__setattr__(self, group, tuple(getattr(self, group)))
        for i, ch in enumerate(self.recipe_changes):
            self._check_event(f"[[recipe_changes]][{i}]", ch.time, ch.layer, names)
        for i, rf in enumerate(self.refills):
            self._check_event(f"[[refills]][{i}]", rf.time, None, names)
        for i, ft in enumerate(self.faults):
            self._check_event(f"[[faults]][{i}]", ft.start, ft.layer, names)
        for ly in layers:
            recipes = [(f"[layers.{ly.name}.glue]", ly.glue)] + [
                (f"[[recipe_changes]][{i}].glue", ch.glue)
                for i, ch in enumerate(self.recipe_changes)
                if ch.layer == ly.name and ch.glue is not None
            ]
            for where, recipe in recipes:
                self._check_recipe(where, recipe, ly)
        ctx = self.design_context()
        try:  # any kind the scalar engine runs (a kind without a compiled kernel too)
            make_controller(self.controller_kind, self.controller.params, ctx)
        except ConfigError as e:
            msg = str(e)
            raise ConfigError(
                msg if msg.startswith("[controller]") else f"[controller]: {msg}"
            ) from None

    def _check_event(self, where: str, time: float, layer: str | None, names: list[str]) -> None:
        if not time <= self.run.duration:
            raise ConfigError(
                f"{where}: time {time!r} is after the end of the shift ({self.run.duration!r} s)"
            )
        if layer is not None and layer not in names:
            raise ConfigError(f"{where}.layer: {layer!r} is not a layer of this line ({names})")

    def _check_recipe(self, where: str, recipe: GlueRecipe, ly: LayerConfig) -> None:
        if not recipe.resin_solids_fraction(self.materials) > 0.0:
            raise ConfigError(
                f"{where}: the glue has no resin solids (adhesive share "
                f"{recipe.adhesive!r} %, resin solids of its materials all 0)"
            )
        size = ly.case.batch_size
        for share, m in zip(recipe.shares(), self.materials, strict=True):
            need = size * share
            if need > m.barrel_capacity:
                raise ConfigError(
                    f"{where}: a batch of [layers.{ly.name}.case] high − low = {size:g} kg "
                    f"needs {need:g} kg of {m.name}, above [materials.{m.name}].barrel_capacity "
                    f"= {m.barrel_capacity:g} kg"
                )

    @property
    def controller_kind(self) -> str:
        """The flow loops' controller kind."""
        if self.controller.kind is None:
            raise ConfigError("[controller].kind is required")
        return self.controller.kind

    def design_context(self) -> DesignContext:
        """The controller design context of the flow loops."""
        return DesignContext(
            model=self.controller.model or self.loop_model,
            dt=self.run.dt,
            u_min=U_MIN,
            u_max=U_MAX,
            time_scale=self.time_scale,
            rate_max=self.loop_rate_max,
        )

    def layer(self, name: str) -> LayerConfig:
        """The layer called ``name``."""
        for ly in self.layers:
            if ly.name == name:
                return ly
        raise ConfigError(f"no layer {name!r} in this scenario")

    def with_controller(self, kind: str, params: Mapping[str, Any] | None = None) -> LineScenario:
        """A copy driven by controller ``kind`` (validated), designed from the same model.

        The scenario's ``[controller.model]`` (the design model, when the pump's true plant
        differs from it) is kept: only the kind and its parameters change.
        """
        return replace(self, controller=ControllerConfig(kind=kind, params=dict(params or {}),
                                                         model=self.controller.model))

    def ratio_changes(self, layer: str) -> list[tuple[float, float]]:
        """``(time, resin_ratio_pct)`` of ``layer``, starting with ``(−inf, initial)``."""
        out = [(-math.inf, self.layer(layer).resin_ratio_pct)]
        for ch in sorted(self.recipe_changes, key=lambda c: c.time):
            if ch.layer == layer and ch.resin_ratio_pct is not None:
                out.append((ch.time, ch.resin_ratio_pct))
        return out

    def glue_changes(self, layer: str) -> list[tuple[float, GlueRecipe]]:
        """``(time, recipe)`` of ``layer``'s glue changes, in time order."""
        return [
            (ch.time, ch.glue)
            for ch in sorted(self.recipe_changes, key=lambda c: c.time)
            if ch.layer == layer and ch.glue is not None
        ]


# ---------------------------------------------------------------------------------------------
# TOML reading


def _build(cls: Callable[..., T], tbl: TableReader, **kwargs: Any) -> T:
    """``cls(**kwargs)``, naming the file and table in any ConfigError."""
    return tbl.build(cls, **kwargs)


def _numbers_of(tbl: TableReader, keys: tuple[str, ...]) -> dict[str, Any]:
    out = {k: tbl.number(k) for k in keys}
    tbl.done(keys)
    return out


def _glue(tbl: TableReader, key: str) -> GlueRecipe:
    g = tbl.table(key)
    unknown = sorted(set(g.data) - set(RAW_MATERIALS))
    if unknown:
        raise ConfigError(
            f"{g.file}: {g.label}: unknown raw material(s) {unknown}; expected some of "
            f"{list(RAW_MATERIALS)}"
        )
    shares = {}
    for name in RAW_MATERIALS:
        v = g.number(name)
        if v is not None:
            if not v >= 0:
                raise ConfigError(f"{g.name(name)} must be a share >= 0 %, got {v!r}")
            shares[name] = v
    g.done()
    return _build(GlueRecipe.from_mapping, g, shares=shares)


def _belt(tbl: TableReader) -> BeltConfig:
    keys = (
        "load", "speed", "transport_distance", "moisture_pct", "load_noise_std",
        "speed_noise_std", "variation_pct", "variation_time", "changes",
    )
    tbl.required("load", "speed", "transport_distance")
    values = {k: tbl.number(k) for k in keys if k != "changes"}
    changes = []
    for ct in tbl.tables("changes"):
        ct.required("time")
        ch = {k: ct.number(k) for k in ("time", "load", "speed", "ramp")}
        ct.done(("time", "load", "speed", "ramp"))
        changes.append(_build(BeltChange, ct, **ch))
    tbl.done(keys)
    return _build(BeltConfig, tbl, **values, changes=tuple(changes))


def _pump(tbl: TableReader) -> PumpCurve:
    keys = ("rated_flow", "frequency_hz", "flow_kg_s")
    rated = tbl.number("rated_flow")
    f = tbl.numbers("frequency_hz")
    q = tbl.numbers("flow_kg_s")
    tbl.done(keys)
    if rated is not None and (f is not None or q is not None):
        raise ConfigError(
            f"{tbl.file}: {tbl.label}: give rated_flow or frequency_hz + flow_kg_s, not both"
        )
    if rated is not None:
        return _build(PumpCurve.linear, tbl, rated_flow=rated)
    if f is None or q is None:
        raise ConfigError(
            f"{tbl.file}: {tbl.label}: needs rated_flow [kg/s at 50 Hz] or frequency_hz and "
            "flow_kg_s"
        )
    return _build(PumpCurve, tbl, frequency_hz=f, flow=q)


def _layer(name: str, tbl: TableReader) -> LayerConfig:
    keys = ("resin_ratio_pct", "glue", "belt", "pump", "flowmeter", "case")
    tbl.required("resin_ratio_pct", "glue", "belt", "pump", "case")
    ratio = tbl.number("resin_ratio_pct")
    glue = _glue(tbl, "glue")
    belt = _belt(tbl.table("belt"))
    pump = _pump(tbl.table("pump"))
    fm = tbl.table("flowmeter")
    noise = fm.number("noise_std")
    fm.done(("noise_std",))
    ct = tbl.table("case")
    ct.required("capacity", "low_low", "low", "high")
    case = _build(CaseConfig, ct, **_numbers_of(ct, ("capacity", "low_low", "low", "high",
                                                     "initial")))
    tbl.done(keys)
    return _build(
        LayerConfig, tbl, name=name, resin_ratio_pct=ratio, glue=glue, belt=belt, pump=pump,
        flowmeter_noise_std=noise, case=case,
    )


def _materials(tbl: TableReader) -> tuple[RawMaterial, ...]:
    unknown = sorted(set(tbl.data) - set(RAW_MATERIALS))
    if unknown:
        raise ConfigError(
            f"{tbl.file}: [materials]: unknown raw material(s) {unknown}; expected some of "
            f"{list(RAW_MATERIALS)}"
        )
    out = []
    for name in RAW_MATERIALS:
        mt = tbl.table(name)
        keys = tuple(k for k in MATERIAL_DEFAULTS["adhesive"])
        values = _numbers_of(mt, keys)
        values = {k: v for k, v in values.items() if v is not None}
        out.append(_build(default_material, mt, name=name, **values))
    tbl.done()
    return tuple(out)


def parse_line_scenario(doc: Mapping[str, Any], source: str = "<python>") -> LineScenario:
    """Build a :class:`LineScenario` from a parsed TOML document.

    Parameters
    ----------
    doc : mapping
        The document (``tomllib.load`` output).
    source : str
        File name used in error messages.

    Raises
    ------
    ConfigError
        One line naming the file, the key and the value.
    """
    top = TableReader(dict(doc), source)
    name = top.string("name", "line")
    description = top.string("description", "")

    run = read_run(top, LINE_RUN_DEFAULTS, line=True)
    # two layers, about twenty arrays each, warm-up included: refused up front
    check_memory(round((run.duration + run.warm_up) / run.dt), source, bytes_per_sample=400)


    lt = top.table("loop")
    model = read_model(lt, LinearModel(PAPER_NUM, PAPER_DEN, PAPER_DEAD_TIME))
    time_scale = lt.number("time_scale", 80.0)
    rate_max = lt.positive("rate_max")
    lt.done(("dead_time", "den", "num", "rate_max", "time_scale"))

    controller = read_controller(top, model, "pi-simc")

    pt = top.table("preview")
    lead_raw = pt.raw("lead", "auto")
    pt.done(("lead",))
    if lead_raw == "auto":
        lead = None
    elif isinstance(lead_raw, str):
        raise ConfigError(f"{pt.name('lead')} must be \"auto\" or seconds >= 0, got {lead_raw!r}")
    else:
        lead = nonnegative_param(pt.name("lead"), lead_raw)

    bt = top.table("blender")
    residence = bt.number("residence_time", 4.0)
    bt.done(("residence_time",))
    nonnegative_param(bt.name("residence_time"), residence)

    stt = top.table("station")
    skeys = ("agitate_time", "timeout_factor", "timeout_margin", "valve_check_time",
             "retry_delay", "barrel_empty_level")
    station = _build(StationConfig, stt, **_numbers_of(stt, skeys))

    materials = _materials(top.table("materials"))

    lyt = top.table("layers")
    if not lyt.data:
        raise ConfigError(f"{source}: [layers]: needs at least one of {list(LAYERS)}")
    unknown = sorted(set(lyt.data) - set(LAYERS))
    if unknown:
        raise ConfigError(
            f"{source}: [layers]: unknown layer(s) {unknown}; expected some of {list(LAYERS)}"
        )
    layers = tuple(
        _layer(n, lyt.table(n)) for n in LAYERS if n in lyt.data
    )

    changes = []
    for ct in top.tables("recipe_changes"):
        glue = _glue(ct, "glue") if ct.has("glue") else None
        ch = dict(
            time=ct.number("time"), layer=ct.string("layer"),
            resin_ratio_pct=ct.number("resin_ratio_pct"), glue=glue,
        )
        ct.required("time", "layer")
        ct.done(("time", "layer", "resin_ratio_pct", "glue"))
        changes.append(_build(RecipeChange, ct, **ch))

    refills = []
    for rt2 in top.tables("refills"):
        rt2.required("time", "material", "mass")
        mat = rt2.string("material")
        _check_material(rt2, mat)
        rf = dict(time=rt2.number("time"), material=mat, mass=rt2.number("mass"))
        rt2.done(("time", "material", "mass"))
        refills.append(_build(Refill, rt2, **rf))

    faults = []
    for ft in top.tables("faults"):
        ft.required("kind")
        kind = ft.string("kind")
        if kind in BARREL_FAULTS:
            ft.required("layer", "material")
        elif kind in TANK_FAULTS:
            ft.required("material")
        elif kind in LAYER_FAULTS:
            ft.required("layer")
        mat = ft.string("material")
        if mat is not None:
            _check_material(ft, mat)
        fd = dict(
            kind=kind, layer=ft.string("layer"), material=mat,
            start=ft.number("start"), end=ft.number("end"), value=ft.number("value"),
        )
        if kind == "belt-scale-drift":
            ft.required("value")
        ft.done(("kind", "layer", "material", "start", "end", "value"))
        faults.append(_build(Fault, ft, **{k: v for k, v in fd.items() if v is not None}))

    top.done(("name", "description", "run", "loop", "controller", "preview", "blender",
              "station", "materials", "layers", "recipe_changes", "refills", "faults"))
    try:
        return LineScenario(
            name=name or "line",
            description=description or "",
            run=run,
            loop_model=model,
            time_scale=time_scale,
            loop_rate_max=rate_max,
            controller=controller,
            lead=lead,
            blender_residence_time=residence,
            station=station,
            materials=materials,
            layers=layers,
            recipe_changes=tuple(changes),
            refills=tuple(refills),
            faults=tuple(faults),
            source=source,
        )
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None


def _check_material(tbl: TableReader, name: str | None) -> None:
    try:
        material_index(name or "")
    except ConfigError:
        raise ConfigError(
            f"{tbl.name('material')}: unknown raw material {name!r}; expected one of "
            f"{list(RAW_MATERIALS)}"
        ) from None


def load_line_scenario(spec: str | Path) -> LineScenario:
    """Load and validate a line scenario from a TOML file or a built-in name.

    Parameters
    ----------
    spec : str or path
        A path, or a built-in name from :data:`BUILTIN_LINE_SCENARIOS`.

    Returns
    -------
    LineScenario

    Raises
    ------
    ConfigError
        One line naming the file, the key and the value.
    """
    doc, source = read_document(spec, "line")
    return parse_line_scenario(doc, source)


def parse_recipe(doc: Mapping[str, Any], sc: LineScenario, source: str) -> list[RecipeChange]:
    """A recipe loaded while the line runs: ``[layers.<layer>]`` with ``resin_ratio_pct``
    and/or a ``glue`` table, the keys of a scenario's layer, validated against ``sc`` (a glue
    with resin solids, a batch that fits the barrels).

    Returns one :class:`RecipeChange` per layer (``time`` 0: the caller sets when).

    Raises
    ------
    ConfigError
        One line naming the file, the key and the value.
    """
    top = TableReader(dict(doc), source)
    lyt = top.table("layers")
    top.done(("layers",))
    names = [ly.name for ly in sc.layers]
    unknown = sorted(set(lyt.data) - set(names))
    if unknown or not lyt.data:
        raise ConfigError(f"{source}: [layers]: give some of this line's layers {names}"
                          + (f", not {unknown}" if unknown else ""))
    out = []
    for name in names:
        if name not in lyt.data:
            continue
        t = lyt.table(name)
        ratio = t.number("resin_ratio_pct")
        glue = _glue(t, "glue") if t.has("glue") else None
        t.done(("resin_ratio_pct", "glue"))
        ch = _build(RecipeChange, t, time=0.0, layer=name, resin_ratio_pct=ratio, glue=glue)
        if glue is not None:
            try:
                sc._check_recipe(f"[layers.{name}.glue]", glue, sc.layer(name))
            except ConfigError as e:
                raise ConfigError(f"{source}: {e}") from None
        out.append(ch)
    return out
