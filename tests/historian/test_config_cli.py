"""``[historian]`` parsing (every bad key or value a one-line ConfigError naming it), store
URLs, and ``gluedose audit verify|list`` on a real file, tampered with."""

import sqlite3

import pytest

from gluedose._tables import TableReader
from gluedose.cli.__main__ import main
from gluedose.errors import ConfigError
from gluedose.historian import (
    HistorianConfig,
    default_deviations,
    open_historian,
    open_reader,
    parse_historian,
    parse_url,
)


def parse(table, base=None):
    return parse_historian(TableReader(table, "run.toml", "[historian]"), base)


def test_a_full_table_and_the_defaults(tmp_path):
    c = parse({"url": "sqlite:///h/history.sqlite", "retain_raw": 3600, "retain": 86400 * 30,
               "buffer_rows": 5000, "plant": "north", "line": "2", "spool": "sp.sqlite",
               "deviation": {"pv": 0.05, "cv": 0.5}}, tmp_path)
    assert c.url == str(tmp_path / "h/history.sqlite")
    assert c.spool == str(tmp_path / "sp.sqlite")
    assert (c.retain_raw, c.retain, c.buffer_rows, c.plant, c.line) == \
        (3600.0, 86400.0 * 30, 5000, "north", "2")
    assert c.deviation("pv") == 0.05
    assert c.deviation("status") == 0.0
    d = parse({})
    assert (d.url, d.retain_raw, d.retain) == (None, 86400.0, 365 * 86400.0)
    assert default_deviations(0.01, 10.0, 50.0)["pv_raw"] == pytest.approx(0.05)
    assert default_deviations(None, 10.0, 50.0)["pv"] == pytest.approx(0.05)  # 0.5 % span


@pytest.mark.parametrize(("table", "match"), [
    ({"retain_raw": -1}, r"\[historian\]\.retain_raw"),
    ({"retain_raw": 100, "retain": 10}, "must be >= retain_raw"),
    ({"buffer_rows": 0}, "buffer_rows must be an integer >= 1"),
    ({"url": "mysql://x/y"}, "unknown scheme 'mysql'"),
    ({"url": "sqlite://h.sqlite"}, "three slashes"),
    ({"deviation": {"flow": 1.0}}, r"unknown key\(s\) \['flow'\]"),
    ({"deviation": {"pv": -0.1}}, r"deviation\]\.pv"),
    ({"retention": 1}, r"unknown key\(s\) \['retention'\]"),
    ({"plant": ""}, "plant must be a non-empty string"),
])
def test_bad_values_name_the_key(table, match):
    with pytest.raises(ConfigError, match=match) as err:
        parse(table)
    assert "\n" not in str(err.value)


def test_urls():
    assert parse_url("postgresql://u@h:5432/d") == ("postgresql", "postgresql://u@h:5432/d")
    assert parse_url("postgres://u@h/d")[0] == "postgresql"
    with pytest.raises(ConfigError, match="port"):
        parse_url("postgresql://u@h:99999/d")
    with pytest.raises(ConfigError, match="deviation"):
        HistorianConfig(deviations={"pv": float("nan")})


def test_audit_verify_and_list_name_the_tampered_row(tmp_path, capsys):
    db = tmp_path / "h.sqlite"
    h = open_historian(db)
    for i in range(5):
        h.audit("ann", "operator", "opc.tcp://10.1.2.3", "flow/Setpoint", str(i), str(i + 1),
                "ok")
    h.close()
    assert main(["audit", "list", str(db)]) == 0
    out = capsys.readouterr().out
    head = out.strip().splitlines()[-1].split("head ")[1].rstrip(")")
    assert "(5 rows; head" in out
    assert main(["audit", "verify", str(db), "--head", head]) == 0
    assert "intact: 5 rows" in capsys.readouterr().out
    con = sqlite3.connect(db)
    con.execute("update audit set new = '100' where id = 3")
    con.commit()
    assert main(["audit", "verify", str(db)]) == 1
    assert "audit row 3 was changed" in capsys.readouterr().err
    con.execute("update audit set new = '3' where id = 3")  # restored
    con.execute("delete from audit where id = 5")
    con.commit()
    assert main(["audit", "verify", str(db)]) == 0  # the end is only known against a head
    capsys.readouterr()
    assert main(["audit", "verify", str(db), "--head", head]) == 1
    assert "deleted or appended at the end" in capsys.readouterr().err
    reader = open_reader(db)
    assert len(list(reader.audit_rows())) == 4
    reader.close()
