"""Retention: raw rows older than ``retain_raw`` become one archive row per loop and unit.

A unit is at most :data:`UNIT_SECONDS` of one loop's raw rows, cut at a whole second of ``t``.
From its raw rows, in one pass and before anything is deleted:

* the 1 s aggregates of every analog signal (count, min, max, mean, last; the OR of the status
  words; the last mode) — :func:`gluedose.historian._compress.aggregate_seconds`;
* every signal compressed on its own, against the sample index k (so no regular ``t`` is
  assumed): ``sp``, ``late_ms``, ``mode`` and ``status`` by deadband (``mode``/``status``
  exactly), ``pv``, ``pv_raw``, ``cv``, ``cv_applied``, ``t`` and ``wall`` by swinging door,
  each with its stated deviation (``t`` with 1 ns: it is linear in k).

The archive row (``archive`` table) keeps both as zlib-packed arrays — aggregates as float32 (7
significant digits, far below any flowmeter's accuracy), kept points as float64 (the exact raw
values) — plus the ranges of k present (a gap stays a gap). The raw rows are deleted in the
same transaction. Archive rows older than ``retain`` are deleted, oldest first; so are events.
Audit rows are never deleted (the chain must stay whole).
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gluedose.historian._compress import (
    AGG_STATS,
    aggregate_seconds,
    compress,
    reconstruct,
    second_of,
)
from gluedose.historian._config import METHOD, HistorianConfig
from gluedose.historian._schema import SAMPLE_COLUMNS

#: Seconds of t in one archive unit (one minute: 6000 rows at 10 ms).
UNIT_SECONDS = 60
#: Signals kept compressed, in the archive's order (``k`` is the axis).
POINT_SIGNALS = ("t", "wall", "sp", "pv", "pv_raw", "cv", "cv_applied", "mode", "status",
                 "late_ms")
#: Signals aggregated per second.
AGG_SIGNALS = ("sp", "pv", "pv_raw", "cv", "cv_applied", "late_ms")
AGG_COLUMNS = ("run", "loop", "t", "n", *(f"{s}_{a}" for s in AGG_SIGNALS for a in AGG_STATS),
               "status", "mode", "wall")
_T_DEVIATION = 1e-9  # [s]: t = k·period is linear in k; the door keeps its ends
_I = {c: i for i, c in enumerate(SAMPLE_COLUMNS)}


def pack(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> bytes:
    """Arrays and a JSON header in one zlib blob (names and dtypes come from the reader's
    layout, :func:`_layout`: only the sizes are stored)."""
    header = {"m": meta, "n": [int(a.size) for a in arrays.values()]}
    body = b"".join(np.ascontiguousarray(a).tobytes() for a in arrays.values())
    return zlib.compress(json.dumps(header, separators=(",", ":")).encode("utf-8") + b"\0"
                         + body, 6)


def unpack(blob: bytes) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The inverse of :func:`pack`."""
    raw = zlib.decompress(blob)
    cut = raw.index(b"\0")
    header = json.loads(raw[:cut].decode("utf-8"))
    meta = header["m"]
    out: dict[str, np.ndarray] = {}
    pos = cut + 1
    for (name, dtype), size in zip(_layout(meta), header["n"], strict=True):
        dt = np.dtype(dtype)
        out[name] = np.frombuffer(raw, dtype=dt, count=size, offset=pos).copy()
        pos += dt.itemsize * size
    return meta, out


#: The aggregate blob's arrays after its fixed ones (float32 each).
_AGG_FIXED = (("s", "<u4"), ("n", "<u4"), ("status", "<u4"), ("mode", "u1"), ("wall", "<f8"))


def _layout(meta: dict[str, Any]) -> list[tuple[str, str]]:
    """Names and dtypes of a blob's arrays, in order (from its kind and its signals)."""
    if meta.get("kind") == "agg":
        return [*_AGG_FIXED, *((f"{s}_{a}", "<f4") for s in AGG_SIGNALS for a in AGG_STATS)]
    out = []
    for name, _method, _dev in meta["signals"]:
        out += [(f"{name}.k", "<u4"), (f"{name}.v", "<f8")]
    return [*out, ("ranges", "<u4")]


@dataclass(frozen=True, slots=True)
class ArchiveUnit:
    """One archive row (before its run, loop and key columns)."""

    k0: int
    k1: int
    t0: float
    t1: float
    wall0: float
    wall1: float
    points: int
    seconds: int
    data: bytes
    agg: bytes


def _col(rows: Sequence[Sequence[Any]], name: str) -> np.ndarray:
    i = _I[name]
    return np.array([np.nan if r[i] is None else r[i] for r in rows], dtype=np.float64)


def archive_unit(rows: Sequence[Sequence[Any]], config: HistorianConfig) -> ArchiveUnit:
    """Aggregate and compress the raw rows of one loop (``samples`` columns, k increasing).

    Examples
    --------
    >>> rows = [(1, "flow", k, k * 0.1, 1e9 + k * 0.1, 5.0, 1.0 + 0.01 * k, 1.0 + 0.01 * k,
    ...          2.0, 2.0, "auto", 0, 0.0) for k in range(30)]
    >>> u = archive_unit(rows, HistorianConfig(deviations={"pv": 0.001}))
    >>> u.k0, u.k1, u.seconds
    (0, 29, 3)
    >>> decode_points(u.data).rows(1, "flow")[-1][6] == rows[-1][6]
    True
    """
    k = np.array([r[_I["k"]] for r in rows], dtype=np.int64)
    kk = (k - k[0]).astype(np.float64)
    modes = sorted({str(r[_I["mode"]]) for r in rows})
    code = {m: i for i, m in enumerate(modes)}
    mode = np.array([code[str(r[_I["mode"]])] for r in rows], dtype=np.int64)
    status = np.array([int(r[_I["status"]] or 0) for r in rows], dtype=np.int64)
    cols = {name: _col(rows, name) for name in ("t", "wall", *AGG_SIGNALS)}
    arrays: dict[str, np.ndarray] = {}
    signals: list[list[Any]] = []
    points = 0
    for name in POINT_SIGNALS:
        if name == "mode":
            x = mode.astype(np.float64)
        elif name == "status":
            x = status.astype(np.float64)
        else:
            x = cols[name]
        dev = _T_DEVIATION if name == "t" else config.deviation(name)
        method = METHOD.get(name, "swinging-door")
        idx = compress(kk, x, dev, method)
        arrays[f"{name}.k"] = (k[idx] - k[0]).astype("<u4")
        arrays[f"{name}.v"] = x[idx].astype("<f8")
        signals.append([name, method, dev])
        points += int(idx.size)
    gaps = np.flatnonzero(np.diff(k) != 1)
    starts = np.concatenate(([0], gaps + 1))
    ends = np.concatenate((gaps, [k.size - 1]))
    arrays["ranges"] = np.column_stack((k[starts] - k[0], k[ends] - k[0])).astype(
        "<u4").ravel()
    data = pack(arrays, {"k0": int(k[0]), "signals": signals, "modes": modes})
    ag = aggregate_seconds(cols["t"], {s: cols[s] for s in AGG_SIGNALS}, status, mode,
                           cols["wall"])
    fixed = {"s": ag.s - ag.s[0], "n": ag.n, "status": ag.status, "mode": ag.mode,
             "wall": ag.wall}
    agg_arrays = {name: fixed[name].astype(dt) for name, dt in _AGG_FIXED}
    for name in (f"{s}_{a}" for s in AGG_SIGNALS for a in AGG_STATS):
        agg_arrays[name] = ag.stats[name].astype("<f4")
    agg = pack(agg_arrays, {"kind": "agg", "s0": int(ag.s[0]), "modes": modes})
    wall = cols["wall"]
    finite_wall = wall[np.isfinite(wall)]
    return ArchiveUnit(k0=int(k[0]), k1=int(k[-1]), t0=float(cols["t"][0]),
                       t1=float(cols["t"][-1]),
                       wall0=float(finite_wall[0]) if finite_wall.size else 0.0,
                       wall1=float(finite_wall[-1]) if finite_wall.size else 0.0,
                       points=points, seconds=int(ag.s.size), data=data, agg=agg)


@dataclass(frozen=True, slots=True, eq=False)
class DecodedPoints:
    """The compressed signals of one archive unit."""

    k0: int
    points: dict[str, tuple[np.ndarray, np.ndarray, str]]  # name: (k offsets, values, method)
    deviations: dict[str, float]
    ranges: np.ndarray  # (n, 2) k offsets present, inclusive
    modes: list[str]

    def kept_k(self) -> np.ndarray:
        """Every k offset where some signal has an archived point."""
        return np.unique(np.concatenate([p[0] for p in self.points.values()]))

    def present(self, kq: np.ndarray) -> np.ndarray:
        """Which k offsets had a raw row (gaps stay gaps)."""
        ok = np.zeros(kq.shape, dtype=bool)
        for a, b in self.ranges:
            ok |= (kq >= a) & (kq <= b)
        return ok

    def values(self, name: str, kq: np.ndarray) -> np.ndarray:
        """Signal ``name`` reconstructed at k offsets ``kq``."""
        kk, v, method = self.points[name]
        return reconstruct(kk.astype(np.float64), v, kq.astype(np.float64), method)

    def rows(self, run: int, loop: str, *, regular: bool = False,
             t_from: float | None = None, t_to: float | None = None) -> list[tuple[Any, ...]]:
        """Rows in the ``samples`` columns: at the archived points, or at every k present."""
        if regular:
            kq = np.concatenate([np.arange(a, b + 1) for a, b in self.ranges])
        else:
            kq = self.kept_k()
            kq = kq[self.present(kq)]
        vals = {name: self.values(name, kq) for name in POINT_SIGNALS}
        sel = np.ones(kq.shape, dtype=bool)
        if t_from is not None:
            sel &= vals["t"] >= t_from
        if t_to is not None:
            sel &= vals["t"] <= t_to
        ks = (kq[sel] + self.k0).tolist()
        cols = [_nullable(vals[c][sel]) for c in ("t", "wall", "sp", "pv", "pv_raw", "cv",
                                                  "cv_applied")]
        names = [*self.modes, None]
        mc = vals["mode"][sel]
        mode = [names[i] for i in np.where(np.isfinite(mc), mc, len(self.modes)).astype(
            np.int64).tolist()]
        st = vals["status"][sel]
        status = np.where(np.isfinite(st), st, 0).astype(np.int64).tolist()
        late = _nullable(vals["late_ms"][sel])
        n = len(ks)
        return list(zip([run] * n, [loop] * n, ks, *cols, mode, status, late, strict=True))


def _nullable(x: np.ndarray) -> list[float | None]:
    """Floats with NaN as None (SQL NULL)."""
    out: list[float | None] = x.tolist()
    if not np.isfinite(x).all():
        out = [v if v == v else None for v in out]
    return out


def _val(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def decode_points(blob: bytes) -> DecodedPoints:
    """The kept points of an archive row's ``data``."""
    meta, arrays = unpack(blob)
    points: dict[str, tuple[np.ndarray, np.ndarray, str]] = {}
    devs: dict[str, float] = {}
    for name, method, dev in meta["signals"]:
        points[name] = (arrays[f"{name}.k"].astype(np.int64), arrays[f"{name}.v"], method)
        devs[name] = float(dev)
    ranges = arrays["ranges"].astype(np.int64).reshape(-1, 2)
    return DecodedPoints(int(meta["k0"]), points, devs, ranges, list(meta["modes"]))


def decode_aggregates(blob: bytes, run: int, loop: str, t_from: float | None = None,
                      t_to: float | None = None) -> list[tuple[Any, ...]]:
    """The 1 s aggregate rows (:data:`AGG_COLUMNS`) of an archive row's ``agg``."""
    meta, a = unpack(blob)
    s = a["s"].astype(np.int64) + int(meta["s0"])
    modes = list(meta["modes"])
    sel = np.ones(s.shape, dtype=bool)
    if t_from is not None:
        sel &= s + 1 > t_from
    if t_to is not None:
        sel &= s <= t_to
    idx = np.flatnonzero(sel)
    stats = [_nullable(a[f"{sig}_{st}"][idx].astype(np.float64)) for sig in AGG_SIGNALS
             for st in AGG_STATS]
    n = idx.size
    mode = [modes[i] for i in a["mode"][idx].tolist()]
    return list(zip([run] * n, [loop] * n, s[idx].astype(np.float64).tolist(),
                    a["n"][idx].astype(np.int64).tolist(), *stats,
                    a["status"][idx].astype(np.int64).tolist(), mode,
                    a["wall"][idx].tolist(), strict=True))


def aggregate_rows(rows: Sequence[Sequence[Any]], run: int, loop: str) -> list[tuple[Any, ...]]:
    """1 s aggregate rows (:data:`AGG_COLUMNS`) computed from raw ``samples`` rows."""
    if not rows:
        return []
    modes = [str(r[_I["mode"]]) for r in rows]
    names = sorted(set(modes))
    code = {m: i for i, m in enumerate(names)}
    ag = aggregate_seconds(_col(rows, "t"), {sig: _col(rows, sig) for sig in AGG_SIGNALS},
                           np.array([int(r[_I["status"]] or 0) for r in rows], dtype=np.int64),
                           np.array([code[m] for m in modes], dtype=np.int64), _col(rows, "wall"))
    stats = [_nullable(ag.stats[f"{sig}_{st}"]) for sig in AGG_SIGNALS for st in AGG_STATS]
    n = ag.s.size
    return list(zip([run] * n, [loop] * n, ag.s.astype(np.float64).tolist(), ag.n.tolist(),
                    *stats, ag.status.tolist(), [names[i] for i in ag.mode.tolist()],
                    ag.wall.tolist(), strict=True))


def cut_at_second(rows: Sequence[Sequence[Any]]) -> int:
    """How many leading rows form whole seconds of t (all of them if one second only)."""
    if not rows:
        return 0
    sec = second_of(np.array([rows[0][_I["t"]], rows[-1][_I["t"]]]))
    if sec[0] == sec[1]:
        return len(rows)
    last = int(sec[1])
    n = len(rows)
    while n > 0 and int(second_of(np.array([rows[n - 1][_I["t"]]]))[0]) == last:
        n -= 1
    return n
