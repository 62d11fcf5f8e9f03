"""The in-process twin of a lockstep run: the same values as over the wire, no network."""

from __future__ import annotations

from typing import Any

from gluedose.runtime._plantio import PlantSample


class DirectTwinIO:
    """The embedded twin called directly (``--clock lockstep``): same values, no network."""

    def __init__(self, twin: Any) -> None:
        self.twin = twin
        self.description = f"twin {twin.scenario.name} (in-process, lockstep)"

    async def connect(self, timeout: float) -> None:
        """Nothing to open."""

    async def read(self) -> PlantSample:
        """The twin's flowmeter and true output now."""
        return PlantSample(self.twin.measure(), self.twin.true_output(), self.twin.tripped,
                           self.twin.pump)

    async def write(self, cv: float) -> None:
        """A pump command now."""
        self.twin.command(cv)

    async def close(self) -> None:
        """Nothing to close."""
