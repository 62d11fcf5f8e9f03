"""``gluedose alarms DB``: the alarms of a run as the historian kept them (ISA-18.2 events).

Every ``alarm`` event (loop alarms of the loop block, station alarms of a line run) carries
``"<id> <state> <priority>: <message>"``. Per alarm id: how often it was raised (normal or
rtn-unack → unack), how long it was active in total and at most (from the raise to its return:
unack → rtn-unack or ack → normal; still active at the run's last sample counts to then), its
state at the end; and the raises per hour of run time (the flood check: a handful, not one per
sample).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from gluedose.blocks import parse_alarm_text
from gluedose.errors import ConfigError
from gluedose.historian import open_reader

__all__ = ["alarm_report", "markdown_alarms"]


def alarm_report(db: str | Path, run: int | None = None) -> dict[str, Any]:
    """The alarm record of ``run`` (default: the last) in the historian ``db``."""
    reader = open_reader(db)
    try:
        runs = reader.runs()
        if not runs:
            raise ConfigError(f"{db}: the historian holds no run")
        numbers = sorted({r.run for r in runs})
        if run is None:
            run = numbers[-1]
        elif run not in numbers:
            raise ConfigError(f"--run {run}: no such run in {db} (runs {numbers})")
        t_end = max((r.t_end or 0.0) for r in runs if r.run == run)
        alarms: dict[str, dict[str, Any]] = {}
        state: dict[str, tuple[str, float | None]] = {}  # id -> (state, active since)
        hours: dict[int, int] = {}
        for ev in reader.events(run):
            _, t, _, loop, kind, text = ev[:6]
            if kind != "alarm":
                continue
            try:
                aid, st, prio, msg = parse_alarm_text(str(text))
            except ValueError:
                continue
            t = float(t)
            t_end = max(t_end, t)
            rec = alarms.setdefault(aid, {"loop": loop, "priority": prio, "raised": 0,
                                          "active_s": 0.0, "longest_s": 0.0, "message": msg})
            prev, since = state.get(aid, ("normal", None))
            if st == "unack" and prev in ("normal", "rtn-unack"):
                rec["raised"] += 1
                hours[int(t // 3600)] = hours.get(int(t // 3600), 0) + 1
                since = t
                rec["message"] = msg
            elif since is not None and ((prev, st) in (("unack", "rtn-unack"), ("ack", "normal"))
                                        or st == "shelved"):
                rec["active_s"] += t - since
                rec["longest_s"] = max(rec["longest_s"], t - since)
                since = None
            state[aid] = (st, since)
        for aid, (st, since) in state.items():
            rec = alarms[aid]
            rec["state_at_end"] = st
            if since is not None:  # still active at the end
                rec["active_s"] += t_end - since
                rec["longest_s"] = max(rec["longest_s"], t_end - since)
        span_h = max(t_end / 3600.0, 1e-9)
        return {"db": str(db), "run": run, "t_end_s": t_end, "alarms": alarms,
                "raised": sum(a["raised"] for a in alarms.values()),
                "raised_per_hour": {str(h): n for h, n in sorted(hours.items())},
                "mean_per_hour": sum(a["raised"] for a in alarms.values()) / span_h
                if math.isfinite(span_h) else None}
    finally:
        reader.close()


def markdown_alarms(rep: dict[str, Any]) -> str:
    """The report as two Markdown tables (per alarm; raises per hour)."""
    lines = [f"run {rep['run']} of {rep['db']}: {rep['raised']} alarm(s) raised over "
             f"{rep['t_end_s'] / 3600.0:.2f} h ({rep['mean_per_hour']:.1f} per hour)", "",
             "| alarm | loop | priority | raised | active s | longest s | state at end |",
             "|---|---|---|---|---|---|---|"]
    for aid, a in sorted(rep["alarms"].items(), key=lambda kv: -kv[1]["raised"]):
        lines.append(f"| {aid} | {a['loop']} | {a['priority']} | {a['raised']} | "
                     f"{a['active_s']:.0f} | {a['longest_s']:.0f} | {a['state_at_end']} |")
    lines += ["", "| hour | raised |", "|---|---|"]
    lines += [f"| {h} | {n} |" for h, n in rep["raised_per_hour"].items()]
    return "\n".join(lines)
