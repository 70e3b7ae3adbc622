"""A recording with wayside instruments (a train's passage, or any run with `--instruments`) read
back for its report and its view: the site (from `{prefix}/config`), the detector's result per
wheel (`{prefix}/detector`), the truth per wheel and every instrument's signal as a min/max
envelope (`envelope.py`).

It reads only what both ways of writing a passage put in the file: the instrument topics, their
config and detector, and the scenario (`/railsim/scenario` or the `railsim` metadata record).
The truth is the `/railsim/train/ground_truth` CSV when the file has it, else the scenario's
train as `sim.resolved_train.resolved_wheels` resolves it (the same table). Per-wheel core topics
and track snapshots are not needed. Wheel positions are the core's kinematics:
x = vehicle.start_position_m + offset_m + speed t.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .envelope import Envelope
from .mcap_columns import Column, iter_columns, message_class
from .recording_data import RAIL_PROFILE, SCENARIO, RecordingDataError, open_mcap, scenario_yaml

DETECTOR_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
GROUND_TRUTH = "/railsim/train/ground_truth"
# The signal drawn per instrument kind (SI: N, m/s^2): topic suffix, float64 field.
SIGNAL = {"shear_bridge": ("load", "wrench.force.z"),
          "rail_accelerometer": ("imu", "linear_acceleration.z"),
          "sleeper_accelerometer": ("imu", "linear_acceleration.z"),
          "load_cell": ("force", "wrench.force.z")}
NS = 1e-9
_WHEEL_FORCE = re.compile(r"^/railsim/wheel_\d+/contact_force$")


@dataclass(frozen=True)
class Instrument:
    name: str
    kind: str
    x_m: float  # world x: a bridge's crib middle, an accelerometer's or a sleeper's position
    gauge_x_m: tuple[float, ...]  # a shear bridge's two gauges (else empty)
    topic: str  # the topic of its drawn signal


@dataclass(frozen=True)
class DetectedWheel:
    """One wheel's DiagnosticStatus of the detector topic (NaN: not measured)."""

    wheel: int
    peak_load_n: float
    peak_time_s: float
    static_load_n: float
    dynamic_ratio: float
    alarm_level_n: float
    alarm_index: int
    peak_bridge: str


@dataclass(frozen=True)
class TruthWheel:
    wheel: int
    wagon: int
    offset_m: float  # x relative to the leading wheel (<= 0)
    static_load_n: float
    flat_lengths_m: tuple[float, ...]  # empty: a round wheel


@dataclass
class PassageData:
    scenario: object  # railsim_node.sim.Scenario
    instruments: tuple[Instrument, ...]
    alarm_levels_n: tuple[float, ...]
    detector: dict[int, DetectedWheel]  # by wheel; wheels the detector never reported are absent
    truth: tuple[TruthWheel, ...]
    truth_source: str  # "ground_truth" (the file's CSV) or "scenario"
    signals: dict[str, Envelope]  # by instrument name
    span_s: tuple[float, float]  # first and last message time of the file

    @property
    def speed_m_s(self) -> float:
        return float(self.scenario.vehicle.speed_m_s)

    def wheel_x_m(self, wheel: int, time_s) -> np.ndarray:
        """World x of a wheel's centre at time_s (the core moves every wheel at the vehicle's speed)."""
        start = self.scenario.vehicle.start_position_m + self.truth[wheel].offset_m
        return start + self.speed_m_s * np.asarray(time_s, float)

    def site_extent_m(self) -> tuple[float, float]:
        xs = [x for i in self.instruments for x in (i.x_m, *i.gauge_x_m)]
        return min(xs), max(xs)


def _float(text: str) -> float:
    return float(text) if text not in ("", "None", "nan") else math.nan


def instrument_prefix(summary) -> str | None:
    """The instruments' topic prefix: the DiagnosticArray channel `{prefix}/detector` beside a
    `{prefix}/config` channel, or None (a recording without instruments)."""
    topics = {c.topic: summary.schemas[c.schema_id].name if c.schema_id else "" for c in summary.channels.values()}
    for topic, type_name in sorted(topics.items()):
        prefix, _, last = topic.rpartition("/")
        if last == "detector" and type_name == DETECTOR_TYPE and f"{prefix}/config" in topics:
            return prefix
    return None


def _instruments(config: dict) -> tuple[Instrument, ...]:
    out = []
    for item in config.get("instruments", []):
        kind = item["kind"]
        suffix = SIGNAL[kind][0]
        topic = next(t for t in item["topics"] if t.rpartition("/")[2] == suffix)
        gauges = tuple(float(x) for x in item.get("gauge_x_m", ()))
        x = 0.5 * (gauges[0] + gauges[1]) if gauges else float(item["x_m"])
        out.append(Instrument(item["name"], kind, x, gauges, topic))
    return tuple(out)


def _detected(msg) -> list[DetectedWheel]:
    out = []
    for status in msg.status:
        v = {kv.key: kv.value for kv in status.values}
        if "wheel" not in v:
            continue
        out.append(DetectedWheel(wheel=int(v["wheel"]), peak_load_n=_float(v.get("peak_load_n", "")),
                                 peak_time_s=_float(v.get("peak_time_s", "")),
                                 static_load_n=_float(v.get("static_load_n", "")),
                                 dynamic_ratio=_float(v.get("dynamic_ratio", "")),
                                 alarm_level_n=_float(v.get("alarm_level_n") or "0"),
                                 alarm_index=int(v.get("alarm_index") or 0), peak_bridge=v.get("peak_bridge", "")))
    return out


def truth_from_csv(text: str) -> tuple[TruthWheel, ...]:
    """The ground-truth CSV (columns wheel, wagon, offset_m, static_load_n, flat<k>_length_m)."""
    rows = list(csv.DictReader(io.StringIO(text)))
    if not rows or not {"wheel", "wagon", "offset_m", "static_load_n"} <= set(rows[0]):
        raise ValueError("not the ground-truth table (wheel, wagon, offset_m, static_load_n, flat<k>_length_m)")
    flat_cols = sorted((c for c in rows[0] if c.startswith("flat") and c.endswith("_length_m")),
                       key=lambda c: int(c[4:-len("_length_m")]))
    out = [TruthWheel(int(r["wheel"]), int(r["wagon"]), float(r["offset_m"]), float(r["static_load_n"]),
                      tuple(float(r[c]) for c in flat_cols if r[c] not in ("", None)))
           for r in rows]
    if [w.wheel for w in out] != list(range(len(out))):
        raise ValueError("the ground-truth table does not list the wheels 0, 1, ... in order")
    return tuple(out)


def truth_from_scenario(scenario) -> tuple[TruthWheel, ...]:
    from ..sim.resolved_train import resolved_wheels

    return tuple(TruthWheel(w.index, w.wagon, w.offset_m, w.static_load_n, tuple(f.length_m for f in w.flats))
                 for w in resolved_wheels(scenario))


@dataclass(frozen=True)
class Contents:
    """What a recording holds, from its summary: what its report and its view can draw."""

    wheel_series: bool  # /railsim/wheel_N/contact_force samples (the paper-style report)
    track_snapshots: bool  # /railsim/track/rail_profile messages (the deforming track's view)
    instruments: bool  # a detector and its config (the passage report and view)


def recording_contents(path: str | Path) -> Contents:
    path = Path(path)
    if not path.is_file():
        raise RecordingDataError(f"{path}: no such file")
    with path.open("rb") as fh:
        summary = open_mcap(fh, path)[1]
    counts = summary.statistics.channel_message_counts if summary.statistics else None

    def holds(match) -> bool:
        return any(match(c.topic) and (counts is None or counts.get(cid, 0) > 0)
                   for cid, c in summary.channels.items())

    return Contents(wheel_series=holds(lambda t: _WHEEL_FORCE.match(t) is not None),
                    track_snapshots=holds(lambda t: t == RAIL_PROFILE),
                    instruments=instrument_prefix(summary) is not None)


def load_passage(path: str | Path, *, bin_s: float | None = None, n_bins: int | None = None) -> PassageData:
    """Read the instruments of a recording; their signals binned by bin_s, or into n_bins over
    the file's time span (one of the two)."""
    import yaml
    from rclpy.serialization import deserialize_message

    from ..sim import scenario_from_data

    path = Path(path)
    if not path.is_file():
        raise RecordingDataError(f"{path}: no such file")
    with path.open("rb") as fh:
        reader, summary = open_mcap(fh, path)
        prefix = instrument_prefix(summary)
        if prefix is None:
            raise RecordingDataError(f"{path}: no wayside instruments (a detector topic beside its config topic)")

        def decode(channel, message):
            return deserialize_message(message.data, message_class(summary.schemas[channel.schema_id].name))

        text = scenario_yaml(reader, decode)
        if text is None:
            raise RecordingDataError(f"{path}: holds no scenario (topic {SCENARIO} or metadata 'railsim')")
        scenario = scenario_from_data(yaml.safe_load(text))
        config, detector, truth_text = None, {}, None
        for _, channel, message in reader.iter_messages(topics=[f"{prefix}/config", f"{prefix}/detector",
                                                                GROUND_TRUTH], log_time_order=True):
            msg = decode(channel, message)
            if channel.topic == f"{prefix}/config":
                config = yaml.safe_load(msg.data)
            elif channel.topic == GROUND_TRUTH:
                truth_text = msg.data
            else:
                detector.update({d.wheel: d for d in _detected(msg)})
        if config is None:
            raise RecordingDataError(f"{path}: no message on {prefix}/config (the instruments' positions)")
        instruments = _instruments(config)
        stats = summary.statistics
        span = (stats.message_start_time * NS, stats.message_end_time * NS) if stats else (0.0, 0.0)
        signals = {i.name: Envelope.spanning(*span, bin_s=bin_s, n_bins=n_bins) for i in instruments}
        by_topic = {i.topic: i.name for i in instruments}
        columns = [Column(i.topic, (SIGNAL[i.kind][1],)) for i in instruments]
        for topic, stamps_ns, values in iter_columns(fh, reader, summary, columns):
            signals[by_topic[topic]].add(stamps_ns * NS, values[:, 0])
    truth, source = _truth(truth_text, scenario, path)
    return PassageData(scenario, instruments, tuple(float(a) for a in config.get("alarm_levels_n", ())), detector,
                       truth, source, signals, span)


def _truth(text: str | None, scenario, path: Path) -> tuple[tuple[TruthWheel, ...], str]:
    if text is not None:
        try:
            return truth_from_csv(text), "ground_truth"
        except (ValueError, KeyError) as exc:
            raise RecordingDataError(f"{path}: {GROUND_TRUTH}: {exc}") from None
    return truth_from_scenario(scenario), "scenario"
