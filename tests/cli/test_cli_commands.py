"""The command line as a user meets it: outputs of docs/design.md (outputs) and one-line errors."""

import csv
import json
import subprocess
import sys

import pytest

from gluedose.cli.__main__ import main

SHORT = """
name = "short"
[run]
dt = 0.01
duration = 30.0
[plant]
num = [0.01578]
den = [1.0, 0.276, 0.01578]
dead_time = 3.73
[actuator]
u_min = -15.0
u_max = 35.0
[reference]
shape = "square"
low = 0.0
high = 10.0
period = 20.0
[controller]
kind = "pi-simc"
"""


@pytest.fixture
def short_file(tmp_path):
    p = tmp_path / "short.toml"
    p.write_text(SHORT)
    return p


def test_simulate_writes_the_three_outputs(tmp_path, short_file, capsys):
    out = tmp_path / "out"
    assert main(["simulate", str(short_file), "--out", str(out)]) == 0
    with open(out / "timeseries.csv") as f:
        header = next(csv.reader(f))
    assert header == ["t", "r", "r_clean", "y", "y_meas", "u", "u_applied", "d"]
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("iae", "ise", "itae", "overshoot_pct", "settling_time", "peak_abs_u", "tv_u",
                "saturation_fraction", "late_error", "verdict", "diverged_at",
                "iae_lower_bound", "parameters"):
        assert key in metrics, key
    assert metrics["parameters"]["Kc"] == pytest.approx(1.186, abs=1e-3)
    assert (out / "plot.png").stat().st_size > 10_000
    assert "| pi-simc |" in capsys.readouterr().out


def test_benchmark_writes_metrics_per_controller(tmp_path, short_file, capsys):
    out = tmp_path / "bench"
    rc = main(["benchmark", str(short_file), "--controllers", "pi-simc,smith-pi", "--out",
               str(out)])
    assert rc == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["scenario"] == "short"
    assert set(doc["controllers"]) == {"pi-simc", "smith-pi"}
    assert (out / "comparison.png").exists()
    table = capsys.readouterr().out
    assert "| smith-pi |" in table
    assert "| controller |" in table


@pytest.mark.parametrize(
    "argv_tail",
    [
        ["simulate", "{bad}"],
        ["simulate", "{short}", "--controller", "pid-magic"],
        ["benchmark", "{short}", "--controllers", "pi-simc,,smith-pi"],
        ["benchmark", "{short}", "--controllers", "pi-simc,nope"],
        ["simulate", "no-such-scenario"],
        ["simulate", "{nan}"],
    ],
)
def test_user_errors_exit_2_with_one_line_and_write_nothing(tmp_path, short_file, capsys,
                                                            argv_tail):
    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT.replace("dt = 0.01", "dt = -0.01"))
    nan = tmp_path / "nan.toml"
    nan.write_text(SHORT.replace("high = 10.0", "high = nan"))
    out = tmp_path / "never"
    subs = {"{bad}": str(bad), "{short}": str(short_file), "{nan}": str(nan)}
    argv = [subs.get(a, a) for a in argv_tail] + ["--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("gluedose ")
    assert "Traceback" not in err[0]
    assert not out.exists()


def test_usage_error_exits_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["benchmark", "plant-scale"])
    assert info.value.code == 2


def test_python_dash_m_and_help():
    res = subprocess.run([sys.executable, "-m", "gluedose", "simulate", "--help"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0
    assert "timeseries.csv" in res.stdout
