"""Registry of controller kinds: names used by the CLI and scenario files → builders.

A builder takes the ``[controller]`` parameters of a scenario (everything except ``kind`` and
``model``) and a :class:`DesignContext`, checks the keys, resolves defaults from the model and
returns a :class:`~gluedose.controllers._protocol.ControllerSpec`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from gluedose._validation import finite_param, positive_param
from gluedose.controllers._protocol import ControllerSpec, KernelController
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
    """

    model: LinearModel
    dt: float
    u_min: float = -math.inf
    u_max: float = math.inf
    time_scale: float = 1.0
    plant_kind: str = "transfer-function"


Builder = Callable[[Mapping[str, Any], DesignContext], ControllerSpec]


@dataclass(frozen=True, slots=True)
class KindInfo:
    """A registered controller kind."""

    name: str
    builder: Builder
    summary: str


_KINDS: dict[str, KindInfo] = {}


def register_kind(name: str, summary: str) -> Callable[[Builder], Builder]:
    """Register ``builder`` under ``name`` (decorator)."""

    def deco(builder: Builder) -> Builder:
        _KINDS[name] = KindInfo(name, builder, summary)
        return builder

    return deco


def controller_kinds() -> dict[str, KindInfo]:
    """All registered kinds, by name."""
    from gluedose.controllers import _load_all  # noqa: F401  (registers the built-in kinds)

    return dict(_KINDS)


def build_spec(kind: str, params: Mapping[str, Any], ctx: DesignContext) -> ControllerSpec:
    """Build the spec of ``kind`` from scenario parameters; ConfigError on unknown kind/keys."""
    kinds = controller_kinds()
    if kind not in kinds:
        raise ConfigError(f"unknown controller kind {kind!r}; expected one of {sorted(kinds)}")
    return kinds[kind].builder(params, ctx)


def make_controller(
    kind: str, params: Mapping[str, Any] | None = None, ctx: DesignContext | None = None
) -> KernelController:
    """Build a ready-to-run controller object of ``kind``.

    Parameters
    ----------
    kind : str
        Registered kind name (see :func:`controller_kinds`).
    params : mapping, optional
        Overrides of the kind's defaults.
    ctx : DesignContext, optional
        Model and sample time; defaults to the paper's Eq. (4) plant at dt = 0.01 s.
    """
    from gluedose.plants import paper_plant

    ctx = ctx or DesignContext(model=paper_plant(), dt=0.01)
    return KernelController(build_spec(kind, params or {}, ctx))


class ParamReader:
    """Reads a kind's parameters with defaults, rejecting unknown keys and bad values.

    Call :meth:`done` after reading everything; it raises for any key that was never read.
    """

    def __init__(self, kind: str, params: Mapping[str, Any]) -> None:
        self.kind = kind
        self.params = dict(params)
        self._read: set[str] = set()

    def _name(self, key: str) -> str:
        return f"[controller].{key} (kind {self.kind!r})"

    def raw(self, key: str, default: Any) -> Any:
        """Value of ``key`` as given, or ``default``."""
        self._read.add(key)
        return self.params.get(key, default)

    def number(self, key: str, default: float) -> float:
        """A finite number."""
        self._read.add(key)
        if key not in self.params:
            return default
        return finite_param(self._name(key), self.params[key])

    def positive(self, key: str, default: float) -> float:
        """A finite number > 0."""
        self._read.add(key)
        if key not in self.params:
            return default
        return positive_param(self._name(key), self.params[key])

    def boolean(self, key: str, default: bool) -> bool:
        """A TOML boolean."""
        self._read.add(key)
        v = self.params.get(key, default)
        if not isinstance(v, bool):
            raise ConfigError(f"{self._name(key)} must be true or false, got {v!r}")
        return v

    def choice(self, key: str, default: str, options: tuple[str, ...]) -> str:
        """One of ``options``."""
        self._read.add(key)
        v = self.params.get(key, default)
        if v not in options:
            raise ConfigError(f"{self._name(key)} must be one of {list(options)}, got {v!r}")
        return str(v)

    def vector(self, key: str, default: tuple[float, ...], length: int | None = None) -> tuple[
        float, ...
    ]:
        """A list of finite numbers (of ``length`` if given)."""
        self._read.add(key)
        if key not in self.params:
            return default
        v = self.params[key]
        if not isinstance(v, list | tuple) or (length is not None and len(v) != length):
            need = f"a list of {length} numbers" if length else "a list of numbers"
            raise ConfigError(f"{self._name(key)} must be {need}, got {v!r}")
        return tuple(finite_param(f"{self._name(key)}[{i}]", c) for i, c in enumerate(v))

    def done(self) -> None:
        """Raise ConfigError naming any parameter that this kind does not know."""
        unknown = sorted(set(self.params) - self._read)
        if unknown:
            raise ConfigError(
                f"[controller]: unknown key(s) {unknown} for kind {self.kind!r}; "
                f"expected some of {sorted(self._read)}"
            )
