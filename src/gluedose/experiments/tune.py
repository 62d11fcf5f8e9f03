"""Optimal tuning of a controller kind's parameters on the batch engine (``gluedose tune``).

Optimiser
---------
:func:`scipy.optimize.differential_evolution` [SP97] (scipy >= 1.11, already a dependency),
seeded, ``vectorized=True`` with ``updating="deferred"``: every generation's whole population
is handed over at once and runs as one sweep on the batch engine (threads or a Dask cluster,
:func:`~gluedose.experiments.sweep.run_tasks`), which is where a population-based optimiser
beats a sequential one (TPE, Nelder-Mead) on this engine. No gradient polish (it would run
candidates one at a time). Chosen over optuna's samplers for that reason and because it adds
no dependency; the seed makes a run reproducible bit for bit on the same machine.

Candidates and score
--------------------
A candidate is a point of the kind's search space (:func:`default_space`: the kind's scale
factors, or the decade around each of its design values on the scenario; ``--space`` replaces
or adds dimensions),
run as a sweep point (``controller.NAME`` keys): the main run and the clean servo run of the
scenario, scored with :func:`~gluedose.metrics.compute_metrics` (the sweep's rows). With
``robust`` each candidate runs on the nominal plant and the eight corners of the robustness box
of :mod:`gluedose.experiments.robustness` (dead time ×0.7/×1.3, gain ×0.8/×1.2, both time
constants ×0.8/×1.2); its objective and every constrained metric are then the worst over those
nine plants. A candidate is *feasible* when every plant's verdict is ``stable`` and every
constraint holds; the score DE minimises is the objective for a feasible candidate and
``INFEASIBLE + Σ violation`` otherwise (violations relative to the bound), so any feasible
candidate ranks before any infeasible one (DE's selection only compares scores).

References
----------
.. [SP97] R. Storn, K. Price, "Differential evolution — a simple and efficient heuristic for
   global optimization over continuous spaces", J. Global Optimization 11 (1997) 341-359.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gluedose.controllers import kind_info
from gluedose.errors import ConfigError
from gluedose.experiments.robustness import corner_points
from gluedose.experiments.sweep import ROW_METRICS, make_tasks, run_tasks
from gluedose.simulation import Scenario, controller_for

OBJECTIVES = ("iae", "ise", "itae")
INFEASIBLE = 1e9
"""Score offset of an infeasible candidate (above any objective of a run that did not diverge)."""

#: Metrics a constraint may name: the numeric fields of a sweep row (metrics.json + the servo
#: end error of the robustness study).
CONSTRAINT_METRICS = tuple(
    k for k in (*ROW_METRICS, "servo_end_error_pct") if k not in ("verdict", "diverged_at")
)


@dataclass(frozen=True, slots=True)
class Dimension:
    """One tuned parameter: ``controller.NAME`` in [lo, hi], searched on a log axis if ``log``."""

    name: str
    lo: float
    hi: float
    log: bool = False

    def value(self, z: float) -> float:
        """Parameter value at the normalised coordinate z ∈ [0, 1]."""
        if self.log:
            return float(math.exp(math.log(self.lo) + z * (math.log(self.hi) - math.log(self.lo))))
        return float(self.lo + z * (self.hi - self.lo))


#: Search spaces of the kinds that have one (scale factors where the kind has them, so a space
#: fits every model the kind designs from).
SEARCH_SPACES: dict[str, tuple[Dimension, ...]] = {
    "pid-2dof": (
        Dimension("kc_scale", 0.3, 4.0, log=True),
        Dimension("ti_scale", 0.3, 4.0, log=True),
        Dimension("td_scale", 0.0, 2.0),
        Dimension("b", 0.0, 1.5),
        Dimension("c", 0.0, 1.5),
        Dimension("tr_scale", 0.0, 1.5),
    ),
    "fsp-pi": (
        Dimension("t0_scale", 0.2, 3.0, log=True),
        Dimension("tf_scale", 0.05, 2.0, log=True),
        Dimension("tr_scale", 0.0, 1.5),
    ),
}


@dataclass(frozen=True, slots=True)
class Constraint:
    """``metric <= bound`` (``op`` "<=") or ``metric >= bound``."""

    metric: str
    op: str
    bound: float

    def violation(self, value: float | None) -> float:
        """0 when satisfied; else the excess relative to max(|bound|, 1) (inf: no value)."""
        if value is None or not math.isfinite(value):
            return math.inf
        excess = value - self.bound if self.op == "<=" else self.bound - value
        return max(0.0, excess) / max(abs(self.bound), 1.0)

    def worst(self, values: Sequence[float | None]) -> float | None:
        """The worst of several plants' values (max for <=, min for >=; None if one is missing)."""
        if any(v is None or not math.isfinite(v) for v in values):
            return None
        finite = [float(v) for v in values if v is not None]
        return max(finite) if self.op == "<=" else min(finite)

    def __str__(self) -> str:
        return f"{self.metric}{self.op}{self.bound:g}"


_CONSTRAINT = re.compile(r"^\s*([A-Za-z_]+)\s*(<=|>=)\s*(\S+)\s*$")


def parse_constraint(text: str) -> Constraint:
    """Parse ``METRIC<=VALUE`` or ``METRIC>=VALUE``; ConfigError naming the flag otherwise."""
    m = _CONSTRAINT.match(text)
    if not m:
        raise ConfigError(f"--constraint {text!r}: expected METRIC<=VALUE or METRIC>=VALUE, "
                          "e.g. overshoot_pct<=1")
    metric, op, raw = m.groups()
    if metric not in CONSTRAINT_METRICS:
        raise ConfigError(f"--constraint {text!r}: unknown metric {metric!r}; expected one of "
                          f"{list(CONSTRAINT_METRICS)}")
    try:
        bound = float(raw)
    except ValueError:
        raise ConfigError(f"--constraint {text!r}: {raw!r} is not a number") from None
    if not math.isfinite(bound):
        raise ConfigError(f"--constraint {text!r}: the bound must be finite")
    return Constraint(metric, op, bound)


def parse_space(text: str) -> Dimension:
    """Parse ``--space NAME=LO:HI`` (``NAME=LO:HI:log`` for a log axis, LO > 0)."""
    name, sep, rng = text.partition("=")
    parts = rng.split(":")
    if not sep or not name.strip() or len(parts) not in (2, 3) or (
        len(parts) == 3 and parts[2] != "log"
    ):
        raise ConfigError(f"--space {text!r}: expected NAME=LO:HI or NAME=LO:HI:log")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"--space {text!r}: LO and HI must be numbers") from None
    log = len(parts) == 3
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi) or (log and not lo > 0):
        raise ConfigError(f"--space {text!r}: need finite LO < HI (LO > 0 on a log axis)")
    return Dimension(name.strip(), lo, hi, log)


#: The design-rule parameters of the kinds without a scale-factor space: (parameter to set, key
#: of the built controller's ``parameters`` holding its design value). The default search range
#: of each is the decade centred on that value on a log axis, [v/√10, v·√10] (:data:`DECADE`):
#: SIMC's Kc and τI (and τD), the ADRC family's bandwidths, the mpc's move weight and reference
#: trajectory, the paper's published gains. A design value of 0 (SIMC's τD of a first-order
#: model) has no decade and is left out.
DESIGN_PARAMETERS: dict[str, tuple[tuple[str, str], ...]] = {
    "pi-simc": (("kc", "Kc"), ("tau_i", "tau_i")),
    "pid-simc": (("kc", "Kc"), ("tau_i", "tau_i"), ("tau_d", "tau_d")),
    "smith-pi": (("kc", "Kc"), ("tau_i", "tau_i")),
    "adrc": (("omega_c", "omega_c"), ("omega_o", "omega_o")),
    "smc": (("omega_c", "omega_c"), ("boundary_error", "boundary_error")),
    "improved": (("bandwidth", "bandwidth"), ("observer_bandwidth", "observer_bandwidth")),
    "mpc": (("move_weight", "move_weight"), ("reference_time", "reference_time")),
    "paper-compound": (("c1", "c1"), ("c2", "c2"), ("kg", "kg")),
}
DECADE = math.sqrt(10.0)
"""Half-width factor of a default range: [v/√10, v·√10] spans one decade around v."""


def default_space(sc: Scenario, kind: str) -> tuple[Dimension, ...]:
    """The kind's default search space on this scenario.

    :data:`SEARCH_SPACES` (scale factors of the kind's own rules) where the kind has one; else
    the decade around each design value of :data:`DESIGN_PARAMETERS`, read from the kind as it
    designs from this scenario (a bad kind or model fails here with its own message); for
    ``constant`` the pump's range [u_min, u_max]. Empty for a kind without one.
    """
    if kind in SEARCH_SPACES:
        return SEARCH_SPACES[kind]
    if kind == "constant":
        a = sc.actuator
        finite = math.isfinite(a.u_min) and math.isfinite(a.u_max)
        return (Dimension("value", a.u_min, a.u_max),) if finite else ()
    names = DESIGN_PARAMETERS.get(kind, ())
    if not names:
        return ()
    designed = controller_for(sc, kind).parameters
    dims = []
    for name, key in names:
        v = designed.get(key)
        if isinstance(v, int | float) and math.isfinite(v) and v > 0.0:
            dims.append(Dimension(name, float(v) / DECADE, float(v) * DECADE, log=True))
    return tuple(dims)


def search_space(kind: str, spaces: Sequence[Dimension] = (), sc: Scenario | None = None
                 ) -> tuple[Dimension, ...]:
    """The kind's space (:func:`default_space` on ``sc``; without ``sc`` only
    :data:`SEARCH_SPACES`), with ``spaces`` replacing or adding dimensions of the same name."""
    base = {d.name: d for d in (SEARCH_SPACES.get(kind, ()) if sc is None
                                else default_space(sc, kind))}
    for d in spaces:
        base[d.name] = d
    if not base:
        raise ConfigError(
            f"--controller {kind!r}: no default search space on this scenario; give one with "
            "--space NAME=LO:HI"
        )
    return tuple(base.values())


@dataclass
class Trial:
    """One evaluated candidate."""

    index: int
    generation: int
    params: dict[str, float]
    score: float
    feasible: bool
    objective: float | None
    metrics: dict[str, Any]
    worst: dict[str, Any] = field(default_factory=dict)


@dataclass
class TuneResult:
    """Everything ``gluedose tune`` writes (tune.json, best.toml, convergence.png)."""

    scenario: str
    kind: str
    objective: str
    constraints: list[Constraint]
    robust: bool
    budget: int
    seed: int
    space: tuple[Dimension, ...]
    trials: list[Trial]
    best: Trial | None
    optimiser: dict[str, Any]
    best_parameters: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The tune.json document."""
        return {
            "scenario": self.scenario,
            "controller": self.kind,
            "objective": self.objective,
            "constraints": [str(c) for c in self.constraints],
            "robust": self.robust,
            "robust_plants": "nominal + 8 corners of the robustness box" if self.robust else None,
            "budget": self.budget,
            "seed": self.seed,
            "optimiser": self.optimiser,
            "space": [
                {"name": d.name, "lo": d.lo, "hi": d.hi, "log": d.log} for d in self.space
            ],
            "evaluations": len(self.trials),
            "feasible_found": self.best is not None and self.best.feasible,
            "best": None if self.best is None else _trial_dict(self.best),
            "best_parameters": self.best_parameters,
            "trials": [_trial_dict(t) for t in self.trials],
        }


def _trial_dict(t: Trial) -> dict[str, Any]:
    return {
        "index": t.index,
        "generation": t.generation,
        "params": t.params,
        "score": t.score,
        "feasible": t.feasible,
        "objective": t.objective,
        "metrics": t.metrics,
        **({"worst": t.worst} if t.worst else {}),
    }


def _plants(robust: bool) -> list[dict[str, float]]:
    return [{}] + (corner_points() if robust else [])


def _score(
    rows: Sequence[dict[str, Any]], objective: str, constraints: Sequence[Constraint]
) -> tuple[float, bool, float | None, dict[str, Any]]:
    """Score of one candidate from its rows (one per plant): (score, feasible, objective, worst)."""
    obj_values = [r[objective] for r in rows]
    obj = None if any(v is None or not math.isfinite(v) for v in obj_values) else float(
        max(obj_values))
    worst: dict[str, Any] = {objective: obj}
    violation = 0.0
    unstable = sum(r["verdict"] != "stable" for r in rows)
    if unstable:
        violation += float(unstable)
    for c in constraints:
        w = c.worst([r[c.metric] for r in rows])
        worst[c.metric] = w
        violation += min(c.violation(w), 1e3)
    if obj is None:
        return INFEASIBLE + 1e6 + violation, False, None, worst
    if violation > 0.0:
        return INFEASIBLE + violation, False, obj, worst
    return obj, True, obj, worst


def tune(
    sc: Scenario,
    kind: str,
    *,
    objective: str = "iae",
    constraints: Sequence[Constraint] = (),
    robust: bool = False,
    budget: int = 300,
    seed: int = 0,
    spaces: Sequence[Dimension] = (),
    popsize: int = 5,
    workers: int | None = None,
    scheduler: str | Any | None = None,
    progress: Callable[[int], None] | None = None,
) -> TuneResult:
    """Minimise ``objective`` over the kind's search space, subject to ``constraints``.

    Parameters
    ----------
    sc : Scenario
        The scenario the candidates run on (its ``[controller]`` parameters are the base).
    kind : str
        Controller kind to tune.
    objective : {"iae", "ise", "itae"}
        Metric minimised (worst over the robustness plants with ``robust``).
    constraints : sequence of Constraint
        Bounds on metrics (worst over the plants with ``robust``).
    robust : bool
        Score on the nominal plant and the eight corners of the robustness box.
    budget : int
        Largest number of candidates evaluated (each is 2 runs, ×9 with ``robust``).
    seed : int
        Seed of the optimiser.
    spaces : sequence of Dimension
        Replace or add dimensions of the kind's search space.
    popsize : int
        Population per dimension (DE's ``popsize``).
    workers, scheduler
        Where the sweeps run (:func:`~gluedose.experiments.sweep.run_tasks`).
    progress : callable, optional
        Called with the number of candidates finished.

    Returns
    -------
    TuneResult
    """
    from scipy.optimize import Bounds, differential_evolution

    if objective not in OBJECTIVES:
        raise ConfigError(f"--objective {objective!r}: expected one of {list(OBJECTIVES)}")
    if not budget >= 1:
        raise ConfigError(f"--budget must be >= 1, got {budget!r}")
    space = check_candidate(sc, kind, spaces)
    dims = len(space)
    plants = _plants(robust)

    pop = popsize * dims
    trials: list[Trial] = []
    generation = [0]

    def evaluate(z: np.ndarray, /) -> np.ndarray:
        zs = np.atleast_2d(np.asarray(z, dtype=float).T)  # (S, dims)
        left = budget - len(trials)
        scores = np.full(zs.shape[0], INFEASIBLE * 10.0)
        take = zs[: max(left, 0)]
        if take.shape[0]:
            points = [_point(space, zi, pl) for zi in take for pl in plants]
            rows = run_tasks(make_tasks(sc, kind, points), workers=workers,
                             scheduler=scheduler)
            for i, zi in enumerate(take):
                mine = rows[i * len(plants) : (i + 1) * len(plants)]
                score, feasible, obj, worst = _score(mine, objective, constraints)
                scores[i] = score
                trials.append(Trial(
                    index=len(trials), generation=generation[0],
                    params={d.name: d.value(float(v)) for d, v in zip(space, zi, strict=True)},
                    score=score, feasible=feasible, objective=obj,
                    metrics={k: mine[0][k] for k in (*ROW_METRICS, "servo_end_error_pct")},
                    worst=worst if robust else {},
                ))
            if progress is not None:
                progress(int(take.shape[0]))
        generation[0] += 1
        return scores

    maxiter = max(0, math.ceil(budget / pop) - 1)
    res = differential_evolution(
        evaluate,  # type: ignore[arg-type]  # the stubs do not model vectorized=True
        bounds=Bounds(np.zeros(dims), np.ones(dims)), popsize=popsize, maxiter=maxiter, seed=seed,
        init="sobol" if _is_power_of_two(pop) else "latinhypercube", polish=False,
        vectorized=True, updating="deferred", tol=0.0, atol=0.0, mutation=(0.5, 1.0),
        recombination=0.7,
    )
    feasible = [t for t in trials if t.feasible]
    best = min(feasible or trials, key=lambda t: (t.score, t.index)) if trials else None
    best_params: dict[str, Any] = {}
    if best is not None:
        best_params = dict(controller_for(sc, kind, best.params).parameters)
    return TuneResult(
        scenario=sc.name, kind=kind, objective=objective, constraints=list(constraints),
        robust=robust, budget=budget, seed=seed, space=space, trials=trials, best=best,
        optimiser={"method": "scipy.optimize.differential_evolution", "popsize": popsize,
                   "population": pop, "maxiter": maxiter, "generations": generation[0],
                   "nfev": int(res.nfev), "message": str(res.message),
                   "strategy": "best1bin", "mutation": [0.5, 1.0], "recombination": 0.7},
        best_parameters=best_params,
    )


def check_candidate(sc: Scenario, kind: str, spaces: Sequence[Dimension] = ()) -> tuple[
    Dimension, ...
]:
    """The search space, after building the kind and one candidate of it (ConfigError for an
    unknown kind, a model it cannot design from or a parameter it does not know)."""
    kind_info(kind)  # an unknown kind: the registry's message
    space = search_space(kind, spaces, sc)
    controller_for(sc, kind)
    make_tasks(sc, kind, [_point(space, np.full(len(space), 0.5), {})])
    return space


def _is_power_of_two(n: int) -> bool:
    return n > 0 and n & (n - 1) == 0


def _point(space: Sequence[Dimension], z: np.ndarray, plant: Mapping[str, float]) -> dict[
    str, float
]:
    return {**plant, **{f"controller.{d.name}": d.value(float(v))
                        for d, v in zip(space, z, strict=True)}}


def best_so_far(trials: Sequence[Trial]) -> tuple[np.ndarray, np.ndarray]:
    """Evaluation index and the best feasible objective up to it (NaN before the first)."""
    idx = np.arange(1, len(trials) + 1)
    best = np.full(len(trials), np.nan)
    cur = math.inf
    for i, t in enumerate(trials):
        if t.feasible and t.objective is not None:
            cur = min(cur, t.objective)
        best[i] = cur if math.isfinite(cur) else np.nan
    return idx, best


def best_toml(result: TuneResult) -> str:
    """A ``[controller]`` table with the best parameters, ready for a scenario file."""
    lines = [
        f"# gluedose tune {result.scenario} --controller {result.kind} --objective "
        f"{result.objective}"
        + "".join(f" --constraint {c}" for c in result.constraints)
        + (" --robust" if result.robust else "")
        + f" --budget {result.budget} --seed {result.seed}",
    ]
    if result.best is None:
        lines.append("# no candidate was evaluated")
    else:
        b = result.best
        state = "feasible" if b.feasible else "INFEASIBLE (no candidate met every constraint)"
        lines.append(f"# best of {len(result.trials)} candidates: {result.objective} = "
                     f"{b.objective!r}, {state}")
    lines.append("[controller]")
    lines.append(f'kind = "{result.kind}"')
    if result.best is not None:
        for k, v in result.best.params.items():
            lines.append(f"{k} = {v!r}")
    return "\n".join(lines) + "\n"

