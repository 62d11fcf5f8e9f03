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


def test_overrun_is_counted_flagged_and_re_anchors():
    s = FixedRateScheduler(0.01, FakeClock())
    seen = run(s, lambda k: 0.035 if k == 2 else 0.001, 6)
    assert [tm.k for tm in seen] == list(range(6))  # k without a gap
    assert seen[3].overrun
    assert s.stats.overruns == 1
    assert seen[3].late == pytest.approx(0.025)
    assert seen[4].deadline == pytest.approx(seen[3].start + 0.01)  # re-anchored
    assert not seen[4].overrun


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
    assert s.stats.lateness == [0.0] * 4
