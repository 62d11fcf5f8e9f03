"""Runtime timing targets (issue 11), measured over loopback with the twin in another process.

Targets on the 2-core reference machine:

* realtime over OPC UA at a 10 ms period: lateness p99 ≤ 3 ms, overruns ≤ 0.2 %;
* runtime CPU ≤ 15 % of one core at 10 ms (the runtime process alone: the twin runs apart);
* realtime IAE on a 120 s cut of plant-scale-noise within 5 % of the simulation;
* Modbus within 2× the OPC UA lateness;
* back in auto ≤ 1 s after the plant server returns (twin killed and restarted);
* at 100 ms, 0 overruns in 10 min (opt-in: ``GLUEDOSE_BENCH_LONG=1``).

Each benchmark runs once (``benchmark.pedantic``, one round) and records its figures in
``extra_info`` and in ``.benchmarks/runtime-<name>.json``; the figures are reported, not
asserted (the machine is shared; note ``uptime`` with them). ``GLUEDOSE_BENCH_S`` shortens the
120 s runs for a quick look.
"""

import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gluedose.metrics import compute_metrics
from gluedose.simulation import load_scenario, simulate

GLUEDOSE = [sys.executable, "-m", "gluedose"]
CUT_S = float(os.environ.get("GLUEDOSE_BENCH_S", "120"))
RESULTS = Path(".benchmarks")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _accepts(port):
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


class _Proc:
    def __init__(self, args, log):
        self.f = open(log, "w")
        self.p = subprocess.Popen([*GLUEDOSE, *args], stdout=self.f, stderr=subprocess.STDOUT)
        self.log = log

    def wait_text(self, text, timeout=60):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end and self.p.poll() is None:
            if text in Path(self.log).read_text():
                return
            time.sleep(0.05)
        raise AssertionError(f"{text!r} not in {self.log}")

    def stop(self, sig=signal.SIGINT, timeout=60):
        if self.p.poll() is None:
            os.kill(self.p.pid, sig)
        try:
            self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            os.kill(self.p.pid, signal.SIGKILL)
            self.p.wait(10)
        self.f.close()
        return self.p.returncode


def _twin(protocol, port, out, log):
    where = (["--opcua", f"opc.tcp://127.0.0.1:{port}"] if protocol == "opcua"
             else ["--modbus", f"127.0.0.1:{port}"])
    p = _Proc(["twin", "plant-scale-noise", *where, "--out", str(out)], log)
    p.wait_text("serving")
    return p


def _url(protocol, port):
    return f"opc.tcp://127.0.0.1:{port}" if protocol == "opcua" else f"modbus://127.0.0.1:{port}"


def _record(benchmark, name, figures):
    figures["uptime"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    benchmark.extra_info.update(figures)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"runtime-{name}.json").write_text(json.dumps(figures, indent=2) + "\n")
    print(f"\n{name}: {json.dumps(figures)}")


def _realtime(tmp_path, protocol, period, duration, kind="improved"):
    port = _free_port()
    twin = _twin(protocol, port, tmp_path / "twin", tmp_path / "twin.log")
    try:
        rt = _Proc(["run", "plant-scale-noise", "--plant", _url(protocol, port), "--controller",
                    kind, "--period", str(period), "--duration", str(duration), "--out",
                    str(tmp_path / "run")], tmp_path / "run.log")
        rt.p.wait(duration * 2 + 120)
        assert rt.stop() == 0, Path(tmp_path / "run.log").read_text()[-2000:]
    finally:
        twin.stop()
    return json.loads((tmp_path / "run" / "summary.json").read_text())


@pytest.mark.parametrize("protocol", ["opcua", "modbus"])
def test_realtime_10ms(benchmark, tmp_path, protocol):
    """10 ms period, 120 s of plant-scale-noise, improved; IAE against the simulation."""
    out = {}

    def go():
        out["s"] = _realtime(tmp_path, protocol, 0.01, CUT_S)

    benchmark.pedantic(go, rounds=1, iterations=1)
    s = out["s"]
    sc = load_scenario("plant-scale-noise").override("run.duration", CUT_S)
    iae_sim = compute_metrics(simulate(sc, "improved"))["iae"]
    iae_rt = s["metrics"]["iae"]
    _record(benchmark, f"10ms-{protocol}", {
        "samples": s["samples"], "overruns": s["overruns"],
        "overrun_pct": 100.0 * s["overruns"] / s["samples"],
        "lateness_ms": s["lateness_ms"], "cpu_percent": s["cpu_percent"],
        "reconnects": s["reconnects"], "status_samples": s["status_samples"],
        "iae_realtime": iae_rt, "iae_simulation": iae_sim,
        "iae_rel_diff_pct": 100.0 * (iae_rt - iae_sim) / iae_sim,
    })


@pytest.mark.parametrize("protocol", ["opcua", "modbus"])
def test_back_in_auto_after_the_plant_server_returns(benchmark, tmp_path, protocol):
    """Twin killed, restarted on its port: wall time from 'accepts again' to the first auto."""
    port = _free_port()
    out = {}

    def go():
        twin = _twin(protocol, port, tmp_path / "t1", tmp_path / "t1.log")
        rt = _Proc(["run", "plant-scale-noise", "--plant", _url(protocol, port), "--controller",
                    "pi-simc", "--duration", "0", "--out", str(tmp_path / "run")],
                   tmp_path / "run.log")
        try:
            time.sleep(6)
            twin.stop(signal.SIGKILL)
            killed = time.time()
            twin2 = _Proc(["twin", "plant-scale-noise",
                           *(["--opcua", f"opc.tcp://127.0.0.1:{port}"] if protocol == "opcua"
                             else ["--modbus", f"127.0.0.1:{port}"]),
                           "--out", str(tmp_path / "t2")], tmp_path / "t2.log")
            t_end = time.monotonic() + 60
            while not _accepts(port) and time.monotonic() < t_end:
                time.sleep(0.002)
            out["returned"] = time.time()
            time.sleep(3)
            rt.stop()
            twin2.stop()
        finally:
            for p in (rt, twin):
                if p.p.poll() is None:
                    p.stop(signal.SIGKILL)
        db = sqlite3.connect(tmp_path / "run" / "history.sqlite")
        first_auto = db.execute("select min(wall) from samples where wall > ? and mode = 'auto' "
                                "and status & 8 = 0", (out["returned"],)).fetchone()[0]
        out["killed"] = killed
        out["auto"] = first_auto
        db.close()

    benchmark.pedantic(go, rounds=1, iterations=1)
    _record(benchmark, f"reconnect-{protocol}", {
        "outage_s": out["returned"] - out["killed"],
        "back_in_auto_after_server_returns_s": out["auto"] - out["returned"],
    })


@pytest.mark.skipif(os.environ.get("GLUEDOSE_BENCH_LONG") != "1",
                    reason="10 min: set GLUEDOSE_BENCH_LONG=1")
def test_realtime_100ms_10min(benchmark, tmp_path):
    out = {}

    def go():
        out["s"] = _realtime(tmp_path, "opcua", 0.1, 600.0)

    benchmark.pedantic(go, rounds=1, iterations=1)
    s = out["s"]
    _record(benchmark, "100ms-10min-opcua", {
        "samples": s["samples"], "overruns": s["overruns"], "lateness_ms": s["lateness_ms"],
        "cpu_percent": s["cpu_percent"], "reconnects": s["reconnects"],
    })


def test_lockstep_throughput(benchmark, tmp_path):
    """Periods per second of a lockstep run (the whole cycle and the historian)."""
    from gluedose.runtime._config import build_settings
    from gluedose.runtime._runner import run

    s = build_settings("plant-scale-noise", controller="improved", clock="lockstep",
                       duration=100.0, out=str(tmp_path))
    t = {}

    def go():
        t0 = time.perf_counter()
        run(s)
        t["s"] = time.perf_counter() - t0

    benchmark.pedantic(go, rounds=1, iterations=1)
    _record(benchmark, "lockstep", {"periods": 10000, "wall_s": t["s"],
                                    "periods_per_s": 10000 / t["s"]})
