"""``gluedose steptest`` stopped with Ctrl-C: safe output, the data so far kept and identified,
exit 130, no traceback; and the progress line while it runs."""

import signal
import time

import pytest
from runtime_io_helpers import load_json, rows

pytestmark = pytest.mark.integration


def test_ctrl_c_keeps_the_data_identifies_it_and_exits_130(tmp_path, procs):
    out = tmp_path / "st"
    log = tmp_path / "st.log"
    st = procs(["steptest", "plant-scale-noise", "--step", "5", "--settle", "20",
                "--duration", "400", "--speed", "20", "--out", str(out)], log)
    st.wait_output("stepped to 5", timeout=300)
    time.sleep(4.0)  # 80 s of plant time after the step: enough to identify
    st.send(signal.SIGINT)
    assert st.wait(120) == 130, log.read_text()[-3000:]
    text = log.read_text()
    assert "Traceback" not in text
    assert "s left; PV" in text  # the progress line
    rep = load_json(out / "steptest.json")
    assert rep["interrupted"] is True
    assert rep["model"] is not None, rep["identify_error"]
    assert (out / "model.json").exists()
    assert "(stopped early)" in text
    last = rows(out / "history.sqlite", "select text from events where kind = 'mode' "
                "order by rowid desc limit 1")[0][0]
    assert "(stop): safe output 0 written" in last


def test_ctrl_c_before_the_step_exits_130_without_a_model(tmp_path, procs):
    out = tmp_path / "st"
    log = tmp_path / "st.log"
    st = procs(["steptest", "plant-scale-noise", "--step", "5", "--settle", "200",
                "--duration", "600", "--speed", "20", "--out", str(out)], log)
    st.wait_output("Ctrl-C to stop", timeout=300)
    st.send(signal.SIGINT)
    assert st.wait(120) == 130, log.read_text()[-3000:]
    assert "Traceback" not in log.read_text()
    rep = load_json(out / "steptest.json")
    assert rep["interrupted"] is True
    assert rep["identify_error"] == "stopped before the step: nothing to identify"
