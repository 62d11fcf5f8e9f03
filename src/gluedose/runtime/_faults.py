"""Fault schedules of the twin (``--faults FILE``, TOML; the kinds the runtime reference lists).

::

    [[fault]]
    kind = "nan"          # nan | frozen | spike | offset | out-of-range | link-down | slow |
                          # pump-stuck | wear
    start = 10.0          # plant time [s] (the twin's clock starts at the first command)
    duration = 2.0        # [s], > 0 (optional for wear: it drifts from start on)
    value = 0.05          # optional: spike/offset size, out-of-range PV, slow delay [s], stuck pump

    [[fault]]             # a wearing pump: the plant's gain and dead time drift from start on
    kind = "wear"
    start = 600.0
    gain_per_hour = -0.02       # relative change of the gain per hour of plant time
    dead_time_per_hour = 0.2    # [s] added to the dead time per hour of plant time

============  ==========================================================  ================
kind          what the twin does while active                             ``value`` default
============  ==========================================================  ================
nan           the flowmeter reads NaN                                     —
frozen        the flowmeter repeats its reading of the fault's start      —
spike         the flowmeter reads true + noise + value                    50.0
offset        the flowmeter reads true + noise + value                    1.0
out-of-range  the flowmeter reads value                                   1e4
link-down     the twin's ports refuse connections; open ones are dropped  —
slow          every reply is delayed by value seconds                     0.05
pump-stuck    pump commands are ignored; the pump stays at value, or at   the pump's value
              its value at the fault's start                              at the start
wear          the pump's gain is (1 + gain_per_hour·h)·G (at least 0) and —
              the dead time θ + dead_time_per_hour·h (at least 0), with
              h the hours since start (until start + duration, then held)
============  ==========================================================  ================

Unknown keys, unknown kinds and bad numbers are :class:`~gluedose.errors.ConfigError` naming the
file, the entry, the key and the value.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gluedose._tables import TableReader
from gluedose.errors import ConfigError

FAULT_KINDS = ("nan", "frozen", "spike", "offset", "out-of-range", "link-down", "slow",
               "pump-stuck", "wear")
VALUE_DEFAULTS: dict[str, float | None] = {
    "nan": None, "frozen": None, "spike": 50.0, "offset": 1.0, "out-of-range": 1e4,
    "link-down": None, "slow": 0.05, "pump-stuck": None, "wear": None,
}
PV_FAULTS = ("nan", "frozen", "spike", "offset", "out-of-range")
LINK_FAULTS = ("link-down", "slow")
_KEYS = {"kind", "start", "duration", "value"}
_WEAR_KEYS = {"kind", "start", "duration", "gain_per_hour", "dead_time_per_hour"}


@dataclass(frozen=True, slots=True)
class Fault:
    """One scheduled fault, active on [start, start + duration) of plant time."""

    kind: str
    start: float
    duration: float
    value: float | None = None
    gain_per_hour: float = 0.0  # wear: relative [1/h]
    dead_time_per_hour: float = 0.0  # wear: [s/h]

    @property
    def end(self) -> float:
        """End of the fault [s]."""
        return self.start + self.duration

    def active(self, t: float) -> bool:
        """Whether the fault acts at plant time ``t`` [s]."""
        return self.start <= t < self.end


@dataclass(frozen=True, slots=True)
class FaultSchedule:
    """The faults of a run, in file order."""

    faults: tuple[Fault, ...] = ()
    source: str = ""

    def active(self, kind: str, t: float) -> tuple[int, Fault] | None:
        """The first fault of ``kind`` active at ``t`` (with its index), or None."""
        for i, f in enumerate(self.faults):
            if f.kind == kind and f.active(t):
                return i, f
        return None

    def wear(self, t: float) -> tuple[float, float]:
        """(gain factor, added dead time [s]) of the wear faults at plant time ``t`` [s]."""
        gain, dead = 1.0, 0.0
        for f in self.faults:
            if f.kind == "wear" and t >= f.start:
                hours = (min(t, f.end) - f.start) / 3600.0
                gain *= 1.0 + f.gain_per_hour * hours
                dead += f.dead_time_per_hour * hours
        return max(gain, 0.0), dead

    @property
    def has_wear(self) -> bool:
        """Whether a fault wears the pump (the twin's gain and dead time drift)."""
        return any(f.kind == "wear" for f in self.faults)

    @property
    def has_link_faults(self) -> bool:
        """Whether a fault needs the twin's link gate (link-down, slow)."""
        return any(f.kind in LINK_FAULTS for f in self.faults)


def parse_faults(doc: Any, source: str = "<faults>") -> FaultSchedule:
    """Validate a parsed fault document (``{"fault": [...]}``)."""
    top = TableReader(doc, source)
    faults = []
    for t in top.tables("fault"):
        t.required("kind")
        kind = t.choice("kind", "", FAULT_KINDS)
        if kind == "wear":
            faults.append(_wear(t))
            continue
        start = t.nonnegative("start")
        duration = t.positive("duration")
        value = VALUE_DEFAULTS[kind]
        if t.has("value"):
            if kind in ("nan", "frozen", "link-down"):
                raise ConfigError(f"{t.name('value')}: kind {kind!r} takes no value, got "
                                  f"{t.raw('value')!r}")
            value = t.number("value")
            if kind == "slow" and not value > 0:
                raise ConfigError(f"{t.name('value')} (delay [s]) must be > 0, got {value!r}")
        t.done(tuple(sorted(_KEYS)))  # unknown keys first: a misspelt key is also a missing one
        t.required("start", "duration")
        faults.append(Fault(kind, float(start), float(duration), value))
    top.done(("fault",))
    return FaultSchedule(tuple(faults), source)


def _wear(t: TableReader) -> Fault:
    """A ``wear`` entry: start, optional duration, the two drift rates (at least one)."""
    start = t.nonnegative("start")
    duration = t.positive("duration", math.inf)
    gain = t.number("gain_per_hour")
    dead = t.number("dead_time_per_hour")
    t.done(tuple(sorted(_WEAR_KEYS)))
    t.required("start")
    if gain is None and dead is None:
        raise ConfigError(f"{t.where()}: kind 'wear' needs gain_per_hour (relative per hour) "
                          "or dead_time_per_hour [s per hour]")
    return Fault("wear", float(start), float(duration), None, float(gain or 0.0),
                 float(dead or 0.0))


def load_faults(path: str | Path) -> FaultSchedule:
    """Read and validate a fault file; ConfigError naming the file on any problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--faults {str(path)!r}: cannot read: {exc}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    return parse_faults(doc, str(path))
