"""The link supervisor on a fake adapter: bounded calls, stalls, drop policy, backoff, start."""

import asyncio
import time

import pytest

from gluedose.errors import ConfigError
from gluedose.runtime._plantio import Link, PlantIOError, PlantSample, bounded


class FakeIO:
    description = "fake plant"

    def __init__(self):
        self.up = True
        self.read_delay = 0.0
        self.connects = 0
        self.closes = 0

    async def connect(self, timeout):
        self.connects += 1
        if not self.up:
            raise PlantIOError("refused", lost=True)

    async def read(self):
        if not self.up:
            raise PlantIOError("connection reset", lost=True)
        if self.read_delay:
            await asyncio.sleep(self.read_delay)
        return PlantSample(1.5, 1.4, False)

    async def write(self, cv):
        if not self.up:
            raise PlantIOError("connection reset", lost=True)

    async def close(self):
        self.closes += 1


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 30))


async def until(cond, seconds=10.0):
    """Poll ``cond`` every 5 ms for at most ``seconds`` (a bounded wait, not a timing assert)."""
    end = time.monotonic() + seconds
    while not cond() and time.monotonic() < end:
        await asyncio.sleep(0.005)
    return cond()


def test_a_good_read_and_write():
    async def main():
        link = Link(FakeIO(), timeout=0.05)
        await link.start(1.0)
        assert link.connected
        reading, sample = await link.read()
        assert (reading.ok, reading.value, sample.y_true) == (True, 1.5, 1.4)
        assert await link.write(2.0)
        await link.stop()
    run(main())


def test_a_slow_reply_fails_only_that_read_until_drop_after():
    async def main():
        io = FakeIO()
        link = Link(io, timeout=0.01, drop_after=3)
        await link.start(1.0)
        io.read_delay = 5.0  # far beyond any stall allowance
        results = [(await link.read())[0] for _ in range(2)]
        assert [r.error for r in results] == ["timeout", "timeout"]
        assert link.connected  # two timeouts: still connected
        await link.read()
        assert not link.connected  # the third drops the connection
        assert link.loss.startswith("link to fake plant lost: 3 failed calls in a row")
        io.read_delay = 0.0
        assert await until(lambda: link.connected)
        assert link.reconnects == 1
        assert [e.kind for e in link.drain_events()] == ["reconnect"]
        assert link.failed_reads == 3
        await link.stop()
    run(main())


def test_a_reply_that_arrived_while_this_process_stalled_is_taken():
    """The event loop blocked 60 ms (a busy machine); the reply is ready 70 ms after the call:
    a 10 ms timeout must not fail a call that our own stall made late: the time the stall took
    is granted once."""
    async def main():
        async def reply():
            await asyncio.sleep(0.07)
            return "ok"

        async def stall():
            await asyncio.sleep(0.001)
            time.sleep(0.06)

        stalling = asyncio.ensure_future(stall())
        assert await bounded(reply, 0.01) == "ok"
        await stalling
        with pytest.raises(TimeoutError):  # without a stall, a slow plant is a timeout
            await bounded(reply, 0.01)
    run(main())


def test_a_lost_connection_drops_at_once_and_the_backoff_doubles_to_its_cap():
    async def main():
        io = FakeIO()
        delays = []

        async def sleep(d):
            delays.append(d)
            await asyncio.sleep(0.001)

        link = Link(io, timeout=0.05, backoff_min=0.02, backoff_max=0.05, sleep=sleep)
        await link.start(1.0)
        io.up = False
        reading, _ = await link.read()
        assert not reading.ok
        assert not link.connected
        t0 = asyncio.get_running_loop().time()
        reading, _ = await link.read()
        assert reading.error == "not connected"
        assert asyncio.get_running_loop().time() - t0 < 0.05  # no wait for the plant
        assert not await link.write(1.0)
        assert await until(lambda: len(delays) >= 6)
        assert delays[:6] == [0.02, 0.04, 0.05, 0.05, 0.05, 0.05]  # doubling, capped
        io.up = True
        assert await until(lambda: link.connected)
        assert "back after" in link.drain_events()[-1].text
        await link.stop()
    run(main())


def test_start_waits_for_a_plant_that_comes_up_within_the_connect_timeout():
    async def main():
        io = FakeIO()
        io.up = False
        told = []

        async def later():
            await asyncio.sleep(0.3)
            io.up = True

        up = asyncio.ensure_future(later())
        link = Link(io, timeout=0.05)
        await link.start(20.0, waiting=lambda left, err: told.append((left, err)))
        await up
        assert link.connected
        await link.stop()
    run(main())


def test_start_fails_with_one_line_naming_the_plant():
    async def main():
        io = FakeIO()
        io.up = False
        link = Link(io, timeout=0.05)
        told = []
        with pytest.raises(ConfigError, match=r"the plant at fake plant did not answer within "
                           r"1.5 s \(--connect-timeout\): refused"):
            await link.start(1.5, waiting=lambda left, err: told.append(err))
        assert told
        assert told[0] == "refused"
    run(main())


@pytest.mark.parametrize(("lo", "hi"), [(0.0, 0.1), (0.2, 0.1), (0.05, 0.6)])
def test_backoff_must_be_capped_at_half_a_second(lo, hi):
    with pytest.raises(ConfigError, match="backoff"):
        Link(FakeIO(), timeout=0.01, backoff_min=lo, backoff_max=hi)
