"""Raw materials and glue recipes of the glue mixing station (paper Fig. 1).

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, section 2, Fig. 1.

The mixed glue is made of five raw materials (Fig. 1: 1 curing agent, 2 waterproof agent,
3 curing buffer agent, 4 water, and the adhesive). A :class:`GlueRecipe` gives each one's share of
the glue mass in per cent; the shares are >= 0 and sum to 100 %. Every raw material has a *resin
solids* content (the adhesive, a UF resin, ≈ 65 %; the other four 0 % by default), so the resin
solids fraction of the mixed glue is

    s_glue = Σ_i (p_i / 100) · (rs_i / 100)                                        [-]

with p_i the recipe share [%] and rs_i the material's resin solids content [%].

Units: masses [kg], flows [kg/s], times [s], shares and contents in per cent of mass [%].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from gluedose._validation import nonnegative_param, positive_param
from gluedose.errors import ConfigError

#: The raw materials of Fig. 1 of [P], in the order used by every per-material array.
RAW_MATERIALS: tuple[str, ...] = (
    "adhesive",
    "curing_agent",
    "waterproof_agent",
    "curing_buffer_agent",
    "water",
)

#: Tolerance on the sum of a recipe's shares [percentage points].
RECIPE_SUM_TOLERANCE = 1e-6


def material_index(name: str) -> int:
    """Position of raw material ``name`` in :data:`RAW_MATERIALS`.

    Raises
    ------
    ConfigError
        If ``name`` is not one of the five raw materials.
    """
    try:
        return RAW_MATERIALS.index(name)
    except ValueError:
        raise ConfigError(
            f"unknown raw material {name!r}; expected one of {list(RAW_MATERIALS)}"
        ) from None


@dataclass(frozen=True, slots=True, kw_only=True)
class RawMaterial:
    """A raw material with its storage tank and its quantitative barrel (one per case).

    Parameters
    ----------
    name : str
        One of :data:`RAW_MATERIALS`.
    resin_solids_pct : float
        Resin solids content of the material [% of its mass], 0–100.
    tank_capacity : float
        Raw-material tank capacity [kg], > 0. One tank feeds the barrels of both cases.
    tank_initial : float
        Tank content at the start of the shift [kg], 0 ≤ tank_initial ≤ tank_capacity.
    tank_low : float
        Tank low-level switch [kg]: below it the station raises ``raw-material-low``.
    tank_empty : float
        Tank empty switch [kg], 0 ≤ tank_empty < tank_low: at or below it the throttle valves of
        this material are kept shut (no air into the barrels) and ``raw-material-empty`` is raised.
    fill_rate : float
        Flow through the open electronic throttle valve into a barrel [kg/s], > 0.
    barrel_capacity : float
        Capacity of the quantitative barrel [kg], > 0; above it the barrel overflows to waste.
    drain_time : float
        Time a full barrel takes to drain by gravity through its ball valve [s], > 0
        (Torricelli, see :attr:`discharge_coefficient`).
    """

    name: str
    resin_solids_pct: float = 0.0
    tank_capacity: float
    tank_initial: float
    tank_low: float
    tank_empty: float
    fill_rate: float
    barrel_capacity: float
    drain_time: float = 60.0

    def __post_init__(self) -> None:
        material_index(self.name)
        rs = nonnegative_param("resin_solids_pct", self.resin_solids_pct)
        if not rs <= 100.0:
            raise ConfigError(
                f"resin_solids_pct must be at most 100, got {self.resin_solids_pct!r}"
            )
        cap = positive_param("tank_capacity", self.tank_capacity)
        init = nonnegative_param("tank_initial", self.tank_initial)
        low = nonnegative_param("tank_low", self.tank_low)
        empty = nonnegative_param("tank_empty", self.tank_empty)
        positive_param("fill_rate", self.fill_rate)
        positive_param("barrel_capacity", self.barrel_capacity)
        positive_param("drain_time", self.drain_time)
        if not init <= cap:
            raise ConfigError(
                f"tank_initial ({init!r}) must not exceed tank_capacity ({cap!r})"
            )
        if not empty < low:
            raise ConfigError(f"tank_empty ({empty!r}) must be below tank_low ({low!r})")
        if not low <= cap:
            raise ConfigError(f"tank_low ({low!r}) must not exceed tank_capacity ({cap!r})")
        for f in fields(self):
            if f.name != "name":
                object.__setattr__(self, f.name, float(getattr(self, f.name)))

    @property
    def discharge_coefficient(self) -> float:
        """Gravity discharge coefficient c [kg^0.5/s] of q = c·√m (full barrel in drain_time).

        Torricelli: a barrel holding m [kg] drains at q = c·√m [kg/s], so
        √m(t) = √m0 − c·t/2 and a full barrel empties in T = 2√M/c; c = 2√M / drain_time.
        """
        return 2.0 * math.sqrt(self.barrel_capacity) / self.drain_time


#: Defaults of the five raw materials (a mid-size line; every value can be overridden).
MATERIAL_DEFAULTS: Mapping[str, Mapping[str, float]] = {
    "adhesive": {
        "resin_solids_pct": 65.0,
        "tank_capacity": 30000.0,
        "tank_initial": 20000.0,
        "tank_low": 3000.0,
        "tank_empty": 300.0,
        "fill_rate": 10.0,
        "barrel_capacity": 1300.0,
        "drain_time": 70.0,
    },
    "curing_agent": {
        "tank_capacity": 4000.0,
        "tank_initial": 2500.0,
        "tank_low": 150.0,
        "tank_empty": 20.0,
        "fill_rate": 2.0,
        "barrel_capacity": 150.0,
        "drain_time": 40.0,
    },
    "waterproof_agent": {
        "tank_capacity": 4000.0,
        "tank_initial": 2500.0,
        "tank_low": 200.0,
        "tank_empty": 20.0,
        "fill_rate": 2.0,
        "barrel_capacity": 150.0,
        "drain_time": 40.0,
    },
    "curing_buffer_agent": {
        "tank_capacity": 2000.0,
        "tank_initial": 1200.0,
        "tank_low": 100.0,
        "tank_empty": 10.0,
        "fill_rate": 1.0,
        "barrel_capacity": 60.0,
        "drain_time": 30.0,
    },
    "water": {
        "tank_capacity": 10000.0,
        "tank_initial": 8000.0,
        "tank_low": 500.0,
        "tank_empty": 50.0,
        "fill_rate": 4.0,
        "barrel_capacity": 300.0,
        "drain_time": 45.0,
    },
}


def default_material(name: str, **overrides: Any) -> RawMaterial:
    """The default :class:`RawMaterial` ``name`` with some fields replaced.

    Raises
    ------
    ConfigError
        If ``name`` is unknown or an override is invalid.
    """
    material_index(name)
    return RawMaterial(name=name, **{**MATERIAL_DEFAULTS[name], **overrides})


def default_materials() -> tuple[RawMaterial, ...]:
    """The five default raw materials in :data:`RAW_MATERIALS` order."""
    return tuple(default_material(n) for n in RAW_MATERIALS)


@dataclass(frozen=True, slots=True, kw_only=True)
class GlueRecipe:
    """Composition of the mixed glue: each raw material's share of the glue mass [%].

    Parameters
    ----------
    adhesive, curing_agent, waterproof_agent, curing_buffer_agent, water : float
        Shares [% of glue mass], each >= 0, summing to 100 % (within 1e-6).

    Examples
    --------
    >>> r = GlueRecipe(adhesive=82, curing_agent=8, waterproof_agent=5,
    ...                curing_buffer_agent=2, water=3)
    >>> round(r.resin_solids_fraction(default_materials()), 4)
    0.533
    """

    adhesive: float = 0.0
    curing_agent: float = 0.0
    waterproof_agent: float = 0.0
    curing_buffer_agent: float = 0.0
    water: float = 0.0

    def __post_init__(self) -> None:
        total = 0.0
        for name in RAW_MATERIALS:
            v = nonnegative_param(name, getattr(self, name))
            object.__setattr__(self, name, v)
            total += v
        if not abs(total - 100.0) <= RECIPE_SUM_TOLERANCE:
            shares = ", ".join(f"{n}={getattr(self, n):g}" for n in RAW_MATERIALS)
            raise ConfigError(f"recipe shares must sum to 100 %, got {total:g} % ({shares})")

    @classmethod
    def from_mapping(cls, shares: Mapping[str, Any]) -> GlueRecipe:
        """Build a recipe from ``{material: share_pct}``; unknown materials are errors.

        Raises
        ------
        ConfigError
            Naming an unknown raw material, a bad share or a sum other than 100 %.
        """
        unknown = sorted(set(shares) - set(RAW_MATERIALS))
        if unknown:
            raise ConfigError(
                f"unknown raw material(s) {unknown}; expected some of {list(RAW_MATERIALS)}"
            )
        return cls(**{k: v for k, v in shares.items()})

    def shares(self) -> tuple[float, ...]:
        """Shares as fractions of the glue mass [-], in :data:`RAW_MATERIALS` order."""
        return tuple(getattr(self, n) / 100.0 for n in RAW_MATERIALS)

    def as_dict(self) -> dict[str, float]:
        """Shares [%] by material name."""
        return {n: getattr(self, n) for n in RAW_MATERIALS}

    def resin_solids_fraction(self, materials: Sequence[RawMaterial]) -> float:
        """Resin solids fraction of the mixed glue s_glue [-] (module docstring).

        Parameters
        ----------
        materials : sequence of RawMaterial
            The five raw materials in :data:`RAW_MATERIALS` order.
        """
        return sum(
            p * m.resin_solids_pct / 100.0 for p, m in zip(self.shares(), materials, strict=True)
        )


def check_materials(materials: Sequence[RawMaterial]) -> tuple[RawMaterial, ...]:
    """Return ``materials`` as a tuple after checking it lists the five in canonical order."""
    names = tuple(m.name for m in materials)
    if names != RAW_MATERIALS:
        raise ConfigError(f"materials must be {list(RAW_MATERIALS)} in this order, got {names}")
    return tuple(materials)

