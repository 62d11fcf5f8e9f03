"""A runtime stand-in for the security benchmarks: the OPC UA server and a 10 ms loop.

Runs :class:`~gluedose.runtime._server.OpcuaServer` over a :class:`Gateway` whose core is a
loop view that changes every period (PV, output, status), and calls ``publish()`` once a period
from the main thread, as the runtime will. After ``--warmup`` s it measures, for ``--seconds``
s, the process CPU (user + system, all threads) and the loop's lateness, then prints one JSON
line and exits. Used by ``benchmarks/test_bench_security.py``; not a test.
"""

import argparse
import json
import math
import resource
import threading
import time
from dataclasses import replace

from gluedose.runtime._access import LoopView
from gluedose.runtime._gateway import Gateway
from gluedose.runtime._server import OpcuaServer
from gluedose.security import load_users


class Core:
    """The runtime's part the gateway needs: one loop, an inbox, an in-memory audit."""

    def __init__(self):
        self.view = LoopView(name="flow", k=0, t=0.0, sp=50.0, pv=50.0, pv_raw=50.0, cv=30.0,
                             cv_applied=30.0, mode="auto", status=0, latched=0,
                             manual_value=30.0, kind="pi-simc",
                             limits={"sp_min": 0.0, "sp_max": 120.0, "u_min": 0.0,
                                     "u_max": 100.0}, tuning={"kc": 1.5, "ti": 20.0})
        self.lock = threading.Lock()
        self.inbox = []
        self.rows = 0

    def loop_names(self):
        return ("flow",)

    def loop_view(self, name):
        with self.lock:
            return self.view

    def alarm_views(self):
        return []

    def post(self, area, cmd):
        with self.lock:
            self.inbox.append(cmd)

    def audit(self, user, role, client, target, old, new, result):
        self.rows += 1

    def period(self, k, dt):
        with self.lock:
            sp = self.view.sp
            for cmd in self.inbox:
                sp = cmd.setpoint if cmd.setpoint is not None else sp
            self.inbox.clear()
            pv = sp + math.sin(k * dt)
            self.view = replace(self.view, k=k, t=k * dt, sp=sp, pv=pv, pv_raw=pv,
                                cv=30.0 + math.cos(k * dt), cv_applied=30.0 + math.cos(k * dt),
                                status=k % 2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--pki")
    ap.add_argument("--users")
    ap.add_argument("--insecure", action="store_true")
    ap.add_argument("--period", type=float, default=0.01)
    ap.add_argument("--warmup", type=float, default=5.0)
    ap.add_argument("--seconds", type=float, default=30.0)
    a = ap.parse_args()
    core = Core()
    srv = OpcuaServer(Gateway(core), f"opc.tcp://127.0.0.1:{a.port}",
                      users=load_users(a.users) if a.users else None, pki_dir=a.pki,
                      insecure=a.insecure, anonymous_role="operator")
    srv.start(timeout=120)
    print("serving", flush=True)
    late = []
    t0 = time.monotonic()
    k = 0
    cpu0 = None
    t_measure, t_end = t0 + a.warmup, t0 + a.warmup + a.seconds
    while True:
        deadline = t0 + k * a.period
        now = time.monotonic()
        if now < deadline:  # as the runtime's clock: a sleep (the GIL free meanwhile)
            time.sleep(deadline - now)
        start = time.monotonic()
        if start >= t_measure:
            if cpu0 is None:
                ru = resource.getrusage(resource.RUSAGE_SELF)
                cpu0, w0 = ru.ru_utime + ru.ru_stime, start
            late.append(start - deadline)
        core.period(k, a.period)
        srv.publish()
        k += 1
        if start >= t_end:
            break
        if start - deadline > a.period:  # overrun: re-anchor, no catch-up burst
            t0 += (start - deadline) // a.period * a.period
    ru = resource.getrusage(resource.RUSAGE_SELF)
    cpu = ru.ru_utime + ru.ru_stime - cpu0
    wall = time.monotonic() - w0
    srv.stop()
    late.sort()
    q = lambda p: 1e3 * late[min(len(late) - 1, int(p * len(late)))]  # noqa: E731
    print(json.dumps({"cpu_percent": 100.0 * cpu / wall, "periods": len(late),
                      "lateness_ms": {"p50": q(0.5), "p99": q(0.99), "max": 1e3 * late[-1]},
                      "overruns": sum(1 for x in late if x > a.period),
                      "audit_rows": core.rows, "refreshes": srv.refreshes}), flush=True)


if __name__ == "__main__":
    main()
