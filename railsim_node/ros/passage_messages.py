"""A train passage's messages (railsim_node.passage), as exact wire bytes: what `railsim simulate
--mcap` records (sinks.PassageMcapSink) and what the node publishes and records when it plays a
passage (passage_player.py). One conversion for both, so the two files hold the same bytes.

    msgs = PassageMessages(scenario, config, truth_csv)
    msgs.latched()                              # the scenario and the ground truth, stamp 0
    for block, readings, _ in passage.stream():
        msgs.group(passage.instrument_set, block, readings)   # that group's final stretch
    msgs.end()                                  # /clock at the passage's end

Topics: the instruments' (instrument_messages.py: {prefix}/{name}/..., the latched {prefix}/config,
{prefix}/detector with one DiagnosticStatus per wheel that has passed the site), the latched
scenario YAML, TRUTH_TOPIC (latched std_msgs/String: the ground-truth CSV) and /clock every
CLOCK_PERIOD_S of sim time and at the end. No per-wheel topics (5 per wheel, 1,500 at 300 wheels).
"""

from __future__ import annotations

from operator import itemgetter

from std_msgs.msg import String

from ..recording.cdr import serializer
from ..sim import scenario_to_yaml
from .instrument_messages import InstrumentMessages, instrument_qos, instrument_topics
from .messages import clock_message
from .topics import TopicMap, load_topic_map

TRUTH_TOPIC = "/railsim/train/ground_truth"
TRUTH_ATTACHMENT = "ground_truth.csv"
CLOCK_PERIOD_S = 0.1  # /clock of a passage: every 0.1 s of sim time, as the node's chunks

Wire = tuple[str, bytes, int]  # (topic, exact wire bytes, stamp ns)
_STAMP_KEY = itemgetter(2)


class PassageMessages:
    """The messages of one passage, in the order they are published and recorded."""

    def __init__(self, scenario, config, truth_csv: str, topic_map: TopicMap | None = None):
        tm = topic_map if topic_map is not None else load_topic_map()
        self.frame_id = tm.frame_id
        scenario_spec, clock_spec = tm["scenario"], tm["clock"]
        self.scenario_topic, self.clock_topic = scenario_spec.name, clock_spec.name
        self.scenario_yaml = scenario_to_yaml(scenario)
        self.truth_csv = truth_csv
        self._types = {scenario_spec.name: scenario_spec.type, TRUTH_TOPIC: "std_msgs/msg/String",
                       clock_spec.name: clock_spec.type, **instrument_topics(config)}
        self._qos = {scenario_spec.name: scenario_spec.qos_profile(), TRUTH_TOPIC: scenario_spec.qos_profile(),
                     clock_spec.name: clock_spec.qos_profile(),
                     **{t: q.profile() for t, q in instrument_qos(config).items()}}
        self._serializers = {t: serializer(ty) for t, ty in self._types.items()}
        self._instruments: InstrumentMessages | None = None  # once the passage's InstrumentSet exists
        self._clock_ticks = 0  # /clock sent at k CLOCK_PERIOD_S, k = 1 .. this
        self.last_ns = 0  # the stamp of the passage's newest final sample

    def topic_types(self) -> dict[str, str]:
        return dict(self._types)

    def qos(self) -> dict[str, object]:
        return dict(self._qos)

    def _wire(self, msgs) -> list[Wire]:
        """Message objects serialized to wire bytes; bytes (bulk-encoded streams) kept."""
        return [(t, m if isinstance(m, bytes) else self._serializers[t](m), s) for t, m, s in msgs]

    def latched(self) -> list[Wire]:
        """The scenario and the ground truth, stamp 0: first in the recording."""
        return self._wire([(self.scenario_topic, String(data=self.scenario_yaml), 0),
                           (TRUTH_TOPIC, String(data=self.truth_csv), 0)])

    def group(self, iset, block, readings: dict) -> list[Wire]:
        """One group's newly final stretch: block, a passage.ProbeBlock (its probe_time_s);
        readings, the InstrumentSet `iset`'s output of it. Sorted by stamp (stable: at one stamp
        the instruments before /clock)."""
        if not len(block.probe_time_s):
            return []
        if self._instruments is None:
            self._instruments = InstrumentMessages(iset, self.frame_id, start_s=0.0)
        end_s = float(block.probe_time_s[-1])
        msgs = self._instruments.reading_messages(readings, end_s)
        self.last_ns = int(round(end_s * 1e9))
        while (t_ns := self._tick_ns(self._clock_ticks + 1)) <= self.last_ns:
            msgs.append((self.clock_topic, clock_message(t_ns), t_ns))
            self._clock_ticks += 1
        msgs.sort(key=_STAMP_KEY)
        return self._wire(msgs)

    def end(self) -> list[Wire]:
        """/clock at the passage's end, unless a periodic one fell on it."""
        t_ns = self.last_ns
        if t_ns > self._tick_ns(self._clock_ticks):
            return self._wire([(self.clock_topic, clock_message(t_ns), t_ns)])
        return []

    @staticmethod
    def _tick_ns(k: int) -> int:
        return int(round(k * CLOCK_PERIOD_S * 1e9))
