"""The ``[historian]`` table of a runtime CONFIG: where, how long, how exact.

::

    [historian]
    url = "sqlite:///gluedose-run/history.sqlite"   # or "postgresql://user@host:5432/db"
    retain_raw = 86400        # [s] raw rows kept (default 24 h), then compressed
    retain = 31536000         # [s] compressed points and 1 s aggregates kept (default 1 year)
    buffer_rows = 100000      # rows held in memory while the store fails (overflow counted)
    plant = "plant"           # PostgreSQL: the identification of this runtime's rows
    line = "line"
    spool = "spool.sqlite"    # PostgreSQL: the local store-and-forward file

    [historian.deviation]     # compression deviation E per signal [signal unit]
    pv = 0.05                 # default 5 × the flowmeter noise (or 0.5 % of the PV span)
    pv_raw = 0.05
    cv = 0.5                  # default 1 % of the actuator span
    cv_applied = 0.5
    sp = 0.0                  # deadband: 0 keeps every change
    late_ms = 1.0             # deadband [ms]
    wall = 1.0                # [s] (the 1 s aggregates keep each second's first wall time)

The deviation rule: a sample of pure measurement noise (σ) leaves ``±5σ`` around the true value
with probability 6e-7, so with ``E = 5σ`` the swinging door closes on real movement of the
signal and not on its noise; every kept reconstruction stays within ``E`` of the raw sample
(:mod:`gluedose.historian._compress`). Without a known noise level the flowmeter's accuracy
class stands in: 0.5 % of the PV span.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from gluedose._tables import TableReader
from gluedose.errors import ConfigError

DAY = 86400.0
YEAR = 365.0 * DAY
#: How each signal is compressed: analog ones by swinging door, piecewise-constant by deadband.
METHOD = {"sp": "deadband", "pv": "swinging-door", "pv_raw": "swinging-door",
          "cv": "swinging-door", "cv_applied": "swinging-door", "late_ms": "deadband",
          "wall": "swinging-door", "mode": "deadband", "status": "deadband"}
#: Deviations when nothing is known about the signals.
FALLBACK_DEVIATION = {"sp": 0.0, "pv": 0.01, "pv_raw": 0.01, "cv": 0.01, "cv_applied": 0.01,
                      "late_ms": 1.0, "wall": 1.0}
#: Deviations that are 0 by definition (discrete signals are kept exactly).
EXACT = ("mode", "status")
_KEYS = {"url", "retain_raw", "retain", "buffer_rows", "plant", "line", "spool", "deviation"}


def default_deviations(pv_noise_std: float | None, pv_span: float,
                       cv_span: float) -> dict[str, float]:
    """The stated deviation of each signal from the flowmeter noise and the spans.

    Parameters
    ----------
    pv_noise_std : float or None
        Standard deviation of the PV's measurement noise [PV unit] (None or 0: unknown).
    pv_span : float
        Span of the PV [PV unit], > 0 (e.g. the largest setpoint).
    cv_span : float
        Span of the actuator command [CV unit], > 0 (u_max − u_min).

    Examples
    --------
    >>> d = default_deviations(0.01, 10.0, 50.0)
    >>> d["pv"], d["cv"], d["sp"]
    (0.05, 0.5, 0.0)
    """
    for name, v in (("pv_span", pv_span), ("cv_span", cv_span)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{name} must be a finite number > 0, got {v!r}")
    pv = 5.0 * pv_noise_std if pv_noise_std and pv_noise_std > 0 else 0.005 * pv_span
    cv = 0.01 * cv_span
    return {"sp": 0.0, "pv": pv, "pv_raw": pv, "cv": cv, "cv_applied": cv, "late_ms": 1.0,
            "wall": 1.0}


@dataclass(frozen=True, slots=True, kw_only=True)
class HistorianConfig:
    """Where the historian writes, how long it keeps what, and how exactly.

    Parameters
    ----------
    url : str or None
        ``sqlite:///PATH``, ``postgresql://user@host:port/db`` or a bare path (SQLite); None:
        the runtime's default ``DIR/history.sqlite``.
    retain_raw : float
        Raw rows kept [s] (default 24 h); older ones are compressed and aggregated.
    retain : float
        Compressed points and 1 s aggregates kept [s] (default 1 year), >= ``retain_raw``.
    buffer_rows : int
        Rows held in memory while the store does not accept them (>= 1); beyond, rows are
        dropped and counted (health ``overflowed``, and an event once the store is back).
    deviations : mapping of str to float
        Compression deviation E per signal [signal unit] (missing ones: the fallback values).
    plant, line : str
        Identification of this runtime's rows in a PostgreSQL database shared by several.
    spool : str or None
        PostgreSQL: the local SQLite file rows go to while the server is away (None: beside
        the run's output, ``DIR/historian-spool.sqlite``).
    """

    url: str | None = None
    retain_raw: float = DAY
    retain: float = YEAR
    buffer_rows: int = 100_000
    deviations: Mapping[str, float] = field(default_factory=dict)
    plant: str = "plant"
    line: str = "line"
    spool: str | None = None

    def __post_init__(self) -> None:
        for name in ("retain_raw", "retain"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"[historian] {name} must be a finite number >= 0 [s], got "
                                  f"{v!r}")
        if self.retain < self.retain_raw:
            raise ConfigError(f"[historian] retain ({self.retain:g} s) must be >= retain_raw "
                              f"({self.retain_raw:g} s)")
        if isinstance(self.buffer_rows, bool) or not isinstance(self.buffer_rows, int) or \
                self.buffer_rows < 1:
            raise ConfigError(f"[historian] buffer_rows must be an integer >= 1, got "
                              f"{self.buffer_rows!r}")
        for sig, e in self.deviations.items():
            if sig not in FALLBACK_DEVIATION:
                raise ConfigError(f"[historian.deviation] {sig!r}: not a compressed signal; "
                                  f"one of {sorted(FALLBACK_DEVIATION)}")
            if isinstance(e, bool) or not isinstance(e, int | float) or not \
                    (math.isfinite(e) and e >= 0):
                raise ConfigError(f"[historian.deviation] {sig} must be a finite number >= 0, "
                                  f"got {e!r}")
        for name in ("plant", "line"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v.strip():
                raise ConfigError(f"[historian] {name} must be a non-empty string, got {v!r}")

    def deviation(self, signal: str) -> float:
        """The deviation E of ``signal`` (0 for the discrete ones)."""
        if signal in EXACT:
            return 0.0
        return float(self.deviations.get(signal, FALLBACK_DEVIATION[signal]))

    def with_defaults(self, defaults: Mapping[str, float]) -> HistorianConfig:
        """The same config with ``defaults`` for the deviations it does not set."""
        merged = {**defaults, **self.deviations}
        return HistorianConfig(url=self.url, retain_raw=self.retain_raw, retain=self.retain,
                               buffer_rows=self.buffer_rows, deviations=merged,
                               plant=self.plant, line=self.line, spool=self.spool)


def parse_historian(table: TableReader, base: Path | None = None) -> HistorianConfig:
    """Read a ``[historian]`` table (unknown keys and bad values: ConfigError naming them).

    Parameters
    ----------
    table : TableReader
        The ``[historian]`` table (empty when the file has none).
    base : Path, optional
        Folder relative SQLite paths and the spool are relative to (the CONFIG's folder).
    """
    url = table.string("url")
    if url is not None:
        from gluedose.historian._url import parse_url

        kind, target = parse_url(url, where=table.name("url"))
        if kind == "sqlite" and base is not None and not Path(target).is_absolute():
            url = str(base / target)
    dev_table = table.table("deviation")
    deviations = {key: float(dev_table.nonnegative(key)) for key in FALLBACK_DEVIATION
                  if dev_table.has(key)}
    dev_table.done(tuple(FALLBACK_DEVIATION))
    spool = table.string("spool")
    if spool is not None and base is not None and not Path(spool).is_absolute():
        spool = str(base / spool)
    retain_raw = table.nonnegative("retain_raw", DAY)
    cfg = table.build(HistorianConfig, url=url, retain_raw=float(retain_raw),
                      retain=float(table.nonnegative("retain", max(YEAR, retain_raw))),
                      buffer_rows=table.integer("buffer_rows", 100_000, minimum=1),
                      deviations=deviations, plant=table.string("plant"),
                      line=table.string("line"), spool=spool)
    table.done(tuple(sorted(_KEYS)))
    return cfg
