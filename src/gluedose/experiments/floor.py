"""The IAE floor of a scenario: the least IAE any controller could reach (``gluedose floor``).

A controller that knew the plant exactly and the whole future of the disturbance, but — like
every controller of the benchmark — learns of a setpoint change only when it happens, can do no
better than this, per level [s, e) of the clean reference r (constant on it, edges where r
changes; the run's start counts as an edge): from the plant state x_s that the levels before
left, the input sequence solving the linear programme

    minimise    Σ_m (e⁺_m + e⁻_m) · dt           over the outputs m = s … e + D
    subject to  x_{m+1} = Φ x_m + Γ0 v_{m−D} + Γ1 v_{m−D−1},   v_j = u_j + d_j
                C x_m + e⁺_m − e⁻_m = r_s,                      e± ≥ 0
                u_min ≤ u_m ≤ u_max,   |u_m − u_{m−1}| ≤ rate_max·dt

is applied over [s, e). (Φ, Γ0, Γ1, C, D) is the exact sampled form of the scenario's
*simulated* plant, dead time included (:func:`~gluedose.plants.discretise`, the engine's own);
inputs already applied (v_j, j < s) enter as constants, the plant starts at rest (x_0 = 0,
v_{j<0} = 0, u_{−1} = 0); d is the input-equivalent disturbance and r the clean reference of
:func:`~gluedose.simulation.scenario_signals` (the benchmark scores |r_clean − y|: the
interference on the setpoint and the flowmeter noise do not enter its IAE). The outputs up to
e + D are those the level's inputs move; they are scored against the level's own value because
the controller cannot know that the level ends (the next level's LP then starts from where this
one left the plant). At the optimum e⁺_m + e⁻_m = |r_m − y_m|, so the objective is the
benchmark's rectangle-rule IAE. The state recursion enters as sparse equality rows (n + 1 a
sample), so an 80 s level at 10 ms is ≈ 40 000 variables that HiGHS [HH18]
(``scipy.optimize.linprog``, ``method="highs"``) solves in about 2 s.

The reported floor is not the LPs' objective but the IAE of their optimal input *played back*
through the scalar engine (:func:`~gluedose.simulation.simulate`, the pump's limits applied by
the one actuator kernel) and scored by :func:`~gluedose.metrics.compute_metrics` — the numbers
every controller of the benchmark is scored by. The servo floor is the same with d = 0 (the
benchmark's clean servo run). With ``preview`` the whole horizon is one LP against the whole
reference: the floor of a controller that also knows the setpoint's edges in advance (the dosing
line's preview), far lower because the pump starts moving one dead time before each edge.

References
----------
.. [HH18] Q. Huangfu, J. A. J. Hall, "Parallelizing the dual revised simplex method",
   Mathematical Programming Computation 10 (2018) 119-142.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gluedose.errors import ConfigError
from gluedose.metrics import compute_metrics, iae_lower_bound
from gluedose.plants import DiscretePlant, discretise, plant_advance
from gluedose.simulation import U_BOUND, Actuator, Scenario, scenario_signals, simulate

__all__ = ["FloorSolution", "Playback", "floor", "solve_floor"]


@dataclass(frozen=True, slots=True)
class FloorSolution:
    """The optimal input of one floor and what it gives when played back.

    Attributes
    ----------
    iae : float
        IAE of the played-back optimal input, scored as the benchmark scores a controller.
    u : numpy.ndarray
        The optimal applied input u_k (N samples).
    y : numpy.ndarray
        The output of the playback run.
    seconds : float
        Wall time of the LPs [s].
    stages : int
        LPs solved (one a reference level; 1 with the setpoint known in advance).
    """

    iae: float
    u: np.ndarray
    y: np.ndarray
    seconds: float
    stages: int


class Playback:
    """A controller that ignores the loop and replays a fixed input sequence u_0, u_1, ….

    Only for scoring a precomputed input through the engine; past the end it holds the last
    value.
    """

    kind = "floor"

    def __init__(self, u: np.ndarray) -> None:
        self._u = [float(v) for v in np.asarray(u, dtype=float)]
        self._k = 0

    @property
    def parameters(self) -> Mapping[str, Any]:
        """No parameters: the sequence is the controller."""
        return {}

    def reset(self) -> None:
        """Back to the first sample."""
        self._k = 0

    def update(self, measurement: float, setpoint: float) -> float:
        """The next input of the sequence, whatever the measurement."""
        u = self._u[min(self._k, len(self._u) - 1)]
        self._k += 1
        return u

    def track(self, u_applied: float, manual: bool = False) -> None:
        """Nothing to track: the sequence is open loop."""

    def signals(self) -> dict[str, Any]:
        """No internal signals."""
        return {}


def _levels(r: np.ndarray) -> list[tuple[int, int]]:
    """``(start, end)`` sample ranges over which the clean reference is constant."""
    edges = np.flatnonzero(np.diff(r) != 0.0) + 1
    bounds = [0, *edges.tolist(), r.size]
    return list(itertools.pairwise(bounds))


@dataclass(frozen=True, slots=True)
class _Stage:
    """One LP: inputs u_s … u_{s+M−1} from the plant state at sample s."""

    x0: np.ndarray  # plant state at s
    v_past: np.ndarray  # applied inputs (u + d) of samples s−D−1 … s−1
    u_prev: float  # applied input at s−1
    d: np.ndarray  # disturbance over the M samples
    r: np.ndarray  # reference the M outputs y_s … y_{s+M−1} are scored against


def _solve_stage(sc: Scenario, plant: DiscretePlant, st: _Stage) -> np.ndarray:
    """The optimal inputs of one stage (module docstring's LP from state x0)."""
    import scipy.sparse as sp
    from scipy.optimize import linprog

    phi, g0, g1, c = plant.zoh_blocks()
    n_x = phi.shape[0]
    dly = plant.delay_samples
    m_n = st.r.size
    # variable layout: u (M) | x (n·M, sample-major) | e⁺ (M) | e⁻ (M)
    iu, ix = 0, m_n
    ip = ix + n_x * m_n
    im = ip + m_n
    n_var = im + m_n
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[np.ndarray] = []

    def add(row: np.ndarray, col: np.ndarray, val: float) -> None:
        rows.append(row)
        cols.append(col)
        vals.append(np.full(row.shape, val))

    # dynamics rows (m = 0 … M−2, state i):
    #   x_{m+1,i} − Σ_j Φ_ij x_{m,j} − Γ0_i u_{m−D} − Γ1_i u_{m−D−1}
    #     = Γ0_i v_{m−D} + Γ1_i v_{m−D−1} for the inputs already applied (index < 0),
    #       Γ0_i d_{m−D} + Γ1_i d_{m−D−1} for the others
    m = np.arange(m_n - 1)
    rhs = np.zeros((m_n - 1, n_x))
    for i in range(n_x):
        row = m * n_x + i
        add(row, ix + (m + 1) * n_x + i, 1.0)
        for j in range(n_x):
            if phi[i, j] != 0.0:
                add(row, ix + m * n_x + j, -float(phi[i, j]))
        for gamma, lag in ((g0, dly), (g1, dly + 1)):
            g = float(gamma[i])
            if g == 0.0:
                continue
            j_in = m - lag
            new = j_in >= 0
            add(row[new], iu + j_in[new], -g)
            rhs[new, i] += g * st.d[j_in[new]]
            old = ~new & (j_in >= -st.v_past.size)
            rhs[old, i] += g * st.v_past[j_in[old]]
    # output rows (m = 0 … M−1): C x_m + e⁺_m − e⁻_m = r_m
    out0 = (m_n - 1) * n_x
    m_all = np.arange(m_n)
    for j in range(n_x):
        if c[j] != 0.0:
            add(out0 + m_all, ix + m_all * n_x + j, float(c[j]))
    add(out0 + m_all, ip + m_all, 1.0)
    add(out0 + m_all, im + m_all, -1.0)
    a_eq = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                        shape=(out0 + m_n, n_var))
    b_eq = np.concatenate([rhs.ravel(), st.r])
    act = sc.actuator
    bounds = np.zeros((n_var, 2))
    bounds[:, 1] = np.inf
    bounds[iu:ix] = (act.u_min, act.u_max)
    bounds[ix:ip] = (-np.inf, np.inf)
    bounds[ix : ix + n_x, 0] = bounds[ix : ix + n_x, 1] = st.x0  # the state at the stage start
    a_ub = b_ub = None
    if act.rate_max is not None:
        # ±(u_m − u_{m−1}) ≤ Δ with u_{−1} the input applied before the stage
        du = act.rate_max * sc.run.dt
        diff = sp.eye_array(m_n, n_var, format="csr") - sp.eye_array(m_n, n_var, k=-1,
                                                                       format="csr")
        a_ub = sp.vstack([diff, -diff], format="csr")
        b_ub = np.full(2 * m_n, du)
        b_ub[0] += st.u_prev
        b_ub[m_n] -= st.u_prev
    cost = np.zeros(n_var)
    # Σ(e⁺ + e⁻) with unit weights: the IAE over dt, same minimiser; a weight of dt = 0.01
    # left HiGHS in status "unknown" on a rate-limited level (plant-scale-vfd)
    cost[ip:] = 1.0
    res = linprog(  # type: ignore[call-overload]  # the stubs do not model sparse A
        cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status != 0:
        raise ConfigError(f"{sc.source}: the floor's LP did not solve ({res.message})")
    return np.asarray(res.x[iu:ix], dtype=float)


def solve_floor(sc: Scenario, *, servo: bool = False, preview: bool = False) -> FloorSolution:
    """The least IAE within the pump limits, level by level (module docstring).

    Parameters
    ----------
    sc : Scenario
        The scenario (its simulated plant, horizon, reference, disturbance and actuator).
    servo : bool
        Without the disturbance (the benchmark's clean servo run).
    preview : bool
        One LP over the whole horizon: the setpoint's edges known in advance (the dosing
        line's situation, not the benchmark's).

    Returns
    -------
    FloorSolution

    Raises
    ------
    ConfigError
        If an LP does not solve (one always has a solution: any input within the limits), or,
        without pump limits, the optimal input is beyond what the engine accepts from a
        controller (``U_BOUND``; paper-scale's third-order model at 1 ms needs ≈ 5e12).
    """
    import time

    run = sc.without_disturbance_and_noise() if servo else sc
    sig = scenario_signals(run)
    r, d = sig.r_clean, sig.d
    big_n = r.size
    plant = discretise(run.simulated_model, run.run.dt)
    n_x = plant.zoh_blocks()[0].shape[0]
    dly = plant.delay_samples
    actuator = Actuator.from_scenario(run)
    px = plant.initial_state()
    u = np.zeros(big_n)
    v = np.zeros(big_n + dly + 1)  # applied u + d, offset by D + 1 (zeros: before t = 0)
    ua_prev = 0.0
    start = time.perf_counter()
    for s, e in [(0, big_n)] if preview else _levels(r):
        stop = big_n if preview else min(e + dly + 1, big_n)
        target = r[s:stop] if preview else np.full(stop - s, r[s])
        stage = _Stage(x0=px[:n_x].copy(), v_past=v[s : s + dly + 1], u_prev=ua_prev,
                       d=d[s:stop], r=target)
        planned = _solve_stage(run, plant, stage)
        for k in range(s, e):  # through the actuator kernel: the LP's rounding stays in limits
            ua_prev = actuator.limit(planned[k - s], ua_prev)
            u[k] = ua_prev
            v[k + dly + 1] = ua_prev + d[k]
            plant_advance(plant.params, px, ua_prev + d[k])
    seconds = time.perf_counter() - start
    played = simulate(run, controller=Playback(u))
    if played.diverged:  # only without pump limits: the optimum is a deadbeat input
        raise ConfigError(
            f"{sc.source}: without pump limits the optimal input reaches "
            f"{float(np.max(np.abs(u))):.3g}, beyond what the engine accepts from a controller "
            f"(|u| <= {U_BOUND:g}); give [actuator] u_min and u_max")
    iae = float(compute_metrics(played)["iae"])
    return FloorSolution(iae=iae, u=u, y=played.y, seconds=seconds, stages=1 if preview else
                         len(_levels(r)))


def floor(sc: Scenario, *, preview: bool = False) -> dict[str, Any]:
    """The floor.json document of a scenario: the IAE floor with and without the disturbance.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    preview : bool
        Also the floors with the setpoint known in advance (``iae_floor_preview``,
        ``iae_floor_servo_preview``; one LP over the whole horizon each, slower).

    Returns
    -------
    dict
        ``{"scenario", "iae_floor", "iae_floor_servo", ["iae_floor_preview",
        "iae_floor_servo_preview"], "iae_lower_bound", "levels", "samples", "dt", "dead_time",
        "u_min", "u_max", "rate_max", "solve_seconds", "method"}``; ``iae_lower_bound`` is the
        benchmark's dead-time bound Σ|Δr|·τ beside it.
    """
    full = solve_floor(sc)
    servo = solve_floor(sc, servo=True)
    act = sc.actuator
    out: dict[str, Any] = {
        "scenario": sc.name,
        "iae_floor": full.iae,
        "iae_floor_servo": servo.iae,
    }
    seconds = full.seconds + servo.seconds
    if preview:
        ahead = solve_floor(sc, preview=True)
        ahead_servo = solve_floor(sc, servo=True, preview=True)
        out["iae_floor_preview"] = ahead.iae
        out["iae_floor_servo_preview"] = ahead_servo.iae
        seconds += ahead.seconds + ahead_servo.seconds
    sig = scenario_signals(sc)
    out.update({
        "iae_lower_bound": iae_lower_bound(sig.r_clean, sc.simulated_model.dead_time,
                                          dt=sc.run.dt),
        "levels": full.stages,
        "samples": int(full.u.size),
        "dt": sc.run.dt,
        "dead_time": sc.simulated_model.dead_time,
        "u_min": act.u_min if math.isfinite(act.u_min) else None,
        "u_max": act.u_max if math.isfinite(act.u_max) else None,
        "rate_max": act.rate_max,
        "solve_seconds": seconds,
        "method": "scipy.optimize.linprog(method='highs'), one LP a reference level, over the "
                  "exact sampled plant",
    })
    return out
