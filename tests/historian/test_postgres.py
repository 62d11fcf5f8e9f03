"""The PostgreSQL store on a throwaway cluster (Debian's server, started and stopped here):
the same rows as SQLite, several runtimes into one database, store-and-forward across a server
stop with nothing lost or doubled, a runtime started while the server is away."""

import itertools
import time

import numpy as np
import psycopg
import pytest
from helpers import FakeClock, feed, signal_rows, wait_written
from pg_cluster import PgCluster

from gluedose.errors import ConfigError
from gluedose.historian import HistorianConfig, Writer, open_historian, open_reader, verify_audit
from gluedose.historian._forward import ForwardingStore

_names = itertools.count()


@pytest.fixture(scope="module")
def pg_cluster():
    cluster = PgCluster()
    cluster.start()
    try:
        yield cluster
    finally:
        cluster.cleanup()


@pytest.fixture
def pg_url(pg_cluster):
    """A fresh database of the module's cluster."""
    return pg_cluster.create_db(f"t{next(_names)}")


def cfg(line="l1", plant="p1", **kw):
    return HistorianConfig(plant=plant, line=line, **kw)


def rows_of(url, sql, args=()):
    with psycopg.connect(url) as conn:
        return conn.execute(sql, args).fetchall()


def test_rows_events_and_audit_go_to_postgresql_and_read_back(pg_url, tmp_path):
    h = open_historian(pg_url, cfg(), spool=tmp_path / "spool.sqlite")
    rows = signal_rows(700, null_every=100)
    feed(h, rows, events={5: [("fault", "pv_nan")], 6: [("fault-cleared", "pv_nan")]})
    h.event("flow", 0.0, "mode", "start: improved on twin plant-scale-noise (in-process)")
    h.audit("ann", "operator", "hmi", "flow/Setpoint", "5", "6", "ok")
    h.close()
    assert h.health().spooled == 0
    reader = open_reader(pg_url)
    info = reader.runs()
    assert [(r.run, r.plant, r.line, r.loop, r.samples, r.faults) for r in info] == \
        [(1, "p1", "l1", "flow", 700, 1)]
    assert (info[0].scenario, info[0].kind) == ("plant-scale-noise", "improved")
    got = [r for c in reader.samples(1, "flow", 1.0, 2.0) for r in c.rows]
    assert [g[2] for g in got] == list(range(100, 201))
    assert [g[6] for g in got] == [r[3] for r in rows[100:201]]  # pv, NULL where it was
    assert [e[4] for e in reader.events(1)] == ["fault", "fault-cleared", "mode"]
    assert verify_audit(reader.audit_rows()).rows == 1
    reader.close()
    idx = rows_of(pg_url, "SELECT indexdef FROM pg_indexes WHERE tablename = 'samples'")
    assert any("brin" in i[0] for i in idx)


def test_several_runtimes_into_one_database_never_share_a_run(pg_url, tmp_path):
    writers = [open_historian(pg_url, cfg(line=line), spool=tmp_path / f"s{i}.sqlite")
               for i, line in enumerate(["l1", "l2", "l1", "l1"])]
    for w in writers:
        feed(w, signal_rows(300))
    for w in writers:
        w.close()
    runs = rows_of(pg_url, "SELECT line, run, count(*) FROM samples GROUP BY line, run "
                   "ORDER BY line, run")
    assert runs == [("l1", 1, 300), ("l1", 2, 300), ("l1", 3, 300), ("l2", 1, 300)]
    reader = open_reader(pg_url + "?line=l2")
    assert [(r.line, r.run) for r in reader.runs()] == [("l2", 1)]
    reader.close()
    both = open_reader(pg_url)
    with pytest.raises(ConfigError, match="plant/line"):
        list(both.samples(1, "flow"))
    both.close()


def forward_until_empty(h, timeout=60.0):
    end = time.monotonic() + timeout
    while (h.health().spooled or h.health().backlog) and time.monotonic() < end:
        time.sleep(0.05)
    assert h.health().spooled == 0, h.health()


def test_store_and_forward_across_a_server_stop_loses_and_doubles_nothing(tmp_path):
    with PgCluster() as pg:
        url = pg.create_db("sf")
        h = open_historian(url, cfg(), spool=tmp_path / "spool.sqlite")
        rows = signal_rows(2000)
        events = {k: [("fault", f"f{k}")] for k in range(0, 2000, 50)}
        feed(h, rows[:300], events=events)
        wait_written(h)
        pg.stop()
        for i in range(300, 1500, 100):  # the loop goes on while the server is away
            feed(h, rows[i:i + 100], events=events)
            time.sleep(0.01)
        wait_written(h)
        health = h.health()
        assert health.spooled > 0
        assert not health.failing  # stored (locally): not an alarm of lost rows
        assert health.server_error
        pg.start()
        feed(h, rows[1500:], events=events)
        forward_until_empty(h)
        h.close()
        got = rows_of(url, "SELECT k FROM samples ORDER BY k")
        assert [g[0] for g in got] == list(range(2000))  # none lost, none doubled
        ev = rows_of(url, "SELECT seq, text FROM events ORDER BY seq")
        assert [e[1] for e in ev] == [f"f{k}" for k in range(0, 2000, 50)]
        assert [e[0] for e in ev] == list(range(len(ev)))
        assert h.health().forwarded >= 1200


def test_a_runtime_started_while_the_server_is_away_forwards_its_run_later(tmp_path):
    pg = PgCluster()
    try:
        pg.start()
        url = pg.create_db("off")
        first = open_historian(url, cfg(), spool=tmp_path / "a.sqlite")
        feed(first, signal_rows(10))
        first.close()
        pg.stop()
        clock = FakeClock()
        store = ForwardingStore(url, cfg(), tmp_path / "b.sqlite", clock)
        w = Writer(store, clock=clock)
        assert w.run == 1  # this spool has never seen the server's run 1 …
        feed(w, signal_rows(200))
        w.audit("ann", "operator", "hmi", "flow/Setpoint", "1", "2", "ok")
        wait_written(w)
        assert w.health().spooled == 201
        pg.start()
        end = time.monotonic() + 60
        while w.health().spooled and time.monotonic() < end:
            time.sleep(0.05)
        w.close()
        # … so forwarding finds run 1 taken by another origin and keeps the rows in the spool
        assert "taken by another runtime" in w.health().server_error
    finally:
        pg.cleanup()


def test_an_offline_run_number_above_the_servers_is_forwarded(tmp_path):
    with PgCluster() as pg:
        url = pg.create_db("off2")
        spool = tmp_path / "s.sqlite"
        online = open_historian(url, cfg(), spool=spool)  # the spool learns the server's run 1
        feed(online, signal_rows(10))
        online.close()
        pg.stop()
        offline = open_historian(url, cfg(), spool=spool)
        assert offline.run == 2
        feed(offline, signal_rows(150))
        wait_written(offline)
        pg.start()
        forward_until_empty(offline)
        offline.close()
        assert rows_of(url, "SELECT run, count(*) FROM samples GROUP BY run ORDER BY run") == \
            [(1, 10), (2, 150)]
        assert [r[0] for r in rows_of(url, "SELECT run FROM runs ORDER BY run")] == [1, 2]


def test_retention_on_postgresql_reads_back_within_the_deviation(pg_url, tmp_path):
    clock = FakeClock()
    c = cfg(retain_raw=600.0, deviations={"pv": 0.05})
    store = ForwardingStore(pg_url, c, tmp_path / "s.sqlite", clock)
    w = Writer(store, clock=clock, maintain=False)
    rows = signal_rows(13000)
    feed(w, rows)
    wait_written(w)
    clock.now += 3600.0
    n = 0
    while store.maintain(clock(), w.run + 1):
        n += 1
        assert n < 50
    w.close()
    reader = open_reader(pg_url)
    chunks = list(reader.samples(w.run, "flow", regular=True))
    assert {c.resolution for c in chunks} == {"compressed"}  # a finished run: all archived
    assert n == 3
    pv = np.concatenate([c.column("pv") for c in chunks])
    assert np.max(np.abs(pv - np.array([r[3] for r in rows]))) <= 0.05 + 1e-12
    reader.close()
