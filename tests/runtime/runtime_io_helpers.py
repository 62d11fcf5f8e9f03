"""Helpers of the runtime's integration tests: processes started and stopped by their own pid.

Every wait is bounded; every process a test starts is stopped (SIGINT, then SIGKILL) by pid.
Network: 127.0.0.1 only, ports chosen free at run time.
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

GLUEDOSE = [sys.executable, "-m", "gluedose"]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Proc:
    """A gluedose subprocess with its output in a file."""

    def __init__(self, args, log: Path):
        self.log = log
        self._f = log.open("w")
        self.p = subprocess.Popen([*GLUEDOSE, *args], stdout=self._f, stderr=subprocess.STDOUT,
                                  text=True)

    def wait_output(self, text, timeout=60.0):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if text in self.log.read_text():
                return
            if self.p.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{text!r} not seen in {timeout} s: {self.log.read_text()[-2000:]}")

    def send(self, sig):
        if self.p.poll() is None:
            os.kill(self.p.pid, sig)

    def stop(self, sig=signal.SIGINT, timeout=30.0):
        self.send(sig)
        try:
            self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            os.kill(self.p.pid, signal.SIGKILL)
            self.p.wait(10)
        self._f.close()
        return self.p.returncode

    def wait(self, timeout):
        try:
            return self.p.wait(timeout)
        finally:
            if self.p.poll() is None:
                os.kill(self.p.pid, signal.SIGKILL)
                self.p.wait(10)
            self._f.close()


@pytest.fixture
def procs():
    """Start gluedose processes; all are stopped at the end of the test."""
    started = []

    def start(args, log):
        p = Proc(args, log)
        started.append(p)
        return p

    yield start
    for p in started:
        if p.p.poll() is None:
            p.stop(signal.SIGKILL, 10)
        if not p._f.closed:
            p._f.close()


def twin_args(protocol, port, out, *extra):
    """A twin standing in for a PLC: a CPU of its own, i.e. a raised priority (where allowed)."""
    where = ["--opcua", f"opc.tcp://127.0.0.1:{port}"] if protocol == "opcua" else \
        ["--modbus", f"127.0.0.1:{port}"]
    return ["twin", "plant-scale-noise", *where, "--out", str(out), "--priority", "fifo", *extra]


def plant_url(protocol, port):
    return f"opc.tcp://127.0.0.1:{port}" if protocol == "opcua" else f"modbus://127.0.0.1:{port}"


def rows(db_path, sql, args=()):
    db = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=5)
    try:
        return db.execute(sql, args).fetchall()
    finally:
        db.close()


def wait_rows(db_path, n, timeout=60.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if Path(db_path).exists():
            try:
                if rows(db_path, "select count(*) from samples")[0][0] >= n:
                    return
            except sqlite3.OperationalError:
                pass
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} rows in {db_path} after {timeout} s")


def load_json(path):
    return json.loads(Path(path).read_text())
