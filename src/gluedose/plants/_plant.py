"""A thin stateful shell over the plant kernels, one sample per call."""

from __future__ import annotations

import numpy as np

from gluedose._validation import finite_signal
from gluedose.plants._discrete import DiscretePlant, discretise, plant_advance, plant_output
from gluedose.plants._model import LinearModel


class Plant:
    """Sampled plant: ``output()`` gives y_k, ``step(v)`` applies v_k and moves to k + 1.

    Parameters
    ----------
    model : LinearModel
        Continuous model; its dead time is exact at every sample.
    dt : float
        Sample time [s].

    Notes
    -----
    Version history: ``"zoh-v1"`` — exact ZOH with modified-z fractional delay.
    """

    version = "zoh-v1"

    def __init__(self, model: LinearModel, dt: float) -> None:
        self.discrete: DiscretePlant = discretise(model, dt)
        self._x = self.discrete.initial_state()

    def reset(self) -> None:
        """Return to rest: zero state and zero input history."""
        self._x = self.discrete.initial_state()

    def output(self) -> float:
        """Current sampled output y_k."""
        return float(plant_output(self.discrete.params, self._x))

    def step(self, v: float) -> float:
        """Apply input v_k over one sample; return y_{k+1}."""
        plant_advance(self.discrete.params, self._x, finite_signal("plant input", v))
        return self.output()

    @property
    def state(self) -> np.ndarray:
        """Copy of the kernel state vector."""
        return self._x.copy()

    def __repr__(self) -> str:
        m = self.discrete.model
        return f"Plant(num={m.num}, den={m.den}, dead_time={m.dead_time}, dt={self.discrete.dt})"
