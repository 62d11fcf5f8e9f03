"""The embedded twin of ``gluedose run``: ``gluedose twin`` in a child process of its own.

A PLC is a machine of its own; so is the twin the runtime starts by default: ``gluedose twin``
(the very command a user runs) in a child process, serving OPC UA on a free loopback port. It
does not share the runtime's interpreter (no lock, no garbage collector in common), it raises
its own priority as the runtime does (it stands in for a controller with a CPU of its own), it
runs in a session of its own (Ctrl-C reaches the runtime, which writes the safe output before it
stops the twin), and it is stopped by its own pid: SIGTERM, then SIGKILL after a bound. It writes
DIR/twin.json when it stops; its log goes to DIR/twin.log.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from gluedose.errors import ConfigError
from gluedose.runtime._config import RunSettings
from gluedose.runtime._twin_server import free_port

STARTUP_S = 120.0  #: [s] bound of the child's start (imports, the plant's matrices, the server)


class TwinProcess:
    """``gluedose twin`` for one run (module docstring).

    Parameters
    ----------
    s : RunSettings
        The run (scenario, faults, watchdog, speed, safe value, output folder).
    no_disturbance : bool
        The twin plays the plant and the flowmeter noise only (the step test).
    """

    def __init__(self, s: RunSettings, *, no_disturbance: bool = False) -> None:
        self.port = free_port()
        self.url = f"opc.tcp://127.0.0.1:{self.port}/"
        self.out = Path(s.out)
        args = [sys.executable, "-m", "gluedose", "twin", s.scenario_ref,
                "--opcua", f"opc.tcp://127.0.0.1:{self.port}", "--speed", repr(s.speed),
                "--watchdog", repr(s.watchdog or 0.0), "--safe-value", repr(s.loop.u_safe),
                "--priority", s.priority, "--out", str(self.out), "--log-level", "warning"]
        if s.faults is not None:
            args += ["--faults", s.faults.source]
        if no_disturbance:
            args.append("--no-disturbance")
        self.args = args
        self.proc: subprocess.Popen[bytes] | None = None
        self.log_path = self.out / "twin.log"

    def start(self) -> None:
        """Start the child (it serves once its port accepts; the link waits for that)."""
        self.out.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("wb") as logf:
            self.proc = subprocess.Popen(self.args, stdout=logf, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, start_new_session=True)

    def check(self) -> None:
        """ConfigError if the child has died (with the last line it logged)."""
        if self.proc is not None and self.proc.poll() is not None:
            raise ConfigError(f"the embedded twin exited with status {self.proc.returncode}: "
                              f"{self._last_line()}")

    def ready(self) -> bool:
        """Whether the child says it serves (its first line); ConfigError if it died."""
        self.check()
        try:
            return "serving" in self.log_path.read_text("utf-8", "replace")
        except OSError:
            return False

    def _last_line(self) -> str:
        try:
            lines = [ln for ln in self.log_path.read_text("utf-8", "replace").splitlines()
                     if ln.strip()]
        except OSError:
            return "(no log)"
        return lines[-1] if lines else "(no output)"

    def stop(self, timeout: float = 10.0) -> None:
        """SIGTERM (the twin writes twin.json), then SIGKILL after ``timeout`` seconds."""
        p = self.proc
        if p is None or p.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.kill(p.pid, signal.SIGTERM)
        end = time.monotonic() + timeout
        while p.poll() is None and time.monotonic() < end:
            time.sleep(0.02)
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGKILL)
            p.wait(5.0)
