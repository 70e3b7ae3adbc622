"""Replaying recordings onto ROS 2, the way `ros2 bag play` does.

`Player(recordings, node, options)` publishes every selected message with its recorded bytes
(`Publisher.publish(bytes)`), on a publisher with the recorded QoS (or the override of
`qos_overrides`), at wall time ``anchor + (log_time - log_anchor) / rate``. Pause / resume and
`set_rate` re-anchor the schedule, so a pause shifts the rest of the recording instead of bursting;
`step()` / `burst(n)` publish the next messages at once while paused, `seek(t)` jumps to bag time
t. A paused player that reaches the end waits there (for a seek, resume or stop), as rosbag2's
does. With `clock_hz` the player publishes /clock (the playback time) at that wall rate and does
not republish a recorded /clock. Messages are never dropped: a player that falls behind publishes
as fast as it can and reports how late it was (`stats`).

Selection, end time and control follow rosbag2's player (Jazzy, rosbag2_transport/player.cpp):
see `topic_allowed`, `Player.end_ns`, `burst` and `seek`.

Pure library: the node, executor and services live in `railsim_node.commands.replay`."""

from __future__ import annotations

import heapq
import itertools
import math
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator

import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy

from . import schemas
from .qos import playback_qos, wait_for_acks
from .reader import RawMessage, Recording, RecordingReadError

CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
BUSY_WAIT_S = 0.002
ACK_TIMEOUT_S = 5.0  # without --wait-for-all-acked, a subscriber slower than this is not waited for


def _finite(value: float, low: float, inclusive: bool) -> bool:
    return math.isfinite(value) and (value >= low if inclusive else value > low)


@dataclass
class PlayOptions:
    """What `railsim replay` was asked for; checked on construction (ValueError naming the
    command-line option and its range)."""
    rate: float = 1.0
    loop: bool = False
    start_offset_s: float = 0.0
    playback_duration_s: float | None = None
    playback_until_ns: int | None = None  # bag time (log_time) after which nothing is played
    topics: list[str] | None = None
    exclude_topics: list[str] = field(default_factory=list)
    regex: str | None = None
    exclude_regex: str | None = None
    qos_overrides: dict[str, QoSProfile] = field(default_factory=dict)
    clock_hz: float | None = None
    start_paused: bool = False
    delay_s: float = 0.0
    regex_compiled: re.Pattern | None = field(init=False, repr=False)
    exclude_regex_compiled: re.Pattern | None = field(init=False, repr=False)

    def __post_init__(self):
        checks = (("--rate", self.rate, 0.0, False), ("--start-offset", self.start_offset_s, 0.0, True),
                  ("--playback-duration", self.playback_duration_s, 0.0, True),
                  ("--clock", self.clock_hz, 0.0, False), ("--delay", self.delay_s, 0.0, True))
        for option, value, low, inclusive in checks:
            if value is not None and not _finite(float(value), low, inclusive):
                raise ValueError(f"{option} must be a finite number {'>=' if inclusive else '>'} {low:g}, got {value}")
        if self.playback_until_ns is not None and self.playback_until_ns < 0:
            raise ValueError(f"--playback-until must be >= 0, got {self.playback_until_ns} ns")
        self.regex_compiled = _compile("--regex", self.regex)
        self.exclude_regex_compiled = _compile("--exclude-regex", self.exclude_regex)


def _compile(option: str, pattern: str | None) -> re.Pattern | None:
    if not pattern:  # rosbag2: an empty expression is no filter
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise ValueError(f"{option}: {pattern!r} is not a regular expression ({exc})") from None


def topic_allowed(topic: str, opts: PlayOptions) -> bool:
    """rosbag2's allow_topic: --exclude-topics and --exclude-regex win; then, if --topics or
    --regex is given, a topic plays if it is listed or (fully) matches the expression."""
    if topic in opts.exclude_topics:
        return False
    if opts.exclude_regex_compiled is not None and opts.exclude_regex_compiled.fullmatch(topic):
        return False
    if opts.topics is None and opts.regex_compiled is None:
        return True
    if opts.topics is not None and topic in opts.topics:
        return True
    return opts.regex_compiled is not None and opts.regex_compiled.fullmatch(topic) is not None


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
            if not topic_allowed(topic, opts):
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


class _Wake:
    """Why `Player._wait_for` returned."""
    DUE = "due"          # the message's time has come
    STEP = "step"        # paused, and a step / burst asks for the next message
    SEEK = "seek"        # seek(): restart the stream at the new position
    STOP = "stop"


class WallClock:
    """The player's time: the steady wall clock, and the waits it schedules by. A test gives the
    player a clock it drives itself, so what it checks does not depend on the machine's load."""

    def now(self) -> float:
        return time.perf_counter()

    def wait(self, cond: threading.Condition, timeout: float | None) -> None:
        """Sleep (cond held) until notified or timeout s have passed."""
        cond.wait(timeout=timeout)

    def spin(self) -> None:
        """One turn of the busy wait before a message falls due."""
        time.sleep(0)


class Player:
    def __init__(self, recordings: list[Recording], node, opts: PlayOptions,
                 on_publish: Callable[[RawMessage, float], None] | None = None, clock: WallClock | None = None):
        self.recordings = recordings
        self._wall = clock or WallClock()
        self.opts = opts
        self.node = node
        self.on_publish = on_publish
        self.topics = selected_topics(recordings, opts)
        self.qos = {t: self._qos(t, i) for t, i in self.topics.items()}
        self.publishers = {t: node.create_publisher(schemas.message_class(i.type_name), t, self.qos[t])
                           for t, i in self.topics.items()}
        self._clock_pub = None
        if opts.clock_hz:
            from rclpy.qos import DurabilityPolicy
            from rosgraph_msgs.msg import Clock
            self._Clock = Clock
            self._clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(
                depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE))
        ranges = [r.time_range_ns for r in recordings]
        ranges = [r for r in ranges if r is not None]
        self.first_ns = min(r[0] for r in ranges) if ranges else 0
        self.last_ns = max(r[1] for r in ranges) if ranges else 0
        self.start_ns = self.first_ns + int(round(opts.start_offset_s * 1e9))
        self.end_ns = self._end_ns()
        self.stats = PlayStats()
        self._cond = threading.Condition()
        self._paused = opts.start_paused
        self._stopped = False
        self._finished = False  # run() has returned
        self._at_end = False    # paused at the end of the recording, waiting
        self._seek_ns: int | None = None
        self._burst_limit = 0   # messages the current burst may take (math.inf: the rest)
        self._burst_taken = self._burst_published = 0
        self._rate = opts.rate
        self._anchor_wall = 0.0
        self._anchor_log = self.start_ns
        self._now_log = self.start_ns  # playback time while paused

    def _qos(self, topic: str, info) -> QoSProfile:
        if topic in self.opts.qos_overrides:  # rosbag2: the override replaces the recorded QoS
            return self.opts.qos_overrides[topic]
        return playback_qos(info.qos_profiles)

    def _end_ns(self) -> int | None:
        """Last bag time played. rosbag2: with both --playback-duration and --playback-until-*,
        the later of the two ends the playback (max), each measured from the start (offset
        included) or in bag time."""
        ends = []
        if self.opts.playback_duration_s is not None:
            ends.append(self.start_ns + int(round(self.opts.playback_duration_s * 1e9)))
        if self.opts.playback_until_ns is not None:
            ends.append(self.opts.playback_until_ns)
        return max(ends) if ends else None

    # -- control (any thread) -----------------------------------------------------------------
    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def rate(self) -> float:
        return self._rate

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
            self._anchor_wall = self._wall.now()
            self._anchor_log = self._now_log
            self._cond.notify_all()
            return True

    def toggle(self) -> bool:
        """Returns the new paused state."""
        if not self.resume():
            self.pause()
        return self._paused

    def set_rate(self, rate: float) -> bool:
        """rosbag2's set_rate: False (and no change) unless rate is a finite number > 0."""
        if not _finite(float(rate), 0.0, False):
            return False
        with self._cond:
            if not self._paused:  # re-anchor, so the time played so far stays as it was
                self._anchor_log, self._anchor_wall = self._playback_time(), self._wall.now()
            self._rate = float(rate)
            self._cond.notify_all()
            return True

    def step(self) -> bool:
        """rosbag2's play_next: publish the next message now (only while paused); True if one was."""
        return self.burst(1) == 1

    def burst(self, num_messages: int) -> int:
        """rosbag2's burst: while paused, publish the next num_messages at once (0: the rest of
        the recording); returns how many were published. Blocks until they are."""
        with self._cond:
            if not self._paused or self._burst_limit:
                return 0
            self._burst_limit = num_messages if num_messages > 0 else math.inf
            self._burst_taken = self._burst_published = 0
            self._cond.notify_all()
            # A seek not yet taken by the playback thread (one just before this burst) moves the
            # position first: until then, being at the end is the old position's.
            self._cond.wait_for(lambda: self._burst_published == self._burst_taken and (
                self._finished or self._stopped or (self._seek_ns is None and (
                    self._burst_taken >= self._burst_limit or self._at_end or not self._paused))))
            self._burst_limit = 0
            return self._burst_published

    def seek(self, time_ns: int) -> int:
        """rosbag2's seek: play on from bag time time_ns (clamped to the start, offset included),
        paused or not; returns the position."""
        with self._cond:
            position = max(int(time_ns), self.start_ns)
            self._seek_ns = self._anchor_log = self._now_log = position
            self._anchor_wall = self._wall.now()
            self._cond.notify_all()
            return position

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
        return self._anchor_log + int((self._wall.now() - self._anchor_wall) * self._rate * 1e9)

    # -- playback (one thread) ----------------------------------------------------------------
    def _messages(self, start_ns: int) -> Iterator[RawMessage]:
        topics = list(self.topics)
        streams = [r.messages(topics=topics, start_ns=start_ns, end_ns=None if self.end_ns is None else self.end_ns + 1)
                   for r in self.recordings]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.log_time)

    def run(self) -> PlayStats:
        started = self._wall.now()
        if self.opts.delay_s > 0:
            with self._cond:
                self._cond.wait_for(lambda: self._stopped, timeout=self.opts.delay_s)
        self._next_clock = self._wall.now()
        try:
            while not self._stopped:
                messages = iter(self._messages(self.start_ns))
                first = next(messages, None)  # open and decompress before the clock starts
                if first is None:
                    break
                with self._cond:
                    self._anchor_wall = self._wall.now()
                    self._anchor_log = self._now_log = self.start_ns
                self._play_once(itertools.chain([first], messages))
                if not self.opts.loop or self._stopped:
                    break
                self.stats.loops += 1
        finally:
            self.stats.wall_s = self._wall.now() - started
            with self._cond:
                self._finished = True
                self._cond.notify_all()
        return self.stats

    def wait_for_acks(self, timeout_s: float | None = ACK_TIMEOUT_S) -> list[str]:
        """Before the node goes away: recording.qos.wait_for_acks for every topic played (None:
        no timeout; Ctrl-C still ends the wait, between two of its slices)."""
        return wait_for_acks(self.publishers, timeout_s)

    def best_effort_topics(self) -> list[str]:
        """Topics whose publishers get no acknowledgements (--wait-for-all-acked cannot wait)."""
        return [t for t, q in self.qos.items() if q.reliability == ReliabilityPolicy.BEST_EFFORT]

    def _play_once(self, messages: Iterator[RawMessage]) -> None:
        """One pass to the end, restarted from the new position at every seek."""
        while True:
            position = self._publish_due(messages)
            if position is None:
                position = self._hold_at_end()
                if position is None:
                    return
            messages = iter(self._messages(position))

    def _publish_due(self, messages: Iterator[RawMessage]) -> int | None:
        """Publish messages as they fall due; the seek position if a seek interrupts."""
        for msg in messages:
            if self.end_ns is not None and msg.log_time > self.end_ns:
                break
            wake = self._wait_for(msg.log_time)
            if wake == _Wake.STOP:
                return None
            if wake == _Wake.SEEK:
                return self._take_seek()
            self.publishers[msg.topic].publish(msg.data)
            now = self._wall.now()
            self.stats.published += 1
            if wake == _Wake.STEP:
                with self._cond:
                    self._burst_published += 1
                    self._cond.notify_all()
            elif not self._paused:
                late = now - (self._anchor_wall + (msg.log_time - self._anchor_log) / self._rate / 1e9)
                self.stats.max_late_s = max(self.stats.max_late_s, late)
            if self.on_publish is not None:
                self.on_publish(msg, now)
        return None

    def _take_seek(self) -> int:
        with self._cond:
            position, self._seek_ns = self._seek_ns, None
            return position

    def _hold_at_end(self) -> int | None:
        """At the end: while paused, wait (publishing /clock) for a resume, stop or seek, as
        rosbag2 does; the seek position, or None to finish."""
        with self._cond:
            self._at_end = True
            self._cond.notify_all()
            try:
                while self._paused and not self._stopped and self._seek_ns is None:
                    self._idle_wait()
                if self._seek_ns is not None and not self._stopped:
                    position, self._seek_ns = self._seek_ns, None
                    return position
                return None
            finally:
                self._at_end = False

    def _publish_clock(self, now: float) -> None:
        if self._clock_pub is None or now < self._next_clock:
            return
        t = max(self._playback_time(), 0)
        msg = self._Clock()
        msg.clock.sec, msg.clock.nanosec = t // 1_000_000_000, t % 1_000_000_000
        self._clock_pub.publish(msg)
        period = 1.0 / self.opts.clock_hz
        self._next_clock = max(self._next_clock + period, now - period)

    def _idle_wait(self) -> None:
        """Paused (lock held): sleep until notified or the next /clock is due."""
        timeout = None
        if self._clock_pub is not None:
            timeout = max(self._next_clock - self._wall.now(), 0.0)
        self._wall.wait(self._cond, timeout)
        self._publish_clock(self._wall.now())

    def _wait_for(self, log_time: int) -> str:
        """Block until log_time is due, a step while paused, a seek or a stop (a `_Wake`)."""
        while True:
            with self._cond:
                if self._stopped:
                    return _Wake.STOP
                if self._seek_ns is not None:
                    return _Wake.SEEK
                if self._paused:
                    if self._burst_taken < self._burst_limit:
                        self._burst_taken += 1
                        self._now_log = max(self._now_log, log_time)  # rosbag2: the clock jumps
                        return _Wake.STEP
                    self._idle_wait()
                    continue
                now = self._wall.now()
                due = self._anchor_wall + (log_time - self._anchor_log) / self._rate / 1e9
                self._publish_clock(now)
                remaining = due - now
                if remaining <= 0:
                    return _Wake.DUE
                if remaining > BUSY_WAIT_S:
                    timeout = remaining - BUSY_WAIT_S
                    if self._clock_pub is not None:
                        timeout = min(timeout, max(self._next_clock - now, 0.0))
                    self._wall.wait(self._cond, timeout)
                    continue
            self._wall.spin()  # last millisecond: spin for precise timing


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
