"""Runtime CONFIG files and flags: every bad key or value is one line naming file, key, value."""

import math

import pytest

from gluedose.cli.__main__ import main
from gluedose.errors import ConfigError
from gluedose.runtime._config import build_settings, derived_loop_defaults
from gluedose.simulation import load_scenario

GOOD = """
[runtime]
scenario = "plant-scale"
controller = "pi-simc"
period = 0.05
duration = 10.0
[loop]
pv_min = -5.0
pv_max = 50.0
fault_reaction = "safe"
[io]
timeout = 0.01
[opcua.pv]
node = 'ns=3;s="DB_Glue"."Flow"'
type = "Float"
[opcua.cv]
node = 'ns=3;s="DB_Glue"."PumpSetpoint"'
type = "Float"
scale = 0.5
[modbus]
device_id = 3
[modbus.pv]
address = 100
table = "input"
encoding = "uint16"
scale = 0.01
[modbus.cv]
address = 200
encoding = "uint16"
word_order = "big"
scale = 0.01
"""


def cfg(tmp_path, text):
    f = tmp_path / "run.toml"
    f.write_text(text)
    return str(f)


def test_a_good_config_resolves_every_part(tmp_path):
    s = build_settings(cfg(tmp_path, GOOD))
    assert (s.kind, s.period, s.cycles, s.loop.fault_reaction) == ("pi-simc", 0.05, 200, "safe")
    assert (s.loop.pv_min, s.loop.pv_max) == (-5.0, 50.0)
    assert s.tags["opcua"].pv.node == 'ns=3;s="DB_Glue"."Flow"'
    assert s.tags["opcua"].cv.scale == 0.5
    mb = s.tags["modbus"]
    assert (mb.device_id, mb.pv.table, mb.cv.address) == (3, "input", 200)
    assert s.io_timeout == 0.01
    assert str(s.out) == "gluedose-run"  # the default is the working folder


def test_flags_override_the_file(tmp_path):
    s = build_settings(cfg(tmp_path, GOOD), period=0.1, controller="pid-simc", duration=5.0)
    assert (s.period, s.kind, s.cycles) == (0.1, "pid-simc", 50)


@pytest.mark.parametrize(("old", "new", "match"), [
    ('period = 0.05', 'period = -1.0', r"\[runtime\]\.period must be a positive finite"),
    ('period = 0.05', 'periode = 0.05', r"\[runtime\]: unknown key\(s\) \['periode'\]"),
    ('pv_min = -5.0', 'pv_minimum = -5.0', r"\[loop\]: unknown key\(s\) \['pv_minimum'\]"),
    ('fault_reaction = "safe"', 'fault_reaction = "panic"', r"\[loop\]: fault_reaction"),
    ('pv_min = -5.0', 'pv_min = 60.0', r"pv_min \(60.0\) must be less than pv_max"),
    ('timeout = 0.01', 'timeout = 0.2', "must be shorter than the wall period"),
    ('type = "Float"\nscale', 'type = "Real"\nscale', r"\[opcua.cv\]\.type must be one of"),
    ('table = "input"', 'table = "coils"', r"\[modbus.pv\]\.table"),
    ('address = 200', 'address = 70000', r"\[modbus.cv\]\.address must be in 0..65535"),
    ('encoding = "uint16"\nscale', 'encoding = "bcd"\nscale', r"\[modbus.pv\]\.encoding"),
    ('scale = 0.5', 'scale = 0.0', r"\[opcua.cv\]\.scale must be a finite non-zero"),
    ('device_id = 3', 'device_id = 300', r"\[modbus\]\.device_id"),
    ('[io]', '[iox]', r"unknown table\(s\) or key\(s\) \['iox'\]"),
    ('controller = "pi-simc"', 'controller = 3', r"\[runtime\]\.controller must be a string"),
])
def test_bad_keys_and_values_name_file_key_and_value(tmp_path, old, new, match):
    path = cfg(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError, match=match) as err:
        build_settings(path)
    assert path in str(err.value)


@pytest.mark.parametrize(("kw", "match"), [
    ({"plant": "http://x:1"}, "--plant 'http://x:1': expected twin"),
    ({"plant": "modbus://127.0.0.1"}, "expected twin"),
    ({"clock": "lockstep", "plant": "opc.tcp://127.0.0.1:4840"}, "needs the embedded twin"),
    ({"clock": "sundial"}, "--clock must be one of"),
    ({"speed": 0.0}, "--speed must be a positive number"),
    ({"duration": -1.0}, "--duration must be a number >= 0"),
    ({"faults": "f.toml", "plant": "modbus://127.0.0.1:502"}, "--faults acts on the embedded"),
])
def test_bad_flags_are_config_errors(kw, match):
    with pytest.raises(ConfigError, match=match):
        build_settings("plant-scale", **kw)


def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys):
    path = cfg(tmp_path, GOOD.replace("pv_min = -5.0", "pv_min = nan"))
    assert main(["run", path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert path in err
    assert "pv_min" in err
    assert "nan" in err
    assert not (tmp_path / "o").exists()  # nothing written
    assert main(["run", "plant-scale", "--controller", "pidd", "--clock", "lockstep",
                 "--out", str(tmp_path / "o2")]) == 2
    assert "pidd" in capsys.readouterr().err
    assert main(["twin", "--opcua", "opc.tcp://10.1.2.3:4840"]) == 2
    assert "loopback" in capsys.readouterr().err
    assert main(["twin", "--modbus", "127.0.0.1"]) == 2
    assert "HOST:PORT" in capsys.readouterr().err
    assert main(["twin", "--faults", str(tmp_path / "none.toml")]) == 2
    assert "none.toml" in capsys.readouterr().err
    assert main(["history", str(tmp_path / "none.sqlite"), "--csv", "x.csv"]) == 2


def test_derived_limits_are_what_the_pump_can_reach():
    sc = load_scenario("plant-scale-noise")
    d = derived_loop_defaults(sc, 0.01)
    dmax = 1.0 + 0.6 + 0.3 + 5.0
    assert d["pv_min"] == pytest.approx(-15.0 - dmax - 5.0)
    assert d["pv_max"] == pytest.approx(35.0 + dmax + 5.0)
    assert d["frozen_samples"] == math.ceil((2 * 3.73 + 1.0) / 0.01)
    assert 10.0 < d["pv_rate_max"] < 100.0
    assert d["recover_samples"] == 1


def test_the_readme_configs_are_valid(tmp_path):
    """The two tag-map examples of the commissioning guide parse (no connection is made)."""
    from pathlib import Path

    text = (Path(__file__).parents[2] / "docs" / "commissioning.md").read_text()
    section = text.split("## 4. Run it on a PLC", 1)[1].split("\n## ", 1)[0]
    blocks, current = [], None
    for line in section.splitlines():
        if line.strip() == "[runtime]":
            current = []
            blocks.append(current)
        if current is not None:
            if line.startswith("    "):
                current.append(line[4:])
            elif line.strip():
                current = None
    assert len(blocks) == 2
    s7 = build_settings(cfg(tmp_path, "\n".join(blocks[0])))
    assert s7.tags["opcua"].cv.offset == -15.0
    assert s7.loop.recovery == "latched"
    assert s7.cycles is None
    vfd = build_settings(cfg(tmp_path, "\n".join(blocks[1])))
    assert vfd.tags["modbus"].cv.address == 0x2000
    assert vfd.tags["modbus"].pv.word_order == "little"


@pytest.mark.integration
def test_a_tag_the_plant_does_not_have_exits_2_naming_it(tmp_path, procs):
    from runtime_io_helpers import free_port

    ua_port, mb_port = free_port(), free_port()
    twin = procs(["twin", "plant-scale", "--opcua", f"opc.tcp://127.0.0.1:{ua_port}",
                  "--modbus", f"127.0.0.1:{mb_port}", "--out", str(tmp_path / "twin")],
                 tmp_path / "twin.log")
    twin.wait_output("serving")
    cases = {
        "opcua": (f"opc.tcp://127.0.0.1:{ua_port}", "Flowmeter.PVX",
                  '[opcua.pv]\nnode = "ns=2;s=Flowmeter.PVX"\n'
                  '[opcua.cv]\nnode = "ns=2;s=Pump.Command"\n'),
        "modbus": (f"modbus://127.0.0.1:{mb_port}", "register 900",
                   "[modbus.pv]\naddress = 0\n[modbus.cv]\naddress = 900\n"),
    }
    for protocol, (url, named, tags) in cases.items():
        path = tmp_path / f"{protocol}.toml"
        path.write_text(f'[runtime]\nscenario = "plant-scale"\nduration = 1.0\n{tags}')
        log = tmp_path / f"{protocol}.log"
        rt = procs(["run", str(path), "--plant", url, "--out", str(tmp_path / protocol)], log)
        assert rt.wait(180) == 2
        lines = log.read_text().strip().splitlines()
        errors = [ln for ln in lines if "error" in ln]
        assert errors == [lines[-1]]  # one line says what is wrong, the last one
        assert named in errors[0]


