"""The result of one closed-loop run."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True, slots=True, eq=False)
class SimulationResult:
    """Sampled signals of one closed-loop run (all arrays of equal length).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s], t_k = k·dt.
    r, r_clean : numpy.ndarray
        Setpoint given to the controller (with interference) and the clean reference.
    y, y_meas : numpy.ndarray
        True plant output and the flowmeter reading (with noise).
    u, u_applied : numpy.ndarray
        Controller output and the input the actuator applied (limits, rate limit).
    d : numpy.ndarray
        Input-equivalent disturbance (pump units), added to u_applied before the dead time.
    kind : str
        Controller kind.
    parameters : mapping
        Parameters the controller used.
    diverged_at : float or None
        Time [s] the run was stopped as diverged (|y| or |u| beyond the engine's bound, or a
        non-finite value); None if it ran to the end.
    u_min, u_max : float
        Actuator limits.
    dead_time : float
        The simulated plant's dead time [s] (for the IAE lower bound).
    scenario_name : str
        Name of the scenario.
    dt : float
        Sample time [s].
    steps_planned : int
        Number of samples the scenario asks for (len(t) is smaller when diverged).
    """

    t: np.ndarray
    r: np.ndarray
    r_clean: np.ndarray
    y: np.ndarray
    y_meas: np.ndarray
    u: np.ndarray
    u_applied: np.ndarray
    d: np.ndarray
    kind: str
    parameters: Mapping[str, Any] = field(default_factory=dict)
    diverged_at: float | None = None
    u_min: float = -np.inf
    u_max: float = np.inf
    dead_time: float = 0.0
    scenario_name: str = ""
    dt: float = 1.0
    steps_planned: int = 0

    @property
    def diverged(self) -> bool:
        """True if the run was stopped early as diverged."""
        return self.diverged_at is not None

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns of docs/design.md (outputs), in order."""
        return {
            "t": self.t,
            "r": self.r,
            "r_clean": self.r_clean,
            "y": self.y,
            "y_meas": self.y_meas,
            "u": self.u,
            "u_applied": self.u_applied,
            "d": self.d,
        }
