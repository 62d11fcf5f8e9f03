"""The historian: samples, events and audit of every run, kept for months.

A low layer of its own (it imports only the standard library, numpy and gluedose's errors,
tables and validation; the PostgreSQL driver lazily): the runtime writes through
:class:`Historian` (:func:`open_historian`), and ``gluedose history``, ``identify`` and
``steptest`` read through :class:`HistoryReader` (:func:`open_reader`). The store is chosen by
URL: ``sqlite:///PATH`` (the embedded default, or a bare path) or
``postgresql://user@host:port/db`` (several runtimes into one database, with a local
store-and-forward spool while the server is away).

Raw rows are kept for ``retain_raw`` (24 h), then compressed per signal with a stated
deviation (swinging door; deadband for piecewise-constant signals) plus 1 s aggregates computed
from the raw rows, both kept for ``retain`` (1 year). A store that refuses writes (full disk,
server away) never stops the loop: rows wait in a bounded buffer, overflow is counted, and
``health().failing`` is the runtime's alarm.
"""

from gluedose.historian._audit import GENESIS, AuditCheck, chain_hash, verify_audit
from gluedose.historian._compress import aggregate_seconds, compress, reconstruct
from gluedose.historian._config import (
    HistorianConfig,
    default_deviations,
    parse_historian,
)
from gluedose.historian._export import Export, Selection, export_csv, select
from gluedose.historian._open import open_historian, open_reader, open_store
from gluedose.historian._protocol import (
    RESOLUTIONS,
    Historian,
    HistorianHealth,
    HistoryReader,
    RunInfo,
    SampleChunk,
)
from gluedose.historian._schema import AUDIT_COLUMNS, EVENT_COLUMNS, SAMPLE_COLUMNS
from gluedose.historian._url import parse_url
from gluedose.historian._writer import Store, StoreError, Writer

__all__ = [
    "AUDIT_COLUMNS",
    "EVENT_COLUMNS",
    "GENESIS",
    "RESOLUTIONS",
    "SAMPLE_COLUMNS",
    "AuditCheck",
    "Export",
    "Historian",
    "HistorianConfig",
    "HistorianHealth",
    "HistoryReader",
    "RunInfo",
    "SampleChunk",
    "Selection",
    "Store",
    "StoreError",
    "Writer",
    "aggregate_seconds",
    "chain_hash",
    "compress",
    "default_deviations",
    "export_csv",
    "open_historian",
    "open_reader",
    "open_store",
    "parse_historian",
    "parse_url",
    "reconstruct",
    "select",
    "verify_audit",
]
