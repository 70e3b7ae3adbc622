"""Replaying recordings onto ROS 2, the way `ros2 bag play` does.

`Player(recordings, node, options)` publishes every selected message with its recorded bytes
(`Publisher.publish(bytes)`), on a publisher with the recorded QoS, at wall time
``anchor + (log_time - log_anchor) / rate``. Pause / resume re-anchor the schedule, so a pause
shifts the rest of the recording instead of bursting; `step()` publishes the next message while
paused. With `clock_hz` the player publishes /clock (the playback time) at that wall rate and does
not republish a recorded /clock. Messages are never dropped: a player that falls behind publishes
as fast as it can and reports how late it was (`stats`).

Pure library: the node, executor and services live in `railsim_node.commands.replay`."""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import yaml

from . import schemas
from .qos import playback_qos, wait_for_acks
from .reader import RawMessage, Recording, RecordingReadError

CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
BUSY_WAIT_S = 0.002
ACK_TIMEOUT_S = 5.0  # a subscriber slower than this is not waited for


@dataclass
class PlayOptions:
    rate: float = 1.0
    loop: bool = False
    start_offset_s: float = 0.0
    playback_duration_s: float | None = None
    topics: list[str] | None = None
    exclude_topics: list[str] = field(default_factory=list)
    clock_hz: float | None = None
    start_paused: bool = False
    delay_s: float = 0.0


@dataclass
class PlayStats:
    published: int = 0
    loops: int = 0
    max_late_s: float = 0.0
    wall_s: float = 0.0


def selected_topics(recordings: list[Recording], opts: PlayOptions) -> dict[str, object]:
    """topic -> TopicInfo of what will be replayed (clear RecordingReadError for unplayable ones)."""
    out = {}
    for rec in recordings:
        for topic, info in rec.topics.items():
            if opts.topics is not None and topic not in opts.topics:
                continue
            if topic in opts.exclude_topics:
                continue
            if opts.clock_hz and info.type_name == CLOCK_TYPE:
                continue
            if info.encoding != "cdr":
                raise RecordingReadError(f"{rec.path}: topic {topic} has message encoding {info.encoding!r}; only cdr (ROS 2) can be replayed")
            if not info.type_name:
                raise RecordingReadError(f"{rec.path}: topic {topic} has no schema; exclude it with --exclude-topics {topic}")
            try:
                schemas.message_class(info.type_name)
            except schemas.SchemaError:
                raise RecordingReadError(f"{rec.path}: topic {topic} has type {info.type_name}, which is not installed; "
                                         f"exclude it with --exclude-topics {topic}") from None
            prev = out.get(topic)
            if prev is not None and prev.type_name != info.type_name:
                raise RecordingReadError(f"topic {topic} has type {prev.type_name} in one file and {info.type_name} in another")
            out.setdefault(topic, info)
    missing = set(opts.topics or ()) - {t for r in recordings for t in r.topics}
    if missing:
        raise RecordingReadError(f"--topics: not in the recording: {', '.join(sorted(missing))}")
    return out


class Player:
    def __init__(self, recordings: list[Recording], node, opts: PlayOptions,
                 on_publish: Callable[[RawMessage, float], None] | None = None):
        if opts.rate <= 0:
            raise ValueError(f"--rate must be > 0, got {opts.rate}")
        if opts.clock_hz is not None and opts.clock_hz <= 0:
            raise ValueError(f"--clock must be > 0 Hz, got {opts.clock_hz}")
        self.recordings = recordings
        self.opts = opts
        self.node = node
        self.on_publish = on_publish
        self.topics = selected_topics(recordings, opts)
        self.publishers = {t: node.create_publisher(schemas.message_class(i.type_name), t,
                                                    playback_qos(i.qos_profiles))
                           for t, i in self.topics.items()}
        self._clock_pub = None
        if opts.clock_hz:
            from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
            from rosgraph_msgs.msg import Clock
            self._Clock = Clock
            self._clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(
                depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE))
        ranges = [r.time_range_ns for r in recordings]
        ranges = [r for r in ranges if r is not None]
        self.first_ns = min(r[0] for r in ranges) if ranges else 0
        self.last_ns = max(r[1] for r in ranges) if ranges else 0
        self.start_ns = self.first_ns + int(round(opts.start_offset_s * 1e9))
        self.end_ns = (self.start_ns + int(round(opts.playback_duration_s * 1e9))
                       if opts.playback_duration_s is not None else None)
        self.stats = PlayStats()
        self._cond = threading.Condition()
        self._paused = opts.start_paused
        self._steps = 0
        self._stopped = False
        self._rate = opts.rate
        self._anchor_wall = 0.0
        self._anchor_log = self.start_ns
        self._now_log = self.start_ns  # playback time while paused

    # -- control (any thread) -----------------------------------------------------------------
    @property
    def paused(self) -> bool:
        return self._paused

    def pause(self) -> bool:
        with self._cond:
            if self._paused:
                return False
            self._now_log = self._playback_time()
            self._paused = True
            self._cond.notify_all()
            return True

    def resume(self) -> bool:
        with self._cond:
            if not self._paused:
                return False
            self._paused = False
            self._anchor_wall = time.perf_counter()
            self._anchor_log = self._now_log
            self._cond.notify_all()
            return True

    def toggle(self) -> bool:
        """Returns the new paused state."""
        if not self.resume():
            self.pause()
        return self._paused

    def step(self) -> bool:
        """Publish the next message now (only while paused)."""
        with self._cond:
            if not self._paused:
                return False
            self._steps += 1
            self._cond.notify_all()
            return True

    @property
    def stopped(self) -> bool:
        return self._stopped

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()

    def _playback_time(self) -> int:
        if self._paused:
            return self._now_log
        return self._anchor_log + int((time.perf_counter() - self._anchor_wall) * self._rate * 1e9)

    # -- playback (one thread) ----------------------------------------------------------------
    def _messages(self) -> Iterator[RawMessage]:
        topics = list(self.topics)
        streams = [r.messages(topics=topics, start_ns=self.start_ns, end_ns=None if self.end_ns is None else self.end_ns + 1)
                   for r in self.recordings]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.log_time)

    def run(self) -> PlayStats:
        started = time.perf_counter()
        if self.opts.delay_s > 0:
            with self._cond:
                self._cond.wait_for(lambda: self._stopped, timeout=self.opts.delay_s)
        self._next_clock = time.perf_counter()
        try:
            while not self._stopped:
                messages = iter(self._messages())
                first = next(messages, None)  # open and decompress before the clock starts
                if first is None:
                    break
                with self._cond:
                    self._anchor_wall = time.perf_counter()
                    self._anchor_log = self._now_log = self.start_ns
                self._play_once(itertools.chain([first], messages))
                if not self.opts.loop or self._stopped:
                    break
                self.stats.loops += 1
        finally:
            self.stats.wall_s = time.perf_counter() - started
        return self.stats

    def wait_for_acks(self, timeout_s: float = ACK_TIMEOUT_S) -> bool:
        """Before the node goes away: wait until reliable subscribers have everything."""
        return wait_for_acks(self.publishers.values(), timeout_s)

    def _play_once(self, messages: Iterator[RawMessage]) -> None:
        for msg in messages:
            if self.end_ns is not None and msg.log_time > self.end_ns:
                break
            if not self._wait_for(msg.log_time):
                return
            self.publishers[msg.topic].publish(msg.data)
            now = time.perf_counter()
            self.stats.published += 1
            if not self._paused:
                late = now - (self._anchor_wall + (msg.log_time - self._anchor_log) / self._rate / 1e9)
                self.stats.max_late_s = max(self.stats.max_late_s, late)
            if self.on_publish is not None:
                self.on_publish(msg, now)

    def _publish_clock(self, now: float) -> None:
        if self._clock_pub is None or now < self._next_clock:
            return
        t = max(self._playback_time(), 0)
        msg = self._Clock()
        msg.clock.sec, msg.clock.nanosec = t // 1_000_000_000, t % 1_000_000_000
        self._clock_pub.publish(msg)
        period = 1.0 / self.opts.clock_hz
        self._next_clock = max(self._next_clock + period, now - period)

    def _wait_for(self, log_time: int) -> bool:
        """Block until log_time is due (or a step while paused); False if stopped."""
        while True:
            with self._cond:
                if self._stopped:
                    return False
                if self._paused:
                    if self._steps:
                        self._steps -= 1
                        self._now_log = max(self._now_log, log_time)
                        return True
                    timeout = None
                    if self._clock_pub is not None:
                        timeout = max(self._next_clock - time.perf_counter(), 0.0)
                    self._cond.wait(timeout=timeout)
                    self._publish_clock(time.perf_counter())
                    continue
                now = time.perf_counter()
                due = self._anchor_wall + (log_time - self._anchor_log) / self._rate / 1e9
                self._publish_clock(now)
                remaining = due - now
                if remaining <= 0:
                    return True
                if remaining > BUSY_WAIT_S:
                    timeout = remaining - BUSY_WAIT_S
                    if self._clock_pub is not None:
                        timeout = min(timeout, max(self._next_clock - now, 0.0))
                    self._cond.wait(timeout=timeout)
                    continue
            time.sleep(0)  # last millisecond: spin for precise timing


def open_recordings(paths: Iterable) -> list[Recording]:
    """Files, or rosbag2 bag directories (what `ros2 bag record` writes: metadata.yaml and the
    .mcap parts it lists), opened for playing together."""
    files = []
    for p in map(Path, paths):
        files += bag_files(p) if p.is_dir() else [p]
    return [Recording(f) for f in files]


def bag_files(directory: Path) -> list[Path]:
    """The storage files of a rosbag2 bag directory, in the order its metadata.yaml lists them
    (without metadata.yaml: its .mcap files by name)."""
    meta = directory / "metadata.yaml"
    names = None
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text()) or {}
            names = info["rosbag2_bagfile_information"]["relative_file_paths"]
        except (yaml.YAMLError, KeyError, TypeError):
            raise RecordingReadError(f"{meta}: not a rosbag2 metadata file (no relative_file_paths)") from None
        if info["rosbag2_bagfile_information"].get("storage_identifier", "mcap") != "mcap":
            raise RecordingReadError(f"{directory}: storage {info['rosbag2_bagfile_information']['storage_identifier']!r}; "
                                     f"only MCAP bags can be replayed")
    files = [directory / n for n in names] if names is not None else sorted(directory.glob("*.mcap"))
    if not files:
        raise RecordingReadError(f"{directory}: a directory with no .mcap files")
    return files
