"""The line's twin: the line's physics as a PLC's tag list over OPC UA (a folder per device, with
engineering units), its faults, and a realtime line run over it."""

import asyncio
import dataclasses
import json

import pytest

from gluedose.line import load_line_scenario, parse_line_scenario
from gluedose.runtime._line_program import run_line
from gluedose.runtime._line_twin import LineTwin, LineTwinServer, TagLineIO, line_tags
from gluedose.runtime._twin_server import EmbeddedTwin, free_port
from gluedose.simulation import read_document


def short(duration=20.0, warm_up=10.0, faults=()):
    doc, _ = read_document("line-shift", "line")
    doc["run"].update(duration=duration, warm_up=warm_up)
    for key in ("recipe_changes", "refills"):
        doc.pop(key, None)
    doc["faults"] = list(faults)
    return parse_line_scenario(doc, "short-line.toml")


@pytest.fixture
def served():
    twin = LineTwin(short(), speed=1.0)
    server = LineTwinServer(twin, ("127.0.0.1", free_port()))
    emb = EmbeddedTwin(server)
    emb.start()
    try:
        yield twin, server.opcua_url
    finally:
        emb.stop()


def test_the_tag_list_is_served_a_folder_per_device_with_units(served):
    from asyncua import Client, ua

    twin, url = served

    async def main():
        async with Client(url, timeout=5.0) as c:
            idx = await c.get_namespace_index("urn:gluedose:line-twin")
            plc = c.get_node(f"ns={idx};s=LinePLC")
            folders = {(await n.read_browse_name()).Name for n in await plc.get_children()}
            flow = c.get_node(f"ns={idx};s=FlowmeterCore.MassFlow")
            eu = await (await flow.get_child(f"{idx}:EngineeringUnits")).read_value()
            cmd = c.get_node(f"ns={idx};s=PumpCore.FrequencyCommand")
            await cmd.write_value(ua.DataValue(ua.Variant(20.0, ua.VariantType.Double)))
            freq = await c.get_node(f"ns={idx};s=PumpCore.Frequency").read_value()
            level = await c.get_node(f"ns={idx};s=CaseCore.Level").read_value()
            with pytest.raises(ua.UaStatusCodeError):
                await flow.write_value(ua.DataValue(ua.Variant(1.0, ua.VariantType.Double)))
            return folders, eu, freq, level

    folders, eu, freq, level = asyncio.run(main())
    for f in ("BeltSurface", "BeltCore", "PumpSurface", "PumpCore", "FlowmeterSurface",
              "FlowmeterCore", "CaseCore", "BarrelCoreAdhesive", "ThrottleValveSurfaceWater",
              "BallValveCoreCuringAgent", "WasteValveCoreWater", "TankAdhesive", "Line"):
        assert f in folders, f
    assert eu.DisplayName.Text == "kg/s"
    assert freq == pytest.approx(20.0)
    assert level == pytest.approx(twin.plant.case_mass("core"))
    assert len(folders) == len({t.folder for t in line_tags(["surface", "core"])})


def test_sensor_faults_show_in_the_tags():
    sc = short(duration=80.0, faults=[{"kind": "flowmeter-frozen", "layer": "core", "start": 0.0},
                       {"kind": "belt-scale-drift", "layer": "surface", "value": 10.0,
                        "start": 0.0},
                       {"kind": "tank-empty", "material": "water", "start": 0.0}])
    twin = LineTwin(sc, lockstep=True)
    io = TagLineIO(twin.layers)
    names = io.loop_names + io.station_names
    clock = twin.plant.clock
    twin.advance_to((clock.belt_lead + clock.n_warm + 5) * clock.dt)
    a = dict(zip(names, twin.read(names), strict=True))
    twin.advance_to((clock.belt_lead + clock.n_warm + 605) * clock.dt)  # a minute later
    b = dict(zip(names, twin.read(names), strict=True))
    assert a["FlowmeterCore.MassFlow"] == b["FlowmeterCore.MassFlow"]  # frozen
    assert a["FlowmeterSurface.MassFlow"] != b["FlowmeterSurface.MassFlow"]
    drift = twin.plant.belts["surface"]
    g = twin.plant.g - clock.belt_start["surface"]
    assert b["BeltSurface.LoadCell"] == pytest.approx(
        drift.load_meas[g] * (1 + 0.10 * (twin.plant.clock.time(twin.plant.g) / 60.0)))
    assert b["TankWater.Empty"]
    assert b["TankWater.Level"] == 0.0


def test_a_realtime_line_run_over_opc_ua(tmp_path):
    sc = dataclasses.replace(short(duration=30.0, warm_up=10.0))
    s = run_line(sc, tmp_path, clock="realtime", speed=20.0, plant="twin")
    assert s["complete"]
    assert "OPC UA" in s["plant"]
    for name in ("surface", "core"):
        assert s["historian"][name]["gaps"] == 0
        assert abs(s["layers"][name]["resin_ratio_error_pct"]) < 5.0
    assert abs(s["mass_balance_kg"]) < 1e-9
    twin = json.loads((tmp_path / "twin.json").read_text())
    assert twin["writes"] > 0
    assert twin["tags"] == len(line_tags(["surface", "core"]))


def test_the_builtin_line_is_a_twin_target():
    from gluedose.runtime._line_program import line_target

    assert line_target("line-shift").name == load_line_scenario("line-shift").name
    assert line_target("plant-scale-noise") is None


def _modbus(twin):
    from gluedose.runtime._line_modbus import LineModbusServer

    port = free_port()
    emb = EmbeddedTwin(LineModbusServer(twin, ("127.0.0.1", port)))
    emb.start()
    return emb, port


def test_the_modbus_map_serves_the_tag_list():
    from gluedose.runtime._line_modbus import ModbusTagLink, modbus_map

    twin = LineTwin(short(), lockstep=True)  # still: what the wire shows is the twin's now
    twin.advance_to(40.0)
    emb, port = _modbus(twin)
    try:
        link = ModbusTagLink("127.0.0.1", port, twin.layers, timeout=2.0)
        io = TagLineIO(twin.layers)
        names = io.loop_names + io.station_names

        async def probe():
            await link.start()
            try:
                got = await link.fetch(names)
                await link.send({"PumpCore.FrequencyCommand": 25.0,
                                 "ThrottleValveCoreWater.Open": True})
                return got, await link.fetch(["PumpCore.Frequency",
                                              "ThrottleValveCoreWater.Open"])
            finally:
                await link.stop()

        got, after = asyncio.run(probe())
    finally:
        emb.stop()
    want = twin.read(names)
    for n, a, b in zip(names, got, want, strict=True):
        assert a == pytest.approx(b, rel=1e-6, abs=1e-6, nan_ok=True), n  # float32
    assert after == [pytest.approx(25.0), True]
    m = modbus_map(twin.tags)
    assert len(set(m.values())) == len(m)
    assert m["BeltSurface.LoadCell"] == 0  # a period's reads first


def test_a_realtime_line_run_over_modbus(tmp_path):
    sc = short()
    twin = LineTwin(sc, speed=20.0)
    emb, port = _modbus(twin)
    try:
        s = run_line(sc, tmp_path, clock="realtime", speed=20.0,
                     plant=f"modbus://127.0.0.1:{port}")
    finally:
        emb.stop()
    assert s["complete"]
    assert s["historian"]["core"]["gaps"] == 0
    assert "layers" not in s  # a PLC of its own: the run cannot see the true flows
    assert twin.writes > 40
    assert sum(twin.plant.flow["core"][: twin.plant.clock.n_warm]) > 0
