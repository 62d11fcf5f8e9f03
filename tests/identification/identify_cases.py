"""The known plants of the identification tests and their true parameters (shared by the exact
and the interval tests)."""

import numpy as np

from gluedose.identification import MODEL_CLASSES

# (class, gain, φ + dead time); dead times not a multiple of dt = 0.1
CASES = [
    ("foptd", 2.5, [20.0, 6.237]),
    ("soptd", 1.3, [12.0, 4.0, 3.733]),
    ("soptd-complex", 1.1, [0.4, 0.2, 2.005]),
    ("integrating", 0.05, [10.0, 3.0041]),
]
Y0 = 3.0  # the operating point's output of conftest.step_test
DRIFT = 0.002  # output drift of the integrating case [units/s]


def known_plant(name, gain, phi):
    """(class, model, drift, true parameters by name) of one case."""
    cls = MODEL_CLASSES[name]
    drift = DRIFT if cls.integrating else 0.0
    truth = dict(zip(cls.parameter_names, [gain, *phi, Y0] + ([drift] if drift else []),
                     strict=True))
    return cls, cls.model(gain, np.array(phi)), drift, truth
