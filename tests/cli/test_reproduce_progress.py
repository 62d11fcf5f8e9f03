"""The per-stage progress of ``gluedose reproduce``: stage, elapsed time, time left."""

import io

from gluedose.cli._reproduce import FIGURES, StageProgress
from gluedose.experiments.reproduce import FIGURES_ESTIMATE


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _progress(jobs):
    clock, out = Clock(), io.StringIO()
    p = StageProgress(out, heartbeat=30.0, clock=clock)
    p.plan([("fig4", "Fig. 4", 10.0), ("competitors", "competitors", 300.0),
            ("real_actuator", "a real pump", 200.0), ("line", "the line", 60.0)], jobs)
    return p, clock, out


def test_time_left_shares_the_long_sections_over_the_workers():
    p, clock, out = _progress(jobs=2)
    # fig4 then the figures in this process; 300 | 200 + 60 on the two workers
    assert p.left() == 300.0 + FIGURES_ESTIMATE
    p.start("competitors")
    p.start("real_actuator")
    p.start("fig4")
    clock.t += 10.0
    p.done("fig4")  # as estimated: the pace stays 1
    assert p.left() == 290.0 + FIGURES_ESTIMATE
    clock.t += 190.0
    p.done("real_actuator")  # 200 s, as estimated
    p.start("line")
    assert p.left() == 100.0 + FIGURES_ESTIMATE  # competitors: 100 s to go; the line 60
    lines = out.getvalue().splitlines()
    assert lines[0] == "reproduce 0:00 elapsed, ~5:12 left | competitors (est. 5:00)"
    assert "done in 200.0 s: a real pump" in lines[4]
    assert lines[4].startswith("reproduce 3:20 elapsed")


def test_in_order_the_stages_add_up_and_a_slow_machine_scales_them():
    p, clock, _ = _progress(jobs=0)
    assert p.left() == 10.0 + 300.0 + 200.0 + 60.0 + FIGURES_ESTIMATE
    p.start("fig4")
    clock.t += 20.0
    p.done("fig4")  # twice as long as estimated: the rest is scaled by 2
    assert p.left() == 2.0 * (300.0 + 200.0 + 60.0 + FIGURES_ESTIMATE)
    p.start(FIGURES)
    assert FIGURES in p.started


def test_a_heartbeat_names_what_runs_and_only_after_a_quiet_while():
    p, clock, out = _progress(jobs=2)
    p.start("competitors")
    n = len(out.getvalue().splitlines())
    clock.t += 10.0
    p.tick()
    assert len(out.getvalue().splitlines()) == n
    clock.t += 25.0
    p.tick()
    assert out.getvalue().splitlines()[-1].endswith("running: competitors")
