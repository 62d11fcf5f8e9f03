"""``gluedose run --serve`` end to end: the real runner, its OPC UA server, a secure client.

An operator's setpoint write reaches the loop (the historian's ``sp``), a NaN is refused with the
loop unchanged, a tuning write by an operator is refused, every attempt is a hash-chained audit
row that ``gluedose audit verify`` accepts, and the server stops with the run.
"""

import asyncio
import math
import shutil
import signal
import subprocess
import sys

import pytest
from asyncua import ua
from runtime_io_helpers import free_port, rows, wait_rows
from security_pki import make_client_cert, secure_client

from gluedose.security import add_user

pytestmark = pytest.mark.integration
NS = 2


def test_an_operator_writes_the_setpoint_of_the_running_loop(tmp_path, procs):
    users = tmp_path / "users.toml"
    add_user(users, "olga", "operator", "operator pass 1")
    pki = tmp_path / "pki"
    (pki / "trusted").mkdir(parents=True)
    cert = make_client_cert(tmp_path / "client", "scada")
    shutil.copy(cert[0], pki / "trusted" / "scada.der")
    port = free_port()
    out = tmp_path / "out"
    rt = procs(["run", "plant-scale-noise", "--controller", "pi-simc", "--period", "0.05",
                "--duration", "0", "--serve", f"opc.tcp://127.0.0.1:{port}", "--users",
                str(users), "--pki", str(pki), "--out", str(out)], tmp_path / "run.log")
    wait_rows(out / "history.sqlite", 20, timeout=300)
    url = f"opc.tcp://127.0.0.1:{port}"

    async def client_session():
        c = await secure_client(url, pki / "own" / "server_cert.der", cert, user="olga",
                                password="operator pass 1")
        try:
            sp = c.get_node(f"ns={NS};s=Loops/flow/Setpoint")
            await sp.write_value(ua.DataValue(ua.Variant(4.0, ua.VariantType.Double)))
            with pytest.raises(ua.UaStatusCodeError, match="BadOutOfRange"):
                await sp.write_value(ua.DataValue(ua.Variant(math.nan, ua.VariantType.Double)))
            tuning = await c.get_node(f"ns={NS};s=Loops/flow/Tuning").get_children()
            with pytest.raises(ua.UaStatusCodeError, match="BadUserAccessDenied"):
                await tuning[0].write_value(ua.DataValue(ua.Variant(1.0,
                                                                    ua.VariantType.Double)))
        finally:
            await c.disconnect()

    asyncio.run(asyncio.wait_for(client_session(), 120))
    db = out / "history.sqlite"
    for _ in range(600):  # bounded: the setpoint reaches the loop at its next period
        if rows(db, "select count(*) from samples where sp = 4.0")[0][0] > 0:
            break
        subprocess.run(["sleep", "0.1"], check=True)
    assert rows(db, "select count(*) from samples where sp = 4.0")[0][0] > 0
    rt.send(signal.SIGINT)
    assert rt.wait(120) == 0, (tmp_path / "run.log").read_text()[-3000:]
    audit = rows(db, "select user, role, target, result from audit order by id")
    assert [a[:3] for a in audit] == [("olga", "operator", "Loops/flow/Setpoint")] * 2 + \
        [("olga", "operator", audit[2][2])]
    assert audit[0][3] == "Good"
    assert audit[1][3].startswith("BadOutOfRange")
    assert audit[2][3].startswith("BadUserAccessDenied")
    assert not any(math.isnan(r[0]) for r in rows(db, "select sp from samples") if r[0])
    ok = subprocess.run([sys.executable, "-m", "gluedose", "audit", "verify", str(db)],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stdout + ok.stderr
