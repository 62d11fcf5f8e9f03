"""Historian size and read time: raw rows, a year after retention, one hour out of a year.

    python benchmarks/historian_size.py --out gluedose-soak [--source history.sqlite]

1. **Raw**: an hour of a real lockstep run at 10 ms (``--source``, else one is run): file bytes
   per row against the row's SQLite record size (what the row itself takes: header and values,
   as SQLite encodes them) — the target is ≤ 1.2 ×; a day is 8.64 M such rows.
2. **Retention**: the hour compressed and aggregated by the store's own retention (clock moved
   past ``retain_raw``), with the deviations of the plant-scale-noise flowmeter (σ = 0.01:
   ``E = 5σ = 0.05`` for pv and pv_raw, 1 % of the 50-unit actuator span for cv and
   cv_applied, the setpoint, mode and status exact); every raw sample is compared with its
   reconstruction (max error per signal, against its deviation).
3. **A year**: a database of one loop running for a year — 8 760 archived hours (the measured
   hour, each copy shifted in k, t and wall) plus the last 24 h raw — built for real in SQLite
   and in PostgreSQL, its size measured; then ``gluedose history`` of one archived hour and of
   one raw hour (CSV) and of an hour at ``--resolution 1s``, timed as a user runs it (a new
   process), for both stores.

Writes OUT/size.json.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "historian"))

from gluedose.historian import HistorianConfig, default_deviations, open_reader
from gluedose.historian._retention import pack, unpack
from gluedose.historian._schema import SAMPLE_COLUMNS
from gluedose.historian._sqlite import open_sqlite_store

HOUR_ROWS = 360_000
YEAR_HOURS = 8760
GLUEDOSE = str(Path(sys.executable).parent / "gluedose")


def serial_size(v: object) -> tuple[int, int]:
    """(header bytes, body bytes) of one value in SQLite's record format."""
    if v is None:
        return 1, 0
    if isinstance(v, float) and v.is_integer() and abs(v) < 2**47:
        v = int(v)  # a REAL with no fraction is stored as an integer
    if isinstance(v, int):
        if v in (0, 1):
            return 1, 0
        for n in (1, 2, 3, 4, 6, 8):
            if -(1 << (8 * n - 1)) <= v < (1 << (8 * n - 1)):
                return 1, n
    if isinstance(v, float):
        return 1, 8
    b = len(str(v).encode())
    return (1 if 2 * b + 13 < 128 else 2), b


def record_bytes(rows: list[tuple]) -> float:
    """Mean SQLite record size of the rows [B] (header-size varint, types, values)."""
    total = 0
    for r in rows:
        h = b = 0
        for v in r:
            hh, bb = serial_size(v)
            h += hh
            b += bb
        total += 1 + h + b
    return total / len(rows)


def table_bytes(path: Path, prefix: str) -> int:
    """Bytes of the pages of a table and its indexes (SQLite's dbstat)."""
    db = sqlite3.connect(path)
    try:
        row = db.execute("SELECT sum(pgsize) FROM dbstat WHERE name = ? OR name LIKE ?",
                         (prefix, f"sqlite_autoindex_{prefix}%")).fetchone()
    finally:
        db.close()
    return int(row[0] or 0)


def ensure_source(out: Path, source: str | None) -> Path:
    if source:
        return Path(source)
    d = out / "size-1h"
    if not (d / "history.sqlite").exists():
        subprocess.run([GLUEDOSE, "run", "plant-scale-noise", "--clock", "lockstep", "--period",
                        "0.01", "--duration", "3600", "--out", str(d)], check=True)
    return d / "history.sqlite"


def config() -> HistorianConfig:
    return HistorianConfig(retain_raw=86400.0, retain=366 * 86400.0,
                           deviations=default_deviations(0.01, 10.0, 50.0))


def archive_hour(src: Path, work: Path) -> tuple[Path, dict]:
    """Copy the hour and let the store's retention archive all of it."""
    dst = work / "archived.sqlite"
    shutil.copy(src, dst)
    store = open_sqlite_store(dst, config())
    last = store.d.one("SELECT max(wall) FROM samples")
    now = float(last[0]) + 2 * 86400.0 if last and last[0] else 0.0  # past retain_raw only
    t0 = time.monotonic()
    units = 0
    while store.maintain(now, active_run=-1):
        units += 1
    el = time.monotonic() - t0
    store.d.conn.execute("VACUUM")
    store.close()
    return dst, {"units": units, "seconds": el}


def deviation_check(src: Path, archived: Path) -> dict:
    raw = sqlite3.connect(src)
    rows = raw.execute(f"SELECT {', '.join(SAMPLE_COLUMNS)} FROM samples ORDER BY k").fetchall()
    reader = open_reader(archived)
    got = [r for c in reader.samples(1, "flow", regular=True) for r in c.rows]
    reader.close()
    cfg = config()
    out = {"rows": len(rows), "reconstructed": len(got)}
    for name in ("sp", "pv", "pv_raw", "cv", "cv_applied", "late_ms", "wall"):
        j = SAMPLE_COLUMNS.index(name)
        a = np.array([np.nan if r[j] is None else r[j] for r in rows], float)
        b = np.array([np.nan if r[j] is None else r[j] for r in got], float)
        ok = np.isfinite(a)
        out[name] = {"deviation": cfg.deviation(name),
                     "max_error": float(np.max(np.abs(a[ok] - b[ok]))) if ok.any() else 0.0,
                     "null_kept": bool(np.array_equal(np.isnan(a), np.isnan(b)))}
    for name in ("mode", "status"):
        j = SAMPLE_COLUMNS.index(name)
        out[name] = {"exact": all(r[j] == g[j] for r, g in zip(rows, got, strict=True))}
    return out


def raw_rows(src: Path, hour: int):
    db = sqlite3.connect(src)
    dk, dt = hour * HOUR_ROWS, hour * 3600.0
    for r in db.execute(f"SELECT {', '.join(SAMPLE_COLUMNS)} FROM samples ORDER BY k"):
        yield (r[0], r[1], r[2] + dk, r[3] + dt, r[4] + dt, *r[5:])


def build_year_sqlite(src: Path, archived: Path, path: Path) -> float:
    if path.exists():
        path.unlink()
    store = open_sqlite_store(path, config())
    store.close()
    db = sqlite3.connect(path)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=OFF")
    t0 = time.monotonic()
    units = [(1, "flow", *r) for r in sqlite3.connect(archived).execute(
        "SELECT k0, k1, t0, t1, wall0, wall1, points, seconds, data, agg FROM archive "
        "ORDER BY k0")]
    for h in range(YEAR_HOURS):  # the measured hour, moved h hours later each time
        batch = [_shift_unit(u, h * HOUR_ROWS, h * 3600.0) for u in units]
        db.executemany("INSERT INTO archive VALUES (?,?,?,?,?,?,?,?,?,?,?,?)", batch)
        if h % 500 == 0:
            db.commit()
            print(f"  sqlite year: {h} archived hours", flush=True)
    for h in range(YEAR_HOURS, YEAR_HOURS + 24):
        db.executemany(f"INSERT INTO samples VALUES ({','.join('?' * 13)})", raw_rows(src, h))
        db.commit()
    db.execute("INSERT INTO runs VALUES (1, 'bench', 0)")
    db.execute("INSERT INTO events VALUES (1, 0.0, 0.0, 'flow', 'mode', 'start: improved on "
               "twin plant-scale-noise (in-process, lockstep), period 0.01 s')")
    db.commit()
    db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    db.close()
    return time.monotonic() - t0


def _shift_unit(u: tuple, dk: int, dt: float) -> tuple:
    run, loop, k0, k1, t0, t1, w0, w1, pts, secs, data, agg = u
    meta, arr = unpack(data)
    meta["k0"] += dk
    arr["t.v"] = arr["t.v"] + dt
    arr["wall.v"] = arr["wall.v"] + dt
    ameta, aarr = unpack(agg)
    ameta["s0"] += int(dt)
    aarr["wall"] = aarr["wall"] + dt
    return (run, loop, k0 + dk, k1 + dk, t0 + dt, t1 + dt, w0 + dt, w1 + dt, pts, secs,
            pack(arr, meta), pack(aarr, ameta))


def build_year_postgres(year_sqlite: Path, url: str) -> float:
    import psycopg

    from gluedose.historian._postgres import create_schema

    t0 = time.monotonic()
    src = sqlite3.connect(year_sqlite)
    with psycopg.connect(url, autocommit=True) as conn:
        create_schema(conn, url)
        conn.execute("INSERT INTO runs VALUES ('bench', '1', 1, 'bench', 0)")
        conn.execute("INSERT INTO events VALUES ('bench', '1', 1, 0, 0.0, 0.0, 'flow', 'mode', "
                     "'start: improved on twin plant-scale-noise (in-process, lockstep)')")
        with conn.cursor() as cur:
            with cur.copy("COPY archive FROM STDIN") as cp:
                for i, r in enumerate(src.execute("SELECT * FROM archive ORDER BY k0")):
                    cp.write_row(("bench", "1", *r))
                    if i % 100_000 == 0:
                        print(f"  postgresql year: {i} archive rows", flush=True)
            with cur.copy("COPY samples FROM STDIN") as cp:
                for r in src.execute("SELECT * FROM samples ORDER BY k"):
                    cp.write_row(("bench", "1", *r))
        conn.execute("VACUUM ANALYZE")
    return time.monotonic() - t0


def time_history(db: str, out: Path, *args: str) -> dict:
    """``gluedose history`` as a user runs it, and the same call in a warm process.

    The first figure includes the command line's start (Python and every gluedose module, as
    ``gluedose --version`` pays too); the second is the historian's share: the selection, the
    read and the CSV.
    """
    argv = ["history", db, "--csv", str(out), *args]
    t0 = time.monotonic()
    p = subprocess.run([GLUEDOSE, *argv], check=True, capture_output=True, text=True)
    wall = time.monotonic() - t0
    t1 = time.monotonic()
    subprocess.run([GLUEDOSE, "--version"], check=True, capture_output=True)
    startup = time.monotonic() - t1
    code = ("import sys, time, contextlib, io; from gluedose.cli.__main__ import main; "
            "t = time.monotonic(); f = io.StringIO()\n"
            "with contextlib.redirect_stdout(f): main(sys.argv[1:])\n"
            "print(time.monotonic() - t)")
    warm = float(subprocess.run([sys.executable, "-c", code, *argv], check=True,
                                capture_output=True, text=True).stdout.split()[-1])
    return {"args": list(args), "command_s": wall, "cli_start_s": startup,
            "in_process_s": warm, "said": p.stdout.strip()}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="gluedose-soak")
    ap.add_argument("--source", help="an hour of a 10 ms run (history.sqlite)")
    ap.add_argument("--no-year", action="store_true")
    ap.add_argument("--keep", action="store_true",
                    help="keep (and reuse) OUT/size-work/year.sqlite")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    work = out / "size-work"
    work.mkdir(exist_ok=True)
    src = ensure_source(out, a.source)
    db = sqlite3.connect(src)
    rows = db.execute(f"SELECT {', '.join(SAMPLE_COLUMNS)} FROM samples").fetchall()
    db.close()
    n = len(rows)
    res: dict = {}
    rec = record_bytes(rows)
    fb = src.stat().st_size
    res["raw"] = {"rows": n, "file_bytes": fb, "bytes_per_row": fb / n, "record_bytes": rec,
                  "ratio": fb / (n * rec), "day_bytes_projected": fb / n * 8.64e6}
    print(f"raw: {n} rows, {fb / 1e6:.1f} MB, {fb / n:.1f} B/row, record {rec:.1f} B: "
          f"{fb / (n * rec):.3f} x (target <= 1.2); a day {fb / n * 8.64e6 / 1e9:.2f} GB")
    archived, info = archive_hour(src, work)
    ab = table_bytes(archived, "archive")
    hours = n / HOUR_ROWS
    year = ab / hours * YEAR_HOURS + fb / hours * 24
    res["retention"] = {**info, "archive_table_bytes": ab, "per_hour": ab / hours,
                        "compression": fb / ab, "year_bytes_projected": year}
    print(f"retention: {info['units']} units in {info['seconds']:.1f} s; archived hour "
          f"{ab / hours / 1e6:.2f} MB ({fb / ab:.0f}:1 against raw); a year + 24 h raw "
          f"projected {year / 2**30:.2f} GiB (target <= 5 GiB)")
    res["deviation"] = deviation_check(src, archived)
    print("deviation: " + json.dumps(res["deviation"]))
    if not a.no_year:
        ypath = work / "year.sqlite"
        el = 0.0 if a.keep and ypath.exists() else build_year_sqlite(src, archived, ypath)
        ysize = ypath.stat().st_size
        res["year_sqlite"] = {"bytes": ysize, "build_s": el}
        print(f"year (SQLite): {ysize / 2**30:.2f} GiB built in {el:.0f} s")
        t_old = 4000 * 3600.0
        t_raw = (YEAR_HOURS + 10) * 3600.0
        res["history_sqlite"] = [
            time_history(str(ypath), work / "h1.csv", "--from", str(t_old), "--to",
                         str(t_old + 3600)),
            time_history(str(ypath), work / "h2.csv", "--from", str(t_raw), "--to",
                         str(t_raw + 3600)),
            time_history(str(ypath), work / "h3.csv", "--from", str(t_old), "--to",
                         str(t_old + 3600), "--resolution", "1s"),
        ]
        for h in res["history_sqlite"]:
            print(f"  gluedose history (SQLite) {' '.join(h['args'])}: {h['command_s']:.2f} s "
                  f"(gluedose --version {h['cli_start_s']:.2f} s; in a warm process "
                  f"{h['in_process_s']:.2f} s): {h['said']}")
        from pg_cluster import PgCluster

        with PgCluster(fsync=True) as pg:
            url = pg.create_db("year")
            el = build_year_postgres(ypath, url)
            import psycopg

            with psycopg.connect(url) as conn:
                size = conn.execute("SELECT pg_database_size('year')").fetchone()[0]
            res["year_postgresql"] = {"bytes": size, "build_s": el}
            print(f"year (PostgreSQL): {size / 2**30:.2f} GiB built in {el:.0f} s")
            res["history_postgresql"] = [
                time_history(url, work / "p1.csv", "--from", str(t_old), "--to",
                             str(t_old + 3600)),
                time_history(url, work / "p2.csv", "--from", str(t_raw), "--to",
                             str(t_raw + 3600)),
                time_history(url, work / "p3.csv", "--from", str(t_old), "--to",
                             str(t_old + 3600), "--resolution", "1s"),
            ]
            for h in res["history_postgresql"]:
                print(f"  gluedose history (PostgreSQL) {' '.join(h['args'])}: "
                      f"{h['command_s']:.2f} s (gluedose --version {h['cli_start_s']:.2f} s; "
                      f"in a warm process {h['in_process_s']:.2f} s): {h['said']}")
        if not a.keep:
            ypath.unlink()
    (out / "size.json").write_text(json.dumps(res, indent=2), encoding="utf-8")
    print(f"wrote {out / 'size.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
