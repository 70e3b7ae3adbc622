"""Sample blocks -> ROS 2 messages: the one place that maps core arrays onto message fields.

    builder = MessageBuilder(sim, load_topic_map())
    for topic, msg, stamp_ns in builder.messages(block):   # sorted by stamp (sim time, ns)
        ...                                                # publish, or serialize_message(msg)

`builder.serialized(block)` gives the same messages as exact wire bytes (the per-sample topics
encoded in bulk from templates, recording/cdr.py); the node publishes and records those bytes and
`railsim simulate --mcap` records them, so a recording holds the bytes a subscriber receives. /clock and
/diagnostics are not built here: `clock_message(t_ns)` and the node do those.

Conventions (docs/ros.md, msgs_config/topics.yaml): the core's vertical values are positive
DOWN; every message carries them positive UP (REP 103), i.e. negated here and nowhere else.
"""

from __future__ import annotations

import array
import math
from operator import itemgetter

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401  (type listed in topic_types)
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3, Vector3Stamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, PointCloud2, PointField
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from ..sim import SampleBlock, Simulation, scenario_to_yaml
from .topics import TopicMap, TopicSpec

NS = 1_000_000_000
SOIL_LAYERS = 3
_STAMP_KEY = itemgetter(2)


def stamp_ns(t_s: float) -> int:
    """Sim time in s -> integer ns (rounded, so the sample grid maps onto exact stamps)."""
    return int(round(t_s * NS))


def time_msg(t_ns: int) -> Time:
    return Time(sec=t_ns // NS, nanosec=t_ns % NS)


def clock_message(t_ns: int) -> Clock:
    return Clock(clock=time_msg(t_ns))


def scenario_yaml(sim: Simulation) -> str:
    """The full scenario of a simulation as YAML (what /railsim/scenario carries)."""
    return scenario_to_yaml(sim.scenario)


def chain_names(sim: Simulation) -> list[tuple[str, int]]:
    """(joint name, column of SampleBlock.vehicle_*[:, w, :]) of the vehicle chain, top down.
    The core's columns are fixed (car body, bogie, wheelset, contact mass); without a contact mass
    column 3 is unused."""
    chain = [("car_body", 0), ("bogie", 1), ("wheelset", 2)]
    return chain + [("contact_mass", 3)] if sim.scenario.vehicle.contact_mass_kg > 0 else chain


def _xyz_fields() -> list[PointField]:
    return [PointField(name=n, offset=8 * i, datatype=PointField.FLOAT64, count=1) for i, n in enumerate("xyz")]


def _stamped(cls, frame: str, stamp: Time):
    m = cls()
    h = m.header
    h.stamp = stamp
    h.frame_id = frame
    return m


def _template(cls, setup=None):
    """A factory frame -> a fresh message of cls with frame_id (and `setup`'s fixed parts)."""
    def make(frame: str):
        m = cls()
        m.header.frame_id = frame
        if setup is not None:
            setup(m)
        return m
    return make


def _imu_setup(m: Imu) -> None:
    m.orientation_covariance[0] = -1.0  # no orientation estimate (REP 145)
    m.angular_velocity_covariance[0] = -1.0  # nor angular velocity: only linear_acceleration.z


def _imu(frame: str, stamp: Time, accel_up: float) -> Imu:
    """One Imu carrying a vertical acceleration (also used by ros/instrument_messages.py)."""
    m = _stamped(Imu, frame, stamp)
    _imu_setup(m)
    m.linear_acceleration.z = accel_up
    return m


def _joint_template(names: list[str], velocity: bool):
    def setup(m: JointState) -> None:
        m.name = list(names)
        m.position = array.array("d", bytes(8 * len(names)))
        if velocity:
            m.velocity = array.array("d", bytes(8 * len(names)))
    return _template(JointState, setup)


_IMU = (_template(Imu, _imu_setup), ("linear_acceleration.z",))
_VECTOR = (_template(Vector3Stamped), ("vector.x", "vector.y", "vector.z"))


def _setter(path: str):
    """A function (msg, value) setting the float64 field at path ("a.b.c" or "a[i]")."""
    *owners, last = path.split(".")
    name, _, index = last.partition("[")

    def owner(m):
        for part in owners:
            m = getattr(m, part)
        return m
    if index:
        k = int(index.rstrip("]"))

        def set_item(m, v):
            getattr(owner(m), name)[k] = v
        return set_item

    def set_attr(m, v):
        setattr(owner(m), name, v)
    return set_attr


def wire_messages(builder, block) -> list[tuple[str, bytes, int]]:
    """(topic, exact wire bytes, stamp ns) of a block, sorted by stamp, from a MessageBuilder
    (its bulk `serialized`) or a builder with only `messages` (objects or CDR bytes, serialized
    and cut one by one), e.g. railsim_node.ros.instrument_messages'."""
    if hasattr(builder, "serialized"):
        return builder.serialized(block)
    from rclpy.serialization import serialize_message
    from ..recording.cdr import wire_bytes
    types = builder.topic_types()
    return [(t, wire_bytes(types[t], m if isinstance(m, (bytes, bytearray)) else serialize_message(m)), s)
            for t, m, s in builder.messages(block)]


class MessageBuilder:
    """Builds every topic the node publishes (except /clock, /diagnostics) from sample blocks.

    Topic names are expanded from the map for this simulation (wheels, observed sleepers, soil
    layers). Stateful only in one way: the latched scenario message goes out with the first
    block after construction or `reset()`."""

    def __init__(self, sim: Simulation, topic_map: TopicMap):
        self.sim = sim
        self.topic_map = topic_map
        self.frame_id = topic_map.frame_id
        self._wheels = range(sim.n_wheels)
        self._sleepers = [int(s) for s in sim.observed_sleepers]
        self._chain = chain_names(sim)
        self._joint_names = ["wheel_x", "wheel_angle"] + [n for n, _ in self._chain]
        self._wheelset_col = dict(self._chain)["wheelset"]
        self._speed = float(sim.scenario.vehicle.speed_m_s)
        self._flat_angles = [math.radians(f.angle_deg) for f in sim.scenario.wheel.flats]
        self._radius = float(sim.scenario.wheel.radius_m)
        self._topics: dict[str, tuple[str, TopicSpec]] = {}  # topic -> (type, spec)
        self._expanded: dict[str, list[str]] = {}
        self._encoders: dict = {}  # topic -> cdr.TemplateEncoder, made on first use
        for spec in topic_map.enabled():
            names = self._expand(spec)
            self._expanded[spec.key] = names
            for n in names:
                self._topics[n] = (spec.type, spec)
        self.reset()

    def _expand(self, spec: TopicSpec) -> list[str]:
        k = spec.key
        if k in ("contact_force", "penetration", "rail_under_wheel", "joint_states", "wheelset_imu"):
            return [spec.topic(wheel=w) for w in self._wheels]
        if k in ("sleeper_imu", "sleeper_states"):
            return [spec.topic(sleeper=s) for s in self._sleepers]
        if k == "soil_imu":
            return [spec.topic(sleeper=s, layer=layer) for s in self._sleepers for layer in range(1, SOIL_LAYERS + 1)]
        if k in ("rail_profile", "sleeper_profile", "markers", "scenario", "diagnostics", "clock"):
            return [spec.name]
        raise ValueError(f"topic map: topics.{k}: unknown topic key (MessageBuilder knows contact_force, penetration, "
                         f"rail_under_wheel, joint_states, wheelset_imu, sleeper_imu, soil_imu, sleeper_states, "
                         f"rail_profile, sleeper_profile, markers, scenario, diagnostics, clock)")

    # --- what the node needs to create publishers -----------------------------------------------

    def topic_types(self) -> dict[str, str]:
        """topic -> 'pkg/msg/Type' of every enabled topic (the node's /clock and /diagnostics too)."""
        return {t: ty for t, (ty, _) in self._topics.items()}

    def qos(self) -> dict[str, object]:
        """topic -> rclpy.qos.QoSProfile."""
        return {t: spec.qos_profile() for t, (_, spec) in self._topics.items()}

    def topic_of(self, key: str) -> list[str]:
        """Expanded topic names of a map key ([] if disabled)."""
        return list(self._expanded.get(key, []))

    def reset(self) -> None:
        """Send the scenario again with the next block (after Simulation.reset() or a rebuild)."""
        self._scenario_stamp_ns = stamp_ns(self.sim.time_s)
        self._scenario_pending = "scenario" in self._expanded

    def scenario_message(self) -> String:
        return String(data=scenario_yaml(self.sim))

    # --- the conversion ----------------------------------------------------------------------------

    def messages(self, block: SampleBlock) -> list[tuple[str, object, int]]:
        """(topic, message, stamp ns) for every message of this block, sorted by stamp (stable:
        within one stamp, in topic-map order)."""
        out: list[tuple[str, object, int]] = []
        if self._scenario_pending:
            out.append((self._expanded["scenario"][0], self.scenario_message(), self._scenario_stamp_ns))
            self._scenario_pending = False
        if len(block):
            self._samples(block, out)
        fields = block.fields
        if len(fields):
            self._fields(fields, out)
        out.sort(key=_STAMP_KEY)
        return out

    def serialized(self, block: SampleBlock) -> list[tuple[str, bytes, int]]:
        """What `messages(block)` gives, in the same order, as exact wire bytes (what a
        subscriber in another process receives; recording/cdr.py): the per-sample topics
        encoded in bulk from templates, the rest serialized one by one."""
        from rclpy.serialization import serialize_message
        from ..recording.cdr import wire_bytes
        types = self.topic_types()
        out: list[tuple[str, bytes, int]] = []
        if self._scenario_pending:
            topic = self._expanded["scenario"][0]
            out.append((topic, wire_bytes(types[topic], serialize_message(self.scenario_message())),
                        self._scenario_stamp_ns))
            self._scenario_pending = False
        if len(block):
            self._serialized_samples(block, out)
        fields = block.fields
        if len(fields):
            objects: list = []
            self._fields(fields, objects)
            out += [(t, wire_bytes(types[t], serialize_message(m)), s) for t, m, s in objects]
        out.sort(key=_STAMP_KEY)
        return out

    def _selected(self, t_s: np.ndarray, rate_hz: float, decimation: int) -> np.ndarray:
        if decimation == 1:
            return np.arange(t_s.size)
        idx = np.rint(t_s * rate_hz).astype(np.int64)
        return np.flatnonzero(idx % decimation == 0)

    def _sample_jobs(self, b: SampleBlock):
        """Per enabled samples key, in topic-map order: (selected sample indices, its topics,
        (type, template factory, float64 field paths), values (samples, topics, fields))."""
        rate = self.sim.output_rate_hz
        for spec in self.topic_map.enabled("samples"):
            sel = self._selected(b.time_s, rate, spec.decimation)
            if sel.size:
                layout, values = self._columns(spec.key, b)
                yield sel, self._expanded[spec.key], (spec.type, *layout), values

    def _samples(self, b: SampleBlock, out: list) -> None:
        frame = self.frame_id
        stamps = np.rint(b.time_s * NS).astype(np.int64).tolist()
        per_sample = [[] for _ in stamps]
        for sel, topics, (_type, template, paths), values in self._sample_jobs(b):
            setters = [_setter(p) for p in paths]
            vals = values.tolist()
            for i in sel.tolist():
                s = stamps[i]
                stamp = time_msg(s)
                for j, topic in enumerate(topics):
                    m = template(frame)
                    m.header.stamp = stamp
                    for set_field, v in zip(setters, vals[i][j]):
                        set_field(m, v)
                    per_sample[i].append((topic, m, s))
        for entries in per_sample:
            out += entries

    def _serialized_samples(self, b: SampleBlock, out: list) -> None:
        """As _samples, with the exact wire bytes (cdr.TemplateEncoder) instead of objects."""
        stamps_np = np.rint(b.time_s * NS).astype(np.int64)
        stamps = stamps_np.tolist()
        per_sample = [[] for _ in stamps]
        for sel, topics, layout, values in self._sample_jobs(b):
            sel_l = sel.tolist()
            for j, topic in enumerate(topics):
                datas = self._encoder(topic, layout).encode(stamps_np[sel], values[sel, j, :])
                for i, data in zip(sel_l, datas):
                    per_sample[i].append((topic, data, stamps[i]))
        for entries in per_sample:
            out += entries

    def _encoder(self, topic: str, layout):
        enc = self._encoders.get(topic)
        if enc is None:
            from ..recording.cdr import TemplateEncoder
            type_name, template, paths = layout
            enc = self._encoders[topic] = TemplateEncoder(type_name, template(self.frame_id), paths)
        return enc

    def _columns(self, key: str, b: SampleBlock):
        """((template factory frame -> message, float64 field paths), values (samples, topics, fields))
        of one samples key: the one place where core arrays meet message fields."""
        if key == "contact_force":
            return (_template(WrenchStamped), ("wrench.force.z", "wrench.force.x")), \
                np.stack([b.contact_normal_force_n, b.contact_tangential_force_n], axis=2)
        if key == "penetration":
            return _VECTOR, np.stack([b.penetration_m, b.contact_length_m, np.zeros_like(b.penetration_m)], axis=2)
        if key == "rail_under_wheel":
            return _VECTOR, -np.stack([b.rail_deflection_m, b.rail_velocity_m_s, b.rail_acceleration_m_s2], axis=2)
        if key == "joint_states":
            cols = [c for _, c in self._chain]
            k = 2 + len(cols)
            pos = np.empty((len(b), self.sim.n_wheels, k))
            vel = np.empty_like(pos)
            pos[:, :, 0] = b.wheel_position_m
            pos[:, :, 1] = b.wheel_angle_rad
            pos[:, :, 2:] = -b.vehicle_displacement_m[:, :, cols]
            vel[:, :, 0] = self._speed
            vel[:, :, 1] = b.wheel_spin_rad_s
            vel[:, :, 2:] = -b.vehicle_velocity_m_s[:, :, cols]
            paths = tuple(f"position[{c}]" for c in range(k)) + tuple(f"velocity[{c}]" for c in range(k))
            return (_joint_template(self._joint_names, velocity=True), paths), np.concatenate([pos, vel], axis=2)
        if key == "wheelset_imu":
            return _IMU, -b.vehicle_acceleration_m_s2[:, :, self._wheelset_col, None]
        if key == "sleeper_imu":
            return _IMU, -b.sleeper_acceleration_m_s2[:, :, None]
        if key == "soil_imu":  # topics (sleeper, layer) in sleeper-major order
            return _IMU, -b.soil_acceleration_m_s2.reshape(len(b), -1, 1)
        if key == "sleeper_states":
            both = -np.concatenate([b.sleeper_displacement_m[:, :, None], b.soil_displacement_m], axis=2)
            names = ["sleeper"] + [f"soil_{layer}" for layer in range(1, SOIL_LAYERS + 1)]
            return (_joint_template(names, velocity=False), tuple(f"position[{c}]" for c in range(1 + SOIL_LAYERS))), both
        raise ValueError(f"topics.{key}: not a samples topic")

    def _fields(self, f, out: list) -> None:
        frame = self.frame_id
        ex = self._expanded
        rate = self.sim.field_rate_hz
        stamps = np.rint(f.time_s * NS).astype(np.int64).tolist()
        n_nodes = f.rail_deflection_m.shape[1]
        n_sl = f.sleeper_displacement_m.shape[1]
        node_off = np.arange(n_nodes) * f.node_spacing_m
        sl_off = np.arange(n_sl) * f.sleeper_spacing_m
        for spec in self.topic_map.enabled("fields"):
            topic = ex[spec.key][0]
            for i in self._selected(f.time_s, rate, spec.decimation).tolist():
                s = stamps[i]
                stamp = time_msg(s)
                origin = float(f.window_origin_m[i])
                if spec.key == "rail_profile":
                    pts = np.zeros((n_nodes, 3))
                    pts[:, 0] = origin + node_off
                    pts[:, 2] = -f.rail_deflection_m[i]
                    out.append((topic, self._cloud(frame, stamp, pts, 1, n_nodes), s))
                elif spec.key == "sleeper_profile":
                    pts = np.zeros((1 + SOIL_LAYERS, n_sl, 3))
                    pts[:, :, 0] = origin + sl_off
                    pts[0, :, 2] = -f.sleeper_displacement_m[i]
                    pts[1:, :, 2] = -f.soil_displacement_m[i].T
                    out.append((topic, self._cloud(frame, stamp, pts, 1 + SOIL_LAYERS, n_sl), s))
                elif spec.key == "markers":
                    out.append((topic, self._markers(frame, stamp, f, i, origin + node_off, origin + sl_off), s))
                else:
                    raise ValueError(f"topics.{spec.key}: not a fields topic")

    @staticmethod
    def _cloud(frame: str, stamp: Time, pts: np.ndarray, height: int, width: int) -> PointCloud2:
        m = _stamped(PointCloud2, frame, stamp)
        m.height = height
        m.width = width
        m.fields = _xyz_fields()
        m.is_bigendian = False
        m.point_step = 24
        m.row_step = 24 * width
        m.is_dense = True
        m.data = np.ascontiguousarray(pts, dtype="<f8").tobytes()
        return m

    def _markers(self, frame, stamp, f, i, rail_x, sleeper_x) -> MarkerArray:
        ms = self.topic_map.markers
        ex = ms.vertical_exaggeration
        rail_z = -f.rail_deflection_m[i] * ex
        out = []

        def marker(ns, mid, mtype, rgba, scale):
            m = Marker()
            m.header.stamp = stamp
            m.header.frame_id = frame
            m.ns = ns
            m.id = mid
            m.type = mtype
            m.action = Marker.ADD
            m.pose.orientation.w = 1.0
            m.scale = Vector3(x=scale[0], y=scale[1], z=scale[2])
            m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
            out.append(m)
            return m

        rail = marker("rail", 0, Marker.LINE_STRIP, (0.75, 0.75, 0.8, 1.0), (0.03, 0.0, 0.0))
        rail.points = [Point(x=x, y=0.0, z=z) for x, z in zip(rail_x.tolist(), rail_z.tolist())]
        sl = marker("sleepers", 0, Marker.CUBE_LIST, (0.55, 0.45, 0.35, 1.0), (0.25, 2.6, 0.2))
        sl_z = (-f.sleeper_displacement_m[i] * ex - ms.sleeper_depth_m).tolist()
        sl.points = [Point(x=x, y=0.0, z=z) for x, z in zip(sleeper_x.tolist(), sl_z)]
        soil = marker("soil", 0, Marker.SPHERE_LIST, (0.45, 0.35, 0.2, 0.8), (0.2, 0.2, 0.2))
        pts = []
        for layer in range(SOIL_LAYERS):
            z = (-f.soil_displacement_m[i, :, layer] * ex - ms.sleeper_depth_m
                 - (layer + 1) * ms.soil_layer_spacing_m).tolist()
            pts += [Point(x=x, y=0.0, z=zz) for x, zz in zip(sleeper_x.tolist(), z)]
        soil.points = pts
        r = self._radius
        for w in range(f.wheel_position_m.shape[1]):
            x = float(f.wheel_position_m[i, w])
            theta = float(f.wheel_angle_rad[i, w])
            zc = float(np.interp(x, rail_x, rail_z)) + r  # drawn resting on the (exaggerated) rail
            wheel = marker("wheel", w, Marker.CYLINDER, (0.3, 0.3, 0.35, 0.6), (2 * r, 2 * r, 0.14))
            wheel.pose = Pose(position=Point(x=x, y=0.0, z=zc),
                              orientation=Quaternion(x=math.sqrt(0.5), y=0.0, z=0.0, w=math.sqrt(0.5)))
            mark = marker("wheel_mark", w, Marker.LINE_LIST, (1.0, 0.2, 0.1, 1.0), (0.02, 0.0, 0.0))
            pts = []
            for phi in self._flat_angles:
                d = theta - phi  # rotation about +y since the flat centre was at the bottom
                pts += [Point(x=x, y=-0.08, z=zc), Point(x=x - r * math.sin(d), y=-0.08, z=zc - r * math.cos(d))]
            mark.points = pts
            if not pts:
                mark.action = Marker.DELETE
        return MarkerArray(markers=out)
