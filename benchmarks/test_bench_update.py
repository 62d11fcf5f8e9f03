"""µs per scalar ``update`` for every registered controller kind (median over many rounds).

Targets (issue 5): paper-compound ≤ 2 µs, pi-simc ≤ 1 µs on the 2-core reference machine.
The timed call is the full protocol step a runtime makes: ``update`` then ``track``.
"""

import pytest

from gluedose.controllers import DesignContext, controller_kinds, make_controller
from gluedose.plants import paper_plant

CTX = DesignContext(model=paper_plant(), dt=0.01, u_min=-15.0, u_max=35.0, time_scale=80.0)


@pytest.mark.parametrize("kind", sorted(controller_kinds()))
def test_update_us(benchmark, kind):
    ctrl = make_controller(kind, {}, CTX)
    ctrl.update(0.0, 1.0)
    update = ctrl.update
    benchmark.group = "scalar update"
    benchmark.extra_info["kind"] = kind
    benchmark(update, 0.3, 1.0)
