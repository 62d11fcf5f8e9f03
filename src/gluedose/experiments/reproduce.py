"""``gluedose reproduce``: the paper's simulation study regenerated, and the honest evaluation.

Paper figures (section 4 of [P]) at the paper's scale on its own model (``paper-scale``: the
Eq. (5) third-order approximation, 10 s, no actuator limits), and their counterparts on the real
plant: the exact 3.73 s dead time at the paper's scale, and the plant-scale benchmarks with pump
limits (and flowmeter noise). Every number the report states is read from the metrics document
this module computes (written as metrics.json beside report.html).

References
----------
.. [P] P. Wang, C. Zhang, L. Zhu, C. Wang, Algorithms 12 (2019) 259, section 4, Figs. 4, 7-12.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from gluedose.controllers import Controller, controller_kinds, td_defaults, td_trajectory
from gluedose.controllers.kinds.paper_compound import NON_INERT_NN_PARAMS
from gluedose.experiments.benchmark import ControllerRun, evaluate
from gluedose.experiments.reproduce_sections import SECTIONS, compute_section
from gluedose.experiments.reproduce_store import (
    STORED_PATH,
    cache_get,
    cache_put,
    fingerprint,
    git_commit,
    load_stored,
    provenance,
    source_text,
)
from gluedose.metrics import compute_metrics
from gluedose.plants import (
    PAPER_PRINTED_A,
    PAPER_PRINTED_B,
    discretise,
    phase_variables,
    total_disturbance,
)
from gluedose.simulation import Scenario, SimulationResult, load_scenario, simulate

PAPER_KINDS = ("paper-compound", "adrc", "smc")
BASELINES = ("pi-simc", "pid-simc", "smith-pi")
CON_SETS: dict[str, dict[str, float]] = {
    "Con1": {"c1": 50.0, "c2": 15.0, "kg": 150.0},  # the paper's choice
    "Con2": {"c1": 25.0, "c2": 10.0, "kg": 150.0},  # smaller c1, c2: slower surface
    "Con3": {"c1": 50.0, "c2": 15.0, "kg": 50.0},  # smaller kg
    "Con4": {"c1": 200.0, "c2": 10.0, "kg": 150.0},  # larger c1: underdamped surface, overshoot
    "Con5": {"c1": 50.0, "c2": 15.0, "kg": 600.0},  # larger kg
}
NN_SETS: dict[str, dict[str, Any]] = {
    "NN1": {},  # the paper's: β=[3,3,1], ε=0.001, ρ=100, η=300, κ=600
    "NN2": {"rho": 1.0},  # narrow Gaussians
    "NN3": {"eta": 3e5},  # 1000× the learning rate
    "NN4": dict(NON_INERT_NN_PARAMS),  # ours: normalised law, third output, current estimator
    "NN5": {**NON_INERT_NN_PARAMS, "eta": 100.0},  # ours, faster learning
}


@dataclass
class Recording:
    """A run with the controller's internal signals and the true total disturbance."""

    result: SimulationResult
    yd: np.ndarray
    s_hat: np.ndarray
    f_hat: np.ndarray
    f_true: np.ndarray
    metrics: dict[str, Any] = field(default_factory=dict)


def record(sc: Scenario, kind: str, params: dict[str, Any] | None = None) -> Recording:
    """Simulate and record yd, ŝ, f̂ and the true Eq. (6) total disturbance at every sample."""
    plant_states: list[np.ndarray] = []
    named: list[tuple[float, float, float]] = []
    nan = math.nan

    def probe(k: int, ctrl: Controller, xp: np.ndarray) -> None:
        sig = ctrl.signals()
        named.append((sig.get("yd", nan), sig.get("s", nan), sig.get("f_hat", nan)))
        plant_states.append(xp.copy())

    res = simulate(sc, kind, params, probe=probe)
    m = res.t.size
    rec = np.array(named[:m]).reshape(-1, 3) if named else np.full((m, 3), nan)
    yd, s_hat, f_hat = rec[:, 0], rec[:, 1], rec[:, 2]
    f_true = np.full(m, np.nan)
    model = sc.simulated_model
    if model.order == 3 and plant_states:
        pv = phase_variables(discretise(model, sc.run.dt), np.array(plant_states[:m]))
        a_ctrl, b_ctrl = _controller_coefficients(dict(res.parameters))
        f_true = total_disturbance(
            pv, res.u_applied + res.d, model.companion, model.b, a_ctrl, b_ctrl, res.u_applied
        )
    return Recording(res, yd, s_hat, f_hat, f_true)


def _controller_coefficients(parameters: dict[str, Any]) -> tuple[tuple[float, ...], float]:
    a = parameters.get("a", PAPER_PRINTED_A)
    b = parameters.get("b", PAPER_PRINTED_B)
    return tuple(float(c) for c in a), float(b)


def _f_stats(rec: Recording, t_from: float = 1.0) -> dict[str, float]:
    sel = rec.result.t >= t_from
    f, fh = rec.f_true[sel], rec.f_hat[sel]
    ok = np.isfinite(f) & np.isfinite(fh)
    if not ok.any():
        return {"max_abs_fhat": float("nan"), "rms_f": float("nan"),
                "rms_f_error": float("nan"), "explained_pct": float("nan")}
    rms_f = float(np.sqrt(np.mean(f[ok] ** 2)))
    rms_e = float(np.sqrt(np.mean((f[ok] - fh[ok]) ** 2)))
    return {
        "max_abs_fhat": float(np.max(np.abs(rec.f_hat[np.isfinite(rec.f_hat)]))),
        "rms_f": rms_f,
        "rms_f_error": rms_e,
        "explained_pct": 100.0 * (1.0 - (rms_e / rms_f) ** 2) if rms_f > 0 else float("nan"),
    }


def _tracking_error_after(rec: Recording, t_from: float = 1.0) -> float:
    sel = rec.result.t >= t_from
    return float(np.max(np.abs(rec.result.y[sel] - rec.yd[sel]))) if sel.any() else float("nan")


@dataclass
class ReproduceOutput:
    """Everything the report shows: the metrics document and the data of every figure.

    ``data`` holds, per figure, what its plot function in :mod:`gluedose.report` needs
    (recordings, runs, robustness rows); this module draws nothing. ``sections`` holds each
    long section as an entry (``meta``, ``doc``, ``data``) of the sections file.
    """

    doc: dict[str, Any]
    data: dict[str, Any]
    runs: dict[str, list[ControllerRun]]
    sections: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Ctx:
    fast: bool
    doc: dict[str, Any]
    data: dict[str, Any]
    runs: dict[str, list[ControllerRun]]
    weak: Scenario  # Figs. 7-10: compound sine only
    strong: Scenario  # Figs. 11-12: plus the strong disturbance at t = 5 s


def _fig4(c: _Ctx) -> None:
    from gluedose.simulation import scenario_signals

    weak = c.weak
    sig_t = np.arange(weak.run.steps) * weak.run.dt
    sig = scenario_signals(weak)
    r_td, h0 = td_defaults(weak.time_scale, weak.run.dt)
    tds = {
        "linear_eq7": td_trajectory("linear", sig.r, weak.run.dt, 12.0 / weak.time_scale),
        "sign_eq8": td_trajectory("sign", sig.r, weak.run.dt, r_td),
        "fhan": td_trajectory("fhan", sig.r, weak.run.dt, r_td, h0),
    }
    c.doc["fig4"] = {
        name: {
            "rms_v1_minus_clean": float(np.sqrt(np.mean((v1 - sig.r_clean) ** 2))),
            "max_abs_v2": float(np.max(np.abs(v2))),
        }
        for name, (v1, v2, _) in tds.items()
    }
    c.doc["fig4_params"] = {"fhan_r": r_td, "fhan_h0": h0, "linear_r": 12.0 / weak.time_scale}
    c.data["fig4"] = (sig_t, sig.r, sig.r_clean, tds)


def _fig7(c: _Ctx) -> None:
    cons = {name: record(c.weak, "paper-compound", p) for name, p in CON_SETS.items()}
    c.doc["fig7"] = {}
    for name, rec in cons.items():
        servo = simulate(c.weak, "paper-compound", CON_SETS[name], servo=True)
        m = compute_metrics(rec.result, servo)
        c.doc["fig7"][name] = {**CON_SETS[name], **{k: m[k] for k in (
            "iae", "overshoot_pct", "settling_time", "peak_abs_u", "verdict")}}
    c.data["fig7"] = (cons, CON_SETS)


def _fig8_10(c: _Ctx) -> None:
    recs = {k: record(c.weak, k) for k in PAPER_KINDS}
    c.doc["paper_scale"] = {}
    for k, rec in recs.items():
        servo = simulate(c.weak, k, servo=True)
        c.doc["paper_scale"][k] = compute_metrics(rec.result, servo)
        c.doc["paper_scale"][k]["tracking_error_to_td_after_1s"] = _tracking_error_after(rec)
    c.data["fig8"] = (recs,)
    nns = {name: record(c.weak, "paper-compound", p) for name, p in NN_SETS.items()}
    c.doc["fig9"] = {name: {"params": NN_SETS[name], **_f_stats(rec)} for name, rec in nns.items()}
    c.data["fig9"] = (nns,)
    pc = recs["paper-compound"]
    c.data["fig10"] = (pc,)
    c.doc["fig10"] = {"max_abs_s_after_1s": float(np.max(np.abs(pc.s_hat[pc.result.t >= 1])))}


def _fig11_12(c: _Ctx) -> None:
    recs = {k: record(c.strong, k) for k in PAPER_KINDS}
    c.doc["paper_scale_strong"] = {
        k: {**compute_metrics(rec.result), "tracking_error_to_td_after_1s":
            _tracking_error_after(rec)}
        for k, rec in recs.items()
    }
    nn_strong = {"NN1": recs["paper-compound"],
                 "NN4": record(c.strong, "paper-compound", NN_SETS["NN4"])}
    c.doc["fig12"] = {name: _f_stats(rec) for name, rec in nn_strong.items()}
    c.data["fig11"] = (recs,)
    c.data["fig12"] = (nn_strong,)


def _true_plant(c: _Ctx) -> None:
    true_plant = c.weak.override("plant.model", "transfer-function")
    recs = {k: record(true_plant, k) for k in PAPER_KINDS}
    c.doc["paper_scale_true_plant"] = {k: compute_metrics(r.result) for k, r in recs.items()}
    c.doc["paper_scale_true_plant_dead_time"] = true_plant.simulated_model.dead_time
    c.data["true_plant"] = (recs,)


def _step_size(c: _Ctx) -> None:
    c.doc["step_size"] = {}
    for label, dt, extra in (
        ("euler_1ms", 0.001, {"discretisation": "euler"}),
        ("euler_2ms", 0.002, {"discretisation": "euler"}),
        ("current_10ms", 0.01, {"discretisation": "current"}),
    ):
        res = simulate(c.weak.override("run.dt", dt), "paper-compound", extra)
        c.doc["step_size"][label] = {"dt": dt, "verdict": compute_metrics(res)["verdict"],
                                     "diverged_at": res.diverged_at}
    res = simulate(c.weak, "paper-compound", {"paper_signs": True})
    c.doc["paper_signs"] = {"diverged_at": res.diverged_at}


def _benchmark(name: str) -> Callable[[_Ctx], None]:
    def run(c: _Ctx) -> None:
        kinds = [k for k in (*BASELINES, "adrc", "paper-compound", "improved")
                 if k in controller_kinds()]
        c.doc["plant_kinds"] = kinds
        sc = load_scenario(name)
        if c.fast:
            sc = sc.override("run.duration", 160.0).override(
                "disturbance.steps", [{"time": 120.0, "size": 5.0}])
        c.runs[name] = [evaluate(sc, k) for k in kinds]
        key = name.replace("-", "_")
        c.doc[key] = {r.kind: r.metrics for r in c.runs[name]}
        c.data[key] = (c.runs[name], sc)

    return run


#: The short stages, run in this process in order: (key, title, function, estimate in s on
#: a 2-core machine with the compiled kernels cached).
CORE_STAGES: tuple[tuple[str, str, Callable[[_Ctx], None], float], ...] = (
    ("fig4", "Fig. 4: tracking differentiators", _fig4, 0.5),
    ("fig7", "Fig. 7: SMC parameter selection Con1-Con5", _fig7, 1.0),
    ("fig8_10", "Fig. 8-10: tracking, NNSO estimate, sliding surface", _fig8_10, 1.0),
    ("fig11_12", "Fig. 11-12: strong disturbance at t = 5 s", _fig11_12, 0.5),
    ("true_plant", "the same controllers on the true dead-time plant", _true_plant, 0.5),
    ("step_size", "step size and sign checks", _step_size, 0.2),
    ("plant_scale", "benchmark plant-scale", _benchmark("plant-scale"), 4.0),
    ("plant_scale_noise", "benchmark plant-scale-noise", _benchmark("plant-scale-noise"), 4.0),
)
FIGURES_ESTIMATE = 12.0
"""Seconds to draw and encode the figures (the CLI's last stage)."""
DEFAULT_SECTION_ESTIMATE = 120.0


class Progress(Protocol):
    """What :func:`run_reproduce` reports while it works (the CLI prints it)."""

    def plan(self, stages: Sequence[tuple[str, str, float]], jobs: int) -> None:
        """All stages (key, title, estimated seconds) before the first starts."""

    def start(self, key: str) -> None:
        """Stage ``key`` starts."""

    def note(self, key: str, text: str) -> None:
        """Something stage ``key`` is doing (or where its result comes from)."""

    def done(self, key: str) -> None:
        """Stage ``key`` has finished."""

    def tick(self) -> None:
        """Nothing new; a chance to refresh the time shown."""


class _Quiet:
    def plan(self, stages: Sequence[tuple[str, str, float]], jobs: int) -> None:
        pass

    def start(self, key: str) -> None:
        pass

    def note(self, key: str, text: str) -> None:
        pass

    def done(self, key: str) -> None:
        pass

    def tick(self) -> None:
        pass


def _entry(key: str, fast: bool, say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Compute section ``key`` with its provenance (the fingerprint taken before it runs)."""
    sec = SECTIONS[key]
    fp = fingerprint(sec.modules)
    commit = git_commit(fp.files)
    t0 = time.perf_counter()
    result = compute_section(key, fast, say)
    return {"meta": provenance(fp, fast, time.perf_counter() - t0, commit), **result}


_WORKER_QUEUE: Any = None


def _worker_init(queue: Any) -> None:
    global _WORKER_QUEUE
    _WORKER_QUEUE = queue


def _worker_entry(key: str, fast: bool) -> dict[str, Any]:
    queue = _WORKER_QUEUE
    queue.put(("start", key, ""))
    return _entry(key, fast, lambda text: queue.put(("note", key, text)))


def _resolve(key: str, mode: str, cache_dir: Path | None,
             stored: Mapping[str, Any]) -> tuple[dict[str, Any] | None, str]:
    """A section's entry without computing it (cache, then the stored file), and its source."""
    if mode != "default":
        return None, "computed"
    fp = fingerprint(SECTIONS[key].modules)
    cached = cache_get(cache_dir, key, False, fp)
    if cached is not None:
        return cached, "cache"
    if key in stored:
        return dict(stored[key]), "stored"
    return None, "computed"


def _mark(entry: dict[str, Any], key: str, source: str) -> dict[str, Any]:
    fp = fingerprint(SECTIONS[key].modules)
    changed = fp.changed_since(entry["meta"])
    meta = entry["meta"]
    return {"source": source, "current": not changed, "changed_files": changed,
            "code_hash_now": fp.hash,
            **{k: meta.get(k) for k in ("computed_at", "commit", "code_hash", "seconds",
                                        "fast")}}


def _estimate(key: str, stored: Mapping[str, Any]) -> float:
    seconds = stored.get(key, {}).get("meta", {}).get("seconds")
    return float(seconds) if isinstance(seconds, int | float) else DEFAULT_SECTION_ESTIMATE


def run_reproduce(
    fast: bool = False,
    progress: Progress | None = None,
    *,
    full: bool = False,
    jobs: int = 1,
    cache_dir: Path | None = None,
    stored_path: Path | None = None,
) -> ReproduceOutput:
    """Compute every number of the report and the data of its figures.

    Parameters
    ----------
    fast : bool
        Shorter plant-scale runs (160 s instead of 400 s) and fewer figure variants; every
        artefact is still produced, every section computed (used by the test suite).
    progress : Progress, optional
        Told the plan, then each stage's start, notes and end.
    full : bool
        Compute the long sections too; by default each comes from the cache (computed by
        this code before) or from the stored file, marked with its date, commit and whether
        the code changed since it was stored.
    jobs : int
        Processes computing the long sections beside the short stages (1: all in order in
        this process).
    cache_dir : Path, optional
        Where computed sections are kept by code hash (None: no cache).
    stored_path : Path, optional
        The stored sections file (default: the one in the package).
    """
    out = progress or _Quiet()
    mode = "fast" if fast else "full" if full else "default"
    estimates = load_stored(stored_path or STORED_PATH) if mode != "fast" else {}
    stored = estimates if mode == "default" else {}
    entries: dict[str, dict[str, Any]] = {}
    sources: dict[str, str] = {}
    for key in SECTIONS:
        entry, sources[key] = _resolve(key, mode, cache_dir, stored)
        if entry is not None:
            entries[key] = entry
    todo = [k for k in SECTIONS if k not in entries]
    todo.sort(key=lambda k: -_estimate(k, estimates))  # longest first on the workers
    scale = 0.25 if fast else 1.0
    plan = [(k, t, e) for k, t, _, e in CORE_STAGES]
    plan += [(k, SECTIONS[k].title, scale * _estimate(k, estimates) if k in todo else 0.1)
             for k in SECTIONS]
    jobs = max(1, min(jobs, len(todo)))
    out.plan(plan, jobs if todo and jobs > 1 else 0)
    base = load_scenario("paper-scale")
    ctx = _Ctx(fast, {"fast": fast}, {}, {}, base.override("disturbance.steps", []), base)
    with _Workers(todo, fast, jobs, out) as workers:
        for key, _, fn, _ in CORE_STAGES:
            out.start(key)
            fn(ctx)
            out.done(key)
            entries.update(workers.poll())
        entries.update(workers.finish())
    ctx.data["pump_command"] = (ctx.doc,)
    for key in SECTIONS:
        entry = entries[key]
        if sources[key] == "computed":
            cache_put(cache_dir, key, entry)
        elif key not in todo:
            out.start(key)
            out.note(key, source_text(_mark(entry, key, sources[key])))
            out.done(key)
    ctx.doc["provenance"] = {k: _mark(entries[k], k, sources[k]) for k in SECTIONS}
    for key in SECTIONS:
        ctx.doc.update(entries[key]["doc"])
        ctx.data.update({name: tuple(args) for name, args in entries[key]["data"].items()})
    ctx.doc["findings"] = findings(ctx.doc)
    return ReproduceOutput(ctx.doc, ctx.data, ctx.runs, {k: entries[k] for k in SECTIONS})


class _Workers:
    """The long sections, computed in worker processes (or in order here when jobs is 1)."""

    def __init__(self, todo: Sequence[str], fast: bool, jobs: int, out: Progress) -> None:
        self.todo, self.fast, self.jobs, self.out = list(todo), fast, jobs, out
        self.pool: Any = None
        self.futures: dict[str, Any] = {}
        self.queue: Any = None

    def __enter__(self) -> _Workers:
        if self.jobs > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            mp = multiprocessing.get_context("spawn")
            self.queue = mp.Queue()
            self.pool = ProcessPoolExecutor(self.jobs, mp_context=mp,
                                            initializer=_worker_init, initargs=(self.queue,))
            self.futures = {k: self.pool.submit(_worker_entry, k, self.fast) for k in self.todo}
        return self

    def __exit__(self, *exc: object) -> None:
        if self.pool is not None:
            for fut in self.futures.values():
                fut.cancel()
            self.pool.shutdown(wait=True, cancel_futures=True)

    def _drain(self) -> None:
        import queue as queue_mod

        while True:
            try:
                what, key, text = self.queue.get_nowait()
            except queue_mod.Empty:
                return
            if what == "start":
                self.out.start(key)
            else:
                self.out.note(key, text)

    def poll(self) -> dict[str, dict[str, Any]]:
        """Sections finished so far (none in the in-order mode)."""
        if self.pool is None:
            return {}
        self._drain()
        done = {k: f.result() for k, f in self.futures.items() if f.done()}
        for key in done:
            del self.futures[key]
            self.out.done(key)
        return done

    def finish(self) -> dict[str, dict[str, Any]]:
        """Every section, waiting for (or computing) those not yet finished."""
        if self.pool is None:
            got = {}
            for key in self.todo:
                self.out.start(key)
                got[key] = _entry(key, self.fast, functools.partial(self.out.note, key))
                self.out.done(key)
            return got
        from concurrent.futures import FIRST_COMPLETED, wait

        got = self.poll()
        while self.futures:
            wait(list(self.futures.values()), timeout=5.0, return_when=FIRST_COMPLETED)
            got.update(self.poll())
            self.out.tick()
        return got


def _best_baseline(doc: dict[str, Any], key: str) -> tuple[str, float]:
    rows = {k: v["iae"] for k, v in doc[key].items() if k in BASELINES}
    best = min(rows, key=lambda k: rows[k])
    return best, rows[best]


def findings(doc: dict[str, Any]) -> dict[str, Any]:
    """The headline numbers, each read from the computed document."""
    pc = doc["paper_scale"]["paper-compound"]
    f: dict[str, Any] = {
        "paper_peak_u": pc["peak_abs_u"],
        "paper_tracking_error": pc["tracking_error_to_td_after_1s"],
        "paper_verdict": pc["verdict"],
        "true_plant_dead_time": doc["paper_scale_true_plant_dead_time"],
        "true_plant_diverged_at": doc["paper_scale_true_plant"]["paper-compound"]["diverged_at"],
        "true_plant_verdict": doc["paper_scale_true_plant"]["paper-compound"]["verdict"],
        "nn1_max_abs_fhat": doc["fig9"]["NN1"]["max_abs_fhat"],
        "nn1_explained_pct": doc["fig9"]["NN1"]["explained_pct"],
        "nn4_explained_pct": doc["fig9"]["NN4"]["explained_pct"],
        "pump_span_hz": 50.0,
        "paper_peak_u_over_pump_span": pc["peak_abs_u"] / 50.0,
        "euler_2ms_verdict": doc["step_size"]["euler_2ms"]["verdict"],
        "paper_signs_diverged_at": doc["paper_signs"]["diverged_at"],
    }
    best, best_iae = _best_baseline(doc, "plant_scale")
    f["plant_scale_best_baseline"] = best
    f["plant_scale_best_baseline_iae"] = best_iae
    ps = doc["plant_scale"]
    f["plant_scale_paper_compound_verdict"] = ps["paper-compound"]["verdict"]
    f["plant_scale_paper_compound_iae"] = ps["paper-compound"]["iae"]
    f["plant_scale_paper_compound_saturation"] = ps["paper-compound"]["saturation_fraction"]
    f["plant_scale_adrc_iae"] = ps["adrc"]["iae"]
    f["plant_scale_lower_bound"] = ps[best]["iae_lower_bound"]
    if "improved" in ps:
        f["plant_scale_improved_iae"] = ps["improved"]["iae"]
        f["plant_scale_improved_ratio"] = ps["improved"]["iae"] / best_iae
        f["plant_scale_improved_overshoot"] = ps["improved"]["overshoot_pct"]
        _, nbest_iae = _best_baseline(doc, "plant_scale_noise")
        f["plant_scale_noise_improved_ratio"] = doc["plant_scale_noise"]["improved"]["iae"] / (
            nbest_iae
        )
    f.update(section_findings(doc))
    return f


def _line_findings(line: Mapping[str, Any]) -> dict[str, Any]:
    """Per layer: the kind with the least resin to the wrong particles, improved's, the floor."""
    out: dict[str, Any] = {"kinds": len(line["kinds"]), "layers": {}}
    for layer, floor in line["floor"].items():
        mad = {k: v[layer]["resin_ratio_mad_pct"] for k, v in line["kinds"].items()
               if v[layer]["resin_ratio_mad_pct"] is not None}
        best = min(mad, key=lambda k: mad[k])
        row: dict[str, Any] = {"best_kind": best, "best_mad_pct": mad[best],
                               "floor_mad_pct": floor["resin_ratio_mad_pct"]}
        if "improved" in mad:
            row["improved_mad_pct"] = mad["improved"]
        varied = line.get("pump_variations", {}).get("improved")
        if varied:
            row["improved_worst_varied_mad_pct"] = varied[layer]["worst_mad_pct"]
        out["layers"][layer] = row
    return out


def _competitor_findings(study: Mapping[str, Any]) -> dict[str, Any]:
    """Nominal and worst case: per scenario whether improved wins, against whom, by how much."""
    out: dict[str, Any] = {}
    for label in ("nominal", "worst"):
        rows: dict[str, Any] = {}
        for name, v in study["verdicts"].items():
            ratio = v[f"ratio_{label}"]
            if ratio is None:
                continue
            rows[name] = {"outcome": "wins" if ratio <= 1.0 else "loses", "ratio": ratio,
                          "best": v[f"best_{label}"], "best_iae": v[f"best_{label}_iae"],
                          "improved_iae": v[f"improved_{label}"]}
        wins = sum(r["outcome"] == "wins" for r in rows.values())
        out[label] = {"scenarios": rows, "compared": len(rows), "wins": wins,
                      "losses": len(rows) - wins}
    return out


def section_findings(doc: Mapping[str, Any]) -> dict[str, Any]:
    """The headline numbers of the long sections present in ``doc``."""
    f: dict[str, Any] = {}
    for kind, rep in doc.get("robustness", {}).items():
        key = kind.replace("-", "_")
        f[f"robustness_{key}_failures"] = rep["failures"]
        f[f"robustness_{key}_samples"] = rep["samples"] + 8
        f[f"robustness_{key}_worst_iae"] = rep["worst_iae"]
        f[f"robustness_{key}_max_overshoot"] = rep["max_overshoot_pct"]
    if doc.get("line"):
        f["line"] = _line_findings(doc["line"])
    if doc.get("competitors"):
        f["competitors"] = _competitor_findings(doc["competitors"])
    return f
