"""Reading step tests: CSV and the historian of docs/runtime.md, and every bad-data case.

Bad data must be a ConfigError with one line that says what is wrong (the CLI turns it into
exit status 2): too short, no excitation, NaN rows, time not increasing or not regular,
missing columns, an unknown loop, a NULL applied input.
"""

import sqlite3

import numpy as np
import pytest

from gluedose.errors import ConfigError
from gluedose.identification import identify, identify_data, load_data, read_historian
from gluedose.plants import LinearModel

MODEL = LinearModel((2.0,), (8.0, 1.0), 1.55)
SCHEMA = """CREATE TABLE samples(run INTEGER, loop TEXT, k INTEGER, t REAL, wall REAL, sp REAL,
    pv REAL, pv_raw REAL, cv REAL, cv_applied REAL, mode TEXT, status INTEGER, late_ms REAL,
    PRIMARY KEY (run, loop, k))"""


@pytest.fixture
def record(make_step):
    return make_step(MODEL, 0.1, 120.0, t_step=10.0)


def write_csv(path, t, u, y, header="t,u,y"):
    rows = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}"
                     for a, b, c in zip(t, u, y, strict=True))
    path.write_text(header + "\n" + rows + "\n")
    return path


def write_historian(path, t, u, y, loops=("flow",), runs=(1,), pv_null=()):
    con = sqlite3.connect(path)
    con.execute(SCHEMA)
    for run in runs:
        for loop in loops:
            for k, (tk, uk, yk) in enumerate(zip(t, u, y, strict=True)):
                pv = None if k in pv_null else float(yk)
                con.execute("INSERT INTO samples VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)",
                            (run, loop, k, float(tk), 0.0, 0.0, pv, pv, float(uk), float(uk),
                             "manual", 0, 0.1))
    con.commit()
    con.close()
    return path


def test_csv_round_trip_gives_the_model(tmp_path, record):
    data = load_data(write_csv(tmp_path / "s.csv", *record))
    assert data.dt == pytest.approx(0.1)
    res = identify_data(data, "foptd")
    assert res.parameters["tau"] == pytest.approx(8.0, rel=1e-6)
    assert res.parameters["dead_time"] == pytest.approx(1.55, rel=1e-6)


def test_historian_uses_cv_applied_and_pv_and_skips_null_pv(tmp_path, record):
    t, u, y = record
    db = write_historian(tmp_path / "h.sqlite", t, u, y, pv_null={0, 1, 400, 401, 402})
    data = read_historian(db)
    assert data.samples == t.size - 2  # the leading NULL rows dropped, the inner ones masked
    assert int((~data.valid).sum()) == 3
    assert any("left out" in n for n in data.notes)
    res = identify_data(data, "foptd")
    assert res.parameters["gain"] == pytest.approx(2.0, rel=1e-6)
    assert res.parameters["dead_time"] == pytest.approx(1.55, rel=1e-6)


def test_historian_loop_and_window_selection(tmp_path, record):
    t, u, y = record
    db = write_historian(tmp_path / "h.sqlite", t, u, y, loops=("core", "surface"), runs=(1, 2))
    with pytest.raises(ConfigError, match="--loop"):
        load_data(db)
    with pytest.raises(ConfigError, match="no loop 'flow'"):
        load_data(db, loop="flow")
    data = load_data(db, loop="core", t_from=5.0, t_to=100.0)
    assert data.t[0] == pytest.approx(5.0)
    assert data.t[-1] == pytest.approx(100.0)
    assert "run 2" in data.source


def test_historian_null_applied_input_is_refused(tmp_path, record):
    t, u, y = record
    db = write_historian(tmp_path / "h.sqlite", t, u, y)
    con = sqlite3.connect(db)
    con.execute("UPDATE samples SET cv_applied = NULL WHERE k = 300")
    con.commit()
    con.close()
    with pytest.raises(ConfigError, match="cv_applied is NULL at k = 300"):
        load_data(db)


def _one_line(exc):
    text = str(exc.value)
    assert "\n" not in text
    return text


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda t, u, y: (t[:20], u[:20], y[:20]), "too short"),
        (lambda t, u, y: (t, np.full_like(u, 10.0), y), "no excitation"),
        (lambda t, u, y: (t, u, np.where(np.arange(t.size) == 77, np.nan, y)), "line 79"),
        (lambda t, u, y: (np.where(np.arange(t.size) == 50, t[48], t), u, y),
         "not strictly increasing"),
        (lambda t, u, y: (np.where(np.arange(t.size) >= 60, t + 0.05, t), u, y), "not regular"),
    ],
)
def test_bad_csv_is_one_line_saying_what(tmp_path, record, mutate, match):
    path = write_csv(tmp_path / "bad.csv", *mutate(*record))
    with pytest.raises(ConfigError, match=match) as err:
        load_data(path)
    _one_line(err)


def test_missing_columns_and_non_numbers(tmp_path, record):
    t, u, y = record
    with pytest.raises(ConfigError, match=r"missing column\(s\) \['y'\]") as err:
        load_data(write_csv(tmp_path / "a.csv", t, u, y, header="t,u,pv"))
    _one_line(err)
    path = tmp_path / "b.csv"
    path.write_text("t,u,y\n0,1,2\n0.1,x,2\n")
    with pytest.raises(ConfigError, match="line 3: u is not a number"):
        load_data(path)
    with pytest.raises(ConfigError, match="no such file"):
        load_data(tmp_path / "missing.csv")


def test_library_entry_rejects_bad_arrays_and_classes(record):
    t, u, y = record
    with pytest.raises(ConfigError, match="--model"):
        identify(t, u, y, "fopdt")
    with pytest.raises(ConfigError, match="y is not a finite number"):
        identify(t, u, np.where(t > 50.0, np.nan, y), "foptd")
    with pytest.raises(ConfigError, match="no response"):
        identify(t, u, np.full_like(y, 3.0), "foptd")
