"""`railsim simulate --mcap FILE`: the recording the node would make, written offline.

The messages are the node's own (`railsim_node.ros.messages.MessageBuilder`, same topic map,
same QoS), serialized with `rclpy.serialization.serialize_message`, so the file holds the bytes a
subscriber of the live node receives. /clock is written once per block at the block's end time
(the node publishes it once per chunk); /diagnostics (wall-clock figures of the live node) is not
written offline.

SIGTERM while recording raises KeyboardInterrupt in the main thread (if no other handler was
installed), so `railsim simulate` closes the file on its normal path: SIGINT and SIGTERM both leave
a complete file."""

from __future__ import annotations

import signal
import threading
from pathlib import Path

from ..sim import Simulation, scenario_to_yaml
from .writer import Recorder

OFFLINE_SKIPPED = ("diagnostic_msgs/msg/DiagnosticArray",)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


class McapSink:
    def __init__(self, path: str | Path, sim: Simulation, *, topic_map=None, builder=None, **recorder_options):
        """builder: a MessageBuilder-like object to record instead of the core's own (e.g. the one
        with the wayside instruments, railsim_node.ros.instrument_messages.build_simulation)."""
        from ..ros.messages import MessageBuilder, clock_message, wire_messages
        from ..ros.topics import load_topic_map

        self.sim = sim
        self._clock_message = clock_message
        self._wire_messages = wire_messages
        self.builder = builder if builder is not None else MessageBuilder(
            sim, topic_map if topic_map is not None else load_topic_map())
        skipped = set(self.builder.topic_of("diagnostics"))  # the node's own: not written offline
        types = {t: ty for t, ty in self.builder.topic_types().items()
                 if not (t in skipped and ty in OFFLINE_SKIPPED)}
        self._clock_topic = next((t for t, ty in types.items() if ty == "rosgraph_msgs/msg/Clock"), None)
        self.recorder = Recorder(path, types, self.builder.qos(), scenario_to_yaml(sim.scenario),
                                 **recorder_options)
        self._old_sigterm = None
        if threading.current_thread() is threading.main_thread() \
                and signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
            self._old_sigterm = signal.signal(signal.SIGTERM, _raise_interrupt)

    @property
    def paths(self) -> list[Path]:
        return self.recorder.paths

    def write(self, block) -> None:
        rec = self.recorder
        for topic, data, stamp in self._wire_messages(self.builder, block):
            rec.write_wire(topic, data, stamp)
        if self._clock_topic is not None and len(block):
            t_ns = int(round(self.sim.time_s * 1e9))
            rec.write(self._clock_topic, self._clock_message(t_ns), t_ns)

    def close(self) -> None:
        try:
            self.recorder.close()
        finally:
            if self._old_sigterm is not None:
                signal.signal(signal.SIGTERM, self._old_sigterm)
                self._old_sigterm = None
