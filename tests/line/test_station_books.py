"""The station's bookkeeping, fact by fact (each test kills mutants the shift tests let live).

Torricelli discharge q = c·√m is integrated exactly over a step: √m(t+h) = √m(t) − c·h/2; a
throttle valve fills fill_rate·h per step and its self-closing detector stops the fill exactly
at the set quantity; a tank that cannot feed every open valve shares what it has in proportion
to the demands; a refill fills the tank up to its capacity, at its time; tank alarms are raised
once per crossing (not again while low, nor after a refill); the case-low-low alarm states the
time to dry from the pump's draw rate.
"""

import math

import numpy as np
import pytest

from gluedose.line import (
    RAW_MATERIALS,
    CaseCommands,
    CaseConfig,
    GlueRecipe,
    MixingStation,
    Refill,
    StationConfig,
    default_material,
    default_materials,
    physics_step,
)
from gluedose.line._physics import FaultSet, StationPhysics

CORE = GlueRecipe(
    adhesive=82.0, curing_agent=8.0, waterproof_agent=5.0, curing_buffer_agent=2.0, water=3.0
)
CASE = CaseConfig(capacity=3000.0, low_low=400.0, low=1000.0, high=2000.0, initial=1010.0)
N = len(RAW_MATERIALS)
NO = (False,) * N


def phys(tanks=None, barrels=None):
    mats = default_materials()
    return mats, StationPhysics(
        tanks=np.array([m.tank_initial for m in mats] if tanks is None else tanks, float),
        barrels=np.zeros((1, N)) if barrels is None else np.array([barrels], float),
        case=np.zeros((1, N)),
        throttle_open=np.zeros((1, N), dtype=bool),
        waste=np.zeros(N),
        drawn_from_tanks=np.zeros(N),
    )


def test_torricelli_discharge_is_exact():
    mats, ph = phys(barrels=[200.0, 0, 0, 0, 0])
    cmd = CaseCommands((0.0,) * N, NO, (True, *NO[1:]), NO)
    h = 2.0
    new = physics_step(mats, ph, [cmd], [0.0], FaultSet(), 0.0, h)
    c = mats[0].discharge_coefficient
    left = (math.sqrt(200.0) - c * h / 2.0) ** 2
    assert new.barrels[0, 0] == pytest.approx(left, rel=1e-12)
    assert new.case[0, 0] == pytest.approx(200.0 - left, rel=1e-12)


def test_fill_rate_per_step_and_the_exact_stop_at_the_set_quantity():
    mats, ph = phys()
    water = RAW_MATERIALS.index("water")
    sp = [0.0] * N
    sp[water] = 10.0
    cmd = CaseCommands(tuple(sp), tuple(i == water for i in range(N)), NO, NO)
    h = 0.3  # 1.2 kg a step: the last step of the fill is a partial one (0.4 kg)
    ph = physics_step(mats, ph, [cmd], [0.0], FaultSet(), 0.0, h)
    assert ph.barrels[0, water] == pytest.approx(mats[water].fill_rate * h, rel=1e-12)
    for k in range(1, 40):
        ph = physics_step(mats, ph, [cmd], [0.0], FaultSet(), k * h, h)
    assert ph.barrels[0, water] == pytest.approx(10.0, rel=1e-12)  # not a step's worth more
    assert not ph.throttle_open[0, water]  # the detector closed the valve


def test_a_small_valve_fills_in_small_steps():
    """0.6 kg a step (curing agent, 2 kg/s, h = 0.3 s): every step adds fill_rate·h."""
    mats, ph = phys()
    curing = RAW_MATERIALS.index("curing_agent")
    sp = [0.0] * N
    sp[curing] = 5.0
    cmd = CaseCommands(tuple(sp), tuple(i == curing for i in range(N)), NO, NO)
    for k in range(3):
        ph = physics_step(mats, ph, [cmd], [0.0], FaultSet(), k * 0.3, 0.3)
    assert ph.barrels[0, curing] == pytest.approx(3 * mats[curing].fill_rate * 0.3, rel=1e-12)


def test_a_short_tank_shares_in_proportion_to_the_demands():
    mats = default_materials()
    water = RAW_MATERIALS.index("water")
    tanks = [m.tank_initial for m in mats]
    tanks[water] = 3.0
    ph = StationPhysics(tanks=np.array(tanks, float), barrels=np.zeros((2, N)),
                        case=np.zeros((2, N)), throttle_open=np.zeros((2, N), dtype=bool),
                        waste=np.zeros(N), drawn_from_tanks=np.zeros(N))
    sp = [0.0] * N
    sp[water] = 50.0
    opened = tuple(i == water for i in range(N))
    cmd = CaseCommands(tuple(sp), opened, NO, NO)
    new = physics_step(mats, ph, [cmd, cmd], [0.0, 0.0], FaultSet(layers=("surface", "core")),
                       0.0, 1.0)
    assert new.barrels[:, water] == pytest.approx([1.5, 1.5], rel=1e-12)
    assert new.tanks[water] == pytest.approx(0.0, abs=1e-12)
    assert new.drawn_from_tanks[water] == pytest.approx(3.0, rel=1e-12)


def _station(**kw):
    return MixingStation(default_materials(), {"core": kw.pop("case", CASE)}, {"core": CORE},
                         **kw)


def test_refill_fills_up_to_capacity_at_its_time():
    water = RAW_MATERIALS.index("water")
    cap = default_material("water").tank_capacity
    refills = (Refill(time=10.0, material="water", mass=1e6),
               Refill(time=10.0, material="curing_agent", mass=5.0),  # two at the same time
               Refill(time=10.5, material="water", mass=50.0),  # into a full tank: nothing
               Refill(time=12.0, material="curing_agent", mass=7.0))
    st = _station(station=StationConfig(), refills=refills)
    before = st.physics.tanks[water]
    curing = RAW_MATERIALS.index("curing_agent")
    curing_before = st.physics.tanks[curing]
    st.tick(9.0, 1.0, {"core": 0.0})
    assert st.physics.tanks[water] == pytest.approx(before, abs=1e-9)
    st.tick(10.0, 1.0, {"core": 0.0})
    assert st.physics.tanks[water] == pytest.approx(cap, rel=1e-12)
    assert st.refilled_kg[water] == pytest.approx(cap - before, rel=1e-12)
    assert st.refilled_kg[curing] == pytest.approx(5.0, rel=1e-12)
    st.tick(12.0, 1.0, {"core": 0.0})
    assert st.refilled_kg[curing] == pytest.approx(12.0, rel=1e-12)  # every refill, in turn
    assert st.physics.tanks[curing] == pytest.approx(curing_before + 12.0, rel=1e-12)
    assert st.refilled_kg[water] == pytest.approx(cap - before, rel=1e-12)


def test_defaults_an_empty_case_and_no_draw_without_a_pump():
    st = _station(case=CaseConfig(capacity=3000.0, low_low=400.0, low=1000.0, high=2000.0,
                                  initial=0.0))
    assert st.station == StationConfig()
    assert st.case_mass("core") == 0.0
    full = _station()
    full.tick(0.0, 1.0, {})  # no pump entry: nothing drawn
    assert full.case_mass("core") == pytest.approx(CASE.initial, rel=1e-12)


def test_tank_alarm_once_per_crossing_not_again_after_a_refill():
    curing = RAW_MATERIALS.index("curing_agent")
    mats = list(default_materials())
    mats[curing] = default_material("curing_agent", tank_initial=5.0)
    st = MixingStation(mats, {"core": CASE}, {"core": CORE}, StationConfig(),
                       refills=(Refill(time=5.0, material="curing_agent", mass=500.0),))
    kinds = []
    for j in range(3):
        kinds += [a.kind for a in st.tick(float(j), 1.0, {"core": 0.0})]
    assert kinds.count("raw-material-low") == 1
    st2_kinds = [a.kind for j in range(3, 8) for a in st.tick(float(j), 1.0, {"core": 0.0})]
    assert "raw-material-low" not in st2_kinds  # refilled at t = 5: above low, no new alarm


def test_case_low_low_states_the_time_to_dry_from_the_draw_rate():
    st = _station(case=CaseConfig(capacity=3000.0, low_low=400.0, low=1000.0, high=2000.0,
                                  initial=390.0))
    alarms = st.tick(0.0, 2.0, {"core": 6.0})  # 3 kg/s over a 2 s step
    text = next(a.text for a in alarms if a.kind == "case-low-low")
    assert f"dry in ≈ {390.0 / 3.0 / 60.0:.1f} min at 3.00 kg/s" in text
    idle = _station(case=CaseConfig(capacity=3000.0, low_low=400.0, low=1000.0, high=2000.0,
                                    initial=390.0))
    text = next(a.text for a in idle.tick(0.0, 1.0, {}) if a.kind == "case-low-low")
    assert "not drawn at 0.00 kg/s" in text
