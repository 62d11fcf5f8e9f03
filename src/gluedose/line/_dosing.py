"""Dosing side of the line: belt weigher, ratio setpoint with preview, pump and flowmeter.

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, "Improved active disturbance rejection control of a
   particleboard glue mixing and dosing system", Algorithms 12 (2019) 259, section 2, Figs. 2–3,
   Eq. (4).

Units and conventions
---------------------
Every flow is a **mass** flow [kg/s]: the belt weigher measures mass, the E+H flowmeter of [P]
is taken to be a Coriolis mass flowmeter (Promass), and the recipe is a mass ratio. Particle mass
is converted to *dry* mass with the moisture content on a dry basis, mc [%].

Belt weigher (Fig. 2: weighing sensor + "gyral coder", i.e. the belt encoder)::

    m_wet = w · v                       w: belt load [kg/m], v: belt speed [m/s]  → [kg/s]
    m_dry = m_wet / (1 + mc/100)

Glue flow setpoint for one layer::

    Q_sp = m_dry · (R / 100) / s_glue   R: resin ratio [% resin solids on dry particles]
                                        s_glue: resin solids fraction of the mixed glue [-]

Transport and preview. The load lies on the belt, so the material weighed at belt coordinate s
reaches the blender when the belt has moved a further L (the ``transport_distance``); at time t
the blender receives ``m(t) = w(s(t) − L) · v(t)``, a delay L/v. The setpoint for the particles
that arrive at t + T_lead is known now, from the load already weighed at s(t) + v·T_lead − L
(speed assumed constant over the lead, positions from the encoder). Presenting that setpoint
T_lead early cancels the flow loop's lag: with T_lead = the loop's mean setpoint-to-flow delay
(its dead time plus the closed loop's lag, :func:`mean_tracking_delay`) the glue arrives with the
particles to first order. T_lead = 0 is "no preview": the setpoint follows the particles arriving
now, and the glue arrives one loop lag late. A lead longer than the transport delay is cut to it.

Pump and flow loop. The flow loop's u is the inverter frequency as a deviation from the 15 Hz
operating point, u ∈ [−15, 35] Hz (0–50 Hz). Its plant is Eq. (4) of [P] in normalised units,
gain 1 per Hz: y = G(s)·u is the *effective* pump frequency deviation (motor, inverter ramp and
pump inertia, the 3.73 s dead time), and the pump characteristic Q(f) turns it into glue flow,
``Q = Q_pump(15 + y)`` (a Wiener model). The loop's output unit is one Hz-equivalent of flow:
``flow_scale = dQ/df at 15 Hz`` [kg/s per unit]; the controller sees
``y_meas = (Q_meas − Q_op) / flow_scale`` and ``r = (Q_sp − Q_op) / flow_scale`` with
Q_op = Q_pump(15 Hz). With the default linear characteristic Q = rated_flow · f / 50 this is exact
and the loop is Eq. (4) with gain 1; a measured, curved characteristic changes the loop gain away
from 15 Hz as a real pump does. The flowmeter adds white noise [kg/s] to the delivered flow.
"""

from __future__ import annotations

import itertools
import math
from bisect import bisect_right
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import lfilter

from gluedose._validation import finite_param, nonnegative_param, positive_param
from gluedose.controllers import DesignContext, make_controller
from gluedose.errors import ConfigError
from gluedose.plants import LinearModel
from gluedose.simulation import parse_scenario, simulate

#: Pump operating point of the paper's flow loop [Hz] ([P] section 3: "15 Hz input frequency").
OPERATING_HZ = 15.0
#: Inverter range [Hz].
MAX_HZ = 50.0
#: Limits of the flow loop's u, a deviation from the operating point [Hz].
U_MIN = -OPERATING_HZ
U_MAX = MAX_HZ - OPERATING_HZ


def belt_mass_flow(load: float, speed: float) -> float:
    """Wet particle mass flow on the belt [kg/s] from load [kg/m] and speed [m/s].

    Examples
    --------
    >>> belt_mass_flow(16.0, 0.5)
    8.0
    """
    return load * speed


def dry_mass_flow(wet_flow: float, moisture_pct: float) -> float:
    """Dry particle mass flow [kg/s] from the wet flow [kg/s] and the moisture [% dry basis].

    Examples
    --------
    >>> round(dry_mass_flow(8.0, 3.0), 6)
    7.76699
    """
    return wet_flow / (1.0 + moisture_pct / 100.0)


def glue_flow_setpoint(
    dry_flow: float, resin_ratio_pct: float, resin_solids_fraction: float
) -> float:
    """Glue mass-flow setpoint Q_sp = m_dry · (R/100) / s_glue [kg/s].

    Parameters
    ----------
    dry_flow : float
        Dry particle mass flow m_dry [kg/s].
    resin_ratio_pct : float
        Recipe resin ratio R [% resin solids on dry particles].
    resin_solids_fraction : float
        Resin solids fraction of the mixed glue s_glue [-], > 0.

    Examples
    --------
    >>> round(glue_flow_setpoint(7.76699, 7.5, 0.533), 4)
    1.0929
    """
    return dry_flow * (resin_ratio_pct / 100.0) / resin_solids_fraction


@dataclass(frozen=True, slots=True, kw_only=True)
class BeltChange:
    """A change of the feed on one layer's weigher belt (screw feeder or belt drive).

    Parameters
    ----------
    time : float
        Start of the change [s from shift start], >= 0.
    load : float, optional
        New belt load [kg/m], > 0 (unchanged if omitted).
    speed : float, optional
        New belt speed [m/s], > 0 (unchanged if omitted).
    ramp : float
        Duration of the linear ramp to the new values [s], >= 0 (0: a step).
    """

    time: float
    load: float | None = None
    speed: float | None = None
    ramp: float = 30.0

    def __post_init__(self) -> None:
        nonnegative_param("time", self.time)
        nonnegative_param("ramp", self.ramp)
        object.__setattr__(self, "time", float(self.time))
        object.__setattr__(self, "ramp", float(self.ramp))
        if self.load is not None:
            object.__setattr__(self, "load", positive_param("load", self.load))
        if self.speed is not None:
            object.__setattr__(self, "speed", positive_param("speed", self.speed))
        if self.load is None and self.speed is None:
            raise ConfigError(f"a belt change at time {self.time!r} must set load or speed")


@dataclass(frozen=True, slots=True, kw_only=True)
class BeltConfig:
    """One layer's weigher belt: feed, transport to the blender and sensor noise.

    Parameters
    ----------
    load : float
        Belt load at the start of the shift [kg/m], > 0.
    speed : float
        Belt speed at the start of the shift [m/s], > 0.
    transport_distance : float
        Belt travel from the weighing sensor to the blender inlet L [m], > 0.
    moisture_pct : float
        Particle moisture content [% on a dry basis], >= 0.
    load_noise_std : float
        Weighing-sensor noise, white, per sample [kg/m], >= 0.
    speed_noise_std : float
        Encoder speed noise, white, per sample [m/s], >= 0.
    variation_pct : float
        Standard deviation of the true, slow load fluctuation (lumpy feed) [% of load], >= 0.
    variation_time : float
        Correlation time of that fluctuation (first-order, Ornstein–Uhlenbeck) [s], > 0.
    changes : sequence of BeltChange
        Scheduled feed changes, in time order.
    """

    load: float
    speed: float
    transport_distance: float
    moisture_pct: float = 3.0
    load_noise_std: float = 0.15
    speed_noise_std: float = 0.002
    variation_pct: float = 3.0
    variation_time: float = 20.0
    changes: tuple[BeltChange, ...] = ()

    def __post_init__(self) -> None:
        for name in ("load", "speed", "transport_distance", "variation_time"):
            object.__setattr__(self, name, positive_param(name, getattr(self, name)))
        for name in ("moisture_pct", "load_noise_std", "speed_noise_std", "variation_pct"):
            object.__setattr__(self, name, nonnegative_param(name, getattr(self, name)))
        changes = tuple(self.changes)
        for i, c in enumerate(changes):
            if not isinstance(c, BeltChange):
                raise ConfigError(f"changes[{i}] must be a BeltChange, got {c!r}")
            if i and not c.time >= changes[i - 1].time:
                raise ConfigError(
                    f"changes must be in time order, got changes[{i}].time = {c.time!r} after "
                    f"{changes[i - 1].time!r}"
                )
        object.__setattr__(self, "changes", changes)

    @property
    def min_speed(self) -> float:
        """Lowest scheduled belt speed [m/s]."""
        return min([self.speed] + [c.speed for c in self.changes if c.speed is not None])

    @property
    def max_speed(self) -> float:
        """Highest scheduled belt speed [m/s]."""
        return max([self.speed] + [c.speed for c in self.changes if c.speed is not None])

    def schedule(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scheduled load [kg/m] and speed [m/s] at times ``t`` [s] (ramps, no fluctuation)."""
        load = np.full(t.shape, self.load)
        speed = np.full(t.shape, self.speed)
        last_load, last_speed = self.load, self.speed
        for c in self.changes:
            if c.ramp > 0:
                frac = np.clip((t - c.time) / c.ramp, 0.0, 1.0)
            else:
                frac = (t >= c.time).astype(float)
            if c.load is not None:
                load += (c.load - last_load) * frac
                last_load = c.load
            if c.speed is not None:
                speed += (c.speed - last_speed) * frac
                last_speed = c.speed
        return load, speed


@dataclass(frozen=True, slots=True, eq=False)
class BeltSignals:
    """Sampled belt signals of one layer on a uniform time grid.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s].
    load, speed : numpy.ndarray
        True load at the weighing sensor [kg/m] and belt speed [m/s].
    position : numpy.ndarray
        True belt coordinate at the weighing sensor [m].
    load_meas, speed_meas, position_meas : numpy.ndarray
        Weighing-sensor load [kg/m], encoder speed [m/s] and encoder position [m].
    weigher_dry : numpy.ndarray
        Measured dry mass flow at the weigher [kg/s].
    arrival_dry : numpy.ndarray
        True dry mass flow arriving at the blender [kg/s].
    transport_delay : numpy.ndarray
        L / v [s].
    """

    t: np.ndarray
    load: np.ndarray
    speed: np.ndarray
    position: np.ndarray
    load_meas: np.ndarray
    speed_meas: np.ndarray
    position_meas: np.ndarray
    weigher_dry: np.ndarray
    arrival_dry: np.ndarray
    transport_delay: np.ndarray
    config: BeltConfig = field(repr=False)

    def predicted_arrival_dry(self, lead: float) -> np.ndarray:
        """Dry mass flow [kg/s] expected at the blender ``lead`` seconds ahead, from measurements.

        At sample k the particles that reach the blender at t_k + lead sit at encoder coordinate
        ``p = s_meas(t_k) + v_meas(t_k)·lead − L``; their load was weighed when the encoder read
        p (interpolated), and they will arrive at the current speed. ``p`` is cut to the latest
        weighed coordinate, so the prediction is causal (lead beyond L/v is not available).
        """
        return self._forecast(self.position_meas, self.speed_meas,
                              nonnegative_param("lead", lead))

    def forecast(self, k: int, leads: np.ndarray) -> np.ndarray:
        """What sample k's measurements predict arriving at the blender ``leads`` seconds ahead.

        The same prediction as :meth:`predicted_arrival_dry` (one formula), for many leads at
        one instant: the preview trajectory a loop gets at t_k [kg/s].
        """
        return self._forecast(self.position_meas[k], self.speed_meas[k], leads)

    def _forecast(self, position: Any, speed: Any, lead: Any) -> np.ndarray:
        return forecast_dry(self.config, self.position_meas, self.load_meas, position, speed,
                            lead)


def forecast_dry(cfg: BeltConfig, weighed_at: np.ndarray, weighed: np.ndarray, position: Any,
                 speed: Any, lead: Any) -> np.ndarray:
    """Dry flow [kg/s] expected at the blender ``lead`` seconds ahead: the one formula.

    ``weighed_at``/``weighed``: encoder coordinates [m] and the loads weighed there [kg/m] (up
    to now); ``position``, ``speed``: the encoder now. p = s + v·lead − L, cut to the latest
    weighed coordinate (causal); the load weighed at p, arriving at the current speed, as dry
    mass.
    """
    p = position + speed * lead
    p = np.minimum(p - cfg.transport_distance, position)
    w = np.interp(p, weighed_at, weighed)
    out: np.ndarray = w * speed / (1.0 + cfg.moisture_pct / 100.0)
    return out


class WeigherRecord:
    """What a control program keeps of one belt weigher: the load weighed along the encoder.

    Fed one reading per sample (:meth:`add`); :meth:`forecast` is
    :meth:`BeltSignals.forecast`'s prediction from the readings so far (the same formula,
    :func:`forecast_dry`).

    Parameters
    ----------
    cfg : BeltConfig
        The belt (transport distance, moisture).
    capacity : int
        Readings it will hold, > 0.
    """

    def __init__(self, cfg: BeltConfig, capacity: int) -> None:
        self.cfg = cfg
        self._at = np.empty(max(int(capacity), 1))
        self._load = np.empty(self._at.size)
        self.n = 0
        self.position = 0.0
        self.speed = 0.0

    def add(self, position: float, load: float, speed: float) -> None:
        """The encoder position [m], the load cell [kg/m] and the encoder speed [m/s] now."""
        if self.n == self._at.size:
            raise ConfigError(f"the weigher record holds {self.n} readings; the run is longer")
        self._at[self.n] = position
        self._load[self.n] = load
        self.n += 1
        self.position, self.speed = position, speed

    def forecast(self, lead: Any) -> Any:
        """Dry flow [kg/s] arriving at the blender ``lead`` [s] (a number or an array) ahead."""
        if self.n == 0:
            return np.zeros_like(np.asarray(lead, dtype=float))
        return forecast_dry(self.cfg, self._at[: self.n], self._load[: self.n], self.position,
                            self.speed, lead)


def _ou(rng: np.random.Generator, n: int, dt: float, std: float, tau: float) -> np.ndarray:
    # First-order (Ornstein–Uhlenbeck) noise sampled exactly: x_{k+1} = a x_k + σ√(1−a²) ξ_k,
    # a = e^(−dt/τ), started from its stationary distribution N(0, σ²).
    a = math.exp(-dt / tau)
    xi = rng.standard_normal(n)
    if std == 0.0:
        return np.zeros(n)
    x0 = std * rng.standard_normal()
    out, _ = lfilter([std * math.sqrt(1.0 - a * a)], [1.0, -a], xi, zi=[a * x0])
    return np.asarray(out)


def belt_signals(cfg: BeltConfig, t: np.ndarray, rng: np.random.Generator) -> BeltSignals:
    """Simulate one layer's belt on the uniform grid ``t`` [s].

    Parameters
    ----------
    cfg : BeltConfig
        Belt, feed schedule and sensor noise.
    t : numpy.ndarray
        Uniform sample times [s]; the first ones must precede the shift by at least the transport
        delay so that the blender is fed from the start.
    rng : numpy.random.Generator
        Source of the load fluctuation and the sensor noise (seeded by the caller).

    Returns
    -------
    BeltSignals
    """
    dt = float(t[1] - t[0])
    n = t.size
    load_s, speed = cfg.schedule(t)
    load = load_s * (1.0 + _ou(rng, n, dt, cfg.variation_pct / 100.0, cfg.variation_time))
    load = np.maximum(load, 0.0)
    # Belt coordinate at the weigher: s_k = Σ_{j<k} v_j·dt (the belt moves v_j over [t_j, t_j+dt)).
    position = np.concatenate([[0.0], np.cumsum(speed[:-1]) * dt])
    load_meas = load + cfg.load_noise_std * rng.standard_normal(n)
    speed_meas = np.maximum(speed + cfg.speed_noise_std * rng.standard_normal(n), 0.0)
    position_meas = np.concatenate([[0.0], np.cumsum(speed_meas[:-1]) * dt])
    dry = 1.0 + cfg.moisture_pct / 100.0
    arrival_load = np.interp(position - cfg.transport_distance, position, load)
    return BeltSignals(
        t=t,
        load=load,
        speed=speed,
        position=position,
        load_meas=load_meas,
        speed_meas=speed_meas,
        position_meas=position_meas,
        weigher_dry=load_meas * speed_meas / dry,
        arrival_dry=arrival_load * speed / dry,
        transport_delay=cfg.transport_distance / speed,
        config=cfg,
    )


@dataclass(frozen=True, slots=True)
class PumpCurve:
    """Pump characteristic: glue mass flow [kg/s] against inverter frequency [Hz], 0–50 Hz.

    Piecewise linear through the given points; flows strictly increasing so that the loop gain
    is positive everywhere.

    Parameters
    ----------
    frequency_hz : sequence of float
        Breakpoints [Hz], strictly increasing, from 0 to 50.
    flow : sequence of float
        Flow at each breakpoint [kg/s], >= 0, strictly increasing.
    """

    frequency_hz: tuple[float, ...]
    flow: tuple[float, ...]

    def __post_init__(self) -> None:
        f = tuple(
            finite_param(f"frequency_hz[{i}]", v) for i, v in enumerate(self.frequency_hz)
        )
        q = tuple(nonnegative_param(f"flow[{i}]", v) for i, v in enumerate(self.flow))
        if len(f) < 2 or len(f) != len(q):
            raise ConfigError(
                f"the pump curve needs >= 2 points with as many flows as frequencies, got "
                f"frequency_hz={list(self.frequency_hz)!r}, flow={list(self.flow)!r}"
            )
        if f[0] != 0.0 or f[-1] != MAX_HZ:
            raise ConfigError(f"the pump curve must span 0 to {MAX_HZ:g} Hz, got {list(f)!r}")
        if any(not b > a for a, b in itertools.pairwise(f)):
            raise ConfigError(f"frequency_hz must be strictly increasing, got {list(f)!r}")
        if any(not b > a for a, b in itertools.pairwise(q)):
            raise ConfigError(f"pump flows must be strictly increasing, got {list(q)!r}")
        object.__setattr__(self, "frequency_hz", f)
        object.__setattr__(self, "flow", q)

    @classmethod
    def linear(cls, rated_flow: float) -> PumpCurve:
        """A positive-displacement pump, Q = rated_flow · f / 50 Hz [kg/s]."""
        return cls((0.0, MAX_HZ), (0.0, positive_param("rated_flow", rated_flow)))

    def flow_at(self, frequency: float) -> float:
        """Flow [kg/s] at ``frequency`` [Hz] (clipped to 0–50 Hz)."""
        f = self.frequency_hz
        x = min(max(frequency, 0.0), MAX_HZ)
        i = min(bisect_right(f, x), len(f) - 1)
        f0, f1 = f[i - 1], f[i]
        q0, q1 = self.flow[i - 1], self.flow[i]
        return q0 + (q1 - q0) * (x - f0) / (f1 - f0)

    def slope_at(self, frequency: float) -> float:
        """dQ/df [kg/s per Hz] of the segment that holds ``frequency`` (right-hand at a knot)."""
        f = self.frequency_hz
        i = min(max(bisect_right(f, frequency), 1), len(f) - 1)
        return (self.flow[i] - self.flow[i - 1]) / (f[i] - f[i - 1])

    @property
    def operating_flow(self) -> float:
        """Q_op = Q(15 Hz) [kg/s]."""
        return self.flow_at(OPERATING_HZ)

    @property
    def flow_scale(self) -> float:
        """One flow-loop output unit in real flow, dQ/df at 15 Hz [kg/s per unit]."""
        return self.slope_at(OPERATING_HZ)

    def to_loop_units(self, flow: float) -> float:
        """(flow − Q_op) / flow_scale: a mass flow [kg/s] in the loop's normalised units."""
        return (flow - self.operating_flow) / self.flow_scale

    def as_dict(self) -> dict[str, Any]:
        """Curve and derived operating point for reports."""
        return {
            "frequency_hz": list(self.frequency_hz),
            "flow_kg_s": list(self.flow),
            "operating_hz": OPERATING_HZ,
            "operating_flow_kg_s": self.operating_flow,
            "flow_scale_kg_s_per_unit": self.flow_scale,
        }


def mean_tracking_delay(
    kind: str,
    params: Mapping[str, Any],
    model: LinearModel,
    dt: float,
    *,
    time_scale: float = 80.0,
    horizon: float | None = None,
) -> tuple[float, bool]:
    """Mean setpoint-to-output delay of the closed flow loop [s], from a unit step response.

    For a loop with unit static gain the first moment ``T = ∫ (1 − y(t)) dt`` of the step error
    is the delay with which y follows a slowly varying setpoint: y(t) ≈ r(t − T). It is the dead
    time plus the lag the controller adds. Computed on the loop model, noise-free, from rest, with
    a step of 1 unit (well inside the pump limits).

    Parameters
    ----------
    kind, params : str, mapping
        Controller kind and parameters.
    model : LinearModel
        Loop plant (normalised units).
    dt : float
        Loop sample time [s].
    time_scale : float
        Passed to the controller's design context [s].
    horizon : float, optional
        Simulated time [s]; default 20 × (dead time + Σ time constants), at least 300 s.

    Returns
    -------
    delay : float
        T [s].
    settled : bool
        False if y did not settle within 2 % of the step or the controller produced a
        non-finite output (then T is meaningless; the caller falls back to the dead time).
    """
    if horizon is None:
        lags = sum(abs(1.0 / p.real) for p in model.poles if p.real < 0)
        horizon = max(300.0, 20.0 * (model.dead_time + lags))
    ctx = DesignContext(
        model=model, dt=dt, u_min=U_MIN, u_max=U_MAX, time_scale=time_scale
    )
    step = parse_scenario(
        {
            "run": {"dt": dt, "duration": horizon},
            "plant": {"num": list(model.num), "den": list(model.den),
                      "dead_time": model.dead_time},
            "actuator": {"u_min": U_MIN, "u_max": U_MAX},
            "reference": {"shape": "step", "low": 0.0, "high": 1.0},
        },
        source="unit step of the flow loop",
    )
    res = simulate(step, controller=make_controller(kind, params, ctx))
    if res.diverged:
        return math.nan, False
    err = 1.0 - res.y
    tail = err[-max(1, err.size // 10) :]
    settled = bool(np.all(np.isfinite(err)) and np.max(np.abs(tail)) < 0.02)
    return float(np.sum(err) * dt), settled

