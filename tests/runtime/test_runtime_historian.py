"""The runtime's historian (gluedose.historian behind the runner's ``Historian(path)``): the
contract schema, no gaps, NULL for a bad PV, runs appended, the CSV export, and a real lockstep
run read back through ``gluedose history``."""

import csv
import sqlite3

import pytest

from gluedose.cli.__main__ import main
from gluedose.errors import ConfigError
from gluedose.runtime import Historian, export_csv
from gluedose.runtime._historian import SAMPLE_COLUMNS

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


def test_schema_is_the_contract(tmp_path):
    write_run(tmp_path / "h.sqlite", 3)
    db = sqlite3.connect(tmp_path / "h.sqlite")
    for table, cols in SCHEMA.items():
        assert [r[1] for r in db.execute(f"pragma table_info({table})")] == cols.split()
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
    assert {r["resolution"] for r in rows} == {"raw"}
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


def test_a_lockstep_run_is_listed_and_exported_by_gluedose_history(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "plant-scale", "--controller", "pi-simc", "--clock", "lockstep",
                 "--duration", "5", "--out", str(out)]) == 0
    db = out / "history.sqlite"
    capsys.readouterr()
    assert main(["history", str(db)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].split()[:6] == ["run", "loop", "scenario", "kind", "start", "samples"]
    run, loop, scenario, kind, _day, _time, samples, faults, raw = table[2].split()
    assert (run, loop, scenario, kind, samples, faults, raw) == \
        ("1", "flow", "plant-scale", "pi-simc", "500", "0", "0")
    assert main(["history", f"sqlite:///{db}", "--csv", str(tmp_path / "s.csv"), "--from",
                 "1", "--to", "2"]) == 0
    assert "101 rows; resolution: raw 101" in capsys.readouterr().out
    for args, what in ((["--from", "50", "--to", "45"], "after --to"),
                       (["--run", "5"], "no run 5"), (["--loop", "nope"], "no loop 'nope'"),
                       (["--from", "100"], "no samples")):
        assert main(["history", str(db), *args, "--csv", str(tmp_path / "x.csv")]) == 2
        err = capsys.readouterr().err.strip()
        assert what in err
        assert len(err.splitlines()) == 1
    assert main(["audit", "verify", str(db)]) == 0
