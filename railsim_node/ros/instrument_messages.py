"""Wayside instrument readings -> ROS 2 messages (issue 5), beside MessageBuilder.

    sim, builder = build_simulation(scenario, topic_map, "msgs_config/instruments.yaml")
    builder.messages(block)        # the core's topics and the instruments', sorted by stamp

Topics (prefix from msgs_config/instruments.yaml, default /railsim/instruments), standard types
only, SI units, forces and accelerations up positive like every other railsim topic:
- {prefix}/{name}/load   geometry_msgs/WrenchStamped, shear bridge: wrench.force.z = calibrated
  load, N (the upward force of the rail on the wheels between the gauges = the wheel load)
- {prefix}/{name}/strain geometry_msgs/Vector3Stamped, shear bridge: vector.x / vector.y = shear
  strain of the left / right gauge, m/m (gamma = V Q / (I t G)); vector.z = x - y
- {prefix}/{name}/imu    sensor_msgs/Imu, accelerometers: linear_acceleration.z, m/s^2 up, gravity
  not included; covariances [0] = -1 where not provided
- {prefix}/{name}/force  geometry_msgs/WrenchStamped, pad load cell: wrench.force.z = force of the
  pad on the rail, N (compression positive)
- {prefix}/config        std_msgs/String (latched): YAML of every instrument: kind, position, rate,
  filter, noise, channels with their units and topics; the calibration; the alarm levels
- {prefix}/detector      diagnostic_msgs/DiagnosticArray, one DiagnosticStatus per wheel once it
  has passed the site: level OK / WARN (first alarm level reached) / ERROR (a higher one),
  values peak_load_n, peak_time_s, static_load_n, mean_load_n, dynamic_ratio, alarm_level_n, ...
Stamps: the instrument's own sample times (sim time).
"""

from __future__ import annotations

from operator import itemgetter

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from sensor_msgs.msg import Imu
from std_msgs.msg import String

from ..instruments import InstrumentSet, load_instruments, simulation_for
from ..instruments.config import InstrumentConfig
from ..instruments.instrument_set import gauge_positions_m
from ..recording.cdr import TemplateEncoder
from ..sim import Scenario, Simulation
from .messages import NS, MessageBuilder, stamp_ns, time_msg
from .topics import QoS, TopicMap

_STAMP_KEY = itemgetter(2)
_LATCHED = QoS(reliability="reliable", durability="transient_local", history="keep_last", depth=1)
_SUFFIX = {"shear_bridge": ("load", "strain"), "rail_accelerometer": ("imu",),
           "sleeper_accelerometer": ("imu",), "load_cell": ("force",)}


def instrument_topics(config: InstrumentConfig) -> dict[str, str]:
    """topic -> type of every instrument topic."""
    p = config.topics.prefix
    out = {f"{p}/config": "std_msgs/msg/String", f"{p}/detector": "diagnostic_msgs/msg/DiagnosticArray"}
    for spec in config.instruments:
        for suffix in _SUFFIX[spec.kind]:
            out[f"{p}/{spec.name}/{suffix}"] = {"load": "geometry_msgs/msg/WrenchStamped",
                                                "strain": "geometry_msgs/msg/Vector3Stamped",
                                                "imu": "sensor_msgs/msg/Imu",
                                                "force": "geometry_msgs/msg/WrenchStamped"}[suffix]
    return out


def instrument_qos(config: InstrumentConfig) -> dict[str, QoS]:
    """topic -> QoS of every instrument topic: the config latched, the rest as the file says."""
    data_qos = QoS(**(config.topics.qos or {}))
    latched = f"{config.topics.prefix}/config"
    return {t: (_LATCHED if t == latched else data_qos) for t in instrument_topics(config)}


def config_yaml(iset: InstrumentSet) -> str:
    cfg, spacing = iset.config, iset.sim.scenario.track.sleeper_spacing_m
    items = []
    for spec in cfg.instruments:
        item = {"name": spec.name, "kind": spec.kind, "rate_hz": spec.rate_hz,
                "filter": None if spec.filter is None else {"type": "butterworth_lowpass", "order": spec.filter.order,
                                                            "cutoff_hz": spec.filter.cutoff_ratio * spec.rate_hz},
                "noise_std": spec.noise_std, "noise_unit": spec.noise_unit, "seed": spec.seed,
                "channels": [{"name": c, "unit": u} for c, u in zip(spec.channels, spec.units)],
                "topics": [f"{cfg.topics.prefix}/{spec.name}/{s}" for s in _SUFFIX[spec.kind]]}
        if spec.kind == "shear_bridge":
            left, right = gauge_positions_m(spec, spacing)
            item.update(crib=spec.crib, gauge_x_m=[left, right])
        elif spec.kind == "rail_accelerometer":
            item["x_m"] = spec.x_m
        else:
            item.update(sleeper=spec.sleeper, x_m=spec.sleeper * spacing)
        items.append(item)
    return yaml.safe_dump({"calibration_n_per_strain": iset.calibration_n_per_strain,
                           "probe_rate_hz": iset.probe_rate_hz,
                           "alarm_levels_n": list(cfg.detector.alarm_levels_n),
                           "edge_margin_m": cfg.detector.edge_margin_m, "instruments": items}, sort_keys=False)


def _framed(cls, frame_id: str):
    m = cls()
    m.header.frame_id = frame_id
    return m


def _imu_template(frame_id: str) -> Imu:
    m = _framed(Imu, frame_id)
    m.orientation_covariance[0] = -1.0  # not provided (REP 145): only linear_acceleration.z
    m.angular_velocity_covariance[0] = -1.0
    return m


class InstrumentMessages:
    """The instrument topics of one InstrumentSet; same interface as MessageBuilder."""

    def __init__(self, iset: InstrumentSet, frame_id: str = "world", start_s: float | None = None):
        """start_s: the config message's stamp; None: the simulation's time, after resetting the
        set (a train passage's set, already running on its summed probes, is neither reset nor
        asked for a time)."""
        self.iset = iset
        self.frame_id = frame_id
        cfg = iset.config
        self._types = instrument_topics(cfg)
        prefix = cfg.topics.prefix
        self._config_topic, self._detector_topic = f"{prefix}/config", f"{prefix}/detector"
        self._qos = instrument_qos(cfg)
        self._config_text = config_yaml(iset)
        self._wrench = TemplateEncoder("geometry_msgs/msg/WrenchStamped", _framed(WrenchStamped, frame_id),
                                  ("wrench.force.z",))
        self._vector = TemplateEncoder("geometry_msgs/msg/Vector3Stamped", _framed(Vector3Stamped, frame_id),
                                  ("vector.x", "vector.y", "vector.z"))
        self._imu = TemplateEncoder("sensor_msgs/msg/Imu", _imu_template(frame_id), ("linear_acceleration.z",))
        if start_s is None:
            self.reset()
        else:
            self._config_pending, self._config_stamp_ns = True, stamp_ns(start_s)

    def topic_types(self) -> dict[str, str]:
        return dict(self._types)

    def qos(self) -> dict[str, object]:
        return {t: q.profile() for t, q in self._qos.items()}

    def topic_of(self, key: str) -> list[str]:
        return []

    def reset(self) -> None:
        self.iset.reset()
        self._config_pending = True
        self._config_stamp_ns = stamp_ns(self.iset.sim.time_s)

    def messages(self, block) -> list[tuple[str, object, int]]:
        end_s = float(block.probe_time_s[-1]) if len(block.probe_time_s) else self.iset.sim.time_s
        return self.reading_messages(self.iset.process(block), end_s)

    def reading_messages(self, readings: dict, end_s: float) -> list[tuple[str, object, int]]:
        """The messages of readings the set has already processed (a train passage's), sorted by
        stamp; the wheels that passed the site go out in one detector message stamped end_s."""
        out: list[tuple[str, object, int]] = []
        if self._config_pending:
            out.append((self._config_topic, String(data=self._config_text), self._config_stamp_ns))
            self._config_pending = False
        prefix = self.iset.config.topics.prefix
        for spec in self.iset.config.instruments:
            r = readings[spec.name]
            if not r.time_s.size:
                continue
            base = f"{prefix}/{spec.name}"
            stamps = np.rint(r.time_s * NS).astype(np.int64)
            stamps_l = stamps.tolist()
            if spec.kind == "shear_bridge":
                strain = np.column_stack([r.values[:, 1], r.values[:, 2], r.values[:, 1] - r.values[:, 2]])
                streams = [(f"{base}/load", self._wrench, r.values[:, :1]), (f"{base}/strain", self._vector, strain)]
            elif spec.kind == "load_cell":
                streams = [(f"{base}/force", self._wrench, r.values)]
            else:
                streams = [(f"{base}/imu", self._imu, r.values)]
            for topic, encoder, values in streams:
                out += [(topic, data, st) for data, st in zip(encoder.encode(stamps, values), stamps_l)]
        events = self.iset.detector.events()
        if events:
            s = stamp_ns(max(end_s, 0.0))
            out.append((self._detector_topic, self._detector_message(events, s), s))
        out.sort(key=_STAMP_KEY)
        return out

    def _detector_message(self, events, s: int) -> DiagnosticArray:
        msg = DiagnosticArray()
        msg.header.stamp = time_msg(s)
        msg.header.frame_id = self.frame_id
        for e in events:
            level = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)[min(e.alarm_index, 2)]
            text = ("not measured" if e.bridges_measured == 0 else
                    f"peak {e.peak_load_n / 1e3:.1f} kN, dynamic ratio {e.dynamic_ratio:.2f}"
                    + (f", above {e.alarm_level_n / 1e3:.0f} kN" if e.alarm_index else ""))
            values = [KeyValue(key=k, value="" if v is None else f"{v:.9g}" if isinstance(v, float) else str(v))
                      for k, v in e.as_dict().items()]  # "" = not measured
            msg.status.append(DiagnosticStatus(level=level, name=f"railsim wheel detector: wheel {e.wheel}",
                                               message=text, hardware_id="railsim_wild", values=values))
        return msg


class CombinedBuilder:
    """MessageBuilder plus InstrumentMessages behind MessageBuilder's interface (the node and the
    offline recorder use it unchanged)."""

    def __init__(self, core: MessageBuilder, instruments: InstrumentMessages):
        self.core, self.instruments = core, instruments
        self.sim = core.sim
        self.topic_map = core.topic_map

    def topic_types(self) -> dict[str, str]:
        return {**self.core.topic_types(), **self.instruments.topic_types()}

    def qos(self) -> dict[str, object]:
        return {**self.core.qos(), **self.instruments.qos()}

    def topic_of(self, key: str) -> list[str]:
        return self.core.topic_of(key)

    def reset(self) -> None:
        self.core.reset()
        self.instruments.reset()

    def messages(self, block) -> list[tuple[str, object, int]]:
        out = self.core.messages(block) + self.instruments.messages(block)
        out.sort(key=_STAMP_KEY)
        return out

    def serialized(self, block) -> list[tuple[str, bytes, int]]:
        """messages(block) as exact wire bytes (call one of the two per block, not both: each
        advances the instruments)."""
        if hasattr(self.core, "serialized"):
            core = self.core.serialized(block)
        else:
            core = _serialize_all(self.core.topic_types(), self.core.messages(block))
        inst = _serialize_all(self.instruments.topic_types(), self.instruments.messages(block))
        out = core + inst
        out.sort(key=_STAMP_KEY)
        return out


def _serialize_all(types: dict[str, str], msgs) -> list[tuple[str, bytes, int]]:
    """Objects serialized and cut to wire bytes; bytes (the bulk-encoded streams) kept."""
    from rclpy.serialization import serialize_message

    from ..recording.cdr import wire_bytes
    return [(t, m if isinstance(m, bytes) else wire_bytes(types[t], serialize_message(m)), s) for t, m, s in msgs]


def recording_builder(sim: Simulation, iset: InstrumentSet, topic_map: TopicMap | None = None) -> CombinedBuilder:
    """The builder McapSink(builder=...) records: the core's topics and the instruments'."""
    from .topics import load_topic_map
    tm = topic_map if topic_map is not None else load_topic_map()
    return CombinedBuilder(MessageBuilder(sim, tm), InstrumentMessages(iset, tm.frame_id))


def build_simulation(scenario: Scenario, topic_map: TopicMap, instruments_file: str | None = None,
                     instrument_overrides=()) -> tuple[Simulation, MessageBuilder | CombinedBuilder]:
    """The node's and the recorder's hook: without an instruments file, Simulation + MessageBuilder
    as before; with one, the instrumented simulation and both builders."""
    config = (load_instruments(instruments_file or None, instrument_overrides)
              if instruments_file or instrument_overrides else None)
    sim, iset = simulation_for(scenario, config)
    return sim, MessageBuilder(sim, topic_map) if iset is None else recording_builder(sim, iset, topic_map)
