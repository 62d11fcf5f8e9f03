"""Soak: a day of plant time in lockstep at 10 ms, with a fault every few minutes, both stores.

    python benchmarks/historian_soak.py --out gluedose-soak [--hours 24] [--short 1]

1. ``gluedose run plant-scale-noise --clock lockstep --period 0.01 --duration S --faults F``
   for ``--short`` hours and for ``--hours`` hours (the setpoint changes come from the
   scenario's square wave, every 80 s; the faults, six kinds in turn, one every 5 min). While
   each runs: its RSS (VmRSS, VmHWM) and the rows the historian holds, every 30 s. After: max
   RSS, the SQLite file's size, rows, gaps (k of the last row + 1 − rows, per loop), events.
2. The long run's rows replayed into PostgreSQL (a throwaway cluster, fsync on) through the same
   writer at full speed, this process's RSS sampled: the server's size, rows, gaps.

It runs against whatever runtime the tree has (the runtime's own memory bound is the runtime's
business; this measures it). Prints a table per run and writes OUT/soak.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "historian"))

SAMPLE_EVERY = float(os.environ.get("SOAK_SAMPLE_S", "30"))
KINDS = [("nan", None), ("frozen", None), ("spike", 50.0), ("offset", 1.0),
         ("out-of-range", 1e4), ("pump-stuck", None)]


def fault_file(path: Path, seconds: float, every: float = 300.0) -> int:
    lines = []
    n = 0
    t = 60.0
    while t < seconds - 30:
        kind, value = KINDS[n % len(KINDS)]
        lines += ["[[fault]]", f'kind = "{kind}"', f"start = {t:.1f}",
                  f"duration = {5 + 3 * (n % 5):.1f}"]
        if value is not None:
            lines.append(f"value = {value!r}")
        lines.append("")
        n += 1
        t += every
    path.write_text("\n".join(lines), encoding="utf-8")
    return n


def rss_mb(pid: int) -> tuple[float, float]:
    """(VmRSS, VmHWM) of a process [MB]."""
    got = {}
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith(("VmRSS:", "VmHWM:")):
                key, val = line.split(":")
                got[key] = int(val.split()[0]) / 1024
    return got.get("VmRSS", 0.0), got.get("VmHWM", 0.0)


def db_rows(path: Path) -> int:
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=1)
        try:
            row = db.execute("SELECT max(k) FROM samples").fetchone()
        finally:
            db.close()
        return 0 if row[0] is None else int(row[0]) + 1
    except sqlite3.Error:
        return 0


def gaps_and_rows(url: str) -> dict:
    from gluedose.historian import open_reader

    reader = open_reader(url)
    try:
        out = {}
        for info in reader.runs():
            n = 0
            for chunk in reader.samples(info.run, info.loop, chunk_rows=100_000):
                n += len(chunk)
            out[f"{info.run}/{info.loop}"] = {"rows": n, "samples": info.samples,
                                              "gaps": info.samples - n, "faults": info.faults}
        return out
    finally:
        reader.close()


def run_once(out: Path, hours: float, faults: Path) -> dict:
    d = out / f"soak-{hours:g}h"
    cmd = [str(Path(sys.executable).parent / "gluedose"), "run", "plant-scale-noise", "--clock",
           "lockstep", "--period", "0.01", "--duration", str(hours * 3600), "--faults",
           str(faults), "--out", str(d)]
    print(f"\n== {' '.join(cmd[1:])}", flush=True)
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    trace = []
    try:
        while proc.poll() is None:
            time.sleep(SAMPLE_EVERY)
            try:
                rss, hwm = rss_mb(proc.pid)
            except OSError:
                break
            if hwm == 0.0:  # exited (a zombie has no memory left to show)
                break
            rows = db_rows(d / "history.sqlite")
            trace.append({"wall_s": round(time.monotonic() - t0, 1),
                          "plant_h": round(rows * 0.01 / 3600, 3), "rss_mb": round(rss, 1),
                          "hwm_mb": round(hwm, 1)})
            print(f"  wall {trace[-1]['wall_s']:>7.0f} s  plant {trace[-1]['plant_h']:>6.2f} h  "
                  f"RSS {rss:7.1f} MB  max {hwm:7.1f} MB", flush=True)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(30)
    wall = time.monotonic() - t0
    db = d / "history.sqlite"
    size = db.stat().st_size if db.exists() else 0
    summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").exists() \
        else {}
    res = {"hours": hours, "wall_s": wall, "exit": proc.returncode,
           "max_rss_mb": max((t["hwm_mb"] for t in trace), default=None),
           "sqlite_bytes": size, "trace": trace, "stdout": stdout[-2000:],
           "stderr_tail": stderr[-2000:], "summary_samples": summary.get("samples"),
           "overruns": summary.get("overruns"), "backlog_max": summary.get(
               "historian_backlog_max"), "loops": gaps_and_rows(str(db)) if size else {}}
    rows = sum(v["rows"] for v in res["loops"].values())
    res["rows"] = rows
    res["bytes_per_row"] = size / rows if rows else None
    print(f"  exit {proc.returncode}, {wall:.0f} s wall, max RSS {res['max_rss_mb']} MB, "
          f"SQLite {size / 1e6:.1f} MB, {rows} rows ({res['bytes_per_row']:.1f} B/row), "
          f"loops {res['loops']}", flush=True)
    return res


def replay_into_postgres(src: Path, out: Path) -> dict:
    """The day's rows through the writer into a throwaway PostgreSQL (fsync on)."""
    from pg_cluster import PgCluster

    from gluedose.historian import HistorianConfig, open_historian

    print("\n== the same rows into PostgreSQL through the writer", flush=True)
    with PgCluster(fsync=True) as pg:
        url = pg.create_db("soak")
        h = open_historian(url, HistorianConfig(plant="soak", line="1"),
                           spool=out / "pg-spool.sqlite")
        db = sqlite3.connect(f"file:{src}?mode=ro", uri=True)
        t0 = time.monotonic()
        trace = []
        n = 0
        cur = db.execute("SELECT loop, k, t, sp, pv, pv_raw, cv, cv_applied, mode, status, "
                         "late_ms FROM samples ORDER BY run, loop, k")
        while True:
            batch = cur.fetchmany(10_000)
            if not batch:
                break
            for loop, k, t, sp, pv, pv_raw, cv, cva, mode, status, late in batch:
                h.period(loop, k, t, sp, pv, pv_raw, cv, cva, mode, status, late)
            n += len(batch)
            while h.health().backlog > 20_000:
                time.sleep(0.01)
            if n % 1_000_000 < 10_000:
                rss, _hwm = rss_mb(os.getpid())
                trace.append({"rows": n, "wall_s": round(time.monotonic() - t0, 1),
                              "rss_mb": round(rss, 1)})
                print(f"  {n:>9} rows  wall {trace[-1]['wall_s']:>6.0f} s  RSS {rss:6.1f} MB",
                      flush=True)
        h.close(timeout=600)
        wall = time.monotonic() - t0
        import psycopg

        with psycopg.connect(url) as conn:
            size = conn.execute("SELECT pg_database_size('soak')").fetchone()[0]
        loops = gaps_and_rows(url)
        res = {"rows": n, "wall_s": wall, "rows_per_s": n / wall, "pg_bytes": size,
               "bytes_per_row": size / n if n else None, "loops": loops, "trace": trace,
               "health": str(h.health())}
        print(f"  {n} rows in {wall:.0f} s ({n / wall:.0f} rows/s), PostgreSQL {size / 1e6:.1f} "
              f"MB ({size / max(n, 1):.1f} B/row), {loops}", flush=True)
        return res


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="gluedose-soak")
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--short", type=float, default=1.0)
    ap.add_argument("--no-postgres", action="store_true")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    faults = out / "faults.toml"
    n = fault_file(faults, a.hours * 3600)
    print(f"{n} faults, one every 300 s ({faults})")
    results = {"short": run_once(out, a.short, faults), "long": run_once(out, a.hours, faults)}
    s, lg = results["short"]["max_rss_mb"], results["long"]["max_rss_mb"]
    if s and lg:
        print(f"\nmax RSS {a.hours:g} h {lg:.1f} MB vs {a.short:g} h {s:.1f} MB: "
              f"+{lg - s:.1f} MB (target: within 20 MB)")
    if not a.no_postgres:
        results["postgresql"] = replay_into_postgres(
            out / f"soak-{a.hours:g}h" / "history.sqlite", out)
    (out / "soak.json").write_text(json.dumps(results, indent=2), encoding="utf-8")
    print(f"wrote {out / 'soak.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
