"""What-if over 30 minutes of history: its time, and its prediction against the change applied.

    python benchmarks/whatif_replay.py --out gluedose-whatif [--history A/history.sqlite]
                                       [--minutes 30] [--duration 2400] [--period 0.01]

1. Run A: ``gluedose run plant-scale-noisy --controller improved --clock lockstep`` for
   ``--duration`` s (skipped with ``--history``: an existing run of that scenario).
2. Run B: the same with ``pi-simc`` (the change applied from the start; the twin's disturbance
   and noise are functions of plant time, so B's last minutes see what A's did).
3. ``whatif`` over A's last ``--minutes``, proposing pi-simc: wall and CPU time, and the
   predicted IAE, overshoot and TV(u) against B's measured ones over the same compared span.

Writes OUT/whatif_replay.json and prints it.

Measured 2026-12-24 (10 ms, 30 min = 180 000 samples, on the shared 2-core machine, load ≈ 16):
the what-if took 5.8 s of CPU (37.6 s of wall time on that machine); predicted IAE of pi-simc
3368.8 against 3361.6 measured with the change applied (+0.21 %); the current loop's replay
gives the recorded IAE within 2e-6.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path
from typing import Any


def _run(out: Path, kind: str, duration: float, period: float) -> Path:
    from gluedose.runtime import build_settings, run_async

    s = build_settings("plant-scale-noisy", controller=kind, clock="lockstep", period=period,
                       duration=duration, out=str(out / kind))
    asyncio.run(run_async(s, asyncio.Event()))
    return s.out / "history.sqlite"


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    from gluedose.experiments.whatif import measures, whatif
    from gluedose.historian import open_reader
    from gluedose.simulation import load_scenario

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="gluedose-whatif")
    p.add_argument("--history", help="an existing run A (improved, plant-scale-noisy)")
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--duration", type=float, default=2400.0)
    p.add_argument("--period", type=float, default=0.01)
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    hist = Path(a.history) if a.history else _run(out, "improved", a.duration, a.period)
    applied = _run(out, "pi-simc", a.duration, a.period)
    sc = load_scenario("plant-scale-noisy")
    reader = open_reader(hist)
    t0, c0 = time.monotonic(), time.process_time()
    try:
        res = whatif(reader, 1, "flow", sc, kind="pi-simc", params={}, current_kind="improved",
                     minutes=a.minutes)
    finally:
        reader.close()
    wall, cpu = time.monotonic() - t0, time.process_time() - c0
    r = open_reader(applied)
    try:
        chunks = list(r.samples(1, "flow", res.span[0], res.span[1]))
    finally:
        r.close()
    col = {n: np.concatenate([c.column(n) for c in chunks]) for n in ("sp", "pv", "cv_applied")}
    n = res.compared_samples
    got = measures(col["sp"][-n:], col["pv"][-n:], col["cv_applied"][-n:], res.period)
    rec: dict[str, Any] = {
        "minutes": a.minutes, "period_s": res.period, "whatif_wall_s": wall,
        "whatif_cpu_s": cpu, "compared_samples": n, "whatif": res.as_dict(),
        "applied_on_twin": got.as_dict(),
        "iae_prediction_error": res.proposed.iae / got.iae - 1.0,
        "current_replay_vs_recorded_iae": res.current.iae / res.recorded.iae - 1.0,
    }
    (out / "whatif_replay.json").write_text(json.dumps(rec, indent=1), encoding="utf-8")
    print(json.dumps(rec, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
