"""An MCAP recording (msgs_config/topics.yaml) back into the view's arrays (`data.Frames`,
`data.Series`) in the core's conventions (down-positive), plus the scenario stored in it.

Messages are decoded with `rclpy.serialization.deserialize_message` and the standard message
classes: the same bytes a ROS subscriber would get. Topics used:
  /railsim/scenario (std_msgs/String, YAML; or the file's `railsim` metadata record)
  /railsim/track/rail_profile, /railsim/track/sleeper_profile (PointCloud2, one per snapshot)
  /railsim/wheel_{w}/joint_states (wheel_x, wheel_angle, car_body, bogie, wheelset[, contact_mass])
  /railsim/wheel_{w}/contact_force, /penetration, /rail
  /railsim/sleeper_{n}/imu, /railsim/sleeper_{n}/soil_{k}/imu
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RailsimError
from .data import Frames, Series, interp_rows
from .mcap_columns import message_class

CHAIN = ("car_body", "bogie", "wheelset", "contact_mass")  # columns of vehicle_displacement_m
_WHEEL = re.compile(r"^/railsim/wheel_(\d+)/(contact_force|penetration|rail|joint_states)$")
_SLEEPER = re.compile(r"^/railsim/sleeper_(\d+)/imu$")
_SOIL = re.compile(r"^/railsim/sleeper_(\d+)/soil_(\d)/imu$")
RAIL_PROFILE = "/railsim/track/rail_profile"
SLEEPER_PROFILE = "/railsim/track/sleeper_profile"
SCENARIO = "/railsim/scenario"


class RecordingDataError(RailsimError, RuntimeError):
    """The recording lacks what the view or report needs (one line for the user)."""


@dataclass
class RecordingData:
    scenario: object  # railsim_node.sim.Scenario
    series: Series
    frames: Frames | None  # None when the file has no track snapshots
    observed_sleepers: list[int]
    n_wheels: int


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _cloud_xyz(msg) -> np.ndarray:
    """PointCloud2 -> (height, width, 3) float64 from its x, y, z fields."""
    kinds = {7: "<f4", 8: "<f8"}  # PointField FLOAT32, FLOAT64
    by_name = {f.name: f for f in msg.fields}
    if not all(k in by_name for k in "xyz"):
        raise RecordingDataError(f"point cloud without x, y, z fields ({[f.name for f in msg.fields]})")
    dtype = np.dtype({"names": list("xyz"), "formats": [kinds[by_name[k].datatype] for k in "xyz"],
                      "offsets": [by_name[k].offset for k in "xyz"], "itemsize": msg.point_step})
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.row_step)
    pts = np.empty((msg.height, msg.width, 3))
    for r in range(msg.height):
        row = buf[r, : msg.width * msg.point_step].view(dtype)
        pts[r, :, 0], pts[r, :, 1], pts[r, :, 2] = row["x"], row["y"], row["z"]
    return pts


def scenario_yaml(reader, decode) -> str | None:
    for m in reader.iter_metadata():
        if m.name == "railsim" and m.metadata.get("scenario_yaml"):
            return m.metadata["scenario_yaml"]
    for _, channel, message in reader.iter_messages(topics=[SCENARIO]):
        return decode(channel, message).data
    return None


def unreadable(path: Path, exc: Exception) -> str:
    """Why mcap's reader gave up, in the user's terms: a file cut short is not 'a DATA_END record
    of length 5725881207391265251' but a truncated recording `railsim recover` completes."""
    from ..recording.reader import Recording, RecordingReadError

    try:
        rec = Recording(path)
    except RecordingReadError as err:
        return str(err)
    if not rec.complete:
        return (f"{path}: truncated MCAP ({rec.truncated_reason}; {rec.message_count} messages readable); "
                f"`railsim recover {path}` completes it")
    return f"{path}: not a readable MCAP file ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"


def open_mcap(fh, path: Path):
    """(mcap reader, summary) of an open file, or RecordingDataError in one line."""
    from mcap.reader import make_reader

    try:
        reader = make_reader(fh)
        summary = reader.get_summary()
    except Exception as exc:  # mcap raises several types for a file that is not MCAP
        raise RecordingDataError(unreadable(path, exc)) from None
    if summary is None:
        raise RecordingDataError(f"{path}: no summary section (cut short?); `railsim recover {path}` completes it")
    return reader, summary


def load_recording(path: str | Path, *, with_frames: bool = True) -> RecordingData:
    """Read what the 3D view (frames, series) or the report (series) needs from an MCAP file."""
    import yaml
    from rclpy.serialization import deserialize_message

    from ..sim import scenario_from_data

    path = Path(path)
    if not path.is_file():
        raise RecordingDataError(f"{path}: no such file")
    classes: dict[int, object] = {}

    with path.open("rb") as fh:
        reader, summary = open_mcap(fh, path)
        schemas = summary.schemas

        def decode(channel, message):
            cls = classes.get(channel.id)
            if cls is None:
                cls = classes[channel.id] = message_class(schemas[channel.schema_id].name)
            return deserialize_message(message.data, cls)

        text = scenario_yaml(reader, decode)
        if text is None:
            raise RecordingDataError(f"{path}: holds no scenario (topic {SCENARIO} or metadata 'railsim')")
        scenario = scenario_from_data(yaml.safe_load(text))

        topics = {c.topic for c in summary.channels.values()}
        wheels = sorted({int(m.group(1)) for t in topics if (m := _WHEEL.match(t))})
        sleepers = sorted({int(m.group(1)) for t in topics if (m := _SLEEPER.match(t))})
        if not wheels:
            raise RecordingDataError(f"{path}: no /railsim/wheel_N/... topics")
        wanted = [t for t in topics if _WHEEL.match(t) or _SLEEPER.match(t) or _SOIL.match(t)]
        if with_frames:
            wanted += [t for t in (RAIL_PROFILE, SLEEPER_PROFILE) if t in topics]

        samples: dict[str, list] = {t: [] for t in wanted}
        for _, channel, message in reader.iter_messages(topics=wanted, log_time_order=True):
            samples[channel.topic].append(decode(channel, message))

    series = _series(samples, wheels, sleepers, path)
    frames = _frames(samples, wheels, scenario, path) if with_frames and samples.get(RAIL_PROFILE) else None
    return RecordingData(scenario, series, frames, sleepers, len(wheels))


def _times(msgs) -> np.ndarray:
    return np.array([_stamp(m) for m in msgs])


def _series(samples, wheels, sleepers, path) -> Series:
    force = [samples.get(f"/railsim/wheel_{w}/contact_force", []) for w in wheels]
    if not force[0]:
        raise RecordingDataError(f"{path}: no contact force messages")
    t = _times(force[0])

    def on_grid(msgs, value) -> np.ndarray:
        """One value per message, put on the contact-force time grid (same stamps when complete)."""
        if not msgs:
            return np.full(t.size, np.nan)
        tm, v = _times(msgs), np.array([value(m) for m in msgs], dtype=float)
        if tm.size == t.size and np.allclose(tm, t, atol=1e-9):
            return v
        return np.interp(t, tm, v)

    def per_wheel(topic: str, value) -> np.ndarray:
        return np.stack([on_grid(samples.get(f"/railsim/wheel_{w}/{topic}", []), value) for w in wheels], axis=1)

    # ROS side is z up; the core's (and the view's) vertical values are down-positive.
    return Series(
        time_s=t,
        contact_normal_force_n=per_wheel("contact_force", lambda m: m.wrench.force.z),
        penetration_m=per_wheel("penetration", lambda m: m.vector.x),
        rail_deflection_m=per_wheel("rail", lambda m: -m.vector.x),
        rail_velocity_m_s=per_wheel("rail", lambda m: -m.vector.y),
        rail_acceleration_m_s2=per_wheel("rail", lambda m: -m.vector.z),
        sleeper_acceleration_m_s2=np.stack(
            [on_grid(samples.get(f"/railsim/sleeper_{n}/imu", []), lambda m: -m.linear_acceleration.z)
             for n in sleepers], axis=1).reshape(t.size, len(sleepers)),
        soil_acceleration_m_s2=np.stack(
            [np.stack([on_grid(samples.get(f"/railsim/sleeper_{n}/soil_{k}/imu", []),
                               lambda m: -m.linear_acceleration.z) for k in (1, 2, 3)], axis=1)
             for n in sleepers], axis=1).reshape(t.size, len(sleepers), 3),
    )


def _chain(msgs) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """joint_states -> (times, x, angle, vehicle displacement (k, 4) down+ in the core's layout)."""
    t = _times(msgs)
    x, theta = np.empty(t.size), np.empty(t.size)
    u = np.zeros((t.size, 4))
    for i, m in enumerate(msgs):
        pos = dict(zip(m.name, m.position))
        x[i], theta[i] = pos["wheel_x"], pos["wheel_angle"]
        for c, name in enumerate(CHAIN):  # the core's columns; a missing contact mass stays 0
            u[i, c] = -pos.get(name, 0.0)
    return t, x, theta, u


def _frames(samples, wheels, scenario, path) -> Frames:
    rail_msgs = samples[RAIL_PROFILE]
    sl_msgs = samples.get(SLEEPER_PROFILE, [])
    t = _times(rail_msgs)
    rail = [_cloud_xyz(m)[0] for m in rail_msgs]  # (nodes, 3) each
    n_nodes = min(r.shape[0] for r in rail)
    origin = np.array([r[0, 0] for r in rail])
    rail_w = np.stack([-r[:n_nodes, 2] for r in rail])
    if sl_msgs:
        clouds = [_cloud_xyz(m) for m in sl_msgs]  # (4, sleepers, 3)
        ts = _times(sl_msgs)
        n_sl = min(c.shape[1] for c in clouds)
        sl = np.stack([-c[0, :n_sl, 2] for c in clouds])
        soil = np.stack([-np.moveaxis(c[1:4, :n_sl, 2], 0, 1) for c in clouds])
        if ts.size != t.size or not np.allclose(ts, t, atol=1e-9):
            sl, soil = interp_rows(t, ts, sl), interp_rows(t, ts, soil)
    else:
        n_sl = scenario.track.window_sleepers
        sl, soil = np.zeros((t.size, n_sl)), np.zeros((t.size, n_sl, 3))
    xs, angles, forces, us = [], [], [], []
    for w in wheels:
        js = samples.get(f"/railsim/wheel_{w}/joint_states", [])
        if not js:
            raise RecordingDataError(f"{path}: no /railsim/wheel_{w}/joint_states (wheel position and angle)")
        tj, x, theta, u = _chain(js)
        xs.append(np.interp(t, tj, x))
        angles.append(np.interp(t, tj, theta))
        us.append(interp_rows(t, tj, u))
        cf = samples.get(f"/railsim/wheel_{w}/contact_force", [])
        forces.append(np.interp(t, _times(cf), [m.wrench.force.z for m in cf]) if cf else np.zeros(t.size))
    return Frames(time_s=t, window_origin_m=origin, rail_deflection_m=rail_w, sleeper_displacement_m=sl,
                  soil_displacement_m=soil, wheel_position_m=np.stack(xs, 1), wheel_angle_rad=np.stack(angles, 1),
                  contact_normal_force_n=np.stack(forces, 1), vehicle_displacement_m=np.stack(us, 1))
