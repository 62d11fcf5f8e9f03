"""PostgreSQL away for 60 s under a 10 ms loop, and two runtimes into one server.

    python benchmarks/historian_outage.py --out gluedose-soak

1. A loop at 10 ms of wall time (an absolute schedule, like the runtime's scheduler) hands a
   period to the PostgreSQL historian every cycle for 150 s; at 30 s the server is stopped
   (``pg_ctl stop -m fast``, from another thread), at 90 s started again. Measured: the
   lateness of the loop's cycles and the time ``period()`` takes, before, during and after the
   outage; rows in the server at the end against periods handed over (lost, doubled); the time
   from the server's return until the spool is forwarded.
2. Two processes, each such a loop for 60 s (lines ``l1`` and ``l2``), into one server:
   each one's lateness and rows.

Writes OUT/outage.json.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "historian"))

PERIOD = 0.01


def pct(v: list[float]) -> dict[str, float]:
    if not v:
        return {}
    a = np.asarray(v) * 1e3
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "n": int(a.size)}


def loop(url: str, line: str, seconds: float, spool: Path,
         events: dict[float, object] | None = None) -> dict:
    """The 10 ms loop; ``events`` maps a time [s] to a callable run on a thread then."""
    from gluedose.historian import HistorianConfig, open_historian

    h = open_historian(url, HistorianConfig(plant="bench", line=line), spool=spool)
    n = round(seconds / PERIOD)
    late: list[float] = []
    call: list[float] = []
    marks = sorted((events or {}).items())
    back_at = None
    forwarded_at = None
    t0 = time.monotonic()
    for k in range(n):
        deadline = t0 + k * PERIOD
        now = time.monotonic()
        if deadline > now:
            time.sleep(deadline - now)
        start = time.monotonic()
        late.append(max(0.0, start - deadline))
        t = k * PERIOD
        h.period("flow", k, t, 10.0, 5.0 + math.sin(t), 5.0 + math.sin(t), 1.0, 1.0, "auto",
                 0, late[-1] * 1e3, [("fault", "x")] if k % 1000 == 0 else ())
        call.append(time.monotonic() - start)
        while marks and t >= marks[0][0]:
            _, fn = marks.pop(0)
            threading.Thread(target=fn, daemon=True).start()
        if back_at is None and events and t >= max(events) + 0.5:
            back_at = time.monotonic()
        if back_at is not None and forwarded_at is None and h.health().spooled == 0:
            forwarded_at = time.monotonic()
    end = time.monotonic() + 120
    while h.health().spooled and time.monotonic() < end:
        time.sleep(0.05)
    if forwarded_at is None and back_at is not None and h.health().spooled == 0:
        forwarded_at = time.monotonic()
    h.close(timeout=60)
    return {"periods": n, "run": h.run, "late": late, "call": call,
            "forward_s": None if forwarded_at is None or back_at is None
            else forwarded_at - back_at, "health": str(h.health())}


def count(url: str, line: str, run: int) -> dict:
    import psycopg

    with psycopg.connect(url) as conn:
        rows, distinct = conn.execute(
            "SELECT count(*), count(DISTINCT k) FROM samples WHERE line = %s AND run = %s",
            (line, run)).fetchone()
        ev = conn.execute("SELECT count(*) FROM events WHERE line = %s AND run = %s",
                          (line, run)).fetchone()[0]
    return {"rows": rows, "distinct_k": distinct, "events": ev}


def outage(out: Path) -> dict:
    from pg_cluster import PgCluster

    with PgCluster(fsync=True) as pg:
        url = pg.create_db("outage")
        stopped = {}

        def stop() -> None:
            stopped["stop"] = time.monotonic()
            pg.stop()

        def start() -> None:
            pg.start()
            stopped["start"] = time.monotonic()

        r = loop(url, "l1", 150.0, out / "outage-spool.sqlite", {30.0: stop, 90.0: start})
        c = count(url, "l1", r["run"])
    n = r["periods"]
    i30, i90 = round(30 / PERIOD), round(90 / PERIOD)
    res = {
        "periods": n, "rows_in_server": c["rows"], "lost": n - c["distinct_k"],
        "doubled": c["rows"] - c["distinct_k"], "events": c["events"],
        "expected_events": len(range(0, n, 1000)),
        "forward_s_after_return": r["forward_s"],
        "server_down_s": stopped.get("start", 0) - stopped.get("stop", 0),
        "lateness_before": pct(r["late"][:i30]), "lateness_outage": pct(r["late"][i30:i90]),
        "lateness_after": pct(r["late"][i90:]), "period_call_before": pct(r["call"][:i30]),
        "period_call_outage": pct(r["call"][i30:i90]),
        "period_call_after": pct(r["call"][i90:]), "health": r["health"],
    }
    print(json.dumps({k: v for k, v in res.items()}, indent=1))
    return res


def two_runtimes(out: Path) -> dict:
    from pg_cluster import PgCluster

    with PgCluster(fsync=True) as pg:
        url = pg.create_db("two")
        procs = [subprocess.Popen([sys.executable, __file__, "--child", url, line,
                                   str(out / f"two-{line}.json")])
                 for line in ("l1", "l2")]
        try:
            for p in procs:
                p.wait(300)
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait(30)
        res = {}
        for line in ("l1", "l2"):
            got = json.loads((out / f"two-{line}.json").read_text())
            res[line] = {**got, **count(url, line, got["run"])}
    print(json.dumps(res, indent=1))
    return res


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="gluedose-soak")
    ap.add_argument("--child", nargs=3, metavar=("URL", "LINE", "JSON"))
    a = ap.parse_args()
    if a.child:
        url, line, dest = a.child
        r = loop(url, line, 60.0, Path(dest).with_suffix(".spool.sqlite"))
        Path(dest).write_text(json.dumps({"run": r["run"], "periods": r["periods"],
                                          "lateness": pct(r["late"]),
                                          "period_call": pct(r["call"])}))
        return 0
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res = {"outage": outage(out), "two_runtimes": two_runtimes(out)}
    (out / "outage.json").write_text(json.dumps(res, indent=2), encoding="utf-8")
    print(f"wrote {out / 'outage.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
