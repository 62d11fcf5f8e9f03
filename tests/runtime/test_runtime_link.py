"""The link supervisor on a fake adapter: bounded calls, drop policy, backoff, events."""

import asyncio

import pytest

from gluedose.errors import ConfigError
from gluedose.runtime._plantio import Link, PlantIOError, PlantSample


class FakeIO:
    description = "fake plant"

    def __init__(self):
        self.up = True
        self.read_delay = 0.0
        self.connects = 0
        self.closes = 0
        self.fail_reads_lost = False

    async def connect(self, timeout):
        self.connects += 1
        if not self.up:
            raise PlantIOError("refused", lost=True)

    async def read(self):
        if not self.up or self.fail_reads_lost:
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
    return asyncio.run(asyncio.wait_for(coro, 10))


def test_a_good_read_and_write():
    async def main():
        io = FakeIO()
        link = Link(io, timeout=0.05)
        assert await link.start(1.0)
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
        io.read_delay = 0.05
        results = []
        for _ in range(2):
            results.append((await link.read())[0])
        assert [r.error for r in results] == ["timeout", "timeout"]
        assert link.connected  # two timeouts: still connected
        await link.read()
        assert not link.connected  # the third drops the connection
        io.read_delay = 0.0
        for _ in range(100):  # bounded: the supervisor reconnects within its backoff
            if link.connected:
                break
            await asyncio.sleep(0.01)
        assert link.connected
        assert link.reconnects == 1
        kinds = [e.kind for e in link.drain_events()]
        assert kinds == ["alarm", "reconnect"]
        await link.stop()
    run(main())


def test_a_lost_connection_drops_at_once_and_calls_fail_fast_meanwhile():
    async def main():
        io = FakeIO()
        link = Link(io, timeout=0.05, backoff_min=0.02, backoff_max=0.05)
        await link.start(1.0)
        io.up = False
        reading, _ = await link.read()
        assert not reading.ok
        assert not link.connected
        t0 = asyncio.get_running_loop().time()
        reading, _ = await link.read()
        assert reading.error == "not connected"
        assert asyncio.get_running_loop().time() - t0 < 0.005  # no wait at all
        assert not await link.write(1.0)
        await asyncio.sleep(0.3)
        attempts = io.connects
        assert 4 <= attempts <= 12  # backoff 0.02, 0.04, 0.05, 0.05, ... capped
        io.up = True
        for _ in range(100):
            if link.connected:
                break
            await asyncio.sleep(0.01)
        assert link.connected
        assert "back after" in link.drain_events()[-1].text
        await link.stop()
    run(main())


def test_first_connect_failure_leaves_the_supervisor_retrying():
    async def main():
        io = FakeIO()
        io.up = False
        link = Link(io, timeout=0.05, backoff_min=0.01, backoff_max=0.02)
        assert not await link.start(1.0)
        io.up = True
        for _ in range(100):
            if link.connected:
                break
            await asyncio.sleep(0.01)
        assert link.connected
        assert link.reconnects == 1
        await link.stop()
    run(main())


@pytest.mark.parametrize(("lo", "hi"), [(0.0, 0.1), (0.2, 0.1), (0.05, 0.6)])
def test_backoff_must_be_capped_at_half_a_second(lo, hi):
    with pytest.raises(ConfigError, match="backoff"):
        Link(FakeIO(), timeout=0.01, backoff_min=lo, backoff_max=hi)
