"""Kind ``mpc``: constrained linear MPC on the exact dead-time model, offset-free, OSQP.

References
----------
.. [MR93] K. R. Muske, J. B. Rawlings, "Model predictive control with linear models", AIChE J.
   39 (1993) 262-287 (the regulator/estimator structure, input constraints in a QP).
.. [PR03] G. Pannocchia, J. B. Rawlings, "Disturbance models for offset-free model-predictive
   control", AIChE J. 49 (2003) 426-437 (integrating input disturbance, offset-free tracking).
.. [RM09] J. B. Rawlings, D. Q. Mayne, *Model Predictive Control: Theory and Design*, Nob Hill
   2009, §1.5 (move blocking, the condensed QP) and §1.4 (steady-state Kalman filter).
.. [SB20] B. Stellato, G. Banjac, P. Goulart, A. Bemporad, S. Boyd, "OSQP: an operator
   splitting solver for quadratic programs", Math. Prog. Computation 12 (2020) 637-672.
.. [NC07] J. E. Normey-Rico, E. F. Camacho, *Control of Dead-time Processes*, Springer 2007,
   §8 (dead-time compensation inside predictive control: predict over the delay from the
   applied inputs).

Model and estimator (base rate h = dt)
--------------------------------------
The controller's model G(s) = num/den·e^(−τs) sampled exactly (ZOH with the fractional dead
time, the plant kernels of :mod:`gluedose.plants`), plus an integrating input disturbance d at
the plant state [PR03]::

    x_{k+1} = Φ x_k + Γ0 v_{k−D} + Γ1 v_{k−D−1} + Γ d_k,   d_{k+1} = d_k,   y_k = C x_k
    Γ = Γ0 + Γ1,  v = the *applied* input (``track``)

A steady-state Kalman filter of the augmented (x, d) system, current-estimator form
[RM09 §1.4]: predict with the line above, then x̂ += L_x ν, d̂ += L_d ν, ν = y_k − C x̂_k,
with L = P C_aᵀ (C_a P C_aᵀ + R)⁻¹ from the DARE of (A_a, C_a, Q = diag(q_x·I, q_d), R = 1).
Because the inputs inside the dead time are known (the buffer of applied inputs), nothing of
the delay is estimated: the prediction over it is exact [NC07 §8].

Regulator (every N samples, the control move)
---------------------------------------------
Moves u_0 … u_{M−1} held N samples each (move blocking, u_{M−1} held to the horizon end);
outputs scored at s_i = D + i·N samples ahead, i = 1 … H (from the end of the dead time on)::

    ŷ = f + S·u                 f: free response from (x̂, buffer, d̂) with zero future input
                                S[i, m]: response at s_i to a unit input on block m
    min  Σ_i (r_k − ŷ_i)² + λ Σ_m (u_m − u_{m−1})²,   u_{−1} = applied input
    s.t. u_min <= u_m <= u_max,   |u_m − u_{m−1}| <= rate_max·N·h   (``rate_max`` given)

λ = move_weight·K² (K the model's static gain, so the weight is dimensionless). The condensed
QP (M variables, P = 2(SᵀS + λDᵀD) fixed, q and bounds updated) is solved by OSQP [SB20],
warm-started from the previous move; u_0 is the output until the next move. The setpoint is
taken as constant over the horizon (no preview of the square wave).

Defaults (all reported in ``parameters``; T_s is the model's slowest time constant, the
process's own pace, :attr:`DesignContext.bumpless_time`):

=====================  ===================================  =========================
quantity               rule                                 plant-scale (Eq. 4)
=====================  ===================================  =========================
move interval          N = round(max(θ/15, h)/h) samples    25 samples = 0.25 s
control horizon        M = ceil(T_s / (N·h)) moves          50 moves = 12.5 s
prediction horizon     H = ceil(4·T_s / (N·h)) points       198 points = 49.5 s
move weight            λ/K² = 1e-3
disturbance weight     q_d/R = 1e-5, q_x/R = 1e-9
=====================  ===================================  =========================

A move is also made at the next sample whenever, in auto, the actuator did not apply the last
output (u_applied ≠ u_computed: a limit, the rate limit): the plan that output belonged to no
longer holds. Within the QP's own constraints this never happens, so a run without rate
limit moves exactly every N samples.

The rate limit inside a block: a move larger than rate_max·h reaches the pump as a ramp (the
actuator's rate limit) while the prediction assumes a step; the estimator works from the applied
input, so the mismatch is corrected like any model error.

Bumpless transfer: while the manual flag is set the estimator keeps following the plant (it
always integrates the applied input), the move penalty starts from the applied input and the
output carries the offset of :func:`~gluedose.controllers._protocol.bumpless_offset`, which
fades with T_s once in auto.

Why scalar only: every move calls OSQP from Python (no compiled QP kernel; writing one would be
a second QP solver). The batch engine runs the kind in the scalar engine and says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sparse
from scipy.linalg import solve_discrete_are

from gluedose._kernel import kernel, leaf_kernel
from gluedose._validation import finite_signal
from gluedose.controllers._protocol import (
    X_COMMON,
    X_MANUAL,
    X_U_APPLIED,
    X_U_COMPUTED,
    bumpless_decay,
    bumpless_offset,
    track_applied,
)
from gluedose.controllers._registry import DesignContext, ParamReader, register_kind
from gluedose.errors import ConfigError
from gluedose.plants import discretise, plant_advance, plant_hold, plant_output

# state x: protocol slots, then
X_STARTED, X_K, X_UPLAN, X_DHAT, X_BUMP, X_NU, X_STATUS = range(X_COMMON, X_COMMON + 7)
X_MODEL = X_COMMON + 7  # the model kernel's state (n states, ring head, input buffer)

SCALAR_ONLY = ("calls OSQP from Python at every control move (no compiled QP kernel); the batch "
               "engine runs it in the scalar engine")


@leaf_kernel
def observer_predict(pp: np.ndarray, gam: np.ndarray, xm: np.ndarray, v: float,
                     dhat: float) -> None:
    """x_{k+1} = Φx_k + Γ0 v_{k−D} + Γ1 v_{k−D−1} + Γ d̂ (module docstring; plant kernel + d)."""
    plant_advance(pp, xm, v)
    for i in range(gam.size):
        xm[i] += gam[i] * dhat


@kernel
def model_response(pp: np.ndarray, gam: np.ndarray, xc: np.ndarray, v: float, dhat: float,
                   points: np.ndarray, out: np.ndarray) -> None:
    """Outputs at ``points`` samples ahead of the model state ``xc`` (advanced in place) under
    the constant future input v and disturbance d̂: ``out[i] = y_{k + points[i]}``."""
    j = 0
    last = points[points.size - 1]
    for s in range(1, last + 1):
        observer_predict(pp, gam, xc, v, dhat)
        if s == points[j]:
            out[j] = plant_output(pp, xc)
            j += 1


class MPCController:
    """The MPC of the module docstring as a protocol object (scalar engine, runtime)."""

    kind = "mpc"

    def __init__(self, design: dict[str, Any], parameters: dict[str, Any]) -> None:
        self._d = design
        self._parameters = parameters
        self._x = np.zeros(X_MODEL + design["model_state_size"])
        self._xc = np.zeros(design["model_state_size"])
        self._free = np.zeros(design["points"].size)
        self.reset()

    # -- protocol ------------------------------------------------------------------------------
    @property
    def parameters(self) -> Mapping[str, Any]:
        """Parameters the controller uses (defaults resolved)."""
        return self._parameters

    def reset(self) -> None:
        """Restore every state variable and start a fresh solver (no warm start carried over)."""
        import osqp  # type: ignore[import-untyped]

        self._x[:] = 0.0
        d = self._d
        self._solver = osqp.OSQP()
        self._solver.setup(d["P"], np.zeros(d["moves"]), d["A"], d["l0"].copy(),
                           d["u0"].copy(), **d["osqp"])
        self._iterations = 0

    def update(self, measurement: float, setpoint: float) -> float:
        """u[k] from y[k] and r[k]; InvalidSignalError (state unchanged) on NaN/Inf."""
        y = finite_signal("measurement", measurement)
        r = finite_signal("setpoint", setpoint)
        d, x = self._d, self._x
        xm = x[X_MODEL:]
        pp, gam = d["pp"], d["gamma"]
        if x[X_STARTED] == 0.0:
            plant_hold(pp, xm, x[X_U_APPLIED], d["x_unit"])
            x[X_STARTED] = 1.0
        else:
            observer_predict(pp, gam, xm, x[X_U_APPLIED], x[X_DHAT])
        # current-estimator correction: x̂ += L_x ν, d̂ += L_d ν
        nu = y - plant_output(pp, xm)
        n = gam.size
        lx = d["L"]
        for i in range(n):
            xm[i] += lx[i] * nu
        x[X_DHAT] += lx[n] * nu
        x[X_NU] = nu
        # a move every N samples, and at once when, in auto, the actuator did not apply the
        # last output (pump limit, rate limit): the plan it belonged to is void. In manual the
        # output is the tracked input anyway (bumpless offset), so only the regular moves run.
        manual = x[X_MANUAL] != 0.0
        if int(x[X_K]) % d["N"] == 0 or (not manual and x[X_U_APPLIED] != x[X_U_COMPUTED]):
            x[X_UPLAN] = self._move(r)
        x[X_K] += 1.0
        u = float(bumpless_offset(x, X_BUMP, x[X_UPLAN], d["decay"]))
        x[X_U_APPLIED] = u
        x[X_U_COMPUTED] = u
        return u

    def _move(self, r: float) -> float:
        d, x = self._d, self._x
        self._xc[:] = x[X_MODEL:]
        model_response(d["pp"], d["gamma"], self._xc, 0.0, x[X_DHAT], d["points"], self._free)
        u_prev = min(max(x[X_U_APPLIED], d["u_min"]), d["u_max"])
        # q = −2 Sᵀ(r − f) − 2λ·u_prev·e_0   (the move penalty's first difference u_0 − u_{−1})
        # reference trajectory from the output due at the end of the dead time:
        #   w_i = r − (r − y_D)·exp(−i·N·h/T_ref)
        y_dead = self._free[0]
        w = r - (r - y_dead) * d["ref_decay"]
        q = -2.0 * (d["S"].T @ (w - self._free[1:]))
        q[0] -= 2.0 * d["lam"] * u_prev
        lo, hi = d["l0"].copy(), d["u0"].copy()
        if d["rate"] is not None:
            m = d["moves"]
            lo[m] = -d["rate"] + u_prev
            hi[m] = d["rate"] + u_prev
        self._solver.update(q=q, l=lo, u=hi)
        res = self._solver.solve(raise_error=False)
        self._iterations = int(res.info.iter)
        ok = res.info.status_val in (1, 2)  # solved, solved inaccurate
        x[X_STATUS] = 0.0 if ok else float(res.info.status_val)
        if not ok or res.x is None or not np.all(np.isfinite(res.x)):
            return float(x[X_UPLAN])  # keep the last move (signals() reports the status)
        return float(np.clip(res.x[0], d["u_min"], d["u_max"]))

    def track(self, u_applied: float, manual: bool = False) -> None:
        """Record the input really applied at this sample (and whether it was ours)."""
        track_applied(self._x, finite_signal("u_applied", u_applied), bool(manual))

    accepts_preview = False
    """No setpoint preview (the optional part of the protocol): the setpoint is held constant
    over the horizon."""

    def preview(self, values: Any) -> None:
        """Not taken by this kind (:attr:`accepts_preview` is False)."""
        raise TypeError("kind 'mpc' does not take a setpoint preview")

    def signals(self) -> dict[str, Any]:
        """Named internal signals after the last update."""
        d, x = self._d, self._x
        return {
            "d_hat": float(x[X_DHAT]),
            "innovation": float(x[X_NU]),
            "move": float(x[X_UPLAN]),
            "y_model": float(plant_output(d["pp"], x[X_MODEL:])),
            "y_predicted_after_dead_time": float(self._free[0]),
            "qp_status": int(x[X_STATUS]),
            "qp_iterations": self._iterations,
            "bumpless_offset": float(x[X_BUMP]),
        }

    @property
    def state(self) -> np.ndarray:
        """Read-only snapshot of the state vector (the solver's warm start is not state:
        :meth:`reset` restarts it)."""
        s = self._x.copy()
        s.flags.writeable = False
        return s

    def __repr__(self) -> str:
        keys = ("move_interval", "control_horizon", "prediction_horizon", "move_weight")
        body = ", ".join(f"{k}={self._parameters[k]!r}" for k in keys)
        return f"MPCController({body})"


def _kalman_gain(phi: np.ndarray, gam: np.ndarray, c: np.ndarray, q_x: float,
                 q_d: float) -> np.ndarray:
    """Current-estimator gain of the augmented (x, d) model, R = 1 [RM09 §1.4]."""
    n = phi.shape[0]
    a = np.zeros((n + 1, n + 1))
    a[:n, :n] = phi
    a[:n, n] = gam
    a[n, n] = 1.0
    ca = np.zeros((1, n + 1))
    ca[0, :n] = c
    q = np.diag([q_x] * n + [q_d])
    p = solve_discrete_are(a.T, ca.T, q, np.array([[1.0]]))
    return np.asarray((p @ ca.T / (ca @ p @ ca.T + 1.0))[:, 0])


@register_kind(
    "mpc",
    "constrained linear MPC on the exact dead-time model, offset-free, OSQP",
    scalar_only=SCALAR_ONLY,
)
def build_mpc(params: Mapping[str, Any], ctx: DesignContext) -> MPCController:
    """The MPC; ``move_interval``, ``control_horizon``, ``prediction_horizon`` [s],
    ``move_weight``, ``disturbance_weight``, ``state_weight`` override the rules;
    ``rate_max`` [units/s] adds the pump's rate limit as a constraint (default: the design
    context's, the scenario's ``[actuator] rate_max``)."""
    rd = ParamReader("mpc", params)
    h = ctx.dt
    model = ctx.model
    ts = ctx.bumpless_time
    t_move = rd.positive("move_interval", max(model.dead_time / 15.0, h))
    n_move = max(1, round(t_move / h))
    t_ctrl = rd.positive("control_horizon", ts)
    t_pred = rd.positive("prediction_horizon", 4.0 * ts)
    lam_rel = rd.number("move_weight", 1e-3)
    q_d = rd.positive("disturbance_weight", 1e-3)
    q_x = rd.number("state_weight", 1e-9)
    t_ref = rd.number("reference_time", model.dead_time / 4.0)
    rate_given = rd.positive("rate_max", math.inf if ctx.rate_max is None else ctx.rate_max)
    rate_max = None if math.isinf(rate_given) else rate_given
    rd.done()
    if not lam_rel >= 0.0:
        raise ConfigError(f"[controller].move_weight (kind 'mpc') must be >= 0, got {lam_rel!r}")
    if not q_x >= 0.0:
        raise ConfigError(f"[controller].state_weight (kind 'mpc') must be >= 0, got {q_x!r}")
    moves = max(1, math.ceil(t_ctrl / (n_move * h) - 1e-9))
    horizon = max(1, math.ceil(t_pred / (n_move * h) - 1e-9))
    if moves > horizon:
        raise ConfigError(f"[controller] (kind 'mpc'): control_horizon ({t_ctrl:g} s) must not "
                          f"exceed prediction_horizon ({t_pred:g} s)")
    if moves > 400 or horizon > 4000:
        raise ConfigError(f"[controller] (kind 'mpc'): {moves} moves / {horizon} points is too "
                          "large a QP; lengthen move_interval or shorten the horizons")
    plant = discretise(model, h)
    phi, g0, g1, c = plant.zoh_blocks()
    gam = np.ascontiguousarray(g0 + g1)
    n = phi.shape[0]
    eye = np.eye(n)
    try:
        x_unit = np.linalg.solve(eye - phi, gam)
    except np.linalg.LinAlgError:  # integrating model: start from rest at zero
        x_unit = np.zeros(n)
    L = _kalman_gain(phi, gam, c, q_x, q_d)
    k_gain = model.dc_gain if math.isfinite(model.dc_gain) and model.dc_gain != 0.0 else (
        model.num[-1] * ts / model.den[-2] if model.den[-2] != 0.0 else 1.0)
    lam = lam_rel * k_gain * k_gain
    d_samples = plant.delay_samples
    # point 0: the end of the dead time (start of the reference trajectory), then the H points
    points = np.array([max(d_samples, 1)] + [d_samples + (i + 1) * n_move
                                             for i in range(horizon)], dtype=np.int64)
    # step response g[s] = y_{k+s} to a unit input from k on (model at rest), s = 0 … last
    steps = np.arange(int(points[-1]) + 1, dtype=np.int64)[1:]
    g = np.zeros(int(points[-1]) + 1)
    rest = plant.initial_state()
    model_response(plant.params, gam, rest, 1.0, 0.0, steps, g[1:])

    def step_at(s: np.ndarray) -> np.ndarray:
        return np.where(s > 0, g[np.clip(s, 0, g.size - 1)], 0.0)

    s_mat = np.zeros((horizon, moves))
    for m in range(moves):
        start = m * n_move
        s_mat[:, m] = step_at(points[1:] - start)
        if m < moves - 1:
            s_mat[:, m] -= step_at(points[1:] - start - n_move)
    dmat = np.eye(moves) - np.eye(moves, k=-1)
    p_mat = 2.0 * (s_mat.T @ s_mat + lam * dmat.T @ dmat)
    a_rows = [np.eye(moves)]
    lo = [np.full(moves, ctx.u_min)]
    hi = [np.full(moves, ctx.u_max)]
    rate = None
    if rate_max is not None:
        # |u_m − u_{m−1}| <= rate_max·N·h; row 0 (u_0 − u_{−1}) gets u_{−1} at every move
        rate = rate_max * n_move * h
        a_rows.append(dmat)
        lo.append(np.full(moves, -rate))
        hi.append(np.full(moves, rate))
    a_mat = sparse.csc_matrix(np.vstack(a_rows))
    design = {
        "pp": plant.params, "gamma": gam, "x_unit": x_unit, "L": L, "N": n_move,
        "points": points, "S": s_mat, "lam": lam, "moves": moves, "rate": rate,
        "ref_decay": np.exp(-(points[1:] - d_samples) * h / t_ref) if t_ref > 0 else
        np.zeros(horizon),
        "P": sparse.csc_matrix(np.triu(p_mat)), "A": a_mat,
        "l0": np.concatenate(lo), "u0": np.concatenate(hi),
        "u_min": ctx.u_min, "u_max": ctx.u_max,
        "decay": bumpless_decay(ts, h), "model_state_size": plant.state_size,
        "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": False,
                 "warm_starting": True, "max_iter": 20000},
    }
    used = {
        "move_interval": n_move * h, "move_samples": n_move, "control_horizon": moves * n_move * h,
        "moves": moves, "prediction_horizon": horizon * n_move * h, "points": horizon,
        "move_weight": lam_rel, "lambda": lam, "disturbance_weight": q_d, "state_weight": q_x,
        "kalman_gain": L.tolist(), "dead_time_samples": d_samples,
        "delay_fraction": plant.delay_fraction, "u_limits": [ctx.u_min, ctx.u_max],
        "model": {"num": list(model.num), "den": list(model.den),
                  "dead_time": model.dead_time},
        "rate_max": rate_max, "reference_time": t_ref,
        "solver": "OSQP (condensed QP, warm-started)",
    }
    return MPCController(design, used)
