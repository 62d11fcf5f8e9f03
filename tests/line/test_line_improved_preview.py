"""``improved`` on the dosing line with the setpoint preview (issue 14, item 2 and the targets).

Where the reference values come from:

* On a quiet belt (no weigher noise, no feed fluctuation, no flowmeter noise) the previewed
  loop delivers the Gaussian-smoothed requirement (the controller's σ_s): the model is the
  plant, so what remains is the zero-order hold, measured 3e−6 kg/s on a feed ramp; without
  the preview the same loop is 1.5e−2 kg/s off.
* The shift bias: with the weigher's noise the TD of the no-preview path passes noise as
  setpoint steps and the law drives the pump into its nearer limit (module docstring of
  ``controllers.kinds.improved``); the loop's share of the shift error (the error less the
  perfect loop's, ``floor``) measured +0.092 / +0.101 % on two seeds without the preview,
  −0.006 / +0.002 % with it.
* Issue 14's targets on line-shift: MAD <= 0.6 × the best other kind's per layer, |shift
  error| <= 0.02 % per layer (the best other kinds: smith-pi 0.445 / 0.498).
"""

import dataclasses
import tomllib

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from gluedose.controllers import make_controller
from gluedose.experiments.line_benchmark import line_benchmark, vary_pumps
from gluedose.line import load_line_scenario, parse_line_scenario, simulate_line

SURFACE = """
name = "surface-steady"
[run]
duration = DURATION
warm_up = 60.0
seed = SEED
[controller]
kind = "improved"
[layers.surface]
resin_ratio_pct = 10.5
pump = { rated_flow = 2.0 }
flowmeter = { noise_std = FLOWMETER }
case = { capacity = 2500.0, low_low = 300.0, low = 800.0, high = 1600.0, initial = 1600.0 }
[layers.surface.glue]
adhesive = 76.0
curing_agent = 3.0
waterproof_agent = 5.0
curing_buffer_agent = 1.0
water = 15.0
[layers.surface.belt]
load = 8.0
speed = 0.5
transport_distance = 10.0
BELT
changes = [{ time = 100.0, load = 9.0, ramp = 30.0 }]
"""
QUIET = "load_noise_std = 0.0\nspeed_noise_std = 0.0\nvariation_pct = 0.0"


def surface_line(duration, *, quiet, seed=0):
    text = (SURFACE.replace("DURATION", str(duration)).replace("SEED", str(seed))
            .replace("FLOWMETER", "0.0" if quiet else "0.003")
            .replace("BELT", QUIET if quiet else ""))
    return parse_line_scenario(tomllib.loads(text), "surface-steady.toml")


class WithoutPreview:
    """Kind ``improved`` as a kind that takes no preview: the line shifts its setpoint."""

    kind = "improved"

    def __init__(self, sc):
        self.inner = make_controller("improved", {}, sc.design_context())
        self.parameters = self.inner.parameters

    def reset(self):
        self.inner.reset()

    def update(self, y, r):
        return self.inner.update(y, r)

    def track(self, u, manual=False):
        self.inner.track(u, manual)

    def signals(self):
        return self.inner.signals()


def without_preview(sc):
    lead = simulate_line(sc, compare=False).lead  # improved's own tracking delay
    return simulate_line(dataclasses.replace(sc, lead=lead), compare=False,
                         controllers=lambda _layer: WithoutPreview(sc))


def test_quiet_belt_flow_is_the_smoothed_requirement_from_the_feed_ramp_on():
    sc = surface_line(300.0, quiet=True)
    res = simulate_line(sc, compare=False)
    lr = res.preview.layers["surface"]
    sigma = res.controller_parameters["preview_smoothing"]
    smoothed = gaussian_filter1d(lr.ideal_flow, sigma / sc.run.dt, truncate=4.0)
    inside = slice(100, lr.t.size - 100)  # the filter's own edges
    assert np.max(np.abs(lr.flow - smoothed)[inside]) < 1e-4  # kg/s, of about 0.9
    late = without_preview(sc).preview.layers["surface"]
    assert np.max(np.abs(late.flow - lr.ideal_flow)[inside]) > 1e-2
    assert lr.metrics.resin_ratio_mad_pct < 0.1 * late.metrics.resin_ratio_mad_pct


@pytest.mark.parametrize("seed", [0, 2])
def test_with_the_preview_the_loop_adds_no_shift_bias(seed):
    sc = surface_line(900.0, quiet=False, seed=seed)

    def loop_share(run):
        lr = run.preview.layers["surface"]
        return lr.metrics.resin_ratio_error_pct - lr.floor.resin_ratio_error_pct

    assert abs(loop_share(simulate_line(sc, compare=False))) < 0.015
    assert loop_share(without_preview(sc)) > 0.05


def test_network_identifies_a_corner_pump_while_previewing():
    corner = {"plant.dead_time_scale": 1.3, "plant.gain_scale": 1.2,
              "plant.tau1_scale": 0.8, "plant.tau2_scale": 0.8}
    base = surface_line(300.0, quiet=False)
    nominal = simulate_line(base, compare=False).preview.layers["surface"].metrics
    sc = vary_pumps(base, corner)
    ctrls = {}

    def make(layer):
        ctrls[layer] = make_controller("improved", {}, sc.design_context())
        return ctrls[layer]

    varied = simulate_line(sc, compare=False, controllers=make).preview.layers["surface"]
    assert ctrls["surface"].signals()["active_factors"] == (1.2, 0.8, 1.3)
    assert varied.metrics.resin_ratio_mad_pct < 1.2 * nominal.resin_ratio_mad_pct


def test_line_shift_meets_the_targets_of_issue_14():
    bench = line_benchmark(load_line_scenario("line-shift"), ["improved", "smith-pi"])
    for layer in ("surface", "core"):
        ours = bench["kinds"]["improved"]["layers"][layer]
        other = bench["kinds"]["smith-pi"]["layers"][layer]
        assert ours["resin_ratio_mad_pct"] <= 0.6 * other["resin_ratio_mad_pct"]
        assert abs(ours["resin_ratio_error_pct"]) <= 0.02
        assert ours["tv_u"] < other["tv_u"]
        assert ours["resin_ratio_mad_pct"] > bench["floor"][layer]["resin_ratio_mad_pct"]
