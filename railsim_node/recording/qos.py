"""QoS profiles <-> the ``offered_qos_profiles`` YAML rosbag2 stores (Jazzy, metadata version 9:
policies as lower-case strings, durations as ``{sec, nsec}``). Older files with integer policies
are read too."""

from __future__ import annotations

import time
from typing import Callable, Mapping

import yaml
from rclpy.duration import Duration
from rclpy.publisher import Publisher
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

INFINITE_NS = 2**63 - 1
ACK_SLICE_S = 0.1  # a wait for acknowledgements looks this often whether it was asked to stop
_POLICIES = {
    "history": HistoryPolicy,
    "reliability": ReliabilityPolicy,
    "durability": DurabilityPolicy,
    "liveliness": LivelinessPolicy,
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def _duration_dict(d: Duration) -> dict:
    ns = int(d.nanoseconds)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_to_dict(qos: QoSProfile) -> dict:
    """One offered profile in rosbag2's v9 form."""
    out: dict = {}
    for key in ("history", "depth", "reliability", "durability"):
        value = getattr(qos, key)
        out[key] = int(value) if key == "depth" else value.name.lower()
    out["deadline"] = _duration_dict(qos.deadline)
    out["lifespan"] = _duration_dict(qos.lifespan)
    out["liveliness"] = qos.liveliness.name.lower()
    out["liveliness_lease_duration"] = _duration_dict(qos.liveliness_lease_duration)
    out["avoid_ros_namespace_conventions"] = bool(qos.avoid_ros_namespace_conventions)
    return out


def qos_list_yaml(profiles: list[QoSProfile]) -> str:
    """The channel-metadata string: a YAML list with one entry per publisher."""
    return yaml.safe_dump([qos_to_dict(q) for q in profiles], sort_keys=False).strip()


def _policy(cls, value):
    if isinstance(value, int):
        return cls(value)
    return cls[str(value).upper()]


def _duration(value) -> Duration:
    if not isinstance(value, dict):
        return Duration()
    ns = int(value.get("sec", 0)) * 1_000_000_000 + int(value.get("nsec", 0))
    if ns >= INFINITE_NS or ns <= 0:
        return Duration()  # rmw default (what a default publisher offers)
    return Duration(nanoseconds=ns)


def qos_from_dict(d: dict) -> QoSProfile:
    kwargs: dict = {}
    for key, cls in _POLICIES.items():
        if key in d:
            try:
                kwargs[key] = _policy(cls, d[key])
            except (KeyError, ValueError):
                pass
    depth = int(d.get("depth", 0) or 0)
    if kwargs.get("history", HistoryPolicy.KEEP_LAST) != HistoryPolicy.KEEP_ALL:
        kwargs["history"] = kwargs.get("history", HistoryPolicy.KEEP_LAST)
        if kwargs["history"] in (HistoryPolicy.SYSTEM_DEFAULT, HistoryPolicy.UNKNOWN):
            kwargs["history"] = HistoryPolicy.KEEP_LAST
        depth = depth or 10
    kwargs["depth"] = depth
    for key in _DURATIONS:
        if key in d:
            kwargs[key] = _duration(d[key])
    kwargs["avoid_ros_namespace_conventions"] = bool(d.get("avoid_ros_namespace_conventions", False))
    return QoSProfile(**kwargs)


def parse_offered_qos(text: str | list | None) -> list[QoSProfile]:
    """Parse channel metadata / topic metadata ``offered_qos_profiles`` (YAML string or list)."""
    if not text:
        return []
    items = yaml.safe_load(text) if isinstance(text, str) else text
    if not isinstance(items, list):
        return []
    return [qos_from_dict(item) for item in items if isinstance(item, dict)]


def playback_qos(profiles: list[QoSProfile]) -> QoSProfile:
    """One profile that every recorded publisher's subscribers can match, as `ros2 bag play`
    adapts: reliable / transient-local only if every recorded publisher offered it."""
    if not profiles:
        return QoSProfile(depth=10)
    if len(profiles) == 1:
        return profiles[0]
    base = profiles[0]
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=max(p.depth for p in profiles) or 10,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        deadline=base.deadline, lifespan=base.lifespan, liveliness=base.liveliness,
        liveliness_lease_duration=base.liveliness_lease_duration)


def wait_for_acks(publishers: Mapping[str, Publisher], timeout_s: float | None,
                  keep_waiting: Callable[[], bool] = lambda: True) -> list[str]:
    """Wait (at most timeout_s in all; None: as long as it takes) until reliable subscribers have
    acknowledged everything the publishers ({topic: publisher}) sent; the topics whose subscribers
    had not when the time was up or keep_waiting() turned false. A process that exits right after
    its last publish otherwise takes the unacknowledged tail with it (DDS drops a destroyed
    writer's history)."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    return [topic for topic, pub in publishers.items() if not _acked(pub, deadline, keep_waiting)]


def _acked(pub: Publisher, deadline: float | None, keep_waiting: Callable[[], bool]) -> bool:
    # In slices: rmw's wait does not return at a signal (a SIGINT that shut the context down left
    # a node waiting out its hour), so a stop is looked for between slices.
    while keep_waiting():
        left = ACK_SLICE_S if deadline is None else min(ACK_SLICE_S, deadline - time.monotonic())
        if pub.wait_for_all_acked(Duration(nanoseconds=int(max(left, 0.0) * 1e9))):
            return True
        if deadline is not None and time.monotonic() >= deadline:
            return False
    return False
