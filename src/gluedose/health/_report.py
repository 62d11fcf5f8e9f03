"""Reading the pump's health back from a historian: the ``health`` events and alarms.

The runtime writes a ``health`` event every ``[health].report`` seconds
(:attr:`~gluedose.health.HealthEstimate.text`) and the health alarms as ``alarm`` events whose
text begins with ``health:``. :func:`health_history` parses both; :func:`trend_table` groups
the estimates into time buckets for ``gluedose health DB``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from gluedose.health._estimator import HealthEstimate

_NUM = r"([-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|inf|nan))"
_TEXT = re.compile(
    rf"gain={_NUM} ±{_NUM} rel={_NUM}% lag={_NUM} ±{_NUM} s dead_time={_NUM} ±{_NUM} s "
    rf"fit={_NUM}(?P<kept> model=design-lag)?(?P<invalid> \(not yet valid\))?$")


def parse_health_text(text: str, t: float) -> HealthEstimate | None:
    """The estimate a ``health`` event's text holds (None: not one)."""
    m = _TEXT.match(text.strip())
    if m is None:
        return None
    v = [float(x) for x in m.groups()[:8]]
    return HealthEstimate(t=t, gain=v[0], gain_ci=v[1], gain_rel=v[2] / 100.0, lag=v[3],
                          lag_ci=v[4], dead_time=v[5], dead_time_ci=v[6], fit=v[7],
                          valid=m.group("invalid") is None, lag_kept=m.group("kept") is not None)


@dataclass(frozen=True, slots=True)
class HealthAlarm:
    """One state change of a health alarm (``alarm`` event whose text begins ``health:``)."""

    t: float
    parameter: str
    state: str
    text: str


@dataclass(frozen=True, slots=True)
class HealthHistory:
    """The health estimates and alarms of one run and loop."""

    run: int
    loop: str
    estimates: tuple[HealthEstimate, ...]
    alarms: tuple[HealthAlarm, ...]

    def raised(self, parameter: str) -> list[float]:
        """Times [s] the alarm of ``parameter`` was raised (became ``unack``)."""
        return [a.t for a in self.alarms if a.parameter == parameter and a.state == "unack"]


def health_history(reader: Any, run: int, loop: str, t_from: float | None = None,
                   t_to: float | None = None) -> HealthHistory:
    """Parse the ``health`` and ``health:`` alarm events of ``run``/``loop``."""
    est: list[HealthEstimate] = []
    alarms: list[HealthAlarm] = []
    for _run, t, _wall, ev_loop, kind, text in reader.events(run, loop, t_from, t_to):
        if ev_loop != loop:
            continue
        if kind == "health":
            e = parse_health_text(str(text), float(t))
            if e is not None:
                est.append(e)
        elif kind == "alarm" and str(text).startswith("health:"):
            head = str(text).split(" ", 2)
            alarms.append(HealthAlarm(float(t), head[0].removeprefix("health:"),
                                      head[1] if len(head) > 1 else "", str(text)))
    return HealthHistory(run, loop, tuple(est), tuple(alarms))


def _fmt(v: float, digits: int = 4) -> str:
    return "—" if not math.isfinite(v) else f"{v:.{digits}g}"


def trend_table(h: HealthHistory, bucket: float) -> str:
    """Time buckets of the estimates (means of the valid ones) and the latest with its CI."""
    lines = [["from t [s]", "to t [s]", "n", "gain", "gain Δ %", "lag [s]", "dead time [s]",
              "alarms raised"]]
    valid = [e for e in h.estimates if e.valid]
    if valid:
        t0 = math.floor(valid[0].t / bucket) * bucket
        t_end = valid[-1].t
        b = t0
        while b <= t_end:
            inb = [e for e in valid if b <= e.t < b + bucket]
            raised = [a.parameter for a in h.alarms if a.state == "unack" and
                      b <= a.t < b + bucket]
            if inb:
                n = len(inb)
                lines.append([f"{b:g}", f"{b + bucket:g}", str(n),
                              _fmt(sum(e.gain for e in inb) / n),
                              f"{100 * sum(e.gain_rel for e in inb) / n:+.2f}",
                              _fmt(sum(e.lag for e in inb) / n),
                              _fmt(sum(e.dead_time for e in inb) / n),
                              ", ".join(raised) or "—"])
            b += bucket
    width = [max(len(x[i]) for x in lines) for i in range(len(lines[0]))]
    out = ["  ".join(x.ljust(w) for x, w in zip(line, width, strict=True)).rstrip()
           for line in lines]
    out.insert(1, "  ".join("-" * w for w in width))
    if not valid:
        out.append("(no valid estimate yet: the window has not filled, or no health events)")
    last = h.estimates[-1] if h.estimates else None
    if last is not None:
        out.append("")
        out.append(f"latest (t = {last.t:g} s{'' if last.valid else ', not yet valid'}): "
                   f"gain {_fmt(last.gain)} ± {_fmt(last.gain_ci, 2)} "
                   f"({100 * last.gain_rel:+.2f} % of the design's), "
                   f"lag {_fmt(last.lag)} ± {_fmt(last.lag_ci, 2)} s, "
                   f"dead time {_fmt(last.dead_time)} ± {_fmt(last.dead_time_ci, 2)} s, "
                   f"fit {last.fit:.3f}")
    active = {}
    for a in h.alarms:
        active[a.parameter] = a
    now = [a.text for a in active.values() if a.state in ("unack", "ack", "rtn-unack")]
    out.append(f"health alarms raised: {sum(1 for a in h.alarms if a.state == 'unack')}"
               + (f"; standing: {'; '.join(now)}" if now else ""))
    return "\n".join(out)
