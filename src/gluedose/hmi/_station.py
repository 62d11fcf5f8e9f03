"""What the HMI's mixing-station mimic shows (paper Fig. 1), and the recipe editor's checks.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, section 2, Fig. 1.

The station of [P] Fig. 1: five raw-material tanks shared by the cases; per glue case (one per
layer, ``surface`` and ``core``) five quantitative barrels, each filled through an electronic
throttle valve up to its level detector and emptied through a ball valve into the case (or to
waste after a fault), an agitator, and the case's level. The batch sequencer's step and how long
it may last are shown per case. :class:`StationView` is the snapshot the runtime hands the HMI
(a :class:`StationSource`); it holds plain values only, so the mimic is drawn the same from the
line on the runtime, from a simulation or from a test's fake.

Recipes are the line's :class:`gluedose.line.GlueRecipe` (shares of the glue mass [%], summing to
100 %). The editor validates a proposal with that class — the one rule — and shows the change
(:func:`recipe_diff`) before the engineer applies it as the write ``Station/Recipe/<layer>``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

from gluedose.errors import ConfigError
from gluedose.line._recipe import RAW_MATERIALS, GlueRecipe

#: Sequencer steps as the mimic names them (gluedose.line's ``Step`` names, lower case).
STEPS = ("idle", "fill", "hold", "discharge", "agitate", "fault")


@dataclass(frozen=True, slots=True)
class TankView:
    """One raw-material tank [kg]."""

    material: str
    mass: float
    capacity: float
    low: float
    empty: float


@dataclass(frozen=True, slots=True)
class BarrelView:
    """One quantitative barrel of a case and its valves.

    ``setpoint``: the batch's set quantity [kg] (the level detector's position); ``full``: the
    level detector has tripped; ``empty``: the barrel-empty switch; ``fill_time`` and
    ``fill_timeout``: open-valve fill time so far and its limit [s].
    """

    material: str
    mass: float
    setpoint: float
    capacity: float
    full: bool
    empty: bool
    throttle_open: bool
    ball_open: bool
    waste_open: bool
    fill_time: float = 0.0
    fill_timeout: float = 0.0


@dataclass(frozen=True, slots=True)
class CaseView:
    """One glue case (one layer) with its barrels and its sequencer.

    Levels [kg]; ``step`` one of :data:`STEPS`; ``t_step`` time in the step so far and
    ``step_timeout`` its limit [s] (None: the step has none, e.g. ``idle``); ``recipe`` the
    layer's running recipe (material → share [%]).
    """

    layer: str
    level: float
    capacity: float
    low_low: float
    low: float
    high: float
    step: str
    t_step: float
    step_timeout: float | None
    agitator: bool
    batches_completed: int
    barrels: tuple[BarrelView, ...]
    recipe: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class StationView:
    """The mixing station after its last step (``t``: station time [s])."""

    t: float
    tanks: tuple[TankView, ...]
    cases: tuple[CaseView, ...]

    def as_json(self) -> dict[str, Any]:
        """Plain JSON (non-finite numbers become null)."""
        return _clean(asdict(self))  # type: ignore[no-any-return]


def _clean(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    return v


class StationSource(Protocol):
    """Where the HMI gets the station from (thread-safe; None: no station in this runtime)."""

    def station_view(self) -> StationView | None:
        """The station after its last step."""


def parse_recipe(shares: Any, where: str = "recipe") -> GlueRecipe:
    """A proposed recipe (material → share [%]) validated by :class:`GlueRecipe`.

    Raises
    ------
    ConfigError
        One line naming the bad key or value (unknown material, not a number, sum ≠ 100 %).
    """
    if not isinstance(shares, Mapping):
        raise ConfigError(f"{where}: expected a table of material = share [%], got "
                          f"{type(shares).__name__}")
    for k, v in shares.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"{where}: {k} must be a number [%], got {v!r}")
    try:
        return GlueRecipe.from_mapping(shares)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def recipe_diff(old: Mapping[str, float], new: GlueRecipe) -> list[dict[str, Any]]:
    """The shares that change, material by material ([%], in Fig. 1's material order).

    Examples
    --------
    >>> r = GlueRecipe(adhesive=80, curing_agent=10, water=10)
    >>> [d["material"] for d in recipe_diff({"adhesive": 80, "curing_agent": 8, "water": 12}, r)]
    ['curing_agent', 'water']
    """
    out = []
    shares = new.as_dict()
    for m in RAW_MATERIALS:
        before = old.get(m, 0.0)
        if not math.isclose(before, shares[m], rel_tol=0.0, abs_tol=1e-9):
            out.append({"material": m, "old": before, "new": shares[m]})
    return out
