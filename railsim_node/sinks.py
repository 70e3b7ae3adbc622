"""Where sample blocks go besides memory: recordings (MCAP), 3D views (rerun), ROS topics.

A sink is built from the running `Simulation` (for the scenario and the static geometry), then gets
every `SampleBlock` in order, then is closed. It must not hold the simulation's arrays beyond
`write` (they are fresh per block, but a sink that keeps them keeps memory)."""

from __future__ import annotations

from typing import Protocol

from .sim import SampleBlock


class Sink(Protocol):
    def write(self, block: SampleBlock) -> None: ...

    def close(self) -> None: ...
