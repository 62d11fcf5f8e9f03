"""``gluedose sweep`` and ``gluedose robustness`` as a user runs them."""

import csv
import json

import pytest

from gluedose.cli.__main__ import main

SHORT = """
name = "short"
[run]
dt = 0.01
duration = 60.0
[actuator]
u_min = -15.0
u_max = 35.0
[reference]
shape = "square"
low = 0.0
high = 10.0
period = 60.0
"""


@pytest.fixture
def short_file(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    return p


def test_sweep_writes_one_row_per_sample(tmp_path, short_file, capsys):
    out = tmp_path / "sw"
    rc = main(["sweep", str(short_file), "--controller", "pi-simc", "--samples", "5",
               "--vary", "plant.dead_time=3:4.5", "--vary", "controller.kc=0.8:1.2",
               "--out", str(out)])
    assert rc == 0
    with open(out / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 5
    assert all(3.0 <= float(r["plant.dead_time"]) <= 4.5 for r in rows)
    assert {"iae", "overshoot_pct", "verdict"} <= set(rows[0])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 5
    assert "5 samples" in capsys.readouterr().out


def test_robustness_writes_report_and_plot(tmp_path, short_file):
    out = tmp_path / "rob"
    assert main(["robustness", str(short_file), "--controller", "smith-pi", "--samples", "3",
                 "--out", str(out)]) == 0
    rep = json.loads((out / "robustness.json").read_text())
    assert rep["samples"] == 3
    assert rep["summary_random"]["samples"] == 3
    assert rep["summary_corners"]["samples"] == 8
    assert (out / "robustness.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "{short}", "--controller", "pi-simc", "--vary", "plant.dead_time=4:3"],
        ["sweep", "{short}", "--controller", "pi-simc", "--vary", "controller.nope=1:2"],
        ["sweep", "{short}", "--controller", "nope"],
        ["sweep", "{short}"],
        ["robustness", "{short}", "--controller", "pid-magic"],
        ["sweep", "{short}", "--controller", "pi-simc", "--scheduler", "tcp://127.0.0.1:1"],
    ],
)
def test_bad_sweeps_exit_2_and_write_nothing(tmp_path, short_file, capsys, monkeypatch, argv):
    monkeypatch.setattr("gluedose.experiments.sweep.CONNECT_TIMEOUT", "1s")
    out = tmp_path / "never"
    argv = [str(short_file) if a == "{short}" else a for a in argv] + ["--out", str(out),
                                                                       "--samples", "2"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert not out.exists()
