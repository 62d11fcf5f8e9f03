"""The runtime on a busy machine and at its edges: hogs, freezes, start and stop.

Beside two CPU hogs the test starts and stops itself, over both protocols, a healthy loop
changes no mode (a late reply is a late sample, the control thread and the twin standing in for
a PLC raise their priority); a frozen noisy flowmeter is flagged within a few samples (lockstep:
no timing); a plant that never answers ends the run with one line; a busy port ends the twin
with one line; nothing is claimed that was not written.
"""

import asyncio
import math
import signal
import subprocess
import sys

import pytest
from runtime_io_helpers import free_port, load_json, plant_url, rows, twin_args

from gluedose.errors import ConfigError
from gluedose.runtime import build_settings, run_async

pytestmark = pytest.mark.integration


@pytest.fixture
def hogs():
    """Two busy processes at normal priority, stopped by their own pids."""
    ps = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    yield ps
    for p in ps:
        p.kill()
        p.wait(10)


@pytest.mark.parametrize("protocol", ["opcua", "modbus"])
def test_a_healthy_loop_beside_two_cpu_hogs_changes_no_mode(tmp_path, procs, hogs, protocol):
    port = free_port()
    twin = procs(twin_args(protocol, port, tmp_path / "twin"), tmp_path / "twin.log")
    twin.wait_output("serving", timeout=180)
    out = tmp_path / "out"
    rt = procs(["run", "plant-scale-noise", "--controller", "pi-simc", "--plant",
                plant_url(protocol, port), "--duration", "8", "--out", str(out)],
               tmp_path / "run.log")
    assert rt.wait(300) == 0, (tmp_path / "run.log").read_text()[-3000:]
    assert twin.stop() == 0
    s = load_json(out / "summary.json")
    assert s["samples"] == 800  # one row a period of wall time
    ks = [r[0] for r in rows(out / "history.sqlite", "select k from samples order by k")]
    assert ks == list(range(800))
    if s["priority"] == "normal":  # no permission to raise it: nothing to promise
        pytest.skip("the runtime could not raise its priority here")
    assert s["mode_changes"] == 0, s
    io = s["status_samples"]["io_read"] + s["status_samples"]["io_write"]
    assert io <= 0.02 * s["samples"], s["status_samples"]
    modes = rows(out / "history.sqlite", "select count(*) from events where kind = 'fault'")
    assert modes == [(0,)]


def _freeze_run(tmp_path, start, duration, total):
    """A lockstep run of the noisy twin with a frozen flowmeter; the true flow each period."""
    faults = tmp_path / "freeze.toml"
    faults.write_text(f'[[fault]]\nkind = "frozen"\nstart = {start}\nduration = {duration}\n')
    s = build_settings("plant-scale-noise", controller="improved", clock="lockstep",
                       duration=total, faults=str(faults), out=str(tmp_path / "out"))
    true_flow = []

    def ready(loop):
        twin = loop.link.io.twin
        cycle = loop.cycle

        async def recording(tm):
            await cycle(tm)
            true_flow.append(twin.true_output())

        loop.cycle = recording

    summary = asyncio.run(run_async(s, asyncio.Event(), on_ready=ready))
    db = tmp_path / "out" / "history.sqlite"
    flagged = rows(db, "select min(t) from samples where status & 2")[0][0]
    return summary, flagged, true_flow, s


def test_a_frozen_noisy_flowmeter_is_flagged_within_half_a_second(tmp_path):
    _summary, flagged, _, s = _freeze_run(tmp_path, 45.2, 3.0, 50.0)
    assert s.loop.noise_std == 0.01  # the twin's noise, from the scenario
    assert flagged is not None, "a 3 s freeze never flagged"
    assert 45.2 <= flagged <= 45.7


def test_during_a_long_freeze_the_true_flow_stays_where_it_was(tmp_path):
    _summary, _flagged, flow, s = _freeze_run(tmp_path, 30.0, 12.0, 45.0)
    k0 = round(30.0 / 0.01)
    during = flow[k0:k0 + 1200]
    span = abs(s.scenario.reference.high - s.scenario.reference.low)
    assert max(abs(y - flow[k0]) for y in during) <= 0.02 * span
    assert all(math.isfinite(y) for y in flow)


@pytest.mark.parametrize("plant", ["opc.tcp://127.0.0.1:{port}", "modbus://127.0.0.1:{port}",
                                   "modbus://no-such-host.invalid:502"])
def test_a_plant_that_never_answers_exits_2_with_one_line(tmp_path, procs, plant):
    url = plant.format(port=free_port())
    out = tmp_path / "out"
    rt = procs(["run", "plant-scale", "--plant", url, "--duration", "5", "--connect-timeout",
                "2", "--out", str(out)], tmp_path / "run.log")
    assert rt.wait(180) == 2
    lines = (tmp_path / "run.log").read_text().strip().splitlines()
    errors = [ln for ln in lines if "error" in ln]
    assert errors == [lines[-1]]
    assert "did not answer within 2 s (--connect-timeout)" in errors[0]
    assert url.split("://")[1].split(":")[0] in errors[0]
    assert not (out / "history.sqlite").exists()
    assert not (out / "summary.json").exists()


def test_a_run_stopped_before_the_plant_answered_claims_nothing(tmp_path):
    s = build_settings("plant-scale", plant=f"opc.tcp://127.0.0.1:{free_port()}",
                       duration=5.0, out=str(tmp_path / "out"), connect_timeout=30.0)

    async def main():
        stop = asyncio.Event()
        asyncio.get_running_loop().call_later(0.5, stop.set)
        return await run_async(s, stop)

    summary = asyncio.run(main())
    assert summary["samples"] == 0
    assert summary["wrote"] == []
    assert list((tmp_path / "out").iterdir()) == []


def test_twin_on_a_busy_port_exits_2_with_one_line_and_writes_nothing(tmp_path, procs):
    port = free_port()
    first = procs(twin_args("opcua", port, tmp_path / "a"), tmp_path / "a.log")
    first.wait_output("serving", timeout=180)
    second = procs(twin_args("opcua", port, tmp_path / "b"), tmp_path / "b.log")
    assert second.wait(180) == 2
    lines = (tmp_path / "b.log").read_text().strip().splitlines()
    assert len(lines) == 1
    assert "cannot serve" in lines[0]
    assert "address already in use" in lines[0]
    assert not (tmp_path / "b" / "twin.json").exists()
    assert first.stop(signal.SIGINT) == 0


def test_watchdog_0_is_off_and_speed_needs_a_twin():
    assert build_settings("plant-scale", watchdog=0.0).watchdog is None
    assert build_settings("plant-scale", watchdog=2.5).watchdog == 2.5
    with pytest.raises(ConfigError, match="--watchdog must be a number >= 0"):
        build_settings("plant-scale", watchdog=-1.0)
    with pytest.raises(ConfigError, match="--speed acts on a twin only"):
        build_settings("plant-scale", plant="opc.tcp://10.0.0.5:4840", speed=4.0)
    assert build_settings("plant-scale", plant="opc.tcp://127.0.0.1:4840", speed=4.0).speed == 4
    with pytest.raises(ConfigError, match="--connect-timeout must be a positive number"):
        build_settings("plant-scale", connect_timeout=0.0)
