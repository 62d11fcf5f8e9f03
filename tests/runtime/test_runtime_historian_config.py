"""The ``[historian]`` table of a run CONFIG: where the run writes, its errors, and the alarms
of a historian that does not store (the server away: rows spooled, a low alarm; back: none)."""

import json
import socket
import sqlite3

import pytest

from gluedose.cli.__main__ import main
from gluedose.errors import ConfigError
from gluedose.runtime._config import build_settings


def _config(tmp_path, historian: str, extra: str = "") -> str:
    p = tmp_path / "run.toml"
    p.write_text(f"""[runtime]
scenario = "plant-scale"
controller = "pi-simc"
clock = "lockstep"
duration = 3.0
out = "out"
{extra}
[historian]
{historian}
""")
    return str(p)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_url_chooses_the_file_relative_to_the_config(tmp_path):
    cfg = _config(tmp_path, 'url = "sqlite:///data/plant.sqlite"\nretain_raw = 3600\n'
                  '[historian.deviation]\npv = 0.02')
    s = build_settings(cfg)
    assert s.history_file == tmp_path / "data" / "plant.sqlite"
    assert s.historian.retain_raw == 3600
    assert s.historian.deviation("pv") == 0.02
    assert main(["run", cfg]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["history"] == str(tmp_path / "data" / "plant.sqlite")
    assert not (tmp_path / "out" / "history.sqlite").exists()
    db = sqlite3.connect(tmp_path / "data" / "plant.sqlite")
    ks = [r[0] for r in db.execute("select k from samples order by k")]
    assert ks == list(range(300))


def test_without_a_table_the_default_is_the_run_folder(tmp_path):
    s = build_settings("plant-scale", out=str(tmp_path / "o"))
    assert s.history_file == tmp_path / "o" / "history.sqlite"
    assert s.historian.spool == str(tmp_path / "o" / "historian-spool.sqlite")
    # deviations from the scenario: 1 % of the actuator span
    a = s.scenario.actuator
    assert s.historian.deviation("cv") == pytest.approx(0.01 * (a.u_max - a.u_min))


@pytest.mark.parametrize(("table", "what"), [
    ('colour = "red"', "colour"),
    ('retain_raw = -1', "retain_raw"),
    ('retain_raw = 7200\nretain = 3600', "retain"),
    ('url = "ftp://x"', "url"),
    ('buffer_rows = 0', "buffer_rows"),
    ('[historian.deviation]\nspeed = 1', "speed"),
])
def test_a_bad_table_is_one_line_naming_the_key(tmp_path, table, what):
    with pytest.raises(ConfigError) as e:
        build_settings(_config(tmp_path, table))
    msg = str(e.value)
    assert what in msg
    assert "\n" not in msg


def test_the_hmi_needs_a_sqlite_historian(tmp_path):
    cfg = _config(tmp_path, 'url = "postgresql://gd@127.0.0.1:5/db"',
                  'hmi = "127.0.0.1:0"\ninsecure = true')
    with pytest.raises(ConfigError, match="hmi needs a SQLite historian"):
        build_settings(cfg)


def test_a_server_away_spools_every_row_and_raises_a_low_alarm(tmp_path):
    port = _free_port()  # nothing listens there: the PostgreSQL server is away
    cfg = _config(tmp_path, f'url = "postgresql://gd@127.0.0.1:{port}/db"')
    assert main(["run", cfg]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["history"].startswith("postgresql://")
    spool = sqlite3.connect(tmp_path / "out" / "historian-spool.sqlite")
    ks = [r[0] for r in spool.execute("select k from samples order by k")]
    assert ks == list(range(300))  # nothing lost while the server is away
    alarms = [r[0] for r in spool.execute("select text from events where kind = 'alarm'")]
    assert any(t.startswith("historian_server") and "historian: server away" in t
               for t in alarms), alarms
