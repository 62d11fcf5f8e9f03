"""The SQLite store over the real file: the contract schema, runs, the audit chain, a SIGKILL
that loses nothing reported written, retention with a simulated clock, and a full disk."""

import contextlib
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from helpers import FakeClock, feed, signal_rows, wait_written

from gluedose.historian import (
    SAMPLE_COLUMNS,
    HistorianConfig,
    Writer,
    open_historian,
    open_reader,
    open_store,
    verify_audit,
)

SCHEMA = {
    "samples": "run loop k t wall sp pv pv_raw cv cv_applied mode status late_ms",
    "events": "run t wall loop kind text",
    "audit": "id wall user role client target old new result prev_hash hash",
}
DEV = {"pv": 0.05, "pv_raw": 0.05, "cv": 0.5, "cv_applied": 0.5, "sp": 0.0, "late_ms": 1.0,
       "wall": 0.01}


def test_schema_is_the_contract_and_runs_append(tmp_path):
    p = tmp_path / "h.sqlite"
    for expect in (1, 2):
        h = open_historian(f"sqlite:///{p}")
        feed(h, signal_rows(50))
        h.close()
        assert h.run == expect
    db = sqlite3.connect(p)
    for table, cols in SCHEMA.items():
        assert [r[1] for r in db.execute(f"pragma table_info({table})")] == cols.split()
    assert [r[1] for r in db.execute("pragma table_info(samples)") if r[5]] == \
        ["run", "loop", "k"]
    assert db.execute("pragma journal_mode").fetchone()[0] == "wal"
    assert [r[0] for r in db.execute("select k from samples where run = 2 order by k")] == \
        list(range(50))
    pv, status, mode = db.execute("select pv, status, mode from samples where k = 0").fetchone()
    assert pv is not None
    assert status == 0x4
    assert mode == "auto"


def test_audit_rows_are_chained_and_every_tampering_is_named(tmp_path):
    p = tmp_path / "h.sqlite"
    h = open_historian(p)
    for i in range(6):
        h.audit("ann", "operator", "hmi", "flow/Setpoint", str(i), str(i + 1),
                "ok" if i != 3 else "refused: role")
    h.close()
    reader = open_reader(p)
    rows = list(reader.audit_rows())
    reader.close()
    check = verify_audit(rows)
    assert check.ok
    assert check.rows == 6
    assert check.head == rows[-1][10]
    assert [r[0] for r in rows] == list(range(1, 7))

    def bad(rows_):
        return verify_audit(rows_)

    changed = [list(r) for r in rows]
    changed[2][7] = "600"  # row 3's new value
    assert bad(changed).bad_id == 3
    assert "changed" in bad(changed).reason
    deleted = rows[:2] + rows[3:]
    assert bad(deleted).bad_id == 3
    assert "deleted" in bad(deleted).reason
    replaced = [list(r) for r in rows]
    replaced[3][1] += 1.0  # a forged row 4 with a hash recomputed from its own fields
    from gluedose.historian import chain_hash

    replaced[3][10] = chain_hash(*replaced[3][:10])
    assert bad(replaced).bad_id == 5
    assert "inserted or replaced" in bad(replaced).reason
    assert bad(rows[1:]).bad_id == 1
    assert not verify_audit(rows[:-1], expect_head=check.head).ok
    # a second run continues the same chain
    h = open_historian(p)
    h.audit("bob", "engineer", "opcua", "flow/Tuning/kp", "1", "2", "ok")
    h.close()
    reader = open_reader(p)
    assert verify_audit(reader.audit_rows()).rows == 7
    reader.close()


def test_sigkill_loses_no_period_the_writer_reported_written(tmp_path):
    """The child prints k once the writer says k is committed (backlog 0); it is killed at
    once: k must be in the file. Fails if commits are batched (e.g. every 10th period)."""
    p = tmp_path / "h.sqlite"
    script = textwrap.dedent(f"""
        import time
        from gluedose.historian import open_historian
        h = open_historian({str(p)!r})
        for k in range(100000):
            h.period("flow", k, k * 0.01, 1.0, 2.0, 2.0, 3.0, 3.0, "auto", 0, 0.0,
                     [("fault", "x")] if k % 7 == 0 else [])
            end = time.monotonic() + 20
            while h.health().backlog and time.monotonic() < end:
                time.sleep(0.0002)
            print(k, flush=True)
    """)
    for target in (137, 251):
        db_path = tmp_path / f"h{target}.sqlite"
        proc = subprocess.Popen([sys.executable, "-c", script.replace(str(p), str(db_path))],
                                stdout=subprocess.PIPE, text=True)
        try:
            for line in proc.stdout:
                if int(line) == target:
                    os.kill(proc.pid, signal.SIGKILL)
                    break
            proc.wait(20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(20)
            proc.stdout.close()
        db = sqlite3.connect(db_path)
        assert db.execute("pragma integrity_check").fetchone()[0] == "ok"
        ks = [r[0] for r in db.execute("select k from samples order by k")]
        assert ks[: target + 1] == list(range(target + 1))  # the reported row is there
        assert len(ks) <= target + 2
        n_ev = db.execute("select count(*) from events where t <= ?", (target * 0.01,)
                          ).fetchone()[0]
        assert n_ev == target // 7 + 1  # its events too (same transaction)


def archived_history(tmp_path, minutes=3, null_every=0):
    clock = FakeClock()
    cfg = HistorianConfig(retain_raw=3600.0, retain=86400.0, deviations=DEV)
    store = open_store(tmp_path / "h.sqlite", cfg)
    w = Writer(store, clock=clock, maintain=False)
    rows = signal_rows(minutes * 6000 + 1234, null_every=null_every)
    for i in range(0, len(rows), 500):  # wall advances 5 s per 500 periods
        feed(w, rows[i:i + 500], events={k: [("fault", f"f{k}")] for k in range(i, i + 500)
                                         if k % 4000 == 0})
        wait_written(w)
        clock.now += 5.0
    return w, store, clock, rows, cfg


def test_retention_archives_old_minutes_and_reads_stay_transparent(tmp_path):
    w, store, clock, rows, cfg = archived_history(tmp_path, null_every=500)
    assert store.maintain(clock(), w.run) is False  # nothing is an hour old yet
    # batch i (500 periods, t = 5 i … 5 i + 5 s) was written at wall 1.7e9 + 5 i: the first
    # 24 batches (the first two minutes of t) are older than an hour at this time
    clock.now = 1.7e9 + 3600.0 + 118.0
    units = 0
    while store.maintain(clock(), w.run):
        units += 1
        assert units < 100
    assert units == 2  # whole minutes of t, one bounded unit a call
    w.close()
    db = sqlite3.connect(tmp_path / "h.sqlite")
    raw_k0 = db.execute("select min(k) from samples").fetchone()[0]
    assert raw_k0 == 12000
    assert db.execute("select count(*) from archive").fetchone()[0] == 2
    reader = open_reader(tmp_path / "h.sqlite")
    chunks = list(reader.samples(w.run, "flow", regular=True))
    got = [r for c in chunks for r in c.rows]
    assert {c.resolution for c in chunks} == {"compressed", "raw"}
    assert [r[2] for r in got] == list(range(len(rows)))
    i = {c: j for j, c in enumerate(SAMPLE_COLUMNS)}
    for name, j in (("sp", 2), ("pv", 3), ("pv_raw", 4), ("cv", 5), ("cv_applied", 6)):
        a = np.array([np.nan if r[j] is None else r[j] for r in rows], float)
        b = np.array([np.nan if g[i[name]] is None else g[i[name]] for g in got], float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), name
        ok = np.isfinite(a)
        assert np.max(np.abs(a[ok] - b[ok])) <= cfg.deviation(name) * (1 + 1e-9) + 1e-12, name
    assert [g[i["mode"]] for g in got] == [r[7] for r in rows]
    assert [g[i["status"]] for g in got] == [r[8] for r in rows]
    t = np.array([g[i["t"]] for g in got])
    assert np.max(np.abs(t - np.arange(len(rows)) * 0.01)) < 1e-9
    # a span inside the archive, at the archived points: fewer rows, all compressed
    part = list(reader.samples(w.run, "flow", 10.0, 50.0))
    assert {c.resolution for c in part} == {"compressed"}
    assert 0 < sum(len(c) for c in part) < 4000 / 5
    # 1 s aggregates over both parts, computed from the raw rows
    agg = [r for c in reader.samples(w.run, "flow", resolution="1s") for r in c.rows]
    assert [r[2] for r in agg] == [float(s) for s in range(len(rows) // 100 + 1)]
    pv = np.array([np.nan if r[3] is None else r[3] for r in rows], float)
    cols = next(iter(reader.samples(w.run, "flow", resolution="1s"))).columns
    for s in (5, 130, 150):
        v = pv[s * 100:(s + 1) * 100]
        row = agg[s]
        assert row[cols.index("n")] == 100
        assert row[cols.index("pv_mean")] == pytest.approx(np.nanmean(v), rel=1e-6)
        assert row[cols.index("pv_max")] == pytest.approx(np.nanmax(v), rel=1e-6)
        assert row[cols.index("status")] == np.bitwise_or.reduce([r[8] for r in
                                                                  rows[s * 100:(s + 1) * 100]])
    with pytest.raises(Exception, match="compressed"):
        list(reader.samples(w.run, "flow", resolution="raw"))
    info = reader.runs()[0]
    assert info.samples == len(rows)
    assert info.raw_from == pytest.approx(120.0)
    assert info.faults == 5
    reader.close()


def test_archive_and_events_expire_after_retain_audit_never(tmp_path):
    w, store, clock, _rows, _cfg = archived_history(tmp_path, minutes=2)
    w.audit("ann", "operator", "hmi", "flow/Setpoint", "1", "2", "ok")
    wait_written(w)
    clock.now += 86400.0 * 2
    n = 0
    while store.maintain(clock(), w.run + 1):
        n += 1
        assert n < 100
    w.close()
    db = sqlite3.connect(tmp_path / "h.sqlite")
    assert db.execute("select count(*) from samples").fetchone()[0] == 0
    assert db.execute("select count(*) from archive").fetchone()[0] == 0
    assert db.execute("select count(*) from events").fetchone()[0] == 0
    assert db.execute("select count(*) from audit").fetchone()[0] == 1


def test_background_retention_runs_in_the_writers_idle_time(tmp_path):
    clock = FakeClock()
    h = open_historian(tmp_path / "h.sqlite", HistorianConfig(retain_raw=60.0), clock=clock)
    feed(h, signal_rows(7000))
    wait_written(h)
    clock.now += 3600.0
    h.event("flow", 70.0, "mode", "a later event")  # the run has moved on
    db = sqlite3.connect(tmp_path / "h.sqlite")
    for _ in range(400):
        if db.execute("select count(*) from archive").fetchone()[0]:
            break
        import time

        time.sleep(0.025)
    h.close()
    assert db.execute("select count(*) from archive").fetchone()[0] >= 1
    assert db.execute("select min(k) from samples").fetchone()[0] == 6000


@contextlib.contextmanager
def tiny_filesystem(path, size="2m"):
    path.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                   check=True)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def fill(path):
    """Fill the filesystem of ``path`` to the last byte; return the filler file."""
    filler = path / "filler"
    with filler.open("wb", buffering=0) as f, contextlib.suppress(OSError):
        while True:
            f.write(b"\0" * 4096)
    return filler


def test_a_full_disk_buffers_counts_overflow_and_writes_the_backlog_in_order(tmp_path):
    import time

    with tiny_filesystem(tmp_path / "fs") as fs:
        h = open_historian(fs / "h.sqlite", HistorianConfig(buffer_rows=600))
        rows = signal_rows(3000)
        feed(h, rows[:200])
        wait_written(h)
        filler = fill(fs)
        k = 200
        end = time.monotonic() + 30
        while not h.health().failing and time.monotonic() < end:  # until SQLite says full
            feed(h, rows[k:k + 10])
            k += 10
            time.sleep(0.002)
        assert h.health().failing
        assert "full" in h.health().last_error
        before = k
        feed(h, rows[k:k + 1500])  # the loop goes on: 1500 more periods, the buffer holds 600
        k += 1500
        health = h.health()
        assert health.overflowed > 0
        assert health.buffered <= 600
        filler.unlink()
        wait_written(h, 60)  # the backlog goes in once the store accepts again
        feed(h, rows[k:k + 100])
        k += 100
        wait_written(h, 60)
        assert not h.health().failing
        h.close()
        db = sqlite3.connect(fs / "h.sqlite")
        ks = [r[0] for r in db.execute("select k from samples order by k")]
        lost = h.health().overflowed
        assert len(ks) + lost == k  # every period is in the file or counted as lost
        assert ks[:before] == list(range(before))  # the buffered ones in order, no gap
        assert ks[-100:] == list(range(k - 100, k))
        text = db.execute("select text from events where kind = 'historian'").fetchone()[0]
        assert text.startswith(f"{lost} rows dropped")
        db.close()
