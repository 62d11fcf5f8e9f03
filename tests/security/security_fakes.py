"""A fake runtime core for the gateway and server tests: views, inbox and audit in memory."""

import threading
from dataclasses import replace

from gluedose.blocks import AlarmView
from gluedose.runtime._access import LoopView

LIMITS = {"sp_min": 0.0, "sp_max": 120.0, "u_min": 0.0, "u_max": 100.0}


def flow_view(**kw):
    base = LoopView(name="flow", k=10, t=5.0, sp=50.0, pv=49.5, pv_raw=49.5, cv=30.0,
                    cv_applied=30.0, mode="auto", status=0, latched=0, manual_value=30.0,
                    kind="pi-simc", pv_unit="kg/h", cv_unit="%", limits=dict(LIMITS),
                    tuning={"kc": 1.5, "ti": 20.0}, signals={})
    return replace(base, **kw)


def alarm(aid="io_read", state="unack"):
    return AlarmView(id=aid, state=state, priority="high", message="read failed", active=True,
                     since=4.0, raised_count=1, shelved_until=None, shelve_reason="")


class FakeCore:
    """GatewayCore in memory; ``apply`` plays the block's part for setpoint/mode/manual."""

    def __init__(self, views=None, alarms=None):
        self.views = {v.name: v for v in (views or [flow_view()])}
        self.alarms = list(alarms if alarms is not None else [("flow", alarm())])
        self.posted = []
        self.rows = []
        self.fail_audit = False
        self._lock = threading.Lock()

    def loop_names(self):
        return tuple(self.views)

    def loop_view(self, name):
        with self._lock:
            return self.views[name]

    def alarm_views(self):
        return list(self.alarms)

    def post(self, area, cmd):
        with self._lock:
            self.posted.append((area, cmd))

    def audit(self, user, role, client, target, old, new, result):
        if self.fail_audit:
            raise OSError("disk full")
        with self._lock:
            self.rows.append({"user": user, "role": role, "client": client, "target": target,
                              "old": old, "new": new, "result": result})

    def apply(self):
        """What the block does with the posted commands at its next period (the fields the
        fake knows: setpoint, mode, manual value)."""
        with self._lock:
            for area, cmd in self.posted:
                v = self.views[area]
                self.views[area] = replace(
                    v, k=v.k + 1,
                    sp=cmd.setpoint if cmd.setpoint is not None else v.sp,
                    mode=cmd.mode if cmd.mode is not None else v.mode,
                    manual_value=cmd.manual_value if cmd.manual_value is not None
                    else v.manual_value)
            self.posted.clear()
