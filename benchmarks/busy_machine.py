"""The runtime on a busy machine: the targets of the busy-machine issue, measured.

Run with ``make bench-busy`` (or ``python benchmarks/busy_machine.py [--quick]``); prints one
table and writes ``benchmarks/results/busy_machine.json``. Every process it starts is stopped by
its own pid. Measured:

* 60 s at 10 ms, no fault, beside two CPU hogs (normal priority), over OPC UA (the embedded
  twin) and over Modbus (a ``gluedose twin`` of its own): mode changes, share of rows with
  io_read/io_write, verdict, IAE against the same run on the quiet machine; 100 ms likewise;
* rows against periods of wall time, and how far ``t`` is from the wall clock at the end;
* a 3 s freeze of the noisy twin's flowmeter: how long until ``pv_frozen`` (lockstep); a 12 s
  freeze: how far the true flow moves;
* eight faults in 90 s (nan, two freezes, spike, out-of-range, pump-stuck, link-down, slow),
  both protocols: ``fault`` events per fault;
* max RSS of a 2 h lockstep run at 10 ms against a 30 min one.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GLUEDOSE = [sys.executable, "-m", "gluedose"]
HERE = Path(__file__).parent
EIGHT_FAULTS = """
[[fault]]
kind = "nan"
start = 10.0
duration = 1.0
[[fault]]
kind = "frozen"
start = 20.0
duration = 3.0
[[fault]]
kind = "spike"
start = 30.0
duration = 0.5
value = 20.0
[[fault]]
kind = "out-of-range"
start = 40.0
duration = 1.0
[[fault]]
kind = "pump-stuck"
start = 50.0
duration = 3.0
value = 30.0
[[fault]]
kind = "frozen"
start = 60.0
duration = 2.0
[[fault]]
kind = "link-down"
start = 70.0
duration = 3.0
[[fault]]
kind = "slow"
start = 80.0
duration = 2.0
value = 0.05
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Hogs:
    """Two busy processes at normal priority while the block runs."""

    def __init__(self, n: int = 2) -> None:
        self.n = n
        self.ps: list[subprocess.Popen[bytes]] = []

    def __enter__(self) -> Hogs:
        self.ps = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                   for _ in range(self.n)]
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.ps:
            p.kill()
            p.wait(10)


def run_cli(args: list[str], log: Path, timeout: float) -> tuple[int, float]:
    """Run gluedose with ``args``; return (exit status, max RSS [MB])."""
    with log.open("w") as f:
        p = subprocess.Popen([*GLUEDOSE, *args], stdout=f, stderr=subprocess.STDOUT)
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            pid, status, usage = os.wait4(p.pid, os.WNOHANG)
            if pid:
                return os.waitstatus_to_exitcode(status), usage.ru_maxrss / 1024
            time.sleep(0.1)
        p.kill()
        _, status, usage = os.wait4(p.pid, 0)
        return -9, usage.ru_maxrss / 1024


def twin(protocol: str, port: int, out: Path, *extra: str) -> subprocess.Popen[bytes]:
    where = ["--opcua", f"opc.tcp://127.0.0.1:{port}"] if protocol == "opcua" else \
        ["--modbus", f"127.0.0.1:{port}"]
    log = (out.parent / f"{out.name}.log").open("w")
    p = subprocess.Popen([*GLUEDOSE, "twin", "plant-scale-noise", *where, "--out", str(out),
                          "--priority", "fifo", *extra], stdout=log, stderr=subprocess.STDOUT)
    t_end = time.monotonic() + 180
    while time.monotonic() < t_end:
        if "serving" in (out.parent / f"{out.name}.log").read_text():
            return p
        time.sleep(0.1)
    p.kill()
    raise RuntimeError(f"twin did not start: {(out.parent / f'{out.name}.log').read_text()}")


def stop(p: subprocess.Popen[bytes]) -> None:
    p.send_signal(signal.SIGINT)
    try:
        p.wait(30)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(10)


def loop_run(tmp: Path, name: str, protocol: str, period: float, duration: float,
             faults: str | None = None) -> dict[str, object]:
    """One realtime run of plant-scale-noise (improved); the facts of its summary."""
    out = tmp / name
    args = ["run", "plant-scale-noise", "--period", str(period), "--duration", str(duration),
            "--out", str(out)]
    tw = None
    if protocol == "modbus":
        port = free_port()
        extra = ["--faults", faults] if faults else []
        tw = twin("modbus", port, tmp / f"{name}-twin", *extra)
        args += ["--plant", f"modbus://127.0.0.1:{port}"]
    elif faults:
        args += ["--faults", faults]
    t0 = time.time()
    try:
        code, rss = run_cli(args, tmp / f"{name}.log", duration + 600)
    finally:
        if tw is not None:
            stop(tw)
    s = json.loads((out / "summary.json").read_text())
    db = sqlite3.connect(out / "history.sqlite")
    t_end, wall_end = db.execute("select t, wall from samples order by k desc limit 1"
                                 ).fetchone()
    t_first, wall_first = db.execute("select t, wall from samples order by k limit 1"
                                     ).fetchone()
    faults_n = db.execute("select count(*) from events where kind = 'fault'").fetchone()[0]
    db.close()
    st = s["status_samples"]
    return {
        "exit": code, "samples": s["samples"], "mode_changes": s["mode_changes"],
        "io_rows_pct": 100.0 * (st["io_read"] + st["io_write"]) / max(1, s["samples"]),
        "verdict": s["metrics"]["verdict"], "iae": s["metrics"]["iae"],
        "overruns": s["overruns"], "skipped": s["skipped_periods"],
        "late_samples": s["late_samples"], "p99_ms": s["lateness_ms"]["p99"],
        "priority": s["priority"], "wall_s": s["wall_s"],
        "periods_of_wall": s["wall_s"] / period,
        "t_vs_wall_end_s": (t_end - t_first) - (wall_end - wall_first),
        "fault_events": faults_n, "max_rss_mb": rss, "started": t0,
    }


def freeze_lockstep(tmp: Path) -> dict[str, float | None]:
    """3 s freeze: time to flag; 12 s freeze: how far the true flow moved (span %)."""
    from gluedose.runtime import build_settings, run_async

    res: dict[str, float | None] = {}
    for dur, key in ((3.0, "3s"), (12.0, "12s")):
        f = tmp / f"freeze{key}.toml"
        f.write_text(f'[[fault]]\nkind = "frozen"\nstart = 30.0\nduration = {dur}\n')
        s = build_settings("plant-scale-noise", clock="lockstep", duration=30.0 + dur + 5,
                           faults=str(f), out=str(tmp / f"freeze{key}"))
        flow: list[float] = []

        def ready(loop: object, flow: list[float] = flow) -> None:
            tw = loop.link.io.twin  # type: ignore[attr-defined]
            cyc = loop.cycle  # type: ignore[attr-defined]

            async def rec(tm: object) -> None:
                await cyc(tm)
                flow.append(tw.true_output())

            loop.cycle = rec  # type: ignore[attr-defined]

        asyncio.run(run_async(s, asyncio.Event(), on_ready=ready))
        db = sqlite3.connect(tmp / f"freeze{key}" / "history.sqlite")
        t = db.execute("select min(t) from samples where status & 2").fetchone()[0]
        db.close()
        k0 = round(30.0 / s.period)
        span = abs(s.scenario.reference.high - s.scenario.reference.low)
        moved = max(abs(y - flow[k0]) for y in flow[k0:k0 + round(dur / s.period)])
        res[f"flagged_after_s_{key}"] = None if t is None else t - 30.0
        res[f"true_flow_moved_pct_span_{key}"] = 100.0 * moved / span
    return res


def rss_lockstep(tmp: Path, quick: bool) -> dict[str, float]:
    out: dict[str, float] = {}
    for label, dur in (("30min", 1800.0), ("2h", 7200.0)) if not quick else \
            (("5min", 300.0), ("20min", 1200.0)):
        _code, rss = run_cli(["run", "plant-scale-noise", "--clock", "lockstep", "--duration",
                             str(dur), "--out", str(tmp / f"rss{label}")],
                            tmp / f"rss{label}.log", 4 * 3600)
        out[f"max_rss_mb_{label}"] = rss
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 s runs, shorter RSS runs")
    args = ap.parse_args()
    dur = 20.0 if args.quick else 60.0
    results: dict[str, object] = {"date": time.strftime("%Y-%m-%d %H:%M"),
                                  "load_before": os.getloadavg()}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for proto in ("opcua", "modbus"):
            results[f"quiet_{proto}_10ms"] = loop_run(tmp, f"q-{proto}", proto, 0.01, dur)
            with Hogs():
                results[f"hogs_{proto}_10ms"] = loop_run(tmp, f"h-{proto}", proto, 0.01, dur)
                results[f"hogs_{proto}_100ms"] = loop_run(tmp, f"h100-{proto}", proto, 0.1,
                                                          dur)
            faults = tmp / "eight.toml"
            faults.write_text(EIGHT_FAULTS)
            with Hogs():
                results[f"faults8_{proto}"] = loop_run(tmp, f"f-{proto}", proto, 0.01, 90.0,
                                                       str(faults))
        results["freeze"] = freeze_lockstep(tmp)
        results["rss"] = rss_lockstep(tmp, args.quick)
    res_dir = HERE / "results"
    res_dir.mkdir(exist_ok=True)
    (res_dir / "busy_machine.json").write_text(json.dumps(results, indent=2, default=str))
    print(json.dumps(results, indent=2, default=str))


if __name__ == "__main__":
    main()
