"""Registry of controller kinds: the one place a kind is declared.

A kind is one module in :mod:`gluedose.controllers.kinds` whose builder carries the
:func:`register_kind` decorator; the module is found and imported by :func:`controller_kinds`
(no list to edit), and the batch engine compiles its loop once per registered update kernel
(:mod:`gluedose.controllers.dispatch`). A builder takes the ``[controller]`` parameters
of a scenario (everything except ``kind`` and ``model``) and a :class:`DesignContext`, checks the
keys, resolves defaults from the model and returns a
:class:`~gluedose.controllers._protocol.ControllerSpec` (a kernel kind) or, for a kind registered
``scalar_only``, a ready :class:`~gluedose.controllers._protocol.Controller` object.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from gluedose._tables import TableReader
from gluedose.controllers._protocol import (
    Controller,
    ControllerSpec,
    KernelController,
    UpdateKernel,
)
from gluedose.errors import ConfigError
from gluedose.plants import LinearModel


@dataclass(frozen=True, slots=True)
class DesignContext:
    """What a controller is designed from.

    Attributes
    ----------
    model : LinearModel
        The model the controller believes (``[controller.model]``, else the plant).
    dt : float
        Control period [s].
    u_min, u_max : float
        Actuator limits (may be infinite).
    time_scale : float
        A characteristic time of the scenario [s] (half a reference period, or the duration),
        used by rules that need a bandwidth for the scenario's time scale.
    plant_kind : str
        ``"transfer-function"`` or ``"paper-approx"`` (how the scenario simulates the plant).
    rate_max : float or None
        The actuator's rate limit [input units/s] (a VFD ramp), None for none.
    """

    model: LinearModel
    dt: float
    u_min: float = -math.inf
    u_max: float = math.inf
    time_scale: float = 1.0
    plant_kind: str = "transfer-function"
    rate_max: float | None = None

    @property
    def bumpless_time(self) -> float:
        """Fade time T_b [s] of a bumpless output offset: the model's slowest time constant.

        :attr:`~gluedose.plants.LinearModel.dominant_time` of the controller's model: 1/|p| of
        its slowest non-zero pole; the dead time (at least one second) for a model with only
        integrating poles. Kinds without an integrator use it
        so that a manual → auto transfer fades at the pace of the process itself
        (:func:`~gluedose.controllers._protocol.bumpless_offset`).
        """
        return self.model.dominant_time


Builder = Callable[[Mapping[str, Any], DesignContext], Any]


@dataclass(frozen=True, slots=True)
class KindInfo:
    """A registered controller kind.

    Attributes
    ----------
    name, summary : str
        Name used by the CLI and scenario files, and one line saying what it is.
    builder : callable
        ``builder(params, ctx)`` → ControllerSpec (or a Controller for a scalar-only kind).
    update : callable or None
        The compiled update kernel the kind's specs use (its batch path).
    scalar_only : str or None
        Why the kind has no compiled kernel (it then runs in the scalar engine only).
    module : str
        Module that registered it.
    """

    name: str
    builder: Builder
    summary: str
    update: UpdateKernel | None
    scalar_only: str | None
    module: str


_KINDS: dict[str, KindInfo] = {}


def register_kind(
    name: str,
    summary: str,
    *,
    update: UpdateKernel | None = None,
    scalar_only: str | None = None,
) -> Callable[[Builder], Builder]:
    """Register ``builder`` under ``name`` (decorator); the one registration point of a kind.

    Parameters
    ----------
    name : str
        Kind name (CLI, scenario files).
    summary : str
        One line for listings.
    update : compiled kernel, optional
        The kind's update kernel ``update(p, q, x, y, r)``: the batch engine compiles its loop
        once per registered kernel.
    scalar_only : str, optional
        For a kind without a compiled kernel: why (the batch engine then runs it in the scalar
        engine and says so). Exactly one of ``update`` and ``scalar_only`` must be given.

    Raises
    ------
    TypeError
        At import of the kind's module, if neither or both of ``update``/``scalar_only`` are
        given, or the name is taken by another module.
    """
    if (update is None) == (scalar_only is None):
        raise TypeError(
            f"register_kind({name!r}): give update=<compiled kernel> (its batch path) or "
            "scalar_only='<why it has none>', exactly one"
        )

    def deco(builder: Builder) -> Builder:
        old = _KINDS.get(name)
        if old is not None and old.module != builder.__module__:
            raise TypeError(f"controller kind {name!r} registered twice ({old.module}, "
                            f"{builder.__module__})")
        _KINDS[name] = KindInfo(name, builder, summary, update, scalar_only, builder.__module__)
        return builder

    return deco


def controller_kinds() -> dict[str, KindInfo]:
    """All registered kinds, by name (imports every module of gluedose.controllers.kinds)."""
    from gluedose.controllers.kinds import load_kinds

    load_kinds()
    return dict(_KINDS)


def build_spec(kind: str, params: Mapping[str, Any], ctx: DesignContext) -> ControllerSpec:
    """The spec of kernel ``kind`` from scenario parameters (ConfigError: unknown kind/key)."""
    info = kind_info(kind)
    if info.update is None:
        raise ConfigError(f"controller kind {kind!r} has no compiled kernel ({info.scalar_only})")
    spec = info.builder(params, ctx)
    if not isinstance(spec, ControllerSpec) or spec.update is not info.update:
        raise TypeError(f"the builder of kind {kind!r} must return a ControllerSpec of the kernel "
                        "it registered")
    return spec


def kind_info(kind: str) -> KindInfo:
    """The registered kind ``kind``; ConfigError naming the known ones otherwise."""
    kinds = controller_kinds()
    if kind not in kinds:
        raise ConfigError(f"unknown controller kind {kind!r}; expected one of {sorted(kinds)}")
    return kinds[kind]


def make_controller(
    kind: str, params: Mapping[str, Any] | None = None, ctx: DesignContext | None = None
) -> Controller:
    """Build a ready-to-run controller object of ``kind``.

    Parameters
    ----------
    kind : str
        Registered kind name (see :func:`controller_kinds`).
    params : mapping, optional
        Overrides of the kind's defaults.
    ctx : DesignContext, optional
        Model and sample time; defaults to the paper's Eq. (4) plant at dt = 0.01 s.

    Examples
    --------
    >>> ctrl = make_controller("pi-simc")
    >>> round(ctrl.parameters["Kc"], 3)
    1.186
    """
    from gluedose.plants import paper_plant

    ctx = ctx or DesignContext(model=paper_plant(), dt=0.01)
    info = kind_info(kind)
    if info.update is None:
        ctrl: Controller = info.builder(params or {}, ctx)
        return ctrl
    return KernelController(build_spec(kind, params or {}, ctx))


class ParamReader(TableReader):
    """Reads a kind's ``[controller]`` parameters with defaults, rejecting unknown keys.

    A :class:`~gluedose._tables.TableReader` whose messages name the kind; call :meth:`done`
    after reading everything: it raises for any key that was never read.
    """

    def __init__(self, kind: str, params: Mapping[str, Any]) -> None:
        super().__init__(dict(params), "[controller]", "[controller]")
        self.kind = kind
        self.params = self.data

    def name(self, key: str) -> str:
        """``[controller].key (kind 'name')``."""
        return f"[controller].{key} (kind {self.kind!r})"

    def vector(
        self, key: str, default: tuple[float, ...], length: int | None = None
    ) -> tuple[float, ...]:
        """A list of finite numbers (of ``length`` if given)."""
        v = self.numbers(key, default)
        if length is not None and len(v) != length:
            raise ConfigError(f"{self.name(key)} must be a list of {length} numbers, got "
                              f"{self.params[key]!r}")
        return tuple(v)

    def done(self, expected: tuple[str, ...] | None = None) -> None:
        """Raise ConfigError naming any parameter that this kind does not know."""
        unknown = sorted(set(self.params) - self._read)
        if unknown:
            raise ConfigError(
                f"[controller]: unknown key(s) {unknown} for kind {self.kind!r}; "
                f"expected some of {sorted(expected or self._read)}"
            )
