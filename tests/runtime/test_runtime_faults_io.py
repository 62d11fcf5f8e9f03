"""Fault injection over the real I/O path: a twin process, the runtime process, loopback, BOTH
protocols (docs/runtime.md, issue 11 item 7).

Each test asserts, from the historian: the status bits during the fault, the output never
outside its limits, no gap in k, the return to auto after recovery without a bump, and the
events logged. Plant time runs 4× wall time (``--speed 4``) to keep them short; nothing here
asserts timing. Fault windows are plant time of the twin, whose clock starts at the first
command and then runs 4× wall time: a row's plant time is 4·(wall − wall of the first good
write), which stays right when an overrun re-anchors the runtime's schedule.
"""

import itertools
import signal
import time

import pytest
from runtime_io_helpers import free_port, load_json, plant_url, rows, twin_args, wait_rows

pytestmark = pytest.mark.integration

U_MIN, U_MAX = -15.0, 35.0
SPAN = U_MAX - U_MIN
BITS = {"pv_limit": 0x1, "pv_frozen": 0x2, "pv_spike": 0x4, "io_read": 0x8, "pv_nan": 0x200,
        "cv_readback": 0x20}
FAULTS = """
[[fault]]
kind = "nan"
start = 3.0
duration = 0.5
[[fault]]
kind = "frozen"
start = 5.0
duration = 1.0
[[fault]]
kind = "spike"
start = 7.0
duration = 0.3
value = 20.0
[[fault]]
kind = "out-of-range"
start = 9.0
duration = 0.5
[[fault]]
kind = "pump-stuck"
start = 11.0
duration = 1.0
value = 30.0
[[fault]]
kind = "slow"
start = 13.0
duration = 1.0
value = 0.1
[[fault]]
kind = "link-down"
start = 16.0
duration = 5.0
"""
CONFIG = """
[runtime]
scenario = "plant-scale-noise"
controller = "pi-simc"
period = 0.05
duration = {duration}
speed = 4.0
[loop]
frozen_samples = 5
recover_samples = 5
readback_samples = 3
[io]
timeout = 0.008
"""
# fault: (bit it must raise, plant-time window, back in auto by); pump-stuck is checked apart
# (bit cv_readback from the pump's readback; the PV stays good, the mode auto). A PV fault
# recovers after recover_samples (0.25 s); a link fault after the reconnect (backoff ≤ 0.5 s
# wall = 2 s plant at speed 4) and recover_samples.
EXPECT = {
    "nan": ("pv_nan", 3.0, 3.5, 4.0), "frozen": ("pv_frozen", 5.0, 6.0, 6.5),
    "spike": ("pv_spike", 7.0, 7.3, 7.8), "out-of-range": ("pv_limit", 9.0, 9.5, 10.0),
    "slow": ("io_read", 13.0, 14.0, 15.5), "link-down": ("io_read", 16.0, 21.0, 23.5),
}
SLACK = 0.4  # [s] plant time: alignment of the two clocks, recovery samples


def history(out):
    db = out / "history.sqlite"
    samples = rows(db, "select k, t, pv, cv, cv_applied, mode, status, wall from samples "
                       "where run = 1 order by k")
    events = rows(db, "select t, kind, text, wall from events where run = 1 order by rowid")
    return samples, events


def check_common(samples, events):
    ks = [r[0] for r in samples]
    assert ks == list(range(len(ks))), "gap in k"
    assert all(U_MIN <= r[4] <= U_MAX for r in samples), "output outside its limits"
    assert next(e for e in events if e[1] == "mode")[2].startswith("start:")
    # every return to auto is bumpless: the first automatic output continues the applied one
    for prev, row in itertools.pairwise(samples):
        if row[5] == "auto" and prev[5] == "substitute":
            assert abs(row[4] - prev[4]) <= 0.05 * SPAN, f"bump at k={row[0]}"


def plant_times(samples, events, speed=4.0):
    """Twin plant time of every row (and event): 0 at the first good write, then speed·wall."""
    wall0 = next(r[7] for r in samples if r[6] & 0x18 == 0)
    return ([((*r[:1], speed * (r[7] - wall0), *r[2:])) for r in samples],
            [(speed * (e[3] - wall0), *e[1:3]) for e in events])


@pytest.mark.parametrize("protocol", ["opcua", "modbus"])
def test_fault_schedule_over_the_wire(tmp_path, procs, protocol):
    port = free_port()
    (tmp_path / "faults.toml").write_text(FAULTS)
    (tmp_path / "run.toml").write_text(CONFIG.format(duration=24.0))
    twin = procs(twin_args(protocol, port, tmp_path / "twin", "--faults",
                           str(tmp_path / "faults.toml"), "--speed", "4"), tmp_path / "twin.log")
    twin.wait_output("serving")
    rt = procs(["run", str(tmp_path / "run.toml"), "--plant", plant_url(protocol, port),
                "--out", str(tmp_path / "out")], tmp_path / "run.log")
    assert rt.wait(90) == 0, (tmp_path / "run.log").read_text()[-3000:]
    assert twin.stop() == 0
    samples, events = history(tmp_path / "out")
    check_common(samples, events)
    samples, events = plant_times(samples, events)
    t0 = 0.0
    for kind, (bit, start, end, back) in EXPECT.items():
        window = [r for r in samples if start - SLACK <= r[1] - t0 <= end + SLACK]
        hit = [r for r in window if r[6] & BITS[bit]]
        assert hit, f"{kind}: no {bit} in the historian during the fault"
        assert all(r[2] is None for r in hit), f"{kind}: a bad PV reached the controller"
        assert any(r[5] == "substitute" for r in window), f"{kind}: no fault reaction"
        returned = [r for r in samples if end <= r[1] - t0 <= back and r[5] == "auto"]
        assert returned, f"{kind}: not back in auto by plant time {back} s"
    stuck = [r for r in samples if 11.0 <= r[1] - t0 <= 12.0]
    assert all(r[6] & 0x20F == 0 for r in stuck)  # the PV stays valid while the pump is stuck
    assert all(r[5] == "auto" for r in stuck)
    flagged = [r for r in samples if r[6] & BITS["cv_readback"]]
    assert flagged, "pump stuck at 30: no cv_readback in the historian"
    assert all(11.0 - SLACK <= r[1] - t0 <= 12.0 + SLACK for r in flagged), \
        [round(r[1] - t0, 2) for r in flagged]
    assert {"cv_readback"} <= {t for e in events if e[1] == "fault" for t in e[2].split(", ")}
    kinds = {e[1] for e in events}
    assert {"mode", "fault", "fault-cleared", "reconnect", "alarm", "watchdog"} <= kinds
    reconnect_after_link = [e for e in events if e[1] == "reconnect" and e[0] - t0 >= 20.5]
    assert reconnect_after_link, "no reconnect after the link came back"
    rep = load_json(tmp_path / "twin" / "twin.json")
    assert all(f["applied"] for f in rep["faults"]), rep["faults"]
    assert rep["watchdog_trips"], "5 s of link-down (1.25 s wall) must trip the 1 s watchdog"
    summary = load_json(tmp_path / "out" / "summary.json")
    assert summary["samples"] == len(samples) == 480
    assert summary["reconnects"] >= 1
    assert summary["mode_changes"] >= 12
    for bit in ("pv_nan", "pv_frozen", "pv_spike", "pv_limit", "io_read", "cv_readback"):
        assert summary["status_samples"][bit] > 0


@pytest.mark.parametrize("protocol", ["opcua", "modbus"])
def test_twin_killed_and_restarted(tmp_path, procs, protocol):
    port = free_port()
    (tmp_path / "run.toml").write_text(CONFIG.format(duration=0.0))  # until stopped
    twin = procs(twin_args(protocol, port, tmp_path / "twin1", "--speed", "4"),
                 tmp_path / "twin1.log")
    twin.wait_output("serving")
    out = tmp_path / "out"
    db = out / "history.sqlite"
    rt = procs(["run", str(tmp_path / "run.toml"), "--plant", plant_url(protocol, port),
                "--out", str(out)], tmp_path / "run.log")
    wait_rows(db, 40)
    twin.stop(signal.SIGKILL)
    killed_at = time.time()
    time.sleep(0.5)
    twin2 = procs(twin_args(protocol, port, tmp_path / "twin2", "--speed", "4"),
                  tmp_path / "twin2.log")
    twin2.wait_output("serving")
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end and not rows(
            db, "select 1 from events where kind = 'reconnect' and wall > ?", (killed_at,)):
        time.sleep(0.1)
    time.sleep(1.5)
    rt.send(signal.SIGINT)
    assert rt.wait(60) == 0, (tmp_path / "run.log").read_text()[-3000:]
    assert twin2.stop() == 0
    samples, events = history(out)
    check_common(samples, events)
    back = [e for e in events if e[1] == "reconnect" and e[3] > killed_at]
    assert back, f"no reconnect event: {events[-12:]}"
    lost = [r for r in samples if r[6] & 0x8 and killed_at < r[7] < back[0][3]]
    assert lost, "no io_read while the twin was dead"
    assert all(r[2] is None for r in lost)
    # the first fault_samples (3) of them may still be late samples in auto, then substitute
    assert all(r[5] == "substitute" for r in lost[3:])
    assert any(r[5] == "substitute" for r in lost)
    assert any(e[1] == "alarm" and e[2].startswith("link unack high: link to ") for e in events)
    # back in auto within 1 s (wall) of the reconnect (a lone later timeout may flag a row)
    auto = [r for r in samples if r[7] >= back[0][3] and r[5] == "auto"]
    assert auto, "never back in auto"
    assert auto[0][7] - back[0][3] < 1.0
    assert load_json(out / "summary.json")["reconnects"] >= 1


@pytest.mark.parametrize("protocol", ["opcua", "modbus"])
def test_runtime_sigkill_leaves_a_readable_history_and_trips_the_twin_watchdog(
        tmp_path, procs, protocol):
    port = free_port()
    (tmp_path / "run.toml").write_text(CONFIG.format(duration=0.0))  # until stopped
    twin = procs(twin_args(protocol, port, tmp_path / "twin", "--speed", "4", "--watchdog",
                           "0.5"), tmp_path / "twin.log")
    twin.wait_output("serving")
    out = tmp_path / "out"
    rt = procs(["run", str(tmp_path / "run.toml"), "--plant", plant_url(protocol, port),
                "--out", str(out)], tmp_path / "run.log")
    wait_rows(out / "history.sqlite", 60)
    rt.stop(signal.SIGKILL)
    killed_at = time.time()
    time.sleep(1.2)  # > the twin's 0.5 s watchdog
    assert twin.stop() == 0
    db = out / "history.sqlite"
    assert rows(db, "pragma integrity_check") == [("ok",)]
    ks = [r[0] for r in rows(db, "select k from samples order by k")]
    assert len(ks) >= 60
    assert ks == list(range(len(ks)))
    last_wall = rows(db, "select max(wall) from samples")[0][0]
    assert killed_at - last_wall < 0.5  # at most the period in flight is lost
    assert not (out / "summary.json").exists()  # SIGKILL: nothing after the kill
    rep = load_json(tmp_path / "twin" / "twin.json")
    assert len(rep["watchdog_trips"]) == 1
    assert rep["pump"] == 0.0
    assert rep["watchdog_trips"][0]["wall"] >= killed_at - 0.1
