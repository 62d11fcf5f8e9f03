"""The runtime's OPC UA server with a real asyncua client over loopback (free ports).

Endpoints, certificates (trusted / rejected / expired), logins (wrong password, lockout with an
injected clock, the failed-login delay with an injected sleep), role checks on writes and method
calls, audit rows, and a NaN setpoint refused with the loop unchanged.
"""

import asyncio
import math
import shutil
import time

import pytest
from asyncua import Client, ua
from security_fakes import FakeCore, alarm, flow_view
from security_pki import CLIENT_URI, POLICIES, make_client_cert, secure_client

from gluedose.errors import ConfigError
from gluedose.runtime._gateway import Gateway
from gluedose.runtime._server import OpcuaServer
from gluedose.runtime._twin_server import free_port
from gluedose.security import LOCK_S, UserRecord, UserStore, hash_password

pytestmark = pytest.mark.integration
CHEAP = {"n": 16, "r": 1, "p": 1}
PW = "right password"
USERS = {"alice": "operator", "eve": "viewer", "ed": "engineer", "locky": "operator",
         "wendy": "operator"}
NS = 2  # urn:gluedose is the server's second namespace (after its application URI)


def run(coro, timeout=60.0):
    return asyncio.run(asyncio.wait_for(coro, timeout))


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


@pytest.fixture(scope="session")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("client-certs")
    return {"good": make_client_cert(d, "good"), "untrusted": make_client_cert(d, "untrusted"),
            "expired": make_client_cert(d, "expired", days_from=-30, days_to=-1),
            "other-uri": make_client_cert(d, "other", uri="urn:somebody:else")}


@pytest.fixture(scope="module")
def served(tmp_path_factory, certs):
    pki = tmp_path_factory.mktemp("pki")
    (pki / "trusted").mkdir()
    for name in ("good", "expired", "other-uri"):
        shutil.copy(certs[name][0], pki / "trusted" / f"{name}.der")
    users = UserStore([UserRecord(n, r, hash_password(PW, **CHEAP)) for n, r in USERS.items()])
    core = FakeCore(alarms=[("flow", alarm())])
    clock, sleeps = Clock(), []

    async def sleep(d):
        sleeps.append(d)
        await asyncio.sleep(0)

    srv = OpcuaServer(Gateway(core), f"opc.tcp://127.0.0.1:{free_port()}", users=users,
                      pki_dir=pki, clock=clock, sleep=sleep)
    srv.start(timeout=120)
    try:
        yield {"srv": srv, "core": core, "clock": clock, "sleeps": sleeps, "pki": pki,
               "server_cert": pki / "own" / "server_cert.der"}
    finally:
        srv.stop()


@pytest.fixture
def s(served, certs):
    served["certs"] = certs
    served["core"].rows.clear()
    served["core"].posted.clear()
    served["sleeps"].clear()
    return served


def connect(s, cert="good", **kw):
    return secure_client(s["srv"].endpoint_url, s["server_cert"], s["certs"][cert], **kw)


def node(c, target):
    return c.get_node(ua.NodeId(target, NS))


def wait_refresh(srv, before, timeout=20.0):
    t_end = time.monotonic() + timeout
    while srv.refreshes <= before and time.monotonic() < t_end:
        time.sleep(0.01)
    assert srv.refreshes > before


def test_endpoints_sign_or_encrypt_only_two_policies_password_logins_only(s):
    async def go():
        return await Client(s["srv"].endpoint_url).connect_and_get_server_endpoints()

    eps = run(go())
    got = {(e.SecurityPolicyUri.rsplit("#", 1)[1], e.SecurityMode) for e in eps}
    M = ua.MessageSecurityMode
    assert got == {(p, m) for p in ("Basic256Sha256", "Aes256_Sha256_RsaPss")
                   for m in (M.Sign, M.SignAndEncrypt)}
    assert all(e.SecurityMode != M.None_ for e in eps)
    assert {t.TokenType for e in eps for t in e.UserIdentityTokens} == {ua.UserTokenType.UserName}


def test_no_security_client_refused(s):
    async def go():
        c = Client(s["srv"].endpoint_url, timeout=10)
        try:
            await c.connect()
        finally:
            await c.disconnect()

    with pytest.raises(ua.uaerrors.BadSecurityModeRejected):
        run(go())


def test_anonymous_refused_even_with_a_trusted_certificate(s):
    with pytest.raises(ua.uaerrors.BadIdentityTokenRejected):
        run(connect(s))


def test_wrong_password_refused_after_its_delay(s):
    with pytest.raises(ua.uaerrors.BadUserAccessDenied):
        run(connect(s, user="wendy", password="not it at all"))
    assert s["sleeps"] == [0.5]
    with pytest.raises(ua.uaerrors.BadUserAccessDenied):
        run(connect(s, user="nobody-here", password=PW))
    assert s["sleeps"] == [0.5, 0.5]

    async def ok():
        c = await connect(s, user="wendy", password=PW)
        await c.disconnect()

    run(ok())
    assert s["sleeps"] == [0.5, 0.5]


def test_untrusted_certificate_refused_and_written_to_rejected(s):
    with pytest.raises(ua.uaerrors.BadCertificateUntrusted):
        run(connect(s, "untrusted", user="alice", password=PW))
    rejected = list((s["pki"] / "rejected").iterdir())
    assert [p.read_bytes() for p in rejected] == [s["certs"]["untrusted"][0].read_bytes()]


def test_untrusted_channel_without_a_session_certificate_refused(s):
    """A client that sends no certificate in CreateSession: the channel's is checked."""
    async def go():
        c = Client(s["srv"].endpoint_url, timeout=10)
        c.application_uri = CLIENT_URI
        c.set_user("alice")
        c.set_password(PW)
        cert = s["certs"]["untrusted"]
        await c.set_security(POLICIES["Basic256Sha256"], str(cert[0]), str(cert[1]),
                             server_certificate=str(s["server_cert"]))
        create = c.uaclient.create_session

        async def without_certificate(params):
            params.ClientCertificate = None
            return await create(params)

        c.uaclient.create_session = without_certificate
        try:
            await c.connect()
        finally:
            await c.disconnect()

    with pytest.raises(ua.uaerrors.BadUserAccessDenied):
        run(go())


def test_expired_certificate_refused_even_if_trusted(s):
    with pytest.raises(ua.uaerrors.BadCertificateTimeInvalid):
        run(connect(s, "expired", user="alice", password=PW))


def test_certificate_of_another_application_refused(s):
    with pytest.raises(ua.uaerrors.BadCertificateUriInvalid):
        run(connect(s, "other-uri", user="alice", password=PW))


@pytest.mark.parametrize("policy", ["Basic256Sha256", "Aes256Sha256RsaPss"])
@pytest.mark.parametrize("mode", ["Sign", "SignAndEncrypt"])
def test_operator_writes_setpoint_audited_but_not_tuning(s, policy, mode):
    async def go():
        c = await connect(s, user="alice", password=PW, policy=policy, mode=mode)
        try:
            assert await node(c, "Loops/flow/Setpoint").read_value() == 50.0
            await node(c, "Loops/flow/Setpoint").write_value(60.0)
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await node(c, "Loops/flow/Tuning/kc").write_value(2.0)
        finally:
            await c.disconnect()

    run(go())
    core = s["core"]
    assert [(a, cmd.setpoint, cmd.source) for a, cmd in core.posted] == [("flow", 60.0, "alice")]
    rows = [(r["user"], r["role"], r["target"], r["old"], r["new"], r["result"].split(":")[0])
            for r in core.rows]
    assert rows == [("alice", "operator", "Loops/flow/Setpoint", "50.0", "60.0", "Good"),
                    ("alice", "operator", "Loops/flow/Tuning/kc", "1.5", "2.0",
                     "BadUserAccessDenied")]
    assert all(r["client"].startswith("opc.tcp 127.0.0.1:") for r in core.rows)


def test_engineer_tunes(s):
    async def go():
        c = await connect(s, user="ed", password=PW)
        try:
            await node(c, "Loops/flow/Tuning/kc").write_value(2.5)
        finally:
            await c.disconnect()

    run(go())
    assert s["core"].posted[0][1].tuning == {"kc": 2.5}


def test_viewer_reads_everything_writes_nothing(s):
    targets = ["Loops/flow/Setpoint", "Loops/flow/Mode", "Loops/flow/ManualValue",
               "Loops/flow/Tuning/kc", "Loops/flow/Limits/sp_max"]
    values = [60.0, "manual", 10.0, 2.0, 130.0]

    async def go():
        c = await connect(s, user="eve", password=PW)
        try:
            assert await node(c, "Loops/flow/Mode").read_value() == "auto"
            assert await node(c, "Loops/flow/ProcessValue").read_value() == 49.5
            for t, v in zip(targets, values, strict=True):
                with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                    await node(c, t).write_value(v)
            obj = node(c, "Alarms/flow/io_read")
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await obj.call_method(ua.NodeId("Alarms/flow/io_read/Acknowledge", NS))
        finally:
            await c.disconnect()

    run(go())
    assert s["core"].posted == []
    assert len(s["core"].rows) == len(targets) + 1
    assert {r["result"].split(":")[0] for r in s["core"].rows} == {"BadUserAccessDenied"}


def test_nan_setpoint_refused_loop_unchanged(s):
    srv, core = s["srv"], s["core"]

    async def go():
        c = await connect(s, user="alice", password=PW)
        try:
            with pytest.raises(ua.uaerrors.BadOutOfRange):
                await node(c, "Loops/flow/Setpoint").write_value(math.nan)
            with pytest.raises(ua.uaerrors.BadOutOfRange):
                await node(c, "Loops/flow/Setpoint").write_value(1e6)
            with pytest.raises(ua.uaerrors.BadTypeMismatch):
                await node(c, "Loops/flow/Setpoint").write_value("60")
            before = srv.refreshes
            core.apply()
            srv.publish()
            await asyncio.to_thread(wait_refresh, srv, before)
            return await node(c, "Loops/flow/Setpoint").read_value()
        finally:
            await c.disconnect()

    assert run(go()) == 50.0
    assert core.loop_view("flow").sp == 50.0
    assert core.posted == []
    assert len(core.rows) == 3


def test_published_values_reach_the_client(s):
    srv, core = s["srv"], s["core"]

    async def go():
        c = await connect(s, user="alice", password=PW)
        try:
            await node(c, "Loops/flow/Setpoint").write_value(70.0)
            await node(c, "Loops/flow/Mode").write_value("manual")
            before = srv.refreshes
            core.apply()
            srv.publish()
            await asyncio.to_thread(wait_refresh, srv, before)
            return (await node(c, "Loops/flow/Setpoint").read_value(),
                    await node(c, "Loops/flow/Mode").read_value())
        finally:
            await c.disconnect()

    try:
        assert run(go()) == (70.0, "manual")
    finally:  # put the shared fake loop back
        core.views["flow"] = flow_view()
        before = srv.refreshes
        srv.publish()
        wait_refresh(srv, before)


def test_a_subscribed_client_gets_each_published_change(s):
    srv, core = s["srv"], s["core"]
    got = asyncio.Queue()

    class Handler:
        def datachange_notification(self, _node, value, data):
            got.put_nowait((value, data.monitored_item.Value.StatusCode.name))

    async def go():
        c = await connect(s, user="eve", password=PW)
        try:
            sub = await c.create_subscription(20, Handler())
            await sub.subscribe_data_change(node(c, "Loops/flow/ProcessValue"))
            first = await asyncio.wait_for(got.get(), 20)
            seen = []
            for pv, status in ((51.0, 0), (52.5, 0), (None, 0x0200), (None, 0x0008)):
                core.views["flow"] = flow_view(pv=pv, status=status)
                srv.publish()
                seen.append(await asyncio.wait_for(got.get(), 20))
            return first, seen
        finally:
            core.views["flow"] = flow_view()
            srv.publish()
            await c.disconnect()

    first, seen = run(go())
    assert first == (49.5, "Good")
    assert seen == [(51.0, "Good"), (52.5, "Good"), (None, "BadSensorFailure"),
                    (None, "BadNoCommunication")]  # invalid PV: null, the reason's status


def test_operator_acknowledges_and_shelves_an_alarm(s):
    async def go():
        c = await connect(s, user="alice", password=PW)
        try:
            obj = node(c, "Alarms/flow/io_read")
            assert await node(c, "Alarms/flow/io_read/State").read_value() == "unack"
            await obj.call_method(ua.NodeId("Alarms/flow/io_read/Acknowledge", NS))
            await obj.call_method(ua.NodeId("Alarms/flow/io_read/Shelve", NS),
                                  ua.Variant("sensor swap", ua.VariantType.String),
                                  ua.Variant(600.0, ua.VariantType.Double))
            with pytest.raises(ua.uaerrors.BadInvalidArgument):
                await obj.call_method(ua.NodeId("Alarms/flow/io_read/Shelve", NS),
                                      ua.Variant("", ua.VariantType.String),
                                      ua.Variant(600.0, ua.VariantType.Double))
        finally:
            await c.disconnect()

    run(go())
    cmds = [cmd for _, cmd in s["core"].posted]
    assert cmds[0].ack_alarm == "io_read"
    assert cmds[1].shelve == ("io_read", "sensor swap", 605.0)
    assert len(cmds) == 2
    assert len(s["core"].rows) == 3


def test_writes_outside_gluedose_refused_and_audited(s):
    async def go():
        c = await connect(s, user="alice", password=PW)
        try:
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await c.get_node(ua.NodeId(ua.ObjectIds.Server_ServiceLevel)).write_value(
                    ua.DataValue(ua.Variant(0, ua.VariantType.Byte)))
            with pytest.raises(ua.uaerrors.BadNotWritable):
                await node(c, "Loops/flow/Setpoint").write_attribute(
                    ua.AttributeIds.DisplayName, ua.DataValue(ua.Variant(ua.LocalizedText("x"))))
        finally:
            await c.disconnect()

    run(go())
    assert [r["result"].split(":")[0] for r in s["core"].rows] == ["BadUserAccessDenied",
                                                                    "BadNotWritable"]
    assert s["core"].posted == []


def test_lockout_after_5_failures_then_free_after_5_minutes(s):
    clock = s["clock"]
    for _ in range(5):
        with pytest.raises(ua.uaerrors.BadUserAccessDenied):
            run(connect(s, user="locky", password="guess guess"))
    with pytest.raises(ua.uaerrors.BadUserAccessDenied):  # the right password, locked
        run(connect(s, user="locky", password=PW))
    assert s["sleeps"] == [0.5, 1.0, 2.0, 4.0, 4.0, 4.0]
    clock.t += LOCK_S

    async def ok():
        c = await connect(s, user="locky", password=PW)
        await c.disconnect()

    run(ok())


def test_insecure_is_loopback_only_and_needs_pki_and_users_otherwise(tmp_path):
    gw = Gateway(FakeCore())
    with pytest.raises(ConfigError, match="loopback"):
        OpcuaServer(gw, "opc.tcp://0.0.0.0:4841", users=None, pki_dir=None, insecure=True)
    with pytest.raises(ConfigError, match="--pki"):
        OpcuaServer(gw, "opc.tcp://127.0.0.1:4841", users=UserStore([]), pki_dir=None)
    with pytest.raises(ConfigError, match="--users"):
        OpcuaServer(gw, "opc.tcp://127.0.0.1:4841", users=None, pki_dir=tmp_path)
    with pytest.raises(ConfigError, match=r"opc\.tcp://HOST:PORT"):
        OpcuaServer(gw, "http://127.0.0.1:4841", users=None, pki_dir=None, insecure=True)


def test_a_port_in_use_is_one_clear_error():
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        srv = OpcuaServer(Gateway(FakeCore()), f"opc.tcp://127.0.0.1:{port}", users=None,
                          pki_dir=None, insecure=True)
        with pytest.raises(ConfigError, match=f"127.0.0.1:{port}: the server did not start"):
            srv.start(timeout=120)
        srv.stop()


def test_insecure_server_on_loopback_anonymous_viewer():
    core = FakeCore()
    srv = OpcuaServer(Gateway(core), f"opc.tcp://127.0.0.1:{free_port()}", users=None,
                      pki_dir=None, insecure=True)
    srv.start(timeout=120)

    async def go():
        c = Client(srv.endpoint_url, timeout=10)
        await c.connect()
        try:
            sp = await node(c, "Loops/flow/Setpoint").read_value()
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await node(c, "Loops/flow/Setpoint").write_value(60.0)
            return sp
        finally:
            await c.disconnect()

    try:
        assert run(go()) == 50.0
    finally:
        srv.stop()
    assert core.rows[0]["user"] == "anonymous"
    assert core.rows[0]["role"] == "viewer"
