"""Closed-loop results of every kind pinned to their measured values (±1 %).

The values are those of `gluedose benchmark plant-scale|plant-scale-noise --controllers ...`
at the commit that introduced this file (the tables of docs/controllers/index.md; they also
equal the first study's numbers in docs/paper.md to 1 %). A change to a kernel, the loop step,
the actuator or the metrics that moves any of them fails here: flipping the PID anti-windup sign
(pid-simc IAE 707 → 2601) or dropping the Smith predictor's correction (665 → 1313) does.
"""

import pytest

from gluedose.metrics import compute_metrics
from gluedose.simulation import load_scenario, simulate

# kind: (IAE, servo overshoot [%], saturation fraction, verdict)
PINS = {
    "plant-scale": {
        "constant": (2257.860996900643, 0.0, 0.0, "not-settled"),
        "pi-simc": (878.9148396645139, 12.421672881453306, 0.0, "stable"),
        "pid-simc": (706.604632791402, 13.391995353063226, 0.030975, "stable"),
        "smith-pi": (665.0667215134318, 14.709181747069735, 0.038525, "stable"),
        "adrc": (1030.1119765029823, 4.013892782561741, 0.0, "stable"),
        "smc": (1124.1243617392392, 17.3874289454192, 0.10145, "stable"),
        "paper-compound": (2052.9750326782028, 58.64476071437828, 1.0, "limit-cycle"),
        "improved": (527.7912081854505, 0.0, 0.0, "stable"),
    },
    "plant-scale-noise": {
        "constant": (2257.860996900643, 0.0, 0.0, "not-settled"),
        "pi-simc": (878.9162593732251, 12.421672881453306, 0.0, "stable"),
        "pid-simc": (706.6049919811162, 13.391995353063226, 0.03095, "stable"),
        "smith-pi": (665.0702646723648, 14.709181747069735, 0.0386, "stable"),
        "adrc": (1029.9923030722962, 4.013892782561741, 0.0, "stable"),
        "smc": (1124.3149753454156, 17.3874289454192, 0.102125, "stable"),
        "paper-compound": (1554.4568972012626, 58.64476071437828, 1.0, "limit-cycle"),
        "improved": (528.250140161659, 0.0, 0.0, "stable"),
    },
}
CASES = [(s, k) for s, kinds in PINS.items() for k in kinds]


@pytest.fixture(scope="module")
def scenarios():
    return {name: load_scenario(name) for name in PINS}


@pytest.mark.parametrize(("scenario", "kind"), CASES)
def test_closed_loop_result_is_pinned(scenarios, scenario, kind):
    sc = scenarios[scenario]
    m = compute_metrics(simulate(sc, kind), simulate(sc, kind, servo=True))
    iae, overshoot, saturation, verdict = PINS[scenario][kind]
    assert m["iae"] == pytest.approx(iae, rel=0.01)
    assert m["overshoot_pct"] == pytest.approx(overshoot, rel=0.01, abs=0.01)
    assert m["saturation_fraction"] == pytest.approx(saturation, rel=0.01, abs=1e-3)
    assert m["verdict"] == verdict
