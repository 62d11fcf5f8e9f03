"""The line's program against its plant: each layer's loop is the loop block (a bad flowmeter
reading gets the block's fault reaction, the other layer is untouched)."""

import dataclasses

import numpy as np
import pytest

from gluedose.line import load_line_scenario
from gluedose.line._plant import LinePlant, line_clock
from gluedose.line._program import LineProgram
from gluedose.line._simulate import run_line


@pytest.fixture(scope="module")
def scenario():
    sc = load_line_scenario("line-shift")
    return dataclasses.replace(sc, run=dataclasses.replace(sc.run, duration=60.0, warm_up=30.0),
                               recipe_changes=(), refills=())


class NanMeter:
    """The plant, with the core flowmeter answering NaN over [t0, t1) of shift time."""

    def __init__(self, plant, t0, t1):
        self.plant, self.t0, self.t1 = plant, t0, t1

    def __getattr__(self, name):
        return getattr(self.plant, name)

    def flowmeter(self, name):
        t = self.plant.clock.time(self.plant.g)
        if name == "core" and self.t0 <= t < self.t1:
            return float("nan")
        return self.plant.flowmeter(name)


def _run(sc, io_wrap=None):
    clock = line_clock(sc)
    plant = LinePlant(sc, clock)
    program = LineProgram(sc, 5.0, clock)
    modes = {n: [] for n in program.names}
    events = []
    program.listeners.append(lambda k, outs: [
        (modes[n].append(o.mode), events.extend((n, e.kind, e.text) for e in o.events))
        for n, o in outs.items()])
    io = plant if io_wrap is None else io_wrap(plant)
    program.start(io)
    for g in range(clock.total):
        program.cycle(io, g)
        plant.advance()
    return clock, program, modes, events


def test_a_nan_flowmeter_holds_the_pump_and_the_loop_returns_to_auto(scenario):
    clock, clean, _, _ = _run(scenario)
    _, faulty, modes, events = _run(scenario, lambda p: NanMeter(p, 20.0, 22.0))
    k0 = clock.n_warm + round(20.0 / clock.dt)
    k1 = clock.n_warm + round(22.0 / clock.dt)
    core = modes["core"]
    assert set(core[k0 + 2:k1]) == {"substitute"}  # after fault_samples = 3 bad samples
    assert core[k1 + 20] == "auto"
    assert core[-1] == "auto"
    u = faulty.layers["core"].u
    assert np.all(u[k0:k1] == u[k0 - 1])  # held at the last good command
    assert any(n == "core" and kind == "fault" and "pv_nan" in text
               for n, kind, text in events)
    # the surface loop is its own block: bit for bit the clean run
    np.testing.assert_array_equal(faulty.layers["surface"].u, clean.layers["surface"].u)
    assert not np.array_equal(u, clean.layers["core"].u)


def test_run_line_is_the_same_drive(scenario):
    clock = line_clock(scenario)
    plant, program = LinePlant(scenario, clock), LineProgram(scenario, 5.0, clock)
    run_line(scenario, plant, program)
    _, by_hand, _, _ = _run(scenario)
    np.testing.assert_array_equal(program.layers["core"].u, by_hand.layers["core"].u)


def test_a_skipped_period_is_recorded_and_the_pump_kept(scenario):
    clock = line_clock(scenario)
    plant, program = LinePlant(scenario, clock), LineProgram(scenario, 5.0, clock)
    rows = []
    program.listeners.append(lambda k, outs: rows.append((k, outs["core"])))
    program.start(plant)
    g_skip = clock.belt_lead + clock.n_warm + 50
    for g in range(g_skip + 20):
        if g == g_skip:
            program.skip(g)  # the program did not run: the plant moves on regardless
        else:
            program.cycle(plant, g)
        plant.advance()
    k = clock.flow_index(g_skip)
    got = dict(rows)
    assert got[k].pv is None
    assert got[k].status & 0x0800  # overrun
    u = program.layers["core"].u
    assert u[k] == u[k - 1]
    assert got[k + 1].mode == "auto"
    assert sorted(got) == list(range(clock.n_warm + 70))  # every period has its row
