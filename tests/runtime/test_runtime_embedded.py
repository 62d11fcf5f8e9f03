"""``gluedose run`` with no arguments: the embedded twin (a process) over OPC UA until Ctrl-C."""

import signal

import pytest
from runtime_io_helpers import load_json, rows, wait_rows

pytestmark = pytest.mark.integration

SUMMARY_KEYS = {"samples", "overruns", "lateness_ms", "reconnects", "status_samples",
                "mode_changes", "metrics"}


def test_no_arguments_runs_improved_on_the_embedded_twin_until_sigint(tmp_path, procs):
    out = tmp_path / "run"
    rt = procs(["run", "--out", str(out)], tmp_path / "run.log")
    wait_rows(out / "history.sqlite", 150, timeout=300)  # the first start compiles improved
    rt.send(signal.SIGINT)
    assert rt.wait(60) == 0, (tmp_path / "run.log").read_text()[-3000:]
    s = load_json(out / "summary.json")
    assert SUMMARY_KEYS <= set(s)
    assert set(s["lateness_ms"]) == {"p50", "p99", "max"}
    assert set(s["metrics"]) == {"iae", "ise", "itae", "tv_u", "saturation_fraction",
                                 "late_error", "verdict"}
    assert s["priority"] in ("SCHED_FIFO 10", "nice -10", "normal")
    assert (s["scenario"], s["controller"], s["clock"]) == ("plant-scale-noise", "improved",
                                                            "realtime")
    assert s["plant"] == "twin"
    assert s["samples"] >= 150
    db = out / "history.sqlite"
    ks = [r[0] for r in rows(db, "select k from samples order by k")]
    assert ks == list(range(s["samples"]))
    last = rows(db, "select kind, text from events order by rowid desc limit 1")[0]
    assert last[0] == "mode"
    assert "inactive (stop): safe output 0 written, confirmed by the readback" in last[1]
    assert (out / "plot.png").stat().st_size > 10_000
    twin = load_json(out / "twin.json")
    # one command a period it wrote, + the touch before k = 0 and the safe value
    sent = s["samples"] - s["skipped_periods"] + 2
    assert sent - s["failed_writes"] <= twin["commands"] <= sent
    assert twin["pump"] == 0.0
