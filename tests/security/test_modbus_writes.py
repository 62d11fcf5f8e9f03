"""The runtime as a Modbus client writes only its tag map's output registers; it serves nothing.

Over the real path: ``gluedose run CONFIG --plant modbus://…`` (a subprocess) against a Modbus
TCP server that records every request it gets (function code, address, count).
"""

import ast
import asyncio
import struct
import threading
from pathlib import Path

import pytest

import gluedose.runtime
from gluedose.runtime._twin_server import free_port

pytestmark = pytest.mark.integration
WRITE_CODES = {5, 6, 15, 16, 22, 23}  # coil(s), register(s), mask write, read/write multiple
PV_ADDRESS, CV_ADDRESS = 100, 200
CONFIG = f"""
[runtime]
scenario = "plant-scale"
controller = "pi-simc"
period = 0.05
duration = 1.0
[modbus]
device_id = 7
[modbus.pv]
address = {PV_ADDRESS}
table = "input"
[modbus.cv]
address = {CV_ADDRESS}
"""


class RecordingModbusServer:
    """A pymodbus TCP server in its own thread: every request is recorded; reads of the PV
    answer a plausible flow (float32, big-endian words)."""

    def __init__(self, port):
        self.port = port
        self.requests = []
        self._loop = None
        self._srv = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._main, daemon=True)

    def _main(self):
        from pymodbus.server import ModbusTcpServer
        from pymodbus.simulator import DataType, SimData, SimDevice

        pv = struct.unpack(">HH", struct.pack(">f", 5.0))

        async def action(fc, start, address, count, regs, values):
            self.requests.append((fc, address, count, values is not None))
            if values is None and start <= PV_ADDRESS < start + len(regs) - 1:
                regs[PV_ADDRESS - start:PV_ADDRESS - start + 2] = pv

        async def body():
            self._loop = asyncio.get_running_loop()
            dev = SimDevice(id=0, simdata=[SimData(0, count=300, values=0,
                                                   datatype=DataType.REGISTERS)], action=action)
            self._srv = ModbusTcpServer(dev, address=("127.0.0.1", self.port))
            task = asyncio.ensure_future(self._srv.serve_forever())
            for _ in range(500):  # bounded: until the port accepts
                await asyncio.sleep(0.01)
                try:
                    _, w = await asyncio.open_connection("127.0.0.1", self.port)
                    w.close()
                    break
                except OSError:
                    continue
            self._ready.set()
            await task

        asyncio.run(body())

    def __enter__(self):
        self._thread.start()
        assert self._ready.wait(30)
        return self

    def __exit__(self, *exc):
        if self._loop is not None and self._srv is not None:
            fut = asyncio.run_coroutine_threadsafe(self._srv.shutdown(), self._loop)
            fut.result(10)
        self._thread.join(10)


def test_the_runtime_writes_only_the_output_registers_of_its_tag_map(tmp_path, procs):
    cfg = tmp_path / "run.toml"
    cfg.write_text(CONFIG)
    with RecordingModbusServer(free_port()) as plc:
        rt = procs(["run", str(cfg), "--plant", f"modbus://127.0.0.1:{plc.port}",
                    "--out", str(tmp_path / "out")], tmp_path / "run.log")
        assert rt.wait(180) == 0, (tmp_path / "run.log").read_text()[-2000:]
    writes = [(fc, a, n) for fc, a, n, is_write in plc.requests if fc in WRITE_CODES or is_write]
    reads = {(fc, a, n) for fc, a, n, is_write in plc.requests if not is_write}
    assert len(writes) >= 10  # one a period, and the safe value at the end
    assert set(writes) == {(16, CV_ADDRESS, 2)}  # write multiple registers: cv, float32
    assert reads <= {(4, PV_ADDRESS, 2), (3, CV_ADDRESS, 2)}  # the PV; the cv probed at connect


def test_the_runtime_package_serves_no_modbus():
    """Only the twins (test PLCs, ``gluedose twin``: a loop's and the line's) import a Modbus
    server."""
    folder = Path(gluedose.runtime.__file__).parent
    servers = []
    for path in sorted(folder.glob("*.py")):
        for n in ast.walk(ast.parse(path.read_text())):
            names = ([n.module or ""] if isinstance(n, ast.ImportFrom) else
                     [a.name for a in n.names] if isinstance(n, ast.Import) else [])
            if any(m.startswith("pymodbus.server") for m in names):
                servers.append(path.name)
    assert servers == ["_line_modbus.py", "_twin_server.py"]


def test_a_modbus_run_listens_on_no_port(tmp_path, procs):
    psutil = pytest.importorskip("psutil")
    cfg = tmp_path / "run.toml"
    cfg.write_text(CONFIG.replace("duration = 1.0", "duration = 0"))  # until stopped
    with RecordingModbusServer(free_port()) as plc:
        rt = procs(["run", str(cfg), "--plant", f"modbus://127.0.0.1:{plc.port}",
                    "--out", str(tmp_path / "out"), "--log-level", "info"],
                   tmp_path / "run.log")
        n0 = len(plc.requests)
        for _ in range(1200):  # bounded: until the loop runs (writes arrive)
            if sum(1 for r in plc.requests[n0:] if r[0] == 16) >= 5:
                break
            assert rt.p.poll() is None, (tmp_path / "run.log").read_text()[-2000:]
            threading.Event().wait(0.1)
        conns = psutil.Process(rt.p.pid).net_connections(kind="inet")
        rt.stop()
    listening = [c for c in conns if c.status == psutil.CONN_LISTEN]
    assert listening == []
    assert any(c.raddr and c.raddr.port == plc.port for c in conns)
