"""Security targets of the runtime's OPC UA server (issue 21), over loopback.

* read + write round trip over SignAndEncrypt, p99 ≤ 3 ms (the server in another process,
  running a 10 ms loop that publishes every period: ``security_standin.py``);
* the security checks cost ≤ 10 % extra runtime CPU: the stand-in's CPU serving one subscribed
  client over SignAndEncrypt against the same client over the ``None`` endpoint (--insecure),
  and the loop's lateness meanwhile;
* the gateway's checks per write (role, validation, audit call, inbox) and one scrypt login.

Figures are recorded (``extra_info`` and ``.benchmarks/security-<name>.json``), not asserted:
the machine is shared (``uptime`` is recorded with them). ``GLUEDOSE_BENCH_S`` sets the CPU
windows (default 30 s).
"""

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from asyncua import Client, ua
from asyncua.crypto import cert_gen, security_policies
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from cryptography.x509.oid import ExtendedKeyUsageOID
from security_standin import Core

from gluedose.runtime._access import Principal
from gluedose.runtime._gateway import Gateway
from gluedose.runtime._twin_server import free_port
from gluedose.security import add_user, load_users

RESULTS = Path(".benchmarks")
CPU_S = float(os.environ.get("GLUEDOSE_BENCH_S", "30"))
URI = "urn:gluedose:bench:client"
PW = "bench password"
POLICIES = {"Basic256Sha256": security_policies.SecurityPolicyBasic256Sha256,
            "Aes256Sha256RsaPss": security_policies.SecurityPolicyAes256Sha256RsaPss}
STANDIN = Path(__file__).with_name("security_standin.py")


def _record(benchmark, name, figures):
    figures["uptime"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    benchmark.extra_info.update(figures)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"security-{name}.json").write_text(json.dumps(figures, indent=2) + "\n")
    print(f"\n{name}: {json.dumps(figures)}")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("sec")
    key = cert_gen.generate_private_key()
    cert = cert_gen.generate_self_signed_app_certificate(
        key, "bench", {}, [x509.UniformResourceIdentifier(URI)],
        [ExtendedKeyUsageOID.CLIENT_AUTH], days=2)
    (d / "pki" / "trusted").mkdir(parents=True)
    der = cert.public_bytes(serialization.Encoding.DER)
    (d / "pki" / "trusted" / "bench.der").write_bytes(der)
    (d / "client.der").write_bytes(der)
    (d / "client.pem").write_bytes(cert_gen.dump_private_key_as_pem(key))
    add_user(d / "users.toml", "op", "operator", PW)
    return d


class _Standin:
    def __init__(self, setup, *, insecure, seconds, warmup):
        self.port = free_port()
        args = [sys.executable, str(STANDIN), "--port", str(self.port), "--seconds",
                str(seconds), "--warmup", str(warmup)]
        args += ["--insecure"] if insecure else ["--pki", str(setup / "pki"), "--users",
                                                 str(setup / "users.toml")]
        self.p = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        line = self.p.stdout.readline()
        assert line.strip() == "serving", line
        self.url = f"opc.tcp://127.0.0.1:{self.port}/"

    def result(self, timeout):
        out, _ = self.p.communicate(timeout=timeout)
        return json.loads(out.strip().splitlines()[-1])

    def kill(self):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGKILL)
            self.p.wait(10)
        self.p.stdout.close()


async def _client(setup, url, policy, mode):
    c = Client(url, timeout=10)
    if policy is not None:
        c.application_uri = URI
        c.set_user("op")
        c.set_password(PW)
        await c.set_security(POLICIES[policy], str(setup / "client.der"),
                             str(setup / "client.pem"),
                             server_certificate=str(setup / "pki" / "own" / "server_cert.der"),
                             mode=getattr(ua.MessageSecurityMode, mode))
    await c.connect()
    return c


@pytest.mark.parametrize(("policy", "mode"), [("Basic256Sha256", "SignAndEncrypt"),
                                              ("Aes256Sha256RsaPss", "SignAndEncrypt"),
                                              ("Basic256Sha256", "Sign"), (None, "None")])
def test_read_write_round_trip(benchmark, setup, policy, mode):
    n = 2000
    out = {}

    async def go(url):
        c = await _client(setup, url, policy, mode)
        try:
            pv = c.get_node(ua.NodeId("Loops/flow/ProcessValue", 2))
            sp = c.get_node(ua.NodeId("Loops/flow/Setpoint", 2))
            for _ in range(100):  # warm-up
                await pv.read_value()
            times = []
            for i in range(n):
                t = time.perf_counter()
                await pv.read_value()
                await sp.write_value(50.0 + (i % 2))
                times.append(time.perf_counter() - t)
            return times
        finally:
            await c.disconnect()

    s = _Standin(setup, insecure=policy is None, seconds=3600, warmup=0)
    try:
        benchmark.pedantic(lambda: out.setdefault("t", asyncio.run(go(s.url))), rounds=1,
                           iterations=1)
    finally:
        s.kill()
    t = sorted(out["t"])
    q = lambda p: round(1e3 * t[min(n - 1, int(p * n))], 3)  # noqa: E731
    _record(benchmark, f"roundtrip-{policy or 'None'}-{mode}", {
        "pairs": n, "p50_ms": q(0.5), "p99_ms": q(0.99), "max_ms": round(1e3 * t[-1], 3)})


@pytest.mark.parametrize("security", ["SignAndEncrypt", "None", "no-client"])
def test_server_cpu_with_one_subscribed_client(benchmark, setup, security):
    """The stand-in's 10 ms loop and server, one client subscribed to five values (100 ms
    publishing interval, every value changes every period) and writing the setpoint once a
    second."""
    out = {}
    warmup = 8.0

    async def client(url, until):
        policy = None if security == "None" else "Basic256Sha256"
        c = await _client(setup, url, policy, "SignAndEncrypt")
        got = [0]

        class Handler:
            def datachange_notification(self, *_):
                got[0] += 1

        try:
            sub = await c.create_subscription(100, Handler())
            nodes = [c.get_node(ua.NodeId(f"Loops/flow/{v}", 2))
                     for v in ("ProcessValue", "Output", "Status", "Setpoint", "Mode")]
            await sub.subscribe_data_change(nodes, sampling_interval=10)
            i = 0
            while time.monotonic() < until:
                await nodes[3].write_value(50.0 + (i % 2))
                i += 1
                await asyncio.sleep(1.0)
            return got[0]
        finally:
            await c.disconnect()

    def go():
        s = _Standin(setup, insecure=security == "None", seconds=CPU_S, warmup=warmup)
        try:
            if security != "no-client":
                out["notifications"] = asyncio.run(client(s.url, time.monotonic() + warmup
                                                          + CPU_S + 1))
            out["r"] = s.result(CPU_S + warmup + 60)
        finally:
            s.kill()

    benchmark.pedantic(go, rounds=1, iterations=1)
    r = out["r"]
    _record(benchmark, f"cpu-{security}", {**r, "notifications": out.get("notifications")})


def test_gateway_write_checks(benchmark):
    """One accepted setpoint write: role, validation, audit call, inbox (no network)."""
    core = Core()
    gw = Gateway(core)
    who = Principal("op", "operator", "opc.tcp 127.0.0.1:50000")
    r = benchmark(gw.write, who, "Loops/flow/Setpoint", 55.0)
    assert r.ok
    benchmark.extra_info["audit_rows"] = core.rows


def test_login_scrypt(benchmark, setup):
    """One login with the default scrypt parameters (n=2**14, r=8, p=5)."""
    users = load_users(setup / "users.toml")
    t = [0.0]

    def login():
        t[0] += 1000.0  # past any lockout: each login is a fresh one
        return users.authenticate("op", PW, "bench", now=t[0])

    r = benchmark.pedantic(login, rounds=5, iterations=1)
    assert r.ok
