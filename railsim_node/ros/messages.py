"""Sample blocks -> ROS 2 messages: the one place that maps core arrays onto message fields.

    builder = MessageBuilder(sim, load_topic_map())
    for topic, msg, stamp_ns in builder.messages(block):   # sorted by stamp (sim time, ns)
        ...                                                # publish, or serialize_message(msg)

The node publishes exactly these objects and the recorder (railsim_node.recording) serializes
exactly these objects, so a recording holds the bytes a subscriber receives. /clock and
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


def _imu(frame: str, stamp: Time, accel_up: float) -> Imu:
    m = _stamped(Imu, frame, stamp)
    m.orientation_covariance[0] = -1.0
    m.angular_velocity_covariance[0] = -1.0
    m.linear_acceleration.z = accel_up
    return m


def _vector_emitter(topics: list[str], x: np.ndarray, y: np.ndarray, z: np.ndarray):
    """Vector3Stamped per wheel: vector = (x[i, w], y[i, w], z[i, w])."""
    xs, ys, zs = x.tolist(), y.tolist(), z.tolist()

    def emit(i, frame, stamp, s, out):
        for w, topic in enumerate(topics):
            m = _stamped(Vector3Stamped, frame, stamp)
            v = m.vector
            v.x = xs[i][w]
            v.y = ys[i][w]
            v.z = zs[i][w]
            out.append((topic, m, s))
    return emit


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

    def _selected(self, t_s: np.ndarray, rate_hz: float, decimation: int) -> np.ndarray:
        if decimation == 1:
            return np.arange(t_s.size)
        idx = np.rint(t_s * rate_hz).astype(np.int64)
        return np.flatnonzero(idx % decimation == 0)

    def _samples(self, b: SampleBlock, out: list) -> None:
        frame = self.frame_id
        ex = self._expanded
        stamps = np.rint(b.time_s * NS).astype(np.int64)
        secs = (stamps // NS).tolist()
        nsecs = (stamps % NS).tolist()
        stamps_l = stamps.tolist()
        rate = self.sim.output_rate_hz
        jobs = []  # (selected sample indices, emitter)
        for spec in self.topic_map.enabled("samples"):
            sel = self._selected(b.time_s, rate, spec.decimation)
            if sel.size:
                jobs.append((set(sel.tolist()) if spec.decimation > 1 else None, self._emitter(spec.key, b, ex[spec.key])))
        for i in range(stamps.size):
            s = stamps_l[i]
            for sel, emit in jobs:
                if sel is None or i in sel:
                    emit(i, frame, Time(sec=secs[i], nanosec=nsecs[i]), s, out)

    def _emitter(self, key: str, b: SampleBlock, topics: list[str]):
        """A function (i, frame, stamp, stamp_ns, out) appending the messages of sample i."""
        if key == "contact_force":
            fn, ft = b.contact_normal_force_n.tolist(), b.contact_tangential_force_n.tolist()

            def emit(i, frame, stamp, s, out):
                for w, topic in enumerate(topics):
                    m = _stamped(WrenchStamped, frame, stamp)
                    f = m.wrench.force
                    f.z = fn[i][w]
                    f.x = ft[i][w]
                    out.append((topic, m, s))
            return emit
        if key == "penetration":
            return _vector_emitter(topics, b.penetration_m, b.contact_length_m, np.zeros_like(b.penetration_m))
        if key == "rail_under_wheel":
            return _vector_emitter(topics, -b.rail_deflection_m, -b.rail_velocity_m_s, -b.rail_acceleration_m_s2)
        if key == "joint_states":
            cols = [c for _, c in self._chain]
            n = len(cols)
            pos = np.empty((len(b), self.sim.n_wheels, 2 + n))
            vel = np.empty_like(pos)
            pos[:, :, 0] = b.wheel_position_m
            pos[:, :, 1] = b.wheel_angle_rad
            pos[:, :, 2:] = -b.vehicle_displacement_m[:, :, cols]
            vel[:, :, 0] = self._speed
            vel[:, :, 1] = b.wheel_spin_rad_s
            vel[:, :, 2:] = -b.vehicle_velocity_m_s[:, :, cols]
            names = self._joint_names

            def emit(i, frame, stamp, s, out):
                for w, topic in enumerate(topics):
                    m = _stamped(JointState, frame, stamp)
                    m.name = list(names)
                    m.position = array.array("d", pos[i, w].tobytes())
                    m.velocity = array.array("d", vel[i, w].tobytes())
                    out.append((topic, m, s))
            return emit
        if key == "wheelset_imu":
            acc = (-b.vehicle_acceleration_m_s2[:, :, self._wheelset_col]).tolist()

            def emit(i, frame, stamp, s, out):
                for w, topic in enumerate(topics):
                    out.append((topic, _imu(frame, stamp, acc[i][w]), s))
            return emit
        if key == "sleeper_imu":
            acc = (-b.sleeper_acceleration_m_s2).tolist()

            def emit(i, frame, stamp, s, out):
                for j, topic in enumerate(topics):
                    out.append((topic, _imu(frame, stamp, acc[i][j]), s))
            return emit
        if key == "soil_imu":
            acc = (-b.soil_acceleration_m_s2).reshape(len(b), -1).tolist()  # (k, sleeper*3 + layer)

            def emit(i, frame, stamp, s, out):
                for j, topic in enumerate(topics):
                    out.append((topic, _imu(frame, stamp, acc[i][j]), s))
            return emit
        if key == "sleeper_states":
            both = np.concatenate([-b.sleeper_displacement_m[:, :, None], -b.soil_displacement_m], axis=2)
            names = ["sleeper"] + [f"soil_{layer}" for layer in range(1, SOIL_LAYERS + 1)]

            def emit(i, frame, stamp, s, out):
                for j, topic in enumerate(topics):
                    m = _stamped(JointState, frame, stamp)
                    m.name = list(names)
                    m.position = array.array("d", both[i, j].tobytes())
                    out.append((topic, m, s))
            return emit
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
