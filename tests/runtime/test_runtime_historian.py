"""The historian: DESIGN §6 schema, WAL, one transaction per period, SIGKILL safety, export."""

import csv
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import pytest

from gluedose.errors import ConfigError
from gluedose.runtime._historian import SAMPLE_COLUMNS, Historian, export_csv

SCHEMA = {
    "samples": "run loop k t wall sp pv pv_raw cv cv_applied mode status late_ms",
    "events": "run t wall loop kind text",
    "audit": "id wall user role client target old new result prev_hash hash",
}


def write_run(path, n=50):
    h = Historian(path)
    for k in range(n):
        bad = 10 <= k < 15
        h.period("flow", k, k * 0.1, 5.0, None if bad else k * 0.1, float("nan") if bad else
                 k * 0.1, 1.0, 1.0, "substitute" if bad else "auto", 0x200 if bad else 0, 0.05,
                 [("fault", "pv_nan")] if k == 10 else [])
    h.close()
    return h.run


def test_schema_is_exactly_design_section_6(tmp_path):
    write_run(tmp_path / "h.sqlite", 3)
    db = sqlite3.connect(tmp_path / "h.sqlite")
    for table, cols in SCHEMA.items():
        assert [r[1] for r in db.execute(f"pragma table_info({table})")] == cols.split()
    pk = [r[1] for r in db.execute("pragma table_info(samples)") if r[5]]
    assert pk == ["run", "loop", "k"]
    assert db.execute("pragma journal_mode").fetchone()[0] == "wal"


def test_rows_without_gaps_bad_pv_is_null_and_runs_append(tmp_path):
    p = tmp_path / "h.sqlite"
    assert write_run(p) == 1
    assert write_run(p) == 2
    db = sqlite3.connect(p)
    ks = [r[0] for r in db.execute("select k from samples where run = 2 order by k")]
    assert ks == list(range(50))
    row = db.execute("select pv, pv_raw, status, mode, wall from samples where run=1 and k=12"
                     ).fetchone()
    assert row[:4] == (None, None, 0x200, "substitute")
    assert row[4] > 1e9


def test_export_csv_filters_and_names_status_bits(tmp_path):
    p = tmp_path / "h.sqlite"
    write_run(p)
    out, ev = tmp_path / "s.csv", tmp_path / "e.csv"
    n = export_csv(p, out, t_from=0.95, t_to=2.05, events_out=ev)
    rows = list(csv.DictReader(out.read_text().splitlines()))
    assert n == len(rows) == 11
    assert list(rows[0])[:len(SAMPLE_COLUMNS)] == list(SAMPLE_COLUMNS)
    assert rows[1]["status_names"] == "pv_nan"
    assert rows[1]["pv"] == ""
    assert [r["kind"] for r in csv.DictReader(ev.read_text().splitlines())] == ["fault"]


def test_export_of_a_missing_or_foreign_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such historian"):
        export_csv(tmp_path / "none.sqlite", tmp_path / "o.csv")
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("create table x(a)")
    with pytest.raises(ConfigError, match="not a gluedose historian"):
        export_csv(other, tmp_path / "o.csv")
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not a database at all" * 100)
    with pytest.raises(ConfigError, match="not a historian database"):
        export_csv(junk, tmp_path / "o.csv")


def test_sigkill_loses_at_most_the_period_in_flight_and_never_corrupts(tmp_path):
    """A writer at 1 kHz is SIGKILLed: the file opens, passes integrity_check, k has no gap."""
    p = tmp_path / "h.sqlite"
    script = textwrap.dedent(f"""
        import sys, time
        from gluedose.runtime._historian import Historian
        h = Historian({str(p)!r})
        k = 0
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end:
            h.period("flow", k, k * 0.001, 1.0, 2.0, 2.0, 3.0, 3.0, "auto", 0, 0.0)
            if k == 200:
                print("running", flush=True)
            k += 1
            time.sleep(0.001)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "running"
        time.sleep(0.5)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        proc.stdout.close()
    db = sqlite3.connect(p)
    assert db.execute("pragma integrity_check").fetchone()[0] == "ok"
    ks = [r[0] for r in db.execute("select k from samples order by k")]
    assert len(ks) > 200
    assert ks == list(range(len(ks)))
