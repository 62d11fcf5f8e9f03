"""The actuator readback: a pump that does not follow its command (status ``cv_readback``).

No network here (the block and the core's sample step); the same fault over both protocols is
in ``test_runtime_faults_io.py``. Facts checked:

* the bit rises after exactly ``readback_samples`` mismatching samples and clears on the first
  agreeing one, with a ``fault`` and a ``fault-cleared`` event; the PV stays good and the mode
  stays ``auto``;
* while it is raised the controller tracks the readback (external reset feedback): a PI against
  a pump stuck at 5 keeps its output at 5 + ki·Tt·e instead of winding up to the pump's limit,
  so the pump takes over from where it really is when it frees;
* a readback that agrees with the command changes nothing, bit for bit;
* the derived defaults and the CONFIG's tag tables.
"""

import math

import pytest

from gluedose.errors import ConfigError
from gluedose.runtime import Actuator, LoopBlock, LoopConfig, LoopStep, Reading, Status
from gluedose.runtime._core import runtime_controller
from gluedose.simulation import load_scenario

T = 0.1
U_MIN, U_MAX = -15.0, 35.0


def pi_block(**cfg):
    sc = load_scenario("plant-scale")
    ctrl = runtime_controller(sc, "pi-simc", None, T)
    step = LoopStep(ctrl, Actuator(U_MIN, U_MAX, None, T), 0.0)
    return LoopBlock(LoopConfig(period=T, readback_tolerance=1.0, readback_samples=4, **cfg),
                     step), ctrl


def run_stuck(readback_served, n_stuck=1500, n_free=5, stuck_at=5.0):
    """PV held at 0 below a setpoint of 10; the pump is stuck at 5 for n_stuck samples."""
    b, _ = pi_block()
    rows = []
    written = 0.0
    for k in range(n_stuck + n_free):
        pump = stuck_at if k < n_stuck else written
        rb = pump if readback_served else None
        out = b.finish(b.step(Reading(0.0, True, readback=rb), 10.0), True)
        written = out.cv_applied
        rows.append(out)
    return rows


def test_the_bit_rises_after_readback_samples_and_clears_when_the_pump_follows():
    rows = run_stuck(True)
    flagged = [r.k for r in rows if r.status & Status.CV_READBACK]
    # the first write is k = 0; k = 1..4 compare the readback with it: the 4th mismatch raises
    assert flagged[0] == 4
    assert flagged == list(range(4, 1500))
    assert all(r.mode == "auto" and r.pv == 0.0 for r in rows)
    faults = [(r.k, e.text) for r in rows for e in r.events if e.kind == "fault"]
    cleared = [(r.k, e.text) for r in rows for e in r.events if e.kind == "fault-cleared"]
    assert faults == [(4, "cv_readback")]
    assert cleared == [(1500, "cv_readback")]


def test_the_controller_tracks_a_stuck_pump_instead_of_winding_up():
    used = runtime_controller(load_scenario("plant-scale"), "pi-simc", None, T).parameters
    gain = used["Kc"] / used["tau_i"] * used["tt"]  # back-calculation's equilibrium: ki·Tt·e
    with_rb = run_stuck(True)
    without = run_stuck(False)
    # without a readback the integrator runs to the pump's limit (and stays there)
    assert without[1499].cv_applied == U_MAX
    # with it, the command settles at the pump's real value plus ki·Tt·e = Kc·e (Tt = τI)
    assert with_rb[1499].cv_applied == pytest.approx(5.0 + gain * 10.0, abs=1e-3)
    # the pump frees at k = 1500: the command continues from there, no jump to the limit
    assert abs(with_rb[1500].cv_applied - with_rb[1499].cv_applied) < 0.1


def test_a_readback_that_agrees_changes_nothing_bit_for_bit():
    def run(served):
        b, _ = pi_block(pv_min=-100.0, pv_max=100.0)
        y, written, cvs = 0.0, 0.0, []
        for k in range(600):
            sp = 10.0 if (k // 150) % 2 == 0 else 2.0
            out = b.finish(b.step(Reading(y, True, readback=written if served else None), sp),
                           True)
            written = out.cv_applied
            y += T / 12.0 * (written - y)  # a first-order pump
            cvs.append((out.cv, out.cv_applied, out.status))
        return cvs

    assert run(True) == run(False)


def test_an_unusable_readback_is_no_evidence():
    b, _ = pi_block()
    for rb in (math.nan, math.inf, None):
        for _ in range(10):
            out = b.finish(b.step(Reading(0.0, True, readback=rb), 10.0), True)
            assert not out.status & Status.CV_READBACK


@pytest.mark.parametrize(("key", "value"), [("readback_samples", 0), ("readback_samples", 1.5),
                                            ("readback_tolerance", 0.0),
                                            ("readback_tolerance", -1.0)])
def test_bad_readback_settings_name_the_key(key, value):
    with pytest.raises(ConfigError, match=key):
        LoopConfig(period=T, **{key: value})


def test_derived_defaults_and_tag_tables(tmp_path):
    from gluedose.runtime import build_settings

    s = build_settings(None)  # plant-scale-noise: pump -15..35, no rate limit, 10 ms
    assert s.loop.readback_tolerance == pytest.approx(1.0)
    assert s.loop.readback_samples == 100
    assert s.tags["opcua"].readback.node == "ns=2;s=Pump.Applied"
    assert s.tags["modbus"].readback.address == 4
    cfg = tmp_path / "run.toml"
    cfg.write_text('[runtime]\nplant = "modbus://127.0.0.1:5020"\n'
                   "[modbus.pv]\naddress = 0\n[modbus.cv]\naddress = 10\n")
    assert build_settings(str(cfg)).tags["modbus"].readback is None  # a map without one: no check
    cfg.write_text('[runtime]\nplant = "modbus://127.0.0.1:5020"\n'
                   "[modbus.pv]\naddress = 0\n[modbus.cv]\naddress = 10\n"
                   '[modbus.readback]\naddress = 30\ntable = "input"\nscale = 0.01\n'
                   "[loop]\nreadback_samples = 7\n")
    s = build_settings(str(cfg))
    assert (s.tags["modbus"].readback.address, s.tags["modbus"].readback.table) == (30, "input")
    assert s.loop.readback_samples == 7
    cfg.write_text('[runtime]\n[opcua.pv]\nnode = "ns=2;s=A"\n[opcua.cv]\nnode = "ns=2;s=B"\n'
                   '[opcua.readback]\nnode = "ns=2;s=C"\nunit = "Hz"\n')
    with pytest.raises(ConfigError, match=r"readback.*unit"):
        build_settings(str(cfg))


def test_a_bad_controller_output_while_the_pump_is_stuck_is_still_held_with_an_alarm():
    class NaNAfter:
        kind, parameters = "nan-after", {}

        def __init__(self):
            self.n = 0

        def update(self, y, r):
            self.n += 1
            return 1.0 if self.n < 8 else math.nan

        def track(self, u, manual=False):
            pass

        def reset(self):
            pass

    b = LoopBlock(LoopConfig(period=T, readback_tolerance=0.5, readback_samples=2),
                  LoopStep(NaNAfter(), Actuator(U_MIN, U_MAX, None, T), 0.0))
    rows = [b.finish(b.step(Reading(0.0, True, readback=-5.0), 1.0), True) for _ in range(10)]
    assert rows[7].status & Status.CV_READBACK
    assert rows[7].cv_applied == rows[6].cv_applied == 1.0  # held, never NaN
    assert any(e.kind == "alarm" and "not usable" in e.text for e in rows[7].events)
    assert b.bad_outputs == 3
