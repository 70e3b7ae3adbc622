"""Writing rosbag2-compatible MCAP files.

`BagWriter` writes one file the way rosbag2's MCAP storage plugin does (`rosbag2_storage_mcap` in
github.com/ros2/rosbag2, Jazzy): header profile ``ros2``; one ``ros2msg`` schema per type with the whole
dependency closure; one ``cdr`` channel per topic with ``offered_qos_profiles`` (and
``topic_type_hash``) metadata; chunked, zstd or lz4; a ``rosbag2`` metadata record with
``serialized_metadata`` (version 9); summary with statistics and indexes. Messages are the CDR
bytes a publisher sends; log_time and publish_time are the message's sim-time stamp in ns.

`Recorder` is what the node and `railsim simulate --mcap` use: it adds the ``railsim`` metadata
record (scenario YAML, railsim version) to every file, flushes a chunk every `flush_interval_s` of
sim time (crash safety: after SIGKILL the file is readable up to the last flushed chunk) and splits
by size or duration.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Iterable, Mapping

import yaml
from mcap.writer import CompressionType, Writer

from .. import __version__
from ..errors import RailsimError
from . import cdr, chunk_indexes, schemas
from .qos import qos_list_yaml, qos_to_dict

PROFILE = "ros2"
LIBRARY = f"railsim-{__version__}"
ROSBAG2_VERSION = 9
RAILSIM_METADATA = "railsim"
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


class RecordingError(RailsimError, RuntimeError):
    """A recording that cannot be written (bad topic, type, option)."""


@dataclass
class _Topic:
    name: str
    type_name: str
    qos_yaml: str
    qos_dicts: list
    type_hash: str
    channel_id: int
    count: int = 0


class BagWriter:
    """One rosbag2-compatible MCAP file.

    ``add_topic(topic, "pkg/msg/Type", [QoSProfile, ...])`` then ``write(topic, cdr_bytes,
    log_time_ns)`` in time order; ``flush()`` ends the open chunk and hands it to the OS;
    ``close()`` writes the rosbag2 metadata record and the summary. `metadata` records
    (name -> {key: value}) are written right after the header."""

    def __init__(self, path: str | Path, *, compression: str = "zstd", chunk_size: int = 1 << 20,
                 metadata: Mapping[str, Mapping[str, str]] = (), storage_name: str | None = None):
        if compression not in COMPRESSIONS:
            raise RecordingError(f"compression {compression!r}: choose one of {', '.join(COMPRESSIONS)}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.compression = compression
        self._stream: IO[bytes] = open(self.path, "wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=COMPRESSIONS[compression])
        chunk_indexes.install(self._writer)  # a chunk's index costs ~0.3-0.5 kB until close, not ~1.5-2.6 kB
        self._writer.start(profile=PROFILE, library=LIBRARY)
        for name, data in dict(metadata).items():
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self.message_count = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.raw_bytes = 0           # CDR bytes written so far
        self._unflushed_raw = 0      # of which not yet in a finished chunk
        self._closed = False
        self.storage_name = storage_name or self.path.name

    # -- topics -------------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, qos_profiles: Iterable = (), *,
                  definition: str | None = None, type_hash: str | None = None,
                  qos_yaml: str | None = None) -> None:
        if topic in self._topics:
            if self._topics[topic].type_name != type_name:
                raise RecordingError(f"topic {topic}: already registered as {self._topics[topic].type_name}, not {type_name}")
            return
        pkg, name = schemas.split_type(type_name)
        type_name = f"{pkg}/msg/{name}"
        if type_name not in self._schemas:
            text = definition if definition is not None else schemas.message_definition(type_name)
            self._schemas[type_name] = self._writer.register_schema(type_name, "ros2msg", text.encode())
        profiles = list(qos_profiles)
        if qos_yaml is None:
            qos_yaml = qos_list_yaml(profiles) if profiles else ""
            qos_dicts = [qos_to_dict(q) for q in profiles]
        else:
            qos_dicts = yaml.safe_load(qos_yaml) or [] if qos_yaml else []
        thash = type_hash if type_hash is not None else schemas.type_hash(type_name)
        meta = {"offered_qos_profiles": qos_yaml}
        if thash:
            meta["topic_type_hash"] = thash
        cid = self._writer.register_channel(topic, "cdr", self._schemas[type_name], meta)
        self._topics[topic] = _Topic(topic, type_name, qos_yaml, qos_dicts, thash, cid)

    @property
    def topics(self) -> dict[str, str]:
        return {t.name: t.type_name for t in self._topics.values()}

    # -- data ---------------------------------------------------------------------------------
    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        try:
            entry = self._topics[topic]
        except KeyError:
            raise RecordingError(f"topic {topic} was not registered with add_topic") from None
        t = int(log_time_ns)
        self._writer.add_message(entry.channel_id, t, data, t if publish_time_ns is None else int(publish_time_ns),
                                 entry.count)
        entry.count += 1
        self.message_count += 1
        if self.start_ns is None:
            self.start_ns = t
        self.start_ns = min(self.start_ns, t)
        self.end_ns = t if self.end_ns is None else max(self.end_ns, t)
        self.raw_bytes += len(data)
        self._unflushed_raw += len(data)

    def add_attachment(self, name: str, data: bytes, media_type: str, log_time_ns: int = 0) -> None:
        """An MCAP attachment (a file carried beside the messages, e.g. a table; listed in the
        summary's attachment index)."""
        self._writer.add_attachment(create_time=log_time_ns, log_time=log_time_ns, name=name,
                                    media_type=media_type, data=data)

    def flush(self) -> None:
        """Finish the open chunk and write everything so far to the OS (survives the process)."""
        self._writer.flush()
        self._unflushed_raw = 0

    def size_estimate(self) -> int:
        """Bytes on disk plus the open chunk at the compression ratio seen so far."""
        on_disk = self._stream.tell()
        flushed_raw = self.raw_bytes - self._unflushed_raw
        ratio = on_disk / flushed_raw if flushed_raw > 0 else 1.0
        return int(on_disk + self._unflushed_raw * min(ratio, 1.0))

    # -- end ----------------------------------------------------------------------------------
    def bag_metadata(self) -> dict:
        """rosbag2's BagMetadata (version 9) for this file."""
        start = self.start_ns or 0
        duration = (self.end_ns - start) if self.end_ns is not None else 0
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type_name, "serialization_format": "cdr",
                                    "offered_qos_profiles": t.qos_dicts,
                                    "type_description_hash": t.type_hash},
                 "message_count": t.count}
                for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.storage_name],
            "files": [{"path": self.storage_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": self.message_count}],
            "custom_data": {},
            "ros_distro": "jazzy",
        }

    def close(self) -> None:
        if self._closed:
            return
        try:
            self._writer.flush()
            self._writer.add_metadata("rosbag2", {
                "serialized_metadata": yaml.safe_dump(self.bag_metadata(), sort_keys=False)})
            self._writer.finish()
            self._stream.flush()
        except OSError:
            self.abandon()
            raise
        self._closed = True
        self._stream.close()

    def abandon(self) -> None:
        """Close the file as it is on disk, without the summary: after a write failed (a full disk)
        the writer's state no longer matches the file, and a summary would claim what is not
        there. The flushed chunks stay readable; `railsim recover` completes the file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._stream.close()
        except OSError:
            pass  # the buffered tail is lost either way; the file ends at its last whole record

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def railsim_metadata(scenario_yaml: str | None, extra: Mapping[str, str] = ()) -> dict[str, dict[str, str]]:
    data = {"railsim_version": __version__}
    if scenario_yaml is not None:
        data["scenario_yaml"] = scenario_yaml
    data.update({str(k): str(v) for k, v in dict(extra).items()})
    return {RAILSIM_METADATA: data}


class Recorder:
    """Records ROS messages to rosbag2-compatible MCAP files; what the node and
    ``railsim simulate --mcap`` use.

        rec = Recorder("recordings/run.mcap",
                       topic_types={"/wheel0/contact_force": "geometry_msgs/msg/WrenchStamped", ...},
                       qos={"/wheel0/contact_force": QoSProfile(...), ...},  # or lists of profiles
                       scenario_yaml=scenario_to_yaml(sim.scenario))
        rec.write(topic, msg_or_cdr_bytes, stamp_ns)   # any thread; call in stamp order per topic
        rec.close()                                     # idempotent; also on SIGINT/SIGTERM paths

    - ``write`` takes a ROS message (serialized here with ``rclpy.serialization.serialize_message``,
      cut to the exact wire bytes, see `cdr.py`) or CDR ``bytes`` (cut the same way: raw
      `serialize_message` output is NOT what the wire carries, it has trailing and uninitialised
      padding bytes). Cheaper for the node: ``data = rec.serialize(topic, msg)`` (or
      MessageBuilder.serialized), ``publisher.publish(data)``, ``rec.write_wire(topic, data, t_ns)``. ``t_ns`` is the sim-time stamp:
      it becomes log_time and publish_time. Topics outside ``topics`` (if given) are skipped;
      topics not in ``topic_types`` raise `RecordingError`.
    - Crash safety: a chunk is finished and handed to the OS every ``flush_interval_s`` of sim time
      (default 1 s) and when it reaches ``chunk_size`` bytes, so a SIGKILL loses at most that much;
      ``railsim recover`` completes such a file.
    - Splitting: ``split_size_bytes`` and/or ``split_duration_s`` (sim time) start a new file
      ``<stem>_<i>.mcap`` (i = 0, 1, ...) once the limit is reached; every file is complete on its
      own (schemas, QoS, scenario, rosbag2 metadata). Without splitting the file is ``path`` itself.
      ``paths`` lists the files written.
    - ``compression``: "zstd" (default), "lz4" or "none".
    - ``attachments``: name -> (bytes, media type), written into every file after the channels.
    - Messages are written synchronously in call order: nothing is dropped or reordered.
    """

    def __init__(self, path: str | Path, topic_types: Mapping[str, str], qos: Mapping | None = None,
                 scenario_yaml: str | None = None, *, topics: Iterable[str] | None = None,
                 split_size_bytes: int | None = None, split_duration_s: float | None = None,
                 flush_interval_s: float = 1.0, compression: str = "zstd", chunk_size: int = 1 << 20,
                 extra_metadata: Mapping[str, str] = (), attachments: Mapping[str, tuple[bytes, str]] = ()):
        if flush_interval_s <= 0:
            raise RecordingError(f"flush_interval_s must be > 0, got {flush_interval_s}")
        if split_size_bytes is not None and split_size_bytes <= 0:
            raise RecordingError(f"split_size_bytes must be > 0, got {split_size_bytes}")
        if split_duration_s is not None and split_duration_s <= 0:
            raise RecordingError(f"split_duration_s must be > 0, got {split_duration_s}")
        if compression not in COMPRESSIONS:
            raise RecordingError(f"compression {compression!r}: choose one of {', '.join(COMPRESSIONS)}")
        self.base_path = Path(path)
        selected = set(topics) if topics is not None else None
        unknown = (selected or set()) - set(topic_types)
        if unknown:
            raise RecordingError(f"record topics not published: {', '.join(sorted(unknown))}")
        self.topic_types = {t: ty for t, ty in topic_types.items() if selected is None or t in selected}
        qos = dict(qos or {})
        self._qos = {t: (list(q) if isinstance(q, (list, tuple)) else [q]) if q is not None else []
                     for t, q in ((t, qos.get(t)) for t in self.topic_types)}
        for type_name in set(self.topic_types.values()):
            schemas.message_definition(type_name)  # fail now, not at the first message
        self._metadata = railsim_metadata(scenario_yaml, extra_metadata)
        self._attachments = dict(attachments)  # name -> (data, media type), in every file
        self.split_size_bytes = split_size_bytes
        self.split_duration_ns = int(round(split_duration_s * 1e9)) if split_duration_s else None
        self.flush_interval_ns = int(round(flush_interval_s * 1e9))
        self.compression = compression
        self.chunk_size = chunk_size
        self._splitting = split_size_bytes is not None or split_duration_s is not None
        self._serializers: dict = {}
        self._lock = threading.Lock()
        self.paths: list[Path] = []
        self.message_count = 0
        self._file_start_ns: int | None = None
        self._last_flush_ns: int | None = None
        self._bag = self._open(0)

    def _file_path(self, index: int) -> Path:
        if not self._splitting:
            return self.base_path
        suffix = self.base_path.suffix or ".mcap"
        return self.base_path.with_name(f"{self.base_path.stem}_{index}{suffix}")

    def _open(self, index: int) -> BagWriter:
        bag = BagWriter(self._file_path(index), compression=self.compression, chunk_size=self.chunk_size,
                        metadata=self._metadata)
        for topic, type_name in self.topic_types.items():
            bag.add_topic(topic, type_name, self._qos[topic])
        for name, (data, media_type) in self._attachments.items():
            bag.add_attachment(name, data, media_type)
        bag.flush()  # header, scenario, schemas, channels, attachments on disk before the first message
        self.paths.append(bag.path)
        self._file_start_ns = None
        return bag

    def serialize(self, topic: str, msg) -> bytes:
        """The exact bytes a subscriber of `topic` receives for `msg` (see `cdr.py`). CDR bytes
        (e.g. raw `serialize_message` output) are cut to their content with zeroed padding too.
        The node may publish these bytes and record the same ones."""
        type_name = self.topic_types.get(topic)
        if isinstance(msg, (bytes, bytearray, memoryview)):
            return cdr.wire_bytes(type_name, msg) if type_name else bytes(msg)
        fn = self._serializers.get(topic)
        if fn is None:
            fn = self._serializers[topic] = cdr.serializer(type_name or schemas.ros_type_name(msg))
        return fn(msg)

    def write(self, topic: str, msg, t_ns: int) -> None:
        """Record a message object or CDR bytes (both made exact wire bytes by `serialize`)."""
        if topic in self.topic_types:
            self.write_wire(topic, self.serialize(topic, msg), t_ns)

    def write_wire(self, topic: str, data: bytes, t_ns: int) -> None:
        """Record bytes that already are exact wire bytes (from `serialize` or
        MessageBuilder.serialized), as given: cutting them again costs as much as serializing."""
        if topic not in self.topic_types:
            return
        t_ns = int(t_ns)
        with self._lock:
            bag = self._bag
            if bag.closed:
                raise RecordingError(f"recording {bag.path} is closed")
            if self._file_start_ns is None:
                self._file_start_ns = t_ns
            elif self._should_split(t_ns):
                bag.close()
                bag = self._bag = self._open(len(self.paths))
                self._file_start_ns = t_ns
            if self._last_flush_ns is None:
                self._last_flush_ns = t_ns
            elif t_ns - self._last_flush_ns >= self.flush_interval_ns:
                bag.flush()
                self._last_flush_ns = t_ns
            bag.write(topic, data, t_ns)
            self.message_count += 1

    def _should_split(self, t_ns: int) -> bool:
        if self.split_duration_ns is not None and t_ns - self._file_start_ns >= self.split_duration_ns:
            return True
        if self.split_size_bytes is not None and self._bag.size_estimate() >= self.split_size_bytes:
            return True
        return False

    def flush(self) -> None:
        with self._lock:
            if not self._bag.closed:
                self._bag.flush()

    def close(self) -> None:
        with self._lock:
            self._bag.close()

    def abandon(self) -> None:
        """Close the current file without a summary (see BagWriter.abandon)."""
        with self._lock:
            self._bag.abandon()

    @property
    def closed(self) -> bool:
        return self._bag.closed

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
