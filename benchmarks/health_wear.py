"""A wearing pump on the noisy twin, and a healthy one for a day: the health alarms' figures.

    python benchmarks/health_wear.py --out gluedose-health [--hours 6] [--healthy-hours 24]
                                     [--period 0.01] [--healthy-period 0.01]

1. ``gluedose run`` on ``plant-scale-noisy`` in lockstep with the twin's pump wearing from t = 0
   (``[[fault]] kind = "wear"``, gain −2 %/h, dead time +0.2 s/h): both cross their default
   limits (gain −10 %, dead time +1 s) after 5 h. Measured from the run's historian: when
   ``health:gain`` and ``health:dead_time`` were raised, against the crossing (target: within
   15 min after, never before); the estimates' error against the twin's true gain and dead time
   at the same instant (target: 3 % and 0.2 s), over the last hour and at the alarm.
2. The same twin with a healthy pump for ``--healthy-hours`` (lockstep): health alarms raised
   (target: 0) and the estimates' spread.

Writes OUT/health_wear.json and prints it; the wall time of each run is part of the record.

Measured 2026-12-24 on the shared 2-core machine (load average ≈ 16):

* wearing, 6 h at the scenario's period (10 ms, 2.16 M periods; 3571 s wall, 516 s CPU):
  ``health:gain`` raised 608 s after the crossing (at −10.4 %), ``health:dead_time`` 761 s
  after; none before. Largest error of any valid estimate against the twin's value at its
  instant: gain 0.35 %, dead time 0.033 s (latest: gain 0.8805 ± 0.0047 for 0.8803, dead time
  4.907 ± 0.013 s for 4.927 s). That run (before the alarms' deadband) also let
  ``health:gain`` return once (at 18711 s, re-raised at 18998 s); the deadband holds it now.
* wearing again with the deadband, 6 h at a period of 0.05 s (432 000 periods; 955 s wall,
  194 s CPU): ``health:gain`` raised once, 523 s after the crossing; ``health:dead_time``
  once, 757 s after; largest error: gain 0.35 %, dead time 0.043 s.
* healthy, 24 h at a period of 0.1 s (864 000 periods; 2411 s wall, 306 s CPU): 0 health
  alarms; largest error: gain 0.26 %, dead time 0.017 s.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

GAIN_PER_HOUR = -0.02
DEAD_TIME_PER_HOUR = 0.2


def one_run(out: Path, hours: float, period: float, wear: bool) -> dict[str, Any]:
    """Run the twin for ``hours`` of plant time; return the figures of its health record."""
    from gluedose.health import health_history
    from gluedose.historian import open_reader
    from gluedose.runtime import build_settings, run_async

    out.mkdir(parents=True, exist_ok=True)
    faults = None
    if wear:
        faults = out / "wear.toml"
        faults.write_text(f'[[fault]]\nkind = "wear"\nstart = 0.0\n'
                          f"gain_per_hour = {GAIN_PER_HOUR}\n"
                          f"dead_time_per_hour = {DEAD_TIME_PER_HOUR}\n", encoding="utf-8")
    s = build_settings("plant-scale-noisy", clock="lockstep", duration=hours * 3600.0,
                       period=period, faults=None if faults is None else str(faults),
                       out=str(out))
    t0, c0 = time.monotonic(), time.process_time()
    summary = asyncio.run(run_async(s, asyncio.Event()))
    wall, cpu = time.monotonic() - t0, time.process_time() - c0
    reader = open_reader(out / "history.sqlite")
    try:
        hist = health_history(reader, summary["run"], summary["loop"])
    finally:
        reader.close()
    model = s.scenario.simulated_model
    g0, th0 = model.dc_gain, model.dead_time
    sched = s.faults

    def truth(t: float) -> tuple[float, float]:
        if sched is None:
            return g0, th0
        g, d = sched.wear(t)
        return g * g0, th0 + d

    valid = [e for e in hist.estimates if e.valid]
    last_hour = [e for e in valid if e.t >= hours * 3600.0 - 3600.0]

    def errors(es: list[Any]) -> dict[str, float | None]:
        if not es:
            return {"gain_rel_max": None, "dead_time_max_s": None}
        return {"gain_rel_max": max(abs(e.gain / truth(e.t)[0] - 1.0) for e in es),
                "dead_time_max_s": max(abs(e.dead_time - truth(e.t)[1]) for e in es)}

    rec: dict[str, Any] = {
        "plant_hours": hours, "period_s": period, "samples": summary["samples"],
        "wall_s": wall, "cpu_s": cpu, "health_events": len(hist.estimates),
        "valid_estimates": len(valid),
        "alarms_raised": {p: hist.raised(p) for p in ("gain", "lag", "dead_time")},
        "error_all_valid": errors(valid), "error_last_hour": errors(last_hour),
    }
    if valid:
        e = valid[-1]
        g, th = truth(e.t)
        rec["latest"] = {"t": e.t, "gain": e.gain, "gain_ci": e.gain_ci, "gain_true": g,
                         "dead_time": e.dead_time, "dead_time_ci": e.dead_time_ci,
                         "dead_time_true": th, "lag": e.lag, "lag_ci": e.lag_ci}
    if wear:
        # crossings: 1 + r·h = 1 − 0.1 and d·h = 1 s (the default limits)
        cross = {"gain": 0.10 / abs(GAIN_PER_HOUR) * 3600.0,
                 "dead_time": 1.0 / DEAD_TIME_PER_HOUR * 3600.0}
        rec["crossing_s"] = cross
        for p, tc in cross.items():
            raised = hist.raised(p)
            first = raised[0] if raised else None
            rec[f"{p}_alarm_after_crossing_s"] = None if first is None else first - tc
            near = [e for e in valid if first is not None and e.t <= first]
            if near:
                e = near[-1]
                g, th = truth(e.t)
                rec[f"{p}_estimate_at_alarm"] = {
                    "t": e.t, "gain_rel_error": e.gain / g - 1.0,
                    "dead_time_error_s": e.dead_time - th}
    return rec


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="gluedose-health")
    p.add_argument("--hours", type=float, default=6.0, help="plant hours of the wearing run")
    p.add_argument("--healthy-hours", type=float, default=24.0)
    p.add_argument("--period", type=float, default=0.01, help="loop period of the wear run")
    p.add_argument("--healthy-period", type=float, default=0.01)
    p.add_argument("--only", choices=("wear", "healthy"), help="run one of the two")
    a = p.parse_args(argv)
    out = Path(a.out)
    rec: dict[str, Any] = {"scenario": "plant-scale-noisy",
                           "wear": {"gain_per_hour": GAIN_PER_HOUR,
                                    "dead_time_per_hour": DEAD_TIME_PER_HOUR}}
    if a.only in (None, "wear"):
        rec["wearing"] = one_run(out / "wear", a.hours, a.period, wear=True)
        print(json.dumps(rec["wearing"], indent=1), flush=True)
    if a.only in (None, "healthy"):
        rec["healthy"] = one_run(out / "healthy", a.healthy_hours, a.healthy_period, wear=False)
        print(json.dumps(rec["healthy"], indent=1), flush=True)
    out.mkdir(parents=True, exist_ok=True)
    name = "health_wear.json" if a.only is None else f"health_{a.only}.json"
    (out / name).write_text(json.dumps(rec, indent=1, default=lambda v: None
                                       if isinstance(v, float) and not math.isfinite(v)
                                       else str(v)), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
