"""The fixed-rate scheduler on a fake clock: absolute deadlines, overruns, no catch-up bursts."""

import asyncio

import pytest

from gluedose.runtime import FixedRateScheduler, LockstepClock, RealtimeClock


class FakeClock:
    """Time moves only when the scheduler sleeps or a cycle 'works'."""

    def __init__(self):
        self.t = 100.0
        self.sleeps = []

    def now(self):
        return self.t

    async def sleep_until(self, deadline):
        self.sleeps.append(deadline)
        self.t = max(self.t, deadline)


def run(sched, work, cycles):
    seen = []

    async def cycle(tm):
        seen.append(tm)
        sched.clock.t += work(tm.k)

    asyncio.run(sched.run(cycle, cycles=cycles))
    return seen


def test_deadlines_are_absolute_and_do_not_drift():
    s = FixedRateScheduler(0.01, FakeClock())
    seen = run(s, lambda k: 0.003, 100)
    assert [tm.deadline for tm in seen] == pytest.approx([100.0 + 0.01 * k for k in range(100)])
    assert s.stats.overruns == 0
    assert max(tm.late for tm in seen) == 0.0


def test_late_by_less_than_a_period_keeps_the_schedule_without_a_burst():
    s = FixedRateScheduler(0.01, FakeClock())
    seen = run(s, lambda k: 0.015 if k == 3 else 0.001, 8)  # cycle 3 runs 1.5 periods
    assert seen[4].late == pytest.approx(0.005)  # started late, but within one period
    assert not seen[4].overrun
    assert seen[5].deadline == pytest.approx(100.05)  # the absolute schedule continues
    assert seen[5].late == 0.0  # and cycle 5 is not started early to catch up


def test_an_overrun_skips_the_missed_periods_and_each_gets_its_row():
    s = FixedRateScheduler(0.01, FakeClock())
    skipped = []

    async def skip(k):
        skipped.append(k)

    seen = []

    async def cycle(tm):
        seen.append(tm)
        s.clock.t += 0.035 if tm.k == 2 else 0.001

    asyncio.run(s.run(cycle, skip=skip, cycles=8))
    # cycle 2 ran 3.5 periods: the deadlines of 3 and 4 passed, cycle 5 starts 0.5 late
    assert [tm.k for tm in seen] == [0, 1, 2, 5, 6, 7]
    assert skipped == [3, 4]
    assert s.stats.overruns == 1
    assert s.stats.skipped == 2
    assert s.periods == 8
    assert seen[3].overrun
    assert seen[3].late == pytest.approx(0.005)
    assert seen[3].deadline == pytest.approx(100.05)  # the schedule is never re-anchored
    assert seen[4].deadline == pytest.approx(100.06)
    assert not seen[4].overrun


def test_k_stays_within_one_period_of_the_clock_on_a_busy_machine():
    import random

    rng = random.Random(3)
    s = FixedRateScheduler(0.01, FakeClock())

    async def skip(k):
        pass

    async def cycle(tm):
        # a machine that stalls now and then for up to 8 periods
        s.clock.t += 0.08 * rng.random() if rng.random() < 0.05 else 0.002
        assert abs(s.clock.t - (100.0 + (tm.k + 1) * 0.01)) < 0.09

    asyncio.run(s.run(cycle, skip=skip, cycles=5000))
    assert s.periods == 5000
    end = 100.0 + 5000 * 0.01
    assert abs(s.clock.t - end) < 0.09  # the run ends with the wall clock, not later
    assert s.stats.overruns > 0


def test_overrun_warnings_are_aggregated(caplog):
    s = FixedRateScheduler(0.01, FakeClock())

    async def cycle(tm):
        s.clock.t += 0.025 if tm.k % 10 == 0 else 0.001

    async def skip(k):
        pass

    with caplog.at_level("WARNING"):
        asyncio.run(s.run(cycle, skip=skip, cycles=6000))  # 60 s, an overrun a tenth
    lines = [r.getMessage() for r in caplog.records if "overrun" in r.getMessage()]
    assert s.stats.overruns > 100
    assert 5 <= len(lines) <= 8  # the first, then at most one per 10 s
    assert "worst lateness" in lines[-1]


def test_the_lateness_sketch_is_within_its_accuracy():
    import numpy as np

    from gluedose.runtime import QuantileSketch

    rng = np.random.default_rng(0)
    x = rng.lognormal(-7, 1, 200_000)
    q = QuantileSketch(0.01)
    for v in x:
        q.add(float(v))
    for p in (0.5, 0.99):
        assert q.quantile(p) == pytest.approx(np.quantile(x, p, method="lower"), rel=0.011)
    assert q.max == x.max()
    assert len(q._buckets) < 1500


def test_stop_event_ends_the_run():
    clock = FakeClock()
    s = FixedRateScheduler(0.01, clock)
    stop = asyncio.Event()

    async def main():
        async def cycle(tm):
            if tm.k == 4:
                stop.set()
        await s.run(cycle, stop=stop)

    asyncio.run(main())
    assert s.stats.cycles == 5


def test_realtime_clock_sleeps_then_waits_precisely_for_the_rest():
    t = [0.0]
    precise = []

    def mono():
        return t[0]

    def precise_sleep(dt):
        precise.append(dt)
        t[0] += dt

    clock = RealtimeClock(spin_margin=0.0015, monotonic=mono, precise_sleep=precise_sleep)

    async def main():
        # asyncio.sleep really sleeps; the fake time does not move, so the precise part
        # is the whole remainder: check it is called with deadline - now
        await clock.sleep_until(0.001)

    asyncio.run(main())
    assert precise == pytest.approx([0.001])


def test_lockstep_clock_advances_the_plant_to_each_deadline():
    times = []
    clock = LockstepClock(times.append)
    s = FixedRateScheduler(0.5, clock)

    async def cycle(tm):
        pass

    asyncio.run(s.run(cycle, cycles=4))
    assert times == [0.5, 1.0, 1.5]  # the deadline 0 needs no advance
    assert (s.stats.lateness.count, s.stats.lateness.max) == (4, 0.0)
