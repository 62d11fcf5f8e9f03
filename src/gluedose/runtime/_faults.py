"""Fault schedules of the twin (``--faults FILE``, TOML; the kinds the runtime reference lists).

::

    [[fault]]
    kind = "nan"          # nan | frozen | spike | offset | out-of-range | link-down | slow |
                          # pump-stuck
    start = 10.0          # plant time [s] (the twin's clock starts at the first command)
    duration = 2.0        # [s], > 0
    value = 0.05          # optional: spike/offset size, out-of-range PV, slow delay [s], stuck pump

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
============  ==========================================================  ================

Unknown keys, unknown kinds and bad numbers are :class:`~gluedose.errors.ConfigError` naming the
file, the entry, the key and the value.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gluedose._tables import TableReader
from gluedose.errors import ConfigError

FAULT_KINDS = ("nan", "frozen", "spike", "offset", "out-of-range", "link-down", "slow",
               "pump-stuck")
VALUE_DEFAULTS: dict[str, float | None] = {
    "nan": None, "frozen": None, "spike": 50.0, "offset": 1.0, "out-of-range": 1e4,
    "link-down": None, "slow": 0.05, "pump-stuck": None,
}
PV_FAULTS = ("nan", "frozen", "spike", "offset", "out-of-range")
LINK_FAULTS = ("link-down", "slow")
_KEYS = {"kind", "start", "duration", "value"}


@dataclass(frozen=True, slots=True)
class Fault:
    """One scheduled fault, active on [start, start + duration) of plant time."""

    kind: str
    start: float
    duration: float
    value: float | None = None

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
