"""95 % intervals from noisy data hold the true value in about 95 % of the records.

40 records per class (noise σ = 0.05 on an output step of 5–12.5, 600 s at dt = 0.2 s, seeds
0…39, fixed). For a correct 95 % interval the number of misses among 40 is Binomial(40, 0.05)
(mean 2); 6 or more misses happen with probability 0.016, so at least 35 hits are required of
every parameter. Measured when written: 36–40 hits per parameter (seeds 0…39).
"""

import numpy as np
import pytest
from identify_cases import CASES, known_plant

from gluedose.identification import identify

SEEDS = 40


@pytest.mark.parametrize(("name", "gain", "phi"), CASES)
def test_interval_coverage_over_seeds(make_step, name, gain, phi):
    _, model, drift, truth = known_plant(name, gain, phi)
    t, u, y0 = make_step(model, 0.2, 600.0, drift=drift)
    hits = dict.fromkeys(truth, 0)
    for seed in range(SEEDS):
        y = y0 + 0.05 * np.random.default_rng(seed).standard_normal(t.size)
        res = identify(t, u, y, name)
        for key, value in truth.items():
            lo, hi = res.ci95[key]
            hits[key] += lo <= value <= hi
    assert min(hits.values()) >= 35, hits
