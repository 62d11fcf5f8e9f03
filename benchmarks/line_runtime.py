"""The line on the runtime: the targets of the whole-line issue, measured.

Run with ``python benchmarks/line_runtime.py [--speed 20] [--ten-minutes] [--quick]``; prints
one table and writes ``benchmarks/results/line_runtime.json``. Every process it starts (the
twin of a realtime run) is the run's own and stopped by its pid. Measured, on the built-in
one-hour shift (``--quick``: its first 20 minutes):

* ``gluedose line`` against ``gluedose run --clock lockstep`` (through the twin's tag list):
  each layer's resin ratio error, glue, batches, the station's alarms;
* the same shift with the line's faults (a level detector that never trips, a valve that does
  not close, an empty tank, a stuck agitator, a drifting belt scale, a frozen flowmeter), in
  lockstep: the ISA-18.2 alarms raised (the flood check), dry cases, the alarm before a case
  runs dry;
* a realtime run at ``--speed`` over OPC UA (the twin in a process of its own): overruns,
  lateness, CPU, historian gaps, mass balance, resin errors;
* ``--ten-minutes``: ten minutes of line time at speed 1 (0 overruns, CPU).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path
from typing import Any

from gluedose.line import Fault, load_line_scenario, simulate_line
from gluedose.runtime._line_program import run_line

HERE = Path(__file__).parent
FAULTS = (
    Fault(kind="level-detector-stuck", layer="core", material="adhesive", start=600.0,
          end=1500.0),
    Fault(kind="valve-stuck-open", layer="surface", material="water", start=1800.0,
          end=2000.0),
    Fault(kind="agitator-stuck", layer="core", start=1000.0, end=1300.0),
    Fault(kind="belt-scale-drift", layer="surface", start=2000.0, end=2600.0, value=0.05),
    Fault(kind="flowmeter-frozen", layer="core", start=3000.0, end=3010.0),
    Fault(kind="tank-empty", material="waterproof_agent", start=2500.0),
)


def shift(quick: bool, faults: bool = False) -> Any:
    """The built-in shift (its first 20 min with ``quick``), with the faults if asked."""
    sc = load_line_scenario("line-shift")
    end = 1200.0 if quick else sc.run.duration
    return dataclasses.replace(
        sc, run=dataclasses.replace(sc.run, duration=end),
        recipe_changes=tuple(c for c in sc.recipe_changes if c.time <= end),
        refills=tuple(r for r in sc.refills if r.time <= end),
        faults=tuple(f for f in FAULTS if f.start <= end) if faults else ())


def layers(s: dict[str, Any]) -> dict[str, Any]:
    """The per-layer figures of a summary."""
    return {n: {k: ly[k] for k in ("resin_ratio_error_pct", "resin_ratio_mad_pct",
                                    "glue_used_kg", "batches_completed", "case_dry_s")}
            for n, ly in s.get("layers", {}).items()}


def run_facts(s: dict[str, Any]) -> dict[str, Any]:
    """The runtime's figures of a summary."""
    return {"overruns": s["overruns"], "skipped": s["skipped_periods"],
            "lateness_ms": s["lateness_ms"], "cpu_percent": s["cpu_percent"],
            "gaps": {n: h["gaps"] for n, h in s["historian"].items()},
            "mass_balance_kg": s.get("mass_balance_kg"), "layers": layers(s),
            "station_alarms_raised": s["station_alarms_raised"],
            "loop_alarms": s["loop_alarms"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=20.0)
    ap.add_argument("--ten-minutes", action="store_true")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        sc = shift(args.quick)
        sim = simulate_line(sc, compare=False).preview
        lock = run_line(sc, Path(tmp) / "lock", clock="lockstep", plant="twin")
        out["lockstep_vs_line"] = {
            n: {"line": lr.metrics.resin_ratio_error_pct,
                "run": lock["layers"][n]["resin_ratio_error_pct"],
                "difference_pp": lock["layers"][n]["resin_ratio_error_pct"]
                - lr.metrics.resin_ratio_error_pct,
                "batches": [lr.batches_completed, lock["layers"][n]["batches_completed"]]}
            for n, lr in sim.layers.items()}
        out["lockstep_vs_line"]["same_alarms"] = [
            (a["time"], a["kind"]) for a in lock["alarms"]] == [
            (round(a.time, 3), a.kind) for a in sim.alarms]
        out["lockstep"] = run_facts(lock)
        faulty = run_line(shift(args.quick, faults=True), Path(tmp) / "faults",
                          clock="lockstep", plant="twin")
        out["faults"] = run_facts(faulty)
        out["faults"]["alarms"] = [(a["time"], a["kind"]) for a in faulty["alarms"]]
        rt = run_line(sc, Path(tmp) / "rt", clock="realtime", speed=args.speed, plant="twin")
        out[f"realtime_speed_{args.speed:g}"] = run_facts(rt)
        if args.ten_minutes:
            ten = dataclasses.replace(sc, run=dataclasses.replace(sc.run, duration=300.0),
                                      recipe_changes=(), refills=())
            out["speed_1_ten_minutes"] = run_facts(run_line(ten, Path(tmp) / "ten",
                                                            clock="realtime", speed=1.0,
                                                            plant="twin"))
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "line_runtime.json").write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
